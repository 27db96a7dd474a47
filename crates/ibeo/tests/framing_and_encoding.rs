//! Framing (resynchronisation, rejected sizes, truncated tails, chunked
//! streams, the previous-size chain) and encoder round trips, on streams
//! built by our own encoders.

use ibeo::encode::MessageChain;
use ibeo::{
    ErrorWarning, MessageReader, NtpTime, Payload, PointFlags, ScanFields, ScanFlags, ScanPoint,
    ScannerStatus, StreamFramer, VehicleState,
};

fn scan_fields(n: u16) -> ScanFields {
    ScanFields {
        scan_number: n,
        status: ScannerStatus(0x030B),
        sync_phase_offset: 17,
        start_time: NtpTime::new(3_900_000_000 + u32::from(n), 0x1000_0000),
        end_time: NtpTime::new(3_900_000_000 + u32::from(n), 0x1000_0000 + 95_000_000),
        ticks_per_rotation: 11520,
        start_angle: 1600,
        end_angle: -1920,
        mounting_ypr_ticks: [3, -4, 5],
        mounting_xyz_cm: [150, -20, 180],
        flags: ScanFlags(ScanFlags::MIRROR_SIDE | ScanFlags::GROUND_LABELLED),
    }
}

fn points(k: usize) -> Vec<ScanPoint> {
    (0..k)
        .map(|i| ScanPoint {
            layer: (i % 4) as u8,
            echo: (i % 3) as u8,
            flags: PointFlags((i % 16) as u8 | 0x40),
            angle_ticks: 1600 - 8 * (i / 2) as i16,
            distance_cm: 100 + i as u16,
            echo_width_cm: 50 + i as u16,
            reserved: i as u16,
        })
        .collect()
}

fn errors() -> ErrorWarning {
    ErrorWarning {
        error_register_1: 0x0005,
        error_register_2: 0,
        warning_register_1: 0x0080,
        warning_register_2: 0x0100,
        reserved: [1, 2, 3, 4],
    }
}

fn vehicle() -> VehicleState {
    VehicleState {
        time: NtpTime::new(3_900_000_001, 7),
        scan_number: 2,
        error_flags: 0x0800,
        longitudinal_velocity: 1234,
        steering_wheel_angle: -50,
        front_wheel_angle: 77,
        x: -100_000,
        y: 250_000,
        course_angle: 15_708,
        delta_time_ms: 80,
        delta_x_mm: 987,
        delta_y_mm: -12,
        delta_heading: 3,
        yaw_rate: -1500,
        reserved: [1, 2, 3, 4, 5, 6, 7, 8],
    }
}

/// A file of four messages: scan 1 (30 points), errors, vehicle state, scan 2 (0 points).
fn file() -> (Vec<u8>, Vec<usize>) {
    let mut out = Vec::new();
    let mut starts = Vec::new();
    let mut chain = MessageChain::file(3);
    starts.push(out.len());
    chain
        .scan(
            &mut out,
            NtpTime::new(3_900_000_001, 0),
            &scan_fields(1),
            &points(30),
        )
        .unwrap();
    starts.push(out.len());
    chain
        .error_warning(&mut out, NtpTime::new(3_900_000_001, 1), &errors())
        .unwrap();
    starts.push(out.len());
    chain
        .vehicle_state(&mut out, NtpTime::new(3_900_000_001, 2), &vehicle())
        .unwrap();
    starts.push(out.len());
    chain
        .scan(
            &mut out,
            NtpTime::new(3_900_000_002, 0),
            &scan_fields(2),
            &[],
        )
        .unwrap();
    (out, starts)
}

