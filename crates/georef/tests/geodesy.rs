//! Geodesy tests: ECEF and ENU against closed-form cases, UTM against
//! PROJ (a table made by tests/python/gen_utm_reference.py, and optionally a
//! live cross-check through pyproj).

use std::io::Write;
use std::process::{Command, Stdio};

use georef::geodesy::{
    Geodetic, Hemisphere, LocalTangentPlane, UtmZone, WGS84_A, WGS84_B, WGS84_E2, ZoneRule,
    ecef_to_geodetic, geodetic_to_ecef, normalize_longitude_deg, to_utm,
};
use nalgebra::Vector3;

const REFERENCE_CSV: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/utm_pyproj_reference.csv"
);
const GENERATOR: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/python/gen_utm_reference.py"
);

/// Deterministic pseudo-random numbers (SplitMix64).
struct SplitMix(u64);

impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }

    fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

fn assert_vec_close(got: Vector3<f64>, want: Vector3<f64>, tol: f64, what: &str) {
    let d = (got - want).norm();
    assert!(
        d <= tol,
        "{what}: got {got:?}, want {want:?}, |diff| = {d:e} > {tol:e}"
    );
}

// ---------------------------------------------------------------- ECEF

#[test]
fn ecef_of_axis_points_is_closed_form() {
    let cases = [
        (
            Geodetic::new(0.0, 0.0, 0.0),
            Vector3::new(WGS84_A, 0.0, 0.0),
        ),
        (
            Geodetic::new(0.0, 90.0, 0.0),
            Vector3::new(0.0, WGS84_A, 0.0),
        ),
        (
            Geodetic::new(0.0, 180.0, 100.0),
            Vector3::new(-(WGS84_A + 100.0), 0.0, 0.0),
        ),
        (
            Geodetic::new(0.0, -90.0, -50.0),
            Vector3::new(0.0, -(WGS84_A - 50.0), 0.0),
        ),
        (
            Geodetic::new(90.0, 0.0, 0.0),
            Vector3::new(0.0, 0.0, WGS84_B),
        ),
        (
            Geodetic::new(-90.0, 0.0, 1000.0),
            Vector3::new(0.0, 0.0, -(WGS84_B + 1000.0)),
        ),
    ];
    for (g, want) in cases {
        assert_vec_close(geodetic_to_ecef(&g), want, 1e-6, &format!("forward {g:?}"));
        let back = ecef_to_geodetic(&want);
        assert!(
            (back.lat_deg - g.lat_deg).abs() < 1e-12,
            "{g:?} -> {back:?}"
        );
        assert!(
            (back.height_m - g.height_m).abs() < 1e-6,
            "{g:?} -> {back:?}"
        );
        if g.lat_deg.abs() < 90.0 {
            let dlon = normalize_longitude_deg(back.lon_deg - g.lon_deg);
            assert!(dlon.abs() < 1e-12, "{g:?} -> {back:?}");
        }
    }
    // The semi-minor axis: b = a(1 - f) = 6 356 752.314 245 m (WGS84).
    assert!((WGS84_B - 6_356_752.314_245).abs() < 1e-6);
}

