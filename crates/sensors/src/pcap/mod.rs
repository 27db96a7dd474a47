//! pcap and pcapng captures: frames, IP packets and UDP datagrams, zero-copy.
//!
//! The reader works on the whole file as one byte slice (the caller
//! memory-maps it) and hands out slices of it:
//!
//! - [`Capture`] detects the container (classic pcap with µs or ns
//!   timestamps in either byte order, or pcapng with any number of sections
//!   and interfaces) and iterates [`CapturedFrame`]s ([`Frames`]);
//! - [`IpPackets`] strips the link layer ([`LinkType`]: Ethernet with
//!   802.1Q/QinQ tags, Linux cooked SLL and SLL2, BSD loopback/null, raw IP),
//!   checks IPv4/IPv6 headers and reassembles fragments, yielding every
//!   [`IpPacket`] with its protocol number (so a TCP reassembler can sit
//!   beside UDP);
//! - [`UdpDatagrams`] keeps the UDP datagrams whose destination port passes a
//!   [`PortFilter`], yielding [`UdpDatagram`]s and counting everything else
//!   in [`UdpStats`];
//! - [`TcpSegments`] keeps the TCP segments from or to a set of ports, and
//!   [`TcpReassembler`] puts each stream back in order (retransmissions and
//!   overlaps dropped, gaps reported).
//!
//! A cut final record or a broken container structure ends iteration with one
//! [`crate::Error`] naming the byte offset; frames whose contents are corrupt
//! (bad IP header, bad checksum, cut by the snapshot length) are counted and
//! skipped. Nothing here panics on any input.
//!
//! [`PcapWriter`] and [`PcapngWriter`] encode captures, and the `encode_*`
//! functions build Ethernet/IPv4/IPv6/UDP frames, for tests and the simulator.
//!
//! See [`Capture`] for an example.

mod classic;
mod ip;
mod link;
mod pcapng;
mod tcp;
mod udp;
mod writer;

pub use ip::{FRAGMENT_TIMEOUT_NS, IpPacket, IpPackets, IpStats, MAX_FRAGMENT_SETS};
pub use link::LinkType;
pub use tcp::{
    FlowId, FlowStats, MAX_PENDING_BYTES, StreamEvent, TcpReassembler, TcpSegment, TcpSegments,
    TcpStats, tcp_flags,
};
pub use udp::{PortFilter, UdpDatagram, UdpDatagrams, UdpStats};
pub use writer::{
    Ipv4Header, Ipv6Header, PcapWriter, PcapngWriter, TcpHeader, encode_ethernet_header,
    encode_tcp_ipv4_ethernet, encode_udp_header, encode_udp_ipv4_ethernet, ipv4_header_checksum,
    udp_ipv4_ethernet_frame,
};

use crate::error::{Error, Result};

/// Byte order of a container's fixed fields.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ByteOrder {
    /// Least significant byte first.
    Little,
    /// Most significant byte first.
    Big,
}

impl ByteOrder {
    pub(crate) fn u16(self, b: &[u8], at: usize) -> Option<u16> {
        let a: [u8; 2] = b.get(at..at.checked_add(2)?)?.try_into().ok()?;
        Some(match self {
            ByteOrder::Little => u16::from_le_bytes(a),
            ByteOrder::Big => u16::from_be_bytes(a),
        })
    }

    pub(crate) fn u32(self, b: &[u8], at: usize) -> Option<u32> {
        let a: [u8; 4] = b.get(at..at.checked_add(4)?)?.try_into().ok()?;
        Some(match self {
            ByteOrder::Little => u32::from_le_bytes(a),
            ByteOrder::Big => u32::from_be_bytes(a),
        })
    }

    pub(crate) fn i64(self, b: &[u8], at: usize) -> Option<i64> {
        let a: [u8; 8] = b.get(at..at.checked_add(8)?)?.try_into().ok()?;
        Some(match self {
            ByteOrder::Little => i64::from_le_bytes(a),
            ByteOrder::Big => i64::from_be_bytes(a),
        })
    }

    pub(crate) fn put_u16(self, out: &mut Vec<u8>, v: u16) {
        match self {
            ByteOrder::Little => out.extend_from_slice(&v.to_le_bytes()),
            ByteOrder::Big => out.extend_from_slice(&v.to_be_bytes()),
        }
    }

    pub(crate) fn put_u32(self, out: &mut Vec<u8>, v: u32) {
        match self {
            ByteOrder::Little => out.extend_from_slice(&v.to_le_bytes()),
            ByteOrder::Big => out.extend_from_slice(&v.to_be_bytes()),
        }
    }

