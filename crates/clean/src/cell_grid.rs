//! Exact neighbour search on a sorted-cell grid: the points of one window
//! (a tile and its margin) sorted by the Morton key of their cube of
//! `cell_m` metres, so that each cube — and each cube of 2ᴸ × 2ᴸ × 2ᴸ cubes,
//! a node of the implicit octree — is a contiguous run of the sorted points.
//!
//! A k-nearest query looks at the 3 × 3 × 3 cubes around the query's own
//! and is answered there when its k-th distance is shorter than the
//! distance to the faces of that block (proven: no point outside is
//! nearer); otherwise at the 3 × 3 × 3 block of double cubes (octree level
//! 1), with the same proof; otherwise (sparse points, outliers) a
//! best-first descent of the octree answers it. The cube size follows the
//! window's density (about eight points per occupied cube), so the first
//! block answers nearly every query of a LiDAR cloud. All queries of one
//! cube share its block; cubes are answered in parallel (rayon). Distances are squared Euclidean in f64 on the
//! coordinates as given, `dx·dx + dy·dy + dz·dz`, so a query's answer is the
//! same bit for bit whatever window it is asked in.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use rayon::prelude::*;

use crate::error::{Error, Result};

/// Bits of a cube coordinate per axis in the 63-bit Morton key.
const AXIS_BITS: u32 = 21;

/// The first scan of a query's candidates offers those within this
/// factor of the k-th squared distance of the query before (then all
/// within the clearance when fewer than k are): a guess, not a bound.
const HINT_FACTOR: f64 = 2.0;

/// Points per octree node below which the descent scans the node.
const LEAF_POINTS: usize = 24;

/// Cubes are sized for about this many points each (on a surface).
const POINTS_PER_CELL: f64 = 8.0;

/// Grids rebuilt at most to bring the points per cube near
/// [`POINTS_PER_CELL`] (a street needs one, a line two).
const MAX_CORRECTIONS: usize = 4;

/// A fixed-radius question of [`CellGrid::neighbours`]: how many other
/// points lie within `radius_m` of each query, counted up to `enough`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusCount {
    /// The radius, metres (a point at exactly this distance counts).
    pub radius_m: f64,
    /// Counting stops here: the answer is min(count, `enough`)
    /// (`usize::MAX`: the exact count). A radius filter needs no more than
    /// its minimum, and the bound keeps the work per query small where
    /// points are dense (a cloud along a line, a stack of duplicates).
    pub enough: usize,
}

/// A window's points sorted cube by cube, for exact k-nearest and
/// fixed-radius queries.
///
/// ```
/// use clean::cell_grid::CellGrid;
/// let pts: Vec<[f64; 3]> = (0..100).map(|i| [(i % 10) as f64, (i / 10) as f64, 0.0]).collect();
/// let grid = CellGrid::new(&pts).unwrap();
/// // The 4 nearest squared distances of the corner point (0, 0): 1, 1, 2, 4.
/// let answers = grid.neighbours(1, 4, None, |_, _, d2, _| d2.to_vec());
/// assert_eq!(answers[0], vec![1.0, 1.0, 2.0, 4.0]);
/// ```
#[derive(Debug, Clone)]
pub struct CellGrid {
    /// Edge of a cube, metres.
    cell_m: f64,
    /// Lowest corner of cube (0, 0, 0): the window's minimum, metres.
    origin: [f64; 3],
    /// Cubes per axis (highest cube coordinate + 1).
    cells: [u64; 3],
    /// Octree levels above the cubes: one node (key prefix 0) holds all.
    top_level: u32,
    /// Slack on every proof of absence along each axis, metres (rounding
    /// of cube indices: it grows with the coordinates' magnitude on that
    /// axis, so one absurd axis does not blind the proofs on the others).
    slack_m: [f64; 3],
    /// Morton key of each sorted point's cube, ascending.
    keys: Vec<u64>,
    /// Positions in cube order, metres.
    positions: Vec<[f64; 3]>,
    /// Index in the window of each sorted point.
    original: Vec<u32>,
    /// Where each occupied cube is in `cell_starts`, by Morton key.
    cube_index: CubeIndex,
    /// Start in the sorted points of each occupied cube, and the end.
    cell_starts: Vec<u32>,
}

/// The octree nodes met and not yet opened by the best-first search,
/// nearest first: (squared box distance as f64 bits, level, key prefix,
/// sorted points start, end).
type OpenNodes = BinaryHeap<Reverse<(u64, u32, u64, usize, usize)>>;

/// A node of a 3 × 3 × 3 block: its sorted points and box.
#[derive(Debug, Clone)]
struct BlockNode {
    points: std::ops::Range<usize>,
    /// The node's box widened by the slack, metres.
    lo: [f64; 3],
    hi: [f64; 3],
}

impl BlockNode {
    /// Squared distance from `q` to the widened box, m².
    fn distance2(&self, q: &[f64; 3]) -> f64 {
        let mut d2 = 0.0;
        for a in 0..3 {
            let d = (self.lo[a] - q[a]).max(q[a] - self.hi[a]).max(0.0);
            d2 += d * d;
        }
        d2
    }
}

/// The `k` smallest squared distances seen so far, ascending (m²); ∞
/// stands for "none yet".
struct Nearest {
    d2: Vec<f64>,
    /// How many of `d2` are distances found (the rest are ∞).
    filled: usize,
}

