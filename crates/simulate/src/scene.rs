//! The scene file (TOML): world surfaces, motion, sensors, clocks, the true
//! rig and what the user measured of it.
//!
//! Every table rejects unknown keys and every key carries its unit in its
//! name. Angles in degrees, distances in metres, times in seconds, rates in
//! Hz, reflectivities 0–255. World coordinates are ENU metres at
//! `origin.llh`; headings are degrees clockwise from north, box yaws degrees
//! counter-clockwise from east (about up).

use georef::rig::Rig;
use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::world::{HeightField, Shape, Surface, World, plane_axes};

/// A whole scene file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// `seed`: seeds every random draw (noise, jitter); default 1.
    #[serde(default = "default_seed")]
    pub seed: u64,
    /// `duration_s`: simulated time, seconds.
    pub duration_s: f64,
    /// `[origin]`: the ENU origin of the world.
    pub origin: OriginConfig,
    /// `[time]`: the GPS time of the start.
    pub time: TimeConfig,
    /// `[ground]`: a horizontal ground plane (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub ground: Option<GroundConfig>,
    /// `[height_field]`: a gridded terrain (optional; instead of or beside the ground).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub height_field: Option<HeightFieldConfig>,
    /// `[[boxes]]`: buildings.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub boxes: Vec<BoxConfig>,
    /// `[[cylinders]]`: poles and trunks.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub cylinders: Vec<CylinderConfig>,
    /// `[[planes]]`: bounded planes at any angle (walls, ramps, signs).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub planes: Vec<PlaneConfig>,
    /// `[motion]`: how the vehicle moves.
    pub motion: MotionConfig,
    /// `[lidar]`: the VLP-16 simulation.
    #[serde(default)]
    pub lidar: LidarSimConfig,
    /// `[lux]`: an Ibeo LUX 4 on the same vehicle (absent: none).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub lux: Option<LuxSimConfig>,
    /// `[imu]`: the MIP IMU simulation.
    #[serde(default)]
    pub imu: ImuSimConfig,
    /// `[gnss]`: the SBP RTK receiver simulation.
    #[serde(default)]
    pub gnss: GnssSimConfig,
    /// `[clocks]`: sensor clocks and transport to the host.
    #[serde(default)]
    pub clocks: ClocksConfig,
    /// `[rig]`: the TRUE rig (DESIGN §5 layout). `gnss.base_llh` defaults to
    /// `origin.llh`, `output.origin_llh` to `origin.llh`.
    #[serde(default)]
    pub rig: Rig,
    /// `[measured]`: what the user measured, where it differs from the truth
    /// (written to `rig.toml`).
    #[serde(default)]
    pub measured: MeasuredRig,
}

fn default_seed() -> u64 {
    1
}

/// `[origin]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OriginConfig {
    /// `llh`: `[lat_deg, lon_deg, ellipsoidal height_m]` of ENU (0, 0, 0).
    pub llh: [f64; 3],
}

/// `[time]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TimeConfig {
    /// `gps_week`: GPS week of the start (full week number).
    pub gps_week: u32,
    /// `start_tow_s`: GPS time of week of the start, seconds.
    pub start_tow_s: f64,
    /// `leap_seconds`: GPS − UTC, seconds (default 18).
    #[serde(default = "default_leap")]
    pub leap_seconds: i32,
}

fn default_leap() -> i32 {
    18
}

/// `[ground]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GroundConfig {
    /// `height_m`: height of the plane, ENU up metres (default 0).
    #[serde(default)]
    pub height_m: f64,
    /// `reflectivity`: 0–255 (default 40).
    #[serde(default = "default_ground_reflectivity")]
    pub reflectivity: u8,
}

fn default_ground_reflectivity() -> u8 {
    40
}

fn default_reflectivity() -> u8 {
    100
}

/// `[height_field]`: heights on a grid, two triangles per cell.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct HeightFieldConfig {
    /// `origin_m`: `[east, north]` of node (row 0, column 0), metres.
    pub origin_m: [f64; 2],
    /// `cell_m`: node spacing, metres.
    pub cell_m: f64,
    /// `heights_m`: rows of heights (row r at north = origin + r·cell), metres.
    pub heights_m: Vec<Vec<f64>>,
    /// `reflectivity`: 0–255 (default 40).
    #[serde(default = "default_ground_reflectivity")]
    pub reflectivity: u8,
}

