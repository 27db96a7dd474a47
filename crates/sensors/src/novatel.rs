//! NovAtel OEM6/OEM7 logs: binary (long header `AA 44 12`, short header
//! `AA 44 13`) and ASCII (`#NAME,…;body*crc`), interleaved in one stream.
//!
//! The [`Framer`] cuts a byte stream into CRC-checked [`Message`]s that
//! borrow from the input, resynchronising one byte at a time after noise or a
//! bad CRC and counting everything it could not use in [`FramingStats`].
//! [`decode`] turns the bodies of BESTPOS (42), BESTVEL (99), INSPVA (507),
//! INSPVAX (1465) and TIME (101) into typed logs; every other log is counted by
//! name ([`log_name`]). Typed logs convert to the pipeline's records
//! ([`PositionFix`], [`AttitudeSample`]), and encode back to binary or ASCII
//! with a correct CRC.
//!
//! Layouts follow the NovAtel OEM7 firmware reference (long header of 28
//! bytes, little-endian; body offsets as in the reference's log tables). The
//! CRC is NovAtel's CRC-32 (reflected polynomial 0xEDB88320, initial value 0,
//! no final XOR) over header and body (binary), or over the text between `#`
//! and `*` (ASCII, written as 8 lower-case hex digits).
//!
//! Conventions:
//! - Time: GPS week + milliseconds of week from the header (INSPVA: week and
//!   seconds from its body) → GPS seconds since the GPS epoch.
//! - Heights: BESTPOS and INSPVAX give height above mean sea level plus the
//!   undulation (geoid − ellipsoid separation); the ellipsoidal height is
//!   `height + undulation`. INSPVA's height is already ellipsoidal.
//! - SPAN attitude (INSPVA/INSPVAX): the vehicle frame is x right, y forward,
//!   z up in the local level (ENU) frame; the rotation order is azimuth about
//!   −z (clockwise from north), then pitch about the rotated x (right, positive
//!   nose up), then roll about the body y (forward, positive right side down).
//!   These are physically the same three rotations as a 3-2-1 yaw/pitch/roll of
//!   an FRD body in NED, so `(roll, pitch, azimuth)` feed
//!   [`attitude_from_ned_frd_euler`] unchanged (tested against a
//!   first-principles construction).
//!
//! ```
//! use sensors::novatel::{Framer, decode, Log};
//! let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
//!     "/../../tests/fixtures/sensors/novatel_bestpos_bestvel_psrdop2.bin")).unwrap();
//! let mut framer = Framer::new(&bytes);
//! let mut fixes = 0;
//! for msg in framer.by_ref() {
//!     if let Ok(Some(Log::BestPos(p))) = decode(&msg) {
//!         let _fix = p.position_fix(msg.header.gps_time());
//!         fixes += 1;
//!     }
//! }
//! assert_eq!(fixes, 33);
//! assert_eq!(framer.stats().frames, 109);
//! ```

use nalgebra::Vector3;

use crate::error::{Error, Result};
use crate::framing::{NovatelCrc32, Resync, SegmentCrc};
use crate::records::{
    AttitudeSample, FixPosition, FixQuality, PositionFix, TimeBase, Timestamp,
    attitude_from_ned_frd_euler, ned_frd_euler_from_attitude,
};
use crate::stats::{FramingStats, LogSummary};
use crate::time::gps_seconds_from_week_tow;

/// Sync bytes of a binary log with the long (28-byte) header.
pub const SYNC_LONG: [u8; 3] = [0xAA, 0x44, 0x12];
/// Sync bytes of a binary log with the short (12-byte) header.
pub const SYNC_SHORT: [u8; 3] = [0xAA, 0x44, 0x13];
/// Length of the long binary header, bytes.
pub const LONG_HEADER_LEN: usize = 28;
/// Length of the short binary header, bytes.
pub const SHORT_HEADER_LEN: usize = 12;
/// Longest ASCII log accepted by the framer, bytes from `#` to `*`.
pub const MAX_ASCII_LEN: usize = 16 * 1024;

/// Message ids of the logs this module decodes.
pub mod ids {
    /// BESTPOS: best available position.
    pub const BESTPOS: u16 = 42;
    /// BESTVEL: best available velocity.
    pub const BESTVEL: u16 = 99;
    /// TIME: receiver time and UTC offset.
    pub const TIME: u16 = 101;
    /// INSPVA: INS position, velocity and attitude.
    pub const INSPVA: u16 = 507;
    /// INSPVAX: INSPVA with standard deviations.
    pub const INSPVAX: u16 = 1465;
    /// PSRDOP2: pseudorange DOP (counted, not decoded).
    pub const PSRDOP2: u16 = 1163;
}

/// Common NovAtel log ids and their names (OEM7 reference).
const LOG_NAMES: &[(u16, &str)] = &[
    (7, "GPSEPHEM"),
    (8, "IONUTC"),
    (26, "CLOCKSTEERING"),
    (37, "VERSION"),
    (41, "RAWEPHEM"),
    (42, "BESTPOS"),
    (43, "RANGE"),
    (47, "PSRPOS"),
    (83, "TRACKSTAT"),
    (93, "RXSTATUS"),
    (99, "BESTVEL"),
    (100, "PSRVEL"),
    (101, "TIME"),
    (140, "RANGECMP"),
    (141, "RTKPOS"),
    (174, "PSRDOP"),
    (216, "RTKVEL"),
    (241, "BESTXYZ"),
    (263, "INSATT"),
    (264, "INSCOV"),
    (265, "INSPOS"),
    (266, "INSSPD"),
    (267, "INSVEL"),
    (268, "RAWIMU"),
    (325, "RAWIMUS"),
    (507, "INSPVA"),
    (508, "INSPVAS"),
    (726, "BESTUTM"),
    (812, "CORRIMUDATA"),
    (813, "CORRIMUDATAS"),
    (971, "HEADING"),
    (1163, "PSRDOP2"),
    (1335, "HEADING2"),
    (1429, "BESTGNSSPOS"),
    (1430, "BESTGNSSVEL"),
    (1465, "INSPVAX"),
    (2042, "DUALANTENNAHEADING"),
    (2051, "INSSTDEV"),
];

/// Name of a log id (`42` → `"BESTPOS"`), for the ids in the common table.
pub fn log_name(id: u16) -> Option<&'static str> {
    LOG_NAMES.iter().find(|(i, _)| *i == id).map(|(_, n)| *n)
}

/// Id of a log name (`"BESTPOS"` → `42`), for the names in the common table.
pub fn log_id(name: &str) -> Option<u16> {
    LOG_NAMES.iter().find(|(_, n)| *n == name).map(|(i, _)| *i)
}

