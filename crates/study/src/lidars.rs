//! The LiDAR comparison (`simulate --compare-lidars`, docs/lidar-comparison.md):
//! a VLP-16 on the roof and an Ibeo LUX 4 in the bumper of the same
//! simulated vehicle, on the same drive down a street
//! (tests/fixtures/scenes/lux_street.toml), each georeferenced by `convert`
//! and measured against the simulator's truth. Every number of the report
//! comes from this run: returns per second, what each surface class got
//! (returns, 0.2 m cells hit), point-density maps, accuracy against the true
//! points and the scene, and the cloud-to-cloud distances between the two.

use std::collections::{BTreeMap, HashSet};
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use crate::error::{Error, Result, StepContext, io_at, read_file};
use georef::convert::{ConvertJob, LidarInput};
use georef::ibeo_convert::IbeoConvertOptions;
use georef::ibeo_input::IbeoContainer;
use georef::rig::Rig;
use inspect::chart::{Chart, Series, SeriesStyle, render_chart};
use inspect::{CompareOptions, DistanceReport, PointTree};
use las_io::extra_bytes::{ExtraDimension, ExtraType};
use nalgebra::Vector3;
use serde::Serialize;
use simulate::world::Shape;
use simulate::{Scene, TruthIndex, TruthPoint, World};

use crate::cloud::{StudyCloud, rms};
use crate::{Reference, Session, StudyOptions, base_options};

const STREET: &str = include_str!("../../../tests/fixtures/scenes/lux_street.toml");

/// Side of the cells counted as "seen", metres.
pub const CELL_M: f64 = 0.2;
/// Pixel of the density maps, metres.
pub const DENSITY_PIXEL_M: f64 = 0.5;

const DENSITY: ExtraDimension = ExtraDimension {
    name: "density",
    kind: ExtraType::F32,
    description: "points per square metre in the point's 0.5 m cell",
};

/// Bins of the returns-per-second chart, seconds (two LUX scans at 12.5 Hz).
pub const RATE_BIN_S: f64 = 0.16;

/// Surface classes of the report.
pub const CLASSES: [&str; 5] = ["ground", "walls", "box tops", "poles", "pole tops"];

/// What one sensor got of one surface class.
#[derive(Debug, Clone, Default, Serialize)]
pub struct ClassCoverage {
    /// True returns on the class.
    pub returns: u64,
    /// Cells of [`CELL_M`] holding at least one true return.
    pub cells: u64,
    /// RMS distance of the georeferenced points to the scene's surfaces, mm.
    pub rms_scene_mm: f64,
}

/// One sensor's results.
#[derive(Debug, Clone, Serialize)]
pub struct SensorResults {
    /// `VLP-16` or `LUX4`.
    pub sensor: String,
    /// Beams fired (VLP-16 firings of a laser; LUX layer firings).
    pub firings: u64,
    /// Beams that returned (true points).
    pub returns: u64,
    /// Returns per second of the drive.
    pub returns_per_s: f64,
    /// Georeferenced points written.
    pub points_out: u64,
    /// RMS distance of the georeferenced points to their true points, mm.
    pub rms_truth_mm: f64,
    /// RMS distance to the scene's surfaces, mm (all points).
    pub rms_scene_mm: f64,
    /// 95th percentile of the distance to the scene, mm.
    pub p95_scene_mm: f64,
    /// Per surface class, in [`CLASSES`] order.
    pub classes: Vec<ClassCoverage>,
    /// True returns per surface id (index in the scene's surfaces).
    pub per_surface: Vec<u64>,
}

/// Cloud-to-cloud distances from one cloud to the other.
#[derive(Debug, Clone, Serialize)]
pub struct CloudToCloud {
    /// `LUX4 → VLP-16` (each LUX point to its nearest VLP-16 point) or back.
    pub direction: String,
    /// Points measured.
    pub points: u64,
    /// Median, 95th percentile and RMS distance, mm.
    pub p50_mm: f64,
    /// 95th percentile, mm.
    pub p95_mm: f64,
    /// RMS, mm.
    pub rms_mm: f64,
    /// Fraction of the other cloud's points within 5 cm of this one's.
    pub coverage_of_other: f64,
}

