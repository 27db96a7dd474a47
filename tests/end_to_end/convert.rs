//! `lidar-georef convert` on a static vehicle in the shipped room capture:
//! every link of the chain (boresight, LiDAR lever arm, attitude, antenna
//! lever arm, RTK baseline from a base, output CRS) against its closed form.

use std::path::Path;

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use sensors::mip::{DESC_SET_SENSOR, MipData, MipPacketBuilder};
use sensors::records::{attitude_from_ned_frd_euler, ned_frd_euler_from_attitude};
use sensors::sbp::{MsgBaselineNed, MsgGpsTime, SbpNavMessage};

use crate::support::{fixture, json_stdout, read_cloud, run, temp_dir};

/// GPS seconds of the room capture's first packet (2024-05-17T10:15:30Z + 18 s).
const CAPTURE_GPS_S: f64 = 1_715_940_930.0 - 315_964_800.0 + 18.0;

/// The vehicle: where it stands and how it is turned.
struct StaticRig {
    vrp_enu: Vector3<f64>,
    attitude: UnitQuaternion<f64>,
    lidar_mount_rpy_deg: [f64; 3],
    lidar_lever_m: Vector3<f64>,
    antenna_lever_m: Vector3<f64>,
}

impl StaticRig {
    fn example() -> StaticRig {
        StaticRig {
            vrp_enu: Vector3::new(10.0, 20.0, 1.0),
            // Heading 30° clockwise from north, pitch 2° nose up, roll −1°.
            attitude: attitude_from_ned_frd_euler(
                (-1.0f64).to_radians(),
                2.0f64.to_radians(),
                30.0f64.to_radians(),
            ),
            lidar_mount_rpy_deg: [0.0, 0.0, 90.0],
            lidar_lever_m: Vector3::new(0.5, 0.0, 1.5),
            antenna_lever_m: Vector3::new(-0.3, 0.2, 1.8),
        }
    }

    fn rig_toml(&self, crs: &str) -> String {
        let m = self.lidar_mount_rpy_deg;
        let l = self.lidar_lever_m;
        let a = self.antenna_lever_m;
        format!(
            "[lidar]\nmodel = \"VLP-16\"\nmount_rpy_deg = [{}, {}, {}]\nlever_arm_m = [{}, {}, {}]\nmin_range_m = 0.5\n\
             max_range_m = 130.0\n\n[imu]\nformat = \"mip\"\n\n[gnss]\nformat = \"sbp\"\nposition = \"baseline\"\n\
             base_llh = [50.0755, 14.4378, 250.0]\nantenna_lever_arm_m = [{}, {}, {}]\nrequire_fix = \"rtk-fixed\"\n\n\
             [time]\nleap_seconds = 18\n\n[output]\ncrs = \"{crs}\"\n",
            m[0], m[1], m[2], l.x, l.y, l.z, a.x, a.y, a.z
        )
    }

    /// MIP: Euler angles and GPS correlation timestamp at 100 Hz around the capture.
    fn imu_log(&self) -> Vec<u8> {
        let (roll, pitch, yaw) = ned_frd_euler_from_attitude(&self.attitude);
        let mut out = Vec::new();
        for i in -100..=100 {
            let t = CAPTURE_GPS_S + f64::from(i) * 0.01;
            let (week, tow) = sensors::time::week_tow_from_gps_seconds(t);
            let mut packet = MipPacketBuilder::new(DESC_SET_SENSOR);
            packet
                .push(&MipData::SensorEuler {
                    roll: roll as f32,
                    pitch: pitch as f32,
                    yaw: yaw as f32,
                })
                .unwrap()
                .push(&MipData::SensorGpsTimestamp {
                    tow_s: tow,
                    week: week as u16,
                    flags: 0x1F,
                })
                .unwrap();
            out.extend(packet.finish());
        }
        out
    }

    /// SBP: GPS_TIME and an RTK-fixed BASELINE_NED of the antenna at 50 Hz.
    fn gnss_log(&self) -> Vec<u8> {
        // The base is the ENU origin, so the baseline is the antenna's ENU.
        let antenna = self.vrp_enu + self.attitude * self.antenna_lever_m;
        let mut out = Vec::new();
        for i in -50..=50 {
            let t = CAPTURE_GPS_S + f64::from(i) * 0.02;
            let (week, tow) = sensors::time::week_tow_from_gps_seconds(t);
            let tow_ms = (tow * 1000.0).round() as u32;
            let time = MsgGpsTime {
                sender_id: None,
                wn: week as u16,
                tow: tow_ms,
                ns_residual: 0,
                flags: 1,
            };
            out.extend(SbpNavMessage::GpsTime(time).encode_frame(0x42).unwrap());
            let baseline = MsgBaselineNed {
                sender_id: None,
                tow: tow_ms,
                n: (antenna.y * 1000.0).round() as i32,
                e: (antenna.x * 1000.0).round() as i32,
                d: (-antenna.z * 1000.0).round() as i32,
                h_accuracy: 10,
                v_accuracy: 15,
                n_sats: 14,
                flags: 4,
            };
            out.extend(
                SbpNavMessage::BaselineNed(baseline)
                    .encode_frame(0x42)
                    .unwrap(),
            );
        }
        out
    }
}

