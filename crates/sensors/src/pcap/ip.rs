//! IPv4 and IPv6: header checks, extension headers, fragment reassembly.
//!
//! IPv4 (RFC 791): version/IHL, total length, identification, flags and
//! fragment offset (8-byte units, MF = 0x2000), protocol, header checksum
//! (verified), addresses. IPv6 (RFC 8200): 40-byte header, payload length,
//! next header; extension headers hop-by-hop (0), routing (43), destination
//! options (60), mobility (135), HIP (139), shim6 (140) of `(len + 1) * 8`
//! bytes, authentication (51) of `(len + 2) * 4` bytes, and the fragment
//! header (44): next header, reserved, offset (8-byte units) with M flag,
//! identification (u32).
//!
//! Reassembly keeps at most [`MAX_FRAGMENT_SETS`] incomplete datagrams and
//! drops a set [`FRAGMENT_TIMEOUT_NS`] after its first fragment (capture
//! time), as Linux does; overlapping fragments drop the set (RFC 5722).

use std::borrow::Cow;
use std::net::{IpAddr, Ipv4Addr, Ipv6Addr};

use super::link::{NetworkLayer, network_layer};
use super::{CapturedFrame, FrameStats, Frames, be_u16, be_u32};
use crate::error::Result;

/// Most incomplete fragmented datagrams kept at once; the oldest is dropped beyond.
pub const MAX_FRAGMENT_SETS: usize = 64;
/// A fragmented datagram not complete this long after its first fragment
/// (capture time, ns) is dropped.
pub const FRAGMENT_TIMEOUT_NS: i64 = 30_000_000_000;
/// Largest reassembled IP payload, bytes.
const MAX_REASSEMBLED: usize = 65_535;

/// One IP packet (after reassembly), with its frame's capture metadata.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct IpPacket<'a> {
    /// Host receive time of the frame, ns since the UNIX epoch (for a
    /// reassembled datagram: of the fragment that completed it).
    pub timestamp_ns: i64,
    /// Record index of the frame (of the completing fragment when reassembled).
    pub record_index: u64,
    /// Byte offset of the frame's record in the file (of the completing fragment).
    pub offset: u64,
    /// Source address.
    pub src: IpAddr,
    /// Destination address.
    pub dst: IpAddr,
    /// IP protocol number of the payload (6 TCP, 17 UDP, ...), after IPv6
    /// extension headers.
    pub protocol: u8,
    /// The transport-layer bytes: borrowed from the capture, owned only when reassembled.
    pub payload: Cow<'a, [u8]>,
    /// True when the packet was reassembled from fragments.
    pub reassembled: bool,
}

/// What the IP layer saw.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct IpStats {
    /// Frames looked at.
    pub frames: u64,
    /// IP packets handed out (reassembled ones once).
    pub packets: u64,
    /// Frames that are not IP (ARP, LLC, other EtherTypes or address families).
    pub non_ip: u64,
    /// Frames of a link type this reader does not decode.
    pub unsupported_link: u64,
    /// Frames whose link or IP header is invalid (too short, bad version,
    /// lengths beyond the frame, bad fragment geometry), skipped.
    pub bad_headers: u64,
    /// IPv4 headers whose checksum does not match, skipped.
    pub bad_checksums: u64,
    /// Frames whose IP packet was cut by the snapshot length, skipped.
    pub truncated_frames: u64,
    /// IPv4 packets whose total length exceeds their (uncut) frame, read to
    /// the frame's end: a writer's bug (VeloView position packets claim 1234
    /// bytes), handed out but counted.
    pub length_mismatches: u64,
    /// Fragments received.
    pub fragments: u64,
    /// Datagrams reassembled from fragments.
    pub fragments_reassembled: u64,
    /// Fragment sets dropped incomplete (timed out, overlapping, evicted,
    /// or still incomplete at the end of the capture).
    pub incomplete_fragment_sets: u64,
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct FragmentKey {
    src: IpAddr,
    dst: IpAddr,
    id: u32,
    /// IPv4 protocol (part of the key); 0 for IPv6.
    protocol: u8,
}

