//! Applanix SBET (smoothed best estimate of trajectory) files.
//!
//! An SBET is a bare array of 136-byte records, 17 little-endian `f64` each
//! (the layout of PDAL's SBET reader):
//!
//! | # | field | unit |
//! | - | ----- | ---- |
//! | 0 | time | GPS seconds of the week |
//! | 1, 2 | latitude, longitude | rad (WGS84) |
//! | 3 | altitude | m above the WGS84 ellipsoid |
//! | 4, 5, 6 | x, y, z velocity | m/s in the wander frame |
//! | 7, 8 | roll, pitch | rad (FRD body in the local level frame) |
//! | 9 | platform heading | rad, from the wander frame's x axis |
//! | 10 | wander angle | rad |
//! | 11, 12, 13 | x, y, z body acceleration | m/s² (FRD body) |
//! | 14, 15, 16 | x, y, z body angular rate | rad/s (FRD body) |
//!
//! True heading = platform heading − wander angle. The wander frame's x axis
//! points at azimuth −wander (clockwise from north), y is 90° to its left and
//! z is up: with α the wander angle, `v_north = vx·cos α − vy·sin α`,
//! `v_east = −vx·sin α − vy·cos α`, `v_down = −vz`. (Checked on PDAL's
//! two-point file: these velocities match the change of position between its
//! records, and the z angular rate matches the change of heading.)
//!
//! An SBET carries no fix quality: it is a post-processed, smoothed
//! trajectory, the best estimate a survey has. Its fixes are marked
//! [`FixQuality::RtkFixed`] so that `require_fix` never drops them; judge its
//! accuracy from the companion SMRMSG file. Times become absolute with the
//! GPS week, which the caller gives (the file does not hold it).
//!
//! ```
//! use sensors::sbet::{SbetView, SbetRecord};
//! let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
//!     "/../../tests/fixtures/sensors/sbet_2_points.sbet")).unwrap();
//! let view = SbetView::new(&bytes);
//! assert_eq!(view.len(), 2);
//! let r: SbetRecord = view.get(0).unwrap();
//! assert!((r.lat_rad.to_degrees() - 32.545_216_6).abs() < 1e-6);
//! ```

use nalgebra::Vector3;

use crate::records::{
    AttitudeSample, FixPosition, FixQuality, PositionFix, TimeBase, Timestamp,
    attitude_from_ned_frd_euler,
};
use crate::stats::{FramingStats, LogSummary};
use crate::time::gps_seconds_from_week_tow;

/// Bytes per record: 17 little-endian `f64`.
pub const RECORD_LEN: usize = 136;

/// One SBET record, in the file's units (radians, metres, seconds of week).
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct SbetRecord {
    /// GPS seconds of the week.
    pub time_of_week_s: f64,
    /// Latitude, radians north.
    pub lat_rad: f64,
    /// Longitude, radians east.
    pub lon_rad: f64,
    /// Height above the WGS84 ellipsoid, metres.
    pub altitude_m: f64,
    /// Velocity along the wander frame's x axis, m/s.
    pub x_velocity_m_s: f64,
    /// Velocity along the wander frame's y axis, m/s.
    pub y_velocity_m_s: f64,
    /// Velocity up, m/s.
    pub z_velocity_m_s: f64,
    /// Roll, radians (right side down positive).
    pub roll_rad: f64,
    /// Pitch, radians (nose up positive).
    pub pitch_rad: f64,
    /// Platform heading from the wander frame's x axis, radians clockwise.
    pub platform_heading_rad: f64,
    /// Wander angle, radians.
    pub wander_angle_rad: f64,
    /// Body x (forward) acceleration, m/s².
    pub x_accel_m_s2: f64,
    /// Body y (right) acceleration, m/s².
    pub y_accel_m_s2: f64,
    /// Body z (down) acceleration, m/s².
    pub z_accel_m_s2: f64,
    /// Body x (forward) angular rate, rad/s.
    pub x_rate_rad_s: f64,
    /// Body y (right) angular rate, rad/s.
    pub y_rate_rad_s: f64,
    /// Body z (down) angular rate, rad/s.
    pub z_rate_rad_s: f64,
}

