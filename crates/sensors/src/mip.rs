//! LORD MicroStrain MIP binary protocol (3DM-GX4/GX5/CV7/GQ7 IMUs and INS).
//!
//! A packet is `75 65 | descriptor set | payload length | fields | Fletcher-16`,
//! where each field is `length (incl. itself) | descriptor | data` and every
//! multi-byte value is big-endian. The checksum runs over the sync bytes to
//! the end of the payload. Field layouts follow LORD-MicroStrain/mip_sdk
//! (`data_sensor.h`, `data_gnss.h`, `data_filter.h`, `data_shared.h`).
//!
//! Layers, from bytes to records:
//! - [`MipFramer`] cuts a byte stream into checksum-valid [`MipPacket`]s that
//!   borrow from the input, resynchronising one byte at a time after noise,
//!   and counts what it skipped in [`FramingStats`].
//! - [`MipPacket::fields`] iterates the [`MipField`]s of a packet;
//!   [`MipData::decode`] types the fields this crate understands.
//! - [`MipRecords`] turns packets into [`AttitudeSample`]s and
//!   [`PositionFix`]es (vehicle FLU in ENU, GPS time where the device has it).
//! - [`MipPacketBuilder`] encodes packets, for tests and the simulator.
//!
//! ```
//! use sensors::mip::{MipData, MipFramer, MipPacketBuilder, DESC_SET_SENSOR};
//! let mut b = MipPacketBuilder::new(DESC_SET_SENSOR);
//! b.push(&MipData::ScaledAccel([0.0, 0.0, -1.0])).unwrap();
//! let bytes = b.finish();
//! let mut framer = MipFramer::new(&bytes);
//! let packet = framer.next().unwrap();
//! let field = packet.fields().next().unwrap();
//! assert_eq!(MipData::decode(packet.descriptor_set(), &field).unwrap(),
//!            Some(MipData::ScaledAccel([0.0, 0.0, -1.0])));
//! assert_eq!(framer.stats().frames, 1);
//! ```

use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::records::{
    AttitudeSample, FixPosition, FixQuality, PositionFix, TimeBase, Timestamp,
    attitude_from_ned_frd_euler,
};
use crate::stats::{FramingStats, LogSummary};
use crate::time;

/// First sync byte of every MIP packet.
pub const SYNC1: u8 = 0x75;
/// Second sync byte of every MIP packet.
pub const SYNC2: u8 = 0x65;
/// Bytes before the payload: two sync bytes, descriptor set, payload length.
pub const HEADER_LEN: usize = 4;
/// Bytes of the Fletcher-16 checksum after the payload.
pub const CHECKSUM_LEN: usize = 2;
/// Longest possible packet: header, 255 payload bytes, checksum.
pub const MAX_PACKET_LEN: usize = HEADER_LEN + 255 + CHECKSUM_LEN;

/// Descriptor set of IMU (sensor) data.
pub const DESC_SET_SENSOR: u8 = 0x80;
/// Descriptor set of the legacy single GNSS receiver's data.
pub const DESC_SET_GNSS: u8 = 0x81;
/// Descriptor set of the navigation filter's (EKF) data.
pub const DESC_SET_FILTER: u8 = 0x82;

/// Sensor set: scaled accelerometer, 3 × f32, g, sensor frame (FRD).
pub const DESC_SENSOR_SCALED_ACCEL: u8 = 0x04;
/// Sensor set: scaled gyroscope, 3 × f32, rad/s, sensor frame (FRD).
pub const DESC_SENSOR_SCALED_GYRO: u8 = 0x05;
/// Sensor set: complementary-filter Euler angles, roll/pitch/yaw f32 rad.
pub const DESC_SENSOR_EULER: u8 = 0x0C;
/// Sensor set: GPS correlation timestamp, f64 tow s, u16 week, u16 flags.
pub const DESC_SENSOR_GPS_TIMESTAMP: u8 = 0x12;
/// GNSS set: position LLH.
pub const DESC_GNSS_LLH: u8 = 0x03;
/// GNSS set: UTC date and time.
pub const DESC_GNSS_UTC: u8 = 0x08;
/// GNSS set: GPS time (tow, week).
pub const DESC_GNSS_GPS_TIME: u8 = 0x09;
/// GNSS set: fix information.
pub const DESC_GNSS_FIX_INFO: u8 = 0x0B;
/// Filter set: position LLH.
pub const DESC_FILTER_LLH: u8 = 0x01;
/// Filter set: Euler angles with valid flag.
pub const DESC_FILTER_EULER: u8 = 0x05;
/// Filter set: filter status.
pub const DESC_FILTER_STATUS: u8 = 0x10;
/// Filter set: GPS timestamp.
pub const DESC_FILTER_GPS_TIMESTAMP: u8 = 0x11;
/// Shared field (any data set): GPS timestamp, f64 tow s, u16 week, u16 flags.
pub const DESC_SHARED_GPS_TIME: u8 = 0xD3;
/// Shared field (any data set): reference timestamp, u64 ns since power-up.
pub const DESC_SHARED_REFERENCE_TIME: u8 = 0xD5;

/// Fletcher-16 checksum of MIP (two 8-bit running sums, `sum1 << 8 | sum2`).
///
/// ```
/// // A "ping" command from the MIP manual: 75 65 01 02 02 01, checksum E0 C6.
/// assert_eq!(sensors::mip::fletcher16(&[0x75, 0x65, 0x01, 0x02, 0x02, 0x01]), 0xE0C6);
/// ```
pub fn fletcher16(bytes: &[u8]) -> u16 {
    let (mut a, mut b) = (0u8, 0u8);
    for &x in bytes {
        a = a.wrapping_add(x);
        b = b.wrapping_add(a);
    }
    u16::from(a) << 8 | u16::from(b)
}

