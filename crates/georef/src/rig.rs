//! The rig file (DESIGN §5): what is mounted where on the vehicle, which
//! formats and clocks the sensors use, and which output frame to build.
//!
//! TOML, read with serde; every table rejects unknown keys (a typo must not
//! silently change a survey), every key carries its unit in its name, and
//! every key has a default, so a rig file only states what differs. After
//! parsing, values are validated (ranges, angles, coordinates, addresses);
//! every error names the file, line, column and key.
//!
//! Rotations are `[roll, pitch, yaw]` in degrees, R = Rz(yaw)·Ry(pitch)·Rx(roll),
//! mapping a vector from the sensor's frame to the vehicle frame (FLU):
//! `v_vehicle = R·v_sensor + lever_arm` (see [`mount_rotation`]).

use std::path::{Path, PathBuf};

use nalgebra::Rotation3;
use sensors::records::FixQuality;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// The rotation of a mounting given as `[roll, pitch, yaw]` in degrees:
/// R = Rz(yaw)·Ry(pitch)·Rx(roll), mapping a vector from the sensor's frame
/// to the vehicle frame (`v_vehicle = R·v_sensor + lever_arm`).
///
/// ```
/// use georef::rig::mount_rotation;
/// use nalgebra::Vector3;
/// // A LiDAR turned 90° to the left: its +x (forward) looks along the vehicle's +y.
/// let r = mount_rotation([0.0, 0.0, 90.0]);
/// assert!((r * Vector3::x() - Vector3::y()).norm() < 1e-12);
/// ```
pub fn mount_rotation(rpy_deg: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(
        rpy_deg[0].to_radians(),
        rpy_deg[1].to_radians(),
        rpy_deg[2].to_radians(),
    )
}

/// A whole rig file.
///
/// ```
/// use georef::rig::{Rig, GnssPosition, OutputCrs};
/// let text = r#"
/// [lidar]
/// mount_rpy_deg = [0.0, 0.0, 180.0]
/// lever_arm_m = [0.30, 0.0, 1.20]
///
/// [gnss]
/// position = "baseline"
/// base_llh = [50.0755, 14.4378, 250.0]
///
/// [output]
/// crs = "utm"
/// "#;
/// let rig = Rig::from_toml_str(text, "rig.toml").unwrap();
/// assert_eq!(rig.gnss.position, GnssPosition::Baseline);
/// assert_eq!(rig.output.crs, OutputCrs::Utm);
/// assert_eq!(rig.lidar.max_range_m, 130.0); // default
///
/// let typo = "[lidar]\nmount_rpy_deeg = [0.0, 0.0, 0.0]\n";
/// let err = Rig::from_toml_str(typo, "rig.toml").unwrap_err().to_string();
/// assert!(err.starts_with("rig.toml:2:1: unknown key `mount_rpy_deeg` in [lidar]"), "{err}");
/// ```
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Rig {
    /// `[lidar]`: the LiDAR and its mounting.
    pub lidar: LidarConfig,
    /// `[imu]`: the attitude source and its mounting.
    pub imu: ImuConfig,
    /// `[gnss]`: the position source, antenna and fix requirement.
    pub gnss: GnssConfig,
    /// `[time]`: clocks and offsets.
    pub time: TimeConfig,
    /// `[output]`: the world frame of the cloud.
    pub output: OutputConfig,
    /// `[source]`: live inputs for `record` (optional; command-line options
    /// override it).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub source: Option<SourceConfig>,
}

/// `[lidar]`: the LiDAR, its calibration, mounting and range gate.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LidarConfig {
    /// `model`: the sensor model (default `VLP-16`).
    pub model: LidarModel,
    /// `calibration`: optional ROS YAML or Velodyne db.xml file; a relative
    /// path is relative to the rig file's directory
    /// ([`Rig::calibration_path`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub calibration: Option<PathBuf>,
    /// `mount_rpy_deg`: boresight rotation `[roll, pitch, yaw]`, degrees,
    /// LiDAR frame → vehicle frame (default zero).
    #[serde(deserialize_with = "three_numbers::exactly")]
    pub mount_rpy_deg: [f64; 3],
    /// `lever_arm_m`: the LiDAR's optical centre in the vehicle frame (FLU),
    /// metres (default zero).
    #[serde(deserialize_with = "three_numbers::exactly")]
    pub lever_arm_m: [f64; 3],
    /// `min_range_m`: returns closer than this are dropped, metres (default 0.5).
    pub min_range_m: f64,
    /// `max_range_m`: returns farther than this are dropped, metres (default 130).
    pub max_range_m: f64,
}

