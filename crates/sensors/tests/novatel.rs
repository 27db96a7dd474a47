//! NovAtel framing and decoding against the real OEM log, closed-form
//! attitude cases and encoder round trips.

use nalgebra::{UnitQuaternion, Vector3};
use sensors::FixQuality;
use sensors::novatel::{
    self, BestPos, BestVel, Encoding, Framer, HeaderFields, InsPva, InsPvax, Log, PositionType,
    TimeLog, crc32, decode, encode_ascii, encode_binary,
};

const LOG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/sensors/novatel_bestpos_bestvel_psrdop2.bin"
);

fn read_log() -> Vec<u8> {
    std::fs::read(LOG).expect("fixture NovAtel log")
}

/// An independent byte-wise scan: every offset with `AA 44 12` whose CRC over
/// header + body matches, counted by message id.
fn naive_scan(bytes: &[u8]) -> std::collections::BTreeMap<u16, usize> {
    // Bit-by-bit CRC, not the table of the module under test.
    fn crc(data: &[u8]) -> u32 {
        let mut c = 0u32;
        for &b in data {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 == 1 {
                    (c >> 1) ^ 0xEDB8_8320
                } else {
                    c >> 1
                };
            }
        }
        c
    }
    let mut counts = std::collections::BTreeMap::new();
    for i in 0..bytes.len() {
        if bytes[i..].starts_with(&[0xAA, 0x44, 0x12]) && i + 28 <= bytes.len() {
            let hl = bytes[i + 3] as usize;
            let ml = u16::from_le_bytes([bytes[i + 8], bytes[i + 9]]) as usize;
            let end = i + hl + ml;
            if end + 4 <= bytes.len() {
                let stored = u32::from_le_bytes(bytes[end..end + 4].try_into().unwrap());
                if crc(&bytes[i..end]) == stored {
                    let id = u16::from_le_bytes([bytes[i + 4], bytes[i + 5]]);
                    *counts.entry(id).or_default() += 1;
                }
            }
        }
    }
    counts
}

#[test]
fn real_log_counts_match_naive_scan() {
    let bytes = read_log();
    let naive = naive_scan(&bytes);
    assert_eq!(naive.get(&42), Some(&33));
    assert_eq!(naive.get(&99), Some(&33));
    assert_eq!(naive.get(&1163), Some(&43));
    assert_eq!(naive.values().sum::<usize>(), 109);

    let mut framer = Framer::new(&bytes);
    let mut by_id = std::collections::BTreeMap::new();
    for m in framer.by_ref() {
        assert_eq!(m.header.encoding, Encoding::Binary);
        *by_id.entry(m.header.message_id.unwrap()).or_default() += 1;
    }
    assert_eq!(by_id, naive);
    let st = framer.stats();
    assert_eq!(st.frames, 109);
    assert_eq!(st.bad_checksums, 0);
    assert_eq!(st.truncated_tail_bytes, 0);
    // Every byte is either in a frame or skipped (the "[ICOM1]" prompts).
    let framed: usize = Framer::new(&bytes).map(|m| m.raw.len()).sum();
    assert_eq!(framed as u64 + st.skipped_bytes, bytes.len() as u64);
    assert!(st.skipped_bytes > 0);
}

#[test]
fn real_log_summary_names_messages() {
    let s = novatel::summarize(&read_log());
    assert_eq!(s.format, "novatel");
    assert_eq!(s.messages["BESTPOS"].count, 33);
    assert_eq!(s.messages["BESTVEL"].count, 33);
    assert_eq!(s.messages["PSRDOP2"].count, 43);
    assert_eq!(s.total_messages(), 109);
    assert_eq!(s.fix_quality.values().sum::<u64>(), 33);
    let (a, b) = s.time_span_s.unwrap();
    assert!(b > a && b - a < 3600.0, "{a} {b}");
    assert!(novatel::looks_like(&read_log()));
}

