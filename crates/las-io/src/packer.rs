//! Packing points into LAS 1.4 point format 6 records (30 bytes, then the
//! extra bytes, little endian), with the header statistics (bounds, counts
//! by return) gathered while packing: the hot loop of every cloud written.
//! Coordinates are scaled by the cloud's scale and offset and rounded half
//! away from zero, without a division in the common case.

use crate::writer::{CloudOptions, LasTime};

/// Bytes of a point format 6 record before its extra bytes.
pub const FORMAT6_RECORD_LEN: usize = 30;
/// Points to write, as parallel columns (struct of arrays). Buffers are
/// reused between slabs: [`CloudPoints::clear`] keeps the allocations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct CloudPoints {
    /// x (easting, or sensor x), metres, f64 until scaled.
    pub x: Vec<f64>,
    /// y, metres.
    pub y: Vec<f64>,
    /// z, metres.
    pub z: Vec<f64>,
    /// Time, seconds in the scale chosen by [`CloudOptions::time`](crate::writer::CloudOptions::time) (GPS
    /// seconds for adjusted standard time: the writer subtracts 1e9).
    pub time_s: Vec<f64>,
    /// Intensity, 16-bit normalised (8-bit reflectivity × 256).
    pub intensity: Vec<u16>,
    /// Return number, 1-based.
    pub return_number: Vec<u8>,
    /// Number of returns of the pulse.
    pub number_of_returns: Vec<u8>,
    /// ASPRS classification (0 = never classified).
    pub classification: Vec<u8>,
    /// Scan angle, degrees (stored in 0.006° units).
    pub scan_angle_deg: Vec<f32>,
    /// User data byte.
    pub user_data: Vec<u8>,
    /// Point source id.
    pub point_source_id: Vec<u16>,
    /// Packed extra bytes, [`CloudPoints::extra_len`] bytes per point.
    pub extra: Vec<u8>,
}

impl CloudPoints {
    /// Number of points.
    pub fn len(&self) -> usize {
        self.x.len()
    }

    /// The LAS fields of point `i` (other than its coordinates and extra
    /// bytes). Panics if `i` is out of range in any column.
    pub fn fields(&self, i: usize) -> PointFields {
        PointFields {
            time_s: self.time_s[i],
            intensity: self.intensity[i],
            return_number: self.return_number[i],
            number_of_returns: self.number_of_returns[i],
            classification: self.classification[i],
            scan_angle_deg: self.scan_angle_deg[i],
            user_data: self.user_data[i],
            point_source_id: self.point_source_id[i],
        }
    }

    /// Whether there is no point.
    pub fn is_empty(&self) -> bool {
        self.x.is_empty()
    }

    /// Removes all points, keeping the allocations.
    pub fn clear(&mut self) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        self.time_s.clear();
        self.intensity.clear();
        self.return_number.clear();
        self.number_of_returns.clear();
        self.classification.clear();
        self.scan_angle_deg.clear();
        self.user_data.clear();
        self.point_source_id.clear();
        self.extra.clear();
    }

    /// Extra bytes per point implied by the columns.
    pub fn extra_len(&self) -> usize {
        self.extra.len().checked_div(self.len()).unwrap_or(0)
    }
}

/// Scale, offset and time shift of the packed records.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Packing {
    pub(crate) scale: [f64; 3],
    pub(crate) offset: [f64; 3],
    pub(crate) time_offset: f64,
}

impl Packing {
    pub(crate) fn of(options: &CloudOptions) -> Packing {
        Packing {
            scale: options.scale,
            offset: options.offset,
            time_offset: match options.time {
                LasTime::AdjustedStandardGps => 1.0e9,
                LasTime::WeekOrRelative => 0.0,
            },
        }
    }
}

/// The LAS fields of one point other than its coordinates and extra bytes.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PointFields {
    /// Time, seconds in the scale chosen by [`CloudOptions::time`](crate::writer::CloudOptions::time) (GPS
    /// seconds for adjusted standard time: the packer subtracts 1e9).
    pub time_s: f64,
    /// Intensity, 16-bit normalised (8-bit reflectivity × 256).
    pub intensity: u16,
    /// Return number, 1-based (low 4 bits kept).
    pub return_number: u8,
    /// Number of returns of the pulse.
    pub number_of_returns: u8,
    /// ASPRS classification (0 = never classified).
    pub classification: u8,
    /// Scan angle, degrees (stored in 0.006° units, clamped to ±180°).
    pub scan_angle_deg: f32,
    /// User data byte.
    pub user_data: u8,
    /// Point source id.
    pub point_source_id: u16,
}

