//! pcap/pcapng capture layer against real captures (counts from
//! tests/fixtures/PROVENANCE.md), against pcap-parser as an independent
//! container parser, and against synthetic captures made with the writers.

use std::borrow::Cow;
use std::net::{Ipv4Addr, Ipv6Addr, SocketAddr, SocketAddrV4};

use sensors::Error;
use sensors::pcap::{
    ByteOrder, Capture, CaptureFormat, Ipv4Header, Ipv6Header, LinkType, PcapWriter, PcapngWriter,
    PortFilter, TimestampResolution, encode_ethernet_header, encode_udp_header,
    ipv4_header_checksum, udp_ipv4_ethernet_frame,
};

macro_rules! velodyne {
    ($name:literal) => {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/velodyne/",
            $name
        )
    };
}

const DATA_PORT: u16 = 2368;
const POSITION_PORT: u16 = 8308;

fn read(path: &str) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

fn velodyne_ports() -> PortFilter {
    PortFilter::destination([DATA_PORT, POSITION_PORT])
}

/// (timestamp ns, dst port, payload) of every UDP datagram; panics on a container error.
fn datagrams(
    bytes: &[u8],
    filter: PortFilter,
) -> (Vec<(i64, u16, Vec<u8>)>, sensors::pcap::UdpStats) {
    let capture = Capture::new(bytes).expect("capture header");
    let mut it = capture.udp_datagrams(filter);
    let mut out = Vec::new();
    for d in &mut it {
        let d = d.expect("no container error");
        out.push((d.timestamp_ns, d.dst.port(), d.payload.into_owned()));
    }
    (out, it.stats())
}

fn count_port(d: &[(i64, u16, Vec<u8>)], port: u16, len: usize) -> usize {
    d.iter()
        .filter(|(_, p, payload)| *p == port && payload.len() == len)
        .count()
}

/// (seconds, fraction, captured bytes, original length) of every record,
/// read by pcap-parser (an independent parser; `PcapCapture` reads only
/// little-endian records, so walk them with the frame parser of the byte order).
/// (seconds, sub-second units, captured bytes, original length) of each record.
type OracleRecord = (u32, u32, Vec<u8>, u32);

fn oracle_records(bytes: &[u8]) -> (pcap_parser::PcapHeader, Vec<OracleRecord>) {
    use pcap_parser::pcap::{parse_pcap_frame, parse_pcap_frame_be, parse_pcap_header};
    let (mut rest, header) = parse_pcap_header(bytes).expect("pcap-parser reads the header");
    let mut out = Vec::new();
    while !rest.is_empty() {
        let parsed = if header.is_bigendian() {
            parse_pcap_frame_be(rest)
        } else {
            parse_pcap_frame(rest)
        };
        let (r, b) = parsed.expect("pcap-parser reads the record");
        out.push((b.ts_sec, b.ts_usec, b.data.to_vec(), b.origlen));
        rest = r;
    }
    (header, out)
}

// ---------------------------------------------------------------- real data

#[test]
fn real_captures_have_the_documented_packet_counts() {
    // (file, data packets, position packets) from PROVENANCE.md
    let cases = [
        (velodyne!("vlp16_strongest.pcap"), 84, 0),
        (velodyne!("vlp16_strongest.pcapng"), 84, 0),
        (velodyne!("vlp16_strongest_vlan100.pcap"), 84, 0),
        (velodyne!("vlp16_dual.pcap"), 603, 0),
        (velodyne!("vlp16_oldfw_1200rpm.pcap"), 1902, 367),
        (velodyne!("hdl32e_gprmc.pcap"), 876, 100),
    ];
    for (path, data, position) in cases {
        let bytes = read(path);
        let (d, stats) = datagrams(&bytes, velodyne_ports());
        assert_eq!(count_port(&d, DATA_PORT, 1206), data, "{path}");
        assert_eq!(count_port(&d, POSITION_PORT, 512), position, "{path}");
        assert_eq!(d.len(), data + position, "{path}: nothing else");
        // every data payload starts with block flag 0xFFEE (PROVENANCE: checked on all files)
        assert!(
            d.iter()
                .filter(|x| x.1 == DATA_PORT)
                .all(|x| x.2[..2] == [0xFF, 0xEE]),
            "{path}"
        );
        assert_eq!(stats.frames(), (data + position) as u64, "{path}");
        assert_eq!(stats.datagrams, (data + position) as u64);
        assert_eq!(stats.bad_headers(), 0, "{path}");
        assert_eq!(
            (stats.ip.non_ip, stats.non_udp, stats.other_ports),
            (0, 0, 0),
            "{path}"
        );
        assert_eq!(stats.capture.cut_by_snaplen, 0);
        // VeloView's position packets claim an IPv4 total length of 1234 in a 554-byte frame
        let mismatched = if path.contains("oldfw") { 367 } else { 0 };
        assert_eq!(stats.ip.length_mismatches, mismatched, "{path}");
        // times never go backwards in these captures
        assert!(d.windows(2).all(|w| w[0].0 <= w[1].0), "{path}");
    }
}

