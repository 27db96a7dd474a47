//! Spec-exact, zero-copy views of the Velodyne UDP payloads.
//!
//! A data packet is 1206 bytes: 12 firing blocks of 100 bytes, a 4-byte
//! timestamp (µs past the hour) and two factory bytes (return mode, product).
//! A position packet is 512 bytes and carries the PPS status and the NMEA
//! sentence the sensor received. All multi-byte fields are little-endian;
//! the views are alignment-1 and cast without `unsafe` (zerocopy).

use zerocopy::little_endian::{U16, U32};
use zerocopy::{FromBytes, Immutable, IntoBytes, KnownLayout, Unaligned};

use crate::error::{Error, Result};

/// Size of a data packet's UDP payload, bytes.
pub const DATA_PACKET_SIZE: usize = 1206;
/// Size of a position packet's UDP payload, bytes.
pub const POSITION_PACKET_SIZE: usize = 512;
/// Firing blocks in a data packet.
pub const BLOCKS_PER_PACKET: usize = 12;
/// Channel records in a firing block.
pub const CHANNELS_PER_BLOCK: usize = 32;
/// The flag that opens every firing block, as it appears on the wire.
pub const BLOCK_FLAG: [u8; 2] = [0xFF, 0xEE];
/// Azimuth units in a full turn (centidegrees).
pub const AZIMUTH_UNITS_PER_TURN: u16 = 36_000;

/// One laser measurement in a firing block.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct ChannelRecord {
    /// Distance in model units (2 mm or 4 mm); 0 means no return.
    pub distance: U16,
    /// Calibrated reflectivity, 0–255.
    pub reflectivity: u8,
}

/// One firing block: a flag, the azimuth of its first firing, 32 records.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct FiringBlock {
    /// Block flag bytes, [`BLOCK_FLAG`] for the upper laser bank.
    pub flag: [u8; 2],
    /// Azimuth in centidegrees, clockwise seen from above, 0 at +x (0–35999).
    pub azimuth: U16,
    /// The channel records, in firing order.
    pub channels: [ChannelRecord; CHANNELS_PER_BLOCK],
}

impl FiringBlock {
    /// Azimuth of the block's first firing, centidegrees.
    pub fn azimuth_cdeg(&self) -> u16 {
        self.azimuth.get()
    }
}

/// A Velodyne data packet (the 1206-byte UDP payload on port 2368).
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct DataPacket {
    /// The 12 firing blocks.
    pub blocks: [FiringBlock; BLOCKS_PER_PACKET],
    /// Time of the first firing of the first block, µs past the hour.
    pub timestamp: U32,
    /// Return mode byte: 0x37 strongest, 0x38 last, 0x39 dual.
    pub return_mode: u8,
    /// Product (factory) byte: 0x21 HDL-32E, 0x22 VLP-16, 0x28 VLP-32C, ...
    pub product: u8,
}

impl DataPacket {
    /// Views a UDP payload as a data packet, checking its size and the flag
    /// of every block.
    ///
    /// ```
    /// use velodyne::packet::{DataPacket, DATA_PACKET_SIZE};
    /// let mut bytes = vec![0u8; DATA_PACKET_SIZE];
    /// for b in 0..12 {
    ///     bytes[b * 100] = 0xFF;
    ///     bytes[b * 100 + 1] = 0xEE;
    /// }
    /// bytes[1204] = 0x37;
    /// bytes[1205] = 0x22;
    /// let packet = DataPacket::from_bytes(&bytes).unwrap();
    /// assert_eq!(packet.product, 0x22);
    /// assert!(DataPacket::from_bytes(&bytes[..1000]).is_err());
    /// ```
    pub fn from_bytes(bytes: &[u8]) -> Result<&DataPacket> {
        let packet = DataPacket::ref_from_bytes(bytes).map_err(|_| Error::PacketSize {
            what: "data packet",
            expected: DATA_PACKET_SIZE,
            found: bytes.len(),
        })?;
        if let Some(block) = packet.blocks.iter().position(|b| b.flag != BLOCK_FLAG) {
            return Err(Error::BlockFlag {
                block,
                found: u16::from_be_bytes(packet.blocks[block].flag),
            });
        }
        Ok(packet)
    }

    /// Time of the first firing, µs past the hour.
    pub fn timestamp_us(&self) -> u32 {
        self.timestamp.get()
    }
}

