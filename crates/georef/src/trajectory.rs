//! The vehicle trajectory: a [`PoseTrack`] built from attitude samples and
//! GNSS position fixes, each at its own rate, queried per point.
//!
//! Frames (DESIGN §3): the vehicle frame is FLU with its origin at the
//! vehicle reference point (VRP); the world frame is ENU in a
//! [`LocalTangentPlane`]. A [`Pose`] maps vehicle vectors to ENU:
//! `p_enu = position_enu_m + orientation · p_vehicle`.
//!
//! What the track does with its inputs (all times are GPS seconds, `f64`;
//! the caller maps every clock to GPS time first):
//!
//! - **Attitude** ([`AttitudeSample::orientation`], the IMU's FLU body in
//!   ENU) becomes the vehicle attitude
//!   `q_vehicle = H · q_imu · R_mount⁻¹`, with `R_mount` the IMU mounting
//!   rotation (`v_vehicle = R_mount · v_imu`) and `H` the heading offset, a
//!   rotation about −z_ENU (clockwise from north seen from above) by
//!   [`TrackConfig::heading_offset_deg`]. Samples the device marked invalid
//!   are not used.
//! - **Position**: each fix's antenna position is taken to ENU (geodetic
//!   fixes through the tangent plane; NED baselines through the base's own
//!   tangent plane, which for a base at the origin is east = e, north = n,
//!   up = −d), then moved to the VRP:
//!   `VRP = antenna_enu − R_vehicle(t_fix) · antenna_lever_arm` with the
//!   attitude at the fix time by SLERP. Fixes below
//!   [`TrackConfig::require_fix`] are kept only as markers: the track has no
//!   position between them and their neighbours ([`NoPose::NoFix`]).
//! - **Interpolation**: orientation by SLERP between the two surrounding
//!   attitude samples; position linearly between the two surrounding fixes,
//!   or by cubic Hermite where both fixes carry a velocity
//!   ([`PositionInterp::CubicHermite`]). Never across a gap longer than
//!   [`TrackConfig::max_gap_s`] in either stream, never outside the time
//!   span where both streams exist: no extrapolation, ever.
//!
//! Per-point cost: everything that does not depend on the query time is
//! precomputed per interval (the start orientation and the rotation axis and
//! half-angle to the next sample; the cubic coefficients of the position), so
//! a query is two interval look-ups (amortised O(1) with a [`PoseCursor`] on
//! nearly sorted times), one small-angle sine/cosine pair, one quaternion
//! product and a Horner step.
//!
//! ```
//! use georef::geodesy::Geodetic;
//! use georef::trajectory::{NoPose, PoseTrack, PositionSource, TrackConfig};
//! use nalgebra::{UnitQuaternion, Vector3};
//! use sensors::records::{
//!     AttitudeSample, FixPosition, FixQuality, PositionFix, Timestamp,
//!     attitude_from_ned_frd_euler,
//! };
//!
//! let base = Geodetic::new(50.0755, 14.4378, 250.0);
//! let mut config = TrackConfig::new(base);
//! config.position_source = PositionSource::BaselineNed { base };
//! // The vehicle faces east and drives east at 2 m/s.
//! let facing_east = attitude_from_ned_frd_euler(0.0, 0.0, std::f64::consts::FRAC_PI_2);
//! let attitudes: Vec<AttitudeSample> = (0..=100)
//!     .map(|i| AttitudeSample {
//!         time: Timestamp::gps(1000.0 + i as f64 * 0.01),
//!         host_receive_ns: None,
//!         orientation: facing_east,
//!         valid: true,
//!         angular_rate_flu_rad_s: None,
//!     })
//!     .collect();
//! let fixes: Vec<PositionFix> = (0..=10)
//!     .map(|i| PositionFix {
//!         time: Timestamp::gps(1000.0 + i as f64 * 0.1),
//!         host_receive_ns: None,
//!         position: FixPosition::BaselineNed { north_m: 0.0, east_m: 0.2 * i as f64, down_m: 0.0 },
//!         quality: FixQuality::RtkFixed,
//!         sigma_horizontal_m: None,
//!         sigma_vertical_m: None,
//!         satellites: None,
//!         velocity_ned_m_s: None,
//!     })
//!     .collect();
//! let track = PoseTrack::new(&config, &attitudes, &fixes).unwrap();
//! let pose = track.pose_at(1000.25).unwrap();
//! assert!((pose.position_enu_m - Vector3::new(0.5, 0.0, 0.0)).norm() < 1e-9);
//! // A point 1 m ahead of the VRP is 1 m further east.
//! let ahead = pose.vehicle_to_world(&Vector3::x());
//! assert!((ahead - Vector3::new(1.5, 0.0, 0.0)).norm() < 1e-9);
//! assert_eq!(track.pose_at(999.0), Err(NoPose::OutsideTrack));
//!
//! // The batch form for the pipeline: a cursor with a hint.
//! let mut cursor = track.cursor();
//! assert_eq!(cursor.pose_at(1000.25), Ok(pose));
//! ```

use nalgebra::{Matrix3, Quaternion, UnitQuaternion, Vector3};
use sensors::records::{
    AttitudeSample, FixPosition, FixQuality, PositionFix, ned_frd_euler_from_attitude,
};

use crate::error::{Error, Result};
use crate::geodesy::{Geodetic, LocalTangentPlane};
use crate::rig::{GnssPosition, RequiredFix, Rig};

/// Slack on [`TrackConfig::max_gap_s`], seconds: an interval counts as a gap
/// only when longer than `max_gap_s + GAP_TOLERANCE_S`. GPS seconds near
/// 1.4e9 carry a rounding of ~0.24 µs, so a 10 Hz stream's 0.1 s interval may
/// come out as 0.100 000 24 s; it must not count as a gap of 0.1 s.
pub const GAP_TOLERANCE_S: f64 = 1e-6;

