//! Ibeo LUX inputs through `decode` and `info`: the real LD-MRS scan
//! (.idc), its bad-size form, and LUX streams made by our encoders inside a
//! pcap (TCP port 12002, with a retransmission, a reordering and a gap) and
//! an MCAP session (`/lidar/ibeo`).

use std::io::Cursor;
use std::net::SocketAddrV4;

use ibeo::encode::MessageChain;
use ibeo::{
    ErrorWarning, NtpTime, PointFlags, ScanFields, ScanFlags, ScanPoint, ScannerStatus,
    VehicleState,
};
use sensors::mcap::{SessionStream, SessionWriter};
use sensors::pcap::{
    LinkType, PcapWriter, TcpHeader, TimestampResolution, encode_tcp_ipv4_ethernet, tcp_flags,
};

use crate::support::{fixture, json_stdout, read_cloud, run, temp_dir};

const IDC: &str = "ibeo/ldmrs_scan_2202_139pts.idc";

#[test]
fn idc_scan_decodes_to_139_points_with_flags_and_extra_bytes() {
    let dir = temp_dir();
    let out = dir.path().join("lux.las");
    let input = fixture(IDC);
    let s = json_stdout(&run(&[
        "decode",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(s["container"], "ibeo-idc");
    assert_eq!(s["scans"], 1);
    assert_eq!(s["points_out"], 139);
    assert_eq!(s["time"]["kind"], "sensor-seconds-since-power-on");
    let (header, points) = read_cloud(&out);
    assert_eq!(points.len(), 139);
    assert_eq!(header.point_format().extra_bytes, 4);
    // The file's first point: layer 0, 1.25 m at +50°, flags 0x50 (no class
    // flag; the scan ran dirt labelling only, not ground): class 0.
    let p = &points[0];
    let e = (-1.2f64).to_radians();
    let h = 50f64.to_radians();
    assert!((p.x - 1.25 * e.cos() * h.cos()).abs() < 0.0015);
    assert!((p.y - 1.25 * e.cos() * h.sin()).abs() < 0.0015);
    assert!((p.z - 1.25 * e.sin()).abs() < 0.0015);
    assert_eq!(p.return_number, 1);
    assert_eq!(u8::from(p.classification), 0);
    // Extra bytes: echo (u8), echo_width (u16 LE, cm), layer (u8).
    assert_eq!(p.extra_bytes, [0, 144, 0, 0]);
    assert_eq!(points[1].extra_bytes, [0, 168, 0, 1]);
    // Flag 0x44 / 0x54 carry the ground bit: class 2.
    let ground = points
        .iter()
        .filter(|p| u8::from(p.classification) == 2)
        .count();
    assert_eq!(ground, 61 + 59);
    // Time: seconds since power-on (160 s and a bit), rising with the sweep.
    assert!(points[0].gps_time.unwrap() > 160.0 && points[0].gps_time.unwrap() < 161.0);
    assert!(points[138].gps_time.unwrap() > points[0].gps_time.unwrap());
}

#[test]
fn bad_size_message_is_a_clear_error_and_leaves_no_file() {
    let dir = temp_dir();
    let out = dir.path().join("bad.las");
    let input = fixture("ibeo/ldmrs_scan_2202_bad_size.msg");
    let r = run(&[
        "decode",
        input.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    assert_eq!(r.status.code(), Some(1));
    let err = String::from_utf8_lossy(&r.stderr);
    assert!(err.contains("ldmrs_scan_2202_bad_size.msg"), "{err}");
    assert!(err.contains("at byte 0"), "{err}");
    assert!(err.contains("payload at byte 24"), "{err}");
    assert!(err.contains("740 points need 7444"), "{err}");
    assert!(!out.exists());
}

#[test]
fn info_describes_the_idc_scan() {
    let input = fixture(IDC);
    let r = json_stdout(&run(&["info", input.to_str().unwrap(), "--json"]));
    assert_eq!(r["kind"], "ibeo-lux");
    assert_eq!(r["scans"], 1);
    assert_eq!(r["points"], 139);
    assert_eq!(r["layers"], 4);
    assert_eq!(r["echoes"], 1);
    assert_eq!(r["points_per_layer"], serde_json::json!([50, 50, 20, 19]));
    assert_eq!(r["scanner_status_bits"], "0x030b");
    assert_eq!(r["angle_range_deg"], serde_json::json!([50.0, -50.0]));
    assert_eq!(r["sensor_time"]["synchronised"], false);
    // Human form too.
    let text = run(&["info", input.to_str().unwrap()]);
    assert!(text.status.success());
    assert!(String::from_utf8_lossy(&text.stdout).contains("scans: 1"));
}

/// Three scans of 8 points at 12.5 Hz, an error/warning message and a
/// vehicle state, as a live LUX stream (previous sizes 0), synchronised to
/// UTC 2024-05-01.
fn lux_stream() -> Vec<u8> {
    let t0 = 1_714_521_600.0;
    let mut out = Vec::new();
    let mut chain = MessageChain::live(0);
    for k in 0..3u16 {
        let start = t0 + f64::from(k) * 0.08;
        let fields = ScanFields {
            scan_number: 100 + k,
            status: ScannerStatus(0x030B),
            start_time: NtpTime::from_unix_seconds(start),
            end_time: NtpTime::from_unix_seconds(start + 0.08 * 3200.0 / 11520.0),
            ticks_per_rotation: 11520,
            start_angle: 1600,
            end_angle: -1600,
            flags: ScanFlags(ScanFlags::GROUND_LABELLED),
            ..ScanFields::default()
        };
        let points: Vec<ScanPoint> = (0..8)
            .map(|i| ScanPoint {
                layer: (i % 4) as u8,
                echo: 0,
                flags: PointFlags(if i == 0 {
                    PointFlags::CLUTTER
                } else if i == 1 {
                    PointFlags::GROUND
                } else {
                    0
                }),
                angle_ticks: 1600 - 400 * (i / 2) as i16,
                distance_cm: 1000 + 10 * i as u16,
                echo_width_cm: 100,
                reserved: 0,
            })
            .collect();
        chain
            .scan(&mut out, fields.end_time, &fields, &points)
            .unwrap();
    }
    let warn = ErrorWarning {
        warning_register_1: 0x0080,
        ..ErrorWarning::default()
    };
    chain
        .error_warning(&mut out, NtpTime::from_unix_seconds(t0 + 0.3), &warn)
        .unwrap();
    let state = VehicleState {
        longitudinal_velocity: 500,
        yaw_rate: 100,
        ..VehicleState::default()
    };
    chain
        .vehicle_state(&mut out, NtpTime::from_unix_seconds(t0 + 0.3), &state)
        .unwrap();
    out
}

/// The stream as TCP segments of 100 bytes from 192.168.0.1:12002, with the
/// third segment retransmitted, the fifth and sixth swapped, and (when
/// `drop_segment` is given) one segment missing.
fn lux_pcap(stream: &[u8], drop_segment: Option<usize>) -> Vec<u8> {
    let sensor: SocketAddrV4 = "192.168.0.1:12002".parse().unwrap();
    let host: SocketAddrV4 = "192.168.0.100:50000".parse().unwrap();
    let isn = 4_000_000_000u32;
    let mut segs: Vec<(u32, Vec<u8>)> = stream
        .chunks(100)
        .enumerate()
        .map(|(i, c)| (isn.wrapping_add(1 + 100 * i as u32), c.to_vec()))
        .collect();
    segs.swap(4, 5);
    let again = segs[2].clone();
    segs.insert(4, again);
    if let Some(k) = drop_segment {
        segs.remove(k);
    }
    let mut w = PcapWriter::new(
        Vec::new(),
        TimestampResolution::Microsecond,
        LinkType::ETHERNET,
    )
    .unwrap();
    let mut frame = Vec::new();
    let syn = TcpHeader {
        seq: isn,
        ack: 0,
        flags: tcp_flags::SYN | tcp_flags::ACK,
        window: 8192,
    };
    encode_tcp_ipv4_ethernet(&mut frame, sensor, host, &syn, &[]).unwrap();
    w.write_frame(1_714_521_600_000_000_000, &frame).unwrap();
    for (i, (seq, data)) in segs.iter().enumerate() {
        frame.clear();
        let h = TcpHeader {
            seq: *seq,
            ack: 1,
            flags: tcp_flags::ACK | tcp_flags::PSH,
            window: 8192,
        };
        encode_tcp_ipv4_ethernet(&mut frame, sensor, host, &h, data).unwrap();
        w.write_frame(1_714_521_600_001_000_000 + i as i64 * 1_000_000, &frame)
            .unwrap();
    }
    w.into_inner()
}

#[test]
fn pcap_of_the_tcp_stream_decodes_through_retransmission_and_reordering() {
    let dir = temp_dir();
    let cap = dir.path().join("lux.pcap");
    std::fs::write(&cap, lux_pcap(&lux_stream(), None)).unwrap();
    let out = dir.path().join("lux.laz");
    let s = json_stdout(&run(&[
        "decode",
        cap.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(s["container"], "pcap-tcp");
    assert_eq!(s["scans"], 3);
    assert_eq!(s["points_out"], 24);
    assert_eq!(s["tcp"]["retransmitted_segments"], 1);
    assert_eq!(s["tcp"]["gaps"], 0);
    assert_eq!(s["framing"]["skipped_bytes"], 0);
    assert_eq!(s["time"]["kind"], "gps");
    let (_, points) = read_cloud(&out);
    assert_eq!(points.len(), 24);
    let classes: Vec<u8> = points
        .iter()
        .take(3)
        .map(|p| u8::from(p.classification))
        .collect();
    assert_eq!(classes, [7, 2, 1]); // clutter → noise, ground, labelled non-ground
    // GPS time of the first point: the scan start, UTC + 18 s, adjusted (− 1e9).
    let gps = 1_714_521_600.0 - 315_964_800.0 + 18.0 - 1e9;
    assert!(
        (points[0].gps_time.unwrap() - gps).abs() < 1e-5,
        "{:?}",
        points[0].gps_time
    );

    let r = json_stdout(&run(&["info", cap.to_str().unwrap(), "--json"]));
    assert_eq!(r["kind"], "ibeo-lux");
    assert_eq!(r["scans"], 3);
    assert_eq!(r["missing_scans"], 0);
    assert!((r["scan_rate_hz"].as_f64().unwrap() - 12.5).abs() < 1e-3);
    assert_eq!(r["errors_warnings_0x2030"]["warnings"]["sync error"], 1);
    assert_eq!(r["vehicle_state_0x2805"]["messages"], 1);
    assert_eq!(
        r["vehicle_state_0x2805"]["velocity_range_m_s"],
        serde_json::json!([5.0, 5.0])
    );
    assert_eq!(r["sensor_time"]["synchronised"], true);
}

#[test]
fn a_gap_in_the_tcp_stream_is_reported_and_costs_only_its_scan() {
    let dir = temp_dir();
    let cap = dir.path().join("gap.pcap");
    // Scans are 148 bytes (24 + 44 + 8 × 10): the third is bytes 296..444,
    // and segment 3 (bytes 300..400) lies inside it.
    std::fs::write(&cap, lux_pcap(&lux_stream(), Some(3))).unwrap();
    let out = dir.path().join("gap.las");
    let s = json_stdout(&run(&[
        "decode",
        cap.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(s["tcp"]["gaps"], 1);
    assert_eq!(s["tcp"]["gap_bytes"], 100);
    assert_eq!(s["scans"], 2);
    assert_eq!(s["points_out"], 16);
    // The cut scan's head is a truncated tail, its rest skipped before the next header.
    assert_eq!(s["framing"]["truncated_tail_bytes"], 4);
    assert_eq!(s["framing"]["skipped_bytes"], 44);
}

#[test]
fn mcap_session_channel_decodes() {
    let dir = temp_dir();
    let session = dir.path().join("lux.mcap");
    let stream = lux_stream();
    let mut w = SessionWriter::new(Cursor::new(Vec::new())).unwrap();
    let mut t = 1_714_521_600_000_000_000u64;
    for m in ibeo::MessageReader::new(&stream) {
        let bytes = &stream[m.offset() as usize..m.offset() as usize + m.len()];
        w.write(&SessionStream::Ibeo, t, bytes).unwrap();
        t += 80_000_000;
    }
    std::fs::write(&session, w.finish().unwrap().into_inner()).unwrap();
    let out = dir.path().join("lux.las");
    let s = json_stdout(&run(&[
        "decode",
        session.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
        "--json",
    ]));
    assert_eq!(s["container"], "mcap");
    assert_eq!(
        (s["scans"].as_u64(), s["points_out"].as_u64()),
        (Some(3), Some(24))
    );
    let r = json_stdout(&run(&["info", session.to_str().unwrap(), "--json"]));
    assert_eq!(r["ibeo"]["scans"], 3);
}