impl Nearest {
    fn new(k: usize) -> Nearest {
        Nearest {
            d2: vec![f64::INFINITY; k],
            filled: 0,
        }
    }

    fn reset(&mut self) {
        self.d2.fill(f64::INFINITY);
        self.filled = 0;
    }

    /// The bound a candidate must beat: the k-th distance so far, m².
    fn bound(&self) -> f64 {
        self.d2.last().copied().unwrap_or(f64::INFINITY)
    }

    /// Whether k distances were found.
    fn full(&self) -> bool {
        self.bound().is_finite()
    }

    /// The distances found, ascending, m².
    fn found(&self) -> &[f64] {
        &self.d2[..self.filled]
    }

    /// Whether no point beyond `clearance` (metres) of the query can
    /// change the answer: k found within it, or nothing lies beyond.
    fn proven(&self, clearance: f64) -> bool {
        if self.full() {
            self.bound() <= clearance * clearance
        } else {
            clearance == f64::INFINITY
        }
    }

    /// Offers each of `d2s` (m²) as [`Nearest::offer`] does, without a
    /// branch on the values: each is merged into the sorted k by a
    /// min/max per slot (slot i keeps the smaller of itself and the larger
    /// of the slot before and the value), so that no insertion is
    /// mispredicted; ∞ changes nothing. For the usual k (4 to 16), else one
    /// by one.
    fn offer_all(&mut self, d2s: &[f64]) {
        #[inline(always)]
        fn merge<const K: usize>(a: &mut [f64; K], d2s: &[f64]) {
            for &d in d2s {
                let old = *a;
                for i in 1..K {
                    let shifted = if old[i - 1] > d { old[i - 1] } else { d };
                    a[i] = if shifted < old[i] { shifted } else { old[i] };
                }
                if d < old[0] {
                    a[0] = d;
                }
            }
        }
        macro_rules! merge_k {
            ($($k:literal),*) => {
                match self.d2.len() {
                    $($k => {
                        if let Ok(a) = <&mut [f64; $k]>::try_from(&mut self.d2[..]) {
                            merge(a, d2s);
                        }
                    })*
                    _ => {
                        for &d in d2s {
                            self.offer(d);
                        }
                        return;
                    }
                }
            };
        }
        merge_k!(4, 5, 6, 8, 10, 12, 16);
        self.filled = self.d2.iter().filter(|d| **d < f64::INFINITY).count();
    }

    #[inline]
    fn offer(&mut self, d2: f64) {
        if d2 >= self.bound() {
            return;
        }
        // Insertion from the first free slot (the last when full): k is
        // small.
        let mut at = self.filled.min(self.d2.len() - 1);
        self.filled = (self.filled + 1).min(self.d2.len());
        while at > 0 && self.d2[at - 1] > d2 {
            self.d2[at] = self.d2[at - 1];
            at -= 1;
        }
        self.d2[at] = d2;
    }
}

/// The points of one block in columns, for the brute-force scan of each
/// query of its centre cube (a loop the compiler vectorises).
#[derive(Debug, Default)]
struct Candidates {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    /// Squared distances to the current query, m².
    d2: Vec<f64>,
    /// Those within the bound of the current query, m².
    within: Vec<f64>,
}

impl Candidates {
    /// Gathers the points of `nodes`, in order.
    fn gather(&mut self, positions: &[[f64; 3]], nodes: &[BlockNode]) {
        let n = nodes.iter().map(|node| node.points.len()).sum();
        for column in [
            &mut self.x,
            &mut self.y,
            &mut self.z,
            &mut self.d2,
            &mut self.within,
        ] {
            column.resize(n, 0.0);
        }
        let columns = self
            .x
            .iter_mut()
            .zip(self.y.iter_mut())
            .zip(self.z.iter_mut());
        let points = nodes
            .iter()
            .flat_map(|node| positions.get(node.points.clone()).unwrap_or(&[]));
        for (((x, y), z), p) in columns.zip(points) {
            (*x, *y, *z) = (p[0], p[1], p[2]);
        }
    }

    /// Computes the squared distance of every candidate to `q` (m²), as
    /// [`squared_distance`] does, `dx·dx + dy·dy + dz·dz`; candidate
    /// number `skip` (the query itself) gets ∞.
    fn distances(&mut self, q: &[f64; 3], skip: usize) {
        let n = self.x.len();
        let (x, y, z, d2) = (&self.x[..n], &self.y[..n], &self.z[..n], &mut self.d2[..n]);
        for i in 0..n {
            let (dx, dy, dz) = (q[0] - x[i], q[1] - y[i], q[2] - z[i]);
            d2[i] = dx * dx + dy * dy + dz * dz;
        }
        if let Some(own) = d2.get_mut(skip) {
            *own = f64::INFINITY;
        }
    }

    /// Offers to `nearest` every candidate whose squared distance (from
    /// the last [`Candidates::distances`]) is at most `bound2` (m²). The k
    /// nearest within the bound are those of all candidates when k of
    /// them lie within it.
    fn offer_within(&mut self, bound2: f64, nearest: &mut Nearest) {
        let n = self.d2.len().min(self.within.len());
        // Branch-free compaction: most candidates lie beyond the bound.
        let within = &mut self.within[..n];
        // After i candidates m ≤ i: the write is in bounds.
        let mut m = 0;
        for &d in &self.d2[..n] {
            within[m] = d;
            m += usize::from(d <= bound2);
        }
        nearest.offer_all(&within[..m]);
    }
}

