//! What `convert` is asked for, mapped once from its options, and the
//! output stage every LiDAR's conversion shares (progress, filters,
//! summary).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clean::{FilterConfig, TileOptions};
use georef::ibeo_input::IbeoInputOptions;
use georef::trajectory::{OrientationInterp, PositionInterp};
use georef::velodyne_input::VelodyneInputOptions;
use serde_json::json;
use velodyne::{FiringAzimuth, FiringTime};

use crate::filtering::{print_summary, run_filters, summary_json};
use crate::input::InputBytes;
use crate::progress::bytes_bar;

/// The settings of one `convert` run.
#[derive(Debug, Clone)]
pub struct ConvertSettings {
    /// The cloud to write, .las or .laz.
    pub output: PathBuf,
    /// The trajectory CSV to write, if asked for.
    pub trajectory_out: Option<PathBuf>,
    /// Orientation interpolation between attitude samples.
    pub orientation: OrientationInterp,
    /// Position interpolation between fixes.
    pub position: PositionInterp,
    /// Velodyne: where each firing's beam points.
    pub firing_azimuth: FiringAzimuth,
    /// Velodyne: which time each point carries.
    pub firing_time: FiringTime,
    /// Velodyne: the UDP ports of data and position packets in a capture.
    pub velodyne_input: VelodyneInputOptions,
    /// Ibeo: the TCP port of the LUX stream in a capture.
    pub ibeo_input: IbeoInputOptions,
    /// Ibeo: which layer is the lowest beam.
    pub ibeo_layer_order: ibeo::LayerOrder,
    /// The filters applied to the finished cloud (`None`: no filter).
    pub filters: Option<FilterConfig>,
    /// How the filters tile the cloud.
    pub tiles: TileOptions,
    /// No progress bars (`--quiet`, or `--json`).
    pub quiet: bool,
    /// The summary as JSON.
    pub json: bool,
}

/// What converting any LiDAR shares: with filters, the cloud goes to an
/// intermediate file beside the output (same extension, so the same format)
/// that is filtered into the output; a progress bar over the input's bytes
/// (its pages released 16 MiB behind, the decoding context); then the JSON
/// report or the printed summary, with the filters' counts.
pub fn convert_and_filter<S, E>(
    settings: &ConvertSettings,
    lidar_path: &Path,
    input: &InputBytes,
    started: Instant,
    convert: impl FnOnce(&Path, &(dyn Fn(u64) + Sync)) -> std::result::Result<S, E>,
    report: impl FnOnce(&S, f64) -> serde_json::Value,
    print: impl FnOnce(&S, f64),
) -> Result<()>
where
    E: std::error::Error + Send + Sync + 'static,
{
    let output = &settings.output;
    // The unfiltered cloud: a name of our own (never a user's file), removed
    // on every exit path; the writers' partial files too, on signals.
    let unfiltered = settings
        .filters
        .as_ref()
        .map(|_| crate::files::Temporary::beside(output, "unfiltered"));
    let target = unfiltered.as_ref().map_or(output.as_path(), |t| t.path());
    let _partials = [
        crate::files::Temporary::register_if_absent(las_io::writer::partial_path(target)),
        crate::files::Temporary::register_if_absent(las_io::writer::partial_path(output)),
    ];
    let _trajectory_partial = settings.trajectory_out.as_deref().map(|t| {
        crate::files::Temporary::register_if_absent(georef::convert::trajectory_partial_path(t))
    });
    let bar = bytes_bar(input.bytes().len() as u64, settings.quiet, "convert");
    let summary = convert(target, &|done| {
        bar.set_position(done);
        input.release_before(done.saturating_sub(16 << 20));
    })
    .with_context(|| {
        // Say which outputs exist (a trajectory may fail after the cloud).
        let written: Vec<String> = std::iter::once(output.as_path())
            .chain(settings.trajectory_out.as_deref())
            .filter(|p| p.exists())
            .map(|p| p.display().to_string())
            .collect();
        let written = if written.is_empty() {
            "no output written".to_owned()
        } else {
            format!("written: {}", written.join(", "))
        };
        format!(
            "converting {} into {} ({written})",
            lidar_path.display(),
            output.display()
        )
    })?;
    bar.finish_and_clear();
    let filtered = match (&settings.filters, &unfiltered) {
        (Some(config), Some(unfiltered)) => {
            let result = run_filters(
                unfiltered.path(),
                output,
                config,
                &settings.tiles,
                settings.quiet,
            );
            Some((config, result?))
        }
        _ => None,
    };
    let elapsed = started.elapsed().as_secs_f64();
    if settings.json {
        let mut report = report(&summary, elapsed);
        if let Some((config, f)) = &filtered {
            report["filter"] = summary_json(f, config);
            report["points_out"] = json!(f.points_out);
        }
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print(&summary, elapsed);
        if let Some((config, f)) = &filtered {
            print_summary(f, config);
        }
    }
    Ok(())
}
