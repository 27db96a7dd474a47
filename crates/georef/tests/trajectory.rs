//! PoseTrack tests, each against a closed-form trajectory: straight lines,
//! circles at a constant yaw rate, lever arms, mounting and heading
//! offsets, gaps, fix quality, shortest-arc SLERP, Hermite on cubics, and the
//! cursor against the plain query.

use std::f64::consts::{FRAC_PI_2, PI};

use georef::geodesy::{Geodetic, LocalTangentPlane};
use georef::rig::{RequiredFix, mount_rotation};
use georef::trajectory::{
    InterpolatedPose, NoPose, OrientationInterp, PoseTrack, PositionInterp, PositionSource,
    TrackConfig,
};
use nalgebra::{UnitQuaternion, Vector3};
use sensors::records::{
    AttitudeSample, FixPosition, FixQuality, PositionFix, Timestamp, attitude_from_ned_frd_euler,
};

/// A realistic GPS time (seconds), so rounding at 1.4e9 s is exercised.
const T0: f64 = 1_400_000_000.0;

/// Deterministic pseudo-random numbers (SplitMix64).
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
}

fn base() -> Geodetic {
    Geodetic::new(50.0755, 14.4378, 250.0)
}

/// Baselines from a base at the ENU origin, any fix quality, 0.15 s gaps.
fn config() -> TrackConfig {
    let mut c = TrackConfig::new(base());
    c.position_source = PositionSource::BaselineNed { base: base() };
    c.require_fix = RequiredFix::Any;
    c.max_gap_s = 0.15;
    c
}

fn attitude(t: f64, q: UnitQuaternion<f64>) -> AttitudeSample {
    AttitudeSample {
        time: Timestamp::gps(t),
        host_receive_ns: None,
        orientation: q,
        valid: true,
        angular_rate_flu_rad_s: None,
    }
}

/// A fix of the antenna at `enu` (metres from the base), with an optional
/// ENU velocity.
fn fix(t: f64, enu: Vector3<f64>, vel_enu: Option<Vector3<f64>>) -> PositionFix {
    PositionFix {
        time: Timestamp::gps(t),
        host_receive_ns: None,
        position: FixPosition::BaselineNed {
            north_m: enu.y,
            east_m: enu.x,
            down_m: -enu.z,
        },
        quality: FixQuality::RtkFixed,
        sigma_horizontal_m: None,
        sigma_vertical_m: None,
        satellites: None,
        velocity_ned_m_s: vel_enu.map(|v| Vector3::new(v.y, v.x, -v.z)),
    }
}

/// Heading ψ (radians, clockwise from north), level.
fn heading(psi: f64) -> UnitQuaternion<f64> {
    attitude_from_ned_frd_euler(0.0, 0.0, psi)
}

fn times(start: f64, step: f64, n: usize) -> impl Iterator<Item = f64> {
    (0..n).map(move |i| start + i as f64 * step)
}

fn close(a: Vector3<f64>, b: Vector3<f64>, tol: f64) {
    assert!(
        (a - b).norm() < tol,
        "{a:?} != {b:?} (|d| = {:e})",
        (a - b).norm()
    );
}

#[test]
fn constant_velocity_straight_line_is_exact_at_any_time() {
    let v = Vector3::new(3.0, -4.0, 0.5);
    let p0 = Vector3::new(10.0, 20.0, -1.0);
    let truth = |t: f64| p0 + v * (t - T0);
    // Facing along the velocity's horizontal direction; lever arm included.
    let psi = v.x.atan2(v.y);
    let lever = Vector3::new(0.4, -0.2, 1.1);
    let q = heading(psi);
    let mut c = config();
    c.antenna_lever_arm_m = lever;
    let att: Vec<_> = times(T0, 0.01, 1001).map(|t| attitude(t, q)).collect();
    let fixes: Vec<_> = times(T0, 0.1, 101)
        .map(|t| fix(t, truth(t) + q * lever, None))
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    let mut rng = SplitMix(1);
    for _ in 0..2000 {
        let t = T0 + rng.next_f64() * 10.0;
        let pose = track.pose_at(t).unwrap();
        close(pose.position_enu_m, truth(t), 1e-9);
        assert!(pose.orientation.angle_to(&q) < 1e-12);
    }
    assert_eq!(track.stats().fixes_used, 101);
    assert_eq!(track.stats().attitude_samples, 1001);
}

