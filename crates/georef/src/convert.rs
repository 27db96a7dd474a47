//! `convert`: the whole georeferencing pipeline, from Velodyne packets,
//! attitude samples and position fixes to a cloud in a world frame.
//!
//! Per point, in one place ([`GeorefStage`]):
//!
//! ```text
//! p_vehicle = R_mount · p_lidar + lever_arm              (boresight, LiDAR lever arm)
//! p_enu     = VRP(t) + q(t) · p_vehicle                   (pose at the firing time)
//! p_out     = ENU | UTM(geodetic(p_enu)) | ECEF(p_enu)    (output CRS)
//! ```
//!
//! where `q(t)` is the SLERP of the vehicle attitude and `VRP(t)` the
//! interpolated vehicle reference point, the antenna's position minus its
//! rotated lever arm ([`crate::trajectory`]). Points without a pose (outside
//! the trajectory, across a gap, without the required fix) are dropped and
//! counted, never extrapolated.

use std::path::Path;
use std::sync::Arc;

use ::velodyne::{
    Calibration, DecodeCounts, Decoder, DecoderConfig, FiringAzimuth, FiringTime, Model,
};
use nalgebra::{Rotation3, Vector3};

use crate::capture_scan::CaptureScan;
use crate::clock_sync::SyncConfig;
use crate::error::{Error, Result};
use crate::geodesy::{Geodetic, LocalTangentPlane, UtmZone, ZoneRule};
use crate::ibeo_convert::{IbeoConvertCounts, IbeoConvertOptions};
use crate::ibeo_input::IbeoContainer;
use crate::navigation::Navigation;
use crate::pipeline::{PointStage, PoseDrops};
use crate::points::{PointFrame, SensorPoints};
use crate::rig::{ClockSource, LidarModel, OutputCrs, Rig};
use crate::time_sync::{
    MappedPacketClock, StreamClock, attitude_clock, fix_clock, lidar_clock, retime_attitudes,
    retime_fixes, stamp_attitudes_on_receipt, stamp_fixes_on_receipt,
};
use crate::trajectory::{
    MountedPoseSpan, NoPose, OrientationInterp, PoseCursor, PoseTrack, PositionInterp, TrackConfig,
    TrackStats,
};
use crate::velodyne::{self, PacketClock};
use crate::velodyne_input::{PayloadKind, VelodyneInputOptions, for_each_payload};
use las_io::packer::{PackedSlab, RecordPacker};
use las_io::writer::{CloudOptions, CloudSummary, LasTime};
use sensors::records::{AttitudeSample, PositionFix};

/// How `convert` of Velodyne packets runs, beyond the rig file.
#[derive(Debug, Clone, Default)]
pub struct VelodyneConvertOptions {
    /// Where the Velodyne streams are in the capture.
    pub input: VelodyneInputOptions,
    /// Orientation interpolation (SLERP; the seed's linear blend for comparison).
    pub orientation: OrientationInterp,
    /// Position interpolation.
    pub position: PositionInterp,
    /// A calibration instead of the model's built-in one.
    pub calibration: Option<Calibration>,
    /// Forces a model (otherwise the rig's, or detected for `auto`).
    pub model: Option<Model>,
    /// Where each firing points (the rotor fit; others for comparison).
    pub firing_azimuth: FiringAzimuth,
    /// Which time each point carries (its firing's; per packet for comparison).
    pub firing_time: FiringTime,
}

/// The former name of [`VelodyneConvertOptions`], kept for the call sites
/// of the accuracy study while it moves out of the CLI.
pub type ConvertOptions = VelodyneConvertOptions;

/// Where the LiDAR's hour came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HourSource {
    /// The $GPRMC in the position packets.
    Gprmc,
    /// The trajectory's GPS time (no $GPRMC): the hour that puts the packets inside it.
    Trajectory,
    /// The LiDAR clock synchronised to the host receive times (`host` mode).
    HostClock,
    /// The packets' host receive times as they are (`receive` mode).
    ReceiveTime,
}

/// The host receive time of the first data packet, UNIX seconds.
fn first_host_time_s(lidar: &[u8], input: VelodyneInputOptions) -> Result<f64> {
    let mut first = None;
    for_each_payload(lidar, input, |p| {
        if p.kind == PayloadKind::Data && first.is_none() {
            first = p.host_time_ns;
        }
        Ok(())
    })?;
    first.map(|ns| ns as f64 * 1e-9).ok_or_else(|| {
        Error::NoData("time.lidar = \"receive\": no data packet with a host receive time".into())
    })
}

