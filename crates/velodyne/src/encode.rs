//! Encoders: data and position packets from firings, for round-trip tests
//! and the simulator.

use zerocopy::IntoBytes;
use zerocopy::little_endian::{U16, U32};

use crate::calibration::Calibration;
use crate::model::{Model, ReturnMode};
use crate::packet::{
    BLOCK_FLAG, BLOCKS_PER_PACKET, CHANNELS_PER_BLOCK, ChannelRecord, DATA_PACKET_SIZE, DataPacket,
    FiringBlock, POSITION_PACKET_SIZE, PositionPacket,
};

/// One channel record to encode, in raw units.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct FiringRecord {
    /// Distance in the model's units (2 mm or 4 mm); 0 = no return.
    pub distance: u16,
    /// Reflectivity, 0–255.
    pub reflectivity: u8,
}

/// Builds a data packet field by field.
#[derive(Debug, Clone)]
pub struct DataPacketBuilder {
    packet: DataPacket,
}

impl DataPacketBuilder {
    /// An empty packet (all distances 0) of a model and return mode.
    pub fn new(model: Model, mode: ReturnMode) -> DataPacketBuilder {
        let block = FiringBlock {
            flag: BLOCK_FLAG,
            azimuth: U16::new(0),
            channels: [ChannelRecord {
                distance: U16::new(0),
                reflectivity: 0,
            }; CHANNELS_PER_BLOCK],
        };
        DataPacketBuilder {
            packet: DataPacket {
                blocks: [block; BLOCKS_PER_PACKET],
                timestamp: U32::new(0),
                return_mode: mode.to_byte(),
                product: model.product_byte(),
            },
        }
    }

    /// Overrides the product byte (e.g. 0x21 as early VLP-16 firmware wrote).
    pub fn set_product_byte(&mut self, byte: u8) -> &mut Self {
        self.packet.product = byte;
        self
    }

    /// Sets a block's azimuth, centidegrees (taken modulo 36000).
    pub fn set_block_azimuth(&mut self, block: usize, azimuth_cdeg: u16) -> &mut Self {
        self.packet.blocks[block].azimuth = U16::new(azimuth_cdeg % 36_000);
        self
    }

    /// Sets one channel record of a block.
    pub fn set_record(&mut self, block: usize, channel: usize, record: FiringRecord) -> &mut Self {
        self.packet.blocks[block].channels[channel] = ChannelRecord {
            distance: U16::new(record.distance),
            reflectivity: record.reflectivity,
        };
        self
    }

    /// Sets the packet time, µs past the hour.
    pub fn set_timestamp_us(&mut self, us: u32) -> &mut Self {
        self.packet.timestamp = U32::new(us);
        self
    }

    /// The packet as a typed view.
    pub fn packet(&self) -> &DataPacket {
        &self.packet
    }

    /// The 1206 payload bytes.
    pub fn to_bytes(&self) -> [u8; DATA_PACKET_SIZE] {
        let mut out = [0u8; DATA_PACKET_SIZE];
        out.copy_from_slice(self.packet.as_bytes());
        out
    }
}

/// Builds a position packet with a PPS status and an NMEA sentence.
///
/// ```
/// use velodyne::encode::position_packet;
/// use velodyne::packet::{PositionPacket, PpsStatus};
/// let bytes = position_packet(1_234_567, 2, b"$GPRMC,220243,A,3708.5809,N,12139.7813,W,028.8,158.3,111212,013.8,E,D*03\r\n");
/// let p = PositionPacket::from_bytes(&bytes).unwrap();
/// assert_eq!(p.timestamp_us(), 1_234_567);
/// assert_eq!(p.pps(), PpsStatus::Locked);
/// assert!(p.nmea_sentence().starts_with(b"$GPRMC"));
/// ```
pub fn position_packet(
    timestamp_us: u32,
    pps_status: u8,
    nmea: &[u8],
) -> [u8; POSITION_PACKET_SIZE] {
    let mut packet = PositionPacket {
        reserved: [0; 187],
        temperature_top: 0,
        temperature_bottom: 0,
        temperature_adc_calibration: 0,
        temperature_change: [0; 2],
        seconds_since_adc_calibration: [0; 4],
        adc_calibration_reason: 0,
        adc_calibration_status: 0,
        timestamp: U32::new(timestamp_us),
        pps_status,
        thermal_status: 0,
        last_shutdown_temperature: 0,
        power_up_temperature: 0,
        nmea: [0; 128],
        reserved_tail: [0; 178],
    };
    let n = nmea.len().min(packet.nmea.len());
    packet.nmea[..n].copy_from_slice(&nmea[..n]);
    let mut out = [0u8; POSITION_PACKET_SIZE];
    out.copy_from_slice(packet.as_bytes());
    out
}

/// A rotor turning at a constant rate: azimuth(t) = start + rate·t.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Rotor {
    /// Azimuth at time 0 (µs past the hour = 0), degrees clockwise from +x.
    pub azimuth_at_zero_deg: f64,
    /// Revolutions per minute (300–1200 for the Puck family).
    pub rpm: f64,
}

