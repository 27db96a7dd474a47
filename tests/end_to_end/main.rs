//! End-to-end tests of the lidar-georef binary.