/// What `convert` did with Velodyne packets, beyond what every sensor reports.
#[derive(Debug, Clone, PartialEq)]
pub struct VelodyneConvertCounts {
    /// The model decoded.
    pub model: Model,
    /// Decoder counts.
    pub counts: DecodeCounts,
    /// Data packets skipped as corrupt.
    pub bad_packets: u64,
    /// Where the LiDAR's hour came from.
    pub hour_source: HourSource,
    /// UTC start of the first packet's hour, UNIX seconds.
    pub hour_start_unix: f64,
    /// Damage at the end of the capture, if any.
    pub container_error: Option<String>,
}

/// What `convert` did with one sensor's input, by sensor.
#[derive(Debug, Clone, PartialEq)]
pub enum SensorCounts {
    /// Velodyne packets.
    Velodyne(VelodyneConvertCounts),
    /// Ibeo LUX scans.
    Ibeo(IbeoConvertCounts),
}

/// What `convert` did, whatever the sensor.
#[derive(Debug, Clone, PartialEq)]
pub struct ConvertSummary {
    /// The sensor's own counts.
    pub sensor: SensorCounts,
    /// Points without a pose, by reason.
    pub no_pose: PoseDrops,
    /// GPS − UTC applied to the LiDAR, seconds.
    pub leap_seconds: i32,
    /// First and last point time, GPS seconds.
    pub time_span_s: Option<(f64, f64)>,
    /// Trajectory span, GPS seconds.
    pub trajectory_span_s: (f64, f64),
    /// What went into the trajectory.
    pub track: TrackStats,
    /// The ENU origin.
    pub origin: Geodetic,
    /// The output CRS: `enu`, `utm 33N (EPSG:32633)`, `ecef (EPSG:4978)`.
    pub crs: String,
    /// The cloud written.
    pub cloud: CloudSummary,
    /// Trajectory rows written, when asked.
    pub trajectory_rows: Option<usize>,
    /// The streams synchronised to the host clock (`host` mode), LiDAR first.
    pub clocks: Vec<StreamClock>,
}

impl ConvertSummary {
    /// The Velodyne counts, if the input was Velodyne packets.
    pub fn velodyne(&self) -> Option<&VelodyneConvertCounts> {
        match &self.sensor {
            SensorCounts::Velodyne(v) => Some(v),
            SensorCounts::Ibeo(_) => None,
        }
    }

    /// The Ibeo counts, if the input was Ibeo scans.
    pub fn ibeo(&self) -> Option<&IbeoConvertCounts> {
        match &self.sensor {
            SensorCounts::Ibeo(i) => Some(i),
            SensorCounts::Velodyne(_) => None,
        }
    }
}

/// The LiDAR input of a `convert` job, by sensor.
#[derive(Debug, Clone)]
pub enum LidarInput<'a> {
    /// Velodyne packets: a whole capture (pcap, pcapng, MCAP, ROS 2 bag)
    /// and its [`crate::capture_scan::scan_capture`].
    Velodyne {
        /// The capture's bytes.
        bytes: &'a [u8],
        /// What the capture holds (model, hour, span).
        scan: &'a CaptureScan,
        /// How the packets are read and decoded.
        options: VelodyneConvertOptions,
    },
    /// Ibeo LUX scans: an `.idc` file, a pcap/pcapng of its TCP stream or
    /// an MCAP session's `/lidar/ibeo` channel.
    Ibeo {
        /// The input's bytes.
        bytes: &'a [u8],
        /// Which container they are.
        container: IbeoContainer,
        /// How the scans are read and made points.
        options: IbeoConvertOptions,
    },
}

/// A `convert` job: a LiDAR input, the navigation, the rig and the output,
/// built step by step and run by [`ConvertJob::run`] (or [`convert`]).
///
/// ```no_run
/// # fn main() -> georef::Result<()> {
/// use georef::convert::{ConvertJob, LidarInput, VelodyneConvertOptions};
/// # let (bytes, rig, navigation): (Vec<u8>, georef::rig::Rig, georef::navigation::Navigation) = todo!();
/// let scan = georef::capture_scan::scan_capture(&bytes, Default::default())?;
/// let lidar = LidarInput::Velodyne { bytes: &bytes, scan: &scan, options: VelodyneConvertOptions::default() };
/// let summary = ConvertJob::new(lidar, &navigation, &rig, "cloud.laz".as_ref())
///     .trajectory_out(Some("trajectory.csv".as_ref()))
///     .run()?;
/// println!("{} points", summary.cloud.points);
/// # Ok(()) }
/// ```
pub struct ConvertJob<'a> {
    lidar: LidarInput<'a>,
    navigation: &'a Navigation,
    rig: &'a Rig,
    output: &'a Path,
    trajectory_out: Option<&'a Path>,
    progress: &'a (dyn Fn(u64) + Sync),
}

