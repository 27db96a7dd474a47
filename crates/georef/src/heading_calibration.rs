//! The IMU's heading misalignment from GNSS course over ground.
//!
//! On a ground vehicle that moves forward, the course over ground of the
//! vehicle reference point is its heading (plus a small crab). The offset
//! `course − IMU heading` on segments where the vehicle moves fast enough
//! and turns slowly is the rig's `imu.heading_offset_deg` (added to the
//! IMU's heading, degrees clockwise from true north).
//!
//! - **Course**: from the receiver's velocity (SBP VEL_NED) when the fixes
//!   carry it, else from positions differenced over
//!   [`HeadingCalibrationOptions::difference_span_s`] in a local tangent
//!   plane (true north: no grid convergence arises). A course measured on a
//!   UTM grid is a grid bearing: [`true_course_from_grid_deg`] adds the
//!   meridian convergence. The antenna's velocity is moved to the vehicle
//!   reference point with the lever arm and the IMU's turn rate
//!   (`v_vrp = v_antenna − ω × R·r`).
//! - **Thresholds from the noise**: the velocity noise σ_v is measured from
//!   the data (robust spread of successive velocity differences, VEL_NED;
//!   or √2·σ_position / span for differenced positions, σ_position from
//!   the fixes' reported σ or 2 cm). A course is used when its noise
//!   σ_v / v is below 1°: `v_min = max(1 m/s, σ_v / sin 1°)`. The IMU
//!   heading noise σ_h is measured from the second differences of the
//!   heading; the turn rate limit is `ω_max = 1 °/s + 3·√2·σ_h / span`
//!   (turning faster brings sideslip and lag that are not heading error).
//! - **Statistics**: offsets are wrapped to (−180°, 180°] around their
//!   circular mean; samples more than 5 robust σ (1.4826·MAD, at least
//!   0.05°) from the circular median are rejected; consecutive samples
//!   form segments (≥ [`HeadingCalibrationOptions::min_segment_s`]).
//!   Segments are binned by direction (8 × 45°); where both directions of
//!   a line were driven, the two bins are averaged with equal weight, which
//!   cancels a world-fixed crab (cross slope, crosswind). The uncertainty
//!   is the standard error of the segment means (or of the samples when
//!   there is one segment).

use nalgebra::{UnitQuaternion, Vector3};
use sensors::records::{AttitudeSample, FixPosition, PositionFix};

use crate::error::{Error, Result};
use crate::geodesy::{Geodetic, LocalTangentPlane};
use crate::rig::mount_rotation;

/// Settings of [`estimate_heading_offset`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingCalibrationOptions {
    /// Minimum speed, m/s; `None` derives it from the velocity noise.
    pub min_speed_m_s: Option<f64>,
    /// Maximum turn rate, degrees/s; `None` derives it from the heading noise.
    pub max_turn_rate_deg_s: Option<f64>,
    /// Shortest segment used, seconds.
    pub min_segment_s: f64,
    /// Span of the position differences (and of the turn rate), seconds.
    pub difference_span_s: f64,
    /// The IMU's mounting `[roll, pitch, yaw]`, degrees (rig `imu.mount_rpy_deg`).
    pub imu_mount_rpy_deg: [f64; 3],
    /// The antenna's lever arm in the vehicle frame, metres (rig
    /// `gnss.antenna_lever_arm_m`).
    pub antenna_lever_arm_m: [f64; 3],
}

impl Default for HeadingCalibrationOptions {
    fn default() -> Self {
        HeadingCalibrationOptions {
            min_speed_m_s: None,
            max_turn_rate_deg_s: None,
            min_segment_s: 2.0,
            difference_span_s: 1.0,
            imu_mount_rpy_deg: [0.0; 3],
            antenna_lever_arm_m: [0.0; 3],
        }
    }
}

/// Where the course over ground came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum CourseSource {
    /// The receiver's velocity (north, east).
    Velocity,
    /// Positions differenced over the span.
    DifferencedPositions,
}

/// One straight, moving stretch of the drive.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeadingSegment {
    /// First sample, GPS seconds.
    pub start_gps_s: f64,
    /// Last sample, GPS seconds.
    pub end_gps_s: f64,
    /// Mean course over ground, degrees clockwise from true north [0, 360).
    pub course_deg: f64,
    /// Mean speed, m/s.
    pub speed_m_s: f64,
    /// Mean `course − IMU heading`, degrees.
    pub offset_deg: f64,
    /// Samples used.
    pub samples: usize,
}

