//! UDP datagrams (RFC 768: source port, destination port, length, checksum —
//! u16 each, big-endian), demultiplexed by destination port.
//!
//! The UDP checksum is not verified: hosts that offload it capture their
//! own datagrams with a wrong one, and sensors may send 0.

use std::borrow::Cow;
use std::net::SocketAddr;

use super::ip::{IpPackets, IpStats};
use super::{FrameStats, be_u16};
use crate::error::Result;

const PROTOCOL_UDP: u8 = 17;
const UDP_HEADER_LEN: usize = 8;

/// Which UDP datagrams to keep, by destination port.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub enum PortFilter {
    /// Keep every datagram.
    #[default]
    Any,
    /// Keep datagrams whose destination port is one of these.
    Destination(Vec<u16>),
}

impl PortFilter {
    /// Keeps datagrams sent to any of `ports`.
    pub fn destination(ports: impl IntoIterator<Item = u16>) -> Self {
        PortFilter::Destination(ports.into_iter().collect())
    }

    /// True when a datagram to `port` is kept.
    pub fn accepts(&self, port: u16) -> bool {
        match self {
            PortFilter::Any => true,
            PortFilter::Destination(ports) => ports.contains(&port),
        }
    }
}

/// One UDP datagram of a capture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct UdpDatagram<'a> {
    /// Host receive time, ns since the UNIX epoch (UTC host clock; for a
    /// reassembled datagram, of its last fragment).
    pub timestamp_ns: i64,
    /// Sender address and port.
    pub src: SocketAddr,
    /// Receiver address and port (the port the filter looked at).
    pub dst: SocketAddr,
    /// UDP payload: borrowed from the capture; owned only when the IP
    /// packet was reassembled from fragments.
    pub payload: Cow<'a, [u8]>,
    /// Zero-based index of the packet record in the file (of the last fragment).
    pub record_index: u64,
    /// Byte offset of the record in the file (of the last fragment).
    pub offset: u64,
    /// True when the IP packet was reassembled from fragments.
    pub reassembled: bool,
}

/// Everything [`UdpDatagrams`] counted, so that nothing is dropped silently.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct UdpStats {
    /// Container-level counts (frames, cut frames, skipped records).
    pub capture: FrameStats,
    /// IP-layer counts (non-IP, bad headers, fragments, ...).
    pub ip: IpStats,
    /// Datagrams handed out.
    pub datagrams: u64,
    /// IP packets of another protocol than UDP.
    pub non_udp: u64,
    /// UDP headers with an impossible length, skipped.
    pub bad_udp_headers: u64,
    /// Datagrams whose destination port the filter rejected.
    pub other_ports: u64,
}

impl UdpStats {
    /// Frames read from the container.
    pub fn frames(&self) -> u64 {
        self.capture.frames
    }

    /// Frames or records skipped as corrupt at any layer (container records,
    /// link/IP headers, IPv4 checksums, UDP headers).
    pub fn bad_headers(&self) -> u64 {
        self.capture.bad_records
            + self.ip.bad_headers
            + self.ip.bad_checksums
            + self.bad_udp_headers
    }
}

/// Iterator over the UDP datagrams of a capture (see [`super::Capture::udp_datagrams`]).
///
/// Yields the container error, if any (e.g. a cut last record), and then
/// ends; [`UdpDatagrams::stats`] tells what was skipped.
#[derive(Debug)]
pub struct UdpDatagrams<'a> {
    ip: IpPackets<'a>,
    filter: PortFilter,
    datagrams: u64,
    non_udp: u64,
    bad_udp_headers: u64,
    other_ports: u64,
}

impl<'a> UdpDatagrams<'a> {
    pub(crate) fn new(ip: IpPackets<'a>, filter: PortFilter) -> Self {
        UdpDatagrams {
            ip,
            filter,
            datagrams: 0,
            non_udp: 0,
            bad_udp_headers: 0,
            other_ports: 0,
        }
    }

    /// Counts so far (complete once the iterator has ended).
    pub fn stats(&self) -> UdpStats {
        UdpStats {
            capture: self.ip.frame_stats(),
            ip: self.ip.stats(),
            datagrams: self.datagrams,
            non_udp: self.non_udp,
            bad_udp_headers: self.bad_udp_headers,
            other_ports: self.other_ports,
        }
    }
}

impl<'a> Iterator for UdpDatagrams<'a> {
    type Item = Result<UdpDatagram<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let packet = match self.ip.next()? {
                Ok(p) => p,
                Err(e) => return Some(Err(e)),
            };
            if packet.protocol != PROTOCOL_UDP {
                self.non_udp += 1;
                continue;
            }
            let (Some(src_port), Some(dst_port), Some(len)) = (
                be_u16(&packet.payload, 0),
                be_u16(&packet.payload, 2),
                be_u16(&packet.payload, 4),
            ) else {
                self.bad_udp_headers += 1;
                continue;
            };
            let len = usize::from(len);
            if len < UDP_HEADER_LEN || len > packet.payload.len() {
                self.bad_udp_headers += 1;
                continue;
            }
            if !self.filter.accepts(dst_port) {
                self.other_ports += 1;
                continue;
            }
            let payload = match packet.payload {
                Cow::Borrowed(b) => match b.get(UDP_HEADER_LEN..len) {
                    Some(p) => Cow::Borrowed(p),
                    None => {
                        self.bad_udp_headers += 1;
                        continue;
                    }
                },
                Cow::Owned(mut v) => {
                    v.truncate(len);
                    v.drain(..UDP_HEADER_LEN);
                    Cow::Owned(v)
                }
            };
            self.datagrams += 1;
            return Some(Ok(UdpDatagram {
                timestamp_ns: packet.timestamp_ns,
                src: SocketAddr::new(packet.src, src_port),
                dst: SocketAddr::new(packet.dst, dst_port),
                payload,
                record_index: packet.record_index,
                offset: packet.offset,
                reassembled: packet.reassembled,
            }));
        }
    }
}

impl std::iter::FusedIterator for UdpDatagrams<'_> {}
