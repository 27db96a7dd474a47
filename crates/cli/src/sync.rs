//! `lidar-georef sync`: estimate and report each stream's clock against the
//! host receive times (offset, skew, residual latency), without converting.

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use clap::Args;
use georef::capture_scan::scan_capture;
use georef::clock_sync::SyncConfig;
use georef::navigation_input::{NavigationSettings, NavigationSource, load_navigation};
use georef::time_sync::{attitude_clock, fix_clock, lidar_clock};
use georef::velodyne_input::{Container, VelodyneInputOptions};
use serde_json::{Value, json};

use crate::input::{InputBytes, MappedFiles};
use crate::reports::{clock_json, clock_line};

#[derive(Debug, Args)]
pub struct SyncArgs {
    /// Captures and sessions with host receive times (pcap, pcapng, MCAP).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// Largest clock skew believed possible, parts per million.
    #[arg(long, default_value_t = 100.0)]
    pub max_skew_ppm: f64,
    /// UDP destination port of Velodyne data packets.
    #[arg(long, default_value_t = 2368)]
    pub data_port: u16,
    /// Print the report as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: SyncArgs) -> Result<()> {
    if !(args.max_skew_ppm.is_finite() && args.max_skew_ppm >= 0.0) {
        bail!("--max-skew-ppm must be a number ≥ 0");
    }
    let config = SyncConfig {
        max_skew: args.max_skew_ppm * 1e-6,
        ..SyncConfig::default()
    };
    let mut reports = Vec::new();
    for path in &args.inputs {
        let input = InputBytes::open(path)?;
        let bytes = input.bytes();
        let mut clocks = Vec::new();
        let container = Container::detect(bytes);
        if container.is_some() {
            let options = VelodyneInputOptions {
                data_port: args.data_port,
                ..VelodyneInputOptions::default()
            };
            let scan =
                scan_capture(bytes, options).with_context(|| format!("{}", path.display()))?;
            if let Some(model) = scan.model.as_ref().map(|m| m.model) {
                clocks.push(
                    lidar_clock(bytes, options, model, config)
                        .with_context(|| format!("{}", path.display()))?,
                );
            }
        }
        if container == Some(Container::Mcap) {
            let nav = load_navigation(
                NavigationSource::Session(path),
                &NavigationSettings::default(),
                &MappedFiles,
            )?;
            if !nav.attitudes.is_empty() {
                clocks.push(
                    attitude_clock(&nav.attitudes, config)
                        .with_context(|| format!("{}", path.display()))?,
                );
            }
            if !nav.positions.is_empty() {
                clocks.push(
                    fix_clock(&nav.positions, config)
                        .with_context(|| format!("{}", path.display()))?,
                );
            }
        }
        if clocks.is_empty() {
            bail!(
                "{}: no stream with host receive times (sync needs a pcap/pcapng capture or an MCAP session)",
                path.display()
            );
        }
        if args.json {
            reports.push(
                json!({"file": path, "streams": clocks.iter().map(clock_json).collect::<Vec<_>>()}),
            );
        } else {
            println!("{}", path.display());
            for c in &clocks {
                println!("  {}", clock_line(c));
            }
        }
    }
    if args.json {
        let out = if reports.len() == 1 {
            reports.remove(0)
        } else {
            Value::Array(reports)
        };
        println!("{}", serde_json::to_string_pretty(&out)?);
    }
    Ok(())
}
