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
        StudyCloud::read_with(path, |p| {
            let t = p.gps_time.ok_or("has no GPS time")?;
            let e = &p.extra_bytes;
            if e.len() < 6 {
                return Err("lacks the ring and range extra bytes");
            }
            Ok((
                t,
                u16::from_le_bytes([e[0], e[1]]),
                u32::from_le_bytes([e[2], e[3], e[4], e[5]]),
            ))
        })
    }

    /// Reads a LUX cloud as the study reads clouds: `ring` holds the layer
    /// (extra byte 3), the range is not stored (0).
    pub fn read_lux(path: &Path) -> Result<StudyCloud> {
        StudyCloud::read_with(path, |p| match (p.gps_time, p.extra_bytes.get(3)) {
            (Some(t), Some(&layer)) => Ok((t, u16::from(layer), 0)),
            _ => Err("lacks a GPS time or a layer"),
        })
    }

    /// Reads every point of `path`; `fields` gives its adjusted GPS time,
    /// ring and range bits, or what it lacks.
    fn read_with(
        path: &Path,
        fields: impl Fn(&las::Point) -> std::result::Result<(f64, u16, u32), &'static str>,
    ) -> Result<StudyCloud> {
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
            let (t, ring, range_bits) = fields(&p).map_err(|lacks| Error::PointLacks {
                path: path.to_owned(),
                index: i,
                lacks,
            })?;
            cloud.xyz.push(Vector3::new(p.x, p.y, p.z));
            cloud.time_gps_s.push(t + 1.0e9);
            cloud.ring.push(ring);
            cloud.range_bits.push(range_bits);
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

#[cfg(test)]
mod tests {
    use super::*;

    /// A cloud of `n` distinct returns (ring, raw range, intensity differ
    /// from point to point), as if decoded from one run of packets.
    fn returns(n: usize) -> StudyCloud {
        let mut c = StudyCloud::default();
        for i in 0..n {
            c.xyz.push(Vector3::new(i as f64, 0.0, 0.0));
            c.time_gps_s.push(1.0e9 + i as f64 * 1e-5);
            c.ring.push((i % 16) as u16);
            c.range_bits.push((5.0 + i as f32 * 0.01).to_bits());
            c.intensity.push((i % 256) as u16);
        }
        c
    }

    fn without(c: &StudyCloud, dropped: &[std::ops::Range<usize>]) -> StudyCloud {
        let keep = |i: usize| !dropped.iter().any(|r| r.contains(&i));
        let mut out = StudyCloud::default();
        for i in (0..c.len()).filter(|&i| keep(i)) {
            out.xyz.push(c.xyz[i]);
            out.time_gps_s.push(c.time_gps_s[i]);
            out.ring.push(c.ring[i]);
            out.range_bits.push(c.range_bits[i]);
            out.intensity.push(c.intensity[i]);
        }
        out
    }

    #[test]
    fn align_pairs_every_return_across_points_either_cloud_dropped() {
        let full = returns(2000);
        let dropped = [100..110, 900..905, 1990..2000];
        let partial = without(&full, &dropped);
        // Full against partial: dropped points unpaired, the others at
        // their index in the partial cloud.
        let pairs = full.align_to(&partial).unwrap();
        let mut next = 0;
        for (i, pair) in pairs.iter().enumerate() {
            if dropped.iter().any(|r| r.contains(&i)) {
                assert_eq!(*pair, None, "point {i}");
            } else {
                assert_eq!(*pair, Some(next), "point {i}");
                next += 1;
            }
        }
        assert_eq!(next, partial.len());
        // Partial against full: every point paired, skipping the gaps.
        let back = partial.align_to(&full).unwrap();
        for (j, pair) in back.iter().enumerate() {
            assert_eq!(pair.map(|i| pairs[i]), Some(Some(j)), "point {j}");
        }
    }

    #[test]
    fn clouds_of_other_packets_do_not_pair() {
        let a = returns(500);
        let mut b = returns(500);
        for r in &mut b.range_bits {
            *r ^= 1;
        }
        assert!(matches!(a.align_to(&b), Err(Error::Unusable { .. })));
    }

    #[test]
    fn rms_of_known_values() {
        assert_eq!(rms([3.0, 4.0]), 12.5f64.sqrt());
        assert_eq!(rms([-2.0; 7]), 2.0);
        assert_eq!(rms(std::iter::empty()), 0.0);
    }

    #[test]
    fn reading_a_missing_cloud_names_it() {
        let path = Path::new("/nonexistent/reference.las");
        let err = StudyCloud::read(path).unwrap_err();
        assert!(
            matches!(&err, Error::Las { path: p, .. } if p == path),
            "{err:?}"
        );
        assert_eq!(err.to_string(), "/nonexistent/reference.las");
    }
}
