//! Points per second through one LASzip chunk compressor on one thread:
//! `laszip_encode::ChunkEncoder` against the `laz` crate's `par_compress`
//! (on a one-thread rayon pool) on the same 1 M packed point format 6
//! records of a VLP-16-like sweep with the pipeline's 10 extra bytes, in
//! chunks of 50 000 points. Both outputs are checked equal before timing.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench laz_encode`
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use laszip_encode::ChunkEncoder;
use laz::{LazItemRecordBuilder, LazVlr};
use lidar_georef_benches::{pack, sweep_options, vlp16_sweep};

const POINTS: usize = 1_000_000;

fn encode(c: &mut Criterion) {
    let options = sweep_options();
    let mut records = Vec::new();
    for slab in vlp16_sweep(POINTS, 256 * 384) {
        records.extend_from_slice(pack(&options, &slab).bytes());
    }
    let extra: usize = options.extra.iter().map(|d| d.kind.size()).sum();
    let record_len = 30 + extra;
    let items = LazItemRecordBuilder::default_for_point_format_id(6, extra as u16).expect("items");
    let vlr = LazVlr::from_laz_items(items);
    let chunk_bytes = vlr.chunk_size() as usize * record_len;
    let one_thread = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .expect("pool");

    let mut encoder = ChunkEncoder::new(extra);
    let mut ours = Vec::with_capacity(records.len() / 3);
    let mut ours_encode = |out: &mut Vec<u8>| {
        out.clear();
        for chunk in records.chunks(chunk_bytes) {
            encoder.encode_chunk(chunk, out).expect("encode");
        }
    };
    let mut theirs = Vec::with_capacity(records.len() / 3);
    let laz_encode = |out: &mut Vec<u8>| {
        out.clear();
        one_thread
            .install(|| laz::laszip::parallel::par_compress(out, &records, &vlr))
            .expect("par_compress");
    };
    ours_encode(&mut ours);
    laz_encode(&mut theirs);
    assert!(ours == theirs, "the two compressors disagree");
    println!(
        "{} records of {record_len} bytes -> {} bytes ({:.2} bytes/point)",
        POINTS,
        ours.len(),
        ours.len() as f64 / POINTS as f64
    );

    let mut group = c.benchmark_group("laz_encode");
    group.throughput(Throughput::Elements(POINTS as u64));
    group.sample_size(10);
    group.bench_function("laszip_encode/1_thread", |b| {
        b.iter(|| {
            ours_encode(&mut ours);
            black_box(ours.len())
        })
    });
    group.bench_function("laz_par_compress/1_thread", |b| {
        b.iter(|| {
            laz_encode(&mut theirs);
            black_box(theirs.len())
        })
    });
    group.finish();
}

criterion_group!(benches, encode);
criterion_main!(benches);
