//! `lidar-georef info`: what is in captures and logs, recognised by content.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;
use georef::capture_scan::{CaptureScan, scan_capture};
use georef::velodyne_input::InputOptions;
use serde_json::{Value, json};

use crate::input::InputBytes;

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Captures (pcap, pcapng) and logs (MIP, SBP, NovAtel, NMEA, SBET, CSV).
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// UDP destination port of Velodyne data packets.
    #[arg(long, default_value_t = 2368)]
    pub data_port: u16,
    /// UDP destination port of Velodyne position packets.
    #[arg(long, default_value_t = 8308)]
    pub position_port: u16,
    /// Print one JSON object per input (an array for several).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: InfoArgs) -> Result<()> {
    let mut reports = Vec::new();
    for path in &args.inputs {
        let input = InputBytes::open(path)?;
        let bytes = input.bytes();
        let report = describe(bytes, &args).with_context(|| format!("{}", path.display()))?;
        if args.json {
            let mut report = report;
            report["file"] = json!(path);
            reports.push(report);
        } else {
            println!("{}", path.display());
            print_human(&report, 1);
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

fn describe(bytes: &[u8], args: &InfoArgs) -> Result<Value> {
    let options = InputOptions {
        data_port: args.data_port,
        position_port: args.position_port,
    };
    if is_capture(bytes) {
        let scan = scan_capture(bytes, options)?;
        return Ok(capture_json(&scan));
    }
    anyhow::bail!(
        "not a capture or log this tool recognises (first bytes {:02x?})",
        &bytes[..bytes.len().min(8)]
    )
}

fn is_capture(bytes: &[u8]) -> bool {
    matches!(
        bytes.get(..4),
        Some(
            [0xD4, 0xC3, 0xB2, 0xA1]
                | [0xA1, 0xB2, 0xC3, 0xD4]
                | [0x4D, 0x3C, 0xB2, 0xA1]
                | [0xA1, 0xB2, 0x3C, 0x4D]
        ) | Some([0x0A, 0x0D, 0x0D, 0x0A])
    )
}

fn capture_json(scan: &CaptureScan) -> Value {
    let model = scan.model.as_ref().map(|m| {
        json!({
            "name": m.model.name(),
            "decided_by": m.reason,
            "product_byte": format!("{:#04x}", m.product_byte),
            "product_byte_disagrees": m.product_byte_disagrees,
            "packet_period_us": m.packet_period_us,
            "rpm": m.rpm,
        })
    });
    let (start, end) = scan.sensor_span_s.unwrap_or((f64::NAN, f64::NAN));
    let data_rate = if end > start {
        Some((scan.counts.data_payloads as f64 - 1.0) / (end - start))
    } else {
        None
    };
    json!({
        "format": scan.container.name(),
        "kind": "velodyne-capture",
        "model": model,
        "return_modes": scan.return_modes,
        "packets": {
            "data": scan.counts.data_payloads,
            "position": scan.counts.position_payloads,
            "bad_data": scan.bad_data_packets,
            "wrong_size": scan.counts.wrong_size,
            "other_ports": scan.counts.other_ports,
            "bad_frames": scan.counts.bad_frames,
            "frames": scan.counts.frames,
        },
        "data_packets_per_s": data_rate,
        "returns_per_revolution": scan.returns_per_revolution(),
        "sensor_time": {
            "absolute": scan.hour.is_some(),
            "hour_start_unix_s": scan.hour.map(|h| h.first_packet_hour_unix),
            "span_s": scan.sensor_span_s.map(|(a, b)| b - a),
            "first_s_past_hour": scan.sensor_span_s.map(|(a, _)| a),
            "top_of_hour_wraps": scan.counter_wraps,
            "note": if scan.hour.is_some() { "hour from $GPRMC in the position packets" } else { "no valid $GPRMC: times are relative to the hour" },
        },
        "host_time_span_ns": scan.host_span_ns.map(|(a, b)| json!([a, b])),
        "gaps": {
            "count": scan.gaps.len(),
            "missing_packets": scan.missing_packets(),
            "longest_s": scan.gaps.iter().map(|g| g.duration_s).fold(None, |m: Option<f64>, d| Some(m.map_or(d, |m| m.max(d)))),
        },
        "pps": scan.pps,
        "nmea": {"valid": scan.nmea_valid, "invalid": scan.nmea_invalid},
        "container_error": scan.container_error,
    })
}

/// Prints a JSON report as an indented outline.
fn print_human(value: &Value, depth: usize) {
    let pad = "  ".repeat(depth);
    if let Value::Object(map) = value {
        for (key, v) in map {
            match v {
                Value::Null => {}
                Value::Object(inner) if inner.is_empty() => {}
                Value::Object(_) => {
                    println!("{pad}{key}:");
                    print_human(v, depth + 1);
                }
                Value::Number(n) => match n.as_f64() {
                    Some(f) if n.is_f64() => println!("{pad}{key}: {f:.6}"),
                    _ => println!("{pad}{key}: {n}"),
                },
                Value::String(s) => println!("{pad}{key}: {s}"),
                other => println!("{pad}{key}: {other}"),
            }
        }
    }
}
