//! Looking at point clouds: how far one cloud lies from another (or from the
//! surfaces of a scene), a rigid ICP alignment of one onto the other, and a
//! top-down quicklook raster — what `lidar-georef compare` and
//! `lidar-georef quicklook` print and draw.
//!
//! Every coordinate is f64 metres in the cloud's own frame (ENU, UTM or
//! ECEF, whatever the LAS file holds); clouds are streamed in slabs
//! (`las_io::reader::CloudReader`) so that
//! memory stays bounded by the reference cloud's k-d tree (compare) or by
//! the raster (quicklook).
//!
//! ```
//! use inspect::{DistanceAccumulator, PointTree};
//! // A reference cloud: a 10 × 10 grid at 1 m, z = 0.
//! let grid: Vec<[f64; 3]> = (0..100).map(|i| [(i % 10) as f64, (i / 10) as f64, 0.0]).collect();
//! let tree = PointTree::new(grid).unwrap();
//! let mut acc = DistanceAccumulator::new(0.05);
//! for p in [[2.0, 3.0, 0.003], [5.0, 5.0, -0.003]] {
//!     acc.push(tree.nearest(&p).1);
//! }
//! let stats = acc.finish();
//! assert_eq!(stats.count, 2);
//! assert!((stats.rms_m - 0.003).abs() < 1e-12);
//! assert!((stats.p50_m - 0.003).abs() < 1e-12);
//! ```

#![deny(unsafe_code, missing_docs)]

pub mod chart;
pub mod colormap;
pub mod compare;
mod error;
pub mod font;
pub mod icp;
pub mod nearest;
pub mod quicklook;
pub mod stats;

pub use compare::{CompareOptions, cloud_to_cloud, cloud_to_surface};
pub use error::{Error, Result};
pub use icp::{Alignment, IcpOptions, RigidTransform, align};
pub use nearest::PointTree;
pub use quicklook::{Colouring, Quicklook, QuicklookOptions, RgbImage, render_quicklook};
pub use stats::{DistanceAccumulator, DistanceReport, DistanceStats, HistogramBin};