/// Which GNSS solution places the antenna.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PositionSource {
    /// Absolute WGS84 fixes ([`FixPosition::Geodetic`]); baseline fixes are
    /// ignored.
    Geodetic,
    /// RTK baselines ([`FixPosition::BaselineNed`], metres north, east, down
    /// in the base's tangent plane) from a base at `base`; geodetic fixes
    /// are ignored.
    BaselineNed {
        /// The base station (degrees, ellipsoidal metres).
        base: Geodetic,
    },
}

/// How position is interpolated between two fixes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum PositionInterp {
    /// Straight line between the two surrounding fixes.
    #[default]
    Linear,
    /// Cubic Hermite between the two surrounding fixes where both carry a
    /// velocity ([`PositionFix::velocity_ned_m_s`]), linear otherwise.
    /// Exact for any trajectory that is a cubic polynomial in time.
    CubicHermite,
}

/// How orientation is interpolated between two attitude samples.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum OrientationInterp {
    /// Spherical linear interpolation (constant angular rate between the
    /// samples): the right thing.
    #[default]
    Slerp,
    /// The seed's `--interp linear`, for comparison only: a point is rotated
    /// by both surrounding orientations and the two results are blended
    /// linearly ([`BlendedPose`]). A point at distance d from the VRP lands
    /// on the chord instead of the arc; between two samples that differ by
    /// an angle α it is wrong by up to d·(1 − cos(α/2)) (midway).
    LinearBlendOfRotatedPoints,
}

/// How a [`PoseTrack`] is built from its inputs.
#[derive(Debug, Clone, PartialEq)]
pub struct TrackConfig {
    /// The ENU world frame (origin on WGS84).
    pub tangent_plane: LocalTangentPlane,
    /// Which fixes place the antenna, and the base for baselines.
    pub position_source: PositionSource,
    /// The antenna phase centre in the vehicle frame (FLU), metres.
    pub antenna_lever_arm_m: Vector3<f64>,
    /// IMU mounting: the rotation of the IMU frame (as FLU) to the vehicle
    /// frame, `v_vehicle = imu_mount · v_imu` (rig `imu.mount_rpy_deg`).
    pub imu_mount: UnitQuaternion<f64>,
    /// Added to the IMU's heading, degrees clockwise from north (rig
    /// `imu.heading_offset_deg`).
    pub heading_offset_deg: f64,
    /// No pose across an interval longer than this between two attitude
    /// samples or two fixes, seconds (see [`GAP_TOLERANCE_S`]); a stream
    /// whose own nominal (median) interval is longer is judged against 1.5 ×
    /// that interval instead, so a 1 Hz receiver is not all gaps.
    pub max_gap_s: f64,
    /// Fixes below this quality give no position.
    pub require_fix: RequiredFix,
    /// Position interpolation.
    pub position_interp: PositionInterp,
}

impl TrackConfig {
    /// Defaults around an ENU origin: geodetic fixes, zero lever arm,
    /// identity IMU mounting, no heading offset, `max_gap_s` 0.1 s, RTK fixed
    /// required, linear position.
    pub fn new(origin: Geodetic) -> Self {
        TrackConfig {
            tangent_plane: LocalTangentPlane::new(origin),
            position_source: PositionSource::Geodetic,
            antenna_lever_arm_m: Vector3::zeros(),
            imu_mount: UnitQuaternion::identity(),
            heading_offset_deg: 0.0,
            max_gap_s: 0.1,
            require_fix: RequiredFix::RtkFixed,
            position_interp: PositionInterp::Linear,
        }
    }

    /// The configuration a rig file asks for, around the ENU origin `origin`
    /// (the caller resolves it: [`Rig::enu_origin_llh`], or the first
    /// accepted fix). Position interpolation is linear; set
    /// [`position_interp`](Self::position_interp) for Hermite.
    pub fn from_rig(rig: &Rig, origin: Geodetic) -> Result<Self> {
        rig.validate()?;
        origin.validate()?;
        let position_source = match rig.gnss.position {
            GnssPosition::Llh => PositionSource::Geodetic,
            GnssPosition::Baseline => {
                let base = rig.gnss.base_llh.ok_or_else(|| Error::RigValue {
                    key: "gnss.base_llh".into(),
                    message: "required for position = \"baseline\"".into(),
                })?;
                PositionSource::BaselineNed {
                    base: Geodetic::from_llh(base),
                }
            }
        };
        Ok(TrackConfig {
            tangent_plane: LocalTangentPlane::new(origin),
            position_source,
            antenna_lever_arm_m: Vector3::from(rig.gnss.antenna_lever_arm_m),
            imu_mount: UnitQuaternion::from_rotation_matrix(&rig.imu.mount_rotation()),
            heading_offset_deg: rig.imu.heading_offset_deg,
            max_gap_s: rig.time.max_gap_s,
            require_fix: rig.gnss.require_fix,
            position_interp: PositionInterp::Linear,
        })
    }

    fn validate(&self) -> Result<()> {
        if !(self.max_gap_s.is_finite() && self.max_gap_s > 0.0) {
            return Err(Error::OutOfRange {
                quantity: "max_gap_s",
                value: self.max_gap_s,
                valid: "the finite durations > 0 s",
            });
        }
        check_finite("heading_offset_deg", self.heading_offset_deg)?;
        for v in self.antenna_lever_arm_m.iter() {
            check_finite("antenna_lever_arm_m", *v)?;
        }
        for v in self.imu_mount.coords.iter() {
            check_finite("imu_mount", *v)?;
        }
        self.tangent_plane.origin().validate()?;
        if let PositionSource::BaselineNed { base } = self.position_source {
            base.validate()?;
        }
        Ok(())
    }
}

