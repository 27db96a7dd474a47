//! The accuracy study behind `lidar-georef simulate --study` (report
//! `docs/accuracy.md`) and, in [`lidars`], the VLP-16 / LUX 4 comparison
//! behind `simulate --compare-lidars` (`docs/lidar-comparison.md`).
//!
//! Every correction of the pipeline is switched off once and measured
//! against the simulator's ground truth: each scenario is simulated, then
//! georeferenced by the product's own `convert` with and without the
//! correction, and each georeferenced point is compared with the true point
//! of its firing. Where a closed form predicts the error of the missing
//! correction, it is evaluated at the points' own geometry (ranges, firing
//! index, interpolation fraction, velocities) and set beside the measured
//! effect, the point-by-point distance between the two clouds.

#![deny(unsafe_code, missing_docs)]

mod cloud;
pub mod error;
pub mod lidars;
mod report;

pub use error::{Error, Result};

use std::path::{Path, PathBuf};
use std::time::Instant;

use error::{StepContext, io_at, read_file};
use georef::capture_scan::scan_capture;
use georef::convert::{ConvertJob, ConvertOptions, ConvertSummary, LidarInput};
use georef::rig::{ClockSource, Rig};
use georef::trajectory::{OrientationInterp, PositionInterp};
use nalgebra::Vector3;
use serde::Serialize;
use simulate::{Scene, Simulation, TruthIndex, TruthPoint};
use velodyne::{FiringAzimuth, FiringTime, Model};

use cloud::{StudyCloud, rms};

const FIGURE_EIGHT: &str = include_str!("../../../tests/fixtures/scenes/rover_figure8.toml");
const HOST_CLOCKS: &str =
    include_str!("../../../tests/fixtures/scenes/rover_figure8_host_clocks.toml");
const HEADING_SHUTTLE: &str =
    include_str!("../../../tests/fixtures/scenes/heading_bias_shuttle.toml");
const POLISHED_WALL: &str = include_str!("../../../tests/fixtures/scenes/polished_wall.toml");

/// How the study runs.
#[derive(Debug, Clone)]
pub struct StudyOptions {
    /// Working directory for the simulated sessions and clouds.
    pub work_dir: PathBuf,
    /// The report to write (Markdown); its PNG plots go beside it in
    /// `<stem>/`.
    pub report: PathBuf,
    /// Short drives and fewer sweeps (for CI).
    pub quick: bool,
}

/// One row of the report: a correction, switched off and on.
#[derive(Debug, Clone, Serialize)]
pub struct CorrectionRow {
    /// The correction.
    pub correction: String,
    /// The scenario it was measured in.
    pub scenario: String,
    /// RMS 3-D error to the true points without the correction, mm.
    pub without_mm: f64,
    /// RMS 3-D error to the true points with it, mm.
    pub with_mm: f64,
    /// RMS distance between the two clouds, point by point, mm.
    pub effect_mm: Option<f64>,
    /// The closed form's RMS prediction of that distance, mm.
    pub predicted_mm: Option<f64>,
    /// The closed form used.
    pub formula: String,
    /// Points compared.
    pub points: usize,
}

impl CorrectionRow {
    /// Whether the correction reduces the error.
    pub fn reduces_error(&self) -> bool {
        self.with_mm < self.without_mm
    }

    /// Measured effect ÷ prediction, when there is a prediction.
    pub fn agreement(&self) -> Option<f64> {
        match (self.effect_mm, self.predicted_mm) {
            (Some(e), Some(p)) if p > 0.0 => Some(e / p),
            _ => None,
        }
    }
}

/// Effect and prediction in one range bin.
#[derive(Debug, Clone, Serialize)]
pub struct RangeBin {
    /// The sweep value (rpm, speed) the bin belongs to.
    pub sweep: String,
    /// Bin centre, metres.
    pub range_m: f64,
    /// Points in the bin.
    pub points: usize,
    /// Measured effect (mean or RMS, see the table), mm.
    pub measured_mm: f64,
    /// Prediction, mm.
    pub predicted_mm: f64,
}

/// Datasheet noise: measured against propagated.
#[derive(Debug, Clone, Serialize)]
pub struct NoisePropagation {
    /// The noises, as simulated.
    pub range_sigma_m: f64,
    /// Roll and pitch σ, degrees.
    pub roll_pitch_sigma_deg: f64,
    /// Heading σ, degrees.
    pub heading_sigma_deg: f64,
    /// GNSS σ per axis, metres.
    pub gnss_sigma_m: f64,
    /// Noise-free RMS of the same drive and options (the floor), mm.
    pub floor_mm: f64,
    /// Measured RMS with the noises, mm.
    pub measured_mm: f64,
    /// Propagated RMS, mm.
    pub predicted_mm: f64,
    /// The propagated RMS of each term alone, mm: range, roll/pitch, heading, GNSS.
    pub terms_mm: [f64; 4],
    /// Points compared.
    pub points: usize,
    /// Per range bin: measured and propagated RMS.
    pub by_range: Vec<RangeBin>,
}

/// Heading calibration measured.
#[derive(Debug, Clone, Serialize)]
pub struct HeadingStudy {
    /// The IMU's simulated heading bias, degrees (the rig needs its negative).
    pub bias_deg: f64,
    /// `calibrate heading`'s estimate for the rig, degrees.
    pub estimate_deg: f64,
    /// Its standard uncertainty, degrees.
    pub sigma_deg: f64,
    /// Straight segments used.
    pub segments: usize,
    /// Both directions of travel used.
    pub both_directions: bool,
    /// RMS error of the same drive with an unbiased IMU, mm: the level the
    /// calibration must bring the cloud back to.
    pub unbiased_mm: f64,
}