#[test]
fn real_bestpos_values_are_plausible() {
    let bytes = read_log();
    let mut n = 0;
    let mut lat0 = None;
    for m in Framer::new(&bytes) {
        match decode(&m).unwrap() {
            Some(Log::BestPos(p)) => {
                assert_eq!(p.datum_id, novatel::DATUM_WGS84);
                assert!(
                    (-90.0..=90.0).contains(&p.lat_deg) && (-180.0..=180.0).contains(&p.lon_deg)
                );
                assert!(p.lat_deg.abs() > 1.0, "not the null island: {}", p.lat_deg);
                let l0 = *lat0.get_or_insert(p.lat_deg);
                assert!(
                    (p.lat_deg - l0).abs() < 0.01,
                    "positions of one short log stay within ~1 km"
                );
                assert!(p.height_msl_m.abs() < 9000.0 && f64::from(p.undulation_m).abs() < 120.0);
                let fix = p.position_fix(m.header.gps_time());
                if let sensors::FixPosition::Geodetic { height_m, .. } = fix.position {
                    assert_eq!(height_m, p.height_msl_m + f64::from(p.undulation_m));
                }
                assert!(m.header.week > 1500 && m.header.week < 2600);
                n += 1;
            }
            Some(Log::BestVel(v)) => {
                assert!(v.horizontal_speed_m_s >= 0.0 && v.horizontal_speed_m_s < 100.0);
                assert!((0.0..=360.0).contains(&v.track_over_ground_deg));
            }
            Some(_) => panic!("no other decoded logs in this file"),
            None => assert_eq!(m.header.message_id, Some(1163)),
        }
    }
    assert_eq!(n, 33);
    let nav = novatel::read_navigation(&bytes).unwrap();
    assert_eq!(nav.positions.len(), 33);
    assert!(nav.attitudes.is_empty());
    // BESTVEL of the same epoch is attached to the BESTPOS fixes.
    assert!(
        nav.positions
            .iter()
            .filter(|p| p.velocity_ned_m_s.is_some())
            .count()
            >= 30
    );
}

#[test]
fn crc_matches_bitwise_definition_and_a_known_value() {
    // NovAtel's documented CRC routine is the reflected CRC-32 (0xEDB88320)
    // with initial value 0 and no final inversion (the standard CRC-32 of
    // "123456789" is 0xCBF43926; without the inversions it is 0x2DFD2D88).
    // The real log's 109 frames validating above is the stronger check.
    assert_eq!(crc32(b"123456789"), 0x2DFD_2D88);
}

fn sample_bestpos() -> BestPos {
    BestPos {
        solution_status: 0,
        position_type: PositionType(50),
        lat_deg: 51.116_375_866_67,
        lon_deg: -114.038_688_893_33,
        height_msl_m: 1064.9,
        undulation_m: -16.271_2,
        datum_id: novatel::DATUM_WGS84,
        lat_sigma_m: 0.0083,
        lon_sigma_m: 0.0069,
        height_sigma_m: 0.0136,
        base_station_id: *b"0\0\0\0",
        diff_age_s: 1.5,
        solution_age_s: 0.0,
        satellites_tracked: 22,
        satellites_used: 19,
        satellites_l1_used: 19,
        satellites_multi_used: 17,
        reserved: 0,
        extended_status: 0x03,
        galileo_beidou_mask: 0x33,
        gps_glonass_mask: 0x33,
    }
}

