//! The validating check every cloud read goes through: the LAS header,
//! its VLRs, its EVLRs and (LAZ) the LASzip VLR and chunk table, read as
//! raw bytes and checked against the file's length before the `las` and
//! `laz` crates allocate anything from what they declare.
//!
//! A hostile or damaged file that declares more than it holds (2⁶² points,
//! 65 535-byte records in a 1 MB file, 4 294 967 295 LAZ chunks, a VLR or
//! EVLR past the end) is an [`Error::Malformed`] naming the file, the byte
//! offset of the field and the declared value, instead of an abort on a
//! failed allocation or gigabytes resident.
//!
//! Offsets are those of LAS 1.4 R15 (§2.4): the header fields up to byte
//! 227 are common to LAS 1.0–1.4; 1.3 adds the waveform offset, 1.4 the
//! EVLRs and the 64-bit point counts.

use std::fs::File;
use std::io::{Read, Seek, SeekFrom};
use std::path::Path;

use crate::error::{Error, Result};

/// Bytes of a LAS 1.0–1.2 header, the smallest there is.
pub const MIN_HEADER_LEN: u64 = 227;
/// Bytes of a VLR header.
pub const VLR_HEADER_LEN: u64 = 54;
/// Bytes of an EVLR header.
pub const EVLR_HEADER_LEN: u64 = 60;

/// Byte offsets of the header fields the check reads.
mod at {
    pub const HEADER_SIZE: u64 = 94;
    pub const OFFSET_TO_POINT_DATA: u64 = 96;
    pub const NUMBER_OF_VLRS: u64 = 100;
    pub const POINT_FORMAT: u64 = 104;
    pub const RECORD_LENGTH: u64 = 105;
    pub const LEGACY_POINT_COUNT: u64 = 107;
    pub const START_OF_FIRST_EVLR: u64 = 235;
    pub const NUMBER_OF_EVLRS: u64 = 243;
    pub const POINT_COUNT: u64 = 247;
}

/// Where one VLR lies in the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct VlrPlace {
    /// User id (16 bytes, NULs trimmed).
    pub user_id: String,
    /// Record id.
    pub record_id: u16,
    /// Byte offset of its data (after its 54-byte header).
    pub data_offset: u64,
    /// Bytes of data.
    pub data_len: u64,
}

/// What the check found: a cloud whose every declared size fits its file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CloudLayout {
    /// The file's length, bytes.
    pub file_len: u64,
    /// LAS minor version (1.`minor`).
    pub version_minor: u8,
    /// Byte offset of the first point record (LAS) or of the LAZ chunk
    /// table offset that starts the compressed data.
    pub point_data_offset: u64,
    /// Point data format id (0–10).
    pub point_format: u8,
    /// Bytes per point record, extra bytes included.
    pub record_len: u16,
    /// Number of point records.
    pub points: u64,
    /// Whether the point data is LASzip-compressed.
    pub compressed: bool,
    /// The VLRs, in file order.
    pub vlrs: Vec<VlrPlace>,
}

impl CloudLayout {
    /// Byte offset of point record `index` (of the compressed data's start
    /// for LAZ, where records have no fixed place).
    pub fn record_offset(&self, index: u64) -> u64 {
        if self.compressed {
            self.point_data_offset
        } else {
            index
                .saturating_mul(u64::from(self.record_len))
                .saturating_add(self.point_data_offset)
        }
    }
}

/// Bytes of the standard part of a record of point format `format` (LAS 1.4
/// table 7 and after), `None` for an unknown format.
pub fn base_record_len(format: u8) -> Option<u16> {
    Some(match format {
        0 => 20,
        1 => 28,
        2 => 26,
        3 => 34,
        4 => 57,
        5 => 63,
        6 => 30,
        7 => 36,
        8 => 38,
        9 => 59,
        10 => 67,
        _ => return None,
    })
}

/// Bytes of the header of LAS 1.`minor`.
fn version_header_len(minor: u8) -> u64 {
    match minor {
        0..=2 => 227,
        3 => 235,
        _ => 375,
    }
}

/// Reads fixed-size fields at byte offsets of one file, naming the file and
/// the offset of a field the file is too short for.
struct Fields<'f> {
    path: &'f Path,
    file: &'f mut File,
    len: u64,
}