impl Default for LidarConfig {
    fn default() -> Self {
        LidarConfig {
            model: LidarModel::Vlp16,
            calibration: None,
            mount_rpy_deg: [0.0; 3],
            lever_arm_m: [0.0; 3],
            min_range_m: 0.5,
            max_range_m: 130.0,
        }
    }
}

impl LidarConfig {
    /// The boresight rotation, LiDAR frame → vehicle frame.
    pub fn mount_rotation(&self) -> Rotation3<f64> {
        mount_rotation(self.mount_rpy_deg)
    }
}

/// LiDAR sensor models (`lidar.model`): Velodyne models and the Ibeo LUX.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
pub enum LidarModel {
    /// `"VLP-16"` (Puck).
    #[default]
    #[serde(rename = "VLP-16")]
    Vlp16,
    /// `"Puck-LITE"`.
    #[serde(rename = "Puck-LITE")]
    PuckLite,
    /// `"Puck-Hi-Res"`.
    #[serde(rename = "Puck-Hi-Res")]
    PuckHiRes,
    /// `"HDL-32E"`.
    #[serde(rename = "HDL-32E")]
    Hdl32e,
    /// `"VLP-32C"`.
    #[serde(rename = "VLP-32C")]
    Vlp32c,
    /// `"auto"`: read the factory byte of the data packets.
    #[serde(rename = "auto")]
    Auto,
    /// `"LUX4"`: Ibeo LUX 4-layer (and SICK LD-MRS), scans 0x2202 over TCP 12002.
    #[serde(rename = "LUX4")]
    Lux4,
}

impl LidarModel {
    /// Whether this is an Ibeo scanner (its input is Ibeo messages, not Velodyne packets).
    pub fn is_ibeo(self) -> bool {
        matches!(self, LidarModel::Lux4)
    }
}

/// `[imu]`: the attitude source and its mounting.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    /// `format`: the log format; absent = detected from the content.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub format: Option<ImuFormat>,
    /// `mount_rpy_deg`: `[roll, pitch, yaw]`, degrees, IMU frame (as FLU) →
    /// vehicle frame (default zero).
    #[serde(deserialize_with = "three_numbers::exactly")]
    pub mount_rpy_deg: [f64; 3],
    /// `heading_offset_deg`: added to the IMU's reported heading, degrees,
    /// clockwise from north (default 0; `calibrate heading` estimates it).
    pub heading_offset_deg: f64,
}

impl ImuConfig {
    /// The IMU's mounting rotation, IMU frame (FLU) → vehicle frame.
    pub fn mount_rotation(&self) -> Rotation3<f64> {
        mount_rotation(self.mount_rpy_deg)
    }
}

/// Attitude log formats (`imu.format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ImuFormat {
    /// `"mip"`: LORD MicroStrain MIP packets.
    Mip,
    /// `"csv"`: a CSV attitude table.
    Csv,
    /// `"sbet"`: Applanix/PDAL SBET binary trajectory.
    Sbet,
    /// `"ros2"`: `sensor_msgs/msg/Imu` in a ROS 2 MCAP bag.
    Ros2,
}

/// `[gnss]`: the position source, antenna and fix requirement.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GnssConfig {
    /// `format`: the log format; absent = detected from the content.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub format: Option<GnssFormat>,
    /// `position`: which solution to use (default `llh`).
    pub position: GnssPosition,
    /// `base_llh`: the RTK base `[lat_deg, lon_deg, ellipsoidal height_m]`;
    /// required for `position = "baseline"`.
    #[serde(skip_serializing_if = "Option::is_none")]
    #[serde(default, deserialize_with = "three_numbers::optional")]
    pub base_llh: Option<[f64; 3]>,
    /// `antenna_lever_arm_m`: the antenna phase centre in the vehicle frame
    /// (FLU), metres (default zero).
    #[serde(deserialize_with = "three_numbers::exactly")]
    pub antenna_lever_arm_m: [f64; 3],
    /// `require_fix`: fixes below this quality give no pose (default `rtk-fixed`).
    pub require_fix: RequiredFix,
}

