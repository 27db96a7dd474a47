//! Streaming a LAS/LAZ cloud in slabs: coordinates (f64 metres, scale and
//! offset applied) and any one dimension, including named extra bytes.
//! Every open goes through [`header::check`](crate::header::check) first,
//! and a slab never holds more than [`MAX_SLAB_BYTES`] of records, so
//! memory stays bounded by the file, whatever its header declares.

use std::fs::File;
use std::io::{BufReader, Seek, SeekFrom};
use std::path::{Path, PathBuf};

use las::{PointData, PointDataBuilder, Reader};

use crate::error::{Error, Result};
use crate::extra_bytes::{ExtraBytesField, parse_extra_bytes};
use crate::header::{CloudLayout, check};

/// Points read per slab by default: bounded memory whatever the file size.
pub const DEFAULT_SLAB_POINTS: usize = 262_144;

/// Bytes of records a slab holds at most: fewer points than asked are read
/// at a time from clouds of long records (a LAZ may declare 65 535-byte
/// records that its chunks inflate to).
pub const MAX_SLAB_BYTES: usize = 64 << 20;

/// Points kept in memory before any is read, at most, by
/// [`read_points`]: the rest is grown into as points are read, so a count
/// the header declares is never allocated ahead of the points.
const RESERVE_POINTS_MAX: u64 = 1 << 22;

/// The world frame a cloud's WKT names.
#[derive(Debug, Clone, PartialEq)]
pub enum CloudFrame {
    /// `convert`'s ENU tangent plane (x east, y north, z up, metres) at an
    /// origin `[lat_deg, lon_deg, ellipsoidal height_m]` (WGS84).
    Enu {
        /// Origin of the tangent plane: degrees, degrees, metres.
        origin_llh: [f64; 3],
    },
    /// Another coordinate reference system (UTM, ECEF, …), by its WKT name.
    Other {
        /// The name in the WKT's first quoted string.
        name: String,
    },
    /// The cloud carries no WKT.
    Unknown,
}

const ENU_PREFIX: &str = "LOCAL_CS[\"lidar-georef ENU tangent plane at ";

impl CloudFrame {
    /// Recognises the WKT that `convert` writes for an ENU cloud
    /// (`LOCAL_CS["lidar-georef ENU tangent plane at LAT LON H (WGS 84)",…]`);
    /// any other WKT is [`CloudFrame::Other`].
    ///
    /// ```
    /// use las_io::reader::CloudFrame;
    /// let wkt = r#"LOCAL_CS["lidar-georef ENU tangent plane at 50.075500000 14.437800000 250.0000 (WGS 84)",LOCAL_DATUM["tangent plane",0]]"#;
    /// assert_eq!(CloudFrame::from_wkt(wkt), CloudFrame::Enu { origin_llh: [50.0755, 14.4378, 250.0] });
    /// assert!(matches!(CloudFrame::from_wkt(r#"PROJCS["WGS 84 / UTM zone 33N",…]"#), CloudFrame::Other { .. }));
    /// ```
    pub fn from_wkt(wkt: &str) -> CloudFrame {
        let wkt = wkt.trim_end_matches('\0').trim();
        if let Some(rest) = wkt.strip_prefix(ENU_PREFIX) {
            let numbers: Vec<f64> = rest
                .split_whitespace()
                .take(3)
                .filter_map(|s| s.parse().ok())
                .collect();
            if let [lat, lon, h] = numbers[..] {
                return CloudFrame::Enu {
                    origin_llh: [lat, lon, h],
                };
            }
        }
        let name = wkt
            .split('"')
            .nth(1)
            .map(str::to_owned)
            .unwrap_or_else(|| wkt.chars().take(40).collect());
        CloudFrame::Other { name }
    }

    /// A short human name: `enu at LAT LON H` or the WKT name.
    pub fn describe(&self) -> String {
        match self {
            CloudFrame::Enu { origin_llh: o } => {
                format!("enu at {:.9} {:.9} {:.4}", o[0], o[1], o[2])
            }
            CloudFrame::Other { name } => name.clone(),
            CloudFrame::Unknown => "unknown (no WKT)".into(),
        }
    }
}

/// What the header says about a cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct CloudInfo {
    /// Number of point records.
    pub points: u64,
    /// Minimum x, y, z of the header bounds, metres.
    pub min: [f64; 3],
    /// Maximum x, y, z of the header bounds, metres.
    pub max: [f64; 3],
    /// The frame its WKT names.
    pub frame: CloudFrame,
    /// Its named extra-bytes dimensions.
    pub extra: Vec<ExtraBytesField>,
    /// Where the header, VLRs and point data lie, as checked.
    pub layout: CloudLayout,
}

