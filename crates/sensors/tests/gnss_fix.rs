//! The fix quality of single recorded GNSS messages, against the counts the
//! real logs are known to hold (see `sbp.rs` and `nmea.rs`).

use std::collections::BTreeMap;

use sensors::FixQuality;
use sensors::gnss_fix::fix_quality;
use sensors::mcap::SessionStream;

const DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/sensors/");

fn read(name: &str) -> Vec<u8> {
    std::fs::read(format!("{DIR}{name}")).expect("shared sensor log")
}

/// Fix qualities by SBP message type (`MSG_POS_LLH` 0x020A, `MSG_BASELINE_NED` 0x020C).
fn sbp_counts(bytes: &[u8]) -> BTreeMap<u16, BTreeMap<FixQuality, u64>> {
    let mut counts: BTreeMap<u16, BTreeMap<FixQuality, u64>> = BTreeMap::new();
    for frame in sensors::sbp::SbpFramer::new(bytes) {
        if let Some(q) = fix_quality(&SessionStream::Sbp, frame.as_bytes()) {
            *counts
                .entry(frame.msg_type())
                .or_default()
                .entry(q)
                .or_default() += 1;
        }
        // The same frame on another stream reports nothing.
        assert_eq!(fix_quality(&SessionStream::Nmea, frame.as_bytes()), None);
    }
    counts
}

const POS_LLH: u16 = 0x020A;
const BASELINE_NED: u16 = 0x020C;

#[test]
fn sbp_frames_report_the_logs_fix_qualities() {
    let bytes = read("sbp_sbas_filter.sbp");
    let counts = sbp_counts(&bytes);
    // 160 SBAS absolute positions, as the log's summary counts them; its
    // 160 baselines carry no RTK solution.
    assert_eq!(counts[&POS_LLH], BTreeMap::from([(FixQuality::Sbas, 160)]));
    assert_eq!(
        counts[&POS_LLH],
        sensors::sbp::summarize(&bytes).fix_quality
    );
    assert_eq!(
        counts[&BASELINE_NED],
        BTreeMap::from([(FixQuality::None, 160)])
    );
    assert_eq!(counts.len(), 2);
}

#[test]
fn rtk_float_log_reports_rtk_float() {
    let bytes = read("sbp_rtk_float.sbp");
    let counts = sbp_counts(&bytes);
    assert_eq!(
        counts[&POS_LLH],
        sensors::sbp::summarize(&bytes).fix_quality
    );
    assert_eq!(counts[&POS_LLH].get(&FixQuality::RtkFloat), Some(&560));
    // Every float epoch's baseline is float too.
    assert_eq!(counts[&BASELINE_NED].get(&FixQuality::RtkFloat), Some(&560));
}

#[test]
fn nmea_sentences_report_gga_fix_qualities() {
    let bytes = read("nmea_gga_rmc_gsv.log");
    let mut counts: BTreeMap<FixQuality, u64> = BTreeMap::new();
    for sentence in sensors::nmea::Framer::new(&bytes) {
        if let Some(q) = fix_quality(&SessionStream::Nmea, sentence.raw) {
            *counts.entry(q).or_default() += 1;
        }
    }
    // 36 GNGGA and one empty GPGGA (quality 0).
    assert_eq!(counts.values().sum::<u64>(), 37);
    assert_eq!(counts.get(&FixQuality::None), Some(&1));
    assert_eq!(counts, sensors::nmea::summarize(&bytes).fix_quality);
}

#[test]
fn garbage_reports_nothing() {
    for stream in [SessionStream::Sbp, SessionStream::Nmea, SessionStream::Mip] {
        assert_eq!(fix_quality(&stream, b""), None);
        assert_eq!(fix_quality(&stream, b"\x55\x00\x02"), None);
        assert_eq!(fix_quality(&stream, b"$GPGGA,garbage*00\r\n"), None);
    }
}
