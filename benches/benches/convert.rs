//! The whole `convert` pipeline, points per second: a simulated drive (the
//! figure-eight of tests/fixtures/scenes, VLP-16 at 600 rpm, IMU 100 Hz,
//! GNSS 10 Hz) read from its MCAP session and georeferenced to LAS and to
//! LAZ, SLERP per point, on every core (issue 4's targets: ≥ 20 Mpts/s to
//! LAS, ≥ 8 Mpts/s to LAZ on 2 cores). Output goes to /dev/shm when there
//! is one, so the disk does not set the pace.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench convert`
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::capture_scan::scan_capture;
use georef::convert::{ConvertOptions, convert};
use georef::rig::Rig;

const SCENE: &str = include_str!("../../tests/fixtures/scenes/rover_figure8.toml");
const DURATION_S: f64 = 10.0;

fn output_dir() -> tempfile::TempDir {
    let shm = std::path::Path::new("/dev/shm");
    if shm.is_dir() {
        tempfile::tempdir_in(shm).expect("a directory in /dev/shm")
    } else {
        tempfile::tempdir().expect("a temporary directory")
    }
}

fn bench_convert(c: &mut Criterion) {
    let work = tempfile::tempdir().expect("a temporary directory");
    let mut scene = simulate::Scene::from_toml_str(SCENE).expect("the scene parses");
    scene.duration_s = DURATION_S;
    simulate::Simulation::new(scene)
        .expect("a valid scene")
        .run(work.path())
        .expect("the simulation runs");
    let session = std::fs::read(work.path().join("session.mcap")).expect("session.mcap");
    let rig = Rig::load(work.path().join("rig.toml")).expect("rig.toml");
    let navigation = georef::navigation::read_session(&session).expect("navigation");
    let options = ConvertOptions::default();
    let scan = scan_capture(&session, options.input).expect("scan");
    let out = output_dir();
    // Points per run, from a first run.
    let probe: PathBuf = out.path().join("probe.las");
    let points = convert(
        &session,
        &scan,
        &navigation,
        &rig,
        &options,
        &probe,
        None,
        &|_| {},
    )
    .expect("convert")
    .cloud
    .points;
    let mut group = c.benchmark_group("convert");
    group.sample_size(10);
    group.throughput(Throughput::Elements(points));
    for ext in ["las", "laz"] {
        let path = out.path().join(format!("bench.{ext}"));
        group.bench_function(format!("figure_eight_{DURATION_S:.0}s_to_{ext}"), |b| {
            b.iter(|| {
                // The scan and the navigation are part of a real run too.
                let scan = scan_capture(&session, options.input).expect("scan");
                convert(
                    &session,
                    &scan,
                    &navigation,
                    &rig,
                    &options,
                    &path,
                    None,
                    &|_| {},
                )
                .expect("convert")
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench_convert);
criterion_main!(benches);
