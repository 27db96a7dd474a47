//! Passive clock synchronisation of a sensor stream to the host clock
//! (after Olson, "A passive solution to the sensor synchronization
//! problem", IROS 2010).
//!
//! Every message of a stream carries the sensor's own time `s` and the
//! host's receive time `r` (pcap or MCAP `log_time`). The host receives a
//! message only after the event it describes: `r = s·(1 + skew) + offset +
//! known_delay + latency` with `latency ≥ 0`. Transport latency is always
//! positive, so the *lower envelope* of `r − s` is the best estimate of the
//! clock offset — never the mean. With `x = s − reference_s` and
//! `y = r − s − known_delay`, the mapping is the line `y = offset + skew·x`
//! that lies below every point (`latency ≥ 0`), has `|skew| ≤ max_skew`,
//! and lies as high as possible on average: maximise `offset + skew·x̄`, the
//! linear program of Moon, Skelly and Towsley (1999) that Olson's method
//! also solves. Its optimum is an edge of the lower convex hull of the
//! points (the one above the mean `x̄`), or, when that edge is steeper than
//! the bound, the hull vertex supporting a line of the bounded slope. The
//! hull is kept incrementally, so the online form ([`OnlineSync`]) costs
//! amortised O(1) per sample and O(log h) per mapping.
//!
//! Robustness:
//! - an initial transient (a backlog of messages delivered late, a device
//!   waking up) sits *above* the envelope and does not move it;
//! - a sensor clock reset or jump starts a new segment: a sample whose
//!   latency would be negative by more than `reset_threshold_s` (the sensor
//!   clock jumped forward), a sensor or host time running backwards by more
//!   than that, or `reset_confirm_samples` consecutive samples later than
//!   the envelope by more than that (the sensor clock jumped back).
//!
//! Known delays are the caller's: a Velodyne data packet leaves the sensor
//! 12 firing-block periods (24 × 55.296 µs = 1.327 ms for a VLP-16 in single
//! return mode) after its own timestamp, so its stream uses
//! `known_delay_s = 1.327e-3`; the estimated offset then maps the packet
//! timestamp itself. The minimum transport latency cannot be observed and is
//! part of the offset.
//!
//! ```
//! use georef::clock_sync::{SyncConfig, estimate};
//! // Sensor time s, host time r = s + 100 s + 1 ms latency (+ jitter).
//! let pairs: Vec<(f64, f64)> = (0..100)
//!     .map(|i| {
//!         let s = i as f64 * 0.01;
//!         (s, s + 100.0 + 1e-3 + if i % 3 == 0 { 0.0 } else { 2e-3 })
//!     })
//!     .collect();
//! let report = estimate(&pairs, &SyncConfig::default()).unwrap();
//! let m = report.mapping().unwrap();
//! assert!((m.offset_s - 100.001).abs() < 1e-9);
//! assert!(m.skew.abs() < 1e-9);
//! assert!((m.to_host(0.5) - 100.501).abs() < 1e-9);
//! assert!((m.to_sensor(m.to_host(0.5)) - 0.5).abs() < 1e-9);
//! assert_eq!(report.segments.len(), 1);
//! ```

use crate::error::{Error, Result};

/// A linear map from a sensor clock to the host clock, seconds:
/// `host = sensor + offset_s + skew·(sensor − reference_s)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClockMapping {
    /// Host time minus sensor time at `reference_s`, seconds.
    pub offset_s: f64,
    /// Rate error of the sensor clock relative to the host clock
    /// (dimensionless; 50e-6 = the host counts 50 ppm more).
    pub skew: f64,
    /// Sensor time (seconds) at which `offset_s` applies.
    pub reference_s: f64,
}

impl ClockMapping {
    /// The identity: host time = sensor time.
    pub const IDENTITY: ClockMapping = ClockMapping {
        offset_s: 0.0,
        skew: 0.0,
        reference_s: 0.0,
    };