/// A Velodyne position packet (the 512-byte UDP payload on port 8308).
///
/// Layout of the VLP-16/Puck family (manual rev. E); the HDL-32E uses the
/// same offsets for the timestamp and the NMEA sentence.
#[derive(
    Debug, Clone, Copy, PartialEq, Eq, FromBytes, IntoBytes, KnownLayout, Immutable, Unaligned,
)]
#[repr(C)]
pub struct PositionPacket {
    /// Unused (HDL-32E: gyro, temperature and accelerometer readings).
    pub reserved: [u8; 187],
    /// Temperature of the top board, °C.
    pub temperature_top: u8,
    /// Temperature of the bottom board, °C.
    pub temperature_bottom: u8,
    /// Temperature when the ADC calibration last ran, °C.
    pub temperature_adc_calibration: u8,
    /// Change in temperature since the last ADC calibration.
    pub temperature_change: [u8; 2],
    /// Seconds since the last ADC calibration.
    pub seconds_since_adc_calibration: [u8; 4],
    /// Reason for the last ADC calibration.
    pub adc_calibration_reason: u8,
    /// Status bits of the ADC calibration.
    pub adc_calibration_status: u8,
    /// Sensor time of the packet, µs past the hour.
    pub timestamp: U32,
    /// PPS status: 0 absent, 1 synchronising, 2 locked, 3 error.
    pub pps_status: u8,
    /// Thermal status.
    pub thermal_status: u8,
    /// Temperature at the last shutdown, °C.
    pub last_shutdown_temperature: u8,
    /// Temperature at power-up, °C.
    pub power_up_temperature: u8,
    /// The NMEA sentence ($GPRMC or $GPGGA), NUL-padded.
    pub nmea: [u8; 128],
    /// Unused.
    pub reserved_tail: [u8; 178],
}

/// PPS synchronisation state reported in a position packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PpsStatus {
    /// No PPS signal detected.
    Absent,
    /// PPS detected, synchronising.
    Synchronizing,
    /// Locked to PPS.
    Locked,
    /// PPS error.
    Error,
    /// A value outside the manual's table.
    Unknown(u8),
}

impl PositionPacket {
    /// Views a UDP payload as a position packet, checking its size.
    pub fn from_bytes(bytes: &[u8]) -> Result<&PositionPacket> {
        PositionPacket::ref_from_bytes(bytes).map_err(|_| Error::PacketSize {
            what: "position packet",
            expected: POSITION_PACKET_SIZE,
            found: bytes.len(),
        })
    }

    /// Sensor time of the packet, µs past the hour.
    pub fn timestamp_us(&self) -> u32 {
        self.timestamp.get()
    }

    /// PPS status.
    pub fn pps(&self) -> PpsStatus {
        match self.pps_status {
            0 => PpsStatus::Absent,
            1 => PpsStatus::Synchronizing,
            2 => PpsStatus::Locked,
            3 => PpsStatus::Error,
            other => PpsStatus::Unknown(other),
        }
    }

    /// The NMEA sentence bytes up to the first NUL (empty when none).
    pub fn nmea_sentence(&self) -> &[u8] {
        let end = self
            .nmea
            .iter()
            .position(|&b| b == 0)
            .unwrap_or(self.nmea.len());
        &self.nmea[..end]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layouts_are_spec_sizes() {
        assert_eq!(size_of::<ChannelRecord>(), 3);
        assert_eq!(size_of::<FiringBlock>(), 100);
        assert_eq!(size_of::<DataPacket>(), DATA_PACKET_SIZE);
        assert_eq!(size_of::<PositionPacket>(), POSITION_PACKET_SIZE);
        assert_eq!(std::mem::offset_of!(PositionPacket, timestamp), 198);
        assert_eq!(std::mem::offset_of!(PositionPacket, pps_status), 202);
        assert_eq!(std::mem::offset_of!(PositionPacket, nmea), 206);
    }

    #[test]
    fn bad_block_flag_names_the_block() {
        let mut bytes = vec![0u8; DATA_PACKET_SIZE];
        for b in 0..12 {
            bytes[b * 100..b * 100 + 2].copy_from_slice(&BLOCK_FLAG);
        }
        bytes[700] = 0xDD;
        match DataPacket::from_bytes(&bytes) {
            Err(Error::BlockFlag {
                block: 7,
                found: 0xDDEE,
            }) => {}
            other => panic!("{other:?}"),
        }
    }
}
