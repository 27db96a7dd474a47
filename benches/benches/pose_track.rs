//! Pose evaluations per second of `georef::trajectory::PoseTrack` through a
//! `PoseCursor` on sorted times (the pipeline's access pattern): SLERP of
//! orientation, linear or Hermite position, per query.
//!
//! Run: `cargo bench -p lidar-georef-benches --bench pose_track`
use std::hint::black_box;

use criterion::{Criterion, Throughput, criterion_group, criterion_main};
use georef::geodesy::Geodetic;
use georef::rig::RequiredFix;
use georef::trajectory::{
    OrientationInterp, PoseTrack, PositionInterp, PositionSource, TrackConfig,
};
use sensors::records::{
    AttitudeSample, FixPosition, FixQuality, PositionFix, Timestamp, attitude_from_ned_frd_euler,
};

const T0: f64 = 1_400_000_000.0;
const DURATION_S: f64 = 600.0;
const QUERIES: usize = 1_000_000;

/// A vehicle weaving along at 5 m/s: attitude at `attitude_hz`, fixes at 10 Hz
/// with NED velocity.
fn track(attitude_hz: f64, interp: PositionInterp) -> PoseTrack {
    let base = Geodetic::new(50.0755, 14.4378, 250.0);
    let mut config = TrackConfig::new(base);
    config.position_source = PositionSource::BaselineNed { base };
    config.require_fix = RequiredFix::Any;
    config.antenna_lever_arm_m.x = 0.3;
    config.antenna_lever_arm_m.y = -0.2;
    config.antenna_lever_arm_m.z = 1.2;
    config.position_interp = interp;
    let n = (DURATION_S * attitude_hz) as usize;
    let attitudes: Vec<AttitudeSample> = (0..=n)
        .map(|i| {
            let x = i as f64 / attitude_hz;
            AttitudeSample {
                time: Timestamp::gps(T0 + x),
                host_receive_ns: None,
                orientation: attitude_from_ned_frd_euler(
                    0.05 * (2.0 * x).sin(),
                    0.02 * x.cos(),
                    0.3 * (0.2 * x).sin(),
                ),
                valid: true,
                angular_rate_flu_rad_s: None,
            }
        })
        .collect();
    let fixes: Vec<PositionFix> = (0..=(DURATION_S * 10.0) as usize)
        .map(|i| {
            let x = i as f64 / 10.0;
            PositionFix {
                time: Timestamp::gps(T0 + x),
                host_receive_ns: None,
                position: FixPosition::BaselineNed {
                    north_m: 5.0 * x,
                    east_m: 3.0 * (0.2 * x).sin(),
                    down_m: 0.0,
                },
                quality: FixQuality::RtkFixed,
                sigma_horizontal_m: None,
                sigma_vertical_m: None,
                satellites: None,
                velocity_ned_m_s: Some([5.0, 0.6 * (0.2 * x).cos(), 0.0].into()),
            }
        })
        .collect();
    PoseTrack::new(&config, &attitudes, &fixes).expect("track")
}

fn pose_track(c: &mut Criterion) {
    let mut g = c.benchmark_group("pose_track");
    g.throughput(Throughput::Elements(QUERIES as u64));
    // Dense: 1 M sorted times within 3.3 s (a VLP-16's 300 kpts/s).
    let dense: Vec<f64> = (0..QUERIES)
        .map(|i| T0 + 100.0 + i as f64 * (1.0 / 300_000.0))
        .collect();
    // Sparse: 1 M sorted times over the whole 600 s.
    let sparse: Vec<f64> = (0..QUERIES)
        .map(|i| T0 + i as f64 * (DURATION_S / QUERIES as f64))
        .collect();
    for (hz, interp, name) in [
        (100.0, PositionInterp::Linear, "imu100hz_linear"),
        (500.0, PositionInterp::CubicHermite, "imu500hz_hermite"),
    ] {
        let track = track(hz, interp);
        for (times, which) in [(&dense, "dense_300kHz"), (&sparse, "sparse_600s")] {
            g.bench_function(format!("cursor_slerp_{name}_{which}"), |b| {
                b.iter(|| {
                    let mut cursor = track.cursor();
                    let mut acc = 0.0;
                    for &t in black_box(times.as_slice()) {
                        if let Ok(p) = cursor.pose_at(t) {
                            acc += p.position_enu_m.x + p.orientation.coords.w;
                        }
                    }
                    acc
                })
            });
        }
    }
    let track = track(100.0, PositionInterp::Linear);
    g.bench_function("cursor_linear_blend_imu100hz_dense_300kHz", |b| {
        b.iter(|| {
            let mut cursor = track.cursor();
            let mut acc = 0.0;
            for &t in black_box(dense.as_slice()) {
                if let Ok(p) = cursor.interpolate(t, OrientationInterp::LinearBlendOfRotatedPoints)
                {
                    let mut v = p.vehicle_to_world(&Default::default());
                    v.x += t;
                    acc += p.vehicle_to_world(&v).x;
                }
            }
            acc
        })
    });
    g.bench_function("pose_at_binary_search_imu100hz_sparse_600s", |b| {
        b.iter(|| {
            let mut acc = 0.0;
            for &t in black_box(sparse.as_slice()) {
                if let Ok(p) = track.pose_at(t) {
                    acc += p.position_enu_m.x;
                }
            }
            acc
        })
    });
    g.finish();
}

criterion_group!(benches, pose_track);
criterion_main!(benches);