/// A vehicle driving a counter-clockwise circle of radius `r` about `centre`
/// at `w` rad/s: VRP position and attitude (heading ψ = −w·t, tangent).
fn circle(
    r: f64,
    w: f64,
    centre: Vector3<f64>,
) -> impl Fn(f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
    move |t: f64| {
        let a = w * (t - T0);
        (
            centre + Vector3::new(r * a.cos(), r * a.sin(), 0.0),
            heading(-a),
        )
    }
}

#[test]
fn constant_yaw_rate_slerp_gives_the_exact_heading_at_any_time() {
    let motion = circle(20.0, 0.7, Vector3::new(5.0, -3.0, 0.0));
    let att: Vec<_> = times(T0, 0.02, 1001)
        .map(|t| attitude(t, motion(t).1))
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 201)
        .map(|t| fix(t, motion(t).0, None))
        .collect();
    let track = PoseTrack::new(&config(), &att, &fixes).unwrap();
    let mut rng = SplitMix(2);
    for _ in 0..2000 {
        let t = T0 + rng.next_f64() * 20.0;
        let pose = track.pose_at(t).unwrap();
        let err = pose.orientation.angle_to(&motion(t).1);
        assert!(err < 1e-9, "t = {t}: {err:e} rad");
        // The forward axis is tangent to the circle, counter-clockwise.
        let a = 0.7 * (t - T0);
        close(
            pose.orientation * Vector3::x(),
            Vector3::new(-a.sin(), a.cos(), 0.0),
            1e-9,
        );
    }
}

#[test]
fn circle_with_antenna_lever_arm_gives_the_vrp_circle() {
    let (r, w) = (15.0, 0.5);
    let centre = Vector3::new(0.0, 0.0, 0.0);
    let motion = circle(r, w, centre);
    // Antenna 1.2 m ahead, 0.8 m to the left (towards the centre), 1.5 m up.
    let lever = Vector3::new(1.2, 0.8, 1.5);
    let antenna_radius = ((r - 0.8) * (r - 0.8) + 1.2 * 1.2_f64).sqrt();
    let mut c = config();
    c.antenna_lever_arm_m = lever;
    let att: Vec<_> = times(T0, 0.01, 2001)
        .map(|t| attitude(t, motion(t).1))
        .collect();
    let fix_times: Vec<f64> = times(T0, 0.1, 201).collect();
    let fixes: Vec<_> = fix_times
        .iter()
        .map(|&t| {
            let (p, q) = motion(t);
            let antenna = p + q * lever;
            assert!((antenna.xy().norm() - antenna_radius).abs() < 1e-9);
            fix(t, antenna, None)
        })
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    for &t in &fix_times {
        let pose = track.pose_at(t).unwrap();
        // On the VRP circle (radius r, height 0), not the antenna's.
        assert!(
            (pose.position_enu_m.xy().norm() - r).abs() < 1e-9,
            "t = {t}"
        );
        assert!(pose.position_enu_m.z.abs() < 1e-9);
        close(pose.position_enu_m, motion(t).0, 1e-9);
    }
    // The trajectory samples hold the same points at the fix times.
    let samples = track.samples();
    let at_fixes = samples
        .iter()
        .filter(|s| fix_times.contains(&s.time_s))
        .inspect(|s| close(s.pose.position_enu_m, motion(s.time_s).0, 1e-9))
        .count();
    assert_eq!(at_fixes, fix_times.len());
}

#[test]
fn lever_arm_is_rotated_by_the_attitude() {
    let antenna = Vector3::new(100.0, 200.0, 3.0);
    let cases = [
        // Facing east, level: forward is east.
        (
            heading(FRAC_PI_2),
            Vector3::new(2.0, 0.0, 1.0),
            Vector3::new(2.0, 0.0, 1.0),
        ),
        // Facing north, nose up 30°: forward is (0, cos 30°, sin 30°).
        (
            attitude_from_ned_frd_euler(0.0, 30f64.to_radians(), 0.0),
            Vector3::new(1.0, 0.0, 0.0),
            Vector3::new(0.0, 30f64.to_radians().cos(), 30f64.to_radians().sin()),
        ),
        // Facing north, rolled 90° right side down: left is up.
        (
            attitude_from_ned_frd_euler(FRAC_PI_2, 0.0, 0.0),
            Vector3::new(0.0, 1.0, 0.0),
            Vector3::new(0.0, 0.0, 1.0),
        ),
    ];
    for (q, lever, lever_enu) in cases {
        let mut c = config();
        c.antenna_lever_arm_m = lever;
        let att: Vec<_> = times(T0, 0.01, 11).map(|t| attitude(t, q)).collect();
        let fixes: Vec<_> = times(T0, 0.1, 2).map(|t| fix(t, antenna, None)).collect();
        let track = PoseTrack::new(&c, &att, &fixes).unwrap();
        let pose = track.pose_at(T0 + 0.05).unwrap();
        close(pose.position_enu_m, antenna - lever_enu, 1e-12);
    }
}

