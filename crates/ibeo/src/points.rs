//! Scan points in the sensor frame (ISO 8855 / REP-103: x forward, y left,
//! z up, origin at the scanner), with a per-point time.
//!
//! - Horizontal angle: `h = ticks · 2π / ticks_per_rotation` (1/32° on a
//!   LUX), positive to the left.
//! - Elevation per layer: `e = (layer − 1.5) · 0.8°` (−1.2, −0.4, +0.4,
//!   +1.2°; layer 0 lowest), or its mirror image with
//!   [`LayerOrder::Layer0Highest`], as the sources disagree on the sign.
//! - `x = r·cos e·cos h`, `y = r·cos e·sin h`, `z = r·sin e`, r = cm / 100.
//! - Time: linear in angle from the scan start time at the start angle to
//!   the end time at the end angle (clamped to that span; a scan whose start
//!   and end angles coincide gives every point the start time). Both points
//!   of a fired layer pair share an angle, so they share a time.

use crate::scan::Scan;

/// Vertical spacing of the layers of a 4-layer LUX, degrees.
pub const LAYER_SPACING_DEG: f64 = 0.8;

/// Which way the layers are numbered.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum LayerOrder {
    /// Layer 0 is the lowest beam (−1.2°): Ibeo SDK, SICK libsick_ldmrs, snark.
    #[default]
    Layer0Lowest,
    /// Layer 0 is the highest beam (+1.2°).
    Layer0Highest,
}

/// How scans become sensor-frame points.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointConfig {
    /// Layer numbering (elevation sign).
    pub layer_order: LayerOrder,
    /// Drop points nearer than this, metres (zero distances are always dropped).
    pub min_range_m: f64,
    /// Drop points farther than this, metres.
    pub max_range_m: f64,
}

impl Default for PointConfig {
    fn default() -> Self {
        PointConfig {
            layer_order: LayerOrder::Layer0Lowest,
            min_range_m: 0.0,
            max_range_m: f64::INFINITY,
        }
    }
}

impl PointConfig {
    /// Elevation of a layer, radians (layers beyond 3 continue the 0.8° spacing).
    pub fn elevation_rad(&self, layer: u8) -> f64 {
        let e = (f64::from(layer) - 1.5) * LAYER_SPACING_DEG;
        match self.layer_order {
            LayerOrder::Layer0Lowest => e.to_radians(),
            LayerOrder::Layer0Highest => (-e).to_radians(),
        }
    }
}

/// Sensor-frame points of one or more scans, as parallel arrays.
///
/// Batches are reused: [`LuxPointBatch::clear`] keeps the allocations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LuxPointBatch {
    /// x (forward), metres.
    pub x: Vec<f32>,
    /// y (left), metres.
    pub y: Vec<f32>,
    /// z (up), metres.
    pub z: Vec<f32>,
    /// Measurement time, UNIX seconds on the sensor's NTP clock (negative
    /// when the sensor was never synchronised and counts from 1900).
    pub time_s: Vec<f64>,
    /// Horizontal angle, degrees, positive to the left.
    pub angle_deg: Vec<f32>,
    /// Radial distance, metres.
    pub range_m: Vec<f32>,
    /// Layer, 0-based.
    pub layer: Vec<u8>,
    /// Echo, 0-based.
    pub echo: Vec<u8>,
    /// Point flags (0x01 transparent, 0x02 clutter, 0x04 ground, 0x08 dirt).
    pub flags: Vec<u8>,
    /// Echo pulse width, cm.
    pub echo_width_cm: Vec<u16>,
    /// Scan number the point came from.
    pub scan_number: Vec<u16>,
}

impl LuxPointBatch {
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
        self.angle_deg.clear();
        self.range_m.clear();
        self.layer.clear();
        self.echo.clear();
        self.flags.clear();
        self.echo_width_cm.clear();
        self.scan_number.clear();
    }

    fn reserve(&mut self, n: usize) {
        self.x.reserve(n);
        self.y.reserve(n);
        self.z.reserve(n);
        self.time_s.reserve(n);
        self.angle_deg.reserve(n);
        self.range_m.reserve(n);
        self.layer.reserve(n);
        self.echo.reserve(n);
        self.flags.reserve(n);
        self.echo_width_cm.reserve(n);
        self.scan_number.reserve(n);
    }
}

