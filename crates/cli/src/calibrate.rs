//! `lidar-georef calibrate heading`: the IMU's heading misalignment from
//! GNSS course over ground; `--write-rig` puts it into the rig file,
//! keeping the file's comments and layout.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::{Args, Subcommand};
use georef::heading_calibration::{
    CourseSource, HeadingCalibrationOptions, HeadingEstimate, estimate_heading_offset,
};
use georef::navigation_input::{NavigationSettings, load_navigation};
use georef::rig::Rig;
use serde_json::json;

use crate::input::{MappedFiles, navigation_source};

#[derive(Debug, Subcommand)]
pub enum CalibrateCommand {
    /// Estimate `imu.heading_offset_deg` from GNSS course over ground on
    /// straight, moving stretches of a drive.
    Heading(HeadingArgs),
}

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("inputs").required(true).args(["session", "imu"]))]
pub struct HeadingArgs {
    /// The rig file (TOML): IMU mounting, antenna lever arm, log formats.
    #[arg(long)]
    pub rig: PathBuf,
    /// A recorded session (MCAP with IMU and GNSS channels, or a ROS 2 bag).
    #[arg(long, conflicts_with_all = ["imu", "gnss"])]
    pub session: Option<PathBuf>,
    /// IMU log (MIP, NovAtel, SBET, CSV).
    #[arg(long, requires = "gnss")]
    pub imu: Option<PathBuf>,
    /// GNSS log (SBP, NovAtel, NMEA, SBET, CSV).
    #[arg(long)]
    pub gnss: Option<PathBuf>,
    /// GPS week of SBET inputs.
    #[arg(long)]
    pub sbet_week: Option<u32>,
    /// Minimum speed, m/s (default: from the velocity noise, at least 1 m/s).
    #[arg(long)]
    pub min_speed: Option<f64>,
    /// Maximum turn rate, degrees/s (default: 1 °/s plus 3 σ of the heading-rate noise).
    #[arg(long)]
    pub max_turn_rate: Option<f64>,
    /// Shortest straight stretch used, seconds.
    #[arg(long, default_value_t = 2.0)]
    pub min_segment: f64,
    /// Write the estimate into the rig's `imu.heading_offset_deg` (comments kept).
    #[arg(long)]
    pub write_rig: bool,
    /// Print the result as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(cmd: CalibrateCommand) -> Result<()> {
    match cmd {
        CalibrateCommand::Heading(args) => heading(args),
    }
}

fn heading(args: HeadingArgs) -> Result<()> {
    let rig = Rig::load(&args.rig)?;
    let source = navigation_source(
        args.session.as_deref(),
        args.imu.as_deref(),
        args.gnss.as_deref(),
    )?;
    let settings = NavigationSettings::from_rig(&rig, args.sbet_week);
    let nav = load_navigation(source, &settings, &MappedFiles)?;
    if nav.attitudes.is_empty() || nav.positions.is_empty() {
        bail!(
            "need GPS-timed attitude samples and position fixes: have {} and {}",
            nav.attitudes.len(),
            nav.positions.len()
        );
    }
    let options = HeadingCalibrationOptions {
        min_speed_m_s: args.min_speed,
        max_turn_rate_deg_s: args.max_turn_rate,
        min_segment_s: args.min_segment,
        imu_mount_rpy_deg: rig.imu.mount_rpy_deg,
        antenna_lever_arm_m: rig.gnss.antenna_lever_arm_m,
        ..HeadingCalibrationOptions::default()
    };
    let est = estimate_heading_offset(&nav.attitudes, &nav.positions, &options)
        .context("estimating the heading offset")?;
    // The estimate is the IMU's misalignment as the logs show it; the rig's
    // current offset was not applied to them.
    if args.write_rig {
        write_heading_offset(&args.rig, est.heading_offset_deg)?;
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&estimate_json(&est, &args))?
        );
    } else {
        print_estimate(&est, &rig, &args);
    }
    Ok(())
}

