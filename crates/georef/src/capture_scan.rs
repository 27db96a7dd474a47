//! One fast pass over a Velodyne capture: what `info` reports, and what
//! decoding needs to know before it starts (model, hour, return mode).

use std::collections::BTreeMap;

use ::velodyne::clock::{HourTracker, hour_start_unix};
use ::velodyne::detect::{ModelEvidence, detect_model};
use ::velodyne::packet::{DataPacket, PositionPacket, PpsStatus};
use sensors::nmea::{self, Nmea};

use crate::error::Result;
use crate::velodyne_input::{
    Container, InputCounts, InputWalk, PayloadKind, VelodyneInputOptions, VelodynePayload,
    for_each_payload,
};

/// Data packets used to decide the model.
const DETECTION_PACKETS: usize = 1000;

/// A gap between consecutive data packets.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PacketGap {
    /// Index (among data packets) of the packet after the gap.
    pub packet: u64,
    /// Sensor time between the two packets, seconds.
    pub duration_s: f64,
    /// Packets the gap would have held at the nominal rate.
    pub missing_packets: u64,
}

/// The UTC hour the capture's counters refer to, from $GPRMC.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HourFix {
    /// UNIX seconds of the start of the hour of the first data packet.
    pub first_packet_hour_unix: f64,
    /// Data-packet-counter wraps before the first valid $GPRMC.
    pub wraps_before_fix: u32,
    /// UNIX seconds of the first valid $GPRMC.
    pub fix_unix: f64,
}

/// What a pass over a capture found.
#[derive(Debug, Clone, PartialEq)]
pub struct CaptureScan {
    /// The container.
    pub container: Container,
    /// Payload and frame counts.
    pub counts: InputCounts,
    /// Model evidence from the first data packets (None without data packets).
    pub model: Option<ModelEvidence>,
    /// Data packets by return mode name.
    pub return_modes: BTreeMap<&'static str, u64>,
    /// Data packets with a broken block flag.
    pub bad_data_packets: u64,
    /// Sensor time span of the data packets, seconds (relative to the first
    /// packet's hour, counting wraps).
    pub sensor_span_s: Option<(f64, f64)>,
    /// Host receive time span, ns since the UNIX epoch.
    pub host_span_ns: Option<(i64, i64)>,
    /// Gaps longer than 1.5 nominal packet periods.
    pub gaps: Vec<PacketGap>,
    /// Position packets by PPS status.
    pub pps: BTreeMap<&'static str, u64>,
    /// NMEA sentences in position packets: valid ones, and those with a bad checksum or format.
    pub nmea_valid: u64,
    /// NMEA sentences that failed their checksum or could not be parsed.
    pub nmea_invalid: u64,
    /// The hour from $GPRMC, when there was a valid one.
    pub hour: Option<HourFix>,
    /// Channel records with a return (distance ≠ 0).
    pub returns: u64,
    /// Top-of-hour wraps of the data packet counters.
    pub counter_wraps: u32,
    /// The container's error at the end (e.g. a cut last record), if any.
    pub container_error: Option<String>,
}

impl CaptureScan {
    /// Returns per revolution: returns / (revolutions in the sensor span).
    pub fn returns_per_revolution(&self) -> Option<f64> {
        let rpm = self.model.as_ref()?.rpm?;
        let (a, b) = self.sensor_span_s?;
        let revolutions = (b - a) * rpm / 60.0;
        (revolutions > 0.5).then(|| self.returns as f64 / revolutions)
    }

    /// Lost data packets estimated from the gaps.
    pub fn missing_packets(&self) -> u64 {
        self.gaps.iter().map(|g| g.missing_packets).sum()
    }
}

fn pps_name(p: PpsStatus) -> &'static str {
    match p {
        PpsStatus::Absent => "absent",
        PpsStatus::Synchronizing => "synchronizing",
        PpsStatus::Locked => "locked",
        PpsStatus::Error => "error",
        PpsStatus::Unknown(_) => "unknown",
    }
}

