//! Swift Navigation Binary Protocol (SBP) of Piksi and Duro receivers.
//!
//! A frame is `55 | msg type u16 LE | sender u16 LE | len u8 | payload |
//! CRC-16/XMODEM u16 LE`, the CRC over type..payload (preamble excluded).
//!
//! Layers, from bytes to records:
//! - [`SbpFramer`] cuts a byte stream into CRC-valid [`SbpFrame`]s borrowed
//!   from the input. After a bad CRC it resynchronises one byte after the
//!   failed preamble, so a valid frame is never skipped (the `sbp` crate's own
//!   framer loses frames on noisy streams); counts go to [`FramingStats`].
//! - [`SbpNavMessage::decode`] decodes the navigation payloads with the
//!   `sbp` crate: GPS_TIME, UTC_TIME, POS_LLH, BASELINE_NED, VEL_NED and the
//!   legacy Piksi v2 `_DEP_A` set, whose fix-mode codes differ.
//! - [`SbpRecords`] pairs the time of week of positions with the GPS week of
//!   the latest GPS_TIME and emits [`PositionFix`]es with the velocity of the
//!   same epoch attached.
//! - [`encode_frame`] and [`SbpNavMessage::encode_frame`] write frames.
//!
//! ```
//! use sensors::sbp::{encode_frame, SbpFramer};
//! let mut bytes = vec![0x00, 0x55]; // noise, including a false preamble
//! encode_frame(0x0102, 0x42, &[0; 11], &mut bytes).unwrap();
//! let mut framer = SbpFramer::new(&bytes);
//! let frame = framer.next().unwrap();
//! assert_eq!((frame.msg_type(), frame.sender(), frame.offset()), (0x0102, 0x42, 2));
//! assert!(framer.next().is_none());
//! assert_eq!(framer.stats().skipped_bytes, 2);
//! ```

use ::sbp::{Sbp, SbpMessage};
use nalgebra::Vector3;

/// The `sbp` crate's navigation message types wrapped by [`SbpNavMessage`].
pub use ::sbp::messages::navigation::{
    MsgBaselineNed, MsgBaselineNedDepA, MsgGpsTime, MsgGpsTimeDepA, MsgPosLlh, MsgPosLlhDepA,
    MsgUtcTime, MsgVelNed, MsgVelNedDepA,
};

use crate::error::{Error, Result};
use crate::framing::{SegmentCrc, Xmodem16};
use crate::records::{FixPosition, FixQuality, PositionFix, TimeBase, Timestamp};
use crate::stats::{FramingStats, LogSummary};
use crate::time;

/// First byte of every frame.
pub const PREAMBLE: u8 = 0x55;
/// Preamble, type, sender and length bytes.
pub const HEADER_LEN: usize = 6;
/// CRC bytes after the payload.
pub const CRC_LEN: usize = 2;
/// Longest frame: header, 255 payload bytes, CRC.
pub const MAX_FRAME_LEN: usize = HEADER_LEN + 255 + CRC_LEN;

/// MSG_GPS_TIME_DEP_A (Piksi v2).
pub const MSG_GPS_TIME_DEP_A: u16 = 0x0100;
/// MSG_GPS_TIME.
pub const MSG_GPS_TIME: u16 = 0x0102;
/// MSG_UTC_TIME.
pub const MSG_UTC_TIME: u16 = 0x0103;
/// MSG_POS_LLH_DEP_A (Piksi v2).
pub const MSG_POS_LLH_DEP_A: u16 = 0x0201;
/// MSG_BASELINE_NED_DEP_A (Piksi v2).
pub const MSG_BASELINE_NED_DEP_A: u16 = 0x0203;
/// MSG_VEL_NED_DEP_A (Piksi v2).
pub const MSG_VEL_NED_DEP_A: u16 = 0x0205;
/// MSG_POS_LLH.
pub const MSG_POS_LLH: u16 = 0x020A;
/// MSG_BASELINE_NED.
pub const MSG_BASELINE_NED: u16 = 0x020C;
/// MSG_VEL_NED.
pub const MSG_VEL_NED: u16 = 0x020E;