#[test]
fn heading_offset_of_3_degrees_turns_forward_3_degrees_clockwise() {
    let mut c = config();
    c.heading_offset_deg = 3.0;
    let att: Vec<_> = times(T0, 0.01, 11)
        .map(|t| attitude(t, heading(0.0)))
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 2)
        .map(|t| fix(t, Vector3::zeros(), None))
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    let pose = track.pose_at(T0 + 0.05).unwrap();
    let d = 3f64.to_radians();
    // Clockwise from north seen from above: towards east.
    close(
        pose.orientation * Vector3::x(),
        Vector3::new(d.sin(), d.cos(), 0.0),
        1e-12,
    );
    let angles = pose.attitude_angles();
    assert!((angles.heading_deg - 3.0).abs() < 1e-9, "{angles:?}");
    // And added to any reported heading: 350° + 3° = 353°.
    let att: Vec<_> = times(T0, 0.01, 11)
        .map(|t| attitude(t, heading(350f64.to_radians())))
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    let h = track.pose_at(T0).unwrap().attitude_angles().heading_deg;
    assert!((h - 353.0).abs() < 1e-9, "{h}");
}

#[test]
fn imu_mounted_upside_down_gives_the_vehicle_attitude_back() {
    let mut c = config();
    c.imu_mount = UnitQuaternion::from_rotation_matrix(&mount_rotation([180.0, 0.0, 0.0]));
    // The thesis's case: a level, north-facing vehicle; the upside-down IMU
    // reports roll = π.
    let reported = attitude_from_ned_frd_euler(PI, 0.0, 0.0);
    let att: Vec<_> = times(T0, 0.01, 11).map(|t| attitude(t, reported)).collect();
    let fixes: Vec<_> = times(T0, 0.1, 2)
        .map(|t| fix(t, Vector3::zeros(), None))
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    let q = track.pose_at(T0 + 0.03).unwrap().orientation;
    close(q * Vector3::x(), Vector3::y(), 1e-12); // forward = north
    close(q * Vector3::z(), Vector3::z(), 1e-12); // up = up

    // Any vehicle attitude: the IMU reports q_vehicle · R_mount.
    let mount = c.imu_mount;
    let vehicle = attitude_from_ned_frd_euler(0.1, -0.2, 2.0);
    let att: Vec<_> = times(T0, 0.01, 11)
        .map(|t| attitude(t, vehicle * mount))
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    let q = track.pose_at(T0 + 0.03).unwrap().orientation;
    assert!(q.angle_to(&vehicle) < 1e-12);
    let a = track.pose_at(T0).unwrap().attitude_angles();
    assert!((a.roll_deg - 0.1f64.to_degrees()).abs() < 1e-9, "{a:?}");
    assert!((a.pitch_deg + 0.2f64.to_degrees()).abs() < 1e-9, "{a:?}");
    assert!((a.heading_deg - 2.0f64.to_degrees()).abs() < 1e-9, "{a:?}");
}

#[test]
fn no_pose_across_a_gap_and_a_pose_just_inside() {
    // Attitude at 100 Hz with 0.25 s missing after T0 + 1.0; fixes at 10 Hz
    // with the fix at T0 + 2.0 missing (0.2 s apart); max_gap 0.15 s.
    let att: Vec<_> = times(T0, 0.01, 101)
        .chain(times(T0 + 1.25, 0.01, 176))
        .map(|t| attitude(t, heading(0.3)))
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 30)
        .filter(|t| (t - (T0 + 2.0)).abs() > 1e-3)
        .map(|t| fix(t, Vector3::new(t - T0, 0.0, 0.0), None))
        .collect();
    let track = PoseTrack::new(&config(), &att, &fixes).unwrap();
    // Attitude gap.
    assert!(track.pose_at(T0 + 1.0 - 1e-6).is_ok());
    assert!(track.pose_at(T0 + 1.0).is_ok());
    assert_eq!(track.pose_at(T0 + 1.0 + 1e-6), Err(NoPose::Gap));
    assert_eq!(track.pose_at(T0 + 1.125), Err(NoPose::Gap));
    assert_eq!(track.pose_at(T0 + 1.25 - 1e-6), Err(NoPose::Gap));
    assert!(track.pose_at(T0 + 1.25).is_ok());
    // Position gap.
    assert!(track.pose_at(T0 + 1.9).is_ok());
    assert_eq!(track.pose_at(T0 + 1.9 + 1e-6), Err(NoPose::Gap));
    assert_eq!(track.pose_at(T0 + 2.0), Err(NoPose::Gap));
    assert!(track.pose_at(T0 + 2.1).is_ok());
    // Intervals of exactly 0.1 s (rounded at 1.4e9 s) are not gaps at 0.1 s.
    let mut c = config();
    c.max_gap_s = 0.1;
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    let pose = track.pose_at(T0 + 0.55).unwrap();
    close(pose.position_enu_m, Vector3::new(0.55, 0.0, 0.0), 1e-6);
}