/// Independent check of the forward formula: a point at height 0 lies on
/// the ellipsoid (x² + y²)/a² + z²/b² = 1, and the geodetic normal
/// (cos φ cos λ, cos φ sin λ, sin φ) is parallel to the ellipsoid's gradient
/// (x/a², y/a², z/b²); a point at height h is h along that normal.
#[test]
fn ecef_lies_on_the_ellipsoid_along_the_normal() {
    let mut rng = SplitMix(1);
    for _ in 0..2000 {
        let g = Geodetic::new(rng.uniform(-90.0, 90.0), rng.uniform(-180.0, 180.0), 0.0);
        let p = geodetic_to_ecef(&g);
        let on = (p.x * p.x + p.y * p.y) / (WGS84_A * WGS84_A) + p.z * p.z / (WGS84_B * WGS84_B);
        assert!((on - 1.0).abs() < 1e-15, "{g:?}: {on}");
        let (sp, cp) = g.lat_deg.to_radians().sin_cos();
        let (sl, cl) = g.lon_deg.to_radians().sin_cos();
        let normal = Vector3::new(cp * cl, cp * sl, sp);
        let grad = Vector3::new(
            p.x / (WGS84_A * WGS84_A),
            p.y / (WGS84_A * WGS84_A),
            p.z / (WGS84_B * WGS84_B),
        );
        assert!(normal.cross(&grad.normalize()).norm() < 1e-15, "{g:?}");
        let h = 1234.5;
        let q = geodetic_to_ecef(&Geodetic { height_m: h, ..g });
        assert_vec_close(q, p + normal * h, 1e-8, "height along normal");
    }
}

/// Round trips everywhere, including the poles, the equator, deep below the
/// surface and GNSS-orbit heights: < 0.1 mm in position.
#[test]
fn ecef_round_trip_is_sub_tenth_millimetre_everywhere() {
    let mut rng = SplitMix(2);
    let mut lats: Vec<f64> = vec![90.0, -90.0, 0.0, 89.999_999_9, -89.999_999_9, 1e-10, 45.0];
    lats.extend((0..3000).map(|_| rng.uniform(-90.0, 90.0)));
    let heights = [
        -6_000_000.0,
        -10_000.0,
        -100.0,
        0.0,
        0.001,
        250.0,
        9_000.0,
        400_000.0,
        20_200_000.0,
        36_000_000.0,
    ];
    let mut worst = 0.0_f64;
    for (i, &lat) in lats.iter().enumerate() {
        let lon = rng.uniform(-180.0, 180.0);
        let h = heights[i % heights.len()];
        let g = Geodetic::new(lat, lon, h);
        let p = geodetic_to_ecef(&g);
        let back = ecef_to_geodetic(&p);
        // Compare as positions: re-project and measure in metres.
        let err = (geodetic_to_ecef(&back) - p).norm();
        let dh = (back.height_m - h).abs();
        // Latitude error converted to metres along the meridian (~R·dφ).
        let dlat_m = (back.lat_deg - lat).abs().to_radians() * (WGS84_A + h.abs());
        worst = worst.max(err).max(dh).max(dlat_m);
        assert!(
            err < 1e-4 && dh < 1e-4 && dlat_m < 1e-4,
            "{g:?} -> {back:?}: {err:e} m, dh {dh:e}, dlat {dlat_m:e}"
        );
    }
    eprintln!("worst ECEF round-trip error: {worst:e} m");
}

#[test]
fn ecef_to_geodetic_near_the_polar_axis() {
    // 1 mm off the axis above the north pole, and exactly on it.
    let g = ecef_to_geodetic(&Vector3::new(0.001, 0.0, WGS84_B + 10.0));
    assert!(
        (g.lat_deg - 90.0).abs() < 1e-8 && (g.height_m - 10.0).abs() < 1e-6,
        "{g:?}"
    );
    let g = ecef_to_geodetic(&Vector3::new(0.0, 0.0, -(WGS84_B + 10.0)));
    assert_eq!(g.lat_deg, -90.0);
    assert!((g.height_m - 10.0).abs() < 1e-9);
    // The first eccentricity squared of WGS84.
    assert!((WGS84_E2 - 0.006_694_379_990_14).abs() < 1e-14);
}

#[test]
fn geodetic_validate_rejects_bad_coordinates() {
    assert!(Geodetic::new(91.0, 0.0, 0.0).validate().is_err());
    assert!(Geodetic::new(0.0, f64::NAN, 0.0).validate().is_err());
    assert!(Geodetic::new(0.0, 0.0, f64::INFINITY).validate().is_err());
    assert!(Geodetic::new(-90.0, 540.0, 0.0).validate().is_ok());
    assert_eq!(
        Geodetic::from_llh([1.0, 2.0, 3.0]).to_llh(),
        [1.0, 2.0, 3.0]
    );
}