pub(crate) const CRC_TABLE: [u32; 256] = {
    let mut table = [0u32; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = i as u32;
        let mut k = 0;
        while k < 8 {
            c = if c & 1 != 0 {
                0xEDB8_8320 ^ (c >> 1)
            } else {
                c >> 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
};

/// NovAtel's CRC-32 of `bytes` (reflected 0xEDB88320, initial 0, no final XOR).
///
/// ```
/// // Without the initial and final inversion of the standard CRC-32, the
/// // empty input has CRC 0.
/// assert_eq!(sensors::novatel::crc32(b""), 0);
/// ```
pub fn crc32(bytes: &[u8]) -> u32 {
    bytes.iter().fold(0u32, |crc, &b| {
        (crc >> 8) ^ CRC_TABLE[((crc ^ u32::from(b)) & 0xFF) as usize]
    })
}

/// How a log was encoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Binary with the 28-byte long header (`AA 44 12`).
    Binary,
    /// Binary with the 12-byte short header (`AA 44 13`).
    ShortBinary,
    /// ASCII (`#NAMEA,…;…*crc`).
    Ascii,
}

/// GPS reference time status names and codes (header field "time status").
const TIME_STATUS: &[(u8, &str)] = &[
    (20, "UNKNOWN"),
    (60, "APPROXIMATE"),
    (80, "COARSEADJUSTING"),
    (100, "COARSE"),
    (120, "COARSESTEERING"),
    (130, "FREEWHEELING"),
    (140, "FINEADJUSTING"),
    (160, "FINE"),
    (170, "FINEBACKUPSTEERING"),
    (180, "FINESTEERING"),
    (200, "SATTIME"),
];

/// The header fields common to every encoding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Header<'a> {
    /// How the log was encoded.
    pub encoding: Encoding,
    /// Message id (binary); for ASCII the id of its name when the name is in
    /// the common table.
    pub message_id: Option<u16>,
    /// ASCII log name without its trailing `A` (e.g. `BESTPOS`); `None` for binary.
    pub ascii_name: Option<&'a str>,
    /// Serial port code (binary; 0 for ASCII and short headers).
    pub port: u8,
    /// Sequence number (0 for short headers).
    pub sequence: u16,
    /// GPS reference time status code (20 UNKNOWN … 180 FINESTEERING; 0 for short headers).
    pub time_status: u8,
    /// GPS week number (full, not modulo 1024).
    pub week: u16,
    /// Milliseconds of the GPS week.
    pub gps_ms: u32,
    /// Receiver status word (0 for short headers).
    pub receiver_status: u32,
}

impl<'a> Header<'a> {
    /// Log name: from the id table for binary, from the text for ASCII.
    pub fn name(&self) -> Option<&'a str> {
        match self.ascii_name {
            Some(n) => Some(n),
            None => self.message_id.and_then(log_name),
        }
    }

    /// GPS time of the log, seconds since the GPS epoch.
    pub fn gps_time_s(&self) -> f64 {
        gps_seconds_from_week_tow(u32::from(self.week), f64::from(self.gps_ms) / 1000.0)
    }

    /// GPS time of the log as a [`Timestamp`].
    pub fn gps_time(&self) -> Timestamp {
        Timestamp::gps(self.gps_time_s())
    }

    /// Whether the header time is usable (week set and status not UNKNOWN).
    pub fn has_time(&self) -> bool {
        self.week != 0 && self.time_status != 20
    }
}

/// One CRC-valid log, borrowing from the input.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Message<'a> {
    /// Byte offset of the sync byte (or `#`) in the input.
    pub offset: u64,
    /// The header.
    pub header: Header<'a>,
    /// The body: binary bytes, or the ASCII text between `;` and `*`.
    pub body: &'a [u8],
    /// The whole log as framed: sync to CRC (ASCII: `#` to the CRC digits and
    /// the line end when present).
    pub raw: &'a [u8],
}

type Candidate<'a> = crate::framing::Candidate<Message<'a>>;

fn le_u16(b: &[u8], at: usize) -> Option<u16> {
    Some(u16::from_le_bytes(
        b.get(at..at.checked_add(2)?)?.try_into().ok()?,
    ))
}
fn le_u32(b: &[u8], at: usize) -> Option<u32> {
    Some(u32::from_le_bytes(
        b.get(at..at.checked_add(4)?)?.try_into().ok()?,
    ))
}
fn le_f32(b: &[u8], at: usize) -> Option<f32> {
    le_u32(b, at).map(f32::from_bits)
}
fn le_f64(b: &[u8], at: usize) -> Option<f64> {
    Some(f64::from_le_bytes(
        b.get(at..at.checked_add(8)?)?.try_into().ok()?,
    ))
}

fn binary_candidate<'a>(
    bytes: &'a [u8],
    pos: usize,
    crcs: &mut SegmentCrc<NovatelCrc32>,
) -> Candidate<'a> {
    let rest = &bytes[pos..];
    if rest.len() < 4 {
        return if rest.iter().zip(SYNC_LONG).all(|(a, b)| *a == b)
            || rest.iter().zip(SYNC_SHORT).all(|(a, b)| *a == b)
        {
            Candidate::Incomplete
        } else {
            Candidate::NotAFrame
        };
    }
    let short = match rest[..3] {
        [0xAA, 0x44, 0x12] => false,
        [0xAA, 0x44, 0x13] => true,
        _ => return Candidate::NotAFrame,
    };
    let (header_len, body_len) = if short {
        (SHORT_HEADER_LEN, usize::from(rest[3]))
    } else {
        let hl = usize::from(rest[3]);
        if hl < LONG_HEADER_LEN {
            return Candidate::NotAFrame;
        }
        match le_u16(rest, 8) {
            Some(l) => (hl, usize::from(l)),
            None => return Candidate::Incomplete,
        }
    };
    let total = header_len + body_len + 4;
    if rest.len() < total {
        return Candidate::Incomplete;
    }
    let stored = le_u32(rest, header_len + body_len).unwrap_or(0);
    if crcs.crc(bytes, pos, pos + header_len + body_len) != stored {
        return Candidate::BadChecksum;
    }
    let h = &rest[..header_len];
    let header = if short {
        Header {
            encoding: Encoding::ShortBinary,
            message_id: le_u16(h, 4),
            ascii_name: None,
            port: 0,
            sequence: 0,
            time_status: 0,
            week: le_u16(h, 6).unwrap_or(0),
            gps_ms: le_u32(h, 8).unwrap_or(0),
            receiver_status: 0,
        }
    } else {
        Header {
            encoding: Encoding::Binary,
            message_id: le_u16(h, 4),
            ascii_name: None,
            port: h[7],
            sequence: le_u16(h, 10).unwrap_or(0),
            time_status: h[13],
            week: le_u16(h, 14).unwrap_or(0),
            gps_ms: le_u32(h, 16).unwrap_or(0),
            receiver_status: le_u32(h, 20).unwrap_or(0),
        }
    };
    let msg = Message {
        offset: pos as u64,
        header,
        body: &rest[header_len..header_len + body_len],
        raw: &rest[..total],
    };
    Candidate::Frame(msg, total)
}

fn hex_u32(digits: &[u8]) -> Option<u32> {
    if digits.is_empty() || digits.len() > 8 {
        return None;
    }
    digits.iter().try_fold(0u32, |acc, &d| {
        let v = (d as char).to_digit(16)?;
        Some((acc << 4) | v)
    })
}

fn parse_ascii_header(text: &str) -> Option<Header<'_>> {
    let mut f = text.split(',');
    let name = f.next()?;
    let name = name.strip_suffix('A').unwrap_or(name);
    if name.is_empty() {
        return None;
    }
    let _port = f.next()?;
    let sequence: u16 = f.next()?.parse().ok()?;
    let _idle: f32 = f.next()?.parse().ok()?;
    let status_name = f.next()?;
    let time_status = TIME_STATUS
        .iter()
        .find(|(_, n)| *n == status_name)
        .map_or(0, |(c, _)| *c);
    let week: u16 = f.next()?.parse().ok()?;
    let seconds: f64 = f.next()?.parse().ok()?;
    if !(0.0..crate::time::SECONDS_PER_WEEK).contains(&seconds) {
        return None;
    }
    let receiver_status = hex_u32(f.next()?.as_bytes())?;
    Some(Header {
        encoding: Encoding::Ascii,
        message_id: log_id(name),
        ascii_name: Some(name),
        port: 0,
        sequence,
        time_status,
        week,
        gps_ms: (seconds * 1000.0).round() as u32,
        receiver_status,
    })
}

/// `examined` counts the bytes looked at (scan for `*`, CRC digits, CRC).
fn ascii_candidate<'a>(bytes: &'a [u8], pos: usize, examined: &mut u64) -> Candidate<'a> {
    let rest = &bytes[pos..];
    let mut star = None;
    for (i, &b) in rest.iter().enumerate().skip(1) {
        *examined += 1;
        if i > MAX_ASCII_LEN {
            return Candidate::NotAFrame;
        }
        if b == b'*' {
            star = Some(i);
            break;
        }
        if !(0x20..=0x7E).contains(&b) || b == b'#' {
            return Candidate::NotAFrame;
        }
    }
    let Some(star) = star else {
        return Candidate::Incomplete;
    };
    let Some(digits) = rest.get(star + 1..star + 9) else {
        return if rest[star + 1..].iter().all(u8::is_ascii_hexdigit) {
            Candidate::Incomplete
        } else {
            Candidate::NotAFrame
        };
    };
    let Some(stored) = hex_u32(digits) else {
        return Candidate::NotAFrame;
    };
    let text = &rest[1..star];
    *examined += (text.len() + digits.len()) as u64;
    if crc32(text) != stored {
        return Candidate::BadChecksum;
    }
    // All bytes are printable ASCII, so this cannot fail.
    let Ok(text) = std::str::from_utf8(text) else {
        return Candidate::NotAFrame;
    };
    let Some((head, _)) = text.split_once(';') else {
        return Candidate::NotAFrame;
    };
    let Some(header) = parse_ascii_header(head) else {
        return Candidate::NotAFrame;
    };
    let mut total = star + 9;
    if rest.get(total..total + 2) == Some(b"\r\n") {
        total += 2;
    } else if rest.get(total) == Some(&b'\n') {
        total += 1;
    }
    let msg = Message {
        offset: pos as u64,
        header,
        body: &rest[1 + head.len() + 1..star],
        raw: &rest[..total],
    };
    Candidate::Frame(msg, total)
}

