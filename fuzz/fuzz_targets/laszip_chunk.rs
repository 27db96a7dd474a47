#![no_main]
//! Arbitrary bytes as point format 6 records (the first byte chooses the
//! extra bytes, 0–15, and whether every record is put in one scanner
//! channel, so that both of the encoder's paths are reached): the chunk the
//! encoder writes must decode, by the `laz` crate, to the records byte for
//! byte; malformed input is an error, never a panic.
use laszip_encode::{ChunkEncoder, POINT14_RECORD_LEN};
use laz::record::{LayeredPointRecordDecompressor, RecordDecompressor};
use std::cell::RefCell;

thread_local! {
    /// One reused encoder per extra-byte count (reuse is part of the
    /// contract: a reused encoder writes what a fresh one writes).
    static ENCODERS: RefCell<Vec<ChunkEncoder>> = RefCell::new((0..16).map(ChunkEncoder::new).collect());
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let Some((&control, rest)) = data.split_first() else {
        return;
    };
    let extra = usize::from(control & 0x0F);
    let record_len = POINT14_RECORD_LEN + extra;
    let mut records = rest[..rest.len() / record_len * record_len].to_vec();
    if control & 0x10 != 0 {
        let channel = (control >> 5) & 3;
        for record in records.chunks_exact_mut(record_len) {
            record[15] = (record[15] & !0x30) | (channel << 4);
        }
    }
    let mut chunk = Vec::new();
    let encoded = ENCODERS.with(|e| e.borrow_mut()[extra].encode_chunk(&records, &mut chunk));
    if records.is_empty() {
        assert!(encoded.is_err());
        return;
    }
    let sizes = encoded.expect("whole records encode");
    assert_eq!(sizes.bytes, chunk.len() as u64);
    assert_eq!(sizes.points, (records.len() / record_len) as u64);
    let items = laz::LazItemRecordBuilder::default_for_point_format_id(6, extra as u16)
        .expect("point format 6 items");
    let mut decoder = LayeredPointRecordDecompressor::new(std::io::Cursor::new(&chunk));
    decoder.set_fields_from(&items).expect("the items");
    let mut decoded = vec![0u8; records.len()];
    decoder.decompress_many(&mut decoded).expect("laz decodes the chunk");
    assert!(decoded == records, "the chunk decodes to other records");
});
