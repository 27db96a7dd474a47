//! Passive clock sync against simulated streams with a known truth: offset,
//! 50 ppm skew, latency = fixed 0.8 ms + exponential jitter (mean 2 ms) +
//! occasional 50 ms spikes, seeded.

use georef::clock_sync::{ClockMapping, OnlineSync, SyncConfig, estimate, sensor_to_sensor};

/// GPS seconds on the sensor clock at the start.
const S0: f64 = 1_400_000_000.0;
/// Host (UTC, UNIX) minus sensor (GPS) time, seconds.
const TRUE_OFFSET: f64 = 315_964_782.123_456;
const FIXED_LATENCY: f64 = 0.8e-3;

/// Deterministic pseudo-random numbers (SplitMix64).
struct SplitMix(u64);

impl SplitMix {
    fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    /// Exponential with the given mean.
    fn exponential(&mut self, mean: f64) -> f64 {
        -mean * (1.0 - self.next_f64()).ln()
    }
}

/// The true host time of sensor time `s`.
fn true_host(s: f64, skew: f64) -> f64 {
    s + TRUE_OFFSET + skew * (s - S0)
}

/// Random transport latency beyond the fixed part: exponential jitter of
/// mean 2 ms, and a 50 ms spike on 1 % of the messages.
fn jitter(rng: &mut SplitMix) -> f64 {
    let spike = if rng.next_f64() < 0.01 { 50e-3 } else { 0.0 };
    rng.exponential(2e-3) + spike
}

/// A stream at `hz` for `seconds` from sensor time `s_start`.
fn stream(rng: &mut SplitMix, s_start: f64, hz: f64, seconds: f64, skew: f64) -> Vec<(f64, f64)> {
    let n = (hz * seconds) as usize;
    (0..n)
        .map(|i| {
            let s = s_start + i as f64 / hz;
            (s, true_host(s, skew) + FIXED_LATENCY + jitter(rng))
        })
        .collect()
}

fn config() -> SyncConfig {
    SyncConfig {
        known_delay_s: FIXED_LATENCY,
        ..SyncConfig::default()
    }
}

fn assert_maps_like_truth(m: &ClockMapping, skew: f64, s_range: (f64, f64), tol_s: f64) {
    for k in 0..=10 {
        let s = s_range.0 + (s_range.1 - s_range.0) * k as f64 / 10.0;
        let err = m.to_host(s) - true_host(s, skew);
        assert!(err.abs() < tol_s, "at s = {s}: {:.1} µs", err * 1e6);
    }
}

#[test]
fn skew_50_ppm_60_s_at_100_hz() {
    let skew = 50e-6;
    let mut rng = SplitMix(11);
    let pairs = stream(&mut rng, S0, 100.0, 60.0, skew);
    let report = estimate(&pairs, &config()).unwrap();
    assert_eq!(report.segments.len(), 1);
    assert_eq!(report.samples, 6000);
    let m = report.mapping().unwrap();
    assert_eq!(m.reference_s, S0);
    let offset_err = m.offset_s - TRUE_OFFSET;
    assert!(
        offset_err.abs() < 50e-6,
        "offset off by {:.1} µs",
        offset_err * 1e6
    );
    assert!((m.skew - skew).abs() < 2e-6, "skew {:.3} ppm", m.skew * 1e6);
    assert_maps_like_truth(&m, skew, (S0, S0 + 60.0), 50e-6);
    // Residual latency: the exponential jitter (median 2 ms · ln 2, 95 %
    // near 6.4 ms with the spikes) and the spikes at the top.
    let l = report.primary().unwrap().latency;
    assert!(l.min_s > -1e-9 && l.min_s < 1e-6, "{l:?}");
    assert!(
        (l.median_s - 2e-3 * std::f64::consts::LN_2).abs() < 0.15e-3,
        "{l:?}"
    );
    assert!(l.p95_s > 5.5e-3 && l.p95_s < 7.5e-3, "{l:?}");
    assert!(l.max_s > 50e-3, "{l:?}");
    // The mapping inverts.
    for s in [S0, S0 + 30.0, S0 + 59.99] {
        assert!((m.to_sensor(m.to_host(s)) - s).abs() < 1e-6);
    }
}