/// A dimension to read beside the coordinates.
#[derive(Debug, Clone, PartialEq)]
pub enum Dimension {
    /// z (up), metres.
    Z,
    /// Intensity, 0–65535.
    Intensity,
    /// Return number, 1-based.
    ReturnNumber,
    /// Number of returns of the pulse.
    NumberOfReturns,
    /// Classification code.
    Classification,
    /// User data byte.
    UserData,
    /// Scan angle, degrees.
    ScanAngle,
    /// Point source id.
    PointSourceId,
    /// GPS time as stored (adjusted standard GPS seconds for our clouds).
    GpsTime,
    /// A named extra-bytes dimension (`ring`, `azimuth`, `range`, …).
    Extra(ExtraBytesField),
}

const STANDARD: [(&str, Dimension); 9] = [
    ("z", Dimension::Z),
    ("intensity", Dimension::Intensity),
    ("return_number", Dimension::ReturnNumber),
    ("number_of_returns", Dimension::NumberOfReturns),
    ("classification", Dimension::Classification),
    ("user_data", Dimension::UserData),
    ("scan_angle", Dimension::ScanAngle),
    ("point_source_id", Dimension::PointSourceId),
    ("gps_time", Dimension::GpsTime),
];

/// A cloud file opened for streaming.
pub struct CloudReader {
    path: PathBuf,
    reader: Reader,
    data: PointData,
    info: CloudInfo,
    base_len: usize,
    /// Points read so far (the index of the next record).
    read: u64,
}

impl std::fmt::Debug for CloudReader {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("CloudReader")
            .field("path", &self.path)
            .field("info", &self.info)
            .finish_non_exhaustive()
    }
}

impl CloudReader {
    /// Opens a LAS or LAZ file, checks its header, VLRs, EVLRs and chunk
    /// table against its length ([`check`]) and reads its header.
    ///
    /// ```
    /// use las_io::{Error, reader::CloudReader};
    /// let dir = tempfile::tempdir().unwrap();
    /// let e = CloudReader::open(dir.path()).unwrap_err();
    /// assert!(matches!(e, Error::IsDirectory { .. }), "{e}");
    /// ```
    pub fn open(path: &Path) -> Result<CloudReader> {
        let io_err = |source| Error::Io {
            path: path.to_path_buf(),
            source,
        };
        if std::fs::metadata(path).map_err(io_err)?.is_dir() {
            return Err(Error::IsDirectory {
                path: path.to_path_buf(),
            });
        }
        let mut file = File::open(path).map_err(io_err)?;
        let layout = check(path, &mut file)?;
        file.seek(SeekFrom::Start(0)).map_err(io_err)?;
        let las_err = |source| Error::Las {
            path: path.to_path_buf(),
            source: Box::new(source),
        };
        let reader = Reader::new(BufReader::new(file)).map_err(las_err)?;
        let header = reader.header();
        let bounds = header.bounds();
        let frame = match header.get_wkt_crs_bytes() {
            Some(bytes) => CloudFrame::from_wkt(&String::from_utf8_lossy(bytes)),
            None => CloudFrame::Unknown,
        };
        let mut extra = Vec::new();
        for vlr in &layout.vlrs {
            if vlr.user_id == "LASF_Spec" && vlr.record_id == 4 {
                let data = header
                    .vlrs()
                    .iter()
                    .find(|v| v.user_id == "LASF_Spec" && v.record_id == 4)
                    .map_or(&[][..], |v| &v.data[..]);
                extra = parse_extra_bytes(path, vlr.data_offset, data)?;
            }
        }
        let data = PointDataBuilder::new().for_header(header).build();
        let base_len = data
            .record_len()
            .saturating_sub(usize::from(header.point_format().extra_bytes));
        let info = CloudInfo {
            points: header.number_of_points(),
            min: [bounds.min.x, bounds.min.y, bounds.min.z],
            max: [bounds.max.x, bounds.max.y, bounds.max.z],
            frame,
            extra,
            layout,
        };
        Ok(CloudReader {
            path: path.to_path_buf(),
            reader,
            data,
            info,
            base_len,
            read: 0,
        })
    }

