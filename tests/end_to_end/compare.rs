//! `lidar-georef compare` and `quicklook` on a simulated drive: the
//! converted cloud lies on the scene's surfaces within the LAS quantization
//! floor, is identical to itself, and draws as a PNG.

use crate::support::{fixture, json_stdout, run, temp_dir};

#[test]
fn compare_and_quicklook_a_simulated_drive() {
    let dir = temp_dir();
    let sim = dir.path().join("sim");
    let s = |p: &std::path::Path| p.to_str().unwrap().to_owned();
    let scene = fixture("scenes/short_straight.toml");
    let out = run(&["simulate", &s(&scene), "-o", &s(&sim)]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let cloud = sim.join("c.las");
    let trajectory = sim.join("t.csv");
    let out = run(&[
        "convert",
        "--rig",
        &s(&sim.join("rig.toml")),
        "--session",
        &s(&sim.join("session.mcap")),
        "-o",
        &s(&cloud),
        "--trajectory-out",
        &s(&trajectory),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );

    // Cloud to scene: noise-free, so only the 1 mm storage grid and the pose
    // interpolation remain.
    let report = json_stdout(&run(&[
        "compare",
        &s(&cloud),
        "--scene",
        &s(&sim.join("scene.toml")),
        "--json",
    ]));
    let count = report["count"].as_u64().unwrap();
    assert!(count > 100_000, "{count} points");
    assert_eq!(report["mode"], "cloud-to-scene");
    let rms = report["rms_m"].as_f64().unwrap();
    assert!(rms <= 0.002, "rms {rms} m");
    assert!(report["p50_m"].as_f64().unwrap() <= report["p95_m"].as_f64().unwrap());
    assert!(report["p99_m"].as_f64().unwrap() <= report["max_m"].as_f64().unwrap());
    assert_eq!(report["tolerance_m"], 0.05);
    assert_eq!(report["coverage"], 1.0);
    let bins = report["histogram"].as_array().unwrap();
    let binned: u64 = bins.iter().map(|b| b["count"].as_u64().unwrap()).sum();
    assert_eq!(binned, count);
    assert!(bins.last().unwrap()["to_m"].is_null());

    // Cloud to itself: every nearest neighbour is the point itself.
    let report = json_stdout(&run(&["compare", &s(&cloud), &s(&cloud), "--json"]));
    assert_eq!(report["count"].as_u64().unwrap(), count);
    assert_eq!(report["max_m"], 0.0);
    assert_eq!(report["rms_m"], 0.0);
    assert_eq!(report["coverage"], 1.0);
    assert!(report.get("alignment").is_none());

    // With --align: ICP of the cloud onto itself finds the identity.
    let report = json_stdout(&run(&[
        "compare",
        &s(&cloud),
        &s(&cloud),
        "--align",
        "--max-points",
        "20000",
        "--json",
    ]));
    assert!(report["count"].as_u64().unwrap() <= 20_000);
    let a = &report["alignment"];
    assert!(
        a["rotation_angle_deg"].as_f64().unwrap().abs() < 1e-9,
        "{a}"
    );
    for t in a["translation_m"].as_array().unwrap() {
        assert!(t.as_f64().unwrap().abs() < 1e-9, "{a}");
    }
    assert!(a["rms_after_m"].as_f64().unwrap() < 1e-9, "{a}");

    // A scene whose ENU origin is elsewhere is not the cloud's frame: refused.
    let scene_text = std::fs::read_to_string(sim.join("scene.toml")).unwrap();
    let moved = scene_text.replace(
        "llh = [50.0755, 14.4378, 250.0]",
        "llh = [50.0855, 14.4378, 250.0]",
    );
    assert_ne!(moved, scene_text);
    let moved_scene = dir.path().join("moved.toml");
    std::fs::write(&moved_scene, moved).unwrap();
    let out = run(&["compare", &s(&cloud), "--scene", &s(&moved_scene), "--json"]);
    assert_eq!(out.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(stderr.contains("not the scene's ENU frame"), "{stderr}");

    // Quicklook with the trajectory: a PNG with drawn pixels.
    let png_path = dir.path().join("q.png");
    let summary = json_stdout(&run(&[
        "quicklook",
        &s(&cloud),
        "-o",
        &s(&png_path),
        "--trajectory",
        &s(&trajectory),
        "--width",
        "400",
        "--json",
    ]));
    assert!(summary["trajectory_points"].as_u64().unwrap() > 10);
    let decoder = png::Decoder::new(std::io::BufReader::new(
        std::fs::File::open(&png_path).unwrap(),
    ));
    let mut reader = decoder.read_info().unwrap();
    let mut buf = vec![0; reader.output_buffer_size().unwrap()];
    let frame = reader.next_frame(&mut buf).unwrap();
    assert_eq!(
        u64::from(frame.width),
        summary["width_px"].as_u64().unwrap()
    );
    assert_eq!(
        u64::from(frame.height),
        summary["height_px"].as_u64().unwrap()
    );
    assert_eq!(frame.color_type, png::ColorType::Rgb);
    let pixels = &buf[..frame.buffer_size()];
    let drawn = pixels
        .chunks_exact(3)
        .filter(|p| *p != inspect::quicklook::BACKGROUND)
        .count();
    assert!(drawn > 1000, "{drawn} drawn pixels");
    let trajectory_pixels = pixels
        .chunks_exact(3)
        .filter(|p| *p == inspect::quicklook::TRAJECTORY)
        .count();
    assert!(
        trajectory_pixels > 5,
        "{trajectory_pixels} trajectory pixels"
    );

    // By a named extra-bytes dimension, and an unknown one is an error.
    let out = run(&[
        "quicklook",
        &s(&cloud),
        "-o",
        &s(&png_path),
        "--by",
        "range",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let out = run(&[
        "quicklook",
        &s(&cloud),
        "-o",
        &s(&png_path),
        "--by",
        "colour",
    ]);
    assert_eq!(out.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&out.stderr).contains("intensity"));
}
