//! Rigid ICP (point to point): aligns a sample of cloud A onto the k-d tree
//! of cloud B by iterating nearest-neighbour pairing, trimming and the
//! closed-form rigid fit (Kabsch: SVD of the cross-covariance).

use nalgebra::{Matrix3, Rotation3, UnitQuaternion, Vector3};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::nearest::PointTree;

/// A rigid transform `p' = R·p + t` (metres, in the clouds' frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RigidTransform {
    /// The rotation R.
    pub rotation: Rotation3<f64>,
    /// The translation t, metres.
    pub translation: Vector3<f64>,
}

impl Default for RigidTransform {
    fn default() -> Self {
        RigidTransform::identity()
    }
}

impl RigidTransform {
    /// The identity.
    pub fn identity() -> RigidTransform {
        RigidTransform {
            rotation: Rotation3::identity(),
            translation: Vector3::zeros(),
        }
    }

    /// From `[roll, pitch, yaw]` degrees (R = Rz(yaw)·Ry(pitch)·Rx(roll),
    /// the rig file's convention) and a translation in metres.
    pub fn from_rpy_deg(rpy_deg: [f64; 3], translation_m: [f64; 3]) -> RigidTransform {
        RigidTransform {
            rotation: Rotation3::from_euler_angles(
                rpy_deg[0].to_radians(),
                rpy_deg[1].to_radians(),
                rpy_deg[2].to_radians(),
            ),
            translation: Vector3::from(translation_m),
        }
    }

    /// `[roll, pitch, yaw]` of R in degrees (R = Rz(yaw)·Ry(pitch)·Rx(roll)).
    pub fn rpy_deg(&self) -> [f64; 3] {
        let (r, p, y) = self.rotation.euler_angles();
        [r.to_degrees(), p.to_degrees(), y.to_degrees()]
    }

    /// The rotation angle of R, degrees.
    pub fn angle_deg(&self) -> f64 {
        rotation_angle(&self.rotation).to_degrees()
    }

    /// Applies the transform to a point, metres.
    pub fn apply(&self, p: &[f64; 3]) -> [f64; 3] {
        let q = self.rotation * Vector3::from(*p) + self.translation;
        [q.x, q.y, q.z]
    }

    /// `self` after `first`: p ↦ self(first(p)).
    pub fn after(&self, first: &RigidTransform) -> RigidTransform {
        RigidTransform {
            rotation: self.rotation * first.rotation,
            translation: self.rotation * first.translation + self.translation,
        }
    }
}

/// How ICP runs.
#[derive(Debug, Clone, PartialEq)]
pub struct IcpOptions {
    /// Iterations at most.
    pub max_iterations: usize,
    /// Pairs farther apart than this are not used, metres.
    pub trim_distance_m: f64,
    /// Of the remaining pairs, the closest fraction is used (trimmed ICP), 0–1.
    pub keep_fraction: f64,
    /// Stops when an iteration moves every sample by less than this, metres.
    pub convergence_m: f64,
}

impl Default for IcpOptions {
    fn default() -> Self {
        IcpOptions {
            max_iterations: 50,
            trim_distance_m: 1.0,
            keep_fraction: 0.9,
            convergence_m: 1e-9,
        }
    }
}

/// What ICP found.
#[derive(Debug, Clone, PartialEq)]
pub struct Alignment {
    /// The transform taking A onto B.
    pub transform: RigidTransform,
    /// The centroid of A's sample, metres (for reading the transform near the data).
    pub pivot_m: [f64; 3],
    /// How far the transform moves the pivot, metres (`R·pivot + t − pivot`).
    pub pivot_shift_m: [f64; 3],
    /// Iterations run.
    pub iterations: usize,
    /// Whether the last iteration moved every sample less than the convergence threshold.
    pub converged: bool,
    /// Sample points of A used.
    pub samples: usize,
    /// Pairs used in the last fit.
    pub pairs: usize,
    /// RMS nearest-neighbour distance of the sample before alignment, metres (all pairs).
    pub rms_before_m: f64,
    /// The same after alignment, metres.
    pub rms_after_m: f64,
}

/// The angle of a rotation, radians, robust near the identity (through the
/// quaternion, where `acos` of the trace would overflow its domain).
pub fn rotation_angle(r: &Rotation3<f64>) -> f64 {
    UnitQuaternion::from_rotation_matrix(r).angle()
}

fn rms(source: &[[f64; 3]], target: &PointTree, t: &RigidTransform) -> f64 {
    let sum: f64 = source
        .par_iter()
        .map(|p| target.nearest(&t.apply(p)).1.powi(2))
        .sum();
    (sum / source.len() as f64).sqrt()
}