/// What [`scan_points`] did with a scan's points.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PointCounts {
    /// Points appended.
    pub points: u64,
    /// Points with distance 0 (no return).
    pub zero_distance: u64,
    /// Points outside the configured range.
    pub out_of_range: u64,
}

impl PointCounts {
    /// Adds another scan's counts to these.
    pub fn merge(&mut self, o: &PointCounts) {
        self.points += o.points;
        self.zero_distance += o.zero_distance;
        self.out_of_range += o.out_of_range;
    }
}

/// The time of a point at `angle_ticks` in a scan: linear from the start
/// time at the start angle to the end time at the end angle, clamped;
/// UNIX seconds on the sensor clock.
pub fn point_time_s(scan: &Scan<'_>, angle_ticks: i16) -> f64 {
    let h = scan.header();
    let start = h.start_angle.get();
    let end = h.end_angle.get();
    let t0 = crate::NtpTime(h.start_time.get());
    let span = crate::NtpTime(h.end_time.get()).seconds_since(t0);
    t0.to_unix_seconds() + span * angle_fraction(start, end, angle_ticks)
}

/// `(start − a) / (start − end)` clamped to [0, 1]; 0 when start == end.
#[inline]
fn angle_fraction(start: i16, end: i16, a: i16) -> f64 {
    let sweep = i32::from(start) - i32::from(end);
    if sweep == 0 {
        return 0.0;
    }
    ((i32::from(start) - i32::from(a)) as f64 / sweep as f64).clamp(0.0, 1.0)
}

/// Appends the points of `scan` to `out` in the sensor frame.
///
/// ```
/// let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
///     "/../../tests/fixtures/ibeo/ldmrs_scan_2202_139pts.idc")).unwrap();
/// let scan = ibeo::Message::parse(&bytes, 0).unwrap().scan().unwrap();
/// let mut batch = ibeo::LuxPointBatch::default();
/// let counts = ibeo::scan_points(&scan, &ibeo::PointConfig::default(), &mut batch);
/// assert_eq!((counts.points, batch.len()), (139, 139));
/// // The first point: layer 0 (−1.2°), 50° to the left, 1.25 m away.
/// assert!((batch.y[0] - 1.25 * (1.2f32.to_radians()).cos() * 50f32.to_radians().sin()).abs() < 1e-6);
/// ```
pub fn scan_points(scan: &Scan<'_>, config: &PointConfig, out: &mut LuxPointBatch) -> PointCounts {
    let h = scan.header();
    let scan_number = h.scan_number.get();
    let start = h.start_angle.get();
    let end = h.end_angle.get();
    let t0 = crate::NtpTime(h.start_time.get());
    let t0_unix = t0.to_unix_seconds();
    let span = crate::NtpTime(h.end_time.get()).seconds_since(t0);
    let rad_per_tick = std::f64::consts::TAU / f64::from(h.ticks_per_rotation.get().max(1));
    // Per-layer elevation sines and cosines (16 nibble values).
    let mut sin_e = [0.0f64; 16];
    let mut cos_e = [0.0f64; 16];
    for l in 0..16u8 {
        let e = config.elevation_rad(l);
        sin_e[usize::from(l)] = e.sin();
        cos_e[usize::from(l)] = e.cos();
    }
    let mut counts = PointCounts::default();
    out.reserve(scan.len());
    for r in scan.records() {
        let d_cm = r.distance.get();
        if d_cm == 0 {
            counts.zero_distance += 1;
            continue;
        }
        let range = f64::from(d_cm) * 0.01;
        if range < config.min_range_m || range > config.max_range_m {
            counts.out_of_range += 1;
            continue;
        }
        let layer = r.layer_echo & 0x0F;
        let ticks = r.angle.get();
        let hz = f64::from(ticks) * rad_per_tick;
        let (sh, ch) = hz.sin_cos();
        let li = usize::from(layer);
        let xy = range * cos_e[li];
        out.x.push((xy * ch) as f32);
        out.y.push((xy * sh) as f32);
        out.z.push((range * sin_e[li]) as f32);
        out.time_s
            .push(t0_unix + span * angle_fraction(start, end, ticks));
        out.angle_deg.push(hz.to_degrees() as f32);
        out.range_m.push(range as f32);
        out.layer.push(layer);
        out.echo.push(r.layer_echo >> 4);
        out.flags.push(r.flags);
        out.echo_width_cm.push(r.echo_pulse_width.get());
        out.scan_number.push(scan_number);
        counts.points += 1;
    }
    counts
}
