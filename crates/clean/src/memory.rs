//! Filtering a cloud held in memory: the untiled answer, and the entry
//! point for tools that have the points already (per-point verdicts).

use std::collections::HashMap;
use std::path::PathBuf;

use crate::config::FilterConfig;
use crate::error::{Error, Result};
use crate::ghost::GhostStream;
use crate::neighbours::{WindowEdges, neighbour_answers, statistical_threshold};
use crate::verdict::{FilterSummary, Verdict};
use crate::voxel::decimate;

/// The columns of a cloud: coordinates and the attributes the filters use.
/// An empty attribute slice means the cloud does not have it.
#[derive(Debug, Clone, Copy, Default)]
pub struct PointColumns<'a> {
    /// Positions, metres, in the cloud's frame (ENU, UTM, …).
    pub xyz: &'a [[f64; 3]],
    /// Times, seconds (GPS seconds for our clouds).
    pub time_s: &'a [f64],
    /// Laser ring (rank by elevation).
    pub ring: &'a [u16],
    /// Measured range, metres.
    pub range_m: &'a [f32],
    /// Intensity.
    pub intensity: &'a [u16],
    /// ASPRS class.
    pub classification: &'a [u8],
}

/// Verdicts of every point, the centroids of centroid-mode voxels, and the counts.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FilterOutcome {
    /// One verdict per point, in input order.
    pub verdicts: Vec<Verdict>,
    /// Centroid-mode decimation: where each kept point moves to, metres.
    pub centroids: HashMap<u64, [f64; 3]>,
    /// Points rejected by each filter.
    pub summary: FilterSummary,
}

/// The attributes of one point that the selection filters read.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Attributes {
    pub range_m: Option<f32>,
    pub intensity: Option<u16>,
    pub time_s: Option<f64>,
    pub class: Option<u8>,
}

/// The first selection filter that rejects a point (or [`Verdict::Keep`]).
pub(crate) fn select(config: &FilterConfig, a: &Attributes) -> Verdict {
    if let (Some((lo, hi)), Some(r)) = (config.range_m, a.range_m)
        && !(f64::from(r) >= lo && f64::from(r) <= hi)
    {
        return Verdict::Range;
    }
    if let (Some((lo, hi)), Some(i)) = (config.intensity, a.intensity)
        && !(lo..=hi).contains(&i)
    {
        return Verdict::Intensity;
    }
    if let (Some((lo, hi)), Some(t)) = (config.time_s, a.time_s)
        && !(t >= lo && t <= hi)
    {
        return Verdict::Time;
    }
    if let (Some(classes), Some(c)) = (&config.classes, a.class)
        && !classes.contains(&c)
    {
        return Verdict::Class;
    }
    Verdict::Keep
}

/// Which dimensions a configuration needs that a cloud lacks.
pub(crate) fn check_dimensions(
    config: &FilterConfig,
    path: PathBuf,
    has_time: bool,
    has_ring: bool,
    has_range: bool,
) -> Result<()> {
    let missing = |filter, needs| Error::MissingDimension {
        path: path.clone(),
        filter,
        needs,
    };
    if config.ghosts.is_some() && !(has_time && has_ring && has_range) {
        return Err(missing(
            "ghosts",
            "GPS time and the `ring` and `range` extra bytes",
        ));
    }
    if config.range_m.is_some() && !has_range {
        return Err(missing("range", "the `range` extra bytes"));
    }
    if config.time_s.is_some() && !has_time {
        return Err(missing("time", "GPS time"));
    }
    Ok(())
}