/// Whether a payload is an exact sequence of fields (each length ≥ 2).
fn fields_tile(payload: &[u8]) -> bool {
    let mut rest = payload;
    while let Some(&len) = rest.first() {
        let len = usize::from(len);
        if len < 2 || len > rest.len() {
            return false;
        }
        rest = &rest[len..];
    }
    true
}

/// One checksum-valid MIP packet, borrowed from the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MipPacket<'a> {
    offset: u64,
    bytes: &'a [u8],
}

impl<'a> MipPacket<'a> {
    /// Parses exactly one packet (sync bytes to checksum), e.g. one MCAP
    /// `mip.Packet` message. `offset` is where it starts in the caller's stream.
    pub fn parse(bytes: &'a [u8], offset: u64) -> Result<Self> {
        const WHAT: &str = "MIP packet";
        if bytes.len() < HEADER_LEN + CHECKSUM_LEN {
            return Err(Error::Truncated {
                what: WHAT,
                offset,
                needed: HEADER_LEN + CHECKSUM_LEN,
                available: bytes.len(),
            });
        }
        if bytes[0] != SYNC1 || bytes[1] != SYNC2 {
            return Err(Error::BadMagic {
                what: WHAT,
                offset,
                found: u64::from(u16::from_be_bytes([bytes[0], bytes[1]])),
            });
        }
        let total = HEADER_LEN + usize::from(bytes[3]) + CHECKSUM_LEN;
        if bytes.len() < total {
            return Err(Error::Truncated {
                what: WHAT,
                offset,
                needed: total,
                available: bytes.len(),
            });
        }
        if bytes.len() > total {
            return Err(Error::Malformed {
                what: WHAT,
                offset,
                reason: format!("{} bytes after the checksum", bytes.len() - total),
            });
        }
        let end = total - CHECKSUM_LEN;
        let stored = u16::from_be_bytes([bytes[end], bytes[end + 1]]);
        let computed = fletcher16(&bytes[..end]);
        if stored != computed {
            return Err(Error::Checksum {
                what: WHAT,
                offset,
                stored: stored.into(),
                computed: computed.into(),
            });
        }
        if !fields_tile(&bytes[HEADER_LEN..end]) {
            return Err(Error::Malformed {
                what: WHAT,
                offset,
                reason: "field lengths do not fill the payload".into(),
            });
        }
        Ok(MipPacket { offset, bytes })
    }

    /// Byte offset of the first sync byte in the stream.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// Descriptor set (0x80 sensor, 0x81 GNSS, 0x82 filter, 0x01 base commands...).
    pub fn descriptor_set(&self) -> u8 {
        self.bytes[2]
    }

    /// The payload (all fields), without header and checksum.
    pub fn payload(&self) -> &'a [u8] {
        &self.bytes[HEADER_LEN..self.bytes.len() - CHECKSUM_LEN]
    }

    /// The whole packet, sync bytes to checksum.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// The fields of the packet, in order.
    pub fn fields(&self) -> MipFields<'a> {
        MipFields {
            rest: self.payload(),
        }
    }
}

/// One field of a MIP packet: descriptor and data (length and descriptor bytes excluded).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct MipField<'a> {
    /// Field descriptor within the packet's descriptor set.
    pub descriptor: u8,
    /// Field data, big-endian values.
    pub data: &'a [u8],
}

/// Iterator over the fields of a [`MipPacket`].
#[derive(Debug, Clone)]
pub struct MipFields<'a> {
    rest: &'a [u8],
}

impl<'a> Iterator for MipFields<'a> {
    type Item = MipField<'a>;

    fn next(&mut self) -> Option<MipField<'a>> {
        let len = usize::from(*self.rest.first()?);
        // Packets are validated on construction; stop rather than panic anyway.
        if len < 2 || len > self.rest.len() {
            self.rest = &[];
            return None;
        }
        let (field, rest) = self.rest.split_at(len);
        self.rest = rest;
        Some(MipField {
            descriptor: field[1],
            data: &field[2..],
        })
    }
}

/// Cuts a byte stream into checksum-valid MIP packets.
///
/// After a bad checksum or an impossible field layout the framer moves on by
/// one byte and looks for the next sync word, so a valid packet is never
/// skipped. An incomplete packet at the end is counted in
/// [`FramingStats::truncated_tail_bytes`], not reported as an error.
#[derive(Debug, Clone)]
pub struct MipFramer<'a> {
    data: &'a [u8],
    pos: usize,
    stats: FramingStats,
    malformed: u64,
    /// Bytes run through a checksum (work done; see [`Self::bytes_examined`]).
    examined: std::cell::Cell<u64>,
    /// Stop at the first incomplete packet (more bytes are coming).
    incremental: bool,
}

impl<'a> MipFramer<'a> {
    /// A framer over a whole stream (file contents or a receive buffer).
    pub fn new(data: &'a [u8]) -> Self {
        MipFramer {
            data,
            pos: 0,
            stats: FramingStats::default(),
            malformed: 0,
            examined: std::cell::Cell::new(0),
            incremental: false,
        }
    }

    /// A framer over bytes that more will follow: it stops at the first
    /// incomplete packet instead of looking for packets inside it.
    pub(crate) fn incremental(data: &'a [u8]) -> Self {
        MipFramer {
            incremental: true,
            ..MipFramer::new(data)
        }
    }

    /// Counts so far (complete once the iterator returned `None`).
    pub fn stats(&self) -> FramingStats {
        self.stats
    }

