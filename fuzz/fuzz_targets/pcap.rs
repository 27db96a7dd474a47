#![no_main]
//! Arbitrary bytes through the pcap/pcapng capture layer: frames, IP packets
//! (with fragment reassembly) and UDP datagrams, all drained.
//!
//! The first byte picks a mode so that the fuzzer also reaches the record,
//! link and IP parsers behind a valid file header: 0 mod 4 = the bytes as
//! they are, 1 = behind a classic pcap header (link type from the second
//! byte), 2 = behind a pcapng section header and interface description,
//! 3 = behind a big-endian ns pcap header.
use libfuzzer_sys::fuzz_target;
use sensors::pcap::{
    ByteOrder, Capture, LinkType, PcapWriter, PcapngWriter, PortFilter, TimestampResolution,
};

const LINKS: [LinkType; 10] = [
    LinkType::ETHERNET,
    LinkType::NULL,
    LinkType::LOOP,
    LinkType::RAW,
    LinkType::IPV4,
    LinkType::IPV6,
    LinkType::LINUX_SLL,
    LinkType::LINUX_SLL2,
    LinkType::RAW_LEGACY_12,
    LinkType(147),
];

fn drain(bytes: &[u8]) {
    let Ok(capture) = Capture::new(bytes) else {
        return;
    };
    let _ = capture.format();
    for frame in capture.frames().flatten() {
        let _ = frame.is_truncated();
    }
    let mut packets = capture.ip_packets();
    for p in &mut packets {
        if let Ok(p) = p {
            std::hint::black_box(p.payload.len());
        }
    }
    let _ = packets.stats();
    for filter in [PortFilter::Any, PortFilter::destination([2368, 8308])] {
        let mut udp = capture.udp_datagrams(filter);
        for d in &mut udp {
            if let Ok(d) = d {
                std::hint::black_box((d.payload.len(), d.dst.port()));
            }
        }
        let stats = udp.stats();
        std::hint::black_box(stats.bad_headers());
    }
}

fuzz_target!(|data: &[u8]| {
    let Some((&mode, rest)) = data.split_first() else {
        return;
    };
    let link = LINKS[usize::from(rest.first().copied().unwrap_or(0)) % LINKS.len()];
    let mut bytes = match mode % 4 {
        1 => PcapWriter::new(Vec::new(), TimestampResolution::Microsecond, link)
            .map(|w| w.into_inner()),
        2 => PcapngWriter::new(Vec::new())
            .and_then(|mut w| w.add_interface(link, 65_535, 9).map(|_| w))
            .map(|w| w.into_inner()),
        3 => PcapWriter::with_options(
            Vec::new(),
            TimestampResolution::Nanosecond,
            link,
            ByteOrder::Big,
            65_535,
        )
        .map(|w| w.into_inner()),
        _ => Ok(Vec::new()),
    }
    .unwrap_or_default();
    bytes.extend_from_slice(if mode % 4 == 0 { data } else { rest });
    drain(&bytes);
});
