//! Velodyne payloads out of a capture file, whatever its container.
//!
//! pcap and pcapng captures are demultiplexed by UDP destination port (data
//! 2368, position 8308 by default); MCAP sessions by topic (DESIGN §6), and
//! ROS 2 bags by their `velodyne_msgs/msg/VelodyneScan` messages. Every
//! payload carries its host receive time, when the container has one, and
//! where it came from.
//!
//! Payloads are handed to a visitor: messages of compressed MCAP chunks live
//! in a reused decompression buffer, so they can only be borrowed for the
//! duration of the call.

use ::velodyne::packet::{DATA_PACKET_SIZE, POSITION_PACKET_SIZE};
use sensors::mcap::{SessionReader, SessionStream};
use sensors::pcap::{Capture, CaptureFormat, PortFilter};
use sensors::ros2::VelodyneScan;

use crate::error::{Error, Result};

/// Which Velodyne stream a payload belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PayloadKind {
    /// A 1206-byte data packet.
    Data,
    /// A 512-byte position packet.
    Position,
}

/// One Velodyne UDP payload with where and when it was received.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VelodynePayload<'a> {
    /// Data or position.
    pub kind: PayloadKind,
    /// The payload bytes (valid for the visitor call).
    pub bytes: &'a [u8],
    /// Host receive time, ns since the UNIX epoch, when the container has one.
    pub host_time_ns: Option<i64>,
    /// Index of the record (pcap record, MCAP message) in the input.
    pub record_index: u64,
    /// Byte offset of the record in the input.
    pub offset: u64,
}

/// Where the Velodyne streams are in a capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct VelodyneInputOptions {
    /// UDP destination port of data packets.
    pub data_port: u16,
    /// UDP destination port of position packets.
    pub position_port: u16,
}

/// The former name of [`VelodyneInputOptions`], kept for existing call
/// sites (the end-to-end tests among them).
pub type InputOptions = VelodyneInputOptions;

impl Default for VelodyneInputOptions {
    fn default() -> Self {
        VelodyneInputOptions {
            data_port: 2368,
            position_port: 8308,
        }
    }
}

/// Counts of what the input held besides good payloads.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct InputCounts {
    /// Data payloads handed out.
    pub data_payloads: u64,
    /// Position payloads handed out.
    pub position_payloads: u64,
    /// Payloads on the Velodyne ports or topics with the wrong size (skipped).
    pub wrong_size: u64,
    /// UDP datagrams to other ports, or MCAP messages of other streams (skipped).
    pub other_ports: u64,
    /// Frames, records or messages skipped as corrupt below the payload.
    pub bad_frames: u64,
    /// Frames or messages read from the container.
    pub frames: u64,
}

/// The container an input was recognised as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Container {
    /// Classic pcap.
    Pcap,
    /// pcapng.
    Pcapng,
    /// MCAP session or ROS 2 bag.
    Mcap,
}

impl Container {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Container::Pcap => "pcap",
            Container::Pcapng => "pcapng",
            Container::Mcap => "mcap",
        }
    }

    /// Recognises a container by its first bytes.
    pub fn detect(bytes: &[u8]) -> Option<Container> {
        if bytes.starts_with(&sensors::mcap::MAGIC) {
            return Some(Container::Mcap);
        }
        match bytes.get(..4)? {
            [0x0A, 0x0D, 0x0D, 0x0A] => Some(Container::Pcapng),
            [0xD4, 0xC3, 0xB2, 0xA1]
            | [0xA1, 0xB2, 0xC3, 0xD4]
            | [0x4D, 0x3C, 0xB2, 0xA1]
            | [0xA1, 0xB2, 0x3C, 0x4D] => Some(Container::Pcap),
            _ => None,
        }
    }
}

/// How a walk over an input ended.
#[derive(Debug, Clone, PartialEq)]
pub struct InputWalk {
    /// The container.
    pub container: Container,
    /// What was handed out and skipped.
    pub counts: InputCounts,
    /// The container's own damage (cut last record, unreadable MCAP tail),
    /// after which the walk stopped; everything before it was handed out.
    pub container_error: Option<String>,
}