fn check_finite(quantity: &'static str, value: f64) -> Result<()> {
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

/// The pose of the vehicle at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// The vehicle reference point in ENU, metres.
    pub position_enu_m: Vector3<f64>,
    /// The vehicle (FLU) in ENU: rotates vehicle vectors to ENU.
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// ENU position (metres) of a point given in the vehicle frame (FLU,
    /// metres from the VRP).
    #[inline]
    pub fn vehicle_to_world(&self, p_vehicle: &Vector3<f64>) -> Vector3<f64> {
        self.position_enu_m + self.orientation * p_vehicle
    }

    /// Roll, pitch and heading of the vehicle (NED/FRD 3-2-1 Euler angles,
    /// as an IMU reports them), degrees.
    pub fn attitude_angles(&self) -> AttitudeAngles {
        let (roll, pitch, yaw) = ned_frd_euler_from_attitude(&self.orientation);
        let heading = yaw.to_degrees().rem_euclid(360.0);
        AttitudeAngles {
            roll_deg: roll.to_degrees(),
            pitch_deg: pitch.to_degrees(),
            heading_deg: if heading >= 360.0 { 0.0 } else { heading },
        }
    }
}

/// NED/FRD 3-2-1 Euler angles of a vehicle attitude, degrees (for the
/// trajectory CSV; never used inside the pipeline).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AttitudeAngles {
    /// Roll, degrees, right side down positive, in [−180, 180].
    pub roll_deg: f64,
    /// Pitch, degrees, nose up positive, in [−90, 90].
    pub pitch_deg: f64,
    /// Heading (yaw), degrees clockwise from north, in [0, 360).
    pub heading_deg: f64,
}

/// The two poses around an instant for the seed's linear blend of rotated
/// points ([`OrientationInterp::LinearBlendOfRotatedPoints`]).
///
/// The position is interpolated at the instant as usual; only the
/// orientation is blended wrongly: a point at distance d from the VRP is off
/// by up to d·(1 − cos(α/2)) for two samples α apart. For comparison only.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BlendedPose {
    /// The VRP in ENU at the instant, metres.
    pub position_enu_m: Vector3<f64>,
    /// The attitude sample before (or at) the instant.
    pub orientation_before: UnitQuaternion<f64>,
    /// The attitude sample after the instant.
    pub orientation_after: UnitQuaternion<f64>,
    /// Weight of `orientation_after`, in [0, 1].
    pub weight: f64,
}

impl BlendedPose {
    /// `position + (1 − w)·(q_before · p) + w·(q_after · p)`, metres ENU, for a
    /// point in the vehicle frame (FLU, metres).
    #[inline]
    pub fn vehicle_to_world(&self, p_vehicle: &Vector3<f64>) -> Vector3<f64> {
        let a = self.orientation_before * p_vehicle;
        let b = self.orientation_after * p_vehicle;
        self.position_enu_m + a * (1.0 - self.weight) + b * self.weight
    }
}

/// A pose as the chosen [`OrientationInterp`] gives it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum InterpolatedPose {
    /// SLERP: one pose.
    Slerp(Pose),
    /// The seed's linear blend of rotated points.
    LinearBlend(BlendedPose),
}

impl InterpolatedPose {
    /// ENU position (metres) of a point in the vehicle frame (FLU, metres).
    #[inline]
    pub fn vehicle_to_world(&self, p_vehicle: &Vector3<f64>) -> Vector3<f64> {
        match self {
            InterpolatedPose::Slerp(p) => p.vehicle_to_world(p_vehicle),
            InterpolatedPose::LinearBlend(b) => b.vehicle_to_world(p_vehicle),
        }
    }
}

/// Why the track has no pose at an instant.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum NoPose {
    /// Before the start or after the end of the track (the span where both
    /// attitude and position exist), or not a number.
    OutsideTrack,
    /// Inside the track, but the surrounding attitude samples or fixes are
    /// more than `max_gap_s` apart.
    Gap,
    /// Inside the track, but a surrounding fix is below the required quality.
    NoFix,
}

impl NoPose {
    /// Short lower-case name for summaries (`outside-track`, `gap`, `no-fix`).
    pub fn name(self) -> &'static str {
        match self {
            NoPose::OutsideTrack => "outside-track",
            NoPose::Gap => "gap",
            NoPose::NoFix => "no-fix",
        }
    }
}

impl std::fmt::Display for NoPose {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            NoPose::OutsideTrack => "outside the trajectory",
            NoPose::Gap => "across a gap in the trajectory",
            NoPose::NoFix => "no fix of the required quality",
        })
    }
}

impl std::error::Error for NoPose {}

/// One row of the trajectory (for the trajectory CSV): the pose at an
/// attitude-sample or fix time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrackSample {
    /// GPS seconds.
    pub time_s: f64,
    /// The pose at `time_s`.
    pub pose: Pose,
    /// The worse quality of the two fixes around `time_s`.
    pub fix_quality: FixQuality,
}

/// What went into a track, and what was left out.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct TrackStats {
    /// Attitude samples used.
    pub attitude_samples: usize,
    /// Attitude samples marked invalid by the device, or not finite.
    pub attitude_invalid: usize,
    /// Attitude samples at the same time as the previous one (dropped).
    pub attitude_duplicates: usize,
    /// Fixes that place the VRP.
    pub fixes_used: usize,
    /// Fixes below the required quality (kept as no-fix markers).
    pub fixes_below_quality: usize,
    /// Fixes of the other [`PositionSource`] kind (ignored).
    pub fixes_other_kind: usize,
    /// Fixes with a non-finite time, position or velocity (ignored).
    pub fixes_invalid: usize,
    /// Fixes at the same time as the previous one (dropped).
    pub fixes_duplicates: usize,
    /// Fixes with a lever arm but no attitude at their time (ignored).
    pub fixes_without_attitude: usize,
}

/// One attitude interval, precomputed for SLERP:
/// `q(t) = q0 · (cos(s·h), sin(s·h)·axis)` with `s = (t − t0)/(t1 − t0)`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct AttitudeInterval {
    q0: Quaternion<f64>,
    /// Unit rotation axis of q0⁻¹·q1 (shortest arc) in the body frame, or
    /// zero when q0 = ±q1.
    axis: Vector3<f64>,
    /// Half the rotation angle of q0⁻¹·q1, radians, in [0, π/2].
    half_angle: f64,
    inv_dt: f64,
    usable: bool,
}

