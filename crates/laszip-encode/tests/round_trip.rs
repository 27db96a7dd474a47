//! Chunks encoded by `ChunkEncoder`, decoded by the `laz` crate's own
//! decompressor (the independent truth: the format is what it decodes),
//! must give back the records byte for byte; and, where the `laz` crate's
//! compressor is defined on the same input, the chunks must be byte for
//! byte what it writes.

use std::io::Cursor;

use laszip_encode::{ChunkEncoder, Error, POINT14_RECORD_LEN};
use laz::record::{
    LayeredPointRecordCompressor, LayeredPointRecordDecompressor, RecordCompressor,
    RecordDecompressor,
};

/// A fixed-seed xorshift generator, so that failures reproduce.
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 << 13;
        self.0 ^= self.0 >> 7;
        self.0 ^= self.0 << 17;
        self.0
    }
    fn below(&mut self, n: u64) -> u64 {
        self.next() % n
    }
    fn chance(&mut self, one_in: u64) -> bool {
        self.below(one_in) == 0
    }
}

/// The fields of one point format 6 record.
#[derive(Clone, Copy, Default)]
struct Fields {
    x: i32,
    y: i32,
    z: i32,
    intensity: u16,
    return_number: u8,
    returns: u8,
    class_flags: u8,
    channel: u8,
    scan_direction: bool,
    edge: bool,
    classification: u8,
    user_data: u8,
    scan_angle: i16,
    point_source: u16,
    gps_time: f64,
}

impl Fields {
    fn push(&self, extra: &[u8], out: &mut Vec<u8>) {
        out.extend_from_slice(&self.x.to_le_bytes());
        out.extend_from_slice(&self.y.to_le_bytes());
        out.extend_from_slice(&self.z.to_le_bytes());
        out.extend_from_slice(&self.intensity.to_le_bytes());
        out.push((self.return_number & 0x0F) | (self.returns << 4));
        out.push(
            (self.class_flags & 0x0F)
                | ((self.channel & 3) << 4)
                | (u8::from(self.scan_direction) << 6)
                | (u8::from(self.edge) << 7),
        );
        out.push(self.classification);
        out.push(self.user_data);
        out.extend_from_slice(&self.scan_angle.to_le_bytes());
        out.extend_from_slice(&self.point_source.to_le_bytes());
        out.extend_from_slice(&self.gps_time.to_le_bytes());
        out.extend_from_slice(extra);
    }
}

fn items(extra: usize) -> Vec<laz::LazItem> {
    laz::LazItemRecordBuilder::default_for_point_format_id(6, extra as u16).expect("items")
}

/// The laz crate's decoding of one chunk.
fn laz_decode(chunk: &[u8], extra: usize, count: usize) -> Vec<u8> {
    let mut decoder = LayeredPointRecordDecompressor::new(Cursor::new(chunk));
    decoder.set_fields_from(&items(extra)).expect("fields");
    let mut records = vec![0u8; count * (POINT14_RECORD_LEN + extra)];
    decoder.decompress_many(&mut records).expect("laz decodes");
    records
}

/// The laz crate's encoding of one chunk.
fn laz_encode(records: &[u8], extra: usize) -> Vec<u8> {
    let mut encoder = LayeredPointRecordCompressor::new(Cursor::new(Vec::new()));
    encoder.set_fields_from(&items(extra)).expect("fields");
    encoder.compress_many(records).expect("laz encodes");
    encoder.done().expect("laz done");
    encoder.into_inner().into_inner()
}

/// Encodes with `encoder`, checks the sizes, decodes with laz and compares;
/// with `same_as_laz`, compares with laz's own chunk too.
fn check(encoder: &mut ChunkEncoder, records: &[u8], same_as_laz: bool, what: &str) {
    let extra = encoder.extra_bytes();
    let count = records.len() / encoder.record_len();
    let mut chunk = vec![0xAB; 3]; // appended after what is there
    let sizes = encoder.encode_chunk(records, &mut chunk).expect("encodes");
    assert_eq!(sizes.points, count as u64, "{what}");
    assert_eq!(sizes.bytes as usize, chunk.len() - 3, "{what}");
    assert_eq!(&chunk[..3], &[0xAB; 3], "{what}: bytes before kept");
    let chunk = &chunk[3..];
    let decoded = laz_decode(chunk, extra, count);
    if let Some(i) = (0..count).find(|&i| {
        let r = i * encoder.record_len()..(i + 1) * encoder.record_len();
        decoded[r.clone()] != records[r]
    }) {
        panic!("{what}: record {i} of {count} decodes differently");
    }
    if same_as_laz {
        assert!(
            chunk == laz_encode(records, extra).as_slice(),
            "{what}: chunk differs from laz's"
        );
    }
}