impl<'a> ConvertJob<'a> {
    /// Georeferences `lidar` with `navigation` as `rig` says into the
    /// cloud `output` (`.las` or `.laz`); no trajectory CSV, no progress.
    pub fn new(
        lidar: LidarInput<'a>,
        navigation: &'a Navigation,
        rig: &'a Rig,
        output: &'a Path,
    ) -> ConvertJob<'a> {
        ConvertJob {
            lidar,
            navigation,
            rig,
            output,
            trajectory_out: None,
            progress: &|_| {},
        }
    }

    /// Also writes the trajectory CSV to `path` (when `Some`).
    pub fn trajectory_out(mut self, path: Option<&'a Path>) -> ConvertJob<'a> {
        self.trajectory_out = path;
        self
    }

    /// Tells `progress` the byte offset of the LiDAR input reached, now and then.
    pub fn progress(mut self, progress: &'a (dyn Fn(u64) + Sync)) -> ConvertJob<'a> {
        self.progress = progress;
        self
    }

    /// Runs the job.
    pub fn run(self) -> Result<ConvertSummary> {
        convert(self)
    }

    /// The navigation streams.
    pub fn navigation(&self) -> &'a Navigation {
        self.navigation
    }

    /// The rig.
    pub fn rig(&self) -> &'a Rig {
        self.rig
    }

    /// The cloud to write.
    pub fn output(&self) -> &'a Path {
        self.output
    }

    /// The trajectory CSV to write, if any.
    pub fn trajectory_path(&self) -> Option<&'a Path> {
        self.trajectory_out
    }

    /// The progress callback (byte offset of the LiDAR input reached).
    pub fn progress_fn(&self) -> &'a (dyn Fn(u64) + Sync) {
        self.progress
    }
}

/// The output coordinate frame of the points.
#[derive(Debug, Clone)]
pub enum OutputFrame {
    /// Local ENU around the tangent plane's origin.
    Enu(LocalTangentPlane),
    /// UTM easting, northing, ellipsoidal height, in one zone.
    Utm(LocalTangentPlane, UtmZone),
    /// Earth-centred, Earth-fixed.
    Ecef(LocalTangentPlane),
}

impl OutputFrame {
    /// The frame a rig asks for around an ENU origin.
    pub fn new(crs: OutputCrs, plane: LocalTangentPlane) -> Result<OutputFrame> {
        Ok(match crs {
            OutputCrs::Enu => OutputFrame::Enu(plane),
            OutputCrs::Utm => {
                let o = plane.origin();
                let zone = UtmZone::containing(
                    o.lat_deg,
                    o.lon_deg,
                    ZoneRule::WithNorwaySvalbardExceptions,
                )?;
                OutputFrame::Utm(plane, zone)
            }
            OutputCrs::Ecef => OutputFrame::Ecef(plane),
        })
    }

    /// Output coordinates of an ENU point.
    #[inline]
    pub fn from_enu(&self, enu: &Vector3<f64>) -> Result<[f64; 3]> {
        Ok(match self {
            OutputFrame::Enu(_) => [enu.x, enu.y, enu.z],
            OutputFrame::Ecef(plane) => {
                let e = plane.enu_to_ecef(enu);
                [e.x, e.y, e.z]
            }
            OutputFrame::Utm(plane, zone) => {
                let g = plane.enu_to_geodetic(enu);
                let u = zone.forward(g.lat_deg, g.lon_deg)?;
                [u.easting_m, u.northing_m, g.height_m]
            }
        })
    }

    /// A short name (`enu`, `utm 33N (EPSG:32633)`, `ecef (EPSG:4978)`).
    pub fn name(&self) -> String {
        match self {
            OutputFrame::Enu(_) => "enu".into(),
            OutputFrame::Utm(_, zone) => format!("utm {zone} (EPSG:{})", zone.epsg()),
            OutputFrame::Ecef(_) => "ecef (EPSG:4978)".into(),
        }
    }

