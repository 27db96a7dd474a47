//! LAS 1.4 / LAZ output: point format 6 with named extra bytes, one pass,
//! written to a temporary file and renamed into place on success.
//!
//! The `las` crate builds the header and its VLRs (extra bytes, WKT CRS,
//! LASzip); the point records are packed here by hand into the spec's byte
//! layout (point format 6, 30 bytes, then the extra bytes) and streamed
//! straight to the file, with the header statistics (bounds, the 15 counts by
//! return) gathered while packing. LAZ chunks (LASzip layered compression,
//! 50 000 points each) are compressed on the rayon pool by
//! `laszip_encode::ChunkEncoder` (the `laz` crate's compressor for LASzip
//! items it does not write) while the next slab is packed, and written in
//! order; the `laz` crate writes the LASzip VLR and the chunk table. At [`CloudWriter::finish`] the header is
//! rewritten in place with the final counts and bounds. Coordinates are
//! validated against the scale and offset before any byte of a slab is
//! written.

use std::collections::VecDeque;
use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex, mpsc};

use las::{Builder, GpsTimeType, Transform, Vector, Version, Vlr, point::Format, raw};
use laszip_encode::ChunkEncoder;
use laz::laszip::{ChunkTable, ChunkTableEntry};
use laz::{LazItemType, LazVlr};

use crate::error::{Error, Result};

/// Bytes of a point format 6 record before its extra bytes.
pub const FORMAT6_RECORD_LEN: usize = 30;

/// The data type of an extra-bytes dimension (LAS 1.4 table 24).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ExtraType {
    /// unsigned char.
    U8,
    /// unsigned short.
    U16,
    /// float.
    F32,
    /// double.
    F64,
}

impl ExtraType {
    fn code(self) -> u8 {
        match self {
            ExtraType::U8 => 1,
            ExtraType::U16 => 3,
            ExtraType::F32 => 9,
            ExtraType::F64 => 10,
        }
    }

    /// Size in bytes.
    pub fn size(self) -> usize {
        match self {
            ExtraType::U8 => 1,
            ExtraType::U16 => 2,
            ExtraType::F32 => 4,
            ExtraType::F64 => 8,
        }
    }
}

/// One named extra-bytes dimension, described in the Extra Bytes VLR so that
/// laspy and PDAL show it by name.
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraDimension {
    /// Name (at most 32 bytes), e.g. `ring`.
    pub name: &'static str,
    /// Stored type.
    pub kind: ExtraType,
    /// Description with the unit (at most 32 bytes).
    pub description: &'static str,
}

/// `ring` (u16): laser rank by elevation, 0 = lowest.
pub const RING: ExtraDimension = ExtraDimension {
    name: "ring",
    kind: ExtraType::U16,
    description: "laser rank by elevation, 0=lowest",
};
/// `azimuth` (f32): rotor azimuth at the firing, degrees clockwise from +x.
pub const AZIMUTH: ExtraDimension = ExtraDimension {
    name: "azimuth",
    kind: ExtraType::F32,
    description: "rotor azimuth, deg cw from +x",
};
/// `range` (f32): measured range, metres.
pub const RANGE: ExtraDimension = ExtraDimension {
    name: "range",
    kind: ExtraType::F32,
    description: "measured range, m",
};

/// `echo` (u8): echo index of an Ibeo LUX point, 0-based (0 = first echo).
pub const ECHO: ExtraDimension = ExtraDimension {
    name: "echo",
    kind: ExtraType::U8,
    description: "echo of the shot, 0=first",
};
/// `echo_width` (u16): Ibeo LUX echo pulse width, cm.
pub const ECHO_WIDTH: ExtraDimension = ExtraDimension {
    name: "echo_width",
    kind: ExtraType::U16,
    description: "echo pulse width, cm",
};
/// `layer` (u8): Ibeo LUX scan layer, 0-based.
pub const LAYER: ExtraDimension = ExtraDimension {
    name: "layer",
    kind: ExtraType::U8,
    description: "scan layer, 0-based",
};

/// Which time the GPS-time field holds.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LasTime {
    /// Adjusted standard GPS time (GPS seconds − 1e9), global-encoding bit set.
    AdjustedStandardGps,
    /// Seconds as given (GPS week seconds, or relative time when absolute
    /// time is unknown); global-encoding bit clear.
    WeekOrRelative,
}

/// How a cloud file is laid out.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudOptions {
    /// Scale of the stored integers, metres per unit, x y z (default 1 mm).
    pub scale: [f64; 3],
    /// Offset of the stored integers, metres, x y z: near the data.
    pub offset: [f64; 3],
    /// Meaning of the GPS-time field.
    pub time: LasTime,
    /// OGC WKT of the coordinate reference system, when there is one.
    pub wkt: Option<String>,
    /// Extra-bytes dimensions, in record order.
    pub extra: Vec<ExtraDimension>,
    /// System identifier written in the header (e.g. the LiDAR model).
    pub system_identifier: String,
    /// File source id (flight line / file index).
    pub file_source_id: u16,
}

impl Default for CloudOptions {
    fn default() -> Self {
        CloudOptions {
            scale: [0.001; 3],
            offset: [0.0; 3],
            time: LasTime::AdjustedStandardGps,
            wkt: None,
            extra: vec![RING, AZIMUTH, RANGE],
            system_identifier: String::from("lidar-georef"),
            file_source_id: 0,
        }
    }
}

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
    /// Time, seconds in the scale chosen by [`CloudOptions::time`] (GPS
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

/// What a finished cloud holds.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CloudSummary {
    /// Points written.
    pub points: u64,
    /// Minimum x y z of the stored (scaled and rounded) coordinates, metres,
    /// as written in the header (NaN when empty).
    pub min: [f64; 3],
    /// Maximum x y z of the stored coordinates, metres.
    pub max: [f64; 3],
}

/// Points per LAZ chunk (the LASzip default): the unit of parallel
/// compression and of random access in readers.
pub const LAZ_CHUNK_POINTS: usize = 50_000;

/// Packed bytes gathered before a LAS file is written to.
const FLUSH_BYTES: usize = 4 << 20;

