//! The simulation: sensors observing the world from the moving vehicle,
//! encoded with the project's own encoders, plus the ground truth.

use std::io::Write;
use std::net::{Ipv4Addr, SocketAddrV4};
use std::path::{Path, PathBuf};

use georef::geodesy::{Geodetic, LocalTangentPlane};
use georef::rig::mount_rotation;
use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use sensors::mip::{DESC_SET_SENSOR, MipData, MipPacketBuilder};
use sensors::nmea::{Date, Rmc, encode_rmc};
use sensors::records::ned_frd_euler_from_attitude;
use sensors::sbet::SbetRecord;
use sensors::sbp::{MsgBaselineNed, MsgGpsTime, MsgPosLlh, MsgVelNed, SbpNavMessage};
use sensors::time::{GPS_EPOCH_UNIX_S, SECONDS_PER_WEEK, civil_from_days};
use serde::{Deserialize, Serialize};
use velodyne::encode::{Echo, FiringGeometry, Rotor, encode_rotation, position_packet};
use velodyne::{Calibration, Model, ReturnMode};

use crate::clock::{SensorClock, Transport};
use crate::error::{Error, Result};
use crate::motion::{Pose, Trajectory};
use crate::rng::SplitMix64;
use crate::scene::{ClocksConfig, DropoutFix, ReturnModeConfig, Scene};
use crate::world::{Ray, SurfaceSummary, World};

mod lux;
pub use lux::{LUX_FOUR_LAYER_TICKS, LUX_TICKS_PER_ROTATION, LuxLogs, LuxScan, lux_elevation_rad};

/// UDP port of Velodyne data packets.
pub const DATA_PORT: u16 = 2368;
/// UDP port of Velodyne position packets.
pub const POSITION_PORT: u16 = 8308;
/// Address the simulated sensor sends from (the VLP-16's factory address).
pub const SENSOR_ADDR: Ipv4Addr = Ipv4Addr::new(192, 168, 1, 201);
/// Rate of the true trajectory in `truth.sbet`, Hz.
pub const SBET_RATE_HZ: f64 = 200.0;
/// Bytes per record of `truth_points.bin`.
pub const TRUTH_POINT_RECORD_LEN: usize = 39;
/// Layout of `truth_points.bin`, as written to `truth.toml`.
pub const TRUTH_POINT_LAYOUT: &str = "little-endian records of 39 bytes: f64 time (GPS seconds), \
     f64 x, f64 y, f64 z (ENU metres at origin.llh, where the sensor puts the return), \
     u16 laser (calibration order), u32 surface id (index in [[surfaces]]; for a ghost the \
     surface the reflected beam hit), u8 flags (bit 0: ghost, the beam was reflected by a \
     mirror surface and the point lies behind it)";

// Stream ids of the random generators.
const STREAM_LIDAR: u64 = 1;
const STREAM_IMU: u64 = 2;
const STREAM_GNSS: u64 = 3;
const STREAM_LIDAR_LINK: u64 = 4;
const STREAM_IMU_LINK: u64 = 5;
const STREAM_GNSS_LINK: u64 = 6;
const STREAM_LIDAR_POSITION_LINK: u64 = 7;
const STREAM_LIDAR_MIRROR: u64 = 8;

/// The true world point of one firing that returned.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TruthPoint {
    /// True firing time, GPS seconds.
    pub time_gps_s: f64,
    /// Where the beam hit, ENU metres.
    pub position: Vector3<f64>,
    /// Laser id (calibration order, 0–15).
    pub laser: u16,
    /// Surface hit (index in [`World::surfaces`]); for a ghost, the surface
    /// the reflected beam hit.
    pub surface: u32,
    /// A ghost: the beam was reflected specularly by a mirror surface, and
    /// `position` (where the sensor puts the return, along the original
    /// beam at the whole path length) lies behind that surface.
    pub ghost: bool,
}

impl TruthPoint {
    /// The 39-byte record of `truth_points.bin` ([`TRUTH_POINT_LAYOUT`]).
    pub fn to_bytes(&self) -> [u8; TRUTH_POINT_RECORD_LEN] {
        let mut b = [0u8; TRUTH_POINT_RECORD_LEN];
        b[0..8].copy_from_slice(&self.time_gps_s.to_le_bytes());
        b[8..16].copy_from_slice(&self.position.x.to_le_bytes());
        b[16..24].copy_from_slice(&self.position.y.to_le_bytes());
        b[24..32].copy_from_slice(&self.position.z.to_le_bytes());
        b[32..34].copy_from_slice(&self.laser.to_le_bytes());
        b[34..38].copy_from_slice(&self.surface.to_le_bytes());
        b[38] = u8::from(self.ghost);
        b
    }

    /// Decodes one record.
    pub fn from_bytes(b: &[u8; TRUTH_POINT_RECORD_LEN]) -> Self {
        let f = |i: usize| {
            let mut a = [0u8; 8];
            a.copy_from_slice(&b[i..i + 8]);
            f64::from_le_bytes(a)
        };
        TruthPoint {
            time_gps_s: f(0),
            position: Vector3::new(f(8), f(16), f(24)),
            laser: u16::from_le_bytes([b[32], b[33]]),
            surface: u32::from_le_bytes([b[34], b[35], b[36], b[37]]),
            ghost: b[38] & 1 != 0,
        }
    }

    /// Reads every whole record of a `truth_points.bin` (a partial tail is ignored).
    pub fn read_all(bytes: &[u8]) -> Vec<TruthPoint> {
        bytes
            .chunks_exact(TRUTH_POINT_RECORD_LEN)
            .map(|c| {
                let mut a = [0u8; TRUTH_POINT_RECORD_LEN];
                a.copy_from_slice(c);
                TruthPoint::from_bytes(&a)
            })
            .collect()
    }
}