/// The comparison.
#[derive(Debug, Clone, Serialize)]
pub struct ComparisonResults {
    /// Short drive (CI) or the full one.
    pub quick: bool,
    /// Seconds of the drive.
    pub duration_s: f64,
    /// VLP-16, then LUX.
    pub sensors: Vec<SensorResults>,
    /// Surface kinds by id.
    pub surface_kinds: Vec<String>,
    /// LUX → VLP-16 and VLP-16 → LUX.
    pub cloud_to_cloud: Vec<CloudToCloud>,
    /// Wall-clock seconds.
    pub elapsed_s: f64,
}

/// The class of a true return: from the shape hit and where on it.
pub fn surface_class(world: &World, t: &TruthPoint) -> usize {
    let Some(s) = world.surfaces().get(t.surface as usize) else {
        return 0;
    };
    match &s.shape {
        Shape::Ground { .. } | Shape::HeightField(_) => 0,
        Shape::Box {
            center, half_size, ..
        } => {
            if t.position.z >= center.z + half_size.z - 1e-3 {
                2
            } else {
                1
            }
        }
        Shape::Cylinder { base, height, .. } => {
            if t.position.z >= base.z + height - 1e-3 {
                4
            } else {
                3
            }
        }
        Shape::Rectangle { .. } => 1,
    }
}

fn cell_of(p: &Vector3<f64>) -> (i64, i64, i64) {
    let c = |v: f64| (v / CELL_M).floor() as i64;
    (c(p.x), c(p.y), c(p.z))
}

/// Coverage and accuracy of one sensor.
#[allow(clippy::too_many_arguments)]
fn sensor_results(
    sensor: &str,
    firings: u64,
    truth: &[TruthPoint],
    cloud: &StudyCloud,
    matched: &[Option<&TruthPoint>],
    world: &World,
    duration_s: f64,
) -> SensorResults {
    let mut classes = vec![ClassCoverage::default(); CLASSES.len()];
    let mut cells = vec![HashSet::new(); CLASSES.len()];
    let mut per_surface = vec![0u64; world.surfaces().len()];
    for t in truth {
        let c = surface_class(world, t);
        classes[c].returns += 1;
        cells[c].insert(cell_of(&t.position));
        if let Some(n) = per_surface.get_mut(t.surface as usize) {
            *n += 1;
        }
    }
    let mut scene_by_class: Vec<Vec<f64>> = vec![Vec::new(); CLASSES.len()];
    let mut scene_all = Vec::with_capacity(cloud.len());
    for (i, p) in cloud.xyz.iter().enumerate() {
        let d = world.distance_to_nearest(p);
        scene_all.push(d);
        if let Some(t) = matched[i] {
            scene_by_class[surface_class(world, t)].push(d);
        }
    }
    for (k, c) in classes.iter_mut().enumerate() {
        c.cells = cells[k].len() as u64;
        c.rms_scene_mm = rms(scene_by_class[k].iter().copied()) * 1e3;
    }
    let rms_truth_mm = rms(
        (0..cloud.len()).filter_map(|i| matched[i].map(|t| (cloud.xyz[i] - t.position).norm()))
    ) * 1e3;
    let mut sorted = scene_all.clone();
    sorted.sort_by(f64::total_cmp);
    let p95 = sorted
        .get(((sorted.len() as f64 * 0.95).ceil() as usize).saturating_sub(1))
        .copied()
        .unwrap_or(0.0);
    SensorResults {
        sensor: sensor.to_owned(),
        firings,
        returns: truth.len() as u64,
        returns_per_s: truth.len() as f64 / duration_s,
        points_out: cloud.len() as u64,
        rms_truth_mm,
        rms_scene_mm: rms(scene_all) * 1e3,
        p95_scene_mm: p95 * 1e3,
        classes,
        per_surface,
    }
}

fn cloud_to_cloud(direction: &str, a: &Path, b: &Path) -> Result<CloudToCloud> {
    let tree = PointTree::new(las_io::reader::read_points(b, None)?)?;
    let r: DistanceReport = inspect::cloud_to_cloud(a, &tree, &CompareOptions::default())
        .step(|| format!("{} against {}", a.display(), b.display()))?;
    Ok(CloudToCloud {
        direction: direction.to_owned(),
        points: r.stats.count,
        p50_mm: r.stats.p50_m * 1e3,
        p95_mm: r.stats.p95_m * 1e3,
        rms_mm: r.stats.rms_m * 1e3,
        coverage_of_other: r.coverage,
    })
}

