//! `convert` with an Ibeo LUX 4, points per second: the simulated street
//! drive (tests/fixtures/scenes/lux_street.toml, LUX at 12.5 Hz in the
//! bumper, VLP-16 disabled), lengthened to 20 s, read from its `.idc` file
//! and from its MCAP session and georeferenced to LAS through the shared
//! chain (georef::ibeo_convert). Output goes to /dev/shm when there is one.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench convert_ibeo`
use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::convert::{ConvertJob, LidarInput};
use georef::ibeo_convert::IbeoConvertOptions;
use georef::ibeo_input::IbeoContainer;
use georef::rig::Rig;

const SCENE: &str = include_str!("../../tests/fixtures/scenes/lux_street.toml");
const DURATION_S: f64 = 20.0;

fn bench_convert_ibeo(c: &mut Criterion) {
    let work = tempfile::tempdir().expect("a temporary directory");
    let mut scene = simulate::Scene::from_toml_str(SCENE).expect("the scene parses");
    scene.duration_s = DURATION_S;
    scene.lidar.enabled = false;
    simulate::Simulation::new(scene)
        .expect("a valid scene")
        .run(work.path())
        .expect("the simulation runs");
    let rig = Rig::load(work.path().join("rig_lux.toml")).expect("rig_lux.toml");
    let session = std::fs::read(work.path().join("session.mcap")).expect("session.mcap");
    let idc = std::fs::read(work.path().join("lidar.idc")).expect("lidar.idc");
    let navigation = georef::navigation::read_session(&session).expect("navigation");
    let out = if std::path::Path::new("/dev/shm").is_dir() {
        tempfile::tempdir_in("/dev/shm").expect("a directory in /dev/shm")
    } else {
        tempfile::tempdir().expect("a temporary directory")
    };
    let path = out.path().join("lux.las");
    let options = IbeoConvertOptions::default();
    let run = |bytes: &[u8], container| {
        let lidar = LidarInput::Ibeo {
            bytes,
            container,
            options,
        };
        ConvertJob::new(lidar, &navigation, &rig, &path)
            .run()
            .expect("convert")
    };
    let points = run(&idc, IbeoContainer::Idc).cloud.points;
    let mut group = c.benchmark_group("convert_ibeo");
    group.sample_size(10);
    group.throughput(Throughput::Elements(points));
    for (name, bytes, container) in [
        ("idc", &idc, IbeoContainer::Idc),
        ("mcap", &session, IbeoContainer::Mcap),
    ] {
        group.bench_function(format!("lux_street_{DURATION_S:.0}s_{name}_to_las"), |b| {
            b.iter(|| run(bytes, container))
        });
    }
    group.finish();
}

criterion_group!(benches, bench_convert_ibeo);
criterion_main!(benches);
