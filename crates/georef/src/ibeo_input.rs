//! Ibeo LUX inputs: the messages of an `.idc` file (or a raw message
//! stream), of the TCP streams of a pcap/pcapng capture (port 12002 by
//! default, reassembled per flow), or of an MCAP session's `/lidar/ibeo`
//! channel (DESIGN §6), each with its host receive time when the container
//! has one.

use std::collections::HashMap;

use ibeo::{FramingCounts, Message, MessageReader, StreamFramer};
use sensors::detect::{Format, container_magic};
use sensors::mcap::{SessionReader, SessionStream};
use sensors::pcap::{Capture, FlowId, StreamEvent, TcpReassembler};

use crate::error::Result;

/// The LUX data port (TCP).
pub const DEFAULT_TCP_PORT: u16 = 12002;

/// The container Ibeo messages came in.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum IbeoContainer {
    /// An `.idc` file or a raw dump of the TCP stream.
    Idc,
    /// A pcap or pcapng capture of the TCP connection.
    Pcap,
    /// An MCAP session with a `/lidar/ibeo` channel.
    Mcap,
}

impl IbeoContainer {
    /// Lower-case name for summaries.
    pub fn name(self) -> &'static str {
        match self {
            IbeoContainer::Idc => "ibeo-idc",
            IbeoContainer::Pcap => "pcap-tcp",
            IbeoContainer::Mcap => "mcap",
        }
    }
}

/// Where the Ibeo stream is in a capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct IbeoInputOptions {
    /// TCP port of the sensor (segments from or to it are taken).
    pub tcp_port: u16,
}

impl Default for IbeoInputOptions {
    fn default() -> Self {
        IbeoInputOptions {
            tcp_port: DEFAULT_TCP_PORT,
        }
    }
}

/// TCP reassembly counts over all streams of a capture.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct TcpCounts {
    /// TCP segments to or from the port.
    pub segments: u64,
    /// Streams (direction × connection) that carried data.
    pub streams: u64,
    /// Bytes delivered in order.
    pub bytes: u64,
    /// Segments dropped as retransmissions.
    pub retransmitted_segments: u64,
    /// Bytes dropped as retransmitted or overlapping.
    pub duplicate_bytes: u64,
    /// Segments that arrived ahead of a hole.
    pub out_of_order_segments: u64,
    /// Holes the capture never filled.
    pub gaps: u64,
    /// Bytes missing in those holes.
    pub gap_bytes: u64,
}

/// What reading the messages of an input saw.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct IbeoInputCounts {
    /// Framing counts (all streams together).
    pub framing: FramingCounts,
    /// TCP reassembly counts (pcap inputs).
    pub tcp: Option<TcpCounts>,
    /// MCAP messages on the Ibeo channel that are not one whole Ibeo message.
    pub bad_mcap_messages: u64,
    /// Damage at the end of the container (reading stopped there), if any.
    pub container_error: Option<String>,
}

/// Where a message came from, for error messages: a byte offset in the
/// file (`.idc`, MCAP record) or in a reassembled TCP stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessagePlace {
    /// Byte offset in the file.
    File(u64),
    /// Byte offset in TCP stream `stream` of the capture.
    Stream {
        /// Stream number (see [`sensors::pcap::FlowId::stream`]).
        stream: u32,
        /// Offset in the reassembled stream.
        offset: u64,
    },
}

impl std::fmt::Display for MessagePlace {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MessagePlace::File(o) => write!(f, "byte {o}"),
            MessagePlace::Stream { stream, offset } => {
                write!(f, "TCP stream {stream}, byte {offset}")
            }
        }
    }
}

/// Which Ibeo container `bytes` is, if any: an `.idc`/message stream
/// (starts with the magic word), a capture with TCP segments on the port
/// whose payload holds the magic word, or an MCAP file with a message on an
/// Ibeo channel. Captures and sessions are read until the first such
/// segment or message (at most one pass): call it once a Velodyne scan
/// found nothing.
pub fn detect_ibeo(bytes: &[u8], options: IbeoInputOptions) -> Option<IbeoContainer> {
    match container_magic(bytes)? {
        Format::IbeoIdc => Some(IbeoContainer::Idc),
        Format::Pcap | Format::Pcapng => {
            let capture = Capture::new(bytes).ok()?;
            for seg in capture.tcp_segments(&[options.tcp_port]) {
                let seg = seg.ok()?;
                if seg
                    .payload
                    .windows(4)
                    .any(|w| w == ibeo::raw::MAGIC_BYTES.as_slice())
                {
                    return Some(IbeoContainer::Pcap);
                }
            }
            None
        }
        Format::Mcap => {
            let mut reader = SessionReader::new(bytes).ok()?;
            while let Some(m) = reader.next_message() {
                if m.channel.stream == SessionStream::Ibeo {
                    return Some(IbeoContainer::Mcap);
                }
            }
            None
        }
        _ => None,
    }
}