#[test]
fn pcap_pcapng_and_vlan_copies_give_identical_datagrams() {
    let plain = datagrams(&read(velodyne!("vlp16_strongest.pcap")), PortFilter::Any).0;
    let ng = datagrams(&read(velodyne!("vlp16_strongest.pcapng")), PortFilter::Any).0;
    let vlan = datagrams(
        &read(velodyne!("vlp16_strongest_vlan100.pcap")),
        PortFilter::Any,
    )
    .0;
    assert_eq!(plain.len(), 84);
    assert_eq!(plain, ng);
    assert_eq!(plain, vlan);
    // first record of the file: ts_sec 0x5AEAF516, ts_usec 0x058638 (read off the hex dump)
    assert_eq!(plain[0].0, 0x5AEA_F516 * 1_000_000_000 + 0x05_8638 * 1_000);
}

#[test]
fn classic_frames_agree_with_pcap_parser() {
    for path in [
        velodyne!("vlp16_strongest.pcap"),
        velodyne!("vlp16_strongest_vlan100.pcap"),
        velodyne!("vlp16_dual.pcap"),
        velodyne!("vlp16_oldfw_1200rpm.pcap"),
        velodyne!("hdl32e_gprmc.pcap"),
    ] {
        let bytes = read(path);
        let (_, oracle) = oracle_records(&bytes);
        let capture = Capture::new(&bytes).unwrap();
        assert!(matches!(
            capture.format(),
            CaptureFormat::Pcap {
                byte_order: ByteOrder::Little,
                resolution: TimestampResolution::Microsecond,
                link_type: LinkType::ETHERNET,
                ..
            }
        ));
        let ours: Vec<_> = capture.frames().map(|f| f.unwrap()).collect();
        assert_eq!(ours.len(), oracle.len(), "{path}");
        for (f, (sec, usec, data, orig)) in ours.iter().zip(&oracle) {
            assert_eq!(f.data, &data[..]);
            assert_eq!(f.original_len, *orig);
            assert_eq!(
                f.timestamp_ns,
                i64::from(*sec) * 1_000_000_000 + i64::from(*usec) * 1_000
            );
        }
        // offsets and indices: consecutive records
        assert_eq!(ours[0].offset, 24);
        for w in ours.windows(2) {
            assert_eq!(w[1].offset, w[0].offset + 16 + w[0].data.len() as u64);
            assert_eq!(w[1].record_index, w[0].record_index + 1);
        }
    }
}

#[test]
fn pcapng_frames_agree_with_pcap_parser() {
    use pcap_parser::PcapNGCapture;
    use pcap_parser::pcapng::Block;
    let bytes = read(velodyne!("vlp16_strongest.pcapng"));
    let oracle = PcapNGCapture::from_file(&bytes).expect("pcap-parser reads it");
    assert_eq!(oracle.sections.len(), 1);
    let epbs: Vec<_> = oracle.sections[0]
        .blocks
        .iter()
        .filter_map(|b| match b {
            Block::EnhancedPacket(epb) => Some(epb),
            _ => None,
        })
        .collect();
    let capture = Capture::new(&bytes).unwrap();
    assert_eq!(capture.format(), CaptureFormat::Pcapng);
    let ours: Vec<_> = capture.frames().map(|f| f.unwrap()).collect();
    assert_eq!(ours.len(), epbs.len());
    for (f, o) in ours.iter().zip(&epbs) {
        // the EPB's `data` is padded; `packet_data()` is the frame
        assert_eq!(
            f.data,
            pcap_parser::traits::PcapNGPacketBlock::packet_data(*o)
        );
        assert_eq!(f.original_len, o.origlen);
        // no if_tsresol in this file: µs units
        let units = (u64::from(o.ts_high) << 32) | u64::from(o.ts_low);
        assert_eq!(f.timestamp_ns, units as i64 * 1_000);
        assert_eq!(f.link_type, LinkType::ETHERNET);
    }
}

#[test]
fn udp_payloads_borrow_the_capture_bytes_at_the_header_offsets() {
    let bytes = read(velodyne!("vlp16_strongest.pcap"));
    let capture = Capture::new(&bytes).unwrap();
    for d in capture.udp_datagrams(PortFilter::Any) {
        let d = d.unwrap();
        let Cow::Borrowed(p) = d.payload else {
            panic!("copied")
        };
        // record header 16 + Ethernet 14 + IPv4 20 + UDP 8
        let at = d.offset as usize + 16 + 42;
        assert!(std::ptr::eq(p.as_ptr(), bytes[at..].as_ptr()));
        assert_eq!(d.dst, SocketAddr::from(([255, 255, 255, 255], 2368)));
    }
}

#[test]
fn ipv4_checksum_matches_the_real_headers() {
    let bytes = read(velodyne!("vlp16_dual.pcap"));
    let header = &bytes[24 + 16 + 14..24 + 16 + 14 + 20];
    let stored = u16::from_be_bytes([header[10], header[11]]);
    let mut zeroed = header.to_vec();
    zeroed[10] = 0;
    zeroed[11] = 0;
    assert_eq!(ipv4_header_checksum(&zeroed), stored);
    assert_eq!(ipv4_header_checksum(header), 0);
}

// --------------------------------------------------- broken real captures

