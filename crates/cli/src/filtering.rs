//! The cloud filters, as options of `filter` and of `convert` (applied to
//! convert's finished cloud), run with a progress bar and reported.

use std::path::Path;

use anyhow::{Context, Result};
use clap::Args;
use clean::{
    FilterConfig, FilterSummary, GhostConfig, NoiseAction, RadiusConfig, StatisticalConfig,
    TileOptions, VoxelConfig,
};
use serde_json::{Value, json};

use crate::progress::count_bar;

/// The filters, shared by `filter` and `convert`.
#[derive(Debug, Clone, Args)]
pub struct FilterArgs {
    /// Statistical outlier removal: K nearest neighbours, NSIGMA above the
    /// global mean of their mean distance (e.g. `8,2.5`).
    #[arg(long, value_name = "K,NSIGMA", value_parser = parse::<StatisticalConfig>)]
    pub sor: Option<StatisticalConfig>,
    /// Radius outlier removal: fewer than MIN neighbours within R metres (e.g. `0.5,3`).
    #[arg(long, value_name = "R,MIN", value_parser = parse::<RadiusConfig>)]
    pub radius: Option<RadiusConfig>,
    /// Ghost points along the beam (needs the ring and range extra bytes and GPS time).
    #[arg(long)]
    pub ghosts: bool,
    /// Ghosts: half-width of the same-laser neighbourhood, seconds.
    #[arg(long, default_value_t = GhostConfig::default().window_s, value_name = "S")]
    pub ghost_window: f64,
    /// Ghosts: how much farther than its neighbours a ghost lies, metres.
    #[arg(long, default_value_t = GhostConfig::default().min_gap_m, value_name = "M")]
    pub ghost_gap: f64,
    /// Voxel decimation: edge in metres, and which point stands for a voxel.
    #[arg(long, value_name = "SIZE[:first|centroid|nearest]", value_parser = parse::<VoxelConfig>)]
    pub voxel: Option<VoxelConfig>,
    /// Keep ranges MIN..MAX, metres (either side may be empty).
    #[arg(long = "range", value_name = "MIN..MAX")]
    pub keep_range: Option<String>,
    /// Keep intensities MIN..MAX (16-bit).
    #[arg(long, value_name = "MIN..MAX")]
    pub intensity: Option<String>,
    /// Keep GPS times MIN..MAX, seconds (GPS seconds, not adjusted).
    #[arg(long, value_name = "MIN..MAX")]
    pub time: Option<String>,
    /// Keep only these ASPRS classes (comma separated).
    #[arg(long, value_name = "C,C,...", value_delimiter = ',')]
    pub class: Option<Vec<u8>>,
    /// Keep ghosts and outliers, classed 18 (high noise: ghosts) and 7 (low
    /// noise: statistical / radius outliers).
    #[arg(long, conflicts_with = "remove")]
    pub classify: bool,
    /// Leave ghosts and outliers out (the default).
    #[arg(long)]
    pub remove: bool,
    /// Tile edge, metres (default: about a million points per tile).
    #[arg(long, value_name = "M")]
    pub tile: Option<f64>,
    /// Neighbours are looked for this far beyond a tile, metres.
    #[arg(long, default_value_t = 2.0, value_name = "M")]
    pub margin: f64,
}

fn parse<T: std::str::FromStr<Err = clean::Error>>(s: &str) -> std::result::Result<T, String> {
    s.parse::<T>().map_err(|e| e.to_string())
}

impl FilterArgs {
    /// The library configuration (`None` when no filter is asked for).
    pub fn config(&self) -> Result<Option<FilterConfig>> {
        let interval = |text: &Option<String>, name| -> Result<Option<(f64, f64)>> {
            text.as_deref()
                .map(|t| clean::config::parse_interval(t, name))
                .transpose()
                .map_err(Into::into)
        };
        let intensity = interval(&self.intensity, "intensity")?.map(|(a, b)| {
            (
                a.clamp(0.0, 65535.0).ceil() as u16,
                b.clamp(0.0, 65535.0).floor() as u16,
            )
        });
        let config = FilterConfig {
            range_m: interval(&self.keep_range, "range")?,
            intensity,
            time_s: interval(&self.time, "time")?,
            classes: self.class.clone(),
            ghosts: self.ghosts.then_some(GhostConfig {
                window_s: self.ghost_window,
                min_gap_m: self.ghost_gap,
            }),
            statistical: self.sor,
            radius: self.radius,
            voxel: self.voxel,
            action: if self.classify {
                NoiseAction::Classify
            } else {
                NoiseAction::Remove
            },
        };
        let any = config.range_m.is_some()
            || config.intensity.is_some()
            || config.time_s.is_some()
            || config.classes.is_some()
            || config.ghosts.is_some()
            || config.needs_neighbours()
            || config.voxel.is_some();
        if !any {
            return Ok(None);
        }
        config.validate()?;
        Ok(Some(config))
    }

