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
/// channels, with host receive times; ROS 2 `sensor_msgs` Imu/NavSatFix):
/// every message through a [`SessionNavigation`], in file order.
pub fn read_session(bytes: &[u8]) -> Result<Navigation> {
    read_session_with_progress(bytes, &|_| {})
}

/// [`read_session`], telling `progress` the file offset reached every few
/// thousand messages (so a caller can show a bar or release the pages
/// behind it).
pub fn read_session_with_progress(bytes: &[u8], progress: &dyn Fn(u64)) -> Result<Navigation> {
    let mut reader = SessionReader::new(bytes)?;
    let mut session = SessionNavigation::new();
    let mut messages = 0u64;
    while let Some(message) = reader.next_message() {
        messages += 1;
        if messages.is_multiple_of(4096) {
            progress(message.file_offset);
        }
        session.push(
            &message.channel.stream,
            message.data,
            message.file_offset,
            message.log_time_ns,
        );
    }
    session.finish()
}

/// The navigation of a session built one message at a time, in the order
/// the messages were written (file order): what [`read_session`] does, and
/// what a live georeferencer does as the messages arrive, so both decode
/// the streams identically.
///
/// [`snapshot`](Self::snapshot) gives the navigation of the messages so far
/// (without a GNSS epoch still being assembled); for the raw MIP, SBP and
/// ROS 2 streams each snapshot holds the previous one's measurements and
/// more (NovAtel and NMEA logs are re-read whole: their first date may come
/// from a later sentence).
///
/// ```
/// use georef::navigation::SessionNavigation;
/// use sensors::mcap::SessionStream;
/// let mut session = SessionNavigation::new();
/// session.push(&SessionStream::Mip, b"not a MIP packet", 0, 1_000);
/// let nav = session.finish().unwrap();
/// assert!(nav.attitudes.is_empty() && nav.positions.is_empty());
/// ```
#[derive(Debug, Default)]
pub struct SessionNavigation {
    formats: BTreeMap<&'static str, &'static str>,
    mip: MipRecords,
    mip_attitudes: MipAttitudes,
    sbp: SbpRecords,
    sbp_positions: Vec<PositionFix>,
    novatel: Vec<u8>,
    nmea: Vec<u8>,
    /// MIP GNSS and ROS 2 fixes, in message order.
    positions: Vec<PositionFix>,
    /// ROS 2 attitudes, in message order.
    attitudes: Vec<AttitudeSample>,
    messages: u64,
}

impl SessionNavigation {
    /// An empty session.
    pub fn new() -> Self {
        Self::default()
    }

    /// Feeds one message of `stream` (raw bytes as recorded, at byte
    /// `file_offset` of its file, received at `log_time_ns` ns since the
    /// UNIX epoch). Streams that hold no navigation are ignored; messages
    /// that do not parse are skipped.
    pub fn push(
        &mut self,
        stream: &SessionStream,
        data: &[u8],
        file_offset: u64,
        log_time_ns: u64,
    ) {
        self.messages += 1;
        let host = i64::try_from(log_time_ns).ok();
        match stream {
            SessionStream::Mip => {
                if let Ok(packet) = MipPacket::parse(data, file_offset) {
                    let out = self.mip.decode_packet(&packet, host);
                    self.mip_attitudes.push(&packet, out.attitude);
                    if let Some(p) = out.position {
                        self.positions.push(p);
                    }
                    self.formats.insert("imu", "mip");
                }
            }
            SessionStream::Sbp => {
                if let Ok(frame) = SbpFrame::parse(data, file_offset)
                    && let Ok(Some(m)) = SbpNavMessage::decode(&frame)
                {
                    let positions = &mut self.sbp_positions;
                    self.sbp.push(&m, host, &mut |fix| positions.push(fix));
                    self.formats.insert("gnss", "sbp");
                }
            }
            SessionStream::Novatel => self.novatel.extend_from_slice(data),
            SessionStream::Nmea => self.nmea.extend_from_slice(data),
            SessionStream::Ros2Imu => {
                if let Ok(imu) = sensors::ros2::Ros2Imu::decode(data) {
                    self.attitudes.push(imu.to_attitude_sample(host));
                    self.formats.insert("imu", "ros2");
                }
            }
            SessionStream::Ros2NavSatFix => {
                if let Ok(fix) = sensors::ros2::Ros2NavSatFix::decode(data) {
                    self.positions
                        .push(fix.to_position_fix(host, sensors::ros2::DEFAULT_GBAS_QUALITY));
                    self.formats.insert("gnss", "ros2");
                }
            }
            _ => {}
        }
    }

    /// Messages fed so far (of every stream).
    pub fn messages(&self) -> u64 {
        self.messages
    }

    /// The navigation of the messages so far: as [`finish`](Self::finish)
    /// would give it, without the SBP epoch still open.
    pub fn snapshot(&self) -> Result<Navigation> {
        self.assemble(&self.sbp_positions, self.mip_attitudes.preferred_slice())
    }

    /// The navigation of the whole session.
    pub fn finish(mut self) -> Result<Navigation> {
        let positions = &mut self.sbp_positions;
        self.sbp.finish(&mut |fix| positions.push(fix));
        self.assemble(&self.sbp_positions, self.mip_attitudes.preferred_slice())
    }

    fn assemble(
        &self,
        sbp_positions: &[PositionFix],
        mip: &[AttitudeSample],
    ) -> Result<Navigation> {
        let mut nav = Navigation {
            formats: self.formats.clone(),
            positions: self.positions.clone(),
            attitudes: self.attitudes.clone(),
            ..Navigation::default()
        };
        nav.positions.extend_from_slice(sbp_positions);
        nav.attitudes.extend_from_slice(mip);
        if !self.novatel.is_empty() {
            let n = sensors::novatel::read_navigation(&self.novatel)?;
            nav.positions.extend(n.positions);
            nav.attitudes.extend(n.attitudes);
            nav.formats.insert("gnss", "novatel");
        }
        if !self.nmea.is_empty() {
            let n = sensors::nmea::read_navigation(&self.nmea)?;
            nav.positions.extend(n.positions);
            nav.formats.insert("gnss", "nmea");
        }
        nav.finish();
        Ok(nav)
    }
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

    fn preferred_slice(&self) -> &[AttitudeSample] {
        if self.filter.is_empty() {
            &self.sensor
        } else {
            &self.filter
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
