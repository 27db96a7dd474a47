//! Acceptance against the real Ibeo data in tests/fixtures/ibeo: the SICK
//! LD-MRS scan (its header and point values as listed in
//! docs/reference/ibeo-lux-protocol.md and tests/fixtures/PROVENANCE.md), its
//! truncated forms, and the synthetic
//! message (round trip through our encoder).

use ibeo::encode::{HeaderFields, encode_message, encode_scan_payload};
use ibeo::{
    Error, LuxPointBatch, Message, MessageReader, MirrorSide, NtpTime, PointConfig, Scan,
    ScanPoint, ScannerStatus, StreamFramer, point_time_s, scan_points,
};

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/ibeo/");

fn read(name: &str) -> Vec<u8> {
    std::fs::read(format!("{DIR}{name}")).unwrap_or_else(|e| panic!("{name}: {e}"))
}

#[test]
fn real_scan_header_values() {
    let bytes = read("ldmrs_scan_2202_139pts.idc");
    let mut reader = MessageReader::new(&bytes);
    let msg = reader.next().expect("one message");
    assert!(reader.next().is_none());
    let c = reader.counts();
    assert_eq!(
        (c.messages, c.skipped_bytes, c.truncated_tail_bytes),
        (1, 0, 0)
    );
    // Message header.
    assert_eq!(msg.offset(), 0);
    assert_eq!(msg.data_type(), 0x2202);
    assert_eq!(msg.payload().len(), 44 + 10 * 139);
    assert_eq!(msg.previous_size(), 0);
    assert_eq!(msg.device_id(), 0);
    // Scan header.
    let scan = msg.scan().expect("a consistent scan");
    let f = scan.fields();
    assert_eq!(f.scan_number, 936);
    assert_eq!(f.status, ScannerStatus(0x030B));
    for bit in [
        ScannerStatus::MOTOR_ON,
        ScannerStatus::LASER_ON,
        ScannerStatus::FREQUENCY_REACHED,
        ScannerStatus::EPW_COMPENSATION,
        ScannerStatus::SYSTEM_COMPENSATION,
    ] {
        assert!(f.status.has(bit), "{bit:#06x}");
    }
    assert!(!f.status.has(ScannerStatus::UPSIDE_DOWN));
    assert_eq!(f.sync_phase_offset, 0);
    assert_eq!(f.ticks_per_rotation, 11520);
    assert_eq!((f.start_angle, f.end_angle), (1600, -1600)); // +50°, −50°
    assert_eq!(f.start_time, NtpTime(0x0000_00A0_17CE_C338));
    assert_eq!(f.end_time, NtpTime(0x0000_00A0_1D7C_FF0C));
    assert_eq!(f.start_time.seconds(), 160);
    let span = f.end_time.seconds_since(f.start_time);
    assert!((span - 0.022190).abs() < 0.5e-6, "{span}");
    // 3200 ticks in `span`: a rotation of 11520 ticks at 12.5 Hz (±0.2 %).
    let hz = 3200.0 / 11520.0 / span;
    assert!((hz - 12.5).abs() < 0.025, "{hz}");
    assert_eq!(f.mounting_ypr_ticks, [0, 0, 0]);
    assert_eq!(f.mounting_xyz_cm, [0, 0, 0]);
    assert_eq!(f.flags.0, 0x0002);
    assert_eq!(f.flags.mirror_side(), MirrorSide::Front);
    assert_eq!(scan.len(), 139);
}

