//! `lidar-georef info`: what is in captures and logs, recognised by content.
//!
//! Velodyne captures (pcap, pcapng) are scanned by `georef::capture_scan`;
//! IMU and GNSS logs (MIP, SBP, NovAtel, NMEA, SBET, CSV) are summarised by
//! their `sensors` module; MCAP recordings by `sensors::mcap::summarize`.
//! The JSON form of a log always has `format`, `frames`, `bad_frames`,
//! `skipped_bytes` and `messages` (name → count): scripts rely on them.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result, bail};
use clap::Args;
use georef::capture_scan::{CaptureScan, scan_capture};
use georef::ibeo_cloud::{IbeoSummary, summarize_ibeo};
use georef::ibeo_input::{IbeoContainer, IbeoInputOptions, detect_ibeo};
use georef::velodyne_input::VelodyneInputOptions;
use sensors::detect::{Format, detect_with_evidence};
use sensors::mcap::SessionSummary;
use sensors::{LogSummary, TimeBase};
use serde_json::{Map, Value, json};

use crate::input::InputBytes;

/// Gaps listed one by one in a report (all are counted).
const MAX_LISTED_GAPS: usize = 100;

#[derive(Debug, Args)]
pub struct InfoArgs {
    /// Captures (pcap, pcapng, MCAP) and logs (MIP, SBP, NovAtel, NMEA, SBET,
    /// CSV), recognised by content whatever their names.
    #[arg(required = true)]
    pub inputs: Vec<PathBuf>,
    /// UDP destination port of Velodyne data packets.
    #[arg(long, default_value_t = 2368)]
    pub data_port: u16,
    /// UDP destination port of Velodyne position packets.
    #[arg(long, default_value_t = 8308)]
    pub position_port: u16,
    /// TCP port of an Ibeo LUX in a capture.
    #[arg(long, default_value_t = 12002)]
    pub ibeo_port: u16,
    /// Print one JSON object per input (an array for several).
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: InfoArgs) -> Result<()> {
    let mut reports = Vec::new();
    let mut failed = 0usize;
    for path in &args.inputs {
        let report = describe_file(path, &args);
        match report {
            Ok(mut report) => {
                if args.json {
                    report["file"] = json!(path);
                    reports.push(report);
                } else {
                    let mut text = format!("{}\n", path.display());
                    print_human(&mut text, &report);
                    emit(&text)?;
                }
            }
            // One input: its error is the command's error.
            Err(e) if args.inputs.len() == 1 => return Err(e),
            Err(e) => {
                failed += 1;
                eprintln!("error: {e:#}");
                if args.json {
                    reports.push(json!({"file": path, "error": format!("{e:#}")}));
                }
            }
        }
    }
    if args.json {
        let out = if reports.len() == 1 {
            reports.remove(0)
        } else {
            Value::Array(reports)
        };
        emit(&format!("{}\n", serde_json::to_string_pretty(&out)?))?;
    }
    if failed > 0 {
        bail!(
            "{failed} of {} inputs could not be described",
            args.inputs.len()
        );
    }
    Ok(())
}

fn describe_file(path: &Path, args: &InfoArgs) -> Result<Value> {
    let input = InputBytes::open(path)?;
    describe(input.bytes(), args).with_context(|| format!("{}", path.display()))
}

fn describe(bytes: &[u8], args: &InfoArgs) -> Result<Value> {
    let detection = detect_with_evidence(bytes);
    let Some(format) = detection.format else {
        bail!("not a capture or log this tool recognises: {detection}");
    };
    let mut report = match format {
        Format::Pcap | Format::Pcapng => {
            let options = VelodyneInputOptions {
                data_port: args.data_port,
                position_port: args.position_port,
            };
            let scan = scan_capture(bytes, options)?;
            match ibeo_in_capture(bytes, &scan, args)? {
                Some(report) => report,
                None => capture_json(&scan),
            }
        }
        Format::Mcap => {
            let mut report = session_json(&sensors::mcap::summarize(bytes)?);
            let ibeo_options = IbeoInputOptions {
                tcp_port: args.ibeo_port,
            };
            if let Some(IbeoContainer::Mcap) = detect_ibeo(bytes, ibeo_options) {
                report["ibeo"] =
                    ibeo_json(&summarize_ibeo(bytes, IbeoContainer::Mcap, ibeo_options)?);
            }
            report
        }
        Format::Mip => log_json(&sensors::mip::summarize(bytes)),
        Format::Sbp => log_json(&sensors::sbp::summarize(bytes)),
        Format::Novatel => log_json(&sensors::novatel::summarize(bytes)),
        Format::Nmea => log_json(&sensors::nmea::summarize(bytes)),
        Format::Sbet => log_json(&sensors::sbet::summarize(bytes)),
        Format::Csv => log_json(&sensors::csv::summarize(bytes)),
        Format::IbeoIdc => ibeo_json(&summarize_ibeo(
            bytes,
            IbeoContainer::Idc,
            IbeoInputOptions {
                tcp_port: args.ibeo_port,
            },
        )?),
    };
    report["detected_by"] = json!(detection.reason);
    Ok(report)
}