#[test]
fn every_message_round_trips() {
    let (bytes, starts) = file();
    let mut reader = MessageReader::new(&bytes);
    let msgs: Vec<_> = reader.by_ref().collect();
    assert_eq!(
        msgs.iter().map(|m| m.offset() as usize).collect::<Vec<_>>(),
        starts
    );
    let c = reader.counts();
    assert_eq!(c.messages, 4);
    assert_eq!(
        c.skipped_bytes + c.truncated_tail_bytes + c.previous_size_mismatches,
        0
    );
    // The previous-size chain.
    assert_eq!(msgs[0].previous_size(), 0);
    assert_eq!(msgs[1].previous_size(), 44 + 300);
    assert_eq!(msgs[2].previous_size(), 16);
    assert_eq!(msgs[3].previous_size(), 46);
    match msgs[0].decode().unwrap() {
        Payload::Scan(s) => {
            assert_eq!(s.fields(), scan_fields(1));
            assert_eq!(s.points().collect::<Vec<_>>(), points(30));
        }
        other => panic!("{other:?}"),
    }
    assert_eq!(msgs[1].decode().unwrap(), Payload::ErrorWarning(errors()));
    assert_eq!(msgs[2].decode().unwrap(), Payload::VehicleState(vehicle()));
    assert_eq!(msgs[3].scan().unwrap().len(), 0);
    assert_eq!(msgs[2].device_id(), 3);
    let e = msgs[1].error_warning().unwrap();
    assert_eq!(
        e.errors(),
        ["internal error", "scan buffer transmitted incompletely"]
    );
    assert_eq!(e.warnings(), ["sync error", "ego-motion data missing"]);
    let v = msgs[2].vehicle_state().unwrap();
    assert!((v.velocity_m_s() - 12.34).abs() < 1e-12);
    assert_eq!(v.position_m(), (-1000.0, 2500.0));
    // Wrong type asked for: a clear error naming the offset.
    assert_eq!(
        msgs[1].scan().unwrap_err().to_string(),
        format!(
            "message at byte {}: data type 0x2030, expected 0x2202",
            starts[1]
        )
    );
    // Live chains send previous size 0.
    let mut live = Vec::new();
    let mut chain = MessageChain::live(0);
    chain
        .error_warning(&mut live, NtpTime(0), &errors())
        .unwrap();
    chain
        .error_warning(&mut live, NtpTime(0), &errors())
        .unwrap();
    let m: Vec<_> = MessageReader::new(&live).collect();
    assert_eq!((m.len(), m[1].previous_size()), (2, 0));
}

#[test]
fn noise_between_messages_is_skipped_and_counted() {
    let (bytes, starts) = file();
    let mut noisy = vec![0xAF, 0xFE, 0xC0, 0x01, 9, 9]; // a near-magic at the start
    let mut expected_offsets = Vec::new();
    for (i, w) in starts
        .windows(2)
        .chain([[starts[3], bytes.len()].as_slice()])
        .enumerate()
    {
        expected_offsets.push(noisy.len() as u64);
        noisy.extend_from_slice(&bytes[w[0]..w[1]]);
        noisy.extend(std::iter::repeat_n(0x11 * i as u8, 5 + i));
    }
    let noise = 6 + 5 + 6 + 7 + 8;
    let mut reader = MessageReader::new(&noisy);
    let got: Vec<u64> = reader.by_ref().map(|m| m.offset()).collect();
    assert_eq!(got, expected_offsets);
    assert_eq!(reader.counts().skipped_bytes, noise);
    assert_eq!(reader.counts().messages, 4);
}

#[test]
fn a_size_that_swallows_the_next_header_is_rejected() {
    let (mut bytes, starts) = file();
    // The error message claims 100 bytes instead of 16: it would swallow the
    // vehicle state's header.
    bytes[starts[1] + 8..starts[1] + 12].copy_from_slice(&100u32.to_be_bytes());
    let mut reader = MessageReader::new(&bytes);
    let got: Vec<u64> = reader.by_ref().map(|m| m.offset()).collect();
    assert_eq!(got, [starts[0] as u64, starts[2] as u64, starts[3] as u64]);
    let c = reader.counts();
    assert_eq!(c.rejected_headers, 1);
    assert_eq!(c.skipped_bytes, (starts[2] - starts[1]) as u64);
    // The chain now breaks: the vehicle state's previous size (16) is not
    // the scan's payload size.
    assert_eq!(c.previous_size_mismatches, 1);
    // A size beyond 16 MiB is rejected outright.
    let (mut bytes, starts) = file();
    bytes[starts[3] + 8..starts[3] + 12].copy_from_slice(&u32::MAX.to_be_bytes());
    let mut reader = MessageReader::new(&bytes);
    assert_eq!(reader.by_ref().count(), 3);
    assert_eq!(reader.counts().rejected_headers, 1);
    assert_eq!(
        reader.counts().skipped_bytes,
        (bytes.len() - starts[3]) as u64
    );
}

