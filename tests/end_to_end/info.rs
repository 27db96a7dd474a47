//! `lidar-georef info`: device logs and captures recognised by content, with
//! the counts of PROVENANCE.md and of independent byte-wise scans.

use std::collections::BTreeMap;

use serde_json::Value;

use crate::support::{fixture, json_stdout, run, temp_dir};

fn info_json(relative: &str) -> Value {
    let path = fixture(relative);
    json_stdout(&run(&["info", "--json", path.to_str().unwrap()]))
}

fn read(relative: &str) -> Vec<u8> {
    let path = fixture(relative);
    std::fs::read(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The `messages` object as name → count.
fn messages(report: &Value) -> BTreeMap<String, u64> {
    report["messages"]
        .as_object()
        .expect("messages object")
        .iter()
        .map(|(k, v)| (k.clone(), v.as_u64().expect("count")))
        .collect()
}

/// Independent MIP scan: sync, length, Fletcher-16 over sync..payload; counts
/// the fields of valid packets by `0xSS/0xDD` (upper-case hex).
fn naive_mip_fields(d: &[u8]) -> (u64, BTreeMap<String, u64>) {
    let mut fields = BTreeMap::new();
    let (mut i, mut packets) = (0, 0);
    while i + 6 <= d.len() {
        if d[i] == 0x75 && d[i + 1] == 0x65 {
            let end = i + 4 + d[i + 3] as usize;
            if end + 2 <= d.len() {
                let (mut a, mut b) = (0u8, 0u8);
                for &x in &d[i..end] {
                    a = a.wrapping_add(x);
                    b = b.wrapping_add(a);
                }
                if [a, b] == [d[end], d[end + 1]] {
                    packets += 1;
                    let mut f = i + 4;
                    while f + 2 <= end && d[f] >= 2 {
                        *fields
                            .entry(format!("0x{:02X}/0x{:02X}", d[i + 2], d[f + 1]))
                            .or_insert(0) += 1;
                        f += d[f] as usize;
                    }
                    i = end + 2;
                    continue;
                }
            }
        }
        i += 1;
    }
    (packets, fields)
}

/// Independent NMEA scan, line by line: `$ADDR,...*hh` with the XOR checksum.
fn naive_nmea_sentences(d: &[u8]) -> BTreeMap<String, u64> {
    let mut out = BTreeMap::new();
    for line in d.split(|&b| b == b'\n') {
        let line = line.strip_suffix(b"\r").unwrap_or(line);
        let Some(start) = line.iter().position(|&b| b == b'$') else {
            continue;
        };
        let s = &line[start + 1..];
        let Some(star) = s.iter().position(|&b| b == b'*') else {
            continue;
        };
        let sum = s[..star].iter().fold(0u8, |a, &b| a ^ b);
        let Some(hex) = s.get(star + 1..star + 3) else {
            continue;
        };
        if u8::from_str_radix(std::str::from_utf8(hex).unwrap_or("zz"), 16) == Ok(sum) {
            let addr = s[..star].split(|&b| b == b',').next().unwrap();
            *out.entry(String::from_utf8_lossy(addr).into_owned())
                .or_insert(0) += 1;
        }
    }
    out
}

/// Independent SBP scan: bit-wise CRC-16/XMODEM at every 0x55, jumping over
/// valid frames; counts by message type.
fn naive_sbp_types(d: &[u8]) -> BTreeMap<u16, u64> {
    fn crc(bytes: &[u8]) -> u16 {
        let mut c: u16 = 0;
        for &b in bytes {
            c ^= u16::from(b) << 8;
            for _ in 0..8 {
                c = if c & 0x8000 != 0 {
                    (c << 1) ^ 0x1021
                } else {
                    c << 1
                };
            }
        }
        c
    }
    let mut out = BTreeMap::new();
    let mut i = 0;
    while i + 8 <= d.len() {
        if d[i] == 0x55 {
            let end = i + 6 + d[i + 5] as usize;
            if end + 2 <= d.len() && crc(&d[i + 1..end]) == u16::from_le_bytes([d[end], d[end + 1]])
            {
                *out.entry(u16::from_le_bytes([d[i + 1], d[i + 2]]))
                    .or_insert(0) += 1;
                i = end + 2;
                continue;
            }
        }
        i += 1;
    }
    out
}

#[test]
fn mip_log_counts_and_field_names() {
    let r = info_json("sensors/mip_modern_device.bin");
    assert_eq!(r["format"], "mip");
    assert_eq!(r["frames"], 8384);
    assert_eq!(r["bad_frames"], 0);
    assert_eq!(r["skipped_bytes"], 0);
    let (packets, fields) = naive_mip_fields(&read("sensors/mip_modern_device.bin"));
    assert_eq!(packets, 8384);
    assert_eq!(messages(&r), fields);
    assert!(fields.contains_key("0x80/0x0C"), "{fields:?}");
    // No GPS time in this device's stream: its own clock.
    assert_eq!(r["time_base"], "device");
}

#[test]
fn novatel_log_counts() {
    let r = info_json("sensors/novatel_bestpos_bestvel_psrdop2.bin");
    assert_eq!(r["format"], "novatel");
    assert_eq!(r["frames"], 109);
    assert_eq!(r["bad_frames"], 0);
    let m = messages(&r);
    assert_eq!(
        (m["BESTPOS"], m["BESTVEL"], m["PSRDOP2"]),
        (33, 33, 43),
        "{m:?}"
    );
    assert_eq!(r["time_base"], "gps");
    assert_eq!(
        r["fix_quality"]
            .as_object()
            .unwrap()
            .values()
            .map(|v| v.as_u64().unwrap())
            .sum::<u64>(),
        33
    );
}

#[test]
fn nmea_log_counts_match_a_line_scan() {
    let r = info_json("sensors/nmea_gga_rmc_gsv.log");
    assert_eq!(r["format"], "nmea");
    assert_eq!(r["frames"], 518);
    assert_eq!(r["bad_frames"], 0);
    let naive = naive_nmea_sentences(&read("sensors/nmea_gga_rmc_gsv.log"));
    assert_eq!(naive.values().sum::<u64>(), 518);
    assert_eq!(messages(&r), naive);
    // GGA and RMC carry times; the date comes from RMC: absolute GPS time.
    assert_eq!(r["time_base"], "gps");
    let gga = &r["message_stats"]["GNGGA"];
    assert!(gga["rate_hz"].as_f64().unwrap() > 0.9, "{gga}");
}

#[test]
fn sbp_logs_frame_counts_and_names() {
    for (file, frames) in [
        ("sensors/sbp_short.sbp", 2395),
        ("sensors/sbp_sbas_filter.sbp", 7056),
        ("sensors/sbp_rtk_float.sbp", 7330),
        ("sensors/sbp_piksi_multi_1.1.26.sbp", 61599),
    ] {
        let r = info_json(file);
        assert_eq!(r["format"], "sbp", "{file}");
        assert_eq!(r["frames"], frames, "{file}");
        let naive = naive_sbp_types(&read(file));
        assert_eq!(naive.values().sum::<u64>(), frames, "{file}");
        let m = messages(&r);
        assert_eq!(m.values().sum::<u64>(), frames, "{file}");
        // libsbp names: MSG_GPS_TIME is 0x0102, MSG_POS_LLH 0x020A.
        assert_eq!(
            m.get("MSG_GPS_TIME").copied(),
            naive.get(&0x0102).copied(),
            "{file}"
        );
        assert_eq!(
            m.get("MSG_POS_LLH").copied(),
            naive.get(&0x020A).copied(),
            "{file}"
        );
        assert!(
            m.keys()
                .all(|k| k.starts_with("MSG_") || k.starts_with("0x")),
            "{file}: {m:?}"
        );
    }
    let rtk = info_json("sensors/sbp_rtk_float.sbp");
    assert_eq!(rtk["fix_quality"]["rtk-float"], 560);
    let cut = info_json("sensors/sbp_piksi_multi_1.1.26.sbp");
    assert!(cut["truncated_tail_bytes"].as_u64().unwrap() > 0, "{cut}");
    let sbas = info_json("sensors/sbp_sbas_filter.sbp");
    assert!(sbas["fix_quality"]["sbas"].as_u64().unwrap() > 0);
    assert_eq!(sbas["time_base"], "gps");
}

#[test]
fn legacy_piksi_messages_are_named_and_mapped() {
    // MSG_GPS_TIME_DEP_A (0x0100) then MSG_POS_LLH_DEP_A (0x0201) epochs
    // whose legacy flags are 1 (fixed RTK) and 2 (float RTK).
    let mut log = Vec::new();
    for i in 0..4u32 {
        let tow_ms = 100_000 + i * 100;
        let mut time = Vec::new();
        time.extend(2000u16.to_le_bytes());
        time.extend(tow_ms.to_le_bytes());
        time.extend(0i32.to_le_bytes());
        time.push(0);
        sensors::sbp::encode_frame(0x0100, 0x42, &time, &mut log).unwrap();
        let mut llh = Vec::new();
        llh.extend(tow_ms.to_le_bytes());
        for v in [50.0755f64, 14.4378, 250.0] {
            llh.extend(v.to_le_bytes());
        }
        llh.extend([0, 0, 0, 0, 9, if i < 3 { 1 } else { 2 }]);
        sensors::sbp::encode_frame(0x0201, 0x42, &llh, &mut log).unwrap();
    }
    let dir = temp_dir();
    // A misleading name: recognition is by content.
    let path = dir.path().join("legacy.pcap");
    std::fs::write(&path, &log).unwrap();
    let r = json_stdout(&run(&["info", "--json", path.to_str().unwrap()]));
    assert_eq!(r["format"], "sbp");
    let m = messages(&r);
    assert_eq!((m["MSG_GPS_TIME_DEP_A"], m["MSG_POS_LLH_DEP_A"]), (4, 4));
    assert_eq!(r["fix_quality"]["rtk-fixed"], 3);
    assert_eq!(r["fix_quality"]["rtk-float"], 1);
}

#[test]
fn sbet_times_are_seconds_of_the_week() {
    let r = info_json("sensors/sbet_2_points.sbet");
    assert_eq!(r["format"], "sbet");
    assert_eq!(r["frames"], 2);
    assert_eq!(r["messages"]["SBET"], 2);
    assert_eq!(r["time_base"], "gps-seconds-of-week");
    assert!(
        r["time_note"]
            .as_str()
            .unwrap()
            .contains("seconds of the week")
    );
    let path = fixture("sensors/sbet_2_points.sbet");
    let out = run(&["info", path.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("GPS seconds of the week"), "{text}");
}

#[test]
fn human_text_shows_counts_and_fix_quality() {
    let path = fixture("sensors/sbp_rtk_float.sbp");
    let out = run(&["info", path.to_str().unwrap()]);
    assert!(out.status.success());
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(text.contains("7330 valid"), "{text}");
    assert!(text.contains("rtk-float 560"), "{text}");
    assert!(text.contains("MSG_POS_LLH "), "{text}");
}

#[test]
fn velodyne_captures_models_and_packet_counts() {
    for (file, model, data, position) in [
        ("velodyne/vlp16_strongest.pcap", "VLP-16", 84, 0),
        ("velodyne/vlp16_strongest.pcapng", "VLP-16", 84, 0),
        ("velodyne/vlp16_strongest_vlan100.pcap", "VLP-16", 84, 0),
        ("velodyne/vlp16_dual.pcap", "VLP-16", 603, 0),
        ("velodyne/vlp16_oldfw_1200rpm.pcap", "VLP-16", 1902, 367),
        ("velodyne/hdl32e_gprmc.pcap", "HDL-32E", 876, 100),
    ] {
        let r = info_json(file);
        assert_eq!(r["kind"], "velodyne-capture", "{file}");
        assert_eq!(r["model"]["name"], model, "{file}");
        assert_eq!(r["packets"]["data"], data, "{file}");
        assert_eq!(r["packets"]["position"], position, "{file}");
    }
    assert_eq!(
        info_json("velodyne/vlp16_strongest.pcapng")["format"],
        "pcapng"
    );
    let old = info_json("velodyne/vlp16_oldfw_1200rpm.pcap");
    assert_eq!(old["model"]["product_byte"], "0x21");
    assert_eq!(old["model"]["product_byte_disagrees"], true);
    assert_eq!(old["sensor_time"]["absolute"], false);
    let rpm = old["model"]["rpm"].as_f64().unwrap();
    assert!((rpm - 1200.0).abs() < 30.0, "{rpm}");
    let hdl = info_json("velodyne/hdl32e_gprmc.pcap");
    assert_eq!(hdl["model"]["product_byte_disagrees"], false);
    assert_eq!(hdl["sensor_time"]["absolute"], true);
    // $GPRMC 220243 on 111212: the hour starts 2012-12-11T22:00:00Z.
    assert_eq!(hdl["sensor_time"]["hour_start_unix_s"], 1_355_263_200.0);
}

#[test]
fn mcap_session_topics() {
    let r = info_json("velodyne/vlp16_dual_ros2.mcap");
    assert_eq!(r["format"], "mcap");
    assert_eq!(r["profile"], "ros2");
    assert_eq!(r["messages"]["/velodyne_packets"], 4);
    assert_eq!(
        r["topics"]["/velodyne_packets"]["schema_name"],
        "velodyne_msgs/msg/VelodyneScan"
    );
    assert_eq!(r["complete"], true);
    assert_eq!(r["recovered"], false);
    assert!(r["duration_s"].as_f64().unwrap() > 0.0);
}

#[test]
fn several_inputs_give_an_array_in_order() {
    let files = [
        fixture("sensors/nmea_gga_rmc_gsv.log"),
        fixture("velodyne/vlp16_strongest.pcap"),
        fixture("sensors/sbet_2_points.sbet"),
    ];
    let args: Vec<&str> = ["info", "--json"]
        .into_iter()
        .chain(files.iter().map(|p| p.to_str().unwrap()))
        .collect();
    let r = json_stdout(&run(&args));
    let formats: Vec<&str> = r
        .as_array()
        .expect("an array")
        .iter()
        .map(|x| x["format"].as_str().unwrap())
        .collect();
    assert_eq!(formats, ["nmea", "pcap", "sbet"]);
}

#[test]
fn unrecognised_and_empty_files_fail_naming_the_file() {
    let dir = temp_dir();
    let noise = dir.path().join("noise.sbp");
    let mut s = 0x1234_5678u32;
    let bytes: Vec<u8> = (0..5000)
        .map(|_| {
            s = s.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
            (s >> 24) as u8
        })
        .collect();
    std::fs::write(&noise, &bytes).unwrap();
    let out = run(&["info", noise.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("noise.sbp"), "{err}");
    assert!(
        err.contains("sbp 0 valid frames") && err.contains("mip "),
        "{err}"
    );

    let empty = dir.path().join("empty.log");
    std::fs::write(&empty, b"").unwrap();
    let out = run(&["info", "--json", empty.to_str().unwrap()]);
    assert_eq!(out.status.code(), Some(1));
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("empty.log") && err.contains("empty"), "{err}");

    // With a good input beside it, the good one is still reported.
    let good = fixture("sensors/sbet_2_points.sbet");
    let out = run(&[
        "info",
        "--json",
        good.to_str().unwrap(),
        noise.to_str().unwrap(),
    ]);
    assert_eq!(out.status.code(), Some(1));
    let r: Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(r[0]["format"], "sbet");
    assert!(r[1]["error"].as_str().unwrap().contains("noise.sbp"));
}
