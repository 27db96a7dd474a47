#![no_main]
//! Arbitrary bytes into the NovAtel framer, decoder, normaliser and summary.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut framer = sensors::novatel::Framer::new(data);
    let mut framed = 0u64;
    for msg in framer.by_ref() {
        framed += msg.raw.len() as u64;
        if let Ok(Some(log)) = sensors::novatel::decode(&msg) {
            let mut out = Vec::new();
            sensors::novatel::encode_binary(
                &log,
                &sensors::novatel::HeaderFields::default(),
                &mut out,
            );
            sensors::novatel::encode_ascii(
                &log,
                &sensors::novatel::HeaderFields::default(),
                &mut out,
            );
        }
    }
    let st = framer.stats();
    assert_eq!(
        framed + st.skipped_bytes + st.truncated_tail_bytes,
        data.len() as u64
    );
    let _ = sensors::novatel::read_navigation(data);
    let _ = sensors::novatel::summarize(data);
    let _ = sensors::novatel::looks_like(data);
});
