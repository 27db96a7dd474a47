//! `lidar-georef quicklook`: a top-down PNG of a cloud coloured by height,
//! intensity or a dimension, with a legend, a scale bar and the trajectory.

use std::path::PathBuf;
use std::time::Instant;

use anyhow::{Context, Result, bail};
use clap::Args;
use inspect::quicklook::read_trajectory_csv;
use inspect::{Colouring, QuicklookOptions};
use las_io::reader::{CloudFrame, CloudReader};
use serde_json::json;

#[derive(Debug, Args)]
pub struct QuicklookArgs {
    /// The cloud (LAS/LAZ).
    pub cloud: PathBuf,
    /// The PNG to write.
    #[arg(short = 'o', long = "output")]
    pub output: PathBuf,
    /// What the colour shows: height (highest z per pixel), intensity, ring,
    /// return, or a dimension name (mean per pixel: z, classification,
    /// gps_time, scan_angle, point_source_id, user_data, azimuth, range, …).
    #[arg(long, default_value = "height")]
    pub by: String,
    /// A trajectory CSV (`convert --trajectory-out`) to draw as a line.
    #[arg(long)]
    pub trajectory: Option<PathBuf>,
    /// Pixel size, metres (default: the cloud's longer side over --width).
    #[arg(long)]
    pub pixel: Option<f64>,
    /// Map pixels along the cloud's longer side when --pixel is not given.
    #[arg(long, default_value_t = 1000)]
    pub width: u32,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

pub fn run(args: QuicklookArgs) -> Result<()> {
    let start = Instant::now();
    crate::files::FileRoles::new()
        .input(&args.cloud)
        .input_opt(args.trajectory.as_ref())
        .output(&args.output)
        .check()?;
    crate::files::require_extension(&args.output, "quicklook image", &["png"])?;
    if args.width == 0 {
        return Err(crate::files::usage("--width must be at least 1 pixel"));
    }
    let mut png_partial = args.output.as_os_str().to_owned();
    png_partial.push(".tmp");
    let _partial = crate::files::Temporary::register_if_absent(png_partial.into());
    let trajectory = match &args.trajectory {
        Some(path) => {
            let frame = CloudReader::open(&args.cloud)?.info().frame.clone();
            if let CloudFrame::Other { name } = &frame {
                bail!(
                    "{}: the trajectory's east_m/north_m are ENU metres but {} is in {name}",
                    path.display(),
                    args.cloud.display()
                );
            }
            read_trajectory_csv(path).with_context(|| format!("{}", path.display()))?
        }
        None => Vec::new(),
    };
    let options = QuicklookOptions {
        colouring: Colouring::parse(&args.by),
        pixel_m: args.pixel,
        size_px: args.width,
        trajectory,
        ..QuicklookOptions::default()
    };
    // Its errors name the cloud (and the byte offset or record).
    let q = inspect::render_quicklook(&args.cloud, &options)?;
    q.image
        .write_png(&args.output)
        .with_context(|| format!("{}", args.output.display()))?;
    let elapsed = start.elapsed().as_secs_f64();
    if args.json {
        let summary = json!({
            "output": args.output.display().to_string(),
            "width_px": q.image.width,
            "height_px": q.image.height,
            "map_px": [q.map.width, q.map.height],
            "pixel_m": q.pixel_m,
            "top_left_m": q.top_left_m,
            "by": args.by,
            "value_range": q.value_range,
            "points": q.points,
            "points_skipped": q.points_skipped,
            "filled_pixels": q.filled_pixels,
            "scale_bar_m": q.scale_bar_m,
            "trajectory_points": options.trajectory.len(),
            "elapsed_s": elapsed,
        });
        println!("{}", serde_json::to_string_pretty(&summary)?);
        return Ok(());
    }
    println!(
        "wrote {}: {} × {} px, map {} × {} px at {:.4} m/pixel, by {}",
        args.output.display(),
        q.image.width,
        q.image.height,
        q.map.width,
        q.map.height,
        q.pixel_m,
        args.by
    );
    println!(
        "  {} points ({} not drawn), {} pixels filled, colours {:.4} – {:.4}, scale bar {} m, {:.2} s",
        q.points,
        q.points_skipped,
        q.filled_pixels,
        q.value_range[0],
        q.value_range[1],
        q.scale_bar_m,
        elapsed
    );
    Ok(())
}
