//! MCAP sessions and ROS 2 bags: real ROS 2 bag against the same packets in
//! pcap, writer/reader round trips, recovery of cut and corrupted files, and
//! the official Python reader.

use std::io::Cursor;

use sensors::mcap::{
    ChunkCompression, SessionIndex, SessionReader, SessionStream, SessionWriter,
    SessionWriterOptions, summarize,
};
use sensors::ros2::{Ros2Time, VelodyneScan};

const DATA: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../tests/fixtures/velodyne");

fn read(name: &str) -> Vec<u8> {
    std::fs::read(format!("{DATA}/{name}")).unwrap_or_else(|e| panic!("{name}: {e}"))
}

/// Deterministic pseudo-random bytes (xorshift64*).
struct Rng(u64);

impl Rng {
    fn next(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    fn bytes(&mut self, n: usize) -> Vec<u8> {
        (0..n).map(|_| (self.next() >> 32) as u8).collect()
    }
}

/// One message as written: stream, host time, bytes.
type Written = (SessionStream, u64, Vec<u8>);

/// A session with messages of every raw stream, realistic sizes, increasing host time.
fn session_messages(count: usize) -> Vec<Written> {
    let mut rng = Rng(0x1234_5678_9abc_def1);
    let streams: Vec<SessionStream> = SessionStream::raw_streams().collect();
    let mut t = 1_700_000_000_000_000_000u64;
    (0..count)
        .map(|i| {
            // Mostly LiDAR data, as in a real session.
            let stream = if i % 3 == 0 {
                streams[i / 3 % streams.len()].clone()
            } else {
                SessionStream::VelodyneData
            };
            let len = match stream {
                SessionStream::VelodyneData => 1206,
                SessionStream::VelodynePosition => 512,
                SessionStream::Mip => 20 + (rng.next() % 100) as usize,
                SessionStream::Nmea => 30 + (rng.next() % 50) as usize,
                _ => (rng.next() % 300) as usize, // includes empty messages
            };
            t += 100_000 + rng.next() % 1_000_000;
            (stream, t, rng.bytes(len))
        })
        .collect()
}

fn write_session(
    messages: &[Written],
    options: SessionWriterOptions,
    rig: Option<&str>,
) -> Vec<u8> {
    let mut writer = SessionWriter::with_options(Cursor::new(Vec::new()), options).unwrap();
    if let Some(rig) = rig {
        writer
            .attach_rig(rig, messages.first().map_or(0, |m| m.1))
            .unwrap();
    }
    for (stream, t, data) in messages {
        writer.write(stream, *t, data).unwrap();
    }
    assert_eq!(writer.message_count(), messages.len() as u64);
    writer.finish().unwrap().into_inner()
}

fn read_all(bytes: &[u8]) -> (Vec<Written>, sensors::mcap::RecoveryReport) {
    let reader = SessionReader::new(bytes).unwrap();
    let mut out = Vec::new();
    let report = reader.for_each_message(|m| {
        assert_eq!(m.log_time_ns, m.publish_time_ns);
        out.push((m.channel.stream.clone(), m.log_time_ns, m.data.to_vec()));
    });
    (out, report)
}

const RIG: &str = "[lidar]\nmodel = \"VLP-16\"\nmount_rpy_deg = [0.0, 0.0, 90.0]\n";

#[test]
fn round_trip_every_stream_every_compression() {
    let messages = session_messages(3000);
    for compression in [
        ChunkCompression::Lz4,
        ChunkCompression::Zstd,
        ChunkCompression::None,
    ] {
        let options = SessionWriterOptions {
            compression,
            chunk_size_bytes: 64 * 1024,
        };
        let file = write_session(&messages, options, Some(RIG));
        let (back, report) = read_all(&file);
        assert!(report.is_clean(), "{compression:?}: {report:?}");
        assert!(report.data_end_seen);
        assert_eq!(back.len(), messages.len());
        assert!(back == messages, "{compression:?}: messages differ");

        let summary = summarize(&file).unwrap();
        assert!(summary.recovery.complete);
        assert_eq!(summary.total_messages(), 3000);
        assert_eq!(
            summary.topics["/lidar/velodyne/data"].messages,
            2000 + 1000 / 7 + 1
        );
        assert_eq!(summary.topics.len(), 7);
        let expect_name = match compression {
            ChunkCompression::Lz4 => "lz4",
            ChunkCompression::Zstd => "zstd",
            ChunkCompression::None => "none",
        };
        assert_eq!(
            summary.chunks_by_compression.keys().collect::<Vec<_>>(),
            vec![expect_name]
        );
        // 3000 messages of ~1 kB in 64 KiB chunks.
        assert!(summary.chunks.len() > 20, "{} chunks", summary.chunks.len());
        assert_eq!(
            summary.log_time_span_ns,
            Some((messages[0].1, messages[2999].1))
        );
        assert_eq!(summary.rig_toml.as_deref(), Some(RIG));
        assert_eq!(
            summary.attachments,
            vec![("rig.toml".to_owned(), "application/toml".to_owned())]
        );
        assert_eq!(summary.metadata, vec!["lidar-georef".to_owned()]);
    }
}

#[test]
fn channels_are_the_design_table() {
    let messages = session_messages(30);
    let file = write_session(&messages, SessionWriterOptions::default(), None);
    let mut reader = SessionReader::new(&file).unwrap();
    while reader.next_message().is_some() {}
    let mut seen: Vec<(String, String, String, String)> = reader
        .channels()
        .values()
        .map(|c| {
            (
                c.topic.clone(),
                c.message_encoding.clone(),
                c.schema_name.clone(),
                c.schema_encoding.clone(),
            )
        })
        .collect();
    seen.sort();
    let mut design = vec![
        (
            "/lidar/velodyne/data",
            "velodyne-udp",
            "velodyne.DataPacket",
        ),
        (
            "/lidar/velodyne/position",
            "velodyne-udp",
            "velodyne.PositionPacket",
        ),
        ("/lidar/ibeo", "ibeo", "ibeo.Message"),
        ("/imu/mip", "mip", "mip.Packet"),
        ("/gnss/sbp", "sbp", "sbp.Frame"),
        ("/gnss/novatel", "novatel", "novatel.Message"),
        ("/gnss/nmea", "nmea", "nmea.Sentence"),
    ];
    design.sort();
    let design: Vec<_> = design
        .into_iter()
        .map(|(t, e, s)| (t.to_owned(), e.to_owned(), s.to_owned(), String::new()))
        .collect();
    assert_eq!(seen, design);
    assert!(
        SessionWriter::new(Cursor::new(Vec::new()))
            .unwrap()
            .write(&SessionStream::Ros2Imu, 0, b"")
            .is_err()
    );
}

/// Top-level record ranges `[start, end)` and opcodes, walked by hand from the MCAP framing.
fn top_level_records(file: &[u8]) -> Vec<(u8, usize, usize)> {
    let mut pos = 8;
    let mut out = Vec::new();
    while pos + 9 <= file.len() - 8 {
        let len = u64::from_le_bytes(file[pos + 1..pos + 9].try_into().unwrap()) as usize;
        out.push((file[pos], pos, pos + 9 + len));
        pos += 9 + len;
    }
    out
}

#[test]
fn a_file_cut_anywhere_keeps_every_complete_chunk() {
    let messages = session_messages(600);
    let options = SessionWriterOptions {
        compression: ChunkCompression::Lz4,
        chunk_size_bytes: 16 * 1024,
    };
    let file = write_session(&messages, options, Some(RIG));
    let records = top_level_records(&file);
    let chunks: Vec<(usize, usize)> = records
        .iter()
        .filter(|r| r.0 == 0x06)
        .map(|r| (r.1, r.2))
        .collect();
    assert!(chunks.len() > 20);
    // Messages per chunk, from the complete file.
    let mut per_chunk = vec![0usize; chunks.len()];
    let mut reader = SessionReader::new(&file).unwrap();
    while let Some(m) = reader.next_message() {
        let i = chunks
            .iter()
            .position(|c| c.0 as u64 == m.file_offset)
            .expect("message in a chunk");
        per_chunk[i] += 1;
    }
    assert_eq!(per_chunk.iter().sum::<usize>(), 600);

    let mut cuts: Vec<usize> = (0..file.len()).step_by(211).collect();
    for &(start, end) in &chunks {
        cuts.extend([start, start + 1, start + 9, end - 1, end, end + 1]);
    }
    cuts.extend(file.len() - 20..file.len());
    for cut in cuts {
        let cut_file = &file[..cut.min(file.len())];
        let Ok(reader) = SessionReader::new(cut_file) else {
            assert!(
                cut < 8 + 9 + 8,
                "cut {cut}: only a cut header may refuse to open"
            );
            continue;
        };
        let mut got = Vec::new();
        let report = reader.for_each_message(|m| {
            got.push((m.channel.stream.clone(), m.log_time_ns, m.data.to_vec()))
        });
        let complete_chunks = chunks.iter().filter(|c| c.1 <= cut).count();
        let expected: usize = per_chunk[..complete_chunks].iter().sum();
        assert_eq!(got.len(), expected, "cut at {cut}");
        assert!(
            got[..] == messages[..expected],
            "cut at {cut}: recovered messages differ"
        );
        if cut < file.len() {
            assert!(!report.complete, "cut at {cut}");
            // Everything after the last whole record is counted unreadable.
            let last_end = records
                .iter()
                .map(|r| r.2)
                .filter(|&e| e <= cut)
                .max()
                .unwrap_or(8);
            assert_eq!(
                report.unreadable_bytes,
                (cut - last_end) as u64,
                "cut at {cut}"
            );
            let summary = summarize(cut_file).unwrap();
            assert_eq!(summary.total_messages(), expected as u64);
        } else {
            assert!(report.is_clean());
        }
    }
}

#[test]
fn a_corrupt_chunk_is_skipped_and_counted() {
    let messages = session_messages(600);
    let options = SessionWriterOptions {
        compression: ChunkCompression::Zstd,
        chunk_size_bytes: 16 * 1024,
    };
    let mut file = write_session(&messages, options, None);
    let chunks: Vec<(usize, usize)> = top_level_records(&file)
        .iter()
        .filter(|r| r.0 == 0x06)
        .map(|r| (r.1, r.2))
        .collect();
    let (start, end) = chunks[3];
    file[(start + end) / 2] ^= 0x55;
    let (got, report) = read_all(&file);
    assert_eq!(report.bad_chunks, 1, "{report:?}");
    assert!(report.unreadable_bytes > 0 && report.unreadable_bytes <= (end - start) as u64);
    assert!(report.complete, "the file itself is finished");
    assert!(!report.is_clean());
    assert_eq!(report.problems[0].offset(), Some(start as u64));
    // Every message outside chunk 3 survives, in order.
    assert!(got.len() < 600 && got.len() > 500, "{}", got.len());
    let mut expected = messages.iter();
    for m in &got {
        assert!(
            expected.any(|e| e == m),
            "message not in the original order"
        );
    }
}

#[test]
fn index_finds_the_rig_without_reading_messages() {
    let messages = session_messages(100);
    let file = write_session(&messages, SessionWriterOptions::default(), Some(RIG));
    let index = SessionIndex::scan(&file).unwrap();
    assert!(index.complete);
    assert_eq!(index.rig_toml(), Some(RIG));
    assert_eq!(index.attachments[0].media_type, "application/toml");
    assert_eq!(index.metadata[0].entries, vec![("rig", RIG)]);
    // A recording killed right after the rig was attached still has it.
    let cut = index.chunks[0].file_offset as usize;
    let early = SessionIndex::scan(&file[..cut + 20]).unwrap();
    assert!(!early.complete);
    assert_eq!(early.rig_toml(), Some(RIG));
}

/// The 603 UDP payloads on port 2368 of the pcap, in order.
fn pcap_payloads() -> Vec<Vec<u8>> {
    let bytes = read("vlp16_dual.pcap");
    let capture = sensors::pcap::Capture::new(&bytes).unwrap();
    capture
        .udp_datagrams(sensors::pcap::PortFilter::destination([2368]))
        .map(|d| d.unwrap().payload.into_owned())
        .collect()
}

#[test]
fn ros2_bag_packets_equal_the_pcap_payloads() {
    let bag = read("vlp16_dual_ros2.mcap");
    let mut reader = SessionReader::new(&bag).unwrap();
    let mut packets: Vec<(i64, Vec<u8>)> = Vec::new();
    let mut scans = 0;
    while let Some(m) = reader.next_message() {
        assert_eq!(m.channel.topic, "/velodyne_packets");
        assert_eq!(m.channel.stream, SessionStream::Ros2VelodyneScan);
        assert_eq!(m.channel.message_encoding, "cdr");
        let scan = VelodyneScan::decode(m.data).unwrap();
        assert_eq!(scan.header.frame_id, "velodyne");
        assert!((150..=151).contains(&scan.packet_count));
        packets.extend(scan.packets().map(|(t, d)| (t, d.to_vec())));
        // Our encoder reproduces the recorded bytes exactly.
        let mut again = Vec::new();
        let stamps: Vec<_> = scan.packets().collect();
        VelodyneScan::encode(
            scan.header.stamp,
            scan.header.frame_id,
            stamps.iter().map(|(t, d)| (Ros2Time::from_ns(*t), *d)),
            &mut again,
        );
        assert!(again == m.data, "re-encoded scan {scans} differs");
        scans += 1;
    }
    let report = reader.report();
    assert!(report.is_clean(), "{report:?}");
    assert_eq!(reader.chunks().len(), 1);
    assert_eq!(reader.chunks()[0].compression, "zstd");
    assert_eq!(scans, 4);
    assert_eq!(packets.len(), 603);
    let pcap = pcap_payloads();
    assert_eq!(pcap.len(), 603);
    for (i, ((_, bag), pcap)) in packets.iter().zip(&pcap).enumerate() {
        assert!(bag == pcap, "packet {i} differs");
    }
    // Packet stamps are increasing, ~663 µs apart at 1508 packets/s.
    let dt: Vec<i64> = packets.windows(2).map(|w| w[1].0 - w[0].0).collect();
    assert!(dt.iter().all(|&d| d > 0));
    let mean = dt.iter().sum::<i64>() as f64 / dt.len() as f64;
    assert!((mean - 1e9 / 1508.0).abs() < 20_000.0, "{mean}");

    let summary = summarize(&bag).unwrap();
    assert_eq!(summary.profile, "ros2");
    assert_eq!(summary.topics["/velodyne_packets"].messages, 4);
    assert_eq!(
        summary.log_time_span_ns,
        Some((1_673_400_471_837_873_222, 1_673_400_472_138_016_708))
    );
}

#[test]
fn session_from_pcap_round_trips_through_our_writer() {
    // The real packets, stamped with their pcap times, in a DESIGN session.
    let bytes = read("vlp16_dual.pcap");
    let capture = sensors::pcap::Capture::new(&bytes).unwrap();
    let messages: Vec<Written> = capture
        .udp_datagrams(sensors::pcap::PortFilter::destination([2368]))
        .map(|d| {
            let d = d.unwrap();
            (
                SessionStream::VelodyneData,
                d.timestamp_ns as u64,
                d.payload.into_owned(),
            )
        })
        .collect();
    let file = write_session(&messages, SessionWriterOptions::default(), Some(RIG));
    let (back, report) = read_all(&file);
    assert!(report.is_clean());
    assert!(back == messages);
    // lz4 compresses real packets somewhat.
    assert!(file.len() < 603 * 1206, "{} bytes", file.len());
}

/// Writes a session for the official Python reader and checks what it sees.
#[test]
fn official_python_reader_agrees() {
    let python = match std::env::var("LIDAR_GEOREF_PYTHON") {
        Ok(p) if !p.is_empty() => p,
        _ => {
            assert!(
                std::env::var("LIDAR_GEOREF_REQUIRE_PEERS").as_deref() != Ok("1"),
                "LIDAR_GEOREF_REQUIRE_PEERS=1 but LIDAR_GEOREF_PYTHON is not set"
            );
            println!(
                "skipped: set LIDAR_GEOREF_PYTHON to check with the official mcap Python reader"
            );
            return;
        }
    };
    let dir = tempfile_dir();
    let messages = session_messages(2000);
    for (name, compression) in [
        ("lz4", ChunkCompression::Lz4),
        ("zstd", ChunkCompression::Zstd),
        ("none", ChunkCompression::None),
    ] {
        let options = SessionWriterOptions {
            compression,
            chunk_size_bytes: 32 * 1024,
        };
        let file = write_session(&messages, options, Some(RIG));
        let path = dir.join(format!("session_{name}.mcap"));
        std::fs::write(&path, &file).unwrap();
        // Expected: per topic count and a hash-free byte check (concatenated lengths + sums).
        let mut expect = std::collections::BTreeMap::<&str, (u64, u64, u64)>::new();
        for (stream, _, data) in &messages {
            let e = expect
                .entry(stream.channel_spec().unwrap().topic)
                .or_default();
            e.0 += 1;
            e.1 += data.len() as u64;
            e.2 =
                e.2.wrapping_add(data.iter().map(|&b| u64::from(b)).sum::<u64>());
        }
        let expect_json: Vec<String> = expect
            .iter()
            .map(|(t, (n, b, s))| format!("\"{t}\": [{n}, {b}, {s}]"))
            .collect();
        let script = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../tests/python/check_mcap.py"
        );
        let out = std::process::Command::new(&python)
            .arg(script)
            .arg(&path)
            .arg(format!("{{{}}}", expect_json.join(", ")))
            .arg(RIG)
            .output()
            .expect("run python");
        let stdout = String::from_utf8_lossy(&out.stdout);
        let stderr = String::from_utf8_lossy(&out.stderr);
        if !out.status.success() && stderr.contains("No module named 'mcap'") {
            assert!(
                std::env::var("LIDAR_GEOREF_REQUIRE_PEERS").as_deref() != Ok("1"),
                "the mcap Python package is missing: {stderr}"
            );
            println!("skipped: the mcap Python package is not installed for {python}");
            return;
        }
        assert!(
            out.status.success(),
            "check_mcap.py failed on {name}:\n{stdout}\n{stderr}"
        );
        assert!(
            stdout.starts_with("ok: 2000 messages on 7 topics"),
            "{stdout}"
        );
        println!("{name}: {stdout}");
    }
    let _ = std::fs::remove_dir_all(&dir);
}

