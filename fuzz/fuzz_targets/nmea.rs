#![no_main]
//! Arbitrary bytes into the NMEA framer, decoder, normaliser and summary.
libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let mut framer = sensors::nmea::Framer::new(data);
    let mut framed = 0u64;
    for s in framer.by_ref() {
        framed += s.raw.len() as u64;
        if let Ok(Some(n)) = sensors::nmea::decode(&s) {
            let mut out = Vec::new();
            match n {
                sensors::nmea::Nmea::Gga(g) => sensors::nmea::encode_gga("GP", &g, &mut out),
                sensors::nmea::Nmea::Rmc(r) => sensors::nmea::encode_rmc("GP", &r, &mut out),
                sensors::nmea::Nmea::Zda(z) => sensors::nmea::encode_zda("GP", &z, &mut out),
                sensors::nmea::Nmea::Vtg(v) => sensors::nmea::encode_vtg("GP", &v, &mut out),
                sensors::nmea::Nmea::Gst(_) => {}
            }
        }
    }
    let st = framer.stats();
    assert_eq!(
        framed + st.skipped_bytes + st.truncated_tail_bytes,
        data.len() as u64
    );
    let _ = sensors::nmea::read_navigation(data);
    let _ = sensors::nmea::summarize(data);
    let _ = sensors::nmea::looks_like(data);
});
