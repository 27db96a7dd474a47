//! `replay` into loopback UDP and pseudo-terminals while `record` runs: the
//! recording must hold every message of the simulated session byte for
//! byte, none lost, with host times that never go back; a killed recorder
//! leaves a readable file; rotated files together hold every message once;
//! an Ibeo LUX served over TCP is recorded message for message.

use std::collections::BTreeMap;
use std::fs::File;
use std::io::{BufRead, BufReader, Read, Write};
use std::os::fd::OwnedFd;
use std::path::{Path, PathBuf};
use std::process::{Child, Stdio};
use std::time::Duration;

use crate::support::{binary, fixture, json_stdout, peer_python, run, temp_dir};

/// Messages by topic: (bytes, log time ns), in file order.
type Streams = BTreeMap<String, Vec<(Vec<u8>, u64)>>;

fn read_streams(paths: &[PathBuf]) -> Streams {
    let mut out = Streams::new();
    for path in paths {
        let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
        let mut reader = sensors::mcap::SessionReader::new(&bytes).expect("an MCAP file");
        while let Some(m) = reader.next_message() {
            out.entry(m.channel.topic.clone())
                .or_default()
                .push((m.data.to_vec(), m.log_time_ns));
        }
    }
    out
}

/// A pseudo-terminal in raw mode: the master, the slave (kept open so its
/// settings stay), and the slave's path.
fn raw_pty() -> (File, OwnedFd, PathBuf) {
    use rustix::pty::{OpenptFlags, grantpt, openpt, ptsname, unlockpt};
    let master = openpt(OpenptFlags::RDWR | OpenptFlags::NOCTTY).expect("openpt");
    grantpt(&master).expect("grantpt");
    unlockpt(&master).expect("unlockpt");
    let name = ptsname(&master, Vec::new()).expect("ptsname");
    let path = PathBuf::from(name.to_str().expect("UTF-8 pty name"));
    let slave: OwnedFd = std::fs::OpenOptions::new()
        .read(true)
        .write(true)
        .open(&path)
        .expect("open the pty slave")
        .into();
    let mut termios = rustix::termios::tcgetattr(&slave).expect("tcgetattr");
    termios.make_raw();
    rustix::termios::tcsetattr(&slave, rustix::termios::OptionalActions::Now, &termios)
        .expect("tcsetattr");
    (File::from(master), slave, path)
}

/// A serial link as `socat` makes one: what is written to one pty's slave
/// comes out of the other pty's slave. Returns (write end, read end) paths.
fn serial_link(keep: &mut Vec<OwnedFd>) -> (PathBuf, PathBuf) {
    let (mut from_master, from_slave, from_path) = raw_pty();
    let (mut to_master, to_slave, to_path) = raw_pty();
    keep.push(from_slave);
    keep.push(to_slave);
    std::thread::spawn(move || {
        let mut buffer = [0u8; 4096];
        while let Ok(n) = from_master.read(&mut buffer) {
            if n == 0 || to_master.write_all(&buffer[..n]).is_err() {
                break;
            }
        }
    });
    (from_path, to_path)
}

fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .and_then(|s| s.local_addr())
        .expect("a free port")
        .port()
}

struct Recording {
    summary: serde_json::Value,
    replay: serde_json::Value,
}

/// How the recorder is ended.
#[derive(Clone, Copy, PartialEq)]
enum Ending {
    /// SIGTERM after the replay has finished.
    Terminate,
    /// SIGKILL this long after the replay started.
    Kill(Duration),
}

fn send_signal(child: &Child, signal: &str) {
    let status = std::process::Command::new("kill")
        .args([signal, &child.id().to_string()])
        .status()
        .expect("kill runs");
    assert!(status.success());
}