/// Why a point could not be packed into a [`PackedSlab`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum SlabFault {
    /// A coordinate does not fit an i32 after scale and offset: the point's
    /// index in the slab, the axis (0 = x) and the coordinate, metres.
    OutOfRange {
        index: usize,
        axis: usize,
        value: f64,
    },
    /// A point came with `got` extra bytes instead of the packer's length.
    ExtraLength { index: usize, got: usize },
}

/// Packed point format 6 records (30 bytes, then the extra bytes, each),
/// ready for [`CloudWriter::write_packed`](crate::writer::CloudWriter::write_packed), with the header statistics of
/// its points: built in parallel by a [`RecordPacker`], written in order.
#[derive(Debug, Clone, PartialEq)]
pub struct PackedSlab {
    /// The records, back to back.
    pub(crate) bytes: Vec<u8>,
    /// Bytes per record of the packer that made the slab (the point count
    /// is derived from it: a second counter next to the length would be
    /// updated in one vector store that the next point's length load cannot
    /// forward from).
    pub(crate) record_len: usize,
    /// Points by return number 0..=15.
    pub(crate) by_return: [u64; 16],
    /// Minimum stored integer x y z.
    pub(crate) min: [i32; 3],
    /// Maximum stored integer x y z.
    pub(crate) max: [i32; 3],
    /// Scale, offset and time shift of the packer that made the slab.
    pub(crate) packing: Packing,
    /// The first point that could not be packed: the slab is not writable.
    pub(crate) fault: Option<SlabFault>,
}

impl PackedSlab {
    /// Number of points packed.
    pub fn len(&self) -> usize {
        self.bytes.len() / self.record_len.max(1)
    }

    /// Whether no point is packed.
    pub fn is_empty(&self) -> bool {
        self.bytes.is_empty()
    }

    /// The packed records (point format 6 and extra bytes, little endian).
    pub fn bytes(&self) -> &[u8] {
        &self.bytes
    }

    /// Removes all points and any fault, keeping the allocation.
    pub fn clear(&mut self) {
        self.bytes.clear();
        self.by_return = [0; 16];
        self.min = [i32::MAX; 3];
        self.max = [i32::MIN; 3];
        self.fault = None;
    }
}

/// Packs points one at a time into [`PackedSlab`]s, with the scale, offset,
/// time shift and extra-bytes length of one cloud's [`CloudOptions`]; shared
/// by the parallel tasks (it holds no state of its own).
///
/// ```
/// use las_io::packer::{PointFields, RecordPacker};
/// use las_io::writer::CloudOptions;
/// let options = CloudOptions { extra: vec![], ..CloudOptions::default() };
/// let packer = RecordPacker::new(&options);
/// let mut slab = packer.slab(1);
/// let fields = PointFields {
///     time_s: 1.3e9, intensity: 256, return_number: 1, number_of_returns: 1,
///     classification: 0, scan_angle_deg: 0.0, user_data: 0, point_source_id: 0,
/// };
/// packer.push(&mut slab, [1.0, 2.0, 3.0], &fields, &[]);
/// assert_eq!(slab.len(), 1);
/// assert_eq!(&slab.bytes()[0..4], &1000i32.to_le_bytes()); // 1 m at 1 mm
/// ```
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RecordPacker {
    pub(crate) packing: Packing,
    /// 1 / scale, x y z (NaN when not a normal number: division only).
    inverse_scale: [f64; 3],
    extra_len: usize,
}

impl RecordPacker {
    /// The packer of a cloud written with `options`.
    pub fn new(options: &CloudOptions) -> RecordPacker {
        let packing = Packing::of(options);
        RecordPacker {
            packing,
            inverse_scale: packing.scale.map(|s| {
                let inverse = 1.0 / s;
                if s.is_normal() && inverse.is_normal() {
                    inverse
                } else {
                    f64::NAN
                }
            }),
            extra_len: options.extra.iter().map(|d| d.kind.size()).sum(),
        }
    }

    /// Extra bytes per point.
    pub fn extra_len(&self) -> usize {
        self.extra_len
    }

    /// Bytes per record (30 + extra bytes).
    pub fn record_len(&self) -> usize {
        FORMAT6_RECORD_LEN + self.extra_len
    }

