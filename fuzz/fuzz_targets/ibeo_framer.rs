#![no_main]
//! Ibeo framer on arbitrary bytes: no panic; the framing counts account for
//! every input byte; the chunked stream framer cuts exactly the messages the
//! whole-input reader cuts (chunk size from the first byte).
use ibeo::{MessageReader, StreamFramer};

libfuzzer_sys::fuzz_target!(|input: &[u8]| {
    let Some((&chunk, data)) = input.split_first() else {
        return;
    };
    let chunk = usize::from(chunk).max(1);
    let mut reader = MessageReader::new(data);
    let mut whole = Vec::new();
    let mut message_bytes = 0u64;
    for m in reader.by_ref() {
        message_bytes += m.len() as u64;
        whole.push((m.offset(), m.len()));
        let _ = m.decode();
    }
    let c = reader.counts();
    assert_eq!(
        message_bytes + c.skipped_bytes + c.truncated_tail_bytes,
        data.len() as u64
    );
    let mut framer = StreamFramer::new();
    let mut got = Vec::new();
    for piece in data.chunks(chunk) {
        framer.push(piece);
        while let Some(m) = framer.next_message() {
            got.push((m.offset(), m.len()));
        }
    }
    framer.finish();
    while let Some(m) = framer.next_message() {
        got.push((m.offset(), m.len()));
    }
    assert_eq!(got, whole);
    assert_eq!(framer.counts(), c);
});