/// `[[boxes]]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxConfig {
    /// `center_m`: centre, ENU metres.
    pub center_m: [f64; 3],
    /// `size_m`: full sizes along the box's x, y, z, metres.
    pub size_m: [f64; 3],
    /// `yaw_deg`: rotation about up, degrees counter-clockwise from east (default 0).
    #[serde(default)]
    pub yaw_deg: f64,
    /// `reflectivity`: 0–255 (default 100).
    #[serde(default = "default_reflectivity")]
    pub reflectivity: u8,
}

/// `[[cylinders]]`: vertical cylinders with caps.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CylinderConfig {
    /// `base_center_m`: centre of the bottom cap, ENU metres.
    pub base_center_m: [f64; 3],
    /// `radius_m`: radius, metres.
    pub radius_m: f64,
    /// `height_m`: height, metres.
    pub height_m: f64,
    /// `reflectivity`: 0–255 (default 100).
    #[serde(default = "default_reflectivity")]
    pub reflectivity: u8,
}

/// `[[planes]]`: a rectangle at any angle.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct PlaneConfig {
    /// `point_m`: centre of the rectangle, ENU metres.
    pub point_m: [f64; 3],
    /// `normal`: normal direction (any length, not zero).
    pub normal: [f64; 3],
    /// `half_extents_m`: half sizes along u (horizontal, normal × up; east for
    /// a horizontal plane) and v (normal × u), metres.
    pub half_extents_m: [f64; 2],
    /// `reflectivity`: 0–255 (default 100).
    #[serde(default = "default_reflectivity")]
    pub reflectivity: u8,
    /// `mirror_fraction`: fraction of the beams it reflects specularly, 0–1
    /// (default 0, matte): a polished panel or wall edge. Reflected beams
    /// make ghost points behind the plane (flagged in `truth_points.bin`).
    #[serde(default)]
    pub mirror_fraction: f64,
}

/// `[motion]`: the path, speed and vibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MotionConfig {
    /// `path`: the path kind and its parameters.
    pub path: PathConfig,
    /// `speed_m_s`: speed along the path, m/s (default 0 = parked).
    #[serde(default)]
    pub speed_m_s: f64,
    /// `[motion.vibration]`: roll/pitch oscillation (optional).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub vibration: Option<VibrationConfig>,
}

/// `motion.path`: `{ kind = "static" | "line" | "circle" | "figure-eight" | "waypoints", ... }`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PathConfig {
    /// Parked at `position_m` facing `heading_deg`.
    Static {
        /// VRP position, ENU metres.
        position_m: [f64; 3],
        /// Heading, degrees clockwise from north.
        #[serde(default)]
        heading_deg: f64,
    },
    /// A straight line from `start_m` along `heading_deg`.
    Line {
        /// VRP at the start, ENU metres.
        start_m: [f64; 3],
        /// Heading, degrees clockwise from north.
        heading_deg: f64,
    },
    /// A horizontal circle through `start_m`.
    Circle {
        /// VRP at the start, ENU metres.
        start_m: [f64; 3],
        /// Initial heading, degrees clockwise from north.
        heading_deg: f64,
        /// Radius, metres.
        radius_m: f64,
        /// Turn direction (default false: counter-clockwise seen from above).
        #[serde(default)]
        clockwise: bool,
    },
    /// Two tangent circles meeting at `start_m`: left loop, then right loop.
    FigureEight {
        /// VRP at the start (the crossing point), ENU metres.
        start_m: [f64; 3],
        /// Heading at the crossing, degrees clockwise from north.
        heading_deg: f64,
        /// Radius of each loop, metres.
        radius_m: f64,
    },
    /// A polyline with rounded corners.
    Waypoints {
        /// Points, ENU metres (at least two).
        points_m: Vec<[f64; 3]>,
        /// Corner radius, metres (default 5).
        #[serde(default = "default_corner_radius")]
        corner_radius_m: f64,
    },
}

