//! Classic libpcap files: 24-byte file header, 16-byte record headers.
//!
//! Layout (tcpdump.org `pcap-savefile(5)`, draft-ietf-opsawg-pcap): magic
//! (u32), version major/minor (u16 each), thiszone (i32), sigfigs (u32),
//! snaplen (u32), link type (u32, low 16 bits); each record: seconds (u32),
//! fraction (u32, µs or ns by magic), captured length (u32), original length
//! (u32), then the captured bytes.

use super::{ByteOrder, CaptureFormat, CapturedFrame, LinkType, TimestampResolution};
use crate::error::{Error, Result};

pub(crate) const FILE_HEADER_LEN: usize = 24;
pub(crate) const RECORD_HEADER_LEN: usize = 16;

/// libpcap's own upper bound on a record's captured length when the file's
/// snapshot length is smaller (`MAXIMUM_SNAPLEN`).
const MAX_RECORD_LEN: u32 = 262_144;

/// Reads and checks the file header.
pub(crate) fn parse_file_header(bytes: &[u8]) -> Result<CaptureFormat> {
    let raw = u32::from_le_bytes(match bytes.get(..4).and_then(|m| m.try_into().ok()) {
        Some(m) => m,
        None => {
            return Err(Error::Truncated {
                what: "pcap file header",
                offset: 0,
                needed: 4,
                available: bytes.len(),
            });
        }
    });
    let (byte_order, resolution) = match raw {
        0xA1B2_C3D4 => (ByteOrder::Little, TimestampResolution::Microsecond),
        0xA1B2_3C4D => (ByteOrder::Little, TimestampResolution::Nanosecond),
        0xD4C3_B2A1 => (ByteOrder::Big, TimestampResolution::Microsecond),
        0x4D3C_B2A1 => (ByteOrder::Big, TimestampResolution::Nanosecond),
        other => {
            return Err(Error::BadMagic {
                what: "pcap or pcapng file header",
                offset: 0,
                found: u64::from(other),
            });
        }
    };
    if bytes.len() < FILE_HEADER_LEN {
        return Err(Error::Truncated {
            what: "pcap file header",
            offset: 0,
            needed: FILE_HEADER_LEN,
            available: bytes.len(),
        });
    }
    let major = byte_order.u16(bytes, 4).unwrap_or(0);
    if major != 2 {
        return Err(Error::Unsupported {
            what: "pcap file header",
            offset: 4,
            reason: format!("version {major}"),
        });
    }
    let snaplen = byte_order.u32(bytes, 16).unwrap_or(0);
    let link = byte_order.u32(bytes, 20).unwrap_or(0);
    Ok(CaptureFormat::Pcap {
        byte_order,
        resolution,
        link_type: LinkType((link & 0xFFFF) as u16),
        snaplen,
    })
}

/// Record reader over a classic pcap file.
pub(crate) struct Records<'a> {
    bytes: &'a [u8],
    pos: usize,
    index: u64,
    byte_order: ByteOrder,
    fraction_ns: i64,
    link_type: LinkType,
    max_len: u32,
}

impl<'a> Records<'a> {
    pub(crate) fn new(
        bytes: &'a [u8],
        byte_order: ByteOrder,
        resolution: TimestampResolution,
        link_type: LinkType,
        snaplen: u32,
    ) -> Self {
        let fraction_ns = match resolution {
            TimestampResolution::Microsecond => 1_000,
            TimestampResolution::Nanosecond => 1,
        };
        Records {
            bytes,
            pos: FILE_HEADER_LEN,
            index: 0,
            byte_order,
            fraction_ns,
            link_type,
            max_len: snaplen.max(MAX_RECORD_LEN),
        }
    }

    /// The next record, `None` at a clean end, `Err` for a cut or impossible record.
    pub(crate) fn next_frame(&mut self) -> Option<Result<CapturedFrame<'a>>> {
        let rest = self.bytes.get(self.pos..)?;
        if rest.is_empty() {
            return None;
        }
        let offset = self.pos as u64;
        let bo = self.byte_order;
        let (Some(sec), Some(frac), Some(incl), Some(orig)) = (
            bo.u32(rest, 0),
            bo.u32(rest, 4),
            bo.u32(rest, 8),
            bo.u32(rest, 12),
        ) else {
            return Some(Err(Error::Truncated {
                what: "pcap record header",
                offset,
                needed: RECORD_HEADER_LEN,
                available: rest.len(),
            }));
        };
        if incl > self.max_len {
            return Some(Err(Error::Malformed {
                what: "pcap record header",
                offset,
                reason: format!(
                    "captured length {incl} exceeds the snapshot length {}",
                    self.max_len
                ),
            }));
        }
        let needed = RECORD_HEADER_LEN + incl as usize;
        let Some(data) = rest.get(RECORD_HEADER_LEN..needed) else {
            return Some(Err(Error::Truncated {
                what: "pcap record",
                offset,
                needed,
                available: rest.len(),
            }));
        };
        self.pos += needed;
        let record_index = self.index;
        self.index += 1;
        Some(Ok(CapturedFrame {
            timestamp_ns: i64::from(sec) * 1_000_000_000 + i64::from(frac) * self.fraction_ns,
            link_type: self.link_type,
            data,
            original_len: orig,
            offset,
            record_index,
            interface_id: 0,
        }))
    }
}
