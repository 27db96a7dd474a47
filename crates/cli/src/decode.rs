//! `lidar-georef decode`: Velodyne packets or Ibeo LUX scans to a cloud in
//! the LiDAR frame.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result};
use clap::{Args, ValueEnum};
use georef::capture_scan::scan_capture_with_progress;
use georef::ibeo_cloud::{IbeoCloudTime, IbeoDecodeOptions, IbeoDecodeSummary};
use georef::ibeo_input::{IbeoContainer, IbeoInputOptions, detect_ibeo};
use georef::sensor_cloud::{
    CloudTime, DecodeInput, DecodeJob, DecodeSummary, VelodyneDecodeOptions, VelodyneDecodeSummary,
};
use georef::velodyne_input::VelodyneInputOptions;
use serde_json::json;
use velodyne::{Calibration, DecoderConfig, Model, ReturnSelection};

use crate::args::LayerOrderArg;
use crate::input::InputBytes;
use crate::progress::bytes_bar;

/// Which returns to keep.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum ReturnArg {
    /// The strongest return of each firing.
    Strongest,
    /// The last return of each firing.
    Last,
    /// Every distinct return.
    Both,
}

#[derive(Debug, Args)]
pub struct DecodeArgs {
    /// Capture with Velodyne packets (pcap, pcapng, MCAP) or Ibeo LUX scans
    /// (.idc, pcap/pcapng of the TCP stream, MCAP `/lidar/ibeo`); recognised by content.
    pub input: PathBuf,
    /// Output cloud, .las or .laz.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Sensor model (VLP-16, Puck-LITE, Puck-Hi-Res, HDL-32E, VLP-32C); default: detected.
    #[arg(long)]
    pub model: Option<String>,
    /// Calibration file (ROS YAML or Velodyne db.xml) instead of the built-in one.
    #[arg(long)]
    pub calibration: Option<PathBuf>,
    /// Drop returns nearer than this, metres.
    #[arg(long, default_value_t = 0.0)]
    pub min_range: f64,
    /// Drop returns farther than this, metres.
    #[arg(long, default_value_t = f64::INFINITY)]
    pub max_range: f64,
    /// Returns to keep in dual-return captures.
    #[arg(long = "return", value_enum, default_value_t = ReturnArg::Both)]
    pub returns: ReturnArg,
    /// UDP destination port of data packets.
    #[arg(long, default_value_t = 2368)]
    pub data_port: u16,
    /// UDP destination port of position packets.
    #[arg(long, default_value_t = 8308)]
    pub position_port: u16,
    /// TCP port of an Ibeo LUX in a capture.
    #[arg(long, default_value_t = 12002)]
    pub ibeo_port: u16,
    /// Ibeo layer numbering: which layer is the lowest beam.
    #[arg(long, value_enum, default_value_t = LayerOrderArg::Layer0Lowest)]
    pub ibeo_layer_order: LayerOrderArg,
    /// GPS − UTC in seconds (default: from the leap-second table at the capture's date).
    #[arg(long)]
    pub leap_seconds: Option<i32>,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: DecodeArgs) -> Result<()> {
    let started = Instant::now();
    if !(args.min_range >= 0.0 && args.max_range > args.min_range) {
        return Err(crate::files::usage(
            "--min-range must be ≥ 0 and below --max-range",
        ));
    }
    if let Some(leap) = args.leap_seconds
        && let Err(message) = georef::rig::check_leap_seconds(leap)
    {
        return Err(crate::files::usage(format!(
            "--leap-seconds {leap}: {message}"
        )));
    }
    crate::files::FileRoles::new()
        .input(&args.input)
        .input_opt(args.calibration.as_ref())
        .output(&args.output)
        .check()?;
    crate::files::require_cloud_extension(&args.output)?;
    let _partial =
        crate::files::Temporary::register_if_absent(las_io::writer::partial_path(&args.output));
    let input = InputBytes::open(&args.input)?;
    let bytes = input.bytes();
    let ibeo_options = IbeoInputOptions {
        tcp_port: args.ibeo_port,
    };
    if sensors::detect::container_magic(bytes) == Some(sensors::detect::Format::IbeoIdc) {
        return run_ibeo(&args, &input, IbeoContainer::Idc, started);
    }
    let input_options = VelodyneInputOptions {
        data_port: args.data_port,
        position_port: args.position_port,
    };
    let scan = scan_capture_with_progress(bytes, input_options, &|done| {
        input.release_before(done.saturating_sub(16 << 20))
    })
    .with_context(|| format!("{}", args.input.display()))?;
    // No Velodyne packets: an Ibeo LUX stream in the capture or session?
    if scan.model.is_none()
        && args.model.is_none()
        && let Some(container) = detect_ibeo(bytes, ibeo_options)
    {
        return run_ibeo(&args, &input, container, started);
    }
    let model = args
        .model
        .as_deref()
        .map(Model::from_name)
        .transpose()
        .map_err(|e| crate::files::usage(format!("--model: {e}")))?;
    let calibration = match &args.calibration {
        Some(path) => {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            Some(
                Calibration::from_file_text(&text)
                    .with_context(|| format!("{}", path.display()))?,
            )
        }
        None => None,
    };
    let options = VelodyneDecodeOptions {
        input: input_options,
        model,
        calibration,
        decoder: DecoderConfig {
            min_range_m: args.min_range,
            max_range_m: args.max_range,
            returns: match args.returns {
                ReturnArg::Strongest => ReturnSelection::Strongest,
                ReturnArg::Last => ReturnSelection::Last,
                ReturnArg::Both => ReturnSelection::Both,
            },
            ..DecoderConfig::default()
        },
        leap_seconds: args.leap_seconds,
        hour_start_unix: None,
    };
    let quiet = args.quiet || args.json;
    if let Some(e) = &scan.model
        && e.product_byte_disagrees
        && model.is_none()
        && !args.json
    {
        eprintln!("warning: {}", e.reason);
    }
    if let Some(err) = &scan.container_error {
        eprintln!(
            "warning: {}: {err}; decoding what came before",
            args.input.display()
        );
    }
    let bar = bytes_bar(bytes.len() as u64, quiet, "decode");
    // The scan touched every page; decoding reads them again in order.
    input.release_before(u64::MAX);
    let progress = |done| {
        bar.set_position(done);
        // Keep 16 MiB behind the reading point (decoding context).
        input.release_before(done.saturating_sub(16 << 20));
    };
    let job = DecodeInput::Velodyne {
        bytes,
        scan: &scan,
        options,
    };
    let summary = match DecodeJob::new(job, &args.output).progress(&progress).run() {
        Ok(DecodeSummary::Velodyne(s)) => Ok(s),
        Ok(DecodeSummary::Ibeo(_)) => Err(georef::Error::NoData("not a Velodyne decode".into())),
        Err(e) => Err(e),
    }
    .with_context(|| {
        format!(
            "decoding {} into {}",
            args.input.display(),
            args.output.display()
        )
    })?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&summary_json(&args, &scan, &summary, elapsed))?
        );
    } else {
        print_summary(&args, &scan, &summary, elapsed);
    }
    Ok(())
}