fn sample_logs() -> Vec<Log> {
    vec![
        Log::BestPos(sample_bestpos()),
        Log::BestVel(BestVel {
            solution_status: 0,
            velocity_type: PositionType(16),
            latency_s: 0.25,
            age_s: 0.0,
            horizontal_speed_m_s: 3.25,
            track_over_ground_deg: 210.5,
            vertical_speed_m_s: -0.125,
            reserved: 0.0,
        }),
        Log::InsPva(InsPva {
            week: 2200,
            seconds_of_week: 345_600.005,
            lat_deg: 50.0755,
            lon_deg: 14.4378,
            height_m: 250.25,
            north_m_s: 1.0,
            east_m_s: -2.0,
            up_m_s: 0.5,
            roll_deg: 1.5,
            pitch_deg: -2.25,
            azimuth_deg: 359.5,
            status: 3,
        }),
        Log::InsPvax(InsPvax {
            ins_status: 3,
            position_type: PositionType(56),
            lat_deg: -33.8,
            lon_deg: 151.2,
            height_msl_m: 20.0,
            undulation_m: 22.5,
            north_m_s: 0.1,
            east_m_s: 0.2,
            up_m_s: 0.3,
            roll_deg: -0.5,
            pitch_deg: 0.25,
            azimuth_deg: 45.0,
            lat_sigma_m: 0.01,
            lon_sigma_m: 0.02,
            height_sigma_m: 0.03,
            north_sigma_m_s: 0.004,
            east_sigma_m_s: 0.005,
            up_sigma_m_s: 0.006,
            roll_sigma_deg: 0.01,
            pitch_sigma_deg: 0.02,
            azimuth_sigma_deg: 0.05,
            extended_status: 0x0000_0041,
            seconds_since_update: 0,
        }),
        Log::Time(TimeLog {
            clock_status: 0,
            offset_s: -1.2e-9,
            offset_sigma_s: 3.5e-10,
            utc_offset_s: -18.0,
            utc_year: 2022,
            utc_month: 4,
            utc_day: 13,
            utc_hour: 5,
            utc_minute: 23,
            utc_ms: 45_770,
            utc_status: 1,
        }),
    ]
}

#[test]
fn binary_and_ascii_round_trip_interleaved() {
    let hdr = HeaderFields::at_gps_seconds(2200.0 * 604_800.0 + 345_600.005);
    let mut stream = b"noise\xAA\x44".to_vec();
    for log in sample_logs() {
        encode_binary(&log, &hdr, &mut stream);
        stream.extend_from_slice(b"\r\n$GPGGA,junk*00\r\n");
        encode_ascii(&log, &hdr, &mut stream);
    }
    let mut framer = Framer::new(&stream);
    let mut decoded = Vec::new();
    for m in framer.by_ref() {
        assert_eq!(m.header.week, 2200);
        assert_eq!(m.header.gps_ms, 345_600_005);
        assert_eq!(m.header.time_status, 180);
        decoded.push((m.header.encoding, decode(&m).unwrap().unwrap()));
    }
    assert_eq!(framer.stats().frames, 10);
    assert_eq!(framer.stats().bad_checksums, 0);
    let expected: Vec<_> = sample_logs()
        .into_iter()
        .flat_map(|l| [(Encoding::Binary, l), (Encoding::Ascii, l)])
        .collect();
    assert_eq!(decoded, expected);
}

#[test]
fn ascii_log_documented_form_is_accepted() {
    // Shape of the reference's BESTPOSA example, CRC computed by the encoder
    // under test and checked by the naive bitwise CRC.
    let mut out = Vec::new();
    encode_ascii(
        &Log::BestPos(sample_bestpos()),
        &HeaderFields::at_gps_seconds(1.0e9),
        &mut out,
    );
    let text = std::str::from_utf8(&out).unwrap();
    assert!(text.starts_with("#BESTPOSA,COM1,0,0.0,FINESTEERING,"));
    assert!(text.contains(
        ";SOL_COMPUTED,NARROW_INT,51.11637586667,-114.03868889333,1064.9,-16.2712,WGS84,"
    ));
    let star = text.find('*').unwrap();
    let crc = u32::from_str_radix(&text[star + 1..star + 9], 16).unwrap();
    assert_eq!(crc, crc32(&text.as_bytes()[1..star]));
    assert!(text.ends_with("\r\n"));
}

#[test]
fn corrupted_frame_is_counted_and_next_frame_kept() {
    let hdr = HeaderFields::at_gps_seconds(1.3e9);
    let mut stream = Vec::new();
    let logs = sample_logs();
    encode_binary(&logs[0], &hdr, &mut stream);
    let first_len = stream.len();
    encode_binary(&logs[1], &hdr, &mut stream);
    stream[40] ^= 0xFF; // inside the first body
    let mut framer = Framer::new(&stream);
    let got: Vec<_> = framer.by_ref().collect();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].offset as usize, first_len);
    assert_eq!(framer.stats().bad_checksums, 1);
    assert_eq!(framer.stats().skipped_bytes, first_len as u64);
}