#[test]
fn fixes_below_the_required_quality_give_no_pose() {
    let att: Vec<_> = times(T0, 0.01, 201)
        .map(|t| attitude(t, heading(0.0)))
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 21)
        .enumerate()
        .map(|(i, t)| {
            let mut f = fix(t, Vector3::new(t - T0, 0.0, 0.0), None);
            f.quality = match i {
                5..=8 => FixQuality::Spp,
                12 => FixQuality::RtkFloat,
                _ => FixQuality::RtkFixed,
            };
            f
        })
        .collect();
    let mut c = config();
    c.require_fix = RequiredFix::RtkFixed;
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    assert_eq!(track.stats().fixes_below_quality, 5);
    assert_eq!(track.stats().fixes_used, 16);
    assert!(track.pose_at(T0 + 0.4).is_ok());
    for t in [0.41, 0.5, 0.65, 0.8, 0.89, 1.15, 1.25] {
        assert_eq!(track.pose_at(T0 + t), Err(NoPose::NoFix), "t = {t}");
    }
    assert!(track.pose_at(T0 + 0.95).is_ok());
    assert!(track.pose_at(T0 + 1.05).is_ok());
    // Float is enough for rtk-float, SPP still is not.
    c.require_fix = RequiredFix::RtkFloat;
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    assert!(track.pose_at(T0 + 1.25).is_ok());
    assert_eq!(track.pose_at(T0 + 0.65), Err(NoPose::NoFix));
    // The trajectory samples report the worse quality of the two fixes.
    let worst_at_1_15 = track
        .samples()
        .into_iter()
        .find(|s| (s.time_s - (T0 + 1.15)).abs() < 1e-6)
        .unwrap()
        .fix_quality;
    assert_eq!(worst_at_1_15, FixQuality::RtkFloat);
    c.require_fix = RequiredFix::Any;
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    assert!(track.pose_at(T0 + 0.65).is_ok());
}

#[test]
fn outside_the_track_there_is_no_pose() {
    // Attitude from T0 to T0 + 2, fixes from T0 + 0.5 to T0 + 3.
    let att: Vec<_> = times(T0, 0.01, 201)
        .map(|t| attitude(t, heading(0.0)))
        .collect();
    let fixes: Vec<_> = times(T0 + 0.5, 0.1, 26)
        .map(|t| fix(t, Vector3::zeros(), None))
        .collect();
    let track = PoseTrack::new(&config(), &att, &fixes).unwrap();
    assert_eq!(track.start_s(), T0 + 0.5);
    assert_eq!(track.end_s(), T0 + 2.0);
    for t in [
        T0 - 10.0,
        T0,
        T0 + 0.5 - 1e-6,
        T0 + 2.0 + 1e-6,
        T0 + 2.5,
        f64::NAN,
        f64::INFINITY,
    ] {
        assert_eq!(track.pose_at(t), Err(NoPose::OutsideTrack), "t = {t}");
        assert_eq!(
            track.cursor().pose_at(t),
            Err(NoPose::OutsideTrack),
            "t = {t}"
        );
    }
    assert!(track.pose_at(T0 + 0.5).is_ok());
    assert!(track.pose_at(T0 + 2.0).is_ok());
    // Fewer than two samples is an error, not an empty track.
    assert!(PoseTrack::new(&config(), &att[..1], &fixes).is_err());
    assert!(PoseTrack::new(&config(), &att, &fixes[..1]).is_err());
    // No overlap at all is an error.
    let late: Vec<_> = times(T0 + 10.0, 0.1, 5)
        .map(|t| fix(t, Vector3::zeros(), None))
        .collect();
    assert!(PoseTrack::new(&config(), &att, &late).is_err());
}