#[test]
fn truncated_last_record_is_an_error_after_all_good_frames() {
    let good = read(velodyne!("vlp16_strongest.pcap"));
    let last_offset = Capture::new(&good)
        .unwrap()
        .frames()
        .last()
        .unwrap()
        .unwrap()
        .offset;
    let cut = &good[..good.len() - 100];
    let capture = Capture::new(cut).unwrap();
    let mut it = capture.udp_datagrams(PortFilter::destination([DATA_PORT]));
    let ok = it.by_ref().take_while(|d| d.is_ok()).count();
    assert_eq!(ok, 83);
    // take_while consumed the error; a fresh iterator shows it
    let err = capture.frames().find_map(|f| f.err()).expect("an error");
    match err {
        Error::Truncated {
            what,
            offset,
            needed,
            available,
        } => {
            assert_eq!(what, "pcap record");
            assert_eq!(offset, last_offset);
            assert_eq!(needed, 16 + 1248);
            assert_eq!(available, 16 + 1248 - 100);
        }
        other => panic!("{other}"),
    }
    assert!(it.next().is_none(), "iteration ends after the error");

    // cut inside the record header
    let cut = &good[..last_offset as usize + 5];
    let err = Capture::new(cut)
        .unwrap()
        .frames()
        .find_map(|f| f.err())
        .unwrap();
    assert!(
        matches!(err, Error::Truncated { what: "pcap record header", offset, .. } if offset == last_offset)
    );
}

#[test]
fn garbage_after_a_good_capture_is_reported_at_its_offset() {
    let good = read(velodyne!("vlp16_strongest.pcap"));
    for garbage in [
        &b"junk"[..],
        &[0xFFu8; 40][..],
        &[
            0x00, 0x00, 0x00, 0x00, 0, 0, 0, 0, 0xFF, 0xFF, 0, 0, 0, 0, 0, 0,
        ][..],
    ] {
        let mut bytes = good.clone();
        bytes.extend_from_slice(garbage);
        let capture = Capture::new(&bytes).unwrap();
        let results: Vec<_> = capture.udp_datagrams(PortFilter::Any).collect();
        assert_eq!(results.len(), 85);
        assert!(results[..84].iter().all(|r| r.is_ok()));
        let err = results[84].as_ref().unwrap_err();
        assert_eq!(err.offset(), Some(good.len() as u64), "{err}");
    }
}

#[test]
fn corrupt_ip_header_inside_is_a_counted_skip() {
    let mut bytes = read(velodyne!("vlp16_strongest.pcap"));
    let frames: Vec<u64> = Capture::new(&bytes)
        .unwrap()
        .frames()
        .map(|f| f.unwrap().offset)
        .collect();
    // flip a TTL bit in frame 10 (checksum no longer matches), break the IP version of frame 20
    bytes[frames[10] as usize + 16 + 14 + 8] ^= 0x01;
    bytes[frames[20] as usize + 16 + 14] = 0x35;
    let (d, stats) = datagrams(&bytes, PortFilter::Any);
    assert_eq!(d.len(), 82);
    assert_eq!(stats.ip.bad_checksums, 1);
    assert_eq!(stats.ip.bad_headers, 1);
    assert_eq!(stats.frames(), 84);
}

#[test]
fn non_capture_bytes_are_rejected() {
    assert!(matches!(
        Capture::new(b""),
        Err(Error::Truncated { offset: 0, .. })
    ));
    assert!(matches!(
        Capture::new(b"\xd4\xc3\xb2\xa1\x02\x00"),
        Err(Error::Truncated {
            offset: 0,
            needed: 24,
            ..
        })
    ));
    let bad = Capture::new(b"GPGGA,123519,4807.038,N,01131.000,E");
    assert!(
        matches!(
            bad,
            Err(Error::BadMagic {
                offset: 0,
                found: 0x4747_5047,
                ..
            })
        ),
        "{bad:?}"
    );
    // pcapng block type with a wrong byte-order magic
    let bad = Capture::new(&[0x0A, 0x0D, 0x0D, 0x0A, 28, 0, 0, 0, 1, 2, 3, 4]);
    assert!(
        matches!(bad, Err(Error::BadMagic { offset: 8, .. })),
        "{bad:?}"
    );
}

// ------------------------------------------------------ synthetic captures

const T0: i64 = 1_700_000_000_123_456_789;

fn sensor() -> SocketAddrV4 {
    SocketAddrV4::new(Ipv4Addr::new(192, 168, 1, 201), 2368)
}

fn host(port: u16) -> SocketAddrV4 {
    SocketAddrV4::new(Ipv4Addr::new(192, 168, 1, 77), port)
}

fn payload(n: usize, seed: u8) -> Vec<u8> {
    (0..n)
        .map(|i| (i as u8).wrapping_mul(31).wrapping_add(seed))
        .collect()
}

