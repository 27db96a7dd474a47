//! Ray casting against closed forms, one primitive at a time.

use nalgebra::{Rotation3, Vector3};
use simulate::world::{
    HeightField, Ray, Shape, Surface, World, plane_axes, ray_box, ray_cylinder, ray_plane,
    ray_rectangle, ray_triangle,
};

fn ray(o: [f64; 3], d: [f64; 3]) -> Ray {
    Ray {
        origin: Vector3::new(o[0], o[1], o[2]),
        direction: Vector3::new(d[0], d[1], d[2]).normalize(),
    }
}

fn close(a: Option<f64>, b: f64) {
    let a = a.unwrap_or_else(|| panic!("expected a hit at {b}"));
    assert!((a - b).abs() < 1e-9, "{a} != {b}");
}

#[test]
fn ground_plane_at_elevation_angle() {
    // A beam 1.5 m above the ground pointing 10° down hits at 1.5 / sin 10°.
    let e = 10f64.to_radians();
    let r = ray([0.0, 0.0, 1.5], [e.cos(), 0.0, -e.sin()]);
    close(
        ray_plane(&r, &Vector3::zeros(), &Vector3::z()),
        1.5 / e.sin(),
    );
    // Pointing up: no hit.
    let up = ray([0.0, 0.0, 1.5], [1.0, 0.0, 0.1]);
    assert_eq!(ray_plane(&up, &Vector3::zeros(), &Vector3::z()), None);
    // Parallel: no hit.
    assert_eq!(
        ray_plane(
            &ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
            &Vector3::zeros(),
            &Vector3::z()
        ),
        None
    );
}

#[test]
fn box_faces_corners_and_inside() {
    let c = Vector3::new(10.0, 0.0, 0.0);
    let h = Vector3::new(1.0, 2.0, 3.0);
    let id = Rotation3::identity();
    // Face: x = 9.
    close(
        ray_box(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), &c, &h, &id),
        9.0,
    );
    // Oblique onto the face x = 9 at y = 1.5: distance 9 / cos(atan(1.5/9)).
    let d = [9.0, 1.5, 0.0];
    close(
        ray_box(&ray([0.0, 0.0, 0.0], d), &c, &h, &id),
        (81.0f64 + 2.25).sqrt(),
    );
    // Miss above.
    assert_eq!(
        ray_box(&ray([0.0, 0.0, 4.0], [1.0, 0.0, 0.0]), &c, &h, &id),
        None
    );
    // Behind.
    assert_eq!(
        ray_box(&ray([0.0, 0.0, 0.0], [-1.0, 0.0, 0.0]), &c, &h, &id),
        None
    );
    // From inside: the exit face x = 11.
    close(
        ray_box(&ray([10.0, 0.0, 0.0], [1.0, 0.0, 0.0]), &c, &h, &id),
        1.0,
    );
    // Yawed 45°: a cube of half size 1 shows its edge to the ray at 10 − √2.
    let yaw = Rotation3::from_axis_angle(&Vector3::z_axis(), 45f64.to_radians());
    let cube = Vector3::new(1.0, 1.0, 1.0);
    close(
        ray_box(&ray([0.0, 0.0, 0.0], [1.0, 0.0, 0.0]), &c, &cube, &yaw),
        10.0 - 2f64.sqrt(),
    );
    // ... and at y = 0.5 the face x' = 1 is reached at x = 10 − √2 + 0.5.
    close(
        ray_box(&ray([0.0, 0.5, 0.0], [1.0, 0.0, 0.0]), &c, &cube, &yaw),
        10.0 - 2f64.sqrt() + 0.5,
    );
}

