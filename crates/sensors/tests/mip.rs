//! MIP framing, decoding, encoding and normalisation against real data and closed-form cases.

use std::collections::BTreeSet;

use sensors::mip::{
    self, DESC_SET_FILTER, DESC_SET_GNSS, DESC_SET_SENSOR, MipData, MipFramer, MipPacket,
    MipPacketBuilder, MipRecords,
};
use sensors::records::attitude_from_ned_frd_euler;
use sensors::{FixPosition, FixQuality, TimeBase};

const MODERN: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/sensors/mip_modern_device.bin"
);

fn modern() -> Vec<u8> {
    std::fs::read(MODERN).expect("fixture MIP log")
}

/// Independent dumb scanner: at every byte, test sync + Fletcher-16; jump over valid packets.
fn naive_scan(d: &[u8]) -> (Vec<usize>, u64) {
    let mut found = Vec::new();
    let mut bad = 0;
    let mut i = 0;
    while i + 4 <= d.len() {
        if d[i] == 0x75 && d[i + 1] == 0x65 {
            let end = i + 4 + d[i + 3] as usize;
            if end + 2 <= d.len() {
                let (mut a, mut b) = (0u32, 0u32);
                for &x in &d[i..end] {
                    a = (a + x as u32) % 256;
                    b = (b + a) % 256;
                }
                if a * 256 + b == d[end] as u32 * 256 + d[end + 1] as u32 {
                    found.push(i);
                    i = end + 2;
                    continue;
                }
                bad += 1;
            }
        }
        i += 1;
    }
    (found, bad)
}

#[test]
fn modern_device_counts_match_independent_scan() {
    let d = modern();
    let (naive, naive_bad) = naive_scan(&d);
    assert_eq!(naive.len(), 8384);
    assert_eq!(naive_bad, 0);
    let mut framer = MipFramer::new(&d);
    let offsets: Vec<usize> = framer.by_ref().map(|p| p.offset() as usize).collect();
    assert_eq!(offsets, naive);
    let stats = framer.stats();
    assert_eq!(stats.frames, 8384);
    assert_eq!(stats.bad_checksums, 0);
    assert_eq!(stats.truncated_tail_bytes, 0);
    let frame_bytes: usize = MipFramer::new(&d).map(|p| p.as_bytes().len()).sum();
    assert_eq!(
        frame_bytes as u64 + stats.skipped_bytes + stats.truncated_tail_bytes,
        d.len() as u64
    );
    let sets: BTreeSet<u8> = MipFramer::new(&d).map(|p| p.descriptor_set()).collect();
    assert_eq!(sets, BTreeSet::from([0x01, 0x80, 0x82, 0xA0]));
}

