//! `lidar-georef compare`: cloud-to-cloud (nearest neighbour in B) or
//! cloud-to-scene (nearest surface of a simulated scene) distances of the
//! points of cloud A, with optional rigid ICP alignment of A onto B first.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use inspect::{Alignment, CompareOptions, DistanceReport, IcpOptions, PointTree};
use las_io::reader::{CloudFrame, CloudReader, read_points};
use serde_json::{Value, json};

#[derive(Debug, Args)]
pub struct CompareArgs {
    /// The measured cloud A (LAS/LAZ).
    pub a: PathBuf,
    /// The reference cloud B (LAS/LAZ); or give --scene.
    #[arg(required_unless_present = "scene", conflicts_with = "scene")]
    pub b: Option<PathBuf>,
    /// Measure A against the surfaces of a scene file (the scene's ENU frame:
    /// convert with crs = "enu" and the scene's origin).
    #[arg(long)]
    pub scene: Option<PathBuf>,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
    /// Coverage tolerance, metres.
    #[arg(long, default_value_t = 0.05)]
    pub tolerance: f64,
    /// Align A onto B by rigid ICP (point to point) before measuring.
    #[arg(long, conflicts_with = "scene")]
    pub align: bool,
    /// Points of A sampled for ICP.
    #[arg(long, default_value_t = 20_000)]
    pub align_samples: u64,
    /// ICP ignores pairs farther apart than this, metres.
    #[arg(long, default_value_t = 1.0)]
    pub align_trim: f64,
    /// Measure at most this many points of A (every k-th point).
    #[arg(long)]
    pub max_points: Option<u64>,
    /// Measure against the scene even when the cloud's WKT is not the scene's ENU frame.
    #[arg(long)]
    pub any_frame: bool,
}

fn frame_of(path: &Path) -> Result<CloudFrame> {
    // The cloud's errors name the file (and the byte offset or record).
    Ok(CloudReader::open(path)?.info().frame.clone())
}

pub fn run(args: CompareArgs) -> Result<()> {
    let start = Instant::now();
    let mut options = CompareOptions {
        tolerance_m: args.tolerance,
        max_points: args.max_points,
        ..CompareOptions::default()
    };
    let frame_a = frame_of(&args.a)?;
    let mut out = json!({ "a": args.a.display().to_string(), "frame": frame_a.describe() });
    let mut alignment: Option<Alignment> = None;
    let mut warnings = Vec::new();
    let (report, reference_points, setup_s) = if let Some(scene_path) = &args.scene {
        let scene = ::simulate::Scene::load(scene_path)
            .with_context(|| format!("{}", scene_path.display()))?;
        let o = scene.origin.llh;
        match &frame_a {
            CloudFrame::Enu { origin_llh: c }
                if (c[0] - o[0]).abs() <= 1e-8
                    && (c[1] - o[1]).abs() <= 1e-8
                    && (c[2] - o[2]).abs() <= 1e-3 => {}
            CloudFrame::Unknown => warnings.push(format!(
                "{} has no WKT: assuming it is in the scene's ENU frame",
                args.a.display()
            )),
            other if args.any_frame => warnings.push(format!(
                "{} is in {}, not the scene's ENU frame at {:.9} {:.9} {:.4} (--any-frame)",
                args.a.display(),
                other.describe(),
                o[0],
                o[1],
                o[2]
            )),
            other => bail!(
                "{} is in {}, not the scene's ENU frame at {:.9} {:.9} {:.4}: convert with \
                 [output] crs = \"enu\" and origin_llh = the scene's origin (or pass --any-frame)",
                args.a.display(),
                other.describe(),
                o[0],
                o[1],
                o[2]
            ),
        }
        let world = scene
            .world()
            .with_context(|| format!("{}", scene_path.display()))?;
        out["mode"] = json!("cloud-to-scene");
        out["scene"] = json!(scene_path.display().to_string());
        out["surfaces"] = json!(world.surfaces().len());
        let setup_s = start.elapsed().as_secs_f64();
        let report = inspect::cloud_to_surface(
            &args.a,
            |p| world.distance_to_nearest(&nalgebra::Vector3::from(*p)),
            &options,
        )
        .with_context(|| format!("{}", args.a.display()))?;
        (report, None, setup_s)
    } else {
        let Some(b) = args.b.as_ref() else {
            bail!("give a reference cloud B or --scene");
        };
        let frame_b = frame_of(b)?;
        if frame_a != frame_b {
            warnings.push(format!(
                "A is in {} but B is in {}",
                frame_a.describe(),
                frame_b.describe()
            ));
        }
        let points = read_points(b, None)?;
        let tree = PointTree::new(points).with_context(|| format!("{}", b.display()))?;
        out["mode"] = json!("cloud-to-cloud");
        out["b"] = json!(b.display().to_string());
        if args.align {
            let sample = read_points(&args.a, Some(args.align_samples.max(3)))?;
            let icp = IcpOptions {
                trim_distance_m: args.align_trim,
                ..IcpOptions::default()
            };
            let found = inspect::align(&sample, &tree, &icp).context("ICP alignment")?;
            options.transform = Some(found.transform);
            alignment = Some(found);
        }
        let setup_s = start.elapsed().as_secs_f64();
        let report = inspect::cloud_to_cloud(&args.a, &tree, &options)
            .with_context(|| format!("{}", args.a.display()))?;
        (report, Some(tree.len()), setup_s)
    };
    let elapsed = start.elapsed().as_secs_f64();
    let measure_s = elapsed - setup_s;
    for w in &warnings {
        eprintln!("warning: {w}");
    }
    let s = &report.stats;
    let rate = s.count as f64 / measure_s.max(1e-9);
    if args.json {
        out["count"] = json!(s.count);
        out["unmeasured"] = json!(s.unmeasured);
        out["points_read"] = json!(report.points_read);
        out["mean_m"] = json!(s.mean_m);
        out["rms_m"] = json!(s.rms_m);
        out["p50_m"] = json!(s.p50_m);
        out["p95_m"] = json!(s.p95_m);
        out["p99_m"] = json!(s.p99_m);
        out["max_m"] = json!(s.max_m);
        out["histogram"] = Value::Array(
            s.histogram
                .iter()
                .map(|b| json!({ "from_m": b.from_m, "to_m": b.to_m, "count": b.count }))
                .collect(),
        );
        out["coverage"] = json!(report.coverage);
        out["tolerance_m"] = json!(s.tolerance_m);
        if let Some(n) = reference_points {
            out["reference_points"] = json!(n);
        }
        if let Some(a) = &alignment {
            out["alignment"] = alignment_json(a);
        }
        out["elapsed_s"] = json!(elapsed);
        out["points_per_s"] = json!(rate);
        println!("{}", serde_json::to_string_pretty(&out)?);
        return Ok(());
    }
    print_report(&args, &report, reference_points, alignment.as_ref());
    println!(
        "  time           {elapsed:.2} s ({:.2} s measuring, {:.0} points/s)",
        measure_s, rate
    );
    Ok(())
}