    /// How the cloud is tiled.
    pub fn tiles(&self) -> TileOptions {
        TileOptions {
            tile_m: self.tile,
            margin_m: self.margin,
        }
    }
}

/// Runs the filters from `input` into `output` with a progress bar.
pub fn run_filters(
    input: &Path,
    output: &Path,
    config: &FilterConfig,
    tiles: &TileOptions,
    quiet: bool,
) -> Result<FilterSummary> {
    // The cloud's errors name the file (and the byte offset or record).
    let points = las_io::reader::CloudReader::open(input)?.info().points;
    // Read, then write: two passes over the points.
    let bar = count_bar(points.saturating_mul(2), quiet, "filter");
    let outcome = clean::filter_file(input, output, config, tiles, &|stage, done| match stage {
        clean::Stage::Read => bar.set_position(done),
        clean::Stage::Write => bar.set_position(points + done),
        _ => bar.tick(),
    })
    .with_context(|| format!("filtering {} into {}", input.display(), output.display()))?;
    bar.finish_and_clear();
    Ok(outcome.summary)
}

/// The summary as JSON: points in/out and the points each filter took.
pub fn summary_json(s: &FilterSummary, config: &FilterConfig) -> Value {
    json!({
        "points_in": s.points_in,
        "points_out": s.points_out,
        "action": match config.action { NoiseAction::Remove => "remove", NoiseAction::Classify => "classify" },
        "by_filter": {
            "range": s.range,
            "intensity": s.intensity,
            "time": s.time,
            "class": s.class,
            "ghosts": s.ghosts,
            "sor": s.statistical,
            "radius": s.radius,
            "voxel": s.decimated,
        },
        "classified_as_noise": s.classified,
        "sor": {
            "mean_m": s.statistical_mean_m,
            "sigma_m": s.statistical_sigma_m,
            "threshold_m": s.statistical_threshold_m,
            "unproven_across_tiles": s.statistical_unproven,
        },
        "ghost_unordered": s.ghost_unordered,
        "tiles": s.tiles,
    })
}

/// Prints the one-screen summary.
pub fn print_summary(s: &FilterSummary, config: &FilterConfig) {
    println!("  filter         {} in, {} out", s.points_in, s.points_out);
    let verb = match config.action {
        NoiseAction::Remove => "removed",
        NoiseAction::Classify => "classified",
    };
    for (name, n, on) in [
        ("range", s.range, config.range_m.is_some()),
        ("intensity", s.intensity, config.intensity.is_some()),
        ("time", s.time, config.time_s.is_some()),
        ("class", s.class, config.classes.is_some()),
        ("ghosts", s.ghosts, config.ghosts.is_some()),
        ("sor", s.statistical, config.statistical.is_some()),
        ("radius", s.radius, config.radius.is_some()),
        ("voxel", s.decimated, config.voxel.is_some()),
    ] {
        if on {
            let what = if matches!(name, "ghosts" | "sor" | "radius") {
                verb
            } else {
                "removed"
            };
            println!("    {name:<12} {n} {what}");
        }
    }
    if let Some(t) = s.statistical_threshold_m {
        println!(
            "    sor          mean {:.4} m, σ {:.4} m, threshold {t:.4} m",
            s.statistical_mean_m.unwrap_or(f64::NAN),
            s.statistical_sigma_m.unwrap_or(f64::NAN)
        );
    }
    if s.statistical_unproven > 0 {
        println!(
            "    warning      {} points have k-NN farther than the tile margin: widen --margin for the exact answer",
            s.statistical_unproven
        );
    }
    if s.ghost_unordered > 0 {
        println!(
            "    warning      {} points out of time order: ghosts among them may be missed",
            s.ghost_unordered
        );
    }
}