// ------------------------------------------------------------------ captures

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

// ------------------------------------------------------------- Ibeo LUX

/// An Ibeo report for a capture without Velodyne packets but with a LUX TCP stream.
fn ibeo_in_capture(bytes: &[u8], scan: &CaptureScan, args: &InfoArgs) -> Result<Option<Value>> {
    if scan.counts.data_payloads > 0 {
        return Ok(None);
    }
    let options = IbeoInputOptions {
        tcp_port: args.ibeo_port,
    };
    match detect_ibeo(bytes, options) {
        Some(container) => Ok(Some(ibeo_json(&summarize_ibeo(bytes, container, options)?))),
        None => Ok(None),
    }
}

fn ibeo_json(s: &IbeoSummary) -> Value {
    let counts = |m: &std::collections::BTreeMap<&'static str, u64>| {
        Value::Object(m.iter().map(|(k, v)| ((*k).to_owned(), json!(v))).collect())
    };
    json!({
        "format": s.container.name(),
        "kind": "ibeo-lux",
        "model": "Ibeo LUX / SICK LD-MRS (0x2202 scans)",
        "messages": counts(&s.data_types),
        "framing": crate::reports::ibeo_framing_json(&s.input),
        "tcp": crate::reports::ibeo_tcp_json(&s.input),
        "scans": s.scans,
        "missing_scans": s.missing_scans,
        "scan_rate_hz": s.scan_rate_hz,
        "points": s.points,
        "points_per_layer": s.points_per_layer,
        "points_per_echo": s.points_per_echo,
        "layers": s.points_per_layer.iter().filter(|&&n| n > 0).count(),
        "echoes": s.points_per_echo.iter().filter(|&&n| n > 0).count(),
        "flagged_points": {
            "transparent": s.flagged[0],
            "clutter": s.flagged[1],
            "ground": s.flagged[2],
            "dirt": s.flagged[3],
        },
        "mirror_side_scans": {"front": s.mirror_sides[0], "rear": s.mirror_sides[1]},
        "angle_range_deg": s.angle_range_deg.map(|(a, b)| json!([a, b])),
        "scanner_status_bits": format!("{:#06x}", s.status_bits),
        "sensor_time": {
            "synchronised": s.clock_synchronised,
            // UNIX seconds when synchronised, else seconds since power-on.
            "first_scan_s": s.time_span_s.map(|(a, _)| if s.clock_synchronised { a } else { a + ibeo::ntp::NTP_UNIX_OFFSET_S as f64 }),
            "span_s": s.time_span_s.map(|(a, b)| b - a),
            "note": if s.clock_synchronised { "NTP time set on the sensor: UNIX seconds (UTC)" } else { "sensor clock never set: seconds since power-on" },
        },
        "bad_messages": s.bad_messages,
        "first_bad_message": s.first_bad_message.as_ref().map(|b| json!({"at": b.place.to_string(), "reason": b.reason})),
        "errors_warnings_0x2030": {
            "messages": s.errors_warnings.messages,
            "errors": counts(&s.errors_warnings.errors),
            "warnings": counts(&s.errors_warnings.warnings),
        },
        "vehicle_state_0x2805": {
            "messages": s.vehicle_states.messages,
            "velocity_range_m_s": s.vehicle_states.velocity_range_m_s.map(|(a, b)| json!([a, b])),
            "max_abs_yaw_rate_rad_s": s.vehicle_states.max_abs_yaw_rate_rad_s,
            "with_error_flags": s.vehicle_states.with_error_flags,
        },
        "container_error": s.input.container_error,
    })
}