/// GNSS log formats (`gnss.format`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GnssFormat {
    /// `"sbp"`: Swift Navigation SBP frames.
    Sbp,
    /// `"novatel"`: NovAtel OEM binary or ASCII logs.
    Novatel,
    /// `"nmea"`: NMEA 0183 sentences.
    Nmea,
    /// `"sbet"`: SBET binary trajectory.
    Sbet,
    /// `"csv"`: a CSV position table.
    Csv,
    /// `"ros2"`: `sensor_msgs/msg/NavSatFix` in a ROS 2 MCAP bag.
    Ros2,
}

/// Which GNSS solution gives the vehicle position (`gnss.position`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum GnssPosition {
    /// `"baseline"`: the RTK baseline (NED from the base) added to `base_llh`.
    Baseline,
    /// `"llh"`: the receiver's absolute latitude, longitude and height.
    #[default]
    Llh,
}

/// The lowest fix quality that gives a pose (`gnss.require_fix`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RequiredFix {
    /// `"rtk-fixed"`: RTK with fixed ambiguities only.
    #[default]
    RtkFixed,
    /// `"rtk-float"`: RTK float or fixed.
    RtkFloat,
    /// `"dgnss"`: code differential or better.
    Dgnss,
    /// `"any"`: every fix with a position (all but "no fix").
    Any,
}

impl RequiredFix {
    /// Whether a fix of this quality meets the requirement.
    pub fn accepts(self, quality: FixQuality) -> bool {
        match self {
            RequiredFix::RtkFixed => quality >= FixQuality::RtkFixed,
            RequiredFix::RtkFloat => quality >= FixQuality::RtkFloat,
            RequiredFix::Dgnss => quality >= FixQuality::Dgnss,
            RequiredFix::Any => quality != FixQuality::None,
        }
    }
}

/// `[time]`: which clock each stream's timestamps are in, and offsets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TimeConfig {
    /// `lidar`: `gps` (packet µs-past-hour are UTC, PPS-synced) or `host`
    /// (sync to host receive times). Default `gps`.
    pub lidar: ClockSource,
    /// `imu`: `gps` (the device's GPS timestamps) or `host`. Default `gps`.
    pub imu: ClockSource,
    /// `gnss`: `gps` or `host`. Default `gps`.
    pub gnss: ClockSource,
    /// `leap_seconds`: GPS − UTC, seconds (default 18, valid since 2017).
    pub leap_seconds: i32,
    /// `lidar_offset_s`: added to LiDAR times after sync, seconds (default 0).
    pub lidar_offset_s: f64,
    /// `imu_offset_s`: added to IMU times after sync, seconds (default 0).
    pub imu_offset_s: f64,
    /// `max_gap_s`: no pose across a gap in the trajectory longer than this,
    /// seconds (default 0.1).
    pub max_gap_s: f64,
}

impl Default for TimeConfig {
    fn default() -> Self {
        TimeConfig {
            lidar: ClockSource::Gps,
            imu: ClockSource::Gps,
            gnss: ClockSource::Gps,
            leap_seconds: 18,
            lidar_offset_s: 0.0,
            imu_offset_s: 0.0,
            max_gap_s: 0.1,
        }
    }
}

/// Which clock a stream's timestamps are taken from (`time.*`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClockSource {
    /// `"gps"`: the device's own GPS-disciplined timestamps.
    #[default]
    Gps,
    /// `"host"`: passive synchronisation to host receive times.
    Host,
    /// `"receive"`: each message at its host receive time as it is,
    /// transport latency and jitter included; no synchronisation (for
    /// comparison: what a naive logger does).
    Receive,
}

/// `[output]`: the world frame of the cloud.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OutputConfig {
    /// `crs`: `enu`, `utm` or `ecef` (default `enu`).
    pub crs: OutputCrs,
    /// `origin_llh`: the ENU origin `[lat_deg, lon_deg, ellipsoidal
    /// height_m]`; default `gnss.base_llh` ([`Rig::enu_origin_llh`]).
    #[serde(skip_serializing_if = "Option::is_none")]
    #[serde(default, deserialize_with = "three_numbers::optional")]
    pub origin_llh: Option<[f64; 3]>,
}

