//! A k-d tree over a reference cloud (kiddo's immutable tree, f64, squared
//! Euclidean metric) answering nearest-neighbour and radius queries.
//!
//! An axis on which every point has the same value is left out of the
//! tree: a tree cannot split on it (every point of a cloud along a line
//! would share its leaves, and each query would scan them all), and it
//! adds the same squared distance to every point, so the nearest points
//! are those of the tree over the other axes.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::error::{Error, Result};

/// The reference cloud B and its k-d tree; points are f64 metres.
pub struct PointTree {
    tree: AxesTree,
    /// The value every point has on each constant axis (`None`: it varies).
    constant: [Option<f64>; 3],
    points: Vec<[f64; 3]>,
}

/// The k-d tree over the axes on which the points vary.
enum AxesTree {
    /// Over x, y, z.
    Three(ImmutableKdTree<f64, 3>),
    /// Over these two axes.
    Two(ImmutableKdTree<f64, 2>, [usize; 2]),
    /// Over this axis (a cloud along a line parallel to it).
    One(ImmutableKdTree<f64, 1>, usize),
    /// No axis varies: every point is the same.
    None,
}

impl std::fmt::Debug for PointTree {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("PointTree")
            .field("points", &self.points.len())
            .finish_non_exhaustive()
    }
}

impl PointTree {
    /// Builds the tree (at least one point, at most `u32::MAX`, all finite).
    pub fn new(points: Vec<[f64; 3]>) -> Result<PointTree> {
        if points.is_empty() {
            return Err(Error::InvalidOption {
                name: "reference cloud",
                message: "has no points".into(),
            });
        }
        if points.len() as u64 > u64::from(u32::MAX) {
            return Err(Error::InvalidOption {
                name: "reference cloud",
                message: format!("{} points, more than {}", points.len(), u32::MAX),
            });
        }
        if let Some(i) = points.iter().position(|p| p.iter().any(|c| !c.is_finite())) {
            return Err(Error::InvalidOption {
                name: "reference cloud",
                message: format!("point {i} has a non-finite coordinate"),
            });
        }
        let constant = [0, 1, 2].map(|a| {
            let v = points[0][a];
            points.iter().all(|p| p[a] == v).then_some(v)
        });
        let varying: Vec<usize> = (0..3).filter(|&a| constant[a].is_none()).collect();
        let built = |e: kiddo::kd_tree::ConstructionError| Error::InvalidOption {
            name: "reference cloud",
            message: format!("k-d tree: {e:?}"),
        };
        let tree = match varying[..] {
            [_, _, _] => AxesTree::Three(ImmutableKdTree::new_from_slice(&points).map_err(built)?),
            [a, b] => {
                let axes: Vec<[f64; 2]> = points.iter().map(|p| [p[a], p[b]]).collect();
                AxesTree::Two(
                    ImmutableKdTree::new_from_slice(&axes).map_err(built)?,
                    [a, b],
                )
            }
            [a] => {
                let axis: Vec<[f64; 1]> = points.iter().map(|p| [p[a]]).collect();
                AxesTree::One(ImmutableKdTree::new_from_slice(&axis).map_err(built)?, a)
            }
            _ => AxesTree::None,
        };
        Ok(PointTree {
            tree,
            constant,
            points,
        })
    }

    /// The squared distance from `p` to every point along the constant
    /// axes, m².
    fn constant_distance2(&self, p: &[f64; 3]) -> f64 {
        (0..3)
            .filter_map(|a| self.constant[a].map(|v| (p[a] - v) * (p[a] - v)))
            .sum()
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.points.len()
    }

    /// Whether the tree is empty (never, by construction).
    pub fn is_empty(&self) -> bool {
        self.points.is_empty()
    }

    /// The points, in the order given to [`PointTree::new`].
    pub fn points(&self) -> &[[f64; 3]] {
        &self.points
    }