const fn crc_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut i = 0;
    while i < 256 {
        let mut c = (i as u16) << 8;
        let mut k = 0;
        while k < 8 {
            c = if c & 0x8000 != 0 {
                (c << 1) ^ 0x1021
            } else {
                c << 1
            };
            k += 1;
        }
        table[i] = c;
        i += 1;
    }
    table
}
pub(crate) static CRC_TABLE: [u16; 256] = crc_table();

/// CRC-16/XMODEM (polynomial 0x1021, initial value 0, no reflection).
///
/// ```
/// assert_eq!(sensors::sbp::crc16_xmodem(b"123456789"), 0x31C3);
/// ```
pub fn crc16_xmodem(bytes: &[u8]) -> u16 {
    bytes.iter().fold(0u16, |crc, &b| {
        (crc << 8) ^ CRC_TABLE[usize::from(((crc >> 8) as u8) ^ b)]
    })
}

/// One CRC-valid SBP frame, borrowed from the input.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SbpFrame<'a> {
    offset: u64,
    bytes: &'a [u8],
}

impl<'a> SbpFrame<'a> {
    /// Parses exactly one frame (preamble to CRC), e.g. one MCAP `sbp.Frame`
    /// message. `offset` is where it starts in the caller's stream.
    pub fn parse(bytes: &'a [u8], offset: u64) -> Result<Self> {
        const WHAT: &str = "SBP frame";
        if bytes.len() < HEADER_LEN + CRC_LEN {
            return Err(Error::Truncated {
                what: WHAT,
                offset,
                needed: HEADER_LEN + CRC_LEN,
                available: bytes.len(),
            });
        }
        if bytes[0] != PREAMBLE {
            return Err(Error::BadMagic {
                what: WHAT,
                offset,
                found: bytes[0].into(),
            });
        }
        let total = HEADER_LEN + usize::from(bytes[5]) + CRC_LEN;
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
                reason: format!("{} bytes after the CRC", bytes.len() - total),
            });
        }
        let stored = u16::from_le_bytes([bytes[total - 2], bytes[total - 1]]);
        let computed = crc16_xmodem(&bytes[1..total - 2]);
        if stored != computed {
            return Err(Error::Checksum {
                what: WHAT,
                offset,
                stored: stored.into(),
                computed: computed.into(),
            });
        }
        Ok(SbpFrame { offset, bytes })
    }

    /// Byte offset of the preamble in the stream.
    pub fn offset(&self) -> u64 {
        self.offset
    }

    /// Message type.
    pub fn msg_type(&self) -> u16 {
        u16::from_le_bytes([self.bytes[1], self.bytes[2]])
    }

    /// Sender id (by convention the low 16 bits of the receiver's serial number; 0 for the base).
    pub fn sender(&self) -> u16 {
        u16::from_le_bytes([self.bytes[3], self.bytes[4]])
    }

    /// The payload.
    pub fn payload(&self) -> &'a [u8] {
        &self.bytes[HEADER_LEN..self.bytes.len() - CRC_LEN]
    }

    /// The whole frame, preamble to CRC.
    pub fn as_bytes(&self) -> &'a [u8] {
        self.bytes
    }
}

/// Cuts a byte stream into CRC-valid SBP frames.
///
/// After a bad CRC the search restarts one byte after the failed preamble,
/// so noise (including false preambles and corrupted frames) never hides a
/// valid frame. An incomplete frame at the end is counted in
/// [`FramingStats::truncated_tail_bytes`], not reported as an error.
#[derive(Debug, Clone)]
pub struct SbpFramer<'a> {
    data: &'a [u8],
    pos: usize,
    stats: FramingStats,
    /// CRCs of the candidates, each input byte run through the table once.
    crcs: std::cell::RefCell<SegmentCrc<Xmodem16>>,
    /// Stop at the first incomplete frame (more bytes are coming).
    incremental: bool,
}

impl<'a> SbpFramer<'a> {
    /// A framer over a whole stream (file contents or a receive buffer).
    pub fn new(data: &'a [u8]) -> Self {
        SbpFramer {
            data,
            pos: 0,
            stats: FramingStats::default(),
            crcs: Default::default(),
            incremental: false,
        }
    }