// ---------------------------------------------------------------- ENU

/// At (0°, 0°) the ENU axes are ECEF +y (east), +z (north), +x (up).
#[test]
fn enu_at_equator_prime_meridian_is_an_axis_permutation() {
    let ltp = LocalTangentPlane::new(Geodetic::new(0.0, 0.0, 0.0));
    let enu = ltp.ecef_to_enu(&Vector3::new(WGS84_A + 5.0, 3.0, 4.0));
    assert_vec_close(enu, Vector3::new(3.0, 4.0, 5.0), 1e-9, "enu");
    assert_vec_close(
        ltp.enu_to_ecef(&enu),
        Vector3::new(WGS84_A + 5.0, 3.0, 4.0),
        1e-9,
        "ecef",
    );
    // At the north pole, lon 0: east = +y, north = -x, up = +z.
    let pole = LocalTangentPlane::new(Geodetic::new(90.0, 0.0, 0.0));
    assert_vec_close(
        pole.ecef_vector_to_enu(&Vector3::new(0.0, 1.0, 0.0)),
        Vector3::x(),
        1e-12,
        "pole east",
    );
    assert_vec_close(
        pole.ecef_vector_to_enu(&Vector3::new(-1.0, 0.0, 0.0)),
        Vector3::y(),
        1e-12,
        "pole north",
    );
    assert_vec_close(
        pole.ecef_vector_to_enu(&Vector3::z()),
        Vector3::z(),
        1e-12,
        "pole up",
    );
}

/// A point 1 m north of the origin (along the meridian, by the meridian
/// radius of curvature M) is (0, 1, −1/(2M)) in ENU; 1 m east along the
/// parallel (radius r = N·cos φ) is the chord (1, sin φ/(2r), −cos φ/(2r));
/// 1 m up is (0, 0, 1).
#[test]
fn enu_one_metre_north_east_up() {
    for (lat, lon, h) in [
        (50.0755, 14.4378, 250.0),
        (-33.9, 151.2, 40.0),
        (0.0, -75.0, 0.0),
        (78.2, 15.6, 10.0),
    ] {
        let ltp = LocalTangentPlane::new(Geodetic::new(lat, lon, h));
        let s2 = lat.to_radians().sin().powi(2);
        let w = (1.0 - WGS84_E2 * s2).sqrt();
        let m = WGS84_A * (1.0 - WGS84_E2) / (w * w * w) + h;
        let n = WGS84_A / w + h;
        let north = ltp.geodetic_to_enu(&Geodetic::new(lat + (1.0 / m).to_degrees(), lon, h));
        assert_vec_close(north, Vector3::new(0.0, 1.0, -0.5 / m), 1e-8, "1 m north");
        let east = ltp.geodetic_to_enu(&Geodetic::new(
            lat,
            lon + (1.0 / (n * lat.to_radians().cos())).to_degrees(),
            h,
        ));
        let r = n * lat.to_radians().cos();
        let (sp, cp) = lat.to_radians().sin_cos();
        assert_vec_close(
            east,
            Vector3::new(1.0, 0.5 * sp / r, -0.5 * cp / r),
            1e-8,
            "1 m east",
        );
        let up = ltp.geodetic_to_enu(&Geodetic::new(lat, lon, h + 1.0));
        assert_vec_close(up, Vector3::new(0.0, 0.0, 1.0), 1e-8, "1 m up");
        assert_vec_close(
            ltp.geodetic_to_enu(&ltp.origin()),
            Vector3::zeros(),
            1e-8,
            "origin",
        );
    }
}