/// Where the occupied cubes are, by Morton key: one entry per group of
/// 4 × 4 × 4 cubes (a key's low 6 bits), holding which of its 64 cubes are
/// occupied (a bit mask) and the index of its first occupied cube in the
/// table of occupied cubes. The occupied cubes of a group are consecutive
/// in key order, so a cube's index is the group's first plus the number
/// of occupied cubes before it in the mask; an empty cube costs a bit test.
/// The groups are found in an open-addressing table (a block's 27 cubes
/// lie in at most 8 groups).
#[derive(Debug, Clone)]
struct CubeIndex {
    /// (group key, mask, first cube); `EMPTY` group keys are free slots.
    slots: Vec<GroupSlot>,
    shift: u32,
}

/// One group of 4 × 4 × 4 cubes in the [`CubeIndex`].
#[derive(Debug, Clone, Copy)]
struct GroupSlot {
    /// The cubes' Morton key without its low 6 bits.
    group: u64,
    /// Bit `b` set: the cube of low key bits `b` is occupied.
    occupied: u64,
    /// Index of the group's first occupied cube in the occupied cubes.
    first: u32,
}

impl CubeIndex {
    /// No group key of 21-bit coordinates has the top bit set.
    const EMPTY: u64 = u64::MAX;

    /// The index of the sorted, distinct occupied cube `keys`.
    fn new(keys: &[u64]) -> CubeIndex {
        let mut groups: Vec<GroupSlot> = Vec::new();
        for (i, &key) in keys.iter().enumerate() {
            let bit = 1u64 << (key & 63);
            match groups.last_mut() {
                Some(g) if g.group == key >> 6 => g.occupied |= bit,
                _ => groups.push(GroupSlot {
                    group: key >> 6,
                    occupied: bit,
                    first: i as u32,
                }),
            }
        }
        let bits = (2 * groups.len().max(1))
            .next_power_of_two()
            .trailing_zeros()
            .max(1);
        let mut index = CubeIndex {
            slots: vec![
                GroupSlot {
                    group: Self::EMPTY,
                    occupied: 0,
                    first: 0,
                };
                1 << bits
            ],
            shift: 64 - bits,
        };
        let mask = index.slots.len() - 1;
        for g in groups {
            let mut at = index.slot(g.group);
            while index.slots[at].group != Self::EMPTY {
                at = (at + 1) & mask;
            }
            index.slots[at] = g;
        }
        index
    }

    fn slot(&self, group: u64) -> usize {
        (group.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> self.shift) as usize
    }

    /// The group of cubes with key prefix `group` (key >> 6), if any
    /// cube of it is occupied: (occupied mask, first cube index).
    #[inline]
    fn group(&self, group: u64) -> Option<(u64, u32)> {
        let mask = self.slots.len() - 1;
        let mut at = self.slot(group);
        loop {
            let s = &self.slots[at];
            if s.group == group {
                return Some((s.occupied, s.first));
            }
            if s.group == Self::EMPTY {
                return None;
            }
            at = (at + 1) & mask;
        }
    }

    /// The indices (a range in the occupied cubes) of the occupied cubes
    /// whose keys have low 6 bits in `low` (within one group `key >> 6`).
    #[inline]
    fn cubes(&self, group: u64, low: std::ops::Range<u32>) -> std::ops::Range<usize> {
        match self.group(group) {
            Some((occupied, first)) => {
                let below = |b: u32| {
                    let m = if b >= 64 { u64::MAX } else { (1u64 << b) - 1 };
                    (occupied & m).count_ones()
                };
                let lo = first + below(low.start);
                let hi = first + below(low.end);
                lo as usize..hi as usize
            }
            None => 0..0,
        }
    }

    /// The index of occupied cube `key`, if occupied.
    #[cfg(test)]
    fn get(&self, key: u64) -> Option<usize> {
        let low = (key & 63) as u32;
        let r = self.cubes(key >> 6, low..low + 1);
        (!r.is_empty()).then_some(r.start)
    }
}

/// A least significant digit radix sort of `items` by the bits `bits` of
/// `key(item)` (stable passes of 11 bits; the histograms of all passes
/// counted in one read, passes whose digit is the same for all skipped).
fn lsd_sort<T: Copy + Default>(
    items: &mut Vec<T>,
    bits: std::ops::Range<u32>,
    key: impl Fn(&T) -> u64,
) {
    const DIGIT: u32 = 11;
    const PASSES: usize = 64usize.div_ceil(DIGIT as usize);
    let passes = (bits.end.saturating_sub(bits.start) as usize).div_ceil(DIGIT as usize);
    let passes = passes.min(PASSES);
    if passes == 0 || items.len() < 2 {
        return;
    }
    let digit = |v: u64, pass: usize| {
        let shift = bits.start + pass as u32 * DIGIT;
        ((v >> shift) & ((1 << DIGIT) - 1)) as usize
    };
    let mut counts = vec![[0usize; 1 << DIGIT]; passes];
    for e in items.iter() {
        let v = key(e);
        for (pass, c) in counts.iter_mut().enumerate() {
            c[digit(v, pass)] += 1;
        }
    }
    let mut out = vec![T::default(); items.len()];
    for (pass, starts) in counts.iter_mut().enumerate() {
        if starts.contains(&items.len()) {
            continue;
        }
        let mut sum = 0;
        for s in starts.iter_mut() {
            (*s, sum) = (sum, sum + *s);
        }
        for e in items.iter() {
            let d = digit(key(e), pass);
            out[starts[d]] = *e;
            starts[d] += 1;
        }
        std::mem::swap(items, &mut out);
    }
}