#[test]
fn modern_device_values_are_physically_plausible() {
    let d = modern();
    let mut records = MipRecords::new();
    let mut accel_norms = Vec::new();
    let mut attitudes = Vec::new();
    let mut last_time = std::collections::BTreeMap::new();
    let mut gravity_checks = 0;
    let mut gravity_angles = Vec::new();
    for p in MipFramer::new(&d) {
        let (mut accel, mut gyro, mut euler) = (None, None, None);
        for f in p.fields() {
            match MipData::decode(p.descriptor_set(), &f) {
                Ok(Some(MipData::ScaledAccel(a))) => {
                    accel = Some(nalgebra::Vector3::new(a[0], a[1], a[2]).cast::<f64>())
                }
                Ok(Some(MipData::ScaledGyro(g))) => {
                    gyro = Some(nalgebra::Vector3::new(g[0], g[1], g[2]).cast::<f64>())
                }
                Ok(Some(MipData::SensorEuler { roll, pitch, yaw })) => {
                    euler = Some((roll, pitch, yaw))
                }
                _ => {}
            }
        }
        if let Some(a) = accel {
            accel_norms.push(a.norm());
            assert!(a.norm() > 0.5 && a.norm() < 2.0, "{a:?}");
        }
        // When (nearly) still, the accelerometer measures −g: in FRD it is
        // R_nb^T · (0, 0, −1 g). Check that against the reported Euler angles.
        if let (Some(a), Some(g), Some((r, p_, y))) = (accel, gyro, euler)
            && g.norm() < 0.05
            && (a.norm() - 1.0).abs() < 0.03
        {
            let r_nb = nalgebra::Rotation3::from_euler_angles(r.into(), p_.into(), y.into());
            let expected = r_nb.inverse() * nalgebra::Vector3::new(0.0, 0.0, -1.0);
            gravity_angles.push(a.angle(&expected));
            gravity_checks += 1;
        }
        let r = records.decode_packet(&p, None);
        if let Some(t) = r.time {
            // The shared reference time (0xD5) is monotonic per descriptor set.
            let prev = last_time.insert(p.descriptor_set(), t.seconds);
            assert!(
                prev.is_none_or(|prev| t.seconds > prev),
                "time went back in set {:#x}",
                p.descriptor_set()
            );
        }
        if let Some(a) = r.attitude {
            attitudes.push(a);
        }
        assert!(
            r.position.is_none(),
            "this device log has no GNSS or filter position"
        );
    }
    assert!(gravity_checks > 100, "{gravity_checks}");
    // The complementary filter lags a hand-moved device a little: median within 3°, all within 15°.
    gravity_angles.sort_by(f64::total_cmp);
    assert!(gravity_angles[gravity_angles.len() / 2] < 3f64.to_radians());
    assert!(gravity_angles.iter().all(|a| *a < 15f64.to_radians()));
    assert_eq!(accel_norms.len(), 4473);
    accel_norms.sort_by(f64::total_cmp);
    let median = accel_norms[accel_norms.len() / 2];
    assert!((median - 1.0).abs() < 0.02, "median |accel| = {median} g");
    // 1788 sensor Euler (0x80/0x0C) + 714 filter Euler (0x82/0x05).
    // Packet layouts in this log (checked by hand): 894 sensor packets
    // D5 D6 04 05 06 0C, 894 sensor packets 06 0C without any timestamp,
    // 714 filter packets D5 05. Euler angles without a time are dropped and counted.
    assert_eq!(attitudes.len(), 894 + 714);
    assert_eq!(records.stats().attitudes, 1608);
    assert_eq!(records.stats().untimed, 894);
    for a in &attitudes {
        assert_eq!(a.time.base, TimeBase::Device);
        assert!((a.orientation.quaternion().norm() - 1.0).abs() < 1e-12);
        assert!(a.valid);
    }
    // Sensor-set Euler packets carry the gyro; rates of a hand-moved device.
    let with_rate: Vec<_> = attitudes
        .iter()
        .filter_map(|a| a.angular_rate_flu_rad_s)
        .collect();
    assert_eq!(with_rate.len(), 894);
    assert!(with_rate.iter().all(|w| w.norm() < 10.0));
}

#[test]
fn summary_of_modern_device() {
    let d = modern();
    let s = mip::summarize(&d);
    assert_eq!(s.format, "mip");
    assert_eq!(s.framing.frames, 8384);
    assert_eq!(s.framing.bad_checksums, 0);
    assert_eq!(s.messages["0x80/0x0C"].count, 1788);
    assert_eq!(s.messages["0x80/0x04"].count, 4473);
    assert_eq!(s.messages["0x82/0x05"].count, 714);
    assert_eq!(s.messages["0xA0/0xD5"].count, 512);
    assert_eq!(s.messages["0x01/0xF1"].count, 1);
    assert_eq!(s.time_base, Some(TimeBase::Device));
    let (a, b) = s.time_span_s.unwrap();
    assert!(b > a && b - a < 3600.0, "{a}..{b}");
    assert!(s.fix_quality.is_empty());
    let rate = s.messages["0x80/0x04"].rate_hz().unwrap();
    assert!(rate > 1.0 && rate < 2000.0, "{rate}");
}