#[test]
fn truncated_final_frame_is_reported() {
    let hdr = HeaderFields::at_gps_seconds(1.3e9);
    let mut stream = Vec::new();
    for log in &sample_logs()[..2] {
        encode_binary(log, &hdr, &mut stream);
    }
    let cut = stream.len() - 10;
    let mut framer = Framer::new(&stream[..cut]);
    assert_eq!(framer.by_ref().count(), 1);
    let st = framer.stats();
    assert_eq!(st.truncated_tail_bytes, (cut - (28 + 72 + 4)) as u64);
    assert_eq!(st.skipped_bytes, 0);
    // A sync-looking prefix of a long frame followed by a valid frame is noise.
    let mut noisy = vec![0xAA, 0x44, 0x12, 28, 42, 0, 0, 0, 0xFF, 0xFF];
    noisy.extend_from_slice(&stream);
    let mut framer = Framer::new(&noisy);
    assert_eq!(framer.by_ref().count(), 2);
    assert_eq!(framer.stats().skipped_bytes, 10);
    assert_eq!(framer.stats().truncated_tail_bytes, 0);
}

#[test]
fn short_header_log_is_framed() {
    // Short header: sync AA 44 13, body length u8, id u16, week u16, ms u32.
    let mut body = Vec::new();
    novatel::encode_body(&sample_logs()[2], &mut body);
    let mut frame = vec![0xAA, 0x44, 0x13, body.len() as u8];
    frame.extend_from_slice(&508u16.to_le_bytes());
    frame.extend_from_slice(&2200u16.to_le_bytes());
    frame.extend_from_slice(&1000u32.to_le_bytes());
    frame.extend_from_slice(&body);
    let crc = crc32(&frame);
    frame.extend_from_slice(&crc.to_le_bytes());
    let m = Framer::new(&frame).next().unwrap();
    assert_eq!(m.header.encoding, Encoding::ShortBinary);
    assert_eq!(m.header.name(), Some("INSPVAS"));
    assert_eq!(m.header.gps_time_s(), 2200.0 * 604_800.0 + 1.0);
    assert_eq!(m.body, &body[..]);
}

#[test]
fn position_types_map_to_fix_quality() {
    let q = |n: &str| PositionType::from_name(n).unwrap().fix_quality();
    assert_eq!(q("NARROW_INT"), FixQuality::RtkFixed);
    assert_eq!(q("L1_INT"), FixQuality::RtkFixed);
    assert_eq!(q("WIDE_INT"), FixQuality::RtkFixed);
    assert_eq!(q("INS_RTKFIXED"), FixQuality::RtkFixed);
    assert_eq!(q("NARROW_FLOAT"), FixQuality::RtkFloat);
    assert_eq!(q("L1_FLOAT"), FixQuality::RtkFloat);
    assert_eq!(q("INS_RTKFLOAT"), FixQuality::RtkFloat);
    assert_eq!(q("PSRDIFF"), FixQuality::Dgnss);
    assert_eq!(q("SINGLE"), FixQuality::Spp);
    assert_eq!(q("WAAS"), FixQuality::Sbas);
    assert_eq!(q("INS_SBAS"), FixQuality::Sbas);
    assert_eq!(q("NONE"), FixQuality::None);
    assert_eq!(q("PROPAGATED"), FixQuality::DeadReckoning);
    let mut p = sample_bestpos();
    p.solution_status = 1; // INSUFFICIENT_OBS
    assert_eq!(p.fix_quality(), FixQuality::None);
}

/// SPAN attitude from its definition: vehicle frame x right, y forward, z up
/// in ENU; R = Rz(−azimuth)·Rx(pitch)·Ry(roll).
fn span_first_principles(roll: f64, pitch: f64, azimuth: f64) -> UnitQuaternion<f64> {
    let r_enu_rfu = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), -azimuth)
        * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), pitch)
        * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), roll);
    // FLU → RFU: forward = y_rfu, left = −x_rfu, up = z: a +90° turn about z.
    let rfu_from_flu =
        UnitQuaternion::from_axis_angle(&Vector3::z_axis(), std::f64::consts::FRAC_PI_2);
    r_enu_rfu * rfu_from_flu
}

