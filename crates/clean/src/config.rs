//! What to filter: the options of every filter, with the command-line
//! syntax of each (`K,NSIGMA`, `R,MIN`, `SIZE[:first|centroid|nearest]`,
//! `MIN..MAX`).

use std::str::FromStr;

use crate::error::{Error, Result};

/// ASPRS class given to statistical and radius outliers with
/// [`NoiseAction::Classify`]: 7, low noise (PDAL's convention for outliers).
pub const CLASS_LOW_NOISE: u8 = 7;
/// ASPRS class given to ghost points with [`NoiseAction::Classify`]: 18,
/// high noise (spurious returns: multipath off shiny surfaces).
pub const CLASS_HIGH_NOISE: u8 = 18;

/// Statistical outlier removal: a point is an outlier when the mean
/// distance to its `k` nearest neighbours exceeds the mean of that value
/// over the whole cloud plus `n_sigma` standard deviations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StatisticalConfig {
    /// Neighbours averaged (≥ 1).
    pub k: usize,
    /// Standard deviations above the global mean (finite).
    pub n_sigma: f64,
}

/// Radius outlier removal: a point is an outlier when fewer than
/// `min_neighbours` other points lie within `radius_m` (inclusive).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RadiusConfig {
    /// Search radius, metres (> 0).
    pub radius_m: f64,
    /// Neighbours required (≥ 1).
    pub min_neighbours: usize,
}

/// Ghost points along the beam: a return is a ghost when the same laser
/// (same `ring`), within `window_s` before it **and** within `window_s`
/// after it (neighbouring azimuths), saw a return at least `min_gap_m`
/// nearer. A mirror-like surface (polished wall edge) sends some beams on
/// to another surface: the sensor reports the whole path length along the
/// original beam, so the point appears far behind the surface that the
/// neighbouring firings saw. Requiring a nearer return on both sides keeps
/// the background next to an ordinary depth edge (one side only).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GhostConfig {
    /// Half-width of the neighbourhood in time, seconds (> 0; default
    /// 0.5 ms: ±9 firings, ±1.8° of azimuth at 600 rpm).
    pub window_s: f64,
    /// How much farther than its neighbours a ghost lies, metres (> 0;
    /// default 1 m).
    pub min_gap_m: f64,
}

impl Default for GhostConfig {
    fn default() -> Self {
        GhostConfig {
            window_s: 0.5e-3,
            min_gap_m: 1.0,
        }
    }
}

/// Which point stands for a voxel.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum VoxelMode {
    /// The first point of the voxel in file order.
    First,
    /// The first point's attributes at the voxel's centroid.
    Centroid,
    /// The point nearest the voxel's centroid (the first of equals).
    Nearest,
}

/// Voxel decimation: one point per cube of `size_m` (cubes aligned on
/// multiples of `size_m` in the cloud's frame).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct VoxelConfig {
    /// Edge of the cube, metres (> 0).
    pub size_m: f64,
    /// The point kept.
    pub mode: VoxelMode,
}

/// What happens to ghosts and outliers (selection filters and decimation
/// always remove).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum NoiseAction {
    /// Leave them out of the output.
    #[default]
    Remove,
    /// Keep them with class [`CLASS_HIGH_NOISE`] (ghosts) or
    /// [`CLASS_LOW_NOISE`] (statistical / radius outliers).
    Classify,
}

/// Every filter; `None` disables one. They run in this order: range,
/// intensity, time, class (selection); ghosts; statistical and radius
/// outliers (on the points the earlier filters kept); voxel decimation (on
/// what is left). A point is counted under the first filter that rejects it.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct FilterConfig {
    /// Keep ranges in `[min, max]`, metres (needs the `range` dimension).
    pub range_m: Option<(f64, f64)>,
    /// Keep intensities in `[min, max]`.
    pub intensity: Option<(u16, u16)>,
    /// Keep times in `[min, max]`, GPS seconds (or the file's own seconds
    /// when it holds week or relative time).
    pub time_s: Option<(f64, f64)>,
    /// Keep only these classes.
    pub classes: Option<Vec<u8>>,
    /// Ghost detection along the beam.
    pub ghosts: Option<GhostConfig>,
    /// Statistical outlier removal.
    pub statistical: Option<StatisticalConfig>,
    /// Radius outlier removal.
    pub radius: Option<RadiusConfig>,
    /// Voxel decimation.
    pub voxel: Option<VoxelConfig>,
    /// Remove or classify ghosts and outliers.
    pub action: NoiseAction,
}

fn invalid(name: &'static str, message: impl Into<String>) -> Error {
    Error::InvalidOption {
        name,
        message: message.into(),
    }
}