    /// The OGC WKT (version 1) of the frame, for the LAS CRS record.
    pub fn wkt(&self) -> String {
        const GEOGCS: &str = r#"GEOGCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],UNIT["degree",0.0174532925199433,AUTHORITY["EPSG","9122"]],AUTHORITY["EPSG","4326"]]"#;
        match self {
            OutputFrame::Enu(plane) => {
                let o = plane.origin();
                format!(
                    r#"LOCAL_CS["lidar-georef ENU tangent plane at {:.9} {:.9} {:.4} (WGS 84)",LOCAL_DATUM["tangent plane",0],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],AXIS["Up",UP]]"#,
                    o.lat_deg, o.lon_deg, o.height_m
                )
            }
            OutputFrame::Utm(_, zone) => format!(
                r#"PROJCS["WGS 84 / UTM zone {zone}",{GEOGCS},PROJECTION["Transverse_Mercator"],PARAMETER["latitude_of_origin",0],PARAMETER["central_meridian",{}],PARAMETER["scale_factor",0.9996],PARAMETER["false_easting",500000],PARAMETER["false_northing",{}],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Easting",EAST],AXIS["Northing",NORTH],AUTHORITY["EPSG","{}"]]"#,
                zone.central_meridian_deg(),
                zone.false_northing_m(),
                zone.epsg()
            ),
            OutputFrame::Ecef(_) => r#"GEOCCS["WGS 84",DATUM["WGS_1984",SPHEROID["WGS 84",6378137,298.257223563,AUTHORITY["EPSG","7030"]],AUTHORITY["EPSG","6326"]],PRIMEM["Greenwich",0,AUTHORITY["EPSG","8901"]],UNIT["metre",1,AUTHORITY["EPSG","9001"]],AXIS["Geocentric X",OTHER],AXIS["Geocentric Y",OTHER],AXIS["Geocentric Z",NORTH],AUTHORITY["EPSG","4978"]]"#.into(),
        }
    }

    /// A LAS offset near the data: the origin's output coordinates rounded to 1 km.
    pub fn las_offset(&self) -> Result<[f64; 3]> {
        let o = self.from_enu(&Vector3::zeros())?;
        Ok(o.map(|v| (v / 1000.0).round() * 1000.0))
    }
}

/// Longest span over which SLERP poses are taken as linear in time, seconds.
pub const POSE_SPAN_S: f64 = 1e-4;

/// The georeferencing chain, applied per point on a trajectory.
#[derive(Debug, Clone)]
pub struct GeorefChain {
    /// Boresight: LiDAR frame → vehicle frame.
    pub mount: Rotation3<f64>,
    /// The LiDAR's optical centre in the vehicle frame, metres.
    pub lever_arm_m: Vector3<f64>,
    /// The output frame.
    pub frame: OutputFrame,
    /// Orientation interpolation.
    pub orientation: OrientationInterp,
    /// Point source id written for every point (file index).
    pub point_source_id: u16,
}

/// The georeferencing chain on one trajectory: `convert`'s stage.
pub struct GeorefStage {
    /// The trajectory (shared with the tasks in flight).
    pub track: Arc<PoseTrack>,
    /// The chain.
    pub chain: GeorefChain,
}

impl<B: SensorPoints> PointStage<B> for GeorefStage {
    fn process(
        &self,
        batch: &B,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut PoseDrops,
    ) {
        self.chain.process(&self.track, batch, packer, out, drops);
    }
}

impl GeorefChain {
    /// Packs the points of `batch` that have a pose on `track` into `out`
    /// in the output frame (metres), counting the others in `drops`.
    pub fn process<B: SensorPoints>(
        &self,
        track: &PoseTrack,
        batch: &B,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut PoseDrops,
    ) {
        let cursor = track.cursor();
        match self.orientation {
            OrientationInterp::Slerp => {
                let mut poses = SlerpSpans {
                    cursor,
                    span: None,
                    chain: self,
                };
                self.pack(batch, &mut poses, packer, out, drops);
            }
            OrientationInterp::LinearBlendOfRotatedPoints => {
                let mut poses = BlendedPoses {
                    cursor,
                    chain: self,
                };
                self.pack(batch, &mut poses, packer, out, drops);
            }
        }
    }

    /// Packs the points of `batch` at their ENU positions `world(t, p)`
    /// (`p` in the sensor frame, metres) in the output frame.
    #[inline(always)]
    fn pack<B: SensorPoints>(
        &self,
        batch: &B,
        world: &mut impl SensorToWorld,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut PoseDrops,
    ) {
        match &self.frame {
            // The common case, with the frame's match out of the loop.
            OutputFrame::Enu(_) => {
                self.pack_in(batch, world, |e| Some([e.x, e.y, e.z]), packer, out, drops)
            }
            frame => self.pack_in(batch, world, |e| frame.from_enu(e).ok(), packer, out, drops),
        }
    }

