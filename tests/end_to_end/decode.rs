//! `lidar-georef decode` on real and shipped captures.

use crate::support::{fixture, json_stdout, read_cloud, run, temp_dir};

fn decode_json(
    input: &std::path::Path,
    output: &std::path::Path,
    extra: &[&str],
) -> serde_json::Value {
    let mut args = vec![
        "decode",
        input.to_str().unwrap(),
        "-o",
        output.to_str().unwrap(),
        "--json",
    ];
    args.extend_from_slice(extra);
    json_stdout(&run(&args))
}

#[test]
fn pcap_pcapng_and_vlan_copies_give_the_same_points() {
    let dir = temp_dir();
    let mut clouds = Vec::new();
    for name in [
        "vlp16_strongest.pcap",
        "vlp16_strongest.pcapng",
        "vlp16_strongest_vlan100.pcap",
    ] {
        let out = dir.path().join(format!("{name}.las"));
        let summary = decode_json(&fixture(&format!("velodyne/{name}")), &out, &[]);
        assert_eq!(summary["packets"], 84, "{name}");
        clouds.push(read_cloud(&out).1);
    }
    assert!(!clouds[0].is_empty());
    for other in &clouds[1..] {
        assert_eq!(other.len(), clouds[0].len());
        for (a, b) in clouds[0].iter().zip(other) {
            assert_eq!(
                (a.x, a.y, a.z, a.gps_time, a.intensity),
                (b.x, b.y, b.z, b.gps_time, b.intensity)
            );
        }
    }
}

#[test]
fn every_return_is_a_point_or_a_counted_drop() {
    let dir = temp_dir();
    let out = dir.path().join("dual.las");
    let s = decode_json(&fixture("velodyne/vlp16_dual.pcap"), &out, &[]);
    // 603 packets × 12 blocks × 32 records.
    let records = 603u64 * 12 * 32;
    let points = s["points_out"].as_u64().unwrap();
    let zero = s["dropped"]["zero_distance"].as_u64().unwrap();
    let merged = s["merged_duplicate_returns"].as_u64().unwrap();
    // A merged pair is two records, one point.
    assert_eq!(points + zero + merged, records, "{s}");
    let (header, cloud) = read_cloud(&out);
    assert_eq!(header.number_of_points(), points);
    // Dual returns: return numbers ordered by range, nearer = 1.
    assert!(cloud.iter().any(|p| p.number_of_returns == 2));
    assert!(
        cloud
            .iter()
            .all(|p| p.return_number >= 1 && p.return_number <= p.number_of_returns)
    );
}