#[test]
fn enu_round_trips_and_rotation_is_orthonormal() {
    let mut rng = SplitMix(3);
    for _ in 0..500 {
        let origin = Geodetic::new(
            rng.uniform(-90.0, 90.0),
            rng.uniform(-180.0, 180.0),
            rng.uniform(-100.0, 3000.0),
        );
        let ltp = LocalTangentPlane::new(origin);
        let r = ltp.ecef_to_enu_rotation();
        assert!(
            (r.matrix() * r.matrix().transpose() - nalgebra::Matrix3::identity()).norm() < 1e-14
        );
        assert!((r.matrix().determinant() - 1.0).abs() < 1e-14);
        assert_vec_close(
            ltp.enu_to_ecef_rotation() * (r * Vector3::new(1.0, 2.0, 3.0)),
            Vector3::new(1.0, 2.0, 3.0),
            1e-12,
            "rotation inverse",
        );
        let enu = Vector3::new(
            rng.uniform(-50_000.0, 50_000.0),
            rng.uniform(-50_000.0, 50_000.0),
            rng.uniform(-500.0, 2000.0),
        );
        assert_vec_close(
            ltp.ecef_to_enu(&ltp.enu_to_ecef(&enu)),
            enu,
            1e-8,
            "enu->ecef->enu",
        );
        let g = ltp.enu_to_geodetic(&enu);
        assert_vec_close(ltp.geodetic_to_enu(&g), enu, 1e-4, "enu->geodetic->enu");
        let v = Vector3::new(
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
            rng.uniform(-1.0, 1.0),
        );
        assert_vec_close(
            ltp.ecef_vector_to_enu(&ltp.enu_vector_to_ecef(&v)),
            v,
            1e-14,
            "vector",
        );
    }
}

// ---------------------------------------------------------------- UTM

struct ReferenceRow {
    lat: f64,
    lon: f64,
    zone: UtmZone,
    easting: f64,
    northing: f64,
    convergence: f64,
    scale: f64,
    auto_zone: bool,
}

fn reference_rows() -> Vec<ReferenceRow> {
    let text = std::fs::read_to_string(REFERENCE_CSV)
        .expect("tests/fixtures/utm_pyproj_reference.csv (run tests/python/gen_utm_reference.py)");
    let mut rows = Vec::new();
    for line in text
        .lines()
        .filter(|l| !l.starts_with('#') && !l.starts_with("lat_deg"))
    {
        let f: Vec<&str> = line.split(',').collect();
        assert_eq!(f.len(), 9, "{line}");
        let num = |i: usize| -> f64 { f[i].parse().unwrap_or_else(|e| panic!("{line}: {e}")) };
        let hemisphere = match f[3] {
            "N" => Hemisphere::North,
            "S" => Hemisphere::South,
            other => panic!("hemisphere {other}"),
        };
        rows.push(ReferenceRow {
            lat: num(0),
            lon: num(1),
            zone: UtmZone::new(f[2].parse().expect("zone"), hemisphere).expect("zone"),
            easting: num(4),
            northing: num(5),
            convergence: num(6),
            scale: num(7),
            auto_zone: f[8] == "1",
        });
    }
    rows
}

