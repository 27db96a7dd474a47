//! Loading the IMU and GNSS streams: from files of any supported format
//! (recognised by content, or named in the rig) or from the channels of an
//! MCAP session, into time-sorted [`AttitudeSample`]s and [`PositionFix`]es.

use std::collections::BTreeMap;

use sensors::detect::Format;
use sensors::mcap::{SessionReader, SessionStream};
use sensors::mip::{DESC_SET_FILTER, MipFramer, MipPacket, MipRecords};
use sensors::records::{AttitudeSample, PositionFix, TimeBase};
use sensors::sbp::{SbpFrame, SbpFramer, SbpNavMessage, SbpRecords};
use sensors::stats::FramingStats;

use crate::error::{Error, Result};

/// Attitude and position measurements of one or more logs.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Navigation {
    /// Attitude samples, sorted by time, duplicates removed.
    pub attitudes: Vec<AttitudeSample>,
    /// Position fixes, sorted by time (an epoch may appear as both an
    /// absolute position and a baseline).
    pub positions: Vec<PositionFix>,
    /// Formats read, by role (`imu`, `gnss`).
    pub formats: BTreeMap<&'static str, &'static str>,
    /// Framing counts per format read.
    pub framing: BTreeMap<&'static str, FramingStats>,
    /// Measurements dropped because they carried no GPS time.
    pub untimed: u64,
}

/// Reads the attitudes and positions of one log.
///
/// `format` forces a format (from the rig); otherwise it is recognised by
/// content. `sbet_week` is the GPS week of an SBET file (SBET counts seconds
/// of the week only). Only GPS-timed measurements are kept; the others are
/// counted in [`Navigation::untimed`].
pub fn read_log(
    bytes: &[u8],
    format: Option<Format>,
    sbet_week: Option<u32>,
) -> Result<Navigation> {
    let format = match format.or_else(|| sensors::detect::detect(bytes)) {
        Some(f) => f,
        None => {
            return Err(Error::Sensors(sensors::Error::UnknownFormat {
                reason: "not an IMU or GNSS log this tool recognises (MIP, SBP, NovAtel, NMEA, SBET, CSV)".into(),
            }));
        }
    };
    let mut nav = Navigation::default();
    let name = format.name();
    match format {
        Format::Mip => {
            let mut framer = MipFramer::new(bytes);
            let mut records = MipRecords::new();
            let mut by_set = MipAttitudes::default();
            for packet in &mut framer {
                let out = records.decode_packet(&packet, None);
                by_set.push(&packet, out.attitude);
                if let Some(p) = out.position {
                    nav.positions.push(p);
                }
            }
            nav.attitudes = by_set.preferred();
            nav.framing.insert(name, framer.stats());
        }
        Format::Sbp => {
            let mut framer = SbpFramer::new(bytes);
            let mut records = SbpRecords::new();
            let positions = &mut nav.positions;
            for frame in &mut framer {
                if let Ok(Some(message)) = SbpNavMessage::decode(&frame) {
                    records.push(&message, None, &mut |fix| positions.push(fix));
                }
            }
            records.finish(&mut |fix| positions.push(fix));
            nav.framing.insert(name, framer.stats());
        }
        Format::Novatel => {
            let n = sensors::novatel::read_navigation(bytes)?;
            nav.positions = n.positions;
            nav.attitudes = n.attitudes;
            nav.framing.insert(name, n.framing);
        }
        Format::Nmea => {
            let n = sensors::nmea::read_navigation(bytes)?;
            nav.positions = n.positions;
            nav.framing.insert(name, n.framing);
        }
        Format::Sbet => {
            let week = sbet_week.ok_or_else(|| {
                Error::NoData(
                    "an SBET file counts seconds of the GPS week: the GPS week must be given"
                        .into(),
                )
            })?;
            let n = sensors::sbet::read_navigation(bytes, week);
            nav.positions = n.positions;
            nav.attitudes = n.attitudes;
            nav.framing.insert(name, n.framing);
        }
        Format::Csv => {
            let n = sensors::csv::read_navigation(bytes)?;
            nav.positions = n.positions;
            nav.attitudes = n.attitudes;
        }
        other => {
            return Err(Error::NoData(format!(
                "a {} file holds no IMU or GNSS log (give it as --lidar or --session)",
                other.name()
            )));
        }
    }
    nav.finish();
    if !nav.attitudes.is_empty() {
        nav.formats.insert("imu", name);
    }
    if !nav.positions.is_empty() {
        nav.formats.insert("gnss", name);
    }
    Ok(nav)
}

