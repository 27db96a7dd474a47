//! Velodyne packets: zero-copy views, models, calibration, firing timing,
//! azimuth interpolation and sensor-frame points.
//!
//! ```
//! use velodyne::{Decoder, DecoderConfig, Model, PointBatch, ReturnMode};
//! use velodyne::encode::{encode_rotation, Echo, Rotor};
//!
//! // Encode two packets of a VLP-16 inside a 20 m cylinder, then decode them.
//! let cal = velodyne::Calibration::builtin(Model::Vlp16);
//! let rotor = Rotor { azimuth_at_zero_deg: 0.0, rpm: 600.0 };
//! let packets = encode_rotation(Model::Vlp16, &cal, ReturnMode::Strongest, rotor, 0.0, 2, |_| {
//!     [Some(Echo { range_m: 20.0, reflectivity: 100 }), None]
//! });
//! let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
//! let mut batch = PointBatch::default();
//! let first = velodyne::DataPacket::from_bytes(&packets[0]).unwrap();
//! let second = velodyne::DataPacket::from_bytes(&packets[1]).unwrap();
//! decoder.decode_packet(first, Some(second), 0.0, &mut batch).unwrap();
//! assert_eq!(batch.len(), 384);
//! ```
#![deny(unsafe_code, missing_docs)]

pub mod calibration;
pub mod clock;
pub mod decoder;
pub mod detect;
pub mod encode;
pub mod error;
pub mod loss;
pub mod model;
pub mod packet;
pub mod points;

pub use calibration::{Calibration, LaserCalibration};
pub use decoder::{
    DecodeCounts, Decoder, DecoderConfig, FiringAzimuth, FiringTime, ReturnSelection,
};
pub use error::{Error, Result};
pub use model::{FiringTiming, Model, ReturnMode};
pub use packet::{DataPacket, FiringBlock, PositionPacket};
pub use points::{PointBatch, SensorPoint};