/// Cuts a byte stream into CRC-valid NovAtel logs (binary and ASCII
/// interleaved), resynchronising one byte at a time.
///
/// [`Framer::stats`] is complete once the iterator has returned `None`.
#[derive(Debug, Clone)]
pub struct Framer<'a> {
    scan: Resync<'a>,
    /// CRCs of binary candidates, each input byte run through the table once.
    crcs: SegmentCrc<NovatelCrc32>,
    /// Bytes the ASCII candidates looked at.
    ascii_examined: u64,
}

impl<'a> Framer<'a> {
    /// A framer over a whole stream.
    pub fn new(bytes: &'a [u8]) -> Self {
        Framer {
            scan: Resync::new(bytes),
            crcs: SegmentCrc::default(),
            ascii_examined: 0,
        }
    }

    /// A framer over bytes that more will follow: it stops at the first
    /// incomplete frame instead of looking for frames inside it.
    pub(crate) fn incremental(bytes: &'a [u8]) -> Self {
        Framer {
            scan: Resync::incremental(bytes),
            crcs: SegmentCrc::default(),
            ascii_examined: 0,
        }
    }

    /// Counts so far (final once iteration has ended).
    pub fn stats(&self) -> FramingStats {
        self.scan.stats()
    }

    /// Work done so far: input bytes run through a CRC or looked at by an
    /// ASCII candidate (linear in the input whatever it holds).
    pub fn bytes_examined(&self) -> u64 {
        self.crcs.examined() + self.ascii_examined
    }
}

impl<'a> Iterator for Framer<'a> {
    type Item = Message<'a>;

    fn next(&mut self) -> Option<Message<'a>> {
        self.scan.next_frame(
            |b| b == 0xAA || b == b'#',
            |bytes, pos, _| {
                if bytes[pos] == b'#' {
                    ascii_candidate(bytes, pos, &mut self.ascii_examined)
                } else {
                    binary_candidate(bytes, pos, &mut self.crcs)
                }
            },
        )
    }
}

/// A NovAtel position or velocity type code (`SINGLE` = 16, `NARROW_INT` = 50, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct PositionType(pub u32);

const POSITION_TYPES: &[(u32, &str)] = &[
    (0, "NONE"),
    (1, "FIXEDPOS"),
    (2, "FIXEDHEIGHT"),
    (4, "FLOATCONV"),
    (5, "WIDELANE"),
    (6, "NARROWLANE"),
    (8, "DOPPLER_VELOCITY"),
    (16, "SINGLE"),
    (17, "PSRDIFF"),
    (18, "WAAS"),
    (19, "PROPAGATED"),
    (32, "L1_FLOAT"),
    (33, "IONOFREE_FLOAT"),
    (34, "NARROW_FLOAT"),
    (48, "L1_INT"),
    (49, "WIDE_INT"),
    (50, "NARROW_INT"),
    (51, "RTK_DIRECT_INS"),
    (52, "INS_SBAS"),
    (53, "INS_PSRSP"),
    (54, "INS_PSRDIFF"),
    (55, "INS_RTKFLOAT"),
    (56, "INS_RTKFIXED"),
    (68, "PPP_CONVERGING"),
    (69, "PPP"),
    (70, "OPERATIONAL"),
    (71, "WARNING"),
    (72, "OUT_OF_BOUNDS"),
    (73, "INS_PPP_CONVERGING"),
    (74, "INS_PPP"),
    (77, "PPP_BASIC_CONVERGING"),
    (78, "PPP_BASIC"),
    (79, "INS_PPP_BASIC"),
    (80, "INS_PPP_BASIC_CONVERGING"),
];

impl PositionType {
    /// The reference's name of the type, when known.
    pub fn name(self) -> Option<&'static str> {
        POSITION_TYPES
            .iter()
            .find(|(c, _)| *c == self.0)
            .map(|(_, n)| *n)
    }

    /// The type of a name (`"NARROW_INT"` → 50).
    pub fn from_name(name: &str) -> Option<Self> {
        POSITION_TYPES
            .iter()
            .find(|(_, n)| *n == name)
            .map(|(c, _)| PositionType(*c))
    }

    /// The pipeline's fix quality of this type.
    ///
    /// `*_INT` and `INS_RTKFIXED` → RTK fixed; `*_FLOAT`, `FLOATCONV`,
    /// `WIDELANE`, `NARROWLANE`, `RTK_DIRECT_INS`, `INS_RTKFLOAT` → RTK float;
    /// `PSRDIFF`, `INS_PSRDIFF` and converged PPP → DGNSS; `WAAS`, `INS_SBAS`
    /// → SBAS; `SINGLE`, `INS_PSRSP` and converging PPP → SPP; `PROPAGATED` →
    /// dead reckoning; `NONE`, `FIXEDPOS`/`FIXEDHEIGHT` (entered, not
    /// measured), velocity-only and unknown types → none.
    pub fn fix_quality(self) -> FixQuality {
        match self.0 {
            48 | 49 | 50 | 56 => FixQuality::RtkFixed,
            4 | 5 | 6 | 32 | 33 | 34 | 51 | 55 => FixQuality::RtkFloat,
            17 | 54 | 69 | 74 | 78 | 79 => FixQuality::Dgnss,
            18 | 52 => FixQuality::Sbas,
            16 | 53 | 68 | 73 | 77 | 80 => FixQuality::Spp,
            19 => FixQuality::DeadReckoning,
            _ => FixQuality::None,
        }
    }
}

const SOLUTION_STATUS: &[(u32, &str)] = &[
    (0, "SOL_COMPUTED"),
    (1, "INSUFFICIENT_OBS"),
    (2, "NO_CONVERGENCE"),
    (3, "SINGULARITY"),
    (4, "COV_TRACE"),
    (5, "TEST_DIST"),
    (6, "COLD_START"),
    (7, "V_H_LIMIT"),
    (8, "VARIANCE"),
    (9, "RESIDUALS"),
    (13, "INTEGRITY_WARNING"),
    (18, "PENDING"),
    (19, "INVALID_FIX"),
    (20, "UNAUTHORIZED"),
    (22, "INVALID_RATE"),
];

const INS_STATUS: &[(u32, &str)] = &[
    (0, "INS_INACTIVE"),
    (1, "INS_ALIGNING"),
    (2, "INS_HIGH_VARIANCE"),
    (3, "INS_SOLUTION_GOOD"),
    (6, "INS_SOLUTION_FREE"),
    (7, "INS_ALIGNMENT_COMPLETE"),
    (8, "DETERMINING_ORIENTATION"),
    (9, "WAITING_INITIALPOS"),
    (10, "WAITING_AZIMUTH"),
    (11, "INITIALIZING_BIASES"),
    (12, "MOTION_DETECT"),
    (14, "WAITING_ALIGNMENTORIENTATION"),
];

const CLOCK_STATUS: &[(u32, &str)] = &[
    (0, "VALID"),
    (1, "CONVERGING"),
    (2, "ITERATING"),
    (3, "INVALID"),
];
const UTC_STATUS: &[(u32, &str)] = &[(0, "INVALID"), (1, "VALID"), (2, "WARNING")];
/// Datum code of WGS84 in NovAtel's datum table.
pub const DATUM_WGS84: u32 = 61;