#[test]
fn no_skew() {
    let mut rng = SplitMix(12);
    let pairs = stream(&mut rng, S0, 100.0, 60.0, 0.0);
    let report = estimate(&pairs, &config()).unwrap();
    let m = report.mapping().unwrap();
    assert!((m.offset_s - TRUE_OFFSET).abs() < 50e-6);
    assert!(m.skew.abs() < 2e-6, "skew {:.3} ppm", m.skew * 1e6);
    assert_maps_like_truth(&m, 0.0, (S0, S0 + 60.0), 50e-6);
}

#[test]
fn without_the_known_delay_the_offset_includes_it() {
    let mut rng = SplitMix(13);
    let pairs = stream(&mut rng, S0, 100.0, 60.0, 0.0);
    let m = estimate(&pairs, &SyncConfig::default())
        .unwrap()
        .mapping()
        .unwrap();
    assert!((m.offset_s - TRUE_OFFSET - FIXED_LATENCY).abs() < 50e-6);
}

#[test]
fn a_skew_beyond_the_bound_is_clamped_to_it() {
    let mut rng = SplitMix(14);
    let pairs = stream(&mut rng, S0, 100.0, 60.0, 300e-6);
    let m = estimate(&pairs, &config()).unwrap().mapping().unwrap();
    assert_eq!(m.skew, 1e-4);
    // Still a lower bound: every sample's residual latency is ≥ 0.
    for &(s, r) in &pairs {
        assert!(r - FIXED_LATENCY - m.to_host(s) > -1e-9);
    }
}

#[test]
fn an_initial_transient_does_not_move_the_envelope() {
    // The first second arrives as a draining backlog: 400 ms late at first.
    let skew = 50e-6;
    let mut rng = SplitMix(15);
    let mut pairs = stream(&mut rng, S0, 100.0, 60.0, skew);
    for (i, p) in pairs.iter_mut().take(100).enumerate() {
        p.1 += 0.4 * (1.0 - i as f64 / 100.0);
    }
    let report = estimate(&pairs, &config()).unwrap();
    assert_eq!(report.segments.len(), 1);
    let m = report.mapping().unwrap();
    assert!((m.skew - skew).abs() < 2e-6, "skew {:.3} ppm", m.skew * 1e6);
    assert_maps_like_truth(&m, skew, (S0 + 1.0, S0 + 60.0), 50e-6);
}

#[test]
fn a_sensor_clock_reset_starts_a_new_segment() {
    let skew = 50e-6;
    // Three resets: back to zero (a reboot), forward by 100 s, back by 2 s.
    for (jump, name) in [(-S0, "reboot"), (100.0, "forward"), (-2.0, "back 2 s")] {
        let mut rng = SplitMix(16);
        let first = stream(&mut rng, S0, 100.0, 30.0, skew);
        // After the reset the sensor counts from s + jump; the host clock
        // goes on: host = true_host(s) with s the unreset time.
        let second: Vec<(f64, f64)> = stream(&mut rng, S0 + 30.0, 100.0, 30.0, skew)
            .into_iter()
            .map(|(s, r)| (s + jump, r))
            .collect();
        let pairs: Vec<(f64, f64)> = first.iter().chain(second.iter()).copied().collect();
        let report = estimate(&pairs, &config()).unwrap();
        assert_eq!(report.segments.len(), 2, "{name}: {:?}", report.segments);
        let (a, b) = (report.segments[0], report.segments[1]);
        assert_eq!((a.first_index, a.end_index), (0, 3000), "{name}");
        assert_eq!((b.first_index, b.end_index), (3000, 6000), "{name}");
        assert_maps_like_truth(&a.mapping, skew, (S0, S0 + 30.0), 50e-6);
        for k in 0..=10 {
            let s = S0 + 30.0 + 3.0 * k as f64;
            let err = b.mapping.to_host(s + jump) - true_host(s, skew);
            assert!(err.abs() < 100e-6, "{name}: {:.1} µs", err * 1e6);
        }
        assert_eq!(report.segment_of(2999), Some(&a));
        assert_eq!(report.segment_of(3000), Some(&b));
        assert_eq!(report.segment_of(6000), None);
    }
}

