//! Finding the true firing behind a georeferenced point.
//!
//! A decoded point carries its laser ring and its firing time; one laser
//! fires every 55.296 µs (VLP-16), so ring and time to within a few µs name
//! one firing of the simulation, whose true world point is in
//! `truth_points.bin`. The Ibeo LUX's returns (`truth_points_lux.bin`) are
//! keyed the same way by layer and time (`rings` = `[0, 1, 2, 3]`): both
//! points of a fired layer pair share a time, but not a layer.

use std::collections::HashMap;

use crate::simulation::TruthPoint;

/// Width of the time bins of the index, seconds.
const BIN_S: f64 = 1e-5;

/// The true firings of a simulation, looked up by ring and time.
///
/// ```
/// use nalgebra::Vector3;
/// use simulate::{TruthIndex, TruthPoint};
/// let truth = vec![TruthPoint {
///     time_gps_s: 1.0e9 + 0.000_123,
///     position: Vector3::new(1.0, 2.0, 3.0),
///     laser: 0,
///     surface: 0,
///     ghost: false,
/// }];
/// // Laser 0 is ring 0 in this table.
/// let index = TruthIndex::new(truth, &[0, 8]);
/// let hit = index.find(0, 1.0e9 + 0.000_124, 2e-6).unwrap();
/// assert_eq!(hit.position.z, 3.0);
/// assert!(index.find(8, 1.0e9 + 0.000_124, 2e-6).is_none());
/// ```
#[derive(Debug, Clone)]
pub struct TruthIndex {
    points: Vec<TruthPoint>,
    bins: HashMap<(u16, i64), Vec<u32>>,
}

impl TruthIndex {
    /// Indexes `points`; `rings[laser]` is the ring of each laser (the
    /// calibration's `rings`), as written in the cloud's `ring` dimension.
    pub fn new(points: Vec<TruthPoint>, rings: &[u16]) -> TruthIndex {
        let mut bins: HashMap<(u16, i64), Vec<u32>> = HashMap::with_capacity(points.len());
        for (i, t) in points.iter().enumerate() {
            let ring = rings.get(usize::from(t.laser)).copied().unwrap_or(t.laser);
            bins.entry((ring, (t.time_gps_s / BIN_S).floor() as i64))
                .or_default()
                .push(i as u32);
        }
        TruthIndex { points, bins }
    }

    /// The true firings, in simulation order.
    pub fn points(&self) -> &[TruthPoint] {
        &self.points
    }

    /// The firing of `ring` nearest in time to `time_gps_s`, if one is
    /// within `tolerance_s` (at most 30 µs is searched).
    pub fn find(&self, ring: u16, time_gps_s: f64, tolerance_s: f64) -> Option<&TruthPoint> {
        let bin = (time_gps_s / BIN_S).floor() as i64;
        let reach = (tolerance_s.min(3e-5) / BIN_S).ceil() as i64 + 1;
        (bin - reach..=bin + reach)
            .filter_map(|b| self.bins.get(&(ring, b)))
            .flatten()
            .map(|&i| &self.points[i as usize])
            .min_by(|a, b| {
                (a.time_gps_s - time_gps_s)
                    .abs()
                    .total_cmp(&(b.time_gps_s - time_gps_s).abs())
            })
            .filter(|c| (c.time_gps_s - time_gps_s).abs() <= tolerance_s)
    }
}
