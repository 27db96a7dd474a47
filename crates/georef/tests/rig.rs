//! Rig file tests: parsing, defaults, error positions, validation,
//! round trip, the shipped examples, and the mounting rotation.

use std::path::{Path, PathBuf};

use georef::Error;
use georef::rig::{
    ClockSource, GnssFormat, GnssPosition, ImuFormat, LidarModel, OutputCrs, RequiredFix, Rig,
    SourceConfig, mount_rotation,
};
use nalgebra::{Rotation3, Unit, Vector3};
use sensors::records::FixQuality;

const EXAMPLES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../examples");

/// The design document, whose §5 listing every rig test below starts from.
const DESIGN: &str = include_str!("../../../docs/DESIGN.md");

/// The rig listing of DESIGN §5 (docs/DESIGN.md), verbatim: the first TOML
/// block after the section's heading, so the document cannot drift from
/// what the parser accepts.
fn design_rig() -> &'static str {
    let section = &DESIGN[DESIGN.find("## 5. The rig file").expect("DESIGN §5")..];
    let block = &section[section.find("```toml\n").expect("a TOML block in §5") + 8..];
    &block[..block.find("\n```").expect("the block's end") + 1]
}

fn rig_error(text: &str) -> (usize, usize, Option<String>, String, String) {
    match Rig::from_toml_str(text, "rig.toml") {
        Err(e @ Error::Rig { .. }) => {
            let shown = e.to_string();
            eprintln!("{shown}");
            let Error::Rig {
                line,
                column,
                key,
                message,
                ..
            } = e
            else {
                unreachable!()
            };
            (line, column, key, message, shown)
        }
        other => panic!("expected a rig error for {text:?}, got {other:?}"),
    }
}

#[test]
fn design_listing_parses_with_every_value() {
    let rig = Rig::from_toml_str(design_rig(), "design.toml").unwrap();
    assert_eq!(rig.lidar.model, LidarModel::Vlp16);
    assert_eq!(rig.lidar.calibration, None);
    assert_eq!((rig.lidar.min_range_m, rig.lidar.max_range_m), (0.5, 130.0));
    assert_eq!(rig.imu.format, Some(ImuFormat::Mip));
    assert_eq!(rig.gnss.format, Some(GnssFormat::Sbp));
    assert_eq!(rig.gnss.position, GnssPosition::Baseline);
    assert_eq!(rig.gnss.base_llh, Some([50.0755, 14.4378, 250.0]));
    assert_eq!(rig.gnss.require_fix, RequiredFix::RtkFixed);
    assert_eq!(rig.time.lidar, ClockSource::Gps);
    assert_eq!((rig.time.leap_seconds, rig.time.max_gap_s), (18, 0.1));
    assert_eq!(rig.output.crs, OutputCrs::Enu);
    assert_eq!(rig.enu_origin_llh(), Some([50.0755, 14.4378, 250.0]));
    assert_eq!(rig.source, None);
}

/// Issue 16: an empty rig file was read as a rig of defaults.
#[test]
fn empty_rig_file_is_accepted() {
    for text in ["", "\n\n", "# only a comment\n"] {
        let (line, column, key, message, shown) = rig_error(text);
        assert_eq!((line, column, key), (1, 1, None), "{text:?}");
        assert!(message.contains("empty"), "{message}");
        assert!(shown.contains("rig.toml:1:1"), "{shown}");
    }
}

#[test]
fn a_rig_of_one_key_has_every_other_default() {
    let rig = Rig::from_toml_str("[lidar]\nmodel = \"VLP-16\"\n", "one.toml").unwrap();
    assert_eq!(rig, Rig::default());
    assert_eq!(rig.lidar.model, LidarModel::Vlp16);
    assert_eq!((rig.lidar.min_range_m, rig.lidar.max_range_m), (0.5, 130.0));
    assert_eq!(rig.imu.format, None);
    assert_eq!(rig.gnss.position, GnssPosition::Llh);
    assert_eq!(rig.time.leap_seconds, 18);
    assert_eq!(rig.enu_origin_llh(), None);
    rig.validate().unwrap();
}

