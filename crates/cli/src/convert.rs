//! `lidar-georef convert`: the whole georeferencing pipeline.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::{Args, ValueEnum};
use georef::capture_scan::{CaptureScan, scan_capture_with_progress};
use georef::convert::{ConvertOptions, ConvertSummary, HourSource, convert};
use georef::navigation::{Navigation, read_log, read_session_with_progress};
use georef::rig::{GnssFormat, ImuFormat, Rig};
use georef::trajectory::{OrientationInterp, PositionInterp};
use georef::velodyne_input::InputOptions;
use sensors::detect::Format;
use serde_json::json;
use vlp16::Calibration;
use vlp16::{FiringAzimuth, FiringTime};

use crate::input::InputBytes;
use crate::progress::bytes_bar;

/// Orientation interpolation.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum InterpArg {
    /// SLERP of the attitude between samples (right).
    Slerp,
    /// The seed's linear blend of rotated points (for comparison only).
    Linear,
}

/// Position interpolation.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum PositionArg {
    /// Straight line between fixes.
    Linear,
    /// Cubic Hermite where fixes carry velocity.
    Hermite,
}

/// Where each firing's beam points.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FiringAzimuthArg {
    /// On the rotor line fitted over neighbouring packets, at each firing's time (right).
    Rotor,
    /// Block azimuths as rounded by the sensor (0.01°), firings turned from them.
    Blocks,
    /// Every firing of a sequence at the sequence's azimuth (the seed's; for comparison only).
    Sequence,
}

/// Which time each point carries.
#[derive(Debug, Clone, Copy, ValueEnum)]
pub enum FiringTimeArg {
    /// Each firing's own time (right).
    Firing,
    /// The packet's timestamp for all its points (the seed's; for comparison only).
    Packet,
}

