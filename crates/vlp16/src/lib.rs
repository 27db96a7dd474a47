//! Velodyne packets: zero-copy views, models, calibration, timing, points.
#![deny(unsafe_code, missing_docs)]
