//! LAS 1.4 / LAZ output: point format 6 with named extra bytes, one pass,
//! written to a temporary file and renamed into place on success.
//!
//! Records are packed by hand into the spec's byte layout (point format 6,
//! 30 bytes, then the extra bytes) in one reused buffer, and handed to the
//! `las` crate in slabs; coordinates are validated against the scale and
//! offset before anything is written, so the library never rejects a point.

use std::fs::File;
use std::io::BufWriter;
use std::mem::ManuallyDrop;
use std::path::{Path, PathBuf};

use las::{
    Builder, GpsTimeType, PointData, PointDataBuilder, Transform, Vector, Version, Vlr, Writer,
    point::Format,
};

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
    /// Minimum x y z, metres (NaN when empty).
    pub min: [f64; 3],
    /// Maximum x y z, metres.
    pub max: [f64; 3],
}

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
    writer: Option<ManuallyDrop<Writer<BufWriter<File>>>>,
    data: PointData,
    options: CloudOptions,
    extra_len: usize,
    temp: PathBuf,
    path: PathBuf,
    written: u64,
    min: [f64; 3],
    max: [f64; 3],
}

impl std::fmt::Debug for CloudWriter {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CloudWriter")
            .field("path", &self.path)
            .field("written", &self.written)
            .finish()
    }
}

impl CloudWriter {
    /// Creates the temporary file beside `path` and writes the header.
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
        format.extra_bytes = extra_len as u16;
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

        let file_name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        let temp = path.with_file_name(format!(".{file_name}.partial-{}", std::process::id()));
        let file = File::create(&temp).map_err(|source| Error::Io {
            path: temp.clone(),
            source,
        })?;
        let data = PointDataBuilder::new().for_header(&header).build();
        let writer = match Writer::new(BufWriter::with_capacity(1 << 20, file), header) {
            Ok(w) => w,
            Err(source) => {
                let _ = std::fs::remove_file(&temp);
                return Err(Error::Las {
                    path: path.to_owned(),
                    source,
                });
            }
        };
        Ok(CloudWriter {
            writer: Some(ManuallyDrop::new(writer)),
            data,
            options,
            extra_len,
            temp,
            path: path.to_owned(),
            written: 0,
            min: [f64::INFINITY; 3],
            max: [f64::NEG_INFINITY; 3],
        })
    }

    /// Points written so far.
    pub fn points_written(&self) -> u64 {
        self.written
    }

    /// Validates and writes a slab of points.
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
            && points.extra.len() == n * self.extra_len;
        if !columns_ok {
            return Err(Error::RigValue {
                key: "cloud columns".into(),
                message: format!(
                    "columns of unequal length for {n} points (extra bytes {})",
                    self.extra_len
                ),
            });
        }
        if n == 0 {
            return Ok(());
        }
        // Validate every coordinate before the library sees any.
        let mut scaled = [0i32; 3];
        let record_len = FORMAT6_RECORD_LEN + self.extra_len;
        let time_offset = match self.options.time {
            LasTime::AdjustedStandardGps => 1.0e9,
            LasTime::WeekOrRelative => 0.0,
        };
        let bytes = self.data.resize_for(n);
        for i in 0..n {
            let coords = [points.x[i], points.y[i], points.z[i]];
            for axis in 0..3 {
                let units =
                    ((coords[axis] - self.options.offset[axis]) / self.options.scale[axis]).round();
                if !(units >= f64::from(i32::MIN) && units <= f64::from(i32::MAX)) {
                    return Err(Error::CoordinateOutOfRange {
                        index: self.written + i as u64,
                        axis: ["x", "y", "z"][axis],
                        value: coords[axis],
                        scale: self.options.scale[axis],
                        offset: self.options.offset[axis],
                    });
                }
                scaled[axis] = units as i32;
                self.min[axis] = self.min[axis].min(coords[axis]);
                self.max[axis] = self.max[axis].max(coords[axis]);
            }
            let r = &mut bytes[i * record_len..(i + 1) * record_len];
            r[0..4].copy_from_slice(&scaled[0].to_le_bytes());
            r[4..8].copy_from_slice(&scaled[1].to_le_bytes());
            r[8..12].copy_from_slice(&scaled[2].to_le_bytes());
            r[12..14].copy_from_slice(&points.intensity[i].to_le_bytes());
            r[14] = (points.return_number[i] & 0x0F) | (points.number_of_returns[i] << 4);
            r[15] = 0; // classification flags, scanner channel, scan direction, edge
            r[16] = points.classification[i];
            r[17] = points.user_data[i];
            let angle = (f64::from(points.scan_angle_deg[i]) / 0.006)
                .round()
                .clamp(-30_000.0, 30_000.0) as i16;
            r[18..20].copy_from_slice(&angle.to_le_bytes());
            r[20..22].copy_from_slice(&points.point_source_id[i].to_le_bytes());
            r[22..30].copy_from_slice(&(points.time_s[i] - time_offset).to_le_bytes());
            r[30..].copy_from_slice(&points.extra[i * self.extra_len..(i + 1) * self.extra_len]);
        }
        let writer = self.writer.as_mut().expect("writer is open until finish");
        if let Err(source) = writer.write_points(&self.data) {
            return Err(Error::Las {
                path: self.path.clone(),
                source,
            });
        }
        self.written += n as u64;
        Ok(())
    }

    /// Closes the file (header bounds and counts fixed) and renames it into place.
    pub fn finish(mut self) -> Result<CloudSummary> {
        let mut writer = self.writer.take().expect("writer is open until finish");
        if let Err(source) = writer.close() {
            // Leak the failed writer rather than let its Drop panic.
            let _ = std::fs::remove_file(&self.temp);
            return Err(Error::Las {
                path: self.path.clone(),
                source,
            });
        }
        // Closed: dropping it now flushes nothing more and cannot panic.
        let inner = ManuallyDrop::into_inner(writer).into_inner();
        drop(inner);
        std::fs::rename(&self.temp, &self.path).map_err(|source| Error::Io {
            path: self.path.clone(),
            source,
        })?;
        let empty = self.written == 0;
        Ok(CloudSummary {
            points: self.written,
            min: if empty { [f64::NAN; 3] } else { self.min },
            max: if empty { [f64::NAN; 3] } else { self.max },
        })
    }
}

impl Drop for CloudWriter {
    fn drop(&mut self) {
        // Not finished: an error happened upstream. Close quietly (a failed
        // close leaks the writer instead of panicking) and remove the half file.
        if let Some(mut writer) = self.writer.take() {
            if writer.close().is_ok() {
                drop(ManuallyDrop::into_inner(writer));
            }
            let _ = std::fs::remove_file(&self.temp);
        }
    }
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
}