/// The values `key(i) << b | i` for `i` in `0..n`, sorted (by key, then
/// `i`), and `b`, the bits of the index, every key below `2^key_bits`;
/// `None` when key and index do not fit one u64 together.
pub(crate) fn sort_packed(
    n: usize,
    key_bits: u32,
    key: impl Fn(usize) -> u64 + Sync + Send,
) -> Option<(Vec<u64>, u32)> {
    let key_bits = key_bits.min(64);
    let index_bits = usize::BITS - n.saturating_sub(1).leading_zeros();
    if key_bits + index_bits > 64 || index_bits >= 64 {
        return None;
    }
    let mut packed: Vec<u64> = (0..n)
        .into_par_iter()
        .map(|i| key(i).checked_shl(index_bits).unwrap_or(0) | i as u64)
        .collect();
    lsd_sort(&mut packed, index_bits..index_bits + key_bits, |&v| v);
    Some((packed, index_bits))
}

/// The pairs `(key(i), i)` for `i` in `0..n` sorted by key, then `i` (as
/// `sort_unstable` of the pairs would), every key below `2^key_bits`: a
/// radix sort over the key bits, of the key and index packed in one u64
/// when both fit (half the bytes moved, [`sort_packed`]), else of the pairs.
pub(crate) fn sort_keys(
    n: usize,
    key_bits: u32,
    key: impl Fn(usize) -> u64 + Sync + Send,
) -> Vec<(u64, u32)> {
    debug_assert!(n as u64 <= u64::from(u32::MAX) + 1);
    let key_bits = key_bits.min(64);
    match sort_packed(n, key_bits, &key) {
        Some((packed, index_bits)) => {
            let mask = (1u64 << index_bits) - 1;
            packed
                .into_par_iter()
                .map(|v| (v.checked_shr(index_bits).unwrap_or(0), (v & mask) as u32))
                .collect()
        }
        None => {
            let mut pairs: Vec<(u64, u32)> =
                (0..n).into_par_iter().map(|i| (key(i), i as u32)).collect();
            lsd_sort(&mut pairs, 0..key_bits, |e| e.0);
            pairs
        }
    }
}

/// Bits needed to write `v`.
pub(crate) fn bit_length(v: u64) -> u32 {
    64 - v.leading_zeros()
}

fn squared_distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

fn spread(v: u64) -> u64 {
    let mut x = v & 0x1f_ffff;
    x = (x | x << 32) & 0x1f_0000_0000_ffff;
    x = (x | x << 16) & 0x1f_0000_ff00_00ff;
    x = (x | x << 8) & 0x100f_00f0_0f00_f00f;
    x = (x | x << 4) & 0x10c3_0c30_c30c_30c3;
    x = (x | x << 2) & 0x1249_2492_4924_9249;
    x
}

fn compact(v: u64) -> u64 {
    let mut x = v & 0x1249_2492_4924_9249;
    x = (x | x >> 2) & 0x10c3_0c30_c30c_30c3;
    x = (x | x >> 4) & 0x100f_00f0_0f00_f00f;
    x = (x | x >> 8) & 0x1f_0000_ff00_00ff;
    x = (x | x >> 16) & 0x1f_0000_0000_ffff;
    x = (x | x >> 32) & 0x1f_ffff;
    x
}

fn morton(c: [u64; 3]) -> u64 {
    spread(c[0]) | spread(c[1]) << 1 | spread(c[2]) << 2
}

fn demorton(key: u64) -> [u64; 3] {
    [compact(key), compact(key >> 1), compact(key >> 2)]
}

/// The 27 nodes of a 3 × 3 × 3 block as offsets per axis (0: −1, 1: the
/// centre's, 2: +1), by rank: the centre, the 6 sharing a face with it,
/// the 12 sharing an edge, the 8 corners.
const BLOCK_OFFSETS: [[usize; 3]; 27] = {
    let mut out = [[1usize; 3]; 27];
    let mut n = 0;
    let mut rank = 0;
    while rank <= 3 {
        let mut i = 0;
        while i < 27 {
            let o: [usize; 3] = [i % 3, i / 3 % 3, i / 9];
            let r = o[0].abs_diff(1) + o[1].abs_diff(1) + o[2].abs_diff(1);
            if r == rank {
                out[n] = o;
                n += 1;
            }
            i += 1;
        }
        rank += 1;
    }
    out
};

