//! Ibeo LUX decoding throughput: framing a stream of 0x2202 messages (our
//! encoder: 200 scans of a 4-layer LUX at 0.125°, 110° wide, 3 echoes on a
//! third of the shots) and turning the scans into sensor-frame points.
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use ibeo::encode::MessageChain;
use ibeo::{
    LuxPointBatch, MessageReader, NtpTime, PointConfig, PointFlags, ScanFields, ScanPoint,
    ScannerStatus, scan_points,
};

fn stream() -> (Vec<u8>, u64) {
    let mut out = Vec::new();
    let mut chain = MessageChain::file(0);
    let mut points = Vec::new();
    let mut total = 0u64;
    for k in 0..200u16 {
        points.clear();
        // +1600 … −1920 ticks (+50° … −60°), 4 ticks (0.125°) apart, 2 layers per shot.
        for (n, angle) in (-1920i16..=1600).rev().step_by(4).enumerate() {
            for layer in [(n % 2) as u8 * 2, (n % 2) as u8 * 2 + 1] {
                let echoes = if n % 3 == 0 { 3 } else { 1 };
                for echo in 0..echoes {
                    points.push(ScanPoint {
                        layer,
                        echo,
                        flags: PointFlags(if echo > 0 { PointFlags::TRANSPARENT } else { 0 }),
                        angle_ticks: angle,
                        distance_cm: 500 + (n as u16 % 3000) + 100 * u16::from(echo),
                        echo_width_cm: 120,
                        reserved: 0,
                    });
                }
            }
        }
        total += points.len() as u64;
        let t = NtpTime::new(3_900_000_000, 0).0 + u64::from(k) * 343_597_384; // 80 ms
        let fields = ScanFields {
            scan_number: k,
            status: ScannerStatus(0x030B),
            start_time: NtpTime(t),
            end_time: NtpTime(t + 85_000_000),
            ticks_per_rotation: 11520,
            start_angle: 1600,
            end_angle: -1920,
            ..ScanFields::default()
        };
        chain
            .scan(&mut out, NtpTime(t), &fields, &points)
            .expect("encodes");
    }
    (out, total)
}

fn decode(bytes: &[u8], batch: &mut LuxPointBatch) -> u64 {
    let config = PointConfig::default();
    let mut n = 0;
    for m in MessageReader::new(bytes) {
        let scan = m.scan().expect("clean stream");
        batch.clear();
        n += scan_points(&scan, &config, batch).points;
    }
    n
}

fn decode_ibeo(c: &mut Criterion) {
    let (bytes, points) = stream();
    let mut batch = LuxPointBatch::default();
    assert_eq!(decode(&bytes, &mut batch), points);
    let mut group = c.benchmark_group("decode_ibeo_points");
    group.throughput(Throughput::Elements(points));
    group.bench_function("lux4_200_scans", |b| {
        b.iter(|| decode(black_box(&bytes), &mut batch))
    });
    group.finish();
    let mut group = c.benchmark_group("decode_ibeo_bytes");
    group.throughput(Throughput::Bytes(bytes.len() as u64));
    group.bench_function("lux4_200_scans", |b| {
        b.iter(|| decode(black_box(&bytes), &mut batch))
    });
    group.finish();
}

criterion_group!(benches, decode_ibeo);
criterion_main!(benches);
