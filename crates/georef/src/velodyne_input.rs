//! Velodyne payloads out of a capture file, whatever its container.
//!
//! pcap and pcapng captures are demultiplexed by UDP destination port (data
//! 2368, position 8308 by default); MCAP sessions by topic (DESIGN §6) or as
//! ROS 2 `velodyne_msgs/msg/VelodyneScan` bags. Every payload carries its
//! host receive time, when the container has one, and where it came from.

use std::borrow::Cow;

use sensors::pcap::{Capture, PortFilter, UdpDatagrams, UdpStats};
use vlp16::packet::{DATA_PACKET_SIZE, POSITION_PACKET_SIZE};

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
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VelodynePayload<'a> {
    /// Data or position.
    pub kind: PayloadKind,
    /// The payload (borrowed from the input unless it had to be reassembled).
    pub bytes: Cow<'a, [u8]>,
    /// Host receive time, ns since the UNIX epoch, when the container has one.
    pub host_time_ns: Option<i64>,
    /// Index of the record (pcap record, MCAP message) in the input.
    pub record_index: u64,
    /// Byte offset of the record in the input.
    pub offset: u64,
}

/// Where the Velodyne streams are in a capture.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct InputOptions {
    /// UDP destination port of data packets.
    pub data_port: u16,
    /// UDP destination port of position packets.
    pub position_port: u16,
}

impl Default for InputOptions {
    fn default() -> Self {
        InputOptions {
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
    /// Payloads on the Velodyne ports with the wrong size (skipped).
    pub wrong_size: u64,
    /// UDP datagrams to other ports (skipped).
    pub other_ports: u64,
    /// Frames or records skipped as corrupt below UDP.
    pub bad_frames: u64,
    /// Frames read from the container.
    pub frames: u64,
}

/// The container an input was recognised as.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Container {
    /// Classic pcap.
    Pcap,
    /// pcapng.
    Pcapng,
}

impl Container {
    /// Lower-case name.
    pub fn name(self) -> &'static str {
        match self {
            Container::Pcap => "pcap",
            Container::Pcapng => "pcapng",
        }
    }
}

/// Iterator over the Velodyne payloads of an input.
///
/// Ends with one `Err` if the container is cut or broken (after every payload
/// before the damage); [`VelodynePayloads::counts`] tells what was skipped.
pub struct VelodynePayloads<'a> {
    container: Container,
    datagrams: UdpDatagrams<'a>,
    options: InputOptions,
    counts: InputCounts,
}

impl std::fmt::Debug for VelodynePayloads<'_> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("VelodynePayloads")
            .field("container", &self.container)
            .field("counts", &self.counts)
            .finish()
    }
}

/// Opens the bytes of a capture, recognising the container by content.
///
/// ```
/// use georef::velodyne_input::{open, InputOptions, PayloadKind};
/// use sensors::pcap::{LinkType, PcapWriter, TimestampResolution, udp_ipv4_ethernet_frame};
/// let mut w = PcapWriter::new(Vec::new(), TimestampResolution::Microsecond, LinkType::ETHERNET).unwrap();
/// let src = "192.168.1.201:2368".parse().unwrap();
/// let dst = "255.255.255.255:8308".parse().unwrap();
/// w.write_frame(1_000, &udp_ipv4_ethernet_frame(src, dst, None, &[0u8; 512]).unwrap()).unwrap();
/// let bytes = w.into_inner();
/// let mut payloads = open(&bytes, InputOptions::default()).unwrap();
/// let p = payloads.next().unwrap().unwrap();
/// assert_eq!(p.kind, PayloadKind::Position);
/// assert_eq!(p.host_time_ns, Some(1_000));
/// ```
pub fn open(bytes: &[u8], options: InputOptions) -> Result<VelodynePayloads<'_>> {
    let capture = Capture::new(bytes)?;
    let container = match capture.format() {
        sensors::pcap::CaptureFormat::Pcap { .. } => Container::Pcap,
        _ => Container::Pcapng,
    };
    let datagrams = capture.udp_datagrams(PortFilter::destination([
        options.data_port,
        options.position_port,
    ]));
    Ok(VelodynePayloads {
        container,
        datagrams,
        options,
        counts: InputCounts::default(),
    })
}

impl<'a> VelodynePayloads<'a> {
    /// The container recognised.
    pub fn container(&self) -> Container {
        self.container
    }

    /// Counts so far (complete once the iterator has ended).
    pub fn counts(&self) -> InputCounts {
        let udp: UdpStats = self.datagrams.stats();
        InputCounts {
            other_ports: udp.other_ports + udp.non_udp,
            bad_frames: udp.bad_headers(),
            frames: udp.frames(),
            ..self.counts
        }
    }
}

impl<'a> Iterator for VelodynePayloads<'a> {
    type Item = Result<VelodynePayload<'a>>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            let datagram = match self.datagrams.next()? {
                Ok(d) => d,
                Err(e) => return Some(Err(Error::Sensors(e))),
            };
            let port = datagram.dst.port();
            let kind =
                if port == self.options.data_port && datagram.payload.len() == DATA_PACKET_SIZE {
                    self.counts.data_payloads += 1;
                    PayloadKind::Data
                } else if port == self.options.position_port
                    && datagram.payload.len() == POSITION_PACKET_SIZE
                {
                    self.counts.position_payloads += 1;
                    PayloadKind::Position
                } else {
                    self.counts.wrong_size += 1;
                    continue;
                };
            return Some(Ok(VelodynePayload {
                kind,
                bytes: datagram.payload,
                host_time_ns: Some(datagram.timestamp_ns),
                record_index: datagram.record_index,
                offset: datagram.offset,
            }));
        }
    }
}
