//! `lidar-georef convert` with an Ibeo LUX: rig `lidar.model = "LUX4"`, or
//! an input holding Ibeo messages and no Velodyne packets.

use std::path::Path;
use std::time::Instant;

use anyhow::{Result, bail};
use georef::convert::{ConvertJob, ConvertSummary, LidarInput};
use georef::ibeo_convert::{IbeoConvertOptions, IbeoTimeSource};
use georef::ibeo_input::{IbeoContainer, detect_ibeo};
use georef::navigation::Navigation;
use georef::rig::Rig;
use serde_json::json;

use crate::convert_output::{ConvertSettings, convert_and_filter};
use crate::input::InputBytes;

/// The Ibeo container of the LiDAR input when the rig names a LUX (an
/// error if the input holds no Ibeo message), or when the input is an
/// `.idc` file; `None` otherwise (a Velodyne input, or one to scan first).
pub fn ibeo_container(
    settings: &ConvertSettings,
    rig: &Rig,
    bytes: &[u8],
) -> Result<Option<IbeoContainer>> {
    if rig.lidar.model.is_ibeo() {
        return match detect_ibeo(bytes, settings.ibeo_input) {
            Some(c) => Ok(Some(c)),
            None => bail!(
                "the rig's lidar.model is \"LUX4\", but the LiDAR input holds no Ibeo messages \
                 (an .idc file, TCP port {} in a capture, or an MCAP /lidar/ibeo channel)",
                settings.ibeo_input.tcp_port
            ),
        };
    }
    Ok(
        (sensors::detect::container_magic(bytes) == Some(sensors::detect::Format::IbeoIdc))
            .then_some(IbeoContainer::Idc),
    )
}

/// The Ibeo container of an input in which no Velodyne packet was found.
pub fn detect(settings: &ConvertSettings, bytes: &[u8]) -> Option<IbeoContainer> {
    detect_ibeo(bytes, settings.ibeo_input)
}

/// Runs the Ibeo `convert` and prints its summary (`args`: convert's settings).
pub fn run(
    args: &ConvertSettings,
    rig: &Rig,
    lidar_path: &Path,
    input: &InputBytes,
    container: IbeoContainer,
    navigation: &Navigation,
    started: Instant,
) -> Result<()> {
    let bytes = input.bytes();
    let options = IbeoConvertOptions {
        input: args.ibeo_input,
        orientation: args.orientation,
        position: args.position,
        layer_order: args.ibeo_layer_order,
    };
    convert_and_filter(
        args,
        lidar_path,
        input,
        started,
        |output, progress| {
            let lidar = LidarInput::Ibeo {
                bytes,
                container,
                options,
            };
            ConvertJob::new(lidar, navigation, rig, output)
                .trajectory_out(args.trajectory_out.as_deref())
                .progress(progress)
                .run()
        },
        |summary, elapsed| summary_json(args, lidar_path, navigation, summary, elapsed),
        |summary, elapsed| print_summary(args, summary, navigation, elapsed),
    )
}

fn time_source_name(s: IbeoTimeSource) -> &'static str {
    match s {
        IbeoTimeSource::SensorClock => "sensor-clock",
        IbeoTimeSource::HostClock => "host-clock",
        IbeoTimeSource::ReceiveTime => "receive-time",
    }
}

fn summary_json(
    args: &ConvertSettings,
    lidar: &Path,
    nav: &Navigation,
    s: &ConvertSummary,
    elapsed: f64,
) -> serde_json::Value {
    let Some(i) = s.ibeo() else {
        return json!({});
    };
    json!({
        "lidar": lidar,
        "output": args.output,
        "model": "LUX4",
        "container": i.container.name(),
        "crs": s.crs,
        "origin_llh": [s.origin.lat_deg, s.origin.lon_deg, s.origin.height_m],
        "scans": i.scans,
        "points_in": i.points.points + i.points.zero_distance + i.points.out_of_range,
        "points_out": s.cloud.points,
        "dropped": {
            "zero_distance": i.points.zero_distance,
            "range": i.points.out_of_range,
            "no_pose_outside_trajectory": s.no_pose.outside_trajectory,
            "no_pose_gap": s.no_pose.gap,
            "no_pose_fix": s.no_pose.no_fix,
            "bad_messages": i.bad_messages,
            "scans_without_host_time": i.scans_without_host_time,
        },
        "first_bad_message": i.first_bad_message.as_ref().map(|b| format!("{}: {}", b.place, b.reason)),
        "framing": crate::reports::ibeo_framing_json(&i.input),
        "tcp": crate::reports::ibeo_tcp_json(&i.input),
        "time": {
            "lidar_time_from": time_source_name(i.time_source),
            "host_clock_sync": s.clocks.iter().map(crate::reports::clock_json).collect::<Vec<_>>(),
            "leap_seconds": s.leap_seconds,
            "points_gps_s": s.time_span_s.map(|(a, b)| json!([a, b])),
            "trajectory_gps_s": [s.trajectory_span_s.0, s.trajectory_span_s.1],
        },
        "navigation": crate::reports::navigation_json(nav, &s.track),
        "trajectory_rows": s.trajectory_rows,
        "bounds": {"min": s.cloud.min, "max": s.cloud.max},
        "container_error": i.input.container_error,
        "elapsed_s": elapsed,
        "points_per_s": s.cloud.points as f64 / elapsed.max(1e-9),
    })
}

fn print_summary(args: &ConvertSettings, s: &ConvertSummary, nav: &Navigation, elapsed: f64) {
    let Some(i) = s.ibeo() else {
        return;
    };
    println!("georeferenced → {} ({})", args.output.display(), s.crs);
    println!("  model          Ibeo LUX4 ({})", i.container.name());
    println!(
        "  points         {} in ({} scans), {} out",
        i.points.points, i.scans, s.cloud.points
    );
    println!(
        "  dropped        {} outside the trajectory, {} across gaps, {} without the required fix, {} out of range, {} zero distance, {} bad messages",
        s.no_pose.outside_trajectory,
        s.no_pose.gap,
        s.no_pose.no_fix,
        i.points.out_of_range,
        i.points.zero_distance,
        i.bad_messages
    );
    if let Some(b) = &i.first_bad_message {
        println!("  first bad      {}: {}", b.place, b.reason);
    }
    println!(
        "  trajectory     {} attitude samples, {} fixes ({:?}), GPS {:.3} – {:.3} s",
        s.track.attitude_samples,
        s.track.fixes_used,
        nav.formats,
        s.trajectory_span_s.0,
        s.trajectory_span_s.1
    );
    if let Some((a, b)) = s.time_span_s {
        println!(
            "  lidar time     GPS {a:.6} – {b:.6} s (from the {}, leap seconds {})",
            match i.time_source {
                IbeoTimeSource::SensorClock => "sensor's NTP clock",
                IbeoTimeSource::HostClock => "host clock",
                IbeoTimeSource::ReceiveTime => "receive times",
            },
            s.leap_seconds
        );
    }
    for c in &s.clocks {
        println!("  {}", crate::reports::clock_line(c));
    }
    if let Some(rows) = s.trajectory_rows {
        println!("  trajectory csv {rows} rows");
    }
    if let Some(e) = &i.input.container_error {
        println!("  warning        {e}");
    }
    println!(
        "  rate           {:.1} M points/s ({elapsed:.3} s)",
        s.cloud.points as f64 / elapsed.max(1e-9) / 1e6
    );
}
