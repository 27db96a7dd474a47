//! Our decoding of `vlp16_dual.pcap` against the reference decoding shipped
//! with it: tier4/nebula's point cloud of one scan (`vlp16_dual.reference.pcd`,
//! binary PCD: x y z f32, intensity u8, return_type u8, channel u16 (= ring),
//! azimuth f32 rad, elevation f32 rad, distance f32 m, time_stamp u32 ns).
//! Pure Rust: no peer needed.
//!
//! Like with like: nebula applies no per-laser vertical offsets, so we decode
//! with the built-in VLP-16 calibration with its offsets zeroed. Nebula also
//! drops ring 0 and ranges below 0.5 m, so the match goes from each
//! reference point to ours, by (ring, raw range, intensity), taking the
//! nearest azimuth within the scan.

use std::collections::HashMap;

use georef::velodyne_input::{InputOptions, PayloadKind, for_each_payload};
use velodyne::{Calibration, DataPacket, Decoder, DecoderConfig, Model, PointBatch};

const CAPTURE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/velodyne/vlp16_dual.pcap"
);
const REFERENCE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../tests/fixtures/velodyne/vlp16_dual.reference.pcd"
);
/// The reference is the capture's 4th scan: these sensor times (s past the
/// hour) bracket it in our decoding.
const SCAN_S: (f64, f64) = (140.850, 140.960);
const RANGE_UNIT_M: f64 = 0.002;
/// A dual-return VLP-16 packet: 6 azimuth blocks of two 55.296 µs sequences.
const BLOCK_PERIOD_S: f64 = 110.592e-6;
const LAST_BLOCK: usize = 5;

struct ReferencePoint {
    xyz: [f32; 3],
    intensity: u8,
    ring: u16,
    azimuth_rad: f32,
    distance_m: f32,
    time_ns: u32,
}

/// Reads the binary PCD, checking its header is the layout described above.
fn read_reference() -> Vec<ReferencePoint> {
    let bytes = std::fs::read(REFERENCE).expect("read the reference PCD");
    let marker = b"DATA binary\n";
    let start = bytes
        .windows(marker.len())
        .position(|w| w == marker)
        .expect("a binary PCD")
        + marker.len();
    let header = std::str::from_utf8(&bytes[..start]).expect("ASCII header");
    assert!(header.contains(
        "FIELDS x y z intensity return_type channel azimuth elevation distance time_stamp"
    ));
    assert!(header.contains("SIZE 4 4 4 1 1 2 4 4 4 4"));
    assert!(header.contains("TYPE F F F U U U F F F U"));
    const RECORD: usize = 32;
    let body = &bytes[start..];
    assert_eq!(body.len() % RECORD, 0);
    let f32_at = |r: &[u8], o: usize| f32::from_le_bytes(r[o..o + 4].try_into().expect("4 bytes"));
    body.chunks_exact(RECORD)
        .map(|r| ReferencePoint {
            xyz: [f32_at(r, 0), f32_at(r, 4), f32_at(r, 8)],
            intensity: r[12],
            ring: u16::from_le_bytes([r[14], r[15]]),
            azimuth_rad: f32_at(r, 16),
            distance_m: f32_at(r, 24),
            time_ns: u32::from_le_bytes(r[28..32].try_into().expect("4 bytes")),
        })
        .collect()
}

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return 0.0;
    }
    sorted[((sorted.len() - 1) as f64 * q).round() as usize]
}