#[test]
fn utm_matches_proj_reference_table() {
    let rows = reference_rows();
    assert!(rows.len() >= 600, "{} rows", rows.len());
    // Coverage of the table itself.
    for z in 1..=60u8 {
        for h in [Hemisphere::North, Hemisphere::South] {
            assert!(
                rows.iter().any(|r| r.zone == UtmZone::new(z, h).unwrap()),
                "zone {z}{h} missing"
            );
        }
    }
    let (mut max_pos, mut max_inv, mut max_conv, mut max_scale) =
        (0.0_f64, 0.0_f64, 0.0_f64, 0.0_f64);
    let mut auto_checked = 0;
    for r in &rows {
        let u = r
            .zone
            .forward(r.lat, r.lon)
            .unwrap_or_else(|e| panic!("{} {}: {e}", r.lat, r.lon));
        let dpos = (u.easting_m - r.easting)
            .abs()
            .max((u.northing_m - r.northing).abs());
        assert!(
            dpos < 1e-3,
            "forward ({}, {}) in {}: ({}, {}) vs PROJ ({}, {})",
            r.lat,
            r.lon,
            r.zone,
            u.easting_m,
            u.northing_m,
            r.easting,
            r.northing
        );
        let dconv = (u.convergence_deg - r.convergence).abs();
        assert!(
            dconv < 1e-7,
            "convergence ({}, {}): {} vs PROJ {}",
            r.lat,
            r.lon,
            u.convergence_deg,
            r.convergence
        );
        let dscale = (u.scale - r.scale).abs();
        assert!(
            dscale < 1e-9,
            "scale ({}, {}): {} vs PROJ {}",
            r.lat,
            r.lon,
            u.scale,
            r.scale
        );

        let g = r.zone.inverse(r.easting, r.northing).unwrap();
        let dlat = (g.lat_deg - r.lat).abs();
        let dlon = normalize_longitude_deg(g.lon_deg - r.lon).abs();
        // At the pole every longitude is the same point.
        let dlon = if r.lat.abs() > 89.999_999 {
            0.0
        } else {
            dlon * r.lat.to_radians().cos()
        };
        assert!(
            dlat < 1e-9 && dlon < 1e-9,
            "inverse ({}, {}) in {}: ({}, {})",
            r.easting,
            r.northing,
            r.zone,
            g.lat_deg,
            g.lon_deg
        );
        assert!(
            (g.convergence_deg - r.convergence).abs() < 1e-7 && (g.scale - r.scale).abs() < 1e-9
        );

        if r.auto_zone {
            let zone = UtmZone::containing(r.lat, r.lon, ZoneRule::default()).unwrap();
            assert_eq!(zone, r.zone, "zone of ({}, {})", r.lat, r.lon);
            auto_checked += 1;
        }
        max_pos = max_pos.max(dpos);
        max_inv = max_inv.max(dlat).max(dlon);
        max_conv = max_conv.max(dconv);
        max_scale = max_scale.max(dscale);
    }
    assert!(auto_checked > 400);
    eprintln!(
        "UTM vs PROJ over {} points: forward {max_pos:e} m, inverse {max_inv:e} deg, convergence {max_conv:e} deg, scale {max_scale:e}",
        rows.len()
    );
}

/// Independent closed-form values: the equator maps to northing 0 (north)
/// or 10 000 km (south); the central meridian to easting 500 km with
/// convergence 0 and scale k0; the pole to k0 × the WGS84 quarter meridian
/// (10 001 965.729 m).
#[test]
fn utm_closed_form_values() {
    let z33n = UtmZone::new(33, Hemisphere::North).unwrap();
    let z33s = UtmZone::new(33, Hemisphere::South).unwrap();
    let u = z33n.forward(0.0, 15.0).unwrap();
    assert!((u.easting_m - 500_000.0).abs() < 1e-9 && u.northing_m.abs() < 1e-9);
    assert!(u.convergence_deg.abs() < 1e-12 && (u.scale - 0.9996).abs() < 1e-12);
    let u = z33s.forward(0.0, 15.0).unwrap();
    assert!((u.northing_m - 10_000_000.0).abs() < 1e-9);
    let pole = z33n.forward(90.0, 15.0).unwrap();
    assert!(
        (pole.northing_m - 0.9996 * 10_001_965.729_313).abs() < 1e-3,
        "{}",
        pole.northing_m
    );
    // Symmetry about the central meridian and the equator.
    let e = z33n.forward(45.0, 17.0).unwrap();
    let w = z33n.forward(45.0, 13.0).unwrap();
    assert!((e.easting_m - 500_000.0 + w.easting_m - 500_000.0).abs() < 1e-9);
    assert!(
        (e.northing_m - w.northing_m).abs() < 1e-9
            && (e.convergence_deg + w.convergence_deg).abs() < 1e-12
    );
    let s = z33s.forward(-45.0, 17.0).unwrap();
    assert!((s.northing_m - (10_000_000.0 - e.northing_m)).abs() < 1e-8);
    // Convergence ~ Δλ·sin φ, positive east of the meridian in the north.
    assert!(
        e.convergence_deg > 0.0
            && (e.convergence_deg - 2.0 * 45f64.to_radians().sin()).abs() < 0.01
    );
}