#[test]
fn cylinder_side_offset_and_caps() {
    let base = Vector3::new(10.0, 0.0, 0.0);
    close(
        ray_cylinder(&ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]), &base, 1.0, 5.0),
        9.0,
    );
    // Offset by 0.5 across: 10 − √(1 − 0.25).
    close(
        ray_cylinder(&ray([0.0, 0.5, 1.0], [1.0, 0.0, 0.0]), &base, 1.0, 5.0),
        10.0 - 0.75f64.sqrt(),
    );
    // Tangent-missing ray.
    assert_eq!(
        ray_cylinder(&ray([0.0, 1.01, 1.0], [1.0, 0.0, 0.0]), &base, 1.0, 5.0),
        None
    );
    // Above the top: miss; straight down onto the top cap: 8 − 5.
    assert_eq!(
        ray_cylinder(&ray([0.0, 0.0, 5.5], [1.0, 0.0, 0.0]), &base, 1.0, 5.0),
        None
    );
    close(
        ray_cylinder(&ray([10.2, 0.3, 8.0], [0.0, 0.0, -1.0]), &base, 1.0, 5.0),
        3.0,
    );
    // From below the base, up through the bottom cap.
    close(
        ray_cylinder(&ray([10.0, 0.0, -2.0], [0.0, 0.0, 1.0]), &base, 1.0, 5.0),
        2.0,
    );
    // Diagonal through the side near the top edge: hits the side at x = 9,
    // z = 1 + 9·tan(20°) = 4.276 < 5.
    let a = 20f64.to_radians();
    close(
        ray_cylinder(
            &ray([0.0, 0.0, 1.0], [a.cos(), 0.0, a.sin()]),
            &base,
            1.0,
            5.0,
        ),
        9.0 / a.cos(),
    );
}

#[test]
fn tilted_rectangle_bounds() {
    // A plane through (10, 0, 0) with normal (−1, 0, 1)/√2 (a 45° ramp).
    let n = Vector3::new(-1.0, 0.0, 1.0).normalize();
    let c = Vector3::new(10.0, 0.0, 0.0);
    let (u, v) = plane_axes(&n);
    assert!(u.dot(&n).abs() < 1e-12 && v.dot(&n).abs() < 1e-12 && u.z.abs() < 1e-12);
    // Along x at height 1: the ramp z = x − 10 is reached at x = 11.
    close(
        ray_rectangle(
            &ray([0.0, 0.0, 1.0], [1.0, 0.0, 0.0]),
            &c,
            &n,
            &u,
            &v,
            [2.0, 2.0],
        ),
        11.0,
    );
    // Out of the bounds (v extent √2 along the slope = 1 m up): height 1.5 misses.
    assert_eq!(
        ray_rectangle(
            &ray([0.0, 0.0, 1.5], [1.0, 0.0, 0.0]),
            &c,
            &n,
            &u,
            &v,
            [2.0, 2f64.sqrt()]
        ),
        None
    );
    // The same plane unbounded hits.
    close(
        ray_plane(&ray([0.0, 0.0, 1.5], [1.0, 0.0, 0.0]), &c, &n),
        11.5,
    );
}

#[test]
fn triangle_and_height_field() {
    let a = Vector3::new(0.0, 0.0, 0.0);
    let b = Vector3::new(1.0, 0.0, 0.0);
    let c = Vector3::new(0.0, 1.0, 0.0);
    close(
        ray_triangle(&ray([0.2, 0.2, 3.0], [0.0, 0.0, -1.0]), &a, &b, &c),
        3.0,
    );
    assert_eq!(
        ray_triangle(&ray([0.8, 0.8, 3.0], [0.0, 0.0, -1.0]), &a, &b, &c),
        None
    );

    // A planar slope z = 0.1·x on a 21×11 grid of 1 m cells from (−10, −5).
    let heights: Vec<Vec<f64>> = (0..11)
        .map(|_| (0..21).map(|c| 0.1 * (c as f64 - 10.0)).collect())
        .collect();
    let field = HeightField::new([-10.0, -5.0], 1.0, heights).unwrap();
    // Straight down at x = 3.3: 10 − 0.33.
    close(
        field.intersect(&ray([3.3, 1.7, 10.0], [0.0, 0.0, -1.0])),
        10.0 - 0.33,
    );
    // Horizontally at height 0.5 from x = −8: the slope reaches 0.5 at x = 5.
    close(
        field.intersect(&ray([-8.0, 0.2, 0.5], [1.0, 0.0, 0.0])),
        13.0,
    );
    // Oblique, across many cells in both axes: the hit lies on the slope.
    let r = ray([-9.0, -4.0, 3.0], [1.0, 0.6, -0.2]);
    let t = field.intersect(&r).unwrap();
    let p = r.at(t);
    assert!((p.z - 0.1 * p.x).abs() < 1e-9, "{p:?}");
    // Going the other way (negative steps).
    let r = ray([9.0, 4.0, 3.0], [-1.0, -0.6, -0.4]);
    let p = r.at(field.intersect(&r).unwrap());
    assert!((p.z - 0.1 * p.x).abs() < 1e-9, "{p:?}");
    // Off the grid: none.
    assert_eq!(
        field.intersect(&ray([20.0, 0.0, 5.0], [0.0, 0.0, -1.0])),
        None
    );
    // A bump: one raised node; the hit agrees with the triangulated height.
    let mut bump = vec![vec![0.0; 5]; 5];
    bump[2][2] = 2.0;
    let field = HeightField::new([0.0, 0.0], 1.0, bump).unwrap();
    for &(x, y) in &[(2.0, 2.0), (1.5, 2.2), (2.7, 1.4), (2.0, 2.9)] {
        let t = field
            .intersect(&ray([x, y, 10.0], [0.0, 0.0, -1.0]))
            .unwrap();
        let h = field.height_at(x, y).unwrap();
        assert!((10.0 - t - h).abs() < 1e-9, "({x}, {y}): {t} vs {h}");
    }
    assert_eq!(field.height_at(2.0, 2.0), Some(2.0));
    assert_eq!(field.height_at(1.5, 2.0), Some(1.0));
}

