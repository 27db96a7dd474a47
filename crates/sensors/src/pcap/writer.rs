//! Encoders: classic pcap and pcapng writers, and Ethernet/IP/UDP frame
//! builders, for tests and the simulator.

use std::io::Write;
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddrV4};

use super::ip::internet_checksum;
use super::link::{ETHERTYPE_IPV4, ETHERTYPE_VLAN, LinkType};
use super::{ByteOrder, TimestampResolution};
use crate::error::{Error, Result};

const NS_PER_S: i64 = 1_000_000_000;

fn bad_input(what: &'static str, offset: u64, reason: String) -> Error {
    Error::Malformed {
        what,
        offset,
        reason,
    }
}

/// Writes a classic pcap file record by record.
#[derive(Debug)]
pub struct PcapWriter<W: Write> {
    out: W,
    byte_order: ByteOrder,
    resolution: TimestampResolution,
    written: u64,
}

impl<W: Write> PcapWriter<W> {
    /// Starts a little-endian file with snapshot length 65535 and writes its header.
    pub fn new(out: W, resolution: TimestampResolution, link_type: LinkType) -> Result<Self> {
        Self::with_options(out, resolution, link_type, ByteOrder::Little, 65_535)
    }

    /// Starts a file in any byte order and snapshot length (bytes) and writes its header.
    pub fn with_options(
        mut out: W,
        resolution: TimestampResolution,
        link_type: LinkType,
        byte_order: ByteOrder,
        snaplen: u32,
    ) -> Result<Self> {
        let magic = match resolution {
            TimestampResolution::Microsecond => 0xA1B2_C3D4,
            TimestampResolution::Nanosecond => 0xA1B2_3C4D,
        };
        let mut header = Vec::with_capacity(24);
        byte_order.put_u32(&mut header, magic);
        byte_order.put_u16(&mut header, 2);
        byte_order.put_u16(&mut header, 4);
        byte_order.put_u32(&mut header, 0); // thiszone
        byte_order.put_u32(&mut header, 0); // sigfigs
        byte_order.put_u32(&mut header, snaplen);
        byte_order.put_u32(&mut header, u32::from(link_type.0));
        out.write_all(&header)?;
        Ok(PcapWriter {
            out,
            byte_order,
            resolution,
            written: header.len() as u64,
        })
    }

    /// Writes one whole frame received at `timestamp_ns` (ns since the UNIX
    /// epoch, ≥ 0; rounded down to the µs in a µs file).
    pub fn write_frame(&mut self, timestamp_ns: i64, frame: &[u8]) -> Result<()> {
        let len = u32::try_from(frame.len()).map_err(|_| {
            bad_input(
                "pcap record",
                self.written,
                format!("frame of {} bytes", frame.len()),
            )
        })?;
        self.write_record(timestamp_ns, frame, len)
    }

    /// Writes one record holding `captured` bytes of a frame that was
    /// `original_len` bytes on the wire (to make snapshot-length cuts).
    pub fn write_record(
        &mut self,
        timestamp_ns: i64,
        captured: &[u8],
        original_len: u32,
    ) -> Result<()> {
        let offset = self.written;
        let secs = u32::try_from(timestamp_ns.div_euclid(NS_PER_S))
            .ok()
            .filter(|_| timestamp_ns >= 0)
            .ok_or_else(|| {
                bad_input(
                    "pcap record",
                    offset,
                    format!("timestamp {timestamp_ns} ns out of range"),
                )
            })?;
        let sub_ns = timestamp_ns.rem_euclid(NS_PER_S) as u32;
        let fraction = match self.resolution {
            TimestampResolution::Microsecond => sub_ns / 1_000,
            TimestampResolution::Nanosecond => sub_ns,
        };
        let incl = u32::try_from(captured.len()).map_err(|_| {
            bad_input(
                "pcap record",
                offset,
                format!("frame of {} bytes", captured.len()),
            )
        })?;
        let mut header = Vec::with_capacity(16);
        for v in [secs, fraction, incl, original_len] {
            self.byte_order.put_u32(&mut header, v);
        }
        self.out.write_all(&header)?;
        self.out.write_all(captured)?;
        self.written += 16 + captured.len() as u64;
        Ok(())
    }

    /// Bytes written so far.
    pub fn bytes_written(&self) -> u64 {
        self.written
    }

    /// Flushes and returns the output.
    pub fn into_inner(mut self) -> W {
        // A Vec or file: a failed flush shows on the next use of the output.
        let _ = self.out.flush();
        self.out
    }
}

/// Writes a pcapng file: section header, interface descriptions, enhanced packet blocks.
#[derive(Debug)]
pub struct PcapngWriter<W: Write> {
    out: W,
    byte_order: ByteOrder,
    /// Decimal digits of `if_tsresol` per interface of the current section.
    interfaces: Vec<u8>,
    written: u64,
}