#[derive(Debug)]
struct FragmentSet {
    key: FragmentKey,
    first_ns: i64,
    /// Bytes of the fragmentable part so far (holes are zero).
    buffer: Vec<u8>,
    /// Received byte ranges `[start, end)`, non-overlapping.
    pieces: Vec<(usize, usize)>,
    /// Length of the whole fragmentable part, once the last fragment came.
    total: Option<usize>,
    /// Protocol (IPv4) or next header of the first fragment (IPv6).
    protocol: Option<u8>,
}

enum Parsed<'a> {
    Packet {
        src: IpAddr,
        dst: IpAddr,
        protocol: u8,
        payload: &'a [u8],
        length_mismatch: bool,
    },
    Fragment {
        key: FragmentKey,
        start: usize,
        more: bool,
        protocol: u8,
        payload: &'a [u8],
        ipv6: bool,
    },
    Skip(Skip),
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Skip {
    NotIp,
    UnsupportedLink,
    BadHeader,
    BadChecksum,
    Truncated,
}

/// Iterator over the IP packets of a capture (see [`super::Capture::ip_packets`]).
///
/// Yields the container error of the frame reader, if any, and then ends.
#[derive(Debug)]
pub struct IpPackets<'a> {
    frames: Frames<'a>,
    sets: Vec<FragmentSet>,
    stats: IpStats,
}

impl<'a> IpPackets<'a> {
    pub(crate) fn new(frames: Frames<'a>) -> Self {
        IpPackets {
            frames,
            sets: Vec::new(),
            stats: IpStats::default(),
        }
    }

    /// IP-layer counts so far.
    pub fn stats(&self) -> IpStats {
        self.stats
    }

    /// Container-level counts so far.
    pub fn frame_stats(&self) -> FrameStats {
        self.frames.stats()
    }