#[test]
fn classic_round_trip_in_every_byte_order_and_resolution() {
    for bo in [ByteOrder::Little, ByteOrder::Big] {
        for res in [
            TimestampResolution::Microsecond,
            TimestampResolution::Nanosecond,
        ] {
            let mut w =
                PcapWriter::with_options(Vec::new(), res, LinkType::ETHERNET, bo, 65_535).unwrap();
            let mut sent = Vec::new();
            for i in 0..5 {
                let t = T0 + i * 1_327_104;
                let p = payload(1206, i as u8);
                let port = if i == 3 { POSITION_PORT } else { DATA_PORT };
                w.write_frame(
                    t,
                    &udp_ipv4_ethernet_frame(sensor(), host(port), None, &p).unwrap(),
                )
                .unwrap();
                let t = match res {
                    TimestampResolution::Microsecond => t / 1_000 * 1_000,
                    TimestampResolution::Nanosecond => t,
                };
                sent.push((t, port, p));
            }
            let bytes = w.into_inner();
            let capture = Capture::new(&bytes).unwrap();
            assert!(
                matches!(capture.format(), CaptureFormat::Pcap { byte_order, resolution, .. } if byte_order == bo && resolution == res)
            );
            assert_eq!(datagrams(&bytes, PortFilter::Any).0, sent, "{bo:?} {res:?}");
            // the independent parser reads the same records
            let (header, oracle) = oracle_records(&bytes);
            assert_eq!(header.is_bigendian(), bo == ByteOrder::Big);
            assert_eq!(
                header.is_nanosecond_precision(),
                res == TimestampResolution::Nanosecond
            );
            assert_eq!(oracle.len(), 5);
            let unit = if res == TimestampResolution::Nanosecond {
                1
            } else {
                1_000
            };
            for ((sec, frac, data, _), s) in oracle.iter().zip(&sent) {
                assert_eq!(
                    i64::from(*sec) * 1_000_000_000 + i64::from(*frac) * unit,
                    s.0
                );
                assert_eq!(&data[42..], &s.2[..]);
            }
        }
    }
}

#[test]
fn pcapng_round_trip_with_sections_interfaces_and_byte_orders() {
    let sll_frame = |p: &[u8]| {
        let mut f = sll_header(0x0800);
        Ipv4Header::new(*sensor().ip(), *host(0).ip(), 17)
            .encode(&mut f, p.len() + 8)
            .unwrap();
        encode_udp_header(&mut f, 2368, 2368, p.len()).unwrap();
        f.extend_from_slice(p);
        f
    };
    for bo in [ByteOrder::Little, ByteOrder::Big] {
        let mut w = PcapngWriter::with_byte_order(Vec::new(), bo).unwrap();
        let eth_us = w.add_interface(LinkType::ETHERNET, 65_535, 6).unwrap();
        let sll_ns = w.add_interface(LinkType::LINUX_SLL, 65_535, 9).unwrap();
        let p0 = payload(1206, 1);
        let p1 = payload(512, 2);
        let f0 = udp_ipv4_ethernet_frame(sensor(), host(DATA_PORT), None, &p0).unwrap();
        w.write_packet(eth_us, T0, &f0, f0.len() as u32).unwrap();
        let f1 = sll_frame(&p1);
        w.write_packet(sll_ns, T0 + 1, &f1, f1.len() as u32)
            .unwrap();
        // a second section: interface ids start again at 0, here in ns
        w.new_section().unwrap();
        let eth_ns = w.add_interface(LinkType::ETHERNET, 65_535, 9).unwrap();
        assert_eq!(eth_ns, 0);
        let p2 = payload(33, 3);
        let f2 = udp_ipv4_ethernet_frame(sensor(), host(DATA_PORT), Some(100), &p2).unwrap();
        w.write_packet(eth_ns, T0 + 2, &f2, f2.len() as u32)
            .unwrap();
        assert!(w.write_packet(5, T0, &f2, 0).is_err(), "unknown interface");
        let bytes = w.into_inner();

        let frames: Vec<_> = Capture::new(&bytes)
            .unwrap()
            .frames()
            .map(|f| f.unwrap())
            .collect();
        let links: Vec<_> = frames
            .iter()
            .map(|f| (f.link_type, f.interface_id, f.record_index))
            .collect();
        assert_eq!(
            links,
            [
                (LinkType::ETHERNET, 0, 0),
                (LinkType::LINUX_SLL, 1, 1),
                (LinkType::ETHERNET, 0, 2)
            ]
        );
        let expect = vec![
            (T0 / 1_000 * 1_000, DATA_PORT, p0.clone()),
            (T0 + 1, DATA_PORT, p1.clone()),
            (T0 + 2, DATA_PORT, p2.clone()),
        ];
        let (d, stats) = datagrams(&bytes, PortFilter::Any);
        assert_eq!(d, expect, "{bo:?}");
        assert_eq!(stats.capture.sections, 2);

        // independent parser: same packet bytes, and it sees our if_tsresol
        let oracle = pcap_parser::PcapNGCapture::from_file(&bytes).unwrap();
        let mut packets = Vec::new();
        let mut resolutions = Vec::new();
        assert_eq!(oracle.sections.len(), 2);
        for b in oracle.sections.iter().flat_map(|s| &s.blocks) {
            match b {
                pcap_parser::pcapng::Block::EnhancedPacket(e) => {
                    packets.push(pcap_parser::traits::PcapNGPacketBlock::packet_data(e).to_vec())
                }
                pcap_parser::pcapng::Block::InterfaceDescription(i) => {
                    resolutions.push(i.ts_resolution())
                }
                _ => {}
            }
        }
        assert_eq!(packets, vec![f0.clone(), f1.clone(), f2.clone()]);
        assert_eq!(
            resolutions,
            vec![Some(1_000_000), Some(1_000_000_000), Some(1_000_000_000)]
        );
    }
}

fn sll_header(ethertype: u16) -> Vec<u8> {
    // packet type 1 (broadcast), ARPHRD_ETHER 1, address length 6, address (8), protocol
    let mut h = vec![0, 1, 0, 1, 0, 6, 0x60, 0x76, 0x88, 0, 0, 1, 0, 0];
    h.extend_from_slice(&ethertype.to_be_bytes());
    h
}