    #[inline(always)]
    fn pack_in<B: SensorPoints>(
        &self,
        batch: &B,
        world: &mut impl SensorToWorld,
        output: impl Fn(&Vector3<f64>) -> Option<[f64; 3]>,
        packer: &RecordPacker,
        out: &mut PackedSlab,
        drops: &mut PoseDrops,
    ) {
        let place = |t: f64, p: [f64; 3]| {
            let enu = match world.world(t, &Vector3::from(p)) {
                Ok(p) => p,
                Err(NoPose::OutsideTrack) => {
                    drops.outside_trajectory += 1;
                    return None;
                }
                Err(NoPose::Gap) => {
                    drops.gap += 1;
                    return None;
                }
                Err(NoPose::NoFix) => {
                    drops.no_fix += 1;
                    return None;
                }
            };
            let xyz = output(&enu);
            if xyz.is_none() {
                drops.outside_trajectory += 1;
            }
            xyz
        };
        batch.pack_placed(PointFrame::World, packer, out, self.point_source_id, place);
    }
}

/// Where a point of the LiDAR frame is in ENU at its firing time.
trait SensorToWorld {
    /// ENU metres of `p` (LiDAR frame, metres) at GPS time `t` (seconds).
    fn world(&mut self, t: f64, p: &Vector3<f64>) -> std::result::Result<Vector3<f64>, NoPose>;
}

/// SLERP poses as short spans linear in time, exact at both ends and
/// within micrometres in between (PoseCursor::linear_span): two exact poses
/// per [`POSE_SPAN_S`] instead of one per point.
struct SlerpSpans<'a> {
    cursor: PoseCursor<'a>,
    span: Option<MountedPoseSpan>,
    chain: &'a GeorefChain,
}

impl SlerpSpans<'_> {
    /// The span from `t` on, with the mounting folded in.
    #[inline(never)]
    fn next_span(&mut self, t: f64) -> std::result::Result<&MountedPoseSpan, NoPose> {
        let s = self.cursor.linear_span(t, POSE_SPAN_S)?;
        let mounted = s.mounted(self.chain.mount.matrix(), &self.chain.lever_arm_m);
        Ok(self.span.insert(mounted))
    }
}

impl SensorToWorld for SlerpSpans<'_> {
    #[inline(always)]
    fn world(&mut self, t: f64, p: &Vector3<f64>) -> std::result::Result<Vector3<f64>, NoPose> {
        match &self.span {
            Some(s) if s.contains(t) => Ok(s.sensor_to_world(t, p)),
            _ => self.next_span(t).map(|s| s.sensor_to_world(t, p)),
        }
    }
}

/// The seed's linear blend of rotated points, for comparison.
struct BlendedPoses<'a> {
    cursor: PoseCursor<'a>,
    chain: &'a GeorefChain,
}

impl SensorToWorld for BlendedPoses<'_> {
    #[inline(always)]
    fn world(&mut self, t: f64, p: &Vector3<f64>) -> std::result::Result<Vector3<f64>, NoPose> {
        let chain = self.chain;
        self.cursor
            .interpolate(t, chain.orientation)
            .map(|pose| pose.vehicle_to_world(&(chain.mount * p + chain.lever_arm_m)))
    }
}

/// The decoder model a rig asks for (None for `auto`).
pub fn rig_model(model: LidarModel) -> Option<Model> {
    match model {
        LidarModel::Vlp16 => Some(Model::Vlp16),
        LidarModel::PuckLite => Some(Model::PuckLite),
        LidarModel::PuckHiRes => Some(Model::PuckHiRes),
        LidarModel::Hdl32e => Some(Model::Hdl32e),
        LidarModel::Vlp32c => Some(Model::Vlp32c),
        LidarModel::Auto | LidarModel::Lux4 => None,
    }
}

/// The ENU origin: the rig's `origin_llh` (or `base_llh`), else the first
/// geodetic fix.
pub fn enu_origin(rig: &Rig, navigation: &Navigation) -> Result<Geodetic> {
    if let Some(llh) = rig.enu_origin_llh() {
        return Ok(Geodetic::from_llh(llh));
    }
    navigation
        .positions
        .iter()
        .find_map(|p| match p.position {
            sensors::FixPosition::Geodetic {
                lat_deg,
                lon_deg,
                height_m,
            } => Some(Geodetic::new(lat_deg, lon_deg, height_m)),
            _ => None,
        })
        .ok_or_else(|| {
            Error::NoData("no ENU origin: set output.origin_llh or gnss.base_llh in the rig".into())
        })
}

