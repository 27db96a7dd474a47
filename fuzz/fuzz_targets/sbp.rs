#![no_main]
//! SBP framer, payload decoder, normaliser and summary on arbitrary bytes: no panic,
//! and the framing counts always account for every input byte.
use sensors::sbp::{self, SbpFrame, SbpFramer, SbpNavMessage, SbpRecords};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut framer = SbpFramer::new(data);
    let mut records = SbpRecords::new();
    let mut frame_bytes = 0u64;
    for frame in framer.by_ref() {
        frame_bytes += frame.as_bytes().len() as u64;
        if let Ok(Some(msg)) = SbpNavMessage::decode(&frame) {
            records.push(&msg, None, &mut |_| {});
            let _ = msg.encode_frame(frame.sender());
        }
        assert!(SbpFrame::parse(frame.as_bytes(), frame.offset()).is_ok());
    }
    records.finish(&mut |_| {});
    let s = framer.stats();
    assert_eq!(
        frame_bytes + s.skipped_bytes + s.truncated_tail_bytes,
        data.len() as u64
    );
    let _ = SbpFrame::parse(data, 0);
    let _ = sbp::summarize(data);
});
