//! Statistical and radius outliers of the points of one window (a tile and
//! its margin) on a k-d tree (kiddo, f64, squared Euclidean), in parallel.

use std::num::NonZeroUsize;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rayon::prelude::*;

use crate::config::{RadiusConfig, StatisticalConfig};
use crate::error::{Error, Result};

/// The part of the plane (x, y) beyond which a window holds no point,
/// although the cloud does: k-NN answers reaching past it are unproven.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowEdges {
    /// Minimum x, y of the window, metres (−∞ where the cloud ends).
    pub min: [f64; 2],
    /// Maximum x, y of the window, metres (+∞ where the cloud ends).
    pub max: [f64; 2],
}

impl WindowEdges {
    /// No edge: the window holds the whole cloud.
    pub const UNBOUNDED: WindowEdges = WindowEdges {
        min: [f64::NEG_INFINITY; 2],
        max: [f64::INFINITY; 2],
    };

    fn clearance(&self, p: &[f64; 3]) -> f64 {
        (p[0] - self.min[0])
            .min(self.max[0] - p[0])
            .min(p[1] - self.min[1])
            .min(self.max[1] - p[1])
    }
}

/// Per core point: its mean distance to its `k` nearest neighbours
/// (metres, f32), whether it fails the radius test, whether the k-NN
/// answer is unproven.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NeighbourAnswers {
    /// Mean k-NN distance of each core point, metres (NaN without the filter).
    pub mean_distance_m: Vec<f32>,
    /// Whether each core point has fewer than the radius filter's neighbours.
    pub radius_outlier: Vec<bool>,
    /// Core points whose k-th neighbour lies farther than the window edge.
    pub unproven: u64,
}

/// Answers the neighbour questions for `window[..core]` against all of
/// `window` (the core first, then the margin), in parallel.
pub fn neighbour_answers(
    window: &[[f64; 3]],
    core: usize,
    edges: WindowEdges,
    statistical: Option<StatisticalConfig>,
    radius: Option<RadiusConfig>,
) -> Result<NeighbourAnswers> {
    let core = core.min(window.len());
    if core == 0 {
        return Ok(NeighbourAnswers::default());
    }
    if window.len() as u64 > u64::from(u32::MAX) {
        return Err(Error::InvalidOption {
            name: "tile",
            message: format!(
                "{} points in one tile, more than {}",
                window.len(),
                u32::MAX
            ),
        });
    }
    let tree =
        ImmutableKdTree::<f64, 3>::new_from_slice(window).map_err(|e| Error::InvalidOption {
            name: "tile",
            message: format!("k-d tree: {e:?}"),
        })?;
    // Queries in Morton order of 0.25 m cells: neighbouring queries walk the
    // same branches of the tree (cache), whatever the order of the file.
    let mut order: Vec<(u64, u32)> = window[..core]
        .par_iter()
        .enumerate()
        .map(|(i, p)| (morton_key(p), i as u32))
        .collect();
    order.par_sort_unstable();
    let sorted: Vec<(f32, bool, bool)> = order
        .par_iter()
        .with_min_len(4096)
        .map(|&(_, i)| {
            let p = &window[i as usize];
            let (mut mean, mut unproven) = (f32::NAN, false);
            if let Some(s) = statistical {
                let want = NonZeroUsize::new(s.k + 1).unwrap_or(NonZeroUsize::MIN);
                let found = tree
                    .query(p)
                    .nearest_n::<SquaredEuclidean<f64>>(want)
                    .execute();
                // The first is the point itself (or a duplicate: the same 0).
                let mut sum = 0.0f64;
                let mut count = 0usize;
                let mut kth = 0.0f64;
                for r in found.iter().skip(1) {
                    let d = r.distance.sqrt();
                    sum += d;
                    count += 1;
                    kth = d;
                }
                if count < s.k {
                    // Fewer points than k in the window: only an unbounded
                    // window proves there are no more.
                    unproven = edges != WindowEdges::UNBOUNDED;
                    kth = f64::INFINITY;
                }
                if kth > edges.clearance(p) {
                    unproven = true;
                }
                mean = if count == 0 {
                    f32::INFINITY
                } else {
                    (sum / count as f64) as f32
                };
            }
            let radius_outlier = radius.is_some_and(|r| {
                let found = tree
                    .query(p)
                    .within::<SquaredEuclidean<f64>>(r.radius_m * r.radius_m)
                    .unsorted()
                    .execute();
                found.len().saturating_sub(1) < r.min_neighbours
            });
            (mean, radius_outlier, unproven)
        })
        .collect();
    let mut answers = vec![(f32::NAN, false, false); core];
    for (&(_, i), a) in order.iter().zip(sorted) {
        answers[i as usize] = a;
    }
    let mut out = NeighbourAnswers {
        mean_distance_m: Vec::with_capacity(core),
        radius_outlier: Vec::with_capacity(core),
        unproven: 0,
    };
    for (m, r, u) in answers {
        out.mean_distance_m.push(m);
        out.radius_outlier.push(r);
        out.unproven += u64::from(u);
    }
    Ok(out)
}

/// Interleaved bits of the 0.25 m cell of a point (21 bits per axis, wrapping).
fn morton_key(p: &[f64; 3]) -> u64 {
    fn spread(v: u64) -> u64 {
        let mut x = v & 0x1f_ffff;
        x = (x | x << 32) & 0x1f_0000_0000_ffff;
        x = (x | x << 16) & 0x1f_0000_ff00_00ff;
        x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
        x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
        x = (x | x << 2) & 0x1249_2492_4924_9249;
        x
    }
    let c = p.map(|v| ((v * 4.0).floor() as i64) as u64);
    spread(c[0]) | spread(c[1]) << 1 | spread(c[2]) << 2
}

/// Mean and standard deviation of the finite values, summed in order (f64),
/// and the threshold `mean + n_sigma·σ`; `None` without a finite value.
pub fn statistical_threshold(values: &[f32], n_sigma: f64) -> Option<(f64, f64, f64)> {
    let (mut n, mut sum, mut sum_sq) = (0u64, 0.0f64, 0.0f64);
    for &v in values {
        if v.is_finite() {
            let v = f64::from(v);
            n += 1;
            sum += v;
            sum_sq += v * v;
        }
    }
    if n == 0 {
        return None;
    }
    let mean = sum / n as f64;
    let var = (sum_sq / n as f64 - mean * mean).max(0.0);
    let sigma = var.sqrt();
    Some((mean, sigma, mean + n_sigma * sigma))
}
