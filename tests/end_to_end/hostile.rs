//! Hostile input and misuse (issue 16): outputs over inputs, temporary
//! files left behind, usage errors that exited 1.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::{Output, Stdio};
use std::time::{Duration, Instant};

use crate::support::{binary, fixture, json_stdout, run, temp_dir};

fn s(p: &Path) -> &str {
    p.to_str().expect("utf-8 path")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// The names in `dir`.
fn names(dir: &Path) -> BTreeSet<String> {
    std::fs::read_dir(dir)
        .expect("read dir")
        .map(|e| e.expect("entry").file_name().to_string_lossy().into_owned())
        .collect()
}

/// A 0.3 s simulated drive into `dir`: (rig, session).
fn drive(dir: &Path, duration: &str) -> (PathBuf, PathBuf) {
    json_stdout(&run(&[
        "simulate",
        s(&fixture("scenes/short_straight.toml")),
        "-o",
        s(dir),
        "--duration",
        duration,
        "--no-truth-points",
        "--json",
    ]));
    (dir.join("rig.toml"), dir.join("session.mcap"))
}

/// Exit 2 naming both paths, and `protected` byte for byte as before.
fn assert_refused(out: &Output, named: &[&Path], protected: &Path, before: &[u8]) {
    let err = stderr(out);
    assert_eq!(out.status.code(), Some(2), "{err}");
    assert!(err.contains("same file"), "{err}");
    for p in named {
        assert!(err.contains(s(p)), "{} not named: {err}", p.display());
    }
    assert_eq!(
        std::fs::read(protected).expect("still there"),
        before,
        "{err}"
    );
}

#[test]
fn output_over_an_input_is_accepted() {
    let dir = temp_dir();
    let d = dir.path();
    let (rig, session) = drive(d, "0.3");
    let session_bytes = std::fs::read(&session).unwrap();
    let rig_bytes = std::fs::read(&rig).unwrap();
    // convert -o over the session it reads.
    let out = run(&[
        "convert",
        "--rig",
        s(&rig),
        "--session",
        s(&session),
        "-o",
        s(&session),
    ]);
    assert_refused(&out, &[&session], &session, &session_bytes);
    // --trajectory-out over the rig, the session, the GNSS log.
    let cloud = d.join("c.laz");
    for victim in [&rig, &session] {
        let before = std::fs::read(victim).unwrap();
        let out = run(&[
            "convert",
            "--rig",
            s(&rig),
            "--session",
            s(&session),
            "-o",
            s(&cloud),
            "--trajectory-out",
            s(victim),
        ]);
        assert_refused(&out, &[victim], victim, &before);
    }
    let gnss = d.join("gnss.sbp");
    let gnss_bytes = std::fs::read(&gnss).unwrap();
    let out = run(&[
        "convert",
        "--rig",
        s(&rig),
        "--lidar",
        s(&d.join("lidar.pcap")),
        "--imu",
        s(&d.join("imu.mip")),
        "--gnss",
        s(&gnss),
        "-o",
        s(&cloud),
        "--trajectory-out",
        s(&gnss),
    ]);
    assert_refused(&out, &[&gnss], &gnss, &gnss_bytes);
    // Two outputs on one file.
    let out = run(&[
        "convert",
        "--rig",
        s(&rig),
        "--session",
        s(&session),
        "-o",
        s(&cloud),
        "--trajectory-out",
        s(&cloud),
    ]);
    assert_eq!(out.status.code(), Some(2), "{}", stderr(&out));
    assert!(!cloud.exists());
    assert_eq!(std::fs::read(&rig).unwrap(), rig_bytes);

    // A real cloud: filter and quicklook over it, by another spelling and a hard link.
    let las = d.join("small.las");
    json_stdout(&run(&[
        "convert",
        "--rig",
        s(&rig),
        "--session",
        s(&session),
        "-o",
        s(&las),
        "--json",
    ]));
    let las_bytes = std::fs::read(&las).unwrap();
    let link = d.join("link.las");
    std::fs::hard_link(&las, &link).unwrap();
    let out = run(&["filter", s(&las), "-o", s(&las), "--voxel", "0.1"]);
    assert_refused(&out, &[&las], &las, &las_bytes);
    let out = binary()
        .current_dir(d)
        .args(["filter", "small.las", "-o", "./small.las", "--voxel", "0.1"])
        .output()
        .unwrap();
    assert_refused(&out, &[Path::new("./small.las")], &las, &las_bytes);
    let out = run(&["filter", s(&las), "-o", s(&link), "--voxel", "0.1"]);
    assert_refused(&out, &[&las, &link], &las, &las_bytes);
    let out = run(&["quicklook", s(&las), "-o", s(&las)]);
    assert_refused(&out, &[&las], &las, &las_bytes);
    // decode L.pcap -o L.pcap.
    let pcap = d.join("L.pcap");
    std::fs::copy(fixture("vlp16_room.pcap"), &pcap).unwrap();
    let pcap_bytes = std::fs::read(&pcap).unwrap();
    let out = run(&["decode", s(&pcap), "-o", s(&pcap)]);
    assert_refused(&out, &[&pcap], &pcap, &pcap_bytes);
}

#[test]
fn filtered_convert_deletes_a_users_unfiltered_file() {
    let dir = temp_dir();
    let d = dir.path();
    let (rig, session) = drive(d, "0.3");
    let users = d.join("c.laz.unfiltered.laz");
    std::fs::write(&users, b"the user's own file").unwrap();
    let before = names(d);
    let cloud = d.join("c.laz");
    let report = json_stdout(&run(&[
        "convert",
        "--rig",
        s(&rig),
        "--session",
        s(&session),
        "-o",
        s(&cloud),
        "--voxel",
        "0.1",
        "--json",
    ]));
    assert!(report["points_out"].as_u64().unwrap() > 0);
    assert_eq!(std::fs::read(&users).unwrap(), b"the user's own file");
    let mut expected = before;
    expected.insert("c.laz".into());
    assert_eq!(names(d), expected, "nothing else left beside the output");
}

#[test]
fn usage_errors_exit_1() {
    let dir = temp_dir();
    let d = dir.path();
    let room = fixture("vlp16_room.pcap");
    let las = d.join("room.las");
    json_stdout(&run(&["decode", s(&room), "-o", s(&las), "--json"]));
    let rig = d.join("rig.toml");
    std::fs::write(&rig, "[lidar]\nmodel = \"VLP-16\"\n").unwrap();
    let empty_rig = d.join("empty.toml");
    std::fs::write(&empty_rig, "").unwrap();
    let out_las = d.join("out.las");
    let cases: Vec<Vec<&str>> = vec![
        vec!["filter", s(&las), "-o", s(&out_las), "--voxel", "0"],
        vec![
            "decode",
            s(&room),
            "-o",
            s(&out_las),
            "--min-range",
            "10",
            "--max-range",
            "5",
        ],
        vec!["decode", s(&room), "-o", s(&out_las), "--model", "VLP-64"],
        vec![
            "decode",
            s(&room),
            "-o",
            s(&out_las),
            "--leap-seconds",
            "1000",
        ],
        vec!["decode", s(&room), "-o", "out.txt"],
        vec!["filter", s(&las), "-o", "out.txt", "--voxel", "0.1"],
        vec!["quicklook", s(&las), "-o", "q.png", "--width", "0"],
        vec!["quicklook", s(&las), "-o", "q.txt"],
        vec![
            "record",
            "--rig",
            s(&rig),
            "-o",
            "S.mcap",
            "--duration",
            "0",
        ],
    ];
    for args in &cases {
        let out = binary().current_dir(d).args(args).output().unwrap();
        assert_eq!(out.status.code(), Some(2), "{args:?}: {}", stderr(&out));
        assert!(
            !d.join("out.txt").exists()
                && !d.join("S.mcap").exists()
                && !d.join("S.mcap.part").exists()
        );
    }
    let out = binary()
        .current_dir(d)
        .args(["decode", s(&room), "-o", "out.txt"])
        .output()
        .unwrap();
    let err = stderr(&out);
    assert!(err.contains(".las") && err.contains(".laz"), "{err}");
    // An empty rig file is an error naming it.
    let out = run(&[
        "convert",
        "--rig",
        s(&empty_rig),
        "--lidar",
        s(&room),
        "--imu",
        s(&room),
        "--gnss",
        s(&room),
        "-o",
        s(&out_las),
    ]);
    assert_ne!(out.status.code(), Some(0));
    assert!(stderr(&out).contains("empty.toml:1:1"), "{}", stderr(&out));
}

/// `sh -c 'trap "" XFSZ; ulimit -f BLOCKS; exec …'`: writes past the limit
/// fail with EFBIG, a portable stand-in for a full disk.
fn run_with_file_limit(blocks: u32, args: &[&str]) -> Output {
    let bin = env!("CARGO_BIN_EXE_lidar-georef");
    std::process::Command::new("sh")
        .arg("-c")
        .arg(format!(
            "trap '' XFSZ; ulimit -f {blocks}; exec \"$0\" \"$@\""
        ))
        .arg(bin)
        .args(args)
        .output()
        .expect("sh runs")
}

#[test]
fn temporary_files_left_behind_on_a_full_disk() {
    let dir = temp_dir();
    let d = dir.path();
    let (rig, session) = drive(d, "0.3");
    let las = d.join("small.las");
    json_stdout(&run(&[
        "convert",
        "--rig",
        s(&rig),
        "--session",
        s(&session),
        "-o",
        s(&las),
        "--json",
    ]));
    let before = names(d);
    // quicklook: a 2000-pixel PNG does not fit in 1 KiB.
    let out = run_with_file_limit(
        2,
        &[
            "quicklook",
            s(&las),
            "-o",
            s(&d.join("q.png")),
            "--width",
            "2000",
        ],
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert_eq!(names(d), before, "{}", stderr(&out));
    // convert: the cloud does not fit either.
    let out = run_with_file_limit(
        2,
        &[
            "convert",
            "--rig",
            s(&rig),
            "--session",
            s(&session),
            "-o",
            s(&d.join("c.laz")),
            "--voxel",
            "0.1",
        ],
    );
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert!(
        stderr(&out).contains("no output written"),
        "{}",
        stderr(&out)
    );
    assert_eq!(names(d), before, "{}", stderr(&out));
}

#[test]
fn sigterm_leaves_temporary_files_behind() {
    let dir = temp_dir();
    let d = dir.path();
    let (rig, session) = drive(d, "20");
    let before = names(d);
    let cloud = d.join("c.laz");
    let mut child = binary()
        .args([
            "convert",
            "--rig",
            s(&rig),
            "--session",
            s(&session),
            "-o",
            s(&cloud),
            "--quiet",
            "--trajectory-out",
            s(&d.join("t.csv")),
        ])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for the cloud's partial file, then terminate.
    let started = Instant::now();
    while names(d).len() == before.len() {
        assert!(
            started.elapsed() < Duration::from_secs(120),
            "no partial file appeared"
        );
        if child.try_wait().unwrap().is_some() {
            panic!("convert ended before it could be terminated: make the drive longer");
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let status = std::process::Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(status.success());
    let status = child.wait().unwrap();
    assert_eq!(status.code(), Some(128 + 15));
    assert_eq!(names(d), before);
}

#[test]
fn record_that_fails_to_start_leaves_its_part_file() {
    let dir = temp_dir();
    let d = dir.path();
    let rig = d.join("rig.toml");
    std::fs::write(&rig, "[lidar]\nmodel = \"VLP-16\"\n").unwrap();
    // The LiDAR port is taken.
    let taken = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let addr = taken.local_addr().unwrap().to_string();
    let session = d.join("S.mcap");
    let out = run(&[
        "record",
        "--rig",
        s(&rig),
        "-o",
        s(&session),
        "--lidar-udp",
        &addr,
        "--duration",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    // A missing serial device.
    let out = run(&[
        "record",
        "--rig",
        s(&rig),
        "-o",
        s(&session),
        "--lidar-udp",
        "127.0.0.1:0",
        "--imu-serial",
        s(&d.join("no-such-tty")),
        "--duration",
        "1",
    ]);
    assert_eq!(out.status.code(), Some(1), "{}", stderr(&out));
    assert_eq!(names(d), BTreeSet::from(["rig.toml".to_owned()]));
}

/// Issue 16, item 13: `replay` of a cut session said `replayed 0 messages`
/// (or replayed what it could) with exit 0 and no word of the damage. It
/// now says it as `convert` does: a warning naming the file, the bytes
/// unreadable and where it was cut, with what came before sent; a session
/// cut before its first message is an error.
#[test]
fn replay_of_a_cut_session_says_nothing_of_the_damage() {
    let dir = temp_dir();
    let d = dir.path();
    // 3 s: a few 1 MiB chunks, so that a cut leaves whole chunks before it.
    let (_, session) = drive(d, "3");
    let bytes = std::fs::read(&session).unwrap();
    let sink_data = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let sink_position = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let data_addr = sink_data.local_addr().unwrap().to_string();
    let position_addr = sink_position.local_addr().unwrap().to_string();
    let replay = |path: &Path| {
        run(&[
            "replay",
            "--json",
            "--speed",
            "max",
            s(path),
            "--lidar-udp",
            &data_addr,
            "--position-udp",
            &position_addr,
        ])
    };

    // Whole: no warning, no container error.
    let out = replay(&session);
    let whole = json_stdout(&out);
    assert!(whole["container_error"].is_null(), "{whole}");
    assert!(!stderr(&out).contains("warning"), "{}", stderr(&out));
    let all = whole["messages_sent"].as_u64().unwrap();

    // Cut in the middle: what came before is sent, and the damage is said.
    let cut = d.join("cut.mcap");
    let at = bytes.len() * 6 / 10;
    std::fs::write(&cut, &bytes[..at]).unwrap();
    let out = replay(&cut);
    let report = json_stdout(&out);
    let err = stderr(&out);
    let sent = report["messages_sent"].as_u64().unwrap();
    assert!(sent > 0 && sent < all, "{sent} of {all}");
    let damage = report["container_error"]
        .as_str()
        .expect("the damage in the JSON");
    assert!(damage.contains("damaged"), "{damage}");
    assert!(err.contains("warning") && err.contains(s(&cut)), "{err}");
    assert!(err.contains(damage), "{err}");

    // Cut before the first message: nothing replayed is an error.
    let early = d.join("early.mcap");
    std::fs::write(&early, &bytes[..40]).unwrap();
    let out = replay(&early);
    let err = stderr(&out);
    assert_eq!(out.status.code(), Some(1), "{err}");
    assert!(err.contains(s(&early)), "{err}");
}

/// A port nobody holds now, on 127.0.0.1.
fn free_udp_port() -> u16 {
    std::net::UdpSocket::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

/// Issue 16, item 14: `record` accepted `--position-udp` or `--imu-udp`
/// on the LiDAR data port (the sources split the datagrams), and a second
/// recorder on a port already recording bound it too (SO_REUSEADDR) and
/// took its datagrams. Clashes inside one recorder are a usage error
/// naming both sources; a second recorder fails to bind, exit 1.
#[test]
fn record_accepts_clashing_sockets() {
    let dir = temp_dir();
    let d = dir.path();
    let rig = d.join("rig.toml");
    std::fs::write(&rig, "[lidar]\nmodel = \"VLP-16\"\n").unwrap();
    let data = free_udp_port();
    let data_addr = format!("127.0.0.1:{data}");
    let other = free_udp_port().to_string();
    for clash in [
        vec!["--position-udp", data_addr.as_str()],
        vec![
            "--position-udp",
            other.as_str(),
            "--imu-udp",
            data_addr.as_str(),
        ],
    ] {
        let session = d.join("clash.mcap");
        let mut args = vec!["record", "--rig", s(&rig), "-o", s(&session)];
        args.extend(["--lidar-udp", data_addr.as_str(), "--duration", "1"]);
        args.extend(clash.iter().copied());
        let out = run(&args);
        let err = stderr(&out);
        assert_eq!(out.status.code(), Some(2), "{clash:?}: {err}");
        assert!(
            err.contains("share a port") && err.contains(&data_addr),
            "{err}"
        );
        assert!(!session.exists() && !d.join("clash.mcap.part").exists());
    }

    // A second recorder on the ports the first records on.
    let first_session = d.join("first.mcap");
    let mut first = binary()
        .args(["record", "--rig", s(&rig), "-o", s(&first_session)])
        .args(["--lidar-udp", &data_addr, "--position-udp", &other])
        .args(["--duration", "20", "--json"])
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Until the first has bound its sockets (its session part file appears).
    let started = Instant::now();
    while !d.join("first.mcap.part").exists() && started.elapsed() < Duration::from_secs(20) {
        std::thread::sleep(Duration::from_millis(50));
    }
    std::thread::sleep(Duration::from_millis(300));
    let second = run(&[
        "record",
        "--rig",
        s(&rig),
        "-o",
        s(&d.join("second.mcap")),
        "--lidar-udp",
        &data_addr,
        "--position-udp",
        &other,
        "--duration",
        "1",
    ]);
    let err = stderr(&second);
    first.kill().unwrap();
    first.wait().unwrap();
    assert_eq!(second.status.code(), Some(1), "{err}");
    assert!(err.contains(&data_addr) || err.contains(&other), "{err}");
    assert!(!d.join("second.mcap").exists() && !d.join("second.mcap.part").exists());
}
