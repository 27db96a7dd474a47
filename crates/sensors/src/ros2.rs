//! ROS 2 messages in CDR: `velodyne_msgs/msg/VelodyneScan`,
//! `sensor_msgs/msg/Imu` and `sensor_msgs/msg/NavSatFix`, as rosbag2 stores
//! them in MCAP (message encoding `cdr`).
//!
//! A serialized message is a 4-byte encapsulation header (`00 01 00 00`:
//! plain CDR, little-endian) followed by the payload. Every primitive is
//! aligned to its own size (at most 8) counted from the start of the payload,
//! i.e. from byte 4 of the message; strings are a `u32` length that counts the
//! terminating NUL, then the bytes; sequences are a `u32` element count, then
//! the elements. Only little-endian CDR is read (big-endian is
//! [`Error::Unsupported`]); the decoders borrow from the message and copy
//! nothing; bytes after the last field (CDR's end padding) are allowed.
//!
//! Error offsets are byte offsets from the start of the serialized message.
//!
//! ```
//! use sensors::ros2::{Ros2Time, VelodyneScan};
//! let packet = [7u8; 1206];
//! let mut cdr = Vec::new();
//! VelodyneScan::encode(Ros2Time { sec: 10, nanosec: 5 }, "velodyne",
//!     [(Ros2Time { sec: 10, nanosec: 1 }, &packet)], &mut cdr);
//! let scan = VelodyneScan::decode(&cdr)?;
//! assert_eq!(scan.header.frame_id, "velodyne");
//! let (stamp_ns, data) = scan.packets().next().unwrap();
//! assert_eq!(stamp_ns, 10_000_000_001);
//! assert_eq!(data, &packet);
//! # Ok::<(), sensors::Error>(())
//! ```

use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::error::{Error, Result};
use crate::records::{AttitudeSample, FixPosition, FixQuality, PositionFix, TimeBase, Timestamp};

/// Schema name of a ROS 2 Velodyne scan.
pub const VELODYNE_SCAN_SCHEMA: &str = "velodyne_msgs/msg/VelodyneScan";
/// Schema name of a ROS 2 IMU message.
pub const IMU_SCHEMA: &str = "sensor_msgs/msg/Imu";
/// Schema name of a ROS 2 GNSS fix.
pub const NAV_SAT_FIX_SCHEMA: &str = "sensor_msgs/msg/NavSatFix";
/// Message encoding of ROS 2 messages in MCAP.
pub const CDR_ENCODING: &str = "cdr";

/// Bytes of one Velodyne UDP data payload in a `VelodynePacket`.
pub const VELODYNE_PACKET_BYTES: usize = 1206;

/// Encapsulation header of little-endian plain CDR.
const CDR_LE_HEADER: [u8; 4] = [0x00, 0x01, 0x00, 0x00];

/// `builtin_interfaces/msg/Time`: seconds and nanoseconds since the UNIX
/// epoch (ROS time, UTC from the publishing host's clock unless simulated).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Ros2Time {
    /// Whole seconds since the UNIX epoch.
    pub sec: i32,
    /// Nanoseconds past `sec` (normally below 1e9).
    pub nanosec: u32,
}

impl Ros2Time {
    /// Nanoseconds since the UNIX epoch.
    pub fn as_ns(self) -> i64 {
        i64::from(self.sec) * 1_000_000_000 + i64::from(self.nanosec)
    }

    /// The time of `ns` nanoseconds since the UNIX epoch (seconds saturate
    /// at the `i32` range).
    pub fn from_ns(ns: i64) -> Self {
        let sec = ns.div_euclid(1_000_000_000);
        let nanosec = ns.rem_euclid(1_000_000_000) as u32;
        Ros2Time {
            sec: sec.clamp(i64::from(i32::MIN), i64::from(i32::MAX)) as i32,
            nanosec,
        }
    }