    /// An empty slab for this packer, with room for `points` points.
    pub fn slab(&self, points: usize) -> PackedSlab {
        PackedSlab {
            bytes: Vec::with_capacity(points.saturating_mul(self.record_len())),
            record_len: self.record_len(),
            by_return: [0; 16],
            min: [i32::MAX; 3],
            max: [i32::MIN; 3],
            packing: self.packing,
            fault: None,
        }
    }

    /// Reserves room in `slab` for `points` more points.
    pub fn reserve(&self, slab: &mut PackedSlab, points: usize) {
        make_room(&mut slab.bytes, points.saturating_mul(self.record_len()));
    }

    /// Packs one point: `xyz` in metres (scaled by the cloud's scale and
    /// offset, rounded half away from zero), `fields`, and `extra` (exactly
    /// [`RecordPacker::extra_len`] bytes). A coordinate that does not fit an
    /// i32, or extra bytes of another length, leave the point out and mark
    /// the slab faulty: [`CloudWriter::write_packed`](crate::writer::CloudWriter::write_packed) then refuses it, naming
    /// the first such point.
    #[inline(always)]
    pub fn push(&self, slab: &mut PackedSlab, xyz: [f64; 3], fields: &PointFields, extra: &[u8]) {
        if extra.len() != self.extra_len {
            slab.fault.get_or_insert(SlabFault::ExtraLength {
                index: slab.len(),
                got: extra.len(),
            });
            return;
        }
        let mut r = [0u8; FORMAT6_RECORD_LEN];
        let units = match self.format6(xyz, fields, &mut r) {
            Ok(units) => units,
            Err(axis) => {
                slab.fault.get_or_insert(SlabFault::OutOfRange {
                    index: slab.len(),
                    axis,
                    value: xyz[axis],
                });
                return;
            }
        };
        for axis in 0..3 {
            slab.min[axis] = slab.min[axis].min(units[axis]);
            slab.max[axis] = slab.max[axis].max(units[axis]);
        }
        slab.by_return[usize::from(fields.return_number & 0x0F)] += 1;
        slab.bytes.extend_from_slice(&r);
        slab.bytes.extend_from_slice(extra);
    }