#[test]
fn vlp16_dual_matches_the_nebula_reference_scan() {
    let reference = read_reference();
    assert_eq!(reference.len(), 14_831, "points in the reference scan");

    // Our decoding, with vertical offsets zeroed (nebula applies none).
    let builtin = Calibration::builtin(Model::Vlp16);
    let lasers = builtin
        .lasers
        .iter()
        .map(|l| velodyne::LaserCalibration {
            vertical_offset_m: 0.0,
            ..*l
        })
        .collect();
    let calibration = Calibration::new(lasers, builtin.distance_resolution_m);
    let decoder = Decoder::with_calibration(Model::Vlp16, calibration, DecoderConfig::default())
        .expect("a VLP-16 calibration");
    let bytes = std::fs::read(CAPTURE).expect("read the capture");
    let mut payloads: Vec<Vec<u8>> = Vec::new();
    let walk = for_each_payload(&bytes, InputOptions::default(), |p| {
        if p.kind == PayloadKind::Data {
            payloads.push(p.bytes.to_vec());
        }
        Ok(())
    })
    .expect("a pcap");
    assert_eq!(walk.container_error, None);
    let views: Vec<&DataPacket> = payloads
        .iter()
        .map(|b| DataPacket::from_bytes(b).expect("a data packet"))
        .collect();
    assert_eq!(views.len(), 603);
    let mut batch = PointBatch::default();
    // Per point: the azimuth block of its packet it came from, and its
    // firing time after the start of that block, seconds.
    let mut block_of: Vec<usize> = Vec::new();
    let mut within_of: Vec<f64> = Vec::new();
    for i in 0..views.len() {
        let before = batch.len();
        decoder
            .decode_in_context(&views, i, 0.0, &mut batch)
            .expect("decode");
        let packet_s = f64::from(views[i].timestamp_us()) * 1e-6;
        for t in &batch.time_s[before..] {
            let block = ((t - packet_s) / BLOCK_PERIOD_S + 1e-6).floor();
            block_of.push(block as usize);
            within_of.push(t - packet_s - block * BLOCK_PERIOD_S);
        }
    }

    // Our points of the scan, by (ring, raw range, intensity).
    let mut by_key: HashMap<(u16, u32, u8), Vec<usize>> = HashMap::new();
    let mut comparable = 0usize;
    for i in 0..batch.len() {
        let t = batch.time_s[i];
        if t < SCAN_S.0 || t > SCAN_S.1 {
            continue;
        }
        let raw = (f64::from(batch.range_m[i]) / RANGE_UNIT_M).round() as u32;
        by_key
            .entry((batch.ring[i], raw, batch.intensity[i]))
            .or_default()
            .push(i);
        if batch.ring[i] != 0 && batch.range_m[i] >= 0.5 {
            comparable += 1;
        }
    }

    let azimuth_diff = |i: usize, r: &ReferencePoint| {
        let d = f64::from(batch.azimuth_deg[i]) - f64::from(r.azimuth_rad).to_degrees();
        (d + 540.0).rem_euclid(360.0) - 180.0
    };
    // Neighbouring firings on a surface often share ring, raw range and
    // intensity, and nebula's last-block azimuths are off by up to one block
    // step, so the azimuth alone can pick a neighbour. Nebula's time_stamp
    // settles it: it is the firing's offset in its packet, laid out as if
    // the dual packet were single-return (block pair k at 2k block periods),
    // so it names our block k and the firing's time within it. Among the
    // candidates with that block and firing time (to 1 µs), the one of
    // this revolution is the nearest in azimuth; pairs are then assigned
    // one to one, closest first.
    let consistent = |i: usize, r: &ReferencePoint| {
        let t = f64::from(r.time_ns) * 1e-9;
        let their_block = (t / BLOCK_PERIOD_S + 1e-6).floor();
        let their_within = t - their_block * BLOCK_PERIOD_S;
        block_of[i] == their_block as usize / 2 && (their_within - within_of[i]).abs() < 1e-6
    };
    let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
    for (n, r) in reference.iter().enumerate() {
        let raw = (f64::from(r.distance_m) / RANGE_UNIT_M).round() as u32;
        for &i in by_key
            .get(&(r.ring, raw, r.intensity))
            .into_iter()
            .flatten()
        {
            let d = azimuth_diff(i, r).abs();
            if d < 0.5 && consistent(i, r) {
                pairs.push((d, n, i));
            }
        }
    }
    pairs.sort_by(|a, b| a.0.total_cmp(&b.0));
    let mut match_of: Vec<Option<usize>> = vec![None; reference.len()];
    let mut taken = vec![false; batch.len()];
    for &(_, n, i) in &pairs {
        if match_of[n].is_none() && !taken[i] {
            match_of[n] = Some(i);
            taken[i] = true;
        }
    }

    // Three groups, by where nebula's azimuth for the firing comes from:
    // - `even`: the first block of a pair (the last return) in blocks 0–4;
    // - `odd`: the second block of a pair (the strongest return) in blocks
    //   0–4: nebula reads the dual packet as 12 single-return blocks, so it
    //   interpolates such a block towards the NEXT pair's azimuth and puts
    //   these firings (nebula keeps few: second returns) up to one block
    //   step (0.4°) ahead;
    // - `last`: the last pair of the packet, where nebula extrapolates.
    let mut groups: [Group; 3] = Default::default();
    let mut unmatched = 0usize;
    for (n, r) in reference.iter().enumerate() {
        let Some(best) = match_of[n] else {
            unmatched += 1;
            continue;
        };
        let d: f64 = (0..3)
            .map(|k| {
                let ours = [batch.x[best], batch.y[best], batch.z[best]][k];
                (f64::from(ours) - f64::from(r.xyz[k])).powi(2)
            })
            .sum::<f64>()
            .sqrt();
        let their_block = (f64::from(r.time_ns) * 1e-9 / BLOCK_PERIOD_S + 1e-6).floor() as usize;
        let g = if block_of[best] == LAST_BLOCK {
            2
        } else if their_block.is_multiple_of(2) {
            0
        } else {
            1
        };
        groups[g].error_mm.push(d * 1e3);
        groups[g].azimuth_diff_deg.push(azimuth_diff(best, r).abs());
    }
    println!(
        "reference {} points; ours in the scan (ring > 0, range ≥ 0.5 m) {comparable}; unmatched {unmatched}",
        reference.len()
    );
    for (g, name) in groups.iter_mut().zip([
        "blocks 0–4, first of pair (last return)",
        "blocks 0–4, second of pair (strongest return)",
        "last block (5)",
    ]) {
        g.error_mm.sort_by(f64::total_cmp);
        g.azimuth_diff_deg.sort_by(f64::total_cmp);
        println!(
            "{name}: {} points, median {:.3} mm, p99 {:.3} mm, max {:.3} mm; azimuth diff median {:.4}° p99 {:.4}° max {:.4}°",
            g.error_mm.len(),
            percentile(&g.error_mm, 0.5),
            percentile(&g.error_mm, 0.99),
            percentile(&g.error_mm, 1.0),
            percentile(&g.azimuth_diff_deg, 0.5),
            percentile(&g.azimuth_diff_deg, 0.99),
            percentile(&g.azimuth_diff_deg, 1.0),
        );
    }
    assert_eq!(unmatched, 0, "every reference point has a counterpart");
    let [even, odd, last] = &groups;
    assert_eq!(
        even.error_mm.len() + odd.error_mm.len() + last.error_mm.len(),
        reference.len()
    );
    // Where both decoders interpolate between the same two block azimuths.
    assert!(percentile(&even.error_mm, 1.0) <= 10.0, "blocks 0–4 max");
    assert!(percentile(&even.error_mm, 0.99) <= 2.0, "blocks 0–4 p99");
    // Nebula's reading of dual packets as single-return ones (see above) and
    // its timing (the time_stamp of a dual packet spans 0–1.3 ms, twice the
    // packet's 6 × 110.592 µs of the VLP-16 manual, which the file's 1508
    // packets/s confirm) move its azimuths of the other groups by up to one
    // block step; ours are checked against exact synthetic truth in
    // crates/velodyne/tests/accuracy.rs. So only a loose bound there: no
    // azimuth differs by more than one block step (0.40° at this file's
    // 600 rpm) plus 0.05°.
    for g in [odd, last] {
        assert!(
            percentile(&g.azimuth_diff_deg, 1.0) < 0.45,
            "azimuth within a block step"
        );
    }
}

/// Distances and azimuth differences of one group of matched points.
#[derive(Default)]
struct Group {
    error_mm: Vec<f64>,
    azimuth_diff_deg: Vec<f64>,
}