fn default_corner_radius() -> f64 {
    5.0
}

/// `[motion.vibration]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct VibrationConfig {
    /// `roll_amplitude_deg` (default 0).
    #[serde(default)]
    pub roll_amplitude_deg: f64,
    /// `pitch_amplitude_deg` (default 0).
    #[serde(default)]
    pub pitch_amplitude_deg: f64,
    /// `angular_frequency_rad_s`: ω (default 2π, the thesis's value).
    #[serde(default = "default_omega")]
    pub angular_frequency_rad_s: f64,
    /// `pitch_phase_deg`: pitch phase after the roll (default 90).
    #[serde(default = "default_pitch_phase")]
    pub pitch_phase_deg: f64,
}

fn default_omega() -> f64 {
    std::f64::consts::TAU
}

fn default_pitch_phase() -> f64 {
    90.0
}

/// `[lidar]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarSimConfig {
    /// `enabled` (default true).
    pub enabled: bool,
    /// `rpm`: rotor speed, 300–1200 (default 600).
    pub rpm: f64,
    /// `return_mode`: `strongest`, `last` or `dual` (default `strongest`).
    pub return_mode: ReturnModeConfig,
    /// `azimuth_at_hour_deg`: rotor azimuth at the top of the UTC hour
    /// (µs-past-hour counter 0), degrees (default 0).
    pub azimuth_at_hour_deg: f64,
    /// `max_range_m`: no echo beyond this, metres (default 100).
    pub max_range_m: f64,
    /// `min_range_m`: no echo below this, metres (default 0.5).
    pub min_range_m: f64,
    /// `range_noise_m`: Gaussian σ of the measured range, metres (default 0).
    pub range_noise_m: f64,
    /// `angle_noise_deg`: Gaussian σ of the beam direction about each of two
    /// axes ⟂ the beam, degrees (default 0); the true point follows the beam.
    pub angle_noise_deg: f64,
    /// `position_packet_interval_s`: seconds between position packets (default 1).
    pub position_packet_interval_s: f64,
}

impl Default for LidarSimConfig {
    fn default() -> Self {
        LidarSimConfig {
            enabled: true,
            rpm: 600.0,
            return_mode: ReturnModeConfig::Strongest,
            azimuth_at_hour_deg: 0.0,
            max_range_m: 100.0,
            min_range_m: 0.5,
            range_noise_m: 0.0,
            angle_noise_deg: 0.0,
            position_packet_interval_s: 1.0,
        }
    }
}

/// `[lux]`: an Ibeo LUX 4 (4 layers at −1.2, −0.4, +0.4, +1.2°, layer 0
/// lowest), mounted on the vehicle with its own lever arm and boresight.
///
/// The mirror turns at the scan rate (`scan_rate_hz` revolutions per
/// second) and measures from `start_angle_deg` (left, positive) down to
/// `end_angle_deg` (right); the angle falls linearly with time, 1/32° per
/// tick, 11520 ticks per rotation. Layer pairs 0/1 and 2/3 fire in turn,
/// one pair per angle step of 0.25° × rate / 12.5 Hz (constant
/// resolution: 0.25°, 0.5°, 1° at 12.5, 25, 50 Hz), so each pair repeats
/// every two steps; layers 2/3 fire only within +35°…−50° (outside it the
/// LUX measures two layers). One message 0x2202 per scan, sent after its
/// last measurement. Echoes: the first surface on the beam's axis only
/// (echo 0); the LUX's second and third echoes (beam footprint split
/// across edges, rain, glass) are not modelled.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LuxSimConfig {
    /// `scan_rate_hz`: 12.5, 25 or 50 (default 12.5).
    pub scan_rate_hz: f64,
    /// `start_angle_deg`: first (leftmost) angle, degrees, at most +50 (default +50).
    pub start_angle_deg: f64,
    /// `end_angle_deg`: last (rightmost) angle, degrees, at least −60 (default −60).
    pub end_angle_deg: f64,
    /// `lever_arm_m`: the LUX's optical centre in the vehicle frame (FLU), metres.
    pub lever_arm_m: [f64; 3],
    /// `mount_rpy_deg`: boresight `[roll, pitch, yaw]`, degrees, LUX frame → vehicle frame.
    pub mount_rpy_deg: [f64; 3],
    /// `min_range_m`: no echo nearer, metres (default 0.3).
    pub min_range_m: f64,
    /// `max_range_m`: no echo farther, metres (default 200).
    pub max_range_m: f64,
    /// `range_noise_m`: Gaussian σ of the measured range, metres (default 0;
    /// the range is sent in whole centimetres whatever the noise).
    pub range_noise_m: f64,
    /// `[lux.clock]`: the LUX's NTP clock (offset from UTC, skew) and its
    /// TCP link to the host (latency, jitter).
    pub clock: SensorClockConfig,
}

