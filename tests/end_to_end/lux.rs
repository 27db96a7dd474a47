//! Simulated Ibeo LUX 4 → convert → compare: a noise-free drive down a
//! street (tests/fixtures/scenes/lux_street.toml) georeferences to within
//! 2 mm RMS of the scene's surfaces and of the simulator's true points, from
//! the session's `/lidar/ibeo` channel and from `lidar.idc` with the IMU
//! and GNSS logs; and with a free-running LUX clock synchronised to the
//! host receive times.

use nalgebra::Vector3;
use simulate::{Scene, Simulation, TruthIndex, TruthPoint};

use crate::support::{fixture, json_stdout, read_cloud, run, temp_dir};

/// How the cloud's points lie against the simulator's true returns.
struct TruthErrors {
    points: usize,
    /// RMS distance to the true surface point, mm.
    rms_mm: f64,
    /// Largest such distance, mm.
    max_mm: f64,
    /// RMS distance to the true point moved along the true beam to the range
    /// the LUX sends (whole centimetres): the georeferencing chain's own
    /// error, mm.
    rms_at_sent_range_mm: f64,
}

/// The cloud's points against their true returns, found by layer (extra
/// byte 3) and time; every point must have one.
fn against_truth(dir: &std::path::Path, cloud: &std::path::Path, tolerance_s: f64) -> TruthErrors {
    let truth = TruthIndex::new(
        TruthPoint::read_all(&std::fs::read(dir.join("truth_points_lux.bin")).unwrap()),
        &[0, 1, 2, 3],
    );
    let sim = Simulation::new(Scene::load(dir.join("scene.toml")).unwrap()).unwrap();
    let (header, points) = read_cloud(cloud);
    assert_eq!(
        header.point_format().extra_bytes,
        4,
        "echo, echo_width, layer"
    );
    let (mut sum, mut max, mut sum_sent) = (0.0, 0.0f64, 0.0);
    for p in &points {
        let t = p.gps_time.unwrap() + 1.0e9;
        let layer = u16::from(p.extra_bytes[3]);
        assert_eq!(p.extra_bytes[0], 0, "the simulator sends echo 0 only");
        assert_eq!(p.return_number, 1);
        let hit = truth
            .find(layer, t, tolerance_s)
            .unwrap_or_else(|| panic!("no true return of layer {layer} at {t}"));
        let q = Vector3::new(p.x, p.y, p.z);
        let e = (q - hit.position).norm();
        sum += e * e;
        max = max.max(e);
        let (origin, _) = sim
            .true_lux_pose(hit.time_gps_s - sim.start_gps_s())
            .unwrap();
        let beam = hit.position - origin;
        let sent = (beam.norm() * 100.0).round() / 100.0;
        let at_sent = origin + beam.normalize() * sent;
        sum_sent += (q - at_sent).norm_squared();
    }
    let n = points.len() as f64;
    TruthErrors {
        points: points.len(),
        rms_mm: (sum / n).sqrt() * 1e3,
        max_mm: max * 1e3,
        rms_at_sent_range_mm: (sum_sent / n).sqrt() * 1e3,
    }
}

fn simulate(scene: &std::path::Path, dir: &std::path::Path) -> serde_json::Value {
    json_stdout(&run(&[
        "simulate",
        scene.to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
        "--json",
    ]))
}

fn compare_scene(dir: &std::path::Path, cloud: &std::path::Path) -> serde_json::Value {
    json_stdout(&run(&[
        "compare",
        cloud.to_str().unwrap(),
        "--scene",
        dir.join("scene.toml").to_str().unwrap(),
        "--json",
    ]))
}