    pub(crate) fn put_i64(self, out: &mut Vec<u8>, v: i64) {
        match self {
            ByteOrder::Little => out.extend_from_slice(&v.to_le_bytes()),
            ByteOrder::Big => out.extend_from_slice(&v.to_be_bytes()),
        }
    }
}

/// Big-endian u16 at `at` (network byte order), `None` past the end.
pub(crate) fn be_u16(b: &[u8], at: usize) -> Option<u16> {
    ByteOrder::Big.u16(b, at)
}

/// Big-endian u32 at `at` (network byte order), `None` past the end.
pub(crate) fn be_u32(b: &[u8], at: usize) -> Option<u32> {
    ByteOrder::Big.u32(b, at)
}

/// Resolution of classic pcap record timestamps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum TimestampResolution {
    /// Fraction field in microseconds (magic 0xA1B2C3D4).
    Microsecond,
    /// Fraction field in nanoseconds (magic 0xA1B23C4D).
    Nanosecond,
}

/// The container a [`Capture`] was recognised as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum CaptureFormat {
    /// Classic libpcap file.
    Pcap {
        /// Byte order of the headers.
        byte_order: ByteOrder,
        /// Timestamp resolution.
        resolution: TimestampResolution,
        /// Link type of every record.
        link_type: LinkType,
        /// Snapshot length: the most bytes captured per frame.
        snaplen: u32,
    },
    /// pcapng file (byte order, link types and timestamp resolution are per
    /// section and per interface).
    Pcapng,
}

/// One captured link-layer frame, borrowed from the capture bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CapturedFrame<'a> {
    /// Host receive time, nanoseconds since the UNIX epoch (UTC host clock).
    pub timestamp_ns: i64,
    /// Link layer of `data`.
    pub link_type: LinkType,
    /// The captured bytes (at most the snapshot length).
    pub data: &'a [u8],
    /// Length of the frame on the wire, bytes (larger than `data.len()` when
    /// the snapshot length cut it).
    pub original_len: u32,
    /// Byte offset of the record (pcap record header or pcapng block) in the file.
    pub offset: u64,
    /// Zero-based index of the packet record in the file (skipped records count).
    pub record_index: u64,
    /// pcapng interface id (0 for classic pcap).
    pub interface_id: u32,
}

impl CapturedFrame<'_> {
    /// True when fewer bytes were captured than were on the wire.
    pub fn is_truncated(&self) -> bool {
        (self.data.len() as u64) < u64::from(self.original_len)
    }
}

/// What the frame reader saw at the container level.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FrameStats {
    /// Frames handed out.
    pub frames: u64,
    /// Frames handed out with fewer bytes than on the wire (snapshot length).
    pub cut_by_snaplen: u64,
    /// Packet records skipped because their contents were invalid although
    /// the container framing was intact (pcapng: unknown interface, captured
    /// length beyond the block, timestamp out of range).
    pub bad_records: u64,
    /// pcapng simple packet blocks skipped: they carry no timestamp.
    pub untimed_packets: u64,
    /// pcapng blocks without packets (statistics, name resolution, custom,
    /// unknown types), skipped as expected.
    pub other_blocks: u64,
    /// pcapng sections seen (0 for classic pcap).
    pub sections: u64,
}

/// A pcap or pcapng capture over a byte slice.
///
/// ```
/// use sensors::pcap::{Capture, LinkType, PortFilter, PcapWriter, TimestampResolution, udp_ipv4_ethernet_frame};
/// use std::net::SocketAddrV4;
///
/// // A capture with one datagram to port 2368 and one to port 9999.
/// let sensor: SocketAddrV4 = "192.168.1.201:2368".parse().unwrap();
/// let host: SocketAddrV4 = "192.168.1.77:2368".parse().unwrap();
/// let other: SocketAddrV4 = "192.168.1.77:9999".parse().unwrap();
/// let mut writer = PcapWriter::new(Vec::new(), TimestampResolution::Microsecond, LinkType::ETHERNET)?;
/// writer.write_frame(1_500_000_000_000_000_000, &udp_ipv4_ethernet_frame(sensor, host, None, &[1, 2, 3])?)?;
/// writer.write_frame(1_500_000_000_000_001_000, &udp_ipv4_ethernet_frame(sensor, other, None, &[4])?)?;
/// let bytes: Vec<u8> = writer.into_inner();
///
/// // Reading: open the bytes (usually a memory-mapped file), keep port 2368.
/// let capture = Capture::new(&bytes)?;
/// let mut datagrams = capture.udp_datagrams(PortFilter::destination([2368]));
/// let mut payloads = Vec::new();
/// for datagram in &mut datagrams {
///     let datagram = datagram?; // an error ends the capture (e.g. a cut last record)
///     assert_eq!(datagram.dst.port(), 2368);
///     payloads.push((datagram.timestamp_ns, datagram.payload.to_vec()));
/// }
/// assert_eq!(payloads, vec![(1_500_000_000_000_000_000, vec![1, 2, 3])]);
/// assert_eq!(datagrams.stats().other_ports, 1);
/// # Ok::<(), sensors::Error>(())
/// ```
#[derive(Debug, Clone, Copy)]
pub struct Capture<'a> {
    bytes: &'a [u8],
    format: CaptureFormat,
}