impl Default for LuxSimConfig {
    fn default() -> Self {
        LuxSimConfig {
            scan_rate_hz: 12.5,
            start_angle_deg: 50.0,
            end_angle_deg: -60.0,
            lever_arm_m: [0.0; 3],
            mount_rpy_deg: [0.0; 3],
            min_range_m: 0.3,
            max_range_m: 200.0,
            range_noise_m: 0.0,
            clock: SensorClockConfig::default(),
        }
    }
}

impl LuxSimConfig {
    /// The rig a user would write for this LUX: `base` with its `[lidar]`
    /// replaced by the LUX (model `LUX4`, its lever arm, boresight and range gate).
    pub fn rig(&self, base: &Rig) -> Rig {
        let mut rig = base.clone();
        rig.lidar = georef::rig::LidarConfig {
            model: georef::rig::LidarModel::Lux4,
            calibration: None,
            mount_rpy_deg: self.mount_rpy_deg,
            lever_arm_m: self.lever_arm_m,
            min_range_m: self.min_range_m,
            max_range_m: self.max_range_m,
        };
        rig
    }

    fn validate(&self) -> Result<()> {
        if ![12.5, 25.0, 50.0].contains(&self.scan_rate_hz) {
            return Err(bad("lux.scan_rate_hz", "must be 12.5, 25 or 50"));
        }
        if !(self.start_angle_deg <= 50.0
            && self.end_angle_deg >= -60.0
            && self.start_angle_deg > self.end_angle_deg)
        {
            return Err(bad(
                "lux.end_angle_deg",
                "need +50 ≥ start_angle_deg > end_angle_deg ≥ −60",
            ));
        }
        if !(self.min_range_m >= 0.0
            && self.max_range_m > self.min_range_m
            && self.max_range_m <= 655.0)
        {
            return Err(bad(
                "lux.max_range_m",
                "must exceed lux.min_range_m ≥ 0 and be at most 655 m (u16 centimetres)",
            ));
        }
        for (key, v) in [
            ("lux.range_noise_m", self.range_noise_m),
            ("lux.clock.latency_s", self.clock.latency_s),
            ("lux.clock.jitter_mean_s", self.clock.jitter_mean_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("must be ≥ 0, not {v}")));
            }
        }
        Ok(())
    }
}

/// `lidar.return_mode`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ReturnModeConfig {
    /// `strongest`.
    Strongest,
    /// `last`.
    Last,
    /// `dual` (both records of a firing carry the same single echo).
    Dual,
}

/// `[imu]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuSimConfig {
    /// `enabled` (default true).
    pub enabled: bool,
    /// `rate_hz`: 50–500 (default 100).
    pub rate_hz: f64,
    /// `roll_pitch_noise_deg`: Gaussian σ of roll and pitch (default 0).
    pub roll_pitch_noise_deg: f64,
    /// `heading_noise_deg`: Gaussian σ of the heading (default 0).
    pub heading_noise_deg: f64,
    /// `heading_bias_deg`: added to every reported heading (default 0); the
    /// true rig's `imu.heading_offset_deg` is its negative.
    pub heading_bias_deg: f64,
}

impl Default for ImuSimConfig {
    fn default() -> Self {
        ImuSimConfig {
            enabled: true,
            rate_hz: 100.0,
            roll_pitch_noise_deg: 0.0,
            heading_noise_deg: 0.0,
            heading_bias_deg: 0.0,
        }
    }
}

