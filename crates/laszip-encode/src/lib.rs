//! A fast encoder of LASzip layered chunks for LAS 1.4 point format 6
//! records with extra bytes: the POINT14 v3 item and, when the records
//! carry extra bytes, the BYTE14 v3 item — the chunk format the `laz` crate
//! (laz-rs), LASzip and laspy decode.
//!
//! One [`ChunkEncoder`] codes chunk after chunk, reusing its models and
//! layer buffers: no allocation per point, no dynamic dispatch, fields that
//! never change in a chunk skipped before coding. The chunk layout is
//! LASzip's: the first record raw, the point count (u32), the byte size of
//! every layer (u32 each: nine for POINT14, one per extra byte), then the
//! non-empty layers in that order. The chunk table and the LASzip VLR are
//! the caller's (the `laz` crate writes both).
//!
//! The streams are those the `laz` crate's own compressor produces, byte
//! for byte, with one deliberate difference: a GPS time counts as changed
//! when its bits change, so that `+0.0` after `-0.0` (equal as numbers) is
//! kept exactly.

#![deny(unsafe_code, missing_docs)]

mod arith;
mod byte14;
mod error;
mod integer;
mod point14;

pub use error::{Error, Result};

use byte14::Byte14Encoder;
use point14::{POINT14_LEN, Point14, Point14Changes, Point14Encoder, PointTraits};

/// Bytes of a point format 6 record before its extra bytes.
pub const POINT14_RECORD_LEN: usize = POINT14_LEN;

/// What [`ChunkEncoder::encode_chunk`] appended.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChunkSizes {
    /// Points in the chunk (its chunk table entry's point count).
    pub points: u64,
    /// Bytes appended (its chunk table entry's byte count).
    pub bytes: u64,
}

/// Encodes LASzip layered chunks of point format 6 records, each
/// [`POINT14_RECORD_LEN`] bytes followed by `extra_bytes` extra bytes, as
/// packed in a LAS file. One encoder holds about 3 MB of models and layer
/// buffers, reused from chunk to chunk; keep one per thread.
///
/// ```
/// use laszip_encode::ChunkEncoder;
/// use laz::record::{LayeredPointRecordDecompressor, RecordDecompressor};
///
/// // Three records with 2 extra bytes: x, y, z, intensity, returns, …
/// let mut records = Vec::new();
/// for i in 0..3u8 {
///     let mut r = [0u8; 32];
///     r[0] = i; // x
///     r[14] = 0x11; // return 1 of 1
///     r[22..30].copy_from_slice(&(1.0e9 + f64::from(i)).to_le_bytes());
///     r[30] = 7 * i; // the extra bytes
///     records.extend_from_slice(&r);
/// }
/// let mut encoder = ChunkEncoder::new(2);
/// let mut chunk = Vec::new();
/// let sizes = encoder.encode_chunk(&records, &mut chunk).unwrap();
/// assert_eq!((sizes.points, sizes.bytes), (3, chunk.len() as u64));
///
/// // The laz crate decodes it.
/// let items = laz::LazItemRecordBuilder::default_for_point_format_id(6, 2).unwrap();
/// let mut decoder = LayeredPointRecordDecompressor::new(std::io::Cursor::new(chunk));
/// decoder.set_fields_from(&items).unwrap();
/// let mut decoded = vec![0u8; records.len()];
/// decoder.decompress_many(&mut decoded).unwrap();
/// assert_eq!(decoded, records);
/// ```
pub struct ChunkEncoder {
    extra_bytes: usize,
    point: Point14Encoder,
    bytes: Byte14Encoder,
    /// Per record byte: the OR of its XOR with the first record's byte
    /// over the chunk (non-zero where the byte changes).
    differences: Vec<u8>,
    /// The context POINT14 hands the extra bytes, by point after the first.
    item_contexts: Vec<u8>,
    /// Scratch: what the XY pass of a one-channel chunk finds per point.
    traits: Vec<PointTraits>,
    /// Scratch of [`ChunkEncoder::find_changes`]: the first record repeated,
    /// as 64-bit words, and the OR of each word's XOR with it.
    pattern: Vec<u64>,
    accumulated: Vec<u64>,
}

