//! Local East-North-Up tangent plane at an origin on WGS84.

use nalgebra::{Matrix3, Rotation3, Vector3};

use super::{Geodetic, ecef_to_geodetic, geodetic_to_ecef};

/// A local tangent plane: x east, y north, z up along the ellipsoid normal
/// at [`origin`](Self::origin), metres, with the ECEF↔ENU rotation
/// precomputed once.
///
/// ```
/// use georef::geodesy::{Geodetic, LocalTangentPlane};
/// let origin = Geodetic::new(50.0755, 14.4378, 250.0);
/// let ltp = LocalTangentPlane::new(origin);
/// // A point 100 m up the ellipsoid normal is (0, 0, 100) in ENU.
/// let up = ltp.geodetic_to_enu(&Geodetic::new(50.0755, 14.4378, 350.0));
/// assert!((up - nalgebra::Vector3::new(0.0, 0.0, 100.0)).norm() < 1e-6);
/// // And back.
/// let g = ltp.enu_to_geodetic(&up);
/// assert!((g.height_m - 350.0).abs() < 1e-6);
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LocalTangentPlane {
    origin: Geodetic,
    origin_ecef: Vector3<f64>,
    /// Rotation taking ECEF vectors to ENU vectors.
    ecef_to_enu: Rotation3<f64>,
}

impl LocalTangentPlane {
    /// The tangent plane at `origin` (degrees, ellipsoidal metres).
    pub fn new(origin: Geodetic) -> Self {
        let (sp, cp) = origin.lat_deg.to_radians().sin_cos();
        let (sl, cl) = origin.lon_deg.to_radians().sin_cos();
        // Rows: the east, north and up unit vectors in ECEF.
        #[rustfmt::skip]
        let m = Matrix3::new(
            -sl,       cl,       0.0,
            -sp * cl, -sp * sl,  cp,
             cp * cl,  cp * sl,  sp,
        );
        LocalTangentPlane {
            origin,
            origin_ecef: geodetic_to_ecef(&origin),
            ecef_to_enu: Rotation3::from_matrix_unchecked(m),
        }
    }

    /// The origin (degrees, ellipsoidal metres).
    pub fn origin(&self) -> Geodetic {
        self.origin
    }

    /// The origin in ECEF (metres).
    pub fn origin_ecef(&self) -> Vector3<f64> {
        self.origin_ecef
    }

    /// The rotation taking ECEF vectors to ENU vectors (rows: east, north
    /// and up unit vectors in ECEF).
    pub fn ecef_to_enu_rotation(&self) -> Rotation3<f64> {
        self.ecef_to_enu
    }

    /// The rotation taking ENU vectors to ECEF vectors (columns: east, north
    /// and up unit vectors in ECEF); also the orientation of the ENU frame
    /// in ECEF.
    pub fn enu_to_ecef_rotation(&self) -> Rotation3<f64> {
        self.ecef_to_enu.inverse()
    }

    /// ENU coordinates (metres) of an ECEF point (metres).
    pub fn ecef_to_enu(&self, ecef: &Vector3<f64>) -> Vector3<f64> {
        self.ecef_to_enu * (ecef - self.origin_ecef)
    }

    /// ECEF coordinates (metres) of an ENU point (metres).
    pub fn enu_to_ecef(&self, enu: &Vector3<f64>) -> Vector3<f64> {
        self.ecef_to_enu.inverse_transform_vector(enu) + self.origin_ecef
    }

    /// ENU coordinates (metres) of a geodetic position.
    pub fn geodetic_to_enu(&self, g: &Geodetic) -> Vector3<f64> {
        self.ecef_to_enu(&geodetic_to_ecef(g))
    }

    /// Geodetic position of an ENU point (metres).
    pub fn enu_to_geodetic(&self, enu: &Vector3<f64>) -> Geodetic {
        ecef_to_geodetic(&self.enu_to_ecef(enu))
    }

    /// A free vector (velocity, baseline, direction) from ECEF to ENU axes.
    pub fn ecef_vector_to_enu(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.ecef_to_enu * v
    }

    /// A free vector (velocity, baseline, direction) from ENU to ECEF axes.
    pub fn enu_vector_to_ecef(&self, v: &Vector3<f64>) -> Vector3<f64> {
        self.ecef_to_enu.inverse_transform_vector(v)
    }
}
