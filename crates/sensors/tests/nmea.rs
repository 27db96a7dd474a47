//! NMEA framing and decoding against the real log, dating and midnight
//! rollover, and encoder round trips.

use sensors::nmea::{self, Date, DateTracker, Framer, Gga, Nmea, Rmc, Vtg, Zda, decode};
use sensors::{FixPosition, FixQuality};

const LOG: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/sensors/nmea_gga_rmc_gsv.log"
);

fn read_log() -> Vec<u8> {
    std::fs::read(LOG).expect("fixture NMEA log")
}

/// Independent scan: line by line, a sentence is `$…*hh` whose XOR matches.
fn naive_count(bytes: &[u8]) -> std::collections::BTreeMap<String, usize> {
    let text = String::from_utf8_lossy(bytes);
    let mut counts = std::collections::BTreeMap::new();
    for line in text.lines() {
        let line = line.trim_end();
        let Some(body) = line.strip_prefix('$').or_else(|| line.strip_prefix('!')) else {
            continue;
        };
        let Some((data, sum)) = body.rsplit_once('*') else {
            continue;
        };
        let Ok(sum) = u8::from_str_radix(sum, 16) else {
            continue;
        };
        if data.bytes().fold(0u8, |a, b| a ^ b) == sum {
            let addr = data.split(',').next().unwrap().to_owned();
            *counts.entry(addr).or_default() += 1;
        }
    }
    counts
}

#[test]
fn real_log_counts_match_naive_scan() {
    let bytes = read_log();
    let naive = naive_count(&bytes);
    assert_eq!(naive.values().sum::<usize>(), 518);
    let mut framer = Framer::new(&bytes);
    let mut counts = std::collections::BTreeMap::new();
    for s in framer.by_ref() {
        *counts.entry(s.address.to_owned()).or_default() += 1;
    }
    assert_eq!(counts, naive);
    let st = framer.stats();
    assert_eq!(st.frames, 518);
    assert_eq!(st.bad_checksums, 0);
    assert_eq!(st.truncated_tail_bytes, 0);
    assert_eq!(
        st.skipped_bytes, 0,
        "every byte is in a sentence with its line end"
    );

    let s = nmea::summarize(&bytes);
    assert_eq!(s.format, "nmea");
    assert_eq!(s.total_messages(), 518);
    assert_eq!(s.messages["GNGGA"].count, 36);
    assert_eq!(s.messages["GNRMC"].count, 36);
    assert_eq!(s.messages["GPGSV"].count, 102);
    assert_eq!(s.fix_quality.values().sum::<u64>(), 37); // 36 GNGGA + 1 empty GPGGA
    assert_eq!(s.fix_quality[&FixQuality::None], 1);
    assert!(nmea::looks_like(&bytes));
}

#[test]
fn real_gga_and_rmc_agree_and_are_dated() {
    let bytes = read_log();
    let mut ggas = Vec::new();
    let mut rmcs = Vec::new();
    for s in Framer::new(&bytes) {
        match decode(&s).unwrap() {
            Some(Nmea::Gga(g)) if g.lat_deg.is_some() => ggas.push(g),
            Some(Nmea::Rmc(r)) if r.valid => rmcs.push(r),
            _ => {}
        }
    }
    assert_eq!(ggas.len(), 36);
    assert_eq!(rmcs.len(), 36);
    let mut matched = 0;
    for g in &ggas {
        if let Some(r) = rmcs.iter().find(|r| r.time_of_day_s == g.time_of_day_s) {
            assert!((r.lat_deg.unwrap() - g.lat_deg.unwrap()).abs() < 1e-9);
            assert!((r.lon_deg.unwrap() - g.lon_deg.unwrap()).abs() < 1e-9);
            matched += 1;
        }
    }
    assert_eq!(matched, 36);
    // First fix, from the log: 052345.77, 4210.472433 N, 02445.362882 E,
    // altitude 171.9 m, separation 36.9 m, date 13 April 2022.
    let g = ggas[0];
    assert_eq!(g.time_of_day_s, Some(5.0 * 3600.0 + 23.0 * 60.0 + 45.77));
    assert!((g.lat_deg.unwrap() - (42.0 + 10.472433 / 60.0)).abs() < 1e-12);
    assert!((g.lon_deg.unwrap() - (24.0 + 45.362882 / 60.0)).abs() < 1e-12);
    assert_eq!(
        rmcs[0].date,
        Some(Date {
            year: 2022,
            month: 4,
            day: 13
        })
    );

    let nav = nmea::read_navigation(&bytes).unwrap();
    assert_eq!(nav.positions.len(), 36);
    assert_eq!(nav.incomplete_fixes, 0);
    let first = nav.positions[0];
    // 2022-04-13T05:23:45.77 UTC = UNIX 1649827425.77; GPS = UNIX − 315964800 + 18.
    let expected = 1_649_827_425.77 - 315_964_800.0 + 18.0;
    assert!(
        (first.time.seconds - expected).abs() < 1e-6,
        "{}",
        first.time.seconds
    );
    assert_eq!(first.quality, FixQuality::Spp);
    assert_eq!(first.satellites, Some(12));
    let FixPosition::Geodetic { height_m, .. } = first.position else {
        panic!()
    };
    assert!((height_m - (171.9 + 36.9)).abs() < 1e-9);
    assert!(
        nav.positions
            .windows(2)
            .all(|w| w[1].time.seconds > w[0].time.seconds)
    );
}

