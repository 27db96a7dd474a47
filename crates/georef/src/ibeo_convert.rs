//! `convert` for an Ibeo LUX (rig `lidar.model = "LUX4"`): the scans of an
//! `.idc` file, a pcap/pcapng capture of TCP port 12002 or an MCAP session's
//! `/lidar/ibeo` channel, georeferenced by the same chain as the Velodyne
//! path ([`GeorefStage`], [`PoseTrack`]) on the same streaming engine
//! ([`crate::ibeo::ScanPipeline`]).
//!
//! Each scan's sensor-frame points ([`ibeo::scan_points`]: x forward, y left,
//! z up, metres, per-point time interpolated over the mirror's sweep) are a
//! [`LuxPointBatch`] whose times the pipeline puts on the GPS scale, and go
//! through [`GeorefStage::process`] — boresight, lever arm, the pose at each
//! point's time, the output CRS — with no copy of that math here; the
//! LUX's fields are packed straight into the records
//! ([`crate::ibeo`]).
//!
//! Time: the LUX stamps NTP times (UNIX epoch, UTC, on its own clock).
//! - `time.lidar = "gps"`: the sensor clock is synchronised to UTC; GPS time
//!   = NTP time + `leap_seconds` (+ `lidar_offset_s`).
//! - `"host"`: the sensor clock is mapped to the host receive times (pcap
//!   timestamps, MCAP `log_time`) by [`crate::clock_sync`] (lower envelope
//!   with bounded skew), one pair per scan: (scan end time, receive time) —
//!   a scan message leaves the sensor after its last measurement.
//! - `"receive"` (for comparison only): each scan shifted so that its end
//!   time is its receive time.
//!
//! The cloud: LAS 1.4 point format 6, adjusted standard GPS time, extra
//! bytes `echo`, `echo_width`, `layer`; intensity = echo pulse width (cm),
//! return number = echo + 1, user data = layer, scan angle = horizontal
//! angle (degrees, positive to the left), classification from the point
//! flags as `decode` writes it ([`crate::ibeo_cloud`]).

use ibeo::{LuxPointBatch, PointConfig, PointCounts, data_type, scan_points};
use nalgebra::Vector3;

use crate::clock_sync::{SyncConfig, estimate};
use crate::convert::{
    ConvertJob, ConvertSummary, GeorefChain, GeorefStage, OutputFrame, SensorCounts, enu_origin,
    write_trajectory_csv,
};
use crate::error::{Error, Result};
use crate::geodesy::LocalTangentPlane;
use crate::ibeo::{ScanClock, ScanPipeline, TASK_SCANS};
use crate::ibeo_cloud::BadMessage;
use crate::ibeo_input::{IbeoContainer, IbeoInputCounts, IbeoInputOptions, for_each_message};
use crate::points::{PointFrame, SensorPoints};
use crate::rig::ClockSource;
use crate::time_sync::StreamClock;
use crate::trajectory::{OrientationInterp, PoseTrack, PositionInterp, TrackConfig};
use las_io::writer::{CloudOptions, LasTime};

/// How an Ibeo `convert` runs, beyond the rig file.
#[derive(Debug, Clone, Copy, Default)]
pub struct IbeoConvertOptions {
    /// Where the stream is in a capture.
    pub input: IbeoInputOptions,
    /// Orientation interpolation.
    pub orientation: OrientationInterp,
    /// Position interpolation.
    pub position: PositionInterp,
    /// Layer numbering (elevation sign).
    pub layer_order: ibeo::LayerOrder,
}

/// How the LUX's NTP times became GPS times.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IbeoTimeSource {
    /// The sensor clock, synchronised to UTC, plus the leap seconds.
    SensorClock,
    /// The sensor clock mapped to the host receive times.
    HostClock,
    /// Each scan at its receive time (for comparison only).
    ReceiveTime,
}

