#![no_main]
//! Velodyne packet views, decoding with every model (alone and in context),
//! model detection, the hour tracker and calibration-file parsing on
//! arbitrary bytes: no panic, and decoding never yields a non-finite point.
//!
//! Random bytes almost never carry twelve 0xFFEE block flags, so besides the
//! raw input the target also cuts it into 1206-byte packets whose flags are
//! forced, reaching the decoder with arbitrary azimuths, ranges, timestamps,
//! return-mode and product bytes.
use velodyne::clock::{HourTracker, hour_start_unix};
use velodyne::detect::detect_model;
use velodyne::model::MODELS;
use velodyne::packet::{BLOCK_FLAG, BLOCKS_PER_PACKET, DATA_PACKET_SIZE};
use velodyne::{
    Calibration, DataPacket, Decoder, DecoderConfig, PointBatch, PositionPacket, ReturnSelection,
};

/// Up to this many packets are cut from one input (keeps runs fast).
const MAX_PACKETS: usize = 8;

fn check_batch(batch: &PointBatch) {
    for p in batch.iter() {
        assert!(
            p.x.is_finite() && p.y.is_finite() && p.z.is_finite() && p.time_s.is_finite(),
            "non-finite point {p:?}"
        );
        assert!(
            (0.0..=360.0).contains(&p.azimuth_deg),
            "azimuth out of range {p:?}"
        );
    }
}

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    // Raw views at the start of the input.
    let raw_data = DataPacket::from_bytes(data.get(..DATA_PACKET_SIZE).unwrap_or(data));
    let _ = DataPacket::from_bytes(data);
    if let Ok(p) = PositionPacket::from_bytes(data.get(..512).unwrap_or(data)) {
        let _ = p.timestamp_us();
        let _ = p.pps();
        let _ = p.nmea_sentence();
    }

    // Packets cut from the input with their block flags forced.
    let mut owned: Vec<[u8; DATA_PACKET_SIZE]> = Vec::new();
    for chunk in data.chunks(DATA_PACKET_SIZE).take(MAX_PACKETS) {
        let mut bytes = [0u8; DATA_PACKET_SIZE];
        bytes[..chunk.len()].copy_from_slice(chunk);
        for b in 0..BLOCKS_PER_PACKET {
            bytes[b * 100..b * 100 + 2].copy_from_slice(&BLOCK_FLAG);
        }
        owned.push(bytes);
    }
    let mut packets: Vec<&DataPacket> = owned
        .iter()
        .map(|b| DataPacket::from_bytes(b).expect("flags forced, size exact"))
        .collect();
    if let Ok(p) = raw_data {
        packets.insert(0, p);
    }

    let _ = detect_model(&packets);

    // The first byte picks the decoder options, so ranges and return
    // selections are explored too.
    let sel = data.first().copied().unwrap_or(0);
    let config = DecoderConfig {
        min_range_m: f64::from(sel & 0x03),
        max_range_m: if sel & 0x04 != 0 { 50.0 } else { f64::INFINITY },
        returns: match (sel >> 3) % 3 {
            0 => ReturnSelection::Both,
            1 => ReturnSelection::Strongest,
            _ => ReturnSelection::Last,
        },
        azimuth_fit_packets: usize::from(sel >> 5) * 2 + 1,
        ..DecoderConfig::default()
    };
    let mut batch = PointBatch::default();
    for model in MODELS {
        for decoder in [
            Decoder::new(model, DecoderConfig::default()),
            Decoder::new(model, config),
        ] {
            for (i, p) in packets.iter().enumerate() {
                batch.clear();
                let _ = decoder.decode_packet(p, packets.get(i + 1).copied(), 0.0, &mut batch);
                check_batch(&batch);
                batch.clear();
                let _ = decoder.decode_in_context(&packets, i, 1.0e9, &mut batch);
                check_batch(&batch);
            }
            let _ = decoder.decode_in_context(&packets, packets.len(), 0.0, &mut batch);
        }
    }

    // Clock helpers with the packets' counters.
    let mut hours = HourTracker::new(0.0);
    for p in &packets {
        let h = hours.hour_of(p.timestamp_us());
        assert!(h.is_finite());
        let _ = hour_start_unix(f64::from(p.timestamp_us()), p.timestamp_us());
    }

    // Calibration files (ROS YAML or db.xml), and decoding with one that fits.
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(cal) = Calibration::from_file_text(text) {
            for model in MODELS {
                if let Ok(decoder) =
                    Decoder::with_calibration(model, cal.clone(), DecoderConfig::default())
                {
                    batch.clear();
                    for i in 0..packets.len() {
                        let _ = decoder.decode_in_context(&packets, i, 0.0, &mut batch);
                    }
                }
            }
        }
    }
});
