//! TCP segments (RFC 9293 header: ports, sequence and acknowledgement
//! numbers, data offset, flags) and a per-flow stream reassembler.
//!
//! [`TcpSegments`] hands out the segments of a capture whose source or
//! destination port is one of a set (a LUX serves port 12002, so its data
//! flows *from* that port). [`TcpReassembler`] puts each direction of each
//! connection back in sequence order: retransmitted bytes and overlaps are
//! dropped (first copy wins), out-of-order segments wait until the hole
//! before them fills, and a hole that never fills (a segment the capture
//! missed) is reported as a [`StreamEvent::Gap`] with its size — the bytes
//! around it are never spliced silently. The TCP checksum is not verified
//! (hosts that offload it capture their own segments with a wrong one).

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::net::SocketAddr;

use super::ip::{IpPackets, IpStats};
use super::{FrameStats, be_u16, be_u32};
use crate::error::Result;

const PROTOCOL_TCP: u8 = 6;
const TCP_MIN_HEADER_LEN: usize = 20;

/// TCP flag bits (header byte 13).
pub mod tcp_flags {
    /// No more data from the sender.
    pub const FIN: u8 = 0x01;
    /// Synchronise sequence numbers (connection start).
    pub const SYN: u8 = 0x02;
    /// Reset the connection.
    pub const RST: u8 = 0x04;
    /// Push.
    pub const PSH: u8 = 0x08;
    /// The acknowledgement number is valid.
    pub const ACK: u8 = 0x10;
}

/// One TCP segment of a capture.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TcpSegment<'a> {
    /// Host receive time, ns since the UNIX epoch.
    pub timestamp_ns: i64,
    /// Sender address and port.
    pub src: SocketAddr,
    /// Receiver address and port.
    pub dst: SocketAddr,
    /// Sequence number of the first payload byte (of the SYN when SYN is set).
    pub seq: u32,
    /// Acknowledgement number.
    pub ack: u32,
    /// Flag bits (see [`tcp_flags`]).
    pub flags: u8,
    /// Segment payload: borrowed from the capture; owned only when the IP
    /// packet was reassembled from fragments.
    pub payload: Cow<'a, [u8]>,
    /// Zero-based index of the packet record in the file.
    pub record_index: u64,
    /// Byte offset of the record in the file.
    pub offset: u64,
}

/// Everything [`TcpSegments`] counted.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TcpStats {
    /// Container-level counts.
    pub capture: FrameStats,
    /// IP-layer counts.
    pub ip: IpStats,
    /// Segments handed out.
    pub segments: u64,
    /// IP packets of another protocol than TCP.
    pub non_tcp: u64,
    /// TCP headers with an impossible data offset, skipped.
    pub bad_tcp_headers: u64,
    /// Segments whose ports the filter rejected.
    pub other_ports: u64,
}

/// Iterator over the TCP segments of a capture (see [`super::Capture::tcp_segments`]).
///
/// Yields the container error, if any, and then ends.
#[derive(Debug)]
pub struct TcpSegments<'a> {
    ip: IpPackets<'a>,
    ports: Vec<u16>,
    segments: u64,
    non_tcp: u64,
    bad_tcp_headers: u64,
    other_ports: u64,
}

impl<'a> TcpSegments<'a> {
    pub(crate) fn new(ip: IpPackets<'a>, ports: Vec<u16>) -> Self {
        TcpSegments {
            ip,
            ports,
            segments: 0,
            non_tcp: 0,
            bad_tcp_headers: 0,
            other_ports: 0,
        }
    }

    /// Counts so far (complete once the iterator has ended).
    pub fn stats(&self) -> TcpStats {
        TcpStats {
            capture: self.ip.frame_stats(),
            ip: self.ip.stats(),
            segments: self.segments,
            non_tcp: self.non_tcp,
            bad_tcp_headers: self.bad_tcp_headers,
            other_ports: self.other_ports,
        }
    }
}