#[test]
fn fix_quality_indicators() {
    use nmea::fix_quality_of_indicator as q;
    assert_eq!(q(0), FixQuality::None);
    assert_eq!(q(1), FixQuality::Spp);
    assert_eq!(q(2), FixQuality::Dgnss);
    assert_eq!(q(4), FixQuality::RtkFixed);
    assert_eq!(q(5), FixQuality::RtkFloat);
    assert_eq!(q(6), FixQuality::DeadReckoning);
    assert_eq!(q(9), FixQuality::Sbas);
    assert_eq!(q(7), FixQuality::None);
}

#[test]
fn midnight_rollover_in_both_orders() {
    let mut d = DateTracker::default();
    assert_eq!(d.unix_s(10.0), None);
    // RMC at 23:59:59.5 on 2016-12-31, then GGA at 00:00:00.5: next day,
    // across the leap second of 2017-01-01 (17 → 18 s).
    d.set(
        Date {
            year: 2016,
            month: 12,
            day: 31,
        },
        86_399.5,
    );
    let t = d.gps_time(0.5).unwrap().seconds;
    assert_eq!(t, 1_483_228_800.5 - 315_964_800.0 + 18.0);
    let before = d.gps_time(86_399.5).unwrap().seconds;
    assert_eq!(before, 1_483_228_799.5 - 315_964_800.0 + 17.0);
    // RMC already on the new day, a late GGA from the old day.
    d.set(
        Date {
            year: 2017,
            month: 1,
            day: 1,
        },
        0.2,
    );
    assert_eq!(d.unix_s(86_399.9), Some(1_483_228_799.9));
    // A log where the date arrives after the first GGA of the night.
    let mut log = Vec::new();
    let gga = |t: f64| Gga {
        time_of_day_s: Some(t),
        lat_deg: Some(1.0),
        lon_deg: Some(2.0),
        quality: 4,
        satellites: Some(9),
        hdop: Some(0.9),
        altitude_msl_m: Some(10.0),
        geoid_separation_m: Some(-2.0),
        dgps_age_s: Some(1.0),
        station_id: Some(1),
    };
    nmea::encode_gga("GP", &gga(86_399.0), &mut log);
    nmea::encode_zda(
        "GP",
        &Zda {
            time_of_day_s: Some(0.0),
            date: Some(Date {
                year: 2020,
                month: 3,
                day: 1,
            }),
            zone_hours: Some(0),
            zone_minutes: Some(0),
        },
        &mut log,
    );
    nmea::encode_gga("GP", &gga(0.0), &mut log);
    let nav = nmea::read_navigation(&log).unwrap();
    assert_eq!(nav.positions.len(), 2);
    assert_eq!(
        nav.positions[1].time.seconds - nav.positions[0].time.seconds,
        1.0
    );
    assert_eq!(nav.positions[0].quality, FixQuality::RtkFixed);
}