/// Header statistics gathered while packing.
#[derive(Debug, Clone, Copy)]
struct CloudStats {
    points: u64,
    /// Points by return number 0..=15 (0 is not counted in the header).
    by_return: [u64; 16],
    /// Minimum stored integer x y z.
    min: [i32; 3],
    /// Maximum stored integer x y z.
    max: [i32; 3],
}

impl Default for CloudStats {
    fn default() -> Self {
        CloudStats {
            points: 0,
            by_return: [0; 16],
            min: [i32::MAX; 3],
            max: [i32::MIN; 3],
        }
    }
}

/// Scale, offset and time shift of the packed records.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Packing {
    scale: [f64; 3],
    offset: [f64; 3],
    time_offset: f64,
}

impl Packing {
    fn of(options: &CloudOptions) -> Packing {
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
    /// Time, seconds in the scale chosen by [`CloudOptions::time`] (GPS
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
enum SlabFault {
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
/// ready for [`CloudWriter::write_packed`], with the header statistics of
/// its points: built in parallel by a [`RecordPacker`], written in order.
#[derive(Debug, Clone, PartialEq)]
pub struct PackedSlab {
    /// The records, back to back.
    bytes: Vec<u8>,
    /// Bytes per record of the packer that made the slab (the point count
    /// is derived from it: a second counter next to the length would be
    /// updated in one vector store that the next point's length load cannot
    /// forward from).
    record_len: usize,
    /// Points by return number 0..=15.
    by_return: [u64; 16],
    /// Minimum stored integer x y z.
    min: [i32; 3],
    /// Maximum stored integer x y z.
    max: [i32; 3],
    /// Scale, offset and time shift of the packer that made the slab.
    packing: Packing,
    /// The first point that could not be packed: the slab is not writable.
    fault: Option<SlabFault>,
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
/// use georef::las_output::{CloudOptions, PointFields, RecordPacker};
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
    packing: Packing,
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
    /// the slab faulty: [`CloudWriter::write_packed`] then refuses it, naming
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
    /// use georef::las_output::{CloudOptions, PointFields, RecordPacker};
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

/// A compressed LAZ job: the bytes of whole chunks, or what went wrong.
type CompressedChunk = std::result::Result<Vec<u8>, String>;

/// How chunks are compressed.
enum ChunkCoder {
    /// Our own monomorphic encoder (`laszip-encode`), for the LASzip items
    /// it writes: POINT14 v3 and BYTE14 v3. Idle encoders and output
    /// buffers are kept for the next jobs.
    Own(Arc<ChunkCoderPool>),
    /// The `laz` crate's compressor, for any other item list.
    Laz,
}

/// Encoders and chunk buffers shared by the compression jobs.
struct ChunkCoderPool {
    extra_bytes: usize,
    encoders: Mutex<Vec<ChunkEncoder>>,
    buffers: Mutex<Vec<Vec<u8>>>,
}

impl ChunkCoderPool {
    /// Compresses one chunk of whole records with an idle (or new) encoder.
    fn compress(&self, records: &[u8]) -> CompressedChunk {
        let idle = self.encoders.lock().ok().and_then(|mut e| e.pop());
        let mut encoder = idle.unwrap_or_else(|| ChunkEncoder::new(self.extra_bytes));
        let buffer = self.buffers.lock().ok().and_then(|mut b| b.pop());
        let mut out = buffer.unwrap_or_else(|| Vec::with_capacity(records.len() / 3));
        out.clear();
        let encoded = encoder.encode_chunk(records, &mut out);
        if let Ok(mut idle) = self.encoders.lock() {
            idle.push(encoder);
        }
        encoded.map(|_| out).map_err(|e| e.to_string())
    }

    /// Keeps a written chunk's buffer for a later job.
    fn recycle(&self, buffer: Vec<u8>) {
        if let Ok(mut buffers) = self.buffers.lock()
            && buffers.len() < 8
        {
            buffers.push(buffer);
        }
    }
}

/// Whether `vlr` lists exactly the items [`ChunkEncoder`] writes for
/// records with `extra_bytes` extra bytes, in fixed-size chunks.
fn own_coder_fits(vlr: &LazVlr, extra_bytes: usize) -> bool {
    let items = vlr.items();
    let point = items
        .first()
        .is_some_and(|i| i.item_type() == LazItemType::Point14 && i.version() == 3);
    let bytes = match items.get(1) {
        None => extra_bytes == 0,
        Some(i) => {
            usize::from(i.size()) == extra_bytes
                && i.item_type() == LazItemType::Byte14(i.size())
                && i.version() == 3
        }
    };
    point && bytes && items.len() <= 2 && !vlr.uses_variable_size_chunks()
}

/// LAZ state: the LASzip VLR and the chunks being compressed.
struct LazSink {
    vlr: Arc<LazVlr>,
    coder: ChunkCoder,
    /// Bytes of one full chunk of records.
    chunk_bytes: usize,
    /// Jobs in submission order, each with its point count.
    in_flight: VecDeque<(u64, mpsc::Receiver<CompressedChunk>)>,
    /// Jobs allowed in flight before the writer waits for the oldest.
    max_in_flight: usize,
    /// Chunks written so far.
    table: ChunkTable,
    /// Record buffers whose chunks are compressed, handed back by the last
    /// job that read each: the writer fills them again instead of fresh
    /// allocations (whose first touch, page by page, cost as much as
    /// compressing a tenth of the points).
    spare_records: Arc<Mutex<Vec<Vec<u8>>>>,
}

/// Spare record buffers kept at most (each holds about a chunk).
const SPARE_RECORD_BUFFERS: usize = 8;

/// Writes one LAS or LAZ file (LAZ when the path ends in `.laz`).
///
/// ```
/// use georef::las_output::{CloudOptions, CloudPoints, CloudWriter};
/// let dir = std::env::temp_dir().join(format!("cloud-doc-{}", std::process::id()));
/// std::fs::create_dir_all(&dir).unwrap();
/// let path = dir.join("one.las");
/// let options = CloudOptions { extra: vec![], ..CloudOptions::default() };
/// let mut writer = CloudWriter::create(&path, options).unwrap();
/// let mut points = CloudPoints::default();
/// points.x.push(1.0); points.y.push(2.0); points.z.push(3.0);
/// points.time_s.push(1.3e9); points.intensity.push(256);
/// points.return_number.push(1); points.number_of_returns.push(1);
/// points.classification.push(0); points.scan_angle_deg.push(0.0);
/// points.user_data.push(0); points.point_source_id.push(0);
/// writer.write(&points).unwrap();
/// let summary = writer.finish().unwrap();
/// assert_eq!(summary.points, 1);
/// assert!(path.exists());
/// # std::fs::remove_dir_all(&dir).unwrap();
/// ```
pub struct CloudWriter {
    /// The temporary file; `None` once closed.
    file: Option<File>,
    /// The header as written at create, rewritten at finish.
    header: raw::Header,
    /// Extended VLRs (a WKT longer than a VLR holds), written after the points.
    evlrs: Vec<raw::Vlr>,
    packer: RecordPacker,
    extra_len: usize,
    /// Reused by [`CloudWriter::write`] to pack column slabs.
    scratch: Option<PackedSlab>,
    /// Packed records not yet written (LAS) or not yet a full chunk (LAZ).
    pending: Vec<u8>,
    laz: Option<LazSink>,
    stats: CloudStats,
    /// Set when an I/O or compression error left the file unusable.
    failed: bool,
    /// Set once the file has been renamed into place.
    finished: bool,
    temp: PathBuf,
    path: PathBuf,
}

impl std::fmt::Debug for CloudWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CloudWriter")
            .field("path", &self.path)
            .field("written", &self.stats.points)
            .field("compressed", &self.laz.is_some())
            .finish()
    }
}

impl CloudWriter {
    /// Creates the temporary file beside `path` and writes the header and
    /// VLRs (counts and bounds are filled in at [`CloudWriter::finish`]).
    pub fn create(path: &Path, options: CloudOptions) -> Result<CloudWriter> {
        let las_err = |source| Error::Las {
            path: path.to_owned(),
            source,
        };
        let compress = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("laz"));
        let extra_len: usize = options.extra.iter().map(|d| d.kind.size()).sum();
        let mut format = Format::new(6).map_err(las_err)?;
        format.extra_bytes = u16::try_from(extra_len).map_err(|_| Error::RigValue {
            key: "cloud extra bytes".into(),
            message: format!("{extra_len} extra bytes per point do not fit a LAS record"),
        })?;
        format.is_compressed = compress;

        let mut builder = Builder::from(Version::new(1, 4));
        builder.point_format = format;
        builder.transforms = Vector {
            x: Transform {
                scale: options.scale[0],
                offset: options.offset[0],
            },
            y: Transform {
                scale: options.scale[1],
                offset: options.offset[1],
            },
            z: Transform {
                scale: options.scale[2],
                offset: options.offset[2],
            },
        };
        builder.gps_time_type = match options.time {
            LasTime::AdjustedStandardGps => GpsTimeType::Standard,
            LasTime::WeekOrRelative => GpsTimeType::Week,
        };
        builder.generating_software = format!("lidar-georef {}", env!("CARGO_PKG_VERSION"));
        builder.system_identifier = options.system_identifier.chars().take(32).collect();
        builder.file_source_id = options.file_source_id;
        if !options.extra.is_empty() {
            builder.vlrs.push(extra_bytes_vlr(&options.extra));
        }
        let mut header = builder.into_header().map_err(las_err)?;
        if let Some(wkt) = &options.wkt {
            header
                .set_wkt_crs(wkt.as_bytes().to_vec())
                .map_err(las_err)?;
        }
        let laz = if compress {
            header.add_laz_vlr().map_err(las_err)?;
            let vlr = header.laz_vlr().map_err(las_err)?;
            let threads = rayon::current_num_threads().max(1);
            let coder = if own_coder_fits(&vlr, extra_len) {
                ChunkCoder::Own(Arc::new(ChunkCoderPool {
                    extra_bytes: extra_len,
                    encoders: Mutex::new(Vec::new()),
                    buffers: Mutex::new(Vec::new()),
                }))
            } else {
                ChunkCoder::Laz
            };
            Some(LazSink {
                coder,
                chunk_bytes: vlr.chunk_size() as usize * usize::from(format.len()),
                vlr: Arc::new(vlr),
                in_flight: VecDeque::new(),
                max_in_flight: 2 * threads + 1,
                table: ChunkTable::default(),
                spare_records: Arc::new(Mutex::new(Vec::new())),
            })
        } else {
            None
        };
        let evlrs = header
            .evlrs()
            .iter()
            .map(|v| v.clone().into_raw(true))
            .collect::<las::Result<Vec<_>>>()
            .map_err(las_err)?;
        let mut head_bytes = Vec::new();
        header.write_to(&mut head_bytes).map_err(las_err)?;
        let mut raw_header = header.into_raw().map_err(las_err)?;
        if head_bytes.len() != raw_header.offset_to_point_data as usize {
            return Err(Error::RigValue {
                key: "cloud header".into(),
                message: format!(
                    "header and VLRs take {} bytes but the point data offset is {}",
                    head_bytes.len(),
                    raw_header.offset_to_point_data
                ),
            });
        }
        if laz.is_some() {
            // Offset to the chunk table, fixed at finish.
            head_bytes.extend_from_slice(&(-1i64).to_le_bytes());
        }
        raw_header.evlr = None;

        let temp = partial_path(path);
        let mut file = File::create(&temp).map_err(|source| Error::Io {
            path: temp.clone(),
            source,
        })?;
        if let Err(source) = file.write_all(&head_bytes) {
            drop(file);
            let _ = std::fs::remove_file(&temp);
            return Err(Error::Io {
                path: temp.clone(),
                source,
            });
        }
        // LAZ: the chunk being filled; LAS: the small slabs held back.
        let pending_capacity = laz.as_ref().map_or(FLUSH_BYTES, |l| l.chunk_bytes);
        Ok(CloudWriter {
            file: Some(file),
            header: raw_header,
            evlrs,
            packer: RecordPacker::new(&options),
            extra_len,
            scratch: None,
            pending: Vec::with_capacity(pending_capacity),
            laz,
            stats: CloudStats::default(),
            failed: false,
            finished: false,
            temp,
            path: path.to_owned(),
        })
    }

    /// Points written so far.
    pub fn points_written(&self) -> u64 {
        self.stats.points
    }

    /// Validates and writes a slab of points: either every point of the slab
    /// is written, or none is and the error names the first bad point.
    pub fn write(&mut self, points: &CloudPoints) -> Result<()> {
        let n = points.len();
        let columns_ok = [
            points.y.len(),
            points.z.len(),
            points.time_s.len(),
            points.intensity.len(),
            points.return_number.len(),
            points.number_of_returns.len(),
            points.classification.len(),
            points.scan_angle_deg.len(),
            points.user_data.len(),
            points.point_source_id.len(),
        ]
        .iter()
        .all(|&len| len == n)
            && n.checked_mul(self.extra_len) == Some(points.extra.len());
        if !columns_ok {
            return Err(Error::RigValue {
                key: "cloud columns".into(),
                message: format!(
                    "columns of unequal length for {n} points (extra bytes {})",
                    self.extra_len
                ),
            });
        }
        self.check_usable()?;
        if n == 0 {
            return Ok(());
        }
        let packer = self.packer;
        let el = self.extra_len;
        let mut slab = self.scratch.take().unwrap_or_else(|| packer.slab(n));
        slab.clear();
        packer.reserve(&mut slab, n);
        let columns = points
            .x
            .iter()
            .zip(&points.y)
            .zip(&points.z)
            .zip(&points.time_s)
            .zip(&points.intensity)
            .zip(&points.return_number)
            .zip(&points.number_of_returns)
            .zip(&points.classification)
            .zip(&points.scan_angle_deg)
            .zip(&points.user_data)
            .zip(&points.point_source_id);
        for (i, columns) in columns.enumerate() {
            let ((((((((((x, y), z), t), intensity), rn), nr), class), angle), user), source) =
                columns;
            let fields = PointFields {
                time_s: *t,
                intensity: *intensity,
                return_number: *rn,
                number_of_returns: *nr,
                classification: *class,
                scan_angle_deg: *angle,
                user_data: *user,
                point_source_id: *source,
            };
            let extra = if el == 0 {
                &[][..]
            } else {
                &points.extra[i * el..i * el + el]
            };
            packer.push(&mut slab, [*x, *y, *z], &fields, extra);
            if slab.fault.is_some() {
                break;
            }
        }
        let written = self.write_packed(&slab);
        self.scratch = Some(slab);
        written
    }

    /// Writes a slab packed by a [`RecordPacker`] made from this writer's
    /// options: either every point of the slab is written, or none is and
    /// the error names the first bad point by its index in the whole cloud.
    pub fn write_packed(&mut self, slab: &PackedSlab) -> Result<()> {
        match slab.fault {
            Some(SlabFault::OutOfRange { index, axis, value }) => {
                return Err(Error::CoordinateOutOfRange {
                    index: self.stats.points + index as u64,
                    axis: ["x", "y", "z"][axis],
                    value,
                    scale: self.packer.packing.scale[axis],
                    offset: self.packer.packing.offset[axis],
                });
            }
            Some(SlabFault::ExtraLength { index, got }) => {
                return Err(Error::RigValue {
                    key: "cloud extra bytes".into(),
                    message: format!(
                        "point {} has {got} extra bytes, the cloud {}",
                        self.stats.points + index as u64,
                        self.extra_len
                    ),
                });
            }
            None => {}
        }
        let record_len = self.packer.record_len();
        if slab.packing != self.packer.packing
            || slab.record_len != record_len
            || !slab.bytes.len().is_multiple_of(record_len)
        {
            return Err(Error::RigValue {
                key: "cloud slab".into(),
                message: format!(
                    "a slab of {} points in {} bytes was packed for another cloud \
                     ({record_len}-byte records)",
                    slab.len(),
                    slab.bytes.len()
                ),
            });
        }
        self.check_usable()?;
        if slab.is_empty() {
            return Ok(());
        }
        let stats = &mut self.stats;
        stats.points += slab.len() as u64;
        for (total, n) in stats.by_return.iter_mut().zip(slab.by_return) {
            *total += n;
        }
        for axis in 0..3 {
            stats.min[axis] = stats.min[axis].min(slab.min[axis]);
            stats.max[axis] = stats.max[axis].max(slab.max[axis]);
        }
        let drained = if self.laz.is_some() {
            self.fill_chunks(&slab.bytes)
        } else if slab.bytes.len() >= FLUSH_BYTES / 4
            || self.pending.len() + slab.bytes.len() >= FLUSH_BYTES
        {
            // Large slabs go straight to the file, after what is pending
            // (copying them into the pending buffer first cost the writer
            // thread a memcpy of half the cloud).
            self.flush_pending().and_then(|()| {
                let wrote = self.file().write_all(&slab.bytes);
                wrote.map_err(|e| self.io_error(e))
            })
        } else {
            self.pending.extend_from_slice(&slab.bytes);
            Ok(())
        };
        drained.inspect_err(|_| self.failed = true)
    }

    /// Writes the last points, the chunk table (LAZ) and the EVLRs, rewrites
    /// the header with the final counts and bounds, and renames the file
    /// into place.
    pub fn finish(mut self) -> Result<CloudSummary> {
        self.check_usable()?;
        // On error `self` drops here with `finished` unset: the partial
        // file is removed.
        self.close()?;
        std::fs::rename(&self.temp, &self.path).map_err(|source| Error::Io {
            path: self.path.clone(),
            source,
        })?;
        self.finished = true;
        let s = &self.stats;
        if s.points == 0 {
            return Ok(CloudSummary {
                points: 0,
                min: [f64::NAN; 3],
                max: [f64::NAN; 3],
            });
        }
        Ok(CloudSummary {
            points: s.points,
            min: [0, 1, 2].map(|a| self.stored(a, s.min[a])),
            max: [0, 1, 2].map(|a| self.stored(a, s.max[a])),
        })
    }

    /// The coordinate, metres, that stored integer `units` on `axis` stands for.
    fn stored(&self, axis: usize, units: i32) -> f64 {
        f64::from(units) * self.packer.packing.scale[axis] + self.packer.packing.offset[axis]
    }

    fn check_usable(&self) -> Result<()> {
        if self.failed || self.file.is_none() {
            return Err(Error::Io {
                path: self.temp.clone(),
                source: std::io::Error::other("the cloud writer failed earlier"),
            });
        }
        Ok(())
    }

    fn io_error(&self, source: std::io::Error) -> Error {
        Error::Io {
            path: self.temp.clone(),
            source,
        }
    }

    fn file(&mut self) -> &mut File {
        self.file.as_mut().expect("checked open by check_usable")
    }

    /// LAS: writes the packed records to the file.
    fn flush_pending(&mut self) -> Result<()> {
        let mut pending = std::mem::take(&mut self.pending);
        let written = self.file().write_all(&pending);
        pending.clear();
        self.pending = pending;
        written.map_err(|e| self.io_error(e))
    }

    /// LAZ: appends `bytes` (whole records) to the chunk being filled,
    /// hands each chunk to the pool as it fills, and writes the chunks
    /// already compressed. Chunk buffers are exactly one chunk and come
    /// back from the jobs that read them, so a run touches a handful of
    /// them, not fresh memory for every chunk.
    fn fill_chunks(&mut self, mut bytes: &[u8]) -> Result<()> {
        let Some(laz) = self.laz.as_ref() else {
            return Ok(());
        };
        let chunk_bytes = laz.chunk_bytes.max(1);
        let spare_records = Arc::clone(&laz.spare_records);
        while !bytes.is_empty() {
            let room = chunk_bytes.saturating_sub(self.pending.len());
            let (now, later) = bytes.split_at(room.min(bytes.len()));
            self.pending.extend_from_slice(now);
            bytes = later;
            if self.pending.len() >= chunk_bytes {
                let spare = spare_records.lock().ok().and_then(|mut s| s.pop());
                let mut next = spare.unwrap_or_else(|| Vec::with_capacity(chunk_bytes));
                next.clear();
                let records = std::mem::replace(&mut self.pending, next);
                let len = records.len();
                self.submit(Arc::new(records), 0..len);
            }
        }
        self.write_compressed(false)
    }

    /// Starts compressing `records[range]` (whole records) as one chunk.
    fn submit(&mut self, records: Arc<Vec<u8>>, range: Range<usize>) {
        let Some(laz) = self.laz.as_mut() else {
            return;
        };
        let record_len = FORMAT6_RECORD_LEN + self.extra_len;
        let count = (range.len() / record_len) as u64;
        let (sender, receiver) = mpsc::sync_channel(1);
        let vlr = Arc::clone(&laz.vlr);
        let pool = match &laz.coder {
            ChunkCoder::Own(pool) => Some(Arc::clone(pool)),
            ChunkCoder::Laz => None,
        };
        let spare_records = Arc::clone(&laz.spare_records);
        rayon::spawn_fifo(move || {
            let compressed = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                if let Some(pool) = pool {
                    return pool.compress(&records[range]);
                }
                let mut out = Vec::with_capacity(range.len() / 3);
                laz::laszip::parallel::par_compress(&mut out, &records[range], &vlr)
                    .map(|_| out)
                    .map_err(|e| e.to_string())
            }))
            .unwrap_or_else(|_| Err("the LAZ compressor panicked".into()));
            // The last job reading these records hands the buffer back.
            if let Ok(buffer) = Arc::try_unwrap(records)
                && let Ok(mut spare) = spare_records.lock()
                && spare.len() < SPARE_RECORD_BUFFERS
            {
                spare.push(buffer);
            }
            // The writer may have been dropped after an error: nobody waits.
            let _ = sender.send(compressed);
        });
        laz.in_flight.push_back((count, receiver));
    }

    /// Writes compressed chunks in order: those ready (all when `all`), and
    /// waits for the oldest while too many are in flight.
    fn write_compressed(&mut self, all: bool) -> Result<()> {
        loop {
            let Some(laz) = self.laz.as_mut() else {
                return Ok(());
            };
            let must_wait = all || laz.in_flight.len() > laz.max_in_flight;
            let Some((count, receiver)) = laz.in_flight.front() else {
                return Ok(());
            };
            let count = *count;
            let outcome = if must_wait {
                receiver.recv().map_err(|_| ())
            } else {
                match receiver.try_recv() {
                    Ok(c) => Ok(c),
                    Err(mpsc::TryRecvError::Empty) => return Ok(()),
                    Err(mpsc::TryRecvError::Disconnected) => Err(()),
                }
            };
            laz.in_flight.pop_front();
            let bytes = match outcome {
                Ok(Ok(bytes)) => bytes,
                Ok(Err(message)) => return Err(self.io_error(std::io::Error::other(message))),
                Err(()) => {
                    return Err(
                        self.io_error(std::io::Error::other("a LAZ compression job vanished"))
                    );
                }
            };
            laz.table.push(ChunkTableEntry {
                point_count: count,
                byte_count: bytes.len() as u64,
            });
            self.file()
                .write_all(&bytes)
                .map_err(|e| self.io_error(e))?;
            if let Some(LazSink {
                coder: ChunkCoder::Own(pool),
                ..
            }) = self.laz.as_ref()
            {
                pool.recycle(bytes);
            }
        }
    }

    /// Everything after the last slab, up to the rename.
    fn close(&mut self) -> Result<()> {
        let result = self.close_inner();
        if result.is_err() {
            self.failed = true;
        }
        result
    }

    fn close_inner(&mut self) -> Result<()> {
        let point_start = u64::from(self.header.offset_to_point_data);
        if self.laz.is_some() {
            if !self.pending.is_empty() {
                let records = Arc::new(std::mem::take(&mut self.pending));
                let len = records.len();
                self.submit(records, 0..len);
            }
            self.write_compressed(true)?;
            let mut table = Vec::new();
            if let Some(laz) = self.laz.as_ref() {
                laz.table
                    .write_to(&mut table, &laz.vlr)
                    .map_err(|e| self.io_error(e))?;
            }
            let wrote = write_chunk_table(self.file(), point_start, &table);
            wrote.map_err(|e| self.io_error(e))?;
        } else {
            self.flush_pending()?;
        }

        let evlr_start = self
            .file()
            .stream_position()
            .map_err(|e| self.io_error(e))?;
        let mut tail = Vec::new();
        for evlr in &self.evlrs {
            evlr.write_to(&mut tail).map_err(|source| Error::Las {
                path: self.path.clone(),
                source,
            })?;
        }
        if !self.evlrs.is_empty() {
            self.header.evlr = Some(raw::header::Evlr {
                start_of_first_evlr: evlr_start,
                number_of_evlrs: self.evlrs.len() as u32,
            });
        }
        self.fill_header_counts();
        let mut head = Vec::with_capacity(usize::from(self.header.header_size));
        self.header
            .write_to(&mut head)
            .map_err(|source| Error::Las {
                path: self.path.clone(),
                source,
            })?;
        let wrote = write_tail_and_header(self.file(), &tail, &head);
        wrote.map_err(|e| self.io_error(e))?;
        // Closed before the rename.
        self.file = None;
        Ok(())
    }

    /// Point counts and bounds of the raw header (LAS 1.4 R15: the legacy
    /// 32-bit counts are zero for point formats 6 and above; the 64-bit
    /// counts are always filled; bounds are zero for an empty file).
    fn fill_header_counts(&mut self) {
        let s = self.stats;
        let h = &mut self.header;
        h.number_of_point_records = 0;
        h.number_of_points_by_return = [0; 5];
        let mut by_return = [0u64; 15];
        by_return.copy_from_slice(&s.by_return[1..16]);
        h.large_file = Some(raw::header::LargeFile {
            number_of_point_records: s.points,
            number_of_points_by_return: by_return,
        });
        let (min, max) = if s.points == 0 {
            ([0.0; 3], [0.0; 3])
        } else {
            (
                [0, 1, 2].map(|a| self.stored(a, s.min[a])),
                [0, 1, 2].map(|a| self.stored(a, s.max[a])),
            )
        };
        let h = &mut self.header;
        [h.min_x, h.min_y, h.min_z] = min;
        [h.max_x, h.max_y, h.max_z] = max;
    }
}