#[test]
fn slerp_takes_the_shortest_arc_across_sign_flips() {
    // A slow yaw; every other sample stored with the opposite sign (q and −q
    // are the same rotation), as devices and filters do.
    let w = 0.4;
    let att: Vec<_> = times(T0, 0.01, 101)
        .enumerate()
        .map(|(i, t)| {
            let q = heading(w * (t - T0));
            let q = if i % 2 == 1 {
                UnitQuaternion::new_unchecked(-q.into_inner())
            } else {
                q
            };
            attitude(t, q)
        })
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 11)
        .map(|t| fix(t, Vector3::zeros(), None))
        .collect();
    let track = PoseTrack::new(&config(), &att, &fixes).unwrap();
    for k in 0..100 {
        let t = T0 + (k as f64 + 0.5) * 0.01;
        let q = track.pose_at(t).unwrap().orientation;
        let err = q.angle_to(&heading(w * (t - T0)));
        assert!(err < 1e-9, "t = {t}: {err:e} rad");
    }
}

#[test]
fn hermite_reproduces_a_cubic_trajectory_exactly_where_linear_does_not() {
    let a = Vector3::new(1.0, -2.0, 0.5);
    let b = Vector3::new(4.0, 1.5, -0.2);
    let c2 = Vector3::new(-0.8, 0.6, 0.05);
    let d = Vector3::new(0.11, -0.07, 0.01);
    let p = |t: f64| {
        let x = t - T0;
        a + b * x + c2 * (x * x) + d * (x * x * x)
    };
    let v = |t: f64| {
        let x = t - T0;
        b + c2 * (2.0 * x) + d * (3.0 * x * x)
    };
    let att: Vec<_> = times(T0, 0.01, 1001)
        .map(|t| attitude(t, heading(0.0)))
        .collect();
    let fixes: Vec<_> = times(T0, 0.2, 51)
        .map(|t| fix(t, p(t), Some(v(t))))
        .collect();
    let mut c = config();
    c.max_gap_s = 0.25;
    c.position_interp = PositionInterp::CubicHermite;
    let hermite = PoseTrack::new(&c, &att, &fixes).unwrap();
    c.position_interp = PositionInterp::Linear;
    let linear = PoseTrack::new(&c, &att, &fixes).unwrap();
    let mut rng = SplitMix(3);
    let mut worst_linear = 0.0_f64;
    for _ in 0..2000 {
        let t = T0 + rng.next_f64() * 10.0;
        close(hermite.pose_at(t).unwrap().position_enu_m, p(t), 1e-9);
        worst_linear = worst_linear.max((linear.pose_at(t).unwrap().position_enu_m - p(t)).norm());
    }
    assert!(worst_linear > 1e-3, "linear error {worst_linear}");
    // Without velocities Hermite falls back to linear.
    let no_vel: Vec<_> = times(T0, 0.2, 51).map(|t| fix(t, p(t), None)).collect();
    c.position_interp = PositionInterp::CubicHermite;
    let fallback = PoseTrack::new(&c, &att, &no_vel).unwrap();
    let t = T0 + 3.1;
    assert_eq!(fallback.pose_at(t), linear.pose_at(t));
}

#[test]
fn hermite_with_lever_arm_uses_the_vrp_velocity() {
    // A circle with the antenna off-centre: the antenna's velocity is not
    // the VRP's; Hermite on the VRP must beat linear by far.
    let (r, w) = (10.0, 0.8);
    let motion = circle(r, w, Vector3::zeros());
    let lever = Vector3::new(1.5, -0.7, 1.0);
    let vrp_vel = |t: f64| {
        let a = w * (t - T0);
        Vector3::new(-r * w * a.sin(), r * w * a.cos(), 0.0)
    };
    let omega = Vector3::new(0.0, 0.0, w);
    let att: Vec<_> = times(T0, 0.01, 1001)
        .map(|t| attitude(t, motion(t).1))
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 101)
        .map(|t| {
            let (p, q) = motion(t);
            let arm = q * lever;
            fix(t, p + arm, Some(vrp_vel(t) + omega.cross(&arm)))
        })
        .collect();
    let mut c = config();
    c.antenna_lever_arm_m = lever;
    c.position_interp = PositionInterp::CubicHermite;
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    // Hermite error on a circle, h = w·dt: r·h⁴/384 ≈ 1.07e-6 m midway;
    // linear is off by r·(1 − cos(h/2)) ≈ 8 mm there.
    c.position_interp = PositionInterp::Linear;
    let linear = PoseTrack::new(&c, &att, &fixes).unwrap();
    let h = w * 0.1;
    for k in 0..100 {
        let t = T0 + (k as f64 + 0.5) * 0.1;
        close(
            track.pose_at(t).unwrap().position_enu_m,
            motion(t).0,
            r * h.powi(4) / 384.0 * 1.01,
        );
        let linear_err = (linear.pose_at(t).unwrap().position_enu_m - motion(t).0).norm();
        assert!(
            (linear_err - r * (1.0 - (h / 2.0).cos())).abs() < 1e-4,
            "{linear_err}"
        );
    }
}