/// One message as a sensor sent it and the host received it.
#[derive(Debug, Clone, PartialEq)]
pub struct TimedMessage {
    /// Host receive time, ns since the UNIX epoch (host clock, UTC).
    pub host_receive_ns: i64,
    /// True GPS time the message describes (packet stamp, sample, epoch), seconds.
    pub true_time_gps_s: f64,
    /// The bytes: a UDP payload, a MIP packet or an SBP frame.
    pub bytes: Vec<u8>,
}

/// What the LiDAR produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LidarLogs {
    /// 1206-byte data packets, in order.
    pub data: Vec<TimedMessage>,
    /// 512-byte position packets with $GPRMC, in order.
    pub position: Vec<TimedMessage>,
    /// The true point of every firing that returned (empty when the
    /// simulation keeps no truth points).
    pub truth: Vec<TruthPoint>,
    /// Firings simulated (returned or not).
    pub firings: u64,
    /// Firings that returned (= `truth.len()` when truth points are kept).
    pub returns: u64,
}

/// What the GNSS receiver produced.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct GnssLogs {
    /// SBP frames, in order (GPS_TIME, BASELINE_NED, POS_LLH, VEL_NED per epoch).
    pub frames: Vec<TimedMessage>,
    /// Epochs (GPS_TIME messages).
    pub epochs: u64,
    /// Epochs with a position.
    pub epochs_with_fix: u64,
}

/// Every stream and the truth, in memory.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct SimulatedLogs {
    /// LiDAR packets and truth points.
    pub lidar: LidarLogs,
    /// MIP packets.
    pub imu: Vec<TimedMessage>,
    /// SBP frames.
    pub gnss: GnssLogs,
    /// The true VRP trajectory at [`SBET_RATE_HZ`].
    pub sbet: Vec<SbetRecord>,
    /// Ibeo LUX scans and truth points (empty without `[lux]`).
    pub lux: LuxLogs,
}

/// One file written by [`Simulation::run`].
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct OutputFile {
    /// File name inside the output directory.
    pub name: String,
    /// Size, bytes.
    pub bytes: u64,
}

/// What [`Simulation::run`] wrote.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulationSummary {
    /// Seed used.
    pub seed: u64,
    /// Simulated time, seconds.
    pub duration_s: f64,
    /// GPS week of the start.
    pub gps_week: u32,
    /// GPS time of week of the start, seconds.
    pub start_tow_s: f64,
    /// GPS time of the start, seconds since the GPS epoch.
    pub start_gps_s: f64,
    /// Velodyne data packets.
    pub lidar_data_packets: u64,
    /// Velodyne position packets.
    pub lidar_position_packets: u64,
    /// Laser firings simulated.
    pub lidar_firings: u64,
    /// Firings that returned (= records of truth_points.bin).
    pub lidar_returns: u64,
    /// MIP packets.
    pub imu_packets: u64,
    /// GNSS epochs.
    pub gnss_epochs: u64,
    /// GNSS epochs with a position.
    pub gnss_epochs_with_fix: u64,
    /// SBP frames.
    pub gnss_frames: u64,
    /// Records of truth.sbet.
    pub sbet_records: u64,
    /// Whether session.mcap was written.
    pub session_mcap: bool,
    /// Ibeo LUX scans (0 without `[lux]`).
    #[serde(default)]
    pub lux_scans: u64,
    /// LUX layer firings simulated.
    #[serde(default)]
    pub lux_firings: u64,
    /// LUX firings that returned (= records of truth_points_lux.bin).
    #[serde(default)]
    pub lux_returns: u64,
    /// Files written, in order.
    pub files: Vec<OutputFile>,
}

/// `truth.toml`: the true rig, clocks, biases, seed and file layouts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthFile {
    /// Seed used.
    pub seed: u64,
    /// Simulated time, seconds.
    pub duration_s: f64,
    /// GPS week of the start; also the week of `truth.sbet`'s times of week.
    pub gps_week: u32,
    /// GPS time of week of the start, seconds.
    pub start_tow_s: f64,
    /// GPS time of the start, seconds since the GPS epoch.
    pub start_gps_s: f64,
    /// GPS − UTC used, seconds.
    pub leap_seconds: i32,
    /// Start of the UTC hour the LiDAR counters count from, UNIX seconds.
    pub utc_hour_start_unix_s: f64,
    /// ENU origin `[lat_deg, lon_deg, h_m]` of every world coordinate.
    pub origin_llh: [f64; 3],
    /// IMU heading bias (added to every reported heading), degrees.
    pub imu_heading_bias_deg: f64,
    /// IMU roll/pitch noise σ, degrees.
    pub imu_roll_pitch_noise_deg: f64,
    /// IMU heading noise σ, degrees.
    pub imu_heading_noise_deg: f64,
    /// LiDAR range noise σ, metres.
    pub lidar_range_noise_m: f64,
    /// LiDAR beam angle noise σ, degrees.
    pub lidar_angle_noise_deg: f64,
    /// GNSS horizontal noise σ, metres.
    pub gnss_horizontal_noise_m: f64,
    /// GNSS vertical noise σ, metres.
    pub gnss_vertical_noise_m: f64,
    /// `truth.sbet`: the VRP's true trajectory (the vehicle body, not the IMU).
    pub sbet: SbetInfo,
    /// `truth_points.bin`.
    pub truth_points: TruthPointsInfo,
    /// `truth_points_lux.bin`, with a `[lux]`.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lux_truth_points: Option<TruthPointsInfo>,
    /// Clock offsets, skews and transport latencies.
    pub clocks: ClocksConfig,
    /// The true rig.
    pub rig: georef::rig::Rig,
    /// Surfaces by id.
    pub surfaces: Vec<SurfaceSummary>,
}

