//! The written files: determinism, layouts, and the truth files read back.

use std::collections::BTreeMap;
use std::path::Path;

use georef::geodesy::{Geodetic, LocalTangentPlane};
use georef::rig::Rig;
use sensors::mcap::{SessionReader, SessionStream};
use sensors::sbet::SbetView;
use simulate::{Scene, Simulation, TruthFile};

fn fixture(name: &str) -> String {
    let path = format!(
        "{}/../../tests/fixtures/scenes/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// The rover with every kind of noise, jitter and clock error switched on.
fn noisy_rover(seed: u64) -> Scene {
    let text = fixture("rover_figure8.toml").replace("duration_s = 2.0", "duration_s = 0.5")
        + r#"
[clocks.lidar]
latency_s = 0.0004
jitter_mean_s = 0.0002
[clocks.gnss]
offset_s = 0.001
skew_ppm = 20.0
latency_s = 0.02
jitter_mean_s = 0.005
[clocks.host]
offset_s = 0.3
skew_ppm = -15.0
[measured]
antenna_lever_arm_m = [-0.25, 0.0, 1.65]
heading_offset_deg = 0.0
"#;
    let text = text
        .replace("rpm = 600.0", "rpm = 600.0\nrange_noise_m = 0.03\nangle_noise_deg = 0.01")
        .replace(
            "rate_hz = 100.0",
            "rate_hz = 100.0\nroll_pitch_noise_deg = 0.25\nheading_noise_deg = 0.8\nheading_bias_deg = 1.5",
        )
        .replace("[gnss]\nrate_hz = 10.0", "[gnss]\nrate_hz = 10.0\nhorizontal_noise_m = 0.02\nvertical_noise_m = 0.03");
    let mut scene = Scene::from_toml_str(&text).unwrap();
    scene.seed = seed;
    scene
}

fn read_dir(dir: &Path) -> BTreeMap<String, Vec<u8>> {
    std::fs::read_dir(dir)
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                e.file_name().to_string_lossy().into_owned(),
                std::fs::read(e.path()).unwrap(),
            )
        })
        .collect()
}

#[test]
fn without_truth_points_every_other_file_is_the_same() {
    let (kept, dropped) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let with = Simulation::new(noisy_rover(7))
        .unwrap()
        .run(kept.path())
        .unwrap();
    let without = Simulation::new(noisy_rover(7))
        .unwrap()
        .without_truth_points()
        .run(dropped.path())
        .unwrap();
    let (a, b) = (read_dir(kept.path()), read_dir(dropped.path()));
    assert_eq!(a.keys().collect::<Vec<_>>(), b.keys().collect::<Vec<_>>());
    for (name, bytes) in &a {
        match name.as_str() {
            "truth_points.bin" => {
                assert!(bytes.len() > 1000 * 39, "the kept truth has points");
                assert!(b[name].is_empty(), "no truth point is written");
            }
            "truth.toml" => {
                let counted = |text: &[u8]| {
                    toml::from_str::<TruthFile>(std::str::from_utf8(text).unwrap())
                        .unwrap()
                        .truth_points
                        .count
                };
                assert_eq!(counted(bytes), with.lidar_returns);
                assert_eq!(counted(&b[name]), 0);
            }
            _ => assert!(bytes == &b[name], "{name} differs without truth points"),
        }
    }
    // The returns are still counted.
    assert_eq!(with.lidar_returns, without.lidar_returns);
    assert!(with.lidar_returns > 1000);
}