#[test]
fn a_cut_last_message_is_a_truncated_tail() {
    let (bytes, starts) = file();
    let cut = &bytes[..starts[3] + 30];
    let mut reader = MessageReader::new(cut);
    assert_eq!(reader.by_ref().count(), 3);
    let c = reader.counts();
    assert_eq!((c.truncated_tail_bytes, c.skipped_bytes), (30, 0));
    // The same in a stream.
    let mut framer = StreamFramer::new();
    framer.push(cut);
    let mut n = 0;
    while framer.next_message().is_some() {
        n += 1;
    }
    assert_eq!(n, 3);
    framer.finish();
    assert!(framer.next_message().is_none());
    let c = framer.counts();
    assert_eq!(
        (c.messages, c.truncated_tail_bytes, c.skipped_bytes),
        (3, 30, 0)
    );
}

#[test]
fn chunked_stream_matches_whole_input_at_every_chunk_size() {
    let (bytes, _) = file();
    let mut noisy = b"junk\xAF\xFE".to_vec();
    noisy.extend_from_slice(&bytes);
    noisy.extend_from_slice(b"\xAF\xFE\xC0");
    let mut whole_reader = MessageReader::new(&noisy);
    let whole: Vec<(u64, Vec<u8>)> = whole_reader
        .by_ref()
        .map(|m| (m.offset(), m.payload().to_vec()))
        .collect();
    let whole_counts = whole_reader.counts();
    assert_eq!(whole.len(), 4);
    for chunk in 1..=64 {
        let mut framer = StreamFramer::new();
        let mut got = Vec::new();
        for c in noisy.chunks(chunk) {
            framer.push(c);
            while let Some(m) = framer.next_message() {
                got.push((m.offset(), m.payload().to_vec()));
            }
        }
        framer.finish();
        while let Some(m) = framer.next_message() {
            got.push((m.offset(), m.payload().to_vec()));
        }
        assert_eq!(got, whole, "chunk {chunk}");
        assert_eq!(framer.counts(), whole_counts, "chunk {chunk}");
    }
}

/// Fuzz find (ibeo_framer): a header whose size runs past the end held the
/// stream framer, while the whole-input reader moved on to a later message.
#[test]
fn fuzz_stream_framer_takes_messages_behind_an_unfinished_header() {
    let (bytes, _) = file();
    let mut input = vec![
        0xAF, 0xFE, 0xC0, 0xC2, 0, 0, 0, 0, 0, 0, 0x10, 0, 0, 0, 0x22, 0x02,
    ];
    input.extend_from_slice(&[0; 8]);
    input.extend_from_slice(&bytes);
    let whole: Vec<u64> = MessageReader::new(&input).map(|m| m.offset()).collect();
    assert_eq!(whole.len(), 4);
    let mut framer = StreamFramer::new();
    let mut got = Vec::new();
    for c in input.chunks(7) {
        framer.push(c);
        while let Some(m) = framer.next_message() {
            got.push(m.offset());
        }
    }
    assert!(got.is_empty(), "held by the 4096-byte header");
    framer.finish();
    while let Some(m) = framer.next_message() {
        got.push(m.offset());
    }
    assert_eq!(got, whole);
}

/// Fuzz find (ibeo_framer): a payload with a magic word inside was accepted
/// by the stream framer when its chunk ended with the message, but rejected
/// by the whole-input reader (the bytes after it were not a header).
#[test]
fn fuzz_stream_and_whole_agree_on_a_payload_with_a_magic_word_inside() {
    let (bytes, starts) = file();
    // Message 0 (the scan) claims 40 bytes more: it swallows the error
    // message's header; then the input goes on with noise.
    let mut input = bytes[..starts[2]].to_vec();
    let size = (starts[1] - 24 + 40) as u32;
    input[8..12].copy_from_slice(&size.to_be_bytes());
    input.extend_from_slice(&[0x33; 64]);
    let whole: Vec<u64> = MessageReader::new(&input).map(|m| m.offset()).collect();
    assert_eq!(whole, [starts[1] as u64]);
    for chunk in [starts[1] + 40, 1, 5, 64] {
        let mut framer = StreamFramer::new();
        let mut got = Vec::new();
        let (head, tail) = input.split_at(chunk.min(input.len()));
        for c in [head, tail] {
            framer.push(c);
            while let Some(m) = framer.next_message() {
                got.push(m.offset());
            }
        }
        framer.finish();
        while let Some(m) = framer.next_message() {
            got.push(m.offset());
        }
        assert_eq!(got, whole, "split at {chunk}");
    }
}
