//! Cleaning georeferenced point clouds: statistical and radius outlier
//! removal on a sorted-cell grid, ghost points along the beam (returns far behind a
//! surface that the same laser saw a moment before), voxel decimation, and
//! range / intensity / time / class selection — in memory
//! ([`filter_points`], per-point [`Verdict`]s) or on a LAS/LAZ file tile by
//! tile with bounded memory and the same answer ([`filter_file`]).
//!
//! Coordinates are f64 metres in the cloud's own frame; times are seconds
//! (GPS seconds for the clouds `convert` writes); ranges are metres.
//!
//! ```
//! use clean::{FilterConfig, PointColumns, StatisticalConfig, Verdict, filter_points};
//! let mut xyz: Vec<[f64; 3]> = (0..400).map(|i| [(i % 20) as f64 * 0.05, (i / 20) as f64 * 0.05, 0.0]).collect();
//! xyz.push([0.5, 0.5, 3.0]); // floating 3 m above the plane
//! let config = FilterConfig {
//!     statistical: Some(StatisticalConfig { k: 8, n_sigma: 3.0 }),
//!     ..FilterConfig::default()
//! };
//! let out = filter_points(&PointColumns { xyz: &xyz, ..Default::default() }, &config).unwrap();
//! assert_eq!(out.verdicts[400], Verdict::Statistical);
//! assert_eq!(out.summary.statistical, 1);
//! ```

#![deny(unsafe_code, missing_docs)]

pub mod cell_grid;
pub mod config;
mod error;
pub mod file;
pub mod ghost;
mod memory;
pub mod neighbours;
pub mod verdict;
pub mod voxel;

pub use config::{
    CLASS_HIGH_NOISE, CLASS_LOW_NOISE, FilterConfig, GhostConfig, NoiseAction, RadiusConfig,
    StatisticalConfig, VoxelConfig, VoxelMode,
};
pub use error::{Error, Result};
pub use file::{Stage, TileOptions, classify_file, filter_file, write_filtered};
pub use ghost::GhostStream;
pub use memory::{FilterOutcome, PointColumns, filter_points};
pub use verdict::{FilterSummary, Verdict};
