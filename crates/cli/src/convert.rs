//! `lidar-georef convert`: the whole georeferencing pipeline.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result, anyhow, bail};
use clap::Args;
use georef::capture_scan::{CaptureScan, scan_capture_with_progress};
use georef::convert::{ConvertJob, ConvertSummary, HourSource, LidarInput, VelodyneConvertOptions};
use georef::ibeo_input::IbeoInputOptions;
use georef::navigation::Navigation;
use georef::navigation_input::{NavigationSettings, load_navigation};
use georef::rig::Rig;
use georef::velodyne_input::VelodyneInputOptions;
use serde_json::json;
use velodyne::Calibration;

use crate::args::{FiringAzimuthArg, FiringTimeArg, InterpArg, LayerOrderArg, PositionArg};
use crate::convert_output::{ConvertSettings, convert_and_filter};
use crate::input::{InputBytes, MappedFiles, navigation_source};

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
    #[arg(long, value_enum, default_value_t = LayerOrderArg::Layer0Lowest)]
    pub ibeo_layer_order: LayerOrderArg,
    /// Filters applied to the finished cloud (as `lidar-georef filter`):
    /// convert writes beside the output, filters into it, removes its own.
    #[command(flatten)]
    pub filters: crate::filtering::FilterArgs,
    /// No progress bar.
    #[arg(short, long)]
    pub quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    pub json: bool,
}

impl ConvertArgs {
    /// The run's settings: every option mapped to what the library and the
    /// output stage take, once.
    pub fn settings(&self) -> Result<ConvertSettings> {
        Ok(ConvertSettings {
            output: self.output.clone(),
            trajectory_out: self.trajectory_out.clone(),
            orientation: self.interp.into(),
            position: self.position_interp.into(),
            firing_azimuth: self.firing_azimuth.into(),
            firing_time: self.firing_time.into(),
            velodyne_input: VelodyneInputOptions {
                data_port: self.data_port,
                position_port: self.position_port,
            },
            ibeo_input: IbeoInputOptions {
                tcp_port: self.ibeo_port,
            },
            ibeo_layer_order: self.ibeo_layer_order.into(),
            filters: self.filters.config()?,
            tiles: self.filters.tiles(),
            quiet: self.quiet || self.json,
            json: self.json,
        })
    }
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
    settings: &ConvertSettings,
    rig: &Rig,
    input: &InputBytes,
    lidar_path: &Path,
) -> Result<LidarScan> {
    let bytes = input.bytes();
    if let Some(container) = crate::convert_ibeo::ibeo_container(settings, rig, bytes)? {
        return Ok(LidarScan::Ibeo(container));
    }
    let scan = scan_capture_with_progress(bytes, settings.velodyne_input, &|done| {
        input.release_before(done.saturating_sub(16 << 20))
    })
    .with_context(|| format!("{}", lidar_path.display()))?;
    // No Velodyne packets: an Ibeo LUX stream in the capture or session?
    if scan.model.is_none()
        && let Some(container) = crate::convert_ibeo::detect(settings, bytes)
    {
        return Ok(LidarScan::Ibeo(container));
    }
    Ok(LidarScan::Velodyne(Box::new(scan)))
}