/// Ghost filtering measured.
#[derive(Debug, Clone, Serialize)]
pub struct GhostStudy {
    /// Ghost returns in the cloud (the simulator's truth).
    pub ghosts: usize,
    /// Of them, removed by the filter.
    pub ghosts_removed: usize,
    /// True (non-ghost) returns in the cloud.
    pub true_points: usize,
    /// Of them, removed by the filter.
    pub true_points_removed: usize,
    /// RMS distance to the scene's surfaces before filtering, mm.
    pub rms_to_surface_before_mm: f64,
    /// After, mm.
    pub rms_to_surface_after_mm: f64,
    /// Of the true (non-ghost) returns alone, mm: the floor.
    pub rms_to_surface_true_only_mm: f64,
}

/// One way of timing the streams, and the error it leaves.
#[derive(Debug, Clone, Serialize)]
pub struct ClockMode {
    /// The mode.
    pub mode: String,
    /// RMS 3-D error to the truth, mm.
    pub rms_mm: f64,
    /// Points compared.
    pub points: usize,
}

/// Everything the study measured.
#[derive(Debug, Clone, Serialize)]
pub struct StudyResults {
    /// Short drives (CI) or the full study.
    pub quick: bool,
    /// Seconds of each simulated drive.
    pub duration_s: f64,
    /// The main table.
    pub rows: Vec<CorrectionRow>,
    /// Per-firing azimuth: mean effect against the chord, per rpm and range.
    pub azimuth_bins: Vec<RangeBin>,
    /// Per-point time: RMS effect against the prediction, per speed and range.
    pub time_bins: Vec<RangeBin>,
    /// SLERP against the linear blend: RMS effect against the exact chord, per range.
    pub interpolation_bins: Vec<RangeBin>,
    /// Mid-interval check of the thesis formula: measured effect ÷ distance
    /// for points within ±2 % of the interval's middle, and 1 − cos(α/2).
    pub interpolation_midpoint: [f64; 2],
    /// Clock synchronisation modes on free-running clocks (GPS: on GPS clocks).
    pub clock_modes: Vec<ClockMode>,
    /// Datasheet noise.
    pub noise: NoisePropagation,
    /// Heading calibration: the simulated bias and its estimate.
    pub heading: HeadingStudy,
    /// Ghosts of a polished panel and the filter along the beam.
    pub ghosts: GhostStudy,
    /// Rotor azimuth RMS error with block azimuths and with the rotor fit, degrees.
    pub rotor_fit: [f64; 2],
    /// Wall-clock seconds of the study.
    pub elapsed_s: f64,
}

/// One simulated session and its truth.
struct Session {
    name: String,
    dir: PathBuf,
    sim: Simulation,
    summary: simulate::SimulationSummary,
    truth: TruthIndex,
    rig: Rig,
}

impl Session {
    fn simulate(work: &Path, name: &str, scene: Scene) -> Result<Session> {
        let dir = work.join(name);
        let sim = Simulation::new(scene).step(|| format!("scene {name}"))?;
        let summary = sim
            .run(&dir)
            .step(|| format!("simulating {name} into {}", dir.display()))?;
        let truth_bytes = read_file(&dir.join("truth_points.bin"))?;
        let truth = TruthIndex::new(
            TruthPoint::read_all(&truth_bytes),
            &sim.lidar_calibration().rings,
        );
        let rig = Rig::load(dir.join("rig.toml"))?;
        Ok(Session {
            name: name.to_owned(),
            dir,
            sim,
            summary,
            truth,
            rig,
        })
    }

    /// `convert` of this session with `rig` and `options`, read back.
    fn convert(
        &self,
        label: &str,
        rig: &Rig,
        options: &ConvertOptions,
    ) -> Result<(ConvertSummary, StudyCloud)> {
        let bytes = read_file(&self.dir.join("session.mcap"))?;
        let navigation = georef::navigation::read_session(&bytes)?;
        let scan = scan_capture(&bytes, options.input)?;
        let out = self.dir.join(format!("{label}.las"));
        let lidar = LidarInput::Velodyne {
            bytes: &bytes,
            scan: &scan,
            options: options.clone(),
        };
        let summary = ConvertJob::new(lidar, &navigation, rig, &out)
            .run()
            .step(|| format!("{}: convert {label}", self.name))?;
        let cloud = StudyCloud::read(&out)?;
        Ok((summary, cloud))
    }

    /// Seconds since the simulation's start of a GPS time.
    fn tau(&self, gps_s: f64) -> f64 {
        gps_s - self.sim.start_gps_s()
    }
}

/// A reference cloud (every correction on) tied to the truth.
struct Reference<'s> {
    cloud: StudyCloud,
    truth: Vec<Option<&'s TruthPoint>>,
}

impl<'s> Reference<'s> {
    fn new(session: &'s Session, cloud: StudyCloud, tolerance_s: f64) -> Result<Reference<'s>> {
        let truth = cloud.match_truth(&session.truth, tolerance_s);
        let matched = truth.iter().filter(|t| t.is_some()).count();
        if matched < cloud.len() * 99 / 100 || matched == 0 {
            return Err(Error::Unusable {
                found: format!(
                    "{}: only {matched} of {} points matched a true firing",
                    session.name,
                    cloud.len()
                ),
            });
        }
        Ok(Reference { cloud, truth })
    }

    /// RMS error to the truth, mm.
    fn rms_error_mm(&self) -> f64 {
        rms((0..self.cloud.len())
            .filter_map(|i| self.truth[i].map(|t| (self.cloud.xyz[i] - t.position).norm())))
            * 1e3
    }
}

/// A closed form evaluated at one point: (reference index, its truth) → metres.
type PointPrediction<'a> = dyn Fn(usize, &TruthPoint) -> f64 + 'a;

/// A cloud without one correction, paired point by point with the reference.
struct Variant<'r, 's> {
    reference: &'r Reference<'s>,
    cloud: StudyCloud,
    /// For each reference point, its index in `cloud`.
    pairs: Vec<Option<usize>>,
}

impl<'r, 's> Variant<'r, 's> {
    fn new(reference: &'r Reference<'s>, cloud: StudyCloud) -> Result<Variant<'r, 's>> {
        let pairs = reference
            .cloud
            .align_to(&cloud)
            .step(|| "pairing with the reference".to_owned())?;
        Ok(Variant {
            reference,
            cloud,
            pairs,
        })
    }

