//! Errors and warnings (0x2030) and vehicle state (0x2805), as plain values.

use zerocopy::FromBytes;

use crate::error::{Error, Result};
use crate::ntp::NtpTime;
use crate::raw::{ERROR_WARNING_SIZE, ErrorWarningRecord, VEHICLE_STATE_SIZE, VehicleStateRecord};

/// The four registers of an errors-and-warnings message (0x2030).
///
/// The sensor sends it when an error or warning occurs and repeats it while
/// the condition lasts.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub struct ErrorWarning {
    /// Error register 1 (bit 0 internal error, bit 1 motor 1 fault, bit 2 scan
    /// buffer transmitted incompletely, bit 3 scan buffer overflow, bits 8/9 APD
    /// temperature, bits 10–13 motor 2–5 faults).
    pub error_register_1: u16,
    /// Error register 2 (bit 0 no scan data, bit 1 internal communication, bit 2
    /// incorrect scan data, ... bit 7 environment-model reset).
    pub error_register_2: u16,
    /// Warning register 1 (bit 0 internal communication, 3 temperature low,
    /// 4 temperature high, 5 motor, 7 sync error, 12/13 start pulse missing).
    pub warning_register_1: u16,
    /// Warning register 2 (bit 0 CAN blocked, 1 Ethernet blocked, ... 8
    /// ego-motion missing, 9 incorrect mounting, 10 no objects at this frequency).
    pub warning_register_2: u16,
    /// The four reserved words (kept for a byte-exact round trip).
    pub reserved: [u16; 4],
}

const ERROR_1_NAMES: [(u16, &str); 10] = [
    (0x0001, "internal error"),
    (0x0002, "motor 1 fault"),
    (0x0004, "scan buffer transmitted incompletely"),
    (0x0008, "scan buffer overflow"),
    (0x0100, "APD temperature (bit 8)"),
    (0x0200, "APD temperature (bit 9)"),
    (0x0400, "motor 2 fault"),
    (0x0800, "motor 3 fault"),
    (0x1000, "motor 4 fault"),
    (0x2000, "motor 5 fault"),
];
const ERROR_2_NAMES: [(u16, &str); 8] = [
    (0x0001, "no scan data"),
    (0x0002, "internal communication error"),
    (0x0004, "incorrect scan data"),
    (0x0008, "FPGA not configurable"),
    (0x0010, "incorrect configuration data"),
    (0x0020, "configuration has incorrect parameters"),
    (0x0040, "data processing timeout"),
    (0x0080, "environment model computation reset"),
];
const WARNING_1_NAMES: [(u16, &str); 7] = [
    (0x0001, "internal communication"),
    (0x0008, "temperature low"),
    (0x0010, "temperature high"),
    (0x0020, "motor"),
    (0x0080, "sync error"),
    (0x1000, "start pulse missing, laser 1"),
    (0x2000, "start pulse missing, laser 2"),
];
const WARNING_2_NAMES: [(u16, &str); 11] = [
    (0x0001, "CAN blocked"),
    (0x0002, "Ethernet blocked"),
    (0x0004, "bad CAN message"),
    (0x0008, "incorrect internal scan data"),
    (0x0010, "unknown or incomplete Ethernet data"),
    (0x0020, "incorrect or forbidden command"),
    (0x0040, "flash access failure"),
    (0x0080, "internal overflow"),
    (0x0100, "ego-motion data missing"),
    (0x0200, "incorrect mounting parameters"),
    (0x0400, "no objects at this scan frequency"),
];

