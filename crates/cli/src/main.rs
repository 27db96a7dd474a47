//! `lidar-georef`: georeferenced LAS/LAZ point clouds from Velodyne LiDAR,
//! IMU and RTK GNSS logs. This binary only parses arguments, reports
//! progress and prints summaries; the work is done by the libraries.

// Commands: each maps its options to library settings and prints; none
// uses another (`convert_ibeo` is the Ibeo half of `convert`).
mod calibrate;
mod compare;
mod convert;
mod convert_ibeo;
mod decode;
mod files;
mod filter;
mod info;
mod quicklook;
mod record;
mod replay;
mod simulate;
mod sync;

// What the commands share.
mod args;
mod convert_output;
mod endpoints;
mod filtering;
mod input;
mod progress;
mod reports;

use std::process::ExitCode;

use clap::{Parser, Subcommand};

/// Georeferenced point clouds from mobile-mapping sensor logs.
#[derive(Debug, Parser)]
#[command(name = "lidar-georef", version, about, propagate_version = true)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Velodyne packets or Ibeo LUX scans to a LAS/LAZ cloud in the LiDAR frame.
    Decode(decode::DecodeArgs),
    /// What is in captures and logs: model, rates, time span, gaps, counts.
    Info(info::InfoArgs),
    /// The whole georeferencing pipeline: LiDAR + IMU + GNSS → a cloud in a world frame.
    Convert(convert::ConvertArgs),
    /// Estimate and report each stream's clock offset, skew and latency against the host clock.
    Sync(sync::SyncArgs),
    /// Outlier and ghost removal, voxel decimation, range/intensity/time/class filters on a cloud.
    Filter(filter::FilterCommandArgs),
    /// Calibrations from the logs: `calibrate heading` (IMU heading misalignment).
    #[command(subcommand)]
    Calibrate(calibrate::CalibrateCommand),
    /// Synthetic sensor logs with ground truth, for tests and accuracy studies.
    Simulate(simulate::SimulateArgs),
    /// Cloud-to-cloud or cloud-to-scene distances: RMS, percentiles, histogram, coverage.
    Compare(compare::CompareArgs),
    /// Live capture of the LiDAR, IMU and GNSS streams into an MCAP session.
    Record(record::RecordArgs),
    /// Send a recorded session back out over UDP, serial ports or TCP, at 1×, N× or full speed.
    Replay(replay::ReplayArgs),
    /// A top-down PNG of a cloud coloured by height, intensity or a dimension.
    Quicklook(quicklook::QuicklookArgs),
}

fn main() -> ExitCode {
    let cli = match Cli::try_parse() {
        Ok(cli) => cli,
        Err(e) => {
            // Help and version go to stdout with success; usage errors exit 2.
            let _ = e.print();
            return if e.use_stderr() {
                ExitCode::from(2)
            } else {
                ExitCode::SUCCESS
            };
        }
    };
    // `record` and `replay` stop cleanly on SIGINT/SIGTERM themselves;
    // every other command removes its temporary files and exits.
    if !matches!(cli.command, Command::Record(_) | Command::Replay(_))
        && let Err(e) = files::remove_temporaries_on_signals()
    {
        eprintln!("warning: no clean-up on signals: {e:#}");
    }
    let result = match cli.command {
        Command::Decode(args) => decode::run(args),
        Command::Info(args) => info::run(args),
        Command::Convert(args) => convert::run(args),
        Command::Sync(args) => sync::run(args),
        Command::Filter(args) => filter::run(args),
        Command::Calibrate(cmd) => calibrate::run(cmd),
        Command::Simulate(args) => simulate::run(args),
        Command::Compare(args) => compare::run(args),
        Command::Quicklook(args) => quicklook::run(args),
        Command::Record(args) => record::run(args),
        Command::Replay(args) => replay::run(args),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(if files::is_usage_error(&e) { 2 } else { 1 })
        }
    }
}
