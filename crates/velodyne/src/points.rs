//! Sensor-frame points: a struct-of-arrays batch for speed, and a plain
//! per-point view for embedding.

/// One decoded return in the LiDAR frame (REP-103: x forward, y left, z up,
/// origin at the optical centre).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SensorPoint {
    /// x (forward), metres.
    pub x: f32,
    /// y (left), metres.
    pub y: f32,
    /// z (up), metres.
    pub z: f32,
    /// Firing time, seconds: the caller's time base plus µs past the hour
    /// plus the firing's offset from the timing table.
    pub time_s: f64,
    /// Calibrated reflectivity, 0–255.
    pub intensity: u8,
    /// Laser rank by elevation, 0 = lowest.
    pub ring: u16,
    /// Rotor azimuth at the firing, degrees clockwise from +x, in [0, 360).
    pub azimuth_deg: f32,
    /// Measured range, metres (after the calibration's distance offset).
    pub range_m: f32,
    /// Return number, 1 = nearest (LAS convention).
    pub return_number: u8,
    /// Number of returns of this firing (1 or 2).
    pub number_of_returns: u8,
}

/// Decoded points as parallel arrays (struct of arrays).
///
/// Batches are reused: [`PointBatch::clear`] keeps the allocations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct PointBatch {
    /// x (forward), metres.
    pub x: Vec<f32>,
    /// y (left), metres.
    pub y: Vec<f32>,
    /// z (up), metres.
    pub z: Vec<f32>,
    /// Firing time, seconds (see [`SensorPoint::time_s`]).
    pub time_s: Vec<f64>,
    /// Calibrated reflectivity, 0–255.
    pub intensity: Vec<u8>,
    /// Laser rank by elevation, 0 = lowest.
    pub ring: Vec<u16>,
    /// Rotor azimuth at the firing, degrees clockwise from +x.
    pub azimuth_deg: Vec<f32>,
    /// Range, metres.
    pub range_m: Vec<f32>,
    /// Return number, 1 = nearest.
    pub return_number: Vec<u8>,
    /// Number of returns of the firing.
    pub number_of_returns: Vec<u8>,
}

impl PointBatch {
    /// An empty batch with room for `n` points.
    pub fn with_capacity(n: usize) -> PointBatch {
        PointBatch {
            x: Vec::with_capacity(n),
            y: Vec::with_capacity(n),
            z: Vec::with_capacity(n),
            time_s: Vec::with_capacity(n),
            intensity: Vec::with_capacity(n),
            ring: Vec::with_capacity(n),
            azimuth_deg: Vec::with_capacity(n),
            range_m: Vec::with_capacity(n),
            return_number: Vec::with_capacity(n),
            number_of_returns: Vec::with_capacity(n),
        }
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// Whether the batch holds no point.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Removes all points, keeping the allocations.
    pub fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        self.time_s.clear();
        self.intensity.clear();
        self.ring.clear();
        self.azimuth_deg.clear();
        self.range_m.clear();
        self.return_number.clear();
        self.number_of_returns.clear();
    }

    /// Keeps the first `n` points (all when there are fewer), keeping the
    /// allocations.
    pub fn truncate(&mut self, n: usize) {
        self.x.truncate(n);
        self.y.truncate(n);
        self.z.truncate(n);
        self.time_s.truncate(n);
        self.intensity.truncate(n);
        self.ring.truncate(n);
        self.azimuth_deg.truncate(n);
        self.range_m.truncate(n);
        self.return_number.truncate(n);
        self.number_of_returns.truncate(n);
    }

    /// Reserves room for `n` more points.
    pub fn reserve(&mut self, n: usize) {
        self.x.reserve(n);
        self.y.reserve(n);
        self.z.reserve(n);
        self.time_s.reserve(n);
        self.intensity.reserve(n);
        self.ring.reserve(n);
        self.azimuth_deg.reserve(n);
        self.range_m.reserve(n);
        self.return_number.reserve(n);
        self.number_of_returns.reserve(n);
    }

