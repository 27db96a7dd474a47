#![no_main]
//! Arbitrary bytes into the CSV trajectory reader, normaliser and summary;
//! whatever parses must survive a write/read round trip.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    if let Ok(records) = sensors::csv::read(data) {
        let mut text = String::new();
        sensors::csv::write(&records, &mut text);
        let again = sensors::csv::read(text.as_bytes()).expect("written CSV reads back");
        assert_eq!(again, records);
    }
    let _ = sensors::csv::read_navigation(data);
    let _ = sensors::csv::summarize(data);
    let _ = sensors::csv::looks_like(data);
});