/// `[gnss]`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssSimConfig {
    /// `enabled` (default true).
    pub enabled: bool,
    /// `rate_hz`: 1–20 (default 10).
    pub rate_hz: f64,
    /// `horizontal_noise_m`: Gaussian σ per horizontal axis (default 0).
    pub horizontal_noise_m: f64,
    /// `vertical_noise_m`: Gaussian σ of the height (default 0).
    pub vertical_noise_m: f64,
    /// `sender_id`: SBP sender (default 0x42).
    pub sender_id: u16,
    /// `[[gnss.dropouts]]`: windows with no fix or a degraded one.
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub dropouts: Vec<DropoutConfig>,
}

impl Default for GnssSimConfig {
    fn default() -> Self {
        GnssSimConfig {
            enabled: true,
            rate_hz: 10.0,
            horizontal_noise_m: 0.0,
            vertical_noise_m: 0.0,
            sender_id: 0x42,
            dropouts: Vec::new(),
        }
    }
}

/// `[[gnss.dropouts]]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DropoutConfig {
    /// `start_s`: seconds after the start.
    pub start_s: f64,
    /// `end_s`: seconds after the start.
    pub end_s: f64,
    /// `fix`: `none` (no position messages), `float` or `spp` (default `none`).
    #[serde(default)]
    pub fix: DropoutFix,
    /// `extra_noise_m`: extra Gaussian σ per axis during the window (default 0).
    #[serde(default)]
    pub extra_noise_m: f64,
}

/// Fix during a dropout.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DropoutFix {
    /// No solution: only GPS_TIME is sent.
    #[default]
    None,
    /// RTK float.
    Float,
    /// Single point.
    Spp,
}

/// `[clocks]`: one table per sensor plus the host.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClocksConfig {
    /// `[clocks.lidar]`.
    pub lidar: SensorClockConfig,
    /// `[clocks.imu]`.
    pub imu: SensorClockConfig,
    /// `[clocks.gnss]`.
    pub gnss: SensorClockConfig,
    /// `[clocks.host]`: the host clock (UTC) that stamps receive times.
    pub host: HostClockConfig,
}

/// A sensor's clock and its transport to the host.
///
/// The sensor stamps `c(τ) = τ + offset_s + skew_ppm·1e-6·τ` (τ = true time
/// since the start); the host receives each message at emission +
/// `latency_s` + an exponential jitter of mean `jitter_mean_s`, never
/// before the previous message of the same stream (FIFO).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SensorClockConfig {
    /// `offset_s`: sensor clock − GPS time at the start, seconds.
    pub offset_s: f64,
    /// `skew_ppm`: clock rate error, parts per million.
    pub skew_ppm: f64,
    /// `latency_s`: fixed transport latency, seconds.
    pub latency_s: f64,
    /// `jitter_mean_s`: mean of the exponential latency jitter, seconds.
    pub jitter_mean_s: f64,
}

/// `[clocks.host]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct HostClockConfig {
    /// `offset_s`: host clock − true UTC at the start, seconds.
    pub offset_s: f64,
    /// `skew_ppm`: host clock rate error, ppm.
    pub skew_ppm: f64,
}

/// `[measured]`: the rig as the user measured it, where it differs.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MeasuredRig {
    /// `lidar_mount_rpy_deg`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lidar_mount_rpy_deg: Option<[f64; 3]>,
    /// `lidar_lever_arm_m`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lidar_lever_arm_m: Option<[f64; 3]>,
    /// `imu_mount_rpy_deg`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu_mount_rpy_deg: Option<[f64; 3]>,
    /// `heading_offset_deg` (e.g. 0 when the IMU's heading bias is unknown).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub heading_offset_deg: Option<f64>,
    /// `antenna_lever_arm_m`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub antenna_lever_arm_m: Option<[f64; 3]>,
}

fn v3(a: [f64; 3]) -> Vector3<f64> {
    Vector3::new(a[0], a[1], a[2])
}

fn bad(key: &str, message: impl Into<String>) -> Error {
    Error::Scene {
        key: key.to_owned(),
        message: message.into(),
    }
}

/// Unit ENU direction of a heading (degrees clockwise from north).
pub fn heading_direction(heading_deg: f64) -> Vector3<f64> {
    let h = heading_deg.to_radians();
    Vector3::new(h.sin(), h.cos(), 0.0)
}