// ---------------------------------------------------------------- device logs

/// The time base name, and a note on how to read the times.
fn time_base_of(summary: &LogSummary) -> (Option<&'static str>, Option<&'static str>) {
    if summary.format == "sbet" {
        // The file holds no GPS week: its times are seconds of the week.
        return (
            summary.time_base.map(|_| "gps-seconds-of-week"),
            Some("SBET times are GPS seconds of the week; the file holds no week number"),
        );
    }
    match summary.time_base {
        Some(TimeBase::Gps) => (Some("gps"), Some("GPS seconds since 1980-01-06T00:00:00")),
        Some(TimeBase::Utc) => (Some("utc"), Some("UTC seconds since the UNIX epoch")),
        Some(TimeBase::Device) => (
            Some("device"),
            Some("the device's own clock, seconds (not GPS time)"),
        ),
        Some(_) => (Some("other"), None),
        None => (None, Some("no message carried a usable time")),
    }
}

/// ISO 8601 UTC of a time, when its base is absolute.
fn iso_utc(base: Option<&str>, seconds: f64) -> Option<String> {
    let unix = match base? {
        "gps" => {
            let approx = sensors::time::unix_from_gps(seconds, 18);
            let leap = sensors::time::leap_seconds_at_unix(approx as i64);
            sensors::time::unix_from_gps(seconds, leap)
        }
        "utc" => seconds,
        _ => return None,
    };
    iso_from_unix(unix)
}

fn iso_from_unix(unix: f64) -> Option<String> {
    if !unix.is_finite() || unix.abs() > 1e11 {
        return None;
    }
    let ms = (unix * 1000.0).round() as i64;
    let days = ms.div_euclid(86_400_000);
    let in_day = ms.rem_euclid(86_400_000);
    let (y, mo, d) = sensors::time::civil_from_days(days);
    let (h, mi, s, frac) = (
        in_day / 3_600_000,
        in_day / 60_000 % 60,
        in_day / 1000 % 60,
        in_day % 1000,
    );
    Some(format!(
        "{y:04}-{mo:02}-{d:02}T{h:02}:{mi:02}:{s:02}.{frac:03}Z"
    ))
}

fn log_json(s: &LogSummary) -> Value {
    let (time_base, time_note) = time_base_of(s);
    let messages: Map<String, Value> = s
        .messages
        .iter()
        .map(|(name, m)| (name.clone(), json!(m.count)))
        .collect();
    let message_stats: Map<String, Value> = s
        .messages
        .iter()
        .map(|(name, m)| {
            (
                name.clone(),
                json!({
                    "count": m.count,
                    "rate_hz": m.rate_hz(),
                    "first_s": m.first_s,
                    "last_s": m.last_s,
                    "span_s": m.first_s.zip(m.last_s).map(|(a, b)| b - a),
                }),
            )
        })
        .collect();
    let fix_quality: Map<String, Value> = s
        .fix_quality
        .iter()
        .map(|(q, n)| (q.name().to_owned(), json!(n)))
        .collect();
    let gaps: Vec<Value> = s
        .gaps
        .iter()
        .take(MAX_LISTED_GAPS)
        .map(|g| json!({"from_s": g.from_s, "to_s": g.to_s, "duration_s": g.to_s - g.from_s}))
        .collect();
    let longest_gap = s.gaps.iter().map(|g| g.to_s - g.from_s).reduce(f64::max);
    json!({
        "format": s.format,
        "kind": "device-log",
        "frames": s.framing.frames,
        "bad_frames": s.framing.bad_checksums,
        "skipped_bytes": s.framing.skipped_bytes,
        "truncated_tail_bytes": s.framing.truncated_tail_bytes,
        "messages": messages,
        "message_stats": message_stats,
        "time_base": time_base,
        "time_note": time_note,
        "time_span_s": s.time_span_s.map(|(a, b)| json!([a, b])),
        "duration_s": s.time_span_s.map(|(a, b)| b - a),
        "time_span_utc": s.time_span_s.and_then(|(a, b)| Some(json!([iso_utc(time_base, a)?, iso_utc(time_base, b)?]))),
        "fix_quality": fix_quality,
        "gap_count": s.gaps.len(),
        "longest_gap_s": longest_gap,
        "gaps": gaps,
    })
}