    /// Reference points with a partner and a truth: (reference index, partner index, truth).
    fn paired(&self) -> impl Iterator<Item = (usize, usize, &'s TruthPoint)> + '_ {
        (0..self.reference.cloud.len()).filter_map(|i| {
            let j = self.pairs[i]?;
            let t = self.reference.truth[i]?;
            Some((i, j, t))
        })
    }

    fn rms_error_mm(&self) -> f64 {
        rms(self
            .paired()
            .map(|(_, j, t)| (self.cloud.xyz[j] - t.position).norm()))
            * 1e3
    }

    /// Distance between partner points, metres.
    fn effect(&self, i: usize, j: usize) -> f64 {
        (self.cloud.xyz[j] - self.reference.cloud.xyz[i]).norm()
    }

    /// A report row from per-point predictions (metres; `None` = no formula).
    fn row(
        &self,
        correction: &str,
        scenario: &str,
        formula: &str,
        predict: Option<&PointPrediction<'_>>,
    ) -> CorrectionRow {
        let pairs: Vec<(usize, usize, &TruthPoint)> = self.paired().collect();
        CorrectionRow {
            correction: correction.to_owned(),
            scenario: scenario.to_owned(),
            without_mm: self.rms_error_mm(),
            with_mm: self.reference.rms_error_mm(),
            effect_mm: predict
                .is_some()
                .then(|| rms(pairs.iter().map(|&(i, j, _)| self.effect(i, j))) * 1e3),
            predicted_mm: predict.map(|f| rms(pairs.iter().map(|&(i, _, t)| f(i, t))) * 1e3),
            formula: formula.to_owned(),
            points: pairs.len(),
        }
    }
}

fn figure_eight(quick: bool) -> Result<Scene> {
    let mut scene = Scene::from_toml_str(FIGURE_EIGHT)?;
    scene.duration_s = if quick { 1.0 } else { 8.0 };
    Ok(scene)
}

fn base_options() -> ConvertOptions {
    ConvertOptions {
        orientation: OrientationInterp::Slerp,
        position: PositionInterp::CubicHermite,
        ..ConvertOptions::default()
    }
}

/// Distance of a world point from the LiDAR's spin axis at its firing, metres.
fn spin_axis_distance(session: &Session, t: &TruthPoint) -> f64 {
    let (origin, q) = session.sim.true_lidar_pose(session.tau(t.time_gps_s));
    let axis = q * Vector3::z();
    let d = t.position - origin;
    (d - axis * d.dot(&axis)).norm()
}

/// Range bins: centres and half-widths, metres.
const BINS: [(f64, f64); 4] = [(5.0, 1.0), (10.0, 1.0), (20.0, 2.0), (40.0, 4.0)];

fn bin_of(range_m: f64) -> Option<usize> {
    BINS.iter().position(|&(c, w)| (range_m - c).abs() <= w)
}

/// Runs the whole study and writes the report.
pub fn run(options: &StudyOptions) -> Result<StudyResults> {
    let started = Instant::now();
    let work = &options.work_dir;
    std::fs::create_dir_all(work).map_err(io_at(work))?;
    let quick = options.quick;
    let base = figure_eight(quick)?;
    let duration_s = base.duration_s;
    let mut rows = Vec::new();
    let mut azimuth_bins = Vec::new();
    let mut time_bins = Vec::new();
    let timing = Model::Vlp16.timing();

    // Per-firing azimuth and rotor fit, at several rotor speeds.
    let rpms: &[f64] = if quick {
        &[600.0]
    } else {
        &[300.0, 600.0, 1200.0]
    };
    let rotor_fit = rotor_azimuth_errors()?;
    for &rpm in rpms {
        let mut scene = base.clone();
        scene.lidar.rpm = rpm;
        let session = Session::simulate(work, &format!("azimuth_{rpm:.0}rpm"), scene)?;
        let (_, cloud) = session.convert("reference", &session.rig, &base_options())?;
        let reference = Reference::new(&session, cloud, 2e-6)?;
        let omega = rpm / 60.0 * std::f64::consts::TAU;
        let chord = |t: &TruthPoint| {
            let k = f64::from(t.laser % 16);
            let alpha = omega * k * timing.firing_us * 1e-6;
            spin_axis_distance(&session, t) * (2.0 * (1.0 - alpha.cos())).sqrt()
        };
        let (_, cloud) = session.convert(
            "per_sequence",
            &session.rig,
            &ConvertOptions {
                firing_azimuth: FiringAzimuth::PerSequence,
                ..base_options()
            },
        )?;
        let variant = Variant::new(&reference, cloud)?;
        rows.push(variant.row(
            "Per-firing azimuth",
            &format!("figure-eight 5 m/s, VLP-16 {rpm:.0} rpm"),
            "r·√(2(1−cos α)), α = 2πf·k·2.304 µs",
            Some(&|_, t| chord(t)),
        ));
        let mut sums = vec![(0usize, 0.0, 0.0); BINS.len()];
        for (i, j, t) in variant.paired() {
            if let Some(b) = bin_of(reference.cloud.range_m(i)) {
                sums[b].0 += 1;
                sums[b].1 += variant.effect(i, j);
                sums[b].2 += chord(t);
            }
        }
        for (b, &(n, e, p)) in sums.iter().enumerate() {
            if n > 0 {
                azimuth_bins.push(RangeBin {
                    sweep: format!("{rpm:.0} rpm"),
                    range_m: BINS[b].0,
                    points: n,
                    measured_mm: e / n as f64 * 1e3,
                    predicted_mm: p / n as f64 * 1e3,
                });
            }
        }
        if rpm == 600.0 {
            // Block azimuths as rounded (0.01°) against the rotor fit.
            let (_, cloud) = session.convert(
                "blocks",
                &session.rig,
                &ConvertOptions {
                    firing_azimuth: FiringAzimuth::Blocks,
                    ..base_options()
                },
            )?;
            let variant = Variant::new(&reference, cloud)?;
            let sigma = (0.01f64).to_radians() / 12f64.sqrt();
            rows.push(variant.row(
                "Rotor fit over 5 packets (vs 0.01° block azimuths)",
                "figure-eight 5 m/s, VLP-16 600 rpm",
                "r·σ, σ = 0.01°/√12 (uniform rounding)",
                Some(&|_, t| spin_axis_distance(&session, t) * sigma),
            ));
        }
        let _ = std::fs::remove_dir_all(&session.dir);
    }

    // Per-point time, at several speeds.
    let speeds: &[f64] = if quick { &[5.0] } else { &[2.0, 5.0, 10.0] };
    for &speed in speeds {
        let mut scene = base.clone();
        scene.motion.speed_m_s = speed;
        let session = Session::simulate(work, &format!("time_{speed:.0}mps"), scene)?;
        let (_, cloud) = session.convert("reference", &session.rig, &base_options())?;
        let reference = Reference::new(&session, cloud, 2e-6)?;
        let (_, cloud) = session.convert(
            "per_packet",
            &session.rig,
            &ConvertOptions {
                firing_time: FiringTime::PerPacket,
                ..base_options()
            },
        )?;
        let variant = Variant::new(&reference, cloud)?;
        let point_velocity = |t: &TruthPoint| -> f64 {
            let tau = session.tau(t.time_gps_s);
            let pose = session.sim.true_pose(tau);
            let omega = pose.orientation * session.sim.trajectory().angular_rate_flu(tau);
            (pose.velocity + omega.cross(&(t.position - pose.position))).norm()
        };
        let dt = |i: usize| -> f64 {
            let j = variant.pairs[i].unwrap_or(i);
            reference.cloud.time_gps_s[i] - variant.cloud.time_gps_s[j]
        };
        rows.push(variant.row(
            "Per-point time",
            &format!("figure-eight {speed:.0} m/s, VLP-16 600 rpm"),
            "|v + ω×w|·Δt (Δt: firing after its packet's stamp)",
            Some(&|i, t| point_velocity(t) * dt(i)),
        ));
        let mut sums = vec![(0usize, 0.0, 0.0); BINS.len()];
        for (i, j, t) in variant.paired() {
            if let Some(b) = bin_of(reference.cloud.range_m(i)) {
                sums[b].0 += 1;
                sums[b].1 += variant.effect(i, j).powi(2);
                sums[b].2 += (point_velocity(t) * dt(i)).powi(2);
            }
        }
        for (b, &(n, e, p)) in sums.iter().enumerate() {
            if n > 0 {
                time_bins.push(RangeBin {
                    sweep: format!("{speed:.0} m/s"),
                    range_m: BINS[b].0,
                    points: n,
                    measured_mm: (e / n as f64).sqrt() * 1e3,
                    predicted_mm: (p / n as f64).sqrt() * 1e3,
                });
            }
        }
        let _ = std::fs::remove_dir_all(&session.dir);
    }

    // Lever arms and boresight, on a LiDAR mounted slightly askew.
    let mut scene = base.clone();
    let true_mount = [0.4, -0.3, 1.2];
    scene.rig.lidar.mount_rpy_deg = true_mount;
    scene.measured.lidar_mount_rpy_deg = Some([0.0; 3]);
    let session = Session::simulate(work, "rig", scene)?;
    let mut true_rig = session.rig.clone();
    true_rig.lidar.mount_rpy_deg = true_mount;
    let (_, cloud) = session.convert("reference", &true_rig, &base_options())?;
    let reference = Reference::new(&session, cloud, 2e-6)?;
    {
        let mut rig = true_rig.clone();
        let arm = Vector3::from(rig.gnss.antenna_lever_arm_m);
        rig.gnss.antenna_lever_arm_m = [0.0; 3];
        let (_, cloud) = session.convert("no_antenna_arm", &rig, &base_options())?;
        let variant = Variant::new(&reference, cloud)?;
        rows.push(variant.row(
            "Antenna lever arm",
            &format!("figure-eight 5 m/s, arm {:.3} m", arm.norm()),
            "|l| (the arm, rotated with the vehicle)",
            Some(&|_, _| arm.norm()),
        ));
        let mut rig = true_rig.clone();
        let arm = Vector3::from(rig.lidar.lever_arm_m);
        rig.lidar.lever_arm_m = [0.0; 3];
        let (_, cloud) = session.convert("no_lidar_arm", &rig, &base_options())?;
        let variant = Variant::new(&reference, cloud)?;
        rows.push(variant.row(
            "LiDAR lever arm",
            &format!("figure-eight 5 m/s, arm {:.3} m", arm.norm()),
            "|l| (the arm, rotated with the vehicle)",
            Some(&|_, _| arm.norm()),
        ));
        let mount = true_rig.lidar.mount_rotation();
        let arm = Vector3::from(true_rig.lidar.lever_arm_m);
        let theta = mount.angle();
        let (_, cloud) = session.convert("no_boresight", &session.rig, &base_options())?;
        let variant = Variant::new(&reference, cloud)?;
        let chord = |t: &TruthPoint| -> f64 {
            let pose = session.sim.true_pose(session.tau(t.time_gps_s));
            let p_vehicle = pose.orientation.inverse() * (t.position - pose.position);
            let p_lidar = mount.inverse() * (p_vehicle - arm);
            (mount * p_lidar - p_lidar).norm()
        };
        rows.push(variant.row(
            "Boresight",
            &format!(
                "figure-eight 5 m/s, mount rpy [{}, {}, {}]° ({:.2}°)",
                true_mount[0],
                true_mount[1],
                true_mount[2],
                theta.to_degrees()
            ),
            "2·sin(θ/2)·d⊥ ≈ d·θ",
            Some(&|_, t| chord(t)),
        ));
    }
    let _ = std::fs::remove_dir_all(&session.dir);

    // SLERP against the seed's linear blend: a vehicle turning at 2π rad/s
    // (the thesis's "wheel drops off an edge" rate) with the IMU at 50 Hz.
    let mut scene = base.clone();
    let radius = 0.8;
    let imu_rate = 50.0;
    scene.motion.speed_m_s = 5.0;
    scene.motion.path = simulate::scene::PathConfig::Circle {
        start_m: [0.0, 0.0, 0.0],
        heading_deg: 0.0,
        radius_m: radius,
        clockwise: false,
    };
    scene.imu.rate_hz = imu_rate;
    scene.gnss.rate_hz = 20.0;
    scene.duration_s = if quick { 1.0 } else { 3.0 };
    let session = Session::simulate(work, "spin", scene)?;
    let (_, cloud) = session.convert("reference", &session.rig, &base_options())?;
    let reference = Reference::new(&session, cloud, 2e-6)?;
    let (_, cloud) = session.convert(
        "linear_blend",
        &session.rig,
        &ConvertOptions {
            orientation: OrientationInterp::LinearBlendOfRotatedPoints,
            ..base_options()
        },
    )?;
    let variant = Variant::new(&reference, cloud)?;
    // The blend of a point rotated by both samples lies on the chord: at
    // fraction t of an interval turning by α, |(1−t) + t·e^{iα} − e^{itα}|
    // times the point's distance h from the turn's axis (d·(1 − cos(α/2))
    // at t = ½, the thesis's formula).
    let geometry = |t: &TruthPoint| -> (f64, f64, f64) {
        let tau = session.tau(t.time_gps_s);
        let pose = session.sim.true_pose(tau);
        let omega = pose.orientation * session.sim.trajectory().angular_rate_flu(tau);
        let alpha = omega.z.abs() / imu_rate;
        let w = t.position - pose.position;
        let h = w.x.hypot(w.y);
        let frac = (tau * imu_rate).rem_euclid(1.0);
        (h, alpha, frac)
    };
    let blend_chord = |t: &TruthPoint| -> f64 {
        let (h, alpha, f) = geometry(t);
        let re = (1.0 - f) + f * alpha.cos() - (f * alpha).cos();
        let im = f * alpha.sin() - (f * alpha).sin();
        h * re.hypot(im)
    };
    rows.push(variant.row(
        "SLERP (vs linear blend of rotated points)",
        &format!(
            "circle r = {radius} m at 5 m/s ({:.2} rad/s), IMU {imu_rate:.0} Hz",
            5.0 / radius
        ),
        "h·|(1−t)+t·e^{iα}−e^{itα}|; h·(1−cos(α/2)) at t=½",
        Some(&|_, t| blend_chord(t)),
    ));
    let mut interpolation_bins = Vec::new();
    let mut sums = vec![(0usize, 0.0, 0.0); BINS.len()];
    let (mut mid_measured, mut mid_formula, mut mid_n) = (0.0, 0.0, 0usize);
    for (i, j, t) in variant.paired() {
        let (h, alpha, f) = geometry(t);
        if let Some(b) = bin_of(h) {
            sums[b].0 += 1;
            sums[b].1 += variant.effect(i, j).powi(2);
            sums[b].2 += blend_chord(t).powi(2);
        }
        if (f - 0.5).abs() < 0.02 && h > 5.0 {
            mid_measured += variant.effect(i, j) / h;
            mid_formula += 1.0 - (alpha / 2.0).cos();
            mid_n += 1;
        }
    }
    for (b, &(n, e, p)) in sums.iter().enumerate() {
        if n > 0 {
            interpolation_bins.push(RangeBin {
                sweep: format!("IMU {imu_rate:.0} Hz"),
                range_m: BINS[b].0,
                points: n,
                measured_mm: (e / n as f64).sqrt() * 1e3,
                predicted_mm: (p / n as f64).sqrt() * 1e3,
            });
        }
    }
    let interpolation_midpoint = if mid_n > 0 {
        [mid_measured / mid_n as f64, mid_formula / mid_n as f64]
    } else {
        [0.0, 0.0]
    };
    let _ = std::fs::remove_dir_all(&session.dir);

    // Clock synchronisation: free-running sensor clocks received by the host
    // with latency and jitter.
    let mut scene = Scene::from_toml_str(HOST_CLOCKS)?;
    scene.duration_s = base.duration_s.max(2.0);
    let session = Session::simulate(work, "clocks", scene)?;
    let (_, cloud) = session.convert("olson", &session.rig, &base_options())?;
    // Synchronised times are within tens of µs of the truth (one laser
    // fires every 55.3 µs).
    let reference = Reference::new(&session, cloud, 2.5e-5)?;
    let mut clock_modes = Vec::new();
    for (label, source, what) in [
        (
            "sensor_clocks",
            ClockSource::Gps,
            (
                "Clock sync: Olson (vs none: sensor clocks taken as GPS)",
                "none: each sensor's own clock taken as GPS time",
            ),
        ),
        (
            "receive_times",
            ClockSource::Receive,
            (
                "Clock sync: Olson (vs host receive stamps)",
                "host-stamp: each message at its host receive time",
            ),
        ),
    ] {
        let mut rig = session.rig.clone();
        rig.time.lidar = source;
        rig.time.imu = source;
        rig.time.gnss = source;
        rig.time.lidar_offset_s = 0.0;
        rig.time.imu_offset_s = 0.0;
        let (_, cloud) = session.convert(label, &rig, &base_options())?;
        let variant = Variant::new(&reference, cloud)?;
        clock_modes.push(ClockMode {
            mode: what.1.into(),
            rms_mm: variant.rms_error_mm(),
            points: variant.paired().count(),
        });
        rows.push(variant.row(
            what.0,
            "figure-eight 5 m/s; clocks +0.25 s/+30 ppm, −0.7 s/−20 ppm, +0.13 s/+10 ppm; latency with jitter",
            "—",
            None,
        ));
    }
    clock_modes.push(ClockMode {
        mode: "Olson: passive synchronisation of each clock to the host receive times".into(),
        rms_mm: reference.rms_error_mm(),
        points: reference.cloud.len(),
    });
    let _ = std::fs::remove_dir_all(&session.dir);

    // Heading calibration: the IMU's heading biased by 3°, estimated from
    // the GNSS course over ground of a shuttle drive.
    let (heading_row, heading) = heading_study(work, quick)?;
    rows.push(heading_row);

    // Ghosts of a polished panel, removed by the filter along the beam.
    let (ghost_row, ghosts) = ghost_study(work)?;
    rows.push(ghost_row);

    // Datasheet noise, propagated.
    let noise = noise_study(work, &base, options)?;

    // The GPS-clock reference of the figure-eight, for the clock rows.
    let session = Session::simulate(work, "gps_clocks", base.clone())?;
    let (_, cloud) = session.convert("reference", &session.rig, &base_options())?;
    let gps = Reference::new(&session, cloud, 2e-6)?;
    clock_modes.push(ClockMode {
        mode: "GPS/PPS: every clock disciplined to GPS time (figure-eight, same drive)".into(),
        rms_mm: gps.rms_error_mm(),
        points: gps.cloud.len(),
    });
    report::top_view(&session, &gps, options, "top_view_noise_free")?;
    let _ = std::fs::remove_dir_all(&session.dir);

    let results = StudyResults {
        quick,
        duration_s,
        rows,
        azimuth_bins,
        time_bins,
        interpolation_bins,
        interpolation_midpoint,
        clock_modes,
        noise,
        heading,
        ghosts,
        rotor_fit,
        elapsed_s: started.elapsed().as_secs_f64(),
    };
    report::write(&results, options)?;
    Ok(results)
}

/// The shuttle with a 3° heading bias: the estimate from its IMU and GNSS
/// alone (LiDAR off, the whole drive), then a LiDAR stretch of the same drive
/// georeferenced with the rig's 0° and with the estimate.
fn heading_study(work: &Path, quick: bool) -> Result<(CorrectionRow, HeadingStudy)> {
    use georef::heading_calibration::{HeadingCalibrationOptions, estimate_heading_offset};
    let scene = Scene::from_toml_str(HEADING_SHUTTLE)?;
    let bias_deg = scene.imu.heading_bias_deg;
    let session = Session::simulate(work, "heading_navigation", scene.clone())?;
    let navigation =
        georef::navigation::read_session(&read_file(&session.dir.join("session.mcap"))?)?;
    let estimate = estimate_heading_offset(
        &navigation.attitudes,
        &navigation.positions,
        &HeadingCalibrationOptions {
            imu_mount_rpy_deg: session.rig.imu.mount_rpy_deg,
            antenna_lever_arm_m: session.rig.gnss.antenna_lever_arm_m,
            ..HeadingCalibrationOptions::default()
        },
    )?;
    let _ = std::fs::remove_dir_all(&session.dir);

    let mut scene = scene;
    scene.lidar.enabled = true;
    scene.duration_s = if quick { 1.0 } else { 4.0 };
    // The same drive with an unbiased IMU, rigged right.
    let mut unbiased_scene = scene.clone();
    unbiased_scene.imu.heading_bias_deg = 0.0;
    unbiased_scene.rig.imu.heading_offset_deg = 0.0;
    unbiased_scene.measured.heading_offset_deg = Some(0.0);
    let unbiased = Session::simulate(work, "heading_unbiased", unbiased_scene)?;
    let (_, cloud) = unbiased.convert("unbiased", &unbiased.rig, &base_options())?;
    let unbiased_mm = Reference::new(&unbiased, cloud, 2e-6)?.rms_error_mm();
    let _ = std::fs::remove_dir_all(&unbiased.dir);
    let session = Session::simulate(work, "heading", scene)?;
    let mut calibrated = session.rig.clone();
    calibrated.imu.heading_offset_deg = estimate.heading_offset_deg;
    let (_, cloud) = session.convert("calibrated", &calibrated, &base_options())?;
    let reference = Reference::new(&session, cloud, 2e-6)?;
    let (_, cloud) = session.convert("uncalibrated", &session.rig, &base_options())?;
    let variant = Variant::new(&reference, cloud)?;
    // The fix holds the antenna: a heading error δ turns every point about
    // the vertical through the antenna, by the chord 2·sin(δ/2)·h.
    let chord = |t: &TruthPoint| -> f64 {
        let antenna = session.sim.true_antenna_position(session.tau(t.time_gps_s));
        let w = t.position - antenna;
        2.0 * (bias_deg.to_radians() / 2.0).sin().abs() * w.x.hypot(w.y)
    };
    let row = variant.row(
        "Heading calibration (`calibrate heading`)",
        &format!(
            "shuttle at 6 m/s, IMU heading biased {bias_deg}°, estimate {:.3}° ± {:.3}°",
            estimate.heading_offset_deg, estimate.sigma_deg
        ),
        "2·sin(δ/2)·h, h: horizontal distance from the antenna",
        Some(&|_, t| chord(t)),
    );
    let _ = std::fs::remove_dir_all(&session.dir);
    Ok((
        row,
        HeadingStudy {
            bias_deg,
            estimate_deg: estimate.heading_offset_deg,
            sigma_deg: estimate.sigma_deg,
            segments: estimate.segments.len(),
            both_directions: estimate.both_directions,
            unbiased_mm,
        },
    ))
}

/// The polished panel: ghosts behind it (the simulator knows which returns
/// are ghosts), removed by `filter --ghosts`; errors as distances to the
/// scene's surfaces (a ghost is where the sensor says, far from any).
fn ghost_study(work: &Path) -> Result<(CorrectionRow, GhostStudy)> {
    let scene = Scene::from_toml_str(POLISHED_WALL)?;
    let session = Session::simulate(work, "ghosts", scene)?;
    let (_, cloud) = session.convert("unfiltered", &session.rig, &base_options())?;
    let unfiltered = session.dir.join("unfiltered.las");
    let filtered = session.dir.join("filtered.las");
    let config = clean::FilterConfig {
        ghosts: Some(clean::GhostConfig::default()),
        ..clean::FilterConfig::default()
    };
    clean::filter_file(
        &unfiltered,
        &filtered,
        &config,
        &clean::TileOptions::default(),
        &|_, _| {},
    )?;
    let kept = StudyCloud::read(&filtered)?;
    let world = session.sim.world();
    let surface_rms =
        |c: &StudyCloud| rms(c.xyz.iter().map(|p| world.distance_to_nearest(p))) * 1e3;
    let count = |c: &StudyCloud| -> (usize, usize) {
        let truth = c.match_truth(&session.truth, 2e-6);
        let ghosts = truth.iter().flatten().filter(|t| t.ghost).count();
        (ghosts, truth.iter().flatten().count() - ghosts)
    };
    let (ghosts, true_points) = count(&cloud);
    let true_only = rms(cloud
        .match_truth(&session.truth, 2e-6)
        .iter()
        .zip(&cloud.xyz)
        .filter(|(t, _)| t.is_some_and(|t| !t.ghost))
        .map(|(_, p)| world.distance_to_nearest(p)))
        * 1e3;
    let (ghosts_left, true_left) = count(&kept);
    let study = GhostStudy {
        ghosts,
        ghosts_removed: ghosts - ghosts_left,
        true_points,
        true_points_removed: true_points - true_left,
        rms_to_surface_before_mm: surface_rms(&cloud),
        rms_to_surface_after_mm: surface_rms(&kept),
        rms_to_surface_true_only_mm: true_only,
    };
    let row = CorrectionRow {
        correction: "Outlier filtering (ghosts along the beam)".into(),
        scenario: format!(
            "polished panel: {} ghosts, {:.1} % removed; {:.3} % of true points removed \
             (errors: RMS distance to the scene's surfaces)",
            study.ghosts,
            100.0 * study.ghosts_removed as f64 / study.ghosts.max(1) as f64,
            100.0 * study.true_points_removed as f64 / study.true_points.max(1) as f64
        ),
        without_mm: study.rms_to_surface_before_mm,
        with_mm: study.rms_to_surface_after_mm,
        effect_mm: None,
        predicted_mm: None,
        formula: "—".into(),
        points: cloud.len(),
    };
    let _ = std::fs::remove_dir_all(&session.dir);
    Ok((row, study))
}

/// RMS error of the firings' rotor azimuths, degrees, decoded from the
/// 0.01° block azimuths and from the rotor fit: packets of a rotor at 600 rpm
/// encoded with the exact azimuth of every firing known (the LAS file's 1 mm
/// would hide the difference, so this is measured on the decoder's output).
fn rotor_azimuth_errors() -> Result<[f64; 2]> {
    use velodyne::encode::{Echo, Rotor, encode_rotation};
    use velodyne::{Calibration, DataPacket, Decoder, DecoderConfig, PointBatch, ReturnMode};
    let rotor = Rotor {
        azimuth_at_zero_deg: 10.0,
        rpm: 600.0,
    };
    let mut exact = Vec::new();
    let packets = encode_rotation(
        Model::Vlp16,
        &Calibration::builtin(Model::Vlp16),
        ReturnMode::Strongest,
        rotor,
        2_000_000.0,
        150,
        |g| {
            exact.push(g.rotor_azimuth_deg);
            [
                Some(Echo {
                    range_m: 20.0,
                    reflectivity: 9,
                }),
                None,
            ]
        },
    );
    let views = packets
        .iter()
        .map(|p| DataPacket::from_bytes(p))
        .collect::<std::result::Result<Vec<_>, _>>()?;
    let mut out = [0.0; 2];
    for (slot, firing_azimuth) in [FiringAzimuth::Blocks, FiringAzimuth::Rotor]
        .into_iter()
        .enumerate()
    {
        let decoder = Decoder::new(
            Model::Vlp16,
            DecoderConfig {
                firing_azimuth,
                ..DecoderConfig::default()
            },
        );
        let mut batch = PointBatch::default();
        for k in 0..views.len() {
            decoder.decode_in_context(&views, k, 0.0, &mut batch)?;
        }
        if batch.len() != exact.len() {
            return Err(Error::Unusable {
                found: format!(
                    "rotor study: {} points for {} firings",
                    batch.len(),
                    exact.len()
                ),
            });
        }
        // The first and last packets' fits are one-sided.
        let per_packet = exact.len() / views.len();
        let errors = (2 * per_packet..exact.len() - 2 * per_packet).map(|i| {
            (f64::from(batch.azimuth_deg[i]) - exact[i] + 540.0).rem_euclid(360.0) - 180.0
        });
        out[slot] = rms(errors);
    }
    Ok(out)
}

/// The figure-eight with the datasheet noises: measured RMS against the
/// RMS propagated from them.
fn noise_study(work: &Path, base: &Scene, study: &StudyOptions) -> Result<NoisePropagation> {
    let quick = study.quick;
    let (sigma_r, sigma_rp_deg, sigma_h_deg, sigma_g) = (0.03, 0.25, 0.8, 0.02);
    let options = ConvertOptions {
        position: PositionInterp::Linear,
        ..base_options()
    };
    let mut scene = base.clone();
    scene.duration_s = if quick { 2.0 } else { 10.0 };
    // The floor: the same drive and options without noise.
    let session = Session::simulate(work, "noise_floor", scene.clone())?;
    let (_, cloud) = session.convert("reference", &session.rig, &options)?;
    let floor = Reference::new(&session, cloud, 2e-6)?;
    let floor_mm = floor.rms_error_mm();
    let _ = std::fs::remove_dir_all(&session.dir);

    scene.lidar.range_noise_m = sigma_r;
    scene.imu.roll_pitch_noise_deg = sigma_rp_deg;
    scene.imu.heading_noise_deg = sigma_h_deg;
    scene.gnss.horizontal_noise_m = sigma_g;
    scene.gnss.vertical_noise_m = sigma_g;
    let session = Session::simulate(work, "noise", scene)?;
    let (_, cloud) = session.convert("reference", &session.rig, &options)?;
    let noisy = Reference::new(&session, cloud, 2e-6)?;
    // Per point: range noise along the beam; attitude noise δφ turns the
    // point about the antenna (the fix is where the antenna is): roll about
    // the body x axis, pitch about body y, heading about the vertical, each
    // moving the point by |axis × w|·δ, w = point − antenna; GNSS noise moves
    // it as it is. SLERP and the linear position blend weigh two independent
    // samples by (1−t, t): variance × ((1−t)² + t²), 2/3 on average.
    let (rp, h) = (sigma_rp_deg.to_radians(), sigma_h_deg.to_radians());
    let blend = 2.0 / 3.0;
    let mut terms = [0.0f64; 4];
    let mut total = 0.0;
    let mut n = 0usize;
    let mut bins = vec![(0usize, 0.0, 0.0); BINS.len()];
    for i in 0..noisy.cloud.len() {
        let Some(t) = noisy.truth[i] else { continue };
        let tau = session.tau(t.time_gps_s);
        let pose = session.sim.true_pose(tau);
        let antenna = session.sim.true_antenna_position(tau);
        let w = t.position - antenna;
        let x_b = pose.orientation * Vector3::x();
        let y_b = pose.orientation * Vector3::y();
        let z = Vector3::z();
        let v_range = sigma_r * sigma_r;
        let v_rp = blend * rp * rp * (x_b.cross(&w).norm_squared() + y_b.cross(&w).norm_squared());
        let v_h = blend * h * h * z.cross(&w).norm_squared();
        let v_g = blend * 3.0 * sigma_g * sigma_g;
        let floor_sq = (floor_mm * 1e-3).powi(2);
        let v = v_range + v_rp + v_h + v_g + floor_sq;
        terms[0] += v_range;
        terms[1] += v_rp;
        terms[2] += v_h;
        terms[3] += v_g;
        total += v;
        n += 1;
        let e2 = (noisy.cloud.xyz[i] - t.position).norm_squared();
        let (origin, _) = session.sim.true_lidar_pose(tau);
        if let Some(b) = bin_of((t.position - origin).norm()) {
            bins[b].0 += 1;
            bins[b].1 += e2;
            bins[b].2 += v;
        }
    }
    if n == 0 {
        return Err(Error::Unusable {
            found: "noise study: no point matched its truth".into(),
        });
    }
    let by_range = bins
        .iter()
        .enumerate()
        .filter(|(_, b)| b.0 > 0)
        .map(|(k, &(m, e, p))| RangeBin {
            sweep: "datasheet noise".into(),
            range_m: BINS[k].0,
            points: m,
            measured_mm: (e / m as f64).sqrt() * 1e3,
            predicted_mm: (p / m as f64).sqrt() * 1e3,
        })
        .collect();
    let result = NoisePropagation {
        range_sigma_m: sigma_r,
        roll_pitch_sigma_deg: sigma_rp_deg,
        heading_sigma_deg: sigma_h_deg,
        gnss_sigma_m: sigma_g,
        floor_mm,
        measured_mm: noisy.rms_error_mm(),
        predicted_mm: (total / n as f64).sqrt() * 1e3,
        terms_mm: terms.map(|t| (t / n as f64).sqrt() * 1e3),
        points: n,
        by_range,
    };
    report::top_view(&session, &noisy, study, "top_view_noise")?;
    let _ = std::fs::remove_dir_all(&session.dir);
    Ok(result)
}
