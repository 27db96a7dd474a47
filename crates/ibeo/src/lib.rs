//! Ibeo LUX (and SICK LD-MRS) Ethernet protocol: zero-copy message views,
//! a resynchronising framer for `.idc` files and live TCP streams, scan
//! data 0x2202, errors/warnings 0x2030, vehicle state 0x2805, encoders for
//! all of them, and scans as sensor-frame points with per-point time.
//!
//! The message header is big-endian; the LUX payloads are little-endian
//! (see [`raw`]). Sensor frame: x forward, y left, z up (ISO 8855, the same
//! as REP-103), angles positive to the left.
//!
//! ```
//! use ibeo::{MessageReader, PointConfig, LuxPointBatch, scan_points};
//!
//! let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
//!     "/../../tests/fixtures/ibeo/ldmrs_scan_2202_139pts.idc")).unwrap();
//! let mut batch = LuxPointBatch::default();
//! for msg in MessageReader::new(&bytes) {
//!     if let Ok(scan) = msg.scan() {
//!         scan_points(&scan, &PointConfig::default(), &mut batch);
//!     }
//! }
//! assert_eq!(batch.len(), 139);
//! assert!(batch.range_m.iter().all(|r| (1.19..1.53).contains(r)));
//! ```
#![deny(unsafe_code, missing_docs)]

pub mod encode;
pub mod error;
pub mod framing;
pub mod message;
pub mod ntp;
pub mod points;
pub mod raw;
pub mod scan;
pub mod status;

pub use error::{Error, Result};
pub use framing::{FramingCounts, MessageReader, StreamFramer};
pub use message::{Message, Payload, data_type};
pub use ntp::NtpTime;
pub use points::{LayerOrder, LuxPointBatch, PointConfig, PointCounts, point_time_s, scan_points};
pub use scan::{MirrorSide, PointFlags, Scan, ScanFields, ScanFlags, ScanPoint, ScannerStatus};
pub use status::{ErrorWarning, VehicleState};