#[test]
fn real_scan_point_values() {
    let bytes = read("ldmrs_scan_2202_139pts.idc");
    let scan = Message::parse(&bytes, 0).unwrap().scan().unwrap();
    let pts: Vec<ScanPoint> = scan.points().collect();
    assert_eq!(pts.len(), 139);
    // First points, read off the bytes by hand.
    let p = |layer, echo, flags, angle_ticks, distance_cm, echo_width_cm| ScanPoint {
        layer,
        echo,
        flags: ibeo::PointFlags(flags),
        angle_ticks,
        distance_cm,
        echo_width_cm,
        reserved: 0,
    };
    assert_eq!(pts[0], p(0, 0, 0x50, 1600, 125, 144));
    assert_eq!(pts[1], p(1, 0, 0x50, 1600, 125, 168));
    assert_eq!(pts[2], p(0, 0, 0x44, 1584, 126, 172));
    assert_eq!(pts[138], p(2, 0, 0x44, 808, 140, 164));
    // Echo 0 only; layers 0–3; indoor ranges 1.20–1.52 m; EPW 80–224 cm.
    assert!(pts.iter().all(|p| p.echo == 0));
    let mut per_layer = [0; 4];
    for q in &pts {
        per_layer[usize::from(q.layer)] += 1;
    }
    assert_eq!(per_layer, [50, 50, 20, 19]);
    assert_eq!(pts.iter().map(|p| p.distance_cm).min(), Some(120));
    assert_eq!(pts.iter().map(|p| p.distance_cm).max(), Some(152));
    assert_eq!(pts.iter().map(|p| p.echo_width_cm).min(), Some(80));
    assert_eq!(pts.iter().map(|p| p.echo_width_cm).max(), Some(224));
    // The reserved flag bits 0x10/0x40 occur and are kept.
    let mut flags: Vec<u8> = pts.iter().map(|p| p.flags.0).collect();
    flags.sort();
    flags.dedup();
    assert_eq!(flags, [0x40, 0x44, 0x50, 0x54]);
    // Angles fall from the start angle in steps of 0, 8 or 16 ticks.
    assert_eq!(pts[0].angle_ticks, 1600);
    assert!(
        pts.windows(2)
            .all(|w| [0, 8, 16].contains(&(w[0].angle_ticks - w[1].angle_ticks)))
    );
    // Only layers 0/1 above 1112 ticks (34.75°); layers 2/3 first at 1112.
    let first_upper = pts.iter().find(|p| p.layer >= 2).unwrap();
    assert_eq!(first_upper.angle_ticks, 1112);
    assert!(
        pts.iter()
            .filter(|p| p.angle_ticks > 1112)
            .all(|p| p.layer < 2)
    );
    // Interlacing: pair 0/1 at 1120, 1104; pair 2/3 at 1112, 1096.
    let layers_at = |a: i16| {
        let mut l: Vec<u8> = pts
            .iter()
            .filter(|p| p.angle_ticks == a)
            .map(|p| p.layer)
            .collect();
        l.sort();
        l
    };
    assert_eq!(layers_at(1120), [0, 1]);
    assert_eq!(layers_at(1104), [0, 1]);
    assert_eq!(layers_at(1112), [2, 3]);
    assert_eq!(layers_at(1096), [2, 3]);
}

#[test]
fn real_scan_sensor_frame_points_and_times() {
    let bytes = read("ldmrs_scan_2202_139pts.idc");
    let scan = Message::parse(&bytes, 0).unwrap().scan().unwrap();
    let mut batch = LuxPointBatch::default();
    let counts = scan_points(&scan, &PointConfig::default(), &mut batch);
    assert_eq!((counts.points, counts.zero_distance), (139, 0));
    let f = scan.fields();
    let t0 = f.start_time.to_unix_seconds();
    let span = f.end_time.seconds_since(f.start_time);
    // Closed form for every point.
    for (i, q) in scan.points().enumerate() {
        let r = f64::from(q.distance_cm) / 100.0;
        let e = ((f64::from(q.layer) - 1.5) * 0.8).to_radians();
        let h = (f64::from(q.angle_ticks) / 32.0).to_radians();
        let x = r * e.cos() * h.cos();
        let y = r * e.cos() * h.sin();
        let z = r * e.sin();
        assert!((f64::from(batch.x[i]) - x).abs() < 1e-6, "x {i}");
        assert!((f64::from(batch.y[i]) - y).abs() < 1e-6, "y {i}");
        assert!((f64::from(batch.z[i]) - z).abs() < 1e-6, "z {i}");
        let t = t0 + span * f64::from(1600 - q.angle_ticks) / 3200.0;
        assert!((batch.time_s[i] - t).abs() < 1e-9, "t {i}");
        assert_eq!(batch.time_s[i], point_time_s(&scan, q.angle_ticks));
        assert_eq!(batch.layer[i], q.layer);
        assert_eq!(batch.echo_width_cm[i], q.echo_width_cm);
    }
    // Layer 0 is the lowest beam: −1.2°, so z < 0 for layer 0 and > 0 for layer 3.
    assert!(batch.z[0] < 0.0);
    // The first point is at the start time; a fired pair shares one time.
    assert_eq!(batch.time_s[0], t0);
    assert_eq!(batch.time_s[0], batch.time_s[1]);
    assert_eq!(batch.time_s[2], batch.time_s[3]);
    // The last point present (808 ticks): 24.75 % of the sweep.
    let expected = t0 + span * 0.2475;
    assert!((batch.time_s[138] - expected).abs() < 1e-9);
    // Flipped sign: z mirrors, x/y stay.
    let mut flipped = LuxPointBatch::default();
    let cfg = PointConfig {
        layer_order: ibeo::LayerOrder::Layer0Highest,
        ..PointConfig::default()
    };
    scan_points(&scan, &cfg, &mut flipped);
    assert_eq!(flipped.x, batch.x);
    assert!(flipped.z.iter().zip(&batch.z).all(|(a, b)| *a == -*b));
}

