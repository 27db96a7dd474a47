//! Vehicle motion: an analytic path driven at constant speed, with the
//! heading along the velocity (a car) and optional roll/pitch vibration.
//!
//! Paths are chains of straight segments and circular arcs, so the position,
//! velocity and orientation at any time have closed forms. Times are seconds
//! since the start of the simulation (`τ = t_gps − t_start`).

use nalgebra::{UnitQuaternion, Vector3};

/// The true state of the vehicle reference point (VRP) at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    /// VRP position, ENU metres.
    pub position: Vector3<f64>,
    /// VRP velocity, ENU m/s.
    pub velocity: Vector3<f64>,
    /// Orientation of the vehicle FLU body in ENU (`v_enu = q · v_flu`).
    pub orientation: UnitQuaternion<f64>,
}

impl Pose {
    /// A vehicle-frame (FLU) point in the world (ENU), metres.
    pub fn to_world(&self, v_vehicle: &Vector3<f64>) -> Vector3<f64> {
        self.position + self.orientation * v_vehicle
    }
}

/// One piece of a path, traversed from its start over `length` metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum PathPiece {
    /// A straight segment.
    Line {
        /// Start, ENU metres.
        start: Vector3<f64>,
        /// Unit direction.
        direction: Vector3<f64>,
        /// Length, metres (may be infinite for the last piece of a line).
        length: f64,
    },
    /// A circular arc starting at `start` heading along `tangent`, turning
    /// towards `inward` (unit, ⟂ tangent) with radius `radius`.
    Arc {
        /// Start, ENU metres.
        start: Vector3<f64>,
        /// Unit tangent at the start.
        tangent: Vector3<f64>,
        /// Unit vector from the start towards the centre.
        inward: Vector3<f64>,
        /// Radius, metres.
        radius: f64,
        /// Length along the arc, metres (radius × turned angle).
        length: f64,
    },
}

impl PathPiece {
    fn length(&self) -> f64 {
        match self {
            PathPiece::Line { length, .. } | PathPiece::Arc { length, .. } => *length,
        }
    }

    /// Position and unit tangent at arc length `s` from the piece's start
    /// (beyond the ends: extended along the end tangent).
    fn at(&self, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        match *self {
            PathPiece::Line {
                start, direction, ..
            } => (start + direction * s, direction),
            PathPiece::Arc {
                start,
                tangent,
                inward,
                radius,
                length,
            } => {
                if s > length {
                    let (p, d) = self.at(length);
                    return (p + d * (s - length), d);
                }
                if s < 0.0 {
                    return (start + tangent * s, tangent);
                }
                let a = s / radius;
                let (sa, ca) = a.sin_cos();
                let centre = start + inward * radius;
                let p = centre - inward * (radius * ca) + tangent * (radius * sa);
                let d = tangent * ca + inward * sa;
                (p, d)
            }
        }
    }
}

/// A path: pieces in order; closed paths repeat.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    pieces: Vec<PathPiece>,
    total_length: f64,
    closed: bool,
}

impl Path {
    /// A path of pieces; `closed` paths repeat with period = their length.
    pub fn new(pieces: Vec<PathPiece>, closed: bool) -> Self {
        let total_length = pieces.iter().map(PathPiece::length).sum();
        Path {
            pieces,
            total_length,
            closed,
        }
    }

    /// Total length, metres.
    pub fn length(&self) -> f64 {
        self.total_length
    }

    /// Whether the path repeats.
    pub fn is_closed(&self) -> bool {
        self.closed
    }

    /// Position and unit tangent at arc length `s` (open paths extend along
    /// their end tangents before the start and after the end).
    pub fn at(&self, s: f64) -> (Vector3<f64>, Vector3<f64>) {
        let Some(first) = self.pieces.first() else {
            return (Vector3::zeros(), Vector3::x());
        };
        let mut s = s;
        if self.closed && self.total_length > 0.0 && self.total_length.is_finite() {
            s = s.rem_euclid(self.total_length);
        } else if s < 0.0 {
            return first.at(s);
        }
        for piece in &self.pieces {
            if s <= piece.length() {
                return piece.at(s);
            }
            s -= piece.length();
        }
        let last = self.pieces[self.pieces.len() - 1];
        last.at(last.length() + s)
    }

