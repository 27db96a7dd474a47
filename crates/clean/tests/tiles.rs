//! The tiled file filter gives the untiled answer; outliers and ghosts
//! planted in a synthetic cloud are the ones found.

use std::path::Path;

use clean::{
    FilterConfig, GhostConfig, NoiseAction, PointColumns, RadiusConfig, StatisticalConfig,
    TileOptions, Verdict, VoxelConfig, VoxelMode, classify_file, filter_file, filter_points,
};
use las_io::extra_bytes::{RANGE, RING};
use las_io::packer::CloudPoints;
use las_io::writer::{CloudOptions, CloudWriter};

/// A deterministic pseudo-random sequence in [0, 1).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f64 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (self.0 >> 11) as f64 / (1u64 << 53) as f64
    }
}

struct Synthetic {
    xyz: Vec<[f64; 3]>,
    time_s: Vec<f64>,
    ring: Vec<u16>,
    range_m: Vec<f32>,
    intensity: Vec<u16>,
    class: Vec<u8>,
    outliers: Vec<usize>,
    ghosts: Vec<usize>,
}

/// A 40 m × 30 m ground with jitter, sampled along 16 "rings" in time
/// order, and every 997th point lifted 4 m (an outlier).
fn synthetic() -> Synthetic {
    synthetic_of(60_000)
}

fn synthetic_of(n: usize) -> Synthetic {
    let mut rng = Lcg(7);
    let mut s = Synthetic {
        xyz: vec![],
        time_s: vec![],
        ring: vec![],
        range_m: vec![],
        intensity: vec![],
        class: vec![],
        outliers: vec![],
        ghosts: vec![],
    };
    for i in 0..n {
        let x = rng.next() * 40.0 - 5.0;
        let y = rng.next() * 30.0 - 7.0;
        let mut z = rng.next() * 0.02;
        if i % 997 == 500 {
            z += 4.0;
            s.outliers.push(i);
        }
        s.xyz.push([x, y, z]);
        s.time_s.push(1.4e9 + i as f64 * 3.5e-6);
        s.ring.push((i % 16) as u16);
        // Ranges vary smoothly along each ring; every 1009th return lies
        // 20 m behind its neighbours (a ghost).
        let mut range = 10.0 + (i % 5000) as f32 * 1e-3;
        if i % 1009 == 300 {
            range += 20.0;
            s.ghosts.push(i);
        }
        s.range_m.push(range);
        s.intensity.push((i % 200) as u16 * 256);
        s.class.push(0);
    }
    s
}

fn write_las(path: &Path, s: &Synthetic) {
    let options = CloudOptions {
        extra: vec![RING, RANGE],
        ..CloudOptions::default()
    };
    let mut w = CloudWriter::create(path, options).unwrap();
    let mut p = CloudPoints::default();
    for i in 0..s.xyz.len() {
        p.x.push(s.xyz[i][0]);
        p.y.push(s.xyz[i][1]);
        p.z.push(s.xyz[i][2]);
        p.time_s.push(s.time_s[i]);
        p.intensity.push(s.intensity[i]);
        p.return_number.push(1);
        p.number_of_returns.push(1);
        p.classification.push(s.class[i]);
        p.scan_angle_deg.push(0.0);
        p.user_data.push(0);
        p.point_source_id.push(0);
        p.extra.extend_from_slice(&s.ring[i].to_le_bytes());
        p.extra.extend_from_slice(&s.range_m[i].to_le_bytes());
    }
    w.write(&p).unwrap();
    w.finish().unwrap();
}

/// The columns as the file stores them (coordinates rounded to 1 mm, time
/// through adjusted GPS time): what the file filter sees.
fn stored(path: &Path) -> Synthetic {
    stored_of(path, synthetic())
}

/// [`stored`] of a cloud written from `s`.
fn stored_of(path: &Path, mut s: Synthetic) -> Synthetic {
    let mut r = las::Reader::from_path(path).unwrap();
    s.xyz.clear();
    s.time_s.clear();
    for p in r.read_all().unwrap().points() {
        let p = p.unwrap();
        s.xyz.push([p.x, p.y, p.z]);
        s.time_s.push(p.gps_time.unwrap() + 1.0e9);
    }
    s
}

