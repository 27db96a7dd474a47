//! Framing throughput on adversarial input: 1 MiB of dense sync patterns
//! for each protocol (every sync byte a candidate whose declared length runs
//! far ahead). Framing is linear, so these run at about the speed of
//! clean logs rather than minutes per MiB.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench framing_adversarial`
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};

const MIB: usize = 1 << 20;

fn dense(period: &[u8]) -> Vec<u8> {
    period.iter().copied().cycle().take(MIB).collect()
}

fn adversarial(c: &mut Criterion) {
    let mut g = c.benchmark_group("framing_adversarial");
    g.sample_size(10);
    g.throughput(Throughput::Bytes(MIB as u64));
    let novatel_long = dense(&[0xAA, 0x44, 0x12]);
    g.bench_function("novatel_aa4412", |b| {
        b.iter(|| sensors::novatel::Framer::new(black_box(&novatel_long)).count())
    });
    let novatel_hl = dense(&[0xAA, 0x44, 0x12, 0x1C]);
    g.bench_function("novatel_aa44121c", |b| {
        b.iter(|| sensors::novatel::Framer::new(black_box(&novatel_hl)).count())
    });
    let novatel_ascii = dense(b"#BESTPOSA,COM1,0,");
    g.bench_function("novatel_ascii", |b| {
        b.iter(|| sensors::novatel::Framer::new(black_box(&novatel_ascii)).count())
    });
    let mip = dense(&[0x75, 0x65, 0x80, 0xFF]);
    g.bench_function("mip_7565", |b| {
        b.iter(|| sensors::mip::MipFramer::new(black_box(&mip)).count())
    });
    let sbp = dense(&[0x55, 0xFF]);
    g.bench_function("sbp_55", |b| {
        b.iter(|| sensors::sbp::SbpFramer::new(black_box(&sbp)).count())
    });
    let nmea = dense(b"$GPGGA,1,");
    g.bench_function("nmea_dollar", |b| {
        b.iter(|| sensors::nmea::Framer::new(black_box(&nmea)).count())
    });
    // Magic words, each header declaring a 1 MiB payload.
    let ibeo = dense(&[0xAF, 0xFE, 0xC0, 0xC2, 0, 0, 0, 0, 0, 0x10, 0, 0]);
    g.bench_function("ibeo_magic", |b| {
        b.iter(|| ibeo::MessageReader::new(black_box(&ibeo)).count())
    });
    g.finish();
}

criterion_group!(benches, adversarial);
criterion_main!(benches);