// ---------------------------------------------------------------- MCAP

fn session_json(s: &SessionSummary) -> Value {
    let topics: Map<String, Value> = s
        .topics
        .iter()
        .map(|(topic, t)| {
            let rate = t.log_time_span_ns.and_then(|(a, b)| {
                (b > a && t.messages > 1).then(|| (t.messages - 1) as f64 / ((b - a) as f64 * 1e-9))
            });
            (
                topic.clone(),
                json!({
                    "stream": t.stream.name(),
                    "message_encoding": t.message_encoding,
                    "schema_name": t.schema_name,
                    "messages": t.messages,
                    "bytes": t.bytes,
                    "rate_hz": rate,
                    "log_time_span_ns": t.log_time_span_ns.map(|(a, b)| json!([a, b])),
                }),
            )
        })
        .collect();
    let messages: Map<String, Value> = s
        .topics
        .iter()
        .map(|(topic, t)| (topic.clone(), json!(t.messages)))
        .collect();
    let r = &s.recovery;
    let span_s = s
        .log_time_span_ns
        .map(|(a, b)| (a as f64 * 1e-9, b as f64 * 1e-9));
    json!({
        "format": "mcap",
        "kind": "session",
        "profile": s.profile,
        "library": s.library,
        "frames": s.total_messages(),
        "bad_frames": r.bad_chunks,
        "skipped_bytes": r.unreadable_bytes,
        "messages": messages,
        "topics": topics,
        "time_base": "utc",
        "time_note": "host receive times (log_time), UTC",
        "log_time_span_ns": s.log_time_span_ns.map(|(a, b)| json!([a, b])),
        "time_span_s": span_s.map(|(a, b)| json!([a, b])),
        "duration_s": span_s.map(|(a, b)| b - a),
        "time_span_utc": span_s.and_then(|(a, b)| Some(json!([iso_from_unix(a)?, iso_from_unix(b)?]))),
        "complete": r.complete,
        "recovered": !r.is_clean(),
        "recovery": {
            "data_end_seen": r.data_end_seen,
            "unreadable_bytes": r.unreadable_bytes,
            "truncated_at": r.truncated_at,
            "bad_chunks": r.bad_chunks,
            "orphan_messages": r.orphan_messages,
            "problem_count": r.problem_count,
            "problems": r.problems.iter().map(|e| e.to_string()).collect::<Vec<_>>(),
        },
        "chunks_by_compression": s.chunks_by_compression,
        "attachments": s.attachments.iter().map(|(n, m)| json!({"name": n, "media_type": m})).collect::<Vec<_>>(),
        "metadata": s.metadata,
        "rig_embedded": s.rig_toml.is_some(),
    })
}

// ---------------------------------------------------------------- text

/// `writeln!` into a `String` (which cannot fail).
macro_rules! wln {
    ($out:expr, $($arg:tt)*) => {{
        use std::fmt::Write as _;
        let _ = writeln!($out, $($arg)*);
    }};
}

/// Writes to stdout; a closed pipe (`info … | head`) is not an error.
fn emit(text: &str) -> Result<()> {
    use std::io::Write as _;
    let mut stdout = std::io::stdout().lock();
    match stdout
        .write_all(text.as_bytes())
        .and_then(|()| stdout.flush())
    {
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
        other => Ok(other?),
    }
}

fn print_human(out: &mut String, report: &Value) {
    match report["kind"].as_str() {
        Some("device-log") => print_log(out, report),
        _ => print_outline(out, report, 1),
    }
}

fn num(v: &Value) -> String {
    match v {
        Value::Number(n) if n.is_f64() => format!("{:.3}", n.as_f64().unwrap_or(f64::NAN)),
        Value::Null => "-".to_owned(),
        other => other.to_string(),
    }
}

