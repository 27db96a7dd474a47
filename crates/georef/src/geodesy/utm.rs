//! Universal Transverse Mercator on WGS84 by the Krüger series to sixth
//! order in the third flattening n, with the coefficients of
//! C. F. F. Karney, "Transverse Mercator with an accuracy of a few
//! nanometers", J. Geodesy 85 (2011) 475–485, eqs. (35) and (36).
//!
//! Scale on the central meridian k0 = 0.9996, false easting 500 km, false
//! northing 0 in the north and 10 000 km in the south. Accurate to a few
//! nanometres within 3900 km of the central meridian; checked against PROJ
//! to < 1 mm over every zone.

use std::fmt;
use std::str::FromStr;

use super::{WGS84_E2, WGS84_F, check_finite, check_latitude, normalize_longitude_deg};
use crate::error::{Error, Result};

/// UTM scale factor on the central meridian.
pub const UTM_K0: f64 = 0.9996;
/// UTM false easting (metres).
pub const UTM_FALSE_EASTING_M: f64 = 500_000.0;
/// UTM false northing in the southern hemisphere (metres).
pub const UTM_FALSE_NORTHING_SOUTH_M: f64 = 10_000_000.0;
/// Largest |longitude − central meridian| accepted by the projection (°).
pub const MAX_CENTRAL_MERIDIAN_OFFSET_DEG: f64 = 60.0;

/// Third flattening n = f / (2 − f).
const N: f64 = WGS84_F / (2.0 - WGS84_F);
const N2: f64 = N * N;
const N3: f64 = N2 * N;
const N4: f64 = N3 * N;
const N5: f64 = N4 * N;
const N6: f64 = N5 * N;

/// Rectifying radius A = a/(1+n)·(1 + n²/4 + n⁴/64 + n⁶/256), metres.
const RECTIFYING_RADIUS_M: f64 =
    super::WGS84_A / (1.0 + N) * (1.0 + N2 / 4.0 + N4 / 64.0 + N6 / 256.0);

/// Karney (2011) eq. (35): geographic → TM (α).
const ALPHA: [f64; 6] = [
    N / 2.0 - 2.0 * N2 / 3.0 + 5.0 * N3 / 16.0 + 41.0 * N4 / 180.0 - 127.0 * N5 / 288.0
        + 7891.0 * N6 / 37800.0,
    13.0 * N2 / 48.0 - 3.0 * N3 / 5.0 + 557.0 * N4 / 1440.0 + 281.0 * N5 / 630.0
        - 1_983_433.0 * N6 / 1_935_360.0,
    61.0 * N3 / 240.0 - 103.0 * N4 / 140.0 + 15061.0 * N5 / 26880.0 + 167_603.0 * N6 / 181_440.0,
    49561.0 * N4 / 161_280.0 - 179.0 * N5 / 168.0 + 6_601_661.0 * N6 / 7_257_600.0,
    34729.0 * N5 / 80640.0 - 3_418_889.0 * N6 / 1_995_840.0,
    212_378_941.0 * N6 / 319_334_400.0,
];

/// Karney (2011) eq. (36): TM → geographic (β).
const BETA: [f64; 6] = [
    N / 2.0 - 2.0 * N2 / 3.0 + 37.0 * N3 / 96.0 - N4 / 360.0 - 81.0 * N5 / 512.0
        + 96199.0 * N6 / 604_800.0,
    N2 / 48.0 + N3 / 15.0 - 437.0 * N4 / 1440.0 + 46.0 * N5 / 105.0
        - 1_118_711.0 * N6 / 3_870_720.0,
    17.0 * N3 / 480.0 - 37.0 * N4 / 840.0 - 209.0 * N5 / 4480.0 + 5569.0 * N6 / 90720.0,
    4397.0 * N4 / 161_280.0 - 11.0 * N5 / 504.0 - 830_251.0 * N6 / 7_257_600.0,
    4583.0 * N5 / 161_280.0 - 108_847.0 * N6 / 3_991_680.0,
    20_648_693.0 * N6 / 638_668_800.0,
];

/// North or south of the equator. The equator itself belongs to the north.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Hemisphere {
    /// Latitude ≥ 0: false northing 0 (EPSG:326zz).
    North,
    /// Latitude < 0: false northing 10 000 km (EPSG:327zz).
    South,
}

impl fmt::Display for Hemisphere {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Hemisphere::North => "N",
            Hemisphere::South => "S",
        })
    }
}