/// Records a replay of `session` (IMU and GNSS through pseudo-terminals).
fn record_replay(
    session: &Path,
    rig: &Path,
    output: &Path,
    speed: &str,
    extra: &[&str],
    ending: Ending,
) -> Recording {
    let lidar = free_udp_port();
    let position = free_udp_port();
    let mut keep = Vec::new();
    let (imu_out, imu_in) = serial_link(&mut keep);
    let (gnss_out, gnss_in) = serial_link(&mut keep);
    let lidar_addr = format!("127.0.0.1:{lidar}");
    let position_addr = format!("127.0.0.1:{position}");
    let mut recorder = binary()
        .args(["record", "--rig"])
        .arg(rig)
        .arg("-o")
        .arg(output)
        .args(["--lidar-udp", &lidar_addr, "--position-udp", &position_addr])
        .arg("--imu-serial")
        .arg(&imu_in)
        .arg("--gnss-serial")
        .arg(&gnss_in)
        .args(["--json", "--status-interval", "0.2"])
        .args(extra)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("record starts");
    let mut lines = BufReader::new(recorder.stdout.take().expect("stdout")).lines();
    let started = lines.next().expect("a first line").expect("text");
    assert!(started.contains("\"started\""), "{started}");
    let collector = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());

    let replay = binary()
        .args(["replay", "--json", "--speed", speed])
        .arg(session)
        .args(["--lidar-udp", &lidar_addr, "--position-udp", &position_addr])
        .arg("--imu-serial")
        .arg(&imu_out)
        .arg("--gnss-serial")
        .arg(&gnss_out)
        .stdout(Stdio::piped())
        .spawn()
        .expect("replay starts");
    if let Ending::Kill(after) = ending {
        std::thread::sleep(after);
        recorder.kill().expect("SIGKILL");
    }
    let replay_out = replay.wait_with_output().expect("replay runs");
    let replay = json_stdout(&replay_out);
    if ending == Ending::Terminate {
        // Let the last bytes cross the pty link, then stop like Ctrl-C would.
        std::thread::sleep(Duration::from_millis(500));
        send_signal(&recorder, "-TERM");
    }
    let status = recorder.wait().expect("record ends");
    let mut stderr = String::new();
    if let Some(mut e) = recorder.stderr.take() {
        let _ = e.read_to_string(&mut stderr);
    }
    let lines = collector.join().expect("collector");
    if ending == Ending::Terminate {
        assert!(status.success(), "record failed: {status:?}\n{stderr}");
    }
    let summary = lines
        .iter()
        .rev()
        .find(|l| l.contains("\"finished\""))
        .map(|l| serde_json::from_str(l).expect("JSON summary"))
        .unwrap_or(serde_json::Value::Null);
    drop(keep);
    Recording { summary, replay }
}

