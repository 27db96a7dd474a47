//! LZ4 frames (LZ4 Frame Format 1.6), decompressed block by block straight
//! into one buffer: what MCAP chunks compressed with `lz4` hold.
//!
//! The frame's XXH32 checksums (of each block, of the whole content) are
//! verified only when asked: an MCAP chunk with a CRC-32 of its
//! uncompressed records is checked by that CRC, which covers the same bytes,
//! and hashing them twice cost more than decompressing them. The header
//! checksum is always verified.

use twox_hash::XxHash32;

use crate::error::{Error, Result};

/// Magic number of an LZ4 frame.
const FRAME_MAGIC: u32 = 0x184D_2204;
/// Magic numbers of skippable frames: 0x184D2A50 to 0x184D2A5F.
const SKIPPABLE_MAGIC: u32 = 0x184D_2A50;
/// How far back a linked block may reach into the frame's earlier output.
const WINDOW: usize = 64 * 1024;

const WHAT: &str = "LZ4 frame";

fn u32_at(input: &[u8], at: usize, base_offset: u64) -> Result<u32> {
    match input.get(at..at.saturating_add(4)) {
        Some(b) => Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]])),
        None => Err(truncated(input, at, 4, base_offset)),
    }
}

fn truncated(input: &[u8], at: usize, needed: usize, base_offset: u64) -> Error {
    Error::Truncated {
        what: WHAT,
        offset: base_offset + at as u64,
        needed,
        available: input.len().saturating_sub(at),
    }
}

fn malformed(at: usize, base_offset: u64, reason: String) -> Error {
    Error::Malformed {
        what: WHAT,
        offset: base_offset + at as u64,
        reason,
    }
}

fn check(stored: u32, computed: u32, at: usize, base_offset: u64) -> Result<()> {
    if stored == computed {
        Ok(())
    } else {
        Err(Error::Checksum {
            what: WHAT,
            offset: base_offset + at as u64,
            stored,
            computed,
        })
    }
}

/// Decompresses the LZ4 frames of `input` (one or more, skippable frames
/// skipped) into `out`, replacing its contents; at most `limit` bytes may
/// come out. `base_offset` is where `input` starts in its file, for
/// errors. With `verify_checksums`, the frames' block and content XXH32
/// checksums are checked too.
///
/// ```
/// use std::io::Write;
/// let mut encoder = lz4::EncoderBuilder::new().build(Vec::new()).unwrap();
/// encoder.write_all(&[7u8; 100_000]).unwrap();
/// let (frame, _) = encoder.finish();
/// let mut out = Vec::new();
/// sensors::lz4_frame::decompress_frames(&frame, 0, 100_000, true, &mut out).unwrap();
/// assert_eq!(out, vec![7u8; 100_000]);
/// ```
pub fn decompress_frames(
    input: &[u8],
    base_offset: u64,
    limit: usize,
    verify_checksums: bool,
    out: &mut Vec<u8>,
) -> Result<()> {
    // LZ4 makes at most 255 bytes of one input byte: a larger limit (a
    // corrupt or hostile declared size) is never reached, and is not
    // allocated. The buffer's old bytes are overwritten, not cleared first:
    // a reused buffer of the same size costs no memset.
    let reachable = input.len().saturating_mul(256).saturating_add(1 << 16);
    out.resize(limit.min(reachable), 0);
    let mut len = 0usize;
    let mut pos = 0usize;
    let mut frames = 0usize;
    while pos < input.len() {
        let magic = u32_at(input, pos, base_offset)?;
        if magic & 0xFFFF_FFF0 == SKIPPABLE_MAGIC {
            let size = u32_at(input, pos + 4, base_offset)? as usize;
            let end = (pos + 8).saturating_add(size);
            if end > input.len() {
                return Err(truncated(input, pos + 8, size, base_offset));
            }
            pos = end;
            continue;
        }
        if magic != FRAME_MAGIC {
            return Err(Error::BadMagic {
                what: WHAT,
                offset: base_offset + pos as u64,
                found: u64::from(magic),
            });
        }
        pos = decompress_frame(input, pos, base_offset, verify_checksums, out, &mut len)?;
        frames += 1;
    }
    if frames == 0 {
        return Err(malformed(0, base_offset, "no LZ4 frame".into()));
    }
    out.truncate(len);
    Ok(())
}