#[test]
fn linear_blend_of_rotated_points_is_off_by_d_times_one_minus_cos_half_alpha() {
    // Two samples 20° of yaw apart, 0.1 s; a point 50 m ahead.
    let alpha = 20f64.to_radians();
    let att = vec![
        attitude(T0, heading(0.0)),
        attitude(T0 + 0.1, heading(alpha)),
    ];
    let fixes: Vec<_> = times(T0, 0.1, 2)
        .map(|t| fix(t, Vector3::zeros(), None))
        .collect();
    let track = PoseTrack::new(&config(), &att, &fixes).unwrap();
    let d = 50.0;
    let p = Vector3::new(d, 0.0, 0.0);
    let mid = T0 + 0.05;
    let slerp = track.interpolate(mid, OrientationInterp::Slerp).unwrap();
    let blend = track
        .interpolate(mid, OrientationInterp::LinearBlendOfRotatedPoints)
        .unwrap();
    assert!(matches!(slerp, InterpolatedPose::Slerp(_)));
    let InterpolatedPose::LinearBlend(b) = blend else {
        panic!("not a blend")
    };
    assert!((b.weight - 0.5).abs() < 1e-6);
    let exact = Vector3::new(d * (alpha / 2.0).sin(), d * (alpha / 2.0).cos(), 0.0);
    close(slerp.vehicle_to_world(&p), exact, 1e-9);
    let err = (blend.vehicle_to_world(&p) - exact).norm();
    let expected = d * (1.0 - (alpha / 2.0).cos());
    assert!((err - expected).abs() < 1e-5, "{err} vs {expected}");
    // At the samples both agree.
    for t in [T0, T0 + 0.1] {
        let a = track.interpolate(t, OrientationInterp::Slerp).unwrap();
        let b = track
            .interpolate(t, OrientationInterp::LinearBlendOfRotatedPoints)
            .unwrap();
        close(a.vehicle_to_world(&p), b.vehicle_to_world(&p), 1e-9);
    }
}

#[test]
fn geodetic_fixes_are_placed_in_the_tangent_plane() {
    let origin = base();
    let ltp = LocalTangentPlane::new(origin);
    let mut c = TrackConfig::new(origin);
    c.require_fix = RequiredFix::Any;
    let truth = |t: f64| Vector3::new(500.0 + 10.0 * (t - T0), -300.0, 12.0);
    let att: Vec<_> = times(T0, 0.01, 101)
        .map(|t| attitude(t, heading(0.0)))
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 11)
        .map(|t| {
            let g = ltp.enu_to_geodetic(&truth(t));
            let mut f = fix(t, Vector3::zeros(), None);
            f.position = FixPosition::Geodetic {
                lat_deg: g.lat_deg,
                lon_deg: g.lon_deg,
                height_m: g.height_m,
            };
            f
        })
        .collect();
    // Baselines mixed in are ignored in geodetic mode.
    let mut all = fixes.clone();
    all.push(fix(T0 + 0.05, Vector3::new(1e3, 1e3, 1e3), None));
    let track = PoseTrack::new(&c, &att, &all).unwrap();
    assert_eq!(track.stats().fixes_other_kind, 1);
    for t in [T0, T0 + 0.05, T0 + 0.37, T0 + 1.0] {
        close(track.pose_at(t).unwrap().position_enu_m, truth(t), 1e-6);
    }
}