    /// Checksum-valid candidates rejected because their fields do not fill the payload.
    pub fn malformed_packets(&self) -> u64 {
        self.malformed
    }

    /// Work done so far: bytes run through a checksum (at most the longest
    /// frame, 261 bytes, per sync byte: linear in the input).
    pub fn bytes_examined(&self) -> u64 {
        self.examined.get()
    }

    /// Bytes consumed so far (frames, skipped bytes and a truncated tail).
    pub fn position(&self) -> usize {
        self.pos
    }

    /// Checks for a complete valid packet at `at`: `Some(len)` if valid,
    /// `None` if invalid, `Err(())` if it would run past the end.
    fn candidate(&self, at: usize) -> std::result::Result<Option<usize>, ()> {
        let d = self.data;
        let Some(header) = d.get(at..at + HEADER_LEN) else {
            return Err(());
        };
        if header[0] != SYNC1 || header[1] != SYNC2 {
            return Ok(None);
        }
        let total = HEADER_LEN + usize::from(header[3]) + CHECKSUM_LEN;
        let Some(packet) = d.get(at..at + total) else {
            return Err(());
        };
        let end = total - CHECKSUM_LEN;
        let stored = u16::from_be_bytes([packet[end], packet[end + 1]]);
        self.examined.set(self.examined.get() + end as u64);
        if fletcher16(&packet[..end]) != stored {
            return Ok(None);
        }
        Ok(Some(total))
    }
}

impl<'a> Iterator for MipFramer<'a> {
    type Item = MipPacket<'a>;

    fn next(&mut self) -> Option<MipPacket<'a>> {
        let d = self.data;
        while self.pos < d.len() {
            if !crate::framing::seek_sync(d, &mut self.pos, SYNC1, &mut self.stats) {
                return None;
            }
            match self.candidate(self.pos) {
                Ok(Some(total)) => {
                    let bytes = &d[self.pos..self.pos + total];
                    if fields_tile(&bytes[HEADER_LEN..total - CHECKSUM_LEN]) {
                        let packet = MipPacket {
                            offset: self.pos as u64,
                            bytes,
                        };
                        self.pos += total;
                        self.stats.frames += 1;
                        return Some(packet);
                    }
                    self.malformed += 1;
                    self.stats.skipped_bytes += 1;
                    self.pos += 1;
                }
                Ok(None) => {
                    if d.get(self.pos + 1) == Some(&SYNC2) {
                        self.stats.bad_checksums += 1;
                    }
                    self.stats.skipped_bytes += 1;
                    self.pos += 1;
                }
                Err(()) => {
                    // Runs past the end: a truncated tail, unless a complete
                    // valid packet starts later inside it.
                    let later = if self.incremental {
                        None
                    } else {
                        (self.pos + 1..d.len()).find(|&p| matches!(self.candidate(p), Ok(Some(_))))
                    };
                    match later {
                        Some(p) => {
                            self.stats.skipped_bytes += (p - self.pos) as u64;
                            self.pos = p;
                        }
                        None => {
                            self.stats.truncated_tail_bytes += (d.len() - self.pos) as u64;
                            self.pos = d.len();
                            return None;
                        }
                    }
                }
            }
        }
        None
    }
}

fn be_f32(d: &[u8], at: usize) -> f32 {
    f32::from_be_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}
fn be_f64(d: &[u8], at: usize) -> f64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[at..at + 8]);
    f64::from_be_bytes(b)
}
fn be_u16(d: &[u8], at: usize) -> u16 {
    u16::from_be_bytes([d[at], d[at + 1]])
}
fn be_u32(d: &[u8], at: usize) -> u32 {
    u32::from_be_bytes([d[at], d[at + 1], d[at + 2], d[at + 3]])
}
fn be_u64(d: &[u8], at: usize) -> u64 {
    let mut b = [0u8; 8];
    b.copy_from_slice(&d[at..at + 8]);
    u64::from_be_bytes(b)
}

/// Whether a descriptor set carries GNSS receiver data (0x81, or 0x91–0x95 on multi-GNSS devices).
pub fn is_gnss_set(set: u8) -> bool {
    set == DESC_SET_GNSS || (0x91..=0x95).contains(&set)
}