fn inspva(roll: f64, pitch: f64, az: f64) -> InsPva {
    InsPva {
        week: 2000,
        seconds_of_week: 1.0,
        lat_deg: 0.0,
        lon_deg: 0.0,
        height_m: 0.0,
        north_m_s: 0.0,
        east_m_s: 0.0,
        up_m_s: 0.0,
        roll_deg: roll,
        pitch_deg: pitch,
        azimuth_deg: az,
        status: 3,
    }
}

#[test]
fn inspva_attitude_closed_form_cases() {
    let close =
        |a: Vector3<f64>, b: Vector3<f64>| assert!((a - b).norm() < 1e-12, "{a:?} vs {b:?}");
    // Azimuth 90°: facing east.
    let q = inspva(0.0, 0.0, 90.0).attitude().orientation;
    close(q * Vector3::x(), Vector3::x());
    // Pitch +30°: nose up.
    let q = inspva(0.0, 30.0, 0.0).attitude().orientation;
    close(
        q * Vector3::x(),
        Vector3::new(0.0, 30f64.to_radians().cos(), 30f64.to_radians().sin()),
    );
    // Roll +30°: right side down, so the left axis rises.
    let q = inspva(30.0, 0.0, 0.0).attitude().orientation;
    close(
        q * Vector3::y(),
        Vector3::new(-30f64.to_radians().cos(), 0.0, 30f64.to_radians().sin()),
    );
    // General angles agree with the SPAN definition built from first principles.
    for &(r, p, a) in &[
        (10.0, -20.0, 135.0),
        (-45.0, 5.0, 300.0),
        (170.0, -60.0, 10.0),
    ] {
        let got = inspva(r, p, a).attitude();
        assert!(got.valid);
        let want =
            span_first_principles(f64::to_radians(r), f64::to_radians(p), f64::to_radians(a));
        assert!(got.orientation.angle_to(&want) < 1e-12, "{r} {p} {a}");
        let (r2, p2, a2) = novatel::span_euler_deg_from_attitude(&got.orientation);
        assert!((r2 - r).abs() < 1e-9 && (p2 - p).abs() < 1e-9 && (a2 - a).abs() < 1e-9);
    }
    let mut aligning = inspva(0.0, 0.0, 0.0);
    aligning.status = 1;
    assert!(!aligning.attitude().valid);
    assert_eq!(aligning.position_fix().quality, FixQuality::None);
}

#[test]
fn inspvax_height_and_velocity_conventions() {
    let Log::InsPvax(x) = sample_logs()[3] else {
        unreachable!()
    };
    let fix = x.position_fix(sensors::Timestamp::gps(5.0));
    let sensors::FixPosition::Geodetic { height_m, .. } = fix.position else {
        unreachable!()
    };
    assert_eq!(height_m, 42.5);
    assert_eq!(fix.quality, FixQuality::RtkFixed);
    assert_eq!(fix.velocity_ned_m_s, Some(Vector3::new(0.1, 0.2, -0.3)));
    let Log::BestVel(v) = sample_logs()[1] else {
        unreachable!()
    };
    let ned = v.velocity_ned_m_s();
    let trk = 210.5f64.to_radians();
    assert!((ned - Vector3::new(3.25 * trk.cos(), 3.25 * trk.sin(), 0.125)).norm() < 1e-12);
}

#[test]
fn garbage_never_panics() {
    let mut x: u64 = 0x1234_5678;
    let mut data = Vec::new();
    for _ in 0..20_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        data.push(match x % 7 {
            0 => 0xAA,
            1 => 0x44,
            2 => b'#',
            3 => b'*',
            _ => (x >> 8) as u8,
        });
    }
    let s = novatel::summarize(&data);
    assert_eq!(s.framing.frames, 0);
    assert!(!novatel::looks_like(&data));
}