fn tempfile_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("sensors-mcap-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

#[test]
fn unchunked_files_and_undeclared_channels() {
    // An unchunked file from the mcap crate's own writer: top-level messages.
    let mut w = mcap::WriteOptions::new()
        .use_chunks(false)
        .create(Cursor::new(Vec::new()))
        .unwrap();
    let schema = w.add_schema("mip.Packet", "", &[]).unwrap();
    let channel = w
        .add_channel(schema, "/imu/mip", "mip", &Default::default())
        .unwrap();
    for i in 0..10u32 {
        let header = mcap::records::MessageHeader {
            channel_id: channel,
            sequence: i,
            log_time: 1000 + u64::from(i),
            publish_time: 2000 + u64::from(i),
        };
        w.write_to_known_channel(&header, &i.to_le_bytes()).unwrap();
    }
    w.finish().unwrap();
    let mut file = w.into_inner().into_inner();
    let mut reader = SessionReader::new(&file).unwrap();
    let mut n = 0u32;
    while let Some(m) = reader.next_message() {
        assert_eq!(m.channel.stream, SessionStream::Mip);
        assert_eq!(
            (m.sequence, m.log_time_ns, m.publish_time_ns, m.data),
            (
                n,
                1000 + u64::from(n),
                2000 + u64::from(n),
                &n.to_le_bytes()[..]
            )
        );
        n += 1;
    }
    assert_eq!(n, 10);
    assert!(reader.report().is_clean());
    assert!(reader.chunks().is_empty());

    // Point the first message at channel 99: it is skipped and counted.
    let records = top_level_records(&file);
    let (_, first, _) = *records.iter().find(|r| r.0 == 0x05).unwrap();
    file[first + 9..first + 11].copy_from_slice(&99u16.to_le_bytes());
    let reader = SessionReader::new(&file).unwrap();
    let mut got = 0;
    let report = reader.for_each_message(|_| got += 1);
    assert_eq!(got, 9);
    assert_eq!(report.orphan_messages, 1);
    assert_eq!(report.problems[0].offset(), Some(first as u64));
}

/// Throughput of writing and reading a session of real-size LiDAR packets.
/// `cargo test -p sensors --release --test mcap throughput -- --ignored --nocapture`
#[test]
#[ignore = "measurement, not a check"]
fn throughput() {
    let payloads = pcap_payloads();
    let n = 60_000;
    for compression in [
        ChunkCompression::Lz4,
        ChunkCompression::Zstd,
        ChunkCompression::None,
    ] {
        let options = SessionWriterOptions {
            compression,
            ..Default::default()
        };
        let start = std::time::Instant::now();
        let mut writer =
            SessionWriter::with_options(Cursor::new(Vec::with_capacity(80 << 20)), options)
                .unwrap();
        for i in 0..n {
            writer
                .write(
                    &SessionStream::VelodyneData,
                    i as u64 * 663_000,
                    &payloads[i % payloads.len()],
                )
                .unwrap();
        }
        let file = writer.finish().unwrap().into_inner();
        let write_s = start.elapsed().as_secs_f64();
        let start = std::time::Instant::now();
        let mut reader = SessionReader::new(&file).unwrap();
        let (mut count, mut bytes) = (0u64, 0u64);
        while let Some(m) = reader.next_message() {
            count += 1;
            bytes += m.data.len() as u64;
        }
        let read_s = start.elapsed().as_secs_f64();
        assert_eq!(count, n as u64);
        let mb = bytes as f64 / 1e6;
        println!(
            "{compression:?}: {n} packets, {mb:.0} MB payload, file {:.0} MB; write {:.0} MB/s ({:.0} kpkt/s), read {:.0} MB/s ({:.0} kpkt/s)",
            file.len() as f64 / 1e6,
            mb / write_s,
            n as f64 / write_s / 1e3,
            mb / read_s,
            n as f64 / read_s / 1e3
        );
    }
}
