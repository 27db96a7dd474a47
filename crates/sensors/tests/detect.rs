//! Content-based format detection: every real capture and log of
//! tests/fixtures is recognised as what its PROVENANCE.md says it is, encoder-made streams of every
//! format are recognised, and random bytes, empty input and foreign files are
//! not.

use sensors::detect::{self, Format, MIN_COVERAGE, PROBE_BYTES, detect, detect_with_evidence};
use sensors::mip::{MipData, MipPacketBuilder};
use sensors::nmea::{self, Gga};
use sensors::novatel::{self, BestVel, HeaderFields, Log, PositionType};
use sensors::pcap::{ByteOrder, LinkType, PcapWriter, PcapngWriter, TimestampResolution};
use sensors::sbet::{self, SbetRecord};
use sensors::{FixQuality, csv, sbp};

macro_rules! fixture {
    ($path:literal) => {
        concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/", $path)
    };
}

fn read(path: &str) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// Deterministic pseudo-random bytes (xorshift64*).
fn random_bytes(seed: u64, len: usize) -> Vec<u8> {
    let mut s = seed.max(1);
    (0..len)
        .map(|_| {
            s ^= s >> 12;
            s ^= s << 25;
            s ^= s >> 27;
            (s.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 56) as u8
        })
        .collect()
}

/// Every file of the real-data fixture folders and what PROVENANCE.md says it is.
const REAL: [(&str, Option<Format>); 38] = [
    ("sensors/mip_modern_device.bin", Some(Format::Mip)),
    ("sensors/sbp_short.sbp", Some(Format::Sbp)),
    ("sensors/sbp_sbas_filter.sbp", Some(Format::Sbp)),
    ("sensors/sbp_rtk_float.sbp", Some(Format::Sbp)),
    ("sensors/sbp_piksi_multi_1.1.26.sbp", Some(Format::Sbp)),
    (
        "sensors/novatel_bestpos_bestvel_psrdop2.bin",
        Some(Format::Novatel),
    ),
    ("sensors/nmea_gga_rmc_gsv.log", Some(Format::Nmea)),
    ("sensors/sbet_2_points.sbet", Some(Format::Sbet)),
    ("velodyne/vlp16_strongest.pcap", Some(Format::Pcap)),
    ("velodyne/vlp16_strongest.pcapng", Some(Format::Pcapng)),
    ("velodyne/vlp16_strongest_vlan100.pcap", Some(Format::Pcap)),
    ("velodyne/vlp16_dual.pcap", Some(Format::Pcap)),
    ("velodyne/vlp16_oldfw_1200rpm.pcap", Some(Format::Pcap)),
    ("velodyne/hdl32e_gprmc.pcap", Some(Format::Pcap)),
    ("velodyne/vlp16_dual_ros2.mcap", Some(Format::Mcap)),
    // nebula's reference decoding: a PCD point cloud, not an input we read.
    ("velodyne/vlp16_dual.reference.pcd", None),
    ("ibeo/ldmrs_scan_2202_139pts.idc", Some(Format::IbeoIdc)),
    ("ibeo/ldmrs_scan_2202_bad_size.msg", Some(Format::IbeoIdc)),
    ("ibeo/synthetic_scan_2202_4pts.bin", Some(Format::IbeoIdc)),
    // A bare 0x2202 payload without the Ibeo header: nothing to recognise.
    ("ibeo/ldmrs_scan_2202_payload_cut139.bin", None),
    ("ouster/OS-0-128-U1_v2.3.0_1024x10.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/OS-0-128-U1_v2.3.0_1024x10.json", None),
    ("ouster/OS-0-32-U1_v2.2.0_1024x10.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/OS-0-32-U1_v2.2.0_1024x10.json", None),
    (
        "ouster/OS-1-128_767798045_1024x10_20230712_120049.pcap",
        Some(Format::Pcap),
    ),
    // Its sensor metadata (JSON), not a stream.
    (
        "ouster/OS-1-128_767798045_1024x10_20230712_120049.json",
        None,
    ),
    ("ouster/OS-1-32-G_v2.1.1_1024x10.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/OS-1-32-G_v2.1.1_1024x10.json", None),
    ("ouster/OS-2-32-U0_v2.0.0_1024x10.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/OS-2-32-U0_v2.0.0_1024x10.json", None),
    ("ouster/crc_test.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/crc_test.json", None),
    ("ouster/shot_limiting_test.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/shot_limiting_test.json", None),
    ("ouster/windowed_frame1.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/windowed_frame1.json", None),
    ("ouster/imu_zm_no_lidar.pcap", Some(Format::Pcap)),
    // Its sensor metadata (JSON), not a stream.
    ("ouster/imu_zm_no_lidar.json", None),
];