    /// Decodes one frame into an IP packet, counting it if it is skipped
    /// or only a fragment. `None` when nothing is handed out for it.
    pub(crate) fn packet_of(&mut self, frame: &CapturedFrame<'a>) -> Option<IpPacket<'a>> {
        self.stats.frames += 1;
        let packet = |src, dst, protocol, payload, reassembled| IpPacket {
            timestamp_ns: frame.timestamp_ns,
            record_index: frame.record_index,
            offset: frame.offset,
            src,
            dst,
            protocol,
            payload,
            reassembled,
        };
        match parse(frame) {
            Parsed::Packet {
                src,
                dst,
                protocol,
                payload,
                length_mismatch,
            } => {
                self.stats.packets += 1;
                self.stats.length_mismatches += u64::from(length_mismatch);
                Some(packet(src, dst, protocol, Cow::Borrowed(payload), false))
            }
            Parsed::Fragment {
                key,
                start,
                more,
                protocol,
                payload,
                ipv6,
            } => {
                self.stats.fragments += 1;
                let (protocol, data) =
                    self.add_fragment(frame.timestamp_ns, key, start, more, protocol, payload)?;
                let (protocol, data) = if ipv6 {
                    // The fragmentable part may begin with more extension headers.
                    match walk_ipv6_extensions(protocol, &data) {
                        Ok(Walk::Final { protocol, start }) => {
                            (protocol, data.get(start..)?.to_vec())
                        }
                        _ => {
                            self.stats.bad_headers += 1;
                            return None;
                        }
                    }
                } else {
                    (protocol, data)
                };
                self.stats.fragments_reassembled += 1;
                self.stats.packets += 1;
                Some(packet(key.src, key.dst, protocol, Cow::Owned(data), true))
            }
            Parsed::Skip(skip) => {
                let counter = match skip {
                    Skip::NotIp => &mut self.stats.non_ip,
                    Skip::UnsupportedLink => &mut self.stats.unsupported_link,
                    Skip::BadHeader => &mut self.stats.bad_headers,
                    Skip::BadChecksum => &mut self.stats.bad_checksums,
                    Skip::Truncated => &mut self.stats.truncated_frames,
                };
                *counter += 1;
                None
            }
        }
    }

    /// Adds a fragment; returns the protocol and whole fragmentable part when complete.
    fn add_fragment(
        &mut self,
        now_ns: i64,
        key: FragmentKey,
        start: usize,
        more: bool,
        protocol: u8,
        payload: &[u8],
    ) -> Option<(u8, Vec<u8>)> {
        let end = start + payload.len();
        if end > MAX_REASSEMBLED
            || (more && !payload.len().is_multiple_of(8))
            || (more && payload.is_empty())
        {
            self.stats.bad_headers += 1;
            return None;
        }
        // Expire old sets (a capture clock that jumps backwards far expires them too).
        let before = self.sets.len();
        self.sets
            .retain(|s| now_ns.saturating_sub(s.first_ns).saturating_abs() <= FRAGMENT_TIMEOUT_NS);
        self.stats.incomplete_fragment_sets += (before - self.sets.len()) as u64;

        let index = match self.sets.iter().position(|s| s.key == key) {
            Some(i) => i,
            None => {
                if self.sets.len() >= MAX_FRAGMENT_SETS {
                    self.sets.remove(0);
                    self.stats.incomplete_fragment_sets += 1;
                }
                self.sets.push(FragmentSet {
                    key,
                    first_ns: now_ns,
                    buffer: Vec::new(),
                    pieces: Vec::new(),
                    total: None,
                    protocol: None,
                });
                self.sets.len() - 1
            }
        };
        let set = self.sets.get_mut(index)?;
        let mut consistent = true;
        let mut duplicate = false;
        for &(s, e) in &set.pieces {
            if start < e && s < end {
                if (s, e) == (start, end) && set.buffer.get(s..e) == Some(payload) {
                    duplicate = true;
                } else {
                    consistent = false;
                }
            }
        }
        if !more {
            match set.total {
                Some(total) if total != end => consistent = false,
                _ => set.total = Some(end),
            }
        }
        if let Some(total) = set.total
            && set.pieces.iter().any(|&(_, e)| e > total)
        {
            consistent = false;
        }
        if !consistent {
            self.sets.remove(index);
            self.stats.incomplete_fragment_sets += 1;
            return None;
        }
        if duplicate {
            return None;
        }
        if set.buffer.len() < end {
            set.buffer.resize(end, 0);
        }
        set.buffer.get_mut(start..end)?.copy_from_slice(payload);
        set.pieces.push((start, end));
        if start == 0 {
            set.protocol = Some(protocol);
        }
        let received: usize = set.pieces.iter().map(|&(s, e)| e - s).sum();
        match (set.total, set.protocol) {
            (Some(total), Some(protocol)) if received == total => {
                let mut set = self.sets.remove(index);
                set.buffer.truncate(total);
                Some((protocol, set.buffer))
            }
            _ => None,
        }
    }

    /// Counts the sets left incomplete when the frames end.
    fn flush(&mut self) {
        self.stats.incomplete_fragment_sets += self.sets.len() as u64;
        self.sets.clear();
    }
}

impl<'a> Iterator for IpPackets<'a> {
    type Item = Result<IpPacket<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            match self.frames.next() {
                Some(Ok(frame)) => {
                    if let Some(packet) = self.packet_of(&frame) {
                        return Some(Ok(packet));
                    }
                }
                Some(Err(e)) => {
                    self.flush();
                    return Some(Err(e));
                }
                None => {
                    self.flush();
                    return None;
                }
            }
        }
    }
}

impl std::iter::FusedIterator for IpPackets<'_> {}