    /// A straight line from `start` along `direction` (unit), unbounded.
    pub fn line(start: Vector3<f64>, direction: Vector3<f64>) -> Self {
        Path::new(
            vec![PathPiece::Line {
                start,
                direction,
                length: f64::INFINITY,
            }],
            false,
        )
    }

    /// A horizontal circle through `start`, starting along `tangent`
    /// (horizontal unit), turning left (counter-clockwise seen from above)
    /// when `left`.
    pub fn circle(start: Vector3<f64>, tangent: Vector3<f64>, radius: f64, left: bool) -> Self {
        Path::new(vec![full_turn(start, tangent, radius, left)], true)
    }

    /// A figure-eight of two tangent circles of `radius` meeting at `start`:
    /// first the left loop, then the right one; back at `start` after
    /// 4π·radius metres, with the same tangent.
    pub fn figure_eight(start: Vector3<f64>, tangent: Vector3<f64>, radius: f64) -> Self {
        Path::new(
            vec![
                full_turn(start, tangent, radius, true),
                full_turn(start, tangent, radius, false),
            ],
            true,
        )
    }

    /// A polyline through `points` with each corner rounded by a circular
    /// arc of `corner_radius` tangent to both segments (smaller where the
    /// segments are too short), traversed at constant speed; after the last
    /// point the path continues straight.
    pub fn waypoints(points: &[Vector3<f64>], corner_radius: f64) -> Option<Self> {
        if points.len() < 2 {
            return None;
        }
        let dirs: Vec<Vector3<f64>> = points
            .windows(2)
            .map(|w| (w[1] - w[0]).try_normalize(1e-12))
            .collect::<Option<_>>()?;
        let lens: Vec<f64> = points.windows(2).map(|w| (w[1] - w[0]).norm()).collect();
        // Tangent distance of each inner corner, limited to half of each adjacent segment.
        let mut cut = vec![0.0; points.len()];
        let mut radius = vec![0.0; points.len()];
        for i in 1..points.len() - 1 {
            let (d1, d2) = (dirs[i - 1], dirs[i]);
            let theta = d1.dot(&d2).clamp(-1.0, 1.0).acos();
            if theta < 1e-9 || corner_radius <= 0.0 {
                continue;
            }
            let half = (theta / 2.0).tan();
            let limit = 0.5 * lens[i - 1].min(lens[i]);
            let td = (corner_radius * half).min(limit);
            cut[i] = td;
            radius[i] = td / half;
        }
        let mut pieces = Vec::new();
        for i in 0..points.len() - 1 {
            let start = points[i] + dirs[i] * cut[i];
            let length = lens[i] - cut[i] - cut[i + 1];
            pieces.push(PathPiece::Line {
                start,
                direction: dirs[i],
                length: length.max(0.0),
            });
            let j = i + 1;
            if j < points.len() - 1 && cut[j] > 0.0 {
                let (d1, d2) = (dirs[i], dirs[j]);
                let theta = d1.dot(&d2).clamp(-1.0, 1.0).acos();
                let inward = (d2 - d1 * d1.dot(&d2)).normalize();
                pieces.push(PathPiece::Arc {
                    start: points[j] - d1 * cut[j],
                    tangent: d1,
                    inward,
                    radius: radius[j],
                    length: radius[j] * theta,
                });
            }
        }
        Some(Path::new(pieces, false))
    }
}

fn full_turn(start: Vector3<f64>, tangent: Vector3<f64>, radius: f64, left: bool) -> PathPiece {
    let left_of = Vector3::z().cross(&tangent);
    PathPiece::Arc {
        start,
        tangent,
        inward: if left { left_of } else { -left_of },
        radius,
        length: std::f64::consts::TAU * radius,
    }
}