#[test]
fn world_returns_the_nearest_surface_and_distances() {
    let world = World {
        surfaces: vec![
            Surface {
                shape: Shape::Ground { height_m: 0.0 },
                reflectivity: 10,
                mirror_fraction: 0.0,
            },
            Surface {
                shape: Shape::Box {
                    center: Vector3::new(10.0, 0.0, 2.0),
                    half_size: Vector3::new(1.0, 1.0, 2.0),
                    rotation: Rotation3::identity(),
                },
                reflectivity: 20,
                mirror_fraction: 0.0,
            },
            Surface {
                shape: Shape::Cylinder {
                    base: Vector3::new(5.0, 0.0, 0.0),
                    radius: 0.5,
                    height: 1.0,
                },
                reflectivity: 30,
                mirror_fraction: 0.0,
            },
        ],
    };
    // At height 2 the pole (1 m tall) is passed over and the box is hit.
    let h = world
        .cast(&ray([0.0, 0.0, 2.0], [1.0, 0.0, 0.0]), 100.0)
        .unwrap();
    assert_eq!((h.surface, h.reflectivity), (1, 20));
    assert!((h.distance_m - 9.0).abs() < 1e-12);
    // At height 0.5 the pole is nearer.
    let h = world
        .cast(&ray([0.0, 0.0, 0.5], [1.0, 0.0, 0.0]), 100.0)
        .unwrap();
    assert_eq!(h.surface, 2);
    assert!((h.distance_m - 4.5).abs() < 1e-12);
    // Beyond the maximum range: nothing.
    assert!(
        world
            .cast(&ray([0.0, 0.0, 2.0], [1.0, 0.0, 0.0]), 8.0)
            .is_none()
    );
    // Distances to surfaces.
    let d = |id, p: [f64; 3]| {
        world
            .distance_to_surface(id, &Vector3::new(p[0], p[1], p[2]))
            .unwrap()
    };
    assert!((d(0, [3.0, 4.0, -0.25]) - 0.25).abs() < 1e-12);
    assert!((d(1, [8.0, 0.0, 2.0]) - 1.0).abs() < 1e-12); // outside, facing x = 9
    assert!((d(1, [10.5, 0.0, 2.0]) - 0.5).abs() < 1e-12); // inside
    assert!((d(1, [12.0, 2.0, 2.0]) - 2f64.sqrt()).abs() < 1e-12); // off an edge
    assert!((d(2, [5.0, 2.0, 0.5]) - 1.5).abs() < 1e-12);
    assert!((d(2, [5.0, 0.0, 3.0]) - 2.0).abs() < 1e-12); // above the cap
    assert!(world.distance_to_surface(9, &Vector3::zeros()).is_none());
}