/// A device log in a few readable lines.
fn print_log(out: &mut String, r: &Value) {
    wln!(
        out,
        "  format: {} ({})",
        r["format"].as_str().unwrap_or("?"),
        r["detected_by"].as_str().unwrap_or("")
    );
    wln!(
        out,
        "  frames: {} valid, {} bad, {} bytes skipped, {} bytes of a cut final frame",
        r["frames"],
        r["bad_frames"],
        r["skipped_bytes"],
        r["truncated_tail_bytes"]
    );
    let base = r["time_base"].as_str();
    match (&r["time_span_s"], base) {
        (Value::Array(span), Some(base)) if span.len() == 2 => {
            let utc = match &r["time_span_utc"] {
                Value::Array(u) if u.len() == 2 => format!(
                    " = {} … {}",
                    u[0].as_str().unwrap_or(""),
                    u[1].as_str().unwrap_or("")
                ),
                _ => String::new(),
            };
            wln!(
                out,
                "  time ({base}): {} … {} s, {} s long{utc}",
                num(&span[0]),
                num(&span[1]),
                num(&r["duration_s"])
            );
        }
        _ => wln!(out, "  time: none"),
    }
    if let Some(note) = r["time_note"].as_str() {
        wln!(out, "    ({note})");
    }
    if let Value::Object(stats) = &r["message_stats"] {
        wln!(out, "  messages ({}):", stats.len());
        let width = stats.keys().map(|k| k.len()).max().unwrap_or(0);
        for (name, m) in stats {
            let rate = match m["rate_hz"].as_f64() {
                Some(hz) => format!("{hz:9.3} Hz"),
                None => format!("{:>12}", "-"),
            };
            let span = match (m["first_s"].as_f64(), m["last_s"].as_f64()) {
                (Some(a), Some(b)) => format!("  {a:.3} … {b:.3} s"),
                _ => String::new(),
            };
            wln!(
                out,
                "    {name:<width$} {:>8}  {rate}{span}",
                m["count"].as_u64().unwrap_or(0)
            );
        }
    }
    if let Value::Object(fix) = &r["fix_quality"]
        && !fix.is_empty()
    {
        let parts: Vec<String> = fix.iter().map(|(q, n)| format!("{q} {n}")).collect();
        wln!(out, "  fix quality: {}", parts.join(", "));
    }
    let gaps = r["gap_count"].as_u64().unwrap_or(0);
    if gaps == 0 {
        wln!(out, "  gaps: none");
    } else {
        wln!(
            out,
            "  gaps: {gaps} (longest {} s)",
            num(&r["longest_gap_s"])
        );
        if let Value::Array(list) = &r["gaps"] {
            for g in list.iter().take(10) {
                wln!(
                    out,
                    "    {} → {} s ({} s)",
                    num(&g["from_s"]),
                    num(&g["to_s"]),
                    num(&g["duration_s"])
                );
            }
            if gaps > 10 {
                wln!(out, "    … {} more", gaps - 10);
            }
        }
    }
}

/// Prints a JSON report as an indented outline.
fn print_outline(out: &mut String, value: &Value, depth: usize) {
    let pad = "  ".repeat(depth);
    if let Value::Object(map) = value {
        for (key, v) in map {
            match v {
                Value::Null => {}
                Value::Object(inner) if inner.is_empty() => {}
                Value::Object(_) => {
                    wln!(out, "{pad}{key}:");
                    print_outline(out, v, depth + 1);
                }
                Value::Number(n) => match n.as_f64() {
                    Some(f) if n.is_f64() => wln!(out, "{pad}{key}: {f:.6}"),
                    _ => wln!(out, "{pad}{key}: {n}"),
                },
                Value::String(s) => wln!(out, "{pad}{key}: {s}"),
                other => wln!(out, "{pad}{key}: {other}"),
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn iso_dates_of_known_instants() {
        assert_eq!(
            iso_from_unix(1_483_228_800.0).as_deref(),
            Some("2017-01-01T00:00:00.000Z")
        );
        // GPS week 1930 TOW 18 s is 2017-01-01T00:00:00 UTC (18 leap seconds).
        assert_eq!(
            iso_utc(Some("gps"), 1930.0 * 604_800.0 + 18.0).as_deref(),
            Some("2017-01-01T00:00:00.000Z")
        );
        assert_eq!(iso_utc(Some("device"), 5.0), None);
        assert_eq!(iso_from_unix(f64::NAN), None);
    }
}
