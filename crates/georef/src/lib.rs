//! Georeferencing: time mapping, trajectories, frames, geodesy, the rig
//! file and the pipeline; clouds are written with [`las_io`].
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

pub use error::{Error, Result};
pub use las_io;
