//! Throughput of NovAtel and NMEA framing + decoding on the real logs of tests/fixtures
//! (bytes/s and messages/s).
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use std::hint::black_box;

const NOVATEL: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/fixtures/sensors/novatel_bestpos_bestvel_psrdop2.bin"
);
const NMEA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../tests/fixtures/sensors/nmea_gga_rmc_gsv.log"
);

fn novatel(c: &mut Criterion) {
    let bytes = std::fs::read(NOVATEL).expect("fixture NovAtel log");
    let frames = sensors::novatel::Framer::new(&bytes).count() as u64;
    let mut g = c.benchmark_group("novatel");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("frame+decode bytes", |b| {
        b.iter(|| decode_novatel(black_box(&bytes)))
    });
    g.throughput(Throughput::Elements(frames));
    g.bench_function("frame+decode messages", |b| {
        b.iter(|| decode_novatel(black_box(&bytes)))
    });
    g.finish();
}

fn decode_novatel(bytes: &[u8]) -> usize {
    sensors::novatel::Framer::new(bytes)
        .filter(|m| matches!(sensors::novatel::decode(m), Ok(Some(_))))
        .count()
}

fn nmea(c: &mut Criterion) {
    let bytes = std::fs::read(NMEA).expect("fixture NMEA log");
    let frames = sensors::nmea::Framer::new(&bytes).count() as u64;
    let mut g = c.benchmark_group("nmea");
    g.throughput(Throughput::Bytes(bytes.len() as u64));
    g.bench_function("frame+decode bytes", |b| {
        b.iter(|| decode_nmea(black_box(&bytes)))
    });
    g.throughput(Throughput::Elements(frames));
    g.bench_function("frame+decode sentences", |b| {
        b.iter(|| decode_nmea(black_box(&bytes)))
    });
    g.finish();
}

fn decode_nmea(bytes: &[u8]) -> usize {
    sensors::nmea::Framer::new(bytes)
        .filter(|s| matches!(sensors::nmea::decode(s), Ok(Some(_))))
        .count()
}

criterion_group!(benches, novatel, nmea);
criterion_main!(benches);