#[test]
fn every_enum_string_parses() {
    for (s, m) in [
        ("VLP-16", LidarModel::Vlp16),
        ("Puck-LITE", LidarModel::PuckLite),
        ("Puck-Hi-Res", LidarModel::PuckHiRes),
        ("HDL-32E", LidarModel::Hdl32e),
        ("VLP-32C", LidarModel::Vlp32c),
        ("auto", LidarModel::Auto),
        ("LUX4", LidarModel::Lux4),
    ] {
        let rig = Rig::from_toml_str(&format!("[lidar]\nmodel = \"{s}\"\n"), "r").unwrap();
        assert_eq!(rig.lidar.model, m);
    }
    for (s, f) in [
        ("mip", ImuFormat::Mip),
        ("csv", ImuFormat::Csv),
        ("sbet", ImuFormat::Sbet),
        ("ros2", ImuFormat::Ros2),
    ] {
        let rig = Rig::from_toml_str(&format!("[imu]\nformat = \"{s}\"\n"), "r").unwrap();
        assert_eq!(rig.imu.format, Some(f));
    }
    for (s, f) in [
        ("sbp", GnssFormat::Sbp),
        ("novatel", GnssFormat::Novatel),
        ("nmea", GnssFormat::Nmea),
        ("sbet", GnssFormat::Sbet),
        ("csv", GnssFormat::Csv),
        ("ros2", GnssFormat::Ros2),
    ] {
        let rig = Rig::from_toml_str(&format!("[gnss]\nformat = \"{s}\"\n"), "r").unwrap();
        assert_eq!(rig.gnss.format, Some(f));
    }
    for (s, f) in [
        ("rtk-fixed", RequiredFix::RtkFixed),
        ("rtk-float", RequiredFix::RtkFloat),
        ("dgnss", RequiredFix::Dgnss),
        ("any", RequiredFix::Any),
    ] {
        let rig = Rig::from_toml_str(&format!("[gnss]\nrequire_fix = \"{s}\"\n"), "r").unwrap();
        assert_eq!(rig.gnss.require_fix, f);
    }
    for (s, c) in [
        ("enu", OutputCrs::Enu),
        ("utm", OutputCrs::Utm),
        ("ecef", OutputCrs::Ecef),
    ] {
        let rig = Rig::from_toml_str(&format!("[output]\ncrs = \"{s}\"\n"), "r").unwrap();
        assert_eq!(rig.output.crs, c);
    }
    let rig = Rig::from_toml_str(
        "[time]\nlidar = \"host\"\nimu = \"gps\"\ngnss = \"host\"\n",
        "r",
    )
    .unwrap();
    assert_eq!(
        (rig.time.lidar, rig.time.imu, rig.time.gnss),
        (ClockSource::Host, ClockSource::Gps, ClockSource::Host)
    );
}

#[test]
fn misspelt_key_names_file_line_column_table_and_choices() {
    let text = "# rig\n[lidar]\nmodel = \"VLP-16\"\nmount_rpy_deeg = [0.0, 0.0, 0.0]\n";
    let (line, column, key, _, shown) = rig_error(text);
    assert_eq!((line, column), (4, 1));
    assert_eq!(key.as_deref(), Some("lidar.mount_rpy_deeg"));
    assert!(
        shown.starts_with("rig.toml:4:1: unknown key `mount_rpy_deeg` in [lidar], expected one of `model`, `calibration`, `mount_rpy_deg`"),
        "{shown}"
    );
    // Indented, in another table.
    let (line, column, key, _, shown) = rig_error("[lidar]\n\n[gnss]\n  require_fixx = \"any\"\n");
    assert_eq!(
        (line, column, key.as_deref()),
        (4, 3, Some("gnss.require_fixx"))
    );
    assert!(
        shown.contains("unknown key `require_fixx` in [gnss]"),
        "{shown}"
    );
    // A dotted key at the top level.
    let (line, _, key, _, shown) = rig_error("lidar.mount_rpy_deeg = [0.0, 0.0, 0.0]\n");
    assert_eq!((line, key.as_deref()), (1, Some("lidar.mount_rpy_deeg")));
    assert!(
        shown.contains("unknown key `mount_rpy_deeg` in [lidar]"),
        "{shown}"
    );
    // An unknown table.
    let (line, _, key, _, shown) = rig_error("[lidar]\n[lidarr]\nmodel = \"VLP-16\"\n");
    assert_eq!((line, key.as_deref()), (2, Some("lidarr")));
    assert!(
        shown.contains("unknown key `lidarr` at the top level, expected one of `lidar`"),
        "{shown}"
    );
    // Unknown keys in [source] too.
    let (line, _, key, _, _) =
        rig_error("[source]\nlidar_udp = \"0.0.0.0:2368\"\nimu_serail = \"/dev/ttyACM0\"\n");
    assert_eq!((line, key.as_deref()), (3, Some("source.imu_serail")));
}