#[test]
fn encoders_round_trip() {
    let g = Gga {
        time_of_day_s: Some(12.0 * 3600.0 + 34.0 * 60.0 + 56.78),
        lat_deg: Some(-33.856_789_012),
        lon_deg: Some(151.215_432_1),
        quality: 5,
        satellites: Some(14),
        hdop: Some(0.8),
        altitude_msl_m: Some(45.123),
        geoid_separation_m: Some(22.456),
        dgps_age_s: Some(1.2),
        station_id: Some(23),
    };
    let r = Rmc {
        time_of_day_s: g.time_of_day_s,
        valid: true,
        lat_deg: g.lat_deg,
        lon_deg: g.lon_deg,
        speed_knots: Some(12.5),
        course_deg: Some(270.25),
        date: Some(Date {
            year: 2023,
            month: 11,
            day: 30,
        }),
        magnetic_variation_deg: Some(-12.5),
        mode: Some('F'),
    };
    let z = Zda {
        time_of_day_s: g.time_of_day_s,
        date: r.date,
        zone_hours: Some(0),
        zone_minutes: Some(0),
    };
    let v = Vtg {
        course_true_deg: Some(270.25),
        course_magnetic_deg: None,
        speed_knots: Some(12.5),
        speed_kmh: Some(23.15),
        mode: Some('R'),
    };
    let mut out = Vec::new();
    nmea::encode_gga("GN", &g, &mut out);
    nmea::encode_rmc("GN", &r, &mut out);
    nmea::encode_zda("GN", &z, &mut out);
    nmea::encode_vtg("GP", &v, &mut out);
    assert_eq!(
        naive_count(&out).values().sum::<usize>(),
        4,
        "checksums valid per the naive scan"
    );
    let decoded: Vec<_> = Framer::new(&out)
        .map(|s| decode(&s).unwrap().unwrap())
        .collect();
    let Nmea::Gga(g2) = decoded[0] else { panic!() };
    assert!((g2.lat_deg.unwrap() - g.lat_deg.unwrap()).abs() < 1e-9);
    assert!((g2.lon_deg.unwrap() - g.lon_deg.unwrap()).abs() < 1e-9);
    assert_eq!(
        Gga {
            lat_deg: g.lat_deg,
            lon_deg: g.lon_deg,
            ..g2
        },
        g
    );
    let Nmea::Rmc(r2) = decoded[1] else { panic!() };
    assert_eq!(
        Rmc {
            lat_deg: r.lat_deg,
            lon_deg: r.lon_deg,
            ..r2
        },
        r
    );
    assert_eq!(decoded[2], Nmea::Zda(z));
    assert_eq!(decoded[3], Nmea::Vtg(v));
    // Re-encoding the decoded values is a fixed point.
    let mut again = Vec::new();
    nmea::encode_gga("GN", &g2, &mut again);
    nmea::encode_rmc("GN", &r2, &mut again);
    assert_eq!(&again[..], &out[..again.len()]);
}

#[test]
fn real_sentences_reencode_to_the_same_values() {
    let bytes = read_log();
    for s in Framer::new(&bytes) {
        let mut out = Vec::new();
        match decode(&s).unwrap() {
            Some(Nmea::Gga(g)) => nmea::encode_gga(s.talker(), &g, &mut out),
            Some(Nmea::Rmc(r)) => nmea::encode_rmc(s.talker(), &r, &mut out),
            Some(Nmea::Vtg(v)) => nmea::encode_vtg(s.talker(), &v, &mut out),
            _ => continue,
        }
        let again = Framer::new(&out).next().unwrap();
        let (a, b) = (
            decode(&s).unwrap().unwrap(),
            decode(&again).unwrap().unwrap(),
        );
        match (a, b) {
            (Nmea::Gga(x), Nmea::Gga(y)) => {
                assert!(
                    x.lat_deg
                        .zip(y.lat_deg)
                        .is_none_or(|(p, q)| (p - q).abs() < 1e-9)
                );
                assert_eq!(
                    Gga {
                        lat_deg: x.lat_deg,
                        lon_deg: x.lon_deg,
                        ..y
                    },
                    x
                );
            }
            (Nmea::Rmc(x), Nmea::Rmc(y)) => assert_eq!(
                Rmc {
                    lat_deg: x.lat_deg,
                    lon_deg: x.lon_deg,
                    ..y
                }
                .date,
                x.date
            ),
            (x, y) => assert_eq!(x, y),
        }
    }
}