/// How [`UtmZone::containing`] picks the zone number.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum ZoneRule {
    /// Six-degree zones from longitude, with the official exceptions: zone
    /// 32V widened over south-west Norway (56–64°N, 3–12°E) and zones 31X,
    /// 33X, 35X, 37X over Svalbard (72–84°N, 0–42°E).
    #[default]
    WithNorwaySvalbardExceptions,
    /// Six-degree zones from longitude only.
    LongitudeOnly,
}

/// A UTM zone: number 1..=60 (6° wide, zone 1 from 180°W to 174°W) and
/// hemisphere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct UtmZone {
    number: u8,
    hemisphere: Hemisphere,
}

/// A point projected to UTM, with the grid's local properties there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtmCoord {
    /// The zone the coordinates belong to.
    pub zone: UtmZone,
    /// Easting, metres (500 000 on the central meridian).
    pub easting_m: f64,
    /// Northing, metres (0 on the equator in the north; 10 000 000 on the
    /// equator in the south).
    pub northing_m: f64,
    /// Meridian convergence γ, degrees: the bearing of grid north measured
    /// clockwise from true north (positive east of the central meridian in
    /// the north). A grid bearing is the true bearing minus γ.
    pub convergence_deg: f64,
    /// Point scale factor k: grid distance / ellipsoid distance (0.9996 on
    /// the central meridian).
    pub scale: f64,
}

/// A UTM coordinate taken back to latitude and longitude, with the grid's
/// local properties there.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct UtmGeographic {
    /// Geodetic latitude, degrees.
    pub lat_deg: f64,
    /// Longitude, degrees, in [−180, 180).
    pub lon_deg: f64,
    /// Meridian convergence γ, degrees (as in [`UtmCoord::convergence_deg`]).
    pub convergence_deg: f64,
    /// Point scale factor k.
    pub scale: f64,
}

/// Projects a position to UTM in the zone that contains it (with the
/// Norway and Svalbard exceptions).
///
/// Fails outside UTM's latitude band, 80°S to 84°N.
///
/// ```
/// use georef::geodesy::{to_utm, Hemisphere};
/// let u = to_utm(50.0755, 14.4378).unwrap(); // Prague
/// assert_eq!((u.zone.number(), u.zone.hemisphere()), (33, Hemisphere::North));
/// assert_eq!(u.zone.epsg(), 32633);
/// assert!((u.easting_m - 459_772.016).abs() < 1e-3 && (u.northing_m - 5_547_176.551).abs() < 1e-3);
/// ```
pub fn to_utm(lat_deg: f64, lon_deg: f64) -> Result<UtmCoord> {
    UtmZone::containing(lat_deg, lon_deg, ZoneRule::default())?.forward(lat_deg, lon_deg)
}

impl UtmZone {
    /// The zone with this number (1..=60) and hemisphere.
    pub fn new(number: u8, hemisphere: Hemisphere) -> Result<Self> {
        if (1..=60).contains(&number) {
            Ok(UtmZone { number, hemisphere })
        } else {
            Err(Error::OutOfRange {
                quantity: "utm_zone",
                value: f64::from(number),
                valid: "1..=60",
            })
        }
    }

    /// The zone containing a position, for 80°S ≤ latitude ≤ 84°N.
    /// Points on a zone boundary belong to the zone to their east; the
    /// equator belongs to the north.
    pub fn containing(lat_deg: f64, lon_deg: f64, rule: ZoneRule) -> Result<Self> {
        check_finite("longitude_deg", lon_deg)?;
        if !(-80.0..=84.0).contains(&lat_deg) {
            return Err(Error::OutOfRange {
                quantity: "latitude_deg",
                value: lat_deg,
                valid: "UTM's band [-80, 84] (use an explicit zone beyond)",
            });
        }
        let lon = normalize_longitude_deg(lon_deg);
        // lon in [-180, 180): floor((lon + 180) / 6) is 0..=59.
        let mut number = (((lon + 180.0) / 6.0).floor() as i64).clamp(0, 59) as u8 + 1;
        if rule == ZoneRule::WithNorwaySvalbardExceptions {
            if (56.0..64.0).contains(&lat_deg) && (3.0..12.0).contains(&lon) {
                number = 32;
            } else if (72.0..=84.0).contains(&lat_deg) && (0.0..42.0).contains(&lon) {
                number = if lon < 9.0 {
                    31
                } else if lon < 21.0 {
                    33
                } else if lon < 33.0 {
                    35
                } else {
                    37
                };
            }
        }
        let hemisphere = if lat_deg >= 0.0 {
            Hemisphere::North
        } else {
            Hemisphere::South
        };
        UtmZone::new(number, hemisphere)
    }