/// Calls `f` on every Ibeo message of the input, in order, with where it
/// is and its host receive time (ns since the UNIX epoch; `None` for
/// `.idc`). `progress` is told the file offset reached now and then.
pub fn for_each_message(
    bytes: &[u8],
    container: IbeoContainer,
    options: IbeoInputOptions,
    progress: &dyn Fn(u64),
    mut f: impl FnMut(&Message<'_>, MessagePlace, Option<i64>),
) -> Result<IbeoInputCounts> {
    let mut counts = IbeoInputCounts::default();
    match container {
        IbeoContainer::Idc => {
            let mut reader = MessageReader::new(bytes);
            let mut n = 0u64;
            for m in reader.by_ref() {
                f(&m, MessagePlace::File(m.offset()), None);
                n += 1;
                if n.is_multiple_of(256) {
                    progress(m.offset());
                }
            }
            counts.framing = reader.counts();
        }
        IbeoContainer::Mcap => {
            let mut reader = SessionReader::new(bytes)?;
            while let Some(m) = reader.next_message() {
                if m.channel.stream != SessionStream::Ibeo {
                    continue;
                }
                match Message::parse(m.data, 0) {
                    Ok(msg) if msg.len() == m.data.len() => {
                        counts.framing.messages += 1;
                        f(
                            &msg,
                            MessagePlace::File(m.file_offset),
                            i64::try_from(m.log_time_ns).ok(),
                        );
                    }
                    _ => counts.bad_mcap_messages += 1,
                }
                progress(m.file_offset);
            }
            let report = reader.report();
            if !report.is_clean() {
                counts.container_error = Some(match report.problems.first() {
                    Some(e) => e.to_string(),
                    None => "the MCAP file is not finished (no footer)".to_owned(),
                });
            }
        }
        IbeoContainer::Pcap => {
            let capture = Capture::new(bytes)?;
            let mut segments = capture.tcp_segments(&[options.tcp_port]);
            let mut reassembler = TcpReassembler::new();
            let mut framers: HashMap<FlowId, StreamFramer> = HashMap::new();
            let mut finished = FramingCounts::default();
            let mut deliver = |id: FlowId, event: StreamEvent<'_>| match event {
                StreamEvent::Data {
                    bytes,
                    timestamp_ns,
                    ..
                } => {
                    let framer = framers.entry(id).or_default();
                    framer.push(bytes);
                    while let Some(m) = framer.next_message() {
                        let place = MessagePlace::Stream {
                            stream: id.stream,
                            offset: m.offset(),
                        };
                        f(&m, place, Some(timestamp_ns));
                    }
                }
                StreamEvent::Gap { .. } => {
                    // The message the hole cut is lost: end this stretch
                    // (its last messages, its truncated tail) and start
                    // framing afresh after the hole.
                    if let Some(mut framer) = framers.remove(&id) {
                        end_stretch(id, &mut framer, &mut f);
                        finished.merge(&framer.counts());
                    }
                }
            };
            let mut n = 0u64;
            for seg in segments.by_ref() {
                match seg {
                    Ok(s) => {
                        reassembler.push(&s, &mut deliver);
                        n += 1;
                        if n.is_multiple_of(1024) {
                            progress(s.offset);
                        }
                    }
                    Err(e) => {
                        counts.container_error = Some(e.to_string());
                        break;
                    }
                }
            }
            let flows = reassembler.finish(&mut deliver);
            for (id, mut framer) in framers {
                end_stretch(id, &mut framer, &mut f);
                finished.merge(&framer.counts());
            }
            let mut tcp = TcpCounts {
                segments: segments.stats().segments,
                ..TcpCounts::default()
            };
            for (_, s) in &flows {
                tcp.streams += u64::from(s.bytes > 0);
                tcp.bytes += s.bytes;
                tcp.retransmitted_segments += s.retransmitted_segments;
                tcp.duplicate_bytes += s.duplicate_bytes;
                tcp.out_of_order_segments += s.out_of_order_segments;
                tcp.gaps += s.gaps;
                tcp.gap_bytes += s.gap_bytes;
            }
            counts.tcp = Some(tcp);
            counts.framing = finished;
        }
    }
    progress(bytes.len() as u64);
    Ok(counts)
}

/// Ends a stretch of a TCP stream: the messages still held behind an
/// unfinished header go to `f` (they have no host time of their own: the
/// stretch's end is unknown, so `None`).
fn end_stretch(
    id: FlowId,
    framer: &mut StreamFramer,
    f: &mut impl FnMut(&Message<'_>, MessagePlace, Option<i64>),
) {
    framer.finish();
    while let Some(m) = framer.next_message() {
        let place = MessagePlace::Stream {
            stream: id.stream,
            offset: m.offset(),
        };
        f(&m, place, None);
    }
}