const PCAPNG_SHB: [u8; 4] = [0x0A, 0x0D, 0x0D, 0x0A];

impl<'a> Capture<'a> {
    /// Recognises the container from its first bytes and checks its header.
    ///
    /// Errors: [`Error::Truncated`] if the file header is cut,
    /// [`Error::BadMagic`] if the bytes are neither pcap nor pcapng.
    pub fn new(bytes: &'a [u8]) -> Result<Self> {
        let magic: [u8; 4] = match bytes.get(..4).and_then(|m| m.try_into().ok()) {
            Some(m) => m,
            None => {
                return Err(Error::Truncated {
                    what: "capture file magic",
                    offset: 0,
                    needed: 4,
                    available: bytes.len(),
                });
            }
        };
        if magic == PCAPNG_SHB {
            pcapng::check_first_section(bytes)?;
            return Ok(Capture {
                bytes,
                format: CaptureFormat::Pcapng,
            });
        }
        let format = classic::parse_file_header(bytes)?;
        Ok(Capture { bytes, format })
    }

    /// The container and, for classic pcap, its header fields.
    pub fn format(&self) -> CaptureFormat {
        self.format
    }

    /// The whole input.
    pub fn bytes(&self) -> &'a [u8] {
        self.bytes
    }

    /// Iterates the captured frames in file order.
    pub fn frames(&self) -> Frames<'a> {
        let inner = match self.format {
            CaptureFormat::Pcap {
                byte_order,
                resolution,
                link_type,
                snaplen,
            } => FramesInner::Classic(classic::Records::new(
                self.bytes, byte_order, resolution, link_type, snaplen,
            )),
            CaptureFormat::Pcapng => FramesInner::Pcapng(pcapng::Blocks::new(self.bytes)),
        };
        Frames {
            inner,
            stats: FrameStats::default(),
            finished: false,
        }
    }

    /// Iterates the IP packets (all protocols), fragments reassembled.
    pub fn ip_packets(&self) -> IpPackets<'a> {
        IpPackets::new(self.frames())
    }

    /// Iterates the TCP segments from or to any of `ports` (every segment
    /// when `ports` is empty).
    pub fn tcp_segments(&self, ports: &[u16]) -> TcpSegments<'a> {
        TcpSegments::new(self.ip_packets(), ports.to_vec())
    }

    /// Iterates the UDP datagrams whose destination port passes `filter`.
    pub fn udp_datagrams(&self, filter: PortFilter) -> UdpDatagrams<'a> {
        UdpDatagrams::new(self.ip_packets(), filter)
    }
}

enum FramesInner<'a> {
    Classic(classic::Records<'a>),
    Pcapng(pcapng::Blocks<'a>),
}

/// Iterator over the [`CapturedFrame`]s of a [`Capture`].
///
/// Yields `Err` once, for a cut final record or a broken container
/// structure, and then ends.
pub struct Frames<'a> {
    inner: FramesInner<'a>,
    stats: FrameStats,
    finished: bool,
}

impl<'a> Frames<'a> {
    /// Counts so far.
    pub fn stats(&self) -> FrameStats {
        self.stats
    }
}

impl std::fmt::Debug for Frames<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frames")
            .field("stats", &self.stats)
            .field("finished", &self.finished)
            .finish()
    }
}

impl<'a> Iterator for Frames<'a> {
    type Item = Result<CapturedFrame<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.finished {
            return None;
        }
        let item = match &mut self.inner {
            FramesInner::Classic(r) => r.next_frame(),
            FramesInner::Pcapng(b) => b.next_frame(&mut self.stats),
        };
        match &item {
            Some(Ok(frame)) => {
                self.stats.frames += 1;
                if frame.is_truncated() {
                    self.stats.cut_by_snaplen += 1;
                }
            }
            Some(Err(_)) | None => self.finished = true,
        }
        item
    }
}

impl std::iter::FusedIterator for Frames<'_> {}