fn code_name(table: &[(u32, &'static str)], code: u32) -> Option<&'static str> {
    table.iter().find(|(c, _)| *c == code).map(|(_, n)| *n)
}
fn name_code(table: &[(u32, &'static str)], name: &str) -> Option<u32> {
    table
        .iter()
        .find(|(_, n)| n.eq_ignore_ascii_case(name))
        .map(|(c, _)| *c)
}

/// Whether an INS status code means the INS is navigating (HIGH_VARIANCE,
/// SOLUTION_GOOD, SOLUTION_FREE, ALIGNMENT_COMPLETE).
pub fn ins_status_navigating(status: u32) -> bool {
    matches!(status, 2 | 3 | 6 | 7)
}

/// BESTPOS (42): best available position. Body 72 bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BestPos {
    /// Solution status code (0 = SOL_COMPUTED).
    pub solution_status: u32,
    /// Position type.
    pub position_type: PositionType,
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Height above mean sea level, metres.
    pub height_msl_m: f64,
    /// Undulation (geoid height above the ellipsoid), metres.
    pub undulation_m: f32,
    /// Datum code (61 = WGS84).
    pub datum_id: u32,
    /// Latitude standard deviation, metres.
    pub lat_sigma_m: f32,
    /// Longitude standard deviation, metres.
    pub lon_sigma_m: f32,
    /// Height standard deviation, metres.
    pub height_sigma_m: f32,
    /// Base station id (4 characters, NUL padded).
    pub base_station_id: [u8; 4],
    /// Differential age, seconds.
    pub diff_age_s: f32,
    /// Solution age, seconds.
    pub solution_age_s: f32,
    /// Satellites tracked.
    pub satellites_tracked: u8,
    /// Satellites used in the solution.
    pub satellites_used: u8,
    /// Satellites with L1/E1/B1 signals used.
    pub satellites_l1_used: u8,
    /// Satellites with multi-frequency signals used.
    pub satellites_multi_used: u8,
    /// Reserved byte.
    pub reserved: u8,
    /// Extended solution status bits.
    pub extended_status: u8,
    /// Galileo and BeiDou signals used mask.
    pub galileo_beidou_mask: u8,
    /// GPS and GLONASS signals used mask.
    pub gps_glonass_mask: u8,
}

impl BestPos {
    /// Body length, bytes.
    pub const BODY_LEN: usize = 72;

    /// Height above the WGS84 ellipsoid: MSL height + undulation, metres.
    pub fn ellipsoidal_height_m(&self) -> f64 {
        self.height_msl_m + f64::from(self.undulation_m)
    }

    /// Fix quality: none unless the solution was computed, else by position type.
    pub fn fix_quality(&self) -> FixQuality {
        if self.solution_status == 0 {
            self.position_type.fix_quality()
        } else {
            FixQuality::None
        }
    }

    /// The normalised fix at `time` (the log's header time). The horizontal
    /// sigma is `sqrt(σlat² + σlon²)`.
    pub fn position_fix(&self, time: Timestamp) -> PositionFix {
        PositionFix {
            time,
            host_receive_ns: None,
            position: FixPosition::Geodetic {
                lat_deg: self.lat_deg,
                lon_deg: self.lon_deg,
                height_m: self.ellipsoidal_height_m(),
            },
            quality: self.fix_quality(),
            sigma_horizontal_m: Some(
                f64::from(self.lat_sigma_m).hypot(f64::from(self.lon_sigma_m)),
            ),
            sigma_vertical_m: Some(f64::from(self.height_sigma_m)),
            satellites: Some(self.satellites_used),
            velocity_ned_m_s: None,
        }
    }
}

/// BESTVEL (99): best available velocity. Body 44 bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BestVel {
    /// Solution status code (0 = SOL_COMPUTED).
    pub solution_status: u32,
    /// Velocity type.
    pub velocity_type: PositionType,
    /// Latency of the velocity time tag, seconds (subtract from the log time).
    pub latency_s: f32,
    /// Differential age, seconds.
    pub age_s: f32,
    /// Horizontal speed over ground, m/s.
    pub horizontal_speed_m_s: f64,
    /// Direction of travel over ground, degrees clockwise from true north.
    pub track_over_ground_deg: f64,
    /// Vertical speed, m/s, positive up.
    pub vertical_speed_m_s: f64,
    /// Reserved float.
    pub reserved: f32,
}

impl BestVel {
    /// Body length, bytes.
    pub const BODY_LEN: usize = 44;

    /// Velocity north, east, down, m/s.
    pub fn velocity_ned_m_s(&self) -> Vector3<f64> {
        let trk = self.track_over_ground_deg.to_radians();
        Vector3::new(
            self.horizontal_speed_m_s * trk.cos(),
            self.horizontal_speed_m_s * trk.sin(),
            -self.vertical_speed_m_s,
        )
    }

    /// GPS seconds the velocity is valid at: the log time minus the latency.
    pub fn valid_time_s(&self, header: &Header<'_>) -> f64 {
        header.gps_time_s() - f64::from(self.latency_s)
    }
}

/// INSPVA (507): INS position, velocity and attitude. Body 88 bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsPva {
    /// GPS week of the solution.
    pub week: u32,
    /// Seconds of the GPS week.
    pub seconds_of_week: f64,
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub height_m: f64,
    /// Velocity north, m/s.
    pub north_m_s: f64,
    /// Velocity east, m/s.
    pub east_m_s: f64,
    /// Velocity up, m/s.
    pub up_m_s: f64,
    /// Roll, degrees: right-handed about the vehicle's forward axis (right side down positive).
    pub roll_deg: f64,
    /// Pitch, degrees: right-handed about the vehicle's right axis (nose up positive).
    pub pitch_deg: f64,
    /// Azimuth, degrees clockwise from true north.
    pub azimuth_deg: f64,
    /// INS status code (3 = INS_SOLUTION_GOOD).
    pub status: u32,
}

fn span_attitude(
    time: Timestamp,
    roll_deg: f64,
    pitch_deg: f64,
    azimuth_deg: f64,
    valid: bool,
) -> AttitudeSample {
    AttitudeSample {
        time,
        host_receive_ns: None,
        orientation: attitude_from_ned_frd_euler(
            roll_deg.to_radians(),
            pitch_deg.to_radians(),
            azimuth_deg.to_radians(),
        ),
        valid,
        angular_rate_flu_rad_s: None,
    }
}

/// SPAN roll, pitch, azimuth (degrees) of a vehicle FLU-in-ENU orientation.
pub fn span_euler_deg_from_attitude(q: &nalgebra::UnitQuaternion<f64>) -> (f64, f64, f64) {
    let (r, p, y) = ned_frd_euler_from_attitude(q);
    let az = y.to_degrees();
    (
        r.to_degrees(),
        p.to_degrees(),
        if az < 0.0 { az + 360.0 } else { az },
    )
}

impl InsPva {
    /// Body length, bytes.
    pub const BODY_LEN: usize = 88;

    /// GPS time of the solution (week and seconds from the body).
    pub fn time(&self) -> Timestamp {
        Timestamp::gps(gps_seconds_from_week_tow(self.week, self.seconds_of_week))
    }

    /// The attitude; valid when the INS is navigating ([`ins_status_navigating`]).
    pub fn attitude(&self) -> AttitudeSample {
        span_attitude(
            self.time(),
            self.roll_deg,
            self.pitch_deg,
            self.azimuth_deg,
            ins_status_navigating(self.status),
        )
    }

    /// The position. INSPVA carries no position type: the quality is dead
    /// reckoning while the INS navigates, none otherwise (a pipeline that
    /// requires RTK should use INSPVAX, which has the type).
    pub fn position_fix(&self) -> PositionFix {
        PositionFix {
            time: self.time(),
            host_receive_ns: None,
            position: FixPosition::Geodetic {
                lat_deg: self.lat_deg,
                lon_deg: self.lon_deg,
                height_m: self.height_m,
            },
            quality: if ins_status_navigating(self.status) {
                FixQuality::DeadReckoning
            } else {
                FixQuality::None
            },
            sigma_horizontal_m: None,
            sigma_vertical_m: None,
            satellites: None,
            velocity_ned_m_s: Some(Vector3::new(self.north_m_s, self.east_m_s, -self.up_m_s)),
        }
    }
}

/// INSPVAX (1465): INSPVA with standard deviations. Body 126 bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InsPvax {
    /// INS status code.
    pub ins_status: u32,
    /// Position type.
    pub position_type: PositionType,
    /// Latitude, degrees north.
    pub lat_deg: f64,
    /// Longitude, degrees east.
    pub lon_deg: f64,
    /// Height above mean sea level, metres.
    pub height_msl_m: f64,
    /// Undulation, metres.
    pub undulation_m: f32,
    /// Velocity north, m/s.
    pub north_m_s: f64,
    /// Velocity east, m/s.
    pub east_m_s: f64,
    /// Velocity up, m/s.
    pub up_m_s: f64,
    /// Roll, degrees (as [`InsPva::roll_deg`]).
    pub roll_deg: f64,
    /// Pitch, degrees.
    pub pitch_deg: f64,
    /// Azimuth, degrees clockwise from north.
    pub azimuth_deg: f64,
    /// Latitude σ, metres.
    pub lat_sigma_m: f32,
    /// Longitude σ, metres.
    pub lon_sigma_m: f32,
    /// Height σ, metres.
    pub height_sigma_m: f32,
    /// North velocity σ, m/s.
    pub north_sigma_m_s: f32,
    /// East velocity σ, m/s.
    pub east_sigma_m_s: f32,
    /// Up velocity σ, m/s.
    pub up_sigma_m_s: f32,
    /// Roll σ, degrees.
    pub roll_sigma_deg: f32,
    /// Pitch σ, degrees.
    pub pitch_sigma_deg: f32,
    /// Azimuth σ, degrees.
    pub azimuth_sigma_deg: f32,
    /// Extended INS status bits.
    pub extended_status: u32,
    /// Seconds since the last ZUPT or position update.
    pub seconds_since_update: u16,
}

impl InsPvax {
    /// Body length, bytes.
    pub const BODY_LEN: usize = 126;

    /// The attitude at `time` (the header time).
    pub fn attitude(&self, time: Timestamp) -> AttitudeSample {
        span_attitude(
            time,
            self.roll_deg,
            self.pitch_deg,
            self.azimuth_deg,
            ins_status_navigating(self.ins_status),
        )
    }

    /// The position at `time`: ellipsoidal height = MSL height + undulation;
    /// quality from the position type while the INS navigates.
    pub fn position_fix(&self, time: Timestamp) -> PositionFix {
        PositionFix {
            time,
            host_receive_ns: None,
            position: FixPosition::Geodetic {
                lat_deg: self.lat_deg,
                lon_deg: self.lon_deg,
                height_m: self.height_msl_m + f64::from(self.undulation_m),
            },
            quality: if ins_status_navigating(self.ins_status) {
                self.position_type.fix_quality()
            } else {
                FixQuality::None
            },
            sigma_horizontal_m: Some(
                f64::from(self.lat_sigma_m).hypot(f64::from(self.lon_sigma_m)),
            ),
            sigma_vertical_m: Some(f64::from(self.height_sigma_m)),
            satellites: None,
            velocity_ned_m_s: Some(Vector3::new(self.north_m_s, self.east_m_s, -self.up_m_s)),
        }
    }
}

/// TIME (101): receiver clock and UTC. Body 44 bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TimeLog {
    /// Clock model status (0 VALID, 1 CONVERGING, 2 ITERATING, 3 INVALID).
    pub clock_status: u32,
    /// Receiver clock offset from GPS time, seconds.
    pub offset_s: f64,
    /// Standard deviation of the offset, seconds.
    pub offset_sigma_s: f64,
    /// UTC − GPS offset, seconds (e.g. −18).
    pub utc_offset_s: f64,
    /// UTC year.
    pub utc_year: u32,
    /// UTC month, 1–12.
    pub utc_month: u8,
    /// UTC day, 1–31.
    pub utc_day: u8,
    /// UTC hour, 0–23.
    pub utc_hour: u8,
    /// UTC minute, 0–59.
    pub utc_minute: u8,
    /// UTC milliseconds of the minute (up to 60999 in a leap second).
    pub utc_ms: u32,
    /// UTC status (0 INVALID, 1 VALID, 2 WARNING).
    pub utc_status: u32,
}

