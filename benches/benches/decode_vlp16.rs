//! Velodyne decoding and LAS writing throughput on real captures, in points
//! per second (Throughput::Elements = points).
//!
//! - `decode/*`: decode-only, payloads preloaded in memory, each packet with
//!   its fit window (`Decoder::decode_in_context`) into a reused
//!   `PointBatch`: one thread, and rayon over chunks of 256 packets (as
//!   `georef::sensor_cloud` does), on vlp16_dual.pcap and hdl32e_gprmc.pcap;
//!   plus the azimuth-fit window sweep 1 / 5 / 9 packets.
//! - `las_write/*`: `las_io::writer::CloudWriter` writing the decoded
//!   points of hdl32e_gprmc.pcap to a temporary LAS and LAZ file.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench decode_vlp16`.
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::velodyne_input::{InputOptions, PayloadKind, for_each_payload};
use las_io::extra_bytes::{AZIMUTH, RANGE, RING};
use las_io::packer::CloudPoints;
use las_io::writer::{CloudOptions, CloudWriter, LasTime};
use rayon::prelude::*;
use velodyne::{DataPacket, Decoder, DecoderConfig, Model, PointBatch};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../tests/fixtures/velodyne/");

/// The data payloads of a capture, in stream order.
fn payloads(file: &str) -> Vec<Vec<u8>> {
    let path = format!("{DATA}{file}");
    let bytes = std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"));
    let mut out = Vec::new();
    for_each_payload(&bytes, InputOptions::default(), |p| {
        if p.kind == PayloadKind::Data {
            out.push(p.bytes.to_vec());
        }
        Ok(())
    })
    .expect("a clean capture");
    out
}

fn decode_all(decoder: &Decoder, views: &[&DataPacket], batch: &mut PointBatch) -> usize {
    batch.clear();
    for i in 0..views.len() {
        decoder
            .decode_in_context(views, i, 0.0, batch)
            .expect("clean packets");
    }
    batch.len()
}

/// Rayon over chunks, one reused batch per chunk slot.
/// Packets per parallel task in this bench: small enough that the short
/// real captures split into many tasks (the pipeline's chunks hold 4 × 256).
const BENCH_TASK_PACKETS: usize = 32;

fn decode_parallel(decoder: &Decoder, views: &[&DataPacket], batches: &mut [PointBatch]) -> usize {
    batches
        .par_iter_mut()
        .enumerate()
        .map(|(t, batch)| {
            batch.clear();
            let end = ((t + 1) * BENCH_TASK_PACKETS).min(views.len());
            for i in t * BENCH_TASK_PACKETS..end {
                decoder
                    .decode_in_context(views, i, 0.0, batch)
                    .expect("clean packets");
            }
            batch.len()
        })
        .sum()
}

/// Sensor-frame points as LAS columns (as `lidar-georef decode` writes them).
fn cloud_points(batch: &PointBatch) -> CloudPoints {
    let n = batch.len();
    let mut out = CloudPoints {
        x: batch.x.iter().map(|&v| f64::from(v)).collect(),
        y: batch.y.iter().map(|&v| f64::from(v)).collect(),
        z: batch.z.iter().map(|&v| f64::from(v)).collect(),
        time_s: batch.time_s.clone(),
        intensity: batch.intensity.iter().map(|&i| u16::from(i) << 8).collect(),
        return_number: batch.return_number.clone(),
        number_of_returns: batch.number_of_returns.clone(),
        classification: vec![0; n],
        scan_angle_deg: batch
            .azimuth_deg
            .iter()
            .map(|&a| if a > 180.0 { a - 360.0 } else { a })
            .collect(),
        user_data: batch.ring.iter().map(|&r| r.min(255) as u8).collect(),
        point_source_id: vec![0; n],
        extra: Vec::with_capacity(n * 10),
    };
    for i in 0..n {
        out.extra.extend_from_slice(&batch.ring[i].to_le_bytes());
        out.extra
            .extend_from_slice(&batch.azimuth_deg[i].to_le_bytes());
        out.extra.extend_from_slice(&batch.range_m[i].to_le_bytes());
    }
    out
}

fn decode(c: &mut Criterion) {
    for (file, model) in [
        ("vlp16_dual.pcap", Model::Vlp16),
        ("hdl32e_gprmc.pcap", Model::Hdl32e),
    ] {
        let packets = payloads(file);
        let views: Vec<&DataPacket> = packets
            .iter()
            .map(|b| DataPacket::from_bytes(b).expect("data packet"))
            .collect();
        let decoder = Decoder::new(model, DecoderConfig::default());
        let mut batch = PointBatch::with_capacity(views.len() * 384);
        let points = decode_all(&decoder, &views, &mut batch) as u64;

        let mut group = c.benchmark_group(format!("decode/{file}"));
        group.throughput(Throughput::Elements(points));
        group.bench_function("single_thread", |b| {
            b.iter(|| decode_all(&decoder, black_box(&views), &mut batch))
        });
        let mut batches: Vec<PointBatch> = (0..views.len().div_ceil(BENCH_TASK_PACKETS))
            .map(|_| PointBatch::with_capacity(BENCH_TASK_PACKETS * 384))
            .collect();
        assert_eq!(
            decode_parallel(&decoder, &views, &mut batches) as u64,
            points
        );
        group.bench_function(
            format!("rayon_{}_threads", rayon::current_num_threads()),
            |b| b.iter(|| decode_parallel(&decoder, black_box(&views), &mut batches)),
        );
        for fit in [1, 5, 9] {
            let decoder = Decoder::new(
                model,
                DecoderConfig {
                    azimuth_fit_packets: fit,
                    ..DecoderConfig::default()
                },
            );
            group.bench_function(format!("single_thread_fit_{fit}_packets"), |b| {
                b.iter(|| decode_all(&decoder, black_box(&views), &mut batch))
            });
        }
        group.finish();
    }
}

fn las_write(c: &mut Criterion) {
    let packets = payloads("hdl32e_gprmc.pcap");
    let views: Vec<&DataPacket> = packets
        .iter()
        .map(|b| DataPacket::from_bytes(b).expect("data packet"))
        .collect();
    let decoder = Decoder::new(Model::Hdl32e, DecoderConfig::default());
    let mut batch = PointBatch::default();
    decode_all(&decoder, &views, &mut batch);
    let cloud = cloud_points(&batch);
    let dir = tempfile::tempdir().expect("temp dir");
    let options = CloudOptions {
        time: LasTime::WeekOrRelative,
        extra: vec![RING, AZIMUTH, RANGE],
        ..CloudOptions::default()
    };
    let mut group = c.benchmark_group("las_write/hdl32e_gprmc");
    group.throughput(Throughput::Elements(cloud.len() as u64));
    group.sample_size(20);
    for ext in ["las", "laz"] {
        let path = dir.path().join(format!("bench.{ext}"));
        group.bench_function(ext, |b| {
            b.iter(|| {
                let mut writer = CloudWriter::create(&path, options.clone()).expect("create");
                writer.write(black_box(&cloud)).expect("write");
                writer.finish().expect("finish").points
            })
        });
    }
    group.finish();
}

criterion_group!(benches, decode, las_write);
criterion_main!(benches);
