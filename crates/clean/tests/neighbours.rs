//! The sorted-cell grid's neighbour search returns exactly what a
//! brute-force search over all pairs returns — the k smallest squared
//! distances, ties included, and the counts within a radius — on random
//! clouds and on LiDAR-like ones (rings on a ground plane, walls, a few
//! points floating far from everything).

use clean::cell_grid::{CellGrid, RadiusCount};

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

fn squared_distance(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    let (dx, dy, dz) = (a[0] - b[0], a[1] - b[1], a[2] - b[2]);
    dx * dx + dy * dy + dz * dz
}

/// The `k` smallest squared distances from point `i` to the others, and
/// how many others lie within `radius_m` (inclusive), over all pairs.
fn brute_force(points: &[[f64; 3]], i: usize, k: usize, radius_m: f64) -> (Vec<f64>, usize) {
    let mut d2: Vec<f64> = (0..points.len())
        .filter(|&j| j != i)
        .map(|j| squared_distance(&points[i], &points[j]))
        .collect();
    d2.sort_by(f64::total_cmp);
    let within = d2.iter().filter(|&&d| d <= radius_m * radius_m).count();
    d2.truncate(k);
    (d2, within)
}

/// Asserts the grid's answers for the first `queries` points equal brute force.
fn assert_exact(name: &str, points: &[[f64; 3]], queries: usize, k: usize, radius_m: f64) {
    let grid = CellGrid::new(points).unwrap();
    let count = RadiusCount {
        radius_m,
        enough: usize::MAX,
    };
    let got = grid.neighbours(queries, k, Some(count), |i, p, d2, within| {
        assert_eq!(p, &points[i]);
        (i, d2.to_vec(), within)
    });
    assert_eq!(got.len(), queries);
    for (i, (index, d2, within)) in got.into_iter().enumerate() {
        let (want_d2, want_within) = brute_force(points, i, k, radius_m);
        assert_eq!(index, i, "{name}: answer {i} is for point {index}");
        assert_eq!(d2, want_d2, "{name}: k = {k}, point {i} {:?}", points[i]);
        assert_eq!(within, want_within, "{name}: r = {radius_m}, point {i}");
    }
}

/// Uniform in a 4 m × 3 m × 2 m box, coordinates on a 1 cm lattice so that
/// many distances tie, some points repeated exactly.
fn random_cloud(n: usize) -> Vec<[f64; 3]> {
    let mut rng = Lcg(11);
    let mut pts: Vec<[f64; 3]> = (0..n)
        .map(|_| [4.0, 3.0, 2.0].map(|e: f64| (rng.next() * e * 100.0).floor() / 100.0 + 1000.0))
        .collect();
    for i in (0..n).step_by(37) {
        let j = (i * 7 + 3) % n;
        pts[j] = pts[i];
    }
    pts
}

/// A VLP-16-like scan at 1.8 m above flat ground, between two walls 6 m to
/// either side, coordinates rounded to 1 mm (as in LAS), in a UTM-like
/// frame; plus points floating far above and beside the scene.
fn lidar_cloud() -> Vec<[f64; 3]> {
    let origin = [500_000.0, 5_400_000.0, 300.0];
    let mut pts = Vec::new();
    for ring in 0..16 {
        let elevation = (-15.0 + 2.0 * ring as f64).to_radians();
        for step in 0..400 {
            let azimuth = (step as f64 * 0.9).to_radians();
            let dir = [
                elevation.cos() * azimuth.cos(),
                elevation.cos() * azimuth.sin(),
                elevation.sin(),
            ];
            // First surface hit: ground (z = -1.8) or a wall (y = ±6).
            let mut t = f64::INFINITY;
            if dir[2] < 0.0 {
                t = t.min(-1.8 / dir[2]);
            }
            if dir[1].abs() > 1e-9 {
                t = t.min(6.0 / dir[1].abs());
            }
            if !t.is_finite() || t > 60.0 {
                continue;
            }
            pts.push([0, 1, 2].map(|a| ((origin[a] + t * dir[a]) * 1000.0).round() / 1000.0));
        }
    }
    for i in 0..12 {
        let f = i as f64;
        pts.push([
            origin[0] + f * 3.0 - 15.0,
            origin[1] + 0.5 * f,
            origin[2] + 7.0 + f,
        ]);
    }
    pts.push([origin[0] + 200.0, origin[1] - 100.0, origin[2]]);
    pts
}

#[test]
fn k_nearest_equal_brute_force_on_a_random_cloud_with_ties() {
    let pts = random_cloud(3000);
    for k in [1, 5, 8, 30] {
        assert_exact("random", &pts, pts.len(), k, 0.15);
    }
}

#[test]
fn k_nearest_equal_brute_force_on_rings_walls_and_floating_points() {
    let pts = lidar_cloud();
    assert!(pts.len() > 5000, "{} points", pts.len());
    for k in [1, 8, 16] {
        assert_exact("lidar", &pts, pts.len(), k, 0.3);
    }
    // A core followed by a margin: only the core is asked, the margin
    // still counts as neighbours.
    assert_exact("lidar core", &pts, pts.len() / 3, 8, 1.0);
}

/// Points around a centre at distances from 1 cm to 4 m (log-uniform), in
/// random directions: the density varies by 10⁸, so that most queries are
/// answered beyond their first block of cubes.
fn clustered_cloud(n: usize) -> Vec<[f64; 3]> {
    let mut rng = Lcg(5);
    (0..n)
        .map(|_| {
            let r = 0.01 * (6.0 * rng.next()).exp();
            let (u, v) = (rng.next() * 2.0 - 1.0, rng.next() * std::f64::consts::TAU);
            let s = (1.0 - u * u).sqrt();
            [
                100.0 + r * s * v.cos(),
                200.0 + r * s * v.sin(),
                10.0 + r * u,
            ]
        })
        .collect()
}