    /// Appends one point.
    #[inline]
    pub fn push(&mut self, p: SensorPoint) {
        self.x.push(p.x);
        self.y.push(p.y);
        self.z.push(p.z);
        self.time_s.push(p.time_s);
        self.intensity.push(p.intensity);
        self.ring.push(p.ring);
        self.azimuth_deg.push(p.azimuth_deg);
        self.range_m.push(p.range_m);
        self.return_number.push(p.return_number);
        self.number_of_returns.push(p.number_of_returns);
    }

    /// Appends points, column by column (one tight copy loop per column
    /// instead of ten pushes per point).
    pub fn extend_from_points(&mut self, points: &[SensorPoint]) {
        self.x.extend(points.iter().map(|p| p.x));
        self.y.extend(points.iter().map(|p| p.y));
        self.z.extend(points.iter().map(|p| p.z));
        self.time_s.extend(points.iter().map(|p| p.time_s));
        self.intensity.extend(points.iter().map(|p| p.intensity));
        self.ring.extend(points.iter().map(|p| p.ring));
        self.azimuth_deg
            .extend(points.iter().map(|p| p.azimuth_deg));
        self.range_m.extend(points.iter().map(|p| p.range_m));
        self.return_number
            .extend(points.iter().map(|p| p.return_number));
        self.number_of_returns
            .extend(points.iter().map(|p| p.number_of_returns));
    }

    /// Appends all points of another batch.
    pub fn extend_from(&mut self, other: &PointBatch) {
        self.x.extend_from_slice(&other.x);
        self.y.extend_from_slice(&other.y);
        self.z.extend_from_slice(&other.z);
        self.time_s.extend_from_slice(&other.time_s);
        self.intensity.extend_from_slice(&other.intensity);
        self.ring.extend_from_slice(&other.ring);
        self.azimuth_deg.extend_from_slice(&other.azimuth_deg);
        self.range_m.extend_from_slice(&other.range_m);
        self.return_number.extend_from_slice(&other.return_number);
        self.number_of_returns
            .extend_from_slice(&other.number_of_returns);
    }

    /// The point at `i`, if any.
    pub fn get(&self, i: usize) -> Option<SensorPoint> {
        (i < self.len()).then(|| SensorPoint {
            x: self.x[i],
            y: self.y[i],
            z: self.z[i],
            time_s: self.time_s[i],
            intensity: self.intensity[i],
            ring: self.ring[i],
            azimuth_deg: self.azimuth_deg[i],
            range_m: self.range_m[i],
            return_number: self.return_number[i],
            number_of_returns: self.number_of_returns[i],
        })
    }

    /// Iterates over the points.
    pub fn iter(&self) -> impl ExactSizeIterator<Item = SensorPoint> + '_ {
        (0..self.len()).map(|i| self.get(i).expect("index below len"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn points_extended_column_by_column_are_the_points_pushed() {
        let points: Vec<SensorPoint> = (0..1000u16)
            .map(|i| SensorPoint {
                x: f32::from(i) * 0.5,
                y: -f32::from(i),
                z: f32::from(i % 7),
                time_s: 1.0e9 + f64::from(i) * 1e-6,
                intensity: (i % 256) as u8,
                ring: i % 16,
                azimuth_deg: f32::from(i % 360),
                range_m: 1.0 + f32::from(i),
                return_number: 1 + (i % 2) as u8,
                number_of_returns: 2,
            })
            .collect();
        let mut pushed = PointBatch::default();
        let mut extended = PointBatch::default();
        pushed.push(points[0]);
        extended.push(points[0]);
        for p in &points[1..] {
            pushed.push(*p);
        }
        extended.extend_from_points(&points[1..600]);
        extended.extend_from_points(&[]);
        extended.extend_from_points(&points[600..]);
        assert_eq!(pushed, extended);
        assert!(extended.iter().eq(points.iter().copied()));
    }
}