fn time_json(t: &CloudTime) -> serde_json::Value {
    match t {
        CloudTime::Gps {
            hour_start_unix,
            leap_seconds,
        } => {
            json!({"kind": "gps", "hour_start_unix_s": hour_start_unix, "leap_seconds": leap_seconds})
        }
        CloudTime::PastTheHour => json!({"kind": "seconds-past-the-hour"}),
    }
}

fn summary_json(
    args: &DecodeArgs,
    scan: &georef::capture_scan::CaptureScan,
    s: &VelodyneDecodeSummary,
    elapsed: f64,
) -> serde_json::Value {
    json!({
        "input": args.input,
        "output": args.output,
        "container": scan.container.name(),
        "model": s.model.name(),
        "model_reason": s.model_reason,
        "packets": s.counts.packets,
        "points_in": s.counts.points + s.counts.out_of_range + s.counts.unselected,
        "points_out": s.cloud.points,
        "dropped": {
            "zero_distance": s.counts.zero_distance,
            "out_of_range": s.counts.out_of_range,
            "unselected_return": s.counts.unselected,
            "bad_packets": s.bad_packets,
        },
        "merged_duplicate_returns": s.counts.merged_duplicates,
        "packets_with_azimuth_gap": s.counts.packets_with_azimuth_gap,
        "first_bad_packet": s.first_bad_packet.as_ref().map(|(r, o, why)| json!({"record": r, "offset": o, "reason": why})),
        "skipped": {
            "wrong_size_payloads": scan.counts.wrong_size,
            "other_ports": scan.counts.other_ports,
            "bad_frames": scan.counts.bad_frames,
        },
        "container_error": scan.container_error,
        "time": time_json(&s.time),
        "time_span_s": s.time_span_s.map(|(a, b)| json!([a, b])),
        "bounds": {"min": s.cloud.min, "max": s.cloud.max},
        "elapsed_s": elapsed,
        "points_per_s": s.cloud.points as f64 / elapsed.max(1e-9),
    })
}