/// What the NMEA sentence of a position packet says about absolute time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum NmeaTime {
    /// A valid $GPRMC with date and time: its UTC instant, UNIX seconds.
    Fix(f64),
    /// Checksum-valid sentences, but no valid dated $GPRMC among them.
    NoFix,
    /// A bad checksum or an unparsable field.
    Invalid,
}

/// Reads the NMEA sentence of a position packet.
pub fn nmea_time(sentence: &[u8]) -> NmeaTime {
    let mut framer = nmea::Framer::new(sentence);
    let mut result = NmeaTime::Invalid;
    for s in &mut framer {
        match nmea::decode(&s) {
            Ok(Some(Nmea::Rmc(r))) if r.valid => match (r.date, r.time_of_day_s) {
                (Some(date), Some(tod)) => {
                    let days = sensors::time::days_from_civil(date.year, date.month, date.day);
                    result = NmeaTime::Fix((days * 86_400) as f64 + tod);
                }
                _ => result = NmeaTime::NoFix,
            },
            Ok(_) => {
                if result == NmeaTime::Invalid {
                    result = NmeaTime::NoFix;
                }
            }
            Err(_) => return NmeaTime::Invalid,
        }
    }
    result
}

/// Scans a capture's bytes.
pub fn scan_capture(bytes: &[u8], options: VelodyneInputOptions) -> Result<CaptureScan> {
    scan_capture_with_progress(bytes, options, &|_| {})
}

/// Scans a capture's bytes, telling `progress` the byte offset reached every
/// few thousand records (so a caller can show a bar or release pages).
pub fn scan_capture_with_progress(
    bytes: &[u8],
    options: VelodyneInputOptions,
    progress: &dyn Fn(u64),
) -> Result<CaptureScan> {
    let mut scanner = CaptureScanner::new();
    let mut records = 0u64;
    let walk = for_each_payload(bytes, options, |payload| {
        records += 1;
        if records.is_multiple_of(4096) {
            progress(payload.offset);
        }
        scanner.push(&payload);
        Ok(())
    })?;
    Ok(scanner.finish(&walk))
}

/// Channels of `packet` with a return (a non-zero distance), counted in
/// one pass of straight loops the compiler vectorises.
fn returns_in(packet: &DataPacket) -> u64 {
    let mut returns = 0u32;
    for block in &packet.blocks {
        for channel in &block.channels {
            returns += u32::from(channel.distance.get() != 0);
        }
    }
    u64::from(returns)
}

/// The scan of a capture built one payload at a time, in stream order: what
/// [`scan_capture`] does over a file, and what a live georeferencer does as
/// the packets arrive, so both decide the model and the hour identically.
#[derive(Debug, Clone)]
pub struct CaptureScanner {
    scan: CaptureScan,
    /// Data packets by return-mode byte (folded into
    /// [`CaptureScan::return_modes`] at the end: a map entry per packet
    /// cost more than the rest of the scan's work on it).
    return_mode_bytes: Box<[u64; 256]>,
    detection: Vec<Vec<u8>>,
    tracker: HourTracker,
    // Host receive times of the data packets of each counter hour (index =
    // wraps so far), and the first valid $GPRMC (fix, counter, host time):
    // the fix is placed in the data's hours at the end, so position
    // packets need not be interleaved with the data in time order.
    hour_host_ns: Vec<Option<(i64, i64)>>,
    first_fix: Option<(f64, u32, Option<i64>)>,
    previous_t: Option<f64>,
    data_index: u64,
    nominal_period_us: Option<f64>,
}

impl Default for CaptureScanner {
    fn default() -> Self {
        Self::new()
    }
}

impl CaptureScanner {
    /// A scanner that has seen nothing.
    pub fn new() -> Self {
        CaptureScanner {
            scan: CaptureScan {
                container: Container::Pcap,
                counts: InputCounts::default(),
                model: None,
                return_modes: BTreeMap::new(),
                bad_data_packets: 0,
                sensor_span_s: None,
                host_span_ns: None,
                gaps: Vec::new(),
                pps: BTreeMap::new(),
                nmea_valid: 0,
                nmea_invalid: 0,
                hour: None,
                returns: 0,
                counter_wraps: 0,
                container_error: None,
            },
            return_mode_bytes: Box::new([0; 256]),
            detection: Vec::new(),
            tracker: HourTracker::new(0.0),
            hour_host_ns: Vec::new(),
            first_fix: None,
            previous_t: None,
            data_index: 0,
            nominal_period_us: None,
        }
    }