impl Fields<'_> {
    fn malformed(&self, offset: u64, field: &'static str, message: String) -> Error {
        Error::Malformed {
            path: self.path.to_path_buf(),
            offset,
            field,
            message,
        }
    }

    fn bytes<const N: usize>(&mut self, offset: u64, field: &'static str) -> Result<[u8; N]> {
        if offset
            .checked_add(N as u64)
            .is_none_or(|end| end > self.len)
        {
            return Err(self.malformed(
                offset,
                field,
                format!(
                    "{N} bytes needed, the file ends at byte {} (truncated)",
                    self.len
                ),
            ));
        }
        let mut b = [0u8; N];
        let read = self
            .file
            .seek(SeekFrom::Start(offset))
            .and_then(|_| self.file.read_exact(&mut b));
        read.map_err(|source| Error::Io {
            path: self.path.to_path_buf(),
            source,
        })?;
        Ok(b)
    }

    fn u8(&mut self, offset: u64, field: &'static str) -> Result<u8> {
        Ok(self.bytes::<1>(offset, field)?[0])
    }

    fn u16(&mut self, offset: u64, field: &'static str) -> Result<u16> {
        Ok(u16::from_le_bytes(self.bytes(offset, field)?))
    }

    fn u32(&mut self, offset: u64, field: &'static str) -> Result<u32> {
        Ok(u32::from_le_bytes(self.bytes(offset, field)?))
    }

    fn u64(&mut self, offset: u64, field: &'static str) -> Result<u64> {
        Ok(u64::from_le_bytes(self.bytes(offset, field)?))
    }

    fn i64(&mut self, offset: u64, field: &'static str) -> Result<i64> {
        Ok(i64::from_le_bytes(self.bytes(offset, field)?))
    }
}

