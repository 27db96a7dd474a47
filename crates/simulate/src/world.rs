//! The scene's surfaces in the world frame (ENU, metres) and exact ray
//! casting against them.
//!
//! Every primitive answers the nearest intersection of a ray with the
//! closed-form solution of its shape: ray–plane, ray–box by the slab method
//! in the box's own (yawed) frame, ray–cylinder by the quadratic of the
//! lateral surface plus the two caps, ray–rectangle (a bounded plane at any
//! angle), and ray–triangle (Möller–Trumbore) for the two triangles of each
//! height-field cell, visited along the ray by a grid walk
//! (Amanatides–Woo).

use nalgebra::{Rotation3, Vector3};
use serde::{Deserialize, Serialize};

/// Distances along a ray below this are not hits, metres (self-intersection guard).
pub const MIN_HIT_DISTANCE_M: f64 = 1e-9;

/// A ray: origin and unit direction, world frame (ENU), metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Ray {
    /// Origin, metres.
    pub origin: Vector3<f64>,
    /// Unit direction.
    pub direction: Vector3<f64>,
}

impl Ray {
    /// The point at distance `t` along the ray, metres.
    pub fn at(&self, t: f64) -> Vector3<f64> {
        self.origin + self.direction * t
    }
}

/// The nearest intersection of a ray with the scene.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Hit {
    /// Distance along the ray, metres.
    pub distance_m: f64,
    /// Index of the surface hit in [`World::surfaces`].
    pub surface: u32,
    /// Reflectivity of the surface, 0–255.
    pub reflectivity: u8,
}

/// One primitive surface of the world, ENU metres.
#[derive(Debug, Clone, PartialEq)]
pub enum Shape {
    /// The horizontal plane z = `height_m`, unbounded.
    Ground {
        /// Height of the plane, metres (ENU up).
        height_m: f64,
    },
    /// A height field: heights on a regular grid, two triangles per cell.
    HeightField(HeightField),
    /// A box yawed about the vertical axis.
    Box {
        /// Centre, metres.
        center: Vector3<f64>,
        /// Half sizes along the box's own x, y, z axes, metres.
        half_size: Vector3<f64>,
        /// Box frame → world (rotation about up by the yaw).
        rotation: Rotation3<f64>,
    },
    /// A vertical cylinder with flat caps.
    Cylinder {
        /// Centre of the bottom cap, metres.
        base: Vector3<f64>,
        /// Radius, metres.
        radius: f64,
        /// Height above the base, metres.
        height: f64,
    },
    /// A rectangle at any angle: a bounded plane.
    Rectangle {
        /// Centre point, metres.
        center: Vector3<f64>,
        /// Unit normal.
        normal: Vector3<f64>,
        /// Unit in-plane axis u (horizontal unless the plane is horizontal).
        u: Vector3<f64>,
        /// Unit in-plane axis v = normal × u.
        v: Vector3<f64>,
        /// Half extents along u and v, metres.
        half_extents: [f64; 2],
    },
}

/// A grid of heights, rows along north (y), columns along east (x).
#[derive(Debug, Clone, PartialEq)]
pub struct HeightField {
    /// East, north of grid node (0, 0), metres.
    pub origin: [f64; 2],
    /// Node spacing, metres.
    pub cell: f64,
    /// Heights, `heights[row][col]`, metres; row r is at y = origin.y + r·cell.
    pub heights: Vec<Vec<f64>>,
    min_height: f64,
    max_height: f64,
}

impl HeightField {
    /// A height field; `None` when it has fewer than 2×2 nodes, ragged rows,
    /// a non-positive cell or non-finite values.
    pub fn new(origin: [f64; 2], cell: f64, heights: Vec<Vec<f64>>) -> Option<Self> {
        let cols = heights.first()?.len();
        if heights.len() < 2
            || cols < 2
            || heights.iter().any(|r| r.len() != cols)
            || !(cell > 0.0 && cell.is_finite())
            || heights.iter().flatten().any(|h| !h.is_finite())
        {
            return None;
        }
        let min_height = heights
            .iter()
            .flatten()
            .copied()
            .fold(f64::INFINITY, f64::min);
        let max_height = heights
            .iter()
            .flatten()
            .copied()
            .fold(f64::NEG_INFINITY, f64::max);
        Some(HeightField {
            origin,
            cell,
            heights,
            min_height,
            max_height,
        })
    }

    fn rows(&self) -> usize {
        self.heights.len()
    }

    fn cols(&self) -> usize {
        self.heights[0].len()
    }

