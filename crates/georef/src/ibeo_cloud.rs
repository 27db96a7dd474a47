//! Ibeo LUX inputs to a LAS/LAZ cloud in the sensor frame (`decode`), and
//! their summary (`info`): scans, rate, layers and echoes, errors and
//! warnings (0x2030), vehicle states (0x2805).
//!
//! The cloud goes through the same [`CloudWriter`] as the Velodyne path.
//! Classification from the point flags: clutter (rain, fog) and dirt → 7
//! (noise), ground → 2 (ground); others 1 (processed, unclassified) when the
//! scan ran ground labelling, else 0. Extra bytes `echo`, `echo_width`,
//! `layer`. Return number = echo + 1; number of returns = the highest echo
//! of the same layer at the same angle (consecutive points) + 1. Intensity
//! is the echo pulse width in cm (the LUX reports no reflectivity).

use std::collections::BTreeMap;
use std::path::Path;

use ibeo::{LuxPointBatch, Payload, PointConfig, PointCounts, Scan, data_type, scan_points};

use crate::error::{Error, Result};
use crate::ibeo_input::{
    IbeoContainer, IbeoInputCounts, IbeoInputOptions, MessagePlace, for_each_message,
};
use las_io::extra_bytes::{ECHO, ECHO_WIDTH, LAYER};
use las_io::packer::CloudPoints;
use las_io::writer::{CloudOptions, CloudSummary, CloudWriter, LasTime};

/// ASPRS class for noise (LAS 1.4 class 7, "low point (noise)").
pub const CLASS_NOISE: u8 = 7;
/// ASPRS class for ground.
pub const CLASS_GROUND: u8 = 2;

/// Points per slab handed to the writer.
const SLAB_POINTS: usize = 50_000;

/// NTP seconds at 2000-01-01: a scan start time before it means a sensor
/// that was never synchronised (it counts from power-on, i.e. from 1900).
const NTP_2000_S: u32 = 3_155_673_600;

/// How an Ibeo input is decoded.
#[derive(Debug, Clone, Default)]
pub struct IbeoDecodeOptions {
    /// Where the stream is in a capture.
    pub input: IbeoInputOptions,
    /// Geometry and range limits.
    pub points: PointConfig,
    /// GPS − UTC, seconds; None: from the leap-second table at the data's date.
    pub leap_seconds: Option<i32>,
}

/// Which time the cloud's GPS-time field holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IbeoCloudTime {
    /// The sensor was NTP-synchronised: GPS time (LAS adjusted standard GPS time).
    Gps {
        /// GPS − UTC applied, seconds.
        leap_seconds: i32,
    },
    /// The sensor clock was never set: seconds since its power-on (relative).
    SincePowerOn,
}

/// A message that could not be decoded, skipped and counted.
#[derive(Debug, Clone, PartialEq)]
pub struct BadMessage {
    /// Where it is.
    pub place: MessagePlace,
    /// Why, with byte offsets.
    pub reason: String,
}

/// What `decode` did with an Ibeo input.
#[derive(Debug, Clone, PartialEq)]
pub struct IbeoDecodeSummary {
    /// The container read.
    pub container: IbeoContainer,
    /// Framing and container counts.
    pub input: IbeoInputCounts,
    /// Scans decoded.
    pub scans: u64,
    /// Point counts (appended, zero distance, out of range).
    pub points: PointCounts,
    /// Messages skipped as undecodable (bad scan size, ...).
    pub bad_messages: u64,
    /// The first of them.
    pub first_bad_message: Option<BadMessage>,
    /// The time written.
    pub time: IbeoCloudTime,
    /// First and last point time on the written scale, seconds.
    pub time_span_s: Option<(f64, f64)>,
    /// The cloud written.
    pub cloud: CloudSummary,
}