/// A decoded MIP data field (the subset the pipeline uses).
///
/// Angles are radians, NED/FRD 3-2-1 as the device reports them; use
/// [`MipRecords`] for pipeline attitude.
#[derive(Debug, Clone, Copy, PartialEq)]
#[non_exhaustive]
pub enum MipData {
    /// (0x80, 0x04) Scaled acceleration, g, sensor frame x/y/z (FRD).
    ScaledAccel([f32; 3]),
    /// (0x80, 0x05) Scaled angular rate, rad/s, sensor frame x/y/z (FRD).
    ScaledGyro([f32; 3]),
    /// (0x80, 0x0C) Complementary-filter Euler angles, rad, FRD in NED.
    SensorEuler {
        /// Roll, rad.
        roll: f32,
        /// Pitch, rad.
        pitch: f32,
        /// Yaw (heading, clockwise from north), rad.
        yaw: f32,
    },
    /// (0x80, 0x12) GPS correlation timestamp. Flags: 0x01 PPS valid,
    /// 0x02 time refresh, 0x04 time initialised, 0x08 TOW valid, 0x10 week valid.
    SensorGpsTimestamp {
        /// GPS time of week, s.
        tow_s: f64,
        /// GPS week number.
        week: u16,
        /// Valid flags.
        flags: u16,
    },
    /// (0x81, 0x03) GNSS position. Flags: 0x01 lat/lon, 0x02 ellipsoid height,
    /// 0x04 MSL height, 0x08 horizontal accuracy, 0x10 vertical accuracy.
    GnssLlh {
        /// Latitude, degrees.
        lat_deg: f64,
        /// Longitude, degrees.
        lon_deg: f64,
        /// Height above the WGS84 ellipsoid, m.
        ellipsoid_height_m: f64,
        /// Height above mean sea level, m.
        msl_height_m: f64,
        /// Horizontal accuracy, m.
        horizontal_accuracy_m: f32,
        /// Vertical accuracy, m.
        vertical_accuracy_m: f32,
        /// Valid flags.
        flags: u16,
    },
    /// (0x81, 0x08) GNSS UTC time. Flags: 0x01 date/time valid, 0x02 leap seconds known.
    GnssUtc {
        /// Year.
        year: u16,
        /// Month 1–12.
        month: u8,
        /// Day 1–31.
        day: u8,
        /// Hour 0–23.
        hour: u8,
        /// Minute 0–59.
        minute: u8,
        /// Second 0–60.
        second: u8,
        /// Milliseconds 0–999.
        millisecond: u32,
        /// Valid flags.
        flags: u16,
    },
    /// (0x81, 0x09) GNSS GPS time. Flags: 0x01 TOW, 0x02 week.
    GnssGpsTime {
        /// GPS time of week, s.
        tow_s: f64,
        /// GPS week number.
        week: u16,
        /// Valid flags.
        flags: u16,
    },
    /// (0x81, 0x0B) GNSS fix information. Fix type: 0 3D, 1 2D, 2 time only,
    /// 3 none, 4 invalid, 5 RTK float, 6 RTK fixed, 7 differential. Fix flags:
    /// 0x01 SBAS used, 0x02 DGNSS used. Valid flags: 0x01 fix type, 0x02 SV count, 0x04 fix flags.
    GnssFixInfo {
        /// Fix type code.
        fix_type: u8,
        /// Satellites used.
        num_sv: u8,
        /// Fix flags.
        fix_flags: u16,
        /// Valid flags.
        flags: u16,
    },
    /// (0x82, 0x01) Filter position (valid flag 1 = valid).
    FilterLlh {
        /// Latitude, degrees.
        lat_deg: f64,
        /// Longitude, degrees.
        lon_deg: f64,
        /// Height above the WGS84 ellipsoid, m.
        ellipsoid_height_m: f64,
        /// Valid flag.
        flags: u16,
    },
    /// (0x82, 0x05) Filter Euler angles, rad, FRD in NED (valid flag 1 = valid).
    FilterEuler {
        /// Roll, rad.
        roll: f32,
        /// Pitch, rad.
        pitch: f32,
        /// Yaw, rad.
        yaw: f32,
        /// Valid flag.
        flags: u16,
    },
    /// (0x82, 0x10) Filter status (device-specific codes).
    FilterStatus {
        /// Filter state (mode).
        filter_state: u16,
        /// Dynamics mode.
        dynamics_mode: u16,
        /// Status flags.
        status_flags: u16,
    },
    /// (0x82, 0x11) Filter GPS timestamp (valid flag 1 = valid).
    FilterGpsTimestamp {
        /// GPS time of week, s.
        tow_s: f64,
        /// GPS week number.
        week: u16,
        /// Valid flag.
        flags: u16,
    },
    /// (any set, 0xD3) Shared GPS timestamp. Flags: 0x01 TOW, 0x02 week.
    SharedGpsTime {
        /// GPS time of week, s.
        tow_s: f64,
        /// GPS week number.
        week: u16,
        /// Valid flags.
        flags: u16,
    },
    /// (any set, 0xD5) Shared reference timestamp: device clock, ns since power-up.
    ReferenceTime {
        /// Nanoseconds since initialisation.
        nanoseconds: u64,
    },
}

