//! The study's view of a georeferenced cloud: points in file order with the
//! fields that tie them to the simulation's truth, and the alignment of two
//! clouds decoded from the same packets.

use std::path::Path;

use crate::error::{Error, Result};
use nalgebra::Vector3;
use simulate::{TruthIndex, TruthPoint};

/// A cloud as `convert` wrote it, column by column, in file order.
#[derive(Debug, Default)]
pub struct StudyCloud {
    /// ENU metres.
    pub xyz: Vec<Vector3<f64>>,
    /// GPS seconds.
    pub time_gps_s: Vec<f64>,
    /// Laser ring (extra bytes `ring`).
    pub ring: Vec<u16>,
    /// Raw range bits (extra bytes `range`, f32 metres).
    pub range_bits: Vec<u32>,
    /// Intensity.
    pub intensity: Vec<u16>,
}

impl StudyCloud {
    /// Reads a LAS/LAZ file written by `convert` (extra bytes `ring`, `range`).
    pub fn read(path: &Path) -> Result<StudyCloud> {
        let mut reader = las::Reader::from_path(path).map_err(|source| Error::Las {
            path: path.to_owned(),
            source,
        })?;
        let data = reader.read_all().map_err(|source| Error::Las {
            path: path.to_owned(),
            source,
        })?;
        let mut cloud = StudyCloud::default();
        for (i, p) in data.points().enumerate() {
            let p = p.map_err(|source| Error::LasPoint {
                path: path.to_owned(),
                index: i,
                source,
            })?;
            let lacks = |lacks| Error::PointLacks {
                path: path.to_owned(),
                index: i,
                lacks,
            };
            let Some(t) = p.gps_time else {
                return Err(lacks("has no GPS time"));
            };
            let e = &p.extra_bytes;
            if e.len() < 6 {
                return Err(lacks("lacks the ring and range extra bytes"));
            }
            cloud.xyz.push(Vector3::new(p.x, p.y, p.z));
            cloud.time_gps_s.push(t + 1.0e9);
            cloud.ring.push(u16::from_le_bytes([e[0], e[1]]));
            cloud
                .range_bits
                .push(u32::from_le_bytes([e[2], e[3], e[4], e[5]]));
            cloud.intensity.push(p.intensity);
        }
        Ok(cloud)
    }

    /// Number of points.
    pub fn len(&self) -> usize {
        self.xyz.len()
    }

    /// Range of point `i`, metres.
    pub fn range_m(&self, i: usize) -> f64 {
        f64::from(f32::from_bits(self.range_bits[i]))
    }

    fn same_return(&self, i: usize, other: &StudyCloud, j: usize) -> bool {
        self.ring[i] == other.ring[j]
            && self.range_bits[i] == other.range_bits[j]
            && self.intensity[i] == other.intensity[j]
    }

    /// For each point of `self`, its index in `other`, when both clouds hold
    /// returns of the same packets in the same order and differ only by
    /// points one of them dropped (no pose: outside the trajectory, across a
    /// gap). Points are paired only inside runs where both clouds agree on
    /// the return (ring, raw range, intensity) for at least `RUN` points, so
    /// a pair is never a guess.
    pub fn align_to(&self, other: &StudyCloud) -> Result<Vec<Option<usize>>> {
        const RUN: usize = 32;
        const REACH: usize = 400_000;
        let agree_from = |i: usize, j: usize| -> bool {
            i + RUN <= self.len()
                && j + RUN <= other.len()
                && (0..RUN).all(|k| self.same_return(i + k, other, j + k))
        };
        let mut pairs = vec![None; self.len()];
        let (mut i, mut j) = (0usize, 0usize);
        let mut paired = 0usize;
        while i < self.len() && j < other.len() {
            if self.same_return(i, other, j) {
                pairs[i] = Some(j);
                paired += 1;
                i += 1;
                j += 1;
                continue;
            }
            // Resynchronise: the nearest skip of either cloud after which
            // both agree for a run.
            let mut found = None;
            for skip in 1..REACH {
                if j + skip < other.len() && agree_from(i, j + skip) {
                    found = Some((i, j + skip));
                    break;
                }
                if i + skip < self.len() && agree_from(i + skip, j) {
                    found = Some((i + skip, j));
                    break;
                }
                if i + skip >= self.len() && j + skip >= other.len() {
                    break;
                }
            }
            match found {
                Some((a, b)) => (i, j) = (a, b),
                None => break,
            }
        }
        if paired < RUN {
            return Err(Error::Unusable {
                found: format!(
                    "the two clouds share no run of {RUN} returns: not the same packets"
                ),
            });
        }
        Ok(pairs)
    }

    /// For each point, its true firing (ring and time within `tolerance_s`).
    pub fn match_truth<'t>(
        &self,
        truth: &'t TruthIndex,
        tolerance_s: f64,
    ) -> Vec<Option<&'t TruthPoint>> {
        (0..self.len())
            .map(|i| truth.find(self.ring[i], self.time_gps_s[i], tolerance_s))
            .collect()
    }
}

/// Root mean square of `values` (0 for none).
pub fn rms(values: impl IntoIterator<Item = f64>) -> f64 {
    let (mut sum, mut n) = (0.0, 0usize);
    for v in values {
        sum += v * v;
        n += 1;
    }
    if n == 0 { 0.0 } else { (sum / n as f64).sqrt() }
}