    /// A framer over bytes that more will follow: it stops at the first
    /// incomplete frame instead of looking for frames inside it.
    pub(crate) fn incremental(data: &'a [u8]) -> Self {
        SbpFramer {
            incremental: true,
            ..SbpFramer::new(data)
        }
    }

    /// Counts so far (complete once the iterator returned `None`).
    pub fn stats(&self) -> FramingStats {
        self.stats
    }

    /// Work done so far: input bytes run through the CRC (each at most
    /// once, however dense the preambles: linear in the input).
    pub fn bytes_examined(&self) -> u64 {
        self.crcs.borrow().examined()
    }

    /// Bytes consumed so far (frames, skipped bytes and a truncated tail).
    pub fn position(&self) -> usize {
        self.pos
    }

    /// `Ok(Some(len))` for a valid frame at `at`, `Ok(None)` for a bad CRC,
    /// `Err(())` when the candidate runs past the end.
    fn candidate(&self, at: usize) -> std::result::Result<Option<usize>, ()> {
        let d = self.data;
        let Some(&len) = d.get(at + 5) else {
            return Err(());
        };
        let total = HEADER_LEN + usize::from(len) + CRC_LEN;
        let Some(frame) = d.get(at..at + total) else {
            return Err(());
        };
        let stored = u16::from_le_bytes([frame[total - 2], frame[total - 1]]);
        let crc = self.crcs.borrow_mut().crc(d, at + 1, at + total - 2);
        Ok((crc == u32::from(stored)).then_some(total))
    }
}

impl<'a> Iterator for SbpFramer<'a> {
    type Item = SbpFrame<'a>;