impl CellGrid {
    /// Sorts `points` (metres, finite) into cubes sized from their density:
    /// about eight points per cube on a surface.
    pub fn new(points: &[[f64; 3]]) -> Result<CellGrid> {
        if points.len() as u64 > u64::from(u32::MAX) {
            return Err(Error::InvalidOption {
                name: "tile",
                message: format!(
                    "{} points in one tile, more than {}",
                    points.len(),
                    u32::MAX
                ),
            });
        }
        let mut min = [f64::INFINITY; 3];
        let mut max = [f64::NEG_INFINITY; 3];
        for p in points {
            for a in 0..3 {
                min[a] = min[a].min(p[a]);
                max[a] = max[a].max(p[a]);
            }
        }
        if points.is_empty() {
            (min, max) = ([0.0; 3], [0.0; 3]);
        }
        let extent = [0, 1, 2].map(|a| max[a] - min[a]);
        // Surfaces: the largest face of the box holds the points.
        let area = (extent[0] * extent[1])
            .max(extent[0] * extent[2])
            .max(extent[1] * extent[2]);
        let n = points.len().max(1) as f64;
        let mut cell_m = (area * POINTS_PER_CELL / n).sqrt();
        let mut grid = CellGrid::sorted(points, min, extent, cell_m);
        // Corrections when the points are not spread as a surface over the
        // box (walls in a street, a cloud along a line): rescale by the
        // occupancy measured, as the occupancy grows with the cube's edge
        // to the power of the points' dimension — 2 at first, then the
        // dimension measured between the last two grids (1 for a line, 3
        // for a volume). The grid before is freed first: one at a time.
        let mut dimension = 2.0;
        let mut before: Option<(f64, f64)> = None;
        for _ in 0..MAX_CORRECTIONS {
            let per_cell = n / grid.occupied_cubes().max(1) as f64;
            if (POINTS_PER_CELL / 2.0..=POINTS_PER_CELL * 2.0).contains(&per_cell) {
                break;
            }
            if let Some((cell_before, per_cell_before)) = before {
                let measured = (per_cell / per_cell_before).ln() / (grid.cell_m / cell_before).ln();
                if measured.is_finite() {
                    dimension = measured.clamp(1.0, 3.0);
                }
            }
            before = Some((grid.cell_m, per_cell));
            cell_m = grid.cell_m * (POINTS_PER_CELL / per_cell).powf(1.0 / dimension);
            if !(cell_m.is_finite() && cell_m > 0.0) || cell_m == grid.cell_m {
                break;
            }
            drop(grid);
            grid = CellGrid::sorted(points, min, extent, cell_m);
        }
        Ok(grid)
    }

    /// Number of occupied cubes.
    pub fn occupied_cubes(&self) -> usize {
        self.cell_starts.len().saturating_sub(1)
    }

    fn sorted(points: &[[f64; 3]], origin: [f64; 3], extent: [f64; 3], cell_m: f64) -> CellGrid {
        let widest = extent[0].max(extent[1]).max(extent[2]);
        let limit = ((1u64 << AXIS_BITS) - 2) as f64;
        let mut cell_m = cell_m;
        if !(cell_m.is_finite() && cell_m > 0.0) {
            cell_m = if widest > 0.0 { widest } else { 1.0 };
        }
        cell_m = cell_m.max(widest / limit).max(f64::MIN_POSITIVE);
        // (p − origin) / cell ≥ 0 (NaN, −0 made 0): truncation is the floor.
        let cube = |p: &[f64; 3]| {
            [0, 1, 2].map(|a| (((p[a] - origin[a]) / cell_m).max(0.0) as u64).min(limit as u64))
        };
        // The cube coordinates grow with the position: the highest are those
        // of the maximum, origin + extent.
        let highest = extent.map(|e| ((e / cell_m).max(0.0) as u64).min(limit as u64));
        let axis_bits = bit_length(highest[0].max(highest[1]).max(highest[2]));
        let order = sort_keys(points.len(), 3 * axis_bits, |i| morton(cube(&points[i])));
        let cells = highest.map(|c| c + 1);
        let widest_cells = cells[0].max(cells[1]).max(cells[2]);
        let top_level = 64 - (widest_cells - 1).leading_zeros();
        let mut cell_starts: Vec<u32> = (0..order.len())
            .into_par_iter()
            .filter(|&at| at == 0 || order[at - 1].0 != order[at].0)
            .map(|at| at as u32)
            .collect();
        let cell_keys: Vec<u64> = cell_starts
            .par_iter()
            .map(|&at| order[at as usize].0)
            .collect();
        cell_starts.push(order.len() as u32);
        CellGrid {
            cell_m,
            origin,
            cells,
            top_level,
            slack_m: [0, 1, 2]
                .map(|a| cell_m * 1e-6 + (origin[a].abs() + extent[a]).max(1.0) * 1e-12),
            keys: order.par_iter().map(|w| w.0).collect(),
            positions: order.par_iter().map(|w| points[w.1 as usize]).collect(),
            original: order.par_iter().map(|w| w.1).collect(),
            cube_index: CubeIndex::new(&cell_keys),
            cell_starts,
        }
    }

    /// Edge of a cube, metres.
    pub fn cell_m(&self) -> f64 {
        self.cell_m
    }

    /// The sorted points in the octree node of `level` with key prefix `prefix`.
    fn node(&self, level: u32, prefix: u64) -> std::ops::Range<usize> {
        if level <= 1 {
            // A cube, or the 8 cubes of a level-1 node: consecutive cubes
            // of one group of the cube index (no search of the keys).
            let (group, low) = if level == 0 {
                let low = (prefix & 63) as u32;
                (prefix >> 6, low..low + 1)
            } else {
                let low = ((prefix & 7) * 8) as u32;
                (prefix >> 3, low..low + 8)
            };
            let cubes = self.cube_index.cubes(group, low);
            return if cubes.is_empty() {
                0..0
            } else {
                self.cell_starts[cubes.start] as usize..self.cell_starts[cubes.end] as usize
            };
        }
        let shift = 3 * level;
        let lo = self.keys.partition_point(|&k| k >> shift < prefix);
        let hi = lo + self.keys[lo..].partition_point(|&k| k >> shift == prefix);
        lo..hi
    }