    fn node(&self, row: usize, col: usize) -> Vector3<f64> {
        Vector3::new(
            self.origin[0] + col as f64 * self.cell,
            self.origin[1] + row as f64 * self.cell,
            self.heights[row][col],
        )
    }

    /// The two triangles of cell (row, col) (split along the diagonal from
    /// node (row, col) to node (row + 1, col + 1)).
    pub fn cell_triangles(&self, row: usize, col: usize) -> [[Vector3<f64>; 3]; 2] {
        let a = self.node(row, col);
        let b = self.node(row, col + 1);
        let c = self.node(row + 1, col + 1);
        let d = self.node(row + 1, col);
        [[a, b, c], [a, c, d]]
    }

    /// Height of the triangulated surface at (x, y), when inside the grid.
    pub fn height_at(&self, x: f64, y: f64) -> Option<f64> {
        let fx = (x - self.origin[0]) / self.cell;
        let fy = (y - self.origin[1]) / self.cell;
        let max_c = (self.cols() - 1) as f64;
        let max_r = (self.rows() - 1) as f64;
        if !(0.0..=max_c).contains(&fx) || !(0.0..=max_r).contains(&fy) {
            return None;
        }
        let col = (fx.floor() as usize).min(self.cols() - 2);
        let row = (fy.floor() as usize).min(self.rows() - 2);
        let (u, v) = (fx - col as f64, fy - row as f64);
        let h = |r: usize, c: usize| self.heights[r][c];
        Some(if u >= v {
            // Triangle a-b-c.
            h(row, col)
                + u * (h(row, col + 1) - h(row, col))
                + v * (h(row + 1, col + 1) - h(row, col + 1))
        } else {
            // Triangle a-c-d.
            h(row, col)
                + v * (h(row + 1, col) - h(row, col))
                + u * (h(row + 1, col + 1) - h(row + 1, col))
        })
    }

    /// Nearest intersection distance of a ray with the height field.
    pub fn intersect(&self, ray: &Ray) -> Option<f64> {
        let x0 = self.origin[0];
        let y0 = self.origin[1];
        let x1 = x0 + (self.cols() - 1) as f64 * self.cell;
        let y1 = y0 + (self.rows() - 1) as f64 * self.cell;
        let lo = Vector3::new(x0, y0, self.min_height);
        let hi = Vector3::new(x1, y1, self.max_height);
        let (t_enter, t_exit) = slab(ray, &lo, &hi)?;
        let t_start = t_enter.max(0.0);
        let p = ray.at(t_start);
        let mut col = (((p.x - x0) / self.cell).floor().max(0.0) as usize).min(self.cols() - 2);
        let mut row = (((p.y - y0) / self.cell).floor().max(0.0) as usize).min(self.rows() - 2);
        let d = ray.direction;
        let step_c: isize = if d.x > 0.0 { 1 } else { -1 };
        let step_r: isize = if d.y > 0.0 { 1 } else { -1 };
        let next_boundary = |index: usize, step: isize, origin: f64| {
            origin + (index as f64 + if step > 0 { 1.0 } else { 0.0 }) * self.cell
        };
        let t_to = |boundary: f64, o: f64, dd: f64| {
            if dd.abs() < 1e-300 {
                f64::INFINITY
            } else {
                (boundary - o) / dd
            }
        };
        let mut t_max_c = t_to(next_boundary(col, step_c, x0), ray.origin.x, d.x);
        let mut t_max_r = t_to(next_boundary(row, step_r, y0), ray.origin.y, d.y);
        let t_delta_c = if d.x.abs() < 1e-300 {
            f64::INFINITY
        } else {
            self.cell / d.x.abs()
        };
        let t_delta_r = if d.y.abs() < 1e-300 {
            f64::INFINITY
        } else {
            self.cell / d.y.abs()
        };
        loop {
            let mut best: Option<f64> = None;
            for tri in self.cell_triangles(row, col) {
                if let Some(t) = ray_triangle(ray, &tri[0], &tri[1], &tri[2]) {
                    best = Some(best.map_or(t, |b: f64| b.min(t)));
                }
            }
            if let Some(t) = best {
                return Some(t);
            }
            // Advance to the next cell along the ray's projection.
            let t_next = t_max_c.min(t_max_r);
            if t_next > t_exit {
                return None;
            }
            if t_max_c < t_max_r {
                let c = col as isize + step_c;
                if c < 0 || c > self.cols() as isize - 2 {
                    return None;
                }
                col = c as usize;
                t_max_c += t_delta_c;
            } else {
                let r = row as isize + step_r;
                if r < 0 || r > self.rows() as isize - 2 {
                    return None;
                }
                row = r as usize;
                t_max_r += t_delta_r;
            }
        }
    }
}