    /// The nearest point to `p`: its index and its distance, metres.
    pub fn nearest(&self, p: &[f64; 3]) -> (usize, f64) {
        let (item, d2) = match &self.tree {
            AxesTree::Three(tree) => {
                let r = tree
                    .query(p)
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute();
                return (r.item as usize, r.distance.sqrt());
            }
            AxesTree::Two(tree, [a, b]) => {
                let r = tree
                    .query(&[p[*a], p[*b]])
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute();
                (r.item, r.distance)
            }
            AxesTree::One(tree, a) => {
                let r = tree
                    .query(&[p[*a]])
                    .nearest_one::<SquaredEuclidean<f64>>()
                    .execute();
                (r.item, r.distance)
            }
            AxesTree::None => (0, 0.0),
        };
        (item as usize, (d2 + self.constant_distance2(p)).sqrt())
    }

    /// Calls `f` with the index of every point within `radius_m` of `p`
    /// (inclusive), in no particular order.
    pub fn for_each_within(&self, p: &[f64; 3], radius_m: f64, mut f: impl FnMut(usize)) {
        let r2 = radius_m * radius_m;
        let found = match &self.tree {
            AxesTree::Three(tree) => tree
                .query(p)
                .within::<SquaredEuclidean<f64>>(r2)
                .unsorted()
                .execute(),
            tree => {
                // What the constant axes leave of the radius for the others.
                let rest2 = r2 - self.constant_distance2(p);
                if rest2 < 0.0 {
                    return;
                }
                match tree {
                    AxesTree::Two(tree, [a, b]) => tree
                        .query(&[p[*a], p[*b]])
                        .within::<SquaredEuclidean<f64>>(rest2)
                        .unsorted()
                        .execute(),
                    AxesTree::One(tree, a) => tree
                        .query(&[p[*a]])
                        .within::<SquaredEuclidean<f64>>(rest2)
                        .unsorted()
                        .execute(),
                    _ => {
                        (0..self.points.len()).for_each(f);
                        return;
                    }
                }
            }
        };
        for r in found {
            f(r.item as usize);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn brute_nearest(points: &[[f64; 3]], p: &[f64; 3]) -> f64 {
        points
            .iter()
            .map(|b| ((p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2) + (p[2] - b[2]).powi(2)).sqrt())
            .fold(f64::INFINITY, f64::min)
    }

    fn brute_within(points: &[[f64; 3]], p: &[f64; 3], r: f64) -> Vec<usize> {
        (0..points.len())
            .filter(|&i| {
                let b = points[i];
                (p[0] - b[0]).powi(2) + (p[1] - b[1]).powi(2) + (p[2] - b[2]).powi(2) <= r * r
            })
            .collect()
    }

    /// Issue 16, item 16: `compare` of a cloud whose points all lie on one
    /// line (x = z = 0) took 47 s: the tree split on axes where every
    /// point had the same value. Constant axes are left out of the tree;
    /// the answers equal brute force on a line, a plane and a single point
    /// repeated, for queries on and off the constant axes.
    #[test]
    fn compare_on_a_line_a_plane_and_one_repeated_point_equals_brute_force() {
        let line: Vec<[f64; 3]> = (0..2000).map(|i| [0.0, f64::from(i) * 0.01, 0.0]).collect();
        let plane: Vec<[f64; 3]> = (0..2000)
            .map(|i| [f64::from(i % 50) * 0.1, 2.0, f64::from(i / 50) * 0.1])
            .collect();
        let point = vec![[1.0, 2.0, 3.0]; 50];
        let queries = [
            [0.0, 3.333, 0.0],
            [0.2, 7.0, -0.1],
            [1.05, 2.5, 0.33],
            [1.0, 2.0, 3.0],
            [-4.0, 30.0, 9.0],
        ];
        for (name, cloud) in [("line", line), ("plane", plane), ("point", point)] {
            let tree = PointTree::new(cloud.clone()).unwrap();
            for q in &queries {
                let (i, d) = tree.nearest(q);
                let want = brute_nearest(&cloud, q);
                assert!((d - want).abs() < 1e-12, "{name} {q:?}: {d} vs {want}");
                assert!((brute_nearest(&[cloud[i]], q) - want).abs() < 1e-12);
                for r in [0.05, 0.3, 2.0] {
                    let mut got = Vec::new();
                    tree.for_each_within(q, r, |i| got.push(i));
                    got.sort_unstable();
                    assert_eq!(got, brute_within(&cloud, q, r), "{name} {q:?} r = {r}");
                }
            }
        }
    }
}
