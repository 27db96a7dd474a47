//! Voxel decimation: one point per cube of the grid aligned on multiples
//! of the voxel size.

use std::collections::HashMap;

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
    // Voxel → (first index, sum, count, position in `points` of the first).
    let mut voxels: HashMap<[i64; 3], (usize, [f64; 3], u64)> = HashMap::new();
    let mut order: Vec<[i64; 3]> = Vec::new();
    for (at, (_, p)) in points.iter().enumerate() {
        let key = voxel_key(p, config.size_m);
        let e = voxels.entry(key).or_insert_with(|| {
            order.push(key);
            (at, [0.0; 3], 0)
        });
        for a in 0..3 {
            e.1[a] += p[a];
        }
        e.2 += 1;
    }
    let centroid_of = |sum: [f64; 3], n: u64| sum.map(|s| s / n as f64);
    let mut picks: Vec<VoxelPick> = match config.mode {
        VoxelMode::First => order
            .iter()
            .map(|k| VoxelPick {
                index: points[voxels[k].0].0,
                centroid: None,
            })
            .collect(),
        VoxelMode::Centroid => order
            .iter()
            .map(|k| {
                let (first, sum, n) = voxels[k];
                VoxelPick {
                    index: points[first].0,
                    centroid: Some(centroid_of(sum, n)),
                }
            })
            .collect(),
        VoxelMode::Nearest => {
            // Voxel → (best index, best squared distance).
            let mut best: HashMap<[i64; 3], (u64, f64)> = HashMap::with_capacity(voxels.len());
            for (index, p) in points {
                let key = voxel_key(p, config.size_m);
                let (_, sum, n) = voxels[&key];
                let c = centroid_of(sum, n);
                let d = (0..3).map(|a| (p[a] - c[a]).powi(2)).sum::<f64>();
                let e = best.entry(key).or_insert((*index, d));
                if d < e.1 {
                    *e = (*index, d);
                }
            }
            order
                .iter()
                .map(|k| VoxelPick {
                    index: best[k].0,
                    centroid: None,
                })
                .collect()
        }
    };
    picks.sort_by_key(|p| p.index);
    picks
}
