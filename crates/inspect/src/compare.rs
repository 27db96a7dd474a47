//! Cloud-to-cloud and cloud-to-surface distances, streaming the measured
//! cloud A in slabs (parallel queries per slab with rayon), so that memory
//! stays bounded by the reference's k-d tree.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};

use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::icp::RigidTransform;
use crate::nearest::PointTree;
use crate::stats::{DistanceAccumulator, DistanceReport};
use las_io::reader::{CloudReader, DEFAULT_SLAB_POINTS, stride_for};

/// How to measure.
#[derive(Debug, Clone, PartialEq)]
pub struct CompareOptions {
    /// Distance threshold for coverage, metres (default 5 cm).
    pub tolerance_m: f64,
    /// Measure at most this many points of A (every k-th point); all when `None`.
    pub max_points: Option<u64>,
    /// Applied to every point of A before measuring (from [`crate::align`]).
    pub transform: Option<RigidTransform>,
    /// Points of A read per slab.
    pub slab_points: usize,
}

impl Default for CompareOptions {
    fn default() -> Self {
        CompareOptions {
            tolerance_m: 0.05,
            max_points: None,
            transform: None,
            slab_points: DEFAULT_SLAB_POINTS,
        }
    }
}

impl CompareOptions {
    fn check(&self) -> Result<()> {
        if !(self.tolerance_m.is_finite() && self.tolerance_m >= 0.0) {
            return Err(Error::InvalidOption {
                name: "tolerance",
                message: format!("{} m: must be finite and ≥ 0", self.tolerance_m),
            });
        }
        Ok(())
    }
}

/// Streams A's (subsampled, transformed) points slab by slab.
fn for_each_slab(
    a: &Path,
    options: &CompareOptions,
    mut f: impl FnMut(&[[f64; 3]]),
) -> Result<u64> {
    let mut reader = CloudReader::open(a)?;
    let total = reader.info().points;
    if total == 0 {
        return Err(Error::EmptyCloud { path: a.into() });
    }
    let stride = stride_for(total, options.max_points);
    let mut slab = Vec::new();
    let mut kept = Vec::new();
    let mut index = 0u64;
    let mut read = 0u64;
    let slab_points = options.slab_points.max(1);
    while reader.read_xyz(slab_points, &mut slab)? > 0 {
        read += slab.len() as u64;
        kept.clear();
        for p in &slab {
            if index.is_multiple_of(stride) {
                kept.push(match &options.transform {
                    Some(t) => t.apply(p),
                    None => *p,
                });
            }
            index += 1;
        }
        f(&kept);
    }
    Ok(read)
}

/// For each point of cloud `a`, the distance to its nearest neighbour in
/// `b`; coverage is the fraction of `b`'s points that have a point of `a`
/// within the tolerance.
pub fn cloud_to_cloud(a: &Path, b: &PointTree, options: &CompareOptions) -> Result<DistanceReport> {
    options.check()?;
    let tol = options.tolerance_m;
    let covered: Vec<AtomicBool> = (0..b.len()).map(|_| AtomicBool::new(false)).collect();
    let mut acc = DistanceAccumulator::new(tol);
    let mut distances = Vec::new();
    let read = for_each_slab(a, options, |slab| {
        slab.par_iter()
            .map(|p| {
                let (i, d) = b.nearest(p);
                if d <= tol {
                    covered[i].store(true, Ordering::Relaxed);
                    b.for_each_within(p, tol, |j| covered[j].store(true, Ordering::Relaxed));
                }
                d
            })
            .collect_into_vec(&mut distances);
        for &d in &distances {
            acc.push(d);
        }
    })?;
    let n_covered = covered.iter().filter(|c| c.load(Ordering::Relaxed)).count();
    Ok(DistanceReport {
        stats: acc.finish(),
        coverage: n_covered as f64 / b.len() as f64,
        points_read: read,
    })
}

/// For each point of cloud `a`, `distance(point)` in metres (e.g. the
/// distance to the nearest surface of a simulated scene, in the same
/// frame); coverage is the fraction of measured points within the tolerance.
pub fn cloud_to_surface<F>(
    a: &Path,
    distance: F,
    options: &CompareOptions,
) -> Result<DistanceReport>
where
    F: Fn(&[f64; 3]) -> f64 + Sync,
{
    options.check()?;
    let mut acc = DistanceAccumulator::new(options.tolerance_m);
    let mut distances = Vec::new();
    let read = for_each_slab(a, options, |slab| {
        slab.par_iter()
            .map(&distance)
            .collect_into_vec(&mut distances);
        for &d in &distances {
            acc.push(d);
        }
    })?;
    let stats = acc.finish();
    let coverage = if stats.count == 0 {
        0.0
    } else {
        stats.within_tolerance as f64 / stats.count as f64
    };
    Ok(DistanceReport {
        stats,
        coverage,
        points_read: read,
    })
}
