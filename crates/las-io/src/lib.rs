//! LAS 1.4 / LAZ clouds, at the lowest layer (nothing of sensors or
//! georeferencing): point format 6 records packed by hand
//! ([`packer`]), named extra bytes ([`extra_bytes`]), LASzip chunks
//! compressed in parallel (`laz_sink`), the one-pass [`writer`], and a
//! [`reader`] whose every open goes through the [`header`] check: each size
//! and count the header, its VLRs and the LAZ chunk table declare is
//! checked against the file's length before anything is allocated from it.
//!
//! ```
//! use las_io::packer::CloudPoints;
//! use las_io::reader::CloudReader;
//! use las_io::writer::{CloudOptions, CloudWriter};
//! let dir = tempfile::tempdir().unwrap();
//! let path = dir.path().join("two.laz");
//! let mut points = CloudPoints::default();
//! for i in 0..2 {
//!     points.x.push(1.0 + f64::from(i)); points.y.push(2.0); points.z.push(3.0);
//!     points.time_s.push(1.3e9); points.intensity.push(256);
//!     points.return_number.push(1); points.number_of_returns.push(1);
//!     points.classification.push(0); points.scan_angle_deg.push(0.0);
//!     points.user_data.push(0); points.point_source_id.push(0);
//! }
//! let options = CloudOptions { extra: vec![], ..CloudOptions::default() };
//! let mut writer = CloudWriter::create(&path, options).unwrap();
//! writer.write(&points).unwrap();
//! assert_eq!(writer.finish().unwrap().points, 2);
//! let mut reader = CloudReader::open(&path).unwrap();
//! assert_eq!(reader.info().points, 2);
//! let mut xyz = Vec::new();
//! assert_eq!(reader.read_xyz(10, &mut xyz).unwrap(), 2);
//! assert_eq!(xyz[1], [2.0, 2.0, 3.0]);
//! ```
#![deny(unsafe_code, missing_docs)]

pub mod error;
pub mod extra_bytes;
pub mod header;
mod laz_sink;
pub mod packer;
pub mod reader;
pub mod writer;

pub use error::{Error, Result};