impl TimeLog {
    /// Body length, bytes.
    pub const BODY_LEN: usize = 44;
}

/// A decoded log.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Log {
    /// BESTPOS.
    BestPos(BestPos),
    /// BESTVEL.
    BestVel(BestVel),
    /// INSPVA.
    InsPva(InsPva),
    /// INSPVAX.
    InsPvax(InsPvax),
    /// TIME.
    Time(TimeLog),
}

impl Log {
    /// The log's message id.
    pub fn message_id(&self) -> u16 {
        match self {
            Log::BestPos(_) => ids::BESTPOS,
            Log::BestVel(_) => ids::BESTVEL,
            Log::InsPva(_) => ids::INSPVA,
            Log::InsPvax(_) => ids::INSPVAX,
            Log::Time(_) => ids::TIME,
        }
    }
}

fn malformed(msg: &Message<'_>, reason: String) -> Error {
    Error::Malformed {
        what: "NovAtel log",
        offset: msg.offset,
        reason,
    }
}

struct Body<'b>(&'b [u8]);
impl Body<'_> {
    fn u8(&self, at: usize) -> u8 {
        self.0.get(at).copied().unwrap_or(0)
    }
    fn u16(&self, at: usize) -> u16 {
        le_u16(self.0, at).unwrap_or(0)
    }
    fn u32(&self, at: usize) -> u32 {
        le_u32(self.0, at).unwrap_or(0)
    }
    fn f32(&self, at: usize) -> f32 {
        le_f32(self.0, at).unwrap_or(0.0)
    }
    fn f64(&self, at: usize) -> f64 {
        le_f64(self.0, at).unwrap_or(0.0)
    }
}

/// Decodes the body of a log this module knows; `Ok(None)` for other logs.
///
/// Binary bodies must be at least the documented length (longer bodies from
/// newer firmware are accepted, the extra bytes ignored); ASCII bodies must
/// have the documented field count.
pub fn decode(msg: &Message<'_>) -> Result<Option<Log>> {
    let Some(id) = msg.header.message_id else {
        return Ok(None);
    };
    if msg.header.encoding == Encoding::Ascii {
        return decode_ascii(msg, id);
    }
    let need = match id {
        ids::BESTPOS => BestPos::BODY_LEN,
        ids::BESTVEL => BestVel::BODY_LEN,
        ids::INSPVA => InsPva::BODY_LEN,
        ids::INSPVAX => InsPvax::BODY_LEN,
        ids::TIME => TimeLog::BODY_LEN,
        _ => return Ok(None),
    };
    if msg.body.len() < need {
        return Err(malformed(
            msg,
            format!(
                "body of log {id} is {} bytes, {need} needed",
                msg.body.len()
            ),
        ));
    }
    let b = Body(msg.body);
    Ok(Some(match id {
        ids::BESTPOS => Log::BestPos(BestPos {
            solution_status: b.u32(0),
            position_type: PositionType(b.u32(4)),
            lat_deg: b.f64(8),
            lon_deg: b.f64(16),
            height_msl_m: b.f64(24),
            undulation_m: b.f32(32),
            datum_id: b.u32(36),
            lat_sigma_m: b.f32(40),
            lon_sigma_m: b.f32(44),
            height_sigma_m: b.f32(48),
            base_station_id: [b.u8(52), b.u8(53), b.u8(54), b.u8(55)],
            diff_age_s: b.f32(56),
            solution_age_s: b.f32(60),
            satellites_tracked: b.u8(64),
            satellites_used: b.u8(65),
            satellites_l1_used: b.u8(66),
            satellites_multi_used: b.u8(67),
            reserved: b.u8(68),
            extended_status: b.u8(69),
            galileo_beidou_mask: b.u8(70),
            gps_glonass_mask: b.u8(71),
        }),
        ids::BESTVEL => Log::BestVel(BestVel {
            solution_status: b.u32(0),
            velocity_type: PositionType(b.u32(4)),
            latency_s: b.f32(8),
            age_s: b.f32(12),
            horizontal_speed_m_s: b.f64(16),
            track_over_ground_deg: b.f64(24),
            vertical_speed_m_s: b.f64(32),
            reserved: b.f32(40),
        }),
        ids::INSPVA => Log::InsPva(InsPva {
            week: b.u32(0),
            seconds_of_week: b.f64(4),
            lat_deg: b.f64(12),
            lon_deg: b.f64(20),
            height_m: b.f64(28),
            north_m_s: b.f64(36),
            east_m_s: b.f64(44),
            up_m_s: b.f64(52),
            roll_deg: b.f64(60),
            pitch_deg: b.f64(68),
            azimuth_deg: b.f64(76),
            status: b.u32(84),
        }),
        ids::INSPVAX => Log::InsPvax(InsPvax {
            ins_status: b.u32(0),
            position_type: PositionType(b.u32(4)),
            lat_deg: b.f64(8),
            lon_deg: b.f64(16),
            height_msl_m: b.f64(24),
            undulation_m: b.f32(32),
            north_m_s: b.f64(36),
            east_m_s: b.f64(44),
            up_m_s: b.f64(52),
            roll_deg: b.f64(60),
            pitch_deg: b.f64(68),
            azimuth_deg: b.f64(76),
            lat_sigma_m: b.f32(84),
            lon_sigma_m: b.f32(88),
            height_sigma_m: b.f32(92),
            north_sigma_m_s: b.f32(96),
            east_sigma_m_s: b.f32(100),
            up_sigma_m_s: b.f32(104),
            roll_sigma_deg: b.f32(108),
            pitch_sigma_deg: b.f32(112),
            azimuth_sigma_deg: b.f32(116),
            extended_status: b.u32(120),
            seconds_since_update: b.u16(124),
        }),
        _ => Log::Time(TimeLog {
            clock_status: b.u32(0),
            offset_s: b.f64(4),
            offset_sigma_s: b.f64(12),
            utc_offset_s: b.f64(20),
            utc_year: b.u32(28),
            utc_month: b.u8(32),
            utc_day: b.u8(33),
            utc_hour: b.u8(34),
            utc_minute: b.u8(35),
            utc_ms: b.u32(36),
            utc_status: b.u32(40),
        }),
    }))
}