impl MipData {
    /// Decodes a field of descriptor set `set`. `Ok(None)` for fields this
    /// crate does not type (they are skipped, not errors); an error when a
    /// known field has the wrong length.
    pub fn decode(set: u8, field: &MipField<'_>) -> Result<Option<MipData>> {
        let d = field.data;
        let want = |n: usize| -> Result<()> {
            if d.len() == n {
                Ok(())
            } else {
                Err(Error::Malformed {
                    what: "MIP field",
                    offset: 0,
                    reason: format!(
                        "field {set:#04x}/{:#04x}: {} data bytes, expected {n}",
                        field.descriptor,
                        d.len()
                    ),
                })
            }
        };
        let v3 = |d: &[u8]| [be_f32(d, 0), be_f32(d, 4), be_f32(d, 8)];
        let data = match (set, field.descriptor) {
            (_, DESC_SHARED_GPS_TIME) if set >= 0x80 => {
                want(12)?;
                MipData::SharedGpsTime {
                    tow_s: be_f64(d, 0),
                    week: be_u16(d, 8),
                    flags: be_u16(d, 10),
                }
            }
            (_, DESC_SHARED_REFERENCE_TIME) if set >= 0x80 => {
                want(8)?;
                MipData::ReferenceTime {
                    nanoseconds: be_u64(d, 0),
                }
            }
            (DESC_SET_SENSOR, DESC_SENSOR_SCALED_ACCEL) => {
                want(12)?;
                MipData::ScaledAccel(v3(d))
            }
            (DESC_SET_SENSOR, DESC_SENSOR_SCALED_GYRO) => {
                want(12)?;
                MipData::ScaledGyro(v3(d))
            }
            (DESC_SET_SENSOR, DESC_SENSOR_EULER) => {
                want(12)?;
                MipData::SensorEuler {
                    roll: be_f32(d, 0),
                    pitch: be_f32(d, 4),
                    yaw: be_f32(d, 8),
                }
            }
            (DESC_SET_SENSOR, DESC_SENSOR_GPS_TIMESTAMP) => {
                want(12)?;
                MipData::SensorGpsTimestamp {
                    tow_s: be_f64(d, 0),
                    week: be_u16(d, 8),
                    flags: be_u16(d, 10),
                }
            }
            (s, DESC_GNSS_LLH) if is_gnss_set(s) => {
                want(42)?;
                MipData::GnssLlh {
                    lat_deg: be_f64(d, 0),
                    lon_deg: be_f64(d, 8),
                    ellipsoid_height_m: be_f64(d, 16),
                    msl_height_m: be_f64(d, 24),
                    horizontal_accuracy_m: be_f32(d, 32),
                    vertical_accuracy_m: be_f32(d, 36),
                    flags: be_u16(d, 40),
                }
            }
            (s, DESC_GNSS_UTC) if is_gnss_set(s) => {
                want(13)?;
                MipData::GnssUtc {
                    year: be_u16(d, 0),
                    month: d[2],
                    day: d[3],
                    hour: d[4],
                    minute: d[5],
                    second: d[6],
                    millisecond: be_u32(d, 7),
                    flags: be_u16(d, 11),
                }
            }
            (s, DESC_GNSS_GPS_TIME) if is_gnss_set(s) => {
                want(12)?;
                MipData::GnssGpsTime {
                    tow_s: be_f64(d, 0),
                    week: be_u16(d, 8),
                    flags: be_u16(d, 10),
                }
            }
            (s, DESC_GNSS_FIX_INFO) if is_gnss_set(s) => {
                want(6)?;
                MipData::GnssFixInfo {
                    fix_type: d[0],
                    num_sv: d[1],
                    fix_flags: be_u16(d, 2),
                    flags: be_u16(d, 4),
                }
            }
            (DESC_SET_FILTER, DESC_FILTER_LLH) => {
                want(26)?;
                MipData::FilterLlh {
                    lat_deg: be_f64(d, 0),
                    lon_deg: be_f64(d, 8),
                    ellipsoid_height_m: be_f64(d, 16),
                    flags: be_u16(d, 24),
                }
            }
            (DESC_SET_FILTER, DESC_FILTER_EULER) => {
                want(14)?;
                MipData::FilterEuler {
                    roll: be_f32(d, 0),
                    pitch: be_f32(d, 4),
                    yaw: be_f32(d, 8),
                    flags: be_u16(d, 12),
                }
            }
            (DESC_SET_FILTER, DESC_FILTER_STATUS) => {
                want(6)?;
                MipData::FilterStatus {
                    filter_state: be_u16(d, 0),
                    dynamics_mode: be_u16(d, 2),
                    status_flags: be_u16(d, 4),
                }
            }
            (DESC_SET_FILTER, DESC_FILTER_GPS_TIMESTAMP) => {
                want(12)?;
                MipData::FilterGpsTimestamp {
                    tow_s: be_f64(d, 0),
                    week: be_u16(d, 8),
                    flags: be_u16(d, 10),
                }
            }
            _ => return Ok(None),
        };
        Ok(Some(data))
    }

    /// The field descriptor of this data (within its descriptor set).
    pub fn descriptor(&self) -> u8 {
        match self {
            MipData::ScaledAccel(_) => DESC_SENSOR_SCALED_ACCEL,
            MipData::ScaledGyro(_) => DESC_SENSOR_SCALED_GYRO,
            MipData::SensorEuler { .. } => DESC_SENSOR_EULER,
            MipData::SensorGpsTimestamp { .. } => DESC_SENSOR_GPS_TIMESTAMP,
            MipData::GnssLlh { .. } => DESC_GNSS_LLH,
            MipData::GnssUtc { .. } => DESC_GNSS_UTC,
            MipData::GnssGpsTime { .. } => DESC_GNSS_GPS_TIME,
            MipData::GnssFixInfo { .. } => DESC_GNSS_FIX_INFO,
            MipData::FilterLlh { .. } => DESC_FILTER_LLH,
            MipData::FilterEuler { .. } => DESC_FILTER_EULER,
            MipData::FilterStatus { .. } => DESC_FILTER_STATUS,
            MipData::FilterGpsTimestamp { .. } => DESC_FILTER_GPS_TIMESTAMP,
            MipData::SharedGpsTime { .. } => DESC_SHARED_GPS_TIME,
            MipData::ReferenceTime { .. } => DESC_SHARED_REFERENCE_TIME,
        }
    }