/// A VLP-16-like sweep: 16 lasers fired every 2.304 µs, the rotor at
/// 10 Hz, one or two returns, with the pipeline's extra bytes (ring u16,
/// azimuth u16, range f32) cut or padded to `extra` bytes.
fn sweep(rng: &mut Rng, points: usize, dual: bool, extra: usize) -> Vec<u8> {
    let mut out = Vec::new();
    let mut i = 0usize;
    while out.len() < points * (POINT14_RECORD_LEN + extra) {
        let firing = i / 16;
        let ring = (i % 16) as u16;
        let azimuth = ((firing as f64 * 0.2) % 360.0) as f32;
        let range = 5.0 + 30.0 * (f64::from(azimuth).to_radians() * 3.0).sin().abs();
        let (s, c) = f64::from(azimuth).to_radians().sin_cos();
        let elevation = (-15.0 + 2.0 * f64::from(ring)).to_radians();
        let returns = if dual { 2 } else { 1 };
        for r in 1..=returns {
            let range = range + f64::from(r - 1) * (0.3 + rng.below(100) as f64 * 0.01);
            let xy = range * elevation.cos();
            let f = Fields {
                x: (xy * c * 1000.0) as i32 + firing as i32 / 7,
                y: (xy * s * 1000.0) as i32,
                z: (range * elevation.sin() * 1000.0) as i32,
                intensity: (rng.below(256) as u16) << 8,
                return_number: r,
                returns,
                classification: 0,
                user_data: ring as u8,
                scan_angle: (azimuth / 0.006) as i16,
                point_source: 1,
                gps_time: 1.4e9 + firing as f64 * 55.296e-6 + f64::from(ring) * 2.304e-6,
                ..Fields::default()
            };
            let mut bytes = Vec::new();
            bytes.extend_from_slice(&ring.to_le_bytes());
            bytes.extend_from_slice(&((azimuth * 100.0) as u16).to_le_bytes());
            bytes.extend_from_slice(&(range as f32).to_le_bytes());
            bytes.resize(extra.max(bytes.len()), 0x5A);
            f.push(&bytes[..extra], &mut out);
        }
        i += 1;
    }
    out.truncate(points * (POINT14_RECORD_LEN + extra));
    out
}

/// Records whose every field moves as the scenario asks.
#[derive(Clone, Copy)]
enum Time {
    Constant,
    Increasing,
    /// Several interleaved sequences and jumps of more than 32 bits.
    Jumping,
}

fn scenario(rng: &mut Rng, points: usize, extra: usize, time: Time, channels: u8) -> Vec<u8> {
    let mut out = Vec::new();
    let mut f = Fields {
        return_number: 1,
        returns: 1,
        gps_time: 3.0e8,
        ..Fields::default()
    };
    let mut bytes = vec![0u8; extra];
    let starts = [3.0e8, 3.1e8, 1.0e3, 5.5e8, 2.0e9];
    let mut clocks = starts;
    for i in 0..points {
        f.x = f.x.wrapping_add(rng.below(2001) as i32 - 1000);
        f.y = f.y.wrapping_add(rng.below(201) as i32 - 100);
        if rng.chance(50) {
            f.y = rng.next() as i32; // a large jump
        }
        f.z = f.z.wrapping_add(rng.below(21) as i32 - 10);
        f.intensity = f.intensity.wrapping_add(rng.below(64) as u16);
        if rng.chance(5) {
            f.returns = 1 + rng.below(7) as u8;
            f.return_number = 1 + rng.below(u64::from(f.returns)) as u8;
        } else if f.return_number < f.returns {
            f.return_number += 1;
        } else {
            f.return_number = 1;
        }
        if rng.chance(40) {
            f.return_number = rng.below(16) as u8;
            f.returns = rng.below(16) as u8;
        }
        if rng.chance(30) {
            f.classification = rng.below(256) as u8;
        }
        if rng.chance(30) {
            f.class_flags = rng.below(16) as u8;
            f.scan_direction = rng.chance(2);
            f.edge = rng.chance(2);
        }
        if rng.chance(20) {
            f.scan_angle = rng.next() as i16;
        }
        if rng.chance(25) {
            f.user_data = rng.next() as u8;
        }
        if rng.chance(100) {
            f.point_source = rng.next() as u16;
        }
        if channels > 1 && rng.chance(3) {
            f.channel = rng.below(u64::from(channels)) as u8;
        }
        match time {
            Time::Constant => {}
            Time::Increasing => {
                if !rng.chance(4) {
                    f.gps_time += 1e-5 * (1 + rng.below(3)) as f64;
                }
            }
            Time::Jumping => {
                let k = rng.below(starts.len() as u64) as usize;
                clocks[k] += 1e-6 * rng.below(1000) as f64;
                f.gps_time = clocks[k];
                if rng.chance(200) {
                    f.gps_time = f64::from_bits(rng.next() >> 2);
                }
            }
        }
        for (j, b) in bytes.iter_mut().enumerate() {
            match j % 3 {
                0 => *b = b.wrapping_add(1),
                1 if rng.chance(10) => *b = rng.next() as u8,
                _ => {}
            }
        }
        if i % 1000 == 999 {
            // Sometimes one field only, sometimes nothing at all, changes.
            f.push(&bytes, &mut out);
        }
        f.push(&bytes, &mut out);
    }
    out.truncate(points * (POINT14_RECORD_LEN + extra));
    out
}