#[test]
fn utm_zone_selection_rules() {
    let zone = |lat, lon, rule| UtmZone::containing(lat, lon, rule).unwrap();
    let d = ZoneRule::default();
    let plain = ZoneRule::LongitudeOnly;
    assert_eq!(zone(50.0, 14.4, d).number(), 33);
    assert_eq!(
        zone(0.0, 0.0, d),
        UtmZone::new(31, Hemisphere::North).unwrap()
    );
    assert_eq!(zone(-1e-12, 0.0, d).hemisphere(), Hemisphere::South);
    assert_eq!(zone(10.0, -180.0, d).number(), 1);
    assert_eq!(zone(10.0, 180.0, d).number(), 1); // 180°E = 180°W
    assert_eq!(zone(10.0, 179.999, d).number(), 60);
    assert_eq!(zone(10.0, 360.0 + 14.0, d).number(), 33);
    // Norway.
    assert_eq!(zone(60.0, 4.0, d).number(), 32);
    assert_eq!(zone(60.0, 4.0, plain).number(), 31);
    // Svalbard.
    assert_eq!(zone(78.0, 8.0, d).number(), 31);
    assert_eq!(zone(78.0, 10.0, d).number(), 33);
    assert_eq!(zone(78.0, 10.0, plain).number(), 32);
    assert_eq!(zone(78.0, 25.0, d).number(), 35);
    assert_eq!(zone(78.0, 40.0, d).number(), 37);
    assert_eq!(zone(78.0, 42.0, d).number(), 38);
    // UTM's band.
    assert!(UtmZone::containing(84.000_001, 0.0, d).is_err());
    assert!(UtmZone::containing(-80.000_001, 0.0, d).is_err());
    assert!(UtmZone::containing(f64::NAN, 0.0, d).is_err());
    assert!(UtmZone::containing(0.0, f64::NAN, d).is_err());
    // Zone numbers, names, EPSG codes.
    assert!(UtmZone::new(0, Hemisphere::North).is_err());
    assert!(UtmZone::new(61, Hemisphere::North).is_err());
    let z = UtmZone::new(7, Hemisphere::South).unwrap();
    assert_eq!(
        (z.to_string(), z.epsg(), z.central_meridian_deg()),
        ("7S".to_string(), 32707, -141.0)
    );
    assert_eq!("33N".parse::<UtmZone>().unwrap().epsg(), 32633);
    assert_eq!(
        "60s".parse::<UtmZone>().unwrap(),
        UtmZone::new(60, Hemisphere::South).unwrap()
    );
    for bad in ["", "N", "33", "61N", "0S", "33X", "-1N", "3 3N"] {
        assert!(bad.parse::<UtmZone>().is_err(), "{bad:?}");
    }
}

#[test]
fn utm_rejects_out_of_domain_inputs() {
    let z = UtmZone::new(33, Hemisphere::North).unwrap();
    assert!(z.forward(90.5, 15.0).is_err());
    assert!(z.forward(f64::NAN, 15.0).is_err());
    assert!(z.forward(10.0, 15.0 + 61.0).is_err());
    assert!(z.forward(10.0, 15.0 + 180.0).is_err());
    assert!(z.inverse(f64::INFINITY, 0.0).is_err());
    assert!(z.inverse(500_000.0, 1e9).is_err());
    assert!(z.inverse(1e8, 0.0).is_err());
    assert!(to_utm(85.0, 0.0).is_err());
}