fn names(reg: u16, table: &[(u16, &'static str)], out: &mut Vec<&'static str>) {
    for &(bit, name) in table {
        if reg & bit != 0 {
            out.push(name);
        }
    }
    let known: u16 = table.iter().map(|(b, _)| b).fold(0, |a, b| a | b);
    if reg & !known != 0 {
        out.push("undocumented bit");
    }
}

impl ErrorWarning {
    /// Parses a 16-byte 0x2030 payload; `offset` is where it starts in the input.
    pub fn parse(payload: &[u8], offset: u64) -> Result<Self> {
        let r = ErrorWarningRecord::ref_from_bytes(payload).map_err(|_| Error::PayloadSize {
            what: "errors and warnings 0x2030",
            offset,
            expected: ERROR_WARNING_SIZE,
            found: payload.len(),
        })?;
        Ok(ErrorWarning {
            error_register_1: r.error_register_1.get(),
            error_register_2: r.error_register_2.get(),
            warning_register_1: r.warning_register_1.get(),
            warning_register_2: r.warning_register_2.get(),
            reserved: r.reserved.map(|w| w.get()),
        })
    }

    /// The wire record.
    pub fn to_record(&self) -> ErrorWarningRecord {
        ErrorWarningRecord {
            error_register_1: self.error_register_1.into(),
            error_register_2: self.error_register_2.into(),
            warning_register_1: self.warning_register_1.into(),
            warning_register_2: self.warning_register_2.into(),
            reserved: self.reserved.map(Into::into),
        }
    }

    /// Names of the error bits set (spec v1.33 wording; the APD temperature
    /// bits are named by number as the sources disagree on which is which).
    pub fn errors(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        names(self.error_register_1, &ERROR_1_NAMES, &mut out);
        names(self.error_register_2, &ERROR_2_NAMES, &mut out);
        out
    }

    /// Names of the warning bits set.
    pub fn warnings(&self) -> Vec<&'static str> {
        let mut out = Vec::new();
        names(self.warning_register_1, &WARNING_1_NAMES, &mut out);
        names(self.warning_register_2, &WARNING_2_NAMES, &mut out);
        out
    }
}

/// A vehicle state (0x2805), in SI units where the wire has fixed point.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Time of the state.
    pub time: NtpTime,
    /// Scan number it belongs to.
    pub scan_number: u16,
    /// Error flags (0x0001 axle distance not set, 0x0100 steering wheel angle
    /// stale, 0x0200 front wheel angle stale, 0x0800 no CAN data).
    pub error_flags: u16,
    /// Longitudinal velocity, raw 0.01 m/s.
    pub longitudinal_velocity: i16,
    /// Steering wheel angle, raw 0.001 rad.
    pub steering_wheel_angle: i16,
    /// Front wheel angle, raw 0.0001 rad.
    pub front_wheel_angle: i16,
    /// Vehicle x, raw 0.01 m.
    pub x: i32,
    /// Vehicle y, raw 0.01 m.
    pub y: i32,
    /// Course angle, raw 0.0001 rad.
    pub course_angle: i16,
    /// Time since the previous state, ms.
    pub delta_time_ms: u16,
    /// Δx, mm.
    pub delta_x_mm: i16,
    /// Δy, mm.
    pub delta_y_mm: i16,
    /// Δheading, raw 0.0001 rad.
    pub delta_heading: i16,
    /// Yaw rate, raw 0.0001 rad/s.
    pub yaw_rate: i16,
    /// Reserved bytes 18–19, 38–39 and 42–45 (kept for a byte-exact round trip).
    pub reserved: [u8; 8],
}

impl VehicleState {
    /// Parses a 46-byte 0x2805 payload; `offset` is where it starts in the input.
    pub fn parse(payload: &[u8], offset: u64) -> Result<Self> {
        let r = VehicleStateRecord::ref_from_bytes(payload).map_err(|_| Error::PayloadSize {
            what: "vehicle state 0x2805",
            offset,
            expected: VEHICLE_STATE_SIZE,
            found: payload.len(),
        })?;
        let [a, b] = r.reserved_18.get().to_le_bytes();
        let [c, d] = r.reserved_38.get().to_le_bytes();
        let [e, f, g, h] = r.reserved_42;
        Ok(VehicleState {
            time: NtpTime(r.time.get()),
            scan_number: r.scan_number.get(),
            error_flags: r.error_flags.get(),
            longitudinal_velocity: r.longitudinal_velocity.get(),
            steering_wheel_angle: r.steering_wheel_angle.get(),
            front_wheel_angle: r.front_wheel_angle.get(),
            x: r.x.get(),
            y: r.y.get(),
            course_angle: r.course_angle.get(),
            delta_time_ms: r.delta_time.get(),
            delta_x_mm: r.delta_x.get(),
            delta_y_mm: r.delta_y.get(),
            delta_heading: r.delta_heading.get(),
            yaw_rate: r.yaw_rate.get(),
            reserved: [a, b, c, d, e, f, g, h],
        })
    }

    /// The wire record.
    pub fn to_record(&self) -> VehicleStateRecord {
        let r = self.reserved;
        VehicleStateRecord {
            time: self.time.0.into(),
            scan_number: self.scan_number.into(),
            error_flags: self.error_flags.into(),
            longitudinal_velocity: self.longitudinal_velocity.into(),
            steering_wheel_angle: self.steering_wheel_angle.into(),
            front_wheel_angle: self.front_wheel_angle.into(),
            reserved_18: u16::from_le_bytes([r[0], r[1]]).into(),
            x: self.x.into(),
            y: self.y.into(),
            course_angle: self.course_angle.into(),
            delta_time: self.delta_time_ms.into(),
            delta_x: self.delta_x_mm.into(),
            delta_y: self.delta_y_mm.into(),
            delta_heading: self.delta_heading.into(),
            reserved_38: u16::from_le_bytes([r[2], r[3]]).into(),
            yaw_rate: self.yaw_rate.into(),
            reserved_42: [r[4], r[5], r[6], r[7]],
        }
    }

    /// Longitudinal velocity, m/s.
    pub fn velocity_m_s(&self) -> f64 {
        f64::from(self.longitudinal_velocity) * 0.01
    }

    /// Yaw rate, rad/s.
    pub fn yaw_rate_rad_s(&self) -> f64 {
        f64::from(self.yaw_rate) * 1e-4
    }

    /// Course angle, rad.
    pub fn course_rad(&self) -> f64 {
        f64::from(self.course_angle) * 1e-4
    }

    /// Vehicle position (x, y), metres.
    pub fn position_m(&self) -> (f64, f64) {
        (f64::from(self.x) * 0.01, f64::from(self.y) * 0.01)
    }
}
