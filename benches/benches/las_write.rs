//! Points per second through `georef::las_output::CloudWriter`, end to end:
//! validation, scaling, packing, header statistics, (LAZ: compression) and
//! the file itself, 1 M points per iteration in pipeline-sized slabs (256
//! VLP-16 packets = 98 304 points), with the pipeline's extra bytes `ring`,
//! `azimuth`, `range`. `packed/*` is the writer thread's part alone in the
//! pipeline: slabs already packed by a `RecordPacker` (as the parallel
//! stages do), merged and written by `CloudWriter::write_packed`.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench las_write`
use std::hint::black_box;
use std::path::Path;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::las_output::{CloudOptions, CloudPoints, CloudWriter, PackedSlab, RecordPacker};

const POINTS: usize = 1_000_000;
const SLAB: usize = 256 * 384;

/// A VLP-16-like sweep: 16 rings, the rotor turning at 10 Hz, ranges of
/// 5–40 m on a slowly varying scene with a little noise, 2.304 µs between
/// firings, GPS time near 1.4e9 s, in slabs of [`SLAB`] points.
fn sweep() -> Vec<CloudPoints> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut slabs = Vec::new();
    let mut slab = CloudPoints::default();
    for i in 0..POINTS {
        let ring = (i % 16) as u16;
        let t = 1.4e9 + i as f64 * 2.304e-6;
        let azimuth = ((i / 16) as f64 * 0.2) % 360.0;
        let elevation = (-15.0 + 2.0 * f64::from(ring)).to_radians();
        let range = 5.0 + 35.0 * (0.5 + 0.5 * (azimuth.to_radians() * 3.0).sin()) + 0.01 * noise();
        let (sa, ca) = azimuth.to_radians().sin_cos();
        let xy = range * elevation.cos();
        slab.x.push(500_000.0 + xy * ca + i as f64 * 1e-5);
        slab.y.push(5_500_000.0 - xy * sa);
        slab.z.push(250.0 + range * elevation.sin());
        slab.time_s.push(t);
        slab.intensity.push(((range * 7.0) as u16 % 256) << 8);
        slab.return_number.push(1 + (i % 2) as u8);
        slab.number_of_returns.push(2);
        slab.classification.push(0);
        slab.scan_angle_deg.push(if azimuth > 180.0 {
            azimuth - 360.0
        } else {
            azimuth
        } as f32);
        slab.user_data.push(ring as u8);
        slab.point_source_id.push(1);
        slab.extra.extend_from_slice(&ring.to_le_bytes());
        slab.extra
            .extend_from_slice(&(azimuth as f32).to_le_bytes());
        slab.extra.extend_from_slice(&(range as f32).to_le_bytes());
        if slab.len() == SLAB {
            slabs.push(std::mem::take(&mut slab));
        }
    }
    if !slab.is_empty() {
        slabs.push(slab);
    }
    slabs
}

fn write_cloud(c: &mut Criterion) {
    let slabs = sweep();
    // The writer's own cost (tmpfs: no disk under it, when the machine has
    // one) and the cost with the file on the temporary directory's disk.
    let shm = Path::new("/dev/shm");
    let memory = shm
        .is_dir()
        .then(|| tempfile::tempdir_in(shm).expect("tmpfs directory"));
    let disk = tempfile::tempdir().expect("temporary directory");
    let options = CloudOptions {
        offset: [500_000.0, 5_500_000.0, 250.0],
        wkt: Some("LOCAL_CS[\"bench\"]".into()),
        ..CloudOptions::default()
    };
    let mut group = c.benchmark_group("las_write");
    group.throughput(Throughput::Elements(POINTS as u64));
    group.sample_size(10);
    let places = [
        ("tmpfs", memory.as_ref().map(|d| d.path())),
        ("disk", Some(disk.path())),
    ];
    for (place, dir) in places {
        let Some(dir) = dir else { continue };
        for name in ["cloud.las", "cloud.laz"] {
            let path = dir.join(name);
            group.bench_function(format!("{place}/{name}"), |b| {
                b.iter(|| {
                    let mut writer = CloudWriter::create(&path, options.clone()).expect("create");
                    for slab in &slabs {
                        writer.write(black_box(slab)).expect("write");
                    }
                    black_box(writer.finish().expect("finish"))
                })
            });
        }
    }
    let packed: Vec<PackedSlab> = slabs.iter().map(|s| pack(&options, s)).collect();
    if let Some(dir) = memory.as_ref().map(|d| d.path()) {
        for name in ["cloud.las", "cloud.laz"] {
            let path = dir.join(name);
            group.bench_function(format!("packed/tmpfs/{name}"), |b| {
                b.iter(|| {
                    let mut writer = CloudWriter::create(&path, options.clone()).expect("create");
                    for slab in &packed {
                        writer.write_packed(black_box(slab)).expect("write");
                    }
                    black_box(writer.finish().expect("finish"))
                })
            });
        }
    }
    group.finish();
}

/// Packs a column slab point by point, as the pipeline's stages do.
fn pack(options: &CloudOptions, points: &CloudPoints) -> PackedSlab {
    let packer = RecordPacker::new(options);
    let el = packer.extra_len();
    let mut slab = packer.slab(points.len());
    for i in 0..points.len() {
        let fields = georef::las_output::PointFields {
            time_s: points.time_s[i],
            intensity: points.intensity[i],
            return_number: points.return_number[i],
            number_of_returns: points.number_of_returns[i],
            classification: points.classification[i],
            scan_angle_deg: points.scan_angle_deg[i],
            user_data: points.user_data[i],
            point_source_id: points.point_source_id[i],
        };
        let xyz = [points.x[i], points.y[i], points.z[i]];
        packer.push(&mut slab, xyz, &fields, &points.extra[i * el..(i + 1) * el]);
    }
    slab
}

criterion_group!(benches, write_cloud);
criterion_main!(benches);
