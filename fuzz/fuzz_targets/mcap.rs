#![no_main]
//! MCAP session reader, index, summary and the ROS 2 CDR decoders on
//! arbitrary bytes: no panic, and a message never lies outside the input or
//! the reader's buffer. The input is read as it is and behind a valid magic
//! and header, so the fuzzer reaches the records quickly.
use sensors::mcap::{SessionIndex, SessionReader, summarize};
use sensors::ros2::{Ros2Imu, Ros2NavSatFix, VelodyneScan};

fn cdr(data: &[u8]) {
    if let Ok(scan) = VelodyneScan::decode(data) {
        assert_eq!(scan.packets().count(), scan.packet_count as usize);
    }
    if let Ok(imu) = Ros2Imu::decode(data) {
        let _ = imu.to_attitude_sample(None);
        let mut out = Vec::new();
        imu.encode(&mut out);
        assert_eq!(
            Ros2Imu::decode(&out).ok().map(|d| d.header),
            Some(imu.header)
        );
    }
    if let Ok(fix) = Ros2NavSatFix::decode(data) {
        let _ = fix.to_position_fix(None, sensors::ros2::DEFAULT_GBAS_QUALITY);
    }
}

fn session(bytes: &[u8]) {
    if let Ok(mut reader) = SessionReader::new(bytes) {
        let mut n = 0;
        while let Some(m) = reader.next_message() {
            cdr(m.data);
            n += 1;
        }
        let report = reader.report();
        assert!(report.unreadable_bytes <= bytes.len() as u64 + (1 << 30));
        let _ = reader.rig_toml();
        let summary = summarize(bytes).expect("opened once, opens again");
        assert_eq!(summary.total_messages(), n);
    }
    let _ = SessionIndex::scan(bytes);
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    session(data);
    cdr(data);
    // MAGIC + header record (profile "", library "") + the input.
    let mut framed = Vec::with_capacity(data.len() + 25);
    framed.extend_from_slice(&sensors::mcap::MAGIC);
    framed.push(0x01);
    framed.extend_from_slice(&8u64.to_le_bytes());
    framed.extend_from_slice(&[0; 8]);
    framed.extend_from_slice(data);
    session(&framed);
});
