//! Arbitrary point columns (any f64 bit patterns, rings, ranges, times) and
//! filter options through `clean::filter_points`: an error or verdicts,
//! never a panic.
#![no_main]

use clean::{
    FilterConfig, GhostConfig, PointColumns, RadiusConfig, StatisticalConfig, VoxelConfig,
    VoxelMode, filter_points,
};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if data.len() < 8 {
        return;
    }
    let (head, body) = data.split_at(8);
    let f = |i: usize| f64::from(head[i]);
    let config = FilterConfig {
        ghosts: (head[0] & 1 != 0).then_some(GhostConfig {
            window_s: 1e-5 * (1.0 + f(1)),
            min_gap_m: 0.1 * (1.0 + f(2)),
        }),
        statistical: (head[0] & 2 != 0).then_some(StatisticalConfig {
            k: 1 + usize::from(head[3] % 16),
            n_sigma: f(4) / 32.0 - 2.0,
        }),
        radius: (head[0] & 4 != 0).then_some(RadiusConfig {
            radius_m: 0.01 * (1.0 + f(5)),
            min_neighbours: 1 + usize::from(head[6] % 8),
        }),
        voxel: (head[0] & 8 != 0).then_some(VoxelConfig {
            size_m: 0.01 * (1.0 + f(7)),
            mode: match head[7] % 3 {
                0 => VoxelMode::First,
                1 => VoxelMode::Centroid,
                _ => VoxelMode::Nearest,
            },
        }),
        range_m: (head[0] & 16 != 0).then_some((f(1), f(1) + f(2))),
        ..FilterConfig::default()
    };
    // 30 bytes a point: x y z as i16 mm-ish or raw f64 bits, ring, time, range.
    let mut xyz = Vec::new();
    let (mut ring, mut time_s, mut range_m) = (Vec::new(), Vec::new(), Vec::new());
    for rec in body.chunks_exact(30) {
        let g = |i: usize| f64::from_le_bytes(rec[i..i + 8].try_into().unwrap_or([0; 8]));
        xyz.push([g(0), g(8), g(16)].map(|v| if head[0] & 32 != 0 { v } else { (v.to_bits() % 10_000) as f64 * 0.01 }));
        ring.push(u16::from(rec[24] % 32));
        time_s.push(f64::from(u16::from_le_bytes([rec[25], rec[26]])) * 5e-5);
        range_m.push(f32::from(u16::from_le_bytes([rec[27], rec[28]])) * 0.01);
    }
    let columns = PointColumns {
        xyz: &xyz,
        time_s: &time_s,
        ring: &ring,
        range_m: &range_m,
        ..Default::default()
    };
    if let Ok(out) = filter_points(&columns, &config) {
        assert_eq!(out.verdicts.len(), xyz.len());
    }
});
