//! Statistical and radius outliers of the points of one window (a tile and
//! its margin) on its sorted-cell grid ([`CellGrid`]: exact, f64, squared
//! Euclidean), in parallel.

use crate::cell_grid::{CellGrid, RadiusCount};
use crate::config::{RadiusConfig, StatisticalConfig};
use crate::error::Result;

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

    /// Whether the window holds `p`'s x, y (its edges included).
    pub fn holds(&self, p: &[f64; 3]) -> bool {
        p[0] >= self.min[0] && p[0] <= self.max[0] && p[1] >= self.min[1] && p[1] <= self.max[1]
    }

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
/// `window` (the core first, then the margin), in parallel, on the
/// window's [`CellGrid`].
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
    let grid = CellGrid::new(window)?;
    Ok(grid_answers(&grid, core, edges, statistical, radius))
}

/// [`neighbour_answers`] on the window's grid already built (so that the
/// next window's grid can be built meanwhile): the first `core` points of
/// the window the grid was built on are answered.
pub fn grid_answers(
    grid: &CellGrid,
    core: usize,
    edges: WindowEdges,
    statistical: Option<StatisticalConfig>,
    radius: Option<RadiusConfig>,
) -> NeighbourAnswers {
    let k = statistical.map_or(0, |s| s.k);
    // A radius outlier has fewer than its minimum within the radius: the
    // count can stop there.
    let count = radius.map(|r| RadiusCount {
        radius_m: r.radius_m,
        enough: r.min_neighbours,
    });
    let answers = grid.neighbours(core, k, count, |_, p, d2, within| {
        let (mut mean, mut unproven) = (f32::NAN, false);
        if statistical.is_some() {
            let mut sum = 0.0f64;
            let mut kth = 0.0f64;
            for &d2 in d2 {
                let d = d2.sqrt();
                sum += d;
                kth = d;
            }
            if d2.len() < k {
                // Fewer points than k in the window: only an unbounded
                // window proves there are no more.
                unproven = edges != WindowEdges::UNBOUNDED;
                kth = f64::INFINITY;
            }
            if kth > edges.clearance(p) {
                unproven = true;
            }
            mean = if d2.is_empty() {
                f32::INFINITY
            } else {
                (sum / d2.len() as f64) as f32
            };
        }
        let radius_outlier = radius.is_some_and(|r| within < r.min_neighbours);
        (mean, radius_outlier, unproven)
    });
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
    out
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