    fn next(&mut self) -> Option<SbpFrame<'a>> {
        let d = self.data;
        while self.pos < d.len() {
            if !crate::framing::seek_sync(d, &mut self.pos, PREAMBLE, &mut self.stats) {
                return None;
            }
            match self.candidate(self.pos) {
                Ok(Some(total)) => {
                    let frame = SbpFrame {
                        offset: self.pos as u64,
                        bytes: &d[self.pos..self.pos + total],
                    };
                    self.pos += total;
                    self.stats.frames += 1;
                    return Some(frame);
                }
                Ok(None) => {
                    self.stats.bad_checksums += 1;
                    self.stats.skipped_bytes += 1;
                    self.pos += 1;
                }
                Err(()) => {
                    // Runs past the end: a truncated tail, unless a complete
                    // valid frame starts inside it.
                    let later = if self.incremental {
                        None
                    } else {
                        (self.pos + 1..d.len())
                            .find(|&p| d[p] == PREAMBLE && matches!(self.candidate(p), Ok(Some(_))))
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

/// Appends one frame (preamble, header, payload, CRC) to `out`.
/// Fails when the payload is longer than 255 bytes.
pub fn encode_frame(msg_type: u16, sender: u16, payload: &[u8], out: &mut Vec<u8>) -> Result<()> {
    let Ok(len) = u8::try_from(payload.len()) else {
        return Err(Error::Malformed {
            what: "SBP frame encoder",
            offset: 0,
            reason: format!("payload of {} bytes exceeds 255", payload.len()),
        });
    };
    let start = out.len();
    out.push(PREAMBLE);
    out.extend_from_slice(&msg_type.to_le_bytes());
    out.extend_from_slice(&sender.to_le_bytes());
    out.push(len);
    out.extend_from_slice(payload);
    let crc = crc16_xmodem(&out[start + 1..]);
    out.extend_from_slice(&crc.to_le_bytes());
    Ok(())
}

/// The libsbp name of a message type (e.g. `MSG_POS_LLH_DEP_A`), or `None`
/// when the `sbp` crate does not know it.
///
/// This builds a throw-away message, so cache the result on hot paths
/// ([`summarize`] does).
pub fn message_name(msg_type: u16) -> Option<&'static str> {
    // Parsing a zero payload of maximal length always succeeds for known
    // types; the name depends on the type only.
    match Sbp::from_parts(msg_type, 0, &[0u8; 255][..]) {
        Ok(Sbp::Unknown(_)) | Ok(Sbp::Invalid(_)) | Err(_) => None,
        Ok(msg) => Some(msg.message_name()),
    }
}

/// A decoded SBP navigation message (types of the `sbp` crate).
#[derive(Debug, Clone, PartialEq)]
#[non_exhaustive]
pub enum SbpNavMessage {
    /// MSG_GPS_TIME (0x0102): week, tow ms, ns residual; flags bits 0–2 time source (0 = invalid).
    GpsTime(MsgGpsTime),
    /// MSG_GPS_TIME_DEP_A (0x0100), Piksi v2.
    GpsTimeDepA(MsgGpsTimeDepA),
    /// MSG_UTC_TIME (0x0103).
    UtcTime(MsgUtcTime),
    /// MSG_POS_LLH (0x020A): degrees, metres above the ellipsoid, accuracies in mm.
    PosLlh(MsgPosLlh),
    /// MSG_POS_LLH_DEP_A (0x0201): fix mode 0 SPP, 1 fixed RTK, 2 float RTK; flag bit 3 = MSL height.
    PosLlhDepA(MsgPosLlhDepA),
    /// MSG_BASELINE_NED (0x020C): mm north/east/down from the base.
    BaselineNed(MsgBaselineNed),
    /// MSG_BASELINE_NED_DEP_A (0x0203): fix mode 0 float RTK, 1 fixed RTK.
    BaselineNedDepA(MsgBaselineNedDepA),
    /// MSG_VEL_NED (0x020E): mm/s north/east/down; flags bits 0–2 velocity mode (0 = invalid).
    VelNed(MsgVelNed),
    /// MSG_VEL_NED_DEP_A (0x0205): mm/s north/east/down.
    VelNedDepA(MsgVelNedDepA),
}

fn malformed(frame: &SbpFrame<'_>, reason: String) -> Error {
    Error::Malformed {
        what: "SBP payload",
        offset: frame.offset(),
        reason,
    }
}

impl SbpNavMessage {
    /// Decodes the payload of a navigation frame. `Ok(None)` for message types
    /// outside the navigation set (not an error); an error naming the frame's
    /// offset when the payload is too short for its type.
    pub fn decode(frame: &SbpFrame<'_>) -> Result<Option<SbpNavMessage>> {
        let t = frame.msg_type();
        if !matches!(
            t,
            MSG_GPS_TIME_DEP_A
                | MSG_GPS_TIME
                | MSG_UTC_TIME
                | MSG_POS_LLH_DEP_A
                | MSG_BASELINE_NED_DEP_A
                | MSG_VEL_NED_DEP_A
                | MSG_POS_LLH
                | MSG_BASELINE_NED
                | MSG_VEL_NED
        ) {
            return Ok(None);
        }
        let msg = Sbp::from_parts(t, frame.sender(), frame.payload()).map_err(|_| {
            malformed(
                frame,
                format!(
                    "payload of {} bytes too short for type {t:#06x}",
                    frame.payload().len()
                ),
            )
        })?;
        let m = match msg {
            Sbp::MsgGpsTime(m) => SbpNavMessage::GpsTime(m),
            Sbp::MsgGpsTimeDepA(m) => SbpNavMessage::GpsTimeDepA(m),
            Sbp::MsgUtcTime(m) => SbpNavMessage::UtcTime(m),
            Sbp::MsgPosLlh(m) => SbpNavMessage::PosLlh(m),
            Sbp::MsgPosLlhDepA(m) => SbpNavMessage::PosLlhDepA(m),
            Sbp::MsgBaselineNed(m) => SbpNavMessage::BaselineNed(m),
            Sbp::MsgBaselineNedDepA(m) => SbpNavMessage::BaselineNedDepA(m),
            Sbp::MsgVelNed(m) => SbpNavMessage::VelNed(m),
            Sbp::MsgVelNedDepA(m) => SbpNavMessage::VelNedDepA(m),
            other => {
                return Err(malformed(
                    frame,
                    format!("type {t:#06x} decoded as {}", other.message_name()),
                ));
            }
        };
        Ok(Some(m))
    }

    /// Time of week of the message, ms.
    pub fn tow_ms(&self) -> u32 {
        match self {
            SbpNavMessage::GpsTime(m) => m.tow,
            SbpNavMessage::GpsTimeDepA(m) => m.tow,
            SbpNavMessage::UtcTime(m) => m.tow,
            SbpNavMessage::PosLlh(m) => m.tow,
            SbpNavMessage::PosLlhDepA(m) => m.tow,
            SbpNavMessage::BaselineNed(m) => m.tow,
            SbpNavMessage::BaselineNedDepA(m) => m.tow,
            SbpNavMessage::VelNed(m) => m.tow,
            SbpNavMessage::VelNedDepA(m) => m.tow,
        }
    }

    /// Encodes the message as one complete frame from `sender`, using the
    /// `sbp` crate's serialisation.
    pub fn encode_frame(&self, sender: u16) -> Result<Vec<u8>> {
        fn ser<M: SbpMessage>(mut m: M, sender: u16) -> Result<Vec<u8>> {
            m.set_sender_id(sender);
            ::sbp::to_vec(&m).map_err(|e| Error::Malformed {
                what: "SBP encoder",
                offset: 0,
                reason: e.to_string(),
            })
        }
        match self.clone() {
            SbpNavMessage::GpsTime(m) => ser(m, sender),
            SbpNavMessage::GpsTimeDepA(m) => ser(m, sender),
            SbpNavMessage::UtcTime(m) => ser(m, sender),
            SbpNavMessage::PosLlh(m) => ser(m, sender),
            SbpNavMessage::PosLlhDepA(m) => ser(m, sender),
            SbpNavMessage::BaselineNed(m) => ser(m, sender),
            SbpNavMessage::BaselineNedDepA(m) => ser(m, sender),
            SbpNavMessage::VelNed(m) => ser(m, sender),
            SbpNavMessage::VelNedDepA(m) => ser(m, sender),
        }
    }
}

/// Fix quality of current POS_LLH / BASELINE_NED flags (bits 0–2): 0 invalid,
/// 1 SPP, 2 DGNSS, 3 float RTK, 4 fixed RTK, 5 dead reckoning, 6 SBAS.
pub fn fix_quality_current(flags: u8) -> Option<FixQuality> {
    Some(match flags & 0x07 {
        0 => FixQuality::None,
        1 => FixQuality::Spp,
        2 => FixQuality::Dgnss,
        3 => FixQuality::RtkFloat,
        4 => FixQuality::RtkFixed,
        5 => FixQuality::DeadReckoning,
        6 => FixQuality::Sbas,
        _ => return None,
    })
}

/// Fix quality of legacy MSG_POS_LLH_DEP_A flags (bits 0–2): 0 SPP, 1 fixed RTK, 2 float RTK.
pub fn fix_quality_pos_llh_dep_a(flags: u8) -> Option<FixQuality> {
    Some(match flags & 0x07 {
        0 => FixQuality::Spp,
        1 => FixQuality::RtkFixed,
        2 => FixQuality::RtkFloat,
        _ => return None,
    })
}

/// Fix quality of legacy MSG_BASELINE_NED_DEP_A flags (bits 0–2): 0 float RTK, 1 fixed RTK.
pub fn fix_quality_baseline_ned_dep_a(flags: u8) -> Option<FixQuality> {
    Some(match flags & 0x07 {
        0 => FixQuality::RtkFloat,
        1 => FixQuality::RtkFixed,
        _ => return None,
    })
}

/// Counts of what [`SbpRecords`] used or dropped.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SbpDecodeStats {
    /// Navigation messages seen.
    pub messages: u64,
    /// Position fixes emitted (geodetic and baseline).
    pub fixes: u64,
    /// Positions dropped because no valid GPS_TIME had given the week yet.
    pub no_week: u64,
    /// Positions dropped because of a fix-mode code outside the spec.
    pub unknown_fix_mode: u64,
    /// Legacy positions dropped because their height is above mean sea level, not the ellipsoid.
    pub msl_height: u64,
    /// Velocities that found no position of the same time of week.
    pub unpaired_velocities: u64,
}

const HALF_WEEK_MS: i64 = 302_400_000;

#[derive(Debug, Clone, Default)]
struct Epoch {
    tow_ms: u32,
    week: u32,
    llh: Option<PositionFix>,
    baseline: Option<PositionFix>,
    velocity: Option<Vector3<f64>>,
}

/// Stateful normaliser from SBP navigation messages to [`PositionFix`]es.
///
/// Positions carry only a time of week; the week comes from the latest
/// valid GPS_TIME (adjusted by ±1 when the time of week has wrapped since).
/// POS_LLH becomes a geodetic fix (accuracies in mm → sigmas in metres,
/// 0 = not reported), BASELINE_NED a NED baseline in metres; a VEL_NED of
/// the same time of week is attached to both as m/s. Fixes of an epoch are
/// emitted once a message of another epoch arrives, or on [`finish`](Self::finish).
/// Positions with fix mode "invalid" are emitted with [`FixQuality::None`].
#[derive(Debug, Clone, Default)]
pub struct SbpRecords {
    week_ref: Option<(u16, u32)>,
    epoch: Option<Epoch>,
    stats: SbpDecodeStats,
}

impl SbpRecords {
    /// A normaliser with no history.
    pub fn new() -> Self {
        Self::default()
    }

    /// Counts so far.
    pub fn stats(&self) -> SbpDecodeStats {
        self.stats
    }

    /// GPS week and time of week (ms) of the latest valid GPS_TIME.
    pub fn week_reference(&self) -> Option<(u16, u32)> {
        self.week_ref
    }

    /// GPS week of a time of week, from the latest GPS_TIME (rollover-aware).
    pub fn week_of(&self, tow_ms: u32) -> Option<u32> {
        let (wn, ref_tow) = self.week_ref?;
        let diff = i64::from(tow_ms) - i64::from(ref_tow);
        let week = u32::from(wn);
        Some(if diff < -HALF_WEEK_MS {
            week + 1
        } else if diff > HALF_WEEK_MS {
            week.saturating_sub(1)
        } else {
            week
        })
    }

    /// GPS seconds of a time of week (ms), when the week is known.
    pub fn gps_seconds(&self, tow_ms: u32) -> Option<f64> {
        let week = self.week_of(tow_ms)?;
        Some(time::gps_seconds_from_week_tow(
            week,
            f64::from(tow_ms) * 1e-3,
        ))
    }

    fn flush(&mut self, emit: &mut impl FnMut(PositionFix)) {
        if let Some(e) = self.epoch.take() {
            let mut paired = false;
            for mut fix in [e.llh, e.baseline].into_iter().flatten() {
                fix.velocity_ned_m_s = e.velocity;
                paired = true;
                self.stats.fixes += 1;
                emit(fix);
            }
            if e.velocity.is_some() && !paired {
                self.stats.unpaired_velocities += 1;
            }
        }
    }

    /// The epoch of `tow_ms`, flushing a different one first.
    fn epoch_for(
        &mut self,
        tow_ms: u32,
        week: u32,
        emit: &mut impl FnMut(PositionFix),
    ) -> &mut Epoch {
        if self
            .epoch
            .as_ref()
            .is_some_and(|e| e.tow_ms != tow_ms || e.week != week)
        {
            self.flush(emit);
        }
        self.epoch.get_or_insert_with(|| Epoch {
            tow_ms,
            week,
            ..Epoch::default()
        })
    }

    /// Feeds one message; completed fixes are passed to `emit`.
    /// `host_receive_ns` (when known) is stored in the fixes.
    pub fn push(
        &mut self,
        msg: &SbpNavMessage,
        host_receive_ns: Option<i64>,
        emit: &mut impl FnMut(PositionFix),
    ) {
        self.stats.messages += 1;
        let tow = msg.tow_ms();
        let mm = |v: u16| (v != 0).then_some(f64::from(v) * 1e-3);
        // (position, quality, sigma h, sigma v, satellites, is baseline)
        let pos = match msg {
            SbpNavMessage::GpsTime(m) => {
                if m.flags & 0x07 != 0 {
                    self.week_ref = Some((m.wn, m.tow));
                }
                None
            }
            SbpNavMessage::GpsTimeDepA(m) => {
                self.week_ref = Some((m.wn, m.tow));
                None
            }
            SbpNavMessage::UtcTime(_) => None,
            SbpNavMessage::PosLlh(m) => Some((
                FixPosition::Geodetic {
                    lat_deg: m.lat,
                    lon_deg: m.lon,
                    height_m: m.height,
                },
                fix_quality_current(m.flags),
                mm(m.h_accuracy),
                mm(m.v_accuracy),
                m.n_sats,
                false,
            )),
            SbpNavMessage::PosLlhDepA(m) => {
                if m.flags & 0x08 != 0 {
                    self.stats.msl_height += 1;
                    return;
                }
                Some((
                    FixPosition::Geodetic {
                        lat_deg: m.lat,
                        lon_deg: m.lon,
                        height_m: m.height,
                    },
                    fix_quality_pos_llh_dep_a(m.flags),
                    mm(m.h_accuracy),
                    mm(m.v_accuracy),
                    m.n_sats,
                    false,
                ))
            }
            SbpNavMessage::BaselineNed(m) => Some((
                baseline(m.n, m.e, m.d),
                fix_quality_current(m.flags),
                mm(m.h_accuracy),
                mm(m.v_accuracy),
                m.n_sats,
                true,
            )),
            SbpNavMessage::BaselineNedDepA(m) => Some((
                baseline(m.n, m.e, m.d),
                fix_quality_baseline_ned_dep_a(m.flags),
                mm(m.h_accuracy),
                mm(m.v_accuracy),
                m.n_sats,
                true,
            )),
            SbpNavMessage::VelNed(m) => {
                if m.flags & 0x07 != 0 {
                    self.velocity(tow, m.n, m.e, m.d, emit);
                }
                None
            }
            SbpNavMessage::VelNedDepA(m) => {
                self.velocity(tow, m.n, m.e, m.d, emit);
                None
            }
        };
        let Some((position, quality, sigma_h, sigma_v, sats, is_baseline)) = pos else {
            return;
        };
        let Some(quality) = quality else {
            self.stats.unknown_fix_mode += 1;
            return;
        };
        let (Some(week), Some(t)) = (self.week_of(tow), self.gps_seconds(tow)) else {
            self.stats.no_week += 1;
            return;
        };
        let fix = PositionFix {
            time: Timestamp {
                seconds: t,
                base: TimeBase::Gps,
            },
            host_receive_ns,
            position,
            quality,
            sigma_horizontal_m: sigma_h,
            sigma_vertical_m: sigma_v,
            satellites: Some(sats),
            velocity_ned_m_s: None,
        };
        let occupied = self.epoch.as_ref().is_some_and(|e| {
            e.tow_ms == tow
                && e.week == week
                && if is_baseline {
                    e.baseline.is_some()
                } else {
                    e.llh.is_some()
                }
        });
        if occupied {
            // A repeated message of the same epoch: emit what we have first.
            self.flush(emit);
        }
        let epoch = self.epoch_for(tow, week, emit);
        if is_baseline {
            epoch.baseline = Some(fix);
        } else {
            epoch.llh = Some(fix);
        }
    }

    fn velocity(&mut self, tow: u32, n: i32, e: i32, d: i32, emit: &mut impl FnMut(PositionFix)) {
        let Some(week) = self.week_of(tow) else {
            self.stats.unpaired_velocities += 1;
            return;
        };
        let v = Vector3::new(f64::from(n), f64::from(e), f64::from(d)) * 1e-3;
        self.epoch_for(tow, week, emit).velocity = Some(v);
    }

    /// Emits the fixes of the last epoch (call at the end of the stream).
    pub fn finish(&mut self, emit: &mut impl FnMut(PositionFix)) {
        self.flush(emit);
    }
}

fn baseline(n: i32, e: i32, d: i32) -> FixPosition {
    FixPosition::BaselineNed {
        north_m: f64::from(n) * 1e-3,
        east_m: f64::from(e) * 1e-3,
        down_m: f64::from(d) * 1e-3,
    }
}

/// Summarises an SBP stream for `lidar-georef info`: framing counts, message
/// counts by libsbp name (unknown types as `0x1234`) with GPS time ranges,
/// time span, gaps between POS_LLH epochs, and the fix quality histogram of
/// all POS_LLH messages (or, when there are none, BASELINE_NED), including
/// those that cannot be timed because no valid GPS_TIME gave the week.
///
/// ```
/// use sensors::sbp::{encode_frame, summarize};
/// let mut bytes = Vec::new();
/// encode_frame(0x0102, 1, &[0; 11], &mut bytes).unwrap();
/// encode_frame(0x1234, 1, &[], &mut bytes).unwrap();
/// let s = sensors::sbp::summarize(&bytes);
/// assert_eq!(s.messages["MSG_GPS_TIME"].count, 1);
/// assert_eq!(s.messages["0x1234"].count, 1);
/// ```
pub fn summarize(bytes: &[u8]) -> LogSummary {
    let mut summary = LogSummary::new("sbp");
    summary.time_base = Some(TimeBase::Gps);
    let mut framer = SbpFramer::new(bytes);
    let mut records = SbpRecords::new();
    let mut names: std::collections::BTreeMap<u16, String> = std::collections::BTreeMap::new();
    let mut llh_hist = std::collections::BTreeMap::new();
    let mut baseline_hist = std::collections::BTreeMap::new();
    let mut llh_times = Vec::new();
    let mut baseline_times = Vec::new();
    for frame in framer.by_ref() {
        let t = frame.msg_type();
        let msg = SbpNavMessage::decode(&frame).ok().flatten();
        let mut time_s = None;
        if let Some(m) = &msg {
            match m {
                SbpNavMessage::PosLlh(p) => {
                    *llh_hist.entry(fix_quality_current(p.flags)).or_insert(0u64) += 1;
                }
                SbpNavMessage::PosLlhDepA(p) => {
                    *llh_hist
                        .entry(fix_quality_pos_llh_dep_a(p.flags))
                        .or_insert(0u64) += 1;
                }
                SbpNavMessage::BaselineNed(p) => {
                    *baseline_hist
                        .entry(fix_quality_current(p.flags))
                        .or_insert(0u64) += 1;
                }
                SbpNavMessage::BaselineNedDepA(p) => {
                    *baseline_hist
                        .entry(fix_quality_baseline_ned_dep_a(p.flags))
                        .or_insert(0u64) += 1;
                }
                _ => {}
            }
            records.push(m, None, &mut |fix: PositionFix| match fix.position {
                FixPosition::Geodetic { .. } => llh_times.push(fix.time.seconds),
                FixPosition::BaselineNed { .. } => baseline_times.push(fix.time.seconds),
            });
            time_s = records.gps_seconds(m.tow_ms());
        }
        let name = names
            .entry(t)
            .or_insert_with(|| message_name(t).map_or_else(|| format!("{t:#06x}"), str::to_owned));
        summary.count_message(name, time_s);
    }
    records.finish(&mut |fix: PositionFix| match fix.position {
        FixPosition::Geodetic { .. } => llh_times.push(fix.time.seconds),
        FixPosition::BaselineNed { .. } => baseline_times.push(fix.time.seconds),
    });
    summary.framing = framer.stats();
    let (hist, mut times) = if llh_hist.is_empty() {
        (baseline_hist, baseline_times)
    } else {
        (llh_hist, llh_times)
    };
    // Fix-mode codes outside the spec are left out of the histogram.
    summary.fix_quality = hist
        .into_iter()
        .filter_map(|(q, n)| Some((q?, n)))
        .collect();
    times.sort_by(f64::total_cmp);
    summary.gaps = LogSummary::find_gaps(&times, 0.0);
    if summary.time_span_s.is_none() {
        summary.time_base = None;
    }
    summary
}