#[test]
fn euler_packet_decodes_to_the_records_quaternion() {
    for &(roll, pitch, yaw) in &[
        (0.0f32, 0.0f32, std::f32::consts::FRAC_PI_2),
        (0.3, -0.2, 2.5),
        (std::f32::consts::PI, 0.0, 0.0),
        (-1.0, 1.2, -3.0),
    ] {
        for set in [DESC_SET_SENSOR, DESC_SET_FILTER] {
            let mut b = MipPacketBuilder::new(set);
            let euler = if set == DESC_SET_SENSOR {
                MipData::SensorEuler { roll, pitch, yaw }
            } else {
                MipData::FilterEuler {
                    roll,
                    pitch,
                    yaw,
                    flags: 1,
                }
            };
            b.push(&euler).unwrap();
            b.push(&MipData::ReferenceTime {
                nanoseconds: 1_500_000_000,
            })
            .unwrap();
            let bytes = b.finish();
            let p = MipPacket::parse(&bytes, 0).unwrap();
            let r = MipRecords::new().decode_packet(&p, Some(7));
            let a = r.attitude.unwrap();
            let expected = attitude_from_ned_frd_euler(roll.into(), pitch.into(), yaw.into());
            assert!(a.orientation.angle_to(&expected) < 1e-12);
            assert_eq!(a.time.seconds, 1.5);
            assert_eq!(a.host_receive_ns, Some(7));
            assert!(a.valid);
        }
    }
    // Closed form: yaw 90° faces east; the filter's valid flag 0 marks it invalid.
    let mut b = MipPacketBuilder::new(DESC_SET_FILTER);
    b.push(&MipData::FilterEuler {
        roll: 0.0,
        pitch: 0.0,
        yaw: std::f32::consts::FRAC_PI_2,
        flags: 0,
    })
    .unwrap();
    b.push(&MipData::FilterGpsTimestamp {
        tow_s: 10.0,
        week: 2000,
        flags: 1,
    })
    .unwrap();
    let bytes = b.finish();
    let a = MipRecords::new()
        .decode_packet(&MipPacket::parse(&bytes, 0).unwrap(), None)
        .attitude
        .unwrap();
    assert!(!a.valid);
    assert_eq!(a.time.base, TimeBase::Gps);
    assert_eq!(a.time.seconds, 2000.0 * 604_800.0 + 10.0);
    let fwd = a.orientation * nalgebra::Vector3::x();
    assert!((fwd - nalgebra::Vector3::x()).norm() < 1e-7, "{fwd:?}");
}

#[test]
fn gyro_frd_becomes_flu_and_gps_correlation_time_is_used() {
    let mut b = MipPacketBuilder::new(DESC_SET_SENSOR);
    b.push(&MipData::SensorEuler {
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
    })
    .unwrap();
    b.push(&MipData::ScaledGyro([0.1, 0.2, 0.3])).unwrap();
    b.push(&MipData::SensorGpsTimestamp {
        tow_s: 345_600.25,
        week: 2259,
        flags: 0x1F,
    })
    .unwrap();
    let bytes = b.finish();
    let a = MipRecords::new()
        .decode_packet(&MipPacket::parse(&bytes, 0).unwrap(), None)
        .attitude
        .unwrap();
    let w = a.angular_rate_flu_rad_s.unwrap();
    assert!((w - nalgebra::Vector3::new(0.1, -0.2, -0.3)).norm() < 1e-6);
    assert_eq!(
        a.time.seconds,
        sensors::time::gps_seconds_from_week_tow(2259, 345_600.25)
    );
    // Without the TOW/week valid flags the GPS time is not trusted and nothing else times the packet.
    let mut b = MipPacketBuilder::new(DESC_SET_SENSOR);
    b.push(&MipData::SensorEuler {
        roll: 0.0,
        pitch: 0.0,
        yaw: 0.0,
    })
    .unwrap();
    b.push(&MipData::SensorGpsTimestamp {
        tow_s: 1.0,
        week: 1,
        flags: 0x07,
    })
    .unwrap();
    let bytes = b.finish();
    let mut rec = MipRecords::new();
    assert!(
        rec.decode_packet(&MipPacket::parse(&bytes, 0).unwrap(), None)
            .attitude
            .is_none()
    );
    assert_eq!(rec.stats().untimed, 1);
}