/// The UTC hour (UNIX seconds) that puts the capture's sensor time span
/// (seconds past its first hour, `span`) inside the trajectory (GPS seconds).
pub fn hour_from_trajectory(span: (f64, f64), track: (f64, f64), leap_seconds: i32) -> f64 {
    let leap = f64::from(leap_seconds);
    let track_start_unix = sensors::time::unix_from_gps(track.0, leap_seconds);
    let base = (track_start_unix / 3600.0).floor() * 3600.0;
    let overlap = |hour: f64| {
        let a = hour + span.0 + leap - sensors::time::GPS_EPOCH_UNIX_S as f64;
        let b = hour + span.1 + leap - sensors::time::GPS_EPOCH_UNIX_S as f64;
        (b.min(track.1) - a.max(track.0)).max(0.0) - (a - track.0).abs() * 1e-9
    };
    [base - 3600.0, base, base + 3600.0]
        .into_iter()
        .max_by(|x, y| overlap(*x).total_cmp(&overlap(*y)))
        .unwrap_or(base)
}

/// Attitudes and positions on the GPS time scale, as the rig's clocks ask.
#[derive(Debug, Clone, Default)]
pub struct TimedNavigation {
    /// Attitude samples, GPS seconds (after `time.imu_offset_s`).
    pub attitudes: Vec<AttitudeSample>,
    /// Position fixes, GPS seconds.
    pub positions: Vec<PositionFix>,
    /// The streams synchronised to the host clock (`host` mode).
    pub clocks: Vec<StreamClock>,
}

/// Puts the navigation on GPS time: the devices' GPS time, their own clocks
/// synchronised to the host receive times (`host`), or the receive times
/// (`receive`); then the fixed IMU offset.
pub fn timed_navigation(rig: &Rig, navigation: &Navigation) -> Result<TimedNavigation> {
    let leap = rig.time.leap_seconds;
    let sync = SyncConfig::default();
    let mut clocks = Vec::new();
    let mut attitudes = navigation.attitudes.clone();
    let mut positions = navigation.positions.clone();
    match rig.time.imu {
        ClockSource::Gps => {}
        ClockSource::Host => {
            let clock = attitude_clock(&attitudes, sync)?;
            retime_attitudes(&mut attitudes, &clock, leap);
            clocks.push(clock);
        }
        ClockSource::Receive => {
            stamp_attitudes_on_receipt(&mut attitudes, leap);
        }
    }
    match rig.time.gnss {
        ClockSource::Gps => {}
        ClockSource::Host => {
            let clock = fix_clock(&positions, sync)?;
            retime_fixes(&mut positions, &clock, leap);
            clocks.push(clock);
        }
        ClockSource::Receive => {
            stamp_fixes_on_receipt(&mut positions, leap);
        }
    }
    if rig.time.imu_offset_s != 0.0 {
        for a in &mut attitudes {
            a.time.seconds += rig.time.imu_offset_s;
        }
    }
    Ok(TimedNavigation {
        attitudes,
        positions,
        clocks,
    })
}

/// The trajectory's configuration: the rig's, around `origin`, with the
/// position interpolation of `options`.
pub fn track_config(
    rig: &Rig,
    options: &VelodyneConvertOptions,
    origin: Geodetic,
) -> Result<TrackConfig> {
    let mut config = TrackConfig::from_rig(rig, origin)?;
    config.position_interp = options.position;
    Ok(config)
}

/// The packet clock of `time.lidar = "gps"` with the hour from $GPRMC (or
/// the trajectory): UNIX start of the first packet's hour `hour_unix`.
pub fn gps_packet_clock(
    rig: &Rig,
    source: HourSource,
    hour_unix: f64,
) -> (HourSource, f64, PacketClock) {
    let first_hour_s =
        sensors::time::gps_from_unix(hour_unix, rig.time.leap_seconds) + rig.time.lidar_offset_s;
    (source, hour_unix, PacketClock::Hour(first_hour_s))
}

/// The packet clock of `time.lidar = "receive"`: each packet at its receive
/// time; the hour reported is that of the first data packet's receipt
/// (`first_host_s`, UNIX seconds).
pub fn received_packet_clock(rig: &Rig, first_host_s: f64) -> (HourSource, f64, PacketClock) {
    let hour = (first_host_s / 3600.0).floor() * 3600.0;
    (
        HourSource::ReceiveTime,
        hour,
        PacketClock::Received {
            leap_seconds: rig.time.leap_seconds,
            offset_s: rig.time.lidar_offset_s,
        },
    )
}