pub fn run(args: ConvertArgs) -> Result<()> {
    let started = Instant::now();
    let settings = args.settings()?;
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
    // The navigation and the scan of the capture are two independent passes
    // over the inputs (both over the same file for a session): they run at
    // once. Navigation errors are still reported first.
    let (navigation, lidar) = std::thread::scope(|scope| {
        let navigation = scope.spawn(|| {
            let source = navigation_source(
                args.session.as_deref(),
                args.imu.as_deref(),
                args.gnss.as_deref(),
            )?;
            let nav_settings = NavigationSettings::from_rig(&rig, args.sbet_week);
            Ok(load_navigation(source, &nav_settings, &MappedFiles)?)
        });
        let lidar = input
            .as_ref()
            .map_err(|e| anyhow!("{e:#}"))
            .and_then(|input| scan_lidar(&settings, &rig, input, &lidar_path));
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
                &settings,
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
    let options = VelodyneConvertOptions {
        input: settings.velodyne_input,
        orientation: settings.orientation,
        position: settings.position,
        calibration,
        model: None,
        firing_azimuth: settings.firing_azimuth,
        firing_time: settings.firing_time,
    };
    // The scan touched every page; converting reads them again in order.
    input.release_before(u64::MAX);
    convert_and_filter(
        &settings,
        &lidar_path,
        &input,
        started,
        |output, progress| {
            let lidar = LidarInput::Velodyne {
                bytes,
                scan: &scan,
                options,
            };
            ConvertJob::new(lidar, &navigation, &rig, output)
                .trajectory_out(args.trajectory_out.as_deref())
                .progress(progress)
                .run()
        },
        |summary, elapsed| summary_json(&args, &lidar_path, &navigation, summary, elapsed),
        |summary, elapsed| print_summary(&args, summary, &navigation, elapsed),
    )
}

fn summary_json(
    args: &ConvertArgs,
    lidar: &Path,
    nav: &Navigation,
    s: &ConvertSummary,
    elapsed: f64,
) -> serde_json::Value {
    let Some(v) = s.velodyne() else {
        return json!({});
    };
    json!({
        "lidar": lidar,
        "output": args.output,
        "model": v.model.name(),
        "crs": s.crs,
        "origin_llh": [s.origin.lat_deg, s.origin.lon_deg, s.origin.height_m],
        "packets": v.counts.packets,
        "points_in": v.counts.points,
        "points_out": s.cloud.points,
        "dropped": {
            "zero_distance": v.counts.zero_distance,
            "range": v.counts.out_of_range,
            "no_pose_outside_trajectory": s.no_pose.outside_trajectory,
            "no_pose_gap": s.no_pose.gap,
            "no_pose_fix": s.no_pose.no_fix,
            "bad_packets": v.bad_packets,
        },
        "time": {
            "lidar_hour_from": match v.hour_source {
                HourSource::Gprmc => "gprmc",
                HourSource::Trajectory => "trajectory",
                HourSource::HostClock => "host-clock",
                HourSource::ReceiveTime => "receive-time",
            },
            "host_clock_sync": s.clocks.iter().map(crate::reports::clock_json).collect::<Vec<_>>(),
            "lidar_hour_start_unix_s": v.hour_start_unix,
            "leap_seconds": s.leap_seconds,
            "points_gps_s": s.time_span_s.map(|(a, b)| json!([a, b])),
            "trajectory_gps_s": [s.trajectory_span_s.0, s.trajectory_span_s.1],
        },
        "navigation": crate::reports::navigation_json(nav, &s.track),
        "trajectory_rows": s.trajectory_rows,
        "bounds": {"min": s.cloud.min, "max": s.cloud.max},
        "container_error": v.container_error,
        "elapsed_s": elapsed,
        "points_per_s": s.cloud.points as f64 / elapsed.max(1e-9),
    })
}

fn print_summary(args: &ConvertArgs, s: &ConvertSummary, nav: &Navigation, elapsed: f64) {
    let Some(v) = s.velodyne() else {
        return;
    };
    println!("georeferenced → {} ({})", args.output.display(), s.crs);
    println!("  model          {}", v.model);
    println!(
        "  points         {} in, {} out",
        v.counts.points, s.cloud.points
    );
    println!(
        "  dropped        {} outside the trajectory, {} across gaps, {} without the required fix, {} out of range, {} zero distance",
        s.no_pose.outside_trajectory,
        s.no_pose.gap,
        s.no_pose.no_fix,
        v.counts.out_of_range,
        v.counts.zero_distance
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
            match v.hour_source {
                HourSource::Gprmc => "$GPRMC",
                HourSource::Trajectory => "the trajectory",
                HourSource::HostClock => "the host clock",
                HourSource::ReceiveTime => "the receive times",
            },
            s.leap_seconds
        );
    }
    for c in &s.clocks {
        println!("  {}", crate::reports::clock_line(c));
    }
    if let Some(rows) = s.trajectory_rows {
        println!("  trajectory csv {rows} rows");
    }
    println!(
        "  rate           {:.1} M points/s ({elapsed:.3} s)",
        s.cloud.points as f64 / elapsed.max(1e-9) / 1e6
    );
}
