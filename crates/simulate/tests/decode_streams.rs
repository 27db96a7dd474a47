//! The simulated streams decode back, with the project's decoders, to the
//! truth within the formats' quantisation.

use std::path::Path;

use nalgebra::Vector3;
use sensors::mip::{MipFramer, MipRecords};
use sensors::pcap::{Capture, PortFilter};
use sensors::sbp::{SbpFramer, SbpNavMessage, SbpRecords};
use sensors::{FixPosition, FixQuality, PositionFix};
use simulate::{Scene, Simulation, TruthPoint};
use velodyne::{DataPacket, Decoder, DecoderConfig, Model, PointBatch};

fn fixture(name: &str) -> String {
    let path = format!(
        "{}/../../tests/fixtures/scenes/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// A parked vehicle among surfaces within 30 m, with a tilted, turned,
/// offset LiDAR so that every step of the frame chain matters.
const STATIC_SCENE: &str = r#"
seed = 3
duration_s = 0.3
[origin]
llh = [48.1, 11.5, 520.0]
[time]
gps_week = 2300
start_tow_s = 302433.25
[ground]
height_m = -0.3
[[boxes]]
center_m = [12.0, 6.0, 3.0]
size_m = [6.0, 4.0, 6.0]
yaw_deg = 25.0
[[boxes]]
center_m = [-9.0, -4.0, 2.0]
size_m = [3.0, 8.0, 4.0]
[[cylinders]]
base_center_m = [3.0, -5.0, -0.3]
radius_m = 0.2
height_m = 5.0
[[planes]]
point_m = [0.0, 15.0, 2.0]
normal = [0.2, -1.0, 0.4]
half_extents_m = [10.0, 3.0]
[motion]
path = { kind = "static", position_m = [1.0, 2.0, 0.0], heading_deg = 30.0 }
[lidar]
rpm = 600.0
[rig.lidar]
mount_rpy_deg = [1.5, -2.0, 90.0]
lever_arm_m = [0.4, -0.1, 1.6]
"#;

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

fn decode_pcap(path: &Path, time_base_s: f64) -> PointBatch {
    let bytes = std::fs::read(path).unwrap();
    let capture = Capture::new(&bytes).unwrap();
    let payloads: Vec<Vec<u8>> = capture
        .udp_datagrams(PortFilter::destination([2368]))
        .map(|d| d.unwrap().payload.into_owned())
        .collect();
    let packets: Vec<&DataPacket> = payloads
        .iter()
        .map(|p| DataPacket::from_bytes(p).unwrap())
        .collect();
    let decoder = Decoder::new(Model::Vlp16, DecoderConfig::default());
    let mut batch = PointBatch::default();
    for i in 0..packets.len() {
        decoder
            .decode_in_context(&packets, i, time_base_s, &mut batch)
            .unwrap();
    }
    batch
}

#[test]
fn static_lidar_points_lie_on_the_scene() {
    let scene = Scene::from_toml_str(STATIC_SCENE).unwrap();
    let sim = Simulation::new(scene).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let summary = sim.run(dir.path()).unwrap();
    let truth = TruthPoint::read_all(&std::fs::read(dir.path().join("truth_points.bin")).unwrap());
    assert_eq!(truth.len() as u64, summary.lidar_returns);
    // Every truth point lies exactly on the surface it names.
    for t in &truth {
        let d = sim
            .world()
            .distance_to_surface(t.surface, &t.position)
            .unwrap();
        assert!(d < 1e-6, "truth point {t:?} is {d} m off its surface");
    }

    let batch = decode_pcap(&dir.path().join("lidar.pcap"), sim.utc_hour_start_gps_s());
    assert_eq!(
        batch.len(),
        truth.len(),
        "every return decodes to one point"
    );

    // Laser of each ring, and the truth of each laser sorted by time.
    let cal = sim.lidar_calibration();
    let mut laser_of_ring = [0usize; 16];
    for (laser, &ring) in cal.rings.iter().enumerate() {
        laser_of_ring[ring as usize] = laser;
    }
    let mut by_laser: Vec<Vec<&TruthPoint>> = vec![Vec::new(); 16];
    for t in &truth {
        by_laser[t.laser as usize].push(t);
    }
    let (lidar_position, lidar_q) = sim.true_lidar_pose(0.0);
    let mut to_surface = Vec::new();
    let mut to_truth = Vec::new();
    let mut worst_time = 0.0f64;
    for p in batch.iter() {
        let local = Vector3::new(f64::from(p.x), f64::from(p.y), f64::from(p.z));
        let world = lidar_position + lidar_q * local;
        to_surface.push(sim.world().distance_to_nearest(&world));
        let list = &by_laser[laser_of_ring[p.ring as usize]];
        let i = list.partition_point(|t| t.time_gps_s < p.time_s);
        let nearest = [i.wrapping_sub(1), i]
            .into_iter()
            .filter_map(|j| list.get(j))
            .min_by(|a, b| {
                (a.time_gps_s - p.time_s)
                    .abs()
                    .total_cmp(&(b.time_gps_s - p.time_s).abs())
            })
            .unwrap();
        worst_time = worst_time.max((nearest.time_gps_s - p.time_s).abs());
        to_truth.push((world - nearest.position).norm());
    }
    let (rs, rt) = (rms(&to_surface), rms(&to_truth));
    let max_t = to_truth.iter().copied().fold(0.0, f64::max);
    eprintln!(
        "{} points: RMS to surface {:.3} mm, to truth {:.3} mm (max {:.3} mm), worst time {:.3} µs",
        batch.len(),
        rs * 1e3,
        rt * 1e3,
        max_t * 1e3,
        worst_time * 1e6
    );
    // Firing times decode to the true GPS times (f64 at 1.4e9 s: 0.24 µs steps).
    assert!(worst_time < 1e-6, "{worst_time}");
    assert!(rs <= 0.002, "RMS point-to-surface {rs}");
    assert!(rt <= 0.002, "RMS point-to-truth {rt}");
    assert!(max_t < 0.01, "max point-to-truth {max_t}");
}

#[test]
fn dual_return_mode_decodes_one_point_per_echo() {
    let text = STATIC_SCENE
        .replace("rpm = 600.0", "rpm = 900.0\nreturn_mode = \"dual\"")
        .replace("duration_s = 0.3", "duration_s = 0.1");
    let sim = Simulation::new(Scene::from_toml_str(&text).unwrap()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let summary = sim.run(dir.path()).unwrap();
    // Dual packets hold 6 firing sequences: half the single-return period.
    assert_eq!(summary.lidar_data_packets, (0.1e6 / (6.0 * 110.592)) as u64);
    let batch = decode_pcap(&dir.path().join("lidar.pcap"), sim.utc_hour_start_gps_s());
    assert_eq!(batch.len() as u64, summary.lidar_returns);
}

#[test]
fn mip_attitude_decodes_to_the_true_imu_attitude() {
    // The rover, with the IMU mounted upside down and turned (the thesis's mount).
    let text = fixture("rover_figure8.toml").replacen(
        "[rig.imu]\nformat = \"mip\"\nmount_rpy_deg = [0.0, 0.0, 0.0]",
        "[rig.imu]\nformat = \"mip\"\nmount_rpy_deg = [180.0, 0.0, 90.0]",
        1,
    );
    assert!(text.contains("[180.0, 0.0, 90.0]"));
    let text = text.replace(
        "[motion]\n",
        "[motion]\nvibration = { roll_amplitude_deg = 2.0, pitch_amplitude_deg = 1.0 }\n",
    );
    let sim = Simulation::new(Scene::from_toml_str(&text).unwrap()).unwrap();
    let imu = sim.simulate_imu().unwrap();
    assert_eq!(imu.len(), 200);
    let bytes: Vec<u8> = imu.iter().flat_map(|m| m.bytes.clone()).collect();
    let mut records = MipRecords::new();
    let mut n = 0;
    let mut worst = 0.0f64;
    for packet in MipFramer::new(&bytes) {
        let r = records.decode_packet(&packet, None);
        let att = r.attitude.expect("every packet has a timed attitude");
        let tau = att.time.seconds - sim.start_gps_s();
        assert!((tau - n as f64 * 0.01).abs() < 1e-6, "sample {n} at {tau}");
        let truth = sim.true_imu_orientation(tau);
        worst = worst.max(att.orientation.angle_to(&truth));
        n += 1;
    }
    assert_eq!(n, 200);
    eprintln!("MIP: worst attitude error {:.2e} rad", worst);
    // f32 radians: ≤ 2.4e-7 rad per angle.
    assert!(worst < 1e-6, "{worst}");
}

fn sbp_fixes(bytes: &[u8]) -> Vec<PositionFix> {
    let mut records = SbpRecords::new();
    let mut fixes = Vec::new();
    for frame in SbpFramer::new(bytes) {
        let msg = SbpNavMessage::decode(&frame).unwrap().unwrap();
        records.push(&msg, None, &mut |f| fixes.push(f));
    }
    records.finish(&mut |f| fixes.push(f));
    fixes
}

#[test]
fn sbp_positions_decode_to_the_true_antenna() {
    let sim =
        Simulation::new(Scene::from_toml_str(&fixture("rover_figure8.toml")).unwrap()).unwrap();
    let gnss = sim.simulate_gnss().unwrap();
    assert_eq!(gnss.epochs, 20);
    let bytes: Vec<u8> = gnss.frames.iter().flat_map(|m| m.bytes.clone()).collect();
    let fixes = sbp_fixes(&bytes);
    assert_eq!(fixes.len(), 40, "one baseline and one LLH fix per epoch");
    let base = georef::geodesy::LocalTangentPlane::new(georef::geodesy::Geodetic::from_llh(
        sim.scene().rig.gnss.base_llh.unwrap(),
    ));
    let origin = georef::geodesy::LocalTangentPlane::new(georef::geodesy::Geodetic::from_llh(
        sim.scene().origin.llh,
    ));
    let (mut worst_baseline, mut worst_llh, mut worst_vel) = (0.0f64, 0.0f64, 0.0f64);
    for f in &fixes {
        assert_eq!(f.quality, FixQuality::RtkFixed);
        let tau = f.time.seconds - sim.start_gps_s();
        assert!(
            ((tau * 10.0).round() - tau * 10.0).abs() < 1e-6,
            "epochs on 100 ms: {tau}"
        );
        let antenna = sim.true_antenna_position(tau);
        match f.position {
            FixPosition::BaselineNed {
                north_m,
                east_m,
                down_m,
            } => {
                let t = base.ecef_to_enu(&origin.enu_to_ecef(&antenna));
                let e = Vector3::new(east_m - t.x, north_m - t.y, -down_m - t.z);
                worst_baseline = worst_baseline.max(e.abs().max());
            }
            FixPosition::Geodetic {
                lat_deg,
                lon_deg,
                height_m,
            } => {
                let p = origin
                    .geodetic_to_enu(&georef::geodesy::Geodetic::new(lat_deg, lon_deg, height_m));
                worst_llh = worst_llh.max((p - antenna).norm());
            }
        }
        let v = f.velocity_ned_m_s.expect("VEL_NED of the same epoch");
        let h = 1e-4;
        let tv =
            (sim.true_antenna_position(tau + h) - sim.true_antenna_position(tau - h)) / (2.0 * h);
        // At τ = 0 the eight switches loops: the yaw rate flips sign, so the
        // lever arm's share of the antenna velocity jumps and has no value
        // at that instant; compare elsewhere.
        if tau > 1e-9 {
            worst_vel = worst_vel.max((Vector3::new(v.y, v.x, -v.z) - tv).abs().max());
        }
    }
    eprintln!(
        "SBP: baseline {:.3} mm/axis, LLH {:.2e} m, velocity {:.3} mm/s",
        worst_baseline * 1e3,
        worst_llh,
        worst_vel * 1e3
    );
    assert!(worst_baseline <= 0.5e-3 + 1e-6, "{worst_baseline}");
    assert!(worst_llh < 1e-6, "{worst_llh}");
    assert!(worst_vel <= 0.5e-3 + 1e-4, "{worst_vel}");
}

#[test]
fn gnss_dropouts_and_clock_offsets() {
    let text = fixture("rover_figure8.toml").replace(
        "[gnss]\nrate_hz = 10.0",
        "[gnss]\nrate_hz = 10.0\ndropouts = [\n  { start_s = 0.5, end_s = 0.8 },\n  { start_s = 1.2, end_s = 1.5, fix = \"float\", extra_noise_m = 0.1 },\n]",
    ) + "\n[clocks.imu]\noffset_s = 0.004\nlatency_s = 0.002\njitter_mean_s = 0.001\n";
    let sim = Simulation::new(Scene::from_toml_str(&text).unwrap()).unwrap();
    let gnss = sim.simulate_gnss().unwrap();
    assert_eq!(gnss.epochs, 20);
    assert_eq!(gnss.epochs_with_fix, 17, "0.5, 0.6, 0.7 have no fix");
    let bytes: Vec<u8> = gnss.frames.iter().flat_map(|m| m.bytes.clone()).collect();
    let fixes = sbp_fixes(&bytes);
    let float = fixes
        .iter()
        .filter(|f| f.quality == FixQuality::RtkFloat)
        .count();
    assert_eq!(float, 6, "1.2, 1.3, 1.4: baseline and LLH");
    assert_eq!(fixes.len(), 34);

    // The IMU clock runs 4 ms ahead: a stamp t describes the truth at t − 4 ms,
    // and the host receives it ≥ 2 ms (latency + jitter) after the true sample.
    let imu = sim.simulate_imu().unwrap();
    let bytes: Vec<u8> = imu.iter().flat_map(|m| m.bytes.clone()).collect();
    let mut records = MipRecords::new();
    let start_unix_ns = (sim.start_gps_s() + sensors::time::GPS_EPOCH_UNIX_S as f64 - 18.0) * 1e9;
    for (packet, m) in MipFramer::new(&bytes).zip(&imu) {
        let att = records.decode_packet(&packet, None).attitude.unwrap();
        let tau = att.time.seconds - sim.start_gps_s() - 0.004;
        assert!(att.orientation.angle_to(&sim.true_imu_orientation(tau)) < 1e-6);
        let true_tau = m.true_time_gps_s - sim.start_gps_s();
        assert!((true_tau - tau).abs() < 1e-6);
        let latency = (m.host_receive_ns as f64 - start_unix_ns) * 1e-9 - true_tau;
        assert!((0.002 - 1e-6..0.05).contains(&latency), "latency {latency}");
    }
}