/// `[sbet]` of `truth.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SbetInfo {
    /// File name.
    pub file: String,
    /// GPS week of the records' times of week.
    pub gps_week: u32,
    /// Record rate, Hz.
    pub rate_hz: f64,
    /// What the accelerations mean.
    pub accelerations: String,
}

/// `[truth_points]` of `truth.toml`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TruthPointsInfo {
    /// File name.
    pub file: String,
    /// Bytes per record.
    pub record_bytes: u64,
    /// Field layout.
    pub layout: String,
    /// Records.
    pub count: u64,
}

/// A scene ready to simulate.
///
/// ```
/// let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"),
///     "/../../tests/fixtures/scenes/short_straight.toml")).unwrap();
/// let mut scene = simulate::Scene::from_toml_str(&text).unwrap();
/// scene.duration_s = 0.1;
/// let sim = simulate::Simulation::new(scene).unwrap();
/// let logs = sim.generate().unwrap();
/// assert_eq!(logs.lidar.data.len(), 75); // 0.1 s / 1.327104 ms
/// assert_eq!(logs.imu.len(), 10);        // 100 Hz
/// ```
#[derive(Debug, Clone)]
pub struct Simulation {
    scene: Scene,
    world: World,
    trajectory: Trajectory,
    calibration: Calibration,
    lidar_rotation: Rotation3<f64>,
    lidar_lever: Vector3<f64>,
    imu_rotation: UnitQuaternion<f64>,
    antenna_lever: Vector3<f64>,
    origin: LocalTangentPlane,
    base: LocalTangentPlane,
    start_gps_s: f64,
    /// Start − the UTC hour's start, seconds (exact).
    since_hour_s: f64,
    hour_start_unix_s: f64,
    unix_start_ns: i64,
    /// Whether the true point of every LiDAR return is kept and written.
    keep_truth_points: bool,
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn io_error(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn encode_error(what: &'static str) -> impl FnOnce(sensors::Error) -> Error {
    move |source| Error::Encode { what, source }
}

/// Wraps an angle to [−π, π).
fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

impl Simulation {
    /// The same simulation without the true point of every LiDAR return:
    /// `truth_points.bin` is written empty (and `truth.toml` counts 0
    /// points), the logs and every other file are the same. For long drives
    /// made to measure speed and memory, where the truth points would take
    /// about 5 GB of memory and 4 GB of disk per 10 minutes.
    ///
    /// ```
    /// let mut scene = simulate::Scene::from_toml_str(include_str!(
    ///     "../../../tests/fixtures/scenes/rover_figure8.toml"
    /// )).unwrap();
    /// scene.duration_s = 0.5;
    /// let logs = simulate::Simulation::new(scene).unwrap().without_truth_points().simulate_lidar();
    /// assert!(logs.truth.is_empty() && logs.returns > 0);
    /// ```
    pub fn without_truth_points(mut self) -> Simulation {
        self.keep_truth_points = false;
        self
    }

    /// Prepares a (validated) scene.
    pub fn new(scene: Scene) -> Result<Simulation> {
        scene.validate()?;
        let world = scene.world()?;
        let trajectory = scene.trajectory()?;
        let rig = &scene.rig;
        let leap = scene.time.leap_seconds;
        let week_start_gps = f64::from(scene.time.gps_week) * SECONDS_PER_WEEK;
        let start_gps_s = week_start_gps + scene.time.start_tow_s;
        // UNIX seconds of the start, split into whole seconds and a fraction.
        let tow_whole = scene.time.start_tow_s.floor();
        let tow_frac = scene.time.start_tow_s - tow_whole;
        let unix_whole =
            week_start_gps as i64 + tow_whole as i64 + GPS_EPOCH_UNIX_S - i64::from(leap);
        let hour_start_unix = unix_whole.div_euclid(3600) * 3600;
        let since_hour_s = (unix_whole - hour_start_unix) as f64 + tow_frac;
        let unix_start_ns = unix_whole * 1_000_000_000 + (tow_frac * 1e9).round() as i64;
        let origin = LocalTangentPlane::new(Geodetic::from_llh(scene.origin.llh));
        let base = LocalTangentPlane::new(Geodetic::from_llh(
            rig.gnss.base_llh.unwrap_or(scene.origin.llh),
        ));
        Ok(Simulation {
            world,
            trajectory,
            calibration: Calibration::builtin(Model::Vlp16),
            lidar_rotation: mount_rotation(rig.lidar.mount_rpy_deg),
            lidar_lever: v3(rig.lidar.lever_arm_m),
            imu_rotation: UnitQuaternion::from_rotation_matrix(&mount_rotation(
                rig.imu.mount_rpy_deg,
            )),
            antenna_lever: v3(rig.gnss.antenna_lever_arm_m),
            origin,
            base,
            start_gps_s,
            since_hour_s,
            keep_truth_points: true,
            hour_start_unix_s: hour_start_unix as f64,
            unix_start_ns,
            scene,
        })
    }

    /// The scene simulated.
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The world's surfaces.
    pub fn world(&self) -> &World {
        &self.world
    }

    /// The vehicle's true motion (time: seconds since the start).
    pub fn trajectory(&self) -> &Trajectory {
        &self.trajectory
    }

    /// The LiDAR calibration used (the VLP-16's built-in one).
    pub fn lidar_calibration(&self) -> &Calibration {
        &self.calibration
    }

    /// GPS time of the start, seconds since the GPS epoch.
    pub fn start_gps_s(&self) -> f64 {
        self.start_gps_s
    }

    /// Start of the UTC hour the LiDAR's µs counters count from, in GPS
    /// seconds: the `time_base_s` that makes decoded firing times GPS times.
    pub fn utc_hour_start_gps_s(&self) -> f64 {
        self.start_gps_s - self.since_hour_s
    }

    /// The true VRP pose `tau` seconds after the start.
    pub fn true_pose(&self, tau: f64) -> Pose {
        self.trajectory.pose(tau)
    }

    /// The true VRP pose at a GPS time (seconds).
    pub fn true_pose_at_gps(&self, gps_s: f64) -> Pose {
        self.trajectory.pose(gps_s - self.start_gps_s)
    }

    /// The true orientation of the IMU body (its FLU axes) in ENU at `tau`.
    pub fn true_imu_orientation(&self, tau: f64) -> UnitQuaternion<f64> {
        self.true_pose(tau).orientation * self.imu_rotation
    }

    /// The true antenna phase centre (ENU metres) at `tau`.
    pub fn true_antenna_position(&self, tau: f64) -> Vector3<f64> {
        self.true_pose(tau).to_world(&self.antenna_lever)
    }

    /// The true LiDAR optical centre and orientation (LiDAR frame → ENU) at `tau`.
    pub fn true_lidar_pose(&self, tau: f64) -> (Vector3<f64>, UnitQuaternion<f64>) {
        let pose = self.true_pose(tau);
        let q = pose.orientation * UnitQuaternion::from_rotation_matrix(&self.lidar_rotation);
        (pose.to_world(&self.lidar_lever), q)
    }

    fn transport(&self, which: u64, clock: &crate::scene::SensorClockConfig) -> Transport {
        Transport::new(
            clock,
            self.scene.clocks.host,
            self.unix_start_ns,
            SplitMix64::for_stream(self.scene.seed, which),
        )
    }

    /// Simulates the VLP-16: data packets against the world, position packets
    /// once per `position_packet_interval_s`, and the true point of every return.
    pub fn simulate_lidar(&self) -> LidarLogs {
        let cfg = &self.scene.lidar;
        if !cfg.enabled {
            return LidarLogs::default();
        }
        let clock = SensorClock::from_config(&self.scene.clocks.lidar);
        let mode = match cfg.return_mode {
            ReturnModeConfig::Strongest => ReturnMode::Strongest,
            ReturnModeConfig::Last => ReturnMode::Last,
            ReturnModeConfig::Dual => ReturnMode::Dual,
        };
        let timing = Model::Vlp16.timing();
        let period_us = timing.packet_period_us(mode.is_dual());
        let duration_us = self.scene.duration_s * 1e6;
        let packets = (duration_us / period_us).floor() as usize;
        // Clock reading at the start, µs past the UTC hour.
        let start_us = (self.since_hour_s + clock.reading(0.0)) * 1e6;
        let rotor = Rotor {
            azimuth_at_zero_deg: cfg.azimuth_at_hour_deg,
            rpm: cfg.rpm,
        };
        let lidar_q = UnitQuaternion::from_rotation_matrix(&self.lidar_rotation);
        let mut rng = SplitMix64::for_stream(self.scene.seed, STREAM_LIDAR);
        let mut mirror_rng = SplitMix64::for_stream(self.scene.seed, STREAM_LIDAR_MIRROR);
        let keep_truth = self.keep_truth_points;
        let mut truth = Vec::with_capacity(if keep_truth { packets * 384 } else { 0 });
        let mut firings = 0u64;
        let mut returns = 0u64;
        let angle_sigma = cfg.angle_noise_deg.to_radians();
        let since_hour = self.since_hour_s;
        let scene_fn = |g: &FiringGeometry| -> [Option<Echo>; 2] {
            firings += 1;
            let tau = clock.true_time(g.time_us * 1e-6 - since_hour);
            let pose = self.trajectory.pose(tau);
            let origin_v = self.lidar_rotation * v3(g.origin) + self.lidar_lever;
            let origin = pose.to_world(&origin_v);
            let mut direction = pose.orientation * (lidar_q * v3(g.direction));
            if angle_sigma > 0.0 {
                let (a, b) = (rng.gaussian(angle_sigma), rng.gaussian(angle_sigma));
                let (u, w) = crate::world::plane_axes(&direction);
                direction = (direction + u * a + w * b).normalize();
            }
            let ray = Ray { origin, direction };
            let Some(mut hit) = self.world.cast(&ray, cfg.max_range_m) else {
                return [None, None];
            };
            if hit.distance_m < cfg.min_range_m {
                return [None, None];
            }
            // A polished surface sends some beams on specularly: the return
            // comes from the next surface, at the whole path length.
            let mut ghost = false;
            let surface = &self.world.surfaces[hit.surface as usize];
            if surface.mirror_fraction > 0.0 && mirror_rng.uniform() < surface.mirror_fraction {
                let at = ray.at(hit.distance_m);
                if let Some(n) = surface.shape.normal_at(&at) {
                    let reflected = Ray {
                        origin: at,
                        direction: direction - n * (2.0 * direction.dot(&n)),
                    };
                    match self.world.cast_except(
                        &reflected,
                        cfg.max_range_m - hit.distance_m,
                        hit.surface,
                    ) {
                        Some(h) => {
                            hit.distance_m += h.distance_m;
                            hit.surface = h.surface;
                            hit.reflectivity = h.reflectivity;
                            ghost = true;
                        }
                        None => return [None, None],
                    }
                }
            }
            let range = hit.distance_m + rng.gaussian(cfg.range_noise_m);
            returns += 1;
            if keep_truth {
                truth.push(TruthPoint {
                    time_gps_s: self.start_gps_s + tau,
                    position: ray.at(hit.distance_m),
                    laser: g.laser as u16,
                    surface: hit.surface,
                    ghost,
                });
            }
            [
                Some(Echo {
                    range_m: range,
                    reflectivity: hit.reflectivity,
                }),
                None,
            ]
        };
        let raw = encode_rotation(
            Model::Vlp16,
            &self.calibration,
            mode,
            rotor,
            start_us,
            packets,
            scene_fn,
        );
        // A data packet leaves after its last firing: one packet period after its stamp.
        let mut link = self.transport(STREAM_LIDAR_LINK, &self.scene.clocks.lidar);
        let mut data = Vec::with_capacity(raw.len());
        for (p, bytes) in raw.into_iter().enumerate() {
            let stamp_us = (start_us + p as f64 * period_us).floor();
            let tau_stamp = clock.true_time(stamp_us * 1e-6 - since_hour);
            let tau_emit = clock.true_time((stamp_us + period_us) * 1e-6 - since_hour);
            data.push(TimedMessage {
                host_receive_ns: link.receive_ns(tau_emit),
                true_time_gps_s: self.start_gps_s + tau_stamp,
                bytes: bytes.to_vec(),
            });
        }
        // Position packets at whole UTC seconds of the LiDAR clock, on their
        // own port: their receive times are drawn on a link of their own
        // (the data link's are already ordered to the end of the drive).
        let mut link = self.transport(STREAM_LIDAR_POSITION_LINK, &self.scene.clocks.lidar);
        let mut position = Vec::new();
        let interval = cfg.position_packet_interval_s;
        let start_reading = clock.reading(0.0); // seconds after the start
        let first = ((since_hour + start_reading) / interval).ceil(); // in intervals past the hour
        let mut k = 0.0;
        loop {
            let since_hour_reading = (first + k) * interval;
            k += 1.0;
            let reading = since_hour_reading - since_hour; // clock seconds after the start
            let tau = clock.true_time(reading);
            if tau >= self.scene.duration_s {
                break;
            }
            let counter_us = ((since_hour_reading * 1e6).round() as u64 % 3_600_000_000) as u32;
            let utc_unix = self.hour_start_unix_s + since_hour_reading;
            let antenna = self.true_antenna_position(tau);
            let geo = self.origin.enu_to_geodetic(&antenna);
            let v = self.true_pose(tau).velocity;
            let days = (utc_unix / 86_400.0).floor();
            let (year, month, day) = civil_from_days(days as i64);
            let rmc = Rmc {
                time_of_day_s: Some(utc_unix - days * 86_400.0),
                valid: true,
                lat_deg: Some(geo.lat_deg),
                lon_deg: Some(geo.lon_deg),
                speed_knots: Some(((v.x.hypot(v.y)) * 3600.0 / 1852.0 * 10.0).round() / 10.0),
                course_deg: Some(
                    ((v.x.atan2(v.y).to_degrees().rem_euclid(360.0)) * 10.0).round() / 10.0,
                ),
                date: Some(Date { year, month, day }),
                magnetic_variation_deg: None,
                mode: Some('D'),
            };
            let mut sentence = Vec::new();
            encode_rmc("GP", &rmc, &mut sentence);
            let bytes = position_packet(counter_us, 2, &sentence);
            position.push(TimedMessage {
                host_receive_ns: link.receive_ns(tau),
                true_time_gps_s: self.start_gps_s + tau,
                bytes: bytes.to_vec(),
            });
        }
        LidarLogs {
            data,
            position,
            truth,
            firings,
            returns,
        }
    }

    /// Simulates the IMU: one MIP packet per sample with the sensor-set Euler
    /// angles (0x80/0x0C, FRD in NED of the IMU body) and the GPS correlation
    /// timestamp (0x80/0x12) of the IMU clock.
    pub fn simulate_imu(&self) -> Result<Vec<TimedMessage>> {
        let cfg = &self.scene.imu;
        if !cfg.enabled {
            return Ok(Vec::new());
        }
        let clock = SensorClock::from_config(&self.scene.clocks.imu);
        let mut rng = SplitMix64::for_stream(self.scene.seed, STREAM_IMU);
        let mut link = self.transport(STREAM_IMU_LINK, &self.scene.clocks.imu);
        let rp_sigma = cfg.roll_pitch_noise_deg.to_radians();
        let h_sigma = cfg.heading_noise_deg.to_radians();
        let bias = cfg.heading_bias_deg.to_radians();
        let mut out = Vec::new();
        let start_reading = clock.reading(0.0);
        let first = (start_reading * cfg.rate_hz).ceil() as i64;
        for k in first.. {
            let reading = k as f64 / cfg.rate_hz;
            let tau = clock.true_time(reading);
            if tau >= self.scene.duration_s {
                break;
            }
            let q = self.true_imu_orientation(tau);
            let (roll, pitch, yaw) = ned_frd_euler_from_attitude(&q);
            let roll = roll + rng.gaussian(rp_sigma);
            let pitch = pitch + rng.gaussian(rp_sigma);
            let yaw = wrap_pi(yaw + bias + rng.gaussian(h_sigma));
            let mut week = self.scene.time.gps_week;
            let mut tow = self.scene.time.start_tow_s + reading;
            while tow >= SECONDS_PER_WEEK {
                tow -= SECONDS_PER_WEEK;
                week += 1;
            }
            let mut b = MipPacketBuilder::new(DESC_SET_SENSOR);
            b.push(&MipData::SensorEuler {
                roll: roll as f32,
                pitch: pitch as f32,
                yaw: yaw as f32,
            })
            .map_err(encode_error("MIP"))?;
            b.push(&MipData::SensorGpsTimestamp {
                tow_s: tow,
                week: week as u16,
                // PPS valid, time initialised, TOW valid, week valid (mip_sdk).
                flags: 0x01 | 0x04 | 0x08 | 0x10,
            })
            .map_err(encode_error("MIP"))?;
            out.push(TimedMessage {
                host_receive_ns: link.receive_ns(tau),
                true_time_gps_s: self.start_gps_s + tau,
                bytes: b.finish(),
            });
        }
        Ok(out)
    }

    /// Simulates the RTK receiver: per epoch GPS_TIME, then (with a fix)
    /// BASELINE_NED (mm from the base at `rig.gnss.base_llh`, in the base's
    /// NED), POS_LLH and VEL_NED of the antenna phase centre.
    pub fn simulate_gnss(&self) -> Result<GnssLogs> {
        let cfg = &self.scene.gnss;
        if !cfg.enabled {
            return Ok(GnssLogs::default());
        }
        let clock = SensorClock::from_config(&self.scene.clocks.gnss);
        let mut rng = SplitMix64::for_stream(self.scene.seed, STREAM_GNSS);
        let mut link = self.transport(STREAM_GNSS_LINK, &self.scene.clocks.gnss);
        let step_ms = (1000.0 / cfg.rate_hz).round() as u64;
        let week_ms = 604_800_000u64;
        // Receiver milliseconds since the start week began.
        let start_tow_ms = self.scene.time.start_tow_s * 1000.0;
        let first_ms =
            ((start_tow_ms + clock.reading(0.0) * 1000.0) / step_ms as f64).ceil() as u64 * step_ms;
        let mut logs = GnssLogs::default();
        let sender = cfg.sender_id;
        for k in 0u64.. {
            let ms = first_ms + k * step_ms;
            let reading = (ms as f64 - start_tow_ms) * 1e-3;
            let tau = clock.true_time(reading);
            if tau >= self.scene.duration_s {
                break;
            }
            let wn = self.scene.time.gps_week + (ms / week_ms) as u32;
            let tow = (ms % week_ms) as u32;
            let host = link.receive_ns(tau);
            let push = |m: SbpNavMessage, logs: &mut GnssLogs| -> Result<()> {
                logs.frames.push(TimedMessage {
                    host_receive_ns: host,
                    true_time_gps_s: self.start_gps_s + tau,
                    bytes: m.encode_frame(sender).map_err(encode_error("SBP"))?,
                });
                Ok(())
            };
            logs.epochs += 1;
            push(
                SbpNavMessage::GpsTime(MsgGpsTime {
                    sender_id: None,
                    wn: wn as u16,
                    tow,
                    ns_residual: 0,
                    flags: 1,
                }),
                &mut logs,
            )?;
            let dropout = cfg
                .dropouts
                .iter()
                .find(|d| (d.start_s..d.end_s).contains(&tau));
            let (mode, extra, h_acc, v_acc) = match dropout.map(|d| (d.fix, d.extra_noise_m)) {
                Some((DropoutFix::None, _)) => continue,
                Some((DropoutFix::Float, e)) => (3u8, e, 0.2, 0.4),
                Some((DropoutFix::Spp, e)) => (1u8, e, 1.5, 3.0),
                None => (4u8, 0.0, 0.01, 0.015),
            };
            logs.epochs_with_fix += 1;
            let sh = cfg.horizontal_noise_m.hypot(extra);
            let sv = cfg.vertical_noise_m.hypot(extra);
            let mut antenna = self.true_antenna_position(tau);
            antenna.x += rng.gaussian(sh);
            antenna.y += rng.gaussian(sh);
            antenna.z += rng.gaussian(sv);
            let ecef = self.origin.enu_to_ecef(&antenna);
            let in_base = self.base.ecef_to_enu(&ecef);
            let mm = |v: f64| (v * 1000.0).round() as i32;
            let acc =
                |sigma: f64, floor: f64| ((sigma.max(floor)) * 1000.0).round().min(65_535.0) as u16;
            let (h_mm, v_mm) = (acc(sh, h_acc), acc(sv, v_acc));
            push(
                SbpNavMessage::BaselineNed(MsgBaselineNed {
                    sender_id: None,
                    tow,
                    n: mm(in_base.y),
                    e: mm(in_base.x),
                    d: mm(-in_base.z),
                    h_accuracy: h_mm,
                    v_accuracy: v_mm,
                    n_sats: 12,
                    flags: mode,
                }),
                &mut logs,
            )?;
            let geo = Geodetic::from_ecef(&ecef);
            push(
                SbpNavMessage::PosLlh(MsgPosLlh {
                    sender_id: None,
                    tow,
                    lat: geo.lat_deg,
                    lon: geo.lon_deg,
                    height: geo.height_m,
                    h_accuracy: h_mm,
                    v_accuracy: v_mm,
                    n_sats: 12,
                    flags: mode,
                }),
                &mut logs,
            )?;
            // Antenna velocity by central difference over ±1 ms, in the base's NED.
            let h = 1e-3;
            let vel_enu = (self.true_antenna_position(tau + h)
                - self.true_antenna_position(tau - h))
                / (2.0 * h);
            let vel = self
                .base
                .ecef_vector_to_enu(&self.origin.enu_vector_to_ecef(&vel_enu));
            push(
                SbpNavMessage::VelNed(MsgVelNed {
                    sender_id: None,
                    tow,
                    n: mm(vel.y),
                    e: mm(vel.x),
                    d: mm(-vel.z),
                    h_accuracy: 20,
                    v_accuracy: 40,
                    n_sats: 12,
                    flags: 1,
                }),
                &mut logs,
            )?;
        }
        Ok(logs)
    }

    /// The true VRP trajectory at [`SBET_RATE_HZ`] as SBET records (times of
    /// week in the start's GPS week, wander angle 0, attitude of the vehicle
    /// body, kinematic accelerations without gravity, body rates).
    pub fn truth_sbet(&self) -> Vec<SbetRecord> {
        let n = (self.scene.duration_s * SBET_RATE_HZ).floor() as usize + 1;
        (0..n)
            .map(|k| {
                let tau = k as f64 / SBET_RATE_HZ;
                let pose = self.true_pose(tau);
                let geo = self.origin.enu_to_geodetic(&pose.position);
                let (roll, pitch, heading) = ned_frd_euler_from_attitude(&pose.orientation);
                let v = self.origin.enu_vector_to_ecef(&pose.velocity);
                let v_local = LocalTangentPlane::new(geo).ecef_vector_to_enu(&v);
                let a_flu = pose.orientation.inverse() * self.trajectory.acceleration(tau);
                let w_flu = self.trajectory.angular_rate_flu(tau);
                SbetRecord {
                    time_of_week_s: self.scene.time.start_tow_s + tau,
                    lat_rad: geo.lat_deg.to_radians(),
                    lon_rad: geo.lon_deg.to_radians(),
                    altitude_m: geo.height_m,
                    // Wander angle 0: x north, y west, z up.
                    x_velocity_m_s: v_local.y,
                    y_velocity_m_s: -v_local.x,
                    z_velocity_m_s: v_local.z,
                    roll_rad: roll,
                    pitch_rad: pitch,
                    platform_heading_rad: heading,
                    wander_angle_rad: 0.0,
                    x_accel_m_s2: a_flu.x,
                    y_accel_m_s2: -a_flu.y,
                    z_accel_m_s2: -a_flu.z,
                    x_rate_rad_s: w_flu.x,
                    y_rate_rad_s: -w_flu.y,
                    z_rate_rad_s: -w_flu.z,
                }
            })
            .collect()
    }

    /// Every stream and the truth, in memory.
    pub fn generate(&self) -> Result<SimulatedLogs> {
        Ok(SimulatedLogs {
            lidar: self.simulate_lidar(),
            imu: self.simulate_imu()?,
            gnss: self.simulate_gnss()?,
            sbet: self.truth_sbet(),
            lux: self.simulate_lux(),
        })
    }

    /// `truth.toml`'s contents for logs of this simulation.
    pub fn truth_file(&self, truth_points: u64) -> TruthFile {
        let s = &self.scene;
        TruthFile {
            seed: s.seed,
            duration_s: s.duration_s,
            gps_week: s.time.gps_week,
            start_tow_s: s.time.start_tow_s,
            start_gps_s: self.start_gps_s,
            leap_seconds: s.time.leap_seconds,
            utc_hour_start_unix_s: self.hour_start_unix_s,
            origin_llh: s.origin.llh,
            imu_heading_bias_deg: s.imu.heading_bias_deg,
            imu_roll_pitch_noise_deg: s.imu.roll_pitch_noise_deg,
            imu_heading_noise_deg: s.imu.heading_noise_deg,
            lidar_range_noise_m: s.lidar.range_noise_m,
            lidar_angle_noise_deg: s.lidar.angle_noise_deg,
            gnss_horizontal_noise_m: s.gnss.horizontal_noise_m,
            gnss_vertical_noise_m: s.gnss.vertical_noise_m,
            sbet: SbetInfo {
                file: "truth.sbet".into(),
                gps_week: s.time.gps_week,
                rate_hz: SBET_RATE_HZ,
                accelerations: "kinematic (no gravity), FRD body axes, m/s²".into(),
            },
            truth_points: TruthPointsInfo {
                file: "truth_points.bin".into(),
                record_bytes: TRUTH_POINT_RECORD_LEN as u64,
                layout: TRUTH_POINT_LAYOUT.into(),
                count: truth_points,
            },
            lux_truth_points: None,
            clocks: s.clocks,
            rig: s.rig.clone(),
            surfaces: self.world.summaries(),
        }
    }

    /// Simulates and writes every file into `dir` (created if missing):
    /// `lidar.pcap`, `imu.mip`, `gnss.sbp`, `session.mcap`, `rig.toml` (as
    /// measured), `truth.toml`, `truth.sbet`, `truth_points.bin`, `scene.toml`;
    /// with a `[lux]`, also `lidar.idc`, `rig_lux.toml` (the measured rig with
    /// the LUX as its `[lidar]`) and `truth_points_lux.bin` (same layout,
    /// `laser` = layer), and the `/lidar/ibeo` channel in `session.mcap`.
    pub fn run(&self, dir: impl AsRef<Path>) -> Result<SimulationSummary> {
        let dir = dir.as_ref();
        std::fs::create_dir_all(dir).map_err(io_error(dir))?;
        let logs = self.generate()?;
        let mut files = Vec::new();
        let mut write = |name: &str, bytes: &[u8]| -> Result<()> {
            let path = dir.join(name);
            std::fs::write(&path, bytes).map_err(io_error(&path))?;
            files.push(OutputFile {
                name: name.to_owned(),
                bytes: bytes.len() as u64,
            });
            Ok(())
        };

        // lidar.pcap: data and position datagrams in receive order.
        let mut lidar_msgs: Vec<(&TimedMessage, u16)> = logs
            .lidar
            .data
            .iter()
            .map(|m| (m, DATA_PORT))
            .chain(logs.lidar.position.iter().map(|m| (m, POSITION_PORT)))
            .collect();
        lidar_msgs.sort_by_key(|(m, port)| (m.host_receive_ns, *port));
        let mut pcap = sensors::pcap::PcapWriter::new(
            Vec::new(),
            sensors::pcap::TimestampResolution::Microsecond,
            sensors::pcap::LinkType::ETHERNET,
        )
        .map_err(encode_error("pcap"))?;
        for (m, port) in &lidar_msgs {
            let frame = sensors::pcap::udp_ipv4_ethernet_frame(
                SocketAddrV4::new(SENSOR_ADDR, *port),
                SocketAddrV4::new(Ipv4Addr::BROADCAST, *port),
                None,
                &m.bytes,
            )
            .map_err(encode_error("pcap"))?;
            pcap.write_frame(m.host_receive_ns, &frame)
                .map_err(encode_error("pcap"))?;
        }
        write("lidar.pcap", &pcap.into_inner())?;
        write(
            "imu.mip",
            &logs
                .imu
                .iter()
                .flat_map(|m| m.bytes.iter().copied())
                .collect::<Vec<u8>>(),
        )?;
        write(
            "gnss.sbp",
            &logs
                .gnss
                .frames
                .iter()
                .flat_map(|m| m.bytes.iter().copied())
                .collect::<Vec<u8>>(),
        )?;

        let measured = self.scene.measured_rig().to_toml_string()?;
        let lux_messages = logs.lux.messages()?;
        let session = self.write_session(dir, &logs, &lidar_msgs, &lux_messages, &measured)?;
        if let Some(lux) = &self.scene.lux {
            write("lidar.idc", &logs.lux.idc_bytes()?)?;
            write(
                "rig_lux.toml",
                lux.rig(&self.scene.measured_rig())
                    .to_toml_string()?
                    .as_bytes(),
            )?;
            let mut points = Vec::with_capacity(logs.lux.truth.len() * TRUTH_POINT_RECORD_LEN);
            for p in &logs.lux.truth {
                points.extend_from_slice(&p.to_bytes());
            }
            write("truth_points_lux.bin", &points)?;
        }

        write("rig.toml", measured.as_bytes())?;
        let mut truth = self.truth_file(logs.lidar.truth.len() as u64);
        if self.scene.lux.is_some() {
            truth.lux_truth_points = Some(TruthPointsInfo {
                file: "truth_points_lux.bin".into(),
                record_bytes: TRUTH_POINT_RECORD_LEN as u64,
                layout: TRUTH_POINT_LAYOUT
                    .replace("u16 laser (calibration order)", "u16 layer (0 lowest)"),
                count: logs.lux.truth.len() as u64,
            });
        }
        let truth_text = toml::to_string(&truth).map_err(|e| Error::Truth(e.to_string()))?;
        write("truth.toml", truth_text.as_bytes())?;
        let mut sbet = Vec::new();
        sensors::sbet::write(&logs.sbet, &mut sbet);
        write("truth.sbet", &sbet)?;
        let mut points = Vec::with_capacity(logs.lidar.truth.len() * TRUTH_POINT_RECORD_LEN);
        for p in &logs.lidar.truth {
            points.extend_from_slice(&p.to_bytes());
        }
        write("truth_points.bin", &points)?;
        write("scene.toml", self.scene.to_toml_string()?.as_bytes())?;
        files.insert(3, session);

        Ok(SimulationSummary {
            seed: self.scene.seed,
            duration_s: self.scene.duration_s,
            gps_week: self.scene.time.gps_week,
            start_tow_s: self.scene.time.start_tow_s,
            start_gps_s: self.start_gps_s,
            lidar_data_packets: logs.lidar.data.len() as u64,
            lidar_position_packets: logs.lidar.position.len() as u64,
            lidar_firings: logs.lidar.firings,
            lidar_returns: logs.lidar.returns,
            imu_packets: logs.imu.len() as u64,
            gnss_epochs: logs.gnss.epochs,
            gnss_epochs_with_fix: logs.gnss.epochs_with_fix,
            gnss_frames: logs.gnss.frames.len() as u64,
            sbet_records: logs.sbet.len() as u64,
            session_mcap: true,
            lux_scans: logs.lux.scans.len() as u64,
            lux_firings: logs.lux.firings,
            lux_returns: logs.lux.truth.len() as u64,
            files,
        })
    }

    fn write_session(
        &self,
        dir: &Path,
        logs: &SimulatedLogs,
        lidar_msgs: &[(&TimedMessage, u16)],
        lux_msgs: &[TimedMessage],
        rig_toml: &str,
    ) -> Result<OutputFile> {
        use sensors::mcap::{SessionStream, SessionWriter};
        let path: PathBuf = dir.join("session.mcap");
        let file = std::fs::File::create(&path).map_err(io_error(&path))?;
        let mut writer =
            SessionWriter::new(std::io::BufWriter::new(file)).map_err(encode_error("MCAP"))?;
        let mut all: Vec<(i64, u8, &SessionStream, &[u8])> = Vec::new();
        let (data, position, mip, sbp) = (
            SessionStream::VelodyneData,
            SessionStream::VelodynePosition,
            SessionStream::Mip,
            SessionStream::Sbp,
        );
        for (m, port) in lidar_msgs {
            let (order, stream) = if *port == DATA_PORT {
                (0, &data)
            } else {
                (1, &position)
            };
            all.push((m.host_receive_ns, order, stream, &m.bytes));
        }
        let ibeo = SessionStream::Ibeo;
        for m in lux_msgs {
            all.push((m.host_receive_ns, 4, &ibeo, &m.bytes));
        }
        for m in &logs.imu {
            all.push((m.host_receive_ns, 2, &mip, &m.bytes));
        }
        for m in &logs.gnss.frames {
            all.push((m.host_receive_ns, 3, &sbp, &m.bytes));
        }
        // Stable: messages of one stream keep their order.
        all.sort_by_key(|(t, order, _, _)| (*t, *order));
        let first_ns = all.first().map_or(self.unix_start_ns, |m| m.0).max(0) as u64;
        writer
            .attach_rig(rig_toml, first_ns)
            .map_err(encode_error("MCAP"))?;
        for (t, _, stream, bytes) in all {
            writer
                .write(stream, t.max(0) as u64, bytes)
                .map_err(encode_error("MCAP"))?;
        }
        let mut out = writer.finish().map_err(encode_error("MCAP"))?;
        out.flush().map_err(io_error(&path))?;
        drop(out);
        let bytes = std::fs::metadata(&path).map_err(io_error(&path))?.len();
        Ok(OutputFile {
            name: "session.mcap".into(),
            bytes,
        })
    }
}
