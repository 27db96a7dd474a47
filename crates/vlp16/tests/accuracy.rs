//! Decoding accuracy against exact truth: packets encoded from known firings
//! (exact times, exact rotor azimuths), decoded, compared point by point.

use vlp16::encode::{Echo, FiringGeometry, Rotor, encode_rotation};
use vlp16::{Calibration, DataPacket, Decoder, DecoderConfig, Model, PointBatch, ReturnMode};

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
    let decoder = Decoder::new(model, DecoderConfig::default());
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