#[test]
fn wrong_value_names_the_key() {
    let (line, _, key, message, _) =
        rig_error("[gnss]\nposition = \"llh\"\nrequire_fix = \"rtk-fix\"\n");
    assert_eq!((line, key.as_deref()), (3, Some("gnss.require_fix")));
    assert!(
        message.contains("rtk-fix") && message.contains("rtk-fixed"),
        "{message}"
    );
    let (line, _, key, message, _) = rig_error("[lidar]\nmin_range_m = \"near\"\n");
    assert_eq!((line, key.as_deref()), (2, Some("lidar.min_range_m")));
    assert!(message.contains("invalid type"), "{message}");
    let (line, _, key, _, _) = rig_error("[lidar]\nlever_arm_m = [0.0, 0.0]\n");
    assert_eq!((line, key.as_deref()), (2, Some("lidar.lever_arm_m")));
    let (line, _, _, _, _) = rig_error("[lidar]\nmodel = \"VLP-16\n");
    assert_eq!(line, 2, "syntax error line");
}

#[test]
fn validation_errors_point_at_the_key() {
    let (line, _, key, message, shown) =
        rig_error("[lidar]\nmin_range_m = 5.0\nmax_range_m = 2.0\n");
    assert_eq!((line, key.as_deref()), (3, Some("lidar.max_range_m")));
    assert!(
        shown.starts_with("rig.toml:3:1: invalid `lidar.max_range_m`"),
        "{shown} / {message}"
    );
    let (line, _, key, _, _) = rig_error("[lidar]\nmin_range_m = -1.0\n");
    assert_eq!((line, key.as_deref()), (2, Some("lidar.min_range_m")));
    // baseline without base_llh: points at the [gnss] table.
    let (line, _, key, message, _) = rig_error("[lidar]\n\n[gnss]\nposition = \"baseline\"\n");
    assert_eq!((line, key.as_deref()), (3, Some("gnss.base_llh")));
    assert!(message.contains("baseline"), "{message}");
    let (line, _, key, message, _) =
        rig_error("[gnss]\nposition = \"baseline\"\nbase_llh = [91.0, 14.0, 250.0]\n");
    assert_eq!((line, key.as_deref()), (3, Some("gnss.base_llh")));
    assert!(message.contains("latitude"), "{message}");
    let (_, _, key, _, _) = rig_error("[output]\norigin_llh = [50.0, 190.0, 250.0]\n");
    assert_eq!(key.as_deref(), Some("output.origin_llh"));
    let (_, _, key, message, _) = rig_error("[gnss]\nantenna_lever_arm_m = [0.0, 0.0, 145.0]\n");
    assert_eq!(key.as_deref(), Some("gnss.antenna_lever_arm_m"));
    assert!(message.contains("centimetres"), "{message}");
    let (_, _, key, _, _) = rig_error("[time]\nmax_gap_s = 0.0\n");
    assert_eq!(key.as_deref(), Some("time.max_gap_s"));
    let (_, _, key, _, _) = rig_error("[time]\nleap_seconds = -18\n");
    assert_eq!(key.as_deref(), Some("time.leap_seconds"));
    let (_, _, key, _, _) = rig_error("[time]\nimu_offset_s = nan\n");
    assert_eq!(key.as_deref(), Some("time.imu_offset_s"));
    let (_, _, key, _, _) = rig_error("[imu]\nmount_rpy_deg = [0.0, inf, 0.0]\n");
    assert_eq!(key.as_deref(), Some("imu.mount_rpy_deg"));
    let (_, _, key, _, _) = rig_error("[imu]\nheading_offset_deg = 400.0\n");
    assert_eq!(key.as_deref(), Some("imu.heading_offset_deg"));
    let (line, _, key, _, _) = rig_error("[source]\n\nlidar_udp = \"2368\"\n");
    assert_eq!((line, key.as_deref()), (3, Some("source.lidar_udp")));
    let (_, _, key, _, _) = rig_error("[source]\ngnss_serial = \"/dev/ttyUSB0@fast\"\n");
    assert_eq!(key.as_deref(), Some("source.gnss_serial"));
    let (_, _, key, _, _) = rig_error("[lidar]\ncalibration = \"\"\n");
    assert_eq!(key.as_deref(), Some("lidar.calibration"));
    // In memory.
    let mut rig = Rig::default();
    rig.lidar.max_range_m = 0.1;
    match rig.validate() {
        Err(Error::RigValue { key, .. }) => assert_eq!(key, "lidar.max_range_m"),
        other => panic!("{other:?}"),
    }
}