    /// Offers the points of a block's nodes but sorted point `skip` to
    /// `nearest`, skipping whole nodes farther than its bound.
    fn scan(&self, q: &[f64; 3], skip: usize, nodes: &[BlockNode], nearest: &mut Nearest) {
        for (n, node) in nodes.iter().enumerate() {
            // The first node holds the query: never skipped.
            if n > 0 && node.distance2(q) > nearest.bound() {
                continue;
            }
            for i in node.points.clone() {
                if i != skip {
                    nearest.offer(squared_distance(q, &self.positions[i]));
                }
            }
        }
    }

    /// The distance from `q` to the faces of the 3 × 3 × 3 block of nodes
    /// of `level` around node `centre` (node coordinates) beyond which
    /// points may lie, metres, less the slack (∞ where the block reaches
    /// the grid's end on every side).
    fn clearance(&self, level: u32, centre: [u64; 3], q: &[f64; 3]) -> f64 {
        let node_m = self.cell_m * (1u64 << level) as f64;
        let mut clearance = f64::INFINITY;
        for a in 0..3 {
            if centre[a] > 0 {
                let face = self.origin[a] + (centre[a] - 1) as f64 * node_m;
                clearance = clearance.min(q[a] - face - self.slack_m[a]);
            }
            if centre[a] + 2 < self.cells[a].div_ceil(1 << level) {
                let face = self.origin[a] + (centre[a] + 2) as f64 * node_m;
                clearance = clearance.min(face - q[a] - self.slack_m[a]);
            }
        }
        clearance.max(0.0)
    }

    /// [`CellGrid::block`] of cubes (level 0): the 27 cubes lie in at most
    /// 8 groups of the cube index, each looked up once; a cube is then a
    /// bit of its group's mask.
    fn cube_block(&self, centre: [u64; 3], nodes: &mut Vec<BlockNode>) {
        nodes.clear();
        let cell_m = self.cell_m;
        let group0 = centre.map(|c| c >> 2);
        // Each axis's cubes at offsets −1, 0, +1 (`None` beyond the grid):
        // their group's offset from the centre's (0, 1, 2 for −1, 0, +1),
        // the interleaved bits of their place in the group, and their box
        // faces (metres, widened by the slack).
        let axis = |a: usize| {
            [-1i64, 0, 1].map(|d| {
                let c = centre[a]
                    .checked_add_signed(d)
                    .filter(|&c| c < self.cells[a])?;
                let group = ((c >> 2) + 1 - group0[a]) as usize;
                let lo = self.origin[a] + c as f64 * cell_m - self.slack_m[a];
                Some((
                    group,
                    spread(c & 3) << a,
                    lo,
                    lo + cell_m + 2.0 * self.slack_m[a],
                ))
            })
        };
        let axes = [axis(0), axis(1), axis(2)];
        let mut groups: [Option<Option<(u64, u32)>>; 27] = [None; 27];
        for offset in BLOCK_OFFSETS {
            let (Some(x), Some(y), Some(z)) =
                (axes[0][offset[0]], axes[1][offset[1]], axes[2][offset[2]])
            else {
                continue;
            };
            let group = *groups[x.0 + 3 * y.0 + 9 * z.0].get_or_insert_with(|| {
                let g = [x.0, y.0, z.0];
                self.cube_index
                    .group(morton([0, 1, 2].map(|a| group0[a] + g[a] as u64 - 1)))
            });
            let Some((occupied, first)) = group else {
                continue;
            };
            let low = x.1 | y.1 | z.1;
            if occupied >> low & 1 == 0 {
                continue;
            }
            let at = (first + (occupied & ((1u64 << low) - 1)).count_ones()) as usize;
            nodes.push(BlockNode {
                points: self.cell_starts[at] as usize..self.cell_starts[at + 1] as usize,
                lo: [x.2, y.2, z.2],
                hi: [x.3, y.3, z.3],
            });
        }
    }

    /// The non-empty nodes of `level` in the 3 × 3 × 3 block around node
    /// `centre` (node coordinates), the centre first, then the nodes
    /// sharing a face with it, an edge, a corner ([`BLOCK_OFFSETS`]: nearer
    /// points first, fewer insertions into the k nearest).
    fn block(&self, level: u32, centre: [u64; 3], nodes: &mut Vec<BlockNode>) {
        nodes.clear();
        let node_m = self.cell_m * (1u64 << level) as f64;
        // Each axis's coordinates at offsets −1, 0, +1 (`None` beyond the
        // grid), their interleaved bits and box faces (metres, widened by
        // the slack): 9 spreads, not 81.
        let axis = |a: usize| {
            let span = self.cells[a].div_ceil(1 << level);
            [-1i64, 0, 1].map(|d| {
                let c = centre[a].checked_add_signed(d).filter(|&c| c < span)?;
                let lo = self.origin[a] + c as f64 * node_m - self.slack_m[a];
                Some((spread(c) << a, lo, lo + node_m + 2.0 * self.slack_m[a]))
            })
        };
        let axes = [axis(0), axis(1), axis(2)];
        for offset in BLOCK_OFFSETS {
            let (Some(x), Some(y), Some(z)) =
                (axes[0][offset[0]], axes[1][offset[1]], axes[2][offset[2]])
            else {
                continue;
            };
            let points = self.node(level, x.0 | y.0 | z.0);
            if !points.is_empty() {
                nodes.push(BlockNode {
                    points,
                    lo: [x.1, y.1, z.1],
                    hi: [x.2, y.2, z.2],
                });
            }
        }
    }