#[test]
fn same_seed_same_bytes_other_seed_other_noise() {
    let (a, b, c) = (
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
        tempfile::tempdir().unwrap(),
    );
    Simulation::new(noisy_rover(5))
        .unwrap()
        .run(a.path())
        .unwrap();
    Simulation::new(noisy_rover(5))
        .unwrap()
        .run(b.path())
        .unwrap();
    Simulation::new(noisy_rover(6))
        .unwrap()
        .run(c.path())
        .unwrap();
    let (fa, fb, fc) = (read_dir(a.path()), read_dir(b.path()), read_dir(c.path()));
    let names: Vec<&str> = fa.keys().map(String::as_str).collect();
    assert_eq!(
        names,
        [
            "gnss.sbp",
            "imu.mip",
            "lidar.pcap",
            "rig.toml",
            "scene.toml",
            "session.mcap",
            "truth.sbet",
            "truth.toml",
            "truth_points.bin"
        ]
    );
    for (name, bytes) in &fa {
        assert!(
            bytes == &fb[name],
            "{name} differs between two runs with the same seed"
        );
    }
    for name in ["lidar.pcap", "imu.mip", "gnss.sbp", "session.mcap"] {
        assert!(fa[name] != fc[name], "{name}: the seed changes the noise");
    }
    // The truth does not depend on the noise draws' seed apart from the
    // angle noise (beam directions): the trajectory is identical.
    assert_eq!(fa["truth.sbet"], fc["truth.sbet"]);
}