#[test]
fn cut_payload_is_a_clear_error_with_offsets() {
    let cut = read("ldmrs_scan_2202_payload_cut139.bin");
    let err = Scan::parse(&cut, 0).unwrap_err();
    match &err {
        Error::ScanSize {
            offset: 0,
            scan_number: 936,
            points: 740,
            expected: 7444,
            found: 1436,
            ..
        } => {}
        other => panic!("{other:?}"),
    }
    let text = err.to_string();
    assert!(
        text.contains("ends inside point 139 (2 of its 10 bytes, from byte 1434)"),
        "{text}"
    );
}

#[test]
fn bad_size_message_is_framed_and_its_scan_rejected() {
    let bytes = read("ldmrs_scan_2202_bad_size.msg");
    let mut reader = MessageReader::new(&bytes);
    let msg = reader.next().unwrap();
    assert_eq!(msg.payload().len(), 1436);
    let err = msg.scan().unwrap_err();
    match &err {
        Error::ScanSize {
            offset: 24,
            points: 740,
            expected: 7444,
            found: 1436,
            ..
        } => {}
        other => panic!("{other:?}"),
    }
    assert!(err.to_string().contains("from byte 1458"), "{err}");
    // The header is correct as a header: nothing skipped, nothing truncated.
    assert!(reader.next().is_none());
    assert_eq!(reader.counts().skipped_bytes, 0);
    // Cut the file short: a truncated tail, counted, and a clear error when
    // viewed directly.
    let short = &bytes[..1000];
    let mut reader = MessageReader::new(short);
    assert!(reader.next().is_none());
    assert_eq!(reader.counts().truncated_tail_bytes, 1000);
    let err = Message::parse(short, 0).unwrap_err();
    assert_eq!(
        err,
        Error::MessageCut {
            offset: 0,
            declared: 1436,
            available: 976
        }
    );
}

#[test]
fn synthetic_message_values_and_byte_exact_round_trip() {
    let bytes = read("synthetic_scan_2202_4pts.bin");
    let msg = Message::parse(&bytes, 0).unwrap();
    assert_eq!(msg.device_id(), 7);
    let scan = msg.scan().unwrap();
    let f = scan.fields();
    assert_eq!(msg.ntp_time(), f.start_time);
    assert_eq!(f.scan_number, 42);
    assert_eq!(f.start_time, NtpTime::new(3_900_000_000, 0x8000_0000));
    assert_eq!(f.mounting_ypr_ticks, [0, -32, 0]);
    assert_eq!(f.mounting_xyz_cm, [150, 0, 180]);
    let pts: Vec<ScanPoint> = scan.points().collect();
    let le: Vec<(u8, u8, u8, i16)> = pts
        .iter()
        .map(|p| (p.layer, p.echo, p.flags.0, p.angle_ticks))
        .collect();
    assert_eq!(
        le,
        [
            (0, 0, 0x00, 1600),
            (1, 0, 0x04, 1600),
            (2, 1, 0x01, 0),
            (3, 2, 0x0A, -1600)
        ]
    );
    assert!(pts[1].flags.ground() && pts[2].flags.transparent());
    assert!(pts[3].flags.clutter() && pts[3].flags.dirt() && !pts[3].flags.ground());
    // Encode from the plain values: the same bytes.
    let mut payload = Vec::new();
    encode_scan_payload(&mut payload, &f, &pts).unwrap();
    let mut out = Vec::new();
    encode_message(&mut out, &HeaderFields::from_header(msg.header()), &payload).unwrap();
    assert_eq!(out, bytes);
    // The middle point is at 0 ticks: half the sweep, so half of 22.22 ms.
    let mut batch = LuxPointBatch::default();
    scan_points(&scan, &PointConfig::default(), &mut batch);
    // (Absolute UNIX times in f64 carry ~0.24 µs near 2093: compare to 1 µs.)
    let sweep = f.end_time.seconds_since(f.start_time);
    let half = batch.time_s[2] - batch.time_s[0];
    assert!((half - sweep / 2.0).abs() < 1e-6, "{half}");
    assert!((batch.time_s[3] - batch.time_s[0] - sweep).abs() < 1e-6);
}

#[test]
fn every_file_frames_the_same_in_chunks() {
    for name in [
        "ldmrs_scan_2202_139pts.idc",
        "ldmrs_scan_2202_bad_size.msg",
        "synthetic_scan_2202_4pts.bin",
    ] {
        let bytes = read(name);
        let whole: Vec<(u64, usize)> = MessageReader::new(&bytes)
            .map(|m| (m.offset(), m.len()))
            .collect();
        for chunk in [1, 3, 24, 100, 4096] {
            let mut framer = StreamFramer::new();
            let mut got = Vec::new();
            for c in bytes.chunks(chunk) {
                framer.push(c);
                while let Some(m) = framer.next_message() {
                    got.push((m.offset(), m.len()));
                }
            }
            framer.finish();
            assert!(framer.next_message().is_none());
            assert_eq!(got, whole, "{name} in chunks of {chunk}");
            assert_eq!(framer.counts().skipped_bytes, 0);
        }
    }
}