/// Roll/pitch oscillation of the body (a wheel dropping off an edge, an
/// engine shaking): `roll(τ) = A_r·sin(ω τ)`, `pitch(τ) = A_p·sin(ω τ + φ)`.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Vibration {
    /// Roll amplitude, radians.
    pub roll_amplitude_rad: f64,
    /// Pitch amplitude, radians.
    pub pitch_amplitude_rad: f64,
    /// Angular frequency ω, rad/s (the thesis's 2π rad/s).
    pub angular_frequency_rad_s: f64,
    /// Phase of the pitch relative to the roll φ, radians.
    pub pitch_phase_rad: f64,
}

/// The vehicle's true motion: a path at constant speed, heading along the
/// velocity, pitch along the slope, plus vibration.
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    /// The path of the VRP.
    pub path: Path,
    /// Speed along the path, m/s (0: parked at the path's start).
    pub speed_m_s: f64,
    /// Arc length at τ = 0, metres.
    pub start_offset_m: f64,
    /// Roll/pitch vibration.
    pub vibration: Vibration,
    /// Heading when parked (speed 0): the path's start tangent is used, this
    /// is the unit forward direction in ENU.
    pub parked_forward: Option<Vector3<f64>>,
}

impl Trajectory {
    /// The true pose at `tau` seconds since the start.
    ///
    /// ```
    /// use simulate::motion::{Path, Trajectory, Vibration};
    /// use nalgebra::Vector3;
    /// let t = Trajectory {
    ///     path: Path::line(Vector3::zeros(), Vector3::y()),
    ///     speed_m_s: 5.0,
    ///     start_offset_m: 0.0,
    ///     vibration: Vibration::default(),
    ///     parked_forward: None,
    /// };
    /// let p = t.pose(2.0);
    /// assert!((p.position - Vector3::new(0.0, 10.0, 0.0)).norm() < 1e-12);
    /// // Driving north: the body's forward axis (FLU x) points north.
    /// assert!((p.orientation * Vector3::x() - Vector3::y()).norm() < 1e-12);
    /// ```
    pub fn pose(&self, tau: f64) -> Pose {
        let s = self.start_offset_m + self.speed_m_s * tau;
        let (position, tangent) = self.path.at(s);
        let forward = match self.parked_forward {
            Some(f) if self.speed_m_s == 0.0 => f,
            _ => tangent,
        };
        let velocity = tangent * self.speed_m_s;
        let yaw = forward.y.atan2(forward.x);
        let pitch = forward
            .z
            .atan2((forward.x * forward.x + forward.y * forward.y).sqrt());
        let v = &self.vibration;
        let w = v.angular_frequency_rad_s * tau;
        let roll_v = v.roll_amplitude_rad * w.sin();
        let pitch_v = v.pitch_amplitude_rad * (w + v.pitch_phase_rad).sin();
        // FLU in ENU: yaw about up, then nose-up pitch (a rotation about −y),
        // then roll about forward (positive: right side down).
        let orientation = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), yaw)
            * UnitQuaternion::from_axis_angle(&Vector3::y_axis(), -(pitch + pitch_v))
            * UnitQuaternion::from_axis_angle(&Vector3::x_axis(), roll_v);
        Pose {
            position,
            velocity,
            orientation,
        }
    }

    /// Angular velocity of the body in its own FLU axes, rad/s (central
    /// difference of the orientation over ±0.5 ms).
    pub fn angular_rate_flu(&self, tau: f64) -> Vector3<f64> {
        let h = 5e-4;
        let a = self.pose(tau - h).orientation;
        let b = self.pose(tau + h).orientation;
        let mid = self.pose(tau).orientation;
        // Body-frame increment: q(τ+h) = q(τ−h) · exp(ω_body · 2h).
        let delta = a.inverse() * b;
        let w = delta.scaled_axis() / (2.0 * h);
        // Expressed in the frame at τ−h; rotate by the half step to τ.
        (mid.inverse() * a) * w
    }

    /// Acceleration of the VRP, ENU m/s² (central difference of the velocity over ±0.5 ms).
    pub fn acceleration(&self, tau: f64) -> Vector3<f64> {
        let h = 5e-4;
        (self.pose(tau + h).velocity - self.pose(tau - h).velocity) / (2.0 * h)
    }
}