fn sll2_header(ethertype: u16) -> Vec<u8> {
    // protocol, reserved, interface index 3, ARPHRD_ETHER, packet type 0, address length 6, address (8)
    let mut h = ethertype.to_be_bytes().to_vec();
    h.extend_from_slice(&[
        0, 0, 0, 0, 0, 3, 0, 1, 0, 6, 0x60, 0x76, 0x88, 0, 0, 1, 0, 0,
    ]);
    h
}

fn ipv4_udp(src: SocketAddrV4, dst: SocketAddrV4, p: &[u8]) -> Vec<u8> {
    let mut v = Vec::new();
    Ipv4Header::new(*src.ip(), *dst.ip(), 17)
        .encode(&mut v, p.len() + 8)
        .unwrap();
    encode_udp_header(&mut v, src.port(), dst.port(), p.len()).unwrap();
    v.extend_from_slice(p);
    v
}

fn capture_of(link: LinkType, frames: &[Vec<u8>]) -> Vec<u8> {
    let mut w = PcapWriter::new(Vec::new(), TimestampResolution::Nanosecond, link).unwrap();
    for (i, f) in frames.iter().enumerate() {
        w.write_frame(T0 + i as i64, f).unwrap();
    }
    w.into_inner()
}

#[test]
fn cooked_null_and_raw_link_types() {
    let p = payload(100, 9);
    let ip = ipv4_udp(sensor(), host(DATA_PORT), &p);
    let with = |mut head: Vec<u8>| {
        head.extend_from_slice(&ip);
        head
    };
    let cases = [
        (LinkType::LINUX_SLL, with(sll_header(0x0800))),
        (LinkType::LINUX_SLL2, with(sll2_header(0x0800))),
        (LinkType::NULL, with(vec![2, 0, 0, 0])),
        (LinkType::NULL, with(vec![0, 0, 0, 2])),
        (LinkType::LOOP, with(vec![0, 0, 0, 2])),
        (LinkType::RAW, ip.clone()),
        (LinkType::IPV4, ip.clone()),
    ];
    for (link, frame) in cases {
        // an ARP frame beside it is not IP
        let not_ip = match link {
            LinkType::LINUX_SLL => sll_header(0x0806),
            LinkType::LINUX_SLL2 => sll2_header(0x0806),
            LinkType::NULL | LinkType::LOOP => vec![0, 0, 0, 7],
            _ => vec![0x10; 30],
        };
        let bytes = capture_of(link, &[not_ip, frame]);
        let (d, stats) = datagrams(&bytes, PortFilter::Any);
        assert_eq!(d, vec![(T0 + 1, DATA_PORT, p.clone())], "{link}");
        if link == LinkType::IPV4 {
            assert_eq!(stats.ip.bad_headers, 1, "no non-IP on an IPv4 link");
        } else {
            assert_eq!(stats.ip.non_ip, 1, "{link}");
        }
    }
}

#[test]
fn qinq_and_vlan_tags_are_followed() {
    let p = payload(200, 4);
    let ip = ipv4_udp(sensor(), host(POSITION_PORT), &p);
    let mut frames = Vec::new();
    for tags in [
        &[][..],
        &[(0x8100, 100)][..],
        &[(0x88A8, 10), (0x8100, 100)][..],
        &[(0x9100, 7), (0x9100, 8), (0x8100, 9)][..],
    ] {
        let mut f = Vec::new();
        encode_ethernet_header(&mut f, [0xFF; 6], [0x60, 0x76, 0x88, 0, 0, 1], tags, 0x0800);
        f.extend_from_slice(&ip);
        frames.push(f);
    }
    let (d, _) = datagrams(
        &capture_of(LinkType::ETHERNET, &frames),
        PortFilter::destination([POSITION_PORT]),
    );
    assert_eq!(d.len(), 4);
    assert!(d.iter().all(|x| x.2 == p));
}

fn ipv6_frame(next_header: u8, body: &[u8]) -> Vec<u8> {
    let mut f = Vec::new();
    encode_ethernet_header(
        &mut f,
        [0x33, 0x33, 0, 0, 0, 1],
        [0x60, 0x76, 0x88, 0, 0, 1],
        &[],
        0x86DD,
    );
    let h = Ipv6Header {
        src: "fe80::6276:88ff:fe00:1".parse().unwrap(),
        dst: "ff02::1".parse().unwrap(),
        next_header,
        hop_limit: 1,
    };
    h.encode(&mut f, body.len()).unwrap();
    f.extend_from_slice(body);
    f
}