#[test]
fn every_real_fixture_is_what_provenance_says() {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/");
    let mut listed: Vec<String> = Vec::new();
    for sub in ["sensors", "velodyne", "ibeo", "ouster"] {
        for entry in std::fs::read_dir(format!("{dir}{sub}")).unwrap() {
            listed.push(format!(
                "{sub}/{}",
                entry.unwrap().file_name().to_string_lossy()
            ));
        }
    }
    listed.sort();
    let mut known: Vec<String> = REAL.iter().map(|(p, _)| (*p).to_owned()).collect();
    known.sort();
    assert_eq!(listed, known, "a real fixture is not covered by this test");
    for (path, expected) in REAL {
        let bytes = read(&format!("{dir}{path}"));
        let d = detect_with_evidence(&bytes);
        assert_eq!(d.format, expected, "{path}: {d}");
    }
}

#[test]
fn device_logs_win_by_a_wide_margin() {
    // The right framer covers nearly every byte; the others almost none.
    for (path, format) in &REAL[..7] {
        let bytes = read(&format!(
            "{}{path}",
            concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/")
        ));
        let d = detect_with_evidence(&bytes);
        assert_eq!(d.probed_bytes, bytes.len().min(PROBE_BYTES) as u64);
        for e in &d.framers {
            if Some(e.format) == *format {
                assert!(e.coverage() > 0.95, "{path}: {e:?}");
            } else {
                assert!(e.coverage() < 0.1 && !e.is_sufficient(), "{path}: {e:?}");
            }
        }
    }
}

#[test]
fn mip_evidence_matches_an_independent_count_of_the_probe() {
    // Independent scan: sync bytes, length, Fletcher-16 over sync..payload.
    let bytes = read(fixture!("sensors/mip_modern_device.bin"));
    let head = &bytes[..PROBE_BYTES];
    let (mut i, mut frames, mut covered) = (0, 0u64, 0u64);
    while i + 4 <= head.len() {
        if head[i] == 0x75 && head[i + 1] == 0x65 {
            let end = i + 4 + head[i + 3] as usize;
            if end + 2 <= head.len() {
                let (mut a, mut b) = (0u8, 0u8);
                for &x in &head[i..end] {
                    a = a.wrapping_add(x);
                    b = b.wrapping_add(a);
                }
                if [a, b] == [head[end], head[end + 1]] {
                    frames += 1;
                    covered += (end + 2 - i) as u64;
                    i = end + 2;
                    continue;
                }
            }
        }
        i += 1;
    }
    let d = detect_with_evidence(&bytes);
    let mip = d.framers.iter().find(|e| e.format == Format::Mip).unwrap();
    assert_eq!((mip.frames, mip.covered_bytes), (frames, covered));
    assert!(d.reason.starts_with("mip:"), "{}", d.reason);
}

#[test]
fn logs_behind_a_garbage_prefix_are_recognised() {
    for (path, format) in &REAL[..7] {
        let mut bytes = random_bytes(7, 3000);
        bytes.extend(read(&format!(
            "{}{path}",
            concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/")
        )));
        assert_eq!(detect(&bytes), *format, "{path}");
    }
}

#[test]
fn a_cut_log_is_still_recognised() {
    let bytes = read(fixture!("sensors/sbp_piksi_multi_1.1.26.sbp"));
    for cut in [1000, 12_345, 70_001] {
        assert_eq!(detect(&bytes[..cut]), Some(Format::Sbp), "cut at {cut}");
    }
}

#[test]
fn random_bytes_are_nothing() {
    for seed in 1..=20 {
        for len in [1, 7, 100, 1000, 70_000] {
            let bytes = random_bytes(seed, len);
            let d = detect_with_evidence(&bytes);
            assert_eq!(d.format, None, "seed {seed} len {len}: {d}");
        }
    }
}

#[test]
fn empty_and_constant_inputs_are_nothing() {
    let d = detect_with_evidence(&[]);
    assert_eq!(d.format, None);
    assert!(d.reason.contains("empty"));
    for b in [0x00, 0x55, 0x75, 0xAA, b'$', b'#'] {
        let bytes = vec![b; 5000];
        let d = detect_with_evidence(&bytes);
        assert_eq!(d.format, None, "{b:#x}: {d}");
    }
    // Every 136-byte multiple of zeros is not an SBET (all-zero records).
    assert_eq!(detect(&[0u8; 136 * 4]), None);
}

