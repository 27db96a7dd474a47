//! Inputs the `vlp16_packet` fuzz target found to panic, kept as tests.
//!
//! Each test is named after the bug. Until the bug is fixed in `velodyne` its
//! test fails; the fuzz target skips the known case (see its comment) so a
//! run can still find other bugs.

use velodyne::detect::detect_model;
use velodyne::encode::DataPacketBuilder;
use velodyne::packet::{BLOCK_FLAG, BLOCKS_PER_PACKET, DATA_PACKET_SIZE};
use velodyne::{DataPacket, Model, ReturnMode};

/// The crash input as found (237 bytes, hex), which the target cuts into one
/// packet padded with zeros and with its block flags forced: block azimuths
/// 25971, 65535, 0, … centidegrees.
const CRASH_4B0C395B: &str = "6c61736572733a0a2d207b6c617365725f69643a20312c207220766572745f6f66667365745f636f7272656374696f6e3a20302e303131327d0a2d207b6c617365725f69643a20302c20726f745f636f7272656374696f6e3a20302e302c207665ffffffffffffff0072745f636f7272656374696f6e3a202d302e357d0a6e756d5f6c61736572733a20320a6469737400000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000000616e63655fffffffffffffff006f6e3a20302e3030320a";

fn hex(s: &str) -> Vec<u8> {
    (0..s.len())
        .step_by(2)
        .map(|i| u8::from_str_radix(&s[i..i + 2], 16).unwrap())
        .collect()
}

/// The fuzz target's packet cut: zero padding, forced block flags.
fn packet_as_fuzzed(input: &[u8]) -> [u8; DATA_PACKET_SIZE] {
    let mut bytes = [0u8; DATA_PACKET_SIZE];
    let n = input.len().min(DATA_PACKET_SIZE);
    bytes[..n].copy_from_slice(&input[..n]);
    for b in 0..BLOCKS_PER_PACKET {
        bytes[b * 100..b * 100 + 2].copy_from_slice(&BLOCK_FLAG);
    }
    bytes
}

/// `detect_model` computes the azimuth step between blocks as
/// `(b + 36000 - a) % 36000` in u32, which underflows when a block's
/// azimuth `a` exceeds `b + 36000` (corrupt azimuths up to 65535 are
/// possible on the wire). It must ignore or reject such blocks, not panic.
#[test]
fn detect_model_azimuth_step_underflows_on_azimuth_above_36000() {
    let bytes = packet_as_fuzzed(&hex(CRASH_4B0C395B));
    let packet = DataPacket::from_bytes(&bytes).unwrap();
    assert_eq!(packet.blocks[1].azimuth_cdeg(), 65_535);
    let evidence = std::panic::catch_unwind(|| detect_model(&[packet]));
    assert!(evidence.is_ok(), "detect_model panicked on the fuzz input");
}

/// The same bug on encoder-made packets: a VLP-16 stream in which one block
/// carries a corrupt azimuth of 40000 cdeg followed by 0.
#[test]
fn detect_model_survives_a_corrupt_azimuth_in_a_valid_stream() {
    let packets: Vec<[u8; DATA_PACKET_SIZE]> = (0..10u32)
        .map(|i| {
            let mut b = DataPacketBuilder::new(Model::Vlp16, ReturnMode::Strongest);
            for k in 0..BLOCKS_PER_PACKET {
                let az = (i * 12 + k as u32) * 20 % 36_000;
                b.set_block_azimuth(k, az as u16);
            }
            b.set_timestamp_us(i * 1327);
            let mut bytes = b.to_bytes();
            if i == 4 {
                // The builder takes azimuths modulo 36000: write the wire bytes.
                bytes[5 * 100 + 2..5 * 100 + 4].copy_from_slice(&40_000u16.to_le_bytes());
                bytes[6 * 100 + 2..6 * 100 + 4].copy_from_slice(&0u16.to_le_bytes());
            }
            bytes
        })
        .collect();
    let views: Vec<&DataPacket> = packets
        .iter()
        .map(|p| DataPacket::from_bytes(p).unwrap())
        .collect();
    assert_eq!(views[4].blocks[5].azimuth_cdeg(), 40_000);
    let result = std::panic::catch_unwind(|| detect_model(&views));
    let evidence = result.expect("detect_model panicked on a corrupt azimuth");
    // The nine clean packets still say VLP-16 timing.
    assert_eq!(evidence.map(|e| e.model), Some(Model::Vlp16));
}