fn print_summary(
    args: &DecodeArgs,
    scan: &georef::capture_scan::CaptureScan,
    s: &VelodyneDecodeSummary,
    elapsed: f64,
) {
    println!(
        "decoded {} → {}",
        args.input.display(),
        args.output.display()
    );
    println!("  model          {} ({})", s.model, s.model_reason);
    println!(
        "  packets        {} data, {} position ({})",
        s.counts.packets,
        scan.counts.position_payloads,
        scan.container.name()
    );
    println!("  points out     {}", s.cloud.points);
    println!(
        "  dropped        {} zero distance, {} out of range, {} unselected returns, {} bad packets",
        s.counts.zero_distance, s.counts.out_of_range, s.counts.unselected, s.bad_packets
    );
    if s.counts.merged_duplicates > 0 {
        println!(
            "  dual returns   {} identical pairs kept once",
            s.counts.merged_duplicates
        );
    }
    if let Some((record, offset, why)) = &s.first_bad_packet {
        println!("  first bad      record {record} (byte {offset}): {why}");
    }
    match (s.time, s.time_span_s) {
        (CloudTime::Gps { leap_seconds, .. }, Some((a, b))) => {
            println!(
                "  time           GPS {a:.6} – {b:.6} s ({:.3} s; leap seconds {leap_seconds})",
                b - a
            )
        }
        (CloudTime::PastTheHour, Some((a, b))) => {
            println!(
                "  time           {a:.6} – {b:.6} s past the hour ({:.3} s; no $GPRMC: relative)",
                b - a
            )
        }
        _ => {}
    }
    if s.cloud.points > 0 {
        println!(
            "  bounds         x {:.3}…{:.3}  y {:.3}…{:.3}  z {:.3}…{:.3} m",
            s.cloud.min[0],
            s.cloud.max[0],
            s.cloud.min[1],
            s.cloud.max[1],
            s.cloud.min[2],
            s.cloud.max[2]
        );
    }
    println!(
        "  rate           {:.1} M points/s ({elapsed:.3} s)",
        s.cloud.points as f64 / elapsed.max(1e-9) / 1e6
    );
}

/// `decode` of an Ibeo LUX input.
fn run_ibeo(
    args: &DecodeArgs,
    input: &InputBytes,
    container: IbeoContainer,
    started: Instant,
) -> Result<()> {
    let bytes = input.bytes();
    let options = IbeoDecodeOptions {
        input: IbeoInputOptions {
            tcp_port: args.ibeo_port,
        },
        points: ibeo::PointConfig {
            layer_order: args.ibeo_layer_order.into(),
            min_range_m: args.min_range,
            max_range_m: args.max_range,
        },
        leap_seconds: args.leap_seconds,
    };
    let quiet = args.quiet || args.json;
    let bar = bytes_bar(bytes.len() as u64, quiet, "decode");
    let progress = |done| bar.set_position(done);
    let job = DecodeInput::Ibeo {
        bytes,
        container,
        options,
    };
    let summary = match DecodeJob::new(job, &args.output).progress(&progress).run() {
        Ok(DecodeSummary::Ibeo(s)) => Ok(s),
        Ok(DecodeSummary::Velodyne(_)) => Err(georef::Error::NoData("not an Ibeo decode".into())),
        Err(e) => Err(e),
    }
    .with_context(|| {
        format!(
            "decoding {} into {}",
            args.input.display(),
            args.output.display()
        )
    })?;
    bar.finish_and_clear();
    let elapsed = started.elapsed().as_secs_f64();
    if let Some(bad) = &summary.first_bad_message
        && !args.json
    {
        eprintln!(
            "warning: {}: {} undecodable message(s) skipped; the first, at {}: {}",
            args.input.display(),
            summary.bad_messages,
            bad.place,
            bad.reason
        );
    }
    if args.json {
        println!(
            "{}",
            serde_json::to_string_pretty(&ibeo_summary_json(args, &summary, elapsed))?
        );
    } else {
        print_ibeo_summary(args, &summary, elapsed);
    }
    Ok(())
}