#[test]
fn toml_round_trip_is_lossless() {
    let mut rig = Rig::from_toml_str(design_rig(), "design.toml").unwrap();
    rig.lidar.calibration = Some(PathBuf::from("cal/vlp16.yaml"));
    rig.lidar.mount_rpy_deg = [0.1, -2.5, 179.999_999_999];
    rig.lidar.lever_arm_m = [0.123_456_789_012, -0.2, 1.1];
    rig.imu.heading_offset_deg = -1.234_567_89;
    rig.time.lidar = ClockSource::Host;
    rig.output.crs = OutputCrs::Utm;
    rig.source = Some(SourceConfig {
        lidar_udp: Some("0.0.0.0:2368".into()),
        gnss_tcp: Some("192.168.0.222:55555".into()),
        imu_serial: Some("/dev/ttyACM0@921600".into()),
        ..SourceConfig::default()
    });
    let text = rig.to_toml_string().unwrap();
    let back = Rig::from_toml_str(&text, "written.toml").unwrap();
    assert_eq!(back, rig, "{text}");
    let default_text = Rig::default().to_toml_string().unwrap();
    assert_eq!(
        Rig::from_toml_str(&default_text, "d.toml").unwrap(),
        Rig::default(),
        "{default_text}"
    );
}

#[test]
fn every_example_rig_parses() {
    let mut names = Vec::new();
    for entry in std::fs::read_dir(EXAMPLES).expect("examples/") {
        let path = entry.expect("entry").path();
        if path.extension().is_some_and(|e| e == "toml") {
            Rig::load(&path).unwrap_or_else(|e| panic!("{e}"));
            names.push(path.file_name().unwrap().to_string_lossy().into_owned());
        }
    }
    names.sort();
    assert!(
        names.contains(&"rig-vlp16-rover.toml".to_string())
            && names.contains(&"rig-drone-tilted-90.toml".to_string()),
        "{names:?}"
    );
}

#[test]
fn example_rover_and_drone_values() {
    let rover = Rig::load(Path::new(EXAMPLES).join("rig-vlp16-rover.toml")).unwrap();
    assert_eq!(rover.gnss.position, GnssPosition::Baseline);
    assert_eq!(rover.gnss.format, Some(GnssFormat::Sbp));
    assert_eq!(rover.imu.format, Some(ImuFormat::Mip));
    assert_eq!(rover.enu_origin_llh(), rover.gnss.base_llh);
    assert!(
        rover
            .source
            .as_ref()
            .is_some_and(|s| s.lidar_udp.as_deref() == Some("0.0.0.0:2368"))
    );
    let drone = Rig::load(Path::new(EXAMPLES).join("rig-drone-tilted-90.toml")).unwrap();
    let r = drone.lidar.mount_rotation();
    // The spin axis (LiDAR z) points forward, the LiDAR's front looks down:
    // the scan plane is the vehicle's vertical y–z plane.
    assert!((r * Vector3::z() - Vector3::x()).norm() < 1e-12);
    assert!((r * Vector3::x() + Vector3::z()).norm() < 1e-12);
    assert!((r * Vector3::y() - Vector3::y()).norm() < 1e-12);
}