#[test]
fn gnss_packet_becomes_a_position_fix() {
    let mut b = MipPacketBuilder::new(DESC_SET_GNSS);
    b.push(&MipData::GnssGpsTime {
        tow_s: 100.5,
        week: 2100,
        flags: 3,
    })
    .unwrap();
    b.push(&MipData::GnssLlh {
        lat_deg: 50.0755,
        lon_deg: 14.4378,
        ellipsoid_height_m: 250.25,
        msl_height_m: 205.0,
        horizontal_accuracy_m: 0.02,
        vertical_accuracy_m: 0.03,
        flags: 0x1F,
    })
    .unwrap();
    b.push(&MipData::GnssFixInfo {
        fix_type: 6,
        num_sv: 14,
        fix_flags: 0,
        flags: 7,
    })
    .unwrap();
    let bytes = b.finish();
    let mut rec = MipRecords::new();
    let fix = rec
        .decode_packet(&MipPacket::parse(&bytes, 0).unwrap(), None)
        .position
        .unwrap();
    assert_eq!(fix.quality, FixQuality::RtkFixed);
    assert_eq!(fix.time.seconds, 2100.0 * 604_800.0 + 100.5);
    assert_eq!(
        fix.position,
        FixPosition::Geodetic {
            lat_deg: 50.0755,
            lon_deg: 14.4378,
            height_m: 250.25
        }
    );
    assert!((fix.sigma_horizontal_m.unwrap() - 0.02).abs() < 1e-7);
    assert_eq!(fix.satellites, Some(14));

    // UTC time (with leap seconds) times a packet without GPS time; fix info from the
    // previous packet carries over; SBAS flag maps to SBAS.
    let mut b = MipPacketBuilder::new(DESC_SET_GNSS);
    b.push(&MipData::GnssFixInfo {
        fix_type: 0,
        num_sv: 9,
        fix_flags: 1,
        flags: 7,
    })
    .unwrap();
    let info = b.finish();
    rec.decode_packet(&MipPacket::parse(&info, 0).unwrap(), None);
    let mut b = MipPacketBuilder::new(DESC_SET_GNSS);
    b.push(&MipData::GnssUtc {
        year: 2017,
        month: 1,
        day: 1,
        hour: 0,
        minute: 0,
        second: 0,
        millisecond: 500,
        flags: 3,
    })
    .unwrap();
    b.push(&MipData::GnssLlh {
        lat_deg: 1.0,
        lon_deg: 2.0,
        ellipsoid_height_m: 3.0,
        msl_height_m: 0.0,
        horizontal_accuracy_m: 0.0,
        vertical_accuracy_m: 0.0,
        flags: 0x03,
    })
    .unwrap();
    let bytes = b.finish();
    let fix = rec
        .decode_packet(&MipPacket::parse(&bytes, 0).unwrap(), None)
        .position
        .unwrap();
    assert_eq!(fix.quality, FixQuality::Sbas);
    // 2017-01-01T00:00:00.5 UTC = GPS week 1930, TOW 18.5 s.
    assert_eq!(fix.time.seconds, 1930.0 * 604_800.0 + 18.5);
    assert_eq!(fix.sigma_horizontal_m, None);
    assert_eq!(fix.satellites, Some(9));

    // Invalid lat/lon flags: no fix, counted.
    let mut b = MipPacketBuilder::new(DESC_SET_FILTER);
    b.push(&MipData::FilterLlh {
        lat_deg: 1.0,
        lon_deg: 2.0,
        ellipsoid_height_m: 3.0,
        flags: 0,
    })
    .unwrap();
    b.push(&MipData::FilterGpsTimestamp {
        tow_s: 1.0,
        week: 2000,
        flags: 1,
    })
    .unwrap();
    let bytes = b.finish();
    assert!(
        rec.decode_packet(&MipPacket::parse(&bytes, 0).unwrap(), None)
            .position
            .is_none()
    );
    assert_eq!(rec.stats().invalid_positions, 1);
}