    /// Appends the field data (big-endian, without length and descriptor) to `out`.
    pub fn encode_data(&self, out: &mut Vec<u8>) {
        let tow_week = |out: &mut Vec<u8>, tow: f64, week: u16, flags: u16| {
            out.extend_from_slice(&tow.to_be_bytes());
            out.extend_from_slice(&week.to_be_bytes());
            out.extend_from_slice(&flags.to_be_bytes());
        };
        match *self {
            MipData::ScaledAccel(v) | MipData::ScaledGyro(v) => v
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            MipData::SensorEuler { roll, pitch, yaw } => [roll, pitch, yaw]
                .iter()
                .for_each(|x| out.extend_from_slice(&x.to_be_bytes())),
            MipData::SensorGpsTimestamp { tow_s, week, flags }
            | MipData::GnssGpsTime { tow_s, week, flags }
            | MipData::FilterGpsTimestamp { tow_s, week, flags }
            | MipData::SharedGpsTime { tow_s, week, flags } => tow_week(out, tow_s, week, flags),
            MipData::GnssLlh {
                lat_deg,
                lon_deg,
                ellipsoid_height_m,
                msl_height_m,
                horizontal_accuracy_m,
                vertical_accuracy_m,
                flags,
            } => {
                for x in [lat_deg, lon_deg, ellipsoid_height_m, msl_height_m] {
                    out.extend_from_slice(&x.to_be_bytes());
                }
                out.extend_from_slice(&horizontal_accuracy_m.to_be_bytes());
                out.extend_from_slice(&vertical_accuracy_m.to_be_bytes());
                out.extend_from_slice(&flags.to_be_bytes());
            }
            MipData::GnssUtc {
                year,
                month,
                day,
                hour,
                minute,
                second,
                millisecond,
                flags,
            } => {
                out.extend_from_slice(&year.to_be_bytes());
                out.extend_from_slice(&[month, day, hour, minute, second]);
                out.extend_from_slice(&millisecond.to_be_bytes());
                out.extend_from_slice(&flags.to_be_bytes());
            }
            MipData::GnssFixInfo {
                fix_type,
                num_sv,
                fix_flags,
                flags,
            } => {
                out.extend_from_slice(&[fix_type, num_sv]);
                out.extend_from_slice(&fix_flags.to_be_bytes());
                out.extend_from_slice(&flags.to_be_bytes());
            }
            MipData::FilterLlh {
                lat_deg,
                lon_deg,
                ellipsoid_height_m,
                flags,
            } => {
                for x in [lat_deg, lon_deg, ellipsoid_height_m] {
                    out.extend_from_slice(&x.to_be_bytes());
                }
                out.extend_from_slice(&flags.to_be_bytes());
            }
            MipData::FilterEuler {
                roll,
                pitch,
                yaw,
                flags,
            } => {
                [roll, pitch, yaw]
                    .iter()
                    .for_each(|x| out.extend_from_slice(&x.to_be_bytes()));
                out.extend_from_slice(&flags.to_be_bytes());
            }
            MipData::FilterStatus {
                filter_state,
                dynamics_mode,
                status_flags,
            } => {
                for x in [filter_state, dynamics_mode, status_flags] {
                    out.extend_from_slice(&x.to_be_bytes());
                }
            }
            MipData::ReferenceTime { nanoseconds } => {
                out.extend_from_slice(&nanoseconds.to_be_bytes())
            }
        }
    }
}

/// Builds one MIP packet field by field, then adds the checksum.
#[derive(Debug, Clone)]
pub struct MipPacketBuilder {
    buf: Vec<u8>,
}

impl MipPacketBuilder {
    /// Starts a packet of descriptor set `set`.
    pub fn new(set: u8) -> Self {
        let mut buf = Vec::with_capacity(MAX_PACKET_LEN);
        buf.extend_from_slice(&[SYNC1, SYNC2, set, 0]);
        MipPacketBuilder { buf }
    }

    /// Appends a raw field (descriptor and data). Fails if the field or the
    /// payload would exceed 255 bytes.
    pub fn push_field(&mut self, descriptor: u8, data: &[u8]) -> Result<&mut Self> {
        let field_len = data.len() + 2;
        let payload_len = self.buf.len() - HEADER_LEN + field_len;
        if field_len > 255 || payload_len > 255 {
            return Err(Error::Malformed {
                what: "MIP packet encoder",
                offset: 0,
                reason: format!("payload of {payload_len} bytes exceeds 255"),
            });
        }
        self.buf.push(field_len as u8);
        self.buf.push(descriptor);
        self.buf.extend_from_slice(data);
        self.buf[3] = payload_len as u8;
        Ok(self)
    }

    /// Appends a typed field.
    pub fn push(&mut self, data: &MipData) -> Result<&mut Self> {
        let mut tmp = Vec::with_capacity(48);
        data.encode_data(&mut tmp);
        self.push_field(data.descriptor(), &tmp)
    }

    /// The finished packet, sync bytes to checksum.
    pub fn finish(mut self) -> Vec<u8> {
        let c = fletcher16(&self.buf);
        self.buf.extend_from_slice(&c.to_be_bytes());
        self.buf
    }
}

/// Encodes one packet from raw fields `(descriptor, data)`, with checksum.
pub fn encode_packet(set: u8, fields: &[(u8, &[u8])]) -> Result<Vec<u8>> {
    let mut b = MipPacketBuilder::new(set);
    for (desc, data) in fields {
        b.push_field(*desc, data)?;
    }
    Ok(b.finish())
}

/// What one packet yielded for the pipeline.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MipPacketRecords {
    /// Time of the packet (see [`MipRecords`] for the sources), when it had one.
    pub time: Option<Timestamp>,
    /// Attitude from Euler angles (sensor 0x0C or filter 0x05), when the packet had them and a time.
    pub attitude: Option<AttitudeSample>,
    /// Position from GNSS LLH (0x81/0x03) or filter LLH (0x82/0x01), when valid and timed.
    pub position: Option<PositionFix>,
}

/// Counts of what [`MipRecords`] decoded or dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MipDecodeStats {
    /// Packets seen.
    pub packets: u64,
    /// Fields decoded into [`MipData`].
    pub known_fields: u64,
    /// Fields of descriptors this crate does not type (skipped).
    pub unknown_fields: u64,
    /// Known fields with a wrong length (skipped).
    pub malformed_fields: u64,
    /// Attitude samples produced.
    pub attitudes: u64,
    /// Position fixes produced.
    pub positions: u64,
    /// Euler angles or positions dropped because their packet carried no time.
    pub untimed: u64,
    /// Positions dropped because the device flagged them invalid.
    pub invalid_positions: u64,
}