/// Runs the comparison and writes its report.
pub fn run(options: &StudyOptions) -> Result<ComparisonResults> {
    let started = Instant::now();
    std::fs::create_dir_all(&options.work_dir).map_err(io_at(&options.work_dir))?;
    let mut scene = Scene::from_toml_str(STREET)?;
    if options.quick {
        scene.duration_s = 0.6;
    }
    let duration_s = scene.duration_s;
    let session = Session::simulate(&options.work_dir, "street", scene)?;
    let world = session.sim.world().clone();

    // VLP-16: convert as the study does, matched to its truth.
    let (_, vlp_cloud) = session.convert("vlp16", &session.rig, &base_options())?;
    let vlp = Reference::new(&session, vlp_cloud, 2e-6)?;
    let vlp_truth = TruthPoint::read_all(&read_file(&session.dir.join("truth_points.bin"))?);
    let vlp_firings = session.summary.lidar_firings;

    // LUX: convert from the same session's /lidar/ibeo channel.
    let lux_rig = Rig::load(session.dir.join("rig_lux.toml"))?;
    let bytes = read_file(&session.dir.join("session.mcap"))?;
    let navigation = georef::navigation::read_session(&bytes)?;
    let lux_las = session.dir.join("lux4.las");
    let lidar = LidarInput::Ibeo {
        bytes: &bytes,
        container: IbeoContainer::Mcap,
        options: IbeoConvertOptions {
            orientation: base_options().orientation,
            position: base_options().position,
            ..IbeoConvertOptions::default()
        },
    };
    let lux_summary = ConvertJob::new(lidar, &navigation, &lux_rig, &lux_las)
        .run()
        .step(|| "LUX convert".to_owned())?;
    let lux_truth_points =
        TruthPoint::read_all(&read_file(&session.dir.join("truth_points_lux.bin"))?);
    let lux_index = TruthIndex::new(lux_truth_points.clone(), &[0, 1, 2, 3]);
    let lux_cloud = StudyCloud::read_lux(&lux_las)?;
    let lux_matched = lux_cloud.match_truth(&lux_index, 1e-6);
    let lux_firings = session.summary.lux_firings;
    if lux_summary.ibeo().is_none_or(|i| i.scans == 0) {
        return Err(Error::Unusable {
            found: "the LUX produced no scan".into(),
        });
    }

    let sensors = vec![
        sensor_results(
            "VLP-16",
            vlp_firings,
            &vlp_truth,
            &vlp.cloud,
            &vlp.truth,
            &world,
            duration_s,
        ),
        sensor_results(
            "LUX4",
            lux_firings,
            &lux_truth_points,
            &lux_cloud,
            &lux_matched,
            &world,
            duration_s,
        ),
    ];
    let vlp_las = session.dir.join("vlp16.las");
    let cloud_to_cloud = vec![
        cloud_to_cloud("LUX4 → VLP-16", &lux_las, &vlp_las)?,
        cloud_to_cloud("VLP-16 → LUX4", &vlp_las, &lux_las)?,
    ];
    let results = ComparisonResults {
        quick: options.quick,
        duration_s,
        sensors,
        surface_kinds: world.summaries().into_iter().map(|s| s.kind).collect(),
        cloud_to_cloud,
        elapsed_s: started.elapsed().as_secs_f64(),
    };
    write_report(
        &results,
        options,
        &session,
        [(&vlp.cloud, "VLP-16"), (&lux_cloud, "LUX4")],
        [&vlp_truth, &lux_truth_points],
    )?;
    Ok(results)
}

