//! Motion models: closed paths return to their start, speed is constant,
//! heading follows the velocity.

use nalgebra::Vector3;
use simulate::motion::{Path, Trajectory, Vibration};
use std::f64::consts::PI;

fn drive(path: Path, speed: f64) -> Trajectory {
    Trajectory {
        path,
        speed_m_s: speed,
        start_offset_m: 0.0,
        vibration: Vibration::default(),
        parked_forward: None,
    }
}

/// Speed from finite differences, the analytic velocity, and the heading.
fn check_kinematics(t: &Trajectory, times: impl Iterator<Item = f64>) {
    let h = 1e-5;
    for tau in times {
        let p = t.pose(tau);
        let fd = (t.pose(tau + h).position - t.pose(tau - h).position) / (2.0 * h);
        assert!(
            (fd.norm() - t.speed_m_s).abs() < 1e-4,
            "speed {} at {tau}",
            fd.norm()
        );
        assert!((fd - p.velocity).norm() < 1e-4, "velocity at {tau}");
        let forward = p.orientation * Vector3::x();
        assert!(
            (forward - p.velocity.normalize()).norm() < 1e-9,
            "heading at {tau}"
        );
        // No vibration: the body's left axis stays horizontal (no roll).
        assert!((p.orientation * Vector3::y()).z.abs() < 1e-9);
    }
}

#[test]
fn figure_eight_returns_to_start_through_the_crossing() {
    let (r, v) = (12.0, 5.0);
    let start = Vector3::new(3.0, -2.0, 0.5);
    let t = drive(Path::figure_eight(start, Vector3::y(), r), v);
    let lap = 4.0 * PI * r / v;
    for tau in [0.0, lap / 2.0, lap, 2.0 * lap] {
        let p = t.pose(tau);
        assert!(
            (p.position - start).norm() < 1e-9,
            "at {tau}: {:?}",
            p.position
        );
        assert!((p.velocity.normalize() - Vector3::y()).norm() < 1e-9);
    }
    // A quarter lap: the far side of the left loop, 2r to the west.
    let p = t.pose(lap / 4.0);
    assert!((p.position - (start + Vector3::new(-2.0 * r, 0.0, 0.0))).norm() < 1e-9);
    // Three quarters: the far side of the right loop.
    let p = t.pose(3.0 * lap / 4.0);
    assert!((p.position - (start + Vector3::new(2.0 * r, 0.0, 0.0))).norm() < 1e-9);
    check_kinematics(&t, (0..200).map(|k| k as f64 * lap / 173.0));
}

#[test]
fn circle_keeps_its_radius() {
    let r = 7.5;
    let t = drive(Path::circle(Vector3::zeros(), Vector3::x(), r, false), 3.0);
    // Turning right from heading east: the centre is south.
    let centre = Vector3::new(0.0, -r, 0.0);
    for k in 0..100 {
        let p = t.pose(k as f64 * 0.37);
        assert!(((p.position - centre).norm() - r).abs() < 1e-9);
    }
    check_kinematics(&t, (0..50).map(|k| k as f64 * 0.29));
}