/// Time of a packet: GPS when a valid GPS time is present, else the device clock.
fn packet_time(fields: &[MipData]) -> Option<Timestamp> {
    let mut device = None;
    let mut utc = None;
    for f in fields {
        match *f {
            MipData::SensorGpsTimestamp { tow_s, week, flags } if flags & 0x18 == 0x18 => {
                return Some(Timestamp::gps(time::gps_seconds_from_week_tow(
                    week.into(),
                    tow_s,
                )));
            }
            MipData::GnssGpsTime { tow_s, week, flags }
            | MipData::SharedGpsTime { tow_s, week, flags }
                if flags & 0x03 == 0x03 =>
            {
                return Some(Timestamp::gps(time::gps_seconds_from_week_tow(
                    week.into(),
                    tow_s,
                )));
            }
            MipData::FilterGpsTimestamp { tow_s, week, flags } if flags & 0x01 != 0 => {
                return Some(Timestamp::gps(time::gps_seconds_from_week_tow(
                    week.into(),
                    tow_s,
                )));
            }
            MipData::GnssUtc {
                year,
                month,
                day,
                hour,
                minute,
                second,
                millisecond,
                flags,
            } if flags & 0x03 == 0x03 && (1..=12).contains(&month) && (1..=31).contains(&day) => {
                let unix = time::unix_from_utc(
                    year.into(),
                    month.into(),
                    day.into(),
                    hour.into(),
                    minute.into(),
                    f64::from(second) + f64::from(millisecond) * 1e-3,
                );
                let leap = time::leap_seconds_at_unix(unix.floor() as i64);
                utc = Some(Timestamp::gps(time::gps_from_unix(unix, leap)));
            }
            MipData::ReferenceTime { nanoseconds } => {
                device = Some(Timestamp {
                    seconds: nanoseconds as f64 * 1e-9,
                    base: TimeBase::Device,
                });
            }
            _ => {}
        }
    }
    utc.or(device)
}

fn quality_from_fix_info(fix_type: u8, fix_flags: u16, flags: u16) -> Option<FixQuality> {
    if flags & 0x01 == 0 {
        return None;
    }
    let q = match fix_type {
        0 | 1 if flags & 0x04 != 0 && fix_flags & 0x02 != 0 => FixQuality::Dgnss,
        0 | 1 if flags & 0x04 != 0 && fix_flags & 0x01 != 0 => FixQuality::Sbas,
        0 | 1 => FixQuality::Spp,
        5 => FixQuality::RtkFloat,
        6 => FixQuality::RtkFixed,
        7 => FixQuality::Dgnss,
        _ => FixQuality::None,
    };
    Some(q)
}

/// Stateful decoder from MIP packets to the pipeline's normalised records.
///
/// - Attitude: Euler angles (sensor 0x80/0x0C, or filter 0x82/0x05 with its
///   valid flag) → quaternion of the vehicle FLU body in ENU via
///   [`attitude_from_ned_frd_euler`]; angular rate from the scaled gyro of
///   the same packet, FRD → FLU (`x, −y, −z`).
/// - Time: the packet's GPS time (sensor 0x12, filter 0x11, GNSS 0x09,
///   shared 0xD3, when flagged valid; GNSS UTC 0x08 plus leap seconds), else
///   the shared reference timestamp 0xD5 as [`TimeBase::Device`] seconds.
///   Samples of a packet without any time are dropped and counted.
/// - Position: GNSS LLH with lat/lon and ellipsoid height flagged valid;
///   quality from the fix info of the same packet or, failing that, the last
///   one seen (standalone SPP when none was ever seen); sigmas when flagged
///   valid. Filter LLH (flag 1) takes the last GNSS fix quality, or
///   dead reckoning when the stream has no GNSS fix info.
#[derive(Debug, Clone, Default)]
pub struct MipRecords {
    last_fix_quality: Option<FixQuality>,
    last_num_sv: Option<u8>,
    stats: MipDecodeStats,
}