/// One surface: a shape with a reflectivity.
#[derive(Debug, Clone, PartialEq)]
pub struct Surface {
    /// The shape.
    pub shape: Shape,
    /// Reflectivity, 0–255, as the LiDAR reports it.
    pub reflectivity: u8,
    /// Fraction of the beams hitting it that are reflected specularly (a
    /// polished surface: 0 matte, 1 mirror). A reflected beam goes on to
    /// the next surface and the sensor reports the whole path length along
    /// the original beam: a ghost point behind this surface.
    pub mirror_fraction: f64,
}

/// All surfaces of a scene; a surface's id is its index here.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct World {
    /// The surfaces (ground or height field first, then boxes, cylinders and
    /// planes in file order).
    pub surfaces: Vec<Surface>,
}

impl World {
    /// The surfaces; a [`Hit::surface`] indexes this slice.
    pub fn surfaces(&self) -> &[Surface] {
        &self.surfaces
    }

    /// The nearest hit of a ray within `max_distance_m`.
    pub fn cast(&self, ray: &Ray, max_distance_m: f64) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (i, s) in self.surfaces.iter().enumerate() {
            if let Some(t) = s.shape.intersect(ray)
                && t <= max_distance_m
                && best.is_none_or(|b| t < b.distance_m)
            {
                best = Some(Hit {
                    distance_m: t,
                    surface: i as u32,
                    reflectivity: s.reflectivity,
                });
            }
        }
        best
    }

    /// The nearest hit of a ray within `max_distance_m` on any surface but
    /// `skip` (the mirror a reflected beam leaves).
    pub fn cast_except(&self, ray: &Ray, max_distance_m: f64, skip: u32) -> Option<Hit> {
        let mut best: Option<Hit> = None;
        for (i, s) in self.surfaces.iter().enumerate() {
            if i as u32 == skip {
                continue;
            }
            if let Some(t) = s.shape.intersect(ray)
                && t <= max_distance_m
                && best.is_none_or(|b| t < b.distance_m)
            {
                best = Some(Hit {
                    distance_m: t,
                    surface: i as u32,
                    reflectivity: s.reflectivity,
                });
            }
        }
        best
    }

    /// Distance from a point to surface `id`, metres (`None` for an unknown id).
    pub fn distance_to_surface(&self, id: u32, p: &Vector3<f64>) -> Option<f64> {
        self.surfaces.get(id as usize).map(|s| s.shape.distance(p))
    }

    /// Distance from a point to the nearest surface, metres.
    pub fn distance_to_nearest(&self, p: &Vector3<f64>) -> f64 {
        self.surfaces
            .iter()
            .map(|s| s.shape.distance(p))
            .fold(f64::INFINITY, f64::min)
    }
}

impl Shape {
    /// Nearest intersection distance of a ray with the shape (> [`MIN_HIT_DISTANCE_M`]).
    pub fn intersect(&self, ray: &Ray) -> Option<f64> {
        match self {
            Shape::Ground { height_m } => {
                ray_plane(ray, &Vector3::new(0.0, 0.0, *height_m), &Vector3::z())
            }
            Shape::HeightField(h) => h.intersect(ray),
            Shape::Box {
                center,
                half_size,
                rotation,
            } => ray_box(ray, center, half_size, rotation),
            Shape::Cylinder {
                base,
                radius,
                height,
            } => ray_cylinder(ray, base, *radius, *height),
            Shape::Rectangle {
                center,
                normal,
                u,
                v,
                half_extents,
            } => ray_rectangle(ray, center, normal, u, v, *half_extents),
        }
    }

    /// Unit normal of the shape's surface at a point on it (`None` for a
    /// height field); its sign is not meaningful (reflection ignores it).
    pub fn normal_at(&self, p: &Vector3<f64>) -> Option<Vector3<f64>> {
        match self {
            Shape::Ground { .. } => Some(Vector3::z()),
            Shape::HeightField(_) => None,
            Shape::Rectangle { normal, .. } => Some(*normal),
            Shape::Box {
                center,
                half_size,
                rotation,
            } => {
                let q = rotation.inverse() * (p - center);
                let r = q.component_div(half_size).abs();
                let axis = r.imax();
                let mut n = Vector3::zeros();
                n[axis] = 1.0;
                Some(rotation * n)
            }
            Shape::Cylinder {
                base,
                radius,
                height,
            } => {
                let q = p - base;
                let radial = (q.x * q.x + q.y * q.y).sqrt();
                if (radial - radius).abs() < q.z.abs().min((q.z - height).abs()) {
                    Vector3::new(q.x, q.y, 0.0).try_normalize(1e-12)
                } else {
                    Some(Vector3::z())
                }
            }
        }
    }