impl AttitudeInterval {
    #[inline(always)]
    fn at(&self, s: f64) -> UnitQuaternion<f64> {
        let (sn, cs) = sin_cos_small(s * self.half_angle);
        let dq = Quaternion::new(cs, sn * self.axis.x, sn * self.axis.y, sn * self.axis.z);
        UnitQuaternion::new_unchecked(self.q0 * dq)
    }

    /// Angular velocity in ENU, rad/s, at the interval's weight `s`.
    fn angular_velocity_enu(&self, s: f64) -> Vector3<f64> {
        let body = self.axis * (2.0 * self.half_angle * self.inv_dt);
        self.at(s) * body
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum IntervalStatus {
    Usable,
    Gap,
    NoFix,
}

/// One position interval: `p(s) = a + s·(b + s·(c + s·d))`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct PositionInterval {
    a: Vector3<f64>,
    b: Vector3<f64>,
    c: Vector3<f64>,
    d: Vector3<f64>,
    inv_dt: f64,
    status: IntervalStatus,
    /// The worse quality of the two fixes.
    quality: FixQuality,
}

impl PositionInterval {
    #[inline(always)]
    fn at(&self, s: f64) -> Vector3<f64> {
        self.a + (self.b + (self.c + self.d * s) * s) * s
    }
}

/// sin and cos of x; a Taylor polynomial (error < 1e-17) for |x| ≤ 1/8, the
/// usual case (half the rotation between two attitude samples), else libm.
/// Nested Horner forms with reciprocal constants (multiplications, no
/// divisions in the chain); a shorter one for |x| ≤ 1/64 (the common case at
/// 100 Hz and more), whose first omitted terms are below 1e-21.
#[inline(always)]
fn sin_cos_small(x: f64) -> (f64, f64) {
    const I2: f64 = 1.0 / 2.0;
    const I6: f64 = 1.0 / 6.0;
    const I12: f64 = 1.0 / 12.0;
    const I20: f64 = 1.0 / 20.0;
    const I30: f64 = 1.0 / 30.0;
    const I42: f64 = 1.0 / 42.0;
    const I56: f64 = 1.0 / 56.0;
    const I72: f64 = 1.0 / 72.0;
    const I90: f64 = 1.0 / 90.0;
    const I110: f64 = 1.0 / 110.0;
    const I132: f64 = 1.0 / 132.0;
    let ax = x.abs();
    let x2 = x * x;
    if ax <= 1.0 / 64.0 {
        let s = x * (1.0 - x2 * I6 * (1.0 - x2 * I20 * (1.0 - x2 * I42)));
        let c = 1.0 - x2 * I2 * (1.0 - x2 * I12 * (1.0 - x2 * I30 * (1.0 - x2 * I56)));
        (s, c)
    } else if ax <= 0.125 {
        let s = x
            * (1.0
                - x2 * I6
                    * (1.0 - x2 * I20 * (1.0 - x2 * I42 * (1.0 - x2 * I72 * (1.0 - x2 * I110)))));
        let c = 1.0
            - x2 * I2
                * (1.0
                    - x2 * I12
                        * (1.0
                            - x2 * I30 * (1.0 - x2 * I56 * (1.0 - x2 * I90 * (1.0 - x2 * I132)))));
        (s, c)
    } else {
        x.sin_cos()
    }
}

/// Interval index i with `times[i] ≤ t ≤ times[i + 1]`, trying the hint and
/// its successor first. Needs `times.len() ≥ 2` and `times[0] ≤ t ≤ last`.
#[inline(always)]
fn locate(times: &[f64], hint: &mut usize, t: f64) -> usize {
    let intervals = times.len() - 1;
    let i = *hint;
    if i < intervals && times[i] <= t {
        if t < times[i + 1] {
            return i;
        }
        if i + 1 < intervals && t < times[i + 2] {
            *hint = i + 1;
            return i + 1;
        }
    }
    let j = times.partition_point(|&x| x <= t);
    let i = j.saturating_sub(1).min(intervals - 1);
    *hint = i;
    i
}

/// A fix in ENU: first the antenna, then (after the lever arm) the VRP.
struct FixKnot {
    time_s: f64,
    quality: FixQuality,
    accepted: bool,
    position_enu_m: Vector3<f64>,
    velocity_enu_m_s: Option<Vector3<f64>>,
}

/// The vehicle trajectory: orientation and VRP position as functions of GPS
/// time, with no pose outside the track, across gaps or without a fix of
/// the required quality (see the [module docs](self)).
#[derive(Debug, Clone)]
pub struct PoseTrack {
    attitude_times: Vec<f64>,
    attitude: Vec<AttitudeInterval>,
    position_times: Vec<f64>,
    position: Vec<PositionInterval>,
    start_s: f64,
    end_s: f64,
    stats: TrackStats,
}

impl PoseTrack {
    /// Builds the track. Inputs need not be sorted (they are sorted by time;
    /// a sample at the same time as the previous one is dropped).
    ///
    /// Errors: an invalid configuration ([`Error::OutOfRange`]); fewer than
    /// two usable attitude samples or fixes, or attitude and position that do
    /// not overlap in time ([`Error::NoData`]).
    pub fn new(
        config: &TrackConfig,
        attitudes: &[AttitudeSample],
        fixes: &[PositionFix],
    ) -> Result<PoseTrack> {
        config.validate()?;
        let mut stats = TrackStats::default();

        // Attitude: vehicle orientation at each usable sample.
        let heading = UnitQuaternion::from_axis_angle(
            &-Vector3::z_axis(),
            config.heading_offset_deg.to_radians(),
        );
        let mount_inv = config.imu_mount.inverse();
        let mut samples: Vec<(f64, UnitQuaternion<f64>)> = Vec::with_capacity(attitudes.len());
        for a in attitudes {
            let finite =
                a.time.seconds.is_finite() && a.orientation.coords.iter().all(|c| c.is_finite());
            if !a.valid || !finite {
                stats.attitude_invalid += 1;
                continue;
            }
            samples.push((a.time.seconds, heading * a.orientation * mount_inv));
        }
        samples.sort_by(|x, y| x.0.total_cmp(&y.0));
        let before = samples.len();
        samples.dedup_by(|later, earlier| later.0 == earlier.0);
        stats.attitude_duplicates = before - samples.len();
        stats.attitude_samples = samples.len();
        if samples.len() < 2 {
            return Err(Error::NoData(format!(
                "the trajectory needs at least two valid attitude samples, got {}",
                samples.len()
            )));
        }
        let attitude_times: Vec<f64> = samples.iter().map(|s| s.0).collect();
        let gap = gap_limit(config.max_gap_s, &attitude_times);
        let attitude: Vec<AttitudeInterval> = samples
            .windows(2)
            .map(|w| attitude_interval(w[0], w[1], gap))
            .collect();

        // Position: antenna in ENU.
        let ltp = &config.tangent_plane;
        let base_ltp = match config.position_source {
            PositionSource::BaselineNed { base } => Some(LocalTangentPlane::new(base)),
            PositionSource::Geodetic => None,
        };
        let mut antenna: Vec<FixKnot> = Vec::with_capacity(fixes.len());
        for f in fixes {
            // A NED vector in a local frame → the same vector in our ENU axes.
            let local_ned_to_ecef = |v: &Vector3<f64>, frame: &LocalTangentPlane| {
                frame.enu_vector_to_ecef(&Vector3::new(v.y, v.x, -v.z))
            };
            let (antenna_enu_m, velocity_enu_m_s) = match (f.position, &base_ltp) {
                (
                    FixPosition::Geodetic {
                        lat_deg,
                        lon_deg,
                        height_m,
                    },
                    None,
                ) => {
                    let g = Geodetic::new(lat_deg, lon_deg, height_m);
                    if g.validate().is_err() {
                        stats.fixes_invalid += 1;
                        continue;
                    }
                    let local = LocalTangentPlane::new(g);
                    let vel = f
                        .velocity_ned_m_s
                        .map(|v| ltp.ecef_vector_to_enu(&local_ned_to_ecef(&v, &local)));
                    (ltp.geodetic_to_enu(&g), vel)
                }
                (
                    FixPosition::BaselineNed {
                        north_m,
                        east_m,
                        down_m,
                    },
                    Some(base),
                ) => {
                    let b = Vector3::new(north_m, east_m, down_m);
                    let enu = if base.origin() == ltp.origin() {
                        // Exact: no round trip through ECEF.
                        Vector3::new(east_m, north_m, -down_m)
                    } else {
                        ltp.ecef_to_enu(&(base.origin_ecef() + local_ned_to_ecef(&b, base)))
                    };
                    let vel = f.velocity_ned_m_s.map(|v| {
                        if base.origin() == ltp.origin() {
                            Vector3::new(v.y, v.x, -v.z)
                        } else {
                            ltp.ecef_vector_to_enu(&local_ned_to_ecef(&v, base))
                        }
                    });
                    (enu, vel)
                }
                _ => {
                    stats.fixes_other_kind += 1;
                    continue;
                }
            };
            let finite = f.time.seconds.is_finite()
                && antenna_enu_m.iter().all(|c| c.is_finite())
                && velocity_enu_m_s.is_none_or(|v| v.iter().all(|c| c.is_finite()));
            if !finite {
                stats.fixes_invalid += 1;
                continue;
            }
            antenna.push(FixKnot {
                time_s: f.time.seconds,
                quality: f.quality,
                accepted: config.require_fix.accepts(f.quality),
                position_enu_m: antenna_enu_m,
                velocity_enu_m_s,
            });
        }
        antenna.sort_by(|x, y| x.time_s.total_cmp(&y.time_s));
        let before = antenna.len();
        antenna.dedup_by(|later, earlier| later.time_s == earlier.time_s);
        stats.fixes_duplicates = before - antenna.len();

        // VRP = antenna − R(t)·lever arm; its velocity loses ω × (R·lever arm).
        let lever = config.antenna_lever_arm_m;
        let mut knots: Vec<FixKnot> = Vec::with_capacity(antenna.len());
        let (att_start, att_end) = (attitude_times[0], attitude_times[attitude_times.len() - 1]);
        let mut hint = 0;
        for mut f in antenna {
            if !f.accepted {
                stats.fixes_below_quality += 1;
                f.velocity_enu_m_s = None;
                knots.push(f);
                continue;
            }
            if lever != Vector3::zeros() {
                if !(f.time_s >= att_start && f.time_s <= att_end) {
                    stats.fixes_without_attitude += 1;
                    continue;
                }
                let i = locate(&attitude_times, &mut hint, f.time_s);
                let seg = &attitude[i];
                if !seg.usable {
                    stats.fixes_without_attitude += 1;
                    continue;
                }
                let s = (f.time_s - attitude_times[i]) * seg.inv_dt;
                let arm_enu = seg.at(s) * lever;
                f.position_enu_m -= arm_enu;
                f.velocity_enu_m_s = f
                    .velocity_enu_m_s
                    .map(|v| v - seg.angular_velocity_enu(s).cross(&arm_enu));
            }
            stats.fixes_used += 1;
            knots.push(f);
        }
        if knots.len() < 2 {
            return Err(Error::NoData(format!(
                "the trajectory needs at least two position fixes, got {} \
                 ({} of the other kind, {} invalid, {} without attitude)",
                knots.len(),
                stats.fixes_other_kind,
                stats.fixes_invalid,
                stats.fixes_without_attitude
            )));
        }
        let position_times: Vec<f64> = knots.iter().map(|k| k.time_s).collect();
        let gap = gap_limit(config.max_gap_s, &position_times);
        let position: Vec<PositionInterval> = knots
            .windows(2)
            .map(|w| {
                let (k0, k1) = (&w[0], &w[1]);
                let dt = k1.time_s - k0.time_s;
                let status = if !(k0.accepted && k1.accepted) {
                    IntervalStatus::NoFix
                } else if dt > gap {
                    IntervalStatus::Gap
                } else {
                    IntervalStatus::Usable
                };
                let (p0, p1) = (k0.position_enu_m, k1.position_enu_m);
                let dp = p1 - p0;
                let (b, c, d) = match (
                    config.position_interp,
                    k0.velocity_enu_m_s,
                    k1.velocity_enu_m_s,
                ) {
                    (PositionInterp::CubicHermite, Some(v0), Some(v1)) => {
                        let (m0, m1) = (v0 * dt, v1 * dt);
                        (m0, dp * 3.0 - m0 * 2.0 - m1, -dp * 2.0 + m0 + m1)
                    }
                    _ => (dp, Vector3::zeros(), Vector3::zeros()),
                };
                PositionInterval {
                    a: p0,
                    b,
                    c,
                    d,
                    inv_dt: 1.0 / dt,
                    status,
                    quality: k0.quality.min(k1.quality),
                }
            })
            .collect();

        let start_s = attitude_times[0].max(position_times[0]);
        let end_s = att_end.min(position_times[position_times.len() - 1]);
        if start_s > end_s {
            return Err(Error::NoData(format!(
                "attitude ({att_start} s to {att_end} s) and position ({} s to {} s) \
                 do not overlap in time",
                position_times[0],
                position_times[position_times.len() - 1]
            )));
        }
        Ok(PoseTrack {
            attitude_times,
            attitude,
            position_times,
            position,
            start_s,
            end_s,
            stats,
        })
    }
}

impl PoseTrack {
    /// The pose at GPS time `t_s` (seconds): SLERP of orientation between
    /// the surrounding attitude samples, interpolated VRP position between
    /// the surrounding fixes. Never extrapolates. A binary search per call;
    /// use a [`PoseCursor`] for many nearby times.
    pub fn pose_at(&self, t_s: f64) -> std::result::Result<Pose, NoPose> {
        self.cursor().pose_at(t_s)
    }

