//! Decoding accuracy against exact truth: packets encoded from known firings
//! (exact times, exact rotor azimuths), decoded, compared point by point.

use velodyne::encode::{Echo, FiringGeometry, Rotor, encode_rotation};
use velodyne::{
    Calibration, DataPacket, Decoder, DecoderConfig, FiringAzimuth, FiringTime, Model, PointBatch,
    ReturnMode,
};

/// SplitMix64: a small deterministic generator for test scenes.
struct SplitMix(u64);
impl SplitMix {
    fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        (z ^ (z >> 31)) as f64 / u64::MAX as f64
    }
}

struct Errors {
    median_mm: f64,
    p99_mm: f64,
    max_mm: f64,
    points: usize,
}

/// Encodes `packets` packets against random ranges in [1, 100] m, decodes
/// them and returns the distribution of 3-D errors against the exact points.
fn measure(model: Model, mode: ReturnMode, rpm: f64, packets: usize) -> Errors {
    let cal = Calibration::builtin(model);
    let rotor = Rotor {
        azimuth_at_zero_deg: 123.456,
        rpm,
    };
    let mut rng = SplitMix(42);
    let mut truth: Vec<[f64; 3]> = Vec::new();
    let encoded = encode_rotation(
        model,
        &cal,
        mode,
        rotor,
        1_000_000.3,
        packets,
        |g: &FiringGeometry| {
            let range = 1.0 + 99.0 * rng.next_f64();
            truth.push(g.point_at(range));
            [
                Some(Echo {
                    range_m: range,
                    reflectivity: 50,
                }),
                None,
            ]
        },
    );
    let batch = decode_with(model, &encoded, DecoderConfig::default());
    // Every firing has exactly one echo, so decoded points follow firing order.
    assert_eq!(batch.len(), truth.len());
    let mut errors: Vec<f64> = batch
        .iter()
        .zip(&truth)
        .map(|(p, t)| {
            let d = [
                f64::from(p.x) - t[0],
                f64::from(p.y) - t[1],
                f64::from(p.z) - t[2],
            ];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() * 1e3
        })
        .collect();
    errors.sort_by(f64::total_cmp);
    let at = |q: f64| errors[((errors.len() - 1) as f64 * q) as usize];
    Errors {
        median_mm: at(0.5),
        p99_mm: at(0.99),
        max_mm: at(1.0),
        points: errors.len(),
    }
}

#[test]
fn synthetic_vlp16_decodes_below_the_peers_error() {
    // velodyne_decoder rounds each firing's azimuth to 0.01°: ~1.6 mm median,
    // ~5 mm at the 99th percentile on such captures. Ours interpolates
    // without rounding; what remains is the 2 mm range unit (±1 mm) and the
    // block azimuths' own 0.01° rounding, mostly removed by the rotation fit.
    for rpm in [300.0, 600.0, 1200.0] {
        for mode in [ReturnMode::Strongest, ReturnMode::Dual] {
            let e = measure(Model::Vlp16, mode, rpm, 200);
            println!(
                "VLP-16 {rpm} rpm {}: {} points, median {:.3} mm, p99 {:.3} mm, max {:.3} mm",
                mode.name(),
                e.points,
                e.median_mm,
                e.p99_mm,
                e.max_mm
            );
            assert!(e.median_mm < 0.8, "median {} mm", e.median_mm);
            assert!(e.p99_mm < 2.0, "p99 {} mm", e.p99_mm);
        }
    }
}

#[test]
fn synthetic_32_laser_models_decode_to_the_range_unit() {
    for model in [Model::Hdl32e, Model::Vlp32c] {
        let e = measure(model, ReturnMode::Strongest, 600.0, 200);
        println!(
            "{model}: median {:.3} mm, p99 {:.3} mm, max {:.3} mm",
            e.median_mm, e.p99_mm, e.max_mm
        );
        let unit_mm = model.distance_resolution_m() * 1e3;
        assert!(
            e.median_mm < 0.6 * unit_mm + 0.5,
            "median {} mm",
            e.median_mm
        );
        assert!(e.p99_mm < unit_mm + 2.0, "p99 {} mm", e.p99_mm);
    }
}

/// Decodes `encoded` with `config`, every packet in its context.
fn decode_with(model: Model, encoded: &[[u8; 1206]], config: DecoderConfig) -> PointBatch {
    let decoder = Decoder::new(model, config);
    let views: Vec<&DataPacket> = encoded
        .iter()
        .map(|b| DataPacket::from_bytes(b).unwrap())
        .collect();
    let mut batch = PointBatch::default();
    for i in 0..views.len() {
        decoder
            .decode_in_context(&views, i, 0.0, &mut batch)
            .unwrap();
    }
    batch
}

/// Packets of a VLP-16 turning at `rpm` in front of a cylinder of radius
/// `range_m` around it (every firing returns at that range).
fn cylinder_capture(rpm: f64, range_m: f64, packets: usize) -> Vec<[u8; 1206]> {
    let rotor = Rotor {
        azimuth_at_zero_deg: 10.0,
        rpm,
    };
    encode_rotation(
        Model::Vlp16,
        &Calibration::builtin(Model::Vlp16),
        ReturnMode::Strongest,
        rotor,
        2_000_000.0,
        packets,
        |_| {
            [
                Some(Echo {
                    range_m,
                    reflectivity: 9,
                }),
                None,
            ]
        },
    )
}