/// Hands every Velodyne payload of `bytes` to `visit`, in stream order.
///
/// A visitor error stops the walk and is returned; container damage stops it
/// too but is reported in [`InputWalk::container_error`].
///
/// ```
/// use georef::velodyne_input::{for_each_payload, PayloadKind, VelodyneInputOptions};
/// use sensors::pcap::{LinkType, PcapWriter, TimestampResolution, udp_ipv4_ethernet_frame};
/// let mut w = PcapWriter::new(Vec::new(), TimestampResolution::Microsecond, LinkType::ETHERNET).unwrap();
/// let src = "192.168.1.201:2368".parse().unwrap();
/// let dst = "255.255.255.255:8308".parse().unwrap();
/// w.write_frame(1_000, &udp_ipv4_ethernet_frame(src, dst, None, &[0u8; 512]).unwrap()).unwrap();
/// let bytes = w.into_inner();
/// let mut kinds = Vec::new();
/// let walk = for_each_payload(&bytes, VelodyneInputOptions::default(), |p| {
///     kinds.push((p.kind, p.host_time_ns));
///     Ok(())
/// })
/// .unwrap();
/// assert_eq!(kinds, vec![(PayloadKind::Position, Some(1_000))]);
/// assert_eq!(walk.counts.position_payloads, 1);
/// ```
pub fn for_each_payload(
    bytes: &[u8],
    options: VelodyneInputOptions,
    mut visit: impl FnMut(VelodynePayload<'_>) -> Result<()>,
) -> Result<InputWalk> {
    match Container::detect(bytes) {
        Some(Container::Mcap) => walk_mcap(bytes, &mut visit),
        Some(_) => walk_capture(bytes, options, &mut visit),
        None => Err(Error::Sensors(sensors::Error::UnknownFormat {
            reason: format!(
                "not a pcap, pcapng or MCAP file (first bytes {:02x?})",
                &bytes[..bytes.len().min(8)]
            ),
        })),
    }
}

fn classify(kind_hint: Option<PayloadKind>, len: usize) -> Option<PayloadKind> {
    match (kind_hint, len) {
        (Some(PayloadKind::Data), DATA_PACKET_SIZE) => Some(PayloadKind::Data),
        (Some(PayloadKind::Position), POSITION_PACKET_SIZE) => Some(PayloadKind::Position),
        _ => None,
    }
}

fn count_kind(counts: &mut InputCounts, kind: PayloadKind) {
    match kind {
        PayloadKind::Data => counts.data_payloads += 1,
        PayloadKind::Position => counts.position_payloads += 1,
    }
}

fn walk_capture(
    bytes: &[u8],
    options: VelodyneInputOptions,
    visit: &mut impl FnMut(VelodynePayload<'_>) -> Result<()>,
) -> Result<InputWalk> {
    let capture = Capture::new(bytes)?;
    let container = match capture.format() {
        CaptureFormat::Pcap { .. } => Container::Pcap,
        _ => Container::Pcapng,
    };
    let mut datagrams = capture.udp_datagrams(PortFilter::destination([
        options.data_port,
        options.position_port,
    ]));
    let mut counts = InputCounts::default();
    let mut container_error = None;
    for datagram in &mut datagrams {
        let datagram = match datagram {
            Ok(d) => d,
            Err(e) => {
                container_error = Some(e.to_string());
                break;
            }
        };
        let port = datagram.dst.port();
        let hint = if port == options.data_port {
            Some(PayloadKind::Data)
        } else if port == options.position_port {
            Some(PayloadKind::Position)
        } else {
            None
        };
        let Some(kind) = classify(hint, datagram.payload.len()) else {
            counts.wrong_size += 1;
            continue;
        };
        count_kind(&mut counts, kind);
        visit(VelodynePayload {
            kind,
            bytes: &datagram.payload,
            host_time_ns: Some(datagram.timestamp_ns),
            record_index: datagram.record_index,
            offset: datagram.offset,
        })?;
    }
    let udp = datagrams.stats();
    counts.other_ports = udp.other_ports + udp.non_udp;
    counts.bad_frames = udp.bad_headers();
    counts.frames = udp.frames();
    Ok(InputWalk {
        container,
        counts,
        container_error,
    })
}

fn walk_mcap(
    bytes: &[u8],
    visit: &mut impl FnMut(VelodynePayload<'_>) -> Result<()>,
) -> Result<InputWalk> {
    let mut reader = SessionReader::new(bytes)?;
    let mut counts = InputCounts::default();
    let mut index = 0u64;
    while let Some(message) = reader.next_message() {
        counts.frames += 1;
        let record_index = index;
        index += 1;
        let host = i64::try_from(message.log_time_ns).ok();
        let hint = match message.channel.stream {
            SessionStream::VelodyneData => Some(PayloadKind::Data),
            SessionStream::VelodynePosition => Some(PayloadKind::Position),
            SessionStream::Ros2VelodyneScan => {
                let scan = match VelodyneScan::decode(message.data) {
                    Ok(s) => s,
                    Err(_) => {
                        counts.bad_frames += 1;
                        continue;
                    }
                };
                for (stamp_ns, packet) in scan.packets() {
                    counts.data_payloads += 1;
                    visit(VelodynePayload {
                        kind: PayloadKind::Data,
                        bytes: packet,
                        host_time_ns: Some(stamp_ns),
                        record_index,
                        offset: message.file_offset,
                    })?;
                }
                continue;
            }
            _ => {
                counts.other_ports += 1;
                continue;
            }
        };
        let Some(kind) = classify(hint, message.data.len()) else {
            counts.wrong_size += 1;
            continue;
        };
        count_kind(&mut counts, kind);
        visit(VelodynePayload {
            kind,
            bytes: message.data,
            host_time_ns: host,
            record_index,
            offset: message.file_offset,
        })?;
    }
    let report = reader.report();
    counts.bad_frames += report.bad_chunks + report.orphan_messages;
    let container_error = report.damage();
    Ok(InputWalk {
        container: Container::Mcap,
        counts,
        container_error,
    })
}