impl<'a> Iterator for TcpSegments<'a> {
    type Item = Result<TcpSegment<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let packet = match self.ip.next()? {
                Ok(p) => p,
                Err(e) => return Some(Err(e)),
            };
            if packet.protocol != PROTOCOL_TCP {
                self.non_tcp += 1;
                continue;
            }
            let p = &packet.payload;
            let (Some(src_port), Some(dst_port), Some(seq), Some(ack), Some(&off), Some(&flags)) = (
                be_u16(p, 0),
                be_u16(p, 2),
                be_u32(p, 4),
                be_u32(p, 8),
                p.get(12),
                p.get(13),
            ) else {
                self.bad_tcp_headers += 1;
                continue;
            };
            let header_len = usize::from(off >> 4) * 4;
            if header_len < TCP_MIN_HEADER_LEN || header_len > p.len() {
                self.bad_tcp_headers += 1;
                continue;
            }
            if !self.ports.is_empty()
                && !self.ports.contains(&src_port)
                && !self.ports.contains(&dst_port)
            {
                self.other_ports += 1;
                continue;
            }
            let payload = match packet.payload {
                Cow::Borrowed(b) => Cow::Borrowed(b.get(header_len..).unwrap_or_default()),
                Cow::Owned(mut v) => {
                    v.drain(..header_len);
                    Cow::Owned(v)
                }
            };
            self.segments += 1;
            return Some(Ok(TcpSegment {
                timestamp_ns: packet.timestamp_ns,
                src: SocketAddr::new(packet.src, src_port),
                dst: SocketAddr::new(packet.dst, dst_port),
                seq,
                ack,
                flags,
                payload,
                record_index: packet.record_index,
                offset: packet.offset,
            }));
        }
    }
}

impl std::iter::FusedIterator for TcpSegments<'_> {}

/// One direction of one connection: sender → receiver. A new SYN on the
/// same addresses starts a new stream (a reconnection), with a new index.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct FlowId {
    /// Sender.
    pub src: SocketAddr,
    /// Receiver.
    pub dst: SocketAddr,
    /// Zero-based number of this stream among all streams seen, in order of
    /// their first segment.
    pub stream: u32,
}

/// Counts of one reassembled stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FlowStats {
    /// Segments with payload seen.
    pub segments: u64,
    /// Bytes delivered in order.
    pub bytes: u64,
    /// Segments that came ahead of a hole and waited.
    pub out_of_order_segments: u64,
    /// Segments whose bytes had all been delivered already (retransmissions), dropped.
    pub retransmitted_segments: u64,
    /// Bytes dropped as already delivered or already waiting (retransmissions, overlaps).
    pub duplicate_bytes: u64,
    /// Holes the capture never filled.
    pub gaps: u64,
    /// Bytes missing in those holes.
    pub gap_bytes: u64,
}

/// What the reassembler hands on for a stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum StreamEvent<'s> {
    /// The next in-order bytes of the stream.
    Data {
        /// Stream offset of the first byte (bytes since the stream's first data byte).
        stream_offset: u64,
        /// The bytes.
        bytes: &'s [u8],
        /// Host receive time of the segment that carried them, ns since the UNIX epoch.
        timestamp_ns: i64,
    },
    /// Bytes the capture does not have: the stream continues `missing`
    /// bytes further on.
    Gap {
        /// Stream offset where the hole begins.
        stream_offset: u64,
        /// Size of the hole, bytes.
        missing: u64,
    },
}

/// Largest amount of out-of-order data held per stream; beyond it the
/// hole before it is declared a gap.
pub const MAX_PENDING_BYTES: usize = 4 << 20;

#[derive(Debug)]
struct Flow {
    id: FlowId,
    /// Sequence number of the byte at stream offset 0.
    isn: u32,
    /// Stream offset of the next byte to deliver.
    next: u64,
    /// Waiting segments by stream offset: (bytes, timestamp).
    pending: BTreeMap<u64, (Vec<u8>, i64)>,
    pending_bytes: usize,
    stats: FlowStats,
    /// FIN or RST seen.
    closed: bool,
}

impl Flow {
    /// Stream offset of sequence number `seq`, taken as the nearest to `next`.
    fn offset_of(&self, seq: u32) -> Option<u64> {
        let rel_next = (self.next as u32).wrapping_add(self.isn);
        let delta = seq.wrapping_sub(rel_next) as i32;
        let off = self.next as i64 + i64::from(delta);
        u64::try_from(off).ok()
    }