#[test]
fn ipv6_with_extension_headers_and_fragments() {
    let p = payload(1206, 5);
    let mut udp = Vec::new();
    encode_udp_header(&mut udp, 2368, 2368, p.len()).unwrap();
    udp.extend_from_slice(&p);

    let plain = ipv6_frame(17, &udp);
    // hop-by-hop options (8 bytes: next header UDP, length 0, PadN) then UDP
    let mut hbh = vec![17, 0, 1, 4, 0, 0, 0, 0];
    hbh.extend_from_slice(&udp);
    let with_hbh = ipv6_frame(0, &hbh);
    // two fragments of the UDP datagram (1214 bytes): 0..608 (M), 608..1214, sent last first
    let frag = |offset: usize, more: bool, part: &[u8]| {
        let mut b = vec![17, 0];
        b.extend_from_slice(&((offset as u16) | u16::from(more)).to_be_bytes());
        b.extend_from_slice(&0xDEAD_BEEFu32.to_be_bytes());
        b.extend_from_slice(part);
        ipv6_frame(44, &b)
    };
    let frames = [
        plain,
        with_hbh,
        frag(608, false, &udp[608..]),
        frag(0, true, &udp[..608]),
    ];
    let bytes = capture_of(LinkType::ETHERNET, &frames);
    let capture = Capture::new(&bytes).unwrap();
    let got: Vec<_> = capture
        .udp_datagrams(PortFilter::destination([2368]))
        .map(|d| d.unwrap())
        .collect();
    assert_eq!(got.len(), 3);
    let src: Ipv6Addr = "fe80::6276:88ff:fe00:1".parse().unwrap();
    for d in &got {
        assert_eq!(d.payload.as_ref(), &p[..]);
        assert_eq!(d.src, SocketAddr::new(src.into(), 2368));
    }
    assert!(!got[1].reassembled && got[2].reassembled);
    assert!(matches!(got[2].payload, Cow::Owned(_)));
    assert_eq!(
        (got[2].record_index, got[2].timestamp_ns),
        (3, T0 + 3),
        "the completing fragment"
    );
}

/// IPv4 fragments of one UDP datagram, each a whole Ethernet frame.
fn ipv4_fragments(id: u16, udp: &[u8], cuts: &[usize]) -> Vec<Vec<u8>> {
    let mut bounds = vec![0];
    bounds.extend_from_slice(cuts);
    bounds.push(udp.len());
    bounds
        .windows(2)
        .map(|w| {
            let mut f = Vec::new();
            encode_ethernet_header(&mut f, [0xFF; 6], [0x60, 0x76, 0x88, 0, 0, 1], &[], 0x0800);
            let h = Ipv4Header {
                identification: id,
                dont_fragment: false,
                more_fragments: w[1] != udp.len(),
                fragment_offset: w[0] as u16,
                ..Ipv4Header::new(*sensor().ip(), *host(0).ip(), 17)
            };
            h.encode(&mut f, w[1] - w[0]).unwrap();
            f.extend_from_slice(&udp[w[0]..w[1]]);
            f
        })
        .collect()
}

#[test]
fn ipv4_fragments_out_of_order_are_reassembled() {
    let p = payload(3000, 6);
    let mut udp = Vec::new();
    encode_udp_header(&mut udp, 2368, 2368, p.len()).unwrap();
    udp.extend_from_slice(&p);
    let f = ipv4_fragments(7, &udp, &[1480, 2960]);
    // interleaved with an unfragmented datagram and a second fragmented one
    let other = udp_ipv4_ethernet_frame(sensor(), host(2368), None, b"whole").unwrap();
    let g = ipv4_fragments(8, &udp, &[1000]);
    let frames = [
        f[2].clone(),
        g[1].clone(),
        other,
        f[0].clone(),
        g[0].clone(),
        f[1].clone(),
    ];
    let bytes = capture_of(LinkType::ETHERNET, &frames);
    let capture = Capture::new(&bytes).unwrap();
    let mut it = capture.udp_datagrams(PortFilter::Any);
    let got: Vec<_> = it.by_ref().map(|d| d.unwrap()).collect();
    let payloads: Vec<&[u8]> = got.iter().map(|d| d.payload.as_ref()).collect();
    assert_eq!(payloads, [&b"whole"[..], &p[..], &p[..]]);
    assert_eq!(
        got.iter().map(|d| d.record_index).collect::<Vec<_>>(),
        [2, 4, 5]
    );
    let s = it.stats();
    assert_eq!(
        (
            s.ip.fragments,
            s.ip.fragments_reassembled,
            s.ip.incomplete_fragment_sets
        ),
        (5, 2, 0)
    );
}

#[test]
fn incomplete_and_overlapping_fragment_sets_are_dropped_and_counted() {
    let p = payload(3000, 7);
    let mut udp = Vec::new();
    encode_udp_header(&mut udp, 2368, 2368, p.len()).unwrap();
    udp.extend_from_slice(&p);
    let f = ipv4_fragments(1, &udp, &[1480, 2960]);
    let overlap = ipv4_fragments(2, &udp, &[1480]);
    let overlap_b = ipv4_fragments(2, &udp, &[1000]);
    // set 1 misses its middle; set 2 gets 0..1480 then 1000..3008 (overlap)
    let frames = [
        f[0].clone(),
        f[2].clone(),
        overlap[0].clone(),
        overlap_b[1].clone(),
    ];
    let (d, s) = datagrams(&capture_of(LinkType::ETHERNET, &frames), PortFilter::Any);
    assert!(d.is_empty());
    assert_eq!(
        (
            s.ip.fragments,
            s.ip.fragments_reassembled,
            s.ip.incomplete_fragment_sets
        ),
        (4, 0, 2)
    );
}