fn simulate(dir: &Path, dual: bool, duration_s: f64) -> (PathBuf, PathBuf) {
    let mut scene = std::fs::read_to_string(fixture("scenes/short_straight.toml")).expect("scene");
    if dual {
        scene.push_str("\n[lidar]\nreturn_mode = \"dual\"\n");
    }
    let scene_path = dir.join("scene.toml");
    std::fs::write(&scene_path, scene).expect("write scene");
    let sim = dir.join("sim");
    let out = run(&[
        "simulate",
        scene_path.to_str().expect("path"),
        "-o",
        sim.to_str().expect("path"),
        "--duration",
        &duration_s.to_string(),
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    (sim.join("session.mcap"), sim.join("rig.toml"))
}

/// Every message of the original, byte for byte, in order; host times never go back.
fn assert_identical(original: &Streams, recorded: &Streams) {
    assert_eq!(
        original.keys().collect::<Vec<_>>(),
        recorded.keys().collect::<Vec<_>>(),
        "topics"
    );
    for (topic, messages) in original {
        let got = &recorded[topic];
        assert_eq!(got.len(), messages.len(), "{topic}: message count");
        for (i, ((a, _), (b, _))) in messages.iter().zip(got).enumerate() {
            assert!(a == b, "{topic}: message {i} differs");
        }
        assert!(
            got.windows(2).all(|w| w[0].1 <= w[1].1),
            "{topic}: host times go back"
        );
    }
}

fn check_summary(r: &Recording, data_packets: usize) {
    let s = &r.summary;
    eprintln!(
        "record: {} messages, {:.0} messages/s, CPU {:.1} %, replay {:.0} messages/s",
        s["messages"],
        s["messages_per_s"].as_f64().unwrap_or(0.0),
        s["cpu_percent"].as_f64().unwrap_or(f64::NAN),
        r.replay["messages_per_s"].as_f64().unwrap_or(0.0)
    );
    assert!(s["cpu_percent"].is_number(), "CPU use reported: {s}");
    assert_eq!(s["velodyne"]["packets"], data_packets);
    assert_eq!(s["velodyne"]["lost_packets"], 0);
    assert_eq!(s["queue_overflows"], 0);
    assert_eq!(r.replay["send_errors"], 0);
    for (name, source) in s["sources"].as_object().expect("sources") {
        assert_eq!(source["bad_checksums"], 0, "{name}");
        assert_eq!(source["skipped_bytes"], 0, "{name}");
    }
}

/// The official Python reader opens the file and finds the same messages.
fn python_check(test: &str, path: &Path, streams: &Streams, rig: &Path) {
    let Some(python) = peer_python(test) else {
        return;
    };
    let expect: serde_json::Map<String, serde_json::Value> = streams
        .iter()
        .map(|(topic, m)| {
            let bytes: usize = m.iter().map(|(d, _)| d.len()).sum();
            let sum: u64 = m
                .iter()
                .flat_map(|(d, _)| d.iter().map(|&b| u64::from(b)))
                .sum();
            (topic.clone(), serde_json::json!([m.len(), bytes, sum]))
        })
        .collect();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../tests/python/check_mcap.py"
    );
    let out = std::process::Command::new(python)
        .arg(script)
        .arg(path)
        .arg(serde_json::Value::Object(expect).to_string())
        .arg(std::fs::read_to_string(rig).expect("rig"))
        .output()
        .expect("python runs");
    assert!(
        out.status.success(),
        "check_mcap.py: {}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
}

#[test]
fn record_at_real_rate_holds_every_message_byte_identical() {
    let dir = temp_dir();
    let (session, rig) = simulate(dir.path(), false, 1.0);
    let output = dir.path().join("rec.mcap");
    let r = record_replay(&session, &rig, &output, "1", &[], Ending::Terminate);
    let original = read_streams(&[session]);
    let recorded = read_streams(std::slice::from_ref(&output));
    assert_identical(&original, &recorded);
    check_summary(&r, original["/lidar/velodyne/data"].len());
    // The rig is embedded byte for byte.
    let bytes = std::fs::read(&output).expect("output");
    let index = sensors::mcap::SessionIndex::scan(&bytes).expect("index");
    assert!(index.complete);
    assert_eq!(
        index.rig_toml(),
        Some(std::fs::read_to_string(&rig).expect("rig").as_str())
    );
    python_check("record_real_rate", &output, &recorded, &rig);
}

#[test]
fn record_dual_return_at_4x_loses_nothing() {
    let dir = temp_dir();
    let (session, rig) = simulate(dir.path(), true, 2.0);
    let output = dir.path().join("rec.mcap");
    let r = record_replay(&session, &rig, &output, "4", &[], Ending::Terminate);
    let original = read_streams(&[session]);
    let data = original["/lidar/velodyne/data"].len();
    // Dual return: about 1508 packets per second, 6000 per second at 4×.
    assert!(data > 2900, "{data} data packets");
    assert_identical(&original, &read_streams(std::slice::from_ref(&output)));
    check_summary(&r, data);
    python_check(
        "record_dual_4x",
        &output,
        &read_streams(std::slice::from_ref(&output)),
        &rig,
    );
}

#[test]
fn rotated_files_together_hold_every_message_once() {
    let dir = temp_dir();
    let (session, rig) = simulate(dir.path(), true, 2.0);
    let output = dir.path().join("rot.mcap");
    let r = record_replay(
        &session,
        &rig,
        &output,
        "4",
        &["--rotate-size", "0.1"],
        Ending::Terminate,
    );
    let files: Vec<PathBuf> = r.summary["files"]
        .as_array()
        .expect("files")
        .iter()
        .map(|f| PathBuf::from(f["path"].as_str().expect("path")))
        .collect();
    assert!(files.len() >= 3, "{files:?}");
    for (i, f) in files.iter().enumerate() {
        assert_eq!(f, &dir.path().join(format!("rot_{i:03}.mcap")));
        let bytes = std::fs::read(f).expect("file");
        let index = sensors::mcap::SessionIndex::scan(&bytes).expect("index");
        assert!(
            index.complete && index.rig_toml().is_some(),
            "{}",
            f.display()
        );
    }
    assert_identical(&read_streams(&[session]), &read_streams(&files));
}

#[test]
fn a_killed_recorder_leaves_a_readable_file() {
    let dir = temp_dir();
    let (session, rig) = simulate(dir.path(), false, 2.0);
    let output = dir.path().join("killed.mcap");
    record_replay(
        &session,
        &rig,
        &output,
        "1",
        &[],
        Ending::Kill(Duration::from_millis(1300)),
    );
    // Never renamed: the file in progress is what is left.
    assert!(!output.exists());
    let partial = dir.path().join("killed.mcap.part");
    let info = json_stdout(&run(&["info", "--json", partial.to_str().expect("path")]));
    let report = &info["inputs"][0];
    let report = if report.is_null() { &info } else { report };
    assert_eq!(report["complete"], false, "{info}");
    assert_eq!(report["rig_embedded"], true, "{info}");
    // What was recovered is a prefix of each stream, byte for byte.
    let original = read_streams(&[session]);
    let recovered = read_streams(&[partial]);
    let data = recovered.get("/lidar/velodyne/data").map_or(0, Vec::len);
    assert!(
        data > 300,
        "{data} data packets recovered after ~1 s of 2 s"
    );
    assert!(data < original["/lidar/velodyne/data"].len());
    for (topic, got) in &recovered {
        let want = &original[topic];
        assert!(got.len() <= want.len());
        for (i, ((a, _), (b, _))) in got.iter().zip(want).enumerate() {
            assert!(a == b, "{topic}: message {i} differs");
        }
    }
    assert_eq!(
        report["frames"],
        recovered.values().map(Vec::len).sum::<usize>()
    );
}

#[test]
fn live_georef_at_real_rate_equals_convert_on_the_recorded_session() {
    let g = live_georef_equals_convert("1", 3.0);
    // Written as it went: the trajectory grew several times while recording.
    assert!(g["trajectory_rebuilds"].as_u64().unwrap_or(0) >= 3, "{g}");
}

#[test]
fn live_georef_dual_return_at_4x_equals_convert() {
    live_georef_equals_convert("4", 3.0);
}

/// `record --georef` while a dual-return session is replayed at `speed`:
/// the live cloud equals `convert --session` on the recorded file, point by
/// point (same order, same coordinates and attributes), and byte for byte.
fn live_georef_equals_convert(speed: &str, duration_s: f64) -> serde_json::Value {
    let dir = temp_dir();
    let (session, rig) = simulate(dir.path(), true, duration_s);
    let output = dir.path().join("rec.mcap");
    let live = dir.path().join("live.laz");
    let r = record_replay(
        &session,
        &rig,
        &output,
        speed,
        &["--georef", live.to_str().expect("path")],
        Ending::Terminate,
    );
    let original = read_streams(&[session]);
    check_summary(&r, original["/lidar/velodyne/data"].len());
    let g = &r.summary["georef"];
    eprintln!(
        "live georef: {} points, latency mean {} s max {} s, {} rebuilds",
        g["points_out"], g["latency_s"]["mean"], g["latency_s"]["max"], g["trajectory_rebuilds"]
    );
    assert_eq!(g["equals_convert"], true, "{g}");
    assert!(g["error"].is_null(), "{g}");

    let later = dir.path().join("later.laz");
    let converted = json_stdout(&run(&[
        "convert",
        "--rig",
        rig.to_str().expect("path"),
        "--session",
        output.to_str().expect("path"),
        "-o",
        later.to_str().expect("path"),
        "--json",
    ]));
    assert_eq!(g["points_out"], converted["points_out"]);
    assert_eq!(g["dropped"], converted["dropped"]);
    let (live_header, live_points) = crate::support::read_cloud(&live);
    let (header, points) = crate::support::read_cloud(&later);
    assert!(points.len() > 100_000, "{} points", points.len());
    assert_eq!(live_points.len(), points.len());
    for (i, (a, b)) in live_points.iter().zip(&points).enumerate() {
        assert!(a == b, "point {i}: live {a:?}, convert {b:?}");
    }
    assert_eq!(live_header.bounds(), header.bounds());
    assert!(
        std::fs::read(&live).expect("live") == std::fs::read(&later).expect("later"),
        "the two files differ"
    );
    g.clone()
}

/// A simulated LUX session replayed with the LUX on TCP (as the sensor
/// serves port 12002) and IMU/GNSS on pseudo-terminals while `record
/// --lidar-tcp` runs: every `/lidar/ibeo` message arrives byte for byte, in
/// order, none lost, nothing skipped, and `convert --session` reads the
/// recording.
#[test]
fn record_a_lux_over_tcp_holds_every_ibeo_message_and_converts() {
    let dir = temp_dir();
    let sim = dir.path().join("sim");
    let out = run(&[
        "simulate",
        fixture("scenes/lux_street.toml").to_str().expect("path"),
        "-o",
        sim.to_str().expect("path"),
        "--duration",
        "1",
    ]);
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let session = sim.join("session.mcap");
    let rig = sim.join("rig_lux.toml");
    let output = dir.path().join("lux.mcap");
    let mut keep = Vec::new();
    let (imu_out, imu_in) = serial_link(&mut keep);
    let (gnss_out, gnss_in) = serial_link(&mut keep);
    // The Velodyne streams of the session go to sockets nobody reads.
    let sink_data = std::net::UdpSocket::bind("127.0.0.1:0").expect("UDP");
    let sink_position = std::net::UdpSocket::bind("127.0.0.1:0").expect("UDP");
    let lux_port = std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .expect("a free port")
        .port();
    let lux_addr = format!("127.0.0.1:{lux_port}");
    let mut replay = binary()
        .args(["replay", "--json", "--speed", "1"])
        .arg(&session)
        .arg("--lidar-udp")
        .arg(sink_data.local_addr().expect("addr").to_string())
        .arg("--position-udp")
        .arg(sink_position.local_addr().expect("addr").port().to_string())
        .arg("--imu-serial")
        .arg(&imu_out)
        .arg("--gnss-serial")
        .arg(&gnss_out)
        .args(["--lidar-tcp", &lux_addr])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("replay starts");
    let mut replay_err = BufReader::new(replay.stderr.take().expect("stderr")).lines();
    let waiting = replay_err.next().expect("a line").expect("text");
    assert!(waiting.contains("waiting for a LiDAR client"), "{waiting}");
    let replay_err =
        std::thread::spawn(move || replay_err.map_while(Result::ok).collect::<Vec<_>>());

    let mut recorder = binary()
        .args(["record", "--rig"])
        .arg(&rig)
        .arg("-o")
        .arg(&output)
        .args(["--lidar-tcp", &lux_addr])
        .arg("--imu-serial")
        .arg(&imu_in)
        .arg("--gnss-serial")
        .arg(&gnss_in)
        .args(["--json", "--status-interval", "0.2"])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("record starts");
    let mut lines = BufReader::new(recorder.stdout.take().expect("stdout")).lines();
    let started = lines.next().expect("a first line").expect("text");
    assert!(started.contains("\"started\""), "{started}");
    assert!(started.contains("Tcp"), "{started}");
    let collector = std::thread::spawn(move || lines.map_while(Result::ok).collect::<Vec<_>>());
    let replay_out = replay.wait_with_output().expect("replay runs");
    let replay_json = json_stdout(&replay_out);
    assert_eq!(replay_json["send_errors"], 0, "{:?}", replay_err.join());
    std::thread::sleep(Duration::from_millis(500));
    send_signal(&recorder, "-TERM");
    let status = recorder.wait().expect("record ends");
    let mut stderr = String::new();
    if let Some(mut e) = recorder.stderr.take() {
        let _ = e.read_to_string(&mut stderr);
    }
    assert!(status.success(), "record failed: {status:?}\n{stderr}");
    let lines = collector.join().expect("collector");
    drop(keep);
    let summary: serde_json::Value = lines
        .iter()
        .rev()
        .find(|l| l.contains("\"finished\""))
        .map(|l| serde_json::from_str(l).expect("JSON summary"))
        .expect("a summary");
    let statuses: Vec<serde_json::Value> = lines
        .iter()
        .filter(|l| l.contains("\"status\""))
        .map(|l| serde_json::from_str(l).expect("JSON status"))
        .collect();

    // The session's LUX, IMU and GNSS streams, and nothing of the Velodyne.
    let mut original = read_streams(&[session]);
    original.retain(|topic, _| !topic.starts_with("/lidar/velodyne"));
    let recorded = read_streams(std::slice::from_ref(&output));
    let lux = &original["/lidar/ibeo"];
    assert!(lux.len() >= 10, "{} LUX messages", lux.len());
    assert_identical(&original, &recorded);

    // The summary counts the scans (independently: parsed here) and no skips.
    let scans = lux
        .iter()
        .filter(|(m, _)| {
            ibeo::Message::parse(m, 0)
                .expect("an Ibeo message")
                .data_type()
                == ibeo::data_type::SCAN
        })
        .count();
    assert!(scans >= 10, "{scans} scans");
    eprintln!(
        "record LUX: {} ibeo messages, {} scans, {:.1} scans/s, summary {}",
        lux.len(),
        scans,
        summary["ibeo"]["scans_per_s"].as_f64().unwrap_or(f64::NAN),
        summary["ibeo"]
    );
    assert_eq!(summary["ibeo"]["scans"], scans, "{summary}");
    assert_eq!(summary["ibeo"]["bad_messages"], 0, "{summary}");
    assert_eq!(
        summary["streams"]["ibeo"]["messages"],
        lux.len(),
        "{summary}"
    );
    assert_eq!(summary["velodyne"]["packets"], 0, "{summary}");
    assert_eq!(summary["queue_overflows"], 0, "{summary}");
    let source = &summary["sources"]["lidar"];
    assert_eq!(source["messages"], lux.len(), "{summary}");
    assert_eq!(source["skipped_bytes"], 0, "{summary}");
    assert_eq!(source["rejected_frames"], 0, "{summary}");
    assert!(
        statuses
            .iter()
            .any(|s| s["lux_scans_per_s"].as_f64().unwrap_or(0.0) > 0.0),
        "a status line shows the scan rate: {statuses:?}"
    );

    // convert reads the recorded session with the LUX rig.
    let cloud = dir.path().join("lux.las");
    let converted = json_stdout(&run(&[
        "convert",
        "--rig",
        rig.to_str().expect("path"),
        "--session",
        output.to_str().expect("path"),
        "-o",
        cloud.to_str().expect("path"),
        "--json",
    ]));
    let (_, points) = crate::support::read_cloud(&cloud);
    assert!(points.len() > 1000, "{} points", points.len());
    assert_eq!(converted["points_out"], points.len(), "{converted}");
}
