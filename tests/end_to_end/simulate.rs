//! `lidar-georef simulate` on the README's first scene.

use crate::support::{fixture, json_stdout, run, temp_dir};

#[test]
fn simulate_short_straight_writes_every_file_and_a_json_summary() {
    let dir = temp_dir();
    let out = dir.path().join("sim");
    let scene = fixture("scenes/short_straight.toml");
    let output = run(&[
        "simulate",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--seed",
        "7",
        "--duration",
        "0.5",
        "--json",
    ]);
    let summary = json_stdout(&output);
    assert_eq!(summary["seed"], 7);
    assert_eq!(summary["duration_s"], 0.5);
    // 0.5 s of VLP-16 single-return packets (1.327104 ms each), 100 Hz IMU, 10 Hz GNSS.
    assert_eq!(summary["lidar_data_packets"], 376);
    assert_eq!(summary["lidar_firings"], 376 * 384);
    assert_eq!(summary["imu_packets"], 50);
    assert_eq!(summary["gnss_epochs"], 5);
    assert_eq!(summary["gnss_frames"], 20);
    assert_eq!(summary["sbet_records"], 101);
    assert_eq!(summary["session_mcap"], true);
    let returns = summary["lidar_returns"].as_u64().unwrap();
    assert!(returns > 376 * 384 / 3, "{returns} returns");
    let files = summary["files"].as_array().unwrap();
    assert_eq!(files.len(), 9);
    for f in files {
        let name = f["name"].as_str().unwrap();
        let len = std::fs::metadata(out.join(name)).unwrap().len();
        assert_eq!(f["bytes"].as_u64().unwrap(), len, "{name}");
    }
    let size = |name: &str| std::fs::metadata(out.join(name)).unwrap().len();
    // pcap: header + per packet (16-byte record header + 42-byte headers + payload).
    let positions = summary["lidar_position_packets"].as_u64().unwrap();
    assert_eq!(
        size("lidar.pcap"),
        24 + 376 * (16 + 42 + 1206) + positions * (16 + 42 + 512)
    );
    assert_eq!(size("truth_points.bin"), returns * 39);
    assert_eq!(size("truth.sbet"), 101 * 136);
    // MIP: Euler (14) + GPS timestamp (14) fields, 4 + 2 framing bytes.
    assert_eq!(size("imu.mip"), 50 * (4 + 14 + 14 + 2));

    // `info` reads the simulated capture back.
    let info = json_stdout(&run(&[
        "info",
        out.join("lidar.pcap").to_str().unwrap(),
        "--json",
    ]));
    assert!(info.to_string().contains("VLP-16"), "{info}");

    // --no-truth-points: the same returns counted, none written, the logs
    // the same bytes.
    let lean = dir.path().join("lean");
    let lean_summary = json_stdout(&run(&[
        "simulate",
        scene.to_str().unwrap(),
        "-o",
        lean.to_str().unwrap(),
        "--seed",
        "7",
        "--duration",
        "0.5",
        "--no-truth-points",
        "--json",
    ]));
    assert_eq!(lean_summary["lidar_returns"], summary["lidar_returns"]);
    assert_eq!(
        std::fs::metadata(lean.join("truth_points.bin"))
            .unwrap()
            .len(),
        0
    );
    for name in ["lidar.pcap", "session.mcap", "imu.mip", "gnss.sbp"] {
        assert!(
            std::fs::read(out.join(name)).unwrap() == std::fs::read(lean.join(name)).unwrap(),
            "{name} differs with --no-truth-points"
        );
    }

    // Human summary without --json; a scene typo is a runtime error (exit 1).
    let human = run(&[
        "simulate",
        scene.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--duration",
        "0.05",
    ]);
    assert!(human.status.success());
    assert!(String::from_utf8_lossy(&human.stdout).contains("data packets"));
    let bad = dir.path().join("bad.toml");
    std::fs::write(
        &bad,
        std::fs::read_to_string(&scene)
            .unwrap()
            .replace("speed_m_s", "speed_ms"),
    )
    .unwrap();
    let failed = run(&[
        "simulate",
        bad.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(failed.status.code(), Some(1));
    assert!(String::from_utf8_lossy(&failed.stderr).contains("speed_ms"));
    // Missing -o: usage error.
    assert_eq!(
        run(&["simulate", scene.to_str().unwrap()]).status.code(),
        Some(2)
    );
}
