//! Framing + decoding throughput of the MIP and SBP parsers on real logs.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench parse_mip_sbp`
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use sensors::mip::{MipFramer, MipRecords};
use sensors::sbp::{SbpFramer, SbpNavMessage, SbpRecords};

const MIP_LOG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/fixtures/sensors/mip_modern_device.bin"
);
const SBP_LOG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/fixtures/sensors/sbp_piksi_multi_1.1.26.sbp"
);

fn mip(c: &mut Criterion) {
    let data = std::fs::read(MIP_LOG).expect("fixture MIP log");
    let packets = MipFramer::new(&data).count() as u64;
    let mut g = c.benchmark_group("mip");
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_function("frame_bytes", |b| {
        b.iter(|| MipFramer::new(black_box(&data)).count())
    });
    g.bench_function("frame_and_decode_bytes", |b| {
        b.iter(|| {
            let mut records = MipRecords::new();
            let mut n = 0usize;
            for p in MipFramer::new(black_box(&data)) {
                let r = records.decode_packet(&p, None);
                n += usize::from(r.attitude.is_some()) + usize::from(r.position.is_some());
            }
            n
        })
    });
    g.throughput(Throughput::Elements(packets));
    g.bench_function("frame_and_decode_packets", |b| {
        b.iter(|| {
            let mut records = MipRecords::new();
            MipFramer::new(black_box(&data))
                .map(|p| records.decode_packet(&p, None).attitude.is_some())
                .filter(|x| *x)
                .count()
        })
    });
    g.finish();
}

fn sbp(c: &mut Criterion) {
    let data = std::fs::read(SBP_LOG).expect("fixture SBP log");
    let frames = SbpFramer::new(&data).count() as u64;
    let decode = |data: &[u8]| {
        let mut records = SbpRecords::new();
        let mut fixes = 0usize;
        for f in SbpFramer::new(data) {
            if let Ok(Some(m)) = SbpNavMessage::decode(&f) {
                records.push(&m, None, &mut |_| fixes += 1);
            }
        }
        records.finish(&mut |_| fixes += 1);
        fixes
    };
    let mut g = c.benchmark_group("sbp");
    g.throughput(Throughput::Bytes(data.len() as u64));
    g.bench_function("frame_bytes", |b| {
        b.iter(|| SbpFramer::new(black_box(&data)).count())
    });
    g.bench_function("frame_and_decode_bytes", |b| {
        b.iter(|| decode(black_box(&data)))
    });
    g.throughput(Throughput::Elements(frames));
    g.bench_function("frame_and_decode_frames", |b| {
        b.iter(|| decode(black_box(&data)))
    });
    g.finish();
}

criterion_group!(benches, mip, sbp);
criterion_main!(benches);
