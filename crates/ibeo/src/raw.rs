//! Spec-exact, zero-copy views of the wire structures (Ibeo LUX Ethernet
//! protocol v1.33; SICK LD-MRS uses the same layouts).
//!
//! The 24-byte message header is big-endian (network order); the payloads a
//! LUX sends (0x2202 scans, 0x2030 errors/warnings, 0x2805 vehicle state) are
//! little-endian. Every view is alignment-1 and is cast without `unsafe`
//! (zerocopy). Reserved fields are kept so that encoding a decoded message
//! reproduces it byte for byte.

use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout, Unaligned};

/// The magic word that opens every message header (bytes `AF FE C0 C2`).
pub const MAGIC: u32 = 0xAFFE_C0C2;
/// The magic word as it appears on the wire.
pub const MAGIC_BYTES: [u8; 4] = MAGIC.to_be_bytes();
/// Size of a message header, bytes.
pub const MESSAGE_HEADER_SIZE: usize = 24;
/// Size of a scan (0x2202) header, bytes.
pub const SCAN_HEADER_SIZE: usize = 44;
/// Size of one scan point (0x2202), bytes.
pub const SCAN_POINT_SIZE: usize = 10;
/// Size of an errors-and-warnings (0x2030) payload, bytes.
pub const ERROR_WARNING_SIZE: usize = 16;
/// Size of a vehicle-state (0x2805) payload, bytes.
pub const VEHICLE_STATE_SIZE: usize = 46;

/// The 24-byte message header (big-endian).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct MessageHeader {
    /// Always [`MAGIC`].
    pub magic: zerocopy::big_endian::U32,
    /// Payload size of the previous message, bytes (header not counted); 0 in live data.
    pub previous_size: zerocopy::big_endian::U32,
    /// Payload size of this message, bytes (header not counted).
    pub size: zerocopy::big_endian::U32,
    /// Reserved, 0.
    pub reserved: u8,
    /// Device id: 0 from a bare LUX; set by ECUs and recording tools.
    pub device_id: u8,
    /// Data type (0x2202 scan, 0x2030 errors/warnings, 0x2805 vehicle state, ...).
    pub data_type: zerocopy::big_endian::U16,
    /// NTP64 time the message was created (not when its scan was measured).
    pub ntp_time: zerocopy::big_endian::U64,
}

/// The 44-byte scan header of a 0x2202 payload (little-endian).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct ScanHeader {
    /// Scan number, +1 per scan, wrapping at 2¹⁶.
    pub scan_number: zerocopy::little_endian::U16,
    /// Scanner status bits (see [`crate::scan::ScannerStatus`]).
    pub scanner_status: zerocopy::little_endian::U16,
    /// Phase between the sync signal and the mirror crossing the sync angle, units of 409.6 ns.
    pub sync_phase_offset: zerocopy::little_endian::U16,
    /// NTP64 time of the first measurement (little-endian u64).
    pub start_time: zerocopy::little_endian::U64,
    /// NTP64 time of the last measurement (little-endian u64).
    pub end_time: zerocopy::little_endian::U64,
    /// Angle ticks per mirror rotation (11520 on a LUX: 1 tick = 1/32°).
    pub ticks_per_rotation: zerocopy::little_endian::U16,
    /// Angle of the first measurement, ticks (positive = left).
    pub start_angle: zerocopy::little_endian::I16,
    /// Angle of the last measurement, ticks (below the start angle).
    pub end_angle: zerocopy::little_endian::I16,
    /// Number of scan points that follow.
    pub point_count: zerocopy::little_endian::U16,
    /// Mounting yaw in the vehicle frame, ticks (informative; points are not transformed).
    pub mounting_yaw: zerocopy::little_endian::I16,
    /// Mounting pitch, ticks.
    pub mounting_pitch: zerocopy::little_endian::I16,
    /// Mounting roll, ticks.
    pub mounting_roll: zerocopy::little_endian::I16,
    /// Mounting x (ISO 8855 vehicle frame, forward), cm.
    pub mounting_x: zerocopy::little_endian::I16,
    /// Mounting y (left), cm.
    pub mounting_y: zerocopy::little_endian::I16,
    /// Mounting z (up), cm.
    pub mounting_z: zerocopy::little_endian::I16,
    /// Scan flags (see [`crate::scan::ScanFlags`]; bit 10 = mirror side).
    pub flags: zerocopy::little_endian::U16,
}