/// Fills `out` with the LAS columns of `batch` (extra bytes echo, echo_width, layer).
fn to_cloud_points(
    batch: &LuxPointBatch,
    time_offset_s: f64,
    labelled_ground: &[bool],
    out: &mut CloudPoints,
) {
    let n = batch.len();
    // Number of returns: highest echo of the same layer at the same angle
    // among consecutive points.
    let mut returns = vec![1u8; n];
    let mut run = 0;
    while run < n {
        let mut end = run + 1;
        while end < n
            && batch.angle_deg[end] == batch.angle_deg[run]
            && batch.scan_number[end] == batch.scan_number[run]
        {
            end += 1;
        }
        let mut highest = [0u8; 16];
        for i in run..end {
            let l = usize::from(batch.layer[i] & 0x0F);
            highest[l] = highest[l].max(batch.echo[i]);
        }
        for i in run..end {
            returns[i] = highest[usize::from(batch.layer[i] & 0x0F)].saturating_add(1);
        }
        run = end;
    }
    for i in 0..n {
        out.x.push(f64::from(batch.x[i]));
        out.y.push(f64::from(batch.y[i]));
        out.z.push(f64::from(batch.z[i]));
        out.time_s.push(batch.time_s[i] + time_offset_s);
        out.intensity.push(batch.echo_width_cm[i]);
        out.return_number.push(batch.echo[i].saturating_add(1));
        out.number_of_returns.push(returns[i]);
        let f = ibeo::PointFlags(batch.flags[i]);
        let class = if f.clutter() || f.dirt() {
            CLASS_NOISE
        } else if f.ground() {
            CLASS_GROUND
        } else if labelled_ground.get(i).copied().unwrap_or(false) {
            1
        } else {
            0
        };
        out.classification.push(class);
        out.scan_angle_deg.push(batch.angle_deg[i]);
        out.user_data.push(0);
        out.point_source_id.push(0);
        out.extra.push(batch.echo[i]);
        out.extra
            .extend_from_slice(&batch.echo_width_cm[i].to_le_bytes());
        out.extra.push(batch.layer[i]);
    }
}

/// Decodes the scans of an Ibeo input (`bytes`, of `container`) into a
/// cloud at `output` in the sensor frame. Undecodable messages are counted
/// and skipped; an input without a single decodable scan is an error that
/// names the first bad message. Run by [`crate::sensor_cloud::decode`].
pub(crate) fn decode_ibeo_to_cloud(
    bytes: &[u8],
    container: IbeoContainer,
    options: &IbeoDecodeOptions,
    output: &Path,
    progress: &dyn Fn(u64),
) -> Result<IbeoDecodeSummary> {
    // The time scale follows the first scan's clock.
    let mut first_start: Option<ibeo::NtpTime> = None;
    for_each_message(bytes, container, options.input, &|_| {}, |m, _, _| {
        if first_start.is_none()
            && let Ok(s) = m.scan()
        {
            first_start = Some(s.fields().start_time);
        }
    })?;
    let time = match first_start {
        Some(t) if t.seconds() >= NTP_2000_S => IbeoCloudTime::Gps {
            leap_seconds: options
                .leap_seconds
                .unwrap_or_else(|| sensors::time::leap_seconds_at_unix(t.to_unix_seconds() as i64)),
        },
        _ => IbeoCloudTime::SincePowerOn,
    };
    // Offset from the batch's UNIX seconds to the written scale.
    let time_offset_s = match time {
        IbeoCloudTime::Gps { leap_seconds } => sensors::time::gps_from_unix(0.0, leap_seconds),
        IbeoCloudTime::SincePowerOn => ibeo::ntp::NTP_UNIX_OFFSET_S as f64,
    };
    let cloud_options = CloudOptions {
        time: match time {
            IbeoCloudTime::Gps { .. } => LasTime::AdjustedStandardGps,
            IbeoCloudTime::SincePowerOn => LasTime::WeekOrRelative,
        },
        extra: vec![ECHO, ECHO_WIDTH, LAYER],
        system_identifier: "Ibeo LUX".to_owned(),
        ..CloudOptions::default()
    };
    let mut writer = CloudWriter::create(output, cloud_options)?;
    let mut batch = LuxPointBatch::default();
    let mut labelled = Vec::new();
    let mut cloud = CloudPoints::default();
    let mut scans = 0u64;
    let mut points = PointCounts::default();
    let mut bad_messages = 0u64;
    let mut first_bad = None;
    let mut span: Option<(f64, f64)> = None;
    let mut write_error = None;
    let mut flush = |batch: &mut LuxPointBatch,
                     labelled: &mut Vec<bool>,
                     writer: &mut CloudWriter|
     -> Result<()> {
        cloud.clear();
        to_cloud_points(batch, time_offset_s, labelled, &mut cloud);
        for &t in &cloud.time_s {
            let s = span.get_or_insert((t, t));
            s.0 = s.0.min(t);
            s.1 = s.1.max(t);
        }
        batch.clear();
        labelled.clear();
        Ok(writer.write(&cloud)?)
    };
    let input = for_each_message(bytes, container, options.input, progress, |m, place, _| {
        if write_error.is_some() || m.data_type() != data_type::SCAN {
            return;
        }
        match m.scan() {
            Ok(scan) => {
                scans += 1;
                let ground = scan.fields().flags.has(ibeo::ScanFlags::GROUND_LABELLED);
                let c = scan_points(&scan, &options.points, &mut batch);
                labelled.resize(batch.len(), ground);
                points.merge(&c);
                if batch.len() >= SLAB_POINTS
                    && let Err(e) = flush(&mut batch, &mut labelled, &mut writer)
                {
                    write_error = Some(e);
                }
            }
            Err(e) => {
                bad_messages += 1;
                first_bad.get_or_insert(BadMessage {
                    place,
                    reason: e.to_string(),
                });
            }
        }
    })?;
    if let Some(e) = write_error {
        return Err(e);
    }
    if !batch.is_empty() {
        flush(&mut batch, &mut labelled, &mut writer)?;
    }
    if scans == 0 {
        return Err(Error::NoData(match &first_bad {
            Some(b) => format!(
                "no decodable Ibeo scan; the first bad message, at {}: {}",
                b.place, b.reason
            ),
            None => "no Ibeo scan data (0x2202) in the input".to_owned(),
        }));
    }
    let cloud = writer.finish()?;
    Ok(IbeoDecodeSummary {
        container,
        input,
        scans,
        points,
        bad_messages,
        first_bad_message: first_bad,
        time,
        time_span_s: span,
        cloud,
    })
}