    /// Feeds one payload.
    pub fn push(&mut self, payload: &VelodynePayload<'_>) {
        let scan = &mut self.scan;
        if let Some(t) = payload.host_time_ns {
            let span = scan.host_span_ns.get_or_insert((t, t));
            span.0 = span.0.min(t);
            span.1 = span.1.max(t);
        }
        match payload.kind {
            PayloadKind::Data => {
                let Ok(packet) = DataPacket::from_bytes(payload.bytes) else {
                    scan.bad_data_packets += 1;
                    return;
                };
                self.return_mode_bytes[usize::from(packet.return_mode)] += 1;
                scan.returns += returns_in(packet);
                let us = packet.timestamp_us();
                let t = self.tracker.hour_of(us) + f64::from(us) * 1e-6;
                if let Some(host) = payload.host_time_ns {
                    let k = (t / 3600.0).floor().max(0.0) as usize;
                    if self.hour_host_ns.len() <= k {
                        self.hour_host_ns.resize(k + 1, None);
                    }
                    let r = self.hour_host_ns[k].get_or_insert((host, host));
                    r.0 = r.0.min(host);
                    r.1 = r.1.max(host);
                }
                let span = scan.sensor_span_s.get_or_insert((t, t));
                span.0 = span.0.min(t);
                span.1 = span.1.max(t);
                if self.detection.len() < DETECTION_PACKETS {
                    self.detection.push(payload.bytes.to_vec());
                    if self.detection.len() == DETECTION_PACKETS {
                        let views: Vec<&DataPacket> = self
                            .detection
                            .iter()
                            .filter_map(|b| DataPacket::from_bytes(b).ok())
                            .collect();
                        scan.model = detect_model(&views);
                        self.nominal_period_us =
                            scan.model.as_ref().and_then(|m| m.packet_period_us);
                    }
                }
                if let (Some(prev_t), Some(period)) = (self.previous_t, self.nominal_period_us) {
                    let dt_us = (t - prev_t) * 1e6;
                    if dt_us > 1.5 * period {
                        scan.gaps.push(PacketGap {
                            packet: self.data_index,
                            duration_s: dt_us * 1e-6,
                            missing_packets: ((dt_us / period).round() as u64).saturating_sub(1),
                        });
                    }
                }
                self.previous_t = Some(t);
                self.data_index += 1;
            }
            PayloadKind::Position => {
                let Ok(packet) = PositionPacket::from_bytes(payload.bytes) else {
                    return;
                };
                *scan.pps.entry(pps_name(packet.pps())).or_default() += 1;
                let sentence = packet.nmea_sentence();
                if sentence.is_empty() {
                    return;
                }
                match nmea_time(sentence) {
                    NmeaTime::NoFix => scan.nmea_valid += 1,
                    NmeaTime::Fix(fix) => {
                        scan.nmea_valid += 1;
                        if self.first_fix.is_none() {
                            self.first_fix =
                                Some((fix, packet.timestamp_us(), payload.host_time_ns));
                        }
                    }
                    NmeaTime::Invalid => scan.nmea_invalid += 1,
                }
            }
        }
    }

    /// Data packets fed so far that parsed.
    pub fn data_packets(&self) -> u64 {
        self.data_index
    }

    /// The model evidence, once the first data packets that decide it
    /// (1000, or all of a shorter capture at [`finish`](Self::finish)) are
    /// in: it does not change after that.
    pub fn model(&self) -> Option<&ModelEvidence> {
        self.scan.model.as_ref()
    }

    /// The hour the first valid $GPRMC gives, once the data packets seen so
    /// far place it: its counter falls inside their span in one hour (a
    /// capture longer than an hour may later offer another, chosen by host
    /// time at the end). None before that.
    pub fn settled_hour(&self) -> Option<HourFix> {
        let (fix, counter_us, host) = self.first_fix?;
        if !counter_inside(counter_us, self.scan.sensor_span_s) {
            return None;
        }
        Some(place_fix(
            fix,
            counter_us,
            host,
            &self.hour_host_ns,
            self.scan.sensor_span_s,
        ))
    }