    /// Distance from a point to the shape's surface, metres (for the height
    /// field: the vertical distance to the triangulated surface, or the
    /// distance to the nearest node outside the grid).
    pub fn distance(&self, p: &Vector3<f64>) -> f64 {
        match self {
            Shape::Ground { height_m } => (p.z - height_m).abs(),
            Shape::HeightField(h) => match h.height_at(p.x, p.y) {
                Some(z) => (p.z - z).abs(),
                None => f64::INFINITY,
            },
            Shape::Box {
                center,
                half_size,
                rotation,
            } => {
                let q = rotation.inverse() * (p - center);
                let d = q.abs() - half_size;
                let outside = d.map(|x| x.max(0.0)).norm();
                let inside = d.max().min(0.0);
                (outside + inside).abs()
            }
            Shape::Cylinder {
                base,
                radius,
                height,
            } => {
                let q = p - base;
                let radial = (q.x * q.x + q.y * q.y).sqrt() - radius;
                let axial = (q.z - height / 2.0).abs() - height / 2.0;
                let outside = (radial.max(0.0).powi(2) + axial.max(0.0).powi(2)).sqrt();
                let inside = radial.max(axial).min(0.0);
                (outside + inside).abs()
            }
            Shape::Rectangle {
                center,
                normal,
                u,
                v,
                half_extents,
            } => {
                let q = p - center;
                let du = (q.dot(u).abs() - half_extents[0]).max(0.0);
                let dv = (q.dot(v).abs() - half_extents[1]).max(0.0);
                let dn = q.dot(normal);
                (du * du + dv * dv + dn * dn).sqrt()
            }
        }
    }
}

/// Ray–plane: the plane through `point` with unit `normal`, unbounded.
pub fn ray_plane(ray: &Ray, point: &Vector3<f64>, normal: &Vector3<f64>) -> Option<f64> {
    let denom = normal.dot(&ray.direction);
    if denom.abs() < 1e-15 {
        return None;
    }
    let t = normal.dot(&(point - ray.origin)) / denom;
    (t > MIN_HIT_DISTANCE_M).then_some(t)
}

/// Entry and exit distances of a ray through an axis-aligned box (slab
/// method); `None` when it misses or the box is behind.
fn slab(ray: &Ray, lo: &Vector3<f64>, hi: &Vector3<f64>) -> Option<(f64, f64)> {
    let mut t0 = f64::NEG_INFINITY;
    let mut t1 = f64::INFINITY;
    for i in 0..3 {
        let o = ray.origin[i];
        let d = ray.direction[i];
        if d.abs() < 1e-300 {
            if o < lo[i] || o > hi[i] {
                return None;
            }
        } else {
            let a = (lo[i] - o) / d;
            let b = (hi[i] - o) / d;
            let (a, b) = if a < b { (a, b) } else { (b, a) };
            t0 = t0.max(a);
            t1 = t1.min(b);
        }
    }
    (t0 <= t1 && t1 > MIN_HIT_DISTANCE_M).then_some((t0, t1))
}

/// Ray–box: a box of half sizes `half_size` centred at `center`, whose
/// axes are `rotation` (box frame → world). Returns the entry distance, or
/// the exit distance for a ray starting inside.
pub fn ray_box(
    ray: &Ray,
    center: &Vector3<f64>,
    half_size: &Vector3<f64>,
    rotation: &Rotation3<f64>,
) -> Option<f64> {
    let inv = rotation.inverse();
    let local = Ray {
        origin: inv * (ray.origin - center),
        direction: inv * ray.direction,
    };
    let (t0, t1) = slab(&local, &-half_size, half_size)?;
    if t0 > MIN_HIT_DISTANCE_M {
        Some(t0)
    } else {
        (t1 > MIN_HIT_DISTANCE_M).then_some(t1)
    }
}

