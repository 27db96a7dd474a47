#![no_main]
//! Arbitrary bytes into the SBET view, normaliser and summary.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let view = sensors::sbet::SbetView::new(data);
    let records: Vec<_> = view.records().collect();
    assert_eq!(records.len(), view.len());
    let mut out = Vec::new();
    sensors::sbet::write(&records, &mut out);
    assert_eq!(&out[..], &data[..records.len() * sensors::sbet::RECORD_LEN]);
    let _ = sensors::sbet::read_navigation(data, 2000);
    let _ = sensors::sbet::summarize(data);
    let _ = sensors::sbet::looks_like(data);
});