/// One frame starting (magic) at `input[start..]`, appended at `out[*len..]`
/// (`out.len()` is the limit); returns where the frame ends.
fn decompress_frame(
    input: &[u8],
    start: usize,
    base_offset: u64,
    verify_checksums: bool,
    out: &mut [u8],
    len: &mut usize,
) -> Result<usize> {
    let descriptor = start + 4;
    let (flg, bd) = match input.get(descriptor..descriptor + 2) {
        Some(b) => (b[0], b[1]),
        None => return Err(truncated(input, descriptor, 2, base_offset)),
    };
    if flg >> 6 != 1 {
        return Err(Error::Unsupported {
            what: WHAT,
            offset: base_offset + descriptor as u64,
            reason: format!("frame version {}", flg >> 6),
        });
    }
    if flg & 0x02 != 0 || bd & 0x8F != 0 {
        return Err(malformed(
            descriptor,
            base_offset,
            format!("reserved descriptor bits set (FLG {flg:#04x}, BD {bd:#04x})"),
        ));
    }
    if flg & 0x01 != 0 {
        return Err(Error::Unsupported {
            what: WHAT,
            offset: base_offset + descriptor as u64,
            reason: "a frame compressed with a dictionary".into(),
        });
    }
    let independent = flg & 0x20 != 0;
    let block_checksums = flg & 0x10 != 0;
    let content_checksum = flg & 0x04 != 0;
    let block_max = match (bd >> 4) & 0x07 {
        4 => 64 << 10,
        5 => 256 << 10,
        6 => 1 << 20,
        7 => 4 << 20,
        other => {
            return Err(malformed(
                descriptor + 1,
                base_offset,
                format!("block maximum size code {other}"),
            ));
        }
    };
    let mut p = descriptor + 2;
    let content_size = if flg & 0x08 != 0 {
        let b = input
            .get(p..p + 8)
            .ok_or_else(|| truncated(input, p, 8, base_offset))?;
        p += 8;
        let mut v = [0u8; 8];
        v.copy_from_slice(b);
        Some(u64::from_le_bytes(v))
    } else {
        None
    };
    let stored = *input
        .get(p)
        .ok_or_else(|| truncated(input, p, 1, base_offset))?;
    let computed = (XxHash32::oneshot(0, &input[descriptor..p]) >> 8) as u8;
    check(u32::from(stored), u32::from(computed), p, base_offset)?;
    p += 1;

    let frame_start = *len;
    loop {
        let word = u32_at(input, p, base_offset)?;
        let header_at = p;
        p += 4;
        if word == 0 {
            break; // EndMark
        }
        let stored_raw = word & 0x8000_0000 != 0;
        let size = (word & 0x7FFF_FFFF) as usize;
        if size > block_max {
            return Err(malformed(
                header_at,
                base_offset,
                format!("block of {size} bytes, more than the frame's {block_max}"),
            ));
        }
        let data = input
            .get(p..p + size)
            .ok_or_else(|| truncated(input, p, size, base_offset))?;
        p += size;
        if block_checksums {
            let stored = u32_at(input, p, base_offset)?;
            if verify_checksums {
                check(stored, XxHash32::oneshot(0, data), p, base_offset)?;
            }
            p += 4;
        }
        let at = *len;
        let limit = out.len();
        let too_long = || {
            malformed(
                header_at,
                base_offset,
                format!("decompresses past the {limit} bytes declared"),
            )
        };
        let written = if stored_raw {
            let dst = out.get_mut(at..at + size).ok_or_else(too_long)?;
            dst.copy_from_slice(data);
            size
        } else {
            let room = block_max.min(out.len() - at);
            let (done, rest) = out.split_at_mut(at);
            let rest = &mut rest[..room];
            let decoded = if independent || at == frame_start {
                lz4_flex::block::decompress_into(data, rest)
            } else {
                let dict = &done[frame_start.max(at.saturating_sub(WINDOW))..];
                lz4_flex::block::decompress_into_with_dict(data, rest, dict)
            };
            match decoded {
                Ok(n) => n,
                // The output slice is the smaller of the block maximum and
                // what the declared size leaves: running out of it is one
                // or the other.
                Err(lz4_flex::block::DecompressError::OutputTooSmall { .. })
                    if room < block_max =>
                {
                    return Err(too_long());
                }
                Err(e) => {
                    return Err(malformed(
                        header_at,
                        base_offset,
                        format!("block does not decompress: {e}"),
                    ));
                }
            }
        };
        *len = at + written;
    }
    if content_checksum {
        let stored = u32_at(input, p, base_offset)?;
        if verify_checksums {
            let computed = XxHash32::oneshot(0, &out[frame_start..*len]);
            check(stored, computed, p, base_offset)?;
        }
        p += 4;
    }
    if let Some(declared) = content_size
        && declared != (*len - frame_start) as u64
    {
        return Err(malformed(
            descriptor + 2,
            base_offset,
            format!(
                "frame declares {declared} bytes of content, holds {}",
                *len - frame_start
            ),
        ));
    }
    Ok(p)
}

#[cfg(test)]
mod tests {
    use std::io::Write;

    use super::*;
    use lz4::liblz4::{BlockChecksum, BlockMode, BlockSize, ContentChecksum};

    fn data(n: usize, seed: u64) -> Vec<u8> {
        // Compressible (runs and repeats, like packets) with some noise.
        let mut state = seed | 1;
        (0..n)
            .map(|i| {
                state ^= state << 13;
                state ^= state >> 7;
                state ^= state << 17;
                if (i / 97) % 3 == 0 {
                    (state >> 56) as u8
                } else {
                    (i % 251) as u8
                }
            })
            .collect()
    }