/// The packet clock `convert` uses for `time.lidar` = `gps` (hour from the
/// scan's $GPRMC, else the one that puts the packets inside the trajectory
/// span `track_span`, GPS seconds) or `receive` (`first_host_s` gives the
/// first data packet's receipt, UNIX seconds). `host` mode is not handled
/// here (it needs the whole capture).
pub fn lidar_packet_clock(
    rig: &Rig,
    scan: &CaptureScan,
    track_span: (f64, f64),
    first_host_s: impl FnOnce() -> Result<f64>,
) -> Result<(HourSource, f64, PacketClock)> {
    Ok(match rig.time.lidar {
        ClockSource::Receive => received_packet_clock(rig, first_host_s()?),
        ClockSource::Host => {
            return Err(Error::NoData(
                "time.lidar = \"host\" needs the clock sync over the whole capture".into(),
            ));
        }
        ClockSource::Gps => match scan.hour {
            Some(h) => gps_packet_clock(rig, HourSource::Gprmc, h.first_packet_hour_unix),
            None => {
                let span = scan
                    .sensor_span_s
                    .ok_or_else(|| Error::NoData("no data packets".into()))?;
                gps_packet_clock(
                    rig,
                    HourSource::Trajectory,
                    hour_from_trajectory(span, track_span, rig.time.leap_seconds),
                )
            }
        },
    })
}

/// What georeferences a model's packets for a rig around an ENU origin:
/// the decoder, the per-point chain and the cloud's layout.
#[derive(Debug, Clone)]
pub struct LidarSetup {
    /// The decoder (rig ranges, `options`' calibration and firing models).
    pub decoder: Decoder,
    /// The per-point chain (boresight, lever arm, output frame).
    pub chain: GeorefChain,
    /// The cloud's layout (offset near the origin, CRS, extra bytes).
    pub cloud_options: CloudOptions,
}

impl LidarSetup {
    /// The setup `convert` uses.
    pub fn new(
        rig: &Rig,
        options: &VelodyneConvertOptions,
        model: Model,
        origin: Geodetic,
    ) -> Result<LidarSetup> {
        let decoder_config = DecoderConfig {
            min_range_m: rig.lidar.min_range_m,
            max_range_m: rig.lidar.max_range_m,
            firing_azimuth: options.firing_azimuth,
            firing_time: options.firing_time,
            ..DecoderConfig::default()
        };
        let decoder = match &options.calibration {
            Some(c) => Decoder::with_calibration(model, c.clone(), decoder_config)?,
            None => Decoder::new(model, decoder_config),
        };
        let frame = OutputFrame::new(rig.output.crs, LocalTangentPlane::new(origin))?;
        let cloud_options = CloudOptions {
            offset: frame.las_offset()?,
            time: LasTime::AdjustedStandardGps,
            wkt: Some(frame.wkt()),
            extra: velodyne::extra_dimensions(PointFrame::World),
            system_identifier: model.name().to_owned(),
            ..CloudOptions::default()
        };
        Ok(LidarSetup {
            decoder,
            chain: GeorefChain {
                mount: rig.lidar.mount_rotation(),
                lever_arm_m: Vector3::from(rig.lidar.lever_arm_m),
                frame,
                orientation: options.orientation,
                point_source_id: 0,
            },
            cloud_options,
        })
    }
}

/// Runs a `convert` job: georeferences its LiDAR input with the navigation
/// streams into its output, and writes the trajectory CSV when asked.
pub fn convert(job: ConvertJob<'_>) -> Result<ConvertSummary> {
    match &job.lidar {
        LidarInput::Velodyne {
            bytes,
            scan,
            options,
        } => convert_velodyne(bytes, scan, options, &job),
        LidarInput::Ibeo {
            bytes,
            container,
            options,
        } => crate::ibeo_convert::convert_ibeo(bytes, *container, options, &job),
    }
}