fn columns(s: &Synthetic) -> PointColumns<'_> {
    PointColumns {
        xyz: &s.xyz,
        time_s: &s.time_s,
        ring: &s.ring,
        range_m: &s.range_m,
        intensity: &s.intensity,
        classification: &s.class,
    }
}

#[test]
fn tiled_file_filter_equals_the_untiled_answer() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.las");
    write_las(&input, &synthetic());
    let s = stored(&input);
    for mode in [VoxelMode::First, VoxelMode::Centroid, VoxelMode::Nearest] {
        let config = FilterConfig {
            range_m: Some((1.0, 1000.0)),
            intensity: Some((0, 150 * 256)),
            ghosts: Some(GhostConfig::default()),
            statistical: Some(StatisticalConfig { k: 8, n_sigma: 3.0 }),
            radius: Some(RadiusConfig {
                radius_m: 0.3,
                min_neighbours: 2,
            }),
            voxel: Some(VoxelConfig { size_m: 0.25, mode }),
            action: NoiseAction::Remove,
            ..FilterConfig::default()
        };
        let untiled = filter_points(&columns(&s), &config).unwrap();
        let tiles = TileOptions {
            tile_m: Some(4.5),
            margin_m: 4.5,
        };
        let tiled = classify_file(&input, &config, &tiles, &|_, _| {}).unwrap();
        assert!(tiled.summary.tiles >= 30, "{} tiles", tiled.summary.tiles);
        assert_eq!(tiled.summary.statistical_unproven, 0);
        assert_eq!(tiled.verdicts.len(), untiled.verdicts.len());
        let differ = (0..s.xyz.len())
            .filter(|&i| tiled.verdicts[i] != untiled.verdicts[i])
            .count();
        assert_eq!(differ, 0, "{mode:?}: {differ} verdicts differ");
        assert_eq!(tiled.centroids, untiled.centroids);
        let mut a = tiled.summary;
        a.tiles = 1;
        assert_eq!(a, untiled.summary);
        // Every planted outlier is found; decimation did something.
        for &i in &s.outliers {
            assert!(
                matches!(
                    untiled.verdicts[i],
                    Verdict::Statistical | Verdict::Radius | Verdict::Intensity
                ),
                "outlier {i}: {:?}",
                untiled.verdicts[i]
            );
        }
        let ghosts: Vec<usize> = (0..s.xyz.len())
            .filter(|&i| untiled.verdicts[i] == Verdict::Ghost)
            .collect();
        let planted: Vec<usize> = s
            .ghosts
            .iter()
            .copied()
            .filter(|&i| (i % 200) as u16 * 256 <= 150 * 256)
            .collect();
        assert_eq!(ghosts, planted);
        assert!(untiled.summary.decimated > 10_000);
        assert!(untiled.summary.intensity > 10_000);
    }
}

/// More points than one slab: the ordered pass (ghost stream, spill) over
/// one slab runs while the next is decoded, and gives the untiled answer.
#[test]
fn slabs_decoded_ahead_give_the_untiled_answer() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.las");
    let n = clean::file::SLAB_POINTS * 2 + 1234;
    let written = synthetic_of(n);
    write_las(&input, &written);
    let s = stored_of(&input, written);
    let config = FilterConfig {
        ghosts: Some(GhostConfig::default()),
        statistical: Some(StatisticalConfig { k: 8, n_sigma: 3.0 }),
        voxel: Some(VoxelConfig {
            size_m: 0.25,
            mode: VoxelMode::Centroid,
        }),
        action: NoiseAction::Remove,
        ..FilterConfig::default()
    };
    let untiled = filter_points(&columns(&s), &config).unwrap();
    // A margin narrower than the tiles: most points lie in no other
    // tile's window.
    let tiles = TileOptions {
        tile_m: Some(12.0),
        margin_m: 4.5,
    };
    let tiled = classify_file(&input, &config, &tiles, &|_, _| {}).unwrap();
    assert!(tiled.summary.tiles >= 4, "{} tiles", tiled.summary.tiles);
    assert_eq!(tiled.summary.statistical_unproven, 0);
    assert_eq!(tiled.verdicts.len(), n);
    assert!(tiled.verdicts == untiled.verdicts, "verdicts differ");
    assert_eq!(tiled.centroids, untiled.centroids);
    let mut a = tiled.summary;
    a.tiles = 1;
    assert_eq!(a, untiled.summary);
    assert!(untiled.summary.ghosts > 0 && untiled.summary.statistical > 0);
}