impl<W: Write> PcapngWriter<W> {
    /// Starts a little-endian file and writes its first section header block.
    pub fn new(out: W) -> Result<Self> {
        Self::with_byte_order(out, ByteOrder::Little)
    }

    /// Starts a file in either byte order and writes its first section header block.
    pub fn with_byte_order(out: W, byte_order: ByteOrder) -> Result<Self> {
        let mut w = PcapngWriter {
            out,
            byte_order,
            interfaces: Vec::new(),
            written: 0,
        };
        w.new_section()?;
        Ok(w)
    }

    fn write_block(&mut self, block_type: u32, body: &[u8]) -> Result<()> {
        let padded = body.len().next_multiple_of(4);
        let total = u32::try_from(padded + 12).map_err(|_| {
            bad_input(
                "pcapng block",
                self.written,
                format!("body of {} bytes", body.len()),
            )
        })?;
        let mut block = Vec::with_capacity(padded + 12);
        self.byte_order.put_u32(&mut block, block_type);
        self.byte_order.put_u32(&mut block, total);
        block.extend_from_slice(body);
        block.resize(8 + padded, 0);
        self.byte_order.put_u32(&mut block, total);
        self.out.write_all(&block)?;
        self.written += u64::from(total);
        Ok(())
    }

    /// Starts a new section (interfaces of earlier sections are forgotten).
    pub fn new_section(&mut self) -> Result<()> {
        let bo = self.byte_order;
        let mut body = Vec::with_capacity(16);
        bo.put_u32(&mut body, 0x1A2B_3C4D);
        bo.put_u16(&mut body, 1);
        bo.put_u16(&mut body, 0);
        bo.put_i64(&mut body, -1); // section length not given
        self.interfaces.clear();
        self.write_block(0x0A0D_0D0A, &body)
    }

    /// Describes an interface of the current section; returns its id.
    ///
    /// `tsresol_digits` is the timestamp resolution as decimal digits of a
    /// second (6 = µs, 9 = ns), written as the `if_tsresol` option.
    pub fn add_interface(
        &mut self,
        link_type: LinkType,
        snaplen: u32,
        tsresol_digits: u8,
    ) -> Result<u32> {
        if tsresol_digits > 9 {
            return Err(bad_input(
                "pcapng interface description block",
                self.written,
                format!("if_tsresol 10^-{tsresol_digits} s: this writer supports 0..=9 digits"),
            ));
        }
        let bo = self.byte_order;
        let mut body = Vec::with_capacity(20);
        bo.put_u16(&mut body, link_type.0);
        bo.put_u16(&mut body, 0);
        bo.put_u32(&mut body, snaplen);
        bo.put_u16(&mut body, 9); // if_tsresol
        bo.put_u16(&mut body, 1);
        body.extend_from_slice(&[tsresol_digits, 0, 0, 0]);
        bo.put_u32(&mut body, 0); // opt_endofopt
        self.write_block(1, &body)?;
        self.interfaces.push(tsresol_digits);
        Ok((self.interfaces.len() - 1) as u32)
    }

    /// Writes an enhanced packet block: `captured` bytes of a frame of
    /// `original_len` bytes received at `timestamp_ns` (ns since the UNIX
    /// epoch, ≥ 0; rounded down to the interface's resolution).
    pub fn write_packet(
        &mut self,
        interface_id: u32,
        timestamp_ns: i64,
        captured: &[u8],
        original_len: u32,
    ) -> Result<()> {
        let offset = self.written;
        let digits = *self.interfaces.get(interface_id as usize).ok_or_else(|| {
            bad_input(
                "pcapng enhanced packet block",
                offset,
                format!("no interface {interface_id} in this section"),
            )
        })?;
        let ns = u64::try_from(timestamp_ns).map_err(|_| {
            bad_input(
                "pcapng enhanced packet block",
                offset,
                format!("timestamp {timestamp_ns} ns before 1970"),
            )
        })?;
        let units = ns / 10u64.pow(u32::from(9 - digits));
        let caplen = u32::try_from(captured.len()).map_err(|_| {
            bad_input(
                "pcapng enhanced packet block",
                offset,
                format!("frame of {} bytes", captured.len()),
            )
        })?;
        let bo = self.byte_order;
        let mut body = Vec::with_capacity(20 + captured.len() + 3);
        bo.put_u32(&mut body, interface_id);
        bo.put_u32(&mut body, (units >> 32) as u32);
        bo.put_u32(&mut body, units as u32);
        bo.put_u32(&mut body, caplen);
        bo.put_u32(&mut body, original_len);
        body.extend_from_slice(captured);
        self.write_block(6, &body)
    }

