//! Host-clock synchronisation of whole streams: the glue between the
//! captures and logs and [`crate::clock_sync`].
//!
//! In `host` mode (rig `[time]`), a stream's own sensor clock is mapped to the
//! host receive times recorded with it (pcap timestamps, MCAP `log_time`) by
//! the lower envelope of (receive − sensor) with bounded skew (Olson 2010),
//! after removing the known part of the delay; the host clock (UTC) then
//! gives GPS time by adding the leap seconds. Receive time itself is never
//! used as the measurement time.

use ::velodyne::clock::HourTracker;
use ::velodyne::{DataPacket, Decoder, Model};
use sensors::records::{AttitudeSample, PositionFix, Timestamp};

use crate::clock_sync::{ClockMapping, SyncConfig, SyncReport, estimate};
use crate::error::{Error, Result};
use crate::velodyne_input::{PayloadKind, VelodyneInputOptions, for_each_payload};

/// The synchronisation of one stream, for reports and for re-timing.
#[derive(Debug, Clone, PartialEq)]
pub struct StreamClock {
    /// The stream (`lidar`, `imu`, `gnss`).
    pub stream: &'static str,
    /// The known delay removed before the fit, seconds.
    pub known_delay_s: f64,
    /// The estimate: segments, mappings, residual latencies.
    pub report: SyncReport,
}

impl StreamClock {
    /// The mapping of pair `index` (its segment's, or the primary one).
    pub fn mapping_of(&self, index: usize) -> Option<ClockMapping> {
        self.report
            .segment_of(index)
            .map(|s| s.mapping)
            .or_else(|| self.report.mapping())
    }
}

/// GPS seconds of a host (UTC, UNIX seconds) time.
fn gps_of_host(host_s: f64, leap_seconds: i32) -> f64 {
    sensors::time::gps_from_unix(host_s, leap_seconds)
}

/// The LiDAR's sensor clock against the host: one pair per data packet with
/// a host receive time (sensor time = µs past the hour, unwrapped across the
/// top of the hour, seconds from the first packet's hour). The known delay is
/// the packet's own duration: it leaves after its last firing.
pub fn lidar_clock(
    bytes: &[u8],
    input: VelodyneInputOptions,
    model: Model,
    config: SyncConfig,
) -> Result<StreamClock> {
    let mut tracker = HourTracker::new(0.0);
    let mut pairs = Vec::new();
    let mut dual = None;
    for_each_payload(bytes, input, |p| {
        if p.kind != PayloadKind::Data {
            return Ok(());
        }
        let Ok(packet) = DataPacket::from_bytes(p.bytes) else {
            return Ok(());
        };
        let us = packet.timestamp_us();
        let sensor_s = tracker.hour_of(us) + f64::from(us) * 1e-6;
        dual.get_or_insert(Decoder::is_dual(packet));
        if let Some(host) = p.host_time_ns {
            pairs.push((sensor_s, host as f64 * 1e-9));
        }
        Ok(())
    })?;
    if pairs.is_empty() {
        return Err(Error::NoData(
            "host clock mode: the LiDAR capture carries no host receive times".into(),
        ));
    }
    let known_delay_s = model.timing().packet_period_us(dual.unwrap_or(false)) * 1e-6;
    let report = estimate(
        &pairs,
        &SyncConfig {
            known_delay_s,
            ..config
        },
    )?;
    Ok(StreamClock {
        stream: "lidar",
        known_delay_s,
        report,
    })
}

fn stream_clock(
    stream: &'static str,
    pairs: Vec<(f64, f64)>,
    config: SyncConfig,
) -> Result<StreamClock> {
    if pairs.is_empty() {
        return Err(Error::NoData(format!(
            "host clock mode: the {stream} stream carries no host receive times \
             (record a session with `lidar-georef record`, or use \"gps\" clocks)"
        )));
    }
    let report = estimate(&pairs, &config)?;
    Ok(StreamClock {
        stream,
        known_delay_s: config.known_delay_s,
        report,
    })
}

/// The IMU's clock against the host, from samples with host receive times.
pub fn attitude_clock(samples: &[AttitudeSample], config: SyncConfig) -> Result<StreamClock> {
    let pairs = samples
        .iter()
        .filter_map(|a| a.host_receive_ns.map(|h| (a.time.seconds, h as f64 * 1e-9)))
        .collect();
    stream_clock("imu", pairs, config)
}