/// Internet checksum (RFC 1071) of `bytes`: the ones' complement of the
/// ones' complement sum of the big-endian 16-bit words.
pub(crate) fn internet_checksum(bytes: &[u8]) -> u16 {
    let mut sum: u32 = 0;
    let mut chunks = bytes.chunks_exact(2);
    for c in &mut chunks {
        if let [a, b] = c {
            sum += u32::from(u16::from_be_bytes([*a, *b]));
        }
    }
    if let [last] = chunks.remainder() {
        sum += u32::from(*last) << 8;
    }
    while sum > 0xFFFF {
        sum = (sum & 0xFFFF) + (sum >> 16);
    }
    !(sum as u16)
}

fn parse<'a>(frame: &CapturedFrame<'a>) -> Parsed<'a> {
    let cut = if frame.is_truncated() {
        Skip::Truncated
    } else {
        Skip::BadHeader
    };
    match network_layer(frame.link_type, frame.data) {
        NetworkLayer::Ipv4(b) => parse_ipv4(b, cut),
        NetworkLayer::Ipv6(b) => parse_ipv6(b, cut),
        NetworkLayer::NotIp => Parsed::Skip(Skip::NotIp),
        NetworkLayer::Short => Parsed::Skip(cut),
        NetworkLayer::UnsupportedLink => Parsed::Skip(Skip::UnsupportedLink),
    }
}

fn parse_ipv4(b: &[u8], cut: Skip) -> Parsed<'_> {
    let Some(&first) = b.first() else {
        return Parsed::Skip(cut);
    };
    if first >> 4 != 4 {
        return Parsed::Skip(Skip::BadHeader);
    }
    let ihl = usize::from(first & 0x0F) * 4;
    let (Some(total), Some(flags), Some(header)) = (be_u16(b, 2), be_u16(b, 6), b.get(..ihl))
    else {
        return Parsed::Skip(cut);
    };
    let total = usize::from(total);
    if ihl < 20 || total < ihl {
        return Parsed::Skip(Skip::BadHeader);
    }
    if internet_checksum(header) != 0 {
        return Parsed::Skip(Skip::BadChecksum);
    }
    // A total length beyond a frame that was not cut by the snapshot length:
    // some writers (VeloView's position packets) store a wrong one. Read to
    // the frame's end (counted; the UDP length still has to fit).
    let (payload, length_mismatch) = match (b.get(ihl..total), cut) {
        (Some(p), _) => (p, false),
        (None, Skip::BadHeader) => (b.get(ihl..).unwrap_or(&[]), true),
        (None, _) => return Parsed::Skip(cut),
    };
    let (Some(&protocol), Some(id), Some(src), Some(dst)) =
        (b.get(9), be_u16(b, 4), be_u32(b, 12), be_u32(b, 16))
    else {
        return Parsed::Skip(Skip::BadHeader);
    };
    let src = IpAddr::V4(Ipv4Addr::from(src));
    let dst = IpAddr::V4(Ipv4Addr::from(dst));
    let more = flags & 0x2000 != 0;
    let start = usize::from(flags & 0x1FFF) * 8;
    if more || start != 0 {
        if length_mismatch {
            return Parsed::Skip(Skip::BadHeader);
        }
        let key = FragmentKey {
            src,
            dst,
            id: u32::from(id),
            protocol,
        };
        return Parsed::Fragment {
            key,
            start,
            more,
            protocol,
            payload,
            ipv6: false,
        };
    }
    Parsed::Packet {
        src,
        dst,
        protocol,
        payload,
        length_mismatch,
    }
}

enum Walk {
    Final {
        protocol: u8,
        start: usize,
    },
    Fragment {
        next: u8,
        start: usize,
        more: bool,
        id: u32,
        payload_at: usize,
    },
}