    /// Host time (seconds) of sensor time `sensor_s` (seconds).
    #[inline]
    pub fn to_host(&self, sensor_s: f64) -> f64 {
        sensor_s + self.offset_s + self.skew * (sensor_s - self.reference_s)
    }

    /// Sensor time (seconds) of host time `host_s` (seconds); the inverse
    /// of [`to_host`](Self::to_host).
    #[inline]
    pub fn to_sensor(&self, host_s: f64) -> f64 {
        self.reference_s + (host_s - self.offset_s - self.reference_s) / (1.0 + self.skew)
    }
}

/// Time on sensor B's clock (seconds) of time `a_s` on sensor A's clock,
/// both synchronised to the same host clock: `b.to_sensor(a.to_host(a_s))`.
pub fn sensor_to_sensor(a: &ClockMapping, b: &ClockMapping, a_s: f64) -> f64 {
    b.to_sensor(a.to_host(a_s))
}

/// Settings of the synchronisation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncConfig {
    /// Largest clock skew believed possible, |skew| ≤ this (default 1e-4 =
    /// 100 ppm; crystal oscillators are within ±50 ppm).
    pub max_skew: f64,
    /// Known part of the delay between the sensor's timestamp and the host
    /// receive time, seconds (default 0): packet duration, line delay.
    pub known_delay_s: f64,
    /// A jump of the sensor clock larger than this starts a new segment,
    /// seconds (default 0.5). Must exceed the worst transport latency spike.
    pub reset_threshold_s: f64,
    /// Consecutive samples later than the envelope by more than
    /// `reset_threshold_s` that confirm a backward jump (default 5).
    pub reset_confirm_samples: usize,
}

impl Default for SyncConfig {
    fn default() -> Self {
        SyncConfig {
            max_skew: 1e-4,
            known_delay_s: 0.0,
            reset_threshold_s: 0.5,
            reset_confirm_samples: 5,
        }
    }
}

impl SyncConfig {
    fn validate(&self) -> Result<()> {
        let checks: [(&'static str, f64, bool, &'static str); 3] = [
            (
                "max_skew",
                self.max_skew,
                (0.0..0.1).contains(&self.max_skew),
                "[0, 0.1)",
            ),
            (
                "known_delay_s",
                self.known_delay_s,
                self.known_delay_s.is_finite(),
                "the finite numbers",
            ),
            (
                "reset_threshold_s",
                self.reset_threshold_s,
                self.reset_threshold_s.is_finite() && self.reset_threshold_s > 0.0,
                "the finite durations > 0 s",
            ),
        ];
        for (quantity, value, ok, valid) in checks {
            if !ok {
                return Err(Error::OutOfRange {
                    quantity,
                    value,
                    valid,
                });
            }
        }
        Ok(())
    }
}

/// Residual latency `r − known_delay − to_host(s)` over a segment, seconds
/// (≥ 0 by construction; the minimum is 0 up to rounding).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct LatencyStats {
    /// Smallest residual latency, seconds.
    pub min_s: f64,
    /// Median, seconds.
    pub median_s: f64,
    /// 95th percentile, seconds.
    pub p95_s: f64,
    /// Largest, seconds.
    pub max_s: f64,
}

/// One stretch of a stream with one sensor clock (between resets).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SyncSegment {
    /// Index (into the input pairs) of the segment's first sample.
    pub first_index: usize,
    /// One past the index of its last sample.
    pub end_index: usize,
    /// Finite samples in the segment.
    pub samples: usize,
    /// Sensor time of its first sample, seconds.
    pub sensor_start_s: f64,
    /// Sensor time of its last sample, seconds.
    pub sensor_end_s: f64,
    /// The estimated mapping of the segment's sensor clock to the host.
    pub mapping: ClockMapping,
    /// Residual latency statistics under that mapping.
    pub latency: LatencyStats,
}

/// The synchronisation of one stream.
#[derive(Debug, Clone, PartialEq)]
pub struct SyncReport {
    /// Segments in input order (more than one after a sensor clock reset).
    pub segments: Vec<SyncSegment>,
    /// Finite samples used.
    pub samples: usize,
    /// Pairs with a non-finite time (ignored).
    pub rejected: usize,
}