fn ibeo_summary_json(args: &DecodeArgs, s: &IbeoDecodeSummary, elapsed: f64) -> serde_json::Value {
    json!({
        "input": args.input,
        "output": args.output,
        "container": s.container.name(),
        "model": "Ibeo LUX",
        "scans": s.scans,
        "points_in": s.points.points + s.points.zero_distance + s.points.out_of_range,
        "points_out": s.cloud.points,
        "dropped": {
            "zero_distance": s.points.zero_distance,
            "out_of_range": s.points.out_of_range,
            "bad_messages": s.bad_messages,
        },
        "first_bad_message": s.first_bad_message.as_ref().map(|b| json!({"at": b.place.to_string(), "reason": b.reason})),
        "framing": crate::reports::ibeo_framing_json(&s.input),
        "tcp": crate::reports::ibeo_tcp_json(&s.input),
        "container_error": s.input.container_error,
        "time": match s.time {
            IbeoCloudTime::Gps { leap_seconds } => json!({"kind": "gps", "leap_seconds": leap_seconds}),
            IbeoCloudTime::SincePowerOn => json!({"kind": "sensor-seconds-since-power-on"}),
        },
        "time_span_s": s.time_span_s.map(|(a, b)| json!([a, b])),
        "bounds": {"min": s.cloud.min, "max": s.cloud.max},
        "elapsed_s": elapsed,
        "points_per_s": s.cloud.points as f64 / elapsed.max(1e-9),
    })
}

fn print_ibeo_summary(args: &DecodeArgs, s: &IbeoDecodeSummary, elapsed: f64) {
    println!(
        "decoded {} → {}",
        args.input.display(),
        args.output.display()
    );
    println!("  model          Ibeo LUX ({})", s.container.name());
    println!(
        "  scans          {} ({} messages framed, {} skipped bytes, {} truncated tail bytes)",
        s.scans,
        s.input.framing.messages,
        s.input.framing.skipped_bytes,
        s.input.framing.truncated_tail_bytes
    );
    if let Some(t) = s.input.tcp {
        println!(
            "  tcp            {} segments, {} streams, {} retransmitted, {} gaps ({} bytes missing)",
            t.segments, t.streams, t.retransmitted_segments, t.gaps, t.gap_bytes
        );
    }
    println!("  points out     {}", s.cloud.points);
    println!(
        "  dropped        {} zero distance, {} out of range, {} bad messages",
        s.points.zero_distance, s.points.out_of_range, s.bad_messages
    );
    if let Some((a, b)) = s.time_span_s {
        match s.time {
            IbeoCloudTime::Gps { leap_seconds } => println!(
                "  time           GPS {a:.6} – {b:.6} s ({:.3} s; leap seconds {leap_seconds})",
                b - a
            ),
            IbeoCloudTime::SincePowerOn => println!(
                "  time           {a:.6} – {b:.6} s since sensor power-on ({:.3} s; clock never set: relative)",
                b - a
            ),
        }
    }
    if s.cloud.points > 0 {
        println!(
            "  bounds         x {:.3}…{:.3}  y {:.3}…{:.3}  z {:.3}…{:.3} m",
            s.cloud.min[0],
            s.cloud.max[0],
            s.cloud.min[1],
            s.cloud.max[1],
            s.cloud.min[2],
            s.cloud.max[2]
        );
    }
    println!(
        "  rate           {:.1} M points/s ({elapsed:.3} s)",
        s.cloud.points as f64 / elapsed.max(1e-9) / 1e6
    );
}