/// Errors and warnings of 0x2030 messages, by bit name.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ErrorWarningSummary {
    /// 0x2030 messages.
    pub messages: u64,
    /// Messages naming each error.
    pub errors: BTreeMap<&'static str, u64>,
    /// Messages naming each warning.
    pub warnings: BTreeMap<&'static str, u64>,
}

/// Vehicle states of 0x2805 messages.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct VehicleStateSummary {
    /// 0x2805 messages.
    pub messages: u64,
    /// Lowest and highest longitudinal velocity, m/s.
    pub velocity_range_m_s: Option<(f64, f64)>,
    /// Highest |yaw rate|, rad/s.
    pub max_abs_yaw_rate_rad_s: f64,
    /// States with any error flag set (0x0800 no CAN data, ...).
    pub with_error_flags: u64,
}

/// What `info` reports about an Ibeo input.
#[derive(Debug, Clone, PartialEq)]
pub struct IbeoSummary {
    /// The container read.
    pub container: IbeoContainer,
    /// Framing and container counts.
    pub input: IbeoInputCounts,
    /// Messages by data type name.
    pub data_types: BTreeMap<&'static str, u64>,
    /// Scans decoded.
    pub scans: u64,
    /// Points in those scans.
    pub points: u64,
    /// Points per layer (index = layer).
    pub points_per_layer: Vec<u64>,
    /// Points per echo (index = echo).
    pub points_per_echo: Vec<u64>,
    /// Points per flag: transparent, clutter, ground, dirt.
    pub flagged: [u64; 4],
    /// Scans per mirror side: front, rear.
    pub mirror_sides: [u64; 2],
    /// Scan numbers missing between consecutive scans (wrapping at 2¹⁶).
    pub missing_scans: u64,
    /// Scan rate from the scan start times, Hz.
    pub scan_rate_hz: Option<f64>,
    /// Angle range covered, degrees (left, right).
    pub angle_range_deg: Option<(f64, f64)>,
    /// Sensor time of the first and last scan start, UNIX seconds on the sensor clock.
    pub time_span_s: Option<(f64, f64)>,
    /// Whether the sensor clock looks synchronised (after 2000).
    pub clock_synchronised: bool,
    /// Scanner status bits seen (OR over all scans).
    pub status_bits: u16,
    /// Messages skipped as undecodable.
    pub bad_messages: u64,
    /// The first of them.
    pub first_bad_message: Option<BadMessage>,
    /// 0x2030 errors and warnings.
    pub errors_warnings: ErrorWarningSummary,
    /// 0x2805 vehicle states.
    pub vehicle_states: VehicleStateSummary,
}