    /// Seconds since the UNIX epoch.
    pub fn as_seconds(self) -> f64 {
        f64::from(self.sec) + f64::from(self.nanosec) * 1e-9
    }
}

/// `std_msgs/msg/Header`: stamp and coordinate frame of a message.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Ros2Header<'a> {
    /// Time of the data (as set by the publishing driver).
    pub stamp: Ros2Time,
    /// Coordinate frame name (without the CDR NUL terminator).
    pub frame_id: &'a str,
}

// ---------------------------------------------------------------- CDR reader

/// Cursor over a CDR payload (the message after its encapsulation header).
struct CdrReader<'a> {
    payload: &'a [u8],
    pos: usize,
    what: &'static str,
}

impl<'a> CdrReader<'a> {
    /// Checks the encapsulation header and starts after it.
    fn new(message: &'a [u8], what: &'static str) -> Result<Self> {
        let Some((header, payload)) = message.split_first_chunk::<4>() else {
            return Err(Error::Truncated {
                what,
                offset: 0,
                needed: 4,
                available: message.len(),
            });
        };
        match header[..2] {
            [0x00, 0x01] => Ok(CdrReader {
                payload,
                pos: 0,
                what,
            }),
            [0x00, 0x00] => Err(Error::Unsupported {
                what,
                offset: 0,
                reason: "big-endian CDR (encapsulation 0x0000)".into(),
            }),
            _ => Err(Error::BadMagic {
                what,
                offset: 0,
                found: u64::from(u16::from_be_bytes([header[0], header[1]])),
            }),
        }
    }

    /// Byte offset from the start of the message.
    fn offset(&self) -> u64 {
        self.pos as u64 + 4
    }

    fn align(&mut self, n: usize) -> Result<()> {
        let rem = self.pos % n;
        if rem != 0 {
            self.take(n - rem)?;
        }
        Ok(())
    }

    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let available = self.payload.len().saturating_sub(self.pos);
        if n > available {
            return Err(Error::Truncated {
                what: self.what,
                offset: self.offset(),
                needed: n,
                available,
            });
        }
        let bytes = self.payload.get(self.pos..self.pos + n).unwrap_or_default();
        self.pos += n;
        Ok(bytes)
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let bytes = self.take(N)?;
        let mut out = [0u8; N];
        out.copy_from_slice(bytes);
        Ok(out)
    }

    fn u8(&mut self) -> Result<u8> {
        Ok(self.array::<1>()?[0])
    }

    fn i8(&mut self) -> Result<i8> {
        Ok(i8::from_le_bytes(self.array::<1>()?))
    }

    fn u16(&mut self) -> Result<u16> {
        self.align(2)?;
        Ok(u16::from_le_bytes(self.array()?))
    }

    fn u32(&mut self) -> Result<u32> {
        self.align(4)?;
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn i32(&mut self) -> Result<i32> {
        self.align(4)?;
        Ok(i32::from_le_bytes(self.array()?))
    }

    fn f64(&mut self) -> Result<f64> {
        self.align(8)?;
        Ok(f64::from_le_bytes(self.array()?))
    }

    fn f64s<const N: usize>(&mut self) -> Result<[f64; N]> {
        let mut out = [0.0; N];
        for v in &mut out {
            *v = self.f64()?;
        }
        Ok(out)
    }

    fn time(&mut self) -> Result<Ros2Time> {
        Ok(Ros2Time {
            sec: self.i32()?,
            nanosec: self.u32()?,
        })
    }

    fn string(&mut self) -> Result<&'a str> {
        let start = self.offset();
        let len = self.u32()? as usize;
        let bytes = self.take(len)?;
        let text = match bytes.split_last() {
            Some((0, text)) => text,
            Some(_) => {
                return Err(Error::Malformed {
                    what: self.what,
                    offset: start,
                    reason: "string without NUL".into(),
                });
            }
            None => bytes,
        };
        std::str::from_utf8(text).map_err(|e| Error::Malformed {
            what: self.what,
            offset: start,
            reason: format!("string is not UTF-8: {e}"),
        })
    }

    fn header(&mut self) -> Result<Ros2Header<'a>> {
        Ok(Ros2Header {
            stamp: self.time()?,
            frame_id: self.string()?,
        })
    }
}