    fn frame(
        bytes: &[u8],
        size: BlockSize,
        mode: BlockMode,
        block: bool,
        content: bool,
    ) -> Vec<u8> {
        let mut e = lz4::EncoderBuilder::new()
            .block_size(size)
            .block_mode(mode)
            .block_checksum(if block {
                BlockChecksum::BlockChecksumEnabled
            } else {
                BlockChecksum::NoBlockChecksum
            })
            .checksum(if content {
                ContentChecksum::ChecksumEnabled
            } else {
                ContentChecksum::NoChecksum
            })
            .build(Vec::new())
            .unwrap();
        e.write_all(bytes).unwrap();
        let (out, result) = e.finish();
        result.unwrap();
        out
    }

    #[test]
    fn frames_of_every_kind_decompress_to_what_liblz4_compressed() {
        let mut out = Vec::new();
        for n in [0usize, 1, 100, 70_000, 600_000, 3_000_000] {
            let bytes = data(n, n as u64 + 3);
            for size in [
                BlockSize::Max64KB,
                BlockSize::Max256KB,
                BlockSize::Max1MB,
                BlockSize::Max4MB,
            ] {
                for mode in [BlockMode::Linked, BlockMode::Independent] {
                    for (block, content) in
                        [(false, false), (true, false), (false, true), (true, true)]
                    {
                        let f = frame(&bytes, size.clone(), mode.clone(), block, content);
                        for verify in [false, true] {
                            decompress_frames(&f, 0, n, verify, &mut out).unwrap();
                            assert!(out == bytes, "{n} bytes, {block} {content}");
                        }
                    }
                }
            }
        }
    }

    #[test]
    fn concatenated_and_skippable_frames_are_one_content() {
        let a = data(90_000, 1);
        let b = data(10_000, 2);
        let mut input = frame(&a, BlockSize::Max64KB, BlockMode::Linked, false, true);
        input.extend_from_slice(&0x184D_2A53u32.to_le_bytes());
        input.extend_from_slice(&5u32.to_le_bytes());
        input.extend_from_slice(b"skip!");
        input.extend(frame(
            &b,
            BlockSize::Max64KB,
            BlockMode::Linked,
            true,
            false,
        ));
        let mut out = Vec::new();
        decompress_frames(&input, 0, 100_000, true, &mut out).unwrap();
        assert_eq!(out.len(), 100_000);
        assert!(out[..90_000] == a[..] && out[90_000..] == b[..]);
    }

    #[test]
    fn a_huge_declared_size_is_not_allocated() {
        let f = frame(
            &[1u8; 1000],
            BlockSize::Max64KB,
            BlockMode::Linked,
            false,
            true,
        );
        let mut out = Vec::new();
        decompress_frames(&f, 0, 1 << 30, true, &mut out).unwrap();
        assert_eq!(out, vec![1u8; 1000]);
        assert!(
            out.capacity() < 1 << 24,
            "{} bytes allocated",
            out.capacity()
        );
    }

    #[test]
    fn a_content_longer_than_declared_is_refused() {
        let bytes = data(200_000, 9);
        let f = frame(&bytes, BlockSize::Max64KB, BlockMode::Linked, false, false);
        let mut out = Vec::new();
        let e = decompress_frames(&f, 1000, 199_999, false, &mut out).unwrap_err();
        assert!(e.to_string().contains("past the 199999 bytes"), "{e}");
    }

    #[test]
    fn corrupt_frames_are_errors_with_their_offset_and_never_panics() {
        let bytes = data(150_000, 4);
        let f = frame(&bytes, BlockSize::Max64KB, BlockMode::Linked, true, true);
        let mut out = Vec::new();
        // A flipped content byte: the block checksum (verifying) catches it.
        let mut bad = f.clone();
        bad[40] ^= 0x55;
        let e = decompress_frames(&bad, 500, 150_000, true, &mut out).unwrap_err();
        assert!(
            matches!(e, Error::Checksum { .. } | Error::Malformed { .. }),
            "{e}"
        );
        // A broken header checksum, a bad magic, every truncation.
        let mut bad = f.clone();
        bad[6] ^= 1;
        let e = decompress_frames(&bad, 500, 150_000, false, &mut out).unwrap_err();
        assert!(matches!(e, Error::Checksum { offset: 506, .. }), "{e}");
        let mut bad = f.clone();
        bad[0] = 0;
        let e = decompress_frames(&bad, 500, 150_000, false, &mut out).unwrap_err();
        assert!(matches!(e, Error::BadMagic { offset: 500, .. }), "{e}");
        for cut in (0..f.len()).step_by(97).chain([f.len() - 1, f.len() - 4]) {
            assert!(decompress_frames(&f[..cut], 0, 150_000, true, &mut out).is_err());
        }
        // Every single-byte corruption without verification: an error or
        // some bytes, never a panic.
        for at in (0..f.len()).step_by(13) {
            let mut bad = f.clone();
            bad[at] = bad[at].wrapping_add(0x3B);
            let _ = decompress_frames(&bad, 0, 150_000, false, &mut out);
        }
    }
}