/// The GNSS receiver's clock against the host, from fixes with host receive times.
pub fn fix_clock(fixes: &[PositionFix], config: SyncConfig) -> Result<StreamClock> {
    let pairs = fixes
        .iter()
        .filter_map(|f| f.host_receive_ns.map(|h| (f.time.seconds, h as f64 * 1e-9)))
        .collect();
    stream_clock("gnss", pairs, config)
}

/// Re-times attitude samples by their stream's mapping: GPS time of the
/// mapped host time. Samples without a host time keep nothing: they are
/// dropped (their clock is unknown). Returns how many were dropped.
pub fn retime_attitudes(
    samples: &mut Vec<AttitudeSample>,
    clock: &StreamClock,
    leap_seconds: i32,
) -> usize {
    let before = samples.len();
    samples.retain(|a| a.host_receive_ns.is_some());
    for (i, a) in samples.iter_mut().enumerate() {
        if let Some(m) = clock.mapping_of(i) {
            a.time = Timestamp::gps(gps_of_host(m.to_host(a.time.seconds), leap_seconds));
        }
    }
    before - samples.len()
}

/// Re-times position fixes by their stream's mapping (see [`retime_attitudes`]).
pub fn retime_fixes(fixes: &mut Vec<PositionFix>, clock: &StreamClock, leap_seconds: i32) -> usize {
    let before = fixes.len();
    fixes.retain(|f| f.host_receive_ns.is_some());
    for (i, f) in fixes.iter_mut().enumerate() {
        if let Some(m) = clock.mapping_of(i) {
            f.time = Timestamp::gps(gps_of_host(m.to_host(f.time.seconds), leap_seconds));
        }
    }
    before - fixes.len()
}

/// Re-times attitude samples to their host receive times as they are
/// (`time.imu = "receive"`); samples without one are dropped. Returns how
/// many were dropped.
pub fn stamp_attitudes_on_receipt(samples: &mut Vec<AttitudeSample>, leap_seconds: i32) -> usize {
    let before = samples.len();
    samples.retain(|a| a.host_receive_ns.is_some());
    for a in samples.iter_mut() {
        if let Some(h) = a.host_receive_ns {
            a.time = Timestamp::gps(gps_of_host(h as f64 * 1e-9, leap_seconds));
        }
    }
    before - samples.len()
}

/// Re-times position fixes to their host receive times as they are
/// (`time.gnss = "receive"`; see [`stamp_attitudes_on_receipt`]).
pub fn stamp_fixes_on_receipt(fixes: &mut Vec<PositionFix>, leap_seconds: i32) -> usize {
    let before = fixes.len();
    fixes.retain(|f| f.host_receive_ns.is_some());
    for f in fixes.iter_mut() {
        if let Some(h) = f.host_receive_ns {
            f.time = Timestamp::gps(gps_of_host(h as f64 * 1e-9, leap_seconds));
        }
    }
    before - fixes.len()
}

/// The GPS time base of a LiDAR data packet stamped on receipt
/// (`time.lidar = "receive"`): `gps(host receive time) − µs past the hour
/// + offset`, so the packet's first firing is at its receive time.
pub fn received_packet_base(
    host_ns: i64,
    counter_us: u32,
    leap_seconds: i32,
    offset_s: f64,
) -> f64 {
    gps_of_host(host_ns as f64 * 1e-9, leap_seconds) - f64::from(counter_us) * 1e-6 + offset_s
}

/// The GPS time base of each LiDAR data packet under a host-clock mapping:
/// `gps(mapping(sensor_s)) − µs past the hour`, so that the pipeline's
/// `base + µs + firing offset` is the firing's GPS time.
#[derive(Debug, Clone)]
pub struct MappedPacketClock {
    clock: StreamClock,
    leap_seconds: i32,
    offset_s: f64,
    tracker: HourTracker,
    index: usize,
}

impl MappedPacketClock {
    /// A packet clock from the LiDAR's synchronisation, plus a fixed extra
    /// offset (rig `time.lidar_offset_s`).
    pub fn new(clock: StreamClock, leap_seconds: i32, offset_s: f64) -> Self {
        MappedPacketClock {
            clock,
            leap_seconds,
            offset_s,
            tracker: HourTracker::new(0.0),
            index: 0,
        }
    }

    /// The base of the next data packet (in stream order), with its counter.
    pub fn base_for(&mut self, counter_us: u32) -> f64 {
        let us = f64::from(counter_us) * 1e-6;
        let sensor_s = self.tracker.hour_of(counter_us) + us;
        let mapping = self
            .clock
            .mapping_of(self.index)
            .unwrap_or(ClockMapping::IDENTITY);
        self.index += 1;
        gps_of_host(mapping.to_host(sensor_s), self.leap_seconds) - us + self.offset_s
    }
}
