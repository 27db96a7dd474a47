#![no_main]
//! MIP framer, field decoder, normaliser and summary on arbitrary bytes: no panic,
//! and the framing counts always account for every input byte.
use sensors::mip::{self, MipData, MipFramer, MipPacket, MipRecords};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut framer = MipFramer::new(data);
    let mut records = MipRecords::new();
    let mut frame_bytes = 0u64;
    for packet in framer.by_ref() {
        frame_bytes += packet.as_bytes().len() as u64;
        for field in packet.fields() {
            let _ = MipData::decode(packet.descriptor_set(), &field);
        }
        let _ = records.decode_packet(&packet, None);
        assert!(MipPacket::parse(packet.as_bytes(), packet.offset()).is_ok());
    }
    let s = framer.stats();
    assert_eq!(
        frame_bytes + s.skipped_bytes + s.truncated_tail_bytes,
        data.len() as u64
    );
    let _ = MipPacket::parse(data, 0);
    let _ = mip::summarize(data);
});