/// Field reader over an ASCII body; errors name the field index.
struct Fields<'b, 'm> {
    it: std::str::Split<'b, char>,
    index: usize,
    msg: &'m Message<'b>,
}

impl<'b> Fields<'b, '_> {
    fn raw(&mut self) -> Result<&'b str> {
        let i = self.index;
        self.index += 1;
        self.it.next().ok_or_else(|| self.err(i, "missing"))
    }
    fn err(&self, i: usize, why: &str) -> Error {
        Error::Malformed {
            what: "NovAtel ASCII log",
            offset: self.msg.offset,
            reason: format!("body field {i}: {why}"),
        }
    }
    fn num<T: std::str::FromStr>(&mut self) -> Result<T> {
        let i = self.index;
        let s = self.raw()?;
        s.trim().parse().map_err(|_| self.err(i, "not a number"))
    }
    fn hex(&mut self) -> Result<u32> {
        let i = self.index;
        let s = self.raw()?;
        hex_u32(s.trim().as_bytes()).ok_or_else(|| self.err(i, "not hexadecimal"))
    }
    fn named(&mut self, table: &[(u32, &'static str)]) -> Result<u32> {
        let i = self.index;
        let s = self.raw()?;
        name_code(table, s.trim()).ok_or_else(|| self.err(i, "unknown enumeration name"))
    }
    fn position_type(&mut self) -> Result<PositionType> {
        let i = self.index;
        let s = self.raw()?;
        PositionType::from_name(s.trim()).ok_or_else(|| self.err(i, "unknown position type"))
    }
    fn end(&mut self) -> Result<()> {
        if self.it.next().is_some() {
            Err(self.err(self.index, "more fields than expected"))
        } else {
            Ok(())
        }
    }
}

fn decode_ascii(msg: &Message<'_>, id: u16) -> Result<Option<Log>> {
    if !matches!(
        id,
        ids::BESTPOS | ids::BESTVEL | ids::INSPVA | ids::INSPVAX | ids::TIME
    ) {
        return Ok(None);
    }
    let text =
        std::str::from_utf8(msg.body).map_err(|_| malformed(msg, "body is not text".into()))?;
    let mut f = Fields {
        it: text.split(','),
        index: 0,
        msg,
    };
    let log = match id {
        ids::BESTPOS => {
            let solution_status = f.named(SOLUTION_STATUS)?;
            let position_type = f.position_type()?;
            let lat_deg = f.num()?;
            let lon_deg = f.num()?;
            let height_msl_m = f.num()?;
            let undulation_m = f.num()?;
            let i = f.index;
            let datum = f.raw()?;
            let datum_id = if datum.trim() == "WGS84" {
                DATUM_WGS84
            } else {
                return Err(f.err(i, "datum is not WGS84"));
            };
            let lat_sigma_m = f.num()?;
            let lon_sigma_m = f.num()?;
            let height_sigma_m = f.num()?;
            let id_text = f.raw()?.trim().trim_matches('"').as_bytes();
            let mut base_station_id = [0u8; 4];
            for (d, s) in base_station_id.iter_mut().zip(id_text) {
                *d = *s;
            }
            let bp = BestPos {
                solution_status,
                position_type,
                lat_deg,
                lon_deg,
                height_msl_m,
                undulation_m,
                datum_id,
                lat_sigma_m,
                lon_sigma_m,
                height_sigma_m,
                base_station_id,
                diff_age_s: f.num()?,
                solution_age_s: f.num()?,
                satellites_tracked: f.num()?,
                satellites_used: f.num()?,
                satellites_l1_used: f.num()?,
                satellites_multi_used: f.num()?,
                reserved: f.hex()? as u8,
                extended_status: f.hex()? as u8,
                galileo_beidou_mask: f.hex()? as u8,
                gps_glonass_mask: f.hex()? as u8,
            };
            Log::BestPos(bp)
        }
        ids::BESTVEL => Log::BestVel(BestVel {
            solution_status: f.named(SOLUTION_STATUS)?,
            velocity_type: f.position_type()?,
            latency_s: f.num()?,
            age_s: f.num()?,
            horizontal_speed_m_s: f.num()?,
            track_over_ground_deg: f.num()?,
            vertical_speed_m_s: f.num()?,
            reserved: f.num()?,
        }),
        ids::INSPVA => Log::InsPva(InsPva {
            week: f.num()?,
            seconds_of_week: f.num()?,
            lat_deg: f.num()?,
            lon_deg: f.num()?,
            height_m: f.num()?,
            north_m_s: f.num()?,
            east_m_s: f.num()?,
            up_m_s: f.num()?,
            roll_deg: f.num()?,
            pitch_deg: f.num()?,
            azimuth_deg: f.num()?,
            status: f.named(INS_STATUS)?,
        }),
        ids::INSPVAX => Log::InsPvax(InsPvax {
            ins_status: f.named(INS_STATUS)?,
            position_type: f.position_type()?,
            lat_deg: f.num()?,
            lon_deg: f.num()?,
            height_msl_m: f.num()?,
            undulation_m: f.num()?,
            north_m_s: f.num()?,
            east_m_s: f.num()?,
            up_m_s: f.num()?,
            roll_deg: f.num()?,
            pitch_deg: f.num()?,
            azimuth_deg: f.num()?,
            lat_sigma_m: f.num()?,
            lon_sigma_m: f.num()?,
            height_sigma_m: f.num()?,
            north_sigma_m_s: f.num()?,
            east_sigma_m_s: f.num()?,
            up_sigma_m_s: f.num()?,
            roll_sigma_deg: f.num()?,
            pitch_sigma_deg: f.num()?,
            azimuth_sigma_deg: f.num()?,
            extended_status: f.hex()?,
            seconds_since_update: f.num()?,
        }),
        _ => Log::Time(TimeLog {
            clock_status: f.named(CLOCK_STATUS)?,
            offset_s: f.num()?,
            offset_sigma_s: f.num()?,
            utc_offset_s: f.num()?,
            utc_year: f.num()?,
            utc_month: f.num()?,
            utc_day: f.num()?,
            utc_hour: f.num()?,
            utc_minute: f.num()?,
            utc_ms: f.num()?,
            utc_status: f.named(UTC_STATUS)?,
        }),
    };
    f.end()?;
    Ok(Some(log))
}

/// Header fields an encoder writes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct HeaderFields {
    /// GPS week.
    pub week: u16,
    /// Milliseconds of the GPS week.
    pub gps_ms: u32,
    /// Sequence number.
    pub sequence: u16,
    /// Time status code (180 = FINESTEERING).
    pub time_status: u8,
    /// Receiver status word.
    pub receiver_status: u32,
    /// Port code (binary only; ASCII always writes `COM1`).
    pub port: u8,
}

