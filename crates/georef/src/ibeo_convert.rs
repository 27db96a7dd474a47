//! `convert` for an Ibeo LUX (rig `lidar.model = "LUX4"`): the scans of an
//! `.idc` file, a pcap/pcapng capture of TCP port 12002 or an MCAP session's
//! `/lidar/ibeo` channel, georeferenced by the same chain as the Velodyne
//! path ([`GeorefStage`], [`PoseTrack`], [`CloudWriter`]).
//!
//! Each scan's sensor-frame points ([`ibeo::scan_points`]: x forward, y left,
//! z up, metres, per-point time interpolated over the mirror's sweep) become
//! one [`vlp16::PointBatch`] with times on the pipeline's GPS scale, and go
//! through [`GeorefStage::process`] — boresight, lever arm, the pose at each
//! point's time, the output CRS — with no copy of that math here.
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

use std::path::Path;

use ibeo::{LuxPointBatch, PointConfig, PointCounts, data_type, scan_points};
use nalgebra::Vector3;
use rayon::prelude::*;
use vlp16::PointBatch;

use crate::clock_sync::{ClockMapping, SyncConfig, estimate};
use crate::convert::{
    DROP_FIX, DROP_GAP, DROP_OUTSIDE, GeorefChain, GeorefStage, OutputFrame, enu_origin,
    write_trajectory_csv,
};
use crate::error::{Error, Result};
use crate::geodesy::{Geodetic, LocalTangentPlane};
use crate::ibeo_cloud::{BadMessage, CLASS_GROUND, CLASS_NOISE};
use crate::ibeo_input::{IbeoContainer, IbeoInputCounts, IbeoInputOptions, for_each_message};
use crate::navigation::Navigation;
use crate::pipeline::{ExtraLayout, PointStage, StageDrops};
use crate::rig::{ClockSource, Rig};
use crate::time_sync::StreamClock;
use crate::trajectory::{OrientationInterp, PoseTrack, PositionInterp, TrackConfig, TrackStats};
use las_io::extra_bytes::{ECHO, ECHO_WIDTH, LAYER};
use las_io::packer::{FORMAT6_RECORD_LEN, PackedSlab, PointFields, RecordPacker};
use las_io::writer::{CloudOptions, CloudSummary, CloudWriter, LasTime};

/// Scans gathered before they are georeferenced in parallel.
pub const CHUNK_SCANS: usize = 64;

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

/// What an Ibeo `convert` did.
#[derive(Debug, Clone, PartialEq)]
pub struct IbeoConvertSummary {
    /// The container read.
    pub container: IbeoContainer,
    /// Framing and container counts.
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
    /// Points without a pose: outside the trajectory.
    pub no_pose_outside: u64,
    /// Points without a pose: across a gap longer than `max_gap_s`.
    pub no_pose_gap: u64,
    /// Points without a pose: no fix of the required quality.
    pub no_pose_fix: u64,
    /// How the LiDAR times were made GPS times.
    pub time_source: IbeoTimeSource,
    /// GPS − UTC applied, seconds.
    pub leap_seconds: i32,
    /// First and last point time, GPS seconds.
    pub time_span_s: Option<(f64, f64)>,
    /// Trajectory span, GPS seconds.
    pub trajectory_span_s: (f64, f64),
    /// What went into the trajectory.
    pub track: TrackStats,
    /// The ENU origin.
    pub origin: Geodetic,
    /// The output CRS name.
    pub crs: String,
    /// The cloud written.
    pub cloud: CloudSummary,
    /// Trajectory rows written, when asked.
    pub trajectory_rows: Option<usize>,
    /// The streams synchronised to the host clock (`host` mode), LiDAR first.
    pub clocks: Vec<StreamClock>,
}

/// The LUX clock against the host: one pair per scan with a receive time,
/// (scan end time, receive time), UNIX seconds. Nothing is known of the
/// delay after the last measurement: it is all estimated.
///
/// ```
/// use georef::ibeo_convert::ibeo_clock;
/// use georef::ibeo_input::{IbeoContainer, IbeoInputOptions};
/// let idc = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
///     "/../../../shared/data/ibeo/ldmrs_scan_2202_139pts.idc")).unwrap();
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

/// How one scan's sensor times (UNIX seconds on the sensor clock) become
/// GPS seconds.
#[derive(Debug, Clone, Copy)]
enum ScanTime {
    /// `gps = sensor + shift_s`.
    Shift(f64),
    /// `gps = gps_from_unix(mapping.to_host(sensor)) + offset`.
    Mapped(ClockMapping),
}

/// One scan ready to georeference.
struct PendingScan {
    points: LuxPointBatch,
    time: ScanTime,
}