    /// The pose at `t_s` as `interp` gives it (SLERP, or the seed's linear
    /// blend of rotated points, for comparison).
    pub fn interpolate(
        &self,
        t_s: f64,
        interp: OrientationInterp,
    ) -> std::result::Result<InterpolatedPose, NoPose> {
        self.cursor().interpolate(t_s, interp)
    }

    /// A cursor for fast queries at nearly sorted times.
    pub fn cursor(&self) -> PoseCursor<'_> {
        PoseCursor {
            track: self,
            attitude_hint: 0,
            position_hint: 0,
        }
    }

    /// GPS time (seconds) of the track's start: the later of the first
    /// attitude sample and the first fix.
    pub fn start_s(&self) -> f64 {
        self.start_s
    }

    /// GPS time (seconds) of the track's end: the earlier of the last
    /// attitude sample and the last fix.
    pub fn end_s(&self) -> f64 {
        self.end_s
    }

    /// Whether this track gives every pose `earlier` gives, bit for bit:
    /// the same start, and `earlier`'s attitude and position intervals
    /// (times, coefficients, gap and fix status) as its own first ones. A
    /// track built from more samples of the same streams extends the one
    /// built from fewer unless a stream's gap limit moved (it follows the
    /// median interval) or a sample arrived inside the earlier span.
    pub fn extends(&self, earlier: &PoseTrack) -> bool {
        self.start_s == earlier.start_s
            && self.end_s >= earlier.end_s
            && self.attitude_times.starts_with(&earlier.attitude_times)
            && self.attitude.starts_with(&earlier.attitude)
            && self.position_times.starts_with(&earlier.position_times)
            && self.position.starts_with(&earlier.position)
    }