impl SbetRecord {
    /// Decodes one record from its 136 bytes.
    pub fn from_bytes(b: &[u8; RECORD_LEN]) -> Self {
        let mut v = [0f64; 17];
        for (x, chunk) in v.iter_mut().zip(b.chunks_exact(8)) {
            let mut a = [0u8; 8];
            a.copy_from_slice(chunk);
            *x = f64::from_le_bytes(a);
        }
        SbetRecord {
            time_of_week_s: v[0],
            lat_rad: v[1],
            lon_rad: v[2],
            altitude_m: v[3],
            x_velocity_m_s: v[4],
            y_velocity_m_s: v[5],
            z_velocity_m_s: v[6],
            roll_rad: v[7],
            pitch_rad: v[8],
            platform_heading_rad: v[9],
            wander_angle_rad: v[10],
            x_accel_m_s2: v[11],
            y_accel_m_s2: v[12],
            z_accel_m_s2: v[13],
            x_rate_rad_s: v[14],
            y_rate_rad_s: v[15],
            z_rate_rad_s: v[16],
        }
    }

    /// The 17 values in file order.
    pub fn values(&self) -> [f64; 17] {
        [
            self.time_of_week_s,
            self.lat_rad,
            self.lon_rad,
            self.altitude_m,
            self.x_velocity_m_s,
            self.y_velocity_m_s,
            self.z_velocity_m_s,
            self.roll_rad,
            self.pitch_rad,
            self.platform_heading_rad,
            self.wander_angle_rad,
            self.x_accel_m_s2,
            self.y_accel_m_s2,
            self.z_accel_m_s2,
            self.x_rate_rad_s,
            self.y_rate_rad_s,
            self.z_rate_rad_s,
        ]
    }

    /// Encodes the record as its 136 bytes.
    pub fn to_bytes(&self) -> [u8; RECORD_LEN] {
        let mut out = [0u8; RECORD_LEN];
        for (chunk, v) in out.chunks_exact_mut(8).zip(self.values()) {
            chunk.copy_from_slice(&v.to_le_bytes());
        }
        out
    }

    /// True heading: platform heading − wander angle, radians clockwise from north.
    pub fn true_heading_rad(&self) -> f64 {
        self.platform_heading_rad - self.wander_angle_rad
    }

    /// Velocity north, east, down, m/s (rotated out of the wander frame).
    pub fn velocity_ned_m_s(&self) -> Vector3<f64> {
        let (s, c) = self.wander_angle_rad.sin_cos();
        let (vx, vy) = (self.x_velocity_m_s, self.y_velocity_m_s);
        Vector3::new(vx * c - vy * s, -vx * s - vy * c, -self.z_velocity_m_s)
    }

    /// GPS time of the record in a given GPS week.
    pub fn time(&self, gps_week: u32) -> Timestamp {
        Timestamp::gps(gps_seconds_from_week_tow(gps_week, self.time_of_week_s))
    }

    /// The attitude (roll, pitch, true heading of the FRD body in NED), with
    /// the body angular rate converted to FLU.
    pub fn attitude(&self, gps_week: u32) -> AttitudeSample {
        AttitudeSample {
            time: self.time(gps_week),
            host_receive_ns: None,
            orientation: attitude_from_ned_frd_euler(
                self.roll_rad,
                self.pitch_rad,
                self.true_heading_rad(),
            ),
            valid: self.is_plausible(),
            angular_rate_flu_rad_s: Some(Vector3::new(
                self.x_rate_rad_s,
                -self.y_rate_rad_s,
                -self.z_rate_rad_s,
            )),
        }
    }

    /// The position (quality [`FixQuality::RtkFixed`], see the module docs).
    pub fn position_fix(&self, gps_week: u32) -> PositionFix {
        PositionFix {
            time: self.time(gps_week),
            host_receive_ns: None,
            position: FixPosition::Geodetic {
                lat_deg: self.lat_rad.to_degrees(),
                lon_deg: self.lon_rad.to_degrees(),
                height_m: self.altitude_m,
            },
            quality: if self.is_plausible() {
                FixQuality::RtkFixed
            } else {
                FixQuality::None
            },
            sigma_horizontal_m: None,
            sigma_vertical_m: None,
            satellites: None,
            velocity_ned_m_s: Some(self.velocity_ned_m_s()),
        }
    }

    /// Whether the values are finite and within physical ranges (time of week
    /// within two weeks, |lat| ≤ π/2, |lon| ≤ 2π, altitude −1 km … 100 km).
    pub fn is_plausible(&self) -> bool {
        self.values().iter().all(|v| v.is_finite())
            && (0.0..2.0 * crate::time::SECONDS_PER_WEEK).contains(&self.time_of_week_s)
            && self.lat_rad.abs() <= std::f64::consts::FRAC_PI_2
            && self.lon_rad.abs() <= std::f64::consts::TAU
            && (-1000.0..100_000.0).contains(&self.altitude_m)
    }
}

