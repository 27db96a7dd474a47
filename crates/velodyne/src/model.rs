//! Sensor models: product bytes, return modes, firing timing, resolution.

use crate::error::{Error, Result};

/// A Velodyne model this crate decodes.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
#[non_exhaustive]
pub enum Model {
    /// VLP-16 (Puck): 16 lasers, ±15°, 2 mm range units.
    Vlp16,
    /// Puck LITE: a lighter VLP-16 with the same optics and timing.
    PuckLite,
    /// Puck Hi-Res: 16 lasers over ±10°.
    PuckHiRes,
    /// HDL-32E: 32 lasers, −30.67° to +10.67°, 2 mm range units.
    Hdl32e,
    /// VLP-32C (Ultra Puck): 32 lasers firing in pairs, 4 mm range units.
    Vlp32c,
}

/// All models, in the order `--model` lists them.
pub const MODELS: [Model; 5] = [
    Model::Vlp16,
    Model::PuckLite,
    Model::PuckHiRes,
    Model::Hdl32e,
    Model::Vlp32c,
];

/// Return mode byte of a data packet.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ReturnMode {
    /// 0x37: the strongest return of each firing.
    Strongest,
    /// 0x38: the last return of each firing.
    Last,
    /// 0x39: both; blocks come in pairs sharing an azimuth, the first of a
    /// pair holding the last return, the second the strongest (or the
    /// second-strongest when the strongest is the last).
    Dual,
    /// A byte outside the manual's table (old HDL-32E firmware writes 0).
    Unknown(u8),
}

impl ReturnMode {
    /// Decodes the return mode byte.
    pub fn from_byte(byte: u8) -> ReturnMode {
        match byte {
            0x37 => ReturnMode::Strongest,
            0x38 => ReturnMode::Last,
            0x39 => ReturnMode::Dual,
            other => ReturnMode::Unknown(other),
        }
    }

    /// The byte a packet carries for this mode.
    pub fn to_byte(self) -> u8 {
        match self {
            ReturnMode::Strongest => 0x37,
            ReturnMode::Last => 0x38,
            ReturnMode::Dual => 0x39,
            ReturnMode::Unknown(b) => b,
        }
    }

    /// Whether blocks come in pairs of the same azimuth.
    pub fn is_dual(self) -> bool {
        self == ReturnMode::Dual
    }

    /// Lower-case name (`strongest`, `last`, `dual`, `unknown`).
    pub fn name(self) -> &'static str {
        match self {
            ReturnMode::Strongest => "strongest",
            ReturnMode::Last => "last",
            ReturnMode::Dual => "dual",
            ReturnMode::Unknown(_) => "unknown",
        }
    }
}

impl Model {
    /// The model a product byte names, if any. Early VLP-16 firmware writes
    /// 0x21 (HDL-32E): see [`crate::detect`] before trusting this.
    pub fn from_product_byte(byte: u8) -> Option<Model> {
        match byte {
            0x21 => Some(Model::Hdl32e),
            0x22 => Some(Model::Vlp16),
            0x23 => Some(Model::PuckLite),
            0x24 => Some(Model::PuckHiRes),
            0x28 => Some(Model::Vlp32c),
            _ => None,
        }
    }

    /// The product byte this model's current firmware writes.
    pub fn product_byte(self) -> u8 {
        match self {
            Model::Hdl32e => 0x21,
            Model::Vlp16 => 0x22,
            Model::PuckLite => 0x23,
            Model::PuckHiRes => 0x24,
            Model::Vlp32c => 0x28,
        }
    }

    /// The model's name as the rig file and `--model` spell it.
    pub fn name(self) -> &'static str {
        match self {
            Model::Vlp16 => "VLP-16",
            Model::PuckLite => "Puck-LITE",
            Model::PuckHiRes => "Puck-Hi-Res",
            Model::Hdl32e => "HDL-32E",
            Model::Vlp32c => "VLP-32C",
        }
    }

    /// Parses a model name, ignoring case, spaces, dashes and underscores
    /// (`VLP-16`, `vlp16`, `Puck LITE`, `puck-hi-res`, `HDL-32E`, `VLP-32C`).
    ///
    /// ```
    /// use velodyne::Model;
    /// assert_eq!(Model::from_name("vlp16").unwrap(), Model::Vlp16);
    /// assert_eq!(Model::from_name("Puck Hi-Res").unwrap(), Model::PuckHiRes);
    /// assert!(Model::from_name("HDL-64E").is_err());
    /// ```
    pub fn from_name(name: &str) -> Result<Model> {
        let key: String = name
            .chars()
            .filter(|c| !matches!(c, '-' | '_' | ' '))
            .map(|c| c.to_ascii_lowercase())
            .collect();
        match key.as_str() {
            "vlp16" | "puck" => Ok(Model::Vlp16),
            "pucklite" | "vlp16lite" => Ok(Model::PuckLite),
            "puckhires" | "vlp16hires" => Ok(Model::PuckHiRes),
            "hdl32e" | "hdl32" => Ok(Model::Hdl32e),
            "vlp32c" | "ultrapuck" => Ok(Model::Vlp32c),
            _ => Err(Error::UnknownModel(name.to_owned())),
        }
    }

    /// Number of lasers.
    pub fn lasers(self) -> usize {
        match self {
            Model::Vlp16 | Model::PuckLite | Model::PuckHiRes => 16,
            Model::Hdl32e | Model::Vlp32c => 32,
        }
    }

    /// Size of one distance unit, metres.
    pub fn distance_resolution_m(self) -> f64 {
        match self {
            Model::Vlp32c => 0.004,
            _ => 0.002,
        }
    }

    /// The model's firing timing table.
    pub fn timing(self) -> FiringTiming {
        match self {
            Model::Vlp16 | Model::PuckLite | Model::PuckHiRes => FiringTiming {
                sequence_us: 55.296,
                firing_us: 2.304,
                sequences_per_block: 2,
                lasers_per_firing: 1,
                lasers: 16,
            },
            Model::Hdl32e => FiringTiming {
                sequence_us: 46.08,
                firing_us: 1.152,
                sequences_per_block: 1,
                lasers_per_firing: 1,
                lasers: 32,
            },
            Model::Vlp32c => FiringTiming {
                sequence_us: 55.296,
                firing_us: 2.304,
                sequences_per_block: 1,
                lasers_per_firing: 2,
                lasers: 32,
            },
        }
    }
}