fn estimate_json(e: &HeadingEstimate, args: &HeadingArgs) -> serde_json::Value {
    json!({
        "heading_offset_deg": e.heading_offset_deg,
        "sigma_deg": e.sigma_deg,
        "crab_deg": e.crab_deg,
        "both_directions": e.both_directions,
        "course_source": match e.course_source {
            CourseSource::Velocity => "velocity",
            CourseSource::DifferencedPositions => "differenced-positions",
        },
        "course_frame": "true north (local tangent plane)",
        "thresholds": {
            "min_speed_m_s": e.min_speed_m_s,
            "max_turn_rate_deg_s": e.max_turn_rate_deg_s,
            "velocity_noise_m_s": e.velocity_noise_m_s,
            "heading_noise_deg": e.heading_noise_deg,
        },
        "samples_used": e.samples_used,
        "samples_rejected": e.samples_rejected,
        "segments": e.segments.iter().map(|s| json!({
            "start_gps_s": s.start_gps_s,
            "end_gps_s": s.end_gps_s,
            "course_deg": s.course_deg,
            "speed_m_s": s.speed_m_s,
            "offset_deg": s.offset_deg,
            "samples": s.samples,
        })).collect::<Vec<_>>(),
        "warnings": e.warnings,
        "rig_written": args.write_rig.then(|| args.rig.display().to_string()),
    })
}

fn print_estimate(e: &HeadingEstimate, rig: &Rig, args: &HeadingArgs) {
    println!(
        "heading offset  {:+.4}° ± {:.4}° (imu.heading_offset_deg; the rig has {:+.4}°)",
        e.heading_offset_deg, e.sigma_deg, rig.imu.heading_offset_deg
    );
    println!(
        "  course        {} ({} segments, {} samples, {} rejected)",
        match e.course_source {
            CourseSource::Velocity => "GNSS velocity",
            CourseSource::DifferencedPositions => "differenced positions",
        },
        e.segments.len(),
        e.samples_used,
        e.samples_rejected
    );
    println!(
        "  thresholds    speed ≥ {:.2} m/s, turn ≤ {:.2} °/s (velocity noise {:.3} m/s, heading noise {:.3}°)",
        e.min_speed_m_s, e.max_turn_rate_deg_s, e.velocity_noise_m_s, e.heading_noise_deg
    );
    if let Some(c) = e.crab_deg {
        println!("  crab          {c:+.4}° (cancelled by opposite directions)");
    }
    for s in &e.segments {
        println!(
            "  segment       GPS {:.1}–{:.1} s, course {:6.1}°, {:.1} m/s, offset {:+.4}° ({} samples)",
            s.start_gps_s, s.end_gps_s, s.course_deg, s.speed_m_s, s.offset_deg, s.samples
        );
    }
    for w in &e.warnings {
        println!("  warning       {w}");
    }
    if args.write_rig {
        println!("  written       {}", args.rig.display());
    }
}

/// Sets `[imu] heading_offset_deg` in a rig file, keeping its comments and
/// layout (toml_edit); the new file is validated, written to a temporary
/// file and renamed over the old.
pub fn write_heading_offset(path: &Path, offset_deg: f64) -> Result<()> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let mut doc: toml_edit::DocumentMut = text
        .parse()
        .with_context(|| format!("{}: not TOML", path.display()))?;
    let rounded = (offset_deg * 1e4).round() / 1e4;
    if !doc.contains_key("imu") {
        doc["imu"] = toml_edit::table();
    }
    let Some(imu) = doc["imu"].as_table_like_mut() else {
        bail!("{}: `imu` is not a table", path.display());
    };
    match imu
        .get_mut("heading_offset_deg")
        .and_then(|i| i.as_value_mut())
    {
        Some(v) => {
            let decor = v.decor().clone();
            *v = toml_edit::Value::from(rounded);
            *v.decor_mut() = decor;
        }
        None => {
            imu.insert("heading_offset_deg", toml_edit::value(rounded));
        }
    }
    let new_text = doc.to_string();
    Rig::from_toml_str(&new_text, path)
        .with_context(|| format!("{}: updated rig is invalid", path.display()))?;
    let temp = path.with_file_name(format!(
        ".{}.tmp",
        path.file_name().unwrap_or_default().to_string_lossy()
    ));
    std::fs::write(&temp, new_text).with_context(|| format!("cannot write {}", temp.display()))?;
    std::fs::rename(&temp, path).with_context(|| format!("cannot replace {}", path.display()))?;
    Ok(())
}
