//! Simulate → convert → compare with the ground truth: the georeferenced
//! points of a rover driving a figure-eight at 5 m/s (VLP-16 at 600 rpm, IMU
//! at 100 Hz, RTK GNSS at 10 Hz, noise-free) lie where the world is.

use std::collections::HashMap;

use nalgebra::Vector3;
use simulate::{Scene, TruthPoint};

use crate::support::{fixture, json_stdout, read_cloud, run, temp_dir};

/// A true firing: GPS time and ENU point.
type TimedPoint = (f64, Vector3<f64>);

struct Accuracy {
    points: usize,
    rms_to_truth_mm: f64,
    max_to_truth_mm: f64,
    rms_to_surface_mm: f64,
}

fn measure(dir: &std::path::Path, cloud: &std::path::Path) -> Accuracy {
    let truth = TruthPoint::read_all(&std::fs::read(dir.join("truth_points.bin")).unwrap());
    let rings = vlp16::Calibration::builtin(vlp16::Model::Vlp16).rings;
    // Firings by laser ring and 10 µs bin: decoded times follow the packets'
    // whole-µs timestamps, so they match the true times to within 1 µs, and
    // one laser fires every 55.296 µs.
    let mut by_firing: HashMap<(u16, i64), Vec<TimedPoint>> = HashMap::new();
    for t in &truth {
        let key = (
            rings[usize::from(t.laser)],
            (t.time_gps_s * 1e5).floor() as i64,
        );
        by_firing
            .entry(key)
            .or_default()
            .push((t.time_gps_s, t.position));
    }
    let find = |ring: u16, t: f64| -> Option<Vector3<f64>> {
        let bin = (t * 1e5).floor() as i64;
        (bin - 1..=bin + 1)
            .filter_map(|b| by_firing.get(&(ring, b)))
            .flatten()
            .min_by(|a, b| (a.0 - t).abs().total_cmp(&(b.0 - t).abs()))
            .filter(|c| (c.0 - t).abs() < 2e-6)
            .map(|c| c.1)
    };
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

#[test]
fn noise_free_figure_eight_georeferences_to_the_format_floor() {
    let dir = temp_dir();
    let sim = dir.path();
    let scene = fixture("scenes/rover_figure8.toml");
    json_stdout(&run(&[
        "simulate",
        scene.to_str().unwrap(),
        "-o",
        sim.to_str().unwrap(),
        "--json",
    ]));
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
        let a = measure(sim, &out);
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