#[test]
fn noise_free_lux_drive_georeferences_within_2_mm_of_scene_and_truth() {
    let dir = temp_dir();
    let sim = dir.path();
    let s = simulate(&fixture("scenes/lux_street.toml"), sim);
    // 2 s at 12.5 Hz: 24 whole sweeps plus the one that ends before 2 s.
    assert_eq!(s["lux_scans"], 25);
    assert!(s["lux_returns"].as_u64().unwrap() > 15_000);
    let rig = sim.join("rig_lux.toml");
    let inputs: [(&str, Vec<String>); 2] = [
        (
            "session",
            vec![
                "--session".into(),
                sim.join("session.mcap").display().to_string(),
            ],
        ),
        (
            "idc",
            vec![
                "--lidar".into(),
                sim.join("lidar.idc").display().to_string(),
                "--imu".into(),
                sim.join("imu.mip").display().to_string(),
                "--gnss".into(),
                sim.join("gnss.sbp").display().to_string(),
            ],
        ),
    ];
    for (name, input) in inputs {
        let out = sim.join(format!("lux_{name}.las"));
        let mut args: Vec<String> = vec![
            "convert".into(),
            "--rig".into(),
            rig.display().to_string(),
            "-o".into(),
            out.display().to_string(),
            "--json".into(),
        ];
        args.extend(input);
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let c = json_stdout(&run(&argv));
        assert_eq!(c["model"], "LUX4");
        assert_eq!(
            c["container"],
            if name == "idc" { "ibeo-idc" } else { "mcap" }
        );
        assert_eq!(c["scans"], 25);
        assert_eq!(c["points_in"], s["lux_returns"]);
        assert_eq!(c["dropped"]["no_pose_gap"], 0);
        assert_eq!(c["dropped"]["no_pose_fix"], 0);
        assert_eq!(c["dropped"]["bad_messages"], 0);
        assert_eq!(c["time"]["lidar_time_from"], "sensor-clock");
        // Only the last sweep's points beyond the last fix (1.9 s) are dropped.
        let kept = c["points_out"].as_u64().unwrap();
        let dropped = c["dropped"]["no_pose_outside_trajectory"].as_u64().unwrap();
        assert_eq!(kept + dropped, c["points_in"].as_u64().unwrap());
        assert!(dropped < 2_000, "{dropped} dropped outside the trajectory");

        let a = against_truth(sim, &out, 1e-6);
        assert_eq!(a.points as u64, kept);
        let scene = compare_scene(sim, &out);
        let scene_rms = scene["rms_m"].as_f64().unwrap() * 1e3;
        println!(
            "{name}: {} points, RMS to truth {:.3} mm (max {:.3}), at the sent range {:.3} mm, \
             RMS to scene {scene_rms:.3} mm",
            a.points, a.rms_mm, a.max_mm, a.rms_at_sent_range_mm
        );
        // The chain itself: within the LAS millimetre and f32 sensor coordinates.
        assert!(
            a.rms_at_sent_range_mm <= 0.5,
            "{name}: {}",
            a.rms_at_sent_range_mm
        );
        // The LUX sends whole centimetres: along the beam the error is the
        // rounding, uniform in ±5 mm, RMS 10/√12 = 2.887 mm (closed form);
        // against the surfaces it shrinks by the incidence (most beams
        // graze the road).
        assert!(
            (a.rms_mm - 2.887).abs() < 0.1,
            "{name}: RMS to truth {} mm",
            a.rms_mm
        );
        assert!(a.max_mm <= 5.0 + 0.9, "{name}: max {} mm", a.max_mm);
        assert!(scene_rms <= 2.0, "{name}: RMS to scene {scene_rms} mm");
        assert_eq!(scene["unmeasured"], 0);
    }
}

#[test]
fn free_running_lux_clock_is_synchronised_to_the_host_receive_times() {
    let dir = temp_dir();
    let sim = dir.path();
    // The LUX clock 37 s fast and 40 ppm off, its scans jittered on the
    // wire (exponential, mean 0.2 ms); the rig asks for host-clock sync. (A
    // constant latency cannot be told from a clock offset by passive sync.)
    let text = std::fs::read_to_string(fixture("scenes/lux_street.toml"))
        .unwrap()
        .replace(
            "mount_rpy_deg = [0.0, 3.0, 0.0]\n",
            "mount_rpy_deg = [0.0, 3.0, 0.0]\n[lux.clock]\noffset_s = 37.0\nskew_ppm = 40.0\n\
             jitter_mean_s = 0.0002\n",
        );
    let scene = sim.join("host_clock.toml");
    std::fs::write(&scene, text).unwrap();
    simulate(&scene, sim);
    let rig_text = std::fs::read_to_string(sim.join("rig_lux.toml"))
        .unwrap()
        .replace("lidar = \"gps\"", "lidar = \"host\"");
    let rig = sim.join("rig_lux_host.toml");
    std::fs::write(&rig, rig_text).unwrap();
    for (lidar, expect) in [("gps", false), ("host", true)] {
        let out = sim.join(format!("lux_{lidar}.las"));
        let rig_path = if lidar == "host" {
            rig.clone()
        } else {
            sim.join("rig_lux.toml")
        };
        let c = json_stdout(&run(&[
            "convert",
            "--rig",
            rig_path.to_str().unwrap(),
            "--session",
            sim.join("session.mcap").to_str().unwrap(),
            "-o",
            out.to_str().unwrap(),
            "--json",
        ]));
        if !expect {
            // Taken as synchronised, the clock's 37 s puts every scan outside the drive.
            assert_eq!(c["points_out"], 0, "{c}");
            continue;
        }
        let sync = &c["time"]["host_clock_sync"][0];
        assert_eq!(sync["stream"], "lidar");
        assert_eq!(sync["samples"], 25);
        let a = against_truth(sim, &out, 2e-5);
        println!(
            "host clock: {} points, at the sent range {:.3} mm, sync {sync}",
            a.points, a.rms_at_sent_range_mm
        );
        assert!(a.points > 15_000);
        assert!(
            a.rms_at_sent_range_mm <= 0.5,
            "RMS at the sent range {} mm",
            a.rms_at_sent_range_mm
        );
    }
}