impl std::fmt::Debug for ChunkEncoder {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        // The model tables (megabytes) are left out.
        f.debug_struct("ChunkEncoder")
            .field("extra_bytes", &self.extra_bytes)
            .finish_non_exhaustive()
    }
}

impl ChunkEncoder {
    /// An encoder of records with `extra_bytes` extra bytes.
    pub fn new(extra_bytes: usize) -> ChunkEncoder {
        ChunkEncoder {
            extra_bytes,
            point: Point14Encoder::new(),
            bytes: Byte14Encoder::new(extra_bytes),
            differences: vec![0; POINT14_RECORD_LEN + extra_bytes],
            item_contexts: Vec::new(),
            traits: Vec::new(),
            pattern: Vec::new(),
            accumulated: Vec::new(),
        }
    }

    /// Extra bytes per record.
    pub fn extra_bytes(&self) -> usize {
        self.extra_bytes
    }

    /// Bytes per record (30 + extra bytes).
    pub fn record_len(&self) -> usize {
        POINT14_RECORD_LEN + self.extra_bytes
    }

    /// Appends `records` (at least one whole record) to `out` as one
    /// LASzip layered chunk.
    pub fn encode_chunk(&mut self, records: &[u8], out: &mut Vec<u8>) -> Result<ChunkSizes> {
        let record_len = self.record_len();
        if records.is_empty() {
            return Err(Error::EmptyChunk);
        }
        if !records.len().is_multiple_of(record_len) {
            return Err(Error::PartialRecord {
                len: records.len(),
                record_len,
            });
        }
        let count = records.len() / record_len;
        let count_field = u32::try_from(count).map_err(|_| Error::TooLarge {
            what: "point count",
            value: count,
        })?;
        let (first, rest) = records.split_at(record_len);
        let (first_point, first_extra) = split_record(first)?;
        let first_point = Point14::unpack(first_point);

        let changes = self.find_changes(first, rest);
        self.point.start(&first_point, changes);
        let extra_differences = &self.differences[POINT14_RECORD_LEN..];
        self.bytes
            .start(first_extra, first_point.scanner_channel(), |i| {
                extra_differences.get(i).is_some_and(|&d| d != 0)
            });
        let extra = self.extra_bytes > 0;
        self.item_contexts.clear();
        // The scanner channel is bits 4 and 5 of byte 15.
        let one_channel = self.differences.get(15).is_some_and(|&d| d & 0x30 == 0);
        if one_channel {
            self.point
                .encode_one_channel(rest, record_len, &mut self.traits);
            if extra {
                // Every point after the first hands on context 0.
                self.item_contexts.resize(count - 1, 0);
            }
        } else {
            for record in rest.chunks_exact(record_len) {
                let (point, _) = split_record(record)?;
                self.point.encode(&Point14::unpack(point));
                if extra {
                    // ≤ 3: a scanner channel.
                    self.item_contexts.push(self.point.item_context() as u8);
                }
            }
        }
        if extra {
            self.bytes
                .encode_lanes(rest, record_len, &self.item_contexts);
        }

        let start = out.len();
        let point_changes = self.point.changes;
        let l = &mut self.point.layers;
        let point_layers = [
            (&mut l.channel_returns_xy, true),
            (&mut l.z, true),
            (&mut l.classification, point_changes.classification),
            (&mut l.flags, point_changes.flags),
            (&mut l.intensity, point_changes.intensity),
            (&mut l.scan_angle, point_changes.scan_angle),
            (&mut l.user_data, point_changes.user_data),
            (&mut l.point_source, point_changes.point_source),
            (&mut l.gps_time, point_changes.gps_time),
        ];
        let mut sizes = [0u32; 9];
        for (size, (layer, used)) in sizes.iter_mut().zip(point_layers) {
            if used {
                layer.done();
                *size = layer_size(layer.bytes().len())?;
            }
        }
        out.extend_from_slice(first);
        out.extend_from_slice(&count_field.to_le_bytes());
        for size in sizes {
            out.extend_from_slice(&size.to_le_bytes());
        }
        for lane in &mut self.bytes.lanes {
            let size = if lane.changed {
                lane.layer.done();
                layer_size(lane.layer.bytes().len())?
            } else {
                0
            };
            out.extend_from_slice(&size.to_le_bytes());
        }
        let l = &self.point.layers;
        for (layer, size) in [
            &l.channel_returns_xy,
            &l.z,
            &l.classification,
            &l.flags,
            &l.intensity,
            &l.scan_angle,
            &l.user_data,
            &l.point_source,
            &l.gps_time,
        ]
        .into_iter()
        .zip(sizes)
        {
            if size > 0 {
                out.extend_from_slice(layer.bytes());
            }
        }
        for lane in &self.bytes.lanes {
            if lane.changed {
                out.extend_from_slice(lane.layer.bytes());
            }
        }
        Ok(ChunkSizes {
            points: count as u64,
            bytes: (out.len() - start) as u64,
        })
    }

