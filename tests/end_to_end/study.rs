//! `simulate --study --quick`: the accuracy report's short run. Every
//! correction must reduce the error, every closed form must agree with the
//! measured effect within 10 %, and the datasheet noise must propagate to
//! the measured error within 10 %.

use crate::support::{json_stdout, run, temp_dir};

#[test]
fn quick_accuracy_study_confirms_every_correction_and_closed_form() {
    let dir = temp_dir();
    let report = dir.path().join("accuracy.md");
    let s = json_stdout(&run(&[
        "simulate",
        "--study",
        "--quick",
        "-o",
        dir.path().join("work").to_str().unwrap(),
        "--report",
        report.to_str().unwrap(),
        "--json",
    ]));
    let rows = s["rows"].as_array().unwrap();
    let corrections: Vec<&str> = rows
        .iter()
        .map(|r| r["correction"].as_str().unwrap())
        .collect();
    for wanted in [
        "Per-firing azimuth",
        "Per-point time",
        "SLERP",
        "Antenna lever arm",
        "LiDAR lever arm",
        "Boresight",
        "Clock sync",
        "Heading calibration",
        "Outlier filtering",
    ] {
        assert!(
            corrections.iter().any(|c| c.starts_with(wanted)),
            "no row for {wanted}: {corrections:?}"
        );
    }
    for r in rows {
        let (without, with) = (
            r["without_mm"].as_f64().unwrap(),
            r["with_mm"].as_f64().unwrap(),
        );
        assert!(with < without, "{r}");
        let correction = r["correction"].as_str().unwrap();
        if !correction.starts_with("Heading") && !correction.starts_with("Outlier") {
            // Noise-free scenes: with every correction on, the format's floor.
            assert!(with < 2.0, "{r}");
        }
        assert!(r["points"].as_u64().unwrap() > 10_000, "{r}");
        if let (Some(e), Some(p)) = (r["effect_mm"].as_f64(), r["predicted_mm"].as_f64()) {
            assert!(
                (e / p - 1.0).abs() <= 0.10,
                "closed form off by more than 10 %: {r}"
            );
        }
    }
    // Heading: estimated within 0.1° of the truth, the cloud back to the
    // unbiased drive's error.
    let h = &s["heading"];
    let bias = h["bias_deg"].as_f64().unwrap();
    assert!(
        (h["estimate_deg"].as_f64().unwrap() + bias).abs() < 0.1,
        "{h}"
    );
    let calibrated = rows
        .iter()
        .find(|r| r["correction"].as_str().unwrap().starts_with("Heading"))
        .unwrap()["with_mm"]
        .as_f64()
        .unwrap();
    let unbiased = h["unbiased_mm"].as_f64().unwrap();
    assert!(
        (calibrated / unbiased - 1.0).abs() < 0.10,
        "{h} {calibrated}"
    );
    // Ghosts: ≥ 95 % removed, ≤ 1 % of true points.
    let g = &s["ghosts"];
    let share = |a: &str, b: &str| g[a].as_f64().unwrap() / g[b].as_f64().unwrap();
    assert!(g["ghosts"].as_u64().unwrap() > 1000, "{g}");
    assert!(share("ghosts_removed", "ghosts") >= 0.95, "{g}");
    assert!(share("true_points_removed", "true_points") <= 0.01, "{g}");
    let noise = &s["noise"];
    let ratio = noise["measured_mm"].as_f64().unwrap() / noise["predicted_mm"].as_f64().unwrap();
    assert!((ratio - 1.0).abs() <= 0.10, "{noise}");
    // Clock modes from worst to best: none, host stamps, Olson.
    let clocks: Vec<f64> = s["clock_modes"]
        .as_array()
        .unwrap()
        .iter()
        .map(|c| c["rms_mm"].as_f64().unwrap())
        .collect();
    assert!(clocks[0] > clocks[1] && clocks[1] > clocks[2], "{clocks:?}");
    // The rotor fit goes far below the block azimuths' 0.01° rounding.
    let fit = s["rotor_fit"].as_array().unwrap();
    let (blocks, fitted) = (fit[0].as_f64().unwrap(), fit[1].as_f64().unwrap());
    assert!((blocks - 0.01 / 12f64.sqrt()).abs() < 0.0005, "{blocks}");
    assert!(fitted < blocks / 5.0, "{fitted}");

    let text = std::fs::read_to_string(&report).unwrap();
    assert!(text.contains("| correction | scenario |"));
    for png in [
        "azimuth_vs_range",
        "time_vs_range",
        "noise_vs_range",
        "top_view_noise",
        "top_view_noise_free",
    ] {
        assert!(
            text.contains(&format!("accuracy/{png}.png")),
            "{png} not embedded"
        );
        let bytes = std::fs::read(dir.path().join("accuracy").join(format!("{png}.png"))).unwrap();
        assert_eq!(&bytes[1..4], b"PNG", "{png}");
    }
}