    /// Zone number, 1..=60.
    pub fn number(self) -> u8 {
        self.number
    }

    /// Hemisphere (selects the false northing).
    pub fn hemisphere(self) -> Hemisphere {
        self.hemisphere
    }

    /// Longitude of the zone's central meridian, degrees (−177 for zone 1).
    pub fn central_meridian_deg(self) -> f64 {
        6.0 * f64::from(self.number) - 183.0
    }

    /// False northing, metres: 0 in the north, 10 000 000 in the south.
    pub fn false_northing_m(self) -> f64 {
        match self.hemisphere {
            Hemisphere::North => 0.0,
            Hemisphere::South => UTM_FALSE_NORTHING_SOUTH_M,
        }
    }

    /// The EPSG code of "WGS 84 / UTM zone …": 326zz north, 327zz south.
    pub fn epsg(self) -> u32 {
        let base = match self.hemisphere {
            Hemisphere::North => 32600,
            Hemisphere::South => 32700,
        };
        base + u32::from(self.number)
    }

    /// Projects latitude/longitude (degrees) to this zone's easting and
    /// northing (metres), with the meridian convergence and scale there.
    ///
    /// Any latitude in [−90, 90] is accepted (the zone's hemisphere only
    /// selects the false northing); the longitude must be within
    /// [`MAX_CENTRAL_MERIDIAN_OFFSET_DEG`] of the central meridian.
    pub fn forward(self, lat_deg: f64, lon_deg: f64) -> Result<UtmCoord> {
        check_latitude(lat_deg)?;
        check_finite("longitude_deg", lon_deg)?;
        let dlon = normalize_longitude_deg(lon_deg - self.central_meridian_deg());
        if dlon.abs() > MAX_CENTRAL_MERIDIAN_OFFSET_DEG {
            return Err(Error::OutOfRange {
                quantity: "longitude_deg - central_meridian_deg",
                value: dlon,
                valid: "[-60, 60]",
            });
        }
        let e = WGS84_E2.sqrt();
        let phi = lat_deg.to_radians();
        let lam = dlon.to_radians();
        let (sin_lam, cos_lam) = lam.sin_cos();
        let sin_phi = phi.sin();
        let tau = phi.tan();
        // Conformal latitude: τ' = τ√(1+σ²) − σ√(1+τ²), σ = sinh(e·atanh(e·sin φ)).
        let sigma = (e * (e * sin_phi).atanh()).sinh();
        let taup = tau * sigma.hypot(1.0) - sigma * tau.hypot(1.0);
        // Gauss–Schreiber transverse Mercator (ξ', η').
        let xip = taup.atan2(cos_lam);
        let etap = (sin_lam / taup.hypot(cos_lam)).asinh();
        let gamma_p = (sin_lam * taup).atan2(cos_lam * taup.hypot(1.0));
        let k_p =
            (1.0 - WGS84_E2 * sin_phi * sin_phi).sqrt() * tau.hypot(1.0) / taup.hypot(cos_lam);
        // Krüger series.
        let (mut xi, mut eta) = (xip, etap);
        let (mut p, mut q) = (1.0, 0.0);
        for (j, alpha) in ALPHA.iter().enumerate() {
            let m = 2.0 * (j as f64 + 1.0);
            let (s, c) = (m * xip).sin_cos();
            let (sh, ch) = ((m * etap).sinh(), (m * etap).cosh());
            xi += alpha * s * ch;
            eta += alpha * c * sh;
            p += m * alpha * c * ch;
            q += m * alpha * s * sh;
        }
        let scale_a = UTM_K0 * RECTIFYING_RADIUS_M;
        let coord = UtmCoord {
            zone: self,
            easting_m: UTM_FALSE_EASTING_M + scale_a * eta,
            northing_m: self.false_northing_m() + scale_a * xi,
            convergence_deg: (gamma_p + q.atan2(p)).to_degrees(),
            scale: UTM_K0 * RECTIFYING_RADIUS_M / super::WGS84_A * p.hypot(q) * k_p,
        };
        check_finite("utm easting_m", coord.easting_m)?;
        check_finite("utm northing_m", coord.northing_m)?;
        Ok(coord)
    }

