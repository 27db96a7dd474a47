//! `filter` and `convert --ghosts/--sor/...`: ghosts of a polished panel
//! (simulated, with the truth of which returns are ghosts) are flagged and
//! the true points kept; the summary counts what each filter took.

use std::path::Path;

use simulate::{TruthIndex, TruthPoint};

use crate::support::{fixture, json_stdout, read_cloud, run, temp_dir};

/// Counts of (true ghosts, ghosts flagged, true points, true points flagged)
/// of a cloud classified by `filter --classify` (flag = class 7 or 18).
fn score(dir: &Path, cloud: &Path) -> (u64, u64, u64, u64) {
    let truth = TruthIndex::new(
        TruthPoint::read_all(&std::fs::read(dir.join("truth_points.bin")).unwrap()),
        &velodyne::Calibration::builtin(velodyne::Model::Vlp16).rings,
    );
    let (_, points) = read_cloud(cloud);
    let (mut ghosts, mut ghosts_flagged, mut real, mut real_flagged) = (0, 0, 0, 0);
    for p in &points {
        let t = p.gps_time.unwrap() + 1.0e9;
        let ring = u16::from_le_bytes([p.extra_bytes[0], p.extra_bytes[1]]);
        let ghost = truth
            .find(ring, t, 2e-6)
            .unwrap_or_else(|| panic!("no true firing at {t} ring {ring}"))
            .ghost;
        let flagged = matches!(u8::from(p.classification), 7 | 18);
        if ghost {
            ghosts += 1;
            ghosts_flagged += u64::from(flagged);
        } else {
            real += 1;
            real_flagged += u64::from(flagged);
        }
    }
    (ghosts, ghosts_flagged, real, real_flagged)
}

#[test]
fn ghosts_of_a_polished_panel_are_flagged_and_true_points_kept() {
    let dir = temp_dir();
    let sim = dir.path();
    json_stdout(&run(&[
        "simulate",
        fixture("scenes/polished_wall.toml").to_str().unwrap(),
        "-o",
        sim.to_str().unwrap(),
        "--json",
    ]));
    let rig = sim.join("rig.toml");
    let session = sim.join("session.mcap");
    let cloud = sim.join("cloud.laz");
    let s = json_stdout(&run(&[
        "convert",
        "--rig",
        rig.to_str().unwrap(),
        "--session",
        session.to_str().unwrap(),
        "-o",
        cloud.to_str().unwrap(),
        "--json",
    ]));
    let points = s["points_out"].as_u64().unwrap();
    // filter --ghosts --classify: ghosts get class 18, nothing is dropped.
    let flagged = sim.join("flagged.laz");
    let f = json_stdout(&run(&[
        "filter",
        cloud.to_str().unwrap(),
        "-o",
        flagged.to_str().unwrap(),
        "--ghosts",
        "--classify",
        "--json",
    ]));
    assert_eq!(f["points_in"], points);
    assert_eq!(f["points_out"], points);
    assert_eq!(f["classified_as_noise"], f["by_filter"]["ghosts"]);
    let (ghosts, ghosts_flagged, real, real_flagged) = score(sim, &flagged);
    let found = ghosts_flagged as f64 / ghosts as f64;
    let lost = real_flagged as f64 / real as f64;
    println!(
        "ghosts: {ghosts_flagged}/{ghosts} flagged ({:.2} %), true points flagged {real_flagged}/{real} ({:.3} %)",
        found * 100.0,
        lost * 100.0
    );
    assert!(ghosts > 2_000, "{ghosts} ghosts in the scene");
    assert!(
        found >= 0.95,
        "only {:.2} % of ghosts flagged",
        found * 100.0
    );
    assert!(lost <= 0.01, "{:.3} % of true points flagged", lost * 100.0);

    // The same filter inside convert, removing: the cloud loses exactly the
    // flagged points.
    let cleaned = sim.join("cleaned.laz");
    let c = json_stdout(&run(&[
        "convert",
        "--rig",
        rig.to_str().unwrap(),
        "--session",
        session.to_str().unwrap(),
        "-o",
        cleaned.to_str().unwrap(),
        "--ghosts",
        "--json",
    ]));
    let removed = c["filter"]["by_filter"]["ghosts"].as_u64().unwrap();
    assert_eq!(removed, f["by_filter"]["ghosts"].as_u64().unwrap());
    assert_eq!(c["points_out"].as_u64().unwrap(), points - removed);
    assert_eq!(read_cloud(&cleaned).1.len() as u64, points - removed);
    // No intermediate file is left behind.
    let leftovers: Vec<_> = std::fs::read_dir(sim)
        .unwrap()
        .filter_map(|e| e.ok())
        .map(|e| e.file_name().to_string_lossy().into_owned())
        .filter(|n| n.contains("unfiltered") || n.starts_with(".lidar-georef-filter"))
        .collect();
    assert!(leftovers.is_empty(), "{leftovers:?}");
}

#[test]
fn filter_reports_points_by_filter_and_decimates() {
    let dir = temp_dir();
    let sim = dir.path();
    json_stdout(&run(&[
        "simulate",
        fixture("scenes/polished_wall.toml").to_str().unwrap(),
        "-o",
        sim.to_str().unwrap(),
        "--duration",
        "0.3",
        "--json",
    ]));
    let cloud = sim.join("cloud.las");
    let s = json_stdout(&run(&[
        "convert",
        "--rig",
        sim.join("rig.toml").to_str().unwrap(),
        "--session",
        sim.join("session.mcap").to_str().unwrap(),
        "-o",
        cloud.to_str().unwrap(),
        "--json",
    ]));
    let n = s["points_out"].as_u64().unwrap();
    let out = sim.join("out.las");
    let f = json_stdout(&run(&[
        "filter",
        cloud.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--range",
        "2..40",
        "--sor",
        "8,3",
        "--voxel",
        "0.2:centroid",
        "--json",
    ]));
    let b = &f["by_filter"];
    let total: u64 = [
        "range",
        "intensity",
        "time",
        "class",
        "ghosts",
        "sor",
        "radius",
        "voxel",
    ]
    .iter()
    .map(|k| b[k].as_u64().unwrap())
    .sum();
    assert_eq!(f["points_in"].as_u64().unwrap(), n);
    assert_eq!(f["points_out"].as_u64().unwrap() + total, n, "{f}");
    assert!(
        b["range"].as_u64().unwrap() > 0 && b["voxel"].as_u64().unwrap() > n / 4,
        "{f}"
    );
    let (_, points) = read_cloud(&out);
    assert_eq!(points.len() as u64, f["points_out"].as_u64().unwrap());
    // One point per 0.2 m voxel, each at its voxel's centroid (inside it).
    let mut seen = std::collections::HashSet::new();
    for p in &points {
        let c = [p.x, p.y, p.z];
        // (A centroid rounded to 1 mm may cross a voxel face: skip those.)
        if c.iter()
            .all(|v| ((v / 0.2) - (v / 0.2).round()).abs() * 0.2 > 0.001)
        {
            let key = c.map(|v| (v / 0.2).floor() as i64);
            assert!(seen.insert(key), "two points in voxel {key:?}");
        }
        let range = f32::from_le_bytes(p.extra_bytes[2..6].try_into().unwrap());
        assert!((2.0..=40.0).contains(&range), "range {range}");
    }
    // No filter at all is a usage error, not a silent copy.
    let none = run(&[
        "filter",
        cloud.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(!none.status.success());
}