impl FilterConfig {
    /// Checks every option's range.
    pub fn validate(&self) -> Result<()> {
        if let Some((a, b)) = self.range_m
            && !(a.is_finite() && b.is_finite() && a <= b)
        {
            return Err(invalid(
                "range",
                format!("{a}..{b} is not a finite interval"),
            ));
        }
        if let Some((a, b)) = self.intensity
            && a > b
        {
            return Err(invalid("intensity", format!("{a}..{b} is empty")));
        }
        if let Some((a, b)) = self.time_s
            && !(a.is_finite() && b.is_finite() && a <= b)
        {
            return Err(invalid(
                "time",
                format!("{a}..{b} is not a finite interval"),
            ));
        }
        if let Some(g) = self.ghosts
            && !(g.window_s.is_finite()
                && g.window_s > 0.0
                && g.min_gap_m.is_finite()
                && g.min_gap_m > 0.0)
        {
            return Err(invalid("ghosts", "window and gap must be finite and > 0"));
        }
        if let Some(s) = self.statistical
            && (s.k == 0 || s.k > 1000 || !s.n_sigma.is_finite())
        {
            return Err(invalid("sor", "K must be in 1..=1000 and NSIGMA finite"));
        }
        if let Some(r) = self.radius
            && !(r.radius_m.is_finite() && r.radius_m > 0.0 && r.min_neighbours >= 1)
        {
            return Err(invalid("radius", "R must be finite and > 0, MIN ≥ 1"));
        }
        if let Some(v) = self.voxel
            && !(v.size_m.is_finite() && v.size_m > 0.0)
        {
            return Err(invalid("voxel", "SIZE must be finite and > 0"));
        }
        Ok(())
    }

    /// Whether a filter needs neighbours in space (statistical or radius).
    pub fn needs_neighbours(&self) -> bool {
        self.statistical.is_some() || self.radius.is_some()
    }
}

fn two<T: FromStr>(text: &str, sep: &str, name: &'static str, syntax: &str) -> Result<(T, T)> {
    let (a, b) = text
        .split_once(sep)
        .ok_or_else(|| invalid(name, format!("expected {syntax}, got `{text}`")))?;
    let parse = |s: &str| {
        s.trim()
            .parse::<T>()
            .map_err(|_| invalid(name, format!("expected {syntax}, got `{text}`")))
    };
    Ok((parse(a)?, parse(b)?))
}

impl FromStr for StatisticalConfig {
    type Err = Error;
    /// `K,NSIGMA`, e.g. `8,2.5`.
    fn from_str(s: &str) -> Result<Self> {
        let (k, n_sigma) = two::<f64>(s, ",", "sor", "K,NSIGMA")?;
        if k.fract() != 0.0 || k < 1.0 {
            return Err(invalid(
                "sor",
                format!("K must be a whole number ≥ 1, got {k}"),
            ));
        }
        Ok(StatisticalConfig {
            k: k as usize,
            n_sigma,
        })
    }
}

impl FromStr for RadiusConfig {
    type Err = Error;
    /// `R,MIN`, e.g. `0.5,3`.
    fn from_str(s: &str) -> Result<Self> {
        let (radius_m, min) = two::<f64>(s, ",", "radius", "R,MIN")?;
        if min.fract() != 0.0 || min < 1.0 {
            return Err(invalid(
                "radius",
                format!("MIN must be a whole number ≥ 1, got {min}"),
            ));
        }
        Ok(RadiusConfig {
            radius_m,
            min_neighbours: min as usize,
        })
    }
}

impl FromStr for VoxelConfig {
    type Err = Error;
    /// `SIZE[:first|centroid|nearest]`, e.g. `0.1:centroid` (default first).
    fn from_str(s: &str) -> Result<Self> {
        let (size, mode) = s.split_once(':').unwrap_or((s, "first"));
        let size_m = size
            .trim()
            .parse::<f64>()
            .map_err(|_| invalid("voxel", format!("expected SIZE[:MODE], got `{s}`")))?;
        if !(size_m.is_finite() && size_m > 0.0) {
            return Err(invalid(
                "voxel",
                format!("the voxel edge must be a positive number of metres, got `{size}`"),
            ));
        }
        let mode = match mode {
            "first" => VoxelMode::First,
            "centroid" => VoxelMode::Centroid,
            "nearest" => VoxelMode::Nearest,
            other => {
                return Err(invalid(
                    "voxel",
                    format!("mode `{other}`: expected first, centroid or nearest"),
                ));
            }
        };
        Ok(VoxelConfig { size_m, mode })
    }
}

/// Parses `MIN..MAX` (either side may be empty: unbounded).
///
/// ```
/// assert_eq!(clean::config::parse_interval("1.5..80", "range").unwrap(), (1.5, 80.0));
/// assert_eq!(clean::config::parse_interval("..80", "range").unwrap(), (f64::MIN, 80.0));
/// ```
pub fn parse_interval(text: &str, name: &'static str) -> Result<(f64, f64)> {
    let (a, b) = text
        .split_once("..")
        .ok_or_else(|| invalid(name, format!("expected MIN..MAX, got `{text}`")))?;
    let side = |s: &str, default: f64| -> Result<f64> {
        if s.trim().is_empty() {
            Ok(default)
        } else {
            s.trim()
                .parse()
                .map_err(|_| invalid(name, format!("expected MIN..MAX, got `{text}`")))
        }
    };
    Ok((side(a, f64::MIN)?, side(b, f64::MAX)?))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Issue 16: `--voxel 0` was accepted by the parser and failed later as
    /// a runtime error (exit 1) instead of a usage error.
    #[test]
    fn voxel_edge_of_zero_is_accepted() {
        for bad in ["0", "0:centroid", "-0.1", "nan", "inf"] {
            assert!(bad.parse::<VoxelConfig>().is_err(), "{bad}");
        }
        let v: VoxelConfig = "0.05:centroid".parse().unwrap();
        assert_eq!((v.size_m, v.mode), (0.05, VoxelMode::Centroid));
    }
}