#[test]
fn k_nearest_equal_brute_force_where_density_varies_a_hundred_millionfold() {
    let pts = clustered_cloud(3000);
    for k in [1, 8] {
        assert_exact("clustered", &pts, pts.len(), k, 0.2);
    }
}

#[test]
fn fewer_points_than_k_gives_all_of_them() {
    let pts = [
        [0.0, 0.0, 0.0],
        [1.0, 0.0, 0.0],
        [0.0, 2.0, 0.0],
        [0.0, 0.0, 0.0],
    ];
    assert_exact("tiny", &pts, pts.len(), 8, 1.0);
    let grid = CellGrid::new(&pts).unwrap();
    let d2 = grid.neighbours(1, 8, None, |_, _, d2, _| d2.to_vec());
    assert_eq!(d2[0], vec![0.0, 1.0, 4.0]);
    // One point alone, and none at all.
    assert_exact("alone", &pts[..1], 1, 8, 1.0);
    assert!(
        CellGrid::new(&[])
            .unwrap()
            .neighbours(0, 8, None, |_, _, _, _| ())
            .is_empty()
    );
}

/// 20 000 points along the y axis (x = z = 0), 0.1 mm apart, with ties.
fn line_cloud() -> Vec<[f64; 3]> {
    (0..20_000)
        .map(|i| [0.0, f64::from(i / 2) * 1e-4, 0.0])
        .collect()
}

/// Issue 16, item 16: every point on one line made `filter --sor` take
/// 109 s (0.3 s normally): the cubes were sized for a surface, so
/// thousands of points shared a cube and every query scanned them all.
/// The grid now measures the points' dimension and sizes its cubes for
/// about eight points each, whatever the shape (the work per query is
/// bounded by the points per cube, so this is the bound on the time).
#[test]
fn sor_on_a_cloud_along_a_line_keeps_a_few_points_per_cube() {
    let pts = line_cloud();
    let grid = CellGrid::new(&pts).unwrap();
    let per_cube = pts.len() as f64 / grid.occupied_cubes() as f64;
    assert!(
        (4.0..=16.0).contains(&per_cube),
        "{per_cube} points per cube, cube {} m",
        grid.cell_m()
    );
    // Still exact (a sample of the queries: brute force is quadratic).
    assert_exact("line", &pts, 300, 8, 5e-4);
}

/// A volume and a plane get their cubes sized too (the dimension is
/// measured, not assumed).
#[test]
fn cubes_hold_a_few_points_on_a_volume_and_on_a_plane() {
    let mut rng = Lcg(5);
    let volume: Vec<[f64; 3]> = (0..30_000)
        .map(|_| [rng.next() * 10.0, rng.next() * 10.0, rng.next() * 10.0])
        .collect();
    let plane: Vec<[f64; 3]> = (0..30_000)
        .map(|_| [rng.next() * 10.0, 3.0, rng.next() * 10.0])
        .collect();
    for (name, pts) in [("volume", volume), ("plane", plane)] {
        let grid = CellGrid::new(&pts).unwrap();
        let per_cube = pts.len() as f64 / grid.occupied_cubes() as f64;
        assert!(
            (2.0..=16.0).contains(&per_cube),
            "{name}: {per_cube} points per cube"
        );
    }
}

/// Issue 16, item 16: `filter --radius 0.5,3` on a line passed 60 s: every
/// query counted the thousands of points within the radius. A radius
/// filter needs only to know whether its minimum is reached, so the count
/// stops there, and it equals brute force's count capped at that minimum.
#[test]
fn radius_count_on_a_dense_line_stops_at_enough() {
    let pts = line_cloud();
    let grid = CellGrid::new(&pts).unwrap();
    let count = RadiusCount {
        radius_m: 0.5,
        enough: 3,
    };
    let within = grid.neighbours(pts.len(), 0, Some(count), |_, _, _, within| within);
    for i in (0..pts.len()).step_by(997) {
        let (_, exact) = brute_force(&pts, i, 0, 0.5);
        assert!(exact > 3);
        assert_eq!(within[i], exact.min(3), "point {i}");
    }
    // Where fewer than `enough` lie within, the count is exact.
    let sparse = [[0.0, 0.0, 0.0], [0.3, 0.0, 0.0], [5.0, 0.0, 0.0]];
    let grid = CellGrid::new(&sparse).unwrap();
    let within = grid.neighbours(3, 0, Some(count), |_, _, _, within| within);
    assert_eq!(within, vec![1, 1, 0]);
}

/// Issue 16, item 16: a z offset of 1e287 in a LAS header made
/// `filter --sor` run past 120 s: the rounding slack of the cube indices
/// was taken from the largest coordinate of any axis (1e275 m), so no
/// answer could be proven in the first blocks and every query searched
/// the whole octree. The slack is now per axis; the answers stay exact.
#[test]
fn an_absurd_coordinate_on_one_axis_keeps_the_search_exact() {
    let mut rng = Lcg(9);
    let pts: Vec<[f64; 3]> = (0..4000)
        .map(|_| [rng.next() * 20.0, rng.next() * 20.0, 1e287])
        .collect();
    assert_exact("z = 1e287", &pts, 500, 8, 0.3);
}