impl std::fmt::Display for Model {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// When each channel of a packet fires, from the manuals' timing tables.
///
/// A *sequence* fires every laser once (VLP-16: 16 firings 2.304 µs apart,
/// then a recharge, 55.296 µs in all). A VLP-16 block holds two sequences;
/// HDL-32E and VLP-32C blocks hold one. In dual-return mode two blocks share
/// one set of firings.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FiringTiming {
    /// Duration of one firing sequence, µs.
    pub sequence_us: f64,
    /// Time between consecutive firings within a sequence, µs.
    pub firing_us: f64,
    /// Sequences per firing block (VLP-16: 2).
    pub sequences_per_block: usize,
    /// Lasers that fire at once (VLP-32C: 2).
    pub lasers_per_firing: usize,
    /// Lasers in a sequence.
    pub lasers: usize,
}

impl FiringTiming {
    /// Time between two blocks of different azimuth, µs.
    ///
    /// ```
    /// use velodyne::Model;
    /// assert_eq!(Model::Vlp16.timing().block_period_us(), 110.592);
    /// assert_eq!(Model::Hdl32e.timing().block_period_us(), 46.08);
    /// ```
    pub fn block_period_us(&self) -> f64 {
        self.sequence_us * self.sequences_per_block as f64
    }

    /// Time of channel `channel` (0–31) after its block's first firing, µs.
    pub fn channel_offset_us(&self, channel: usize) -> f64 {
        let sequence = channel / self.lasers;
        let firing = (channel % self.lasers) / self.lasers_per_firing;
        sequence as f64 * self.sequence_us + firing as f64 * self.firing_us
    }

    /// Laser index (0-based, the calibration's order) of a channel.
    pub fn laser_of_channel(&self, channel: usize) -> usize {
        channel % self.lasers
    }

    /// Time between two packets' first firings, µs, in a return mode.
    pub fn packet_period_us(&self, dual: bool) -> f64 {
        let azimuth_blocks = if dual { 6.0 } else { 12.0 };
        azimuth_blocks * self.block_period_us()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn vlp16_timing_matches_manual_table() {
        // VLP-16 manual: firing sequence 55.296 µs, 2.304 µs per firing; a
        // block holds two sequences.
        let t = Model::Vlp16.timing();
        assert_eq!(t.channel_offset_us(0), 0.0);
        assert!((t.channel_offset_us(15) - 34.56).abs() < 1e-9);
        assert!((t.channel_offset_us(16) - 55.296).abs() < 1e-9);
        assert!((t.channel_offset_us(31) - (55.296 + 34.56)).abs() < 1e-9);
        assert_eq!(t.laser_of_channel(17), 1);
        assert!((t.packet_period_us(false) - 1327.104).abs() < 1e-9);
    }

    #[test]
    fn vlp32c_fires_in_pairs() {
        let t = Model::Vlp32c.timing();
        assert_eq!(t.channel_offset_us(0), t.channel_offset_us(1));
        assert!((t.channel_offset_us(31) - 15.0 * 2.304).abs() < 1e-9);
        assert_eq!(t.laser_of_channel(31), 31);
    }

    #[test]
    fn hdl32e_fires_one_laser_at_a_time() {
        let t = Model::Hdl32e.timing();
        assert!((t.channel_offset_us(31) - 31.0 * 1.152).abs() < 1e-9);
        assert!((t.packet_period_us(false) - 552.96).abs() < 1e-9);
    }

    #[test]
    fn names_round_trip() {
        for m in MODELS {
            assert_eq!(Model::from_name(m.name()).unwrap(), m);
            assert_eq!(Model::from_product_byte(m.product_byte()), Some(m));
        }
    }
}