#[test]
fn straight_line_and_parked() {
    let dir = Vector3::new(1.0, 1.0, 0.0).normalize();
    let t = drive(Path::line(Vector3::new(1.0, 2.0, 0.0), dir), 4.0);
    let p = t.pose(2.5);
    assert!((p.position - (Vector3::new(1.0, 2.0, 0.0) + dir * 10.0)).norm() < 1e-12);
    check_kinematics(&t, (0..10).map(f64::from));
    let parked = Trajectory {
        speed_m_s: 0.0,
        parked_forward: Some(Vector3::y()),
        ..t.clone()
    };
    for tau in [0.0, 1.0, 100.0] {
        let p = parked.pose(tau);
        assert_eq!(p.position, Vector3::new(1.0, 2.0, 0.0));
        assert!((p.orientation * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert_eq!(p.velocity, Vector3::zeros());
    }
}

#[test]
fn waypoints_round_corners_at_constant_speed() {
    let pts = [
        Vector3::new(0.0, 0.0, 0.0),
        Vector3::new(20.0, 0.0, 0.0),
        Vector3::new(20.0, 20.0, 2.0),
        Vector3::new(0.0, 20.0, 2.0),
    ];
    let path = Path::waypoints(&pts, 4.0).unwrap();
    // Two corners of ~90°: each cuts 2·r·tan(θ/2) and adds r·θ.
    let l1 = 20.0;
    let l2 = (400.0f64 + 4.0).sqrt();
    let l3 = 20.0;
    let d1 = Vector3::x();
    let d2 = (pts[2] - pts[1]).normalize();
    let d3 = -Vector3::x();
    let corner = |a: Vector3<f64>, b: Vector3<f64>| {
        let th = a.dot(&b).acos();
        4.0 * th - 2.0 * 4.0 * (th / 2.0).tan()
    };
    let expected = l1 + l2 + l3 + corner(d1, d2) + corner(d2, d3);
    assert!(
        (path.length() - expected).abs() < 1e-9,
        "{} vs {expected}",
        path.length()
    );
    let t = drive(path.clone(), 5.0);
    check_speed_and_tangent(&t, path.length() / 5.0);
    // The path starts at the first point and ends at the last.
    assert!((t.pose(0.0).position - pts[0]).norm() < 1e-12);
    assert!((t.pose(path.length() / 5.0).position - pts[3]).norm() < 1e-9);
    // Continuous everywhere (no jumps between pieces).
    let mut prev = t.pose(0.0).position;
    for k in 1..=10_000 {
        let p = t.pose(k as f64 * path.length() / 5.0 / 10_000.0).position;
        assert!((p - prev).norm() < 5.0 * path.length() / 5.0 / 10_000.0 * 1.0001);
        prev = p;
    }
    assert!(Path::waypoints(&pts[..1], 4.0).is_none());
}

fn check_speed_and_tangent(t: &Trajectory, end: f64) {
    let h = 1e-5;
    for k in 0..400 {
        let tau = k as f64 * end / 400.0 + 1e-3;
        let p = t.pose(tau);
        let fd = (t.pose(tau + h).position - t.pose(tau - h).position) / (2.0 * h);
        assert!((fd.norm() - t.speed_m_s).abs() < 1e-4, "speed at {tau}");
        assert!(
            (p.orientation * Vector3::x() - fd.normalize()).norm() < 1e-4,
            "heading at {tau}"
        );
    }
}

#[test]
fn vibration_rolls_and_pitches_sinusoidally() {
    let t = Trajectory {
        vibration: Vibration {
            roll_amplitude_rad: 0.05,
            pitch_amplitude_rad: 0.02,
            angular_frequency_rad_s: 2.0 * PI,
            pitch_phase_rad: PI / 2.0,
        },
        ..drive(Path::line(Vector3::zeros(), Vector3::x()), 1.0)
    };
    // At τ = 0.25 s (ωτ = π/2): full roll, no pitch.
    let q = t.pose(0.25).orientation;
    let left = q * Vector3::y();
    assert!((left.z - 0.05f64.sin()).abs() < 1e-12, "{left:?}"); // right side down = left up
    assert!((q * Vector3::x()).z.abs() < 1e-12);
    // At τ = 0: full nose-up pitch, no roll.
    let q = t.pose(0.0).orientation;
    assert!(((q * Vector3::x()).z - 0.02f64.sin()).abs() < 1e-12);
    assert!((q * Vector3::y()).z.abs() < 1e-12);
    // The body rate about forward at τ = 0 is A·ω.
    let w = t.angular_rate_flu(0.0);
    assert!((w.x - 0.05 * 2.0 * PI).abs() < 1e-4, "{w:?}");
}