/// Output coordinate reference systems (`output.crs`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum OutputCrs {
    /// `"enu"`: local East-North-Up tangent plane at the origin, metres.
    #[default]
    Enu,
    /// `"utm"`: UTM easting, northing (zone of the origin or first fix) and
    /// ellipsoidal height, metres.
    Utm,
    /// `"ecef"`: WGS84 Earth-centred Earth-fixed, metres (EPSG:4978).
    Ecef,
}

/// `[source]`: live inputs for `record`. Addresses are `host:port`; serial
/// ports are `PATH` or `PATH@BAUD`.
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SourceConfig {
    /// `lidar_udp`: where to listen for Velodyne data packets (e.g. `0.0.0.0:2368`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lidar_udp: Option<String>,
    /// `position_udp`: where to listen for Velodyne position packets (e.g. `0.0.0.0:8308`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub position_udp: Option<String>,
    /// `lidar_tcp`: an Ibeo LUX to connect to (e.g. `192.168.0.1:12002`).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub lidar_tcp: Option<String>,
    /// `imu_serial`: the IMU's serial port, `PATH[@BAUD]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu_serial: Option<String>,
    /// `gnss_serial`: the GNSS receiver's serial port, `PATH[@BAUD]`.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss_serial: Option<String>,
    /// `imu_udp`: where to listen for IMU packets over UDP.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imu_udp: Option<String>,
    /// `gnss_tcp`: a GNSS receiver to connect to over TCP.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub gnss_tcp: Option<String>,
}

/// Largest lever arm accepted, metres (a larger one is most likely given in
/// centimetres or millimetres).
pub const MAX_LEVER_ARM_M: f64 = 100.0;

impl Rig {
    /// Parses and validates a rig file's text. `path_for_messages` is only
    /// used in error messages (`rig.toml:4:1: unknown key …`).
    pub fn from_toml_str(text: &str, path_for_messages: impl AsRef<Path>) -> Result<Rig> {
        let path = path_for_messages.as_ref();
        let rig: Rig = toml::from_str(text).map_err(|e| error_from_toml(&e, text, path))?;
        // An empty file (or one of comments only) is most likely the wrong
        // file or a failed write, not a rig of defaults.
        if toml::de::DeTable::parse(text).is_ok_and(|doc| doc.get_ref().is_empty()) {
            return Err(Error::Rig {
                path: path.to_path_buf(),
                line: 1,
                column: 1,
                key: None,
                message:
                    "the rig file is empty (no [lidar], [imu], [gnss], [time] or [output] key)"
                        .to_owned(),
            });
        }
        if let Some((key, message)) = rig.first_violation() {
            let (line, column) = locate_key(text, &key);
            return Err(Error::Rig {
                path: path.to_path_buf(),
                line,
                column,
                key: Some(key.clone()),
                message: format!("invalid `{key}`: {message}"),
            });
        }
        Ok(rig)
    }

