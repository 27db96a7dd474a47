#![no_main]
//! Ibeo scan parser on arbitrary payloads: no panic; a scan that parses
//! converts to finite sensor-frame points and re-encodes to the same bytes.
use ibeo::encode::encode_scan_payload;
use ibeo::{LuxPointBatch, PointConfig, Scan, scan_points};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let _ = ibeo::Message::parse(data, 0).and_then(|m| m.decode().map(|_| ()));
    let _ = ibeo::ErrorWarning::parse(data, 0);
    let _ = ibeo::VehicleState::parse(data, 0);
    let Ok(scan) = Scan::parse(data, 0) else {
        return;
    };
    let mut batch = LuxPointBatch::default();
    let counts = scan_points(&scan, &PointConfig::default(), &mut batch);
    assert_eq!(
        counts.points + counts.zero_distance + counts.out_of_range,
        scan.len() as u64
    );
    assert!(
        batch
            .x
            .iter()
            .chain(&batch.y)
            .chain(&batch.z)
            .all(|v| v.is_finite())
    );
    assert!(batch.time_s.iter().all(|t| t.is_finite()));
    let mut out = Vec::new();
    encode_scan_payload(&mut out, &scan.fields(), &scan.points().collect::<Vec<_>>()).unwrap();
    assert_eq!(out, data);
});