    /// A filler that packs points into `slab`, with room reserved for
    /// `points` more, each record `R` bytes (30 + the extra bytes): one
    /// fixed-size copy per record, header statistics kept in registers; the
    /// records are the ones [`RecordPacker::push`] makes. When `R` is not
    /// [`RecordPacker::record_len`] the filler packs nothing and marks the
    /// slab faulty.
    ///
    /// ```
    /// use las_io::packer::{PointFields, RecordPacker};
    /// use las_io::writer::CloudOptions;
    /// let options = CloudOptions { extra: vec![], ..CloudOptions::default() };
    /// let packer = RecordPacker::new(&options);
    /// let mut slab = packer.slab(0);
    /// let fields = PointFields {
    ///     time_s: 1.3e9, intensity: 256, return_number: 1, number_of_returns: 1,
    ///     classification: 0, scan_angle_deg: 0.0, user_data: 0, point_source_id: 0,
    /// };
    /// let mut filler = packer.filler::<30>(&mut slab, 2);
    /// filler.push([1.0, 2.0, 3.0], &fields, |_| {});
    /// drop(filler);
    /// assert_eq!(slab.len(), 1);
    /// assert_eq!(&slab.bytes()[4..8], &2000i32.to_le_bytes()); // 2 m at 1 mm
    /// ```
    pub fn filler<'s, const R: usize>(
        &'s self,
        slab: &'s mut PackedSlab,
        points: usize,
    ) -> SlabFiller<'s, R> {
        let refused = R != self.record_len();
        if refused {
            slab.fault.get_or_insert(SlabFault::ExtraLength {
                index: slab.len(),
                got: R.saturating_sub(FORMAT6_RECORD_LEN),
            });
        } else {
            make_room(&mut slab.bytes, points.saturating_mul(R));
        }
        SlabFiller {
            packer: self,
            refused,
            min: slab.min,
            max: slab.max,
            by_return: slab.by_return,
            slab,
        }
    }

    /// The 30 bytes of a point format 6 record, and its stored x y z; the
    /// axis that does not fit an i32 otherwise.
    #[inline(always)]
    fn format6(
        &self,
        xyz: [f64; 3],
        fields: &PointFields,
        r: &mut [u8; FORMAT6_RECORD_LEN],
    ) -> std::result::Result<[i32; 3], usize> {
        let Packing { offset, .. } = self.packing;
        // The three coordinates and the scan angle side by side, branch-free
        // (pairs of lanes for the vector unit); the exact path when any of
        // them needs it.
        let v = [
            xyz[0] - offset[0],
            xyz[1] - offset[1],
            xyz[2] - offset[2],
            f64::from(fields.scan_angle_deg),
        ];
        let inverse = [
            self.inverse_scale[0],
            self.inverse_scale[1],
            self.inverse_scale[2],
            1.0 / 0.006,
        ];
        let mut n = [0i32; 4];
        let mut fits = true;
        for k in 0..4 {
            let (units, ok) = scaled_to_i32_fast(v[k], inverse[k]);
            n[k] = units;
            fits &= ok;
        }
        let (units, angle) = if fits {
            ([n[0], n[1], n[2]], n[3].clamp(-30_000, 30_000) as i16)
        } else {
            self.exact_units(xyz, fields.scan_angle_deg)?
        };
        self.write_format6(units, angle, fields, r);
        Ok(units)
    }

    /// The stored x y z and scan angle of [`format6`](Self::format6) on the
    /// exact path; the axis that does not fit an i32 otherwise.
    #[cold]
    #[inline(never)]
    fn exact_units(
        &self,
        xyz: [f64; 3],
        scan_angle_deg: f32,
    ) -> std::result::Result<([i32; 3], i16), usize> {
        let Packing { scale, offset, .. } = self.packing;
        let mut units = [0i32; 3];
        for axis in 0..3 {
            let v = xyz[axis] - offset[axis];
            units[axis] = scaled_to_i32(v, scale[axis], self.inverse_scale[axis]).ok_or(axis)?;
        }
        // 0.006° units, clamped to ±180°; NaN stores 0.
        // (Rounding is monotonic and the bounds are integers: clamping the
        // rounded value is clamping the quotient, then rounding.)
        let degrees = f64::from(scan_angle_deg);
        let angle = match scaled_to_i32(degrees, 0.006, 1.0 / 0.006) {
            Some(units) => units.clamp(-30_000, 30_000),
            None => round_to_i32(
                quotient_for_rounding(degrees, 0.006, 1.0 / 0.006).clamp(-30_000.0, 30_000.0),
            )
            .unwrap_or(0),
        } as i16;
        Ok((units, angle))
    }

    /// Writes the 30 bytes of a point format 6 record: stored x y z
    /// `units`, scan angle `angle` (0.006° units), the rest from `fields`.
    #[inline(always)]
    fn write_format6(
        &self,
        units: [i32; 3],
        angle: i16,
        fields: &PointFields,
        r: &mut [u8; FORMAT6_RECORD_LEN],
    ) {
        let returns = fields.return_number & 0x0F;
        r[0..4].copy_from_slice(&units[0].to_le_bytes());
        r[4..8].copy_from_slice(&units[1].to_le_bytes());
        r[8..12].copy_from_slice(&units[2].to_le_bytes());
        r[12..14].copy_from_slice(&fields.intensity.to_le_bytes());
        r[14] = returns | (fields.number_of_returns << 4);
        // r[15]: classification flags, scanner channel, scan direction, edge: 0.
        r[16] = fields.classification;
        r[17] = fields.user_data;
        r[18..20].copy_from_slice(&angle.to_le_bytes());
        r[20..22].copy_from_slice(&fields.point_source_id.to_le_bytes());
        r[22..30].copy_from_slice(&(fields.time_s - self.packing.time_offset).to_le_bytes());
    }
}

/// Makes room in `bytes` for `more` bytes. An empty buffer too small (a
/// recycled slab meeting a larger batch) is replaced by a fresh one an
/// eighth larger than asked, not grown: growing copies the whole old
/// allocation into one twice its size, touching up to three times the
/// pages the records need.
fn make_room(bytes: &mut Vec<u8>, more: usize) {
    if bytes.is_empty() && bytes.capacity() < more {
        *bytes = Vec::with_capacity(more.saturating_add(more / 8));
    } else {
        bytes.reserve(more);
    }
}