    /// Which optional fields and extra bytes differ from the first record
    /// somewhere in the chunk (exactly those LASzip would find changed
    /// while coding: a field equal to the first record's value in every
    /// record never differs from any channel's last value). Leaves the
    /// per-byte differences in `self.differences`.
    fn find_changes(&mut self, first: &[u8], rest: &[u8]) -> Point14Changes {
        let record_len = first.len();
        let differences = &mut self.differences;
        differences.fill(0);
        // Eight bytes at a time: the records repeat every `period` 64-bit
        // words (lcm(8, record_len) bytes), so word `w` of each block of
        // `period` words lines up with word `w` of the first record
        // repeated; one OR of XORs per word, folded back to byte positions
        // at the end.
        let period = record_len / gcd(record_len, 8);
        let pattern = &mut self.pattern;
        pattern.clear();
        pattern.extend(
            (0..period).map(|w| {
                u64::from_le_bytes(std::array::from_fn(|b| first[(8 * w + b) % record_len]))
            }),
        );
        let accumulated = &mut self.accumulated;
        accumulated.clear();
        accumulated.resize(period, 0);
        let blocks = rest.chunks_exact(8 * period);
        let tail = blocks.remainder();
        for block in blocks {
            for ((acc, word), first_word) in accumulated
                .iter_mut()
                .zip(block.chunks_exact(8))
                .zip(pattern.iter())
            {
                let word = u64::from_le_bytes(word.try_into().unwrap_or_default());
                *acc |= word ^ first_word;
            }
        }
        for (w, acc) in accumulated.iter().enumerate() {
            for (b, byte) in acc.to_le_bytes().into_iter().enumerate() {
                if let Some(d) = differences.get_mut((8 * w + b) % record_len) {
                    *d |= byte;
                }
            }
        }
        // The blocks hold whole records: the tail starts at a record.
        for record in tail.chunks_exact(record_len) {
            for ((d, a), b) in differences.iter_mut().zip(record).zip(first) {
                *d |= a ^ b;
            }
        }
        let at = |i: usize| differences.get(i).copied().unwrap_or(0);
        Point14Changes {
            intensity: at(12) | at(13) != 0,
            // The scanner channel (bits 4 and 5) is not part of the flags layer.
            flags: at(15) & 0xCF != 0,
            classification: at(16) != 0,
            user_data: at(17) != 0,
            ..Point14Changes::default()
        }
    }
}

/// The greatest common divisor of `a` and `b`.
fn gcd(mut a: usize, mut b: usize) -> usize {
    while b != 0 {
        (a, b) = (b, a % b);
    }
    a
}

/// The point format 6 part and the extra bytes of one whole record.
#[inline]
fn split_record(record: &[u8]) -> Result<(&[u8; POINT14_LEN], &[u8])> {
    record
        .split_first_chunk::<POINT14_LEN>()
        .ok_or(Error::PartialRecord {
            len: record.len(),
            record_len: POINT14_LEN,
        })
}

fn layer_size(len: usize) -> Result<u32> {
    u32::try_from(len).map_err(|_| Error::TooLarge {
        what: "layer bytes",
        value: len,
    })
}