/// The LUX cloud's per-point attributes, packed after the shared chain has
/// placed the point: the chain packs each point with the convert layout
/// and its index in the scan in the `ring` field (a scan holds at most
/// 65535 points), and the record is re-packed with the LUX's fields.
struct LuxRepacker {
    /// Packs what the shared chain produces (ring = point index, range).
    chain: RecordPacker,
    /// Packs the cloud's records.
    cloud: RecordPacker,
    scale: [f64; 3],
    offset: [f64; 3],
}

impl LuxRepacker {
    fn repack(
        &self,
        scan: &LuxPointBatch,
        times: &[f64],
        chained: &PackedSlab,
        out: &mut PackedSlab,
    ) {
        let len = self.chain.record_len();
        self.cloud.reserve(out, chained.len());
        for r in chained.bytes().chunks_exact(len) {
            let int = |k: usize| i32::from_le_bytes([r[k], r[k + 1], r[k + 2], r[k + 3]]);
            let i = usize::from(u16::from_le_bytes([
                r[FORMAT6_RECORD_LEN],
                r[FORMAT6_RECORD_LEN + 1],
            ]));
            if i >= scan.len() {
                continue;
            }
            let xyz = [0, 1, 2].map(|a| f64::from(int(4 * a)) * self.scale[a] + self.offset[a]);
            let flags = ibeo::PointFlags(scan.flags[i]);
            let classification = if flags.clutter() || flags.dirt() {
                CLASS_NOISE
            } else if flags.ground() {
                CLASS_GROUND
            } else {
                0
            };
            let echo = scan.echo[i];
            let width = scan.echo_width_cm[i];
            let fields = PointFields {
                time_s: times[i],
                intensity: width,
                return_number: echo.saturating_add(1),
                number_of_returns: returns_of(scan, i),
                classification,
                scan_angle_deg: scan.angle_deg[i],
                user_data: scan.layer[i],
                point_source_id: 0,
            };
            let w = width.to_le_bytes();
            self.cloud
                .push(out, xyz, &fields, &[echo, w[0], w[1], scan.layer[i]]);
        }
    }
}

/// Number of returns of point `i`: the highest echo + 1 among the points of
/// its layer at its angle (neighbours in the scan).
fn returns_of(scan: &LuxPointBatch, i: usize) -> u8 {
    let (a, l) = (scan.angle_deg[i], scan.layer[i]);
    let mut highest = scan.echo[i];
    for j in (i.saturating_sub(6)..(i + 7).min(scan.len())).filter(|&j| j != i) {
        if scan.angle_deg[j] == a && scan.layer[j] == l {
            highest = highest.max(scan.echo[j]);
        }
    }
    highest.saturating_add(1)
}

/// Georeferences one scan: its points as a [`PointBatch`] through the shared
/// chain, then re-packed with the LUX's attributes.
fn georeference_scan(
    scan: &PendingScan,
    stage: &GeorefStage,
    repacker: &LuxRepacker,
    leap: i32,
    offset_s: f64,
) -> (PackedSlab, StageDrops, Option<(f64, f64)>) {
    let p = &scan.points;
    let n = p.len().min(usize::from(u16::MAX) + 1);
    let mut batch = PointBatch::with_capacity(n);
    let mut times = Vec::with_capacity(n);
    for i in 0..n {
        let t = match scan.time {
            ScanTime::Shift(s) => p.time_s[i] + s,
            ScanTime::Mapped(m) => {
                sensors::time::gps_from_unix(m.to_host(p.time_s[i]), leap) + offset_s
            }
        };
        times.push(t);
        batch.x.push(p.x[i]);
        batch.y.push(p.y[i]);
        batch.z.push(p.z[i]);
        batch.time_s.push(t);
        batch.intensity.push(p.echo_width_cm[i].min(255) as u8);
        batch.ring.push(i as u16);
        batch.azimuth_deg.push(p.angle_deg[i]);
        batch.range_m.push(p.range_m[i]);
        batch.return_number.push(p.echo[i].saturating_add(1));
        batch.number_of_returns.push(1);
    }
    let mut drops = [0; 4];
    let mut chained = repacker.chain.slab(n);
    stage.process(&batch, &repacker.chain, &mut chained, &mut drops);
    let mut out = repacker.cloud.slab(chained.len());
    repacker.repack(p, &times, &chained, &mut out);
    let span = times
        .iter()
        .fold(None, |acc: Option<(f64, f64)>, &t| match acc {
            None => Some((t, t)),
            Some((a, b)) => Some((a.min(t), b.max(t))),
        });
    (out, drops, span)
}