fn all_variants() -> Vec<(u8, MipData)> {
    vec![
        (0x80, MipData::ScaledAccel([0.1, -0.2, -0.98])),
        (0x80, MipData::ScaledGyro([1e-3, 2e-3, -3e-3])),
        (
            0x80,
            MipData::SensorEuler {
                roll: 0.1,
                pitch: 0.2,
                yaw: -3.0,
            },
        ),
        (
            0x80,
            MipData::SensorGpsTimestamp {
                tow_s: 12.5,
                week: 2200,
                flags: 0x1F,
            },
        ),
        (
            0x81,
            MipData::GnssLlh {
                lat_deg: -33.5,
                lon_deg: 151.25,
                ellipsoid_height_m: 12.0,
                msl_height_m: -10.0,
                horizontal_accuracy_m: 1.5,
                vertical_accuracy_m: 2.5,
                flags: 0x1F,
            },
        ),
        (
            0x81,
            MipData::GnssUtc {
                year: 2024,
                month: 2,
                day: 29,
                hour: 23,
                minute: 59,
                second: 60,
                millisecond: 999,
                flags: 3,
            },
        ),
        (
            0x91,
            MipData::GnssGpsTime {
                tow_s: 604_799.999,
                week: 2300,
                flags: 3,
            },
        ),
        (
            0x81,
            MipData::GnssFixInfo {
                fix_type: 5,
                num_sv: 20,
                fix_flags: 2,
                flags: 7,
            },
        ),
        (
            0x82,
            MipData::FilterLlh {
                lat_deg: 50.0,
                lon_deg: 14.0,
                ellipsoid_height_m: 300.0,
                flags: 1,
            },
        ),
        (
            0x82,
            MipData::FilterEuler {
                roll: 0.5,
                pitch: -0.5,
                yaw: 1.0,
                flags: 1,
            },
        ),
        (
            0x82,
            MipData::FilterStatus {
                filter_state: 4,
                dynamics_mode: 1,
                status_flags: 0x1234,
            },
        ),
        (
            0x82,
            MipData::FilterGpsTimestamp {
                tow_s: 1.0,
                week: 3,
                flags: 1,
            },
        ),
        (
            0x82,
            MipData::SharedGpsTime {
                tow_s: 7.0,
                week: 8,
                flags: 3,
            },
        ),
        (
            0xA0,
            MipData::ReferenceTime {
                nanoseconds: u64::MAX - 1,
            },
        ),
    ]
}

#[test]
fn every_typed_field_round_trips() {
    for (set, data) in all_variants() {
        let mut b = MipPacketBuilder::new(set);
        b.push(&data).unwrap();
        b.push_field(0x77, &[1, 2, 3]).unwrap(); // an unknown field is skipped
        let bytes = b.finish();
        let p = MipPacket::parse(&bytes, 0).unwrap();
        let fields: Vec<_> = p.fields().collect();
        assert_eq!(fields.len(), 2);
        assert_eq!(MipData::decode(set, &fields[0]).unwrap(), Some(data));
        assert_eq!(MipData::decode(set, &fields[1]).unwrap(), None);
        // Wrong length for a known field is an error, not a wrong value.
        let short = mip::encode_packet(set, &[(data.descriptor(), &[0u8; 3])]).unwrap();
        let p = MipPacket::parse(&short, 0).unwrap();
        assert!(MipData::decode(set, &p.fields().next().unwrap()).is_err());
    }
}

#[test]
fn real_packets_re_encode_byte_for_byte() {
    let d = modern();
    for p in MipFramer::new(&d) {
        let fields: Vec<(u8, &[u8])> = p.fields().map(|f| (f.descriptor, f.data)).collect();
        assert_eq!(
            mip::encode_packet(p.descriptor_set(), &fields).unwrap(),
            p.as_bytes()
        );
    }
}