    /// Bytes written so far.
    pub fn bytes_written(&self) -> u64 {
        self.written
    }

    /// Flushes and returns the output.
    pub fn into_inner(mut self) -> W {
        let _ = self.out.flush();
        self.out
    }
}

/// Appends an Ethernet II header: destination and source MAC, then one
/// 4-byte tag per `(tpid, tci)` in `tags` (outermost first; TPID 0x8100 for
/// 802.1Q, 0x88A8 for a QinQ service tag; TCI = priority << 13 | VLAN id),
/// then `ethertype`.
pub fn encode_ethernet_header(
    out: &mut Vec<u8>,
    dst: [u8; 6],
    src: [u8; 6],
    tags: &[(u16, u16)],
    ethertype: u16,
) {
    out.extend_from_slice(&dst);
    out.extend_from_slice(&src);
    for &(tpid, tci) in tags {
        out.extend_from_slice(&tpid.to_be_bytes());
        out.extend_from_slice(&tci.to_be_bytes());
    }
    out.extend_from_slice(&ethertype.to_be_bytes());
}

/// IPv4 header checksum (RFC 1071) of a header whose checksum field is zero.
///
/// Over a header with its checksum filled in, the result is 0.
pub fn ipv4_header_checksum(header: &[u8]) -> u16 {
    internet_checksum(header)
}

/// Fields of a 20-byte IPv4 header (no options) to encode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ipv4Header {
    /// Source address.
    pub src: Ipv4Addr,
    /// Destination address.
    pub dst: Ipv4Addr,
    /// Protocol of the payload (17 UDP, 6 TCP).
    pub protocol: u8,
    /// Identification (shared by the fragments of one datagram).
    pub identification: u16,
    /// Don't-fragment flag.
    pub dont_fragment: bool,
    /// More-fragments flag.
    pub more_fragments: bool,
    /// Offset of this fragment's payload in the datagram, bytes (multiple of 8).
    pub fragment_offset: u16,
    /// Time to live.
    pub ttl: u8,
}

impl Ipv4Header {
    /// A whole (unfragmented) datagram header with DF set and TTL 64.
    pub fn new(src: Ipv4Addr, dst: Ipv4Addr, protocol: u8) -> Self {
        Ipv4Header {
            src,
            dst,
            protocol,
            identification: 0,
            dont_fragment: true,
            more_fragments: false,
            fragment_offset: 0,
            ttl: 64,
        }
    }

    /// Appends the header, with its checksum, for `payload_len` bytes of payload.
    pub fn encode(&self, out: &mut Vec<u8>, payload_len: usize) -> Result<()> {
        let total = u16::try_from(payload_len + 20)
            .map_err(|_| bad_input("IPv4 header", 0, format!("payload of {payload_len} bytes")))?;
        if !self.fragment_offset.is_multiple_of(8) {
            return Err(bad_input(
                "IPv4 header",
                0,
                format!("fragment offset {} bytes", self.fragment_offset),
            ));
        }
        let flags = (u16::from(self.dont_fragment) << 14)
            | (u16::from(self.more_fragments) << 13)
            | (self.fragment_offset / 8);
        let mut header = [0u8; 20];
        header[0] = 0x45;
        header[2..4].copy_from_slice(&total.to_be_bytes());
        header[4..6].copy_from_slice(&self.identification.to_be_bytes());
        header[6..8].copy_from_slice(&flags.to_be_bytes());
        header[8] = self.ttl;
        header[9] = self.protocol;
        header[12..16].copy_from_slice(&self.src.octets());
        header[16..20].copy_from_slice(&self.dst.octets());
        let checksum = ipv4_header_checksum(&header);
        header[10..12].copy_from_slice(&checksum.to_be_bytes());
        out.extend_from_slice(&header);
        Ok(())
    }
}

/// Fields of a 40-byte IPv6 header to encode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ipv6Header {
    /// Source address.
    pub src: Ipv6Addr,
    /// Destination address.
    pub dst: Ipv6Addr,
    /// Next header: protocol (17 UDP) or extension header (44 fragment, ...).
    pub next_header: u8,
    /// Hop limit.
    pub hop_limit: u8,
}

impl Ipv6Header {
    /// Appends the header for `payload_len` bytes after it (extension headers included).
    pub fn encode(&self, out: &mut Vec<u8>, payload_len: usize) -> Result<()> {
        let len = u16::try_from(payload_len)
            .map_err(|_| bad_input("IPv6 header", 0, format!("payload of {payload_len} bytes")))?;
        out.extend_from_slice(&[0x60, 0, 0, 0]);
        out.extend_from_slice(&len.to_be_bytes());
        out.push(self.next_header);
        out.push(self.hop_limit);
        out.extend_from_slice(&self.src.octets());
        out.extend_from_slice(&self.dst.octets());
        Ok(())
    }
}

