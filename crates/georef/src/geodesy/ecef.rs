//! Geodetic ↔ Earth-centred, Earth-fixed (ECEF) coordinates on WGS84.
//!
//! ECEF: origin at the Earth's centre of mass, x through (0°, 0°), y through
//! (0°, 90°E), z through the north pole; metres.

use nalgebra::Vector3;

use super::{Geodetic, WGS84_A, WGS84_B, WGS84_E2};

/// Second eccentricity squared e'² = e² / (1 − e²).
const EP2: f64 = WGS84_E2 / (1.0 - WGS84_E2);

/// ECEF coordinates (metres) of a geodetic position (closed form).
///
/// ```
/// use georef::geodesy::{geodetic_to_ecef, Geodetic};
/// let p = geodetic_to_ecef(&Geodetic::new(0.0, 0.0, 0.0));
/// assert!((p.x - 6_378_137.0).abs() < 1e-9 && p.y.abs() < 1e-9 && p.z.abs() < 1e-9);
/// ```
pub fn geodetic_to_ecef(g: &Geodetic) -> Vector3<f64> {
    let (sin_lat, cos_lat) = g.lat_deg.to_radians().sin_cos();
    let (sin_lon, cos_lon) = g.lon_deg.to_radians().sin_cos();
    // Prime-vertical radius of curvature N(φ).
    let n = WGS84_A / (1.0 - WGS84_E2 * sin_lat * sin_lat).sqrt();
    Vector3::new(
        (n + g.height_m) * cos_lat * cos_lon,
        (n + g.height_m) * cos_lat * sin_lon,
        (n * (1.0 - WGS84_E2) + g.height_m) * sin_lat,
    )
}

/// Geodetic position of an ECEF point (metres).
///
/// Bowring's iteration on the parametric latitude, started from Bowring's
/// 1976 closed-form estimate; it converges to below 1e-12 rad in two or three
/// steps for any point farther than ~50 km from the Earth's centre (heights
/// from −6300 km up to beyond the Moon). The height uses the formula
/// h = p·cos φ + z·sin φ − a·√(1 − e² sin² φ), which stays accurate at the
/// poles and on the equator. Longitude is in (−180°, 180°]; at the poles it
/// is 0 (or whatever atan2 gives for the given x, y).
pub fn ecef_to_geodetic(ecef: &Vector3<f64>) -> Geodetic {
    let (x, y, z) = (ecef.x, ecef.y, ecef.z);
    let p = x.hypot(y);
    let lon = y.atan2(x);
    if p == 0.0 {
        // On the polar axis.
        let lat = if z >= 0.0 { 90.0 } else { -90.0 };
        return Geodetic::new(lat, lon.to_degrees(), z.abs() - WGS84_B);
    }
    // Parametric (reduced) latitude β, start value.
    let mut beta = (WGS84_A * z).atan2(WGS84_B * p);
    let mut lat = 0.0_f64;
    for _ in 0..8 {
        let (sb, cb) = beta.sin_cos();
        let new_lat =
            (z + EP2 * WGS84_B * sb * sb * sb).atan2(p - WGS84_E2 * WGS84_A * cb * cb * cb);
        let (sl, cl) = new_lat.sin_cos();
        let new_beta = ((1.0 - super::WGS84_F) * sl).atan2(cl);
        let converged = (new_lat - lat).abs() < 1e-14;
        lat = new_lat;
        beta = new_beta;
        if converged {
            break;
        }
    }
    let (sl, cl) = lat.sin_cos();
    let h = p * cl + z * sl - WGS84_A * (1.0 - WGS84_E2 * sl * sl).sqrt();
    Geodetic::new(lat.to_degrees(), lon.to_degrees(), h)
}