impl HeaderFields {
    /// Header fields for a GPS time in seconds, FINESTEERING.
    pub fn at_gps_seconds(gps_s: f64) -> Self {
        let (week, tow) = crate::time::week_tow_from_gps_seconds(gps_s);
        HeaderFields {
            week: week as u16,
            gps_ms: (tow * 1000.0).round() as u32,
            time_status: 180,
            ..Default::default()
        }
    }
}

/// Writes the binary body of a log (little-endian) to `out`.
pub fn encode_body(log: &Log, out: &mut Vec<u8>) {
    fn f32s(out: &mut Vec<u8>, v: &[f32]) {
        v.iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    }
    fn f64s(out: &mut Vec<u8>, v: &[f64]) {
        v.iter()
            .for_each(|x| out.extend_from_slice(&x.to_le_bytes()));
    }
    match log {
        Log::BestPos(p) => {
            out.extend_from_slice(&p.solution_status.to_le_bytes());
            out.extend_from_slice(&p.position_type.0.to_le_bytes());
            f64s(out, &[p.lat_deg, p.lon_deg, p.height_msl_m]);
            f32s(out, &[p.undulation_m]);
            out.extend_from_slice(&p.datum_id.to_le_bytes());
            f32s(out, &[p.lat_sigma_m, p.lon_sigma_m, p.height_sigma_m]);
            out.extend_from_slice(&p.base_station_id);
            f32s(out, &[p.diff_age_s, p.solution_age_s]);
            out.extend_from_slice(&[
                p.satellites_tracked,
                p.satellites_used,
                p.satellites_l1_used,
                p.satellites_multi_used,
                p.reserved,
                p.extended_status,
                p.galileo_beidou_mask,
                p.gps_glonass_mask,
            ]);
        }
        Log::BestVel(v) => {
            out.extend_from_slice(&v.solution_status.to_le_bytes());
            out.extend_from_slice(&v.velocity_type.0.to_le_bytes());
            f32s(out, &[v.latency_s, v.age_s]);
            f64s(
                out,
                &[
                    v.horizontal_speed_m_s,
                    v.track_over_ground_deg,
                    v.vertical_speed_m_s,
                ],
            );
            f32s(out, &[v.reserved]);
        }
        Log::InsPva(a) => {
            out.extend_from_slice(&a.week.to_le_bytes());
            f64s(
                out,
                &[
                    a.seconds_of_week,
                    a.lat_deg,
                    a.lon_deg,
                    a.height_m,
                    a.north_m_s,
                    a.east_m_s,
                    a.up_m_s,
                    a.roll_deg,
                    a.pitch_deg,
                    a.azimuth_deg,
                ],
            );
            out.extend_from_slice(&a.status.to_le_bytes());
        }
        Log::InsPvax(a) => {
            out.extend_from_slice(&a.ins_status.to_le_bytes());
            out.extend_from_slice(&a.position_type.0.to_le_bytes());
            f64s(out, &[a.lat_deg, a.lon_deg, a.height_msl_m]);
            f32s(out, &[a.undulation_m]);
            f64s(
                out,
                &[
                    a.north_m_s,
                    a.east_m_s,
                    a.up_m_s,
                    a.roll_deg,
                    a.pitch_deg,
                    a.azimuth_deg,
                ],
            );
            f32s(
                out,
                &[
                    a.lat_sigma_m,
                    a.lon_sigma_m,
                    a.height_sigma_m,
                    a.north_sigma_m_s,
                    a.east_sigma_m_s,
                    a.up_sigma_m_s,
                    a.roll_sigma_deg,
                    a.pitch_sigma_deg,
                    a.azimuth_sigma_deg,
                ],
            );
            out.extend_from_slice(&a.extended_status.to_le_bytes());
            out.extend_from_slice(&a.seconds_since_update.to_le_bytes());
        }
        Log::Time(t) => {
            out.extend_from_slice(&t.clock_status.to_le_bytes());
            f64s(out, &[t.offset_s, t.offset_sigma_s, t.utc_offset_s]);
            out.extend_from_slice(&t.utc_year.to_le_bytes());
            out.extend_from_slice(&[t.utc_month, t.utc_day, t.utc_hour, t.utc_minute]);
            out.extend_from_slice(&t.utc_ms.to_le_bytes());
            out.extend_from_slice(&t.utc_status.to_le_bytes());
        }
    }
}

