//! UDP datagram extraction throughput from a real capture (vlp16_dual.pcap:
//! 603 Velodyne data packets): container records → Ethernet → IPv4 (checksum
//! verified) → UDP, port-filtered, payloads borrowed.
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sensors::pcap::{Capture, PortFilter};

const CAPTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/fixtures/velodyne/vlp16_dual.pcap"
);

/// Sum of payload lengths of the datagrams to port 2368 (so nothing is optimised away).
fn extract(bytes: &[u8]) -> (u64, usize) {
    let capture = Capture::new(bytes).expect("pcap header");
    let mut count = 0u64;
    let mut payload_bytes = 0usize;
    for datagram in capture.udp_datagrams(PortFilter::destination([2368, 8308])) {
        let datagram = datagram.expect("clean capture");
        count += 1;
        payload_bytes += datagram.payload.len();
    }
    (count, payload_bytes)
}

fn pcap_read(c: &mut Criterion) {
    let bytes = std::fs::read(CAPTURE).unwrap_or_else(|e| panic!("{CAPTURE}: {e}"));
    let (datagrams, _) = extract(&bytes);
    assert_eq!(datagrams, 603);

    let mut group = c.benchmark_group("pcap_read_bytes");
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.bench_function("vlp16_dual_udp", |b| b.iter(|| extract(black_box(&bytes))));
    group.finish();

    let mut group = c.benchmark_group("pcap_read_packets");
    group.throughput(Throughput::Elements(datagrams));
    group.bench_function("vlp16_dual_udp", |b| b.iter(|| extract(black_box(&bytes))));
    group.finish();
}

criterion_group!(benches, pcap_read);
criterion_main!(benches);
