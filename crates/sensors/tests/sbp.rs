//! SBP framing, decoding, encoding and normalisation against real logs.

use sensors::sbp::{
    self, MsgBaselineNedDepA, MsgGpsTime, MsgGpsTimeDepA, MsgPosLlh, MsgPosLlhDepA, MsgVelNedDepA,
    SbpFrame, SbpFramer, SbpNavMessage, SbpRecords,
};
use sensors::{FixPosition, FixQuality, PositionFix};

macro_rules! log_path {
    ($name:literal) => {
        concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/fixtures/sensors/",
            $name
        )
    };
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(path).expect("fixture SBP log")
}

/// Independent naive scanner: try a bit-by-bit CRC-16/XMODEM at every 0x55;
/// jump over a valid frame. Returns (frame offsets, bytes of a cut final frame).
fn naive_scan(d: &[u8]) -> (Vec<usize>, usize) {
    fn crc(bytes: &[u8]) -> u16 {
        let mut c: u16 = 0;
        for &b in bytes {
            c ^= (b as u16) << 8;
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
    let mut found = Vec::new();
    let mut tail = 0;
    let mut i = 0;
    while i < d.len() {
        if d[i] == 0x55 && i + 6 <= d.len() {
            let end = i + 6 + d[i + 5] as usize;
            if end + 2 <= d.len() {
                if crc(&d[i + 1..end]) == u16::from_le_bytes([d[end], d[end + 1]]) {
                    found.push(i);
                    i = end + 2;
                    continue;
                }
            } else if tail == 0 {
                tail = d.len() - i;
            }
        }
        i += 1;
    }
    (found, tail)
}

fn check_counts(path: &str, expected: u64) -> Vec<u8> {
    let d = read(path);
    let (naive, _) = naive_scan(&d);
    assert_eq!(naive.len() as u64, expected, "{path}");
    let mut framer = SbpFramer::new(&d);
    let offsets: Vec<usize> = framer.by_ref().map(|f| f.offset() as usize).collect();
    assert_eq!(offsets, naive, "{path}");
    let s = framer.stats();
    assert_eq!(s.frames, expected);
    let frame_bytes: usize = SbpFramer::new(&d).map(|f| f.as_bytes().len()).sum();
    assert_eq!(
        frame_bytes as u64 + s.skipped_bytes + s.truncated_tail_bytes,
        d.len() as u64
    );
    d
}

#[test]
fn short_log_counts() {
    let d = check_counts(log_path!("sbp_short.sbp"), 2395);
    let s = sbp::summarize(&d);
    assert_eq!(s.framing.truncated_tail_bytes, 0);
    // "Mostly invalid fixes": 187 of 188 POS_LLH have fix mode 0.
    assert_eq!(s.fix_quality.get(&FixQuality::None), Some(&187));
    assert_eq!(s.fix_quality.get(&FixQuality::Spp), Some(&1));
    // Most GPS_TIME messages are invalid (time source 0): those epochs cannot be timed.
    let mut records = SbpRecords::new();
    let mut timed = 0;
    for f in SbpFramer::new(&d) {
        if let Some(m) = SbpNavMessage::decode(&f).unwrap() {
            records.push(&m, None, &mut |_| timed += 1);
        }
    }
    records.finish(&mut |_| timed += 1);
    assert!(records.stats().no_week > 300, "{:?}", records.stats());
    assert_eq!(timed + records.stats().no_week, 2 * 188);
    assert_eq!(s.messages["MSG_POS_LLH"].count, 188);
}

#[test]
fn sbas_log_counts_and_week() {
    let d = check_counts(log_path!("sbp_sbas_filter.sbp"), 7056);
    let mut records = SbpRecords::new();
    let mut fixes = Vec::new();
    for f in SbpFramer::new(&d) {
        if let Some(m) = SbpNavMessage::decode(&f).unwrap() {
            records.push(&m, None, &mut |fix| fixes.push(fix));
        }
    }
    records.finish(&mut |fix| fixes.push(fix));
    assert_eq!(records.week_reference().map(|w| w.0), Some(2259));
    let llh: Vec<&PositionFix> = fixes
        .iter()
        .filter(|f| matches!(f.position, FixPosition::Geodetic { .. }))
        .collect();
    assert_eq!(llh.len(), 160);
    assert!(llh.iter().all(|f| f.quality == FixQuality::Sbas));
    for f in &llh {
        let (week, _) = sensors::time::week_tow_from_gps_seconds(f.time.seconds);
        assert_eq!(week, 2259);
        let FixPosition::Geodetic {
            lat_deg,
            lon_deg,
            height_m,
        } = f.position
        else {
            unreachable!()
        };
        assert!(lat_deg.abs() <= 90.0 && lon_deg.abs() <= 180.0 && height_m.abs() < 10_000.0);
        assert!(f.sigma_horizontal_m.is_some_and(|s| s > 0.0 && s < 100.0));
        assert!(
            f.velocity_ned_m_s.is_some(),
            "VEL_NED of the same epoch attached"
        );
    }
    let s = sbp::summarize(&d);
    assert_eq!(s.fix_quality.get(&FixQuality::Sbas), Some(&160));
}

#[test]
fn rtk_float_log_counts() {
    let d = check_counts(log_path!("sbp_rtk_float.sbp"), 7330);
    let s = sbp::summarize(&d);
    assert_eq!(s.fix_quality.get(&FixQuality::RtkFloat), Some(&560));
    assert_eq!(s.messages["MSG_BASELINE_NED"].count, 640);
    assert_eq!(s.messages["MSG_VEL_NED"].count, 640);
    assert_eq!(s.messages["MSG_GPS_TIME"].count, 640);
    assert_eq!(s.messages["MSG_UTC_TIME"].count, 640);
    // Baselines of float epochs come out as BaselineNed in metres.
    let mut records = SbpRecords::new();
    let mut baselines = 0;
    for f in SbpFramer::new(&d) {
        if let Some(m) = SbpNavMessage::decode(&f).unwrap() {
            records.push(&m, None, &mut |fix| {
                if let FixPosition::BaselineNed {
                    north_m,
                    east_m,
                    down_m,
                } = fix.position
                    && fix.quality == FixQuality::RtkFloat
                {
                    baselines += 1;
                    assert!(
                        north_m.abs() < 100_000.0
                            && east_m.abs() < 100_000.0
                            && down_m.abs() < 100_000.0
                    );
                }
            });
        }
    }
    records.finish(&mut |_| {});
    assert!(baselines >= 559, "{baselines}");
}

#[test]
fn piksi_multi_log_counts_and_truncated_tail() {
    let d = check_counts(log_path!("sbp_piksi_multi_1.1.26.sbp"), 61599);
    let (_, naive_tail) = naive_scan(&d);
    let mut framer = SbpFramer::new(&d);
    framer.by_ref().count();
    assert!(framer.stats().truncated_tail_bytes > 0);
    assert_eq!(framer.stats().truncated_tail_bytes as usize, naive_tail);
    let s = sbp::summarize(&d);
    assert_eq!(s.framing.frames, 61599);
    assert_eq!(s.messages["MSG_POS_LLH"].count, 4686);
    assert_eq!(s.fix_quality.get(&FixQuality::Spp), Some(&4276));
    assert_eq!(s.total_messages(), 61599);
    let (a, b) = s.time_span_s.unwrap();
    assert!(b > a && b - a < 86_400.0);
    // The firmware 1.1.26 log is from 2017-05-13: GPS week 1949.
    assert_eq!(sensors::time::week_tow_from_gps_seconds(a).0, 1949);
}

#[test]
fn noisy_stream_loses_no_valid_frame() {
    let d = read(log_path!("sbp_piksi_multi_1.1.26.sbp"));
    let frames: Vec<&[u8]> = SbpFramer::new(&d)
        .take(20_000)
        .map(|f| f.as_bytes())
        .collect();
    let mut rng = 0x9E37_79B9_7F4A_7C15u64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut stream = Vec::new();
    let mut expected = Vec::new();
    for f in &frames {
        match next() % 5 {
            0 => {
                // Random garbage, sprinkled with fake preambles.
                for _ in 0..(next() % 30) {
                    let b = next() as u8;
                    stream.push(if b < 64 { 0x55 } else { b });
                }
            }
            1 => {
                // A corrupted frame (one bit flipped: CRC fails) before the real one.
                let mut bad = f.to_vec();
                let i = 1 + (next() as usize) % (bad.len() - 1);
                bad[i] ^= 1 << (next() % 8);
                stream.extend_from_slice(&bad);
            }
            2 => {
                // A fake preamble whose length would swallow the next real frame.
                stream.extend_from_slice(&[0x55, 0x0A, 0x02, 0x00, 0x00, (next() % 256) as u8]);
            }
            3 => {
                // Garbage inside a frame copy (destroys that copy), then the real frame.
                let mut bad = f.to_vec();
                let i = 1 + (next() as usize) % (bad.len() - 1);
                bad.insert(i, next() as u8);
                stream.extend_from_slice(&bad);
            }
            _ => {}
        }
        expected.push((stream.len(), f.to_vec()));
        stream.extend_from_slice(f);
    }
    let mut framer = SbpFramer::new(&stream);
    let got: Vec<(usize, Vec<u8>)> = framer
        .by_ref()
        .map(|f| (f.offset() as usize, f.as_bytes().to_vec()))
        .collect();
    // Every real frame comes out, in order, at its offset. Extra frames may only be
    // genuine valid frames inside the noise (e.g. the all-zero empty frames that real
    // payloads contain, exposed when the frame around them is corrupted).
    let mut it = got.iter();
    for e in &expected {
        assert!(it.any(|g| g == e), "frame at {} lost or reordered", e.0);
    }
    let real: std::collections::BTreeMap<usize, usize> =
        expected.iter().map(|(o, b)| (*o, o + b.len())).collect();
    for (o, b) in &got {
        if real.get(o) == Some(&(o + b.len())) {
            continue;
        }
        let overlaps = real
            .range(..o + b.len())
            .next_back()
            .is_some_and(|(_, end)| end > o);
        assert!(!overlaps, "extra frame at {o} overlaps a real frame");
        assert!(sensors::sbp::SbpFrame::parse(b, 0).is_ok());
    }
    let s = framer.stats();
    assert!(s.bad_checksums > 1000, "{s:?}");
}

#[test]
fn real_frames_re_encode_byte_for_byte() {
    let d = read(log_path!("sbp_rtk_float.sbp"));
    let mut nav = 0;
    for f in SbpFramer::new(&d) {
        let mut out = Vec::new();
        sbp::encode_frame(f.msg_type(), f.sender(), f.payload(), &mut out).unwrap();
        assert_eq!(out, f.as_bytes());
        if let Some(m) = SbpNavMessage::decode(&f).unwrap() {
            // The sbp crate's serialiser agrees with the original bytes.
            assert_eq!(m.encode_frame(f.sender()).unwrap(), f.as_bytes());
            nav += 1;
        }
    }
    assert_eq!(nav, 640 * 5);
}

fn frame_of(msg: &SbpNavMessage, sender: u16) -> Vec<u8> {
    msg.encode_frame(sender).unwrap()
}

#[test]
fn legacy_dep_a_messages_use_their_own_fix_codes() {
    let mut bytes = Vec::new();
    let time = SbpNavMessage::GpsTimeDepA(MsgGpsTimeDepA {
        sender_id: None,
        wn: 1800,
        tow: 100_000,
        ns_residual: 0,
        flags: 0,
    });
    bytes.extend(frame_of(&time, 7));
    let pos = |flags: u8, tow: u32| {
        SbpNavMessage::PosLlhDepA(MsgPosLlhDepA {
            sender_id: None,
            tow,
            lat: 37.77,
            lon: -122.42,
            height: 10.0,
            h_accuracy: 0,
            v_accuracy: 0,
            n_sats: 8,
            flags,
        })
    };
    bytes.extend(frame_of(&pos(1, 100_000), 7)); // fixed RTK
    bytes.extend(frame_of(
        &SbpNavMessage::BaselineNedDepA(MsgBaselineNedDepA {
            sender_id: None,
            tow: 100_000,
            n: 1500,
            e: -2500,
            d: 100,
            h_accuracy: 0,
            v_accuracy: 0,
            n_sats: 8,
            flags: 0, // float RTK in the legacy baseline codes
        }),
        7,
    ));
    bytes.extend(frame_of(
        &SbpNavMessage::VelNedDepA(MsgVelNedDepA {
            sender_id: None,
            tow: 100_000,
            n: 1000,
            e: 0,
            d: -500,
            h_accuracy: 0,
            v_accuracy: 0,
            n_sats: 8,
            flags: 0,
        }),
        7,
    ));
    bytes.extend(frame_of(&pos(2, 100_100), 7)); // float RTK
    bytes.extend(frame_of(&pos(0, 100_200), 7)); // SPP
    bytes.extend(frame_of(&pos(0x08, 100_300), 7)); // MSL height: dropped
    let mut records = SbpRecords::new();
    let mut fixes = Vec::new();
    for f in SbpFramer::new(&bytes) {
        let m = SbpNavMessage::decode(&f).unwrap().unwrap();
        records.push(&m, Some(42), &mut |fix| fixes.push(fix));
    }
    records.finish(&mut |fix| fixes.push(fix));
    let q: Vec<FixQuality> = fixes.iter().map(|f| f.quality).collect();
    assert_eq!(
        q,
        [
            FixQuality::RtkFixed,
            FixQuality::RtkFloat,
            FixQuality::RtkFloat,
            FixQuality::Spp
        ]
    );
    assert_eq!(fixes[0].time.seconds, 1800.0 * 604_800.0 + 100.0);
    assert_eq!(
        fixes[1].position,
        FixPosition::BaselineNed {
            north_m: 1.5,
            east_m: -2.5,
            down_m: 0.1
        }
    );
    assert_eq!(
        fixes[0].velocity_ned_m_s,
        Some(nalgebra::Vector3::new(1.0, 0.0, -0.5))
    );
    assert_eq!(fixes[1].velocity_ned_m_s, fixes[0].velocity_ned_m_s);
    assert_eq!(fixes[2].velocity_ned_m_s, None);
    assert_eq!(
        fixes[0].sigma_horizontal_m, None,
        "legacy accuracy 0 = not implemented"
    );
    assert_eq!(fixes[0].host_receive_ns, Some(42));
    assert_eq!(records.stats().msl_height, 1);
    let s = sbp::summarize(&bytes);
    assert_eq!(s.messages["MSG_POS_LLH_DEP_A"].count, 4);
    assert_eq!(s.messages["MSG_GPS_TIME_DEP_A"].count, 1);
    assert_eq!(s.messages["MSG_BASELINE_NED_DEP_A"].count, 1);
    assert_eq!(s.messages["MSG_VEL_NED_DEP_A"].count, 1);
}

#[test]
fn week_rolls_over_when_tow_wraps() {
    let mut records = SbpRecords::new();
    let mut fixes = Vec::new();
    let t = SbpNavMessage::GpsTime(MsgGpsTime {
        sender_id: None,
        wn: 2000,
        tow: 604_799_000,
        ns_residual: 0,
        flags: 1,
    });
    records.push(&t, None, &mut |f| fixes.push(f));
    let pos = |tow: u32, flags: u8| {
        SbpNavMessage::PosLlh(MsgPosLlh {
            sender_id: None,
            tow,
            lat: 1.0,
            lon: 2.0,
            height: 3.0,
            h_accuracy: 15,
            v_accuracy: 30,
            n_sats: 12,
            flags,
        })
    };
    records.push(&pos(604_799_000, 4), None, &mut |f| fixes.push(f));
    records.push(&pos(200, 3), None, &mut |f| fixes.push(f)); // next week, GPS_TIME not yet seen
    records.finish(&mut |f| fixes.push(f));
    assert_eq!(fixes.len(), 2);
    assert_eq!(fixes[0].quality, FixQuality::RtkFixed);
    assert_eq!(fixes[0].time.seconds, 2000.0 * 604_800.0 + 604_799.0);
    assert_eq!(fixes[1].quality, FixQuality::RtkFloat);
    assert_eq!(fixes[1].time.seconds, 2001.0 * 604_800.0 + 0.2);
    assert_eq!(fixes[0].sigma_horizontal_m, Some(0.015));
    assert_eq!(fixes[0].sigma_vertical_m, Some(0.03));
    assert_eq!(fixes[0].satellites, Some(12));
    // Before any GPS_TIME the week is unknown: the fix is dropped and counted.
    let mut fresh = SbpRecords::new();
    fresh.push(&pos(1000, 1), None, &mut |_| panic!("no week yet"));
    assert_eq!(fresh.stats().no_week, 1);
    // An invalid GPS_TIME (time source 0) does not set the week.
    let bad = SbpNavMessage::GpsTime(MsgGpsTime {
        sender_id: None,
        wn: 0,
        tow: 0,
        ns_residual: 0,
        flags: 0,
    });
    fresh.push(&bad, None, &mut |_| {});
    assert_eq!(fresh.week_reference(), None);
}

#[test]
fn current_fix_mode_codes() {
    use sensors::sbp::fix_quality_current as q;
    assert_eq!(
        (0..8).map(q).collect::<Vec<_>>(),
        [
            Some(FixQuality::None),
            Some(FixQuality::Spp),
            Some(FixQuality::Dgnss),
            Some(FixQuality::RtkFloat),
            Some(FixQuality::RtkFixed),
            Some(FixQuality::DeadReckoning),
            Some(FixQuality::Sbas),
            None
        ]
    );
    // Bits above 2 (INS mode, TOW type) do not change the fix mode.
    assert_eq!(q(0x24), Some(FixQuality::RtkFixed));
}

#[test]
fn single_frame_parse_and_errors() {
    let mut f = Vec::new();
    sbp::encode_frame(0x020A, 0x1234, &[0u8; 34], &mut f).unwrap();
    let frame = SbpFrame::parse(&f, 10).unwrap();
    assert_eq!(
        (
            frame.msg_type(),
            frame.sender(),
            frame.payload().len(),
            frame.offset()
        ),
        (0x020A, 0x1234, 34, 10)
    );
    let mut bad = f.clone();
    bad[8] ^= 4;
    assert!(matches!(
        SbpFrame::parse(&bad, 3),
        Err(sensors::Error::Checksum { offset: 3, .. })
    ));
    assert!(matches!(
        SbpFrame::parse(&f[..20], 0),
        Err(sensors::Error::Truncated { .. })
    ));
    assert!(matches!(
        SbpFrame::parse(&[0u8; 8], 0),
        Err(sensors::Error::BadMagic { .. })
    ));
    // A POS_LLH frame with too short a payload is a decode error naming the frame's offset.
    let mut short = vec![0xAA; 5];
    sbp::encode_frame(0x020A, 1, &[0u8; 10], &mut short).unwrap();
    let frame = SbpFramer::new(&short).next().unwrap();
    assert!(matches!(
        SbpNavMessage::decode(&frame),
        Err(sensors::Error::Malformed { offset: 5, .. })
    ));
    assert!(sbp::encode_frame(1, 1, &[0u8; 256], &mut Vec::new()).is_err());
    assert_eq!(sbp::message_name(0x0201), Some("MSG_POS_LLH_DEP_A"));
    assert_eq!(sbp::message_name(0x1234), None);
}