/// What `convert` did with Ibeo scans, beyond what every sensor reports.
#[derive(Debug, Clone, PartialEq)]
pub struct IbeoConvertCounts {
    /// The container read.
    pub container: IbeoContainer,
    /// Framing and container counts (and damage at the end, if any).
    pub input: IbeoInputCounts,
    /// Scans decoded.
    pub scans: u64,
    /// Sensor-frame point counts (decoded, zero distance, out of range).
    pub points: PointCounts,
    /// Messages skipped as undecodable.
    pub bad_messages: u64,
    /// The first of them.
    pub first_bad_message: Option<BadMessage>,
    /// Scans skipped in `host` mode: no host receive time to map them with.
    pub scans_without_host_time: u64,
    /// How the LiDAR times were made GPS times.
    pub time_source: IbeoTimeSource,
}

/// The LUX clock against the host: one pair per scan with a receive time,
/// (scan end time, receive time), UNIX seconds. Nothing is known of the
/// delay after the last measurement: it is all estimated.
///
/// ```
/// use georef::ibeo_convert::ibeo_clock;
/// use georef::ibeo_input::{IbeoContainer, IbeoInputOptions};
/// let idc = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
///     "/../../tests/fixtures/ibeo/ldmrs_scan_2202_139pts.idc")).unwrap();
/// // An .idc file carries no host receive times: nothing to synchronise to.
/// let err = ibeo_clock(&idc, IbeoContainer::Idc, IbeoInputOptions::default(),
///     georef::clock_sync::SyncConfig::default()).unwrap_err();
/// assert!(err.to_string().contains("no host receive times"), "{err}");
/// ```
pub fn ibeo_clock(
    bytes: &[u8],
    container: IbeoContainer,
    options: IbeoInputOptions,
    config: SyncConfig,
) -> Result<StreamClock> {
    let mut pairs = Vec::new();
    for_each_message(bytes, container, options, &|_| {}, |m, _, host| {
        if m.data_type() != data_type::SCAN {
            return;
        }
        if let (Ok(scan), Some(host)) = (m.scan(), host) {
            pairs.push((scan.fields().end_time.to_unix_seconds(), host as f64 * 1e-9));
        }
    })?;
    if pairs.is_empty() {
        return Err(Error::NoData(
            "time.lidar = \"host\": the Ibeo input carries no host receive times \
             (an .idc file has none; use a pcap or an MCAP session)"
                .into(),
        ));
    }
    let report = estimate(&pairs, &config)?;
    Ok(StreamClock {
        stream: "lidar",
        known_delay_s: config.known_delay_s,
        report,
    })
}