// ---------------------------------------------------------------- CDR writer

/// Appends a CDR message to a buffer, aligning relative to the payload start.
struct CdrWriter<'o> {
    out: &'o mut Vec<u8>,
    payload_start: usize,
}

impl<'o> CdrWriter<'o> {
    fn new(out: &'o mut Vec<u8>) -> Self {
        out.extend_from_slice(&CDR_LE_HEADER);
        let payload_start = out.len();
        CdrWriter { out, payload_start }
    }

    fn align(&mut self, n: usize) {
        while !(self.out.len() - self.payload_start).is_multiple_of(n) {
            self.out.push(0);
        }
    }

    fn bytes(&mut self, b: &[u8]) {
        self.out.extend_from_slice(b);
    }

    fn u8(&mut self, v: u8) {
        self.out.push(v);
    }

    fn u16(&mut self, v: u16) {
        self.align(2);
        self.bytes(&v.to_le_bytes());
    }

    fn u32(&mut self, v: u32) {
        self.align(4);
        self.bytes(&v.to_le_bytes());
    }

    fn i32(&mut self, v: i32) {
        self.align(4);
        self.bytes(&v.to_le_bytes());
    }

    fn f64(&mut self, v: f64) {
        self.align(8);
        self.bytes(&v.to_le_bytes());
    }

    fn f64s(&mut self, vs: &[f64]) {
        for &v in vs {
            self.f64(v);
        }
    }

    fn time(&mut self, t: Ros2Time) {
        self.i32(t.sec);
        self.u32(t.nanosec);
    }

    fn string(&mut self, s: &str) {
        // Length counts the NUL; a string longer than u32 cannot be CDR.
        self.u32(u32::try_from(s.len() + 1).unwrap_or(u32::MAX));
        self.bytes(s.as_bytes());
        self.u8(0);
    }

    fn header(&mut self, h: &Ros2Header<'_>) {
        self.time(h.stamp);
        self.string(h.frame_id);
    }

    /// Pads the message to a multiple of 4 bytes, as rosbag2 (Fast-CDR) does.
    fn finish(mut self) {
        self.align(4);
    }
}

// ---------------------------------------------------------------- VelodyneScan

/// A `velodyne_msgs/msg/VelodyneScan`: one revolution's raw UDP payloads.
///
/// Decoding checks the whole packet sequence fits, so iterating
/// [`VelodyneScan::packets`] cannot fail and copies nothing.
#[derive(Debug, Clone, Copy)]
pub struct VelodyneScan<'a> {
    /// Stamp (usually of the first packet or the scan end, driver-dependent) and frame.
    pub header: Ros2Header<'a>,
    /// Number of packets in the scan.
    pub packet_count: u32,
    /// The packet sequence: first packet at payload-relative offset aligned to 4.
    packets: &'a [u8],
}

/// Bytes from one `VelodynePacket` to the next (8-byte stamp, 1206 bytes, 2 of padding).
const VELODYNE_PACKET_STRIDE: usize = 1216;

impl<'a> VelodyneScan<'a> {
    /// Decodes a serialized scan (encapsulation header included).
    pub fn decode(message: &'a [u8]) -> Result<Self> {
        let what = "ROS 2 VelodyneScan";
        let mut r = CdrReader::new(message, what)?;
        let header = r.header()?;
        let packet_count = r.u32()?;
        // Elements start 4-aligned (the stamp's i32); pos is already 4-aligned.
        let needed = match packet_count as usize {
            0 => 0,
            n => (n - 1) * VELODYNE_PACKET_STRIDE + 8 + VELODYNE_PACKET_BYTES,
        };
        let packets = r.take(needed)?;
        Ok(VelodyneScan {
            header,
            packet_count,
            packets,
        })
    }

