//! `lidar-georef simulate`: synthetic sensor logs with ground truth.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The scene file (TOML): surfaces, motion, sensors, clocks, rig.
    #[arg(required_unless_present_any = ["study", "compare_lidars"])]
    pub scene: Option<PathBuf>,
    /// Output directory (created if missing); with `--study`, the working
    /// directory of the study's sessions.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Run the accuracy study instead: simulate → convert with and without
    /// each correction → compare with the truth, and write the report.
    #[arg(long, conflicts_with_all = ["scene", "seed", "duration", "compare_lidars"])]
    pub study: bool,
    /// Run the LiDAR comparison instead: a VLP-16 and an Ibeo LUX 4 on the
    /// same simulated drive (tests/fixtures/scenes/lux_street.toml), each
    /// converted and measured against the truth, and write the report.
    #[arg(long, conflicts_with_all = ["scene", "seed", "duration"])]
    pub compare_lidars: bool,
    /// With `--study` or `--compare-lidars`: where to write the report (its
    /// plots go in a folder named after it, beside it; default
    /// docs/accuracy.md or docs/lidar-comparison.md).
    #[arg(long)]
    pub report: Option<PathBuf>,
    /// With `--study` or `--compare-lidars`: short drives (what CI runs).
    #[arg(long)]
    pub quick: bool,
    /// Random seed (overrides the scene's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated time in seconds (overrides the scene's `duration_s`).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Keep no true point of each LiDAR return: `truth_points.bin` is
    /// written empty, every other file is the same. For long drives made to
    /// measure speed and memory (the truth points take ~5 GB of memory and
    /// 4 GB of disk per 10 minutes).
    #[arg(long, conflicts_with_all = ["study", "compare_lidars"])]
    pub no_truth_points: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

/// The files `simulate` writes into its output directory.
const SIMULATED_FILES: [&str; 12] = [
    "lidar.pcap",
    "imu.mip",
    "gnss.sbp",
    "session.mcap",
    "rig.toml",
    "truth.toml",
    "truth.sbet",
    "truth_points.bin",
    "scene.toml",
    "lidar.idc",
    "rig_lux.toml",
    "truth_points_lux.bin",
];

pub fn run(args: SimulateArgs) -> Result<()> {
    if args.study {
        return run_study(&args);
    }
    if args.compare_lidars {
        return run_comparison(&args);
    }
    if args.report.is_some() || args.quick {
        anyhow::bail!("--report and --quick go with --study or --compare-lidars");
    }
    let scene_path = args.scene.clone().context("give a scene file")?;
    let mut roles = crate::files::FileRoles::new().input(&scene_path);
    for name in SIMULATED_FILES {
        roles = roles.output(args.output.join(name));
    }
    roles.check()?;
    // A directory made here is removed again if the simulation fails.
    let made_dir =
        (!args.output.exists()).then(|| crate::files::Temporary::register(args.output.clone()));
    let mut scene = ::simulate::Scene::load(&scene_path)
        .with_context(|| format!("{}", scene_path.display()))?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    if let Some(duration) = args.duration {
        scene.duration_s = duration;
    }
    let mut simulation =
        ::simulate::Simulation::new(scene).with_context(|| format!("{}", scene_path.display()))?;
    if args.no_truth_points {
        simulation = simulation.without_truth_points();
    }
    let summary = simulation
        .run(&args.output)
        .with_context(|| format!("simulating into {}", args.output.display()))?;
    if let Some(dir) = made_dir {
        dir.keep();
    }
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!(
        "simulated {:.3} s from GPS week {} TOW {:.3} s (seed {}) into {}",
        summary.duration_s,
        summary.gps_week,
        summary.start_tow_s,
        summary.seed,
        args.output.display()
    );
    println!(
        "  lidar: {} data packets, {} position packets, {} firings, {} returns",
        summary.lidar_data_packets,
        summary.lidar_position_packets,
        summary.lidar_firings,
        summary.lidar_returns
    );
    if summary.lux_scans > 0 {
        println!(
            "  lux:   {} scans, {} layer firings, {} returns",
            summary.lux_scans, summary.lux_firings, summary.lux_returns
        );
    }
    println!("  imu:   {} MIP packets", summary.imu_packets);
    println!(
        "  gnss:  {} epochs ({} with a fix), {} SBP frames",
        summary.gnss_epochs, summary.gnss_epochs_with_fix, summary.gnss_frames
    );
    println!("  truth: {} SBET records", summary.sbet_records);
    for f in &summary.files {
        println!("  {:<18} {:>12} bytes", f.name, f.bytes);
    }
    Ok(())
}

/// The study's options, the report defaulting to `default_report`.
fn study_options(args: &SimulateArgs, default_report: &str) -> Result<study::StudyOptions> {
    let report = args
        .report
        .clone()
        .unwrap_or_else(|| PathBuf::from(default_report));
    if let Some(parent) = report.parent().filter(|p| !p.as_os_str().is_empty()) {
        std::fs::create_dir_all(parent).with_context(|| format!("{}", parent.display()))?;
    }
    Ok(study::StudyOptions {
        work_dir: args.output.clone(),
        report,
        quick: args.quick,
    })
}

fn run_comparison(args: &SimulateArgs) -> Result<()> {
    let options = study_options(args, "docs/lidar-comparison.md")?;
    let r = study::lidars::run(&options)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!(
        "LiDAR comparison ({}) in {:.0} s: {}",
        if r.quick { "quick" } else { "full" },
        r.elapsed_s,
        options.report.display()
    );
    for s in &r.sensors {
        println!(
            "  {:<7} {:>9.0} returns/s, RMS to truth {:.3} mm, to the scene {:.3} mm",
            s.sensor, s.returns_per_s, s.rms_truth_mm, s.rms_scene_mm
        );
    }
    Ok(())
}

fn run_study(args: &SimulateArgs) -> Result<()> {
    let options = study_options(args, "docs/accuracy.md")?;
    let results = study::run(&options)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&results)?);
        return Ok(());
    }
    println!(
        "accuracy study ({}) in {:.0} s: {}",
        if results.quick { "quick" } else { "full" },
        results.elapsed_s,
        options.report.display()
    );
    for r in &results.rows {
        println!(
            "  {:<52} without {:>10.2} mm  with {:>7.2} mm{}",
            r.correction,
            r.without_mm,
            r.with_mm,
            match r.agreement() {
                Some(a) => format!("  effect/predicted {a:.3}"),
                None => String::new(),
            }
        );
    }
    println!(
        "  datasheet noise: measured {:.1} mm, propagated {:.1} mm",
        results.noise.measured_mm, results.noise.predicted_mm
    );
    Ok(())
}