    /// Whether some instant in [`a_s`, `b_s`] (GPS seconds) may have a
    /// pose: it is inside the track and overlaps a usable attitude interval
    /// and a usable position interval (conservative: the two need not
    /// overlap each other).
    pub fn has_pose_between(&self, a_s: f64, b_s: f64) -> bool {
        let (a, b) = (a_s.max(self.start_s), b_s.min(self.end_s));
        if a.is_nan() || b.is_nan() || a > b {
            return false;
        }
        let overlapping = |times: &[f64], usable: &dyn Fn(usize) -> bool| {
            let first = times.partition_point(|&t| t <= a).saturating_sub(1);
            (first..times.len().saturating_sub(1))
                .take_while(|&i| times[i] <= b)
                .any(usable)
        };
        overlapping(&self.attitude_times, &|i| self.attitude[i].usable)
            && overlapping(&self.position_times, &|i| {
                self.position[i].status == IntervalStatus::Usable
            })
    }

    /// What went into the track and what was left out.
    pub fn stats(&self) -> &TrackStats {
        &self.stats
    }

    /// The trajectory for output (the trajectory CSV): the pose at every
    /// attitude-sample and fix time inside the track where there is one, in
    /// time order, with the worse quality of the two surrounding fixes.
    pub fn samples(&self) -> Vec<TrackSample> {
        let mut times: Vec<f64> = self
            .attitude_times
            .iter()
            .chain(self.position_times.iter())
            .copied()
            .filter(|t| *t >= self.start_s && *t <= self.end_s)
            .collect();
        times.sort_by(f64::total_cmp);
        times.dedup();
        let mut cursor = self.cursor();
        times
            .into_iter()
            .filter_map(|t| {
                let (pose, quality) = cursor.evaluate(t).ok()?;
                Some(TrackSample {
                    time_s: t,
                    pose,
                    fix_quality: quality,
                })
            })
            .collect()
    }
}