    /// Whether a valid $GPRMC has been seen.
    pub fn has_fix(&self) -> bool {
        self.first_fix.is_some()
    }

    /// The scan of everything fed, with the walk's container and counts.
    pub fn finish(mut self, walk: &InputWalk) -> CaptureScan {
        let scan = &mut self.scan;
        for (byte, &packets) in self.return_mode_bytes.iter().enumerate() {
            if packets > 0 {
                *scan
                    .return_modes
                    .entry(::velodyne::ReturnMode::from_byte(byte as u8).name())
                    .or_default() += packets;
            }
        }
        if scan.model.is_none() && !self.detection.is_empty() {
            let views: Vec<&DataPacket> = self
                .detection
                .iter()
                .filter_map(|b| DataPacket::from_bytes(b).ok())
                .collect();
            scan.model = detect_model(&views);
            // Fewer packets than the detection window: they are all in hand, so
            // judge the gaps from them now that the period is known.
            if let Some(period) = scan.model.as_ref().and_then(|m| m.packet_period_us) {
                scan.gaps = gaps_in(&views, period);
            }
        }
        if let Some((fix, counter_us, host)) = self.first_fix {
            scan.hour = Some(place_fix(
                fix,
                counter_us,
                host,
                &self.hour_host_ns,
                scan.sensor_span_s,
            ));
        }
        scan.counter_wraps = self.tracker.wraps();
        scan.container = walk.container;
        scan.counts = walk.counts;
        scan.container_error = walk.container_error.clone();
        self.scan
    }
}

fn place_fix(
    fix: f64,
    counter_us: u32,
    host: Option<i64>,
    hour_host_ns: &[Option<(i64, i64)>],
    span_s: Option<(f64, f64)>,
) -> HourFix {
    let k = fix_hour_index(counter_us, host, hour_host_ns, span_s);
    let hour = hour_start_unix(fix, counter_us);
    HourFix {
        first_packet_hour_unix: hour - 3600.0 * f64::from(k),
        wraps_before_fix: k,
        fix_unix: fix,
    }
}

/// Whether a counter falls inside the data's span in some hour.
fn counter_inside(counter_us: u32, span_s: Option<(f64, f64)>) -> bool {
    let Some((first, last)) = span_s else {
        return false;
    };
    let c = f64::from(counter_us) * 1e-6;
    let hours = ((last / 3600.0).floor().max(0.0) as u32).min(100_000);
    (0..=hours).any(|k| {
        let t = f64::from(k) * 3600.0 + c;
        t >= first && t <= last
    })
}

/// Which counter hour of the data packets (0 = the first packet's) a
/// position packet belongs to: the hour that puts its counter inside the
/// data's span (or nearest to it); when several do (a capture longer than an
/// hour), the one whose data packets were received nearest in host time.
fn fix_hour_index(
    counter_us: u32,
    host_ns: Option<i64>,
    hour_host_ns: &[Option<(i64, i64)>],
    span_s: Option<(f64, f64)>,
) -> u32 {
    let Some((first, last)) = span_s else {
        return 0;
    };
    let c = f64::from(counter_us) * 1e-6;
    let hours = ((last / 3600.0).floor().max(0.0) as u32).min(100_000);
    let outside = |k: u32| {
        let t = f64::from(k) * 3600.0 + c;
        (first - t).max(t - last).max(0.0)
    };
    let inside: Vec<u32> = (0..=hours).filter(|&k| outside(k) == 0.0).collect();
    if inside.len() > 1
        && let Some(h) = host_ns
    {
        let host_distance = |k: u32| {
            hour_host_ns
                .get(k as usize)
                .copied()
                .flatten()
                .map_or(i64::MAX, |(a, b)| {
                    if h < a {
                        a - h
                    } else if h > b {
                        h - b
                    } else {
                        0
                    }
                })
        };
        if let Some(&k) = inside.iter().min_by_key(|&&k| host_distance(k)) {
            return k;
        }
    }
    if let Some(&k) = inside.first() {
        return k;
    }
    (0..=hours)
        .min_by(|&a, &b| outside(a).total_cmp(&outside(b)))
        .unwrap_or(0)
}

