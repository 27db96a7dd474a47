//! Writing a LAS 1.4 / LAZ cloud: point format 6 with named extra bytes,
//! one pass, written to a temporary file and renamed into place on success.
//!
//! The `las` crate builds the header and its VLRs (extra bytes, WKT CRS,
//! LASzip); the point records are packed by [`RecordPacker`] into the
//! spec's byte layout and streamed straight to the file, with the header
//! statistics (bounds, the 15 counts by return) gathered while packing.
//! LAZ chunks go through the LAZ sink (`laz_sink`: compressed on
//! the rayon pool while the next slab is packed, written in order; the
//! `laz` crate writes the LASzip VLR and the chunk table). At
//! [`CloudWriter::finish`] the header is rewritten in place with the final
//! counts and bounds. Coordinates are validated against the scale and
//! offset before any byte of a slab is written.

use std::fs::File;
use std::io::{Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use las::{Builder, GpsTimeType, Transform, Vector, Version, point::Format, raw};

use crate::error::{Error, Result};
use crate::extra_bytes::{AZIMUTH, ExtraDimension, RANGE, RING, extra_bytes_vlr};
use crate::laz_sink::LazSink;
use crate::packer::{
    CloudPoints, FORMAT6_RECORD_LEN, PackedSlab, PointFields, RecordPacker, SlabFault,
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

/// Writes one LAS or LAZ file (LAZ when the path ends in `.laz`).
///
/// ```
/// use las_io::packer::CloudPoints;
/// use las_io::writer::{CloudOptions, CloudWriter};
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
            source: Box::new(source),
        };
        let compress = path
            .extension()
            .is_some_and(|e| e.eq_ignore_ascii_case("laz"));
        let extra_len: usize = options.extra.iter().map(|d| d.kind.size()).sum();
        let mut format = Format::new(6).map_err(las_err)?;
        format.extra_bytes = u16::try_from(extra_len).map_err(|_| Error::Layout {
            path: path.to_owned(),
            what: "cloud extra bytes",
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
            Some(LazSink::new(vlr, extra_len, usize::from(format.len())))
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
            return Err(Error::Layout {
                path: path.to_owned(),
                what: "cloud header",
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
            return Err(Error::Layout {
                path: self.path.clone(),
                what: "cloud columns",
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
                    path: self.path.clone(),
                    index: self.stats.points + index as u64,
                    axis: ["x", "y", "z"][axis],
                    value,
                    scale: self.packer.packing.scale[axis],
                    offset: self.packer.packing.offset[axis],
                });
            }
            Some(SlabFault::ExtraLength { index, got }) => {
                return Err(Error::Layout {
                    path: self.path.clone(),
                    what: "cloud extra bytes",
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
            return Err(Error::Layout {
                path: self.path.clone(),
                what: "cloud slab",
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
                let record_len = FORMAT6_RECORD_LEN + self.extra_len;
                if let Some(laz) = self.laz.as_mut() {
                    laz.submit(Arc::new(records), 0..len, record_len);
                }
            }
        }
        self.write_compressed(false)
    }

    /// LAZ: writes the chunks compressed so far (all of them when `all`).
    fn write_compressed(&mut self, all: bool) -> Result<()> {
        let (Some(laz), Some(file)) = (self.laz.as_mut(), self.file.as_mut()) else {
            return Ok(());
        };
        laz.write_compressed(all, file)
            .map_err(|e| self.io_error(e))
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
                let record_len = FORMAT6_RECORD_LEN + self.extra_len;
                if let Some(laz) = self.laz.as_mut() {
                    laz.submit(records, 0..len, record_len);
                }
            }
            self.write_compressed(true)?;
            let table = match self.laz.as_ref().map(LazSink::table_bytes) {
                Some(table) => table.map_err(|e| self.io_error(e))?,
                None => Vec::new(),
            };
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
                source: Box::new(source),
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
                source: Box::new(source),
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
    use crate::extra_bytes::{RANGE, RING};
    use crate::laz_sink::{ChunkCoder, own_coder_fits};
    use laz::LazVlr;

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
        assert!(matches!(w.write_packed(&slab), Err(Error::Layout { .. })));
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
        assert!(matches!(w.write_packed(&slab), Err(Error::Layout { .. })));
        let other = RecordPacker::new(&CloudOptions::default());
        let mut slab = other.slab(1);
        other.push(&mut slab, [0.0; 3], &fields, &[0; 10]);
        assert!(matches!(w.write_packed(&slab), Err(Error::Layout { .. })));
        slab.clear();
        assert!(slab.is_empty() && slab.bytes().is_empty());
        assert_eq!(w.finish().unwrap().points, 5);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
