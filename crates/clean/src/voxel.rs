//! Voxel decimation: one point per cube of the grid aligned on multiples
//! of the voxel size.

use rayon::prelude::*;

use crate::config::{VoxelConfig, VoxelMode};

/// The integer cube of a point.
pub fn voxel_key(p: &[f64; 3], size_m: f64) -> [i64; 3] {
    p.map(|c| (c / size_m).floor() as i64)
}

/// The point standing for one voxel: its index, and for
/// [`VoxelMode::Centroid`] the centroid it moves to (metres).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelPick {
    /// Index of the point kept.
    pub index: u64,
    /// Where it is written (centroid mode), metres.
    pub centroid: Option<[f64; 3]>,
}

/// Picks one point per voxel among `points` (index, position), which must
/// come in increasing index order; every other point is decimated.
///
/// ```
/// use clean::{VoxelConfig, VoxelMode, voxel::decimate};
/// let pts = [(0, [0.1, 0.1, 0.1]), (1, [0.3, 0.3, 0.3]), (2, [1.5, 0.0, 0.0])];
/// let picks = decimate(&pts, VoxelConfig { size_m: 1.0, mode: VoxelMode::Centroid });
/// assert_eq!(picks.len(), 2);
/// assert_eq!(picks[0].index, 0);
/// assert!((picks[0].centroid.unwrap()[0] - 0.2).abs() < 1e-12);
/// ```
pub fn decimate(points: &[(u64, [f64; 3])], config: VoxelConfig) -> Vec<VoxelPick> {
    // (voxel, position in `points`), sorted: each voxel's points form a
    // run, in input order (parallel sort; no hashing). The voxel is packed
    // in 63 bits relative to the lowest voxel when the points span fewer
    // than 2²¹ voxels per axis (a tile always does), else kept whole.
    let keys: Vec<[i64; 3]> = points
        .par_iter()
        .map(|(_, p)| voxel_key(p, config.size_m))
        .collect();
    let lowest = keys
        .iter()
        .fold([i64::MAX; 3], |m, k| [0, 1, 2].map(|a| m[a].min(k[a])));
    let packable = points.len() <= u32::MAX as usize
        && keys
            .iter()
            .all(|k| (0..3).all(|a| (k[a] as i128 - lowest[a] as i128) < (1 << 21)));
    let keyed: Vec<([i64; 3], usize)> = if packable {
        let mut packed: Vec<(u64, u32)> = keys
            .par_iter()
            .enumerate()
            .map(|(at, k)| {
                let d = [0, 1, 2].map(|a| (k[a] - lowest[a]) as u64);
                (d[0] | d[1] << 21 | d[2] << 42, at as u32)
            })
            .collect();
        crate::cell_grid::radix_sort(&mut packed);
        packed
            .into_iter()
            .map(|(_, at)| (keys[at as usize], at as usize))
            .collect()
    } else {
        let mut whole: Vec<([i64; 3], usize)> = keys
            .into_par_iter()
            .enumerate()
            .map(|(at, k)| (k, at))
            .collect();
        whole.par_sort_unstable();
        whole
    };
    let mut picks: Vec<VoxelPick> = keyed
        .chunk_by(|a, b| a.0 == b.0)
        .map(|run| {
            let first = points[run[0].1].0;
            if config.mode == VoxelMode::First {
                return VoxelPick {
                    index: first,
                    centroid: None,
                };
            }
            let mut sum = [0.0; 3];
            for &(_, at) in run {
                for a in 0..3 {
                    sum[a] += points[at].1[a];
                }
            }
            let centroid = sum.map(|s| s / run.len() as f64);
            if config.mode == VoxelMode::Centroid {
                return VoxelPick {
                    index: first,
                    centroid: Some(centroid),
                };
            }
            // The point nearest the centroid, the first of equals.
            let mut best = (first, f64::INFINITY);
            for &(_, at) in run {
                let (index, p) = points[at];
                let d = (0..3).map(|a| (p[a] - centroid[a]).powi(2)).sum::<f64>();
                if d < best.1 {
                    best = (index, d);
                }
            }
            VoxelPick {
                index: best.0,
                centroid: None,
            }
        })
        .collect();
    picks.par_sort_unstable_by_key(|p| p.index);
    picks
}