#[test]
fn classify_keeps_noise_with_its_class_and_remove_drops_it() {
    let dir = tempfile::tempdir().unwrap();
    let input = dir.path().join("in.laz");
    let s = synthetic();
    write_las(&input, &s);
    let config = FilterConfig {
        statistical: Some(StatisticalConfig { k: 8, n_sigma: 3.0 }),
        ..FilterConfig::default()
    };
    for action in [NoiseAction::Classify, NoiseAction::Remove] {
        let out = dir.path().join("out.laz");
        let config = FilterConfig {
            action,
            ..config.clone()
        };
        let outcome =
            filter_file(&input, &out, &config, &TileOptions::default(), &|_, _| {}).unwrap();
        let mut r = las::Reader::from_path(&out).unwrap();
        let points: Vec<las::Point> = r.read_all().unwrap().points().map(|p| p.unwrap()).collect();
        let noise = points
            .iter()
            .filter(|p| u8::from(p.classification) == clean::CLASS_LOW_NOISE)
            .count();
        assert!(outcome.summary.statistical >= s.outliers.len() as u64);
        match action {
            NoiseAction::Classify => {
                assert_eq!(points.len(), s.xyz.len());
                assert_eq!(noise as u64, outcome.summary.statistical);
                for &i in &s.outliers {
                    assert_eq!(u8::from(points[i].classification), clean::CLASS_LOW_NOISE);
                }
            }
            NoiseAction::Remove => {
                assert_eq!(noise, 0);
                assert_eq!(
                    points.len() as u64,
                    s.xyz.len() as u64 - outcome.summary.statistical
                );
                // Order, time and extra bytes survive.
                assert!(points.windows(2).all(|w| w[0].gps_time <= w[1].gps_time));
                assert_eq!(points[0].extra_bytes.len(), 6);
            }
        }
        assert_eq!(outcome.summary.points_out, points.len() as u64);
    }
}

#[test]
fn ghost_needs_nearer_returns_on_both_sides() {
    // One ring at 55.296 µs per firing: a wall at 10 m for firings 0–29,
    // background at 30 m from firing 30 on (an ordinary depth edge), and a
    // ghost at 25 m at firing 15 (inside the wall).
    let mut xyz = vec![];
    let (mut time_s, mut ring, mut range_m) = (vec![], vec![], vec![]);
    for i in 0..60 {
        let r = if i == 15 {
            25.0
        } else if i < 30 {
            10.0
        } else {
            30.0
        };
        xyz.push([r, i as f64 * 0.01, 0.0]);
        time_s.push(i as f64 * 55.296e-6);
        ring.push(3);
        range_m.push(r as f32);
    }
    let config = FilterConfig {
        ghosts: Some(GhostConfig::default()),
        ..FilterConfig::default()
    };
    let out = filter_points(
        &PointColumns {
            xyz: &xyz,
            time_s: &time_s,
            ring: &ring,
            range_m: &range_m,
            ..Default::default()
        },
        &config,
    )
    .unwrap();
    let ghosts: Vec<usize> = (0..60)
        .filter(|&i| out.verdicts[i] == Verdict::Ghost)
        .collect();
    assert_eq!(ghosts, vec![15]);
    // Without the ring the filter refuses to guess.
    let err = filter_points(
        &PointColumns {
            xyz: &xyz,
            ..Default::default()
        },
        &config,
    )
    .unwrap_err();
    assert!(err.to_string().contains("ring"), "{err}");
}
