//! pcapng files (draft-ietf-opsawg-pcapng): sections of blocks.
//!
//! Every block: type (u32), total length (u32), body, total length again;
//! lengths are multiples of 4. The section header block (type 0x0A0D0D0A)
//! carries the byte-order magic 0x1A2B3C4D that fixes the byte order of the
//! section. Interface description blocks (type 1) give the link type,
//! snapshot length and options `if_tsresol` (code 9) and `if_tsoffset`
//! (code 14); enhanced packet blocks (type 6) and obsolete packet blocks
//! (type 2) carry timestamped frames. Simple packet blocks (type 3) carry no
//! timestamp and are counted, not handed out.
//!
//! This reader parses the blocks itself, allocating nothing per packet
//! (pcap-parser's block parsers collect options into a `Vec` per packet).

use super::{ByteOrder, CapturedFrame, FrameStats, LinkType, PCAPNG_SHB};
use crate::error::{Error, Result};

const BLOCK_IDB: u32 = 1;
const BLOCK_PB: u32 = 2;
const BLOCK_SPB: u32 = 3;
const BLOCK_EPB: u32 = 6;
const BLOCK_SHB: u32 = 0x0A0D_0D0A;
const OPT_END: u16 = 0;
const OPT_IF_TSRESOL: u16 = 9;
const OPT_IF_TSOFFSET: u16 = 14;

/// How an interface's timestamp units relate to seconds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum TsUnit {
    /// 10^-n s.
    Decimal(u8),
    /// 2^-n s.
    Binary(u8),
}

impl TsUnit {
    fn from_option(v: u8) -> Self {
        if v & 0x80 == 0 {
            TsUnit::Decimal(v)
        } else {
            TsUnit::Binary(v & 0x7F)
        }
    }

    /// Units since the interface's epoch offset to nanoseconds.
    fn to_ns(self, units: u64) -> i128 {
        let units = i128::from(units);
        match self {
            TsUnit::Decimal(n) if n <= 9 => units * 10i128.pow(u32::from(9 - n)),
            TsUnit::Decimal(n) => match 10i128.checked_pow(u32::from(n - 9)) {
                Some(div) => units / div,
                None => 0,
            },
            // units < 2^64, 1e9 < 2^30: the product fits in i128; n <= 127.
            TsUnit::Binary(n) => (units * 1_000_000_000) >> n,
        }
    }
}

#[derive(Debug, Clone, Copy)]
struct Interface {
    link_type: LinkType,
    ts_unit: TsUnit,
    ts_offset_s: i64,
}

/// Checks that the input starts with a readable section header block.
pub(crate) fn check_first_section(bytes: &[u8]) -> Result<()> {
    section_byte_order(bytes, 0).map(|_| ())
}

/// Byte order of the section header block at `pos`.
fn section_byte_order(bytes: &[u8], pos: usize) -> Result<ByteOrder> {
    let rest = bytes.get(pos..).unwrap_or(&[]);
    let Some(magic) = rest.get(8..12) else {
        return Err(Error::Truncated {
            what: "pcapng section header block",
            offset: pos as u64,
            needed: 12,
            available: rest.len(),
        });
    };
    match magic {
        [0x4D, 0x3C, 0x2B, 0x1A] => Ok(ByteOrder::Little),
        [0x1A, 0x2B, 0x3C, 0x4D] => Ok(ByteOrder::Big),
        _ => Err(Error::BadMagic {
            what: "pcapng byte-order magic",
            offset: pos as u64 + 8,
            found: u64::from(ByteOrder::Big.u32(magic, 0).unwrap_or(0)),
        }),
    }
}

/// Block reader over a pcapng file.
pub(crate) struct Blocks<'a> {
    bytes: &'a [u8],
    pos: usize,
    byte_order: ByteOrder,
    interfaces: Vec<Interface>,
    index: u64,
}