/// A zero-copy view of an SBET file: records are decoded on access.
#[derive(Debug, Clone, Copy)]
pub struct SbetView<'a> {
    bytes: &'a [u8],
}

impl<'a> SbetView<'a> {
    /// A view over the whole file; a trailing partial record is ignored and
    /// reported by [`SbetView::stats`].
    pub fn new(bytes: &'a [u8]) -> Self {
        SbetView { bytes }
    }

    /// Number of whole records.
    pub fn len(&self) -> usize {
        self.bytes.len() / RECORD_LEN
    }

    /// Whether there is no whole record.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// The record at `index`, if it exists.
    pub fn get(&self, index: usize) -> Option<SbetRecord> {
        let start = index.checked_mul(RECORD_LEN)?;
        let chunk: &[u8; RECORD_LEN] = self
            .bytes
            .get(start..start.checked_add(RECORD_LEN)?)?
            .try_into()
            .ok()?;
        Some(SbetRecord::from_bytes(chunk))
    }

    /// The records in file order.
    pub fn records(&self) -> impl ExactSizeIterator<Item = SbetRecord> + 'a {
        self.bytes.chunks_exact(RECORD_LEN).map(|c| {
            let mut a = [0u8; RECORD_LEN];
            a.copy_from_slice(c);
            SbetRecord::from_bytes(&a)
        })
    }

    /// Framing counts: one frame per whole record, the partial tail.
    pub fn stats(&self) -> FramingStats {
        FramingStats {
            frames: self.len() as u64,
            bad_checksums: 0,
            skipped_bytes: 0,
            truncated_tail_bytes: (self.bytes.len() % RECORD_LEN) as u64,
        }
    }
}

/// Appends records to an SBET byte buffer.
pub fn write(records: &[SbetRecord], out: &mut Vec<u8>) {
    out.reserve(records.len() * RECORD_LEN);
    for r in records {
        out.extend_from_slice(&r.to_bytes());
    }
}

/// Positions and attitudes of a whole SBET, timed in `gps_week`.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Navigation {
    /// One fix per record.
    pub positions: Vec<PositionFix>,
    /// One attitude per record.
    pub attitudes: Vec<AttitudeSample>,
    /// Framing counts (the partial tail).
    pub framing: FramingStats,
}

/// Reads a whole SBET into normalised records, timed in `gps_week`.
pub fn read_navigation(bytes: &[u8], gps_week: u32) -> Navigation {
    let view = SbetView::new(bytes);
    Navigation {
        positions: view.records().map(|r| r.position_fix(gps_week)).collect(),
        attitudes: view.records().map(|r| r.attitude(gps_week)).collect(),
        framing: view.stats(),
    }
}

/// What `lidar-georef info` reports about an SBET (format `sbet`).
///
/// Records are counted as `SBET`. Times are GPS **seconds of the week** (the
/// file holds no week), in time base GPS; each plausible record counts as an
/// RTK-fixed fix, implausible ones as none.
pub fn summarize(bytes: &[u8]) -> LogSummary {
    let view = SbetView::new(bytes);
    let mut s = LogSummary::new("sbet");
    let mut times = Vec::with_capacity(view.len());
    for r in view.records() {
        let ok = r.is_plausible();
        s.count_message("SBET", ok.then_some(r.time_of_week_s));
        s.count_fix(if ok {
            FixQuality::RtkFixed
        } else {
            FixQuality::None
        });
        if ok {
            times.push(r.time_of_week_s);
        }
    }
    s.framing = view.stats();
    if s.time_span_s.is_some() {
        s.time_base = Some(TimeBase::Gps);
    }
    s.gaps = LogSummary::find_gaps(&times, 0.0);
    s
}

/// Whether `bytes` look like an SBET: a non-empty whole number of records,
/// the first (up to 16) plausible, not all zero, with non-decreasing times.
pub fn looks_like(bytes: &[u8]) -> bool {
    if bytes.is_empty() || !bytes.len().is_multiple_of(RECORD_LEN) {
        return false;
    }
    let view = SbetView::new(bytes);
    let mut last = f64::NEG_INFINITY;
    for r in view.records().take(16) {
        if !r.is_plausible() || r.time_of_week_s < last || (r.lat_rad == 0.0 && r.lon_rad == 0.0) {
            return false;
        }
        last = r.time_of_week_s;
    }
    true
}