    /// The packets in order: (stamp in ns since the UNIX epoch, the 1206-byte UDP payload).
    pub fn packets(&self) -> VelodynePackets<'a> {
        VelodynePackets {
            rest: self.packets,
            left: self.packet_count as usize,
        }
    }

    /// Serializes a scan into `out` (appended): header, then the packets in order.
    pub fn encode<'p>(
        stamp: Ros2Time,
        frame_id: &str,
        packets: impl IntoIterator<Item = (Ros2Time, &'p [u8; VELODYNE_PACKET_BYTES])>,
        out: &mut Vec<u8>,
    ) {
        let mut w = CdrWriter::new(out);
        w.header(&Ros2Header { stamp, frame_id });
        w.u32(0);
        let count_at = w.out.len() - 4;
        let mut count = 0u32;
        for (t, data) in packets {
            w.time(t);
            w.bytes(data);
            count = count.wrapping_add(1);
        }
        if let Some(slot) = w.out.get_mut(count_at..count_at + 4) {
            slot.copy_from_slice(&count.to_le_bytes());
        }
        w.finish();
    }
}

/// Iterator over the packets of a [`VelodyneScan`]: (stamp ns since the
/// UNIX epoch, 1206-byte payload borrowed from the message).
#[derive(Debug, Clone)]
pub struct VelodynePackets<'a> {
    rest: &'a [u8],
    left: usize,
}

impl<'a> Iterator for VelodynePackets<'a> {
    type Item = (i64, &'a [u8; VELODYNE_PACKET_BYTES]);

    fn next(&mut self) -> Option<Self::Item> {
        if self.left == 0 {
            return None;
        }
        let (stamp, rest) = self.rest.split_first_chunk::<8>()?;
        let (data, rest) = rest.split_first_chunk::<VELODYNE_PACKET_BYTES>()?;
        self.left -= 1;
        self.rest = rest
            .get(VELODYNE_PACKET_STRIDE - 8 - VELODYNE_PACKET_BYTES..)
            .unwrap_or_default();
        let sec = i32::from_le_bytes([stamp[0], stamp[1], stamp[2], stamp[3]]);
        let nanosec = u32::from_le_bytes([stamp[4], stamp[5], stamp[6], stamp[7]]);
        Some((Ros2Time { sec, nanosec }.as_ns(), data))
    }

    fn size_hint(&self) -> (usize, Option<usize>) {
        (self.left, Some(self.left))
    }
}

impl ExactSizeIterator for VelodynePackets<'_> {}

// ---------------------------------------------------------------- Imu

/// A `sensor_msgs/msg/Imu`.
///
/// Per REP-145 a covariance whose element 0 is −1 marks that quantity as not
/// provided; all covariances are row-major 3×3 about the x, y, z axes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ros2Imu<'a> {
    /// Stamp and IMU frame.
    pub header: Ros2Header<'a>,
    /// Orientation quaternion `[x, y, z, w]` of the IMU frame in the world frame.
    pub orientation_xyzw: [f64; 4],
    /// Orientation covariance, rad², about the world's fixed x, y, z axes.
    pub orientation_covariance: [f64; 9],
    /// Angular velocity in the IMU frame, rad/s.
    pub angular_velocity_rad_s: [f64; 3],
    /// Angular velocity covariance, (rad/s)².
    pub angular_velocity_covariance: [f64; 9],
    /// Linear acceleration (specific force) in the IMU frame, m/s².
    pub linear_acceleration_m_s2: [f64; 3],
    /// Linear acceleration covariance, (m/s²)².
    pub linear_acceleration_covariance: [f64; 9],
}