/// One 10-byte scan point of a 0x2202 payload (little-endian).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct ScanPointRecord {
    /// Low nibble: layer (0–3); high nibble: echo (0–2).
    pub layer_echo: u8,
    /// Point flags: 0x01 transparent, 0x02 clutter (rain), 0x04 ground, 0x08 dirt; others reserved (kept).
    pub flags: u8,
    /// Horizontal angle in the scanner frame, ticks (positive = left).
    pub angle: zerocopy::little_endian::I16,
    /// Radial distance, cm.
    pub distance: zerocopy::little_endian::U16,
    /// Echo pulse width, cm.
    pub echo_pulse_width: zerocopy::little_endian::U16,
    /// Reserved (segment and object id in the SDK).
    pub reserved: zerocopy::little_endian::U16,
}

/// The 16-byte errors-and-warnings payload of 0x2030 (little-endian).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct ErrorWarningRecord {
    /// Error register 1.
    pub error_register_1: zerocopy::little_endian::U16,
    /// Error register 2.
    pub error_register_2: zerocopy::little_endian::U16,
    /// Warning register 1.
    pub warning_register_1: zerocopy::little_endian::U16,
    /// Warning register 2.
    pub warning_register_2: zerocopy::little_endian::U16,
    /// Reserved.
    pub reserved: [zerocopy::little_endian::U16; 4],
}

/// The 46-byte vehicle-state payload of 0x2805 (little-endian).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct VehicleStateRecord {
    /// NTP64 time of the state (little-endian u64).
    pub time: zerocopy::little_endian::U64,
    /// Scan number the state belongs to.
    pub scan_number: zerocopy::little_endian::U16,
    /// Error flags: 0x0001 axle distance not set, 0x0100 steering wheel angle stale,
    /// 0x0200 front wheel angle stale, 0x0800 no CAN data.
    pub error_flags: zerocopy::little_endian::U16,
    /// Longitudinal velocity, 0.01 m/s.
    pub longitudinal_velocity: zerocopy::little_endian::I16,
    /// Steering wheel angle, 0.001 rad.
    pub steering_wheel_angle: zerocopy::little_endian::I16,
    /// Front wheel angle, 0.0001 rad.
    pub front_wheel_angle: zerocopy::little_endian::I16,
    /// Reserved.
    pub reserved_18: zerocopy::little_endian::U16,
    /// Vehicle x, 0.01 m.
    pub x: zerocopy::little_endian::I32,
    /// Vehicle y, 0.01 m.
    pub y: zerocopy::little_endian::I32,
    /// Course angle, 0.0001 rad.
    pub course_angle: zerocopy::little_endian::I16,
    /// Time since the previous state, ms.
    pub delta_time: zerocopy::little_endian::U16,
    /// Δx since the previous state, mm.
    pub delta_x: zerocopy::little_endian::I16,
    /// Δy since the previous state, mm.
    pub delta_y: zerocopy::little_endian::I16,
    /// Δheading since the previous state, 0.0001 rad.
    pub delta_heading: zerocopy::little_endian::I16,
    /// Reserved.
    pub reserved_38: zerocopy::little_endian::U16,
    /// Yaw rate, 0.0001 rad/s (firmware 2.5.00 and later).
    pub yaw_rate: zerocopy::little_endian::I16,
    /// Reserved.
    pub reserved_42: [u8; 4],
}

const _: () = {
    assert!(size_of::<MessageHeader>() == MESSAGE_HEADER_SIZE);
    assert!(size_of::<ScanHeader>() == SCAN_HEADER_SIZE);
    assert!(size_of::<ScanPointRecord>() == SCAN_POINT_SIZE);
    assert!(size_of::<ErrorWarningRecord>() == ERROR_WARNING_SIZE);
    assert!(size_of::<VehicleStateRecord>() == VEHICLE_STATE_SIZE);
};