#[test]
fn snaplen_cut_frame_is_counted_and_skipped() {
    let p = payload(1206, 8);
    let frame = udp_ipv4_ethernet_frame(sensor(), host(DATA_PORT), None, &p).unwrap();
    let mut w = PcapWriter::with_options(
        Vec::new(),
        TimestampResolution::Microsecond,
        LinkType::ETHERNET,
        ByteOrder::Little,
        200,
    )
    .unwrap();
    w.write_record(T0, &frame[..200], frame.len() as u32)
        .unwrap();
    // cut only in the Ethernet trailer: the datagram is whole
    let mut padded = frame.clone();
    padded.extend_from_slice(&[0; 4]);
    w.write_record(T0 + 1_000, &frame, padded.len() as u32)
        .unwrap();
    let bytes = w.into_inner();
    let frames: Vec<_> = Capture::new(&bytes)
        .unwrap()
        .frames()
        .map(|f| f.unwrap())
        .collect();
    assert!(
        frames[0].is_truncated() && frames[0].data.len() == 200 && frames[0].original_len == 1248
    );
    let (d, s) = datagrams(&bytes, PortFilter::Any);
    assert_eq!(d, vec![(T0 / 1_000 * 1_000 + 1_000, DATA_PORT, p)]);
    assert_eq!(
        (
            s.capture.cut_by_snaplen,
            s.ip.truncated_frames,
            s.ip.bad_headers
        ),
        (2, 1, 0)
    );
}

#[test]
fn non_udp_ip_payloads_are_exposed_for_tcp() {
    let mut tcp = Vec::new();
    encode_ethernet_header(
        &mut tcp,
        [0xFF; 6],
        [0x60, 0x76, 0x88, 0, 0, 1],
        &[],
        0x0800,
    );
    let segment = b"\x2e\xe2\x2e\xe2 pretend TCP segment";
    Ipv4Header::new(Ipv4Addr::new(10, 0, 0, 2), Ipv4Addr::new(10, 0, 0, 1), 6)
        .encode(&mut tcp, segment.len())
        .unwrap();
    tcp.extend_from_slice(segment);
    let udp = udp_ipv4_ethernet_frame(sensor(), host(9000), None, b"x").unwrap();
    let bytes = capture_of(LinkType::ETHERNET, &[tcp, udp]);
    let capture = Capture::new(&bytes).unwrap();
    let ip: Vec<_> = capture.ip_packets().map(|p| p.unwrap()).collect();
    assert_eq!(ip.len(), 2);
    assert_eq!((ip[0].protocol, ip[0].payload.as_ref()), (6, &segment[..]));
    assert_eq!(ip[0].src, std::net::IpAddr::from([10, 0, 0, 2]));
    let mut it = capture.udp_datagrams(PortFilter::destination([DATA_PORT]));
    assert!(it.next().is_none());
    let s = it.stats();
    assert_eq!((s.non_udp, s.other_ports, s.datagrams), (1, 1, 0));
}

#[test]
fn broken_pcapng_blocks() {
    let mut w = PcapngWriter::new(Vec::new()).unwrap();
    let id = w.add_interface(LinkType::ETHERNET, 65_535, 9).unwrap();
    let frame = udp_ipv4_ethernet_frame(sensor(), host(DATA_PORT), None, b"abc").unwrap();
    for i in 0..3 {
        w.write_packet(id, T0 + i, &frame, frame.len() as u32)
            .unwrap();
    }
    let good = w.into_inner();
    let offsets: Vec<u64> = Capture::new(&good)
        .unwrap()
        .frames()
        .map(|f| f.unwrap().offset)
        .collect();
    assert_eq!(offsets.len(), 3);

    // interface id 9 in the middle EPB: a counted bad record, the rest read
    let mut bad_if = good.clone();
    bad_if[offsets[1] as usize + 8] = 9;
    let (d, s) = datagrams(&bad_if, PortFilter::Any);
    assert_eq!(d.len(), 2);
    assert_eq!(s.capture.bad_records, 1);

    // cut last block: truncated error at its offset
    let cut = &good[..good.len() - 3];
    let err = Capture::new(cut)
        .unwrap()
        .frames()
        .find_map(|f| f.err())
        .unwrap();
    assert!(
        matches!(err, Error::Truncated { what: "pcapng block", offset, .. } if offset == offsets[2]),
        "{err}"
    );

    // trailing length differs: malformed at the block
    let mut mangled = good.clone();
    let end = offsets[2] as usize - 1;
    mangled[end] ^= 0x40;
    let err = Capture::new(&mangled)
        .unwrap()
        .frames()
        .find_map(|f| f.err())
        .unwrap();
    assert!(
        matches!(err, Error::Malformed { offset, .. } if offset == offsets[1]),
        "{err}"
    );

    // garbage after the last block
    let mut tail = good.clone();
    tail.extend_from_slice(b"0123456789abcdef");
    let results: Vec<_> = Capture::new(&tail).unwrap().frames().collect();
    assert_eq!(results.len(), 4);
    assert_eq!(
        results[3].as_ref().unwrap_err().offset(),
        Some(good.len() as u64)
    );
}

#[test]
fn writer_rejects_unrepresentable_input() {
    let mut w = PcapWriter::new(
        Vec::new(),
        TimestampResolution::Microsecond,
        LinkType::ETHERNET,
    )
    .unwrap();
    assert!(w.write_frame(-1, b"x").is_err());
    assert!(
        w.write_frame((u32::MAX as i64 + 1) * 1_000_000_000, b"x")
            .is_err()
    );
    assert_eq!(w.bytes_written(), 24, "nothing written on error");
    let big = vec![0u8; 65_508];
    assert!(udp_ipv4_ethernet_frame(sensor(), host(1), None, &big).is_err());
    assert!(udp_ipv4_ethernet_frame(sensor(), host(1), None, &big[1..]).is_ok());
    let mut ng = PcapngWriter::new(Vec::new()).unwrap();
    assert!(ng.add_interface(LinkType::ETHERNET, 0, 10).is_err());
}