#[test]
fn baseline_from_a_base_away_from_the_origin() {
    // Base 1 km north-east of the ENU origin: a zero baseline is the base.
    let origin = base();
    let ltp = LocalTangentPlane::new(origin);
    let base_enu = Vector3::new(700.0, 700.0, 5.0);
    let base_geo = ltp.enu_to_geodetic(&base_enu);
    let mut c = config();
    c.position_source = PositionSource::BaselineNed { base: base_geo };
    let att: Vec<_> = times(T0, 0.01, 11)
        .map(|t| attitude(t, heading(0.0)))
        .collect();
    let fixes: Vec<_> = times(T0, 0.1, 2)
        .map(|t| fix(t, Vector3::new(0.0, 0.0, 0.0), None))
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    close(track.pose_at(T0).unwrap().position_enu_m, base_enu, 1e-6);
    // 100 m up from that base is 100 m along the base's normal.
    let up = LocalTangentPlane::new(base_geo).enu_to_ecef(&Vector3::new(0.0, 0.0, 100.0));
    let fixes: Vec<_> = times(T0, 0.1, 2)
        .map(|t| fix(t, Vector3::new(0.0, 0.0, 100.0), None))
        .collect();
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    close(
        track.pose_at(T0).unwrap().position_enu_m,
        ltp.ecef_to_enu(&up),
        1e-6,
    );
}

#[test]
fn cursor_gives_identical_results_to_pose_at_in_any_order() {
    // A wobbling, turning vehicle with gaps and rejected fixes.
    let mut rng = SplitMix(4);
    let mut t = T0;
    let mut att = Vec::new();
    for i in 0..3000 {
        let step = if i % 700 == 699 {
            0.3
        } else {
            0.005 + 0.01 * rng.next_f64()
        };
        t += step;
        let x = t - T0;
        let q = attitude_from_ned_frd_euler(0.1 * (3.0 * x).sin(), 0.05 * x.cos(), 0.9 * x);
        att.push(attitude(t, q));
    }
    let end = t;
    let mut fixes = Vec::new();
    let mut t = T0;
    let mut i = 0;
    while t < end {
        let x = t - T0;
        let mut f = fix(t, Vector3::new(x.sin() * 30.0, x * 2.0, 0.1 * x), None);
        if i % 50 == 25 {
            f.quality = FixQuality::Spp;
        }
        fixes.push(f);
        t += if i % 97 == 96 { 0.4 } else { 0.1 };
        i += 1;
    }
    let mut c = config();
    c.require_fix = RequiredFix::RtkFloat;
    c.antenna_lever_arm_m = Vector3::new(0.5, 0.2, 1.0);
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();

    let mut queries: Vec<f64> = (0..20_000)
        .map(|_| T0 - 1.0 + rng.next_f64() * (end - T0 + 2.0))
        .collect();
    let check = |queries: &[f64]| {
        let mut cursor = track.cursor();
        let mut outcomes = [0usize; 4];
        for &q in queries {
            let a = cursor.pose_at(q);
            assert_eq!(a, track.pose_at(q), "t = {q}");
            outcomes[match a {
                Ok(_) => 0,
                Err(NoPose::OutsideTrack) => 1,
                Err(NoPose::Gap) => 2,
                Err(NoPose::NoFix) => 3,
            }] += 1;
            for interp in [
                OrientationInterp::Slerp,
                OrientationInterp::LinearBlendOfRotatedPoints,
            ] {
                assert_eq!(cursor.interpolate(q, interp), track.interpolate(q, interp));
            }
        }
        // Every outcome occurs.
        assert!(outcomes.iter().all(|&n| n > 0), "{outcomes:?}");
    };
    check(&queries);
    queries.sort_by(f64::total_cmp);
    check(&queries);
}

#[test]
fn config_from_a_rig_file() {
    let text = r#"
[imu]
mount_rpy_deg = [180.0, 0.0, 0.0]
heading_offset_deg = 3.0

[gnss]
position = "baseline"
base_llh = [50.0755, 14.4378, 250.0]
antenna_lever_arm_m = [0.5, 0.0, 1.5]
require_fix = "rtk-float"

[time]
max_gap_s = 0.25
"#;
    let rig = georef::rig::Rig::from_toml_str(text, "rig.toml").unwrap();
    let c = TrackConfig::from_rig(&rig, base()).unwrap();
    assert_eq!(
        c.position_source,
        PositionSource::BaselineNed { base: base() }
    );
    assert_eq!(c.antenna_lever_arm_m, Vector3::new(0.5, 0.0, 1.5));
    assert_eq!(c.heading_offset_deg, 3.0);
    assert_eq!(c.max_gap_s, 0.25);
    assert_eq!(c.require_fix, RequiredFix::RtkFloat);
    assert_eq!(c.position_interp, PositionInterp::Linear);
    close(c.imu_mount * Vector3::z(), -Vector3::z(), 1e-12);
    assert_eq!(c.tangent_plane.origin(), base());
}