/// Runs `convert --rig RIG --lidar L --imu I --gnss G -o OUT EXTRA...`.
fn convert_files(
    rig: &Path,
    lidar: &Path,
    imu: &Path,
    gnss: &Path,
    out: &Path,
    extra: &[&str],
) -> std::process::Output {
    let mut args = vec![
        "convert",
        "--rig",
        rig.to_str().unwrap(),
        "--lidar",
        lidar.to_str().unwrap(),
    ];
    args.extend([
        "--imu",
        imu.to_str().unwrap(),
        "--gnss",
        gnss.to_str().unwrap(),
        "-o",
        out.to_str().unwrap(),
    ]);
    args.extend_from_slice(extra);
    run(&args)
}

#[test]
fn static_vehicle_points_follow_every_link_of_the_chain() {
    let rig = StaticRig::example();
    let dir = temp_dir();
    let (rig_path, imu, gnss) = (
        dir.path().join("rig.toml"),
        dir.path().join("imu.mip"),
        dir.path().join("gnss.sbp"),
    );
    std::fs::write(&rig_path, rig.rig_toml("enu")).unwrap();
    std::fs::write(&imu, rig.imu_log()).unwrap();
    std::fs::write(&gnss, rig.gnss_log()).unwrap();
    let sensor = dir.path().join("sensor.las");
    let world = dir.path().join("world.las");
    let trajectory = dir.path().join("trajectory.csv");
    let capture = fixture("vlp16_room.pcap");
    json_stdout(&run(&[
        "decode",
        capture.to_str().unwrap(),
        "-o",
        sensor.to_str().unwrap(),
        "--min-range",
        "0.5",
        "--json",
    ]));
    let extra = ["--trajectory-out", trajectory.to_str().unwrap(), "--json"];
    let s = json_stdout(&convert_files(
        &rig_path, &capture, &imu, &gnss, &world, &extra,
    ));
    assert_eq!(s["time"]["lidar_hour_from"], "gprmc");
    assert_eq!(s["dropped"]["no_pose_outside_trajectory"], 0, "{s}");
    let (_, sensor_points) = read_cloud(&sensor);
    let (header, world_points) = read_cloud(&world);
    assert_eq!(sensor_points.len(), world_points.len());
    assert!(header.has_wkt_crs());
    assert_eq!(header.gps_time_type(), las::GpsTimeType::Standard);
    let mount = Rotation3::from_euler_angles(0.0, 0.0, 90.0f64.to_radians());
    let mut worst = 0.0f64;
    for (p, w) in sensor_points.iter().zip(&world_points) {
        assert_eq!(p.gps_time, w.gps_time);
        let expected =
            rig.vrp_enu + rig.attitude * (mount * Vector3::new(p.x, p.y, p.z) + rig.lidar_lever_m);
        let err = (expected - Vector3::new(w.x, w.y, w.z)).norm();
        worst = worst.max(err);
    }
    // Both files quantise to 1 mm (±0.5 mm per axis), the baseline to 1 mm,
    // MIP Euler angles are f32.
    assert!(worst < 2.5e-3, "worst {worst} m");
    let csv = std::fs::read_to_string(&trajectory).unwrap();
    let header_line = csv.lines().next().unwrap();
    assert_eq!(
        header_line,
        "time_gps_s,lat_deg,lon_deg,height_m,east_m,north_m,up_m,roll_deg,pitch_deg,yaw_deg,fix"
    );
    let row: Vec<f64> = csv
        .lines()
        .nth(5)
        .unwrap()
        .split(',')
        .take(10)
        .map(|v| v.parse().unwrap())
        .collect();
    assert!(
        (row[4] - 10.0).abs() < 2e-3 && (row[5] - 20.0).abs() < 2e-3 && (row[6] - 1.0).abs() < 2e-3,
        "{row:?}"
    );
    assert!(
        (row[9] - 30.0).abs() < 1e-4 && (row[8] - 2.0).abs() < 1e-4 && (row[7] + 1.0).abs() < 1e-4
    );
}