/// Checks the cloud `file` (opened from `path`, for messages): the header,
/// every VLR and EVLR, the point count against the bytes of point data
/// (LAS) or the chunk table (LAZ), and the chunk table itself, reading only
/// fixed-size fields. Leaves the file position anywhere.
///
/// ```
/// use las_io::header::check;
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("short.las");
/// std::fs::write(&path, b"LASF and not much more").unwrap();
/// let e = check(&path, &mut std::fs::File::open(&path).unwrap()).unwrap_err();
/// assert!(e.to_string().starts_with(&format!("{}: byte 0: header:", path.display())), "{e}");
/// ```
pub fn check(path: &Path, file: &mut File) -> Result<CloudLayout> {
    let len = file
        .metadata()
        .map_err(|source| Error::Io {
            path: path.to_path_buf(),
            source,
        })?
        .len();
    let mut f = Fields { path, file, len };
    if len < MIN_HEADER_LEN {
        return Err(f.malformed(
            0,
            "header",
            format!("the file holds {len} bytes, a LAS header {MIN_HEADER_LEN} at least"),
        ));
    }
    if &f.bytes::<4>(0, "file signature")? != b"LASF" {
        return Err(f.malformed(0, "file signature", "not `LASF`: not a LAS/LAZ file".into()));
    }
    let [major, minor] = f.bytes::<2>(24, "version")?;
    if major != 1 || minor > 4 {
        return Err(f.malformed(
            24,
            "version",
            format!("LAS {major}.{minor}; LAS 1.0 to 1.4 are read"),
        ));
    }
    let header_size = u64::from(f.u16(at::HEADER_SIZE, "header size")?);
    let needed = version_header_len(minor);
    if header_size < needed || header_size > len {
        return Err(f.malformed(
            at::HEADER_SIZE,
            "header size",
            format!(
                "{header_size} bytes declared; LAS 1.{minor} needs {needed} at least and the file holds {len}"
            ),
        ));
    }
    let point_data_offset = u64::from(f.u32(at::OFFSET_TO_POINT_DATA, "offset to point data")?);
    if point_data_offset < header_size || point_data_offset > len {
        return Err(f.malformed(
            at::OFFSET_TO_POINT_DATA,
            "offset to point data",
            format!(
                "{point_data_offset} declared, outside the header's end ({header_size}) to the file's ({len})"
            ),
        ));
    }

    // VLRs, back to back after the header, all before the point data.
    let vlr_count = f.u32(at::NUMBER_OF_VLRS, "number of variable length records")?;
    let mut vlrs = Vec::new();
    let mut position = header_size;
    for index in 0..vlr_count {
        let end = position + VLR_HEADER_LEN;
        if end > point_data_offset {
            return Err(f.malformed(
                position,
                "variable length record header",
                format!(
                    "VLR {index} of the {vlr_count} declared would end at byte {end}, past the point data offset {point_data_offset}"
                ),
            ));
        }
        let user = f.bytes::<16>(position + 2, "VLR user id")?;
        let record_id = f.u16(position + 18, "VLR record id")?;
        let data_len = u64::from(f.u16(position + 20, "VLR record length after header")?);
        if end + data_len > point_data_offset {
            return Err(f.malformed(
                position + 20,
                "VLR record length after header",
                format!(
                    "VLR {index}: {data_len} bytes from byte {end} pass the point data offset {point_data_offset}"
                ),
            ));
        }
        let user_end = user.iter().position(|&c| c == 0).unwrap_or(user.len());
        vlrs.push(VlrPlace {
            user_id: String::from_utf8_lossy(&user[..user_end]).into_owned(),
            record_id,
            data_offset: end,
            data_len,
        });
        position = end + data_len;
    }

    let format_byte = f.u8(at::POINT_FORMAT, "point data format")?;
    let compressed = format_byte & 0xC0 != 0;
    let point_format = format_byte & 0x3F;
    let record_len = f.u16(at::RECORD_LENGTH, "point data record length")?;
    let Some(base_len) = base_record_len(point_format) else {
        return Err(f.malformed(
            at::POINT_FORMAT,
            "point data format",
            format!("format {point_format} is not one of LAS 1.4's 0 to 10"),
        ));
    };
    if record_len < base_len {
        return Err(f.malformed(
            at::RECORD_LENGTH,
            "point data record length",
            format!(
                "{record_len} bytes, shorter than the {base_len} of point format {point_format}"
            ),
        ));
    }

    // The point count the `las` crate takes: the legacy one when not zero,
    // else the 64-bit one (LAS 1.4).
    let legacy = f.u32(at::LEGACY_POINT_COUNT, "legacy number of point records")?;
    let (points, count_at) = if legacy > 0 || minor < 4 {
        (u64::from(legacy), at::LEGACY_POINT_COUNT)
    } else {
        (
            f.u64(at::POINT_COUNT, "number of point records")?,
            at::POINT_COUNT,
        )
    };
    let data_bytes = len - point_data_offset;
    let declared = points.checked_mul(u64::from(record_len));
    if !compressed && declared.is_none_or(|b| b > data_bytes) {
        return Err(f.malformed(
            count_at,
            "number of point records",
            format!(
                "{points} records of {record_len} bytes declared, the file holds {data_bytes} bytes of point data"
            ),
        ));
    }
    if compressed && declared.is_none_or(|b| b.checked_add(point_data_offset).is_none()) {
        return Err(f.malformed(
            count_at,
            "number of point records",
            format!("{points} records of {record_len} bytes cannot be addressed"),
        ));
    }

    // EVLRs (LAS 1.4): the `las` crate reads the first one whole.
    if minor >= 4 {
        let evlr_count = f.u32(at::NUMBER_OF_EVLRS, "number of EVLRs")?;
        let mut position = f.u64(at::START_OF_FIRST_EVLR, "start of first EVLR")?;
        if evlr_count > 0 && (position < point_data_offset || position > len) {
            return Err(f.malformed(
                at::START_OF_FIRST_EVLR,
                "start of first EVLR",
                format!(
                    "byte {position} declared, outside the point data offset ({point_data_offset}) to the file's end ({len})"
                ),
            ));
        }
        for index in 0..evlr_count {
            let end = position.saturating_add(EVLR_HEADER_LEN);
            if end > len {
                return Err(f.malformed(
                    position,
                    "extended variable length record header",
                    format!(
                        "EVLR {index} of the {evlr_count} declared would end at byte {end}, past the file's end ({len})"
                    ),
                ));
            }
            let data_len = f.u64(position + 20, "EVLR record length after header")?;
            if data_len > len - end {
                return Err(f.malformed(
                    position + 20,
                    "EVLR record length after header",
                    format!(
                        "EVLR {index}: {data_len} bytes from byte {end} pass the file's end ({len})"
                    ),
                ));
            }
            position = end + data_len;
        }
    }

    let layout = CloudLayout {
        file_len: len,
        version_minor: minor,
        point_data_offset,
        point_format,
        record_len,
        points,
        compressed,
        vlrs,
    };
    if compressed {
        check_laszip(&mut f, &layout, count_at)?;
    }
    Ok(layout)
}