#[test]
fn per_sequence_azimuth_misplaces_firings_by_the_thesis_chord() {
    // Firing k of a sequence fires k·2.304 µs after the first; placing it at
    // the sequence's azimuth turns it back by α = ω·k·2.304 µs, moving the
    // point by the chord r·√(2(1−cos α)), r its distance from the spin axis.
    for rpm in [300.0, 600.0, 1200.0] {
        let encoded = cylinder_capture(rpm, 40.0, 30);
        let exact = decode_with(Model::Vlp16, &encoded, DecoderConfig::default());
        let seed = decode_with(
            Model::Vlp16,
            &encoded,
            DecoderConfig {
                firing_azimuth: FiringAzimuth::PerSequence,
                ..DecoderConfig::default()
            },
        );
        assert_eq!(exact.len(), seed.len());
        let omega = rpm / 60.0 * std::f64::consts::TAU;
        let timing = Model::Vlp16.timing();
        let mut worst = 0.0f64;
        for (i, (a, b)) in exact.iter().zip(seed.iter()).enumerate() {
            let channel = i % 32;
            let k = (channel % 16) as f64;
            let alpha = omega * k * timing.firing_us * 1e-6;
            let r = f64::from(a.x).hypot(f64::from(a.y));
            let predicted = r * (2.0 * (1.0 - alpha.cos())).sqrt();
            let moved = (f64::from(a.x) - f64::from(b.x)).hypot(f64::from(a.y) - f64::from(b.y));
            // f32 coordinates at 40 m: a few µm.
            assert!(
                (moved - predicted).abs() < 2e-5 + 1e-3 * predicted,
                "{rpm} rpm firing {k}: moved {moved} m, chord {predicted} m"
            );
            assert_eq!(a.time_s, b.time_s);
            worst = worst.max(moved);
        }
        println!(
            "{rpm} rpm: per-sequence azimuth moves points up to {:.1} mm at 40 m",
            worst * 1e3
        );
        assert!(worst > 0.0);
    }
}

#[test]
fn rotor_fit_beats_the_rounded_block_azimuths() {
    // Block azimuths are rounded to 0.01° (uniform error, σ = 0.01°/√12);
    // firings interpolated from them keep most of it, the rotor line fitted
    // over 5 packets averages it away.
    let range = 60.0;
    let encoded = cylinder_capture(600.0, range, 60);
    let rotor = Rotor {
        azimuth_at_zero_deg: 10.0,
        rpm: 600.0,
    };
    // The exact azimuth of every firing, in firing order.
    let mut exact_azimuth = Vec::new();
    encode_rotation(
        Model::Vlp16,
        &Calibration::builtin(Model::Vlp16),
        ReturnMode::Strongest,
        rotor,
        2_000_000.0,
        60,
        |g| {
            exact_azimuth.push(g.rotor_azimuth_deg);
            [None, None]
        },
    );
    let rms_azimuth_error = |config: DecoderConfig| -> f64 {
        let batch = decode_with(Model::Vlp16, &encoded, config);
        // Skip the first and last packets (their fits are one-sided).
        let (from, to) = (384, batch.len() - 384);
        let sum: f64 = (from..to)
            .map(|i| {
                let p = batch.get(i).unwrap();
                let e =
                    (f64::from(p.azimuth_deg) - exact_azimuth[i] + 540.0).rem_euclid(360.0) - 180.0;
                e * e
            })
            .sum();
        (sum / (to - from) as f64).sqrt()
    };
    let blocks = rms_azimuth_error(DecoderConfig {
        firing_azimuth: FiringAzimuth::Blocks,
        ..DecoderConfig::default()
    });
    let fitted = rms_azimuth_error(DecoderConfig::default());
    let rounding = 0.01 / 12f64.sqrt();
    println!(
        "azimuth RMS: blocks {:.5}° (rounding alone {:.5}°), rotor fit {:.5}°",
        blocks, rounding, fitted
    );
    assert!((blocks - rounding).abs() < 0.15 * rounding, "{blocks}");
    assert!(fitted < 0.4 * blocks, "{fitted} vs {blocks}");
}

#[test]
fn per_packet_time_gives_every_point_its_packets_timestamp() {
    let encoded = cylinder_capture(600.0, 10.0, 3);
    let batch = decode_with(
        Model::Vlp16,
        &encoded,
        DecoderConfig {
            firing_time: FiringTime::PerPacket,
            ..DecoderConfig::default()
        },
    );
    let exact = decode_with(Model::Vlp16, &encoded, DecoderConfig::default());
    for (i, (p, e)) in batch.iter().zip(exact.iter()).enumerate() {
        let packet = DataPacket::from_bytes(&encoded[i / 384]).unwrap();
        assert_eq!(p.time_s, f64::from(packet.timestamp_us()) * 1e-6);
        assert!(e.time_s >= p.time_s && e.time_s - p.time_s < 1.33e-3);
        assert_eq!((p.x, p.y, p.z), (e.x, e.y, e.z));
    }
}