impl<'a> Ros2Imu<'a> {
    /// Decodes a serialized `sensor_msgs/msg/Imu` (encapsulation header included).
    pub fn decode(message: &'a [u8]) -> Result<Self> {
        let mut r = CdrReader::new(message, "ROS 2 Imu")?;
        Ok(Ros2Imu {
            header: r.header()?,
            orientation_xyzw: r.f64s()?,
            orientation_covariance: r.f64s()?,
            angular_velocity_rad_s: r.f64s()?,
            angular_velocity_covariance: r.f64s()?,
            linear_acceleration_m_s2: r.f64s()?,
            linear_acceleration_covariance: r.f64s()?,
        })
    }

    /// Serializes the message into `out` (appended).
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut w = CdrWriter::new(out);
        w.header(&self.header);
        w.f64s(&self.orientation_xyzw);
        w.f64s(&self.orientation_covariance);
        w.f64s(&self.angular_velocity_rad_s);
        w.f64s(&self.angular_velocity_covariance);
        w.f64s(&self.linear_acceleration_m_s2);
        w.f64s(&self.linear_acceleration_covariance);
        w.finish();
    }

    /// The pipeline's attitude sample.
    ///
    /// Assumes REP-103/REP-145: the IMU frame is a body FLU frame (x forward,
    /// y left, z up) and the world frame is ENU, so the quaternion already is
    /// the FLU-in-ENU orientation of [`AttitudeSample`] (mounting of the IMU
    /// on the vehicle is the rig's business). Drivers that publish NED/FRD
    /// orientations break this assumption. The time is the header stamp,
    /// UTC; the sample is invalid when the orientation covariance marks it
    /// absent (element 0 = −1) or the quaternion is not finite and non-zero
    /// (it is then the identity). The angular rate is reported unless its
    /// covariance marks it absent.
    pub fn to_attitude_sample(&self, host_receive_ns: Option<i64>) -> AttitudeSample {
        let [x, y, z, w] = self.orientation_xyzw;
        let q = Quaternion::new(w, x, y, z);
        let norm = q.norm();
        let usable = norm.is_finite() && norm > 1e-9;
        let orientation = if usable {
            UnitQuaternion::from_quaternion(q)
        } else {
            UnitQuaternion::identity()
        };
        let rate_known = self.angular_velocity_covariance[0] != -1.0
            && self.angular_velocity_rad_s.iter().all(|v| v.is_finite());
        let [wx, wy, wz] = self.angular_velocity_rad_s;
        AttitudeSample {
            time: Timestamp {
                seconds: self.header.stamp.as_seconds(),
                base: TimeBase::Utc,
            },
            host_receive_ns,
            orientation,
            valid: usable && self.orientation_covariance[0] != -1.0,
            angular_rate_flu_rad_s: rate_known.then(|| Vector3::new(wx, wy, wz)),
        }
    }
}

// ---------------------------------------------------------------- NavSatFix

/// `NavSatStatus.status`: no fix.
pub const STATUS_NO_FIX: i8 = -1;
/// `NavSatStatus.status`: unaugmented fix.
pub const STATUS_FIX: i8 = 0;
/// `NavSatStatus.status`: satellite-based augmentation.
pub const STATUS_SBAS_FIX: i8 = 1;
/// `NavSatStatus.status`: ground-based augmentation (DGNSS or RTK).
pub const STATUS_GBAS_FIX: i8 = 2;

/// `position_covariance_type`: unknown.
pub const COVARIANCE_TYPE_UNKNOWN: u8 = 0;

/// The quality [`Ros2NavSatFix::to_position_fix`] gives a GBAS fix unless told
/// otherwise: the weakest quality it can mean.
pub const DEFAULT_GBAS_QUALITY: FixQuality = FixQuality::Dgnss;