/// Appends an 8-byte UDP header for `payload_len` bytes of payload (checksum 0: not computed).
pub fn encode_udp_header(
    out: &mut Vec<u8>,
    src_port: u16,
    dst_port: u16,
    payload_len: usize,
) -> Result<()> {
    let len = u16::try_from(payload_len + 8)
        .map_err(|_| bad_input("UDP header", 0, format!("payload of {payload_len} bytes")))?;
    out.extend_from_slice(&src_port.to_be_bytes());
    out.extend_from_slice(&dst_port.to_be_bytes());
    out.extend_from_slice(&len.to_be_bytes());
    out.extend_from_slice(&[0, 0]);
    Ok(())
}

/// Source MAC of built frames: Velodyne's OUI 60:76:88, as real sensors send.
const SENSOR_MAC: [u8; 6] = [0x60, 0x76, 0x88, 0x00, 0x00, 0x00];
const BROADCAST_MAC: [u8; 6] = [0xFF; 6];

/// Appends an Ethernet/IPv4/UDP frame carrying `payload` from `src` to
/// `dst` (broadcast destination MAC, DF set, TTL 64, valid IPv4 header
/// checksum, UDP checksum 0), with an 802.1Q tag when `vlan_id` is given.
pub fn encode_udp_ipv4_ethernet(
    out: &mut Vec<u8>,
    src: SocketAddrV4,
    dst: SocketAddrV4,
    vlan_id: Option<u16>,
    payload: &[u8],
) -> Result<()> {
    let udp_len = payload.len() + 8;
    if udp_len + 20 > usize::from(u16::MAX) {
        return Err(bad_input(
            "UDP datagram",
            0,
            format!("payload of {} bytes", payload.len()),
        ));
    }
    match vlan_id {
        Some(id) => encode_ethernet_header(
            out,
            BROADCAST_MAC,
            SENSOR_MAC,
            &[(ETHERTYPE_VLAN, id & 0x0FFF)],
            ETHERTYPE_IPV4,
        ),
        None => encode_ethernet_header(out, BROADCAST_MAC, SENSOR_MAC, &[], ETHERTYPE_IPV4),
    }
    Ipv4Header::new(*src.ip(), *dst.ip(), 17).encode(out, udp_len)?;
    encode_udp_header(out, src.port(), dst.port(), payload.len())?;
    out.extend_from_slice(payload);
    Ok(())
}

/// The frame of [`encode_udp_ipv4_ethernet`] in a new buffer.
pub fn udp_ipv4_ethernet_frame(
    src: SocketAddrV4,
    dst: SocketAddrV4,
    vlan_id: Option<u16>,
    payload: &[u8],
) -> Result<Vec<u8>> {
    let mut out = Vec::with_capacity(payload.len() + 46);
    encode_udp_ipv4_ethernet(&mut out, src, dst, vlan_id, payload)?;
    Ok(out)
}

/// Fields of a 20-byte TCP header (no options) to encode.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct TcpHeader {
    /// Sequence number of the first payload byte (of the SYN when SYN is set).
    pub seq: u32,
    /// Acknowledgement number.
    pub ack: u32,
    /// Flag bits (see [`super::tcp_flags`]).
    pub flags: u8,
    /// Receive window, bytes.
    pub window: u16,
}

/// Appends an Ethernet/IPv4/TCP frame carrying `payload` from `src` to `dst`
/// (DF set, TTL 64, valid IPv4 header checksum, TCP checksum 0: not computed).
pub fn encode_tcp_ipv4_ethernet(
    out: &mut Vec<u8>,
    src: SocketAddrV4,
    dst: SocketAddrV4,
    tcp: &TcpHeader,
    payload: &[u8],
) -> Result<()> {
    let tcp_len = payload.len() + 20;
    if tcp_len + 20 > usize::from(u16::MAX) {
        return Err(bad_input(
            "TCP segment",
            0,
            format!("payload of {} bytes", payload.len()),
        ));
    }
    encode_ethernet_header(out, BROADCAST_MAC, SENSOR_MAC, &[], ETHERTYPE_IPV4);
    Ipv4Header::new(*src.ip(), *dst.ip(), 6).encode(out, tcp_len)?;
    out.extend_from_slice(&src.port().to_be_bytes());
    out.extend_from_slice(&dst.port().to_be_bytes());
    out.extend_from_slice(&tcp.seq.to_be_bytes());
    out.extend_from_slice(&tcp.ack.to_be_bytes());
    out.push(5 << 4);
    out.push(tcp.flags);
    out.extend_from_slice(&tcp.window.to_be_bytes());
    out.extend_from_slice(&[0, 0, 0, 0]);
    out.extend_from_slice(payload);
    Ok(())
}