/// Filters a cloud in memory (one window, no margin: the untiled answer).
///
/// ```
/// use clean::{FilterConfig, PointColumns, RadiusConfig, Verdict, filter_points};
/// // A 10 × 10 grid at 0.1 m and one point 5 m away.
/// let mut xyz: Vec<[f64; 3]> = (0..100).map(|i| [(i % 10) as f64 * 0.1, (i / 10) as f64 * 0.1, 0.0]).collect();
/// xyz.push([5.0, 5.0, 5.0]);
/// let config = FilterConfig {
///     radius: Some(RadiusConfig { radius_m: 0.15, min_neighbours: 2 }),
///     ..FilterConfig::default()
/// };
/// let out = filter_points(&PointColumns { xyz: &xyz, ..Default::default() }, &config).unwrap();
/// assert_eq!(out.verdicts[100], Verdict::Radius);
/// assert_eq!(out.summary.radius, 1);
/// ```
pub fn filter_points(points: &PointColumns<'_>, config: &FilterConfig) -> Result<FilterOutcome> {
    config.validate()?;
    let n = points.xyz.len();
    for (column, got) in [
        ("time_s", points.time_s.len()),
        ("ring", points.ring.len()),
        ("range_m", points.range_m.len()),
        ("intensity", points.intensity.len()),
        ("classification", points.classification.len()),
    ] {
        if got != 0 && got != n {
            return Err(Error::ColumnLength {
                column,
                got,
                points: n,
            });
        }
    }
    check_dimensions(
        config,
        PathBuf::new(),
        !points.time_s.is_empty(),
        !points.ring.is_empty(),
        !points.range_m.is_empty(),
    )?;
    if let Some(index) = points
        .xyz
        .iter()
        .position(|p| p.iter().any(|c| !c.is_finite()))
    {
        return Err(Error::NonFinite {
            path: PathBuf::new(),
            index: index as u64,
        });
    }
    let mut verdicts: Vec<Verdict> = (0..n)
        .map(|i| {
            select(
                config,
                &Attributes {
                    range_m: points.range_m.get(i).copied(),
                    intensity: points.intensity.get(i).copied(),
                    time_s: points.time_s.get(i).copied(),
                    class: points.classification.get(i).copied(),
                },
            )
        })
        .collect();
    let mut summary = FilterSummary {
        points_in: n as u64,
        tiles: 1,
        ..FilterSummary::default()
    };
    if let Some(g) = config.ghosts {
        let mut stream = GhostStream::new(g);
        let mut ghosts = Vec::new();
        for i in 0..n {
            if verdicts[i] == Verdict::Keep {
                stream.push(
                    i as u64,
                    points.ring[i],
                    points.time_s[i],
                    points.range_m[i],
                    &mut |g| ghosts.push(g),
                );
            }
        }
        stream.finish(&mut |g| ghosts.push(g));
        summary.ghost_unordered = stream.unordered();
        for g in ghosts {
            verdicts[g as usize] = Verdict::Ghost;
        }
    }
    if config.needs_neighbours() {
        let set: Vec<usize> = (0..n).filter(|&i| verdicts[i] == Verdict::Keep).collect();
        let window: Vec<[f64; 3]> = set.iter().map(|&i| points.xyz[i]).collect();
        let answers = neighbour_answers(
            &window,
            window.len(),
            WindowEdges::UNBOUNDED,
            config.statistical,
            config.radius,
        )?;
        summary.statistical_unproven = answers.unproven;
        if let Some(s) = config.statistical
            && let Some((mean, sigma, threshold)) =
                statistical_threshold(&answers.mean_distance_m, s.n_sigma)
        {
            summary.statistical_mean_m = Some(mean);
            summary.statistical_sigma_m = Some(sigma);
            summary.statistical_threshold_m = Some(threshold);
            for (at, &i) in set.iter().enumerate() {
                if f64::from(answers.mean_distance_m[at]) > threshold {
                    verdicts[i] = Verdict::Statistical;
                }
            }
        }
        for (at, &i) in set.iter().enumerate() {
            if verdicts[i] == Verdict::Keep && answers.radius_outlier[at] {
                verdicts[i] = Verdict::Radius;
            }
        }
    }
    let mut centroids = HashMap::new();
    if let Some(v) = config.voxel {
        let candidates: Vec<(u64, [f64; 3])> = (0..n)
            .filter(|&i| verdicts[i] == Verdict::Keep)
            .map(|i| (i as u64, points.xyz[i]))
            .collect();
        for &(i, _) in &candidates {
            verdicts[i as usize] = Verdict::Decimated;
        }
        for pick in decimate(&candidates, v) {
            verdicts[pick.index as usize] = Verdict::Keep;
            if let Some(c) = pick.centroid {
                centroids.insert(pick.index, c);
            }
        }
    }
    finish_summary(&mut summary, &verdicts, config);
    Ok(FilterOutcome {
        verdicts,
        centroids,
        summary,
    })
}

pub(crate) fn finish_summary(
    summary: &mut FilterSummary,
    verdicts: &[Verdict],
    config: &FilterConfig,
) {
    let classify = config.action == crate::config::NoiseAction::Classify;
    for &v in verdicts {
        summary.count(v);
        if v == Verdict::Keep {
            summary.points_out += 1;
        } else if classify && v.is_noise() {
            summary.points_out += 1;
            summary.classified += 1;
        }
    }
}