impl<'a> Blocks<'a> {
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Blocks {
            bytes,
            pos: 0,
            byte_order: ByteOrder::Little,
            interfaces: Vec::new(),
            index: 0,
        }
    }

    /// The next frame, `None` at a clean end, `Err` for a cut or broken block.
    pub(crate) fn next_frame(
        &mut self,
        stats: &mut FrameStats,
    ) -> Option<Result<CapturedFrame<'a>>> {
        loop {
            let rest = self.bytes.get(self.pos..)?;
            if rest.is_empty() {
                return None;
            }
            let offset = self.pos as u64;
            if rest.len() < 12 {
                return Some(Err(Error::Truncated {
                    what: "pcapng block header",
                    offset,
                    needed: 12,
                    available: rest.len(),
                }));
            }
            if rest.get(..4) == Some(&PCAPNG_SHB[..]) {
                match section_byte_order(self.bytes, self.pos) {
                    Ok(bo) => self.byte_order = bo,
                    Err(e) => return Some(Err(e)),
                }
            }
            let bo = self.byte_order;
            let block_type = bo.u32(rest, 0).unwrap_or(0);
            let total = bo.u32(rest, 4).unwrap_or(0) as usize;
            if total < 12 || !total.is_multiple_of(4) {
                return Some(Err(Error::Malformed {
                    what: "pcapng block",
                    offset,
                    reason: format!("block length {total} is not a multiple of 4 of at least 12"),
                }));
            }
            if total > rest.len() {
                return Some(Err(Error::Truncated {
                    what: "pcapng block",
                    offset,
                    needed: total,
                    available: rest.len(),
                }));
            }
            let trailer = bo.u32(rest, total - 4).unwrap_or(0) as usize;
            if trailer != total {
                return Some(Err(Error::Malformed {
                    what: "pcapng block",
                    offset,
                    reason: format!("leading length {total} and trailing length {trailer} differ"),
                }));
            }
            let body = rest.get(8..total - 4).unwrap_or(&[]);
            self.pos += total;
            match block_type {
                BLOCK_SHB => {
                    // body: magic, major, minor, section length (i64), options
                    let major = bo.u16(body, 4);
                    if major != Some(1) {
                        return Some(Err(Error::Unsupported {
                            what: "pcapng section header block",
                            offset,
                            reason: format!("version {major:?}"),
                        }));
                    }
                    self.interfaces.clear();
                    stats.sections += 1;
                }
                BLOCK_IDB => match parse_interface(body, bo) {
                    Some(interface) => self.interfaces.push(interface),
                    None => {
                        return Some(Err(Error::Malformed {
                            what: "pcapng interface description block",
                            offset,
                            reason: "too short or with a malformed option".to_owned(),
                        }));
                    }
                },
                BLOCK_EPB | BLOCK_PB => {
                    let record_index = self.index;
                    self.index += 1;
                    match self.packet(block_type, body, offset, record_index) {
                        Some(frame) => return Some(Ok(frame)),
                        None => stats.bad_records += 1,
                    }
                }
                BLOCK_SPB => {
                    self.index += 1;
                    stats.untimed_packets += 1;
                }
                _ => stats.other_blocks += 1,
            }
        }
    }

    /// Decodes an enhanced (type 6) or obsolete (type 2) packet block body;
    /// `None` when its contents are inconsistent.
    fn packet(
        &self,
        block_type: u32,
        body: &'a [u8],
        offset: u64,
        record_index: u64,
    ) -> Option<CapturedFrame<'a>> {
        let bo = self.byte_order;
        let interface_id = if block_type == BLOCK_EPB {
            bo.u32(body, 0)?
        } else {
            u32::from(bo.u16(body, 0)?)
        };
        let ts_high = bo.u32(body, 4)?;
        let ts_low = bo.u32(body, 8)?;
        let captured = bo.u32(body, 12)? as usize;
        let original_len = bo.u32(body, 16)?;
        let data = body.get(20..20usize.checked_add(captured)?)?;
        let interface = self.interfaces.get(interface_id as usize)?;
        let units = (u64::from(ts_high) << 32) | u64::from(ts_low);
        let ns = interface.ts_unit.to_ns(units) + i128::from(interface.ts_offset_s) * 1_000_000_000;
        let timestamp_ns = i64::try_from(ns).ok()?;
        Some(CapturedFrame {
            timestamp_ns,
            link_type: interface.link_type,
            data,
            original_len,
            offset,
            record_index,
            interface_id,
        })
    }
}

/// Interface description block body: link type (u16), reserved (u16),
/// snapshot length (u32), options.
fn parse_interface(body: &[u8], bo: ByteOrder) -> Option<Interface> {
    let link_type = LinkType(bo.u16(body, 0)?);
    let _snaplen = bo.u32(body, 4)?;
    let mut interface = Interface {
        link_type,
        ts_unit: TsUnit::Decimal(6),
        ts_offset_s: 0,
    };
    let mut options = body.get(8..)?;
    while options.len() >= 4 {
        let code = bo.u16(options, 0)?;
        let len = usize::from(bo.u16(options, 2)?);
        if code == OPT_END {
            break;
        }
        let value = options.get(4..4 + len)?;
        match (code, value) {
            (OPT_IF_TSRESOL, [v]) => interface.ts_unit = TsUnit::from_option(*v),
            (OPT_IF_TSOFFSET, _) if len == 8 => interface.ts_offset_s = bo.i64(value, 0)?,
            (OPT_IF_TSRESOL | OPT_IF_TSOFFSET, _) => return None,
            _ => {}
        }
        let padded = (4 + len).next_multiple_of(4);
        options = options.get(padded..).unwrap_or(&[]);
    }
    Some(interface)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn timestamp_units_convert_exactly() {
        assert_eq!(
            TsUnit::Decimal(6).to_ns(1_500_000_000_123_456),
            1_500_000_000_123_456_000
        );
        assert_eq!(TsUnit::Decimal(9).to_ns(7), 7);
        assert_eq!(TsUnit::Decimal(12).to_ns(7_000), 7);
        assert_eq!(TsUnit::Decimal(127).to_ns(u64::MAX), 0);
        assert_eq!(TsUnit::from_option(0x8A), TsUnit::Binary(10));
        assert_eq!(TsUnit::Binary(10).to_ns(1024 * 3 + 512), 3_500_000_000);
        assert_eq!(TsUnit::Binary(127).to_ns(u64::MAX), 0);
    }
}
