//! `lidar-georef`: georeferenced point clouds from mobile-mapping sensor logs.
//!
//! This crate only re-exports the workspace's libraries so that a user can
//! depend on one crate:
//!
//! - [`velodyne`]: zero-copy Velodyne packet views, models, calibration, timing
//!   and sensor-frame points.
//! - [`ibeo`]: the Ibeo LUX / SICK LD-MRS protocol (framing, scans,
//!   encoders, sensor-frame points).
//! - [`sensors`]: containers (pcap, pcapng, MCAP) and device protocols (MIP,
//!   SBP, NovAtel, NMEA, SBET, CSV).
//! - [`las_io`]: LAS/LAZ reading and writing (extra bytes, the record
//!   packer, the writer, the checked reader).
//! - [`georef`]: time synchronisation, trajectories, frames, geodesy and the
//!   georeferencing pipeline.
#![deny(unsafe_code, missing_docs)]

pub use georef;
pub use ibeo;
pub use las_io;
pub use sensors;
pub use velodyne;
