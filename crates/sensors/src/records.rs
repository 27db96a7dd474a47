//! Normalised records: what the georeferencing stage needs from any IMU or
//! GNSS, whatever its protocol.
//!
//! Orientation is always a unit quaternion of the vehicle body (FLU: x
//! forward, y left, z up) in ENU (x east, y north, z up). Device Euler angles
//! (NED/FRD, 3-2-1) are converted once, by [`attitude_from_ned_frd_euler`], at
//! the parser boundary; no Euler angles travel further.

use nalgebra::{UnitQuaternion, Vector3};

/// Which clock a [`Timestamp`] counts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum TimeBase {
    /// GPS time, seconds since 1980-01-06T00:00:00 UTC (no leap seconds).
    Gps,
    /// UTC, seconds since the UNIX epoch.
    Utc,
    /// The device's own free-running clock (e.g. MIP internal ticks), seconds.
    Device,
}

/// When a measurement was valid, in the scale of its [`TimeBase`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Timestamp {
    /// Seconds in `base`.
    pub seconds: f64,
    /// The clock counted.
    pub base: TimeBase,
}

impl Timestamp {
    /// A GPS time in seconds since the GPS epoch.
    pub fn gps(seconds: f64) -> Self {
        Timestamp {
            seconds,
            base: TimeBase::Gps,
        }
    }
}

/// One attitude measurement of the vehicle.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeSample {
    /// Time of validity of the attitude.
    pub time: Timestamp,
    /// Host receive time of the message, ns since the UNIX epoch, when known.
    pub host_receive_ns: Option<i64>,
    /// Orientation of the vehicle FLU body in ENU (rotates body vectors to ENU).
    pub orientation: UnitQuaternion<f64>,
    /// The device marked the attitude valid.
    pub valid: bool,
    /// Angular rate of the body about its FLU axes, rad/s, when reported.
    pub angular_rate_flu_rad_s: Option<Vector3<f64>>,
}

/// Quality of a GNSS position fix, worst to best.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
#[non_exhaustive]
pub enum FixQuality {
    /// No fix (invalid position).
    None,
    /// Dead reckoning (inertial only).
    DeadReckoning,
    /// Single-point positioning (standalone).
    Spp,
    /// SBAS-augmented.
    Sbas,
    /// Differential GNSS (code).
    Dgnss,
    /// RTK with float ambiguities.
    RtkFloat,
    /// RTK with fixed ambiguities.
    RtkFixed,
}

impl FixQuality {
    /// Short lower-case name (`rtk-fixed`, `spp`, ...), as in the rig file.
    pub fn name(self) -> &'static str {
        match self {
            FixQuality::None => "none",
            FixQuality::DeadReckoning => "dead-reckoning",
            FixQuality::Spp => "spp",
            FixQuality::Sbas => "sbas",
            FixQuality::Dgnss => "dgnss",
            FixQuality::RtkFloat => "rtk-float",
            FixQuality::RtkFixed => "rtk-fixed",
        }
    }
}

/// Where a fix puts the antenna.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum FixPosition {
    /// WGS84 geodetic coordinates.
    Geodetic {
        /// Latitude, degrees north.
        lat_deg: f64,
        /// Longitude, degrees east.
        lon_deg: f64,
        /// Height above the WGS84 ellipsoid, metres.
        height_m: f64,
    },
    /// Baseline from a base station, metres north, east, down.
    BaselineNed {
        /// Metres north of the base.
        north_m: f64,
        /// Metres east of the base.
        east_m: f64,
        /// Metres below the base.
        down_m: f64,
    },
}

/// One GNSS position measurement of the antenna phase centre.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PositionFix {
    /// Time of validity of the fix.
    pub time: Timestamp,
    /// Host receive time of the message, ns since the UNIX epoch, when known.
    pub host_receive_ns: Option<i64>,
    /// The position.
    pub position: FixPosition,
    /// Fix quality.
    pub quality: FixQuality,
    /// Horizontal standard deviation, metres, when reported.
    pub sigma_horizontal_m: Option<f64>,
    /// Vertical standard deviation, metres, when reported.
    pub sigma_vertical_m: Option<f64>,
    /// Satellites used, when reported.
    pub satellites: Option<u8>,
    /// Velocity north, east, down in m/s, when reported.
    pub velocity_ned_m_s: Option<Vector3<f64>>,
}

