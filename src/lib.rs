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
//!
//! Embedding the whole job — load a rig, load the navigation, open a
//! LiDAR input, convert it to a cloud with a progress callback:
//!
//! ```
//! # fn main() -> Result<(), Box<dyn std::error::Error>> {
//! use std::sync::atomic::{AtomicU64, Ordering};
//!
//! use lidar_georef::georef::{
//!     ConvertJob, LidarInput, NavigationSettings, NavigationSource, ReadWholeFile, Rig,
//!     VelodyneConvertOptions, load_navigation, scan_capture,
//! };
//! # let dir = tempfile::tempdir()?;
//! # let scene = simulate::Scene::from_toml_str(include_str!(
//! #     "../tests/fixtures/scenes/short_straight.toml"
//! # ))?;
//! # simulate::Simulation::new(scene)?.run(dir.path())?;
//! # let drive = dir.path();
//! // A drive recorded by `lidar-georef record` (here simulated): the rig
//! // file and the MCAP session with the LiDAR, IMU and GNSS streams.
//! let rig = Rig::load(drive.join("rig.toml"))?;
//! let session = drive.join("session.mcap");
//! let settings = NavigationSettings::from_rig(&rig, None);
//! let navigation = load_navigation(NavigationSource::Session(&session), &settings, &ReadWholeFile)?;
//!
//! let bytes = std::fs::read(&session)?;
//! let scan = scan_capture(&bytes, Default::default())?;
//! let lidar = LidarInput::Velodyne {
//!     bytes: &bytes,
//!     scan: &scan,
//!     options: VelodyneConvertOptions::default(),
//! };
//! // Bytes of the input read so far, for a progress bar.
//! let read = AtomicU64::new(0);
//! let progress = |done: u64| read.store(done, Ordering::Relaxed);
//! let cloud = drive.join("cloud.laz");
//! let summary = ConvertJob::new(lidar, &navigation, &rig, &cloud)
//!     .progress(&progress)
//!     .run()?;
//!
//! assert!(summary.cloud.points > 10_000);
//! assert!(read.load(Ordering::Relaxed) > 0);
//! assert!(cloud.exists());
//! # Ok(()) }
//! ```
#![deny(unsafe_code, missing_docs)]

pub use georef;
pub use ibeo;
pub use las_io;
pub use sensors;
pub use velodyne;