#[test]
fn bad_checksum_and_truncation_are_counted() {
    let good = b"$GPZDA,201530.00,04,07,2002,00,00*60\r\n";
    assert_eq!(naive_count(good).values().sum::<usize>(), 1);
    let mut bad = good.to_vec();
    bad[10] = b'9';
    let mut stream = bad.clone();
    stream.extend_from_slice(good);
    stream.extend_from_slice(&good[..20]);
    let mut f = Framer::new(&stream);
    let got: Vec<_> = f.by_ref().collect();
    assert_eq!(got.len(), 1);
    assert_eq!(got[0].offset as usize, bad.len());
    let st = f.stats();
    assert_eq!(st.bad_checksums, 1);
    assert_eq!(st.skipped_bytes, bad.len() as u64);
    assert_eq!(st.truncated_tail_bytes, 20);
    let Some(Nmea::Zda(z)) = decode(&got[0]).unwrap() else {
        panic!()
    };
    assert_eq!(
        z.date,
        Some(Date {
            year: 2002,
            month: 7,
            day: 4
        })
    );
    assert_eq!(z.time_of_day_s, Some(20.0 * 3600.0 + 15.0 * 60.0 + 30.0));
}

#[test]
fn malformed_field_names_the_sentence() {
    let mut out = Vec::new();
    nmea::finish_sentence(
        "GPGGA,123519,48O7.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,",
        &mut out,
    );
    let s = Framer::new(&out).next().unwrap();
    let err = decode(&s).unwrap_err();
    assert!(
        matches!(
            err,
            sensors::Error::Record {
                record: 0,
                offset: 0,
                ..
            }
        ),
        "{err}"
    );
    // The well-known example sentence decodes.
    let ok = b"$GPGGA,123519,4807.038,N,01131.000,E,1,08,0.9,545.4,M,46.9,M,,*47\r\n";
    let s = Framer::new(ok).next().unwrap();
    let Some(Nmea::Gga(g)) = decode(&s).unwrap() else {
        panic!()
    };
    assert!((g.lat_deg.unwrap() - (48.0 + 7.038 / 60.0)).abs() < 1e-12);
    assert_eq!(g.ellipsoidal_height_m(), Some(545.4 + 46.9));
}

#[test]
fn gst_sigmas_attach_to_the_fix() {
    let mut log = Vec::new();
    nmea::encode_zda(
        "GP",
        &Zda {
            time_of_day_s: Some(100.0),
            date: Some(Date {
                year: 2021,
                month: 6,
                day: 1,
            }),
            zone_hours: None,
            zone_minutes: None,
        },
        &mut log,
    );
    nmea::finish_sentence(
        "GPGGA,000140.00,4807.038,N,01131.000,E,4,08,0.9,545.4,M,46.9,M,,",
        &mut log,
    );
    nmea::finish_sentence(
        "GPGST,000140.00,0.5,0.03,0.02,45.0,0.03,0.04,0.05",
        &mut log,
    );
    let nav = nmea::read_navigation(&log).unwrap();
    assert_eq!(nav.positions.len(), 1);
    assert!((nav.positions[0].sigma_horizontal_m.unwrap() - 0.05).abs() < 1e-12);
    assert_eq!(nav.positions[0].sigma_vertical_m, Some(0.05));
}

#[test]
fn garbage_never_panics() {
    let mut x: u64 = 0x9e37_79b9;
    let mut data = Vec::new();
    for _ in 0..20_000 {
        x ^= x << 13;
        x ^= x >> 7;
        x ^= x << 17;
        data.push(b"$!*,.0123456789ABCDEFGNRMCZDA\r\n"[(x % 31) as usize]);
    }
    let s = nmea::summarize(&data);
    assert!(s.framing.frames + s.framing.bad_checksums < 5_000);
    let _ = nmea::read_navigation(&data);
}