/// A `sensor_msgs/msg/NavSatFix`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ros2NavSatFix<'a> {
    /// Stamp and antenna frame.
    pub header: Ros2Header<'a>,
    /// `NavSatStatus.status`: −1 no fix, 0 fix, 1 SBAS, 2 GBAS.
    pub status: i8,
    /// `NavSatStatus.service` bit mask: 1 GPS, 2 GLONASS, 4 COMPASS, 8 GALILEO.
    pub service: u16,
    /// Latitude, degrees north (WGS84).
    pub latitude_deg: f64,
    /// Longitude, degrees east (WGS84).
    pub longitude_deg: f64,
    /// Altitude above the WGS84 ellipsoid, metres (NaN when unknown).
    pub altitude_m: f64,
    /// Position covariance, m², row-major in ENU (east, north, up).
    pub position_covariance: [f64; 9],
    /// 0 unknown, 1 approximated, 2 diagonal known, 3 known.
    pub position_covariance_type: u8,
}

impl<'a> Ros2NavSatFix<'a> {
    /// Decodes a serialized `sensor_msgs/msg/NavSatFix` (encapsulation header included).
    pub fn decode(message: &'a [u8]) -> Result<Self> {
        let mut r = CdrReader::new(message, "ROS 2 NavSatFix")?;
        Ok(Ros2NavSatFix {
            header: r.header()?,
            status: r.i8()?,
            service: r.u16()?,
            latitude_deg: r.f64()?,
            longitude_deg: r.f64()?,
            altitude_m: r.f64()?,
            position_covariance: r.f64s()?,
            position_covariance_type: r.u8()?,
        })
    }

    /// Serializes the message into `out` (appended).
    pub fn encode(&self, out: &mut Vec<u8>) {
        let mut w = CdrWriter::new(out);
        w.header(&self.header);
        w.bytes(&self.status.to_le_bytes());
        w.u16(self.service);
        w.f64(self.latitude_deg);
        w.f64(self.longitude_deg);
        w.f64(self.altitude_m);
        w.f64s(&self.position_covariance);
        w.u8(self.position_covariance_type);
        w.finish();
    }

    /// The fix quality of `status`.
    ///
    /// −1 → [`FixQuality::None`], 0 → [`FixQuality::Spp`], 1 →
    /// [`FixQuality::Sbas`], 2 (GBAS) → `gbas_as`, anything else → None.
    /// GBAS covers code DGNSS and RTK alike (the common ROS drivers publish
    /// RTK float and RTK fixed both as GBAS), so no single answer is right:
    /// pass [`DEFAULT_GBAS_QUALITY`] (DGNSS, so that a float fix never passes
    /// `require_fix = "rtk-fixed"`), or `RtkFixed` when the rig says the
    /// receiver only reports GBAS for fixed RTK.
    pub fn fix_quality(&self, gbas_as: FixQuality) -> FixQuality {
        match self.status {
            STATUS_FIX => FixQuality::Spp,
            STATUS_SBAS_FIX => FixQuality::Sbas,
            STATUS_GBAS_FIX => gbas_as,
            _ => FixQuality::None,
        }
    }