/// `round(v / s)` as [`scaled_to_i32`] gives it when its fast path
/// applies (`inverse` = 1/s), branch-free, and whether it did: when not,
/// the value is meaningless and the exact path must decide.
#[inline(always)]
fn scaled_to_i32_fast(v: f64, inverse: f64) -> (i32, bool) {
    const SHIFTER: f64 = 6_755_399_441_055_744.0; // 1.5 · 2⁵²
    let q = v * inverse;
    let shifted = q + SHIFTER;
    let nearest = shifted - SHIFTER; // exact: an integer below 2⁵¹
    let rest = q - nearest; // exact, in [−½, ½]
    // Below 2.1e9 the low 32 bits of the shifted mantissa are the nearest
    // integer, two's complement (the shifter's are zero; i32::MAX ≈ 2.147e9).
    let fits = (q.abs() < 2.1e9) & (0.5 - rest.abs() > 1.0e-5);
    (shifted.to_bits() as u32 as i32, fits)
}

/// Packs records of `R` bytes (30 + the extra bytes) into a [`PackedSlab`]
/// ([`RecordPacker::filler`]); dropping it puts the header statistics into
/// the slab.
pub struct SlabFiller<'s, const R: usize> {
    packer: &'s RecordPacker,
    slab: &'s mut PackedSlab,
    /// `R` is not the packer's record length: nothing is packed.
    refused: bool,
    min: [i32; 3],
    max: [i32; 3],
    by_return: [u64; 16],
}

impl<const R: usize> SlabFiller<'_, R> {
    /// Packs one point as [`RecordPacker::push`] does: `xyz` in metres,
    /// `fields`, and the extra bytes that `extra` writes into the record's
    /// last R − 30 bytes (zeroed). A coordinate that does not fit an i32
    /// leaves the point out and marks the slab faulty.
    #[inline(always)]
    pub fn push(&mut self, xyz: [f64; 3], fields: &PointFields, extra: impl FnOnce(&mut [u8])) {
        if self.refused {
            return;
        }
        let mut record = [0u8; R];
        let (base, rest) = record.split_at_mut(FORMAT6_RECORD_LEN.min(R));
        let Ok(base) = <&mut [u8; FORMAT6_RECORD_LEN]>::try_from(base) else {
            return; // R < 30: refused when the filler was made
        };
        let units = match self.packer.format6(xyz, fields, base) {
            Ok(units) => units,
            Err(axis) => {
                self.fault(axis, xyz[axis]);
                return;
            }
        };
        extra(rest);
        self.slab.bytes.extend_from_slice(&record);
        for axis in 0..3 {
            self.min[axis] = self.min[axis].min(units[axis]);
            self.max[axis] = self.max[axis].max(units[axis]);
        }
        self.by_return[usize::from(fields.return_number & 0x0F)] += 1;
    }

    #[cold]
    fn fault(&mut self, axis: usize, value: f64) {
        self.slab.fault.get_or_insert(SlabFault::OutOfRange {
            index: self.slab.len(),
            axis,
            value,
        });
    }
}

impl<const R: usize> Drop for SlabFiller<'_, R> {
    fn drop(&mut self) {
        self.slab.min = self.min;
        self.slab.max = self.max;
        self.slab.by_return = self.by_return;
    }
}

/// `round_to_i32(v / s)`, computed without a division or a float-to-integer
/// conversion in the common case: with `q = v * inverse`, adding 1.5·2⁵²
/// puts the integer nearest to `q` in the low bits of the sum (exact for
/// |q| < 2⁵¹), and when `q` is farther than 1e-5 from a tie that nearest
/// integer is the half-away-from-zero rounding of the quotient too (see
/// [`quotient_for_rounding`]). Anything else takes the exact path. Same
/// stored integer as `round_to_i32(v / s)`, always.
#[inline(always)]
fn scaled_to_i32(v: f64, s: f64, inverse: f64) -> Option<i32> {
    let (n, fits) = scaled_to_i32_fast(v, inverse);
    if fits {
        return Some(n);
    }
    round_to_i32(quotient_for_rounding(v, s, inverse))
}

/// `v / s`, or `v * inverse` (`inverse` = 1/s rounded, or NaN) when that
/// rounds to the same integer: the product is within 2 ulp (< 1e-6 below
/// 3e9) of the quotient, so unless its fraction is within 1e-5 of ½ both
/// round alike (and both are out of i32 range alike). Near a tie, out of
/// ±3e9, or for NaN, the division decides. Saves a division latency per
/// coordinate without changing any stored integer.
#[inline(always)]
fn quotient_for_rounding(v: f64, s: f64, inverse: f64) -> f64 {
    let q = v * inverse;
    if q > -3.0e9 && q < 3.0e9 {
        let frac = (q - (q as i64) as f64).abs();
        if (frac - 0.5).abs() > 1.0e-5 {
            return q;
        }
    }
    v / s
}

