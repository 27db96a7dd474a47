//! Extra bytes (LAS 1.4 §2.6, the Extra Bytes VLR, LASF_Spec record 4):
//! the dimensions the writer describes ([`ExtraDimension`], `ring`,
//! `azimuth`, `range`, the Ibeo `echo`, `echo_width`, `layer`) and the
//! descriptors a reader finds ([`ExtraBytesField`]).

use std::path::Path;

use las::Vlr;

use crate::error::{Error, Result};

/// Bytes of one Extra Bytes descriptor.
pub const DESCRIPTOR_LEN: usize = 192;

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
    /// The data type code of the Extra Bytes VLR (1 = u8 … 10 = f64).
    pub fn code(self) -> u8 {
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

/// The Extra Bytes VLR (LASF_Spec, record 4): one 192-byte descriptor per dimension.
pub(crate) fn extra_bytes_vlr(dims: &[ExtraDimension]) -> Vlr {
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

/// One named extra-bytes dimension of a cloud being read (a descriptor of
/// its Extra Bytes VLR).
#[derive(Debug, Clone, PartialEq)]
pub struct ExtraBytesField {
    /// Its name, e.g. `ring`.
    pub name: String,
    /// LAS data type code (1 = u8 … 10 = f64).
    pub data_type: u8,
    /// Byte offset inside the record's extra bytes.
    pub offset: usize,
    /// Stored size in bytes.
    pub size: usize,
    /// Scale applied to the stored value (1 when absent).
    pub scale: f64,
    /// Offset added after scaling (0 when absent).
    pub value_offset: f64,
}

impl ExtraBytesField {
    /// The value of this field in one record's extra bytes (scale and offset
    /// applied), `None` when the bytes are too short or the type unknown.
    ///
    /// ```
    /// use las_io::extra_bytes::ExtraBytesField;
    /// let range = ExtraBytesField {
    ///     name: "range".into(), data_type: 9, offset: 2, size: 4, scale: 1.0, value_offset: 0.0,
    /// };
    /// let mut extra = vec![0u8, 0];
    /// extra.extend_from_slice(&12.5f32.to_le_bytes());
    /// assert_eq!(range.decode(&extra), Some(12.5));
    /// assert_eq!(range.decode(&extra[..4]), None);
    /// ```
    pub fn decode(&self, bytes: &[u8]) -> Option<f64> {
        let b = bytes.get(self.offset..self.offset.checked_add(self.size)?)?;
        let raw = match self.data_type {
            1 => f64::from(b[0]),
            2 => f64::from(b[0] as i8),
            3 => f64::from(u16::from_le_bytes(b.try_into().ok()?)),
            4 => f64::from(i16::from_le_bytes(b.try_into().ok()?)),
            5 => f64::from(u32::from_le_bytes(b.try_into().ok()?)),
            6 => f64::from(i32::from_le_bytes(b.try_into().ok()?)),
            7 => u64::from_le_bytes(b.try_into().ok()?) as f64,
            8 => i64::from_le_bytes(b.try_into().ok()?) as f64,
            9 => f64::from(f32::from_le_bytes(b.try_into().ok()?)),
            10 => f64::from_le_bytes(b.try_into().ok()?),
            _ => return None,
        };
        Some(raw * self.scale + self.value_offset)
    }
}

/// Parses an Extra Bytes VLR's descriptors (192 bytes each) of the cloud
/// `path`, whose data starts at byte `data_offset` of the file.
pub(crate) fn parse_extra_bytes(
    path: &Path,
    data_offset: u64,
    data: &[u8],
) -> Result<Vec<ExtraBytesField>> {
    let mut fields = Vec::new();
    let mut offset = 0usize;
    for (index, d) in data.chunks(DESCRIPTOR_LEN).enumerate() {
        let bad = |message: &str| Error::ExtraBytes {
            path: path.to_path_buf(),
            offset: data_offset + (index * DESCRIPTOR_LEN) as u64,
            index,
            message: message.into(),
        };
        if d.len() != DESCRIPTOR_LEN {
            return Err(bad("truncated descriptor"));
        }
        let data_type = d[2];
        let options = d[3];
        let size = match data_type {
            0 => usize::from(options),
            1 | 2 => 1,
            3 | 4 => 2,
            5 | 6 | 9 => 4,
            7 | 8 | 10 => 8,
            _ => return Err(bad("array data types (11–30) are not supported")),
        };
        let name_bytes = &d[4..36];
        let end = name_bytes.iter().position(|&c| c == 0).unwrap_or(32);
        let name = String::from_utf8_lossy(&name_bytes[..end]).into_owned();
        let f64_at = |at: usize| {
            d.get(at..at + 8)
                .and_then(|b| b.try_into().ok())
                .map(f64::from_le_bytes)
                .unwrap_or(0.0)
        };
        let scale = if options & 0x08 != 0 {
            f64_at(112)
        } else {
            1.0
        };
        let value_offset = if options & 0x10 != 0 {
            f64_at(136)
        } else {
            0.0
        };
        if data_type != 0 {
            fields.push(ExtraBytesField {
                name,
                data_type,
                offset,
                size,
                scale,
                value_offset,
            });
        }
        offset += size;
    }
    Ok(fields)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_descriptors_written_parse_back_to_their_dimensions() {
        let dims = [RING, AZIMUTH, RANGE, ECHO, ECHO_WIDTH, LAYER];
        let vlr = extra_bytes_vlr(&dims);
        assert_eq!(vlr.data.len(), DESCRIPTOR_LEN * dims.len());
        let fields = parse_extra_bytes(Path::new("x.las"), 0, &vlr.data).unwrap();
        let mut offset = 0;
        for (f, d) in fields.iter().zip(&dims) {
            assert_eq!(f.name, d.name);
            assert_eq!(f.data_type, d.kind.code());
            assert_eq!(f.size, d.kind.size());
            assert_eq!(f.offset, offset);
            assert_eq!((f.scale, f.value_offset), (1.0, 0.0));
            offset += f.size;
        }
        assert_eq!(offset, 2 + 4 + 4 + 1 + 2 + 1);
    }

    #[test]
    fn a_truncated_descriptor_names_its_byte_offset() {
        let vlr = extra_bytes_vlr(&[RING, RANGE]);
        let e = parse_extra_bytes(Path::new("x.las"), 1000, &vlr.data[..300]).unwrap_err();
        assert!(
            matches!(
                e,
                Error::ExtraBytes {
                    index: 1,
                    offset: 1192,
                    ..
                }
            ),
            "{e:?}"
        );
        assert_eq!(
            e.to_string(),
            "x.las: byte 1192: extra bytes descriptor 1: truncated descriptor"
        );
    }
}
