#![no_main]
//! Arbitrary bytes as LZ4 frames (the first two bytes choose the declared
//! size and whether checksums are verified): an error or at most the
//! declared bytes, never a panic; verified frames that decode must be what
//! liblz4 decodes too.
use std::io::Read;

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if data.len() < 2 {
        return;
    }
    let limit = usize::from(u16::from_le_bytes([data[0], data[1]]) & 0x7FFF) * 16;
    let verify = data[1] & 0x80 != 0;
    let input = &data[2..];
    let mut out = Vec::new();
    if sensors::lz4_frame::decompress_frames(input, 0, limit, verify, &mut out).is_ok() {
        assert!(out.len() <= limit);
        if verify && input.len() >= 4 && input[..4] == 0x184D_2204u32.to_le_bytes() {
            let mut theirs = Vec::new();
            if let Ok(d) = lz4::Decoder::new(input) {
                if d.take(limit as u64 + 1).read_to_end(&mut theirs).is_ok() {
                    assert!(theirs.len() >= out.len() && theirs[..out.len()] == out[..]);
                }
            }
        }
    }
});