/// Aligns `source` (a sample of A, metres) onto `target` (B's tree).
///
/// ```
/// use inspect::{IcpOptions, PointTree, RigidTransform, align};
/// // An irregular 3-D lattice, moved by 1° of yaw and 10 cm east.
/// let b: Vec<[f64; 3]> = (0..1000)
///     .map(|i| [(i % 10) as f64 * 1.1, ((i / 10) % 10) as f64 * 0.9, (i / 100) as f64 * 1.3])
///     .collect();
/// let truth = RigidTransform::from_rpy_deg([0.0, 0.0, 1.0], [0.1, 0.0, 0.0]);
/// let inverse = truth.rotation.inverse();
/// let a: Vec<[f64; 3]> = b
///     .iter()
///     .map(|p| {
///         let q = inverse * (nalgebra::Vector3::from(*p) - truth.translation);
///         [q.x, q.y, q.z]
///     })
///     .collect();
/// let tree = PointTree::new(b).unwrap();
/// let found = align(&a, &tree, &IcpOptions::default()).unwrap();
/// assert!((found.transform.rpy_deg()[2] - 1.0).abs() < 1e-6);
/// assert!(found.rms_after_m < 1e-6);
/// ```
pub fn align(source: &[[f64; 3]], target: &PointTree, options: &IcpOptions) -> Result<Alignment> {
    if source.is_empty() {
        return Err(Error::InvalidOption {
            name: "align",
            message: "no sample points".into(),
        });
    }
    if !(options.keep_fraction > 0.0 && options.keep_fraction <= 1.0) {
        return Err(Error::InvalidOption {
            name: "keep_fraction",
            message: format!("{}: must be in (0, 1]", options.keep_fraction),
        });
    }
    let n = source.len() as f64;
    let pivot = source
        .iter()
        .fold(Vector3::zeros(), |s, p| s + Vector3::from(*p))
        / n;
    let mut total = RigidTransform::identity();
    let rms_before_m = rms(source, target, &total);
    let mut iterations = 0;
    let mut converged = false;
    let mut pairs_used = 0;
    let mut pairs: Vec<(f64, Vector3<f64>, Vector3<f64>)> = Vec::with_capacity(source.len());
    while iterations < options.max_iterations {
        iterations += 1;
        source
            .par_iter()
            .map(|p| {
                let moved = total.apply(p);
                let (i, d) = target.nearest(&moved);
                (d, Vector3::from(moved), Vector3::from(target.points()[i]))
            })
            .collect_into_vec(&mut pairs);
        pairs.retain(|(d, _, _)| *d <= options.trim_distance_m);
        pairs.sort_unstable_by(|a, b| a.0.total_cmp(&b.0));
        let keep = ((pairs.len() as f64 * options.keep_fraction).ceil() as usize).min(pairs.len());
        pairs.truncate(keep);
        if pairs.len() < 3 {
            break;
        }
        pairs_used = pairs.len();
        let m = pairs.len() as f64;
        // Centroids relative to the pivot keep the sums small for UTM-sized coordinates.
        let (cs, ct) = pairs
            .iter()
            .fold((Vector3::zeros(), Vector3::zeros()), |(a, b), (_, s, t)| {
                (a + (s - pivot), b + (t - pivot))
            });
        let (cs, ct) = (cs / m + pivot, ct / m + pivot);
        let h: Matrix3<f64> = pairs.iter().fold(Matrix3::zeros(), |h, (_, s, t)| {
            h + (s - cs) * (t - ct).transpose()
        });
        let svd = h.svd(true, true);
        let (Some(u), Some(v_t)) = (svd.u, svd.v_t) else {
            break;
        };
        let v = v_t.transpose();
        let d = (v * u.transpose()).determinant().signum();
        let r = v * Matrix3::from_diagonal(&Vector3::new(1.0, 1.0, d)) * u.transpose();
        // Through the quaternion: exactly orthonormal, whatever rounding did to the SVD.
        let rotation = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r))
            .to_rotation_matrix();
        let step = RigidTransform {
            rotation,
            translation: ct - rotation * cs,
        };
        total = step.after(&total);
        total.rotation = UnitQuaternion::from_rotation_matrix(&total.rotation).to_rotation_matrix();
        // The largest move of a sample by this step: bounded by the move of
        // the centroid plus the rotation angle times the sample's extent.
        let extent = pairs
            .iter()
            .map(|(_, s, _)| (s - cs).norm())
            .fold(0.0, f64::max);
        let moved = (step.rotation * cs + step.translation - cs).norm()
            + rotation_angle(&step.rotation) * extent;
        if moved < options.convergence_m {
            converged = true;
            break;
        }
    }
    let rms_after_m = rms(source, target, &total);
    let shift = total.rotation * pivot + total.translation - pivot;
    Ok(Alignment {
        transform: total,
        pivot_m: [pivot.x, pivot.y, pivot.z],
        pivot_shift_m: [shift.x, shift.y, shift.z],
        iterations,
        converged,
        samples: source.len(),
        pairs: pairs_used,
        rms_before_m,
        rms_after_m,
    })
}
