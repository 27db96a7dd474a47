//! Simulate → convert → compare with the ground truth: the georeferenced
//! points of a rover driving a figure-eight at 5 m/s (VLP-16 at 600 rpm, IMU
//! at 100 Hz, RTK GNSS at 10 Hz, noise-free) lie where the world is.

use nalgebra::Vector3;
use simulate::{Scene, TruthIndex, TruthPoint};

use crate::support::{fixture, json_stdout, read_cloud, run, temp_dir};

struct Accuracy {
    points: usize,
    rms_to_truth_mm: f64,
    max_to_truth_mm: f64,
    rms_to_surface_mm: f64,
}

fn measure(dir: &std::path::Path, cloud: &std::path::Path, time_tolerance_s: f64) -> Accuracy {
    let truth = TruthIndex::new(
        TruthPoint::read_all(&std::fs::read(dir.join("truth_points.bin")).unwrap()),
        &velodyne::Calibration::builtin(velodyne::Model::Vlp16).rings,
    );
    let find = |ring: u16, t: f64| truth.find(ring, t, time_tolerance_s).map(|c| c.position);
    let world = Scene::load(dir.join("scene.toml"))
        .unwrap()
        .world()
        .unwrap();
    let (_, points) = read_cloud(cloud);
    let (mut sum_truth, mut max_truth, mut sum_surface) = (0.0, 0.0f64, 0.0);
    for p in &points {
        let t_gps = p.gps_time.unwrap() + 1.0e9;
        let ring = u16::from_le_bytes([p.extra_bytes[0], p.extra_bytes[1]]);
        let truth =
            find(ring, t_gps).unwrap_or_else(|| panic!("no true firing at {t_gps} ring {ring}"));
        let q = Vector3::new(p.x, p.y, p.z);
        let e = (q - truth).norm();
        sum_truth += e * e;
        max_truth = max_truth.max(e);
        let s = world.distance_to_nearest(&q);
        sum_surface += s * s;
    }
    let n = points.len() as f64;
    Accuracy {
        points: points.len(),
        rms_to_truth_mm: (sum_truth / n).sqrt() * 1e3,
        max_to_truth_mm: max_truth * 1e3,
        rms_to_surface_mm: (sum_surface / n).sqrt() * 1e3,
    }
}

/// `simulate SCENE -o DIR --json`, checked to succeed.
fn simulate_into(scene: &std::path::Path, dir: &std::path::Path) {
    json_stdout(&run(&[
        "simulate",
        scene.to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
        "--json",
    ]));
}

/// `convert --rig RIG --session SESSION -o OUT --json`.
fn convert_session(
    rig: &std::path::Path,
    session: &std::path::Path,
    out: &std::path::Path,
) -> std::process::Output {
    run(&[
        "convert",
        "--rig",
        rig.to_str().unwrap(),
        "--session",
        session.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ])
}

#[test]
fn noise_free_figure_eight_georeferences_to_the_format_floor() {
    let dir = temp_dir();
    let sim = dir.path();
    let scene = fixture("scenes/rover_figure8.toml");
    simulate_into(&scene, sim);
    let rig = sim.join("rig.toml");
    for (name, inputs) in [
        (
            "files",
            vec![
                "--lidar".to_owned(),
                sim.join("lidar.pcap").display().to_string(),
                "--imu".to_owned(),
                sim.join("imu.mip").display().to_string(),
                "--gnss".to_owned(),
                sim.join("gnss.sbp").display().to_string(),
            ],
        ),
        (
            "session",
            vec![
                "--session".to_owned(),
                sim.join("session.mcap").display().to_string(),
            ],
        ),
    ] {
        let out = sim.join(format!("{name}.las"));
        let mut args: Vec<String> = vec![
            "convert".into(),
            "--rig".into(),
            rig.display().to_string(),
            "-o".into(),
            out.display().to_string(),
        ];
        args.extend(inputs);
        args.push("--json".into());
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let s = json_stdout(&run(&argv));
        // Every return with a pose is kept; the only drops are outside the
        // trajectory (its first and last fix bound it).
        assert_eq!(s["dropped"]["no_pose_gap"], 0);
        assert_eq!(s["dropped"]["no_pose_fix"], 0);
        let a = measure(sim, &out, 2e-6);
        println!(
            "{name}: {} points, RMS to truth {:.3} mm (max {:.3}), RMS to surface {:.3} mm",
            a.points, a.rms_to_truth_mm, a.max_to_truth_mm, a.rms_to_surface_mm
        );
        assert!(a.points > 300_000);
        assert!(
            a.rms_to_truth_mm <= 2.0,
            "{name}: RMS {} mm",
            a.rms_to_truth_mm
        );
        assert!(
            a.rms_to_surface_mm <= 2.0,
            "{name}: RMS {} mm",
            a.rms_to_surface_mm
        );
    }
}