    /// Squared distance from `q` to the box of the node of `level` at node
    /// coordinates `c`, the box widened by the slack, m².
    fn box_distance2(&self, level: u32, c: [u64; 3], q: &[f64; 3]) -> f64 {
        let node_m = self.cell_m * (1u64 << level) as f64;
        let mut d2 = 0.0;
        for a in 0..3 {
            let lo = self.origin[a] + c[a] as f64 * node_m - self.slack_m[a];
            let hi = lo + node_m + 2.0 * self.slack_m[a];
            let d = (lo - q[a]).max(q[a] - hi).max(0.0);
            d2 += d * d;
        }
        d2
    }

    /// Squared distance from `q` to the box of an octree node, widened by the slack, m².
    fn node_distance2(&self, level: u32, prefix: u64, q: &[f64; 3]) -> f64 {
        self.box_distance2(level, demorton(prefix), q)
    }

    /// Best-first search of the octree for the k nearest of `q` but sorted
    /// point `skip`: the nodes are opened nearest box first (a heap of the
    /// nodes met, by squared box distance), until the nearest unopened box
    /// is farther than the k-th distance found. `heap` is scratch space.
    fn descend(&self, q: &[f64; 3], skip: usize, heap: &mut OpenNodes, nearest: &mut Nearest) {
        heap.clear();
        // Squared distances are ≥ 0: their bits order as the values do.
        heap.push(Reverse((0, self.top_level, 0, 0, self.positions.len())));
        while let Some(Reverse((d2_bits, level, prefix, lo, hi))) = heap.pop() {
            if f64::from_bits(d2_bits) > nearest.bound() {
                break;
            }
            if level == 0 || hi - lo <= LEAF_POINTS {
                for i in lo..hi {
                    if i != skip {
                        nearest.offer(squared_distance(q, &self.positions[i]));
                    }
                }
                continue;
            }
            let shift = 3 * (level - 1);
            let mut start = lo;
            for child in 0..8 {
                let cp = prefix << 3 | child;
                let end = start + self.keys[start..hi].partition_point(|&k| k >> shift <= cp);
                if end > start {
                    let d2 = self.node_distance2(level - 1, cp, q);
                    if d2 <= nearest.bound() {
                        heap.push(Reverse((d2.to_bits(), level - 1, cp, start, end)));
                    }
                }
                start = end;
            }
        }
    }