impl SyncReport {
    /// The segment with the most samples (the first of equals); `None` only
    /// for a report with no segments (never from [`estimate`]).
    pub fn primary(&self) -> Option<&SyncSegment> {
        self.segments.iter().rev().max_by_key(|s| s.samples)
    }

    /// The primary segment's mapping.
    pub fn mapping(&self) -> Option<ClockMapping> {
        self.primary().map(|s| s.mapping)
    }

    /// The segment holding input pair `index`.
    pub fn segment_of(&self, index: usize) -> Option<&SyncSegment> {
        let i = self.segments.partition_point(|s| s.end_index <= index);
        self.segments.get(i).filter(|s| s.first_index <= index)
    }
}

/// Estimates the clock mapping of one stream from `(sensor_s, host_s)`
/// pairs in arrival order (seconds). Non-finite pairs are skipped.
///
/// Errors: an invalid `config` ([`Error::OutOfRange`]); no finite pair
/// ([`Error::NoData`]).
pub fn estimate(pairs: &[(f64, f64)], config: &SyncConfig) -> Result<SyncReport> {
    let mut sync = OnlineSync::new(*config)?;
    let mut rejected = 0;
    for &(s, r) in pairs {
        if !sync.push(s, r) {
            rejected += 1;
        }
    }
    let finished = sync.finish();
    if finished.is_empty() {
        return Err(Error::NoData(format!(
            "clock sync needs at least one pair of finite times, got {} pairs",
            pairs.len()
        )));
    }
    let mut segments = Vec::with_capacity(finished.len());
    let mut samples = 0;
    let mut residuals = Vec::new();
    for f in finished {
        residuals.clear();
        let mut start = f64::INFINITY;
        let mut end = f64::NEG_INFINITY;
        for &(s, r) in pairs.get(f.first_index..f.end_index).unwrap_or(&[]) {
            if s.is_finite() && r.is_finite() {
                residuals.push(r - config.known_delay_s - f.mapping.to_host(s));
                start = start.min(s);
                end = end.max(s);
            }
        }
        residuals.sort_by(f64::total_cmp);
        samples += residuals.len();
        segments.push(SyncSegment {
            first_index: f.first_index,
            end_index: f.end_index,
            samples: residuals.len(),
            sensor_start_s: start,
            sensor_end_s: end,
            mapping: f.mapping,
            latency: latency_stats(&residuals),
        });
    }
    Ok(SyncReport {
        segments,
        samples,
        rejected,
    })
}

fn latency_stats(sorted: &[f64]) -> LatencyStats {
    let Some((&min_s, &max_s)) = sorted.first().zip(sorted.last()) else {
        return LatencyStats::default();
    };
    let quantile = |p: f64| {
        let i = ((sorted.len() - 1) as f64 * p).round() as usize;
        sorted[i.min(sorted.len() - 1)]
    };
    LatencyStats {
        min_s,
        median_s: quantile(0.5),
        p95_s: quantile(0.95),
        max_s,
    }
}

/// A finished segment of an [`OnlineSync`]: input index range and mapping.
#[derive(Debug, Clone, Copy, PartialEq)]
struct FinishedSegment {
    first_index: usize,
    end_index: usize,
    mapping: ClockMapping,
}

/// The lower convex hull of one segment's points, with `x = s − reference`
/// and `y = r − s − known_delay − y_base` (small numbers, for exact hull
/// tests).
#[derive(Debug, Clone)]
struct Segment {
    first_index: usize,
    reference_s: f64,
    y_base: f64,
    /// Lower hull vertices, x strictly increasing.
    hull: Vec<(f64, f64)>,
    sum_x: f64,
    count: usize,
    last_s: f64,
    last_r: f64,
    /// The current fit: offset (in y units, without `y_base`) and skew.
    line: (f64, f64),
}