#[test]
fn load_reports_missing_file_and_resolves_calibration() {
    match Rig::load("/nonexistent/rig.toml") {
        Err(Error::Io { path, .. }) => assert_eq!(path, Path::new("/nonexistent/rig.toml")),
        other => panic!("{other:?}"),
    }
    let rig = Rig::from_toml_str("[lidar]\ncalibration = \"cal/vlp16.yaml\"\n", "r").unwrap();
    assert_eq!(
        rig.calibration_path(Path::new("/survey/day1/rig.toml")),
        Some(PathBuf::from("/survey/day1/cal/vlp16.yaml"))
    );
    let rig = Rig::from_toml_str("[lidar]\ncalibration = \"/etc/vlp16.yaml\"\n", "r").unwrap();
    assert_eq!(
        rig.calibration_path(Path::new("/survey/rig.toml")),
        Some(PathBuf::from("/etc/vlp16.yaml"))
    );
    assert_eq!(Rig::default().calibration_path(Path::new("rig.toml")), None);
}

#[test]
fn required_fix_ordering() {
    use FixQuality::*;
    let all = [None, DeadReckoning, Spp, Sbas, Dgnss, RtkFloat, RtkFixed];
    let accepted = |r: RequiredFix| {
        all.iter()
            .filter(|&&q| r.accepts(q))
            .copied()
            .collect::<Vec<_>>()
    };
    assert_eq!(accepted(RequiredFix::RtkFixed), vec![RtkFixed]);
    assert_eq!(accepted(RequiredFix::RtkFloat), vec![RtkFloat, RtkFixed]);
    assert_eq!(
        accepted(RequiredFix::Dgnss),
        vec![Dgnss, RtkFloat, RtkFixed]
    );
    assert_eq!(
        accepted(RequiredFix::Any),
        vec![DeadReckoning, Spp, Sbas, Dgnss, RtkFloat, RtkFixed]
    );
}

// ---------------------------------------------------------------- rotation

fn close(a: Vector3<f64>, b: Vector3<f64>) -> bool {
    (a - b).norm() < 1e-12
}

#[test]
fn mount_rotation_closed_form_axes() {
    // Yaw 90°: +x → +y (a LiDAR turned left looks to the vehicle's left).
    assert!(close(
        mount_rotation([0.0, 0.0, 90.0]) * Vector3::x(),
        Vector3::y()
    ));
    // Pitch 90°: +x → −z (nose down).
    assert!(close(
        mount_rotation([0.0, 90.0, 0.0]) * Vector3::x(),
        -Vector3::z()
    ));
    // Roll 90°: +y → +z (right side down, left side up).
    assert!(close(
        mount_rotation([90.0, 0.0, 0.0]) * Vector3::y(),
        Vector3::z()
    ));
    assert!(close(
        mount_rotation([0.0, 0.0, 0.0]) * Vector3::new(1.0, 2.0, 3.0),
        Vector3::new(1.0, 2.0, 3.0)
    ));
    // Order: first roll, then pitch, then yaw (extrinsic x, y, z).
    // roll 90 takes y to z; pitch 90 takes z to x; yaw 90 takes x to y.
    assert!(close(
        mount_rotation([90.0, 90.0, 90.0]) * Vector3::y(),
        Vector3::y()
    ));
    // With yaw 180°: forward → backward, left → right.
    let r = mount_rotation([0.0, 0.0, 180.0]);
    assert!(close(r * Vector3::x(), -Vector3::x()) && close(r * Vector3::y(), -Vector3::y()));
}

