//! Velodyne decoding against an independent decoder, velodyne_decoder 3.1
//! (pip), on real captures and on a synthetic capture with exact truth.
//!
//! The peer runs through the Python of `LIDAR_GEOREF_PYTHON` (a venv with
//! tests/python/requirements.txt). Without it these tests print that they
//! skipped; with `LIDAR_GEOREF_REQUIRE_PEERS=1` (CI) they fail instead.

use std::path::Path;
use std::process::Command;

use crate::support::peer_python;
use sensors::pcap::{LinkType, PcapWriter, TimestampResolution, udp_ipv4_ethernet_frame};
use serde_json::Value;
use velodyne::encode::{Echo, FiringGeometry, Rotor, encode_rotation};
use velodyne::{Calibration, DataPacket, Decoder, DecoderConfig, Model, PointBatch, ReturnMode};

const DATA: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/velodyne/"
);
const SCRIPTS: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/python/");

/// Runs a script of tests/python and parses the JSON it prints.
fn run_script(python: &Path, script: &str, args: &[&str]) -> Value {
    let out = Command::new(python)
        .arg(format!("{SCRIPTS}{script}"))
        .args(args)
        .output()
        .unwrap_or_else(|e| panic!("cannot run {}: {e}", python.display()));
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{script} failed: {stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    serde_json::from_str(&stdout)
        .unwrap_or_else(|e| panic!("{script} printed no JSON ({e}): {stdout}"))
}

/// `lidar-georef decode CAPTURE -o OUT --json`, its summary.
fn decode_cli(capture: &str, out: &Path) -> Value {
    let run = Command::new(env!("CARGO_BIN_EXE_lidar-georef"))
        .args(["decode", capture, "-o"])
        .arg(out)
        .arg("--json")
        .output()
        .expect("run lidar-georef");
    assert!(
        run.status.success(),
        "decode {capture}: {}",
        String::from_utf8_lossy(&run.stderr)
    );
    serde_json::from_slice(&run.stdout).expect("decode --json prints JSON")
}

/// A built-in calibration by ring: `[[elevation_rad, vertical_offset_m], ...]`.
fn calibration_by_ring(model: Model) -> String {
    let cal = Calibration::builtin(model);
    let mut by_ring = vec![(0.0, 0.0); cal.lasers.len()];
    for (laser, &ring) in cal.rings.iter().enumerate() {
        let l = &cal.lasers[laser];
        by_ring[usize::from(ring)] = (l.elevation_rad, l.vertical_offset_m);
    }
    serde_json::to_string(&by_ring).expect("numbers serialise")
}

fn f(v: &Value, path: &[&str]) -> f64 {
    let mut v = v;
    for k in path {
        v = &v[*k];
    }
    v.as_f64()
        .unwrap_or_else(|| panic!("report has no number at {path:?}: {v}"))
}

/// Real captures: both decoders, point by point.
///
/// What the comparison found (numbers of the last run in the report):
/// - the same points in the same order: counts, ring, intensity, firing
///   time (to the peer's f32, 0.24 µs) and raw range agree for every point;
/// - velodyne_decoder adds each laser's vertical offset along z only, we
///   follow DESIGN §3 (ROS/VeloView: perpendicular to the beam). That alone
///   moves every point of a laser by offset·2·sin(|ω|/2), at most 2.9 mm on
///   the VLP-16 and 9.1 mm on the HDL-32E (its −30.67° laser), at any range;
///   the script checks the peer's z offset is the laser's offset (0.1 mm);
/// - the rest is the azimuth: the peer rounds every firing to 0.01°
///   (±0.005°) and takes each block azimuth as the sensor read it, while we
///   fit the rotor's turn over 5 packets. The HDL-32E's block azimuths
///   jitter by up to 0.034° (steps of 0.22° then 0.16° where the rotor turns
///   0.195° per block), so the angle differs by up to 0.038° there; at
///   100 m, even 0.011° is 19 mm. That is why the HDL-32E's raw tail passes
///   1 cm (max 19.5 mm at 103 m) while the VLP-16 files (≤ 20 m) stay
///   under 4.5 mm.
///
/// So the assertions: identity for every point; the azimuth difference of
/// every point within the peer's rounding + its packet's measured block
/// jitter + 0.004° (the two rate estimates); nothing but that angle and the
/// LAS file's 1 mm grid (≤ 0.87 mm) left in the distance; 1 cm for every
/// point of the VLP-16 captures as they come, and for the HDL-32E for every
/// point within 15 m (where 0.038° is 1 cm) and 99 % of all points, in the
/// same convention.
#[test]
fn velodyne_decoder_agrees_on_real_captures() {
    let Some(python) = peer_python("velodyne_decoder_agrees_on_real_captures") else {
        return;
    };
    let dir = tempfile::tempdir().expect("temp dir");
    for (file, model, peer_model) in [
        ("vlp16_strongest.pcap", Model::Vlp16, "VLP16"),
        ("vlp16_dual.pcap", Model::Vlp16, "VLP16"),
        ("hdl32e_gprmc.pcap", Model::Hdl32e, "HDL32E"),
    ] {
        let capture = format!("{DATA}{file}");
        let las = dir.path().join(format!("{file}.las"));
        let summary = decode_cli(&capture, &las);
        assert_eq!(summary["model"], model.name(), "{file}");
        let r = run_script(
            &python,
            "compare_velodyne_decoder.py",
            &[
                &capture,
                peer_model,
                las.to_str().expect("utf-8 temp path"),
                &calibration_by_ring(model),
            ],
        );
        println!(
            "{file}: {} points; raw distance median {:.2} p99 {:.2} max {:.2} mm; same convention median {:.2} p99 {:.2} max {:.2} mm; \
             azimuth diff median {:.4}° max {:.4}° (block jitter up to {:.4}°); convention shift max {:.2} mm; within 15 m max {:.2} mm",
            r["peer_points"],
            f(&r, &["raw_distance_mm", "median"]),
            f(&r, &["raw_distance_mm", "p99"]),
            f(&r, &["raw_distance_mm", "max"]),
            f(&r, &["distance_mm", "median"]),
            f(&r, &["distance_mm", "p99"]),
            f(&r, &["distance_mm", "max"]),
            f(&r, &["azimuth_diff_deg", "median"]),
            f(&r, &["azimuth_diff_deg", "max"]),
            f(&r, &["worst_jitter_deg"]),
            f(&r, &["convention_shift_mm", "max"]),
            f(&r, &["max_distance_within_m", "15"]),
        );
        // Identity, 1:1.
        assert_eq!(r["peer_points"], r["our_points"], "{file}: {r}");
        assert_eq!(
            r["our_points"].as_u64(),
            Some(summary["points_out"].as_u64().unwrap())
        );
        assert_eq!(r["same_order_ring"], true, "{file}");
        assert_eq!(r["same_order_intensity"], true, "{file}");
        assert!(f(&r, &["time_diff_max_us"]) < 0.5, "{file}: {r}");
        assert_eq!(r["raw_range_mismatches"], 0, "{file}: {r}");
        // The convention difference is the one explained above.
        assert!(
            f(&r, &["peer_z_offset_minus_vertical_offset_max_mm"]) < 0.1,
            "{file}: {r}"
        );
        assert!(
            f(&r, &["peer_azimuth_off_grid_max_cdeg"]) < 0.01,
            "{file}: {r}"
        );
        // Angle within the peer's quantisation and the sensor's jitter.
        assert_eq!(r["azimuth_diff_over_allowance"], 0, "{file}: {r}");
        assert!(f(&r, &["beyond_azimuth_max_mm"]) < 1.0, "{file}: {r}");
        match model {
            Model::Vlp16 => {
                assert!(f(&r, &["raw_distance_mm", "max"]) < 10.0, "{file}: {r}");
                assert!(f(&r, &["raw_distance_mm", "median"]) < 2.0, "{file}: {r}");
            }
            _ => {
                assert!(
                    f(&r, &["max_distance_within_m", "15"]) < 10.0,
                    "{file}: {r}"
                );
                assert!(f(&r, &["distance_mm", "p99"]) < 10.0, "{file}: {r}");
                assert!(f(&r, &["raw_distance_mm", "p99"]) < 10.0, "{file}: {r}");
            }
        }
    }
}

/// The early-firmware VLP-16 capture: the peer trusts its product byte
/// (0x21, the HDL-32E's) and refuses it as a VLP-16; we decide by timing.
/// Checked without the peer: the points are a VLP-16's (16 rings, each at
/// its manual elevation −15° + 2°·ring, none beyond ±15°).
#[test]
fn old_firmware_capture_decodes_as_a_vlp16() {
    let capture = format!("{DATA}vlp16_oldfw_1200rpm.pcap");
    let dir = tempfile::tempdir().expect("temp dir");
    let out = dir.path().join("oldfw.las");
    let summary = decode_cli(&capture, &out);
    assert_eq!(summary["model"], "VLP-16", "{summary}");
    let mut reader = las::Reader::from_path(&out).expect("read our LAS");
    let data = reader.read_all().expect("read our points");
    let mut elevations: Vec<Vec<f64>> = vec![Vec::new(); 256];
    let mut n = 0u64;
    for p in data.points() {
        let p = p.expect("a point");
        n += 1;
        let h = p.x.hypot(p.y);
        let range = (h * h + p.z * p.z).sqrt();
        if range < 5.0 {
            continue; // the 11 mm vertical offsets tilt nearer points visibly
        }
        elevations[usize::from(p.user_data)].push(p.z.atan2(h).to_degrees());
    }
    assert_eq!(n, summary["points_out"].as_u64().unwrap());
    let rings: Vec<usize> = (0..256).filter(|&r| !elevations[r].is_empty()).collect();
    assert_eq!(rings, (0..16).collect::<Vec<_>>(), "rings present");
    for (ring, e) in elevations.iter_mut().enumerate().take(16) {
        e.sort_by(f64::total_cmp);
        let median = e[e.len() / 2];
        let expected = -15.0 + 2.0 * ring as f64;
        println!(
            "ring {ring}: {} points, median elevation {median:.3}°",
            e.len()
        );
        assert!(
            (median - expected).abs() < 0.2,
            "ring {ring}: {median}° vs {expected}°"
        );
        assert!(
            e[0] > -15.5 && e[e.len() - 1] < 15.5,
            "ring {ring}: {:?}",
            (e[0], e[e.len() - 1])
        );
    }
    if let Some(python) = peer_python("old_firmware_capture_decodes_as_a_vlp16 (peer refusal)") {
        let r = run_script(
            &python,
            "compare_velodyne_decoder.py",
            &["--expect-refusal", &capture, "VLP16"],
        );
        println!("velodyne_decoder on the old firmware capture: {r}");
        assert_eq!(r["refused"], true, "{r}");
    }
}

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

/// Exact truth: a synthetic VLP-16 capture (our encoders, exact firing times
/// and rotor azimuths, random ranges 1–100 m, one echo per firing) decoded
/// by both; ours must be at least as accurate as the peer at the median and
/// the 99th percentile. The peer is measured as it outputs and in our
/// vertical-offset convention (the fair comparison: the truth uses DESIGN §3's).
#[test]
fn synthetic_capture_ours_at_least_as_accurate_as_the_peer() {
    let Some(python) = peer_python("synthetic_capture_ours_at_least_as_accurate_as_the_peer")
    else {
        return;
    };
    let model = Model::Vlp16;
    let cal = Calibration::builtin(model);
    for (rpm, mode) in [
        (600.0, ReturnMode::Strongest),
        (1200.0, ReturnMode::Strongest),
        (300.0, ReturnMode::Strongest),
    ] {
        let rotor = Rotor {
            azimuth_at_zero_deg: 77.7,
            rpm,
        };
        let mut rng = SplitMix(7);
        // Per firing: ring, time µs, x, y, z.
        let mut truth: Vec<[f64; 5]> = Vec::new();
        let packets = encode_rotation(
            model,
            &cal,
            mode,
            rotor,
            2_000_000.25,
            600,
            |g: &FiringGeometry| {
                let range = 1.0 + 99.0 * rng.next_f64();
                let p = g.point_at(range);
                truth.push([f64::from(cal.rings[g.laser]), g.time_us, p[0], p[1], p[2]]);
                [
                    Some(Echo {
                        range_m: range,
                        reflectivity: 40,
                    }),
                    None,
                ]
            },
        );

        // Ours, straight from the library (f32 points, no LAS grid).
        let decoder = Decoder::new(model, DecoderConfig::default());
        let views: Vec<&DataPacket> = packets
            .iter()
            .map(|b| DataPacket::from_bytes(b).expect("our packets parse"))
            .collect();
        let mut batch = PointBatch::default();
        for i in 0..views.len() {
            decoder
                .decode_in_context(&views, i, 0.0, &mut batch)
                .expect("decode");
        }
        assert_eq!(batch.len(), truth.len());
        let mut ours: Vec<f64> = batch
            .iter()
            .zip(&truth)
            .map(|(p, t)| {
                assert_eq!(f64::from(p.ring), t[0]);
                let d = [
                    f64::from(p.x) - t[2],
                    f64::from(p.y) - t[3],
                    f64::from(p.z) - t[4],
                ];
                (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() * 1e3
            })
            .collect();
        ours.sort_by(f64::total_cmp);
        let at = |q: f64| ours[((ours.len() - 1) as f64 * q).round() as usize];
        let (our_median, our_p99, our_max) = (at(0.5), at(0.99), at(1.0));

        // The same packets in a pcap for the peer, and the truth beside it.
        let dir = tempfile::tempdir().expect("temp dir");
        let pcap = dir.path().join("synthetic.pcap");
        let mut w = PcapWriter::new(
            Vec::new(),
            TimestampResolution::Microsecond,
            LinkType::ETHERNET,
        )
        .expect("pcap header");
        let src = "192.168.1.201:2368".parse().expect("address");
        let dst = "192.168.1.100:2368".parse().expect("address");
        let period_ns = model.timing().packet_period_us(mode.is_dual()) * 1e3;
        for (i, p) in packets.iter().enumerate() {
            let host_ns = 1_700_000_000_000_000_000i64 + (i as f64 * period_ns) as i64;
            let frame = udp_ipv4_ethernet_frame(src, dst, None, p).expect("frame");
            w.write_frame(host_ns, &frame).expect("write frame");
        }
        std::fs::write(&pcap, w.into_inner()).expect("write pcap");
        let truth_path = dir.path().join("truth.f64");
        let bytes: Vec<u8> = truth
            .iter()
            .flatten()
            .flat_map(|v| v.to_le_bytes())
            .collect();
        std::fs::write(&truth_path, bytes).expect("write truth");

        let r = run_script(
            &python,
            "peer_synthetic_accuracy.py",
            &[
                pcap.to_str().expect("utf-8"),
                truth_path.to_str().expect("utf-8"),
                "VLP16",
                &calibration_by_ring(model),
            ],
        );
        println!(
            "synthetic VLP-16 {rpm} rpm, {} points: ours median {our_median:.3} p99 {our_p99:.3} max {our_max:.3} mm; \
             peer median {:.3} p99 {:.3} max {:.3} mm (as output: median {:.3} p99 {:.3} max {:.3} mm)",
            truth.len(),
            f(&r, &["same_convention", "median_mm"]),
            f(&r, &["same_convention", "p99_mm"]),
            f(&r, &["same_convention", "max_mm"]),
            f(&r, &["raw", "median_mm"]),
            f(&r, &["raw", "p99_mm"]),
            f(&r, &["raw", "max_mm"]),
        );
        assert_eq!(r["peer_points"], r["truth_points"], "{r}");
        assert_eq!(r["same_ring_order"], true, "{r}");
        assert!(f(&r, &["time_diff_max_us"]) < 0.5, "{r}");
        assert!(
            our_median <= f(&r, &["same_convention", "median_mm"]),
            "{r}"
        );
        assert!(our_p99 <= f(&r, &["same_convention", "p99_mm"]), "{r}");
    }
}
