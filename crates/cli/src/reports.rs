//! JSON and text pieces shared by several commands' reports.

use georef::navigation::Navigation;
use georef::time_sync::StreamClock;
use serde_json::{Value, json};

/// One stream's synchronisation as JSON.
pub fn clock_json(c: &StreamClock) -> Value {
    let segments: Vec<Value> = c
        .report
        .segments
        .iter()
        .map(|s| {
            json!({
                "first_sample": s.first_index,
                "samples": s.samples,
                "sensor_span_s": [s.sensor_start_s, s.sensor_end_s],
                "offset_s": s.mapping.offset_s,
                "skew_ppm": s.mapping.skew * 1e6,
                "reference_sensor_s": s.mapping.reference_s,
                "residual_latency_s": {
                    "min": s.latency.min_s, "median": s.latency.median_s, "p95": s.latency.p95_s, "max": s.latency.max_s,
                },
            })
        })
        .collect();
    let primary = c.report.primary();
    json!({
        "stream": c.stream,
        "samples": c.report.samples,
        "rejected": c.report.rejected,
        "known_delay_s": c.known_delay_s,
        "offset_s": primary.map(|s| s.mapping.offset_s),
        "skew_ppm": primary.map(|s| s.mapping.skew * 1e6),
        "residual_latency_median_s": primary.map(|s| s.latency.median_s),
        "segments": segments,
    })
}

/// One stream's synchronisation as a summary line.
pub fn clock_line(c: &StreamClock) -> String {
    match c.report.primary() {
        Some(s) => format!(
            "{:<5} host − sensor {:+.6} s, skew {:+.2} ppm, latency beyond the known {:.3} ms: median {:.3} ms, \
             p95 {:.3} ms, max {:.3} ms ({} samples, {} segment{})",
            c.stream,
            s.mapping.offset_s,
            s.mapping.skew * 1e6,
            c.known_delay_s * 1e3,
            s.latency.median_s * 1e3,
            s.latency.p95_s * 1e3,
            s.latency.max_s * 1e3,
            c.report.samples,
            c.report.segments.len(),
            if c.report.segments.len() == 1 {
                ""
            } else {
                "s"
            }
        ),
        None => format!("{:<5} no samples", c.stream),
    }
}

/// The navigation part of a convert report: formats, the track's samples
/// and fixes, untimed measurements.
pub fn navigation_json(nav: &Navigation, track: &georef::trajectory::TrackStats) -> Value {
    json!({
        "formats": nav.formats,
        "attitude_samples": track.attitude_samples,
        "attitude_invalid": track.attitude_invalid,
        "fixes_used": track.fixes_used,
        "fixes_below_required_quality": track.fixes_below_quality,
        "untimed_measurements": nav.untimed,
    })
}

/// The framing counts of an Ibeo input, for the JSON reports of `info`,
/// `decode` and `convert`.
pub fn ibeo_framing_json(input: &georef::ibeo_input::IbeoInputCounts) -> Value {
    let f = &input.framing;
    json!({
        "messages": f.messages,
        "skipped_bytes": f.skipped_bytes,
        "rejected_headers": f.rejected_headers,
        "truncated_tail_bytes": f.truncated_tail_bytes,
        "previous_size_mismatches": f.previous_size_mismatches,
    })
}

/// The TCP reassembly counts of an Ibeo input (pcap), or null.
pub fn ibeo_tcp_json(input: &georef::ibeo_input::IbeoInputCounts) -> Value {
    json!(input.tcp.map(|t| json!({
        "segments": t.segments,
        "streams": t.streams,
        "bytes": t.bytes,
        "retransmitted_segments": t.retransmitted_segments,
        "duplicate_bytes": t.duplicate_bytes,
        "out_of_order_segments": t.out_of_order_segments,
        "gaps": t.gaps,
        "gap_bytes": t.gap_bytes,
    })))
}
