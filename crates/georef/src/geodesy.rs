//! Geodesy on the WGS84 ellipsoid, all in `f64`:
//!
//! - [`Geodetic`] latitude/longitude (degrees) and ellipsoidal height (m)
//!   ↔ ECEF (m), in [`ecef`];
//! - ECEF ↔ a local East-North-Up tangent plane at an origin
//!   ([`LocalTangentPlane`]), in [`enu`];
//! - UTM by the Krüger series to sixth order in n (Karney 2011), with
//!   meridian convergence and point scale factor ([`UtmZone`], [`to_utm`]),
//!   in [`utm`].

pub mod ecef;
pub mod enu;
pub mod utm;

pub use ecef::{ecef_to_geodetic, geodetic_to_ecef};
pub use enu::LocalTangentPlane;
pub use utm::{Hemisphere, UtmCoord, UtmGeographic, UtmZone, ZoneRule, to_utm};

use crate::error::{Error, Result};

/// WGS84 semi-major axis a (metres).
pub const WGS84_A: f64 = 6_378_137.0;
/// WGS84 inverse flattening 1/f.
pub const WGS84_INV_F: f64 = 298.257_223_563;
/// WGS84 flattening f.
pub const WGS84_F: f64 = 1.0 / WGS84_INV_F;
/// WGS84 semi-minor axis b = a(1 − f) (metres).
pub const WGS84_B: f64 = WGS84_A * (1.0 - WGS84_F);
/// WGS84 first eccentricity squared e² = f(2 − f).
pub const WGS84_E2: f64 = WGS84_F * (2.0 - WGS84_F);

/// A position on or near the WGS84 ellipsoid: geodetic latitude and
/// longitude in degrees (north and east positive) and height above the
/// ellipsoid in metres (not above the geoid).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Geodetic {
    /// Geodetic latitude, degrees, north positive, in [−90, 90].
    pub lat_deg: f64,
    /// Longitude, degrees, east positive (any value; usually (−180, 180]).
    pub lon_deg: f64,
    /// Ellipsoidal height, metres.
    pub height_m: f64,
}

impl Geodetic {
    /// A position from latitude (°), longitude (°) and ellipsoidal height (m).
    pub const fn new(lat_deg: f64, lon_deg: f64, height_m: f64) -> Self {
        Geodetic {
            lat_deg,
            lon_deg,
            height_m,
        }
    }

    /// A position from `[lat_deg, lon_deg, height_m]`, the order of the rig
    /// file's `*_llh` keys.
    pub const fn from_llh(llh: [f64; 3]) -> Self {
        Geodetic::new(llh[0], llh[1], llh[2])
    }

    /// `[lat_deg, lon_deg, height_m]`.
    pub const fn to_llh(self) -> [f64; 3] {
        [self.lat_deg, self.lon_deg, self.height_m]
    }

    /// Checks that the latitude is within ±90°, and that all three values
    /// are finite.
    pub fn validate(&self) -> Result<()> {
        check_latitude(self.lat_deg)?;
        check_finite("longitude_deg", self.lon_deg)?;
        check_finite("height_m", self.height_m)
    }

    /// Earth-centred, Earth-fixed coordinates (metres) of this position.
    pub fn to_ecef(&self) -> nalgebra::Vector3<f64> {
        geodetic_to_ecef(self)
    }

    /// The geodetic position of an ECEF point (metres).
    pub fn from_ecef(ecef: &nalgebra::Vector3<f64>) -> Self {
        ecef_to_geodetic(ecef)
    }
}

/// Longitude normalised to [−180°, 180°).
pub fn normalize_longitude_deg(lon_deg: f64) -> f64 {
    let x = (lon_deg + 180.0).rem_euclid(360.0) - 180.0;
    // rem_euclid can return exactly 360.0 for tiny negative inputs.
    if x >= 180.0 { x - 360.0 } else { x }
}

pub(crate) fn check_latitude(lat_deg: f64) -> Result<()> {
    if (-90.0..=90.0).contains(&lat_deg) {
        Ok(())
    } else {
        Err(Error::OutOfRange {
            quantity: "latitude_deg",
            value: lat_deg,
            valid: "[-90, 90]",
        })
    }
}

pub(crate) fn check_finite(quantity: &'static str, value: f64) -> Result<()> {
    if value.is_finite() {
        Ok(())
    } else {
        Err(Error::OutOfRange {
            quantity,
            value,
            valid: "the finite numbers",
        })
    }
}