/// Round trip over the whole UTM band in each point's own zone.
#[test]
fn utm_round_trip_is_sub_nanodegree() {
    let mut rng = SplitMix(4);
    for _ in 0..20_000 {
        let (lat, lon) = (rng.uniform(-80.0, 84.0), rng.uniform(-180.0, 180.0));
        let u = to_utm(lat, lon).unwrap();
        let g = u.zone.inverse(u.easting_m, u.northing_m).unwrap();
        assert!((g.lat_deg - lat).abs() < 1e-10, "{lat} {lon} -> {g:?}");
        assert!(
            normalize_longitude_deg(g.lon_deg - lon).abs() < 1e-10,
            "{lat} {lon} -> {g:?}"
        );
        assert!(
            (g.convergence_deg - u.convergence_deg).abs() < 1e-10
                && (g.scale - u.scale).abs() < 1e-12
        );
    }
}

/// Live cross-check against PROJ through pyproj, when `LIDAR_GEOREF_PYTHON`
/// names a Python with pyproj: 3000 seeded random points, each in its own
/// zone, projected by the generator script's `--stdin` mode.
#[test]
fn utm_live_cross_check_with_pyproj() {
    let Some(python) = std::env::var_os("LIDAR_GEOREF_PYTHON") else {
        if std::env::var("LIDAR_GEOREF_REQUIRE_PEERS").is_ok_and(|v| v == "1") {
            panic!(
                "LIDAR_GEOREF_REQUIRE_PEERS=1 but LIDAR_GEOREF_PYTHON (a python with pyproj) is not set"
            );
        }
        eprintln!(
            "skipped: set LIDAR_GEOREF_PYTHON to a python with pyproj to cross-check UTM live"
        );
        return;
    };
    let mut rng = SplitMix(0x5eed_2024);
    let mut points = Vec::new();
    let mut input = String::new();
    for _ in 0..3000 {
        let (lat, lon) = (rng.uniform(-80.0, 84.0), rng.uniform(-180.0, 180.0));
        let zone = UtmZone::containing(lat, lon, ZoneRule::default()).unwrap();
        input.push_str(&format!(
            "{lat:?} {lon:?} {} {}\n",
            zone.number(),
            zone.hemisphere()
        ));
        points.push((lat, lon, zone));
    }
    let mut child = Command::new(&python)
        .arg(GENERATOR)
        .arg("--stdin")
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.to_string_lossy()));
    child
        .stdin
        .take()
        .expect("stdin")
        .write_all(input.as_bytes())
        .expect("write to python");
    let out = child.wait_with_output().expect("python output");
    assert!(out.status.success(), "pyproj helper failed: {}", out.status);
    let text = String::from_utf8(out.stdout).expect("utf-8");
    let lines: Vec<&str> = text.lines().collect();
    assert_eq!(lines.len(), points.len());
    let mut worst = 0.0_f64;
    for ((lat, lon, zone), line) in points.iter().zip(lines) {
        let v: Vec<f64> = line
            .split_whitespace()
            .map(|s| s.parse().expect("number"))
            .collect();
        let u = zone.forward(*lat, *lon).unwrap();
        let d = (u.easting_m - v[0]).abs().max((u.northing_m - v[1]).abs());
        assert!(
            d < 1e-3,
            "({lat}, {lon}) in {zone}: ({}, {}) vs PROJ ({}, {})",
            u.easting_m,
            u.northing_m,
            v[0],
            v[1]
        );
        assert!(
            (u.convergence_deg - v[2]).abs() < 1e-7 && (u.scale - v[3]).abs() < 1e-9,
            "({lat}, {lon}): {u:?} vs {v:?}"
        );
        let g = zone.inverse(v[0], v[1]).unwrap();
        assert!(
            (g.lat_deg - lat).abs() < 1e-9 && normalize_longitude_deg(g.lon_deg - lon).abs() < 1e-9
        );
        worst = worst.max(d);
    }
    eprintln!(
        "live pyproj cross-check: {} points, worst {worst:e} m",
        points.len()
    );
}
