//! Points per second through `las_io::writer::CloudWriter`, end to end:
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
use las_io::packer::PackedSlab;
use las_io::writer::CloudWriter;
use lidar_georef_benches::{pack, sweep_options, vlp16_sweep};

const POINTS: usize = 1_000_000;
const SLAB: usize = 256 * 384;

fn write_cloud(c: &mut Criterion) {
    let slabs = vlp16_sweep(POINTS, SLAB);
    // The writer's own cost (tmpfs: no disk under it, when the machine has
    // one) and the cost with the file on the temporary directory's disk.
    let shm = Path::new("/dev/shm");
    let memory = shm
        .is_dir()
        .then(|| tempfile::tempdir_in(shm).expect("tmpfs directory"));
    let disk = tempfile::tempdir().expect("temporary directory");
    let options = sweep_options();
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

criterion_group!(benches, write_cloud);
criterion_main!(benches);