/// Rounds half away from zero like [`f64::round`], without the libm call
/// that baseline x86-64 makes for it; `None` when the result is not an i32
/// (or `v` is not finite).
#[inline(always)]
fn round_to_i32(v: f64) -> Option<i32> {
    if !(v > -3.0e9 && v < 3.0e9) {
        return None;
    }
    let t = v as i64; // toward zero, exact here
    let frac = v - t as f64; // exact: t is the integer part of v
    // Branch-free: the fraction of real coordinates is random, a branch on
    // it mispredicts half the time.
    let r = t + i64::from(frac >= 0.5) - i64::from(frac <= -0.5);
    i32::try_from(r).ok()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quotient_for_rounding_rounds_like_the_division() {
        let mut state = 0x0bad_cafe_f00d_1234u64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        for s in [0.001, 0.01, 0.0001, 0.25, 0.006, 1.0, 0.003_3] {
            let inverse = 1.0 / s;
            let mut cases = vec![0.0, -0.0, 0.5 * s, -0.5 * s, 1.5 * s, -2.5 * s];
            for _ in 0..200_000 {
                let v = (next() - 0.5) * 2.0 * 2.2e9 * s;
                cases.push(v);
                cases.push((v / s).round() * s + 0.5 * s);
                cases.push(((v / s).round() + 0.5) * s);
                cases.push((next() - 0.5) * 8.0e9 * s);
            }
            cases.extend([f64::NAN, f64::INFINITY, -f64::INFINITY, 1e300]);
            for v in cases {
                let fast = round_to_i32(quotient_for_rounding(v, s, inverse));
                assert_eq!(fast, round_to_i32(v / s), "{v:?} / {s}");
                assert_eq!(scaled_to_i32(v, s, inverse), fast, "{v:?} / {s}");
            }
        }
        // A scale without a usable inverse: the division alone.
        let tiny = f64::MIN_POSITIVE / 4.0;
        assert_eq!(
            round_to_i32(quotient_for_rounding(tiny, tiny, f64::NAN)),
            Some(1)
        );
        assert_eq!(scaled_to_i32(tiny, tiny, f64::NAN), Some(1));
        // Near ties and past the i32 range on either side.
        for (v, expected) in [
            (2.5, Some(3)),
            (-2.5, Some(-3)),
            (2.499_999_9, Some(2)),
            (-0.499_999_999, Some(0)),
            (2_147_483_647.4, Some(i32::MAX)),
            (2_147_483_647.6, None),
            (-2_147_483_648.4, Some(i32::MIN)),
            (-2_147_483_648.6, None),
            (2.9e9, None),
            (-2.9e9, None),
        ] {
            assert_eq!(scaled_to_i32(v, 1.0, 1.0), expected, "{v}");
        }
    }

    #[test]
    fn round_to_i32_matches_f64_round() {
        let mut cases = vec![
            0.0,
            -0.0,
            0.5,
            -0.5,
            1.5,
            -1.5,
            2.5,
            -2.5,
            0.499_999_999_999_999_94,
            -0.499_999_999_999_999_94,
            1e-300,
            4_503_599_627_370_495.5 / 2.0e6,
            f64::from(i32::MAX),
            f64::from(i32::MIN),
            f64::from(i32::MAX) + 0.49,
            f64::from(i32::MIN) - 0.49,
        ];
        let mut state = 0x1234_5678_9abc_def0u64;
        for _ in 0..100_000 {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            let v = (state >> 11) as f64 / (1u64 << 53) as f64;
            cases.push((v - 0.5) * 4.0e9);
            cases.push((v - 0.5) * 100.0);
            cases.push((v * 1e6).round() + 0.5);
        }
        for v in cases {
            let r = v.round();
            let expected =
                (r >= f64::from(i32::MIN) && r <= f64::from(i32::MAX)).then_some(r as i32);
            assert_eq!(round_to_i32(v), expected, "{v:?}");
        }
        for v in [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            f64::from(i32::MAX) + 0.5,
            f64::from(i32::MIN) - 0.5,
            1e300,
        ] {
            assert_eq!(round_to_i32(v), None, "{v:?}");
        }
    }
}