    fn accept(
        &mut self,
        start: u64,
        data: &[u8],
        ts: i64,
        deliver: &mut impl FnMut(FlowId, StreamEvent<'_>),
    ) {
        let end = start + data.len() as u64;
        if end <= self.next {
            self.stats.retransmitted_segments += 1;
            self.stats.duplicate_bytes += data.len() as u64;
            return;
        }
        if start > self.next {
            // Ahead of a hole: wait (overlaps with waiting data are trimmed on delivery).
            self.stats.out_of_order_segments += 1;
            match self.pending.get(&start) {
                Some((have, _)) if have.len() >= data.len() => {
                    self.stats.duplicate_bytes += data.len() as u64;
                }
                _ => {
                    if let Some((old, _)) = self.pending.insert(start, (data.to_vec(), ts)) {
                        self.stats.duplicate_bytes += old.len() as u64;
                        self.pending_bytes -= old.len();
                    }
                    self.pending_bytes += data.len();
                }
            }
            if self.pending_bytes > MAX_PENDING_BYTES {
                self.skip_hole(deliver);
            }
            return;
        }
        let skip = (self.next - start) as usize;
        self.stats.duplicate_bytes += skip as u64;
        self.deliver(&data[skip..], ts, deliver);
        self.drain(deliver);
    }

    fn deliver(
        &mut self,
        bytes: &[u8],
        ts: i64,
        deliver: &mut impl FnMut(FlowId, StreamEvent<'_>),
    ) {
        if bytes.is_empty() {
            return;
        }
        deliver(
            self.id,
            StreamEvent::Data {
                stream_offset: self.next,
                bytes,
                timestamp_ns: ts,
            },
        );
        self.next += bytes.len() as u64;
        self.stats.bytes += bytes.len() as u64;
    }

    /// Delivers waiting segments that have become in order.
    fn drain(&mut self, deliver: &mut impl FnMut(FlowId, StreamEvent<'_>)) {
        while let Some(entry) = self.pending.first_entry() {
            let start = *entry.key();
            if start > self.next {
                break;
            }
            let (data, ts) = entry.remove();
            self.pending_bytes -= data.len();
            let end = start + data.len() as u64;
            if end <= self.next {
                self.stats.duplicate_bytes += data.len() as u64;
                continue;
            }
            let skip = (self.next - start) as usize;
            self.stats.duplicate_bytes += skip as u64;
            self.deliver(&data[skip..], ts, deliver);
        }
    }

    /// Declares the hole before the first waiting segment a gap and moves on.
    fn skip_hole(&mut self, deliver: &mut impl FnMut(FlowId, StreamEvent<'_>)) {
        let Some((&start, _)) = self.pending.first_key_value() else {
            return;
        };
        if start > self.next {
            let missing = start - self.next;
            deliver(
                self.id,
                StreamEvent::Gap {
                    stream_offset: self.next,
                    missing,
                },
            );
            self.stats.gaps += 1;
            self.stats.gap_bytes += missing;
            self.next = start;
        }
        self.drain(deliver);
    }

    /// End of the capture: every remaining hole is a gap.
    fn finish(&mut self, deliver: &mut impl FnMut(FlowId, StreamEvent<'_>)) {
        while !self.pending.is_empty() {
            self.skip_hole(deliver);
        }
    }
}

/// Puts the TCP streams of a capture back in order, one stream per
/// direction and connection (see the module documentation).
///
/// ```
/// use sensors::pcap::{FlowId, StreamEvent, TcpReassembler};
/// # use sensors::pcap::TcpSegment;
/// # use std::borrow::Cow;
/// let seg = |seq: u32, data: &'static [u8]| TcpSegment {
///     timestamp_ns: 0, src: "192.168.0.1:12002".parse().unwrap(),
///     dst: "192.168.0.100:40000".parse().unwrap(), seq, ack: 0, flags: 0x18,
///     payload: Cow::Borrowed(data), record_index: 0, offset: 0 };
/// let mut out = Vec::new();
/// let mut r = TcpReassembler::new();
/// let mut take = |_: FlowId, e: StreamEvent<'_>| if let StreamEvent::Data { bytes, .. } = e {
///     out.extend_from_slice(bytes) };
/// r.push(&seg(100, b"hello "), &mut take);
/// r.push(&seg(112, b"!"), &mut take);        // ahead of a hole: waits
/// r.push(&seg(106, b"world"), &mut take);    // hole at 111 remains
/// r.push(&seg(100, b"hello "), &mut take);   // retransmission: dropped
/// let stats = r.finish(&mut take);
/// assert_eq!(out, b"hello world!");
/// assert_eq!((stats[0].1.gaps, stats[0].1.gap_bytes, stats[0].1.retransmitted_segments), (1, 1, 1));
/// ```
#[derive(Debug, Default)]
pub struct TcpReassembler {
    flows: Vec<Flow>,
    finished: Vec<(FlowId, FlowStats)>,
    streams: u32,
}

impl TcpReassembler {
    /// An empty reassembler.
    pub fn new() -> Self {
        TcpReassembler::default()
    }

    /// Takes one segment; in-order bytes and gaps go to `deliver`.
    pub fn push(
        &mut self,
        seg: &TcpSegment<'_>,
        deliver: &mut impl FnMut(FlowId, StreamEvent<'_>),
    ) {
        let syn = seg.flags & tcp_flags::SYN != 0;
        let idx = self
            .flows
            .iter()
            .position(|f| f.id.src == seg.src && f.id.dst == seg.dst);
        // A SYN on a flow that already carried data, or any segment after its
        // FIN/RST that starts a new connection: a new stream.
        let idx = match idx {
            Some(i) if syn && (self.flows[i].next > 0 || self.flows[i].closed) => {
                let mut old = self.flows.swap_remove(i);
                old.finish(deliver);
                self.finished.push((old.id, old.stats));
                None
            }
            other => other,
        };
        let idx = match idx {
            Some(i) => i,
            None => {
                if seg.payload.is_empty() && !syn {
                    return; // a bare ACK of a stream we have not seen start
                }
                let id = FlowId {
                    src: seg.src,
                    dst: seg.dst,
                    stream: self.streams,
                };
                self.streams += 1;
                self.flows.push(Flow {
                    id,
                    isn: if syn {
                        seg.seq.wrapping_add(1)
                    } else {
                        seg.seq
                    },
                    next: 0,
                    pending: BTreeMap::new(),
                    pending_bytes: 0,
                    stats: FlowStats::default(),
                    closed: false,
                });
                self.flows.len() - 1
            }
        };
        let flow = &mut self.flows[idx];
        if syn && flow.next == 0 && flow.pending.is_empty() {
            flow.isn = seg.seq.wrapping_add(1);
        }
        if seg.flags & (tcp_flags::FIN | tcp_flags::RST) != 0 {
            flow.closed = true;
        }
        if seg.payload.is_empty() {
            return;
        }
        flow.stats.segments += 1;
        let data_seq = if syn {
            seg.seq.wrapping_add(1)
        } else {
            seg.seq
        };
        let Some(start) = flow.offset_of(data_seq) else {
            // Data from before the stream's start (a retransmission of bytes
            // sent before the capture began): dropped.
            flow.stats.retransmitted_segments += 1;
            flow.stats.duplicate_bytes += seg.payload.len() as u64;
            return;
        };
        flow.accept(start, &seg.payload, seg.timestamp_ns, deliver);
    }

    /// Ends the capture: holes still open become gaps, waiting data is
    /// delivered. Returns every stream's counts, in order of their first segment.
    pub fn finish(
        mut self,
        deliver: &mut impl FnMut(FlowId, StreamEvent<'_>),
    ) -> Vec<(FlowId, FlowStats)> {
        for mut f in std::mem::take(&mut self.flows) {
            f.finish(deliver);
            self.finished.push((f.id, f.stats));
        }
        self.finished.sort_by_key(|(id, _)| id.stream);
        self.finished
    }
}

#[cfg(test)]
mod tests {
    use std::net::SocketAddrV4;

    use super::*;
    use crate::pcap::{
        Capture, LinkType, PcapWriter, PcapngWriter, TcpHeader, TimestampResolution,
        encode_tcp_ipv4_ethernet,
    };

    const SENSOR: &str = "192.168.0.1:12002";
    const HOST: &str = "192.168.0.100:40000";

    fn stream_bytes(n: usize) -> Vec<u8> {
        (0..n).map(|i| (i * 7 + i / 251) as u8).collect()
    }

    struct Seg {
        from_sensor: bool,
        seq: u32,
        flags: u8,
        data: Vec<u8>,
    }

    fn frame(s: &Seg) -> Vec<u8> {
        let (a, b): (SocketAddrV4, SocketAddrV4) = (SENSOR.parse().unwrap(), HOST.parse().unwrap());
        let (src, dst) = if s.from_sensor { (a, b) } else { (b, a) };
        let mut out = Vec::new();
        let tcp = TcpHeader {
            seq: s.seq,
            ack: 1,
            flags: s.flags,
            window: 65535,
        };
        encode_tcp_ipv4_ethernet(&mut out, src, dst, &tcp, &s.data).unwrap();
        out
    }

    fn pcap(segs: &[Seg]) -> Vec<u8> {
        let mut w = PcapWriter::new(
            Vec::new(),
            TimestampResolution::Nanosecond,
            LinkType::ETHERNET,
        )
        .unwrap();
        for (i, s) in segs.iter().enumerate() {
            w.write_frame(1_700_000_000_000_000_000 + i as i64 * 1000, &frame(s))
                .unwrap();
        }
        w.into_inner()
    }

    /// The sensor's stream from a capture: bytes, gaps (offset, missing), stats.
    type Reassembled = (Vec<u8>, Vec<(u64, u64)>, Vec<(FlowId, FlowStats)>);

    fn reassemble(capture: &[u8]) -> Reassembled {
        let cap = Capture::new(capture).unwrap();
        let mut r = TcpReassembler::new();
        let mut bytes = Vec::new();
        let mut gaps = Vec::new();
        let sensor: SocketAddr = SENSOR.parse().unwrap();
        // Per stream: bytes delivered plus bytes missing = the next offset.
        let mut reached: std::collections::HashMap<u32, u64> = Default::default();
        let mut take = |id: FlowId, e: StreamEvent<'_>| {
            if id.src != sensor {
                return;
            }
            let at = reached.entry(id.stream).or_default();
            match e {
                StreamEvent::Data {
                    stream_offset,
                    bytes: b,
                    ..
                } => {
                    assert_eq!(stream_offset, *at);
                    *at += b.len() as u64;
                    bytes.extend_from_slice(b)
                }
                StreamEvent::Gap {
                    stream_offset,
                    missing,
                } => {
                    assert_eq!(stream_offset, *at);
                    *at += missing;
                    gaps.push((stream_offset, missing))
                }
            }
        };
        let mut segs = cap.tcp_segments(&[12002]);
        for s in segs.by_ref() {
            r.push(&s.unwrap(), &mut take);
        }
        assert_eq!(segs.stats().bad_tcp_headers, 0);
        let stats = r.finish(&mut take);
        (bytes, gaps, stats)
    }

    /// The stream cut into segments of `len` bytes from sequence number `isn + 1` after a SYN.
    fn segments(data: &[u8], isn: u32, len: usize) -> Vec<Seg> {
        let mut v = vec![
            Seg {
                from_sensor: false,
                seq: 999,
                flags: tcp_flags::SYN,
                data: vec![],
            },
            Seg {
                from_sensor: true,
                seq: isn,
                flags: tcp_flags::SYN | tcp_flags::ACK,
                data: vec![],
            },
        ];
        for (i, c) in data.chunks(len).enumerate() {
            v.push(Seg {
                from_sensor: true,
                seq: isn.wrapping_add(1 + (i * len) as u32),
                flags: tcp_flags::ACK | tcp_flags::PSH,
                data: c.to_vec(),
            });
            v.push(Seg {
                from_sensor: false,
                seq: 1000,
                flags: tcp_flags::ACK,
                data: vec![],
            });
        }
        v
    }

    #[test]
    fn in_order_stream_across_sequence_wrap() {
        let data = stream_bytes(10_000);
        let (bytes, gaps, stats) = reassemble(&pcap(&segments(&data, u32::MAX - 3000, 1448)));
        assert_eq!(bytes, data);
        assert!(gaps.is_empty());
        let s = stats
            .iter()
            .find(|(id, _)| id.src == SENSOR.parse().unwrap())
            .unwrap()
            .1;
        assert_eq!(
            (s.bytes, s.segments, s.gaps, s.duplicate_bytes),
            (10_000, 7, 0, 0)
        );
    }

    #[test]
    fn retransmissions_and_overlaps_are_dropped() {
        let data = stream_bytes(6000);
        let mut segs = segments(&data, 5000, 1000);
        // Retransmit the third data segment after the fourth, and send an
        // overlapping segment (bytes 3500..4500) after that.
        let third = segs.iter().filter(|s| !s.data.is_empty()).nth(2).unwrap();
        let retransmit = Seg {
            from_sensor: true,
            seq: third.seq,
            flags: 0x18,
            data: third.data.clone(),
        };
        segs.insert(9, retransmit);
        segs.insert(
            10,
            Seg {
                from_sensor: true,
                seq: 5001 + 3500,
                flags: 0x18,
                data: data[3500..4500].to_vec(),
            },
        );
        let (bytes, gaps, stats) = reassemble(&pcap(&segs));
        assert_eq!(bytes, data);
        assert!(gaps.is_empty());
        let s = stats[1].1;
        assert_eq!(s.retransmitted_segments, 1);
        // 1000 retransmitted + 500 overlapping the delivered fourth segment + 500 the fifth.
        assert_eq!(s.duplicate_bytes, 2000);
    }

    #[test]
    fn out_of_order_segments_wait_for_the_hole() {
        let data = stream_bytes(5000);
        let mut segs = segments(&data, 77, 1000);
        // Data segments are at indices 2, 4, 6, 8, 10: send 3rd and 4th before the 2nd.
        segs.swap(4, 8);
        let (bytes, gaps, stats) = reassemble(&pcap(&segs));
        assert_eq!(bytes, data);
        assert!(gaps.is_empty());
        assert!(stats[1].1.out_of_order_segments >= 1);
    }

    #[test]
    fn a_missing_segment_is_a_reported_gap() {
        let data = stream_bytes(5000);
        let mut segs = segments(&data, 77, 1000);
        segs.remove(6); // bytes 2000..3000 never captured
        let (bytes, gaps, stats) = reassemble(&pcap(&segs));
        assert_eq!(gaps, [(2000, 1000)]);
        assert_eq!(bytes.len(), 4000);
        assert_eq!(&bytes[..2000], &data[..2000]);
        assert_eq!(&bytes[2000..], &data[3000..]);
        assert_eq!((stats[1].1.gaps, stats[1].1.gap_bytes), (1, 1000));
    }

    #[test]
    fn a_capture_started_mid_stream_and_a_reconnection() {
        let data = stream_bytes(3000);
        let mut segs: Vec<Seg> = segments(&data, 10, 1000).into_iter().skip(2).collect();
        segs.push(Seg {
            from_sensor: true,
            seq: 3011,
            flags: tcp_flags::FIN | tcp_flags::ACK,
            data: vec![],
        });
        // A new connection from the same addresses.
        segs.extend(segments(&data[..500], 900_000, 250));
        let pcapng = {
            let mut w = PcapngWriter::new(Vec::new()).unwrap();
            w.add_interface(LinkType::ETHERNET, 0, 9).unwrap();
            for (i, s) in segs.iter().enumerate() {
                let f = frame(s);
                w.write_packet(0, 1_000 + i as i64, &f, f.len() as u32)
                    .unwrap();
            }
            w.into_inner()
        };
        let (bytes, gaps, stats) = reassemble(&pcapng);
        assert!(gaps.is_empty());
        assert_eq!(&bytes[..3000], &data[..]);
        assert_eq!(&bytes[3000..], &data[..500]);
        let sensor_streams: Vec<_> = stats
            .iter()
            .filter(|(id, _)| id.src == SENSOR.parse().unwrap())
            .collect();
        assert_eq!(sensor_streams.len(), 2);
        assert_eq!(
            (sensor_streams[0].1.bytes, sensor_streams[1].1.bytes),
            (3000, 500)
        );
    }
}
