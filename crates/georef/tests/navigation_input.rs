//! Loading a drive's navigation from its files: format detection by content
//! and by the rig, the IMU/GNSS merge rule, sessions, and errors naming the
//! file. Real device logs (the same files the sensors tests read), CSV text
//! in the documented layout, and sessions written by our MCAP writer.

use std::path::{Path, PathBuf};

use georef::navigation::read_log;
use georef::navigation_input::{
    NavigationSettings, NavigationSource, ReadWholeFile, load_navigation, merge_imu_and_gnss,
};
use georef::rig::{GnssFormat, ImuFormat};
use sensors::mcap::{SessionStream, SessionWriter};
use sensors::records::{FixPosition, FixQuality};

const SENSORS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/sensors/");

fn log(name: &str) -> PathBuf {
    PathBuf::from(SENSORS).join(name)
}

/// A temporary folder removed on drop.
struct TempDir(PathBuf);

impl TempDir {
    fn new(name: &str) -> TempDir {
        let dir = std::env::temp_dir().join(format!(
            "georef_navigation_input_{name}_{}",
            std::process::id()
        ));
        std::fs::create_dir_all(&dir).unwrap();
        TempDir(dir)
    }
}

impl Drop for TempDir {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// An INS's CSV trajectory (attitudes and positions): 10 rows at 10 Hz
/// from GPS second 1.3e9, at 50° N 14° E.
fn write_ins_csv(dir: &Path) -> PathBuf {
    let mut text = String::from("time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg\n");
    for i in 0..10 {
        text.push_str(&format!(
            "{},50.0,14.0,250.0,0.0,0.0,{}\n",
            1_300_000_000.0 + 0.1 * f64::from(i),
            10 * i
        ));
    }
    let path = dir.join("ins.csv");
    std::fs::write(&path, text).unwrap();
    path
}

/// A MIP log by our encoder: 50 sensor Euler angles at 100 Hz (yaw k°),
/// GPS-timed from week 2259, TOW 300000 s.
fn write_mip(dir: &Path) -> PathBuf {
    use sensors::mip::{DESC_SET_SENSOR, MipData, MipPacketBuilder};
    let mut log = Vec::new();
    for k in 0..50u16 {
        let mut b = MipPacketBuilder::new(DESC_SET_SENSOR);
        b.push(&MipData::SensorEuler {
            roll: 0.0,
            pitch: 0.0,
            yaw: f32::from(k).to_radians(),
        })
        .unwrap();
        b.push(&MipData::SensorGpsTimestamp {
            tow_s: 300_000.0 + 0.01 * f64::from(k),
            week: 2259,
            flags: 0x01 | 0x04 | 0x08 | 0x10,
        })
        .unwrap();
        log.extend_from_slice(&b.finish());
    }
    let path = dir.join("imu.mip");
    std::fs::write(&path, log).unwrap();
    path
}

/// GPS seconds of week 2259, TOW `tow_s`.
fn gps_s(tow_s: f64) -> f64 {
    2259.0 * 604_800.0 + tow_s
}

fn settings() -> NavigationSettings {
    NavigationSettings::default()
}

#[test]
fn logs_recognised_by_content() {
    let dir = TempDir::new("content");
    let mip = write_mip(&dir.0);
    let nav = load_navigation(
        NavigationSource::Logs {
            imu: &mip,
            gnss: &log("sbp_sbas_filter.sbp"),
        },
        &settings(),
        &ReadWholeFile,
    )
    .unwrap();
    assert_eq!(nav.formats.get("imu"), Some(&"mip"));
    assert_eq!(nav.formats.get("gnss"), Some(&"sbp"));
    // The MIP log's 50 attitudes at their GPS times.
    assert_eq!(nav.attitudes.len(), 50);
    for (k, a) in nav.attitudes.iter().enumerate() {
        assert!((a.time.seconds - gps_s(300_000.0 + 0.01 * k as f64)).abs() < 1e-6);
    }
    // The SBP log's 160 SBAS absolute positions (week 2259), as the sensors
    // tests count them.
    let llh: Vec<_> = nav
        .positions
        .iter()
        .filter(|f| matches!(f.position, FixPosition::Geodetic { .. }))
        .collect();
    assert_eq!(llh.len(), 160);
    assert!(llh.iter().all(|f| f.quality == FixQuality::Sbas));
    assert!(nav.framing.contains_key("mip") && nav.framing.contains_key("sbp"));
}

#[test]
fn gnss_log_positions_replace_the_ins_positions() {
    let dir = TempDir::new("replace");
    let ins = write_ins_csv(&dir.0);
    let nmea = log("nmea_gga_rmc_gsv.log");
    let nav = load_navigation(
        NavigationSource::Logs {
            imu: &ins,
            gnss: &nmea,
        },
        &settings(),
        &ReadWholeFile,
    )
    .unwrap();
    let gnss_alone = read_log(&std::fs::read(&nmea).unwrap(), None, None).unwrap();
    // The 36 dated GNGGA fixes of the NMEA log, none of the INS's 10.
    assert_eq!(gnss_alone.positions.len(), 36);
    assert_eq!(nav.positions, gnss_alone.positions);
    // The INS's attitudes (yaw 0°, 10°, … 90° at 10 Hz).
    assert_eq!(nav.attitudes.len(), 10);
    for (i, a) in nav.attitudes.iter().enumerate() {
        assert!((a.time.seconds - (1_300_000_000.0 + 0.1 * i as f64)).abs() < 1e-6);
    }
    assert_eq!(nav.formats.get("imu"), Some(&"csv"));
    assert_eq!(nav.formats.get("gnss"), Some(&"nmea"));
}

#[test]
fn ins_positions_kept_when_the_gnss_log_has_none() {
    let dir = TempDir::new("keep");
    let ins = write_ins_csv(&dir.0);
    // A GNSS log of one ZDA sentence: a date, no position.
    let mut zda = Vec::new();
    sensors::nmea::encode_zda(
        "GP",
        &sensors::nmea::Zda {
            time_of_day_s: Some(43_200.0),
            date: Some(sensors::nmea::Date {
                year: 2021,
                month: 3,
                day: 1,
            }),
            zone_hours: None,
            zone_minutes: None,
        },
        &mut zda,
    );
    let gnss = dir.0.join("zda.nmea");
    std::fs::write(&gnss, &zda).unwrap();
    // (One sentence is too little to recognise: the rig names the format.)
    let nmea = NavigationSettings {
        gnss_format: Some(GnssFormat::Nmea),
        ..settings()
    };
    let nav = load_navigation(
        NavigationSource::Logs {
            imu: &ins,
            gnss: &gnss,
        },
        &nmea,
        &ReadWholeFile,
    )
    .unwrap();
    assert_eq!(nav.positions.len(), 10);
    for (i, p) in nav.positions.iter().enumerate() {
        assert!((p.time.seconds - (1_300_000_000.0 + 0.1 * i as f64)).abs() < 1e-6);
    }
    assert_eq!(nav.formats.get("gnss"), Some(&"csv"));
}

#[test]
fn one_file_for_imu_and_gnss_is_read_once_with_its_positions() {
    let dir = TempDir::new("same");
    let ins = write_ins_csv(&dir.0);
    let nav = load_navigation(
        NavigationSource::Logs {
            imu: &ins,
            gnss: &ins,
        },
        &settings(),
        &ReadWholeFile,
    )
    .unwrap();
    assert_eq!((nav.attitudes.len(), nav.positions.len()), (10, 10));
}

#[test]
fn merge_rule_without_files() {
    let dir = TempDir::new("merge");
    let ins = read_log(&std::fs::read(write_ins_csv(&dir.0)).unwrap(), None, None).unwrap();
    let sbp = read_log(
        &std::fs::read(log("sbp_sbas_filter.sbp")).unwrap(),
        None,
        None,
    )
    .unwrap();
    let merged = merge_imu_and_gnss(ins.clone(), sbp.clone());
    assert_eq!(merged.positions, sbp.positions);
    assert_eq!(merged.attitudes, ins.attitudes);
    assert_eq!(merged.untimed, ins.untimed + sbp.untimed);
    let no_fixes = georef::navigation::Navigation::default();
    let kept = merge_imu_and_gnss(ins.clone(), no_fixes);
    assert_eq!(kept.positions, ins.positions);
}

#[test]
fn rig_format_overrides_content_detection() {
    let dir = TempDir::new("forced");
    let ins = write_ins_csv(&dir.0);
    // Read as SBET (the rig says so), the CSV needs a GPS week: the error
    // names the file.
    let forced = NavigationSettings {
        imu_format: Some(ImuFormat::Sbet),
        ..settings()
    };
    let err = load_navigation(
        NavigationSource::Logs {
            imu: &ins,
            gnss: &ins,
        },
        &forced,
        &ReadWholeFile,
    )
    .unwrap_err();
    assert!(
        matches!(&err, georef::Error::NavigationFile { path, .. } if path == &ins),
        "{err:?}"
    );
    assert!(err.to_string().contains("ins.csv"), "{err}");
    // An NMEA log read as SBP holds no frame: the INS's positions stay.
    let as_sbp = NavigationSettings {
        gnss_format: Some(GnssFormat::Sbp),
        ..settings()
    };
    let nav = load_navigation(
        NavigationSource::Logs {
            imu: &ins,
            gnss: &log("nmea_gga_rmc_gsv.log"),
        },
        &as_sbp,
        &ReadWholeFile,
    )
    .unwrap();
    assert_eq!(nav.positions.len(), 10);
    assert_eq!(nav.formats.get("gnss"), Some(&"csv"));
}

#[test]
fn missing_file_error_names_it() {
    let missing = PathBuf::from("/nonexistent/imu.bin");
    let err = load_navigation(
        NavigationSource::Session(&missing),
        &settings(),
        &ReadWholeFile,
    )
    .unwrap_err();
    assert!(
        matches!(&err, georef::Error::Open { path, .. } if path == &missing),
        "{err:?}"
    );
    assert_eq!(err.to_string(), "cannot open /nonexistent/imu.bin");
}

#[test]
fn session_gives_the_navigation_of_its_logs() {
    let dir = TempDir::new("session");
    let mip_path = write_mip(&dir.0);
    let mip = std::fs::read(&mip_path).unwrap();
    let sbp = std::fs::read(log("sbp_sbas_filter.sbp")).unwrap();
    // Every MIP packet and SBP frame of the logs into a session, in file order, the SBP
    // frames after the MIP packets, stamped 1 ms apart.
    let mut writer = SessionWriter::new(std::io::Cursor::new(Vec::new())).unwrap();
    let mut host_ns = 1_600_000_000_000_000_000u64;
    for packet in sensors::mip::MipFramer::new(&mip) {
        writer
            .write(&SessionStream::Mip, host_ns, packet.as_bytes())
            .unwrap();
        host_ns += 1_000_000;
    }
    for frame in sensors::sbp::SbpFramer::new(&sbp) {
        writer
            .write(&SessionStream::Sbp, host_ns, frame.as_bytes())
            .unwrap();
        host_ns += 1_000_000;
    }
    let session_bytes = writer.finish().unwrap().into_inner();
    let session = dir.0.join("session.mcap");
    std::fs::write(&session, &session_bytes).unwrap();

    let from_session = load_navigation(
        NavigationSource::Session(&session),
        &settings(),
        &ReadWholeFile,
    )
    .unwrap();
    let from_logs = load_navigation(
        NavigationSource::Logs {
            imu: &mip_path,
            gnss: &log("sbp_sbas_filter.sbp"),
        },
        &settings(),
        &ReadWholeFile,
    )
    .unwrap();
    assert_eq!(from_session.attitudes.len(), 50);
    assert_eq!(from_session.formats, from_logs.formats);
    let times = |v: &[sensors::records::AttitudeSample]| {
        v.iter().map(|a| a.time.seconds).collect::<Vec<_>>()
    };
    assert_eq!(times(&from_session.attitudes), times(&from_logs.attitudes));
    let fixes = |v: &[sensors::records::PositionFix]| {
        v.iter()
            .map(|p| (p.time.seconds, p.position, p.quality))
            .collect::<Vec<_>>()
    };
    assert_eq!(fixes(&from_session.positions), fixes(&from_logs.positions));
}