    /// Reads, parses and validates a rig file.
    pub fn load(path: impl AsRef<Path>) -> Result<Rig> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Rig::from_toml_str(&text, path)
    }

    /// The rig as TOML text that [`Rig::from_toml_str`] reads back to an
    /// equal rig (for the simulator writing `rig.toml`).
    pub fn to_toml_string(&self) -> Result<String> {
        toml::to_string(self).map_err(|e| Error::RigSerialize {
            reason: e.to_string(),
        })
    }

    /// Checks the values of a rig built in memory (the same checks as
    /// [`Rig::from_toml_str`] makes after parsing).
    pub fn validate(&self) -> Result<()> {
        match self.first_violation() {
            None => Ok(()),
            Some((key, message)) => Err(Error::RigValue { key, message }),
        }
    }

    /// The ENU origin: `output.origin_llh`, else `gnss.base_llh`, as
    /// `[lat_deg, lon_deg, ellipsoidal height_m]`. `None`: the pipeline
    /// chooses (the first accepted fix).
    pub fn enu_origin_llh(&self) -> Option<[f64; 3]> {
        self.output.origin_llh.or(self.gnss.base_llh)
    }

    /// The LiDAR calibration file, resolved against the directory of the
    /// rig file at `rig_path` when relative.
    pub fn calibration_path(&self, rig_path: &Path) -> Option<PathBuf> {
        let cal = self.lidar.calibration.as_ref()?;
        if cal.is_absolute() {
            Some(cal.clone())
        } else {
            Some(rig_path.parent().unwrap_or_else(|| Path::new("")).join(cal))
        }
    }

    /// The first invalid value, as (dotted key, reason).
    fn first_violation(&self) -> Option<(String, String)> {
        let mut v = Violations::default();
        let l = &self.lidar;
        if let Some(cal) = &l.calibration {
            v.check("lidar.calibration", !cal.as_os_str().is_empty(), || {
                "must not be empty".into()
            });
        }
        v.rpy("lidar.mount_rpy_deg", l.mount_rpy_deg);
        v.lever_arm("lidar.lever_arm_m", l.lever_arm_m);
        v.check(
            "lidar.min_range_m",
            l.min_range_m.is_finite() && l.min_range_m >= 0.0,
            || format!("must be a finite range ≥ 0 m, got {}", l.min_range_m),
        );
        v.check(
            "lidar.max_range_m",
            l.max_range_m.is_finite() && l.max_range_m > 0.0 && l.max_range_m > l.min_range_m,
            || {
                format!(
                    "must be a finite range > 0 m and > min_range_m ({} m), got {}",
                    l.min_range_m, l.max_range_m
                )
            },
        );
        v.rpy("imu.mount_rpy_deg", self.imu.mount_rpy_deg);
        let h = self.imu.heading_offset_deg;
        v.check(
            "imu.heading_offset_deg",
            h.is_finite() && h.abs() <= 360.0,
            || format!("must be an angle in [-360, 360] degrees, got {h}"),
        );
        let g = &self.gnss;
        if let Some(base) = g.base_llh {
            v.llh("gnss.base_llh", base);
        }
        v.check(
            "gnss.base_llh",
            g.position != GnssPosition::Baseline || g.base_llh.is_some(),
            || "is required when gnss.position = \"baseline\" (the RTK base's [lat_deg, lon_deg, height_m])".into(),
        );
        v.lever_arm("gnss.antenna_lever_arm_m", g.antenna_lever_arm_m);
        let t = &self.time;
        if let Err(message) = check_leap_seconds(t.leap_seconds) {
            v.check("time.leap_seconds", false, || message);
        }
        for (key, value) in [
            ("time.lidar_offset_s", t.lidar_offset_s),
            ("time.imu_offset_s", t.imu_offset_s),
        ] {
            v.check(key, value.is_finite(), || {
                format!("must be finite, got {value}")
            });
        }
        v.check(
            "time.max_gap_s",
            t.max_gap_s.is_finite() && t.max_gap_s > 0.0,
            || format!("must be a finite duration > 0 s, got {}", t.max_gap_s),
        );
        if let Some(origin) = self.output.origin_llh {
            v.llh("output.origin_llh", origin);
        }
        if let Some(s) = &self.source {
            for (key, value) in [
                ("source.lidar_udp", &s.lidar_udp),
                ("source.position_udp", &s.position_udp),
                ("source.lidar_tcp", &s.lidar_tcp),
                ("source.imu_udp", &s.imu_udp),
                ("source.gnss_tcp", &s.gnss_tcp),
            ] {
                if let Some(addr) = value {
                    v.check(key, is_host_port(addr), || {
                        format!("must be `host:port` (e.g. `0.0.0.0:2368`), got `{addr}`")
                    });
                }
            }
            for (key, value) in [
                ("source.imu_serial", &s.imu_serial),
                ("source.gnss_serial", &s.gnss_serial),
            ] {
                if let Some(port) = value {
                    v.check(key, is_serial_port(port), || {
                        format!("must be `PATH` or `PATH@BAUD` (e.g. `/dev/ttyUSB0@115200`), got `{port}`")
                    });
                }
            }
        }
        v.first
    }
}

/// `[a, b, c]` rig values: exactly three numbers. serde's `[f64; 3]` takes
/// the first three elements of a longer array and ignores the rest, so
/// `lever_arm_m = [0, 0, 1.2, 5.0]` would be read as `[0, 0, 1.2]`.
mod three_numbers {
    use std::fmt;

    use serde::Deserializer;
    use serde::de::{Error, IgnoredAny, SeqAccess, Visitor};

    struct Three;

    impl<'de> Visitor<'de> for Three {
        type Value = [f64; 3];

        fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
            f.write_str("an array of exactly 3 numbers")
        }

        fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<[f64; 3], A::Error> {
            let mut out = [0.0; 3];
            for (i, slot) in out.iter_mut().enumerate() {
                *slot = seq
                    .next_element::<f64>()?
                    .ok_or_else(|| A::Error::invalid_length(i, &self))?;
            }
            let mut len = 3;
            while seq.next_element::<IgnoredAny>()?.is_some() {
                len += 1;
            }
            if len > 3 {
                return Err(A::Error::invalid_length(len, &self));
            }
            Ok(out)
        }
    }

    /// A required `[a, b, c]`.
    pub(super) fn exactly<'de, D: Deserializer<'de>>(d: D) -> Result<[f64; 3], D::Error> {
        d.deserialize_seq(Three)
    }

    /// An optional `[a, b, c]` (the key may be absent).
    pub(super) fn optional<'de, D: Deserializer<'de>>(d: D) -> Result<Option<[f64; 3]>, D::Error> {
        d.deserialize_seq(Three).map(Some)
    }
}

/// GPS − UTC in seconds as the rig accepts it (`time.leap_seconds`, and
/// the same value given elsewhere): 0..=100; the reason otherwise.
pub fn check_leap_seconds(leap_seconds: i32) -> std::result::Result<(), String> {
    if (0..=100).contains(&leap_seconds) {
        Ok(())
    } else {
        Err(format!(
            "must be GPS − UTC in seconds, 0..=100 (18 since 2017), got {leap_seconds}"
        ))
    }
}

/// Collects the first validation failure.
#[derive(Default)]
struct Violations {
    first: Option<(String, String)>,
}

impl Violations {
    fn check(&mut self, key: &str, ok: bool, message: impl FnOnce() -> String) {
        if !ok && self.first.is_none() {
            self.first = Some((key.to_owned(), message()));
        }
    }

    fn rpy(&mut self, key: &str, rpy: [f64; 3]) {
        self.check(
            key,
            rpy.iter().all(|a| a.is_finite() && a.abs() <= 360.0),
            || format!("must be [roll, pitch, yaw] in degrees within [-360, 360], got {rpy:?}"),
        );
    }

    fn lever_arm(&mut self, key: &str, arm: [f64; 3]) {
        self.check(
            key,
            arm.iter().all(|c| c.is_finite() && c.abs() <= MAX_LEVER_ARM_M),
            || format!("must be [x, y, z] in metres, each within ±{MAX_LEVER_ARM_M} m (centimetres given?), got {arm:?}"),
        );
    }

    fn llh(&mut self, key: &str, llh: [f64; 3]) {
        let [lat, lon, h] = llh;
        self.check(key, (-90.0..=90.0).contains(&lat), || {
            format!("latitude must be within [-90, 90] degrees, got {lat}")
        });
        self.check(key, (-180.0..=180.0).contains(&lon), || {
            format!("longitude must be within [-180, 180] degrees, got {lon}")
        });
        self.check(key, h.is_finite() && h.abs() <= 100_000.0, || {
            format!("ellipsoidal height must be within ±100 km (metres), got {h}")
        });
    }
}

fn is_host_port(s: &str) -> bool {
    match s.rsplit_once(':') {
        Some((host, port)) => !host.is_empty() && port.parse::<u16>().is_ok(),
        None => false,
    }
}

fn is_serial_port(s: &str) -> bool {
    match s.rsplit_once('@') {
        Some((path, baud)) => !path.is_empty() && baud.parse::<u32>().is_ok_and(|b| b > 0),
        None => !s.is_empty(),
    }
}

/// One-based (line, column in characters) of a byte offset in `text`.
fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let offset = offset.min(text.len());
    let before = text.get(..offset).unwrap_or(text);
    let line = before.matches('\n').count() + 1;
    let line_start = before.rfind('\n').map_or(0, |i| i + 1);
    let column = before.get(line_start..).map_or(0, |s| s.chars().count()) + 1;
    (line, column)
}

/// The dotted table path of the last `[table]` header before `offset`
/// (empty at the top level).
fn enclosing_table(text: &str, offset: usize) -> String {
    let before = text.get(..offset.min(text.len())).unwrap_or(text);
    for line in before.lines().rev() {
        let t = line.trim_start();
        if let Some(rest) = t.strip_prefix('[') {
            let rest = rest.strip_prefix('[').unwrap_or(rest);
            if let Some(end) = rest.find(']') {
                return unquote_path(rest.get(..end).unwrap_or(""));
            }
        }
    }
    String::new()
}

