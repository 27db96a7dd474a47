//! What became of each point, and the counts by filter.

use crate::config::{CLASS_HIGH_NOISE, CLASS_LOW_NOISE};

/// The fate of one point: kept, or the first filter that rejected it.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[repr(u8)]
pub enum Verdict {
    /// Kept as it is.
    Keep = 0,
    /// Range outside the kept interval.
    Range = 1,
    /// Intensity outside the kept interval.
    Intensity = 2,
    /// Time outside the kept interval.
    Time = 3,
    /// Class not among the kept ones.
    Class = 4,
    /// A ghost along the beam.
    Ghost = 5,
    /// A statistical outlier.
    Statistical = 6,
    /// A radius outlier.
    Radius = 7,
    /// Not the point kept for its voxel.
    Decimated = 8,
}

impl Verdict {
    /// Whether the point is a ghost or an outlier (flagged as noise).
    pub fn is_noise(self) -> bool {
        matches!(
            self,
            Verdict::Ghost | Verdict::Statistical | Verdict::Radius
        )
    }

    /// The ASPRS class a noise point gets with `--classify`.
    pub fn noise_class(self) -> Option<u8> {
        match self {
            Verdict::Ghost => Some(CLASS_HIGH_NOISE),
            Verdict::Statistical | Verdict::Radius => Some(CLASS_LOW_NOISE),
            _ => None,
        }
    }
}

/// Points in and out, and the points each filter rejected.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct FilterSummary {
    /// Points read.
    pub points_in: u64,
    /// Points written (kept, plus flagged noise with `--classify`).
    pub points_out: u64,
    /// Rejected by the range filter.
    pub range: u64,
    /// Rejected by the intensity filter.
    pub intensity: u64,
    /// Rejected by the time filter.
    pub time: u64,
    /// Rejected by the class filter.
    pub class: u64,
    /// Ghosts along the beam.
    pub ghosts: u64,
    /// Statistical outliers.
    pub statistical: u64,
    /// Radius outliers.
    pub radius: u64,
    /// Dropped by voxel decimation.
    pub decimated: u64,
    /// Noise points kept with a noise class (`--classify`).
    pub classified: u64,
    /// Statistical filter: global mean of the mean k-NN distance, metres.
    pub statistical_mean_m: Option<f64>,
    /// Statistical filter: its standard deviation, metres.
    pub statistical_sigma_m: Option<f64>,
    /// Statistical filter: the threshold applied, metres.
    pub statistical_threshold_m: Option<f64>,
    /// Points whose k nearest neighbours could lie beyond their tile's
    /// margin (then the tiled answer may differ from the untiled one; 0 in
    /// memory). Widen the margin when this is not 0.
    pub statistical_unproven: u64,
    /// Ghost detection: points whose time went backwards by more than the
    /// window within their ring (the file is not in time order; ghosts
    /// among them may be missed).
    pub ghost_unordered: u64,
    /// Tiles processed (1 in memory).
    pub tiles: u64,
}

impl FilterSummary {
    /// Counts one verdict.
    pub fn count(&mut self, v: Verdict) {
        match v {
            Verdict::Keep => {}
            Verdict::Range => self.range += 1,
            Verdict::Intensity => self.intensity += 1,
            Verdict::Time => self.time += 1,
            Verdict::Class => self.class += 1,
            Verdict::Ghost => self.ghosts += 1,
            Verdict::Statistical => self.statistical += 1,
            Verdict::Radius => self.radius += 1,
            Verdict::Decimated => self.decimated += 1,
        }
    }
}
