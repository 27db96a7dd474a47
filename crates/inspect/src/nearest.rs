//! A k-d tree over a reference cloud (kiddo's immutable tree, f64, squared
//! Euclidean metric) answering nearest-neighbour and radius queries.

use kiddo::{ImmutableKdTree, SquaredEuclidean};

use crate::error::{Error, Result};

/// The reference cloud B and its k-d tree; points are f64 metres.
pub struct PointTree {
    tree: ImmutableKdTree<f64, 3>,
    points: Vec<[f64; 3]>,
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
        let tree = ImmutableKdTree::new_from_slice(&points).map_err(|e| Error::InvalidOption {
            name: "reference cloud",
            message: format!("k-d tree: {e:?}"),
        })?;
        Ok(PointTree { tree, points })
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
        let r = self
            .tree
            .query(p)
            .nearest_one::<SquaredEuclidean<f64>>()
            .execute();
        (r.item as usize, r.distance.sqrt())
    }

    /// Calls `f` with the index of every point within `radius_m` of `p`
    /// (inclusive), in no particular order.
    pub fn for_each_within(&self, p: &[f64; 3], radius_m: f64, mut f: impl FnMut(usize)) {
        let found = self
            .tree
            .query(p)
            .within::<SquaredEuclidean<f64>>(radius_m * radius_m)
            .unsorted()
            .execute();
        for r in found {
            f(r.item as usize);
        }
    }
}