#[test]
fn few_samples() {
    let mut rng = SplitMix(17);
    let pairs = stream(&mut rng, S0, 10.0, 0.3, 50e-6);
    assert_eq!(pairs.len(), 3);
    let report = estimate(&pairs, &config()).unwrap();
    let m = report.mapping().unwrap();
    assert!(m.skew.abs() <= 1e-4);
    // A lower bound, within the worst latency of the truth.
    let worst = pairs
        .iter()
        .map(|&(s, r)| r - FIXED_LATENCY - true_host(s, 50e-6))
        .fold(0.0, f64::max);
    for &(s, r) in &pairs {
        assert!(r - FIXED_LATENCY - m.to_host(s) > -1e-9);
        let err = m.to_host(s) - true_host(s, 50e-6);
        assert!((-1e-6..=worst).contains(&err), "{err}");
    }
    // One sample: the offset is its r − s − delay, no skew.
    let one = estimate(&pairs[..1], &config()).unwrap().mapping().unwrap();
    assert_eq!(one.skew, 0.0);
    assert!((one.to_host(pairs[0].0) + FIXED_LATENCY - pairs[0].1).abs() < 1e-6);
    // None: an error. Non-finite pairs are skipped and counted.
    assert!(estimate(&[], &config()).is_err());
    assert!(estimate(&[(f64::NAN, 1.0)], &config()).is_err());
    let mut with_nan = pairs.clone();
    with_nan.insert(1, (f64::NAN, 5.0));
    let r = estimate(&with_nan, &config()).unwrap();
    assert_eq!((r.samples, r.rejected), (3, 1));
    // A bad configuration is an error.
    let bad = SyncConfig {
        max_skew: -1.0,
        ..config()
    };
    assert!(estimate(&pairs, &bad).is_err());
}

#[test]
fn online_sync_matches_the_batch_estimate() {
    let skew = -30e-6;
    let mut rng = SplitMix(18);
    let pairs = stream(&mut rng, S0, 200.0, 60.0, skew);
    let mut online = OnlineSync::new(config()).unwrap();
    assert!(online.mapping().is_none());
    for (i, &(s, r)) in pairs.iter().enumerate() {
        assert!(online.push(s, r));
        if i == 2000 {
            // After 10 s the estimate already holds.
            let m = online.mapping().unwrap();
            assert_maps_like_truth(&m, skew, (S0, S0 + 10.0), 50e-6);
        }
    }
    assert_eq!(online.segments(), 1);
    assert_eq!(online.current_samples(), pairs.len());
    let batch = estimate(&pairs, &config()).unwrap().mapping().unwrap();
    assert_eq!(online.mapping(), Some(batch));
    assert_maps_like_truth(&batch, skew, (S0, S0 + 60.0), 50e-6);
}

#[test]
fn sensor_a_time_to_sensor_b_time_through_the_host() {
    // A: GPS-like clock at 50 ppm; B: a free-running clock starting at 0 at
    // host time H0, −20 ppm.
    let mut rng = SplitMix(19);
    let a_pairs = stream(&mut rng, S0, 100.0, 60.0, 50e-6);
    let h0 = true_host(S0, 50e-6);
    let b_skew = -20e-6;
    // B's clock: host = b + h0 + b_skew·b.
    let b_pairs: Vec<(f64, f64)> = (0..3000)
        .map(|i| {
            let b = i as f64 * 0.02;
            (b, b + h0 + b_skew * b + FIXED_LATENCY + jitter(&mut rng))
        })
        .collect();
    let a = estimate(&a_pairs, &config()).unwrap().mapping().unwrap();
    let b = estimate(&b_pairs, &config()).unwrap().mapping().unwrap();
    for k in 0..=10 {
        let s = S0 + 6.0 * k as f64;
        let host = true_host(s, 50e-6);
        let true_b = (host - h0) / (1.0 + b_skew);
        let err = sensor_to_sensor(&a, &b, s) - true_b;
        assert!(err.abs() < 100e-6, "{:.1} µs", err * 1e6);
    }
}

#[test]
fn velodyne_packet_delay_is_removed_by_the_known_delay() {
    // A VLP-16 packet leaves 24 × 55.296 µs after its timestamp.
    let packet = 24.0 * 55.296e-6;
    let mut rng = SplitMix(20);
    let pairs: Vec<(f64, f64)> = (0..45_000)
        .map(|i| {
            let s = S0 + i as f64 * 1.327_104e-3;
            (s, true_host(s, 0.0) + packet + 0.1e-3 * rng.next_f64())
        })
        .collect();
    let cfg = SyncConfig {
        known_delay_s: packet,
        ..SyncConfig::default()
    };
    let m = estimate(&pairs, &cfg).unwrap().mapping().unwrap();
    assert_maps_like_truth(&m, 0.0, (S0, S0 + 59.0), 5e-6);
}