#[test]
fn random_bytes_round_trip_and_match_laz_for_every_extra_byte_count() {
    let mut rng = Rng(0x5EED_0001);
    for extra in 0..=10 {
        let mut encoder = ChunkEncoder::new(extra);
        for points in [1usize, 2, 3, 17, 1000] {
            let records: Vec<u8> = (0..points * (POINT14_RECORD_LEN + extra))
                .map(|_| rng.next() as u8)
                .collect();
            check(
                &mut encoder,
                &records,
                true,
                &format!("random, {extra} extra, {points} points"),
            );
        }
    }
}

#[test]
fn vlp16_sweeps_round_trip_and_match_laz() {
    let mut rng = Rng(0x5EED_0002);
    for (extra, dual) in [(8, false), (8, true), (0, false), (2, true), (10, false)] {
        let mut encoder = ChunkEncoder::new(extra);
        for points in [1usize, 2, 50_000] {
            let records = sweep(&mut rng, points, dual, extra);
            check(
                &mut encoder,
                &records,
                true,
                &format!("sweep, dual {dual}, {extra} extra, {points} points"),
            );
        }
    }
}

#[test]
fn changing_fields_and_gps_time_models_round_trip_and_match_laz() {
    let mut rng = Rng(0x5EED_0003);
    for time in [Time::Constant, Time::Increasing, Time::Jumping] {
        for extra in [0usize, 1, 3, 8] {
            let mut encoder = ChunkEncoder::new(extra);
            for points in [2usize, 5_000, 50_000] {
                let records = scenario(&mut rng, points, extra, time, 1);
                check(
                    &mut encoder,
                    &records,
                    true,
                    &format!("one channel, {extra} extra, {points} points"),
                );
            }
        }
    }
}

#[test]
fn several_scanner_channels_round_trip_and_match_laz() {
    let mut rng = Rng(0x5EED_0004);
    for channels in [2u8, 4] {
        for extra in [0usize, 2, 8] {
            let mut encoder = ChunkEncoder::new(extra);
            for time in [Time::Increasing, Time::Jumping] {
                let records = scenario(&mut rng, 20_000, extra, time, channels);
                check(
                    &mut encoder,
                    &records,
                    true,
                    &format!("{channels} channels, {extra} extra"),
                );
            }
        }
    }
}

#[test]
fn a_reused_encoder_writes_what_a_fresh_one_writes() {
    let mut rng = Rng(0x5EED_0005);
    let mut reused = ChunkEncoder::new(8);
    let chunks = [
        scenario(&mut rng, 3000, 8, Time::Jumping, 4),
        sweep(&mut rng, 7000, true, 8),
        scenario(&mut rng, 1, 8, Time::Increasing, 1),
        scenario(&mut rng, 3000, 8, Time::Increasing, 1),
    ];
    for (i, records) in chunks.iter().enumerate() {
        let mut a = Vec::new();
        let mut b = Vec::new();
        reused.encode_chunk(records, &mut a).expect("reused");
        ChunkEncoder::new(8)
            .encode_chunk(records, &mut b)
            .expect("fresh");
        assert!(a == b, "chunk {i}");
    }
}

#[test]
fn signed_zero_gps_times_are_kept_exactly() {
    // laz compares GPS times as numbers and would decode +0.0 for -0.0;
    // the bits are what a LAS file stores, so they must come back.
    let mut records = Vec::new();
    for (i, t) in [0.0f64, -0.0, 0.0, -0.0, -0.0, 1.0].into_iter().enumerate() {
        let f = Fields {
            x: i as i32,
            gps_time: t,
            return_number: 1,
            returns: 1,
            ..Fields::default()
        };
        f.push(&[], &mut records);
    }
    check(&mut ChunkEncoder::new(0), &records, false, "signed zeros");
}