/// A top view of a cloud coloured by its point density (points/m² in
/// 0.5 m cells), as `<images>/density_<name>.png`.
fn density_map(cloud: &StudyCloud, work: &Path, image: &Path) -> Result<()> {
    let key = |p: &Vector3<f64>| {
        (
            (p.x / DENSITY_PIXEL_M).floor() as i64,
            (p.y / DENSITY_PIXEL_M).floor() as i64,
        )
    };
    let mut counts: BTreeMap<(i64, i64), u32> = BTreeMap::new();
    for p in &cloud.xyz {
        *counts.entry(key(p)).or_default() += 1;
    }
    let area = DENSITY_PIXEL_M * DENSITY_PIXEL_M;
    let points = cloud.xyz.iter().enumerate().map(|(i, p)| {
        let d = (f64::from(counts[&key(p)]) / area) as f32;
        (*p, cloud.time_gps_s[i], 0, d)
    });
    super::report::value_map(points, DENSITY, &work.join("density.las"), image)
}

/// Returns per second over the drive in bins of [`RATE_BIN_S`] (two LUX
/// scans), one line per sensor.
fn rate_chart(
    truths: [&[TruthPoint]; 2],
    start_gps_s: f64,
    duration_s: f64,
    image: &Path,
) -> Result<()> {
    const BIN_S: f64 = RATE_BIN_S;
    const COLOURS: [[u8; 3]; 2] = [[31, 119, 180], [214, 39, 40]];
    let bins = (duration_s / BIN_S).ceil() as usize;
    let series = truths
        .iter()
        .zip(COLOURS)
        .map(|(truth, colour)| {
            let mut n = vec![0u64; bins.max(1)];
            for t in *truth {
                let b = ((t.time_gps_s - start_gps_s) / BIN_S).floor();
                if b >= 0.0 && (b as usize) < n.len() {
                    n[b as usize] += 1;
                }
            }
            Series {
                points: n
                    .iter()
                    .enumerate()
                    .map(|(k, &c)| [(k as f64 + 0.5) * BIN_S, c as f64 / BIN_S])
                    .collect(),
                colour,
                style: SeriesStyle::Line,
            }
        })
        .collect();
    render_chart(&Chart {
        width: 900,
        height: 400,
        series,
    })
    .image
    .write_png(image)?;
    Ok(())
}

fn image_dir(options: &StudyOptions) -> PathBuf {
    let stem = options
        .report
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "lidar-comparison".into());
    options.report.parent().unwrap_or(Path::new(".")).join(stem)
}