/// Converts device Euler angles to the vehicle attitude of the pipeline.
///
/// `roll`, `pitch`, `yaw` (radians) are the 3-2-1 (yaw, then pitch, then
/// roll) Euler angles of an FRD body (x forward, y right, z down) in NED, as
/// MIP, NovAtel and SBET report them. The result is the orientation of the
/// same body as FLU in ENU, so that `q * v_flu = v_enu`.
///
/// With `R_nb = Rz(yaw)·Ry(pitch)·Rx(roll)` (FRD → NED), and `M` the
/// axis swap NED ↔ ENU (`diag(1,-1,-1)` for FRD ↔ FLU and the swap of x/y with
/// z negated for NED → ENU), `R_enu_flu = M_ned→enu · R_nb · M_flu→frd`.
///
/// ```
/// use sensors::records::attitude_from_ned_frd_euler;
/// use nalgebra::Vector3;
/// // Heading 90° (facing east): the body's forward axis points east.
/// let q = attitude_from_ned_frd_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2);
/// let fwd = q * Vector3::x();
/// assert!((fwd - Vector3::x()).norm() < 1e-12);
/// ```
pub fn attitude_from_ned_frd_euler(roll: f64, pitch: f64, yaw: f64) -> UnitQuaternion<f64> {
    use nalgebra::{Matrix3, Rotation3};
    let r_ned_frd = Rotation3::from_euler_angles(roll, pitch, yaw);
    // ENU from NED: x_e = y_n, y_e = x_n, z_e = -z_n.
    let ned_to_enu = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    // FRD from FLU: x = x, y = -y, z = -z.
    let flu_to_frd = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    let m = ned_to_enu * r_ned_frd.matrix() * flu_to_frd;
    UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m))
}

/// The inverse of [`attitude_from_ned_frd_euler`]: 3-2-1 roll, pitch, yaw
/// (radians, FRD in NED) of a vehicle FLU-in-ENU orientation. Used by encoders.
pub fn ned_frd_euler_from_attitude(q: &UnitQuaternion<f64>) -> (f64, f64, f64) {
    use nalgebra::{Matrix3, Rotation3};
    let ned_to_enu = Matrix3::new(0.0, 1.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, -1.0);
    let flu_to_frd = Matrix3::new(1.0, 0.0, 0.0, 0.0, -1.0, 0.0, 0.0, 0.0, -1.0);
    // Both swaps are their own inverses.
    let m = ned_to_enu * q.to_rotation_matrix().matrix() * flu_to_frd;
    Rotation3::from_matrix_unchecked(m).euler_angles()
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::{FRAC_PI_2, FRAC_PI_4, PI};

    fn close(a: Vector3<f64>, b: Vector3<f64>) {
        assert!((a - b).norm() < 1e-12, "{a:?} != {b:?}");
    }

    #[test]
    fn level_north_facing_vehicle() {
        let q = attitude_from_ned_frd_euler(0.0, 0.0, 0.0);
        close(q * Vector3::x(), Vector3::y()); // forward = north
        close(q * Vector3::y(), -Vector3::x()); // left = west
        close(q * Vector3::z(), Vector3::z()); // up = up
    }

    #[test]
    fn yaw_90_faces_east() {
        let q = attitude_from_ned_frd_euler(0.0, 0.0, FRAC_PI_2);
        close(q * Vector3::x(), Vector3::x());
        close(q * Vector3::y(), Vector3::y()); // left = north
    }

    #[test]
    fn pitch_up_raises_the_nose() {
        // Positive pitch in NED/FRD is nose up.
        let q = attitude_from_ned_frd_euler(0.0, FRAC_PI_4, 0.0);
        let s = FRAC_PI_4.sin();
        close(q * Vector3::x(), Vector3::new(0.0, s, s));
    }

    #[test]
    fn roll_right_lowers_the_right_side() {
        // Positive roll in FRD is right wing down: the left axis tilts up.
        let q = attitude_from_ned_frd_euler(FRAC_PI_4, 0.0, 0.0);
        let s = FRAC_PI_4.sin();
        close(q * Vector3::y(), Vector3::new(-s, 0.0, s));
    }

    #[test]
    fn roll_pi_turns_the_body_upside_down() {
        // The thesis's IMU mounted upside down: roll = π.
        let q = attitude_from_ned_frd_euler(PI, 0.0, 0.0);
        close(q * Vector3::z(), -Vector3::z());
        close(q * Vector3::x(), Vector3::y());
    }

    #[test]
    fn matches_first_principles_composition() {
        // Build the same rotation from axis-angle steps in ENU: heading is a
        // rotation about -z (clockwise from north), pitch about the body's
        // -y_flu (= y_frd) and roll about x.
        for &(r, p, y) in &[(0.1, -0.2, 0.3), (-1.0, 0.5, 2.5), (3.0, -1.2, -2.0)] {
            let q = attitude_from_ned_frd_euler(r, p, y);
            let north_facing = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), FRAC_PI_2);
            let heading = UnitQuaternion::from_axis_angle(&-Vector3::z_axis(), y);
            let pitch = UnitQuaternion::from_axis_angle(&-Vector3::y_axis(), p);
            let roll = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), r);
            let expected = heading * north_facing * pitch * roll;
            assert!(q.angle_to(&expected) < 1e-12, "{r} {p} {y}");
            let (r2, p2, y2) = ned_frd_euler_from_attitude(&q);
            let back = attitude_from_ned_frd_euler(r2, p2, y2);
            assert!(back.angle_to(&q) < 1e-12);
        }
    }
}