/// The estimate and how it was reached.
#[derive(Debug, Clone, PartialEq)]
pub struct HeadingEstimate {
    /// The value for the rig's `imu.heading_offset_deg`: added to the IMU's
    /// heading, degrees clockwise from true north.
    pub heading_offset_deg: f64,
    /// Its standard uncertainty, degrees.
    pub sigma_deg: f64,
    /// Half the difference between opposite directions (world-fixed crab),
    /// degrees, when both were driven.
    pub crab_deg: Option<f64>,
    /// Whether opposite directions of travel were both used.
    pub both_directions: bool,
    /// The segments used.
    pub segments: Vec<HeadingSegment>,
    /// Samples that passed the speed and turn thresholds.
    pub samples_used: usize,
    /// Samples rejected as outliers.
    pub samples_rejected: usize,
    /// Where the course came from.
    pub course_source: CourseSource,
    /// Velocity noise measured, m/s.
    pub velocity_noise_m_s: f64,
    /// IMU heading noise measured, degrees.
    pub heading_noise_deg: f64,
    /// Minimum speed applied, m/s.
    pub min_speed_m_s: f64,
    /// Maximum turn rate applied, degrees/s.
    pub max_turn_rate_deg_s: f64,
    /// Things the user should know (one direction only, sideways motion).
    pub warnings: Vec<String>,
}

/// A true course from a grid bearing measured on a UTM grid: true = grid +
/// γ, with γ the meridian convergence ([`crate::geodesy::UtmCoord::convergence_deg`]).
///
/// ```
/// use georef::heading_calibration::true_course_from_grid_deg;
/// let u = georef::geodesy::to_utm(50.0755, 14.4378).unwrap(); // west of 15° E: γ < 0
/// let t = true_course_from_grid_deg(90.0, u.convergence_deg);
/// assert!((t - (90.0 + u.convergence_deg)).abs() < 1e-12 && u.convergence_deg < 0.0);
/// ```
pub fn true_course_from_grid_deg(grid_course_deg: f64, convergence_deg: f64) -> f64 {
    (grid_course_deg + convergence_deg).rem_euclid(360.0)
}

fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w <= -180.0 { w + 360.0 } else { w }
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    let mid = v.len() / 2;
    v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    v[mid]
}

/// Circular mean of angles, degrees.
fn circular_mean_deg(angles: impl Iterator<Item = (f64, f64)>) -> f64 {
    let (mut s, mut c) = (0.0, 0.0);
    for (a, w) in angles {
        s += w * a.to_radians().sin();
        c += w * a.to_radians().cos();
    }
    s.atan2(c).to_degrees()
}

/// The vehicle's heading (degrees clockwise from north) at time `t`, by
/// SLERP between the attitude samples (sorted), or `None` outside them.
fn heading_at(samples: &[(f64, UnitQuaternion<f64>)], t: f64) -> Option<f64> {
    let i = samples.partition_point(|s| s.0 <= t);
    if i == 0 || i >= samples.len() {
        return None;
    }
    let (a, b) = (&samples[i - 1], &samples[i]);
    let dt = b.0 - a.0;
    if dt.is_nan() || dt <= 0.0 || dt > 1.0 {
        return None;
    }
    let q = a.1.try_slerp(&b.1, (t - a.0) / dt, 1e-9).unwrap_or(a.1);
    let f = q * Vector3::x();
    Some(f.x.atan2(f.y).to_degrees())
}

struct Course {
    t: f64,
    north: f64,
    east: f64,
}

