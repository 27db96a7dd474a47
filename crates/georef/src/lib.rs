//! Georeferencing: time mapping, trajectories, frames, geodesy, the rig
//! file and the pipeline; clouds are written with [`las_io`].
//!
//! The jobs' entry points are re-exported here: [`Rig`] (the rig file),
//! [`load_navigation`] (attitude and fixes from a session or logs),
//! [`scan_capture`] (what a Velodyne capture holds), [`ConvertJob`]
//! (georeference a LiDAR input into a cloud) and [`DecodeJob`] (a cloud in
//! the sensor frame). The `lidar-georef` crate's documentation shows a
//! whole conversion embedded in a program.
#![deny(unsafe_code, missing_docs)]

pub mod capture_scan;
pub mod clock_sync;
pub mod convert;
pub mod error;
pub mod geodesy;
pub mod heading_calibration;
pub mod ibeo;
pub mod ibeo_cloud;
pub mod ibeo_convert;
pub mod ibeo_input;
pub mod live;
pub mod navigation;
pub mod navigation_input;
pub mod pipeline;
pub mod points;
pub mod rig;
pub mod sensor_cloud;
pub mod time_sync;
pub mod trajectory;
pub mod velodyne;
pub mod velodyne_input;

pub use capture_scan::{CaptureScan, scan_capture};
pub use convert::{ConvertJob, ConvertSummary, LidarInput, VelodyneConvertOptions};
pub use error::{Error, Result};
pub use las_io;
pub use navigation::Navigation;
pub use navigation_input::{
    LogOpener, NavigationSettings, NavigationSource, ReadWholeFile, load_navigation,
};
pub use rig::Rig;
pub use sensor_cloud::DecodeJob;