fn gaps_in(packets: &[&DataPacket], period_us: f64) -> Vec<PacketGap> {
    let mut tracker = HourTracker::new(0.0);
    let times: Vec<f64> = packets
        .iter()
        .map(|p| {
            let us = p.timestamp_us();
            tracker.hour_of(us) + f64::from(us) * 1e-6
        })
        .collect();
    times
        .windows(2)
        .enumerate()
        .filter_map(|(i, w)| {
            let dt_us = (w[1] - w[0]) * 1e6;
            (dt_us > 1.5 * period_us).then(|| PacketGap {
                packet: i as u64 + 1,
                duration_s: dt_us * 1e-6,
                missing_packets: ((dt_us / period_us).round() as u64).saturating_sub(1),
            })
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::{CaptureScanner, fix_hour_index};
    use crate::velodyne_input::{Container, InputCounts, InputWalk, PayloadKind, VelodynePayload};
    use ::velodyne::encode::{DataPacketBuilder, FiringRecord};
    use ::velodyne::{Model, ReturnMode};

    #[test]
    fn returns_and_return_modes_are_counted_per_packet() {
        // Packets in two modes, each with a known number of non-zero
        // distances (block b, channel c returns when (b + c) % 3 == 0).
        let mut scanner = CaptureScanner::new();
        let mut expected_returns = 0u64;
        for (i, mode) in [
            ReturnMode::Strongest,
            ReturnMode::Dual,
            ReturnMode::Strongest,
        ]
        .into_iter()
        .enumerate()
        {
            let mut builder = DataPacketBuilder::new(Model::Vlp16, mode);
            builder.set_timestamp_us(1_000 + 1_327 * i as u32);
            for block in 0..12 {
                builder.set_block_azimuth(block, (block * 20) as u16);
                for channel in 0..32 {
                    let distance = if (block + channel + i) % 3 == 0 {
                        500
                    } else {
                        0
                    };
                    expected_returns += u64::from(distance != 0);
                    builder.set_record(
                        block,
                        channel,
                        FiringRecord {
                            distance,
                            reflectivity: 7,
                        },
                    );
                }
            }
            let bytes = builder.to_bytes();
            scanner.push(&VelodynePayload {
                kind: PayloadKind::Data,
                bytes: &bytes,
                host_time_ns: None,
                record_index: i as u64,
                offset: 0,
            });
        }
        let scan = scanner.finish(&InputWalk {
            container: Container::Pcap,
            counts: InputCounts::default(),
            container_error: None,
        });
        assert_eq!(scan.returns, expected_returns);
        assert_eq!(scan.return_modes.len(), 2);
        assert_eq!(scan.return_modes["strongest"], 2);
        assert_eq!(scan.return_modes["dual"], 1);
    }

    #[test]
    fn regression_fix_after_the_top_of_hour_wrap_belongs_to_its_own_hour() {
        // Data from 3582 s past the first hour to 42 s past the next; a
        // position packet counting 3583 s is in the first hour, one counting
        // 10 s in the second — wherever the packets sit in the file and
        // whatever their host times say.
        let span = Some((3582.0, 3642.0));
        assert_eq!(fix_hour_index(3_583_000_000, Some(i64::MAX), &[], span), 0);
        assert_eq!(fix_hour_index(10_000_000, None, &[], span), 1);
        // Longer than an hour: the counter fits two hours; host time decides.
        let hosts = [
            Some((0, 3_600_000_000_000)),
            Some((3_600_000_000_001, 7_200_000_000_000)),
        ];
        let long = Some((100.0, 7000.0));
        assert_eq!(
            fix_hour_index(2_000_000_000, Some(5_000_000_000_000), &hosts, long),
            1
        );
        assert_eq!(
            fix_hour_index(2_000_000_000, Some(1_000_000_000_000), &hosts, long),
            0
        );
    }
}