#[test]
fn early_vlp16_firmware_is_decoded_as_vlp16_with_a_warning() {
    let dir = temp_dir();
    let out = dir.path().join("oldfw.las");
    let input = fixture("velodyne/vlp16_oldfw_1200rpm.pcap");
    let plain = run(&[
        "decode",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert!(plain.status.success());
    let stderr = String::from_utf8_lossy(&plain.stderr);
    assert!(
        stderr.contains("0x21") && stderr.contains("VLP-16"),
        "{stderr}"
    );
    let s = decode_json(&input, &out, &[]);
    assert_eq!(s["model"], "VLP-16");
    assert_eq!(
        s["dropped"]["bad_packets"], 0,
        "azimuth 36000 is 0, not corruption"
    );
    let (header, cloud) = read_cloud(&out);
    assert_eq!(header.system_identifier(), "VLP-16");
    let rings: std::collections::BTreeSet<u8> = cloud.iter().map(|p| p.user_data).collect();
    assert_eq!(rings.len(), 16);
    // --model overrides the detection.
    let forced = decode_json(&input, &out, &["--model", "HDL-32E"]);
    assert_eq!(forced["model"], "HDL-32E");
}

#[test]
fn gprmc_gives_absolute_gps_time() {
    let dir = temp_dir();
    let out = dir.path().join("hdl.las");
    let s = decode_json(&fixture("velodyne/hdl32e_gprmc.pcap"), &out, &[]);
    assert_eq!(s["model"], "HDL-32E");
    assert_eq!(s["time"]["kind"], "gps");
    // $GPRMC,220243,...,111212: 2012-12-11 22:00 UTC; 16 leap seconds then.
    assert_eq!(s["time"]["hour_start_unix_s"], 1_355_263_200.0);
    assert_eq!(s["time"]["leap_seconds"], 16);
    let (header, cloud) = read_cloud(&out);
    assert_eq!(header.gps_time_type(), las::GpsTimeType::Standard);
    // Adjusted standard GPS time: GPS seconds − 1e9; the first packet is at
    // 164.473 s past 22:00 UTC.
    let expected = 1_355_263_200.0 + 164.473_090 - 315_964_800.0 + 16.0 - 1.0e9;
    let first = cloud
        .iter()
        .map(|p| p.gps_time.unwrap())
        .fold(f64::INFINITY, f64::min);
    assert!((first - expected).abs() < 1e-4, "{first} vs {expected}");
}

#[test]
fn shipped_fixture_decodes_with_absolute_time() {
    let dir = temp_dir();
    let out = dir.path().join("room.laz");
    let s = decode_json(&fixture("vlp16_room.pcap"), &out, &[]);
    assert_eq!(s["model"], "VLP-16");
    assert_eq!(s["packets"], 75);
    assert_eq!(s["time"]["kind"], "gps");
    assert_eq!(s["time"]["hour_start_unix_s"], 1_715_940_000.0);
    assert_eq!(s["time"]["leap_seconds"], 18);
    let (header, cloud) = read_cloud(&out);
    assert!(header.point_format().is_compressed);
    assert_eq!(cloud.len() as u64, s["points_out"].as_u64().unwrap());
    // Every firing of the closed room returns: no zero distances.
    assert_eq!(s["dropped"]["zero_distance"], 0);
    assert_eq!(cloud.len(), 75 * 384);
}

#[test]
fn range_limits_drop_and_count() {
    let dir = temp_dir();
    let out = dir.path().join("r.las");
    let s = decode_json(
        &fixture("vlp16_room.pcap"),
        &out,
        &["--min-range", "2", "--max-range", "5"],
    );
    let kept = s["points_out"].as_u64().unwrap();
    let dropped = s["dropped"]["out_of_range"].as_u64().unwrap();
    assert_eq!(kept + dropped, 75 * 384);
    assert!(kept > 0 && dropped > 0);
    let (_, cloud) = read_cloud(&out);
    for p in &cloud {
        let r = (p.x * p.x + p.y * p.y + p.z * p.z).sqrt();
        assert!((1.98..=5.02).contains(&r), "range {r}");
    }
}

#[test]
fn usage_errors_exit_2_runtime_errors_exit_1_and_leave_no_file() {
    assert_eq!(run(&["decode"]).status.code(), Some(2));
    assert_eq!(
        run(&["decode", "x.pcap", "-o", "y.las", "--return", "middle"])
            .status
            .code(),
        Some(2)
    );
    let dir = temp_dir();
    let out = dir.path().join("none.las");
    let missing = run(&["decode", "/nonexistent.pcap", "-o", out.to_str().unwrap()]);
    assert_eq!(missing.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&missing.stderr).contains("/nonexistent.pcap"));
    // Not a capture: the error names the file.
    let bogus = dir.path().join("bogus.pcap");
    std::fs::write(&bogus, b"this is not a capture at all").unwrap();
    let bad = run(&[
        "decode",
        bogus.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(bad.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&bad.stderr).contains("bogus.pcap"));
    assert!(!out.exists());
    assert_eq!(
        std::fs::read_dir(dir.path()).unwrap().count(),
        1,
        "no partial output left behind"
    );
}

#[test]
fn truncated_capture_decodes_what_came_before_and_says_so() {
    let dir = temp_dir();
    let bytes = std::fs::read(fixture("vlp16_room.pcap")).unwrap();
    let cut = dir.path().join("cut.pcap");
    std::fs::write(&cut, &bytes[..bytes.len() - 500]).unwrap();
    let out = dir.path().join("cut.las");
    let result = run(&[
        "decode",
        cut.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]);
    let s = json_stdout(&result);
    assert_eq!(s["packets"], 74);
    assert!(
        s["container_error"].as_str().unwrap().contains("truncated"),
        "{s}"
    );
}

#[test]
fn shipped_room_points_lie_on_the_room_to_the_format_quantisation() {
    let dir = temp_dir();
    let out = dir.path().join("room.las");
    decode_json(&fixture("vlp16_room.pcap"), &out, &[]);
    let (_, cloud) = read_cloud(&out);
    // Distance from a point to the nearest surface of the room or the pillar.
    let surface_distance = |p: [f64; 3]| -> f64 {
        let (lo, hi) = ([-4.0, -3.0, -1.2], [6.0, 5.0, 1.8]);
        let mut d = f64::INFINITY;
        for a in 0..3 {
            d = d.min((p[a] - lo[a]).abs()).min((p[a] - hi[a]).abs());
        }
        let (plo, phi) = ([1.5, -1.0, -1.2], [2.1, -0.4, 1.8]);
        let outside: f64 = (0..3)
            .map(|a| (plo[a] - p[a]).max(0.0).max(p[a] - phi[a]).powi(2))
            .sum::<f64>()
            .sqrt();
        d.min(outside)
    };
    let errors: Vec<f64> = cloud
        .iter()
        .map(|p| surface_distance([p.x, p.y, p.z]))
        .collect();
    let rms = (errors.iter().map(|e| e * e).sum::<f64>() / errors.len() as f64).sqrt();
    let max = errors.iter().cloned().fold(0.0, f64::max);
    println!(
        "room: {} points, RMS {:.3} mm, max {:.3} mm",
        errors.len(),
        rms * 1e3,
        max * 1e3
    );
    // 2 mm range units (±1 mm) and 1 mm LAS scale (±0.5 mm per axis).
    assert!(rms < 1.0e-3, "RMS {rms}");
    assert!(max < 2.5e-3, "max {max}");
}

#[test]
fn ros2_bag_gives_the_same_points_as_the_pcap() {
    let dir = temp_dir();
    let (a, b) = (dir.path().join("pcap.las"), dir.path().join("bag.las"));
    let sa = decode_json(&fixture("velodyne/vlp16_dual.pcap"), &a, &[]);
    let sb = decode_json(&fixture("velodyne/vlp16_dual_ros2.mcap"), &b, &[]);
    assert_eq!(sb["container"], "mcap");
    assert_eq!(sa["points_out"], sb["points_out"]);
    let (ca, cb) = (read_cloud(&a).1, read_cloud(&b).1);
    assert!(
        ca.iter()
            .zip(&cb)
            .all(|(p, q)| (p.x, p.y, p.z, p.gps_time) == (q.x, q.y, q.z, q.gps_time))
    );
}
