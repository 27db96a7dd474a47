#![no_main]
//! TCP reassembler on arbitrary segment sequences (each: 1 byte flags and
//! flow choice, 4 bytes sequence number, 1 byte length, payload): no panic;
//! per stream, delivered bytes plus reported gaps always reach the next
//! offset in order, and every stream's byte count matches what was delivered.
use std::borrow::Cow;
use std::collections::HashMap;

use sensors::pcap::{StreamEvent, TcpReassembler, TcpSegment};

libfuzzer_sys::fuzz_target!(|data: &[u8]| {
    let a = "192.168.0.1:12002".parse().unwrap();
    let b = "192.168.0.100:40000".parse().unwrap();
    let mut r = TcpReassembler::new();
    let mut reached: HashMap<u32, (u64, u64)> = HashMap::new();
    let mut check = |id: sensors::pcap::FlowId, e: StreamEvent<'_>| {
        let at = reached.entry(id.stream).or_default();
        match e {
            StreamEvent::Data {
                stream_offset,
                bytes,
                ..
            } => {
                assert_eq!(stream_offset, at.0);
                assert!(!bytes.is_empty());
                at.0 += bytes.len() as u64;
                at.1 += bytes.len() as u64;
            }
            StreamEvent::Gap {
                stream_offset,
                missing,
            } => {
                assert_eq!(stream_offset, at.0);
                assert!(missing > 0);
                at.0 += missing;
            }
        }
    };
    let mut rest = data;
    while let [head, s0, s1, s2, s3, len, tail @ ..] = rest {
        let n = usize::from(*len).min(tail.len());
        let (payload, next) = tail.split_at(n);
        let (src, dst) = if head & 0x80 != 0 { (b, a) } else { (a, b) };
        let seg = TcpSegment {
            timestamp_ns: 0,
            src,
            dst,
            seq: u32::from_be_bytes([*s0, *s1, *s2, *s3]),
            ack: 0,
            flags: head & 0x1F,
            payload: Cow::Borrowed(payload),
            record_index: 0,
            offset: 0,
        };
        r.push(&seg, &mut check);
        rest = next;
    }
    let stats = r.finish(&mut check);
    for (id, s) in stats {
        let delivered = reached.get(&id.stream).map_or(0, |x| x.1);
        assert_eq!(s.bytes, delivered);
    }
});