/// Courses of the antenna: velocity north/east per epoch.
fn courses(fixes: &[PositionFix], span_s: f64) -> (Vec<Course>, CourseSource, f64) {
    let with_velocity: Vec<&PositionFix> = fixes
        .iter()
        .filter(|f| f.velocity_ned_m_s.is_some())
        .collect();
    if with_velocity.len() * 2 >= fixes.len() && with_velocity.len() >= 3 {
        let mut out: Vec<Course> = with_velocity
            .iter()
            .filter_map(|f| {
                let v = f.velocity_ned_m_s?;
                (v.x.is_finite() && v.y.is_finite()).then_some(Course {
                    t: f.time.seconds,
                    north: v.x,
                    east: v.y,
                })
            })
            .collect();
        out.sort_by(|a, b| a.t.total_cmp(&b.t));
        out.dedup_by(|b, a| a.t == b.t);
        let mut diffs: Vec<f64> = out
            .windows(2)
            .flat_map(|w| [w[1].north - w[0].north, w[1].east - w[0].east])
            .map(f64::abs)
            .collect();
        let sigma = 1.4826 * median(&mut diffs) / std::f64::consts::SQRT_2;
        return (
            out,
            CourseSource::Velocity,
            if sigma.is_finite() { sigma } else { 0.0 },
        );
    }
    // Differenced positions in a local tangent plane (north, east metres):
    // the more numerous kind of position (an epoch may come as both).
    let baselines = fixes
        .iter()
        .filter(|f| matches!(f.position, FixPosition::BaselineNed { .. }))
        .count();
    let use_baseline = baselines * 2 >= fixes.len();
    let mut plane: Option<LocalTangentPlane> = None;
    let mut pts: Vec<(f64, f64, f64, Option<f64>)> = Vec::new();
    for f in fixes {
        match (f.position, use_baseline) {
            (
                FixPosition::BaselineNed {
                    north_m, east_m, ..
                },
                true,
            ) => {
                pts.push((f.time.seconds, north_m, east_m, f.sigma_horizontal_m));
            }
            (
                FixPosition::Geodetic {
                    lat_deg,
                    lon_deg,
                    height_m,
                },
                false,
            ) => {
                let g = Geodetic {
                    lat_deg,
                    lon_deg,
                    height_m,
                };
                let p = plane.get_or_insert_with(|| LocalTangentPlane::new(g));
                let e = p.geodetic_to_enu(&g);
                pts.push((f.time.seconds, e.y, e.x, f.sigma_horizontal_m));
            }
            _ => {}
        }
    }
    pts.retain(|p| p.0.is_finite() && p.1.is_finite() && p.2.is_finite());
    pts.sort_by(|a, b| a.0.total_cmp(&b.0));
    pts.dedup_by(|b, a| a.0 == b.0);
    let mut sigmas: Vec<f64> = pts
        .iter()
        .filter_map(|p| p.3)
        .filter(|s| s.is_finite())
        .collect();
    let sigma_pos = if sigmas.is_empty() {
        0.02
    } else {
        median(&mut sigmas)
    };
    let half = span_s / 2.0;
    let mut out = Vec::new();
    let (mut lo, mut hi) = (0usize, 0usize);
    for p in &pts {
        while pts[lo].0 < p.0 - half {
            lo += 1;
        }
        while hi + 1 < pts.len() && pts[hi + 1].0 <= p.0 + half {
            hi += 1;
        }
        let (a, b) = (&pts[lo], &pts[hi]);
        let dt = b.0 - a.0;
        if dt >= span_s * 0.5 {
            out.push(Course {
                t: 0.5 * (a.0 + b.0),
                north: (b.1 - a.1) / dt,
                east: (b.2 - a.2) / dt,
            });
        }
    }
    (
        out,
        CourseSource::DifferencedPositions,
        std::f64::consts::SQRT_2 * sigma_pos / span_s,
    )
}

struct Pair {
    t: f64,
    course_deg: f64,
    speed: f64,
    offset_deg: f64,
}