/// The line of `text` containing byte `offset`.
fn line_at(text: &str, offset: usize) -> Option<&str> {
    let offset = offset.min(text.len());
    let line_start = text.get(..offset)?.rfind('\n').map_or(0, |i| i + 1);
    let rest = text.get(line_start..)?;
    Some(
        rest.find('\n')
            .map_or(rest, |i| rest.get(..i).unwrap_or(rest)),
    )
}

/// The table path of a `[table]` or `[[table]]` header on the line
/// containing `offset`, if that line is a header.
fn header_on_line(text: &str, offset: usize) -> Option<String> {
    let t = line_at(text, offset)?.trim_start();
    let rest = t.strip_prefix('[')?;
    let rest = rest.strip_prefix('[').unwrap_or(rest);
    let end = rest.find(']')?;
    Some(unquote_path(rest.get(..end)?))
}

/// The key written before `=` on the line containing `offset`, if any.
fn key_on_line(text: &str, offset: usize) -> Option<String> {
    let (key, _) = line_at(text, offset)?.split_once('=')?;
    let key = unquote_path(key);
    (!key.is_empty() && !key.starts_with('[')).then_some(key)
}

/// `a . "b"` → `a.b`.
fn unquote_path(s: &str) -> String {
    s.split('.')
        .map(|p| p.trim().trim_matches('"').trim_matches('\''))
        .collect::<Vec<_>>()
        .join(".")
}

fn join_key(table: &str, key: &str) -> String {
    if table.is_empty() {
        key.to_owned()
    } else {
        format!("{table}.{key}")
    }
}

/// A rig-file error with position and key from a TOML/serde error.
fn error_from_toml(err: &toml::de::Error, text: &str, path: &Path) -> Error {
    let span = err.span();
    let start = span.as_ref().map_or(0, |s| s.start);
    let (line, column) = if span.is_some() {
        line_col(text, start)
    } else {
        (1, 1)
    };
    let raw = err.message().trim().replace('\n', "; ");
    let table = enclosing_table(text, start);
    let (key, message) = if let Some(rest) = raw.strip_prefix("unknown field `") {
        let (name, tail) = rest.split_once('`').unwrap_or((rest, ""));
        // A table header (`[lidarr]`) names its full path; a dotted key on
        // the line (`lidar.mount_rpy_deeg = …`) adds tables to the header's.
        let full = match header_on_line(text, start) {
            Some(header) => header,
            None => join_key(
                &table,
                &key_on_line(text, start).unwrap_or_else(|| name.to_owned()),
            ),
        };
        let owner = full.rsplit_once('.').map_or("", |(t, _)| t).to_owned();
        let expected = tail.trim_start_matches(',').trim();
        let place = if owner.is_empty() {
            "at the top level".to_owned()
        } else {
            format!("in [{owner}]")
        };
        let msg = if expected.is_empty() {
            format!("unknown key `{name}` {place}")
        } else {
            format!("unknown key `{name}` {place}, {expected}")
        };
        (Some(join_key(&owner, name)), msg)
    } else if span.is_some() {
        match key_on_line(text, start) {
            Some(k) => {
                let full = join_key(&table, &k);
                let msg = format!("`{full}`: {raw}");
                (Some(full), msg)
            }
            None => (None, raw),
        }
    } else {
        (None, raw)
    };
    Error::Rig {
        path: path.to_path_buf(),
        line,
        column,
        key,
        message,
    }
}

/// One-based line and column of a dotted key in `text`; when the key is
/// absent (a default was used), of its table; else 1:1.
fn locate_key(text: &str, dotted: &str) -> (usize, usize) {
    let Ok(doc) = toml::de::DeTable::parse(text) else {
        return (1, 1);
    };
    let mut table = doc.get_ref();
    let mut best = (1, 1);
    let parts: Vec<&str> = dotted.split('.').collect();
    for (i, part) in parts.iter().enumerate() {
        let Some((key, value)) = table.iter().find(|(k, _)| k.get_ref() == part) else {
            break;
        };
        best = line_col(text, key.span().start);
        if i + 1 == parts.len() {
            break;
        }
        match value.get_ref().as_table() {
            Some(t) => table = t,
            None => break,
        }
    }
    best
}
