//! Georeferencing: time mapping, trajectories, frames, geodesy, the
//! pipeline and LAS/LAZ output.
#![deny(unsafe_code, missing_docs)]