/// Estimates the heading offset from attitude samples (the IMU's, as
/// read: FLU body in ENU, GPS-timed) and position fixes of the antenna.
///
/// Errors: [`Error::NoData`] when no segment meets the thresholds.
pub fn estimate_heading_offset(
    attitudes: &[AttitudeSample],
    fixes: &[PositionFix],
    options: &HeadingCalibrationOptions,
) -> Result<HeadingEstimate> {
    let span = options.difference_span_s;
    if !(span.is_finite() && span > 0.0 && options.min_segment_s.is_finite()) {
        return Err(Error::OutOfRange {
            quantity: "difference_span_s",
            value: span,
            valid: "(0, ∞)",
        });
    }
    let mount_inv =
        UnitQuaternion::from_rotation_matrix(&mount_rotation(options.imu_mount_rpy_deg)).inverse();
    let mut att: Vec<(f64, UnitQuaternion<f64>)> = attitudes
        .iter()
        .filter(|a| a.valid && a.time.seconds.is_finite())
        .map(|a| (a.time.seconds, a.orientation * mount_inv))
        .collect();
    att.sort_by(|a, b| a.0.total_cmp(&b.0));
    att.dedup_by(|b, a| a.0 == b.0);
    // IMU heading noise: robust spread of second differences / √6.
    let mut second: Vec<f64> = att
        .windows(3)
        .map(|w| {
            let h = |q: &UnitQuaternion<f64>| {
                let f = q * Vector3::x();
                f.x.atan2(f.y).to_degrees()
            };
            let (a, b, c) = (h(&w[0].1), h(&w[1].1), h(&w[2].1));
            wrap_deg(wrap_deg(c - b) - wrap_deg(b - a)).abs()
        })
        .collect();
    let sigma_h = {
        let m = 1.4826 * median(&mut second) / 6f64.sqrt();
        if m.is_finite() { m } else { 0.0 }
    };
    let (courses, source, sigma_v) = courses(fixes, span);
    let min_speed = options
        .min_speed_m_s
        .unwrap_or_else(|| (sigma_v / 1f64.to_radians().sin()).max(1.0));
    let max_turn = options
        .max_turn_rate_deg_s
        .unwrap_or(1.0 + 3.0 * std::f64::consts::SQRT_2 * sigma_h / span);
    let lever = Vector3::from(options.antenna_lever_arm_m);
    let mut pairs: Vec<Pair> = Vec::new();
    for c in &courses {
        let (Some(h), Some(h0), Some(h1)) = (
            heading_at(&att, c.t),
            heading_at(&att, c.t - span / 2.0),
            heading_at(&att, c.t + span / 2.0),
        ) else {
            continue;
        };
        let rate_deg_s = wrap_deg(h1 - h0) / span;
        if rate_deg_s.is_nan() || rate_deg_s.abs() > max_turn {
            continue;
        }
        // Antenna → VRP: remove ω × R·r (ω about up = −heading rate).
        let i = att.partition_point(|s| s.0 <= c.t).clamp(1, att.len() - 1);
        let r_enu = att[i - 1].1 * lever;
        let omega = Vector3::new(0.0, 0.0, -rate_deg_s.to_radians());
        let lever_v = omega.cross(&r_enu); // ENU
        let (north, east) = (c.north - lever_v.y, c.east - lever_v.x);
        let speed = north.hypot(east);
        if speed.is_nan() || speed < min_speed {
            continue;
        }
        let course = east.atan2(north).to_degrees();
        pairs.push(Pair {
            t: c.t,
            course_deg: course.rem_euclid(360.0),
            speed,
            offset_deg: wrap_deg(course - h),
        });
    }
    let no_data = |why: String| Error::NoData(why);
    if pairs.is_empty() {
        return Err(no_data(format!(
            "no epoch moves at ≥ {min_speed:.2} m/s while turning at ≤ {max_turn:.2} °/s with attitude around it ({} courses, {} attitude samples)",
            courses.len(),
            att.len()
        )));
    }
    let samples_used = pairs.len();
    // Outliers: around the circular median.
    let centre = circular_mean_deg(pairs.iter().map(|p| (p.offset_deg, 1.0)));
    let mut dev: Vec<f64> = pairs
        .iter()
        .map(|p| wrap_deg(p.offset_deg - centre))
        .collect();
    let med = median(&mut dev.clone());
    for d in &mut dev {
        *d = (*d - med).abs();
    }
    let mad = 1.4826 * median(&mut dev);
    let limit = (5.0 * mad).max(0.05);
    let centre = wrap_deg(centre + med);
    let before = pairs.len();
    pairs.retain(|p| wrap_deg(p.offset_deg - centre).abs() <= limit);
    let samples_rejected = before - pairs.len();
    // Segments of consecutive samples.
    let mut dts: Vec<f64> = courses.windows(2).map(|w| w[1].t - w[0].t).collect();
    let step = median(&mut dts).max(1e-3);
    let mut segments: Vec<HeadingSegment> = Vec::new();
    let mut start = 0;
    for i in 1..=pairs.len() {
        if i == pairs.len() || pairs[i].t - pairs[i - 1].t > 2.5 * step {
            let seg = &pairs[start..i];
            let duration = seg[seg.len() - 1].t - seg[0].t;
            if duration >= options.min_segment_s {
                let n = seg.len() as f64;
                segments.push(HeadingSegment {
                    start_gps_s: seg[0].t,
                    end_gps_s: seg[seg.len() - 1].t,
                    course_deg: circular_mean_deg(seg.iter().map(|p| (p.course_deg, 1.0)))
                        .rem_euclid(360.0),
                    speed_m_s: seg.iter().map(|p| p.speed).sum::<f64>() / n,
                    offset_deg: centre
                        + seg
                            .iter()
                            .map(|p| wrap_deg(p.offset_deg - centre))
                            .sum::<f64>()
                            / n,
                    samples: seg.len(),
                });
            }
            start = i;
        }
    }
    if segments.is_empty() {
        return Err(no_data(format!(
            "{} samples meet the thresholds but no stretch lasts {} s",
            pairs.len(),
            options.min_segment_s
        )));
    }
    // Direction bins; opposite bins averaged with equal weight.
    let mut bins: [(f64, f64); 8] = [(0.0, 0.0); 8]; // (Σ w·offset, Σ w)
    for s in &segments {
        let b = ((s.course_deg + 22.5).rem_euclid(360.0) / 45.0) as usize % 8;
        bins[b].0 += s.samples as f64 * wrap_deg(s.offset_deg - centre);
        bins[b].1 += s.samples as f64;
    }
    let mean_of = |b: usize| bins[b].0 / bins[b].1;
    let (mut sum, mut weight, mut crab_sum, mut crab_w) = (0.0, 0.0, 0.0, 0.0);
    for b in 0..4 {
        if bins[b].1 > 0.0 && bins[b + 4].1 > 0.0 {
            let w = bins[b].1.min(bins[b + 4].1);
            sum += w * 0.5 * (mean_of(b) + mean_of(b + 4));
            crab_sum += w * 0.5 * (mean_of(b) - mean_of(b + 4));
            weight += w;
            crab_w += w;
        }
    }
    let both_directions = weight > 0.0;
    let mut warnings = Vec::new();
    if !both_directions {
        for b in &bins {
            sum += b.0;
            weight += b.1;
        }
        warnings.push(
            "travel in one direction only: a world-fixed crab (cross slope, crosswind) is not cancelled; drive the line both ways".into(),
        );
    }
    let estimate = wrap_deg(centre + sum / weight);
    let n_seg = segments.len() as f64;
    let sigma = if segments.len() >= 2 {
        let m = segments
            .iter()
            .map(|s| wrap_deg(s.offset_deg - estimate))
            .sum::<f64>()
            / n_seg;
        let var = segments
            .iter()
            .map(|s| (wrap_deg(s.offset_deg - estimate) - m).powi(2))
            .sum::<f64>()
            / (n_seg - 1.0);
        (var / n_seg).sqrt()
    } else {
        let n = pairs.len() as f64;
        let var = pairs
            .iter()
            .map(|p| wrap_deg(p.offset_deg - estimate).powi(2))
            .sum::<f64>()
            / (n - 1.0).max(1.0);
        (var / n).sqrt()
    };
    let spread = segments
        .iter()
        .map(|s| wrap_deg(s.offset_deg - estimate).abs())
        .fold(0.0, f64::max);
    if spread > 3.0 {
        warnings.push(format!(
            "course and heading disagree by up to {spread:.1}° between segments: a platform that can move sideways (a drone, a holonomic robot) breaks the assumption course = heading; calibrate from a drive moving forward"
        ));
    }
    Ok(HeadingEstimate {
        heading_offset_deg: estimate,
        sigma_deg: sigma,
        crab_deg: (crab_w > 0.0).then(|| crab_sum / crab_w),
        both_directions,
        segments,
        samples_used,
        samples_rejected,
        course_source: source,
        velocity_noise_m_s: sigma_v,
        heading_noise_deg: sigma_h,
        min_speed_m_s: min_speed,
        max_turn_rate_deg_s: max_turn,
        warnings,
    })
}