/// A little-endian pcapng block of `block_type` around `body` (padded to 4).
fn block(block_type: u32, body: &[u8]) -> Vec<u8> {
    let padded = body.len().next_multiple_of(4);
    let total = (padded + 12) as u32;
    let mut b = block_type.to_le_bytes().to_vec();
    b.extend_from_slice(&total.to_le_bytes());
    b.extend_from_slice(body);
    b.resize(8 + padded, 0);
    b.extend_from_slice(&total.to_le_bytes());
    b
}

#[test]
fn hand_built_pcapng_blocks_binary_resolution_offset_and_old_packet_blocks() {
    let frame = udp_ipv4_ethernet_frame(sensor(), host(DATA_PORT), None, b"payload").unwrap();
    let mut f = block(
        0x0A0D_0D0A,
        &[
            0x4D, 0x3C, 0x2B, 0x1A, 1, 0, 0, 0, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF, 0xFF,
        ],
    );
    // IDB: Ethernet, snaplen 0 (unlimited), if_tsresol 2^-20 s, if_tsoffset 1_000_000_000 s
    let mut idb = vec![1, 0, 0, 0, 0, 0, 0, 0];
    idb.extend_from_slice(&[9, 0, 1, 0, 0x80 | 20, 0, 0, 0]);
    idb.extend_from_slice(&[14, 0, 8, 0]);
    idb.extend_from_slice(&1_000_000_000i64.to_le_bytes());
    idb.extend_from_slice(&[0, 0, 0, 0]);
    f.extend(block(1, &idb));
    // EPB at 3.5 s in 2^-20 s units
    let units: u64 = 3 * (1 << 20) + (1 << 19);
    let mut epb = 0u32.to_le_bytes().to_vec();
    epb.extend_from_slice(&((units >> 32) as u32).to_le_bytes());
    epb.extend_from_slice(&(units as u32).to_le_bytes());
    epb.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    epb.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    epb.extend_from_slice(&frame);
    f.extend(block(6, &epb));
    // interface statistics block: not a packet
    f.extend(block(5, &[0; 12]));
    // simple packet block: no timestamp, counted
    let mut spb = (frame.len() as u32).to_le_bytes().to_vec();
    spb.extend_from_slice(&frame);
    f.extend(block(3, &spb));
    // obsolete packet block (type 2): interface u16, drops u16, ts high, ts low, caplen, len
    let units: u64 = 4 << 20;
    let mut pb = vec![0, 0, 0, 0];
    pb.extend_from_slice(&((units >> 32) as u32).to_le_bytes());
    pb.extend_from_slice(&(units as u32).to_le_bytes());
    pb.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    pb.extend_from_slice(&(frame.len() as u32).to_le_bytes());
    pb.extend_from_slice(&frame);
    f.extend(block(2, &pb));

    let capture = Capture::new(&f).unwrap();
    let mut it = capture.udp_datagrams(PortFilter::Any);
    let got: Vec<_> = it.by_ref().map(|d| d.unwrap()).collect();
    let times: Vec<_> = got
        .iter()
        .map(|d| (d.timestamp_ns, d.record_index))
        .collect();
    assert_eq!(
        times,
        [
            (1_000_000_003_500_000_000, 0),
            (1_000_000_004_000_000_000, 2)
        ]
    );
    let s = it.stats();
    assert_eq!(
        (
            s.capture.untimed_packets,
            s.capture.other_blocks,
            s.capture.sections
        ),
        (1, 1, 1)
    );
    // independent parser agrees on the block sequence
    let oracle = pcap_parser::PcapNGCapture::from_file(&f).unwrap();
    assert_eq!(oracle.sections[0].blocks.len(), 6);
}

#[test]
fn ipv4_length_mismatch_is_read_to_the_frame_end_only_if_udp_fits() {
    let p = payload(512, 1);
    let good = udp_ipv4_ethernet_frame(sensor(), host(POSITION_PORT), None, &p).unwrap();
    let with_total = |frame: &[u8], total: u16, udp_len: Option<u16>| {
        let mut f = frame.to_vec();
        f[16..18].copy_from_slice(&total.to_be_bytes());
        f[24..26].copy_from_slice(&[0, 0]);
        let c = ipv4_header_checksum(&f[14..34]);
        f[24..26].copy_from_slice(&c.to_be_bytes());
        if let Some(l) = udp_len {
            f[38..40].copy_from_slice(&l.to_be_bytes());
        }
        f
    };
    let veloview = with_total(&good, 1234, None);
    let udp_too_long = with_total(&good, 1234, Some(900));
    let bytes = capture_of(LinkType::ETHERNET, &[veloview, udp_too_long]);
    let (d, s) = datagrams(&bytes, PortFilter::Any);
    assert_eq!(d, vec![(T0, POSITION_PORT, p)]);
    assert_eq!((s.ip.length_mismatches, s.bad_udp_headers), (2, 1));
}