    /// Answers, for each of the window's first `queries` points, `answer(index,
    /// position, d2, within)` with `d2` its `k` smallest squared distances to the other
    /// points of the window, ascending, m² (fewer when the window holds
    /// fewer), and `within` the number of other points within the radius
    /// of `radius` (inclusive), counted up to its `enough` (0 without a
    /// radius). Exact; in parallel over cubes.
    pub fn neighbours<T, F>(
        &self,
        queries: usize,
        k: usize,
        radius: Option<RadiusCount>,
        answer: F,
    ) -> Vec<T>
    where
        T: Send + Default + Clone,
        F: Fn(usize, &[f64; 3], &[f64], usize) -> T + Sync,
    {
        let queries = queries.min(self.positions.len());
        // The octree level whose 3 × 3 × 3 block holds every point within
        // the radius of a query in its centre node: on each axis its nodes
        // are at least the radius wide (slack included), or one cube spans
        // the axis (the block then reaches both ends of it).
        let radius = radius.map(
            |RadiusCount {
                 radius_m: r,
                 enough,
             }| {
                let short = |level: u32| {
                    let node_m = self.cell_m * (1u64 << level) as f64;
                    (0..3).any(|a| self.cells[a] > 1 && node_m - self.slack_m[a] < r)
                };
                let mut level = 0;
                while level < self.top_level && short(level) {
                    level += 1;
                }
                (level, r * r, enough)
            },
        );
        let mut sorted_answers = vec![T::default(); self.positions.len()];
        let mut per_cell: Vec<(usize, &mut [T])> = Vec::with_capacity(self.cell_starts.len());
        let mut rest = sorted_answers.as_mut_slice();
        for w in self.cell_starts.windows(2) {
            let (cell, tail) = rest.split_at_mut((w[1] - w[0]) as usize);
            per_cell.push((w[0] as usize, cell));
            rest = tail;
        }
        per_cell.into_par_iter().with_min_len(64).for_each_init(
            || {
                (
                    Nearest::new(k),
                    Vec::with_capacity(27),
                    Vec::with_capacity(27),
                    Vec::with_capacity(27),
                    Candidates::default(),
                    f64::INFINITY,
                    BinaryHeap::new(),
                )
            },
            |(nearest, block, wide_block, radius_block, candidates, hint2, heap), (start, out)| {
                if !self.original[start..start + out.len()]
                    .iter()
                    .any(|&o| (o as usize) < queries)
                {
                    return;
                }
                let cube = demorton(self.keys[start]);
                // The cube's own block, and the radius level's block, are
                // the same for every point of the cube (clearances differ).
                self.cube_block(cube, block);
                // The block's points, the centre cube's first (so sorted
                // point `start + at` is candidate `at`), gathered once for
                // all queries of the cube.
                if k > 0 {
                    candidates.gather(&self.positions, block);
                }
                // The block of cubes twice as large, for the points whose
                // k-th neighbour lies beyond the first (built when needed).
                let wide = cube.map(|c| c >> 1);
                let mut wide_ready = false;
                if let Some((level, _, _)) = radius {
                    self.block(level, cube.map(|c| c >> level), radius_block);
                }
                for (at, slot) in out.iter_mut().enumerate() {
                    let j = start + at;
                    let original = self.original[j] as usize;
                    if original >= queries {
                        continue;
                    }
                    let q = &self.positions[j];
                    nearest.reset();
                    if k > 0 {
                        let clearance = self.clearance(0, cube, q);
                        let clearance2 = clearance * clearance;
                        candidates.distances(q, at);
                        // First only the candidates within a guess of the
                        // k-th distance (from the query before): when k of
                        // them are, they are the k nearest of all, and
                        // nearer than the clearance; else all within it.
                        let guess2 = *hint2 * HINT_FACTOR;
                        if guess2 < clearance2 {
                            candidates.offer_within(guess2, nearest);
                            if !nearest.full() {
                                nearest.reset();
                                candidates.offer_within(clearance2, nearest);
                            }
                        } else {
                            candidates.offer_within(clearance2, nearest);
                        }
                        let mut proven = nearest.proven(clearance);
                        if proven {
                            *hint2 = nearest.bound();
                        }
                        if !proven && self.top_level >= 1 {
                            if !wide_ready {
                                self.block(1, wide, wide_block);
                                wide_ready = true;
                            }
                            nearest.reset();
                            self.scan(q, j, wide_block, nearest);
                            proven = nearest.proven(self.clearance(1, wide, q));
                        }
                        if !proven {
                            nearest.reset();
                            self.descend(q, j, heap, nearest);
                        }
                    }
                    let within = match radius {
                        Some((_, r2, enough)) => radius_block
                            .iter()
                            .filter(|node| node.distance2(q) <= r2)
                            .flat_map(|node| node.points.clone())
                            .filter(|&i| i != j && squared_distance(q, &self.positions[i]) <= r2)
                            .take(enough)
                            .count(),
                        None => 0,
                    };
                    *slot = answer(original, q, nearest.found(), within);
                }
            },
        );
        let mut answers = vec![T::default(); queries];
        for (j, a) in sorted_answers.into_iter().enumerate() {
            let o = self.original[j] as usize;
            if o < queries {
                answers[o] = a;
            }
        }
        answers
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic stream of 64-bit values (splitmix64).
    fn values(n: usize, seed: u64) -> Vec<u64> {
        let mut s = seed;
        (0..n)
            .map(|_| {
                s = s.wrapping_add(0x9E37_79B9_7F4A_7C15);
                let mut z = s;
                z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
                z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
                z ^ (z >> 31)
            })
            .collect()
    }

    #[test]
    fn sort_keys_orders_pairs_as_the_comparison_sort() {
        // Keys of 63 bits (all digits used; the pairs sorted), of 20 bits
        // with many equal keys (the index breaks ties; packed in one u64),
        // with the low digits all equal (passes skipped), all zero, and none.
        for (n, mask) in [
            (50_000, u64::MAX >> 1),
            (50_000, (1 << 20) - 1),
            (20_000, 0xfff << 22),
            (5_000, 0xff),
            (100, 0),
            (1, 0xff),
            (0, 0),
        ] {
            let keys: Vec<u64> = values(n, n as u64 ^ mask)
                .into_iter()
                .map(|v| v & mask)
                .collect();
            let mut want: Vec<(u64, u32)> = keys
                .iter()
                .enumerate()
                .map(|(i, &k)| (k, i as u32))
                .collect();
            want.sort_unstable();
            let got = sort_keys(n, bit_length(mask), |i| keys[i]);
            assert_eq!(got, want, "{n} keys & {mask:#x}");
        }
    }

    #[test]
    fn cube_index_finds_every_cube_and_no_other() {
        // The cubes of a plane (the same low bits in every group) and of a
        // random scatter, with tables below and above the group size.
        for n in [3usize, 40, 300, 20_000] {
            let side = (n as f64).sqrt().ceil() as u64;
            let mut keys: Vec<u64> = (0..n as u64)
                .map(|i| morton([i % side, i / side, 7]))
                .chain(values(n, 7).into_iter().map(|v| v & ((1 << 45) - 1)))
                .collect();
            keys.sort_unstable();
            keys.dedup();
            let index = CubeIndex::new(&keys);
            for (at, &k) in keys.iter().enumerate() {
                assert_eq!(index.get(k), Some(at), "{n}: key {k:#x}");
            }
            let absent = (0..n as u64)
                .map(|i| morton([i % side, i / side, 8]))
                .filter(|k| keys.binary_search(k).is_err());
            for k in absent {
                assert_eq!(index.get(k), None, "{n}: absent key {k:#x}");
            }
        }
    }

    /// The proof of absence on x and y survives an absurd z: the slack
    /// of each axis follows that axis's coordinates only.
    #[test]
    fn an_absurd_axis_does_not_blind_the_proofs_on_the_others() {
        let pts: Vec<[f64; 3]> = (0..10_000)
            .map(|i| [f64::from(i % 100) * 0.1, f64::from(i / 100) * 0.1, 1e287])
            .collect();
        let grid = CellGrid::new(&pts).unwrap();
        assert!(grid.slack_m[0] < 1e-6 && grid.slack_m[1] < 1e-6);
        let q = [5.0, 5.0, 1e287];
        let cube = [0, 1, 2].map(|a| ((q[a] - grid.origin[a]) / grid.cell_m) as u64);
        assert!(grid.clearance(0, cube, &q) > 0.5 * grid.cell_m);
    }
}
