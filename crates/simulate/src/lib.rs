//! Synthetic sensor logs with ground truth, for tests and accuracy studies.
//!
//! A [`Scene`] (TOML) describes a world of exact surfaces (ground or height
//! field, boxes, vertical cylinders, bounded planes at any angle), the
//! vehicle's motion (static, line, circle, figure-eight, waypoints; optional
//! roll/pitch vibration), the sensors (VLP-16, MIP IMU, SBP RTK GNSS) with
//! their rates, noises, clocks and transport latencies, the true rig and
//! what the user measured of it. A [`Simulation`] casts every laser firing
//! against the world at its exact firing time from the exact pose at that
//! time, and encodes every stream with the project's own encoders (velodyne,
//! sensors). It writes `lidar.pcap`, `imu.mip`, `gnss.sbp`, `session.mcap`,
//! `rig.toml` and the truth: `truth.toml`, `truth.sbet`, `truth_points.bin`
//! and a copy of the scene.
//!
//! Frames and times follow DESIGN §3: world ENU metres at `origin.llh`,
//! vehicle FLU, rotations `[roll, pitch, yaw]` R = Rz·Ry·Rx sensor → vehicle,
//! GPS seconds; LiDAR counters are µs past the UTC hour (GPS − leap seconds).
//! The simulation is deterministic for a given seed (SplitMix64).
//!
//! ```
//! let text = std::fs::read_to_string(concat!(env!("CARGO_MANIFEST_DIR"),
//!     "/../../tests/fixtures/scenes/short_straight.toml")).unwrap();
//! let mut scene = simulate::Scene::from_toml_str(&text).unwrap();
//! scene.duration_s = 0.05;
//! let dir = tempfile::tempdir().unwrap();
//! let summary = simulate::Simulation::new(scene).unwrap().run(dir.path()).unwrap();
//! assert!(summary.lidar_returns > 0);
//! assert!(dir.path().join("truth_points.bin").exists());
//! ```
#![deny(unsafe_code, missing_docs)]

pub mod clock;
pub mod error;
pub mod motion;
pub mod rng;
pub mod scene;
pub mod simulation;
pub mod truth_index;
pub mod world;

pub use error::{Error, Result};
pub use motion::{Pose, Trajectory};
pub use scene::Scene;
pub use simulation::{
    LidarLogs, SimulatedLogs, Simulation, SimulationSummary, TimedMessage, TruthFile, TruthPoint,
};
pub use truth_index::TruthIndex;
pub use world::{Hit, Ray, World};