#[test]
fn too_few_frames_are_not_enough() {
    // Two valid SBP frames alone cover 100 % but are below MIN_FRAMES.
    let mut bytes = Vec::new();
    for _ in 0..2 {
        sbp::encode_frame(0x0102, 1, &[0; 11], &mut bytes).unwrap();
    }
    let d = detect_with_evidence(&bytes);
    assert_eq!(d.format, None, "{d}");
    let e = d.framers.iter().find(|e| e.format == Format::Sbp).unwrap();
    assert_eq!((e.frames, e.coverage()), (2, 1.0));
    sbp::encode_frame(0x0102, 1, &[0; 11], &mut bytes).unwrap();
    assert_eq!(detect(&bytes), Some(Format::Sbp));
}

#[test]
fn low_coverage_is_not_enough() {
    // Five MIP packets lost in noise that is twice their size.
    let mut b = MipPacketBuilder::new(0x80);
    b.push(&MipData::ScaledGyro([0.0; 3])).unwrap();
    let packet = b.finish();
    let mut bytes = Vec::new();
    for i in 0..5 {
        bytes.extend(random_bytes(100 + i, packet.len() * 2));
        bytes.extend(&packet);
    }
    let d = detect_with_evidence(&bytes);
    let e = d.framers.iter().find(|e| e.format == Format::Mip).unwrap();
    assert_eq!(e.frames, 5);
    assert!(e.coverage() < MIN_COVERAGE);
    assert_eq!(d.format, None, "{d}");
    assert!(d.to_string().contains("mip 5 valid frames"), "{d}");
}

fn mip_stream() -> Vec<u8> {
    let mut out = Vec::new();
    for i in 0..10 {
        let mut b = MipPacketBuilder::new(0x80);
        b.push(&MipData::ScaledAccel([0.0, 0.0, -1.0 + i as f32 * 0.01]))
            .unwrap();
        b.push(&MipData::ScaledGyro([0.01, 0.0, 0.0])).unwrap();
        out.extend(b.finish());
    }
    out
}

fn sbp_stream() -> Vec<u8> {
    let mut out = Vec::new();
    for i in 0..10u8 {
        let mut payload = [0u8; 11];
        payload[2] = i;
        sbp::encode_frame(sbp::MSG_GPS_TIME, 0x42, &payload, &mut out).unwrap();
    }
    out
}

fn bestvel() -> Log {
    Log::BestVel(BestVel {
        solution_status: 0,
        velocity_type: PositionType(50),
        latency_s: 0.0,
        age_s: 0.0,
        horizontal_speed_m_s: 1.5,
        track_over_ground_deg: 90.0,
        vertical_speed_m_s: 0.0,
        reserved: 0.0,
    })
}

fn novatel_stream(ascii: bool) -> Vec<u8> {
    let mut out = Vec::new();
    for i in 0..5 {
        let header = HeaderFields::at_gps_seconds(1.3e9 + f64::from(i));
        if ascii {
            novatel::encode_ascii(&bestvel(), &header, &mut out);
        } else {
            novatel::encode_binary(&bestvel(), &header, &mut out);
        }
    }
    out
}

fn nmea_stream() -> Vec<u8> {
    let mut out = Vec::new();
    for i in 0..5 {
        let gga = Gga {
            time_of_day_s: Some(3600.0 + f64::from(i)),
            lat_deg: Some(50.0755),
            lon_deg: Some(14.4378),
            quality: 4,
            satellites: Some(12),
            hdop: Some(0.8),
            altitude_msl_m: Some(250.0),
            geoid_separation_m: Some(45.0),
            dgps_age_s: None,
            station_id: None,
        };
        nmea::encode_gga("GN", &gga, &mut out);
    }
    out
}

fn sbet_file() -> Vec<u8> {
    let records: Vec<SbetRecord> = (0..4)
        .map(|i| {
            let mut v = [0.0f64; 17];
            v[0] = 345_600.0 + f64::from(i) * 0.005;
            v[1] = 50.0755f64.to_radians();
            v[2] = 14.4378f64.to_radians();
            v[3] = 250.0;
            let mut bytes = [0u8; sbet::RECORD_LEN];
            for (k, x) in v.iter().enumerate() {
                bytes[k * 8..k * 8 + 8].copy_from_slice(&x.to_le_bytes());
            }
            SbetRecord::from_bytes(&bytes)
        })
        .collect();
    let mut out = Vec::new();
    sbet::write(&records, &mut out);
    out
}