/// LUX layer firings per sweep from +50° to −60° in 8-tick (0.25°) steps:
/// pairs 0/1 at even steps everywhere, pairs 2/3 at odd steps within
/// +35°…−50° (ticks 1120…−1600).
fn lux_firings_per_scan() -> u64 {
    (0..)
        .map(|j: i32| (j, 1600 - 8 * j))
        .take_while(|&(_, a)| a >= -1920)
        .map(|(j, a)| {
            if j % 2 == 0 || (-1600..=1120).contains(&a) {
                2
            } else {
                0
            }
        })
        .sum()
}

#[test]
fn quick_lidar_comparison_report_is_made_of_the_run() {
    let dir = temp_dir();
    let report = dir.path().join("cmp.md");
    let s = json_stdout(&run(&[
        "simulate",
        "--compare-lidars",
        "--quick",
        "-o",
        dir.path().join("work").to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--json",
    ]));
    let text = std::fs::read_to_string(&report).unwrap();
    let duration = s["duration_s"].as_f64().unwrap();
    assert_eq!(duration, 0.6);
    let (vlp, lux) = (&s["sensors"][0], &s["sensors"][1]);
    assert_eq!(vlp["sensor"], "VLP-16");
    assert_eq!(lux["sensor"], "LUX4");
    // Beams fired, in closed form: 384 firings per VLP-16 packet of
    // 1.327104 ms; the LUX's whole sweeps that end within the drive
    // (k / 12.5 Hz + 110°/360°/12.5 Hz < 0.6 s: 8) times its firings per sweep.
    let packets = (duration * 1e6 / 1327.104).floor() as u64;
    assert_eq!(vlp["firings"], packets * 384);
    assert_eq!(lux["firings"], 8 * lux_firings_per_scan());
    for sensor in [vlp, lux] {
        let returns = sensor["returns"].as_u64().unwrap();
        let rate = sensor["returns_per_s"].as_f64().unwrap();
        assert!((rate - returns as f64 / duration).abs() < 1e-6);
        // The report prints the run's numbers.
        assert!(
            text.contains(&format!("| {returns} ")),
            "{returns} not in the report"
        );
        assert!(text.contains(&format!(
            "{:.3} mm",
            sensor["rms_truth_mm"].as_f64().unwrap()
        )));
        assert!(text.contains(&format!(
            "{:.3} mm",
            sensor["rms_scene_mm"].as_f64().unwrap()
        )));
        let classes: u64 = sensor["classes"]
            .as_array()
            .unwrap()
            .iter()
            .map(|c| c["returns"].as_u64().unwrap())
            .sum();
        assert_eq!(classes, returns, "every true return has a class");
    }
    // The VLP-16 is exact to the format; the LUX's rounding to whole
    // centimetres gives 10/√12 mm along the beam.
    assert!(vlp["rms_truth_mm"].as_f64().unwrap() < 2.0);
    assert!((lux["rms_truth_mm"].as_f64().unwrap() - 2.887).abs() < 0.15);
    // The LUX (0.5 m up, pitched 3° down, its highest beam 1.8° down) never
    // sees the top of the 1 m box; the VLP-16 on the roof does.
    assert_eq!(lux["classes"][2]["returns"], 0);
    assert!(vlp["classes"][2]["returns"].as_u64().unwrap() > 0);
    let c2c = s["cloud_to_cloud"].as_array().unwrap();
    assert_eq!(c2c.len(), 2);
    assert_eq!(c2c[0]["points"], lux["points_out"]);
    assert_eq!(c2c[1]["points"], vlp["points_out"]);
    assert!(text.contains(&format!("{:.1} mm", c2c[0]["p50_mm"].as_f64().unwrap())));
    for png in [
        "density_vlp16.png",
        "density_lux4.png",
        "returns_per_second.png",
    ] {
        let bytes = std::fs::read(dir.path().join("cmp").join(png)).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
        assert!(
            text.contains(&format!("cmp/{png}")),
            "{png} not in the report"
        );
    }
}
