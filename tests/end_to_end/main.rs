//! End-to-end tests of the lidar-georef binary: one test binary, one module
//! per area. Shared captures are read from ../shared/data beside the
//! checkout; files in tests/fixtures are made by the project itself.

mod accuracy;
mod calibrate;
mod clean;
mod convert;
mod decode;
mod fixtures;
mod hostile;
mod ibeo;
mod lux;
mod peers;
mod reference_pcd;
mod support;

mod compare;
mod info;
mod record;
mod simulate;
mod study;