/// `convert` of an Ibeo input (`bytes`, of `container`): georeferences its
/// scans with the job's navigation into its output, and writes the
/// trajectory CSV when asked. The job's progress is told the byte offset
/// reached.
pub(crate) fn convert_ibeo(
    bytes: &[u8],
    container: IbeoContainer,
    options: &IbeoConvertOptions,
    job: &ConvertJob<'_>,
) -> Result<ConvertSummary> {
    let (navigation, rig, output) = (job.navigation(), job.rig(), job.output());
    let (trajectory_out, progress) = (job.trajectory_path(), job.progress_fn());
    let leap = rig.time.leap_seconds;
    let offset_s = rig.time.lidar_offset_s;
    let crate::convert::TimedNavigation {
        attitudes,
        positions,
        mut clocks,
    } = crate::convert::timed_navigation(rig, navigation)?;
    let origin = enu_origin(rig, navigation)?;
    let mut config = TrackConfig::from_rig(rig, origin)?;
    config.position_interp = options.position;
    let track = std::sync::Arc::new(PoseTrack::new(&config, &attitudes, &positions)?);
    // Freed before the points stream (see `convert`).
    drop((attitudes, positions));

    let lidar_clock = match rig.time.lidar {
        ClockSource::Host => Some(ibeo_clock(
            bytes,
            container,
            options.input,
            SyncConfig::default(),
        )?),
        _ => None,
    };
    let time_source = match rig.time.lidar {
        ClockSource::Gps => IbeoTimeSource::SensorClock,
        ClockSource::Host => IbeoTimeSource::HostClock,
        ClockSource::Receive => IbeoTimeSource::ReceiveTime,
    };

    let frame = OutputFrame::new(rig.output.crs, LocalTangentPlane::new(origin))?;
    let cloud_options = CloudOptions {
        offset: frame.las_offset()?,
        time: LasTime::AdjustedStandardGps,
        wkt: Some(frame.wkt()),
        extra: LuxPointBatch::extra_dimensions(PointFrame::World),
        system_identifier: "Ibeo LUX4".to_owned(),
        ..CloudOptions::default()
    };
    let stage = GeorefStage {
        track: std::sync::Arc::clone(&track),
        chain: GeorefChain {
            mount: rig.lidar.mount_rotation(),
            lever_arm_m: Vector3::from(rig.lidar.lever_arm_m),
            frame: frame.clone(),
            orientation: options.orientation,
            point_source_id: 0,
        },
    };
    let point_config = PointConfig {
        layer_order: options.layer_order,
        min_range_m: rig.lidar.min_range_m,
        max_range_m: rig.lidar.max_range_m,
    };

    let mut pipeline = ScanPipeline::new(stage, cloud_options, output)?;
    let mut scans = 0u64;
    let mut scan_index = 0usize;
    let mut points = PointCounts::default();
    let mut bad_messages = 0u64;
    let mut first_bad = None;
    let mut without_host = 0u64;
    let mut failure: Option<Error> = None;
    let mut last_offset = 0u64;
    let input = for_each_message(
        bytes,
        container,
        options.input,
        &|o| progress(o),
        |m, place, host| {
            if failure.is_some() || m.data_type() != data_type::SCAN {
                return;
            }
            if let crate::ibeo_input::MessagePlace::File(o) = place {
                last_offset = o;
            }
            let scan = match m.scan() {
                Ok(s) => s,
                Err(e) => {
                    bad_messages += 1;
                    first_bad.get_or_insert(BadMessage {
                        place,
                        reason: e.to_string(),
                    });
                    return;
                }
            };
            scans += 1;
            let index = scan_index;
            scan_index += 1;
            let time = match (&lidar_clock, rig.time.lidar) {
                (Some(clock), _) => match (clock.mapping_of(index), host) {
                    (Some(mapping), Some(_)) => ScanClock::Mapped {
                        mapping,
                        leap_seconds: leap,
                        offset_s,
                    },
                    _ => {
                        without_host += 1;
                        return;
                    }
                },
                (None, ClockSource::Receive) => match host {
                    Some(h) => {
                        let end = scan.fields().end_time.to_unix_seconds();
                        ScanClock::Shift(
                            sensors::time::gps_from_unix(h as f64 * 1e-9 - end, leap) + offset_s,
                        )
                    }
                    None => {
                        without_host += 1;
                        return;
                    }
                },
                _ => ScanClock::Shift(sensors::time::gps_from_unix(0.0, leap) + offset_s),
            };
            let mut batch = LuxPointBatch::default();
            let c = scan_points(&scan, &point_config, &mut batch);
            points.merge(&c);
            if let Err(e) = pipeline.push(batch, time) {
                failure = Some(e);
            }
            if scans.is_multiple_of(TASK_SCANS as u64) {
                progress(last_offset);
            }
        },
    );
    let input = match (input, failure) {
        (Err(e), _) | (Ok(_), Some(e)) => return Err(pipeline.fail(e)),
        (Ok(input), None) => input,
    };
    if scans == 0 {
        return Err(Error::NoData(match &first_bad {
            Some(b) => format!(
                "no decodable Ibeo scan; the first bad message, at {}: {}",
                b.place, b.reason
            ),
            None => "no Ibeo scan data (0x2202) in the LiDAR input".to_owned(),
        }));
    }
    let run = pipeline.finish()?;
    progress(bytes.len() as u64);
    if let Some(c) = lidar_clock {
        clocks.insert(0, c);
    }
    let trajectory_rows = match trajectory_out {
        Some(path) => Some(write_trajectory_csv(&track, &frame, path)?),
        None => None,
    };
    Ok(ConvertSummary {
        sensor: SensorCounts::Ibeo(IbeoConvertCounts {
            container,
            input,
            scans,
            points,
            bad_messages,
            first_bad_message: first_bad,
            scans_without_host_time: without_host,
            time_source,
        }),
        no_pose: run.stage_drops,
        leap_seconds: leap,
        time_span_s: run.time_span_s,
        trajectory_span_s: (track.start_s(), track.end_s()),
        track: *track.stats(),
        origin,
        crs: frame.name(),
        cloud: run.cloud,
        trajectory_rows,
        clocks,
    })
}