#[test]
fn mount_rotation_is_rz_ry_rx() {
    let rx = |a: f64| {
        let (s, c) = a.to_radians().sin_cos();
        nalgebra::Matrix3::new(1.0, 0.0, 0.0, 0.0, c, -s, 0.0, s, c)
    };
    let ry = |a: f64| {
        let (s, c) = a.to_radians().sin_cos();
        nalgebra::Matrix3::new(c, 0.0, s, 0.0, 1.0, 0.0, -s, 0.0, c)
    };
    let rz = |a: f64| {
        let (s, c) = a.to_radians().sin_cos();
        nalgebra::Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
    };
    let mut seed = 7u64;
    let mut next = || {
        seed = seed
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1_442_695_040_888_963_407);
        ((seed >> 11) as f64 / (1u64 << 53) as f64) * 360.0 - 180.0
    };
    for _ in 0..200 {
        let (roll, pitch, yaw) = (next(), next() / 2.0, next());
        let r = mount_rotation([roll, pitch, yaw]);
        let by_matrices = rz(yaw) * ry(pitch) * rx(roll);
        let by_axis_angle =
            Rotation3::from_axis_angle(&Unit::new_normalize(Vector3::z()), yaw.to_radians())
                * Rotation3::from_axis_angle(&Vector3::y_axis(), pitch.to_radians())
                * Rotation3::from_axis_angle(&Vector3::x_axis(), roll.to_radians());
        assert!(
            (r.matrix() - by_matrices).norm() < 1e-12,
            "{roll} {pitch} {yaw}"
        );
        assert!(
            (r.matrix() - by_axis_angle.matrix()).norm() < 1e-12,
            "{roll} {pitch} {yaw}"
        );
    }
}

/// Issue 16: `lever_arm_m = [0, 0, 1.2, 5.0]` was read as `[0, 0, 1.2]`
/// (serde's `[f64; 3]` ignores extra elements), even with junk after the
/// third number.
#[test]
fn extra_array_elements_are_ignored() {
    for (text, key, line, column) in [
        (
            "[lidar]\nlever_arm_m = [0, 0, 1.2, 5.0]\n",
            "lidar.lever_arm_m",
            2,
            15,
        ),
        (
            "[lidar]\nmodel = \"VLP-16\"\nlever_arm_m = [0, 0, 1.2, \"junk\", true]\n",
            "lidar.lever_arm_m",
            3,
            15,
        ),
        (
            "[lidar]\nmount_rpy_deg = [0.0, 0.0, 90.0, 0.0]\n",
            "lidar.mount_rpy_deg",
            2,
            17,
        ),
        (
            "[imu]\nmount_rpy_deg = [0.0, 0.0, 0.0, 1.0]\n",
            "imu.mount_rpy_deg",
            2,
            17,
        ),
        (
            "[gnss]\nposition = \"baseline\"\nbase_llh = [50.0, 14.0, 250.0, 1.0]\n",
            "gnss.base_llh",
            3,
            12,
        ),
        (
            "[gnss]\nantenna_lever_arm_m = [0.0, 0.0, 1.5, 0.0]\n",
            "gnss.antenna_lever_arm_m",
            2,
            23,
        ),
        (
            "[output]\norigin_llh = [50.0, 14.0, 250.0, 0.0]\n",
            "output.origin_llh",
            2,
            14,
        ),
    ] {
        let (l, c, k, message, shown) = rig_error(text);
        assert_eq!(
            (l, c, k.as_deref()),
            (line, column, Some(key)),
            "{text}: {shown}"
        );
        assert!(message.contains("exactly 3 numbers"), "{message}");
        assert!(
            shown.contains(&format!("rig.toml:{line}:{column}")),
            "{shown}"
        );
    }
    // Too few, or a non-number among three, stay errors; exactly three numbers (integers too) are read.
    let (_, _, k, _, _) = rig_error("[lidar]\nlever_arm_m = [0, 0]\n");
    assert_eq!(k.as_deref(), Some("lidar.lever_arm_m"));
    let (_, _, k, message, _) = rig_error("[lidar]\nlever_arm_m = [0, \"junk\", 1.2]\n");
    assert_eq!(k.as_deref(), Some("lidar.lever_arm_m"));
    assert!(message.contains("invalid type"), "{message}");
    let rig = Rig::from_toml_str(
        "[lidar]\nlever_arm_m = [0, 0, 1.2]\n[gnss]\nposition = \"baseline\"\nbase_llh = [50, 14, 250]\n",
        "rig.toml",
    )
    .unwrap();
    assert_eq!(rig.lidar.lever_arm_m, [0.0, 0.0, 1.2]);
    assert_eq!(rig.gnss.base_llh, Some([50.0, 14.0, 250.0]));
}
