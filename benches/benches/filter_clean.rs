//! Points filtered per second by `clean::classify_file`, the tile-by-tile
//! path with bounded memory: a 10 M point LAS cloud (a street: ground, two
//! walls, with jitter and 0.1 % floating outliers) read, spilled to tiles,
//! statistical outliers (k = 8, 3 σ) answered on each tile's sorted-cell grid in
//! parallel, and voxel decimation (5 cm, first); and the same with the
//! ghost filter alone (the streaming per-ring window).
//!
//! Run: `cargo bench -p lidar-georef-benches --bench filter_clean`
//! (`FILTER_BENCH_POINTS=N` for another size).
use std::hint::black_box;
use std::time::Duration;

use clean::{FilterConfig, GhostConfig, StatisticalConfig, TileOptions, VoxelConfig, VoxelMode};
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use las_io::extra_bytes::{RANGE, RING};
use las_io::packer::CloudPoints;
use las_io::writer::{CloudOptions, CloudWriter};

fn points() -> usize {
    std::env::var("FILTER_BENCH_POINTS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(10_000_000)
}

/// Writes the synthetic street, in slabs, in time order along 16 rings.
fn write_cloud(path: &std::path::Path, n: usize) {
    let options = CloudOptions {
        extra: vec![RING, RANGE],
        ..CloudOptions::default()
    };
    let mut w = CloudWriter::create(path, options).unwrap();
    let mut p = CloudPoints::default();
    let mut state = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..n {
        let (u, v, j) = (next(), next(), next());
        // 400 m of street, 20 m wide: a crowned road surface, and walls
        // near y = ±10 m with some relief (1 cm noise on each).
        let x = u * 400.0;
        let (y, z) = match i % 4 {
            0 => (-10.0 + 0.1 * (x / 7.0).sin() + j * 0.01, v * 8.0),
            1 => (10.0 + 0.1 * (x / 5.0).cos() + j * 0.01, v * 8.0),
            _ => {
                let y = v * 20.0 - 10.0;
                (y, 0.15 * (1.0 - (y / 10.0).powi(2)) + 0.002 * x + j * 0.01)
            }
        };
        let z = if i % 1000 == 7 { z + 3.0 } else { z };
        p.x.push(x);
        p.y.push(y);
        p.z.push(z);
        p.time_s.push(1.4e9 + i as f64 * 3.3e-6);
        p.intensity.push(100 * 256);
        p.return_number.push(1);
        p.number_of_returns.push(1);
        p.classification.push(0);
        p.scan_angle_deg.push(0.0);
        p.user_data.push(0);
        p.point_source_id.push(0);
        p.extra.extend_from_slice(&((i % 16) as u16).to_le_bytes());
        p.extra
            .extend_from_slice(&(10.0f32 + (i % 997) as f32 * 1e-3).to_le_bytes());
        if p.len() == 1 << 18 {
            w.write(&p).unwrap();
            p.clear();
        }
    }
    if !p.is_empty() {
        w.write(&p).unwrap();
    }
    w.finish().unwrap();
}

fn bench(c: &mut Criterion) {
    let n = points();
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("street.las");
    write_cloud(&path, n);
    let mut group = c.benchmark_group("filter_clean");
    group.sample_size(10);
    group.measurement_time(Duration::from_secs(60));
    group.warm_up_time(Duration::from_secs(1));
    group.throughput(Throughput::Elements(n as u64));
    let tiles = TileOptions::default();
    let sor = FilterConfig {
        statistical: Some(StatisticalConfig { k: 8, n_sigma: 3.0 }),
        voxel: Some(VoxelConfig {
            size_m: 0.05,
            mode: VoxelMode::First,
        }),
        ..FilterConfig::default()
    };
    group.bench_function("sor_k8_voxel_tiled", |b| {
        b.iter(|| {
            let out = clean::classify_file(&path, &sor, &tiles, &|_, _| {}).unwrap();
            black_box(out.summary)
        })
    });
    let ghosts = FilterConfig {
        ghosts: Some(GhostConfig::default()),
        ..FilterConfig::default()
    };
    group.bench_function("ghosts_streaming", |b| {
        b.iter(|| {
            let out = clean::classify_file(&path, &ghosts, &tiles, &|_, _| {}).unwrap();
            black_box(out.summary)
        })
    });
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