#[test]
fn malformed_input_is_an_error() {
    let mut encoder = ChunkEncoder::new(2);
    let mut out = Vec::new();
    assert_eq!(encoder.encode_chunk(&[], &mut out), Err(Error::EmptyChunk));
    assert_eq!(
        encoder.encode_chunk(&[0; 33], &mut out),
        Err(Error::PartialRecord {
            len: 33,
            record_len: 32
        })
    );
    assert!(out.is_empty());
}

/// Property test with a fixed seed: 400 chunks of random length (1–400
/// points), random extra bytes (0–10) and random per-field change rates,
/// from "never" to "every point", with up to four scanner channels, each
/// decoded by laz and compared with laz's own chunk.
#[test]
fn randomized_chunks_with_a_fixed_seed() {
    let mut rng = Rng(0x5EED_0006);
    let mut encoders: Vec<ChunkEncoder> = (0..=10).map(ChunkEncoder::new).collect();
    for case in 0..400 {
        let extra = rng.below(11) as usize;
        let points = 1 + rng.below(400) as usize;
        // One in `rate[f]` points changes field f (0 = never).
        let rates: Vec<u64> = (0..12)
            .map(|_| [0, 1, 2, 7, 50][rng.below(5) as usize])
            .collect();
        let changes = |rng: &mut Rng, f: usize| rates[f] != 0 && rng.chance(rates[f]);
        let mut f = Fields {
            return_number: 1,
            returns: 1,
            gps_time: 1.0e9,
            ..Fields::default()
        };
        let mut bytes: Vec<u8> = (0..extra).map(|_| rng.next() as u8).collect();
        let mut records = Vec::new();
        for _ in 0..points {
            if changes(&mut rng, 0) {
                f.x = f.x.wrapping_add((rng.next() as i32) >> rng.below(32));
                f.y = f.y.wrapping_add((rng.next() as i32) >> rng.below(32));
            }
            if changes(&mut rng, 1) {
                f.z = f.z.wrapping_add((rng.next() as i32) >> rng.below(32));
            }
            if changes(&mut rng, 2) {
                f.intensity = rng.next() as u16;
            }
            if changes(&mut rng, 3) {
                f.return_number = rng.below(16) as u8;
                f.returns = rng.below(16) as u8;
            }
            if changes(&mut rng, 4) {
                f.class_flags = rng.below(16) as u8;
                f.scan_direction = rng.chance(2);
                f.edge = rng.chance(2);
            }
            if changes(&mut rng, 5) {
                f.channel = rng.below(4) as u8;
            }
            if changes(&mut rng, 6) {
                f.classification = rng.next() as u8;
            }
            if changes(&mut rng, 7) {
                f.user_data = rng.next() as u8;
            }
            if changes(&mut rng, 8) {
                f.scan_angle = rng.next() as i16;
            }
            if changes(&mut rng, 9) {
                f.point_source = rng.next() as u16;
            }
            if changes(&mut rng, 10) {
                f.gps_time = match rng.below(4) {
                    0 => f.gps_time + 1e-6,
                    1 => f.gps_time + rng.below(1000) as f64 * 1e-7,
                    2 => f.gps_time - rng.below(1000) as f64 * 1e-7,
                    _ => 1.0e9 + rng.below(5) as f64 * 1e3,
                };
            }
            if changes(&mut rng, 11) && extra > 0 {
                let i = rng.below(extra as u64) as usize;
                bytes[i] = rng.next() as u8;
            }
            f.push(&bytes, &mut records);
        }
        check(
            &mut encoders[extra],
            &records,
            true,
            &format!("case {case}: {points} points, {extra} extra, rates {rates:?}"),
        );
    }
}

/// A chunk whose points all share one channel is coded layer by layer;
/// the extra bytes' context still switches from that channel (the first
/// point's) to 0 after the first point, as LASzip does.
#[test]
fn one_channel_chunks_in_every_channel_match_laz() {
    let mut rng = Rng(0x5EED_0007);
    for channel in 0..4u8 {
        for extra in [0usize, 3] {
            let mut encoder = ChunkEncoder::new(extra);
            for time in [Time::Increasing, Time::Jumping] {
                let mut records = scenario(&mut rng, 3_000, extra, time, 1);
                for record in records.chunks_exact_mut(POINT14_RECORD_LEN + extra) {
                    record[15] = (record[15] & !0x30) | (channel << 4);
                }
                check(
                    &mut encoder,
                    &records,
                    true,
                    &format!("all in channel {channel}, {extra} extra"),
                );
            }
        }
    }
}