/// The longest interval of a stream that is not a gap: `max_gap_s`, or 1.5 ×
/// the stream's own median interval when that is longer (a 1 Hz receiver's
/// fixes are 1 s apart by design, not across gaps), plus the rounding slack.
fn gap_limit(max_gap_s: f64, times: &[f64]) -> f64 {
    let mut intervals: Vec<f64> = times
        .windows(2)
        .map(|w| w[1] - w[0])
        .filter(|d| *d > 0.0)
        .collect();
    let nominal = if intervals.is_empty() {
        0.0
    } else {
        let mid = intervals.len() / 2;
        *intervals.select_nth_unstable_by(mid, f64::total_cmp).1
    };
    max_gap_s.max(1.5 * nominal) + GAP_TOLERANCE_S
}

fn attitude_interval(
    (t0, q0): (f64, UnitQuaternion<f64>),
    (t1, q1): (f64, UnitQuaternion<f64>),
    gap_s: f64,
) -> AttitudeInterval {
    let mut d = (q0.inverse() * q1).into_inner();
    // Shortest arc: q and −q are the same rotation.
    if d.w < 0.0 {
        d = -d;
    }
    let v = d.imag();
    let sin_half = v.norm();
    let half_angle = sin_half.atan2(d.w);
    let axis = if sin_half > 0.0 {
        v / sin_half
    } else {
        Vector3::zeros()
    };
    let dt = t1 - t0;
    AttitudeInterval {
        q0: q0.into_inner(),
        axis,
        half_angle,
        inv_dt: 1.0 / dt,
        usable: dt <= gap_s,
    }
}

/// A pose linear in time over a short span (see [`PoseCursor::linear_span`]):
/// `R(t) = R₀ + s·ΔR`, `VRP(t) = p₀ + s·Δp`, `s = (t − start)/(end − start)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinearPoseSpan {
    /// First GPS time of the span, seconds.
    pub start_s: f64,
    /// Last GPS time of the span, seconds (equal to `start_s` for a span of one instant).
    pub end_s: f64,
    inv_len: f64,
    rotation: Matrix3<f64>,
    rotation_rate: Matrix3<f64>,
    position_enu_m: Vector3<f64>,
    position_rate: Vector3<f64>,
}

impl LinearPoseSpan {
    /// Whether `t_s` (GPS seconds) is inside the span.
    #[inline(always)]
    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.start_s && t_s <= self.end_s
    }

    /// ENU position (metres) at `t_s` of a point in the vehicle frame (FLU,
    /// metres); `t_s` must be inside the span.
    #[inline(always)]
    pub fn vehicle_to_world(&self, t_s: f64, p_vehicle: &Vector3<f64>) -> Vector3<f64> {
        let s = (t_s - self.start_s) * self.inv_len;
        let r = self.rotation + self.rotation_rate * s;
        self.position_enu_m + self.position_rate * s + r * p_vehicle
    }

    /// The span with a fixed mounting folded in: for points in a sensor
    /// frame with `p_vehicle = mount · p + lever_arm_m` (FLU, metres), the
    /// products with the span's rotations are taken once per span instead
    /// of once per point. An identity mounting (the common one) is not
    /// multiplied at all: the products would be the same matrices.
    pub fn mounted(&self, mount: &Matrix3<f64>, lever_arm_m: &Vector3<f64>) -> MountedPoseSpan {
        let (rotation, rotation_rate) = if *mount == Matrix3::identity() {
            (self.rotation, self.rotation_rate)
        } else {
            (self.rotation * mount, self.rotation_rate * mount)
        };
        MountedPoseSpan {
            start_s: self.start_s,
            end_s: self.end_s,
            inv_len: self.inv_len,
            rotation,
            rotation_rate,
            offset_m: self.position_enu_m + self.rotation * lever_arm_m,
            offset_rate: self.position_rate + self.rotation_rate * lever_arm_m,
        }
    }
}

/// A [`LinearPoseSpan`] with a sensor's mounting folded in
/// ([`LinearPoseSpan::mounted`]): `world = c₀ + A·p + s·(c₁ + B·p)` for a
/// point `p` in the sensor frame, the same map up to rounding.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MountedPoseSpan {
    /// First GPS time of the span, seconds.
    pub start_s: f64,
    /// Last GPS time of the span, seconds.
    pub end_s: f64,
    inv_len: f64,
    rotation: Matrix3<f64>,
    rotation_rate: Matrix3<f64>,
    offset_m: Vector3<f64>,
    offset_rate: Vector3<f64>,
}

impl MountedPoseSpan {
    /// Whether `t_s` (GPS seconds) is inside the span.
    #[inline(always)]
    pub fn contains(&self, t_s: f64) -> bool {
        t_s >= self.start_s && t_s <= self.end_s
    }

    /// ENU position (metres) at `t_s` of a point in the sensor frame
    /// (metres); `t_s` must be inside the span.
    #[inline(always)]
    pub fn sensor_to_world(&self, t_s: f64, p_sensor: &Vector3<f64>) -> Vector3<f64> {
        let s = (t_s - self.start_s) * self.inv_len;
        self.offset_m
            + self.rotation * p_sensor
            + (self.offset_rate + self.rotation_rate * p_sensor) * s
    }
}

/// Fast pose queries on a [`PoseTrack`] at nearly sorted times: the cursor
/// remembers the intervals of the last query, so a query in the same or the
/// next interval costs no search (amortised O(1)); any other time falls back
/// to a binary search. Results are identical to [`PoseTrack::pose_at`].
#[derive(Debug, Clone)]
pub struct PoseCursor<'a> {
    track: &'a PoseTrack,
    attitude_hint: usize,
    position_hint: usize,
}

