//! Distance statistics with bounded memory: count, mean, RMS, max exactly;
//! percentiles from a fine histogram; a coarse histogram for people.
//!
//! Percentiles: distances fall into fine bins of 1 µm below 1 mm and of
//! 0.1 % relative width above (up to 1 km; beyond, one overflow bin). Each
//! bin keeps its count and the sum of its distances, and a percentile
//! (nearest rank) is the mean of the distances in the bin holding that rank,
//! so it is exact when those are equal and otherwise off by less than the
//! bin's width (1 µm, or 0.1 %). Memory: ~15 000 bins, whatever the count.
//!
//! Display histogram (fixed bins, metres): 0.5 mm wide from 0 to 5 mm, 5 mm
//! wide from 5 mm to 5 cm, then 5, 10, 20, 50 cm, 1, 2, 5, 10 m and a last
//! open bin from 10 m up.

const FINE_LINEAR_BINS: usize = 1000;
const FINE_LINEAR_WIDTH_M: f64 = 1e-6;
const FINE_LOG_START_M: f64 = 1e-3;
const FINE_LOG_RATIO: f64 = 1.001;
const FINE_LOG_END_M: f64 = 1e3;

fn fine_bins() -> usize {
    FINE_LINEAR_BINS
        + ((FINE_LOG_END_M / FINE_LOG_START_M).ln() / FINE_LOG_RATIO.ln()).ceil() as usize
        + 1
}

fn fine_index(d: f64, bins: usize) -> usize {
    if d < FINE_LOG_START_M {
        ((d / FINE_LINEAR_WIDTH_M) as usize).min(FINE_LINEAR_BINS - 1)
    } else {
        let i = ((d / FINE_LOG_START_M).ln() / FINE_LOG_RATIO.ln()) as usize;
        (FINE_LINEAR_BINS + i).min(bins - 1)
    }
}

/// The lower edges of the display histogram's bins, metres; the last bin is
/// open above.
pub fn display_edges_m() -> Vec<f64> {
    let mut edges: Vec<f64> = (0..=10).map(|i| f64::from(i) * 0.0005).collect();
    edges.extend((2..=10).map(|i| f64::from(i) * 0.005));
    edges.extend([0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0]);
    edges
}

/// One bin of the display histogram.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HistogramBin {
    /// Lower edge (inclusive), metres.
    pub from_m: f64,
    /// Upper edge (exclusive), metres; `None` for the last, open bin.
    pub to_m: Option<f64>,
    /// Distances in the bin.
    pub count: u64,
}

/// Summary statistics of a set of distances, metres.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceStats {
    /// Distances measured (finite).
    pub count: u64,
    /// Points with no finite distance (e.g. outside a height field), not in the statistics.
    pub unmeasured: u64,
    /// Mean distance.
    pub mean_m: f64,
    /// Root mean square distance.
    pub rms_m: f64,
    /// Median (nearest rank).
    pub p50_m: f64,
    /// 95th percentile.
    pub p95_m: f64,
    /// 99th percentile.
    pub p99_m: f64,
    /// Largest distance (exact).
    pub max_m: f64,
    /// The display histogram; counts sum to `count`.
    pub histogram: Vec<HistogramBin>,
    /// The tolerance used for `within_tolerance`, metres.
    pub tolerance_m: f64,
    /// Distances ≤ `tolerance_m`.
    pub within_tolerance: u64,
}

/// Accumulates distances one by one in bounded memory.
#[derive(Debug, Clone)]
pub struct DistanceAccumulator {
    count: u64,
    unmeasured: u64,
    sum: f64,
    sum_sq: f64,
    max: f64,
    fine_counts: Vec<u64>,
    fine_sums: Vec<f64>,
    edges: Vec<f64>,
    display: Vec<u64>,
    tolerance_m: f64,
    within: u64,
}

impl DistanceAccumulator {
    /// An empty accumulator; `tolerance_m` is the threshold counted by
    /// [`DistanceStats::within_tolerance`].
    pub fn new(tolerance_m: f64) -> DistanceAccumulator {
        let bins = fine_bins();
        let edges = display_edges_m();
        DistanceAccumulator {
            count: 0,
            unmeasured: 0,
            sum: 0.0,
            sum_sq: 0.0,
            max: 0.0,
            fine_counts: vec![0; bins],
            fine_sums: vec![0.0; bins],
            display: vec![0; edges.len()],
            edges,
            tolerance_m,
            within: 0,
        }
    }

    /// Adds one distance, metres (non-finite or negative: counted as unmeasured).
    pub fn push(&mut self, d: f64) {
        if !(d.is_finite() && d >= 0.0) {
            self.unmeasured += 1;
            return;
        }
        self.count += 1;
        self.sum += d;
        self.sum_sq += d * d;
        self.max = self.max.max(d);
        let i = fine_index(d, self.fine_counts.len());
        self.fine_counts[i] += 1;
        self.fine_sums[i] += d;
        let j = self.edges.partition_point(|&e| e <= d).saturating_sub(1);
        self.display[j] += 1;
        if d <= self.tolerance_m {
            self.within += 1;
        }
    }

    /// Distances added so far (finite).
    pub fn count(&self) -> u64 {
        self.count
    }

    /// The percentile `q` in [0, 1] by nearest rank, metres (0 when empty).
    pub fn percentile(&self, q: f64) -> f64 {
        if self.count == 0 {
            return 0.0;
        }
        let rank = ((q * self.count as f64).ceil() as u64).clamp(1, self.count);
        let mut seen = 0u64;
        for (c, s) in self.fine_counts.iter().zip(&self.fine_sums) {
            seen += c;
            if seen >= rank {
                return (s / *c as f64).min(self.max);
            }
        }
        self.max
    }

    /// The statistics of everything added.
    pub fn finish(&self) -> DistanceStats {
        let n = self.count as f64;
        let (mean, rms) = if self.count == 0 {
            (0.0, 0.0)
        } else {
            (self.sum / n, (self.sum_sq / n).sqrt())
        };
        let histogram = self
            .edges
            .iter()
            .enumerate()
            .map(|(i, &from_m)| HistogramBin {
                from_m,
                to_m: self.edges.get(i + 1).copied(),
                count: self.display[i],
            })
            .collect();
        DistanceStats {
            count: self.count,
            unmeasured: self.unmeasured,
            mean_m: mean,
            rms_m: rms,
            p50_m: self.percentile(0.50),
            p95_m: self.percentile(0.95),
            p99_m: self.percentile(0.99),
            max_m: self.max,
            histogram,
            tolerance_m: self.tolerance_m,
            within_tolerance: self.within,
        }
    }
}

/// The result of `compare`: the distance statistics and the coverage.
#[derive(Debug, Clone, PartialEq)]
pub struct DistanceReport {
    /// Distances from each measured point of A to B (or to the scene).
    pub stats: DistanceStats,
    /// Cloud to cloud: the fraction of B's points with a point of A within
    /// the tolerance; cloud to scene: the fraction of A within the tolerance.
    pub coverage: f64,
    /// Points of A read from the file (before subsampling).
    pub points_read: u64,
}