#[derive(Debug, Args)]
#[command(group = clap::ArgGroup::new("inputs").required(true).args(["session", "lidar"]))]
pub struct ConvertArgs {
    /// The rig file (TOML): mountings, lever arms, formats, clocks, output CRS.
    #[arg(long)]
    pub rig: PathBuf,
    /// A recorded session (MCAP with LiDAR, IMU and GNSS channels, or a ROS 2 bag).
    #[arg(long, conflicts_with_all = ["lidar", "imu", "gnss"])]
    pub session: Option<PathBuf>,
    /// LiDAR capture (pcap, pcapng or MCAP).
    #[arg(long, requires_all = ["imu", "gnss"])]
    pub lidar: Option<PathBuf>,
    /// IMU log (MIP, NovAtel INSPVA, SBET, CSV; recognised by content).
    #[arg(long)]
    pub imu: Option<PathBuf>,
    /// GNSS log (SBP, NovAtel, NMEA, SBET, CSV; may be the IMU's file).
    #[arg(long)]
    pub gnss: Option<PathBuf>,
    /// Output cloud, .las or .laz.
    #[arg(short, long)]
    pub output: PathBuf,
    /// Also write the trajectory as CSV.
    #[arg(long)]
    pub trajectory_out: Option<PathBuf>,
    /// Orientation interpolation.
    #[arg(long, value_enum, default_value_t = InterpArg::Slerp)]
    pub interp: InterpArg,
    /// Position interpolation.
    #[arg(long, value_enum, default_value_t = PositionArg::Hermite)]
    pub position_interp: PositionArg,
    /// Firing azimuth model.
    #[arg(long, value_enum, default_value_t = FiringAzimuthArg::Rotor)]
    pub firing_azimuth: FiringAzimuthArg,
    /// Point time model.
    #[arg(long, value_enum, default_value_t = FiringTimeArg::Firing)]
    pub firing_time: FiringTimeArg,
    /// GPS week of SBET inputs (SBET counts seconds of the week).
    #[arg(long)]
    pub sbet_week: Option<u32>,
    /// UDP destination port of Velodyne data packets.
    #[arg(long, default_value_t = 2368)]
    pub data_port: u16,
    /// UDP destination port of Velodyne position packets.
    #[arg(long, default_value_t = 8308)]
    pub position_port: u16,
    /// TCP port of an Ibeo LUX stream in a pcap/pcapng capture.
    #[arg(long, default_value_t = 12002)]
    pub ibeo_port: u16,
    /// Ibeo layer numbering: which layer is the lowest beam.
    #[arg(long, value_enum, default_value_t = crate::decode::LayerOrderArg::Layer0Lowest)]
    pub ibeo_layer_order: crate::decode::LayerOrderArg,
    /// Filters applied to the finished cloud (as `lidar-georef filter`):
    /// convert writes beside the output, filters into it, removes its own.
    #[command(flatten)]
    pub filters: crate::filter::FilterArgs,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

fn imu_format(f: ImuFormat) -> Option<Format> {
    match f {
        ImuFormat::Mip => Some(Format::Mip),
        ImuFormat::Csv => Some(Format::Csv),
        ImuFormat::Sbet => Some(Format::Sbet),
        ImuFormat::Ros2 => Some(Format::Mcap),
    }
}

fn gnss_format(f: GnssFormat) -> Option<Format> {
    match f {
        GnssFormat::Sbp => Some(Format::Sbp),
        GnssFormat::Novatel => Some(Format::Novatel),
        GnssFormat::Nmea => Some(Format::Nmea),
        GnssFormat::Sbet => Some(Format::Sbet),
        GnssFormat::Csv => Some(Format::Csv),
        GnssFormat::Ros2 => Some(Format::Mcap),
    }
}

pub(crate) fn read_navigation_file(
    path: &Path,
    format: Option<Format>,
    sbet_week: Option<u32>,
) -> Result<Navigation> {
    let input = InputBytes::open(path)?;
    let bytes = input.bytes();
    let nav = if format == Some(Format::Mcap)
        || sensors::detect::container_magic(bytes) == Some(Format::Mcap)
    {
        // Pages behind the reading point leave the resident set (an hour's
        // session is larger than the memory budget).
        read_session_with_progress(bytes, &|done| {
            input.release_before(done.saturating_sub(16 << 20))
        })
    } else {
        read_log(bytes, format, sbet_week)
    };
    nav.with_context(|| format!("{}", path.display()))
}

/// The IMU and GNSS measurements of a session, or of an IMU log and a GNSS
/// log (the GNSS file's positions replace an INS's in the IMU file).
pub(crate) fn load_navigation(
    rig: &Rig,
    session: Option<&Path>,
    imu: Option<&Path>,
    gnss: Option<&Path>,
    sbet_week: Option<u32>,
) -> Result<Navigation> {
    if let Some(session) = session {
        return read_navigation_file(session, Some(Format::Mcap), sbet_week);
    }
    let (Some(imu), Some(gnss)) = (imu, gnss) else {
        bail!("give --session, or --imu and --gnss");
    };
    let mut nav = read_navigation_file(imu, rig.imu.format.and_then(imu_format), sbet_week)?;
    if gnss != imu {
        let other = read_navigation_file(gnss, rig.gnss.format.and_then(gnss_format), sbet_week)?;
        // The IMU file's positions (an INS) give way to the GNSS file's.
        if !other.positions.is_empty() {
            nav.positions.clear();
        }
        nav.merge(other);
    }
    Ok(nav)
}

/// What the first pass over the LiDAR input found.
enum LidarScan {
    /// Velodyne packets, scanned.
    Velodyne(Box<CaptureScan>),
    /// An Ibeo LUX capture (rig `model = "LUX4"`, or Ibeo messages and no
    /// Velodyne packets).
    Ibeo(georef::ibeo_input::IbeoContainer),
}

/// Scans the LiDAR input, releasing its pages behind the scan.
fn scan_lidar(
    args: &ConvertArgs,
    rig: &Rig,
    input: &InputBytes,
    input_options: InputOptions,
    lidar_path: &Path,
) -> Result<LidarScan> {
    let bytes = input.bytes();
    if let Some(container) = crate::convert_ibeo::ibeo_container(args, rig, bytes)? {
        return Ok(LidarScan::Ibeo(container));
    }
    let scan = scan_capture_with_progress(bytes, input_options, &|done| {
        input.release_before(done.saturating_sub(16 << 20))
    })
    .with_context(|| format!("{}", lidar_path.display()))?;
    // No Velodyne packets: an Ibeo LUX stream in the capture or session?
    if scan.model.is_none()
        && let Some(container) = crate::convert_ibeo::detect(args, bytes)
    {
        return Ok(LidarScan::Ibeo(container));
    }
    Ok(LidarScan::Velodyne(Box::new(scan)))
}

pub fn run(args: ConvertArgs) -> Result<()> {
    let started = Instant::now();
    crate::files::FileRoles::new()
        .input(&args.rig)
        .input_opt(args.session.as_ref())
        .input_opt(args.lidar.as_ref())
        .input_opt(args.imu.as_ref())
        .input_opt(args.gnss.as_ref())
        .output(&args.output)
        .output_opt(args.trajectory_out.as_ref())
        .check()?;
    crate::files::require_cloud_extension(&args.output)?;
    let rig = Rig::load(&args.rig)?;
    let calibration = match rig.calibration_path(&args.rig) {
        Some(path) => {
            let text = std::fs::read_to_string(&path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            Some(
                Calibration::from_file_text(&text)
                    .with_context(|| format!("{}", path.display()))?,
            )
        }
        None => None,
    };
    let lidar_path = match (&args.session, &args.lidar) {
        (Some(session), _) => session.clone(),
        (None, Some(lidar)) => lidar.clone(),
        (None, None) => bail!("give --session, or --lidar with --imu and --gnss"),
    };
    let input = InputBytes::open(&lidar_path);
    let input_options = InputOptions {
        data_port: args.data_port,
        position_port: args.position_port,
    };
    // The navigation and the scan of the capture are two independent passes
    // over the inputs (both over the same file for a session): they run at
    // once. Navigation errors are still reported first.
    let (navigation, lidar) = std::thread::scope(|scope| {
        let navigation = scope.spawn(|| match &args.session {
            Some(session) => load_navigation(&rig, Some(session), None, None, args.sbet_week),
            None => load_navigation(
                &rig,
                None,
                args.imu.as_deref(),
                args.gnss.as_deref(),
                args.sbet_week,
            ),
        });
        let lidar = input
            .as_ref()
            .map_err(|e| anyhow!("{e:#}"))
            .and_then(|input| scan_lidar(&args, &rig, input, input_options, &lidar_path));
        let navigation = navigation
            .join()
            .unwrap_or_else(|_| Err(anyhow!("reading the navigation panicked")));
        (navigation, lidar)
    });
    let navigation = navigation?;
    if navigation.attitudes.is_empty() {
        bail!(
            "no GPS-timed attitude samples in the IMU input ({} untimed)",
            navigation.untimed
        );
    }
    if navigation.positions.is_empty() {
        bail!(
            "no GPS-timed position fixes in the GNSS input ({} untimed)",
            navigation.untimed
        );
    }
    let input = input?;
    let bytes = input.bytes();
    let scan = match lidar? {
        LidarScan::Velodyne(scan) => *scan,
        LidarScan::Ibeo(container) => {
            return crate::convert_ibeo::run(
                &args,
                &rig,
                &lidar_path,
                &input,
                container,
                &navigation,
                started,
            );
        }
    };
    if let Some(err) = &scan.container_error {
        eprintln!(
            "warning: {}: {err}; converting what came before",
            lidar_path.display()
        );
    }
    let options = ConvertOptions {
        input: input_options,
        orientation: match args.interp {
            InterpArg::Slerp => OrientationInterp::Slerp,
            InterpArg::Linear => OrientationInterp::LinearBlendOfRotatedPoints,
        },
        position: match args.position_interp {
            PositionArg::Linear => PositionInterp::Linear,
            PositionArg::Hermite => PositionInterp::CubicHermite,
        },
        calibration,
        model: None,
        firing_azimuth: match args.firing_azimuth {
            FiringAzimuthArg::Rotor => FiringAzimuth::Rotor,
            FiringAzimuthArg::Blocks => FiringAzimuth::Blocks,
            FiringAzimuthArg::Sequence => FiringAzimuth::PerSequence,
        },
        firing_time: match args.firing_time {
            FiringTimeArg::Firing => FiringTime::PerFiring,
            FiringTimeArg::Packet => FiringTime::PerPacket,
        },
    };
    // The scan touched every page; converting reads them again in order.
    input.release_before(u64::MAX);
    convert_and_filter(
        &args,
        &lidar_path,
        &input,
        started,
        |output, progress| {
            convert(
                bytes,
                &scan,
                &navigation,
                &rig,
                &options,
                output,
                args.trajectory_out.as_deref(),
                progress,
            )
        },
        |summary, elapsed| summary_json(&args, &lidar_path, &navigation, summary, elapsed),
        |summary, elapsed| print_summary(&args, summary, &navigation, elapsed),
    )
}

/// What converting any LiDAR shares: with filters, the cloud goes to an
/// intermediate file beside the output (same extension, so the same format)
/// that is filtered into the output; a progress bar over the input's bytes
/// (its pages released 16 MiB behind, the decoding context); then the JSON
/// report or the printed summary, with the filters' counts.
pub(crate) fn convert_and_filter<S, E>(
    args: &ConvertArgs,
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
    let filter_config = args.filters.config()?;
    // The unfiltered cloud: a name of our own (never a user's file), removed
    // on every exit path; the writers' partial files too, on signals.
    let unfiltered = filter_config
        .as_ref()
        .map(|_| crate::files::Temporary::beside(&args.output, "unfiltered"));
    let target = unfiltered
        .as_ref()
        .map_or(args.output.as_path(), |t| t.path());
    let _partials = [
        crate::files::Temporary::register_if_absent(georef::las_output::partial_path(target)),
        crate::files::Temporary::register_if_absent(georef::las_output::partial_path(&args.output)),
    ];
    let _trajectory_partial = args.trajectory_out.as_deref().map(|t| {
        crate::files::Temporary::register_if_absent(georef::convert::trajectory_partial_path(t))
    });
    let bar = bytes_bar(
        input.bytes().len() as u64,
        args.quiet || args.json,
        "convert",
    );
    let summary = convert(target, &|done| {
        bar.set_position(done);
        input.release_before(done.saturating_sub(16 << 20));
    })
    .with_context(|| {
        // Say which outputs exist (a trajectory may fail after the cloud).
        let written: Vec<String> = std::iter::once(args.output.as_path())
            .chain(args.trajectory_out.as_deref())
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
            args.output.display()
        )
    })?;
    bar.finish_and_clear();
    let filtered = match (&filter_config, &unfiltered) {
        (Some(config), Some(unfiltered)) => {
            let result = crate::filter::run_filters(
                unfiltered.path(),
                &args.output,
                config,
                &args.filters.tiles(),
                args.quiet || args.json,
            );
            Some((config, result?))
        }
        _ => None,
    };
    let elapsed = started.elapsed().as_secs_f64();
    if args.json {
        let mut report = report(&summary, elapsed);
        if let Some((config, f)) = &filtered {
            report["filter"] = crate::filter::summary_json(f, config);
            report["points_out"] = json!(f.points_out);
        }
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print(&summary, elapsed);
        if let Some((config, f)) = &filtered {
            crate::filter::print_summary(f, config);
        }
    }
    Ok(())
}

/// The navigation part of a convert report: formats, the track's samples
/// and fixes, untimed measurements.
pub(crate) fn navigation_json(
    nav: &Navigation,
    track: &georef::trajectory::TrackStats,
) -> serde_json::Value {
    json!({
        "formats": nav.formats,
        "attitude_samples": track.attitude_samples,
        "attitude_invalid": track.attitude_invalid,
        "fixes_used": track.fixes_used,
        "fixes_below_required_quality": track.fixes_below_quality,
        "untimed_measurements": nav.untimed,
    })
}

fn summary_json(
    args: &ConvertArgs,
    lidar: &Path,
    nav: &Navigation,
    s: &ConvertSummary,
    elapsed: f64,
) -> serde_json::Value {
    json!({
        "lidar": lidar,
        "output": args.output,
        "model": s.model.name(),
        "crs": s.crs,
        "origin_llh": [s.origin.lat_deg, s.origin.lon_deg, s.origin.height_m],
        "packets": s.counts.packets,
        "points_in": s.counts.points,
        "points_out": s.cloud.points,
        "dropped": {
            "zero_distance": s.counts.zero_distance,
            "range": s.counts.out_of_range,
            "no_pose_outside_trajectory": s.no_pose_outside,
            "no_pose_gap": s.no_pose_gap,
            "no_pose_fix": s.no_pose_fix,
            "bad_packets": s.bad_packets,
        },
        "time": {
            "lidar_hour_from": match s.hour_source {
                HourSource::Gprmc => "gprmc",
                HourSource::Trajectory => "trajectory",
                HourSource::HostClock => "host-clock",
                HourSource::ReceiveTime => "receive-time",
            },
            "host_clock_sync": s.clocks.iter().map(crate::sync::clock_json).collect::<Vec<_>>(),
            "lidar_hour_start_unix_s": s.hour_start_unix,
            "leap_seconds": s.leap_seconds,
            "points_gps_s": s.time_span_s.map(|(a, b)| json!([a, b])),
            "trajectory_gps_s": [s.trajectory_span_s.0, s.trajectory_span_s.1],
        },
        "navigation": crate::convert::navigation_json(nav, &s.track),
        "trajectory_rows": s.trajectory_rows,
        "bounds": {"min": s.cloud.min, "max": s.cloud.max},
        "container_error": s.container_error,
        "elapsed_s": elapsed,
        "points_per_s": s.cloud.points as f64 / elapsed.max(1e-9),
    })
}

fn print_summary(args: &ConvertArgs, s: &ConvertSummary, nav: &Navigation, elapsed: f64) {
    println!("georeferenced → {} ({})", args.output.display(), s.crs);
    println!("  model          {}", s.model);
    println!(
        "  points         {} in, {} out",
        s.counts.points, s.cloud.points
    );
    println!(
        "  dropped        {} outside the trajectory, {} across gaps, {} without the required fix, {} out of range, {} zero distance",
        s.no_pose_outside,
        s.no_pose_gap,
        s.no_pose_fix,
        s.counts.out_of_range,
        s.counts.zero_distance
    );
    println!(
        "  trajectory     {} attitude samples, {} fixes ({:?}), GPS {:.3} – {:.3} s",
        s.track.attitude_samples,
        s.track.fixes_used,
        nav.formats,
        s.trajectory_span_s.0,
        s.trajectory_span_s.1
    );
    if let Some((a, b)) = s.time_span_s {
        println!(
            "  lidar time     GPS {a:.6} – {b:.6} s (hour from {}, leap seconds {})",
            match s.hour_source {
                HourSource::Gprmc => "$GPRMC",
                HourSource::Trajectory => "the trajectory",
                HourSource::HostClock => "the host clock",
                HourSource::ReceiveTime => "the receive times",
            },
            s.leap_seconds
        );
    }
    for c in &s.clocks {
        println!("  {}", crate::sync::clock_line(c));
    }
    if let Some(rows) = s.trajectory_rows {
        println!("  trajectory csv {rows} rows");
    }
    println!(
        "  rate           {:.1} M points/s ({elapsed:.3} s)",
        s.cloud.points as f64 / elapsed.max(1e-9) / 1e6
    );
}
