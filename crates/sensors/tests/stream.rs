//! The incremental stream framer against the whole-stream framers, on real
//! device logs: cutting a stream into pieces anywhere gives the same frames,
//! byte for byte, and the same counts.

use sensors::FramingStats;
use sensors::stream::{DeviceProtocol, StreamFramer};

fn fixture(name: &str) -> Vec<u8> {
    let path = format!(
        "{}/../../tests/fixtures/sensors/{name}",
        env!("CARGO_MANIFEST_DIR")
    );
    std::fs::read(&path).unwrap_or_else(|e| panic!("{path}: {e}"))
}

/// Frames and counts of the whole-stream framer.
fn whole(protocol: DeviceProtocol, data: &[u8]) -> (Vec<Vec<u8>>, FramingStats) {
    match protocol {
        DeviceProtocol::Mip => {
            let mut f = sensors::mip::MipFramer::new(data);
            let frames = f.by_ref().map(|p| p.as_bytes().to_vec()).collect();
            (frames, f.stats())
        }
        DeviceProtocol::Sbp => {
            let mut f = sensors::sbp::SbpFramer::new(data);
            let frames = f.by_ref().map(|p| p.as_bytes().to_vec()).collect();
            (frames, f.stats())
        }
        DeviceProtocol::Nmea => {
            let mut f = sensors::nmea::Framer::new(data);
            let frames = f.by_ref().map(|s| s.raw.to_vec()).collect();
            (frames, f.stats())
        }
        DeviceProtocol::Novatel => {
            let mut f = sensors::novatel::Framer::new(data);
            let frames = f.by_ref().map(|m| m.raw.to_vec()).collect();
            (frames, f.stats())
        }
    }
}

/// Frames and counts of the stream framer fed in pieces of the given lengths.
fn pieces(
    protocol: DeviceProtocol,
    data: &[u8],
    mut lengths: impl FnMut() -> usize,
) -> (Vec<Vec<u8>>, FramingStats) {
    let mut framer = StreamFramer::new(protocol);
    let mut frames = Vec::new();
    let mut pos = 0;
    while pos < data.len() {
        let end = (pos + lengths().max(1)).min(data.len());
        framer.push(&data[pos..end], |f| frames.push(f.to_vec()));
        pos = end;
    }
    framer.finish(|f| frames.push(f.to_vec()));
    (frames, framer.stats())
}

/// A little linear congruential generator for piece lengths.
fn lcg(seed: u64, max: usize) -> impl FnMut() -> usize {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6_364_136_223_846_793_005)
            .wrapping_add(1);
        ((state >> 33) as usize) % max + 1
    }
}

/// Noise between frames: stray sync bytes, a cut frame, garbage.
fn with_noise(data: &[u8], noise: &[u8]) -> Vec<u8> {
    let mut out = Vec::new();
    out.extend_from_slice(noise);
    let third = data.len() / 3;
    out.extend_from_slice(&data[..third]);
    out.extend_from_slice(noise);
    out.extend_from_slice(&data[third..]);
    out.extend_from_slice(noise);
    out
}

fn check(protocol: DeviceProtocol, data: &[u8]) {
    let (expected, expected_stats) = whole(protocol, data);
    assert!(
        expected.len() > 5,
        "{protocol:?}: too few frames in the test log"
    );
    for max in [1, 2, 3, 7, 64, 300, 4096] {
        for seed in 0..3 {
            let (frames, stats) = pieces(protocol, data, lcg(seed, max));
            assert_eq!(
                frames.len(),
                expected.len(),
                "{protocol:?} pieces ≤ {max}, seed {seed}"
            );
            if let Some(i) = (0..frames.len()).find(|&i| frames[i] != expected[i]) {
                panic!(
                    "{protocol:?} pieces ≤ {max}: frame {i} differs: {:02x?} vs {:02x?}",
                    &frames[i][..frames[i].len().min(12)],
                    &expected[i][..expected[i].len().min(12)]
                );
            }
            assert_eq!(
                stats, expected_stats,
                "{protocol:?} pieces ≤ {max}, seed {seed}"
            );
        }
    }
}

#[test]
fn mip_split_anywhere_equals_whole_stream() {
    let data = fixture("mip_modern_device.bin");
    check(DeviceProtocol::Mip, &data);
    check(
        DeviceProtocol::Mip,
        &with_noise(&data, &[0x75, 0x65, 0x80, 0x10, 0x75, 0x00, 0x13]),
    );
}

#[test]
fn sbp_split_anywhere_equals_whole_stream() {
    let data = fixture("sbp_short.sbp");
    check(DeviceProtocol::Sbp, &data);
    check(
        DeviceProtocol::Sbp,
        &with_noise(&data, &[0x55, 0x0A, 0x02, 0x00, 0x55, 0x12]),
    );
}

#[test]
fn nmea_split_anywhere_equals_whole_stream() {
    let data = fixture("nmea_gga_rmc_gsv.log");
    check(DeviceProtocol::Nmea, &data);
    check(
        DeviceProtocol::Nmea,
        &with_noise(&data, b"$GPGGA,12*7\r\nxx$"),
    );
}

#[test]
fn novatel_split_anywhere_equals_whole_stream() {
    let data = fixture("novatel_bestpos_bestvel_psrdop2.bin");
    check(DeviceProtocol::Novatel, &data);
    check(
        DeviceProtocol::Novatel,
        &with_noise(&data, &[0xAA, 0x44, 0x12, 0x1C, 0x2A, b'#', b'B']),
    );
}

#[test]
fn a_sentence_waits_for_its_line_end_then_idle_flush_hands_it_out() {
    let mut sentence = Vec::new();
    sensors::nmea::finish_sentence("GPGGA,120000.00,,,,,0,00,,,M,,M,,", &mut sentence);
    let body = &sentence[..sentence.len() - 2];
    let mut framer = StreamFramer::new(DeviceProtocol::Nmea);
    let mut frames: Vec<Vec<u8>> = Vec::new();
    framer.push(body, |f| frames.push(f.to_vec()));
    assert!(frames.is_empty(), "held back for its \\r\\n");
    framer.push(b"\r", |f| frames.push(f.to_vec()));
    assert!(frames.is_empty());
    framer.push(b"\n", |f| frames.push(f.to_vec()));
    assert_eq!(frames, vec![sentence.clone()]);
    // Without a line end, an idle stream hands the sentence out as it is.
    frames.clear();
    framer.push(body, |f| frames.push(f.to_vec()));
    framer.flush_idle(|f| frames.push(f.to_vec()));
    assert_eq!(frames, vec![body.to_vec()]);
    assert_eq!(framer.pending_bytes(), 0);
    assert_eq!(framer.stats().frames, 2);
}