#[test]
fn a_1_hz_receiver_is_not_all_gaps_but_a_missing_second_still_is() {
    // max_gap_s 0.1 s (the rig default) with fixes 1 s apart: the stream's
    // own nominal interval sets the limit (1.5 s), so only the 3 s hole is a gap.
    let att: Vec<_> = times(T0, 0.01, 1001)
        .map(|t| attitude(t, heading(0.0)))
        .collect();
    let fixes: Vec<_> = [0.0, 1.0, 2.0, 3.0, 6.0, 7.0, 8.0, 9.0, 10.0]
        .iter()
        .map(|dt| fix(T0 + dt, Vector3::new(*dt, 0.0, 0.0), None))
        .collect();
    let mut c = config();
    c.max_gap_s = 0.1;
    let track = PoseTrack::new(&c, &att, &fixes).unwrap();
    close(
        track.pose_at(T0 + 1.5).unwrap().position_enu_m,
        Vector3::new(1.5, 0.0, 0.0),
        1e-9,
    );
    assert_eq!(track.pose_at(T0 + 4.5), Err(NoPose::Gap));
    assert!(track.pose_at(T0 + 8.5).is_ok());
}

#[test]
fn linear_pose_spans_stay_within_micrometres_of_the_exact_pose() {
    // A vehicle spinning at 2π rad/s on a 0.8 m circle with a noisy IMU
    // (the angular rate jumps at every sample): spans never cross a sample,
    // so inside one the pose is one smooth arc.
    let w = std::f64::consts::TAU;
    let motion = circle(0.8, w, Vector3::new(1.0, 2.0, 0.0));
    let mut rng = SplitMix(9);
    let att: Vec<_> = times(T0, 0.01, 301)
        .map(|t| {
            let jitter = UnitQuaternion::from_euler_angles(
                0.004 * (rng.next_f64() - 0.5),
                0.004 * (rng.next_f64() - 0.5),
                0.01 * (rng.next_f64() - 0.5),
            );
            attitude(t, motion(t).1 * jitter)
        })
        .collect();
    let fixes: Vec<_> = times(T0, 0.05, 61)
        .map(|t| fix(t, motion(t).0, None))
        .collect();
    let track = PoseTrack::new(&config(), &att, &fixes).unwrap();
    let mut exact = track.cursor();
    let mut spans = track.cursor();
    let point = Vector3::new(40.0, -25.0, 3.0); // 47 m from the VRP
    let mut span = None;
    let mut worst = 0.0f64;
    let mount = UnitQuaternion::from_euler_angles(0.3, -1.2, 2.0)
        .to_rotation_matrix()
        .into_inner();
    let lever = Vector3::new(0.4, -0.2, 1.7);
    let sensor_point = Vector3::new(-12.0, 30.0, -4.0);
    let mut worst_mounted = 0.0f64;
    let mut t = T0 + 0.000_3;
    while t < T0 + 2.9 {
        let s = match span {
            Some(s) if georef::trajectory::LinearPoseSpan::contains(&s, t) => s,
            _ => {
                let s = spans.linear_span(t, 1e-4).unwrap();
                span = Some(s);
                s
            }
        };
        assert!(s.end_s - s.start_s <= 1e-4 + 1e-12);
        let a = s.vehicle_to_world(t, &point);
        let b = exact.pose_at(t).unwrap().vehicle_to_world(&point);
        worst = worst.max((a - b).norm());
        // The mounting folded into the span: the same map up to rounding.
        let c = s.mounted(&mount, &lever).sensor_to_world(t, &sensor_point);
        worst_mounted =
            worst_mounted.max((c - s.vehicle_to_world(t, &(mount * sensor_point + lever))).norm());
        // An identity mounting, taken without the products.
        let level = s
            .mounted(&nalgebra::Matrix3::identity(), &lever)
            .sensor_to_world(t, &sensor_point);
        worst_mounted =
            worst_mounted.max((level - s.vehicle_to_world(t, &(sensor_point + lever))).norm());
        t += 2.304e-6 * 7.0;
    }
    // d·φ²/8 with φ the turn over 100 µs: 2π rad/s plus the jitter's
    // ±0.5 rad/s between samples.
    let phi = (w + 1.0) * 1e-4;
    let bound = point.norm() * phi * phi / 8.0;
    println!(
        "linear spans: worst {:.3} µm at 47 m (bound {:.3} µm)",
        worst * 1e6,
        bound * 1e6
    );
    assert!(worst < bound, "{worst} m");
    assert!(worst_mounted < 1e-11, "{worst_mounted} m");
    // Outside the track or across a gap, a span is refused as a pose is.
    assert_eq!(spans.linear_span(T0 - 1.0, 1e-4), Err(NoPose::OutsideTrack));
}