/// Reads the IMU and GNSS channels of an MCAP session (DESIGN §6 raw
/// channels, with host receive times; ROS 2 `sensor_msgs` Imu/NavSatFix).
pub fn read_session(bytes: &[u8]) -> Result<Navigation> {
    let mut reader = SessionReader::new(bytes)?;
    let mut nav = Navigation::default();
    let mut mip = MipRecords::new();
    let mut mip_attitudes = MipAttitudes::default();
    let mut sbp = SbpRecords::new();
    let mut sbp_positions = Vec::new();
    let mut novatel = Vec::new();
    let mut nmea = Vec::new();
    while let Some(message) = reader.next_message() {
        let host = i64::try_from(message.log_time_ns).ok();
        match &message.channel.stream {
            SessionStream::Mip => {
                if let Ok(packet) = MipPacket::parse(message.data, message.file_offset) {
                    let out = mip.decode_packet(&packet, host);
                    mip_attitudes.push(&packet, out.attitude);
                    if let Some(p) = out.position {
                        nav.positions.push(p);
                    }
                    nav.formats.insert("imu", "mip");
                }
            }
            SessionStream::Sbp => {
                if let Ok(frame) = SbpFrame::parse(message.data, message.file_offset)
                    && let Ok(Some(m)) = SbpNavMessage::decode(&frame)
                {
                    sbp.push(&m, host, &mut |fix| sbp_positions.push(fix));
                    nav.formats.insert("gnss", "sbp");
                }
            }
            SessionStream::Novatel => novatel.extend_from_slice(message.data),
            SessionStream::Nmea => nmea.extend_from_slice(message.data),
            SessionStream::Ros2Imu => {
                if let Ok(imu) = sensors::ros2::Ros2Imu::decode(message.data) {
                    nav.attitudes.push(imu.to_attitude_sample(host));
                    nav.formats.insert("imu", "ros2");
                }
            }
            SessionStream::Ros2NavSatFix => {
                if let Ok(fix) = sensors::ros2::Ros2NavSatFix::decode(message.data) {
                    nav.positions
                        .push(fix.to_position_fix(host, sensors::ros2::DEFAULT_GBAS_QUALITY));
                    nav.formats.insert("gnss", "ros2");
                }
            }
            _ => {}
        }
    }
    sbp.finish(&mut |fix| sbp_positions.push(fix));
    nav.positions.extend(sbp_positions);
    nav.attitudes.extend(mip_attitudes.preferred());
    if !novatel.is_empty() {
        let n = sensors::novatel::read_navigation(&novatel)?;
        nav.positions.extend(n.positions);
        nav.attitudes.extend(n.attitudes);
        nav.formats.insert("gnss", "novatel");
    }
    if !nmea.is_empty() {
        let n = sensors::nmea::read_navigation(&nmea)?;
        nav.positions.extend(n.positions);
        nav.formats.insert("gnss", "nmea");
    }
    nav.finish();
    Ok(nav)
}

impl Navigation {
    /// Adds another log's measurements.
    pub fn merge(&mut self, other: Navigation) {
        self.attitudes.extend(other.attitudes);
        self.positions.extend(other.positions);
        self.formats.extend(other.formats);
        self.framing.extend(other.framing);
        self.untimed += other.untimed;
        self.finish();
    }

    /// Keeps GPS-timed measurements, sorted by time, without duplicates.
    fn finish(&mut self) {
        let before = self.attitudes.len() + self.positions.len();
        self.attitudes
            .retain(|a| a.time.base == TimeBase::Gps && a.time.seconds.is_finite());
        self.positions
            .retain(|p| p.time.base == TimeBase::Gps && p.time.seconds.is_finite());
        self.untimed += (before - self.attitudes.len() - self.positions.len()) as u64;
        self.attitudes
            .sort_by(|a, b| a.time.seconds.total_cmp(&b.time.seconds));
        self.attitudes
            .dedup_by(|a, b| a.time.seconds == b.time.seconds);
        // Fixes are not deduplicated here: a receiver reports the same epoch
        // as an absolute position and as a baseline, and the trajectory keeps
        // the kind the rig asks for (and drops its own duplicates).
        self.positions
            .sort_by(|a, b| a.time.seconds.total_cmp(&b.time.seconds));
    }
}

/// MIP attitudes by descriptor set: the filter's (GNSS-aided) attitude when
/// the device sends it, the sensor's otherwise — never both interleaved.
#[derive(Debug, Default)]
struct MipAttitudes {
    filter: Vec<AttitudeSample>,
    sensor: Vec<AttitudeSample>,
}

impl MipAttitudes {
    fn push(&mut self, packet: &MipPacket<'_>, attitude: Option<AttitudeSample>) {
        if let Some(a) = attitude {
            if packet.descriptor_set() == DESC_SET_FILTER {
                self.filter.push(a);
            } else {
                self.sensor.push(a);
            }
        }
    }

    fn preferred(self) -> Vec<AttitudeSample> {
        if self.filter.is_empty() {
            self.sensor
        } else {
            self.filter
        }
    }
}
