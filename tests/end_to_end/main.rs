//! End-to-end tests of the lidar-georef binary: one test binary, one module
//! per area. Every file they read is in tests/fixtures: real captures and
//! logs (their sources and licences in tests/fixtures/PROVENANCE.md) and
//! files the project made itself.

mod accuracy;
mod calibrate;
mod clean;
mod convert;
mod decode;
mod fixtures;
mod hostile;
mod hostile_clouds;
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
