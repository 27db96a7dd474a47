//! CSV trajectory: layout rules, error line numbers, round trip, attitude.

use nalgebra::Vector3;
use sensors::FixQuality;
use sensors::csv::{self, TrajectoryRecord};

fn rec(t: f64) -> TrajectoryRecord {
    TrajectoryRecord {
        time_gps_s: t,
        lat_deg: 50.075_512_345_678,
        lon_deg: -14.437_8,
        height_m: 250.125,
        roll_deg: 0.1,
        pitch_deg: -2.5,
        yaw_deg: 359.9,
        sigma_h_m: None,
        sigma_v_m: None,
        sigma_roll_deg: None,
        sigma_pitch_deg: None,
        sigma_yaw_deg: None,
        fix: None,
    }
}

#[test]
fn round_trip_with_and_without_optional_columns() {
    let plain = vec![rec(1.3e9), rec(1.3e9 + 0.01)];
    let mut full = plain.clone();
    full[0].sigma_h_m = Some(0.02);
    full[0].fix = Some(FixQuality::RtkFloat);
    full[1].sigma_v_m = Some(0.05);
    full[1].sigma_yaw_deg = Some(0.3);
    for records in [plain, full] {
        let mut text = String::new();
        csv::write(&records, &mut text);
        assert_eq!(csv::read(text.as_bytes()).unwrap(), records, "{text}");
        assert!(csv::looks_like(text.as_bytes()));
    }
}

#[test]
fn header_any_order_comments_and_crlf() {
    let text = "# trajectory from another INS\r\n\r\ntime_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg,fix,sigma_v_m\r\n\
                # a comment between records\r\n\
                100.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, spp, 0.5\r\n\
                101.0,1,2,3,4,5,6,,\r\n";
    let r = csv::read(text.as_bytes()).unwrap();
    assert_eq!(r.len(), 2);
    assert_eq!(r[0].fix, Some(FixQuality::Spp));
    assert_eq!(r[0].sigma_v_m, Some(0.5));
    assert_eq!(r[1].fix, None);
    assert_eq!(r[1].position_fix().quality, FixQuality::RtkFixed);
    let s = csv::summarize(text.as_bytes());
    assert_eq!(s.format, "csv");
    assert_eq!(s.messages["RECORD"].count, 2);
    assert_eq!(s.time_span_s, Some((100.0, 101.0)));
    assert_eq!(s.fix_quality[&FixQuality::Spp], 1);
}

#[test]
fn errors_name_the_line() {
    let header = "time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg\n";
    let cases = [
        (
            format!("{header}1,2,3,4,5,6,7\n1,2,x,4,5,6,7\n"),
            2,
            "lon_deg",
        ),
        (format!("{header}1,2,3,4,5,6\n"), 1, "6 fields"),
        (format!("{header}1,2,3,4,5,6,7,8\n"), 1, "more than"),
        (format!("#c\n{header}1,95,3,4,5,6,7\n"), 2, "out of range"),
        (
            "time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg\n".to_owned(),
            0,
            "yaw_deg",
        ),
        (
            "time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg,sigma_x\n".to_owned(),
            0,
            "unknown column",
        ),
        (format!("{header}1,2,3,4,5,6,7,\n"), 1, "more than"),
    ];
    for (text, line, needle) in cases {
        let err = csv::read(text.as_bytes()).unwrap_err();
        match &err {
            sensors::Error::Record { record, reason, .. } => {
                assert_eq!(*record, line as u64, "{err}");
                assert!(
                    reason.contains(&format!("line {}", line + 1)) && reason.contains(needle),
                    "{err}"
                );
            }
            other => panic!("{other}"),
        }
    }
    assert!(csv::read(b"").is_err());
    assert!(!csv::looks_like(b"$GPGGA,1,2\n"));
}

#[test]
fn attitude_follows_ned_frd_convention() {
    let mut r = rec(0.0);
    (r.roll_deg, r.pitch_deg, r.yaw_deg) = (0.0, 0.0, 90.0);
    let q = r.attitude().orientation;
    assert!(
        (q * Vector3::x() - Vector3::x()).norm() < 1e-12,
        "yaw 90° faces east"
    );
    (r.roll_deg, r.pitch_deg, r.yaw_deg) = (0.0, 30.0, 0.0);
    let fwd = r.attitude().orientation * Vector3::x();
    assert!(
        (fwd - Vector3::new(0.0, 30f64.to_radians().cos(), 0.5)).norm() < 1e-12,
        "pitch up raises the nose"
    );
    let nav = csv::read_navigation(
        b"time_gps_s,lat_deg,lon_deg,height_m,roll_deg,pitch_deg,yaw_deg\n5,1,2,3,0,0,0\n",
    )
    .unwrap();
    assert_eq!(nav.positions.len(), 1);
    assert_eq!(nav.attitudes[0].time.seconds, 5.0);
}