#[test]
fn truth_and_rig_files_read_back() {
    let scene = noisy_rover(5);
    let sim = Simulation::new(scene.clone()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let summary = sim.run(dir.path()).unwrap();

    // rig.toml: the measured rig; truth.toml: the true one.
    let rig = Rig::load(dir.path().join("rig.toml")).unwrap();
    assert_eq!(rig.gnss.antenna_lever_arm_m, [-0.25, 0.0, 1.65]);
    assert_eq!(rig.imu.heading_offset_deg, 0.0);
    assert_eq!(rig.lidar.lever_arm_m, [0.3, 0.0, 1.5]);
    let truth: TruthFile =
        toml::from_str(&std::fs::read_to_string(dir.path().join("truth.toml")).unwrap()).unwrap();
    assert_eq!(truth.rig.gnss.antenna_lever_arm_m, [-0.2, 0.0, 1.7]);
    assert_eq!(truth.rig.imu.heading_offset_deg, -1.5);
    assert_eq!(truth.imu_heading_bias_deg, 1.5);
    assert_eq!(truth.seed, 5);
    assert_eq!(truth.clocks.gnss.skew_ppm, 20.0);
    assert_eq!(truth.truth_points.count, summary.lidar_returns);
    assert_eq!(truth.surfaces.len(), sim.world().surfaces().len());
    // 12:00:00 GPS on a Wednesday is 11:59:42 UTC: the hour began at 11:00 UTC.
    assert_eq!(truth.utc_hour_start_unix_s % 3600.0, 0.0);
    let unix_start = truth.start_gps_s + sensors::time::GPS_EPOCH_UNIX_S as f64 - 18.0;
    assert_eq!(unix_start - truth.utc_hour_start_unix_s, 3582.0);

    // The scene copy reproduces the scene.
    let copy =
        Scene::from_toml_str(&std::fs::read_to_string(dir.path().join("scene.toml")).unwrap())
            .unwrap();
    assert_eq!(copy, scene);

    // truth.sbet: the VRP at 200 Hz, in the start's GPS week.
    let sbet = std::fs::read(dir.path().join("truth.sbet")).unwrap();
    let view = SbetView::new(&sbet);
    assert_eq!(view.len() as u64, summary.sbet_records);
    assert_eq!(view.len(), 101);
    let origin = LocalTangentPlane::new(Geodetic::from_llh(scene.origin.llh));
    for (k, r) in view.records().enumerate() {
        let tau = k as f64 / 200.0;
        assert_eq!(r.time(truth.sbet.gps_week).seconds, sim.start_gps_s() + tau);
        let pose = sim.true_pose(tau);
        let p = origin.geodetic_to_enu(&Geodetic::new(
            r.lat_rad.to_degrees(),
            r.lon_rad.to_degrees(),
            r.altitude_m,
        ));
        assert!((p - pose.position).norm() < 1e-6, "record {k}");
        let att = r.attitude(truth.sbet.gps_week);
        assert!(att.orientation.angle_to(&pose.orientation) < 1e-9);
        let v = r.velocity_ned_m_s();
        let v_enu = nalgebra::Vector3::new(v.y, v.x, -v.z);
        // The SBET's local level frame is at the vehicle, not the origin:
        // 1e-7 rad of meridian convergence 30 m away.
        assert!(
            (v_enu - pose.velocity).norm() < 1e-5,
            "record {k}: {v_enu:?} vs {:?}",
            pose.velocity
        );
    }

    // session.mcap: every message of every stream, in log-time order, with the rig.
    let mcap = std::fs::read(dir.path().join("session.mcap")).unwrap();
    let mut reader = SessionReader::new(&mcap).unwrap();
    let mut counts: BTreeMap<String, u64> = BTreeMap::new();
    let mut last = 0u64;
    while let Some(m) = reader.next_message() {
        assert!(m.log_time_ns >= last);
        last = m.log_time_ns;
        *counts
            .entry(m.channel.stream.name().to_owned())
            .or_default() += 1;
    }
    assert!(reader.report().complete);
    assert_eq!(
        reader.rig_toml().map(str::to_owned),
        Some(std::fs::read_to_string(dir.path().join("rig.toml")).unwrap())
    );
    assert_eq!(counts["velodyne-data"], summary.lidar_data_packets);
    assert_eq!(counts["velodyne-position"], summary.lidar_position_packets);
    assert_eq!(counts["mip"], summary.imu_packets);
    assert_eq!(counts["sbp"], summary.gnss_frames);
    let _ = SessionStream::Mip;
}

#[test]
fn host_receive_times_are_late_and_in_order() {
    let sim = Simulation::new(noisy_rover(9)).unwrap();
    let logs = sim.generate().unwrap();
    let host_offset = 0.3;
    let unix_start = sim.start_gps_s() + sensors::time::GPS_EPOCH_UNIX_S as f64 - 18.0;
    // Data packets leave one packet period (1.327 ms) after their stamp, then
    // 0.4 ms of latency plus jitter; the host clock is 0.3 s ahead.
    let mut prev = i64::MIN;
    for m in &logs.lidar.data {
        assert!(m.host_receive_ns >= prev);
        prev = m.host_receive_ns;
        let late = m.host_receive_ns as f64 * 1e-9
            - unix_start
            - (m.true_time_gps_s - sim.start_gps_s())
            - host_offset;
        assert!(
            (0.001_327 + 0.0004 - 1e-5..0.02).contains(&late),
            "late by {late}"
        );
    }
    // One position packet: at the start, 11:59:42 UTC, 3582 s past the hour.
    assert_eq!(logs.lidar.position.len(), 1);
    let p = velodyne::PositionPacket::from_bytes(&logs.lidar.position[0].bytes).unwrap();
    assert_eq!(p.timestamp_us(), 3_582_000_000);
    let nmea = String::from_utf8_lossy(p.nmea_sentence()).into_owned();
    assert!(nmea.starts_with("$GPRMC,115942.00,A,"), "{nmea}");
    assert!(nmea.contains(",A*") || nmea.contains(",D*"), "{nmea}");
}

#[test]
fn bad_scenes_are_refused_with_the_key() {
    let good = fixture("short_straight.toml");
    for (from, to, key) in [
        ("duration_s = 1.0", "duration_s = -1.0", "duration_s"),
        ("speed_m_s = 3.0", "speed_m_s = 3.0\nrpm = 600.0", "rpm"),
        (
            "[rig.lidar]",
            "[lidar]\nrpm = 2000.0\n[rig.lidar]",
            "lidar.rpm",
        ),
        ("radius_m = 0.15", "radius_m = 0.0", "cylinders[0]"),
        (
            "height_m = 0.0\n",
            "height_m = 0.0\nheigth_m = 1.0\n",
            "heigth_m",
        ),
    ] {
        let text = good.replacen(from, to, 1);
        assert_ne!(text, good);
        let err = Scene::from_toml_str(&text).unwrap_err().to_string();
        assert!(err.contains(key), "{key}: {err}");
    }
}