impl Drop for CloudWriter {
    fn drop(&mut self) {
        // Not finished: an error happened upstream or here. Close the file
        // and remove the half-written file; compression jobs still running
        // find nobody listening and end on their own.
        if !self.finished {
            self.file = None;
            let _ = std::fs::remove_file(&self.temp);
        }
    }
}

/// LAZ: appends the chunk table and points the offset at the start of the
/// point data to it.
fn write_chunk_table(file: &mut File, point_start: u64, table: &[u8]) -> std::io::Result<()> {
    let table_start = file.stream_position()?;
    file.write_all(table)?;
    file.seek(SeekFrom::Start(point_start))?;
    file.write_all(&(table_start as i64).to_le_bytes())?;
    file.seek(SeekFrom::End(0))?;
    Ok(())
}

/// Appends the EVLRs and rewrites the header in place.
fn write_tail_and_header(file: &mut File, tail: &[u8], head: &[u8]) -> std::io::Result<()> {
    file.write_all(tail)?;
    file.seek(SeekFrom::Start(0))?;
    file.write_all(head)?;
    Ok(())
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

/// The Extra Bytes VLR (LASF_Spec, record 4): one 192-byte descriptor per dimension.
fn extra_bytes_vlr(dims: &[ExtraDimension]) -> Vlr {
    let mut data = Vec::with_capacity(192 * dims.len());
    for d in dims {
        let mut desc = [0u8; 192];
        desc[2] = d.kind.code();
        desc[3] = 0; // options: no no-data, min, max, scale or offset
        let name = d.name.as_bytes();
        desc[4..4 + name.len().min(32)].copy_from_slice(&name[..name.len().min(32)]);
        let text = d.description.as_bytes();
        desc[160..160 + text.len().min(32)].copy_from_slice(&text[..text.len().min(32)]);
        data.extend_from_slice(&desc);
    }
    Vlr {
        user_id: "LASF_Spec".into(),
        record_id: 4,
        description: "Extra Bytes".into(),
        data,
    }
}

/// Where a cloud for `path` is written until it is finished and renamed into
/// place: `.NAME.partial-PID` beside it (for a caller that must remove it
/// when the process is killed).
pub fn partial_path(path: &Path) -> PathBuf {
    let file_name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    path.with_file_name(format!(".{file_name}.partial-{}", std::process::id()))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(n: usize, extra_len: usize) -> CloudPoints {
        let mut p = CloudPoints::default();
        for i in 0..n {
            p.x.push(i as f64 * 0.5);
            p.y.push(-(i as f64));
            p.z.push(100.123);
            p.time_s.push(1.3e9 + i as f64 * 1e-3);
            p.intensity.push((i % 256) as u16 * 256);
            p.return_number.push(1);
            p.number_of_returns.push(2);
            p.classification.push(0);
            p.scan_angle_deg.push(12.0);
            p.user_data.push(i as u8);
            p.point_source_id.push(7);
            p.extra.extend(std::iter::repeat_n(i as u8, extra_len));
        }
        p
    }

    fn temp_dir(tag: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("las-output-{tag}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir
    }

    #[test]
    fn own_coder_takes_exactly_the_items_it_writes() {
        use laz::{LazItemRecordBuilder, LazVlrBuilder};
        for extra in [0u16, 8, 10] {
            let v3 = LazVlr::from_laz_items(
                LazItemRecordBuilder::version_3_of::<laz::las::Point6>(extra),
            );
            assert!(own_coder_fits(&v3, usize::from(extra)), "{extra}");
            assert!(!own_coder_fits(&v3, usize::from(extra) + 1), "{extra}");
            let v4 = LazVlr::from_laz_items(
                LazItemRecordBuilder::version_4_of::<laz::las::Point6>(extra),
            );
            assert!(!own_coder_fits(&v4, usize::from(extra)), "v4 {extra}");
            let variable = LazVlrBuilder::new(
                LazItemRecordBuilder::version_3_of::<laz::las::Point6>(extra),
            )
            .with_variable_chunk_size()
            .build();
            assert!(!own_coder_fits(&variable, usize::from(extra)));
        }
        let rgb = LazVlr::from_laz_items(LazItemRecordBuilder::version_3_of::<laz::las::Point7>(0));
        assert!(!own_coder_fits(&rgb, 0));
        // The VLR the writer makes is ours.
        let dir = temp_dir("coder");
        let path = dir.join("c.laz");
        let options = CloudOptions::default();
        let extra = options.extra.iter().map(|d| d.kind.size()).sum();
        let writer = CloudWriter::create(&path, options).unwrap();
        let laz = writer.laz.as_ref().unwrap();
        assert!(own_coder_fits(&laz.vlr, extra));
        assert!(matches!(laz.coder, ChunkCoder::Own(_)));
        drop(writer);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn las_and_laz_read_back_with_the_las_crate() {
        let dir = temp_dir("rt");
        for name in ["a.las", "a.laz"] {
            let path = dir.join(name);
            let mut w = CloudWriter::create(&path, CloudOptions::default()).unwrap();
            w.write(&sample(1000, 10)).unwrap();
            let s = w.finish().unwrap();
            assert_eq!(s.points, 1000);
            let mut r = las::Reader::from_path(&path).unwrap();
            assert_eq!(r.header().number_of_points(), 1000);
            assert_eq!(r.header().gps_time_type(), GpsTimeType::Standard);
            let pts: Vec<las::Point> = r.read_all().unwrap().points().map(|p| p.unwrap()).collect();
            assert!((pts[3].x - 1.5).abs() < 1e-9 && (pts[3].z - 100.123).abs() < 1e-9);
            assert!((pts[3].gps_time.unwrap() - (0.3e9 + 0.003)).abs() < 1e-6);
            assert_eq!(pts[3].extra_bytes, vec![3u8; 10]);
            assert_eq!(pts[3].number_of_returns, 2);
            assert!((pts[3].scan_angle - 12.0).abs() < 0.01);
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn out_of_range_coordinate_is_an_error_and_leaves_no_file() {
        let dir = temp_dir("oor");
        let path = dir.join("bad.las");
        let mut w = CloudWriter::create(
            &path,
            CloudOptions {
                extra: vec![],
                ..CloudOptions::default()
            },
        )
        .unwrap();
        let mut p = sample(3, 0);
        p.x[2] = 1.0e7; // 1e10 mm does not fit an i32
        match w.write(&p) {
            Err(Error::CoordinateOutOfRange {
                index: 2,
                axis: "x",
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        drop(w);
        assert!(!path.exists());
        assert_eq!(
            std::fs::read_dir(&dir).unwrap().count(),
            0,
            "the partial file is removed"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    /// The fields of a single return at `time_s`, everything else zero.
    fn single_return_at(time_s: f64) -> PointFields {
        PointFields {
            time_s,
            intensity: 0,
            return_number: 1,
            number_of_returns: 1,
            classification: 0,
            scan_angle_deg: 0.0,
            user_data: 0,
            point_source_id: 0,
        }
    }

    /// Packs `points` one at a time, as the pipeline's stages do.
    fn pack_columns(packer: &RecordPacker, points: &CloudPoints) -> PackedSlab {
        let el = packer.extra_len();
        let mut slab = packer.slab(points.len());
        for i in 0..points.len() {
            let fields = points.fields(i);
            let xyz = [points.x[i], points.y[i], points.z[i]];
            packer.push(&mut slab, xyz, &fields, &points.extra[i * el..i * el + el]);
        }
        slab
    }

    /// Packs `points` (6 extra bytes each) with a [`SlabFiller`], as the
    /// `convert` stage does.
    fn fill_columns(packer: &RecordPacker, points: &CloudPoints) -> PackedSlab {
        let mut slab = packer.slab(0);
        let mut filler = packer.filler::<{ FORMAT6_RECORD_LEN + 6 }>(&mut slab, points.len() / 2);
        for i in 0..points.len() {
            let fields = points.fields(i);
            let xyz = [points.x[i], points.y[i], points.z[i]];
            filler.push(xyz, &fields, |e| {
                e.copy_from_slice(&points.extra[i * 6..i * 6 + 6]);
            });
        }
        drop(filler);
        slab
    }

    #[test]
    fn packed_coordinates_and_angles_are_the_rounded_quotients() {
        // Against the plain definition: round half away from zero of the
        // quotient, for values on, near and between the ties.
        let options = CloudOptions {
            extra: vec![],
            offset: [10.0, -20.0, 5.0],
            ..CloudOptions::default()
        };
        let packer = RecordPacker::new(&options);
        let mut slab = packer.slab(0);
        let mut expected = Vec::new();
        for k in -400i32..400 {
            let tie = (f64::from(k) + 0.5) * 0.001;
            let xyz = [
                10.0 + tie,
                -20.0 + f64::from(k) * 0.0123456,
                5.0 - tie * 7.0,
            ];
            let angle = (k as f32) * 0.4503 + if k % 3 == 0 { 0.003 } else { 0.0 };
            let fields = PointFields {
                time_s: 1.3e9,
                intensity: 0,
                return_number: 1,
                number_of_returns: 1,
                classification: 0,
                scan_angle_deg: angle,
                user_data: 0,
                point_source_id: 0,
            };
            packer.push(&mut slab, xyz, &fields, &[]);
            let units = [0, 1, 2].map(|a| ((xyz[a] - options.offset[a]) / 0.001).round() as i32);
            let degrees = (f64::from(angle) / 0.006)
                .round()
                .clamp(-30_000.0, 30_000.0) as i16;
            expected.push((units, degrees));
        }
        for (r, (units, degrees)) in slab.bytes().chunks_exact(FORMAT6_RECORD_LEN).zip(expected) {
            for a in 0..3 {
                let got = i32::from_le_bytes(r[4 * a..4 * a + 4].try_into().unwrap());
                assert_eq!(got, units[a], "axis {a}");
            }
            assert_eq!(i16::from_le_bytes(r[18..20].try_into().unwrap()), degrees);
        }
    }

    #[test]
    fn a_slab_filler_packs_what_push_packs() {
        let options = CloudOptions {
            extra: vec![RING, RANGE],
            offset: [10.0, -20.0, 5.0],
            ..CloudOptions::default()
        };
        let packer = RecordPacker::new(&options);
        // More points than reserved, faults included: same bytes, header
        // statistics and first fault as one push per point.
        let mut points = sample(700, 6);
        points.return_number[3] = 5;
        for (i, a) in [-200.0, 190.0, 0.003, -0.009, f32::NAN, 179.997]
            .into_iter()
            .enumerate()
        {
            points.scan_angle_deg[10 + i] = a;
        }
        points.x[20] = 0.0105; // 0.5 mm from the 1 mm grid
        assert_eq!(
            fill_columns(&packer, &points),
            pack_columns(&packer, &points)
        );
        points.y[400] = 3.0e6; // 3e9 mm from the offset
        points.z[500] = f64::NAN;
        let filled = fill_columns(&packer, &points);
        assert_eq!(filled, pack_columns(&packer, &points));
        assert_eq!(filled.len(), 698);
        // Records of another length: nothing packed, the slab refused.
        let mut slab = packer.slab(0);
        let mut filler = packer.filler::<{ FORMAT6_RECORD_LEN + 10 }>(&mut slab, 1);
        let fields = single_return_at(1.3e9);
        filler.push([0.0; 3], &fields, |_| {});
        drop(filler);
        assert!(slab.is_empty());
        let dir = temp_dir("filler");
        let mut w = CloudWriter::create(&dir.join("x.las"), options).unwrap();
        assert!(matches!(w.write_packed(&slab), Err(Error::RigValue { .. })));
        assert!(matches!(
            w.write_packed(&filled),
            Err(Error::CoordinateOutOfRange {
                index: 400,
                axis: "y",
                ..
            })
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn write_packed_makes_the_same_file_as_write() {
        let dir = temp_dir("packed");
        let options = CloudOptions {
            extra: vec![RING, RANGE],
            offset: [10.0, -20.0, 5.0],
            ..CloudOptions::default()
        };
        let packer = RecordPacker::new(&options);
        let slabs = [sample(700, 6), sample(1, 6), sample(0, 6), sample(123, 6)];
        for name in ["c.las", "c.laz"] {
            let by_columns = dir.join(format!("columns-{name}"));
            let by_slabs = dir.join(format!("slabs-{name}"));
            let mut w = CloudWriter::create(&by_columns, options.clone()).unwrap();
            for p in &slabs {
                w.write(p).unwrap();
            }
            let a = w.finish().unwrap();
            let mut w = CloudWriter::create(&by_slabs, options.clone()).unwrap();
            for p in &slabs {
                let slab = pack_columns(&packer, p);
                assert_eq!(slab.len(), p.len());
                assert_eq!(slab.bytes().len(), p.len() * (FORMAT6_RECORD_LEN + 6));
                w.write_packed(&slab).unwrap();
            }
            let b = w.finish().unwrap();
            assert_eq!(a.points, 824);
            assert_eq!(a, b);
            let bytes_a = std::fs::read(&by_columns).unwrap();
            let bytes_b = std::fs::read(&by_slabs).unwrap();
            assert!(bytes_a == bytes_b, "{name}: files differ");
        }
        // The first record against the spec layout: x = 0 m is -10 000 mm
        // from the offset, time 1.3e9 − 1e9.
        let slab = pack_columns(&packer, &sample(1, 6));
        let r = slab.bytes();
        assert_eq!(i32::from_le_bytes(r[0..4].try_into().unwrap()), -10_000);
        assert_eq!(i32::from_le_bytes(r[4..8].try_into().unwrap()), 20_000);
        assert_eq!(i32::from_le_bytes(r[8..12].try_into().unwrap()), 95_123);
        assert_eq!(r[14], 1 | (2 << 4));
        assert_eq!(i16::from_le_bytes(r[18..20].try_into().unwrap()), 2000);
        assert_eq!(f64::from_le_bytes(r[22..30].try_into().unwrap()), 0.3e9);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_faulty_packed_slab_names_the_global_index_and_writes_nothing() {
        let dir = temp_dir("packed-oor");
        let path = dir.join("bad.las");
        let options = CloudOptions {
            extra: vec![],
            ..CloudOptions::default()
        };
        let packer = RecordPacker::new(&options);
        let mut w = CloudWriter::create(&path, options).unwrap();
        w.write_packed(&pack_columns(&packer, &sample(5, 0)))
            .unwrap();
        let mut bad = sample(4, 0);
        bad.z[3] = -3.0e6; // -3e9 mm
        match w.write_packed(&pack_columns(&packer, &bad)) {
            Err(Error::CoordinateOutOfRange {
                index: 8,
                axis: "z",
                value: -3.0e6,
                ..
            }) => {}
            other => panic!("{other:?}"),
        }
        assert_eq!(w.points_written(), 5);
        // Extra bytes of the wrong length, and a slab of another packer.
        let mut slab = packer.slab(1);
        let fields = single_return_at(1.3e9);
        packer.push(&mut slab, [0.0; 3], &fields, &[1, 2]);
        assert!(slab.is_empty());
        assert!(matches!(w.write_packed(&slab), Err(Error::RigValue { .. })));
        let other = RecordPacker::new(&CloudOptions::default());
        let mut slab = other.slab(1);
        other.push(&mut slab, [0.0; 3], &fields, &[0; 10]);
        assert!(matches!(w.write_packed(&slab), Err(Error::RigValue { .. })));
        slab.clear();
        assert!(slab.is_empty() && slab.bytes().is_empty());
        assert_eq!(w.finish().unwrap().points, 5);
        std::fs::remove_dir_all(&dir).unwrap();
    }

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
