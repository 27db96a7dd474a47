//! The whole `convert` pipeline, points per second: a simulated drive (the
//! figure-eight of tests/fixtures/scenes, VLP-16 at 600 rpm, IMU 100 Hz,
//! GNSS 10 Hz) read from its MCAP session and georeferenced to LAS and to
//! LAZ, SLERP per point, on every core (issue 4's targets: ≥ 20 Mpts/s to
//! LAS, ≥ 8 Mpts/s to LAZ on 2 cores). Two lengths of drive: 10 s, where
//! the fixed costs of a run (the scan pass, opening the output, the first
//! and last LAZ chunks compressed while the other core idles) weigh, and
//! 60 s, nearer the steady rate a long capture sees. Output goes to
//! /dev/shm when there is one, so the disk does not set the pace.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench convert`
use std::path::PathBuf;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::capture_scan::scan_capture;
use georef::convert::{ConvertJob, LidarInput, VelodyneConvertOptions};
use georef::rig::Rig;

const SCENE: &str = include_str!("../../tests/fixtures/scenes/rover_figure8.toml");
/// Drive lengths, seconds.
const DURATIONS_S: [f64; 2] = [10.0, 60.0];

fn output_dir() -> tempfile::TempDir {
    let shm = std::path::Path::new("/dev/shm");
    if shm.is_dir() {
        tempfile::tempdir_in(shm).expect("a directory in /dev/shm")
    } else {
        tempfile::tempdir().expect("a temporary directory")
    }
}

fn bench_convert(c: &mut Criterion) {
    let mut group = c.benchmark_group("convert");
    group.sample_size(10);
    for duration_s in DURATIONS_S {
        bench_drive(&mut group, duration_s);
    }
    group.finish();
}

/// Simulates a drive of `duration_s` and times converting it to LAS and LAZ.
fn bench_drive(
    group: &mut criterion::BenchmarkGroup<'_, criterion::measurement::WallTime>,
    duration_s: f64,
) {
    let work = tempfile::tempdir().expect("a temporary directory");
    let mut scene = simulate::Scene::from_toml_str(SCENE).expect("the scene parses");
    scene.duration_s = duration_s;
    simulate::Simulation::new(scene)
        .expect("a valid scene")
        .run(work.path())
        .expect("the simulation runs");
    let session = std::fs::read(work.path().join("session.mcap")).expect("session.mcap");
    let rig = Rig::load(work.path().join("rig.toml")).expect("rig.toml");
    let navigation = georef::navigation::read_session(&session).expect("navigation");
    let options = VelodyneConvertOptions::default();
    let scan = scan_capture(&session, options.input).expect("scan");
    let out = output_dir();
    // Points per run, from a first run.
    let probe: PathBuf = out.path().join("probe.las");
    let lidar = LidarInput::Velodyne {
        bytes: &session,
        scan: &scan,
        options: options.clone(),
    };
    let points = ConvertJob::new(lidar, &navigation, &rig, &probe)
        .run()
        .expect("convert")
        .cloud
        .points;
    std::fs::remove_file(&probe).expect("the probe output");
    group.throughput(Throughput::Elements(points));
    for ext in ["las", "laz"] {
        let path = out.path().join(format!("bench.{ext}"));
        group.bench_function(format!("figure_eight_{duration_s:.0}s_to_{ext}"), |b| {
            b.iter(|| {
                // The scan and the navigation are part of a real run too:
                // read at the same time, as `lidar-georef convert` does.
                let (scan, navigation) = std::thread::scope(|s| {
                    let navigation =
                        s.spawn(|| georef::navigation::read_session(&session).expect("navigation"));
                    let scan = scan_capture(&session, options.input).expect("scan");
                    (scan, navigation.join().expect("the navigation thread"))
                });
                let lidar = LidarInput::Velodyne {
                    bytes: &session,
                    scan: &scan,
                    options: options.clone(),
                };
                ConvertJob::new(lidar, &navigation, &rig, &path)
                    .run()
                    .expect("convert")
            })
        });
    }
}

criterion_group!(benches, bench_convert);
criterion_main!(benches);