/// Ray–cylinder: vertical axis through `base` (centre of the bottom cap),
/// `radius`, `height`; lateral surface and both caps.
pub fn ray_cylinder(ray: &Ray, base: &Vector3<f64>, radius: f64, height: f64) -> Option<f64> {
    let o = ray.origin - base;
    let d = ray.direction;
    let mut best = f64::INFINITY;
    // Lateral: (ox + t dx)² + (oy + t dy)² = r², 0 ≤ z ≤ h.
    let a = d.x * d.x + d.y * d.y;
    if a > 1e-300 {
        let b = o.x * d.x + o.y * d.y;
        let c = o.x * o.x + o.y * o.y - radius * radius;
        let disc = b * b - a * c;
        if disc >= 0.0 {
            let sq = disc.sqrt();
            // Numerically stable roots.
            let q = -(b + b.signum() * sq);
            let roots = if q != 0.0 { [q / a, c / q] } else { [0.0, 0.0] };
            for t in roots {
                let z = o.z + t * d.z;
                if t > MIN_HIT_DISTANCE_M && (0.0..=height).contains(&z) {
                    best = best.min(t);
                }
            }
        }
    }
    // Caps: z = 0 and z = h, within the radius.
    if d.z.abs() > 1e-300 {
        for zc in [0.0, height] {
            let t = (zc - o.z) / d.z;
            if t > MIN_HIT_DISTANCE_M {
                let x = o.x + t * d.x;
                let y = o.y + t * d.y;
                if x * x + y * y <= radius * radius {
                    best = best.min(t);
                }
            }
        }
    }
    best.is_finite().then_some(best)
}

/// Ray–rectangle: the plane through `center` with unit `normal`, bounded
/// to |u·(p − c)| ≤ half_extents[0] and |v·(p − c)| ≤ half_extents[1].
pub fn ray_rectangle(
    ray: &Ray,
    center: &Vector3<f64>,
    normal: &Vector3<f64>,
    u: &Vector3<f64>,
    v: &Vector3<f64>,
    half_extents: [f64; 2],
) -> Option<f64> {
    let t = ray_plane(ray, center, normal)?;
    let q = ray.at(t) - center;
    (q.dot(u).abs() <= half_extents[0] && q.dot(v).abs() <= half_extents[1]).then_some(t)
}

/// Ray–triangle (Möller–Trumbore), both faces.
pub fn ray_triangle(
    ray: &Ray,
    a: &Vector3<f64>,
    b: &Vector3<f64>,
    c: &Vector3<f64>,
) -> Option<f64> {
    let e1 = b - a;
    let e2 = c - a;
    let p = ray.direction.cross(&e2);
    let det = e1.dot(&p);
    if det.abs() < 1e-15 {
        return None;
    }
    let inv = 1.0 / det;
    let s = ray.origin - a;
    let u = s.dot(&p) * inv;
    if !(0.0..=1.0).contains(&u) {
        return None;
    }
    let q = s.cross(&e1);
    let v = ray.direction.dot(&q) * inv;
    if v < 0.0 || u + v > 1.0 {
        return None;
    }
    let t = e2.dot(&q) * inv;
    (t > MIN_HIT_DISTANCE_M).then_some(t)
}

/// In-plane axes of a plane with unit `normal`: u horizontal (normal × up,
/// or east for a horizontal plane), v = normal × u.
pub fn plane_axes(normal: &Vector3<f64>) -> (Vector3<f64>, Vector3<f64>) {
    let h = normal.cross(&Vector3::z());
    let u = if h.norm() < 1e-9 {
        Vector3::x()
    } else {
        h.normalize()
    };
    let v = normal.cross(&u);
    (u, v)
}

/// Serialisable description of the world's surfaces (for `truth.toml`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SurfaceSummary {
    /// Surface id (index in [`World::surfaces`]).
    pub id: u32,
    /// `ground`, `height-field`, `box`, `cylinder` or `plane`.
    pub kind: String,
    /// Reflectivity, 0–255.
    pub reflectivity: u8,
}

impl World {
    /// One summary per surface, in id order.
    pub fn summaries(&self) -> Vec<SurfaceSummary> {
        self.surfaces
            .iter()
            .enumerate()
            .map(|(i, s)| SurfaceSummary {
                id: i as u32,
                kind: match s.shape {
                    Shape::Ground { .. } => "ground",
                    Shape::HeightField(_) => "height-field",
                    Shape::Box { .. } => "box",
                    Shape::Cylinder { .. } => "cylinder",
                    Shape::Rectangle { .. } => "plane",
                }
                .to_owned(),
                reflectivity: s.reflectivity,
            })
            .collect()
    }
}