impl Segment {
    fn new(first_index: usize, s: f64, y: f64) -> Self {
        Segment {
            first_index,
            reference_s: s,
            y_base: y,
            hull: Vec::new(),
            sum_x: 0.0,
            count: 0,
            last_s: s,
            last_r: f64::NEG_INFINITY,
            line: (0.0, 0.0),
        }
    }

    fn add(&mut self, s: f64, r: f64, y: f64, max_skew: f64) {
        let p = (s - self.reference_s, y - self.y_base);
        self.sum_x += p.0;
        self.count += 1;
        self.last_s = self.last_s.max(s);
        self.last_r = self.last_r.max(r);
        match self.hull.last() {
            Some(&last) if p.0 < last.0 => {
                // Out of order: rebuild from the hull (rare).
                let mut points = std::mem::take(&mut self.hull);
                points.push(p);
                points.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.total_cmp(&b.1)));
                for q in points {
                    push_lower_hull(&mut self.hull, q);
                }
            }
            _ => push_lower_hull(&mut self.hull, p),
        }
        self.line = fit(&self.hull, self.sum_x / self.count as f64, max_skew);
    }

    /// `y − line(x)` of a new sample (seconds; negative = earlier than the
    /// envelope).
    fn deviation(&self, s: f64, y: f64) -> f64 {
        let x = s - self.reference_s;
        (y - self.y_base) - (self.line.0 + self.line.1 * x)
    }

    fn mapping(&self) -> ClockMapping {
        ClockMapping {
            offset_s: self.y_base + self.line.0,
            skew: self.line.1,
            reference_s: self.reference_s,
        }
    }
}

/// Appends `p` (x ≥ every hull x) to a lower hull, keeping it convex.
fn push_lower_hull(hull: &mut Vec<(f64, f64)>, p: (f64, f64)) {
    if let Some(&last) = hull.last()
        && p.0 == last.0
    {
        if p.1 >= last.1 {
            return;
        }
        hull.pop();
    }
    while hull.len() >= 2 {
        let o = hull[hull.len() - 2];
        let a = hull[hull.len() - 1];
        let cross = (a.0 - o.0) * (p.1 - o.1) - (a.1 - o.1) * (p.0 - o.0);
        if cross <= 0.0 {
            hull.pop();
        } else {
            break;
        }
    }
    hull.push(p);
}

/// The line `y = b + k·x` below every hull vertex with |k| ≤ max_skew that
/// maximises `b + k·x̄`: (b, k).
fn fit(hull: &[(f64, f64)], x_mean: f64, max_skew: f64) -> (f64, f64) {
    let slope = |e: usize| (hull[e + 1].1 - hull[e].1) / (hull[e + 1].0 - hull[e].0);
    match hull.len() {
        0 => (0.0, 0.0),
        1 => (hull[0].1, 0.0),
        n => {
            let edges = n - 1;
            // The edge above the mean x.
            let j = hull
                .partition_point(|v| v.0 <= x_mean)
                .saturating_sub(1)
                .min(edges - 1);
            let k = slope(j).clamp(-max_skew, max_skew);
            // The vertex supporting a line of slope k: the first vertex
            // whose outgoing edge is at least as steep.
            let mut lo = 0;
            let mut hi = edges;
            while lo < hi {
                let mid = (lo + hi) / 2;
                if slope(mid) < k {
                    lo = mid + 1;
                } else {
                    hi = mid;
                }
            }
            let v = hull[lo];
            (v.1 - k * v.0, k)
        }
    }
}

/// Synchronisation while data arrive (for `record --georef`): push each
/// `(sensor_s, host_s)` pair as it comes; [`mapping`](Self::mapping) is
/// the current estimate of the current segment. Memory: the lower hull of
/// the current segment (typically a few dozen points) and at most
/// `reset_confirm_samples` pending samples.
///
/// ```
/// use georef::clock_sync::{OnlineSync, SyncConfig};
/// let mut sync = OnlineSync::new(SyncConfig::default()).unwrap();
/// for i in 0..50 {
///     let s = 10.0 + i as f64 * 0.1;
///     sync.push(s, s + 5.0 + 0.002 * (i % 4) as f64);
/// }
/// let m = sync.mapping().unwrap();
/// assert!((m.to_host(12.0) - 17.0).abs() < 1e-9);
/// ```
#[derive(Debug, Clone)]
pub struct OnlineSync {
    config: SyncConfig,
    current: Option<Segment>,
    /// Samples later than the envelope by more than the threshold:
    /// (index, s, r, y).
    pending: Vec<(usize, f64, f64, f64)>,
    finished: Vec<FinishedSegment>,
    next_index: usize,
}