impl MipRecords {
    /// A decoder with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub fn stats(&self) -> MipDecodeStats {
        self.stats
    }

    /// Decodes one packet. `host_receive_ns` is stored in the records as is.
    pub fn decode_packet(
        &mut self,
        packet: &MipPacket<'_>,
        host_receive_ns: Option<i64>,
    ) -> MipPacketRecords {
        self.stats.packets += 1;
        let set = packet.descriptor_set();
        // At most 126 fields fit a packet; keep the typed ones on the stack.
        let mut typed = [MipData::ReferenceTime { nanoseconds: 0 }; 32];
        let mut n = 0;
        for field in packet.fields() {
            match MipData::decode(set, &field) {
                Ok(Some(d)) => {
                    self.stats.known_fields += 1;
                    if n < typed.len() {
                        typed[n] = d;
                        n += 1;
                    }
                }
                Ok(None) => self.stats.unknown_fields += 1,
                Err(_) => self.stats.malformed_fields += 1,
            }
        }
        let fields = &typed[..n];
        let time = packet_time(fields);
        let mut out = MipPacketRecords {
            time,
            ..MipPacketRecords::default()
        };

        let mut euler = None;
        let mut gyro = None;
        let mut llh = None;
        let mut fix_info_quality = None;
        let mut num_sv = None;
        for f in fields {
            match *f {
                MipData::SensorEuler { roll, pitch, yaw } => euler = Some((roll, pitch, yaw, true)),
                MipData::FilterEuler {
                    roll,
                    pitch,
                    yaw,
                    flags,
                } => euler = Some((roll, pitch, yaw, flags & 1 != 0)),
                MipData::ScaledGyro(g) => gyro = Some(g),
                MipData::GnssFixInfo {
                    fix_type,
                    num_sv: sv,
                    fix_flags,
                    flags,
                } => {
                    fix_info_quality = quality_from_fix_info(fix_type, fix_flags, flags);
                    if flags & 0x02 != 0 {
                        num_sv = Some(sv);
                    }
                }
                MipData::GnssLlh { .. } | MipData::FilterLlh { .. } => llh = Some(*f),
                _ => {}
            }
        }
        if let Some(q) = fix_info_quality {
            self.last_fix_quality = Some(q);
        }
        if num_sv.is_some() {
            self.last_num_sv = num_sv;
        }

        if let Some((roll, pitch, yaw, valid)) = euler {
            match time {
                Some(t) => {
                    let orientation =
                        attitude_from_ned_frd_euler(roll.into(), pitch.into(), yaw.into());
                    let finite = roll.is_finite() && pitch.is_finite() && yaw.is_finite();
                    out.attitude = Some(AttitudeSample {
                        time: t,
                        host_receive_ns,
                        orientation,
                        valid: valid && finite,
                        angular_rate_flu_rad_s: gyro.map(|g| {
                            Vector3::new(f64::from(g[0]), -f64::from(g[1]), -f64::from(g[2]))
                        }),
                    });
                    self.stats.attitudes += 1;
                }
                None => self.stats.untimed += 1,
            }
        }

        if let Some(p) = llh {
            let fix = match p {
                MipData::GnssLlh {
                    lat_deg,
                    lon_deg,
                    ellipsoid_height_m,
                    horizontal_accuracy_m,
                    vertical_accuracy_m,
                    flags,
                    ..
                } if flags & 0x03 == 0x03 => Some((
                    lat_deg,
                    lon_deg,
                    ellipsoid_height_m,
                    fix_info_quality
                        .or(self.last_fix_quality)
                        .unwrap_or(FixQuality::Spp),
                    (flags & 0x08 != 0).then_some(f64::from(horizontal_accuracy_m)),
                    (flags & 0x10 != 0).then_some(f64::from(vertical_accuracy_m)),
                    num_sv.or(self.last_num_sv),
                )),
                MipData::FilterLlh {
                    lat_deg,
                    lon_deg,
                    ellipsoid_height_m,
                    flags,
                } if flags & 1 != 0 => Some((
                    lat_deg,
                    lon_deg,
                    ellipsoid_height_m,
                    self.last_fix_quality.unwrap_or(FixQuality::DeadReckoning),
                    None,
                    None,
                    None,
                )),
                _ => None,
            };
            match (fix, time) {
                (Some((lat_deg, lon_deg, height_m, quality, sh, sv_, sats)), Some(t)) => {
                    out.position = Some(PositionFix {
                        time: t,
                        host_receive_ns,
                        position: FixPosition::Geodetic {
                            lat_deg,
                            lon_deg,
                            height_m,
                        },
                        quality,
                        sigma_horizontal_m: sh,
                        sigma_vertical_m: sv_,
                        satellites: sats,
                        velocity_ned_m_s: None,
                    });
                    self.stats.positions += 1;
                }
                (Some(_), None) => self.stats.untimed += 1,
                (None, _) => self.stats.invalid_positions += 1,
            }
        }
        out
    }
}

/// The `0x80/0x0C`-style name of a field, as `lidar-georef info` shows it.
pub fn field_name(set: u8, descriptor: u8) -> String {
    format!("{set:#04X}/{descriptor:#04X}")
}

/// Summarises a MIP stream for `lidar-georef info`: framing counts, field
/// counts by `0x80/0x0C`-style id (with time range), time span (GPS time
/// when the device has it, else its own clock), gaps, fix quality histogram.
///
/// ```
/// use sensors::mip::{summarize, MipData, MipPacketBuilder};
/// let mut b = MipPacketBuilder::new(0x80);
/// b.push(&MipData::ScaledGyro([0.0; 3])).unwrap();
/// let s = summarize(&b.finish());
/// assert_eq!(s.format, "mip");
/// assert_eq!(s.messages["0x80/0x05"].count, 1);
/// ```
pub fn summarize(bytes: &[u8]) -> LogSummary {
    let mut summary = LogSummary::new("mip");
    let mut framer = MipFramer::new(bytes);
    let mut records = MipRecords::new();
    let mut times = Vec::new();
    let mut names: Vec<((u8, u8), String)> = Vec::new();
    for packet in framer.by_ref() {
        let r = records.decode_packet(&packet, None);
        let set = packet.descriptor_set();
        let t_s = match (r.time, summary.time_base) {
            (Some(t), None) => {
                summary.time_base = Some(t.base);
                Some(t.seconds)
            }
            (Some(t), Some(base)) if t.base == base => Some(t.seconds),
            _ => None,
        };
        if let Some(s) = t_s {
            times.push(s);
        }
        for f in packet.fields() {
            let key = (set, f.descriptor);
            let name = match names.iter().find(|(k, _)| *k == key) {
                Some((_, n)) => n.as_str(),
                None => {
                    names.push((key, field_name(set, f.descriptor)));
                    names.last().map_or("", |(_, n)| n.as_str())
                }
            };
            summary.count_message(name, t_s);
        }
        if let Some(p) = r.position {
            summary.count_fix(p.quality);
        }
    }
    summary.framing = framer.stats();
    times.sort_by(f64::total_cmp);
    summary.gaps = LogSummary::find_gaps(&times, 0.0);
    summary
}