impl Rotor {
    /// Exact rotor azimuth at a time, degrees in [0, 360).
    pub fn azimuth_deg(&self, time_us: f64) -> f64 {
        (self.azimuth_at_zero_deg + self.rpm * 6.0 * time_us * 1e-6).rem_euclid(360.0)
    }
}

/// Where one laser firing points, exactly, for a scene to answer.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FiringGeometry {
    /// Laser id (calibration order).
    pub laser: usize,
    /// Firing time, µs past the hour (fractional).
    pub time_us: f64,
    /// Exact rotor azimuth at the firing, degrees.
    pub rotor_azimuth_deg: f64,
    /// Beam origin in the LiDAR frame, metres.
    pub origin: [f64; 3],
    /// Unit beam direction in the LiDAR frame.
    pub direction: [f64; 3],
}

impl FiringGeometry {
    /// The point at a range along the beam, LiDAR frame, metres.
    pub fn point_at(&self, range_m: f64) -> [f64; 3] {
        std::array::from_fn(|i| self.origin[i] + range_m * self.direction[i])
    }
}

/// An echo a scene returns for a firing: range (metres) and reflectivity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Echo {
    /// Exact range along the beam, metres (quantised by the encoder).
    pub range_m: f64,
    /// Reflectivity, 0–255.
    pub reflectivity: u8,
}

/// Encodes consecutive packets of a rotating sensor against a scene.
///
/// For every firing the scene gets its exact geometry (laser, time, rotor
/// azimuth, beam) and answers up to two echoes (last, strongest); the
/// encoder quantises ranges to the model's unit and block azimuths to 0.01°,
/// as the sensor does. Packets start at `start_us` µs past the hour.
pub fn encode_rotation(
    model: Model,
    calibration: &Calibration,
    mode: ReturnMode,
    rotor: Rotor,
    start_us: f64,
    packets: usize,
    mut scene: impl FnMut(&FiringGeometry) -> [Option<Echo>; 2],
) -> Vec<[u8; DATA_PACKET_SIZE]> {
    let timing = model.timing();
    let dual = mode.is_dual();
    let period = timing.packet_period_us(dual);
    let azimuth_blocks = if dual { 6 } else { 12 };
    let resolution = calibration.distance_resolution_m;
    let quantise = |echo: Option<Echo>| -> FiringRecord {
        match echo {
            Some(e) if e.range_m > 0.0 => {
                let units = ((e.range_m - 0.0) / resolution).round();
                if units >= 1.0 && units <= f64::from(u16::MAX) {
                    FiringRecord {
                        distance: units as u16,
                        reflectivity: e.reflectivity,
                    }
                } else {
                    FiringRecord::default()
                }
            }
            _ => FiringRecord::default(),
        }
    };
    let mut out = Vec::with_capacity(packets);
    for p in 0..packets {
        let packet_us = start_us + p as f64 * period;
        let mut b = DataPacketBuilder::new(model, mode);
        b.set_timestamp_us(packet_us.rem_euclid(3_600e6).floor() as u32);
        // The timestamp is whole µs: firing times follow the stored value.
        let stamp = packet_us.floor();
        for k in 0..azimuth_blocks {
            let block_us = stamp + k as f64 * timing.block_period_us();
            let azimuth = (rotor.azimuth_deg(block_us) * 100.0).round() as u32 % 36_000;
            let stride = if dual { 2 } else { 1 };
            for s in 0..stride {
                b.set_block_azimuth(k * stride + s, azimuth as u16);
            }
            for ch in 0..CHANNELS_PER_BLOCK {
                let laser = timing.laser_of_channel(ch);
                let time_us = block_us + timing.channel_offset_us(ch);
                let rotor_deg = rotor.azimuth_deg(time_us);
                let cal = &calibration.lasers[laser];
                let alpha = rotor_deg.to_radians() - cal.azimuth_correction_rad;
                let (sa, ca) = alpha.sin_cos();
                let (sw, cw) = cal.elevation_rad.sin_cos();
                let (vo, ho) = (cal.vertical_offset_m, cal.horizontal_offset_m);
                let geometry = FiringGeometry {
                    laser,
                    time_us,
                    rotor_azimuth_deg: rotor_deg,
                    origin: [-vo * sw * ca + ho * sa, vo * sw * sa + ho * ca, vo * cw],
                    direction: [cw * ca, -cw * sa, sw],
                };
                let mut echoes = scene(&geometry);
                for e in echoes.iter_mut().flatten() {
                    e.range_m -= cal.distance_offset_m;
                }
                if dual {
                    b.set_record(2 * k, ch, quantise(echoes[0]));
                    b.set_record(2 * k + 1, ch, quantise(echoes[1].or(echoes[0])));
                } else {
                    b.set_record(k, ch, quantise(echoes[0]));
                }
            }
        }
        out.push(b.to_bytes());
    }
    out
}