impl OnlineSync {
    /// A synchroniser with no samples yet. Errors: an invalid `config`.
    pub fn new(config: SyncConfig) -> Result<Self> {
        config.validate()?;
        Ok(OnlineSync {
            config,
            current: None,
            pending: Vec::new(),
            finished: Vec::new(),
            next_index: 0,
        })
    }

    /// Adds a sample: sensor time and host receive time, seconds. Returns
    /// `false` (and ignores it) when either is not finite.
    pub fn push(&mut self, sensor_s: f64, host_s: f64) -> bool {
        let index = self.next_index;
        self.next_index += 1;
        if !(sensor_s.is_finite() && host_s.is_finite()) {
            return false;
        }
        let y = host_s - sensor_s - self.config.known_delay_s;
        let threshold = self.config.reset_threshold_s;
        let max_skew = self.config.max_skew;
        let Some(seg) = self.current.as_mut() else {
            let mut seg = Segment::new(index, sensor_s, y);
            seg.add(sensor_s, host_s, y, max_skew);
            self.current = Some(seg);
            return true;
        };
        let dev = seg.deviation(sensor_s, y);
        let backwards = sensor_s < seg.last_s - threshold || host_s < seg.last_r - threshold;
        if backwards || dev < -threshold {
            self.start_segment(index, sensor_s, host_s, y);
        } else if dev > threshold {
            self.pending.push((index, sensor_s, host_s, y));
            if self.pending.len() >= self.config.reset_confirm_samples.max(1) {
                let pending = std::mem::take(&mut self.pending);
                let (i0, s0, r0, y0) = pending[0];
                self.start_segment(i0, s0, r0, y0);
                if let Some(seg) = self.current.as_mut() {
                    for &(_, s, r, y) in &pending[1..] {
                        seg.add(s, r, y, max_skew);
                    }
                }
            }
        } else {
            for (_, s, r, y) in self.pending.drain(..) {
                seg.add(s, r, y, max_skew);
            }
            seg.add(sensor_s, host_s, y, max_skew);
        }
        true
    }

    fn start_segment(&mut self, index: usize, s: f64, r: f64, y: f64) {
        // Pending samples before the new segment belong to the old one.
        if let Some(mut old) = self.current.take() {
            for (_, ps, pr, py) in self.pending.drain(..) {
                old.add(ps, pr, py, self.config.max_skew);
            }
            self.finished.push(FinishedSegment {
                first_index: old.first_index,
                end_index: index,
                mapping: old.mapping(),
            });
        }
        let mut seg = Segment::new(index, s, y);
        seg.add(s, r, y, self.config.max_skew);
        self.current = Some(seg);
    }

    /// The current segment's mapping, or `None` before the first sample.
    pub fn mapping(&self) -> Option<ClockMapping> {
        self.current.as_ref().map(Segment::mapping)
    }

    /// Segments so far (the current one included).
    pub fn segments(&self) -> usize {
        self.finished.len() + usize::from(self.current.is_some())
    }

    /// Samples in the current segment.
    pub fn current_samples(&self) -> usize {
        self.current.as_ref().map_or(0, |s| s.count)
    }

    fn finish(mut self) -> Vec<FinishedSegment> {
        if let Some(mut seg) = self.current.take() {
            for (_, s, r, y) in self.pending.drain(..) {
                seg.add(s, r, y, self.config.max_skew);
            }
            self.finished.push(FinishedSegment {
                first_index: seg.first_index,
                end_index: self.next_index,
                mapping: seg.mapping(),
            });
        }
        self.finished
    }
}