/// Walks IPv6 extension headers from `next` over `data`.
fn walk_ipv6_extensions(mut next: u8, data: &[u8]) -> std::result::Result<Walk, Skip> {
    let mut at = 0usize;
    loop {
        let here = data.get(at..).ok_or(Skip::BadHeader)?;
        let len = match next {
            0 | 43 | 60 | 135 | 139 | 140 => {
                (usize::from(*here.get(1).ok_or(Skip::BadHeader)?) + 1) * 8
            }
            51 => (usize::from(*here.get(1).ok_or(Skip::BadHeader)?) + 2) * 4,
            44 => {
                let (Some(&inner), Some(off_flags), Some(id)) =
                    (here.first(), be_u16(here, 2), be_u32(here, 4))
                else {
                    return Err(Skip::BadHeader);
                };
                let start = usize::from(off_flags & 0xFFF8);
                let more = off_flags & 1 != 0;
                if start == 0 && !more {
                    // Atomic fragment: a whole datagram behind a fragment header.
                    next = inner;
                    at += 8;
                    continue;
                }
                return Ok(Walk::Fragment {
                    next: inner,
                    start,
                    more,
                    id,
                    payload_at: at + 8,
                });
            }
            protocol => {
                return Ok(Walk::Final {
                    protocol,
                    start: at,
                });
            }
        };
        if here.len() < len {
            return Err(Skip::BadHeader);
        }
        next = *here.first().ok_or(Skip::BadHeader)?;
        at += len;
    }
}

fn parse_ipv6(b: &[u8], cut: Skip) -> Parsed<'_> {
    let Some(&first) = b.first() else {
        return Parsed::Skip(cut);
    };
    if first >> 4 != 6 {
        return Parsed::Skip(Skip::BadHeader);
    }
    let (Some(payload_len), Some(&next), Some(src), Some(dst)) =
        (be_u16(b, 4), b.get(6), b.get(8..24), b.get(24..40))
    else {
        return Parsed::Skip(cut);
    };
    if payload_len == 0 {
        // Jumbogram (RFC 2675) or empty: not for sensor traffic.
        return Parsed::Skip(Skip::BadHeader);
    }
    let Some(data) = b.get(40..40 + usize::from(payload_len)) else {
        return Parsed::Skip(cut);
    };
    let to_addr = |s: &[u8]| <[u8; 16]>::try_from(s).map(|a| IpAddr::V6(Ipv6Addr::from(a)));
    let (Ok(src), Ok(dst)) = (to_addr(src), to_addr(dst)) else {
        return Parsed::Skip(Skip::BadHeader);
    };
    match walk_ipv6_extensions(next, data) {
        Ok(Walk::Final { protocol, start }) => match data.get(start..) {
            Some(payload) => Parsed::Packet {
                src,
                dst,
                protocol,
                payload,
                length_mismatch: false,
            },
            None => Parsed::Skip(Skip::BadHeader),
        },
        Ok(Walk::Fragment {
            next,
            start,
            more,
            id,
            payload_at,
        }) => match data.get(payload_at..) {
            Some(payload) => Parsed::Fragment {
                key: FragmentKey {
                    src,
                    dst,
                    id,
                    protocol: 0,
                },
                start,
                more,
                protocol: next,
                payload,
                ipv6: true,
            },
            None => Parsed::Skip(Skip::BadHeader),
        },
        Err(skip) => Parsed::Skip(skip),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn checksum_of_rfc1071_example() {
        // RFC 1071 §3 example words 0001 f203 f4f5 f6f7: sum ddf2, checksum 220d.
        assert_eq!(
            internet_checksum(&[0x00, 0x01, 0xf2, 0x03, 0xf4, 0xf5, 0xf6, 0xf7]),
            0x220d
        );
    }

    #[test]
    fn ipv6_extension_header_chain() {
        // hop-by-hop (8 bytes) -> destination options (16 bytes) -> UDP
        let mut data = vec![60, 0, 0, 0, 0, 0, 0, 0];
        data.extend_from_slice(&[17, 1]);
        data.extend_from_slice(&[0; 14]);
        data.extend_from_slice(&[0xAA; 8]);
        match walk_ipv6_extensions(0, &data) {
            Ok(Walk::Final { protocol, start }) => assert_eq!((protocol, start), (17, 24)),
            _ => panic!("chain not walked"),
        }
        assert!(walk_ipv6_extensions(0, &data[..20]).is_err());
    }
}