#[test]
fn free_running_clocks_are_recovered_by_host_clock_synchronisation() {
    // LiDAR +0.25 s / +30 ppm, IMU −0.7 s / −20 ppm, GNSS +0.13 s / +10 ppm,
    // each received with its own latency and jitter: only the host receive
    // times of the session tie them together.
    let dir = temp_dir();
    let sim = dir.path();
    let scene = fixture("scenes/rover_figure8_host_clocks.toml");
    simulate_into(&scene, sim);
    let rig = sim.join("rig.toml");
    assert!(
        std::fs::read_to_string(&rig)
            .unwrap()
            .contains("lidar = \"host\"")
    );
    let out = sim.join("host.las");
    let session = sim.join("session.mcap");
    let s = json_stdout(&convert_session(&rig, &session, &out));
    assert_eq!(s["time"]["lidar_hour_from"], "host-clock");
    let clocks = s["time"]["host_clock_sync"].as_array().unwrap();
    assert_eq!(clocks.len(), 3, "{s}");
    let lidar = &clocks[0];
    // The LiDAR counts 0.25 s ahead of GPS (UTC + 18 s on its hour): host − sensor = −0.25 s.
    assert!(
        (lidar["skew_ppm"].as_f64().unwrap() + 30.0).abs() < 5.0,
        "{lidar}"
    );
    // Host-synchronised times differ from the true ones by the sync error
    // (tens of µs at most); one laser fires every 55.3 µs.
    // `sync` reports the same estimates on its own.
    let report = json_stdout(&run(&["sync", session.to_str().unwrap(), "--json"]));
    let streams = report["streams"].as_array().unwrap();
    let names: Vec<&str> = streams
        .iter()
        .map(|c| c["stream"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["lidar", "imu", "gnss"]);
    assert_eq!(streams[0]["skew_ppm"], lidar["skew_ppm"]);
    assert!(
        (streams[1]["skew_ppm"].as_f64().unwrap() - 20.0).abs() < 10.0,
        "{report}"
    );
    let a = measure(sim, &out, 25e-6);
    println!(
        "host clocks: {} points, RMS to truth {:.3} mm (max {:.3}), RMS to surface {:.3} mm",
        a.points, a.rms_to_truth_mm, a.max_to_truth_mm, a.rms_to_surface_mm
    );
    assert!(a.points > 250_000);
    assert!(a.rms_to_truth_mm <= 3.0, "RMS {} mm", a.rms_to_truth_mm);
    // The same session read as if the clocks were GPS time lands far off.
    let gps_rig = sim.join("rig-gps.toml");
    let text = std::fs::read_to_string(&rig)
        .unwrap()
        .replace("\"host\"", "\"gps\"");
    std::fs::write(&gps_rig, text).unwrap();
    let wrong = sim.join("gps.las");
    let r = convert_session(&gps_rig, &session, &wrong);
    if r.status.success() && wrong.exists() {
        let (_, points) = read_cloud(&wrong);
        let world = Scene::load(sim.join("scene.toml"))
            .unwrap()
            .world()
            .unwrap();
        let rms = (points
            .iter()
            .map(|p| {
                world
                    .distance_to_nearest(&Vector3::new(p.x, p.y, p.z))
                    .powi(2)
            })
            .sum::<f64>()
            / points.len().max(1) as f64)
            .sqrt();
        println!(
            "same session on GPS clocks: {} points, RMS to surface {:.1} mm",
            points.len(),
            rms * 1e3
        );
        assert!(points.is_empty() || rms > 10.0 * a.rms_to_surface_mm.max(0.1) * 1e-3);
    }
}

#[test]
fn laspy_reads_the_utm_cloud_with_its_crs_and_gps_times() {
    let Some(python) =
        crate::support::peer_python("laspy_reads_the_utm_cloud_with_its_crs_and_gps_times")
    else {
        return;
    };
    let dir = temp_dir();
    let sim = dir.path();
    let scene = fixture("scenes/short_straight.toml");
    simulate_into(&scene, sim);
    let rig = sim.join("rig-utm.toml");
    let text = std::fs::read_to_string(sim.join("rig.toml"))
        .unwrap()
        .replace("crs = \"enu\"", "crs = \"utm\"");
    std::fs::write(&rig, text).unwrap();
    let out = sim.join("utm.laz");
    let session = sim.join("session.mcap");
    let s = json_stdout(&convert_session(&rig, &session, &out));
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/python/describe_cloud.py"
    );
    let r = std::process::Command::new(&python)
        .arg(script)
        .arg(&out)
        .output()
        .unwrap();
    assert!(r.status.success(), "{}", String::from_utf8_lossy(&r.stderr));
    let d: serde_json::Value = serde_json::from_slice(&r.stdout).unwrap();
    assert_eq!(d["version"], "1.4");
    assert_eq!(d["point_format"], 6);
    assert_eq!(d["points"], s["points_out"]);
    // Global encoding: adjusted standard GPS time (bit 0) and WKT (bit 4).
    assert_eq!(d["global_encoding"].as_u64().unwrap() & 0x11, 0x11);
    assert_eq!(d["epsg"], 32633, "{d}");
    let (a, b) = (
        d["gps_time"][0].as_f64().unwrap(),
        d["gps_time"][1].as_f64().unwrap(),
    );
    let (sa, sb) = (
        s["time"]["points_gps_s"][0].as_f64().unwrap(),
        s["time"]["points_gps_s"][1].as_f64().unwrap(),
    );
    assert!(
        a + 1.0e9 >= sa - 1e-6 && b + 1.0e9 <= sb + 1e-6,
        "{a} {b} vs {sa} {sb}"
    );
    assert_eq!(d["extra_dimensions"], serde_json::json!(["ring", "range"]));
}
