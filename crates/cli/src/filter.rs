//! `lidar-georef filter`: ghost and outlier removal, voxel decimation,
//! range / intensity / time / class selection on a LAS/LAZ cloud; the same
//! filters as `convert` options (applied to convert's finished cloud).

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Result, bail};
use clap::Args;
use serde_json::json;

use crate::filtering::{FilterArgs, print_summary, run_filters, summary_json};

#[derive(Debug, Args)]
pub struct FilterCommandArgs {
    /// The cloud to filter (LAS/LAZ).
    pub input: PathBuf,
    /// The filtered cloud (.las or .laz).
    #[arg(short, long)]
    pub output: PathBuf,
    #[command(flatten)]
    pub filters: FilterArgs,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: FilterCommandArgs) -> Result<()> {
    let started = Instant::now();
    crate::files::FileRoles::new()
        .input(&args.input)
        .output(&args.output)
        .check()?;
    crate::files::require_cloud_extension(&args.output)?;
    let _partial =
        crate::files::Temporary::register_if_absent(las_io::writer::partial_path(&args.output));
    let Some(config) = args.filters.config()? else {
        bail!(
            "no filter given (--sor, --radius, --ghosts, --voxel, --range, --intensity, --time, --class)"
        );
    };
    let summary = run_filters(
        &args.input,
        &args.output,
        &config,
        &args.filters.tiles(),
        args.quiet || args.json,
    )?;
    let elapsed = started.elapsed().as_secs_f64();
    if args.json {
        let mut v = summary_json(&summary, &config);
        v["input"] = json!(args.input);
        v["output"] = json!(args.output);
        v["elapsed_s"] = json!(elapsed);
        v["points_per_s"] = json!(summary.points_in as f64 / elapsed.max(1e-9));
        println!("{}", serde_json::to_string_pretty(&v)?);
    } else {
        println!("filtered → {}", args.output.display());
        print_summary(&summary, &config);
        println!(
            "  rate           {:.2} M points/s ({elapsed:.3} s)",
            summary.points_in as f64 / elapsed.max(1e-9) / 1e6
        );
    }
    Ok(())
}