#[test]
fn resynchronises_through_noise_without_losing_packets() {
    let d = modern();
    let packets: Vec<&[u8]> = MipFramer::new(&d).map(|p| p.as_bytes()).collect();
    let mut rng = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        rng ^= rng << 13;
        rng ^= rng >> 7;
        rng ^= rng << 17;
        rng
    };
    let mut stream = Vec::new();
    let mut expected = Vec::new();
    for p in &packets {
        match next() % 6 {
            0 => {
                // Garbage with fake sync words and a fake length.
                for _ in 0..(next() % 20) {
                    stream.push(next() as u8);
                }
                stream.extend_from_slice(&[0x75, 0x65, 0x80, (next() % 255) as u8]);
            }
            1 => {
                // Corrupted copy of this packet (one flipped bit), then the packet itself.
                let mut bad = p.to_vec();
                let i = (next() as usize) % bad.len();
                bad[i] ^= 1 << (next() % 8);
                stream.extend_from_slice(&bad);
            }
            2 => {
                // Truncated copy of this packet.
                stream.extend_from_slice(&p[..p.len() / 2]);
            }
            _ => {}
        }
        let start = stream.len();
        stream.extend_from_slice(p);
        expected.push((start, p.to_vec()));
    }
    let mut framer = MipFramer::new(&stream);
    let got: Vec<(usize, Vec<u8>)> = framer
        .by_ref()
        .map(|p| (p.offset() as usize, p.as_bytes().to_vec()))
        .collect();
    assert_eq!(got.len(), expected.len());
    assert!(got == expected);
    let s = framer.stats();
    assert!(s.bad_checksums > 0 && s.skipped_bytes > 0);
}

#[test]
fn truncated_tail_is_counted_not_fatal() {
    let d = modern();
    let last = MipFramer::new(&d).last().unwrap();
    let cut = last.offset() as usize + 5;
    let mut framer = MipFramer::new(&d[..cut]);
    assert_eq!(framer.by_ref().count(), 8383);
    assert_eq!(framer.stats().truncated_tail_bytes, 5);
    // A lone sync byte at the very end is a (1-byte) tail too.
    let mut framer = MipFramer::new(&[0x75]);
    assert!(framer.next().is_none());
    assert_eq!(framer.stats().truncated_tail_bytes, 1);
}

#[test]
fn single_packet_parse_errors_name_the_problem() {
    let mut b = MipPacketBuilder::new(0x80);
    b.push(&MipData::ScaledAccel([0.0; 3])).unwrap();
    let good = b.finish();
    assert!(MipPacket::parse(&good, 0).is_ok());
    let mut bad = good.clone();
    bad[6] ^= 0xFF;
    assert!(matches!(
        MipPacket::parse(&bad, 40),
        Err(sensors::Error::Checksum { offset: 40, .. })
    ));
    assert!(matches!(
        MipPacket::parse(&good[..good.len() - 1], 0),
        Err(sensors::Error::Truncated { .. })
    ));
    assert!(matches!(
        MipPacket::parse(&[0u8; 8], 0),
        Err(sensors::Error::BadMagic { .. })
    ));
    // Checksum-valid but field lengths that do not fill the payload.
    let mut impossible = vec![0x75, 0x65, 0x80, 0x03, 0x05, 0x04, 0x00];
    let c = mip::fletcher16(&impossible);
    impossible.extend_from_slice(&c.to_be_bytes());
    assert!(matches!(
        MipPacket::parse(&impossible, 0),
        Err(sensors::Error::Malformed { .. })
    ));
    let mut framer = MipFramer::new(&impossible);
    assert!(framer.next().is_none());
    assert_eq!(framer.malformed_packets(), 1);
    // The encoder refuses payloads over 255 bytes.
    let mut b = MipPacketBuilder::new(0x80);
    assert!(b.push_field(1, &[0u8; 200]).is_ok());
    assert!(b.push_field(2, &[0u8; 60]).is_err());
}

#[test]
fn fletcher16_matches_the_manual_ping_example() {
    // MIP "Ping" (0x01, 0x01) from the 3DM-GX4-45 manual: 75 65 01 02 02 01 E0 C6.
    let ping = [0x75, 0x65, 0x01, 0x02, 0x02, 0x01, 0xE0, 0xC6];
    let p = MipPacket::parse(&ping, 0).unwrap();
    assert_eq!(p.descriptor_set(), 0x01);
    assert_eq!(p.fields().next().unwrap().descriptor, 0x01);
}