fn count_scan(s: &mut IbeoSummary, scan: &Scan<'_>, last: &mut Option<u16>, starts: &mut Vec<f64>) {
    let f = scan.fields();
    s.scans += 1;
    s.points += scan.len() as u64;
    s.status_bits |= f.status.0;
    s.mirror_sides[usize::from(f.flags.mirror_side() == ibeo::MirrorSide::Rear)] += 1;
    if let Some(prev) = *last {
        s.missing_scans += u64::from(f.scan_number.wrapping_sub(prev).wrapping_sub(1));
    }
    *last = Some(f.scan_number);
    starts.push(f.start_time.to_unix_seconds());
    s.clock_synchronised |= f.start_time.seconds() >= NTP_2000_S;
    let tpr = f64::from(f.ticks_per_rotation);
    let (a, b) = (
        f64::from(f.start_angle) * 360.0 / tpr,
        f64::from(f.end_angle) * 360.0 / tpr,
    );
    let r = s.angle_range_deg.get_or_insert((a, b));
    r.0 = r.0.max(a);
    r.1 = r.1.min(b);
    for p in scan.points() {
        let l = usize::from(p.layer);
        if s.points_per_layer.len() <= l {
            s.points_per_layer.resize(l + 1, 0);
        }
        s.points_per_layer[l] += 1;
        let e = usize::from(p.echo);
        if s.points_per_echo.len() <= e {
            s.points_per_echo.resize(e + 1, 0);
        }
        s.points_per_echo[e] += 1;
        for (k, on) in [
            p.flags.transparent(),
            p.flags.clutter(),
            p.flags.ground(),
            p.flags.dirt(),
        ]
        .into_iter()
        .enumerate()
        {
            s.flagged[k] += u64::from(on);
        }
    }
}

/// Summarises an Ibeo input for `info`.
pub fn summarize_ibeo(
    bytes: &[u8],
    container: IbeoContainer,
    options: IbeoInputOptions,
) -> Result<IbeoSummary> {
    let mut s = IbeoSummary {
        container,
        input: IbeoInputCounts::default(),
        data_types: BTreeMap::new(),
        scans: 0,
        points: 0,
        points_per_layer: Vec::new(),
        points_per_echo: Vec::new(),
        flagged: [0; 4],
        mirror_sides: [0; 2],
        missing_scans: 0,
        scan_rate_hz: None,
        angle_range_deg: None,
        time_span_s: None,
        clock_synchronised: false,
        status_bits: 0,
        bad_messages: 0,
        first_bad_message: None,
        errors_warnings: ErrorWarningSummary::default(),
        vehicle_states: VehicleStateSummary::default(),
    };
    let mut last_scan = None;
    let mut starts = Vec::new();
    let input = for_each_message(bytes, container, options, &|_| {}, |m, place, _| {
        *s.data_types
            .entry(data_type::name(m.data_type()))
            .or_default() += 1;
        match m.decode() {
            Ok(Payload::Scan(scan)) => count_scan(&mut s, &scan, &mut last_scan, &mut starts),
            Ok(Payload::ErrorWarning(e)) => {
                let ew = &mut s.errors_warnings;
                ew.messages += 1;
                for name in e.errors() {
                    *ew.errors.entry(name).or_default() += 1;
                }
                for name in e.warnings() {
                    *ew.warnings.entry(name).or_default() += 1;
                }
            }
            Ok(Payload::VehicleState(v)) => {
                let vs = &mut s.vehicle_states;
                vs.messages += 1;
                let speed = v.velocity_m_s();
                let r = vs.velocity_range_m_s.get_or_insert((speed, speed));
                r.0 = r.0.min(speed);
                r.1 = r.1.max(speed);
                vs.max_abs_yaw_rate_rad_s = vs.max_abs_yaw_rate_rad_s.max(v.yaw_rate_rad_s().abs());
                vs.with_error_flags += u64::from(v.error_flags != 0);
            }
            Ok(_) => {}
            Err(e) => {
                s.bad_messages += 1;
                s.first_bad_message.get_or_insert(BadMessage {
                    place,
                    reason: e.to_string(),
                });
            }
        }
    })?;
    s.input = input;
    if let (Some(&a), Some(&b)) = (starts.first(), starts.last()) {
        s.time_span_s = Some((a, b));
        if starts.len() > 1 && b > a {
            s.scan_rate_hz = Some((starts.len() - 1) as f64 / (b - a));
        }
    }
    Ok(s)
}