impl Scene {
    /// Parses and validates a scene file's text.
    ///
    /// ```
    /// let text = r#"
    /// duration_s = 0.5
    /// [origin]
    /// llh = [50.0755, 14.4378, 250.0]
    /// [time]
    /// gps_week = 2300
    /// start_tow_s = 345600.0
    /// [ground]
    /// height_m = 0.0
    /// [motion]
    /// path = { kind = "line", start_m = [0.0, 0.0, 0.0], heading_deg = 90.0 }
    /// speed_m_s = 2.0
    /// "#;
    /// let scene = simulate::Scene::from_toml_str(text).unwrap();
    /// assert_eq!(scene.world().unwrap().surfaces().len(), 1);
    /// assert!(simulate::Scene::from_toml_str(&text.replace("speed_m_s", "sped_m_s")).is_err());
    /// ```
    pub fn from_toml_str(text: &str) -> Result<Scene> {
        let mut scene: Scene = toml::from_str(text).map_err(|e| Error::SceneToml {
            message: e.to_string(),
        })?;
        let offset = scene.rig.imu.heading_offset_deg;
        if offset != 0.0 && offset != -scene.imu.heading_bias_deg {
            return Err(bad(
                "rig.imu.heading_offset_deg",
                "the true offset is −imu.heading_bias_deg; set the bias, or [measured] heading_offset_deg",
            ));
        }
        scene.fill_defaults();
        scene.validate()?;
        Ok(scene)
    }