    /// The pipeline's position fix (geodetic, time = header stamp in UTC).
    ///
    /// Quality as [`Self::fix_quality`] (None when latitude or longitude is
    /// not finite). When the covariance type is not unknown, the horizontal
    /// sigma is √(σ²east + σ²north) and the vertical one √σ²up, from the
    /// covariance diagonal.
    pub fn to_position_fix(
        &self,
        host_receive_ns: Option<i64>,
        gbas_as: FixQuality,
    ) -> PositionFix {
        let finite = self.latitude_deg.is_finite() && self.longitude_deg.is_finite();
        let quality = if finite {
            self.fix_quality(gbas_as)
        } else {
            FixQuality::None
        };
        let c = &self.position_covariance;
        let known = self.position_covariance_type != COVARIANCE_TYPE_UNKNOWN;
        let sigma = |var: f64| (known && var.is_finite() && var >= 0.0).then(|| var.sqrt());
        PositionFix {
            time: Timestamp {
                seconds: self.header.stamp.as_seconds(),
                base: TimeBase::Utc,
            },
            host_receive_ns,
            position: FixPosition::Geodetic {
                lat_deg: self.latitude_deg,
                lon_deg: self.longitude_deg,
                height_m: self.altitude_m,
            },
            quality,
            sigma_horizontal_m: sigma(c[0] + c[4]),
            sigma_vertical_m: sigma(c[8]),
            satellites: None,
            velocity_ned_m_s: None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn imu() -> Ros2Imu<'static> {
        Ros2Imu {
            header: Ros2Header {
                stamp: Ros2Time {
                    sec: 1_700_000_000,
                    nanosec: 123_456_789,
                },
                frame_id: "imu_link",
            },
            orientation_xyzw: [
                0.0,
                0.0,
                std::f64::consts::FRAC_1_SQRT_2,
                std::f64::consts::FRAC_1_SQRT_2,
            ],
            orientation_covariance: [0.01, 0.0, 0.0, 0.0, 0.01, 0.0, 0.0, 0.0, 0.04],
            angular_velocity_rad_s: [0.1, -0.2, 0.3],
            angular_velocity_covariance: [1e-4; 9],
            linear_acceleration_m_s2: [0.5, 0.0, 9.81],
            linear_acceleration_covariance: [-1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        }
    }

    #[test]
    fn imu_layout_matches_cdr_alignment() {
        let mut out = Vec::new();
        imu().encode(&mut out);
        // header: 8 (stamp) + 4 (len) + 9 ("imu_link\0") = 21 → align 8 → 24;
        // then 4 + 9 + 3 + 9 + 3 + 9 = 37 doubles.
        assert_eq!(out.len(), 4 + 24 + 37 * 8);
        assert_eq!(&out[..4], &[0, 1, 0, 0]);
        assert_eq!(&out[4 + 12..4 + 21], b"imu_link\0");
        assert_eq!(out[4 + 21..4 + 24], [0, 0, 0]);
        assert_eq!(f64::from_le_bytes(out[28..36].try_into().unwrap()), 0.0);
        assert_eq!(Ros2Imu::decode(&out).unwrap(), imu());
    }

    #[test]
    fn imu_attitude_is_flu_in_enu() {
        // 90° about z (ENU up): facing north.
        let a = imu().to_attitude_sample(Some(5));
        assert!(a.valid);
        assert!((a.orientation * Vector3::x() - Vector3::y()).norm() < 1e-12);
        assert_eq!(a.time.base, TimeBase::Utc);
        assert!((a.time.seconds - 1_700_000_000.123_456_7).abs() < 1e-6);
        assert_eq!(a.angular_rate_flu_rad_s, Some(Vector3::new(0.1, -0.2, 0.3)));
        let mut absent = imu();
        absent.orientation_covariance[0] = -1.0;
        absent.angular_velocity_covariance[0] = -1.0;
        let a = absent.to_attitude_sample(None);
        assert!(!a.valid);
        assert_eq!(a.angular_rate_flu_rad_s, None);
        let mut zero = imu();
        zero.orientation_xyzw = [0.0; 4];
        assert!(!zero.to_attitude_sample(None).valid);
    }

    fn fix(status: i8) -> Ros2NavSatFix<'static> {
        Ros2NavSatFix {
            header: Ros2Header {
                stamp: Ros2Time {
                    sec: 1_600_000_000,
                    nanosec: 500_000_000,
                },
                frame_id: "gnss",
            },
            status,
            service: 1,
            latitude_deg: 50.0755,
            longitude_deg: 14.4378,
            altitude_m: 250.5,
            position_covariance: [0.0009, 0.0, 0.0, 0.0, 0.0016, 0.0, 0.0, 0.0, 0.0036],
            position_covariance_type: 2,
        }
    }

    #[test]
    fn navsatfix_layout_and_round_trip() {
        let mut out = Vec::new();
        fix(2).encode(&mut out);
        // header 8+4+5 = 17, status @17, service @18..20, align 8 → 24,
        // 12 doubles → 120, type @120, padded to 124.
        assert_eq!(out.len(), 4 + 124);
        assert_eq!(out[4 + 17], 2);
        assert_eq!(&out[4 + 18..4 + 20], &[1, 0]);
        assert_eq!(
            f64::from_le_bytes(out[4 + 24..4 + 32].try_into().unwrap()),
            50.0755
        );
        assert_eq!(out[4 + 120], 2);
        assert_eq!(Ros2NavSatFix::decode(&out).unwrap(), fix(2));
    }

    #[test]
    fn navsatfix_quality_and_sigma() {
        assert_eq!(
            fix(-1).to_position_fix(None, DEFAULT_GBAS_QUALITY).quality,
            FixQuality::None
        );
        assert_eq!(
            fix(0).to_position_fix(None, DEFAULT_GBAS_QUALITY).quality,
            FixQuality::Spp
        );
        assert_eq!(
            fix(1).to_position_fix(None, DEFAULT_GBAS_QUALITY).quality,
            FixQuality::Sbas
        );
        assert_eq!(
            fix(2).to_position_fix(None, DEFAULT_GBAS_QUALITY).quality,
            FixQuality::Dgnss
        );
        assert_eq!(
            fix(2).to_position_fix(None, FixQuality::RtkFixed).quality,
            FixQuality::RtkFixed
        );
        assert_eq!(
            fix(7).to_position_fix(None, DEFAULT_GBAS_QUALITY).quality,
            FixQuality::None
        );
        let p = fix(0).to_position_fix(Some(9), DEFAULT_GBAS_QUALITY);
        assert!((p.sigma_horizontal_m.unwrap() - 0.05).abs() < 1e-12); // √(0.03² + 0.04²)
        assert!((p.sigma_vertical_m.unwrap() - 0.06).abs() < 1e-12);
        assert_eq!(p.host_receive_ns, Some(9));
        let mut unknown = fix(0);
        unknown.position_covariance_type = 0;
        assert_eq!(
            unknown
                .to_position_fix(None, DEFAULT_GBAS_QUALITY)
                .sigma_horizontal_m,
            None
        );
        let mut nan = fix(0);
        nan.latitude_deg = f64::NAN;
        assert_eq!(
            nan.to_position_fix(None, DEFAULT_GBAS_QUALITY).quality,
            FixQuality::None
        );
    }

    #[test]
    fn scan_round_trip_and_truncation_never_panics() {
        let a = [1u8; VELODYNE_PACKET_BYTES];
        let b = [2u8; VELODYNE_PACKET_BYTES];
        let mut out = Vec::new();
        VelodyneScan::encode(
            Ros2Time { sec: 3, nanosec: 4 },
            "velodyne",
            [
                (Ros2Time { sec: 1, nanosec: 2 }, &a),
                (
                    Ros2Time {
                        sec: -1,
                        nanosec: 999_999_999,
                    },
                    &b,
                ),
            ],
            &mut out,
        );
        let scan = VelodyneScan::decode(&out).unwrap();
        assert_eq!(scan.packet_count, 2);
        let packets: Vec<_> = scan.packets().collect();
        assert_eq!(packets.len(), 2);
        assert_eq!(packets[0], (1_000_000_002, &a));
        assert_eq!(packets[1], (-1, &b));
        for cut in 0..out.len() - 2 {
            assert!(VelodyneScan::decode(&out[..cut]).is_err(), "cut {cut}");
            let _ = Ros2Imu::decode(&out[..cut]);
            let _ = Ros2NavSatFix::decode(&out[..cut]);
        }
        let mut big_endian = out.clone();
        big_endian[1] = 0;
        assert!(matches!(
            VelodyneScan::decode(&big_endian),
            Err(Error::Unsupported { .. })
        ));
    }

    #[test]
    fn time_ns_conversions() {
        assert_eq!(
            Ros2Time::from_ns(-1),
            Ros2Time {
                sec: -1,
                nanosec: 999_999_999
            }
        );
        assert_eq!(Ros2Time::from_ns(1_500_000_000).as_ns(), 1_500_000_000);
    }
}