/// LASzip VLR user id and record id.
const LASZIP_USER_ID: &str = "laszip encoded";
const LASZIP_RECORD_ID: u16 = 22204;
/// Bytes of the LASzip VLR before its item list.
const LASZIP_VLR_FIXED: u64 = 34;
/// The chunk size that says chunks are of variable size.
const VARIABLE_CHUNKS: u32 = u32::MAX;
/// LASzip compressor ids that write a chunk table (pointwise chunked,
/// layered chunked).
const CHUNKED_COMPRESSORS: [u16; 2] = [2, 3];

/// The LASzip VLR (its items sum to the record length) and the chunk table
/// (where it says, with no more chunks than there are bytes of chunks, and
/// with fixed-size chunks no more points than they hold).
fn check_laszip(f: &mut Fields<'_>, layout: &CloudLayout, count_at: u64) -> Result<()> {
    let Some(vlr) = layout
        .vlrs
        .iter()
        .find(|v| v.user_id == LASZIP_USER_ID && v.record_id == LASZIP_RECORD_ID)
    else {
        return Err(f.malformed(
            at::POINT_FORMAT,
            "point data format",
            "compressed (LAZ) but the file has no LASzip VLR".into(),
        ));
    };
    let base = vlr.data_offset;
    if vlr.data_len < LASZIP_VLR_FIXED {
        return Err(f.malformed(
            base,
            "LASzip VLR",
            format!(
                "{} bytes, {LASZIP_VLR_FIXED} at least before its items",
                vlr.data_len
            ),
        ));
    }
    let compressor = f.u16(base, "LASzip compressor")?;
    let chunk_size = f.u32(base + 12, "LASzip chunk size")?;
    let items = u64::from(f.u16(base + 32, "LASzip number of items")?);
    if LASZIP_VLR_FIXED + 6 * items > vlr.data_len {
        return Err(f.malformed(
            base + 32,
            "LASzip number of items",
            format!(
                "{items} items of 6 bytes do not fit the VLR's {} bytes",
                vlr.data_len
            ),
        ));
    }
    let mut item_bytes = 0u64;
    for i in 0..items {
        item_bytes += u64::from(f.u16(base + LASZIP_VLR_FIXED + 6 * i + 2, "LASzip item size")?);
    }
    if item_bytes != u64::from(layout.record_len) {
        return Err(f.malformed(
            base + LASZIP_VLR_FIXED,
            "LASzip items",
            format!(
                "the items hold {item_bytes} bytes, the records {}",
                layout.record_len
            ),
        ));
    }
    if !CHUNKED_COMPRESSORS.contains(&compressor) {
        return Ok(());
    }

    // The chunk table offset starts the point data; -1 (or any offset not
    // past it) when the writer could not come back: then it is the file's
    // last 8 bytes (as the `laz` crate reads it).
    let start = layout.point_data_offset;
    let mut table_at = f.i64(start, "LAZ chunk table offset")?;
    let mut table_field = start;
    if table_at <= start as i64 {
        table_field = layout.file_len.saturating_sub(8);
        table_at = f.i64(table_field, "LAZ chunk table offset")?;
        if table_at <= start as i64 {
            return Ok(()); // no chunk table: chunks are read in sequence
        }
    }
    let table_at = table_at as u64;
    if table_at.saturating_add(8) > layout.file_len {
        return Err(f.malformed(
            table_field,
            "LAZ chunk table offset",
            format!(
                "byte {table_at} declared, the file ends at byte {}",
                layout.file_len
            ),
        ));
    }
    let chunks = u64::from(f.u32(table_at + 4, "LAZ number of chunks")?);
    // Every chunk holds one byte at least, between the table offset and
    // the table.
    let chunk_bytes = table_at.saturating_sub(start + 8);
    if chunks > chunk_bytes {
        return Err(f.malformed(
            table_at + 4,
            "LAZ number of chunks",
            format!(
                "{chunks} chunks declared in the {chunk_bytes} bytes between the point data and the chunk table"
            ),
        ));
    }
    if chunk_size != VARIABLE_CHUNKS && layout.points > chunks * u64::from(chunk_size) {
        return Err(f.malformed(
            count_at,
            "number of point records",
            format!(
                "{} points declared, the {chunks} chunks of {chunk_size} hold {} at most",
                layout.points,
                chunks * u64::from(chunk_size)
            ),
        ));
    }
    Ok(())
}