/// `convert` of Velodyne packets (`lidar`, a whole capture).
fn convert_velodyne(
    lidar: &[u8],
    scan: &CaptureScan,
    options: &VelodyneConvertOptions,
    job: &ConvertJob<'_>,
) -> Result<ConvertSummary> {
    let (navigation, rig, output) = (job.navigation(), job.rig(), job.output());
    let (trajectory_out, progress) = (job.trajectory_path(), job.progress_fn());
    let leap = rig.time.leap_seconds;
    let TimedNavigation {
        attitudes,
        positions,
        mut clocks,
    } = timed_navigation(rig, navigation)?;
    let origin = enu_origin(rig, navigation)?;
    let config = track_config(rig, options, origin)?;
    let track = Arc::new(PoseTrack::new(&config, &attitudes, &positions)?);
    // The retimed copy is not needed past the track (an hour at 100 Hz is
    // ~40 MB of samples): freed before the points stream.
    drop((attitudes, positions));

    let model = options
        .model
        .or_else(|| rig_model(rig.lidar.model))
        .or(scan.model.as_ref().map(|e| e.model))
        .ok_or_else(|| Error::NoData("no Velodyne data packets in the LiDAR input".into()))?;
    let setup = LidarSetup::new(rig, options, model, origin)?;

    let (hour_source, hour_start_unix, packet_clock) = if rig.time.lidar == ClockSource::Host {
        let clock = lidar_clock(lidar, options.input, model, SyncConfig::default())?;
        let mapped = MappedPacketClock::new(clock.clone(), leap, rig.time.lidar_offset_s);
        let first_host = clock
            .report
            .segments
            .first()
            .map(|s| s.mapping.to_host(s.sensor_start_s))
            .unwrap_or(0.0);
        clocks.insert(0, clock);
        let hour = (first_host / 3600.0).floor() * 3600.0;
        (HourSource::HostClock, hour, PacketClock::Mapped(mapped))
    } else {
        lidar_packet_clock(rig, scan, (track.start_s(), track.end_s()), || {
            first_host_time_s(lidar, options.input)
        })?
    };

    let frame = setup.chain.frame.clone();
    let stage = GeorefStage {
        track: Arc::clone(&track),
        chain: setup.chain,
    };
    let result = velodyne::run(
        lidar,
        options.input,
        &setup.decoder,
        packet_clock,
        stage,
        setup.cloud_options,
        output,
        progress,
    )?;

    let trajectory_rows = match trajectory_out {
        Some(path) => Some(write_trajectory_csv(&track, &frame, path)?),
        None => None,
    };
    Ok(ConvertSummary {
        sensor: SensorCounts::Velodyne(VelodyneConvertCounts {
            model,
            counts: result.counts,
            bad_packets: result.bad_packets,
            hour_source,
            hour_start_unix,
            container_error: result.container_error,
        }),
        no_pose: result.stage_drops,
        leap_seconds: leap,
        time_span_s: result.time_span_s,
        trajectory_span_s: (track.start_s(), track.end_s()),
        track: *track.stats(),
        origin,
        crs: frame.name(),
        cloud: result.cloud,
        trajectory_rows,
        clocks,
    })
}

/// Writes the trajectory CSV (time, lat, lon, h, E, N, U, roll, pitch, yaw,
/// fix): GPS seconds, WGS84 degrees and ellipsoidal metres of the VRP, its
/// ENU metres, NED/FRD 3-2-1 Euler angles in degrees (yaw clockwise from
/// north), and the fix quality. Written to a temporary file and renamed.
pub fn write_trajectory_csv(track: &PoseTrack, frame: &OutputFrame, path: &Path) -> Result<usize> {
    use std::fmt::Write as _;
    let plane = match frame {
        OutputFrame::Enu(p) | OutputFrame::Utm(p, _) | OutputFrame::Ecef(p) => p,
    };
    let samples = track.samples();
    let mut text = String::with_capacity(samples.len() * 160);
    text.push_str(
        "time_gps_s,lat_deg,lon_deg,height_m,east_m,north_m,up_m,roll_deg,pitch_deg,yaw_deg,fix\n",
    );
    for s in &samples {
        let p = s.pose.position_enu_m;
        let g = plane.enu_to_geodetic(&p);
        let a = s.pose.attitude_angles();
        let _ = writeln!(
            text,
            "{:.6},{:.9},{:.9},{:.4},{:.4},{:.4},{:.4},{:.5},{:.5},{:.5},{}",
            s.time_s,
            g.lat_deg,
            g.lon_deg,
            g.height_m,
            p.x,
            p.y,
            p.z,
            a.roll_deg,
            a.pitch_deg,
            a.heading_deg,
            s.fix_quality.name()
        );
    }
    let temp = trajectory_partial_path(path);
    std::fs::write(&temp, text).map_err(|source| {
        let _ = std::fs::remove_file(&temp);
        Error::Io {
            path: temp.clone(),
            source,
        }
    })?;
    std::fs::rename(&temp, path).map_err(|source| Error::Io {
        path: path.to_owned(),
        source,
    })?;
    Ok(samples.len())
}

/// Where the trajectory CSV for `path` is written before it is renamed into
/// place (`T.csv.partial`).
pub fn trajectory_partial_path(path: &Path) -> std::path::PathBuf {
    path.with_extension("csv.partial")
}