/// Appends a binary long-header log with any message id and body, with its CRC.
///
/// Returns an error if the body is longer than 65535 bytes.
pub fn encode_binary_raw(
    message_id: u16,
    header: &HeaderFields,
    body: &[u8],
    out: &mut Vec<u8>,
) -> Result<()> {
    let len = u16::try_from(body.len()).map_err(|_| Error::Malformed {
        what: "NovAtel encoder",
        offset: 0,
        reason: format!("body of {} bytes exceeds 65535", body.len()),
    })?;
    let start = out.len();
    out.extend_from_slice(&SYNC_LONG);
    out.push(LONG_HEADER_LEN as u8);
    out.extend_from_slice(&message_id.to_le_bytes());
    out.push(0); // message type: binary, original
    out.push(header.port);
    out.extend_from_slice(&len.to_le_bytes());
    out.extend_from_slice(&header.sequence.to_le_bytes());
    out.push(0); // idle time
    out.push(header.time_status);
    out.extend_from_slice(&header.week.to_le_bytes());
    out.extend_from_slice(&header.gps_ms.to_le_bytes());
    out.extend_from_slice(&header.receiver_status.to_le_bytes());
    out.extend_from_slice(&0u16.to_le_bytes()); // reserved
    out.extend_from_slice(&0u16.to_le_bytes()); // software version
    out.extend_from_slice(body);
    let crc = crc32(&out[start..]);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// Appends a decoded log as a binary long-header log with its CRC.
///
/// ```
/// use sensors::novatel::{encode_binary, decode, Framer, HeaderFields, Log, BestVel, PositionType};
/// let vel = BestVel { solution_status: 0, velocity_type: PositionType(50), latency_s: 0.0, age_s: 0.0,
///     horizontal_speed_m_s: 1.5, track_over_ground_deg: 90.0, vertical_speed_m_s: 0.0, reserved: 0.0 };
/// let mut out = Vec::new();
/// encode_binary(&Log::BestVel(vel), &HeaderFields::at_gps_seconds(1.3e9), &mut out);
/// let msg = Framer::new(&out).next().unwrap();
/// assert_eq!(decode(&msg).unwrap(), Some(Log::BestVel(vel)));
/// ```
pub fn encode_binary(log: &Log, header: &HeaderFields, out: &mut Vec<u8>) {
    let mut body = Vec::with_capacity(InsPvax::BODY_LEN);
    encode_body(log, &mut body);
    // Bodies of the decoded logs are at most 126 bytes: this cannot fail.
    let _ = encode_binary_raw(log.message_id(), header, &body, out);
}

/// Appends a decoded log as an ASCII log (`#NAMEA,COM1,…;…*crc\r\n`).
///
/// Floating-point fields are written in Rust's shortest round-trip form, so
/// decoding gives back the same values.
pub fn encode_ascii(log: &Log, header: &HeaderFields, out: &mut Vec<u8>) {
    use std::fmt::Write;
    let name = log_name(log.message_id()).unwrap_or("UNKNOWN");
    let status = TIME_STATUS
        .iter()
        .find(|(c, _)| *c == header.time_status)
        .map_or("UNKNOWN", |(_, n)| *n);
    let mut s = String::with_capacity(256);
    let _ = write!(
        s,
        "{name}A,COM1,{},0.0,{status},{},{}.{:03},{:08x},0000,0;",
        header.sequence,
        header.week,
        header.gps_ms / 1000,
        header.gps_ms % 1000,
        header.receiver_status
    );
    let sol = |c: u32| code_name(SOLUTION_STATUS, c).unwrap_or("SOL_COMPUTED");
    let pt = |p: PositionType| p.name().unwrap_or("NONE");
    let ins = |c: u32| code_name(INS_STATUS, c).unwrap_or("INS_INACTIVE");
    let _ = match log {
        Log::BestPos(p) => {
            let id: String = p
                .base_station_id
                .iter()
                .take_while(|b| **b != 0)
                .map(|b| *b as char)
                .collect();
            write!(
                s,
                "{},{},{},{},{},{},WGS84,{},{},{},\"{}\",{},{},{},{},{},{},{:02x},{:02x},{:02x},{:02x}",
                sol(p.solution_status),
                pt(p.position_type),
                p.lat_deg,
                p.lon_deg,
                p.height_msl_m,
                p.undulation_m,
                p.lat_sigma_m,
                p.lon_sigma_m,
                p.height_sigma_m,
                id,
                p.diff_age_s,
                p.solution_age_s,
                p.satellites_tracked,
                p.satellites_used,
                p.satellites_l1_used,
                p.satellites_multi_used,
                p.reserved,
                p.extended_status,
                p.galileo_beidou_mask,
                p.gps_glonass_mask
            )
        }
        Log::BestVel(v) => write!(
            s,
            "{},{},{},{},{},{},{},{}",
            sol(v.solution_status),
            pt(v.velocity_type),
            v.latency_s,
            v.age_s,
            v.horizontal_speed_m_s,
            v.track_over_ground_deg,
            v.vertical_speed_m_s,
            v.reserved
        ),
        Log::InsPva(a) => write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{}",
            a.week,
            a.seconds_of_week,
            a.lat_deg,
            a.lon_deg,
            a.height_m,
            a.north_m_s,
            a.east_m_s,
            a.up_m_s,
            a.roll_deg,
            a.pitch_deg,
            a.azimuth_deg,
            ins(a.status)
        ),
        Log::InsPvax(a) => write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{:08x},{}",
            ins(a.ins_status),
            pt(a.position_type),
            a.lat_deg,
            a.lon_deg,
            a.height_msl_m,
            a.undulation_m,
            a.north_m_s,
            a.east_m_s,
            a.up_m_s,
            a.roll_deg,
            a.pitch_deg,
            a.azimuth_deg,
            a.lat_sigma_m,
            a.lon_sigma_m,
            a.height_sigma_m,
            a.north_sigma_m_s,
            a.east_sigma_m_s,
            a.up_sigma_m_s,
            a.roll_sigma_deg,
            a.pitch_sigma_deg,
            a.azimuth_sigma_deg,
            a.extended_status,
            a.seconds_since_update
        ),
        Log::Time(t) => write!(
            s,
            "{},{},{},{},{},{},{},{},{},{},{}",
            code_name(CLOCK_STATUS, t.clock_status).unwrap_or("INVALID"),
            t.offset_s,
            t.offset_sigma_s,
            t.utc_offset_s,
            t.utc_year,
            t.utc_month,
            t.utc_day,
            t.utc_hour,
            t.utc_minute,
            t.utc_ms,
            code_name(UTC_STATUS, t.utc_status).unwrap_or("INVALID")
        ),
    };
    let crc = crc32(s.as_bytes());
    out.push(b'#');
    out.extend_from_slice(s.as_bytes());
    out.extend_from_slice(format!("*{crc:08x}\r\n").as_bytes());
}

/// Positions and attitudes of a whole NovAtel log.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Navigation {
    /// Position fixes from BESTPOS, INSPVA and INSPVAX, in stream order.
    /// BESTPOS fixes carry the velocity of the BESTVEL of the same epoch.
    pub positions: Vec<PositionFix>,
    /// Attitudes from INSPVA and INSPVAX, in stream order.
    pub attitudes: Vec<AttitudeSample>,
    /// Framing counts.
    pub framing: FramingStats,
}

/// Frames and decodes a whole stream into normalised records.
///
/// Fails on the first CRC-valid log whose body cannot be decoded (the error
/// names its byte offset); noise and bad CRCs are counted, not errors.
pub fn read_navigation(bytes: &[u8]) -> Result<Navigation> {
    let mut nav = Navigation::default();
    let mut framer = Framer::new(bytes);
    let mut pending_vel: Option<(f64, Vector3<f64>)> = None;
    for msg in framer.by_ref() {
        let t = msg.header.gps_time();
        match decode(&msg)? {
            Some(Log::BestPos(p)) => {
                let mut fix = p.position_fix(t);
                if let Some((tv, v)) = pending_vel.take()
                    && (tv - t.seconds).abs() < 1e-3
                {
                    fix.velocity_ned_m_s = Some(v);
                }
                nav.positions.push(fix);
            }
            Some(Log::BestVel(v)) => {
                let vel = v.velocity_ned_m_s();
                match nav.positions.last_mut() {
                    Some(last)
                        if last.velocity_ned_m_s.is_none()
                            && (last.time.seconds - t.seconds).abs() < 1e-3 =>
                    {
                        last.velocity_ned_m_s = Some(vel);
                    }
                    _ => pending_vel = Some((t.seconds, vel)),
                }
            }
            Some(Log::InsPva(a)) => {
                nav.positions.push(a.position_fix());
                nav.attitudes.push(a.attitude());
            }
            Some(Log::InsPvax(a)) => {
                nav.positions.push(a.position_fix(t));
                nav.attitudes.push(a.attitude(t));
            }
            Some(Log::Time(_)) | None => {}
        }
    }
    nav.framing = framer.stats();
    Ok(nav)
}

/// What `lidar-georef info` reports about a NovAtel log (format `novatel`).
///
/// Messages are counted by log name (`BESTPOS`, `PSRDOP2`, …; ids outside the
/// common table as `ID<n>`), with their header GPS times; fixes by quality
/// (BESTPOS, INSPVA, INSPVAX); gaps in the position times.
pub fn summarize(bytes: &[u8]) -> LogSummary {
    let mut s = LogSummary::new("novatel");
    let mut framer = Framer::new(bytes);
    let mut fix_times = Vec::new();
    let mut decode_failures = 0u64;
    for msg in framer.by_ref() {
        let time = msg.header.has_time().then(|| msg.header.gps_time_s());
        match msg.header.name() {
            Some(n) => s.count_message(n, time),
            None => s.count_message(&format!("ID{}", msg.header.message_id.unwrap_or(0)), time),
        }
        match decode(&msg) {
            Ok(Some(Log::BestPos(p))) => {
                s.count_fix(p.fix_quality());
                fix_times.extend(time);
            }
            Ok(Some(Log::InsPva(a))) => {
                let f = a.position_fix();
                s.count_fix(f.quality);
                fix_times.push(f.time.seconds);
            }
            Ok(Some(Log::InsPvax(a))) => {
                s.count_fix(a.position_fix(msg.header.gps_time()).quality);
                fix_times.extend(time);
            }
            Ok(_) => {}
            Err(_) => decode_failures += 1,
        }
    }
    s.framing = framer.stats();
    // A CRC-valid log with an undecodable body is a bad frame for the report.
    s.framing.bad_checksums += decode_failures;
    if s.time_span_s.is_some() {
        s.time_base = Some(TimeBase::Gps);
    }
    s.gaps = LogSummary::find_gaps(&fix_times, 0.0);
    s
}

/// Whether `bytes` look like a NovAtel log: at least two CRC-valid logs in
/// the first 64 KiB (or one log and nothing else).
pub fn looks_like(bytes: &[u8]) -> bool {
    let head = &bytes[..bytes.len().min(64 * 1024)];
    let mut framer = Framer::new(head);
    let frames = framer.by_ref().take(2).count();
    // With fewer than two frames the framer ran to the end: its stats are final.
    frames >= 2 || (frames == 1 && framer.stats().skipped_bytes == 0)
}