    /// Reads and parses a scene file.
    pub fn load(path: impl AsRef<std::path::Path>) -> Result<Scene> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Scene::from_toml_str(&text)
    }

    /// The scene as TOML text that [`Scene::from_toml_str`] reads back.
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::SceneToml {
            message: e.to_string(),
        })
    }

    fn fill_defaults(&mut self) {
        if self.rig.gnss.base_llh.is_none() {
            self.rig.gnss.base_llh = Some(self.origin.llh);
        }
        if self.rig.output.origin_llh.is_none() {
            self.rig.output.origin_llh = Some(self.origin.llh);
        }
        if self.rig.imu.format.is_none() {
            self.rig.imu.format = Some(georef::rig::ImuFormat::Mip);
        }
        if self.rig.gnss.format.is_none() {
            self.rig.gnss.format = Some(georef::rig::GnssFormat::Sbp);
        }
        self.rig.imu.heading_offset_deg = if self.imu.heading_bias_deg == 0.0 {
            0.0
        } else {
            -self.imu.heading_bias_deg
        };
        self.rig.time.leap_seconds = self.time.leap_seconds;
    }

    /// Checks ranges and consistency.
    pub fn validate(&self) -> Result<()> {
        let finite_pos = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(bad(key, format!("must be a positive number, not {v}")))
            }
        };
        finite_pos("duration_s", self.duration_s)?;
        if self.duration_s > 3600.0 {
            return Err(bad("duration_s", "at most 3600 s"));
        }
        georef::geodesy::Geodetic::from_llh(self.origin.llh)
            .validate()
            .map_err(|e| bad("origin.llh", e.to_string()))?;
        if !(0.0..sensors::time::SECONDS_PER_WEEK).contains(&self.time.start_tow_s) {
            return Err(bad("time.start_tow_s", "must be in [0, 604800)"));
        }
        if !(300.0..=1200.0).contains(&self.lidar.rpm) {
            return Err(bad("lidar.rpm", "must be within 300–1200"));
        }
        if !(50.0..=500.0).contains(&self.imu.rate_hz) {
            return Err(bad("imu.rate_hz", "must be within 50–500"));
        }
        if !(1.0..=20.0).contains(&self.gnss.rate_hz) {
            return Err(bad("gnss.rate_hz", "must be within 1–20"));
        }
        finite_pos(
            "lidar.position_packet_interval_s",
            self.lidar.position_packet_interval_s,
        )?;
        for (key, v) in [
            ("lidar.range_noise_m", self.lidar.range_noise_m),
            ("lidar.angle_noise_deg", self.lidar.angle_noise_deg),
            ("imu.roll_pitch_noise_deg", self.imu.roll_pitch_noise_deg),
            ("imu.heading_noise_deg", self.imu.heading_noise_deg),
            ("gnss.horizontal_noise_m", self.gnss.horizontal_noise_m),
            ("gnss.vertical_noise_m", self.gnss.vertical_noise_m),
            ("clocks.lidar.latency_s", self.clocks.lidar.latency_s),
            ("clocks.imu.latency_s", self.clocks.imu.latency_s),
            ("clocks.gnss.latency_s", self.clocks.gnss.latency_s),
            (
                "clocks.lidar.jitter_mean_s",
                self.clocks.lidar.jitter_mean_s,
            ),
            ("clocks.imu.jitter_mean_s", self.clocks.imu.jitter_mean_s),
            ("clocks.gnss.jitter_mean_s", self.clocks.gnss.jitter_mean_s),
            ("motion.speed_m_s", self.motion.speed_m_s),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(bad(key, format!("must be ≥ 0, not {v}")));
            }
        }
        if !(self.lidar.min_range_m >= 0.0 && self.lidar.max_range_m > self.lidar.min_range_m) {
            return Err(bad(
                "lidar.max_range_m",
                "must exceed lidar.min_range_m ≥ 0",
            ));
        }
        for (i, d) in self.gnss.dropouts.iter().enumerate() {
            if d.end_s.partial_cmp(&d.start_s) != Some(std::cmp::Ordering::Greater) {
                return Err(bad(
                    &format!("gnss.dropouts[{i}].end_s"),
                    "must exceed start_s",
                ));
            }
        }
        if let Some(lux) = &self.lux {
            lux.validate()?;
        }
        self.rig.validate().map_err(|e| bad("rig", e.to_string()))?;
        self.world()?;
        self.trajectory()?;
        Ok(())
    }

    /// The world's surfaces (ground, height field, boxes, cylinders, planes, in that order).
    pub fn world(&self) -> Result<World> {
        let mut surfaces = Vec::new();
        if let Some(g) = &self.ground {
            surfaces.push(Surface {
                shape: Shape::Ground {
                    height_m: g.height_m,
                },
                reflectivity: g.reflectivity,
                mirror_fraction: 0.0,
            });
        }
        if let Some(h) = &self.height_field {
            let field =
                HeightField::new(h.origin_m, h.cell_m, h.heights_m.clone()).ok_or_else(|| {
                    bad(
                        "height_field",
                        "needs ≥ 2×2 finite heights in equal rows and cell_m > 0",
                    )
                })?;
            surfaces.push(Surface {
                shape: Shape::HeightField(field),
                reflectivity: h.reflectivity,
                mirror_fraction: 0.0,
            });
        }
        for (i, b) in self.boxes.iter().enumerate() {
            if b.size_m.iter().any(|s| !(s.is_finite() && *s > 0.0)) {
                return Err(bad(&format!("boxes[{i}].size_m"), "sizes must be > 0"));
            }
            surfaces.push(Surface {
                shape: Shape::Box {
                    center: v3(b.center_m),
                    half_size: v3(b.size_m) / 2.0,
                    rotation: Rotation3::from_axis_angle(
                        &Vector3::z_axis(),
                        b.yaw_deg.to_radians(),
                    ),
                },
                reflectivity: b.reflectivity,
                mirror_fraction: 0.0,
            });
        }
        for (i, c) in self.cylinders.iter().enumerate() {
            if !(c.radius_m > 0.0 && c.height_m > 0.0) {
                return Err(bad(
                    &format!("cylinders[{i}]"),
                    "radius_m and height_m must be > 0",
                ));
            }
            surfaces.push(Surface {
                shape: Shape::Cylinder {
                    base: v3(c.base_center_m),
                    radius: c.radius_m,
                    height: c.height_m,
                },
                reflectivity: c.reflectivity,
                mirror_fraction: 0.0,
            });
        }
        for (i, p) in self.planes.iter().enumerate() {
            let normal = v3(p.normal)
                .try_normalize(1e-12)
                .ok_or_else(|| bad(&format!("planes[{i}].normal"), "must not be zero"))?;
            if !(p.mirror_fraction.is_finite() && (0.0..=1.0).contains(&p.mirror_fraction)) {
                return Err(bad(
                    &format!("planes[{i}].mirror_fraction"),
                    "must be in [0, 1]",
                ));
            }
            if p.half_extents_m
                .iter()
                .any(|e| !(e.is_finite() && *e > 0.0))
            {
                return Err(bad(&format!("planes[{i}].half_extents_m"), "must be > 0"));
            }
            let (u, v) = plane_axes(&normal);
            surfaces.push(Surface {
                shape: Shape::Rectangle {
                    center: v3(p.point_m),
                    normal,
                    u,
                    v,
                    half_extents: p.half_extents_m,
                },
                reflectivity: p.reflectivity,
                mirror_fraction: p.mirror_fraction,
            });
        }
        Ok(World { surfaces })
    }

    /// The vehicle's true motion.
    pub fn trajectory(&self) -> Result<crate::motion::Trajectory> {
        use crate::motion::{Path, Trajectory, Vibration};
        let mut parked_forward = None;
        let path = match &self.motion.path {
            PathConfig::Static {
                position_m,
                heading_deg,
            } => {
                parked_forward = Some(heading_direction(*heading_deg));
                Path::line(v3(*position_m), heading_direction(*heading_deg))
            }
            PathConfig::Line {
                start_m,
                heading_deg,
            } => Path::line(v3(*start_m), heading_direction(*heading_deg)),
            PathConfig::Circle {
                start_m,
                heading_deg,
                radius_m,
                clockwise,
            } => {
                if !(radius_m.is_finite() && *radius_m > 0.0) {
                    return Err(bad("motion.path.radius_m", "must be > 0"));
                }
                Path::circle(
                    v3(*start_m),
                    heading_direction(*heading_deg),
                    *radius_m,
                    !clockwise,
                )
            }
            PathConfig::FigureEight {
                start_m,
                heading_deg,
                radius_m,
            } => {
                if !(radius_m.is_finite() && *radius_m > 0.0) {
                    return Err(bad("motion.path.radius_m", "must be > 0"));
                }
                Path::figure_eight(v3(*start_m), heading_direction(*heading_deg), *radius_m)
            }
            PathConfig::Waypoints {
                points_m,
                corner_radius_m,
            } => {
                let points: Vec<Vector3<f64>> = points_m.iter().map(|p| v3(*p)).collect();
                Path::waypoints(&points, *corner_radius_m).ok_or_else(|| {
                    bad(
                        "motion.path.points_m",
                        "needs ≥ 2 points, consecutive points distinct",
                    )
                })?
            }
        };
        let vibration = self
            .motion
            .vibration
            .map_or(Vibration::default(), |v| Vibration {
                roll_amplitude_rad: v.roll_amplitude_deg.to_radians(),
                pitch_amplitude_rad: v.pitch_amplitude_deg.to_radians(),
                angular_frequency_rad_s: v.angular_frequency_rad_s,
                pitch_phase_rad: v.pitch_phase_deg.to_radians(),
            });
        let speed = if matches!(self.motion.path, PathConfig::Static { .. }) {
            0.0
        } else {
            self.motion.speed_m_s
        };
        Ok(Trajectory {
            path,
            speed_m_s: speed,
            start_offset_m: 0.0,
            vibration,
            parked_forward,
        })
    }

    /// The rig as the user measured it: the true rig with `[measured]` applied.
    pub fn measured_rig(&self) -> Rig {
        let mut rig = self.rig.clone();
        let m = &self.measured;
        if let Some(v) = m.lidar_mount_rpy_deg {
            rig.lidar.mount_rpy_deg = v;
        }
        if let Some(v) = m.lidar_lever_arm_m {
            rig.lidar.lever_arm_m = v;
        }
        if let Some(v) = m.imu_mount_rpy_deg {
            rig.imu.mount_rpy_deg = v;
        }
        if let Some(v) = m.heading_offset_deg {
            rig.imu.heading_offset_deg = v;
        }
        if let Some(v) = m.antenna_lever_arm_m {
            rig.gnss.antenna_lever_arm_m = v;
        }
        rig
    }
}
