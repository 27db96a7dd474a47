//! SBET reading against PDAL's expected values for its two-point file, the
//! wander-frame conventions against the file's own kinematics, and writing.
// PDAL's expected values are kept digit for digit as published.
#![allow(clippy::excessive_precision)]

use nalgebra::Vector3;
use sensors::FixQuality;
use sensors::sbet::{self, RECORD_LEN, SbetRecord, SbetView};

const FILE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/sensors/sbet_2_points.sbet"
);

fn read() -> Vec<u8> {
    std::fs::read(FILE).expect("fixture SBET")
}

/// PDAL test/unit/io/SbetReaderTest.cpp, testReadAsRadians: the 17 values of
/// both records (tolerance 1e-4, as PDAL's test).
const PDAL_EXPECTED: [[f64; 17]; 2] = [
    [
        1.516310028360710e+05,
        5.680211852972264e-01,
        -2.041654392303940e+00,
        1.077152953296560e+02,
        -2.332420866600025e+00,
        -3.335067504871401e-01,
        -3.093961631767838e-02,
        -2.813407149321339e-02,
        -2.429905393889139e-02,
        3.046773230278662e+00,
        -2.198414736922658e-02,
        7.859639737752390e-01,
        7.849084719295495e-01,
        -2.978807916450262e-01,
        6.226807982589819e-05,
        9.312162756440178e-03,
        7.217812320996525e-02,
    ],
    [
        1.516310078318641e+05,
        5.680211834722869e-01,
        -2.041654392034053e+00,
        1.077151424357507e+02,
        -2.336228229691271e+00,
        -3.324663118952635e-01,
        -3.022948961008987e-02,
        -2.813856631423094e-02,
        -2.425215669392169e-02,
        3.047131105236811e+00,
        -2.198416007932108e-02,
        8.397590491636475e-01,
        3.252165276637165e-01,
        -1.558883225990844e-01,
        8.379685112283802e-04,
        7.372886784718076e-03,
        7.179027672314571e-02,
    ],
];

#[test]
fn pdal_two_point_file_values() {
    let bytes = read();
    let view = SbetView::new(&bytes);
    assert_eq!(view.len(), 2);
    assert_eq!(view.stats().truncated_tail_bytes, 0);
    for (r, want) in view.records().zip(PDAL_EXPECTED) {
        for (i, (got, want)) in r.values().iter().zip(want).enumerate() {
            assert!((got - want).abs() < 1e-4, "field {i}: {got} vs {want}");
        }
    }
    // PDAL's degree view of the same records (testRead, tolerance 1e-4 there:
    // its latitude 32.545149 is 7e-5 off the radian value's 32.5452166):
    // lon -116.978180, heading 174.567247°, wander -1.259599°.
    let r = view.get(0).unwrap();
    assert!((r.lat_rad.to_degrees() - 32.545149).abs() < 1e-4);
    assert!((r.lat_rad.to_degrees() - 32.545_216_6).abs() < 1e-6);
    assert!((r.lon_rad.to_degrees() + 116.978180).abs() < 1e-6);
    assert!((r.platform_heading_rad.to_degrees() - 174.567247).abs() < 1e-6);
    assert!((r.true_heading_rad().to_degrees() - (174.567247 + 1.259599)).abs() < 1e-5);
    assert!(view.get(2).is_none());
    assert!(sbet::looks_like(&bytes));
}

#[test]
fn wander_frame_velocity_matches_position_change() {
    let bytes = read();
    let view = SbetView::new(&bytes);
    let (a, b) = (view.get(0).unwrap(), view.get(1).unwrap());
    let dt = b.time_of_week_s - a.time_of_week_s;
    // WGS84 meridian and prime-vertical radii.
    let (ax, e2) = (6_378_137.0f64, 6.694_379_990_14e-3f64);
    let lat = 0.5 * (a.lat_rad + b.lat_rad);
    let w = (1.0 - e2 * lat.sin().powi(2)).sqrt();
    let (m, n) = (ax * (1.0 - e2) / w.powi(3), ax / w);
    let h = a.altitude_m;
    let measured = Vector3::new(
        (b.lat_rad - a.lat_rad) * (m + h) / dt,
        (b.lon_rad - a.lon_rad) * (n + h) * lat.cos() / dt,
        -(b.altitude_m - a.altitude_m) / dt,
    );
    let v = 0.5 * (a.velocity_ned_m_s() + b.velocity_ned_m_s());
    assert!((v - measured).norm() < 0.05, "{v:?} vs {measured:?}");
    // The alternative readings are clearly worse: y east, or x at +wander.
    let y_east = Vector3::new(a.x_velocity_m_s, a.y_velocity_m_s, -a.z_velocity_m_s);
    assert!((y_east - measured).norm() > 0.3);
    // z is up: altitude falls and z velocity is negative.
    assert!(a.z_velocity_m_s < 0.0 && b.altitude_m < a.altitude_m);
    // The z (down) angular rate matches the change of heading: FRD body rates.
    let heading_rate = (b.platform_heading_rad - a.platform_heading_rad) / dt;
    assert!(
        (heading_rate - 0.5 * (a.z_rate_rad_s + b.z_rate_rad_s)).abs() < 0.01,
        "{heading_rate}"
    );
}

#[test]
fn normalised_records() {
    let nav = sbet::read_navigation(&read(), 1800);
    assert_eq!(nav.positions.len(), 2);
    assert_eq!(nav.attitudes.len(), 2);
    let p = nav.positions[0];
    assert_eq!(p.time.seconds, 1800.0 * 604_800.0 + 1.516310028360710e+05);
    assert_eq!(p.quality, FixQuality::RtkFixed);
    let att = nav.attitudes[0];
    assert!(att.valid);
    // Forward axis points at the true heading (~175.8°, south by east), nearly level.
    let fwd = att.orientation * Vector3::x();
    let az = fwd.x.atan2(fwd.y).to_degrees();
    assert!((az - (174.567247 + 1.259599)).abs() < 0.01, "{az}");
    assert!(fwd.z.abs() < 0.05);
    let rate = att.angular_rate_flu_rad_s.unwrap();
    assert!(
        (rate.z + 7.217812320996525e-02).abs() < 1e-12,
        "FRD down rate → FLU up rate"
    );
}

#[test]
fn write_round_trip_and_partial_tail() {
    let bytes = read();
    let records: Vec<SbetRecord> = SbetView::new(&bytes).records().collect();
    let mut out = Vec::new();
    sbet::write(&records, &mut out);
    assert_eq!(out, bytes, "byte-identical rewrite");
    out.extend_from_slice(&[1, 2, 3]);
    let view = SbetView::new(&out);
    assert_eq!(view.len(), 2);
    assert_eq!(view.stats().truncated_tail_bytes, 3);
    assert!(!sbet::looks_like(&out));
    let s = sbet::summarize(&out);
    assert_eq!(s.format, "sbet");
    assert_eq!(s.messages["SBET"].count, 2);
    assert_eq!(s.framing.truncated_tail_bytes, 3);
    assert_eq!(s.fix_quality[&FixQuality::RtkFixed], 2);
}

#[test]
fn implausible_bytes_are_not_sbet() {
    assert!(!sbet::looks_like(&[0u8; RECORD_LEN * 2]));
    assert!(!sbet::looks_like(&[0xFFu8; RECORD_LEN]));
    assert!(!sbet::looks_like(&[]));
    let nav = sbet::read_navigation(&[0xFFu8; RECORD_LEN], 0);
    assert_eq!(nav.positions[0].quality, FixQuality::None);
    assert!(!nav.attitudes[0].valid);
}