#[test]
fn utm_and_ecef_outputs_are_the_enu_points_reprojected() {
    let rig = StaticRig::example();
    let dir = temp_dir();
    let (imu, gnss) = (dir.path().join("imu.mip"), dir.path().join("gnss.sbp"));
    std::fs::write(&imu, rig.imu_log()).unwrap();
    std::fs::write(&gnss, rig.gnss_log()).unwrap();
    let capture = fixture("vlp16_room.pcap");
    let mut clouds = Vec::new();
    for crs in ["enu", "utm", "ecef"] {
        let rig_path = dir.path().join(format!("rig-{crs}.toml"));
        std::fs::write(&rig_path, rig.rig_toml(crs)).unwrap();
        let out = dir.path().join(format!("{crs}.laz"));
        let s = json_stdout(&convert_files(
            &rig_path,
            &capture,
            &imu,
            &gnss,
            &out,
            &["--json"],
        ));
        if crs == "utm" {
            assert_eq!(s["crs"], "utm 33N (EPSG:32633)");
        }
        let (header, points) = read_cloud(&out);
        let wkt = String::from_utf8(header.get_wkt_crs_bytes().unwrap().to_vec()).unwrap();
        match crs {
            "utm" => assert!(wkt.contains("\"EPSG\",\"32633\"")),
            "ecef" => assert!(wkt.contains("\"EPSG\",\"4978\"")),
            _ => assert!(wkt.starts_with("LOCAL_CS")),
        }
        clouds.push(points);
    }
    let plane = georef::geodesy::LocalTangentPlane::new(georef::geodesy::Geodetic::new(
        50.0755, 14.4378, 250.0,
    ));
    let zone = georef::geodesy::UtmZone::new(33, georef::geodesy::Hemisphere::North).unwrap();
    for i in (0..clouds[0].len()).step_by(97) {
        let enu = Vector3::new(clouds[0][i].x, clouds[0][i].y, clouds[0][i].z);
        let ecef = plane.enu_to_ecef(&enu);
        let e = &clouds[2][i];
        assert!((ecef - Vector3::new(e.x, e.y, e.z)).norm() < 1.5e-3);
        let g = plane.enu_to_geodetic(&enu);
        let u = zone.forward(g.lat_deg, g.lon_deg).unwrap();
        let p = &clouds[1][i];
        assert!(
            (u.easting_m - p.x).abs() < 1e-3
                && (u.northing_m - p.y).abs() < 1e-3
                && (g.height_m - p.z).abs() < 1e-3
        );
    }
}

#[test]
fn points_outside_the_trajectory_are_dropped_and_counted() {
    let rig = StaticRig::example();
    let dir = temp_dir();
    let (rig_path, imu, gnss) = (
        dir.path().join("rig.toml"),
        dir.path().join("imu.mip"),
        dir.path().join("gnss.sbp"),
    );
    std::fs::write(&rig_path, rig.rig_toml("enu")).unwrap();
    // The IMU log ends 50 ms into the 100 ms capture; the last fix with an
    // attitude (to rotate the antenna lever arm) is at 40 ms.
    let full = rig.imu_log();
    let packet_len = full.len() / 201;
    std::fs::write(&imu, &full[..packet_len * 106]).unwrap();
    std::fs::write(&gnss, rig.gnss_log()).unwrap();
    let out = dir.path().join("cut.las");
    let capture = fixture("vlp16_room.pcap");
    let s = json_stdout(&convert_files(
        &rig_path,
        &capture,
        &imu,
        &gnss,
        &out,
        &["--json"],
    ));
    let dropped = s["dropped"]["no_pose_outside_trajectory"].as_u64().unwrap();
    let kept = s["points_out"].as_u64().unwrap();
    assert!(dropped > 10_000 && kept > 10_000, "{s}");
    assert_eq!(kept + dropped, s["points_in"].as_u64().unwrap());
    let end = s["time"]["trajectory_gps_s"][1].as_f64().unwrap();
    let (_, points) = read_cloud(&out);
    assert!(
        points
            .iter()
            .all(|p| p.gps_time.unwrap() + 1.0e9 <= end + 1e-6),
        "no extrapolation"
    );
}

#[test]
fn a_misspelt_rig_key_is_an_error_naming_line_and_key() {
    let dir = temp_dir();
    let rig_path = dir.path().join("rig.toml");
    std::fs::write(
        &rig_path,
        "[lidar]\nmodel = \"VLP-16\"\nmount_rpy_deeg = [0.0, 0.0, 0.0]\n",
    )
    .unwrap();
    let capture = fixture("vlp16_room.pcap");
    let out = dir.path().join("x.las");
    let r = convert_files(&rig_path, &capture, &capture, &capture, &out, &[]);
    assert_eq!(r.status.code(), Some(1));
    let stderr = String::from_utf8_lossy(&r.stderr);
    assert!(
        stderr.contains("rig.toml:3") && stderr.contains("mount_rpy_deeg"),
        "{stderr}"
    );
    assert!(!out.exists());
}