fn alignment_json(a: &Alignment) -> Value {
    let t = a.transform.translation;
    json!({
        "rotation_rpy_deg": a.transform.rpy_deg(),
        "rotation_angle_deg": a.transform.angle_deg(),
        "translation_m": [t.x, t.y, t.z],
        "pivot_m": a.pivot_m,
        "pivot_shift_m": a.pivot_shift_m,
        "iterations": a.iterations,
        "converged": a.converged,
        "samples": a.samples,
        "pairs": a.pairs,
        "rms_before_m": a.rms_before_m,
        "rms_after_m": a.rms_after_m,
    })
}

fn mm(v: f64) -> String {
    format!("{:.3} mm", v * 1e3)
}

fn print_report(
    args: &CompareArgs,
    report: &DistanceReport,
    reference_points: Option<usize>,
    alignment: Option<&Alignment>,
) {
    let s = &report.stats;
    match (&args.scene, &args.b, reference_points) {
        (Some(scene), _, _) => println!(
            "{} against the surfaces of {}",
            args.a.display(),
            scene.display()
        ),
        (None, Some(b), Some(n)) => println!(
            "{} against {} (nearest neighbour among {n} points)",
            args.a.display(),
            b.display()
        ),
        _ => {}
    }
    println!(
        "  points         {} measured of {} read{}",
        s.count,
        report.points_read,
        if s.unmeasured > 0 {
            format!(" ({} with no finite distance)", s.unmeasured)
        } else {
            String::new()
        }
    );
    println!("  mean / rms     {} / {}", mm(s.mean_m), mm(s.rms_m));
    println!(
        "  p50 / p95 / p99 / max  {} / {} / {} / {}",
        mm(s.p50_m),
        mm(s.p95_m),
        mm(s.p99_m),
        mm(s.max_m)
    );
    let of = if args.scene.is_some() {
        "of A within"
    } else {
        "of B within"
    };
    println!(
        "  coverage       {:.3} % {of} {}",
        report.coverage * 100.0,
        mm(s.tolerance_m)
    );
    println!("  histogram");
    let peak = s
        .histogram
        .iter()
        .map(|b| b.count)
        .max()
        .unwrap_or(0)
        .max(1);
    for b in s.histogram.iter().filter(|b| b.count > 0) {
        let to = b.to_m.map_or("∞".to_owned(), |t| format!("{:.1}", t * 1e3));
        let bar = "#".repeat(((b.count as f64 / peak as f64) * 40.0).ceil() as usize);
        println!(
            "    [{:>7.1}, {:>7}) mm {:>10}  {bar}",
            b.from_m * 1e3,
            to,
            b.count
        );
    }
    if let Some(a) = alignment {
        let r = a.transform.rpy_deg();
        let t = a.transform.translation;
        println!(
            "  alignment      roll {:.6}° pitch {:.6}° yaw {:.6}°, translation [{:.4}, {:.4}, {:.4}] m (p' = R·p + t)",
            r[0], r[1], r[2], t.x, t.y, t.z
        );
        println!(
            "                 pivot shift [{:.4}, {:.4}, {:.4}] m at the sample centroid; {} iterations{}, {} pairs of {} samples",
            a.pivot_shift_m[0],
            a.pivot_shift_m[1],
            a.pivot_shift_m[2],
            a.iterations,
            if a.converged { "" } else { " (not converged)" },
            a.pairs,
            a.samples
        );
        println!(
            "                 sample rms {} before, {} after",
            mm(a.rms_before_m),
            mm(a.rms_after_m)
        );
    }
}