impl PoseCursor<'_> {
    /// The pose at GPS time `t_s` (seconds); see [`PoseTrack::pose_at`].
    #[inline]
    pub fn pose_at(&mut self, t_s: f64) -> std::result::Result<Pose, NoPose> {
        self.evaluate(t_s).map(|(pose, _)| pose)
    }

    /// The pose at `t_s` as `interp` gives it; see
    /// [`PoseTrack::interpolate`].
    #[inline]
    pub fn interpolate(
        &mut self,
        t_s: f64,
        interp: OrientationInterp,
    ) -> std::result::Result<InterpolatedPose, NoPose> {
        match interp {
            OrientationInterp::Slerp => self.pose_at(t_s).map(InterpolatedPose::Slerp),
            OrientationInterp::LinearBlendOfRotatedPoints => {
                let (pi, sp, ai, s) = self.locate_checked(t_s)?;
                let seg = &self.track.attitude[ai];
                Ok(InterpolatedPose::LinearBlend(BlendedPose {
                    position_enu_m: self.track.position[pi].at(sp),
                    orientation_before: UnitQuaternion::new_unchecked(seg.q0),
                    orientation_after: seg.at(1.0),
                    weight: s,
                }))
            }
        }
    }

    /// The pose from `t_s` over at most `max_len_s`, as a map linear in
    /// time ([`LinearPoseSpan`]): exact at both ends, which lie inside one
    /// attitude interval and one position interval, so that in between the
    /// pose is smooth (one SLERP arc, one cubic) and its chord is within
    /// d·φ²/8 of the arc for a point d metres from the VRP and a turn φ over
    /// the span, plus |p''|·L²/8 of position. Over 100 µs at 2π rad/s and
    /// 1 g that is 2.5 µm at 50 m. Errors as [`PoseCursor::pose_at`].
    #[inline]
    pub fn linear_span(
        &mut self,
        t_s: f64,
        max_len_s: f64,
    ) -> std::result::Result<LinearPoseSpan, NoPose> {
        let (pi, sp, ai, sa) = self.locate_checked(t_s)?;
        let track = self.track;
        let pseg = &track.position[pi];
        let aseg = &track.attitude[ai];
        let p_end_s = track.position_times.get(pi + 1).copied().unwrap_or(t_s);
        let a_end_s = track.attitude_times.get(ai + 1).copied().unwrap_or(t_s);
        let end_s = (t_s + max_len_s).min(p_end_s).min(a_end_s).min(track.end_s);
        let r0 = aseg.at(sa).to_rotation_matrix().into_inner();
        let p0 = pseg.at(sp);
        if end_s <= t_s {
            return Ok(LinearPoseSpan {
                start_s: t_s,
                end_s: t_s,
                inv_len: 0.0,
                rotation: r0,
                rotation_rate: Matrix3::zeros(),
                position_enu_m: p0,
                position_rate: Vector3::zeros(),
            });
        }
        let sp1 = sp + (end_s - t_s) * pseg.inv_dt;
        let sa1 = sa + (end_s - t_s) * aseg.inv_dt;
        let r1 = aseg.at(sa1).to_rotation_matrix().into_inner();
        let p1 = pseg.at(sp1);
        Ok(LinearPoseSpan {
            start_s: t_s,
            end_s,
            inv_len: 1.0 / (end_s - t_s),
            rotation: r0,
            rotation_rate: r1 - r0,
            position_enu_m: p0,
            position_rate: p1 - p0,
        })
    }

    #[inline(always)]
    fn evaluate(&mut self, t_s: f64) -> std::result::Result<(Pose, FixQuality), NoPose> {
        let (pi, sp, ai, sa) = self.locate_checked(t_s)?;
        let pseg = &self.track.position[pi];
        Ok((
            Pose {
                position_enu_m: pseg.at(sp),
                orientation: self.track.attitude[ai].at(sa),
            },
            pseg.quality,
        ))
    }

    /// Position interval and weight, attitude interval and weight at `t_s`.
    #[inline(always)]
    fn locate_checked(
        &mut self,
        t_s: f64,
    ) -> std::result::Result<(usize, f64, usize, f64), NoPose> {
        let track = self.track;
        if !(t_s >= track.start_s && t_s <= track.end_s) {
            return Err(NoPose::OutsideTrack);
        }
        let mut pi = locate(&track.position_times, &mut self.position_hint, t_s);
        let mut sp = (t_s - track.position_times[pi]) * track.position[pi].inv_dt;
        let status = track.position[pi].status;
        if status != IntervalStatus::Usable {
            // Exactly at a usable fix that ends a usable interval: use that.
            if sp == 0.0 && pi > 0 && track.position[pi - 1].status == IntervalStatus::Usable {
                pi -= 1;
                sp = 1.0;
            } else if status == IntervalStatus::NoFix {
                return Err(NoPose::NoFix);
            } else {
                return Err(NoPose::Gap);
            }
        }
        let mut ai = locate(&track.attitude_times, &mut self.attitude_hint, t_s);
        let mut sa = (t_s - track.attitude_times[ai]) * track.attitude[ai].inv_dt;
        if !track.attitude[ai].usable {
            if sa == 0.0 && ai > 0 && track.attitude[ai - 1].usable {
                ai -= 1;
                sa = 1.0;
            } else {
                return Err(NoPose::Gap);
            }
        }
        Ok((pi, sp, ai, sa))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn small_angle_sin_cos_matches_libm() {
        for i in -4000..=4000 {
            let x = 0.125 * i as f64 / 4000.0;
            let (s, c) = sin_cos_small(x);
            assert!(
                (s - x.sin()).abs() <= 2.0 * f64::EPSILON * x.abs().max(1e-300),
                "{x}"
            );
            assert!((c - x.cos()).abs() <= 2.0 * f64::EPSILON, "{x}");
        }
        let (s, c) = sin_cos_small(0.5);
        assert_eq!((s, c), 0.5f64.sin_cos());
    }

    #[test]
    fn locate_finds_the_interval_from_any_hint() {
        let times = [0.0, 1.0, 2.0, 3.0];
        for hint0 in 0..5 {
            for (t, want) in [(0.0, 0), (0.5, 0), (1.0, 1), (2.5, 2), (3.0, 2)] {
                let mut hint = hint0;
                assert_eq!(locate(&times, &mut hint, t), want, "t {t} hint {hint0}");
            }
        }
    }
}
