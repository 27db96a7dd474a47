//! Criterion benchmarks live in this package's `benches/` targets; the
//! workloads several of them share live here.
#![deny(unsafe_code, missing_docs)]

use las_io::packer::{CloudPoints, PackedSlab, RecordPacker};
use las_io::writer::CloudOptions;

/// A VLP-16-like sweep of `points` points in slabs of `slab` points: 16
/// rings, the rotor turning at 10 Hz, ranges of 5–40 m on a slowly varying
/// scene with a little noise, 2.304 µs between firings, GPS time near
/// 1.4e9 s, two returns per pulse, with the pipeline's extra bytes `ring`
/// (u16), `azimuth` (f32, degrees) and `range` (f32, metres), in projected
/// coordinates near (500 000 m, 5 500 000 m, 250 m).
pub fn vlp16_sweep(points: usize, slab: usize) -> Vec<CloudPoints> {
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut noise = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    let mut slabs = Vec::new();
    let mut current = CloudPoints::default();
    for i in 0..points {
        let ring = (i % 16) as u16;
        let t = 1.4e9 + i as f64 * 2.304e-6;
        let azimuth = ((i / 16) as f64 * 0.2) % 360.0;
        let elevation = (-15.0 + 2.0 * f64::from(ring)).to_radians();
        let range = 5.0 + 35.0 * (0.5 + 0.5 * (azimuth.to_radians() * 3.0).sin()) + 0.01 * noise();
        let (sa, ca) = azimuth.to_radians().sin_cos();
        let xy = range * elevation.cos();
        current.x.push(500_000.0 + xy * ca + i as f64 * 1e-5);
        current.y.push(5_500_000.0 - xy * sa);
        current.z.push(250.0 + range * elevation.sin());
        current.time_s.push(t);
        current.intensity.push(((range * 7.0) as u16 % 256) << 8);
        current.return_number.push(1 + (i % 2) as u8);
        current.number_of_returns.push(2);
        current.classification.push(0);
        current.scan_angle_deg.push(if azimuth > 180.0 {
            azimuth - 360.0
        } else {
            azimuth
        } as f32);
        current.user_data.push(ring as u8);
        current.point_source_id.push(1);
        current.extra.extend_from_slice(&ring.to_le_bytes());
        current
            .extra
            .extend_from_slice(&(azimuth as f32).to_le_bytes());
        current
            .extra
            .extend_from_slice(&(range as f32).to_le_bytes());
        if current.len() == slab {
            slabs.push(std::mem::take(&mut current));
        }
    }
    if !current.is_empty() {
        slabs.push(current);
    }
    slabs
}

/// The cloud options [`vlp16_sweep`] is written with: the default extra
/// bytes, the offset near the data, a local WKT.
pub fn sweep_options() -> CloudOptions {
    CloudOptions {
        offset: [500_000.0, 5_500_000.0, 250.0],
        wkt: Some("LOCAL_CS[\"bench\"]".into()),
        ..CloudOptions::default()
    }
}

/// Packs a column slab point by point, as the pipeline's stages do.
pub fn pack(options: &CloudOptions, points: &CloudPoints) -> PackedSlab {
    let packer = RecordPacker::new(options);
    let el = packer.extra_len();
    let mut slab = packer.slab(points.len());
    for i in 0..points.len() {
        let fields = points.fields(i);
        let xyz = [points.x[i], points.y[i], points.z[i]];
        packer.push(&mut slab, xyz, &fields, &points.extra[i * el..(i + 1) * el]);
    }
    slab
}