fn write_report(
    r: &ComparisonResults,
    options: &StudyOptions,
    session: &Session,
    clouds: [(&StudyCloud, &str); 2],
    truths: [&[TruthPoint]; 2],
) -> Result<()> {
    let dir = image_dir(options);
    std::fs::create_dir_all(&dir).map_err(io_at(&dir))?;
    let folder = dir
        .file_name()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    for (cloud, name) in clouds {
        density_map(
            cloud,
            &session.dir,
            &dir.join(format!(
                "density_{}.png",
                name.to_lowercase().replace('-', "")
            )),
        )?;
    }
    rate_chart(
        truths,
        session.sim.start_gps_s(),
        r.duration_s,
        &dir.join("returns_per_second.png"),
    )?;
    let [v, l] = [&r.sensors[0], &r.sensors[1]];
    let mut md = String::new();
    let _ = writeln!(
        md,
        "# VLP-16 and Ibeo LUX 4 on the same drive\n\n\
         Regenerate with (every number and picture below comes from that run):\n\n\
         ```\nlidar-georef simulate --compare-lidars -o target/lidar-comparison --report docs/lidar-comparison.md\n```\n\n\
         The drive: `tests/fixtures/scenes/lux_street.toml`{} — {:.1} s east at 4 m/s down a street \
         between two buildings, past three poles and a low box (a parked trailer). A VLP-16 (600 rpm, \
         strongest return) on the roof at 1.8 m; an Ibeo LUX 4 (12.5 Hz, +50…−60°, 0.25° constant \
         resolution) in the front bumper at 0.5 m, pitched 3° down. Noise-free sensors, RTK GNSS at \
         10 Hz and IMU at 100 Hz, each LiDAR georeferenced by `lidar-georef convert` from the same \
         `session.mcap` (VLP-16 with `rig.toml`, LUX with `rig_lux.toml`). The simulator casts only the \
         first surface on each beam's axis: the LUX's second and third echoes are not modelled.\n",
        if r.quick {
            " (quick run: shortened)"
        } else {
            ""
        },
        r.duration_s
    );
    let _ = writeln!(md, "## Rate and accuracy\n");
    let _ = writeln!(
        md,
        "| | VLP-16 | LUX 4 |\n|---|---:|---:|\n\
         | beams fired | {} | {} |\n\
         | returns | {} | {} |\n\
         | returns per second | {:.0} | {:.0} |\n\
         | georeferenced points | {} | {} |\n\
         | RMS to the true points | {:.3} mm | {:.3} mm |\n\
         | RMS to the scene's surfaces | {:.3} mm | {:.3} mm |\n\
         | 95th percentile to the scene | {:.3} mm | {:.3} mm |\n",
        v.firings,
        l.firings,
        v.returns,
        l.returns,
        v.returns_per_s,
        l.returns_per_s,
        v.points_out,
        l.points_out,
        v.rms_truth_mm,
        l.rms_truth_mm,
        v.rms_scene_mm,
        l.rms_scene_mm,
        v.p95_scene_mm,
        l.p95_scene_mm
    );
    let _ = writeln!(
        md,
        "Georeferenced points are fewer than returns where a return falls outside the trajectory \
         (after the last GNSS fix). Against its true points the LUX is limited by its range unit: it \
         sends whole centimetres, a rounding of RMS 10/√12 = 2.887 mm along the beam; the VLP-16 sends \
         2 mm units. Against the surfaces the rounding shrinks with the incidence angle.\n\n\
         ![returns per second]({folder}/returns_per_second.png)\n\n\
         Returns per second over the drive, in {RATE_BIN_S} s bins (two LUX scans): VLP-16 blue, LUX red.\n"
    );
    let _ = writeln!(
        md,
        "## Coverage of each surface class\n\n\
         True returns on each class, the {CELL_M} m cells they hit (what of the surface was seen), and \
         the RMS distance of the georeferenced points on it to the scene.\n\n\
         | class | VLP-16 returns | LUX returns | VLP-16 cells | LUX cells | VLP-16 RMS | LUX RMS |\n\
         |---|---:|---:|---:|---:|---:|---:|"
    );
    for (k, name) in CLASSES.iter().enumerate() {
        let (a, b) = (&v.classes[k], &l.classes[k]);
        let _ = writeln!(
            md,
            "| {name} | {} | {} | {} | {} | {:.3} mm | {:.3} mm |",
            a.returns, b.returns, a.cells, b.cells, a.rms_scene_mm, b.rms_scene_mm
        );
    }
    let _ = writeln!(
        md,
        "\nPer surface of the scene (id = index in the scene's surfaces):\n\n\
         | id | kind | VLP-16 returns | LUX returns |\n|---:|---|---:|---:|"
    );
    for (id, kind) in r.surface_kinds.iter().enumerate() {
        let _ = writeln!(
            md,
            "| {id} | {kind} | {} | {} |",
            v.per_surface.get(id).copied().unwrap_or(0),
            l.per_surface.get(id).copied().unwrap_or(0)
        );
    }
    let _ = writeln!(
        md,
        "\n## Point density\n\n\
         Top views coloured by points per m², counted in {DENSITY_PIXEL_M} m cells (each map has its own \
         extent and colour scale).\n\n\
         | VLP-16 | LUX 4 |\n|---|---|\n\
         | ![VLP-16 density]({folder}/density_vlp16.png) | ![LUX density]({folder}/density_lux4.png) |\n"
    );
    let _ = writeln!(
        md,
        "## Cloud to cloud\n\n\
         `lidar-georef compare` between the two clouds (nearest neighbour; coverage = share of the \
         other cloud's points within 5 cm of this one's). The two sample different places, so the \
         distances measure sampling, not error.\n\n\
         | direction | points | median | p95 | RMS | coverage of the other |\n|---|---:|---:|---:|---:|---:|"
    );
    for c in &r.cloud_to_cloud {
        let _ = writeln!(
            md,
            "| {} | {} | {:.1} mm | {:.1} mm | {:.1} mm | {:.1} % |",
            c.direction,
            c.points,
            c.p50_mm,
            c.p95_mm,
            c.rms_mm,
            c.coverage_of_other * 100.0
        );
    }
    std::fs::write(&options.report, md).map_err(io_at(&options.report))?;
    Ok(())
}