    /// Takes this zone's easting and northing (metres) back to latitude and
    /// longitude (degrees), with the meridian convergence and scale there.
    pub fn inverse(self, easting_m: f64, northing_m: f64) -> Result<UtmGeographic> {
        check_finite("easting_m", easting_m)?;
        check_finite("northing_m", northing_m)?;
        let scale_a = UTM_K0 * RECTIFYING_RADIUS_M;
        let xi = (northing_m - self.false_northing_m()) / scale_a;
        let eta = (easting_m - UTM_FALSE_EASTING_M) / scale_a;
        // Beyond this the series is meaningless (and cosh overflows).
        if eta.abs() > 1.5 || xi.abs() > 1.7 {
            return Err(Error::OutOfRange {
                quantity: "utm easting_m/northing_m",
                value: if eta.abs() > 1.5 {
                    easting_m
                } else {
                    northing_m
                },
                valid: "the projection's domain",
            });
        }
        let (mut xip, mut etap) = (xi, eta);
        let (mut p, mut q) = (1.0, 0.0);
        for (j, beta) in BETA.iter().enumerate() {
            let m = 2.0 * (j as f64 + 1.0);
            let (s, c) = (m * xi).sin_cos();
            let (sh, ch) = ((m * eta).sinh(), (m * eta).cosh());
            xip -= beta * s * ch;
            etap -= beta * c * sh;
            p -= m * beta * c * ch;
            q += m * beta * s * sh;
        }
        let (sin_xip, cos_xip) = xip.sin_cos();
        let sinh_etap = etap.sinh();
        let r = sinh_etap.hypot(cos_xip);
        let taup = sin_xip / r;
        let lam = sinh_etap.atan2(cos_xip);
        let tau = tau_from_taup(taup);
        let phi = tau.atan();
        let sin_phi = phi.sin();
        let gamma_p = (sin_xip * etap.tanh()).atan2(cos_xip);
        let k_p = (1.0 - WGS84_E2 * sin_phi * sin_phi).sqrt() * tau.hypot(1.0) * r;
        let geo = UtmGeographic {
            lat_deg: phi.to_degrees(),
            lon_deg: normalize_longitude_deg(lam.to_degrees() + self.central_meridian_deg()),
            convergence_deg: (gamma_p + q.atan2(p)).to_degrees(),
            scale: UTM_K0 * RECTIFYING_RADIUS_M / super::WGS84_A * k_p / p.hypot(q),
        };
        check_finite("latitude_deg", geo.lat_deg)?;
        Ok(geo)
    }
}

/// Solves τ'(τ) = `taup` for τ = tan φ by Newton's method (Karney 2011,
/// eqs. 19–21).
fn tau_from_taup(taup: f64) -> f64 {
    let e = WGS84_E2.sqrt();
    let e2m = 1.0 - WGS84_E2;
    let tol = f64::EPSILON.sqrt() * 0.1;
    let mut tau = taup / e2m;
    for _ in 0..8 {
        let sigma = (e * (e * tau / tau.hypot(1.0)).atanh()).sinh();
        let taupa = tau * sigma.hypot(1.0) - sigma * tau.hypot(1.0);
        let dtau =
            (taup - taupa) * (1.0 + e2m * tau * tau) / (e2m * tau.hypot(1.0) * taupa.hypot(1.0));
        tau += dtau;
        // Also stops on NaN (no progress possible).
        if dtau.abs() < tol * tau.abs().max(1.0) || dtau.is_nan() {
            break;
        }
    }
    tau
}

impl fmt::Display for UtmZone {
    /// `33N`, `7S`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}{}", self.number, self.hemisphere)
    }
}

impl FromStr for UtmZone {
    type Err = Error;

    /// Parses `33N`, `33n`, `7S` (zone number then hemisphere letter).
    fn from_str(s: &str) -> Result<Self> {
        let s = s.trim();
        let bad = || Error::OutOfRange {
            quantity: "utm_zone",
            value: f64::NAN,
            valid: "a zone such as `33N` or `7S`",
        };
        let (digits, letter) = s.split_at(s.len().saturating_sub(1));
        let hemisphere = match letter {
            "N" | "n" => Hemisphere::North,
            "S" | "s" => Hemisphere::South,
            _ => return Err(bad()),
        };
        let number: u8 = digits.parse().map_err(|_| bad())?;
        UtmZone::new(number, hemisphere)
    }
}
