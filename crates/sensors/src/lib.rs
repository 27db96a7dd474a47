//! Containers and device protocols of mobile-mapping logs.
//!
//! Every module turns raw bytes (a file, a serial stream, MCAP messages) into
//! framed, checked messages that borrow from the input, and from those into
//! the normalised records of [`records`] that the georeferencing stage needs.
//! Every decoder has its encoder, used by round-trip tests and the simulator.
//!
//! This crate knows nothing of Velodyne packet contents or georeferencing: it
//! hands out payloads and device records, with sensor and host times.
#![deny(unsafe_code, missing_docs)]

pub mod error;
mod framing;
pub mod records;
pub mod stats;
pub mod time;

pub mod lz4_frame;
pub mod mcap;
pub mod pcap;
pub mod ros2;

pub mod csv;
pub mod detect;
pub mod gnss_fix;
pub mod mip;
pub mod nmea;
pub mod novatel;
pub mod sbet;
pub mod sbp;

pub mod live;
pub mod stream;

pub use error::{Error, Result};
pub use records::{AttitudeSample, FixPosition, FixQuality, PositionFix, TimeBase, Timestamp};
pub use stats::{FramingStats, LogSummary};