fn csv_file() -> Vec<u8> {
    let records = csv::read(
        b"time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg,fix\n\
          1300000000.5,50.0755,14.4378,250.0,0.5,-1.0,90.0,rtk-float\n",
    )
    .unwrap();
    assert_eq!(records[0].fix, Some(FixQuality::RtkFloat));
    let mut text = String::from("# written by the test\n");
    csv::write(&records, &mut text);
    text.into_bytes()
}

fn pcap_file(resolution: TimestampResolution) -> Vec<u8> {
    let mut w = PcapWriter::new(Vec::new(), resolution, LinkType::ETHERNET).unwrap();
    w.write_frame(1_000, &[0u8; 60]).unwrap();
    w.into_inner()
}

fn pcapng_file(order: ByteOrder) -> Vec<u8> {
    let mut w = PcapngWriter::with_byte_order(Vec::new(), order).unwrap();
    w.add_interface(LinkType::ETHERNET, 65535, 6).unwrap();
    w.into_inner()
}

fn mcap_file() -> Vec<u8> {
    let mut w = sensors::mcap::SessionWriter::new(std::io::Cursor::new(Vec::new())).unwrap();
    w.write(
        &sensors::mcap::SessionStream::Nmea,
        1_700_000_000_000_000_000,
        b"$GPGGA,...*00\r\n",
    )
    .unwrap();
    w.finish().unwrap().into_inner()
}

#[test]
fn encoder_made_streams_are_recognised() {
    let cases: Vec<(&str, Vec<u8>, Format)> = vec![
        ("mip", mip_stream(), Format::Mip),
        ("sbp", sbp_stream(), Format::Sbp),
        ("novatel binary", novatel_stream(false), Format::Novatel),
        ("novatel ascii", novatel_stream(true), Format::Novatel),
        ("nmea", nmea_stream(), Format::Nmea),
        ("sbet", sbet_file(), Format::Sbet),
        ("csv", csv_file(), Format::Csv),
        (
            "pcap µs",
            pcap_file(TimestampResolution::Microsecond),
            Format::Pcap,
        ),
        (
            "pcap ns",
            pcap_file(TimestampResolution::Nanosecond),
            Format::Pcap,
        ),
        ("pcapng le", pcapng_file(ByteOrder::Little), Format::Pcapng),
        ("pcapng be", pcapng_file(ByteOrder::Big), Format::Pcapng),
        ("mcap", mcap_file(), Format::Mcap),
        (
            "ibeo",
            [&detect::IBEO_MAGIC[..], &[0u8; 20]].concat(),
            Format::IbeoIdc,
        ),
    ];
    for (name, bytes, format) in cases {
        let d = detect_with_evidence(&bytes);
        assert_eq!(d.format, Some(format), "{name}: {d}");
        assert!(d.reason.starts_with(format.name()), "{name}: {}", d.reason);
    }
}

#[test]
fn big_endian_pcap_magics_are_recognised() {
    // The writer writes little-endian files; a big-endian capture starts
    // with the byte-swapped magics.
    for m in [[0xA1, 0xB2, 0xC3, 0xD4], [0xA1, 0xB2, 0x3C, 0x4D]] {
        let mut bytes = pcap_file(TimestampResolution::Microsecond);
        bytes[..4].copy_from_slice(&m);
        assert_eq!(detect(&bytes), Some(Format::Pcap));
    }
}

#[test]
fn mixed_streams_go_to_the_majority() {
    // An NMEA stream with a few SBP frames in it is NMEA, and the reverse.
    let mut a = nmea_stream();
    a.extend(nmea_stream());
    a.extend(sbp_stream().iter().take(3 * 22));
    assert_eq!(detect(&a), Some(Format::Nmea));
    let mut b = sbp_stream();
    b.extend(sbp_stream());
    b.extend(nmea_stream().iter().take(200));
    assert_eq!(detect(&b), Some(Format::Sbp));
}

#[test]
fn format_names_match_the_summaries() {
    let cases: Vec<(Format, sensors::LogSummary)> = vec![
        (Format::Mip, sensors::mip::summarize(&mip_stream())),
        (Format::Sbp, sbp::summarize(&sbp_stream())),
        (Format::Novatel, novatel::summarize(&novatel_stream(false))),
        (Format::Nmea, nmea::summarize(&nmea_stream())),
        (Format::Sbet, sbet::summarize(&sbet_file())),
        (Format::Csv, csv::summarize(&csv_file())),
    ];
    for (format, summary) in cases {
        assert_eq!(format.name(), summary.format);
        assert!(summary.total_messages() > 0, "{format}");
    }
}
