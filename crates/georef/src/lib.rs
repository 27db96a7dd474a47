//! Georeferencing: time mapping, trajectories, frames, geodesy, the rig
//! file, the pipeline and LAS/LAZ output.
#![deny(unsafe_code, missing_docs)]

pub mod geodesy;
pub mod las_output;
pub mod rig;
