//! Voxel decimation: one point per cube of the grid aligned on multiples
//! of the voxel size.

use rayon::prelude::*;

use crate::config::{VoxelConfig, VoxelMode};

/// The integer cube of a point (`floor(c / size)` per axis, saturated).
pub fn voxel_key(p: &[f64; 3], size_m: f64) -> [i64; 3] {
    p.map(|c| floor_i64(c / size_m))
}

/// `v.floor() as i64` (saturating, NaN to 0) without the call to `floor`
/// (no rounding instruction in the baseline x86-64 target): truncation,
/// one less when that rounded up.
fn floor_i64(v: f64) -> i64 {
    let t = v as i64;
    if t as f64 > v { t.saturating_sub(1) } else { t }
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

/// The pick of one voxel whose `len` points are `points[at(0..len)]`, in
/// input order, and the position in `points` of the point picked.
fn pick(
    points: &[(u64, [f64; 3])],
    config: VoxelConfig,
    len: usize,
    at: impl Fn(usize) -> usize,
) -> (usize, VoxelPick) {
    let first = points[at(0)].0;
    if config.mode == VoxelMode::First {
        let pick = VoxelPick {
            index: first,
            centroid: None,
        };
        return (at(0), pick);
    }
    let mut sum = [0.0; 3];
    for j in 0..len {
        for a in 0..3 {
            sum[a] += points[at(j)].1[a];
        }
    }
    let centroid = sum.map(|s| s / len as f64);
    if config.mode == VoxelMode::Centroid {
        let pick = VoxelPick {
            index: first,
            centroid: Some(centroid),
        };
        return (at(0), pick);
    }
    // The point nearest the centroid, the first of equals.
    let mut best = (at(0), f64::INFINITY);
    for j in 0..len {
        let p = points[at(j)].1;
        let d = (0..3).map(|a| (p[a] - centroid[a]).powi(2)).sum::<f64>();
        if d < best.1 {
            best = (at(j), d);
        }
    }
    let pick = VoxelPick {
        index: points[best.0].0,
        centroid: None,
    };
    (best.0, pick)
}

/// The positions `0..n` of points grouped by voxel (`key(at)`): `order`
/// holds them voxel by voxel, each voxel's in increasing position, and
/// voxel `r` is `order[starts[r]..starts[r + 1]]` (voxels in key order).
/// `None` beyond `u32::MAX` points.
///
/// ```
/// use clean::voxel::voxel_runs;
/// let keys = [[1, 0, 0], [0, 0, 0], [1, 0, 0]];
/// let (order, starts) = voxel_runs(3, |at| keys[at]).unwrap();
/// assert_eq!(order, vec![1, 0, 2]);
/// assert_eq!(starts, vec![0, 1, 3]);
/// ```
pub fn voxel_runs(
    n: usize,
    key: impl Fn(usize) -> [i64; 3] + Sync + Send,
) -> Option<(Vec<u32>, Vec<u32>)> {
    if n > u32::MAX as usize {
        return None;
    }
    // (voxel, position), sorted (radix sort; no hashing). The voxel is
    // packed relative to the lowest voxel in as many bits per axis as the
    // points span when that fits 63 bits (a tile always does), else kept
    // whole.
    let (lowest, highest) = (0..n)
        .into_par_iter()
        .fold(
            || ([i64::MAX; 3], [i64::MIN; 3]),
            |(lo, hi), at| {
                let k = key(at);
                (
                    [0, 1, 2].map(|a| lo[a].min(k[a])),
                    [0, 1, 2].map(|a| hi[a].max(k[a])),
                )
            },
        )
        .reduce(
            || ([i64::MAX; 3], [i64::MIN; 3]),
            |(l1, h1), (l2, h2)| {
                (
                    [0, 1, 2].map(|a| l1[a].min(l2[a])),
                    [0, 1, 2].map(|a| h1[a].max(h2[a])),
                )
            },
        );
    let width = [0, 1, 2].map(|a| {
        let span = (highest[a] as i128 - lowest[a] as i128).max(0) as u128;
        128 - span.leading_zeros()
    });
    let (s1, s2) = (width[0], width[0] + width[1]);
    let packed_key = |at: usize| {
        let k = key(at);
        let d = [0, 1, 2].map(|a| (k[a] - lowest[a]) as u64);
        d[0] | d[1] << s1 | d[2] << s2
    };
    let sorted = if width.iter().sum::<u32>() <= 63 {
        crate::cell_grid::sort_packed(n, width.iter().sum(), packed_key)
    } else {
        None
    };
    let (order, mut starts): (Vec<u32>, Vec<u32>) = if let Some((packed, index_bits)) = sorted {
        let mask = (1u64 << index_bits) - 1;
        let starts = (0..n as u32)
            .into_par_iter()
            .filter(|&j| {
                j == 0 || packed[j as usize - 1] >> index_bits != packed[j as usize] >> index_bits
            })
            .collect();
        (
            packed.into_par_iter().map(|v| (v & mask) as u32).collect(),
            starts,
        )
    } else {
        let mut whole: Vec<([i64; 3], u32)> = (0..n)
            .into_par_iter()
            .map(|at| (key(at), at as u32))
            .collect();
        whole.par_sort_unstable();
        let starts = (0..n as u32)
            .into_par_iter()
            .filter(|&j| j == 0 || whole[j as usize - 1].0 != whole[j as usize].0)
            .collect();
        (whole.into_par_iter().map(|(_, at)| at).collect(), starts)
    };
    starts.push(n as u32);
    Some((order, starts))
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
    let key = |at: usize| voxel_key(&points[at].1, config.size_m);
    let Some((order, starts)) = voxel_runs(points.len(), key) else {
        // Beyond u32 positions: the voxels whole, sorted by comparison.
        let mut whole: Vec<([i64; 3], usize)> = (0..points.len())
            .into_par_iter()
            .map(|at| (key(at), at))
            .collect();
        whole.par_sort_unstable();
        let mut picks: Vec<VoxelPick> = whole
            .par_chunk_by(|a, b| a.0 == b.0)
            .map(|run| pick(points, config, run.len(), |j| run[j].1).1)
            .collect();
        picks.par_sort_unstable_by_key(|p| p.index);
        return picks;
    };
    // One pick per voxel, the voxels in parallel, with the position of
    // the point picked.
    let picks: Vec<(usize, VoxelPick)> = starts
        .par_windows(2)
        .map(|w| {
            let run = &order[w[0] as usize..w[1] as usize];
            pick(points, config, run.len(), |j| run[j] as usize)
        })
        .collect();
    // In index order, which is the order of the positions (the points come
    // in index order): each position marked with its pick's number.
    let mut number = vec![u32::MAX; points.len()];
    for (n, &(at, _)) in picks.iter().enumerate() {
        number[at] = n as u32;
    }
    number
        .into_par_iter()
        .filter(|&n| n != u32::MAX)
        .map(|n| picks[n as usize].1)
        .collect()
}

#[cfg(test)]
mod tests {
    use std::collections::BTreeMap;

    use super::*;

    /// One pick per voxel the plain way: the voxel's points gathered in a
    /// map, in input order.
    fn naive(points: &[(u64, [f64; 3])], config: VoxelConfig) -> Vec<VoxelPick> {
        let mut voxels: BTreeMap<[i64; 3], Vec<(u64, [f64; 3])>> = BTreeMap::new();
        for &(i, p) in points {
            voxels
                .entry(voxel_key(&p, config.size_m))
                .or_default()
                .push((i, p));
        }
        let mut picks: Vec<VoxelPick> = voxels
            .values()
            .map(|run| {
                let mut sum = [0.0; 3];
                for (_, p) in run {
                    for a in 0..3 {
                        sum[a] += p[a];
                    }
                }
                let c = sum.map(|s| s / run.len() as f64);
                match config.mode {
                    VoxelMode::First => VoxelPick {
                        index: run[0].0,
                        centroid: None,
                    },
                    VoxelMode::Centroid => VoxelPick {
                        index: run[0].0,
                        centroid: Some(c),
                    },
                    VoxelMode::Nearest => {
                        let mut best = (run[0].0, f64::INFINITY);
                        for &(i, p) in run {
                            let d = (0..3).map(|a| (p[a] - c[a]).powi(2)).sum::<f64>();
                            if d < best.1 {
                                best = (i, d);
                            }
                        }
                        VoxelPick {
                            index: best.0,
                            centroid: None,
                        }
                    }
                }
            })
            .collect();
        picks.sort_by_key(|p| p.index);
        picks
    }

    #[test]
    fn floor_i64_is_the_saturated_floor() {
        let edges = [
            0.0,
            -0.0,
            0.5,
            -0.5,
            -1.0,
            1.0 - f64::EPSILON,
            -1.0 + f64::EPSILON / 2.0,
            2.5e15 + 0.5,
            -2.5e15 - 0.5,
            2f64.powi(53) + 2.0,
            2f64.powi(63),
            -(2f64.powi(63)),
            2f64.powi(63) - 1024.0,
            1e300,
            -1e300,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::NAN,
            f64::MIN_POSITIVE,
            -f64::MIN_POSITIVE,
        ];
        let mut state = 0x9E37_79B9_7F4A_7C15u64;
        let random = (0..10_000).map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            f64::from_bits(state)
        });
        for v in edges.into_iter().chain(random) {
            assert_eq!(floor_i64(v), v.floor() as i64, "{v:e}");
        }
    }

    #[test]
    fn decimate_equals_the_plain_voxel_map() {
        // Points on both sides of zero, a flat axis (one voxel thick), and
        // an axis spanning more than 2²¹ voxels (packed wider than the others).
        let mut state = 0x2545_F491_4F6C_DD1Du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for (span, size_m) in [([6.0, 4.0, 0.0], 0.25), ([3.0e6, 2.0, 1.0], 0.5)] {
            let points: Vec<(u64, [f64; 3])> = (0..20_000u64)
                .map(|i| {
                    let p = [0, 1, 2].map(|a: usize| (next() - 0.5) * span[a]);
                    (3 * i + 1, p)
                })
                .collect();
            for mode in [VoxelMode::First, VoxelMode::Centroid, VoxelMode::Nearest] {
                let config = VoxelConfig { size_m, mode };
                assert_eq!(
                    decimate(&points, config),
                    naive(&points, config),
                    "{mode:?}, span {span:?}"
                );
            }
        }
    }
}
