//! `calibrate heading`: a simulated +3° IMU heading bias on a shuttle drive
//! (straight both ways) is estimated within 0.1°, `--write-rig` puts it in
//! the rig keeping the comments, and converting with it brings the cloud's
//! distance to the scene back to the unbiased level.

use std::path::Path;

use crate::support::{fixture, json_stdout, run, temp_dir};

fn simulate(scene: &Path, dir: &Path, extra: &[&str]) {
    let mut args = vec![
        "simulate",
        scene.to_str().unwrap(),
        "-o",
        dir.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    json_stdout(&run(&args));
}

/// RMS distance of a cloud converted with `rig` to the scene's surfaces, mm.
fn rms_to_scene_mm(dir: &Path, rig: &Path, name: &str) -> f64 {
    let cloud = dir.join(name);
    json_stdout(&run(&[
        "convert",
        "--rig",
        rig.to_str().unwrap(),
        "--session",
        dir.join("session.mcap").to_str().unwrap(),
        "-o",
        cloud.to_str().unwrap(),
        "--json",
    ]));
    let c = json_stdout(&run(&[
        "compare",
        cloud.to_str().unwrap(),
        "--scene",
        dir.join("scene.toml").to_str().unwrap(),
        "--json",
    ]));
    let rms = c["distances"]["rms_m"]
        .as_f64()
        .or_else(|| c["rms_m"].as_f64())
        .unwrap_or_else(|| panic!("no rms in {c}"));
    rms * 1e3
}

#[test]
fn heading_bias_of_three_degrees_is_estimated_and_written_to_the_rig() {
    let dir = temp_dir();
    let sim = dir.path();
    let scene_path = fixture("scenes/heading_bias_shuttle.toml");
    simulate(&scene_path, sim, &[]);
    let rig = sim.join("rig.toml");
    for inputs in [
        vec![
            "--session".to_owned(),
            sim.join("session.mcap").display().to_string(),
        ],
        vec![
            "--imu".to_owned(),
            sim.join("imu.mip").display().to_string(),
            "--gnss".to_owned(),
            sim.join("gnss.sbp").display().to_string(),
        ],
    ] {
        let mut args = vec![
            "calibrate".to_owned(),
            "heading".into(),
            "--rig".into(),
            rig.display().to_string(),
        ];
        args.extend(inputs);
        args.push("--json".into());
        let argv: Vec<&str> = args.iter().map(String::as_str).collect();
        let e = json_stdout(&run(&argv));
        let offset = e["heading_offset_deg"].as_f64().unwrap();
        let sigma = e["sigma_deg"].as_f64().unwrap();
        println!(
            "heading offset {offset:+.4}° ± {sigma:.4}° (truth −3°), error {:.4}°",
            (offset + 3.0).abs()
        );
        assert!((offset + 3.0).abs() < 0.1, "{e}");
        assert!(sigma > 0.0 && sigma < 0.1, "{e}");
        assert_eq!(e["both_directions"], true);
        assert!(e["segments"].as_array().unwrap().len() >= 2, "{e}");
    }

    // --write-rig keeps comments and the rest of the file.
    let mut text = std::fs::read_to_string(&rig).unwrap();
    text = text.replace(
        "heading_offset_deg = 0.0",
        "heading_offset_deg = 0.0   # from the survey notes",
    );
    text.insert_str(0, "# the rover's rig\n");
    std::fs::write(&rig, &text).unwrap();
    let e = json_stdout(&run(&[
        "calibrate",
        "heading",
        "--rig",
        rig.to_str().unwrap(),
        "--session",
        sim.join("session.mcap").to_str().unwrap(),
        "--write-rig",
        "--json",
    ]));
    let written = std::fs::read_to_string(&rig).unwrap();
    assert!(written.starts_with("# the rover's rig\n"), "{written}");
    assert!(written.contains("# from the survey notes"), "{written}");
    let reloaded = georef::rig::Rig::load(&rig).unwrap();
    let expected = (e["heading_offset_deg"].as_f64().unwrap() * 1e4).round() / 1e4;
    assert_eq!(reloaded.imu.heading_offset_deg, expected);
    assert_eq!(written.lines().count(), text.lines().count());

    // The georeferenced cloud: with the bias uncorrected, then corrected by
    // the estimate, against the same drive with an unbiased IMU.
    let short = temp_dir();
    let lidar_scene = short.path().join("scene.toml");
    let scene_text = std::fs::read_to_string(&scene_path).unwrap();
    std::fs::write(
        &lidar_scene,
        scene_text.replace("enabled = false", "enabled = true"),
    )
    .unwrap();
    let biased = short.path().join("biased");
    simulate(&lidar_scene, &biased, &["--duration", "1.0"]);
    let unbiased_scene = short.path().join("unbiased.toml");
    std::fs::write(
        &unbiased_scene,
        scene_text
            .replace("enabled = false", "enabled = true")
            .replace("heading_bias_deg = 3.0", "heading_bias_deg = 0.0")
            .replace("heading_offset_deg = -3.0", "heading_offset_deg = 0.0"),
    )
    .unwrap();
    let unbiased = short.path().join("unbiased");
    simulate(&unbiased_scene, &unbiased, &["--duration", "1.0"]);
    let before = rms_to_scene_mm(&biased, &biased.join("rig.toml"), "before.laz");
    let reference = rms_to_scene_mm(&unbiased, &unbiased.join("rig.toml"), "reference.laz");
    let corrected = rms_to_scene_mm(&biased, &rig, "after.laz");
    println!(
        "RMS to scene: biased {before:.2} mm, corrected {corrected:.2} mm, unbiased {reference:.2} mm"
    );
    assert!(
        before > 10.0 * reference.max(1.0),
        "bias should show: {before} vs {reference}"
    );
    assert!(
        corrected <= reference + 2.0,
        "corrected {corrected} mm vs unbiased {reference} mm"
    );
}