/// Runs `convert` on an Ibeo input (`bytes`, of `container`): georeferences
/// its scans with the navigation streams into `output`, and writes the
/// trajectory CSV when asked. `progress` is told the byte offset reached.
#[allow(clippy::too_many_arguments)]
pub fn convert_ibeo(
    bytes: &[u8],
    container: IbeoContainer,
    navigation: &Navigation,
    rig: &Rig,
    options: &IbeoConvertOptions,
    output: &Path,
    trajectory_out: Option<&Path>,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<IbeoConvertSummary> {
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
        extra: vec![ECHO, ECHO_WIDTH, LAYER],
        system_identifier: "Ibeo LUX4".to_owned(),
        ..CloudOptions::default()
    };
    let chain_options = CloudOptions {
        extra: ExtraLayout::RingRange.dimensions(),
        ..cloud_options.clone()
    };
    let repacker = LuxRepacker {
        chain: RecordPacker::new(&chain_options),
        cloud: RecordPacker::new(&cloud_options),
        scale: cloud_options.scale,
        offset: cloud_options.offset,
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

    let mut writer = CloudWriter::create(output, cloud_options)?;
    let mut pending: Vec<PendingScan> = Vec::with_capacity(CHUNK_SCANS);
    let mut scans = 0u64;
    let mut scan_index = 0usize;
    let mut points = PointCounts::default();
    let mut bad_messages = 0u64;
    let mut first_bad = None;
    let mut without_host = 0u64;
    let mut drops: StageDrops = [0; 4];
    let mut span: Option<(f64, f64)> = None;
    let mut failure: Option<Error> = None;
    let flush = |pending: &mut Vec<PendingScan>,
                 writer: &mut CloudWriter,
                 drops: &mut StageDrops,
                 span: &mut Option<(f64, f64)>|
     -> Result<()> {
        let results: Vec<_> = pending
            .par_iter()
            .map(|s| georeference_scan(s, &stage, &repacker, leap, offset_s))
            .collect();
        pending.clear();
        for (slab, d, s) in results {
            for (total, x) in drops.iter_mut().zip(d) {
                *total += x;
            }
            if let Some((a, b)) = s {
                let t = span.get_or_insert((a, b));
                t.0 = t.0.min(a);
                t.1 = t.1.max(b);
            }
            writer.write_packed(&slab)?;
        }
        Ok(())
    };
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
                    (Some(mapping), Some(_)) => ScanTime::Mapped(mapping),
                    _ => {
                        without_host += 1;
                        return;
                    }
                },
                (None, ClockSource::Receive) => match host {
                    Some(h) => {
                        let end = scan.fields().end_time.to_unix_seconds();
                        ScanTime::Shift(
                            sensors::time::gps_from_unix(h as f64 * 1e-9 - end, leap) + offset_s,
                        )
                    }
                    None => {
                        without_host += 1;
                        return;
                    }
                },
                _ => ScanTime::Shift(sensors::time::gps_from_unix(0.0, leap) + offset_s),
            };
            let mut batch = LuxPointBatch::default();
            let c = scan_points(&scan, &point_config, &mut batch);
            points.merge(&c);
            pending.push(PendingScan {
                points: batch,
                time,
            });
            if pending.len() >= CHUNK_SCANS {
                if let Err(e) = flush(&mut pending, &mut writer, &mut drops, &mut span) {
                    failure = Some(e);
                }
                progress(last_offset);
            }
        },
    )?;
    if let Some(e) = failure {
        return Err(e);
    }
    flush(&mut pending, &mut writer, &mut drops, &mut span)?;
    progress(bytes.len() as u64);
    if scans == 0 {
        return Err(Error::NoData(match &first_bad {
            Some(b) => format!(
                "no decodable Ibeo scan; the first bad message, at {}: {}",
                b.place, b.reason
            ),
            None => "no Ibeo scan data (0x2202) in the LiDAR input".to_owned(),
        }));
    }
    let cloud = writer.finish()?;
    if let Some(c) = lidar_clock {
        clocks.insert(0, c);
    }
    let trajectory_rows = match trajectory_out {
        Some(path) => Some(write_trajectory_csv(&track, &frame, path)?),
        None => None,
    };
    Ok(IbeoConvertSummary {
        container,
        input,
        scans,
        points,
        bad_messages,
        first_bad_message: first_bad,
        scans_without_host_time: without_host,
        no_pose_outside: drops[DROP_OUTSIDE],
        no_pose_gap: drops[DROP_GAP],
        no_pose_fix: drops[DROP_FIX],
        time_source,
        leap_seconds: leap,
        time_span_s: span,
        trajectory_span_s: (track.start_s(), track.end_s()),
        track: *track.stats(),
        origin,
        crs: frame.name(),
        cloud,
        trajectory_rows,
        clocks,
    })
}