    /// The header's facts.
    pub fn info(&self) -> &CloudInfo {
        &self.info
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Resolves a dimension by name: the standard ones (`z`, `intensity`,
    /// `return_number`, `number_of_returns`, `classification`, `user_data`,
    /// `scan_angle`, `point_source_id`, `gps_time`) or an extra-bytes name.
    pub fn dimension(&self, name: &str) -> Result<Dimension> {
        if let Some((_, d)) = STANDARD.iter().find(|(n, _)| *n == name) {
            return Ok(d.clone());
        }
        if let Some(f) = self.info.extra.iter().find(|f| f.name == name) {
            return Ok(Dimension::Extra(f.clone()));
        }
        let mut available: Vec<&str> = STANDARD.iter().map(|(n, _)| *n).collect();
        available.extend(self.info.extra.iter().map(|f| f.name.as_str()));
        Err(Error::UnknownDimension {
            path: self.path.clone(),
            name: name.into(),
            available: available.join(", "),
        })
    }

    /// The header as the `las` crate read it (scale, offset, GPS time type,
    /// VLRs), for tools that rewrite the cloud.
    pub fn header(&self) -> &las::Header {
        self.reader.header()
    }

    /// Bytes of the standard part of a record (before its extra bytes).
    pub fn base_record_len(&self) -> usize {
        self.base_len
    }

    /// Reads up to `max_points` more whole records (fewer when they would
    /// take more than [`MAX_SLAB_BYTES`]) and returns them (the
    /// `las` crate's column view: coordinates in metres, every standard
    /// field, raw bytes with the extra bytes after
    /// [`CloudReader::base_record_len`]); empty at the end.
    pub fn read_slab(&mut self, max_points: usize) -> Result<&PointData> {
        self.fill(max_points)?;
        Ok(&self.data)
    }

    fn fill(&mut self, max_points: usize) -> Result<usize> {
        let per_slab = MAX_SLAB_BYTES / self.data.record_len().max(1);
        let n = self
            .reader
            .fill_points(max_points.min(per_slab.max(1)) as u64, &mut self.data)
            .map_err(|source| Error::Record {
                path: self.path.clone(),
                record: self.read,
                offset: self.info.layout.record_offset(self.read),
                source: Box::new(source),
            })?;
        self.read += n;
        Ok(n as usize)
    }

    /// Reads up to `max_points` more points' coordinates into `xyz`
    /// (cleared first), metres; returns how many (0 at the end).
    pub fn read_xyz(&mut self, max_points: usize, xyz: &mut Vec<[f64; 3]>) -> Result<usize> {
        xyz.clear();
        let n = self.fill(max_points)?;
        let d = &self.data;
        xyz.extend(
            d.x()
                .zip(d.y())
                .zip(d.z())
                .map(|((x, y), z)| [x, y, z])
                .take(n),
        );
        Ok(xyz.len())
    }

    /// Reads up to `max_points` more points' coordinates and one dimension
    /// into `xyz` and `values` (both cleared first); returns how many.
    pub fn read_with(
        &mut self,
        max_points: usize,
        dimension: &Dimension,
        xyz: &mut Vec<[f64; 3]>,
        values: &mut Vec<f64>,
    ) -> Result<usize> {
        let n = self.read_xyz(max_points, xyz)?;
        values.clear();
        let d = &self.data;
        match dimension {
            Dimension::Z => values.extend(xyz.iter().map(|p| p[2])),
            Dimension::Intensity => values.extend(d.intensity().map(f64::from)),
            Dimension::ReturnNumber => values.extend(d.return_number().map(f64::from)),
            Dimension::NumberOfReturns => values.extend(d.number_of_returns().map(f64::from)),
            Dimension::Classification => values.extend(d.classification().map(f64::from)),
            Dimension::UserData => values.extend(d.user_data().map(f64::from)),
            Dimension::ScanAngle => values.extend(d.scan_angle_degrees().map(f64::from)),
            Dimension::PointSourceId => values.extend(d.point_source_id().map(f64::from)),
            Dimension::GpsTime => match d.gps_time() {
                Some(t) => values.extend(t),
                None => values.resize(n, f64::NAN),
            },
            Dimension::Extra(field) => {
                let len = d.record_len();
                if len > 0 {
                    values.extend(d.raw_bytes().chunks_exact(len).map(|rec| {
                        rec.get(self.base_len..)
                            .and_then(|e| field.decode(e))
                            .unwrap_or(f64::NAN)
                    }));
                }
            }
        }
        values.resize(n, f64::NAN);
        Ok(n)
    }
}

/// Reads every `stride`-th point of a cloud (stride chosen so that at most
/// `max_points` are kept; all of them when `max_points` is `None`), metres.
pub fn read_points(path: &Path, max_points: Option<u64>) -> Result<Vec<[f64; 3]>> {
    let mut reader = CloudReader::open(path)?;
    let total = reader.info().points;
    let stride = stride_for(total, max_points);
    let mut out = Vec::with_capacity(
        usize::try_from((total / stride).min(RESERVE_POINTS_MAX))
            .unwrap_or(0)
            .saturating_add(1),
    );
    let mut slab = Vec::new();
    let mut index = 0u64;
    while reader.read_xyz(DEFAULT_SLAB_POINTS, &mut slab)? > 0 {
        for p in &slab {
            if index.is_multiple_of(stride) {
                out.push(*p);
            }
            index += 1;
        }
    }
    Ok(out)
}

/// The subsampling stride that keeps at most `max_points` of `total` (≥ 1).
pub fn stride_for(total: u64, max_points: Option<u64>) -> u64 {
    match max_points {
        Some(m) if m > 0 && total > m => total.div_ceil(m),
        _ => 1,
    }
}
