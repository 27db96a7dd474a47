//! `lidar-georef simulate`: synthetic sensor logs with ground truth.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

#[derive(Debug, Args)]
pub struct SimulateArgs {
    /// The scene file (TOML): surfaces, motion, sensors, clocks, rig.
    pub scene: PathBuf,
    /// Output directory (created if missing).
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// Random seed (overrides the scene's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Simulated time in seconds (overrides the scene's `duration_s`).
    #[arg(long)]
    pub duration: Option<f64>,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: SimulateArgs) -> Result<()> {
    let mut scene = ::simulate::Scene::load(&args.scene)
        .with_context(|| format!("{}", args.scene.display()))?;
    if let Some(seed) = args.seed {
        scene.seed = seed;
    }
    if let Some(duration) = args.duration {
        scene.duration_s = duration;
    }
    let simulation =
        ::simulate::Simulation::new(scene).with_context(|| format!("{}", args.scene.display()))?;
    let summary = simulation
        .run(&args.output)
        .with_context(|| format!("simulating into {}", args.output.display()))?;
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
