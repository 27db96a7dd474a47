//! MCAP sessions (DESIGN §6): one channel per raw stream, one message per
//! datagram or framed device message, `log_time` = `publish_time` = host
//! receive time in ns since the UNIX epoch. ROS 2 bags stored as MCAP are
//! read too (their channels classify as the `Ros2*` streams).
//!
//! Reading ([`SessionReader`]) works over the whole file in memory (usually
//! memory-mapped) and hands out messages in **file order**, which is the
//! order each stream was received and written in (per channel stream order;
//! streams interleave as they were recorded). An uncompressed chunk's
//! messages borrow from the file; a compressed chunk is decompressed once
//! into one reused buffer and its messages borrow from that, so no message is
//! copied or allocated.
//!
//! Recovery: a file cut anywhere (a `kill -9` mid-write) still yields every
//! message of every complete record before the cut; a chunk whose CRC,
//! compression or records are bad is skipped whole. Neither stops the
//! reader: the [`RecoveryReport`] counts the bytes that could not be read and
//! keeps the first problems, each with its byte offset. Nothing panics.
//!
//! Writing ([`SessionWriter`]) uses the `mcap` crate: chunked, lz4 by
//! default, message indexes, summary and footer on [`SessionWriter::finish`].
//!
//! ```
//! use sensors::mcap::{SessionReader, SessionStream, SessionWriter};
//! let mut writer = SessionWriter::new(std::io::Cursor::new(Vec::new()))?;
//! writer.attach_rig("[lidar]\nmodel = \"VLP-16\"\n", 1_000)?;
//! writer.write(&SessionStream::Nmea, 1_700_000_000_000_000_000, b"$GPGGA,...*00\r\n")?;
//! let file = writer.finish()?.into_inner();
//!
//! let mut reader = SessionReader::new(&file)?;
//! let message = reader.next_message().unwrap();
//! assert_eq!(message.channel.stream, SessionStream::Nmea);
//! assert_eq!(message.channel.topic, "/gnss/nmea");
//! assert_eq!(message.log_time_ns, 1_700_000_000_000_000_000);
//! assert_eq!(message.data, b"$GPGGA,...*00\r\n");
//! assert!(reader.next_message().is_none());
//! assert!(reader.report().complete);
//! assert_eq!(reader.rig_toml(), Some("[lidar]\nmodel = \"VLP-16\"\n"));
//! # Ok::<(), sensors::Error>(())
//! ```

use std::borrow::Cow;
use std::collections::BTreeMap;
use std::io::{Read, Seek, Write};

use crate::error::{Error, Result};
use crate::ros2;

/// The 8 magic bytes at the start and end of every MCAP file.
pub const MAGIC: [u8; 8] = [0x89, b'M', b'C', b'A', b'P', 0x30, b'\r', b'\n'];

/// Name of the attachment that holds the rig file.
pub const RIG_ATTACHMENT_NAME: &str = "rig.toml";
/// Media type of the rig attachment.
pub const RIG_MEDIA_TYPE: &str = "application/toml";
/// Name of the metadata record written by this project.
pub const METADATA_NAME: &str = "lidar-georef";
/// Key of the rig file's text in the [`METADATA_NAME`] metadata record.
pub const METADATA_RIG_KEY: &str = "rig";

/// Largest decompressed chunk the reader accepts, bytes (a bound against
/// corrupt or hostile sizes; the writer's chunks are ~1 MiB).
pub const MAX_CHUNK_BYTES: u64 = 1 << 30;

/// How many problems a [`RecoveryReport`] keeps in full (the rest are counted).
const MAX_KEPT_PROBLEMS: usize = 16;

mod op {
    pub const HEADER: u8 = 0x01;
    pub const FOOTER: u8 = 0x02;
    pub const SCHEMA: u8 = 0x03;
    pub const CHANNEL: u8 = 0x04;
    pub const MESSAGE: u8 = 0x05;
    pub const CHUNK: u8 = 0x06;
    pub const ATTACHMENT: u8 = 0x09;
    pub const METADATA: u8 = 0x0C;
    pub const DATA_END: u8 = 0x0F;
}

// ---------------------------------------------------------------- streams

/// The streams of a session: DESIGN §6 raw channels (by topic) and ROS 2
/// bag channels (by schema name, CDR encoded, any topic).
#[derive(Debug, Clone, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum SessionStream {
    /// `/lidar/velodyne/data`: 1206-byte Velodyne data UDP payloads.
    VelodyneData,
    /// `/lidar/velodyne/position`: 512-byte Velodyne position UDP payloads.
    VelodynePosition,
    /// `/lidar/ibeo`: one Ibeo message, header included.
    Ibeo,
    /// `/imu/mip`: one MIP packet, sync bytes to checksum.
    Mip,
    /// `/gnss/sbp`: one SBP frame, preamble to CRC.
    Sbp,
    /// `/gnss/novatel`: one NovAtel binary or ASCII log.
    Novatel,
    /// `/gnss/nmea`: one NMEA sentence with its `\r\n`.
    Nmea,
    /// `velodyne_msgs/msg/VelodyneScan` in CDR (see [`ros2::VelodyneScan`]).
    Ros2VelodyneScan,
    /// `sensor_msgs/msg/Imu` in CDR (see [`ros2::Ros2Imu`]).
    Ros2Imu,
    /// `sensor_msgs/msg/NavSatFix` in CDR (see [`ros2::Ros2NavSatFix`]).
    Ros2NavSatFix,
    /// Any other channel, by topic.
    Other(String),
}

/// The DESIGN §6 channel of a raw stream: what the writer declares and the
/// reader recognises.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ChannelSpec {
    /// Channel topic.
    pub topic: &'static str,
    /// Channel message encoding.
    pub message_encoding: &'static str,
    /// Schema name (the schema's encoding and data are empty).
    pub schema_name: &'static str,
}

const RAW_CHANNELS: [(ChannelSpec, SessionStream); 7] = [
    (
        ChannelSpec {
            topic: "/lidar/velodyne/data",
            message_encoding: "velodyne-udp",
            schema_name: "velodyne.DataPacket",
        },
        SessionStream::VelodyneData,
    ),
    (
        ChannelSpec {
            topic: "/lidar/velodyne/position",
            message_encoding: "velodyne-udp",
            schema_name: "velodyne.PositionPacket",
        },
        SessionStream::VelodynePosition,
    ),
    (
        ChannelSpec {
            topic: "/lidar/ibeo",
            message_encoding: "ibeo",
            schema_name: "ibeo.Message",
        },
        SessionStream::Ibeo,
    ),
    (
        ChannelSpec {
            topic: "/imu/mip",
            message_encoding: "mip",
            schema_name: "mip.Packet",
        },
        SessionStream::Mip,
    ),
    (
        ChannelSpec {
            topic: "/gnss/sbp",
            message_encoding: "sbp",
            schema_name: "sbp.Frame",
        },
        SessionStream::Sbp,
    ),
    (
        ChannelSpec {
            topic: "/gnss/novatel",
            message_encoding: "novatel",
            schema_name: "novatel.Message",
        },
        SessionStream::Novatel,
    ),
    (
        ChannelSpec {
            topic: "/gnss/nmea",
            message_encoding: "nmea",
            schema_name: "nmea.Sentence",
        },
        SessionStream::Nmea,
    ),
];

impl SessionStream {
    /// Classifies a channel: a DESIGN §6 topic (whatever its encoding
    /// strings), else a CDR channel by its ROS 2 schema name, else `Other`.
    pub fn classify(topic: &str, message_encoding: &str, schema_name: &str) -> Self {
        if let Some((_, stream)) = RAW_CHANNELS.iter().find(|(spec, _)| spec.topic == topic) {
            return stream.clone();
        }
        if message_encoding == ros2::CDR_ENCODING {
            match schema_name {
                ros2::VELODYNE_SCAN_SCHEMA => return SessionStream::Ros2VelodyneScan,
                ros2::IMU_SCHEMA => return SessionStream::Ros2Imu,
                ros2::NAV_SAT_FIX_SCHEMA => return SessionStream::Ros2NavSatFix,
                _ => {}
            }
        }
        SessionStream::Other(topic.to_owned())
    }

    /// The DESIGN §6 channel of a raw stream; `None` for ROS 2 and other streams.
    pub fn channel_spec(&self) -> Option<ChannelSpec> {
        RAW_CHANNELS
            .iter()
            .find(|(_, stream)| stream == self)
            .map(|(spec, _)| *spec)
    }

    /// The seven raw streams of DESIGN §6, in table order.
    pub fn raw_streams() -> impl Iterator<Item = SessionStream> {
        RAW_CHANNELS.iter().map(|(_, stream)| stream.clone())
    }

    /// Short name (`velodyne-data`, `mip`, `ros2-imu`, or the topic for others).
    pub fn name(&self) -> &str {
        match self {
            SessionStream::VelodyneData => "velodyne-data",
            SessionStream::VelodynePosition => "velodyne-position",
            SessionStream::Ibeo => "ibeo",
            SessionStream::Mip => "mip",
            SessionStream::Sbp => "sbp",
            SessionStream::Novatel => "novatel",
            SessionStream::Nmea => "nmea",
            SessionStream::Ros2VelodyneScan => "ros2-velodyne-scan",
            SessionStream::Ros2Imu => "ros2-imu",
            SessionStream::Ros2NavSatFix => "ros2-navsatfix",
            SessionStream::Other(topic) => topic,
        }
    }
}

// ---------------------------------------------------------------- records

/// A channel of the file, with its schema's name and encoding.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChannelInfo {
    /// Channel id (unique in the file).
    pub id: u16,
    /// Topic.
    pub topic: String,
    /// Message encoding (`velodyne-udp`, `mip`, `cdr`, ...).
    pub message_encoding: String,
    /// Schema name (`velodyne.DataPacket`, `sensor_msgs/msg/Imu`, ...; empty without schema).
    pub schema_name: String,
    /// Schema encoding (`""` for raw streams, `ros2msg` for ROS 2).
    pub schema_encoding: String,
    /// Which stream this is.
    pub stream: SessionStream,
    /// The channel's metadata map.
    pub metadata: BTreeMap<String, String>,
}

/// One message, borrowed from the file or from the reader's chunk buffer.
#[derive(Debug, Clone, Copy)]
pub struct SessionMessage<'r> {
    /// Its channel.
    pub channel: &'r ChannelInfo,
    /// Sequence number given by the writer.
    pub sequence: u32,
    /// Host receive time, ns since the UNIX epoch (MCAP `log_time`).
    pub log_time_ns: u64,
    /// MCAP `publish_time`, ns (= `log_time_ns` in our sessions).
    pub publish_time_ns: u64,
    /// The message bytes (one datagram or framed device message; CDR for ROS 2).
    pub data: &'r [u8],
    /// Byte offset in the file of the message record, or of its chunk when compressed.
    pub file_offset: u64,
}

/// An attachment, borrowed from the file.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Attachment<'a> {
    /// Attachment name (e.g. `rig.toml`).
    pub name: &'a str,
    /// Media type (e.g. `application/toml`).
    pub media_type: &'a str,
    /// Time of the attachment, ns since the UNIX epoch.
    pub log_time_ns: u64,
    /// Creation time, ns since the UNIX epoch.
    pub create_time_ns: u64,
    /// Contents.
    pub data: &'a [u8],
    /// Byte offset of the record in the file.
    pub file_offset: u64,
}

/// A metadata record, borrowed from the file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Metadata<'a> {
    /// Record name (e.g. `lidar-georef`).
    pub name: &'a str,
    /// Key/value pairs in file order.
    pub entries: Vec<(&'a str, &'a str)>,
    /// Byte offset of the record in the file.
    pub file_offset: u64,
}

/// One chunk as read: where it is and what it holds.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ChunkInfo {
    /// Byte offset of the chunk record.
    pub file_offset: u64,
    /// Compression name (`lz4`, `zstd`, or `""` for none).
    pub compression: String,
    /// Compressed record bytes.
    pub compressed_bytes: u64,
    /// Uncompressed record bytes.
    pub uncompressed_bytes: u64,
    /// Earliest and latest message log time the chunk header declares, ns.
    pub message_time_range_ns: (u64, u64),
    /// The chunk could be read (CRC, decompression and records valid).
    pub readable: bool,
}

/// What a read pass met besides messages: completeness and recovery counts.
#[derive(Debug, Default)]
pub struct RecoveryReport {
    /// The file ends with a footer record and the closing magic (finished properly).
    pub complete: bool,
    /// A data-end record was seen (the data section was closed).
    pub data_end_seen: bool,
    /// Bytes that could not be read: the cut-off tail, skipped bad records
    /// and chunks (file bytes), and the rest of a chunk after a bad record
    /// inside it (counted in decompressed bytes).
    pub unreadable_bytes: u64,
    /// Byte offset where the file stops being readable (cut or unframeable), if it does.
    pub truncated_at: Option<u64>,
    /// Chunks skipped because their CRC, compression or inner records were bad.
    pub bad_chunks: u64,
    /// Messages on a channel id that no channel record declared (skipped).
    pub orphan_messages: u64,
    /// The first problems met, each naming its byte offset.
    pub problems: Vec<Error>,
    /// Problems met in all (kept or not).
    pub problem_count: u64,
}

impl RecoveryReport {
    fn problem(&mut self, e: Error) {
        self.problem_count += 1;
        if self.problems.len() < MAX_KEPT_PROBLEMS {
            self.problems.push(e);
        }
    }

    /// Whether the file read cleanly: complete, and nothing skipped.
    pub fn is_clean(&self) -> bool {
        self.complete
            && self.unreadable_bytes == 0
            && self.problem_count == 0
            && self.orphan_messages == 0
    }

    /// What was wrong with the file, in one line (the unreadable bytes,
    /// where it was cut, its first problem with its byte offset); `None`
    /// when it read cleanly. Every command that reads a session says this.
    pub fn damage(&self) -> Option<String> {
        if self.is_clean() {
            return None;
        }
        let mut text = format!(
            "MCAP file damaged: {} bytes unreadable",
            self.unreadable_bytes
        );
        if let Some(at) = self.truncated_at {
            text.push_str(&format!(", cut at byte {at}"));
        }
        if let Some(first) = self.problems.first() {
            text.push_str(&format!(" ({first})"));
        }
        Some(text)
    }
}

// ---------------------------------------------------------------- byte parsing

/// Cursor over one record's content; offsets are absolute file offsets.
struct Fields<'a> {
    bytes: &'a [u8],
    pos: usize,
    base: u64,
    what: &'static str,
}

impl<'a> Fields<'a> {
    fn new(bytes: &'a [u8], base: u64, what: &'static str) -> Self {
        Fields {
            bytes,
            pos: 0,
            base,
            what,
        }
    }

    fn offset(&self) -> u64 {
        self.base.saturating_add(self.pos as u64)
    }

    fn take(&mut self, n: u64) -> Result<&'a [u8]> {
        let available = self.bytes.len().saturating_sub(self.pos);
        match usize::try_from(n) {
            Ok(n) if n <= available => {
                let out = self.bytes.get(self.pos..self.pos + n).unwrap_or_default();
                self.pos += n;
                Ok(out)
            }
            _ => Err(Error::Truncated {
                what: self.what,
                offset: self.offset(),
                needed: usize::try_from(n).unwrap_or(usize::MAX),
                available,
            }),
        }
    }

    fn array<const N: usize>(&mut self) -> Result<[u8; N]> {
        let mut out = [0u8; N];
        out.copy_from_slice(self.take(N as u64)?);
        Ok(out)
    }

    fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.array()?))
    }

    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.array()?))
    }

    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.array()?))
    }

    fn string(&mut self) -> Result<&'a str> {
        let at = self.offset();
        let len = self.u32()?;
        let bytes = self.take(u64::from(len))?;
        std::str::from_utf8(bytes).map_err(|e| Error::Malformed {
            what: self.what,
            offset: at,
            reason: format!("string is not UTF-8: {e}"),
        })
    }

    /// A u32-length-prefixed byte array.
    fn bytes32(&mut self) -> Result<&'a [u8]> {
        let len = self.u32()?;
        self.take(u64::from(len))
    }

    /// A u64-length-prefixed byte array.
    fn bytes64(&mut self) -> Result<&'a [u8]> {
        let len = self.u64()?;
        self.take(len)
    }

    /// A `map<string, string>`: u32 byte length, then key/value string pairs.
    fn string_map(&mut self) -> Result<Vec<(&'a str, &'a str)>> {
        let at = self.offset();
        let body = self.bytes32()?;
        let mut inner = Fields::new(body, at.saturating_add(4), self.what);
        let mut entries = Vec::new();
        while inner.pos < body.len() {
            entries.push((inner.string()?, inner.string()?));
        }
        Ok(entries)
    }

    fn rest(&mut self) -> &'a [u8] {
        let out = self.bytes.get(self.pos..).unwrap_or_default();
        self.pos = self.bytes.len();
        out
    }
}

/// One framed record: opcode, content, and where it starts and ends.
struct RawRecord<'a> {
    opcode: u8,
    content: &'a [u8],
    /// Absolute offset of the opcode byte.
    offset: u64,
    /// Index just past the record in the slice it was read from.
    end: usize,
}

/// Frames the record at `pos` of `bytes` (`base` = file offset of `bytes[0]`).
fn frame_record<'a>(
    bytes: &'a [u8],
    pos: usize,
    base: u64,
    what: &'static str,
) -> Result<RawRecord<'a>> {
    let offset = base.saturating_add(pos as u64);
    let rest = bytes.get(pos..).unwrap_or_default();
    let Some((head, body)) = rest.split_first_chunk::<9>() else {
        return Err(Error::Truncated {
            what,
            offset,
            needed: 9,
            available: rest.len(),
        });
    };
    let len = u64::from_le_bytes([
        head[1], head[2], head[3], head[4], head[5], head[6], head[7], head[8],
    ]);
    match usize::try_from(len) {
        Ok(n) if n <= body.len() => Ok(RawRecord {
            opcode: head[0],
            content: body.get(..n).unwrap_or_default(),
            offset,
            end: pos + 9 + n,
        }),
        _ => Err(Error::Truncated {
            what,
            offset,
            needed: usize::try_from(len).unwrap_or(usize::MAX).saturating_add(9),
            available: rest.len(),
        }),
    }
}

/// CRC-32 (IEEE, reflected, as zlib and MCAP use): `crc32fast`, which
/// folds with carry-less multiplication where the CPU has it (about 10×
/// the table-driven speed; MCAP chunk checks were 9 % of a convert run).
fn crc32(data: &[u8]) -> u32 {
    crc32fast::hash(data)
}

// ---------------------------------------------------------------- reader

/// Where the messages being handed out come from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum ChunkSource {
    /// An uncompressed chunk: `start..end` of the file.
    File { start: usize, end: usize },
    /// The decompressed buffer.
    Buffer,
}

/// The chunk being walked.
#[derive(Debug, Clone, Copy)]
struct ChunkCursor {
    source: ChunkSource,
    /// Position in the chunk's records.
    pos: usize,
    /// File offset of the chunk record (for messages and errors).
    file_offset: u64,
    /// File offset of the chunk's records when uncompressed (for errors).
    records_offset: u64,
}

/// Where a found message lies (resolved to slices after the search).
struct Found {
    from_buffer: bool,
    start: usize,
    end: usize,
    channel_id: u16,
    sequence: u32,
    log_time_ns: u64,
    publish_time_ns: u64,
    file_offset: u64,
}

/// Reads a session (or any MCAP file) from memory, in file order, with recovery.
///
/// Call [`next_message`](Self::next_message) until it returns `None`; then
/// [`report`](Self::report) says whether the file was complete and what was
/// skipped. Attachments, metadata, channels and chunks met so far are
/// available at any time; [`SessionIndex::scan`] finds the attachments and
/// metadata without reading the messages.
pub struct SessionReader<'a> {
    bytes: &'a [u8],
    /// Position of the next top-level record.
    pos: usize,
    /// Decompressed records of the current compressed chunk (reused).
    buffer: Vec<u8>,
    chunk: Option<ChunkCursor>,
    channels: BTreeMap<u16, ChannelInfo>,
    schemas: BTreeMap<u16, (String, String)>,
    attachments: Vec<Attachment<'a>>,
    metadata: Vec<Metadata<'a>>,
    chunks: Vec<ChunkInfo>,
    report: RecoveryReport,
    done: bool,
    profile: &'a str,
    library: &'a str,
}

impl<'a> SessionReader<'a> {
    /// Starts reading a file: checks the leading magic and the header record.
    ///
    /// Fails only when the input is not MCAP at all (bad magic) or ends
    /// before its header; any later problem is recovered from.
    pub fn new(bytes: &'a [u8]) -> Result<Self> {
        let Some((magic, _)) = bytes.split_first_chunk::<8>() else {
            return Err(Error::Truncated {
                what: "MCAP magic",
                offset: 0,
                needed: 8,
                available: bytes.len(),
            });
        };
        if *magic != MAGIC {
            return Err(Error::BadMagic {
                what: "MCAP magic",
                offset: 0,
                found: u64::from_be_bytes(*magic),
            });
        }
        let header = frame_record(bytes, 8, 0, "MCAP header record")?;
        if header.opcode != op::HEADER {
            return Err(Error::Malformed {
                what: "MCAP header record",
                offset: 8,
                reason: format!(
                    "first record has opcode {:#04x}, not the header's 0x01",
                    header.opcode
                ),
            });
        }
        let mut fields = Fields::new(header.content, 17, "MCAP header record");
        let profile = fields.string()?;
        let library = fields.string()?;
        Ok(SessionReader {
            bytes,
            pos: header.end,
            buffer: Vec::new(),
            chunk: None,
            channels: BTreeMap::new(),
            schemas: BTreeMap::new(),
            attachments: Vec::new(),
            metadata: Vec::new(),
            chunks: Vec::new(),
            report: RecoveryReport::default(),
            done: false,
            profile,
            library,
        })
    }

    /// The header's profile (`""` for our sessions, `ros2` for rosbag2).
    pub fn profile(&self) -> &'a str {
        self.profile
    }

    /// The header's library string (the writing software).
    pub fn library(&self) -> &'a str {
        self.library
    }

    /// The next message in file order, or `None` at the end of what is readable.
    pub fn next_message(&mut self) -> Option<SessionMessage<'_>> {
        let found = self.find_next()?;
        let source = if found.from_buffer {
            self.buffer.as_slice()
        } else {
            self.bytes
        };
        let data = source.get(found.start..found.end)?;
        let channel = self.channels.get(&found.channel_id)?;
        Some(SessionMessage {
            channel,
            sequence: found.sequence,
            log_time_ns: found.log_time_ns,
            publish_time_ns: found.publish_time_ns,
            data,
            file_offset: found.file_offset,
        })
    }

    /// Reads to the end, calling `f` on every message; returns the report.
    pub fn for_each_message(mut self, mut f: impl FnMut(&SessionMessage<'_>)) -> RecoveryReport {
        while let Some(message) = self.next_message() {
            f(&message);
        }
        self.report
    }

    /// What the reading met so far (complete, unreadable bytes, problems).
    pub fn report(&self) -> &RecoveryReport {
        &self.report
    }

    /// The channels declared so far, by id.
    pub fn channels(&self) -> &BTreeMap<u16, ChannelInfo> {
        &self.channels
    }

    /// The attachments met so far, in file order.
    pub fn attachments(&self) -> &[Attachment<'a>] {
        &self.attachments
    }

    /// The metadata records met so far, in file order.
    pub fn metadata(&self) -> &[Metadata<'a>] {
        &self.metadata
    }

    /// The chunks met so far, in file order.
    pub fn chunks(&self) -> &[ChunkInfo] {
        &self.chunks
    }

    /// The rig file embedded in the session, if met so far (see [`rig_toml`]).
    pub fn rig_toml(&self) -> Option<&'a str> {
        rig_toml(&self.attachments, &self.metadata)
    }

    fn find_next(&mut self) -> Option<Found> {
        loop {
            if let Some(cursor) = self.chunk {
                match self.next_in_chunk(cursor) {
                    Ok(Some(found)) => return Some(found),
                    Ok(None) => self.chunk = None,
                    Err((e, lost)) => {
                        // A bad record inside a chunk: the rest of the chunk is lost.
                        self.chunk = None;
                        self.report.bad_chunks += 1;
                        self.report.unreadable_bytes += lost;
                        if let Some(info) = self.chunks.last_mut() {
                            info.readable = false;
                        }
                        self.report.problem(e);
                    }
                }
                continue;
            }
            if self.done {
                return None;
            }
            if let Some(found) = self.next_top_level() {
                return Some(found);
            }
        }
    }

    /// Reads one top-level record; returns a message when it is one.
    fn next_top_level(&mut self) -> Option<Found> {
        let bytes = self.bytes;
        let remaining = bytes.len().saturating_sub(self.pos);
        if remaining == 0 {
            self.stop_at(self.pos, None);
            return None;
        }
        // The closing magic after the footer.
        let record = match frame_record(bytes, self.pos, 0, "MCAP record") {
            Ok(r) => r,
            Err(e) => {
                self.stop_at(self.pos, Some(e));
                return None;
            }
        };
        self.pos = record.end;
        match self.top_level_record(&record) {
            Ok(found) => found,
            Err(e) => {
                if record.opcode == op::CHUNK {
                    // Framed but unreadable: skip it, go on with the next record.
                    self.report.bad_chunks += 1;
                    self.report.unreadable_bytes +=
                        (record.end as u64).saturating_sub(record.offset);
                    if let Some(info) = self
                        .chunks
                        .last_mut()
                        .filter(|c| c.file_offset == record.offset)
                    {
                        info.readable = false;
                    }
                    self.report.problem(e);
                } else {
                    // Other bad records lose only themselves, but are reported.
                    self.report.unreadable_bytes +=
                        (record.end as u64).saturating_sub(record.offset);
                    self.report.problem(e);
                }
                None
            }
        }
    }

    /// Ends the walk at `pos`: the rest of the file is unreadable.
    fn stop_at(&mut self, pos: usize, error: Option<Error>) {
        self.done = true;
        let rest = self.bytes.len().saturating_sub(pos) as u64;
        if rest > 0 {
            self.report.unreadable_bytes += rest;
            self.report.truncated_at = Some(pos as u64);
        }
        if let Some(e) = error {
            self.report.problem(e);
        }
    }

    fn top_level_record(&mut self, record: &RawRecord<'a>) -> Result<Option<Found>> {
        let content_offset = record.offset + 9;
        match record.opcode {
            op::MESSAGE => {
                let (found, _) = parse_message(record.content, content_offset, record.offset)?;
                let content_start = record.end - record.content.len();
                if let Some(found) = self.accept(found, false, record.offset, content_start) {
                    return Ok(Some(found));
                }
            }
            op::SCHEMA => self.schema(record.content, content_offset)?,
            op::CHANNEL => self.channel(record.content, content_offset)?,
            op::CHUNK => self.open_chunk(record)?,
            op::ATTACHMENT => {
                let attachment = parse_attachment(record.content, record.offset)?;
                self.attachments.push(attachment);
            }
            op::METADATA => {
                let mut f = Fields::new(record.content, content_offset, "MCAP metadata record");
                let name = f.string()?;
                let entries = f.string_map()?;
                self.metadata.push(Metadata {
                    name,
                    entries,
                    file_offset: record.offset,
                });
            }
            op::DATA_END => self.report.data_end_seen = true,
            op::FOOTER => {
                // A footer, then the closing magic, then nothing: a finished file.
                let after = self.bytes.get(record.end..).unwrap_or_default();
                self.done = true;
                if after == MAGIC {
                    self.report.complete = true;
                } else {
                    let e = Error::Malformed {
                        what: "MCAP footer",
                        offset: record.end as u64,
                        reason: format!(
                            "{} bytes after the footer are not the closing magic",
                            after.len()
                        ),
                    };
                    self.stop_at(record.end, Some(e));
                }
            }
            // Indexes, statistics, summary offsets, private records: not needed in a linear read.
            _ => {}
        }
        Ok(None)
    }

    /// Checks a message's channel; unknown channels are counted and skipped.
    fn accept(
        &mut self,
        found: Found,
        from_buffer: bool,
        record_offset: u64,
        base: usize,
    ) -> Option<Found> {
        if !self.channels.contains_key(&found.channel_id) {
            self.report.orphan_messages += 1;
            if self.report.orphan_messages == 1 {
                self.report.problem(Error::Malformed {
                    what: "MCAP message",
                    offset: record_offset,
                    reason: format!("channel id {} was never declared", found.channel_id),
                });
            }
            return None;
        }
        Some(Found {
            from_buffer,
            start: found.start + base,
            end: found.end + base,
            ..found
        })
    }

    fn schema(&mut self, content: &[u8], offset: u64) -> Result<()> {
        let mut f = Fields::new(content, offset, "MCAP schema record");
        let id = f.u16()?;
        let name = f.string()?;
        let encoding = f.string()?;
        f.bytes32()?;
        self.schemas
            .entry(id)
            .or_insert_with(|| (name.to_owned(), encoding.to_owned()));
        Ok(())
    }

    fn channel(&mut self, content: &[u8], offset: u64) -> Result<()> {
        let mut f = Fields::new(content, offset, "MCAP channel record");
        let id = f.u16()?;
        let schema_id = f.u16()?;
        let topic = f.string()?;
        let message_encoding = f.string()?;
        let metadata = f.string_map()?;
        if self.channels.contains_key(&id) {
            return Ok(());
        }
        let (schema_name, schema_encoding) = match self.schemas.get(&schema_id) {
            Some((name, encoding)) => (name.clone(), encoding.clone()),
            None => (String::new(), String::new()),
        };
        let stream = SessionStream::classify(topic, message_encoding, &schema_name);
        self.channels.insert(
            id,
            ChannelInfo {
                id,
                topic: topic.to_owned(),
                message_encoding: message_encoding.to_owned(),
                schema_name,
                schema_encoding,
                stream,
                metadata: metadata
                    .into_iter()
                    .map(|(k, v)| (k.to_owned(), v.to_owned()))
                    .collect(),
            },
        );
        Ok(())
    }

    fn open_chunk(&mut self, record: &RawRecord<'a>) -> Result<()> {
        let what = "MCAP chunk";
        let mut f = Fields::new(record.content, record.offset + 9, what);
        let start_ns = f.u64()?;
        let end_ns = f.u64()?;
        let uncompressed_size = f.u64()?;
        let uncompressed_crc = f.u32()?;
        let compression = f.string()?;
        let records_offset = f.offset() + 8;
        let records = f.bytes64()?;
        self.chunks.push(ChunkInfo {
            file_offset: record.offset,
            compression: compression.to_owned(),
            compressed_bytes: records.len() as u64,
            uncompressed_bytes: uncompressed_size,
            message_time_range_ns: (start_ns, end_ns),
            readable: false,
        });
        let source = match compression {
            "" => {
                if uncompressed_size != records.len() as u64 {
                    return Err(Error::Malformed {
                        what,
                        offset: record.offset,
                        reason: format!(
                            "uncompressed chunk holds {} bytes but declares {uncompressed_size}",
                            records.len()
                        ),
                    });
                }
                let start = usize::try_from(records_offset).unwrap_or(usize::MAX);
                ChunkSource::File {
                    start,
                    end: start.saturating_add(records.len()),
                }
            }
            "lz4" | "zstd" => {
                // The frame's own checksums only when no CRC covers the records.
                let verify = uncompressed_crc == 0;
                self.decompress(
                    compression,
                    records,
                    records_offset,
                    uncompressed_size,
                    record.offset,
                    verify,
                )?;
                ChunkSource::Buffer
            }
            other => {
                return Err(Error::Unsupported {
                    what,
                    offset: record.offset,
                    reason: format!("compression {other:?}"),
                });
            }
        };
        let data = match source {
            ChunkSource::File { start, end } => self.bytes.get(start..end).unwrap_or_default(),
            ChunkSource::Buffer => &self.buffer,
        };
        if uncompressed_crc != 0 {
            let computed = crc32(data);
            if computed != uncompressed_crc {
                return Err(Error::Checksum {
                    what,
                    offset: record.offset,
                    stored: uncompressed_crc,
                    computed,
                });
            }
        }
        if let Some(info) = self.chunks.last_mut() {
            info.readable = true;
        }
        self.chunk = Some(ChunkCursor {
            source,
            pos: 0,
            file_offset: record.offset,
            records_offset,
        });
        Ok(())
    }

    fn decompress(
        &mut self,
        compression: &str,
        compressed: &[u8],
        compressed_offset: u64,
        size: u64,
        offset: u64,
        verify_lz4_checksums: bool,
    ) -> Result<()> {
        let what = "MCAP chunk";
        if size > MAX_CHUNK_BYTES {
            return Err(Error::Unsupported {
                what,
                offset,
                reason: format!("chunk of {size} bytes uncompressed (limit {MAX_CHUNK_BYTES})"),
            });
        }
        let bad = |e: std::io::Error| Error::Malformed {
            what,
            offset,
            reason: format!("{compression}: {e}"),
        };
        // Reading through `take` grows the buffer only as data really decompresses.
        let limit = size.saturating_add(1);
        match compression {
            "lz4" => {
                // Block by block into the buffer (no frame-decoder copies),
                // at most the declared size.
                crate::lz4_frame::decompress_frames(
                    compressed,
                    compressed_offset,
                    size as usize,
                    verify_lz4_checksums,
                    &mut self.buffer,
                )?;
            }
            _ => {
                self.buffer.clear();
                let decoder = zstd::stream::read::Decoder::with_buffer(compressed).map_err(bad)?;
                decoder
                    .take(limit)
                    .read_to_end(&mut self.buffer)
                    .map_err(bad)?;
            }
        }
        if self.buffer.len() as u64 != size {
            return Err(Error::Malformed {
                what,
                offset,
                reason: format!(
                    "decompressed to {} bytes, header says {size}",
                    self.buffer.len()
                ),
            });
        }
        Ok(())
    }

    /// The next message of the open chunk (schemas and channels are taken in
    /// passing). On a bad record, returns the error and the chunk bytes lost.
    fn next_in_chunk(&mut self, cursor: ChunkCursor) -> Result<Option<Found>, (Error, u64)> {
        // The buffer is moved out while walking so records can update `self`.
        let buffer = std::mem::take(&mut self.buffer);
        let result = self.walk_chunk(cursor, &buffer);
        self.buffer = buffer;
        result
    }

    fn walk_chunk(
        &mut self,
        mut cursor: ChunkCursor,
        buffer: &[u8],
    ) -> Result<Option<Found>, (Error, u64)> {
        let bytes = self.bytes;
        let (data, base, from_buffer) = match cursor.source {
            ChunkSource::File { start, end } => {
                (bytes.get(start..end).unwrap_or_default(), start, false)
            }
            ChunkSource::Buffer => (buffer, 0, true),
        };
        while cursor.pos < data.len() {
            let lost = (data.len() - cursor.pos) as u64;
            let (record_pos, chunk_offset) = (cursor.pos, cursor.file_offset);
            // Inside an uncompressed chunk errors name file offsets; inside a
            // compressed one, the chunk and the position in its decompressed records.
            let located = |e: Error| {
                if from_buffer {
                    let reason =
                        format!("record at byte {record_pos} of the decompressed chunk: {e}");
                    (
                        Error::Malformed {
                            what: "MCAP chunk",
                            offset: chunk_offset,
                            reason,
                        },
                        lost,
                    )
                } else {
                    (e, lost)
                }
            };
            let record = frame_record(data, cursor.pos, cursor.records_offset, "MCAP chunk record")
                .map_err(located)?;
            cursor.pos = record.end;
            self.chunk = Some(cursor);
            let record_offset = if from_buffer {
                cursor.file_offset
            } else {
                record.offset
            };
            let content_offset = record.offset + 9;
            match record.opcode {
                op::MESSAGE => {
                    let (found, _) = parse_message(record.content, content_offset, record_offset)
                        .map_err(located)?;
                    let content_start = base + (record.end - record.content.len());
                    if let Some(found) =
                        self.accept(found, from_buffer, record_offset, content_start)
                    {
                        return Ok(Some(found));
                    }
                }
                op::SCHEMA => self
                    .schema(record.content, content_offset)
                    .map_err(located)?,
                op::CHANNEL => self
                    .channel(record.content, content_offset)
                    .map_err(located)?,
                _ => {}
            }
        }
        Ok(None)
    }
}

/// Parses a message record's content; the data range is relative to the content.
fn parse_message(content: &[u8], offset: u64, record_offset: u64) -> Result<(Found, usize)> {
    let mut f = Fields::new(content, offset, "MCAP message record");
    let channel_id = f.u16()?;
    let sequence = f.u32()?;
    let log_time_ns = f.u64()?;
    let publish_time_ns = f.u64()?;
    let start = f.pos;
    let data = f.rest();
    Ok((
        Found {
            from_buffer: false,
            start,
            end: start + data.len(),
            channel_id,
            sequence,
            log_time_ns,
            publish_time_ns,
            file_offset: record_offset,
        },
        data.len(),
    ))
}

fn parse_attachment(content: &[u8], record_offset: u64) -> Result<Attachment<'_>> {
    let mut f = Fields::new(content, record_offset + 9, "MCAP attachment record");
    let log_time_ns = f.u64()?;
    let create_time_ns = f.u64()?;
    let name = f.string()?;
    let media_type = f.string()?;
    let data = f.bytes64()?;
    let crc_at = f.offset();
    let stored = f.u32()?;
    if stored != 0 {
        let computed = crc32(
            content
                .get(..content.len().saturating_sub(4))
                .unwrap_or_default(),
        );
        if computed != stored {
            return Err(Error::Checksum {
                what: "MCAP attachment record",
                offset: crc_at,
                stored,
                computed,
            });
        }
    }
    Ok(Attachment {
        name,
        media_type,
        log_time_ns,
        create_time_ns,
        data,
        file_offset: record_offset,
    })
}

/// The rig file of a session: the `rig.toml` attachment, else the
/// `lidar-georef` metadata's `rig` entry (the last one written wins).
pub fn rig_toml<'a>(attachments: &[Attachment<'a>], metadata: &[Metadata<'a>]) -> Option<&'a str> {
    attachments
        .iter()
        .rev()
        .filter(|a| a.name == RIG_ATTACHMENT_NAME)
        .find_map(|a| std::str::from_utf8(a.data).ok())
        .or_else(|| {
            metadata
                .iter()
                .rev()
                .filter(|m| m.name == METADATA_NAME)
                .find_map(|m| {
                    m.entries
                        .iter()
                        .rev()
                        .find(|(k, _)| *k == METADATA_RIG_KEY)
                        .map(|(_, v)| *v)
                })
        })
}

// ---------------------------------------------------------------- index and summary

/// The top-level records of a file, found without decompressing any chunk:
/// attachments, metadata, chunk list, completeness.
#[derive(Debug)]
pub struct SessionIndex<'a> {
    /// Attachments in file order.
    pub attachments: Vec<Attachment<'a>>,
    /// Metadata records in file order.
    pub metadata: Vec<Metadata<'a>>,
    /// Chunk records (their CRCs are not checked by the scan: `readable` means framed).
    pub chunks: Vec<ChunkInfo>,
    /// Footer and closing magic present.
    pub complete: bool,
    /// Bytes after the last framed record (a cut tail), 0 when complete.
    pub unreadable_tail_bytes: u64,
}

impl<'a> SessionIndex<'a> {
    /// Walks the top-level records of `bytes` (a jump per record).
    pub fn scan(bytes: &'a [u8]) -> Result<Self> {
        let reader = SessionReader::new(bytes)?;
        let mut pos = reader.pos;
        let mut index = SessionIndex {
            attachments: Vec::new(),
            metadata: Vec::new(),
            chunks: Vec::new(),
            complete: false,
            unreadable_tail_bytes: 0,
        };
        loop {
            let Ok(record) = frame_record(bytes, pos, 0, "MCAP record") else {
                index.unreadable_tail_bytes = bytes.len().saturating_sub(pos) as u64;
                break;
            };
            pos = record.end;
            let content_offset = record.offset + 9;
            match record.opcode {
                op::ATTACHMENT => {
                    if let Ok(a) = parse_attachment(record.content, record.offset) {
                        index.attachments.push(a);
                    }
                }
                op::METADATA => {
                    let mut f = Fields::new(record.content, content_offset, "MCAP metadata record");
                    if let (Ok(name), Ok(entries)) = (f.string(), f.string_map()) {
                        index.metadata.push(Metadata {
                            name,
                            entries,
                            file_offset: record.offset,
                        });
                    }
                }
                op::CHUNK => {
                    let mut f = Fields::new(record.content, content_offset, "MCAP chunk");
                    let header = (|| -> Result<ChunkInfo> {
                        let start = f.u64()?;
                        let end = f.u64()?;
                        let uncompressed = f.u64()?;
                        f.u32()?;
                        let compression = f.string()?.to_owned();
                        let records = f.bytes64()?;
                        Ok(ChunkInfo {
                            file_offset: record.offset,
                            compression,
                            compressed_bytes: records.len() as u64,
                            uncompressed_bytes: uncompressed,
                            message_time_range_ns: (start, end),
                            readable: true,
                        })
                    })();
                    if let Ok(info) = header {
                        index.chunks.push(info);
                    }
                }
                op::FOOTER => {
                    let after = bytes.get(pos..).unwrap_or_default();
                    index.complete = after == MAGIC;
                    if !index.complete {
                        index.unreadable_tail_bytes = after.len() as u64;
                    }
                    break;
                }
                _ => {}
            }
        }
        Ok(index)
    }

    /// The embedded rig file (see [`rig_toml`]).
    pub fn rig_toml(&self) -> Option<&'a str> {
        rig_toml(&self.attachments, &self.metadata)
    }
}

/// Per-topic counts for `info`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct TopicSummary {
    /// The stream the channel classifies as.
    pub stream: SessionStream,
    /// Message encoding.
    pub message_encoding: String,
    /// Schema name.
    pub schema_name: String,
    /// Messages read.
    pub messages: u64,
    /// Message payload bytes read.
    pub bytes: u64,
    /// First and last log time, ns since the UNIX epoch.
    pub log_time_span_ns: Option<(u64, u64)>,
}

/// What `lidar-georef info` reports about a session file.
#[derive(Debug)]
pub struct SessionSummary {
    /// Header profile (`ros2` for rosbag2).
    pub profile: String,
    /// Header library (the writing software).
    pub library: String,
    /// File size, bytes.
    pub file_bytes: u64,
    /// Counts by topic.
    pub topics: BTreeMap<String, TopicSummary>,
    /// Earliest and latest log time over all messages, ns since the UNIX epoch.
    pub log_time_span_ns: Option<(u64, u64)>,
    /// Chunks by compression name (`none` for uncompressed).
    pub chunks_by_compression: BTreeMap<String, u64>,
    /// All chunks, with their sizes.
    pub chunks: Vec<ChunkInfo>,
    /// Attachment names (and media types).
    pub attachments: Vec<(String, String)>,
    /// Metadata record names.
    pub metadata: Vec<String>,
    /// The embedded rig file, if any.
    pub rig_toml: Option<String>,
    /// Completeness and recovery: `complete` false means recovered (e.g. after `kill -9`).
    pub recovery: RecoveryReport,
}

impl SessionSummary {
    /// Total messages read.
    pub fn total_messages(&self) -> u64 {
        self.topics.values().map(|t| t.messages).sum()
    }
}

/// Reads a whole file and summarises it (counts from the messages actually
/// read, not from the file's statistics record, so a recovered file is
/// described truthfully).
pub fn summarize(bytes: &[u8]) -> Result<SessionSummary> {
    let mut reader = SessionReader::new(bytes)?;
    let mut topics: BTreeMap<String, TopicSummary> = BTreeMap::new();
    let mut span: Option<(u64, u64)> = None;
    while let Some(m) = reader.next_message() {
        let t = m.log_time_ns;
        let entry = match topics.get_mut(&m.channel.topic) {
            Some(e) => e,
            None => topics
                .entry(m.channel.topic.clone())
                .or_insert_with(|| TopicSummary {
                    stream: m.channel.stream.clone(),
                    message_encoding: m.channel.message_encoding.clone(),
                    schema_name: m.channel.schema_name.clone(),
                    messages: 0,
                    bytes: 0,
                    log_time_span_ns: None,
                }),
        };
        entry.messages += 1;
        entry.bytes += m.data.len() as u64;
        let s = entry.log_time_span_ns.get_or_insert((t, t));
        *s = (s.0.min(t), s.1.max(t));
        let s = span.get_or_insert((t, t));
        *s = (s.0.min(t), s.1.max(t));
    }
    let mut chunks_by_compression = BTreeMap::new();
    for c in &reader.chunks {
        let name = if c.compression.is_empty() {
            "none".to_owned()
        } else {
            c.compression.clone()
        };
        *chunks_by_compression.entry(name).or_insert(0) += 1;
    }
    Ok(SessionSummary {
        profile: reader.profile.to_owned(),
        library: reader.library.to_owned(),
        file_bytes: bytes.len() as u64,
        topics,
        log_time_span_ns: span,
        chunks_by_compression,
        attachments: reader
            .attachments
            .iter()
            .map(|a| (a.name.to_owned(), a.media_type.to_owned()))
            .collect(),
        metadata: reader.metadata.iter().map(|m| m.name.to_owned()).collect(),
        rig_toml: reader.rig_toml().map(str::to_owned),
        chunks: std::mem::take(&mut reader.chunks),
        recovery: std::mem::take(&mut reader.report),
    })
}

// ---------------------------------------------------------------- writer

/// Chunk compression of a [`SessionWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ChunkCompression {
    /// LZ4 frames (fast; the default).
    #[default]
    Lz4,
    /// Zstandard (smaller, slower).
    Zstd,
    /// No compression.
    None,
}

/// Options of a [`SessionWriter`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct SessionWriterOptions {
    /// Chunk compression.
    pub compression: ChunkCompression,
    /// Uncompressed bytes after which a chunk is closed and written out
    /// (a `kill -9` loses at most the open chunk).
    pub chunk_size_bytes: u64,
}

impl Default for SessionWriterOptions {
    fn default() -> Self {
        SessionWriterOptions {
            compression: ChunkCompression::Lz4,
            chunk_size_bytes: 1 << 20,
        }
    }
}

/// Writes a DESIGN §6 session: one channel per raw stream, declared on its
/// first message, one MCAP message per datagram or framed device message.
pub struct SessionWriter<W: Write + Seek> {
    inner: Option<mcap::Writer<W>>,
    /// Channel id and next sequence number per raw stream (table order).
    channels: [Option<(u16, u32)>; RAW_CHANNELS.len()],
    messages: u64,
}

fn mcap_error(e: mcap::McapError) -> Error {
    match e {
        mcap::McapError::Io(e) => Error::Io(e),
        other => Error::Io(std::io::Error::other(other)),
    }
}

impl<W: Write + Seek> SessionWriter<W> {
    /// A writer with the default options (lz4 chunks of 1 MiB).
    pub fn new(writer: W) -> Result<Self> {
        Self::with_options(writer, SessionWriterOptions::default())
    }

    /// A writer with explicit options.
    pub fn with_options(writer: W, options: SessionWriterOptions) -> Result<Self> {
        let compression = match options.compression {
            ChunkCompression::Lz4 => Some(mcap::Compression::Lz4),
            ChunkCompression::Zstd => Some(mcap::Compression::Zstd),
            ChunkCompression::None => None,
        };
        let inner = mcap::WriteOptions::new()
            .compression(compression)
            .chunk_size(Some(options.chunk_size_bytes.max(1)))
            .profile("")
            .library(concat!("lidar-georef/", env!("CARGO_PKG_VERSION")))
            .create(writer)
            .map_err(mcap_error)?;
        Ok(SessionWriter {
            inner: Some(inner),
            channels: [None; RAW_CHANNELS.len()],
            messages: 0,
        })
    }

    fn writer(&mut self) -> Result<&mut mcap::Writer<W>> {
        self.inner.as_mut().ok_or_else(|| {
            Error::Io(std::io::Error::other(
                "MCAP session writer used after a failed finish",
            ))
        })
    }

    /// Declares a stream's schema and channel now (otherwise done on its first message).
    pub fn add_stream(&mut self, stream: &SessionStream) -> Result<u16> {
        let Some(index) = RAW_CHANNELS.iter().position(|(_, s)| s == stream) else {
            return Err(Error::Unsupported {
                what: "MCAP session writer",
                offset: 0,
                reason: format!("stream {} is not a raw DESIGN §6 stream", stream.name()),
            });
        };
        if let Some(Some((id, _))) = self.channels.get(index) {
            return Ok(*id);
        }
        let spec = RAW_CHANNELS[index].0;
        let writer = self.writer()?;
        let schema = writer
            .add_schema(spec.schema_name, "", &[])
            .map_err(mcap_error)?;
        let id = writer
            .add_channel(schema, spec.topic, spec.message_encoding, &BTreeMap::new())
            .map_err(mcap_error)?;
        self.channels[index] = Some((id, 0));
        Ok(id)
    }

    /// Writes one message of a raw stream, stamped with the host receive
    /// time (ns since the UNIX epoch; used as `log_time` and `publish_time`).
    pub fn write(
        &mut self,
        stream: &SessionStream,
        host_receive_ns: u64,
        data: &[u8],
    ) -> Result<()> {
        let channel_id = self.add_stream(stream)?;
        let index = RAW_CHANNELS
            .iter()
            .position(|(_, s)| s == stream)
            .unwrap_or_default();
        let sequence = match self.channels.get_mut(index) {
            Some(Some((_, seq))) => {
                let s = *seq;
                *seq = seq.wrapping_add(1);
                s
            }
            _ => 0,
        };
        let header = mcap::records::MessageHeader {
            channel_id,
            sequence,
            log_time: host_receive_ns,
            publish_time: host_receive_ns,
        };
        self.writer()?
            .write_to_known_channel(&header, data)
            .map_err(mcap_error)?;
        self.messages += 1;
        Ok(())
    }

    /// Embeds the rig file: attachment `rig.toml` (`application/toml`) and
    /// metadata `lidar-georef` → `rig`. `time_ns` is the attachment's time
    /// (ns since the UNIX epoch). Call it at the start, so a killed
    /// recording keeps its rig.
    pub fn attach_rig(&mut self, rig_toml: &str, time_ns: u64) -> Result<()> {
        let writer = self.writer()?;
        writer
            .attach(&mcap::Attachment {
                log_time: time_ns,
                create_time: time_ns,
                name: RIG_ATTACHMENT_NAME.to_owned(),
                media_type: RIG_MEDIA_TYPE.to_owned(),
                data: Cow::Borrowed(rig_toml.as_bytes()),
            })
            .map_err(mcap_error)?;
        let mut metadata = BTreeMap::new();
        metadata.insert(METADATA_RIG_KEY.to_owned(), rig_toml.to_owned());
        writer
            .write_metadata(&mcap::records::Metadata {
                name: METADATA_NAME.to_owned(),
                metadata,
            })
            .map_err(mcap_error)?;
        Ok(())
    }

    /// Closes the open chunk and flushes it to the underlying writer.
    pub fn flush(&mut self) -> Result<()> {
        self.writer()?.flush().map_err(mcap_error)
    }

    /// Messages written so far.
    pub fn message_count(&self) -> u64 {
        self.messages
    }

    /// Writes the last chunk, the summary and the footer; returns the writer.
    pub fn finish(mut self) -> Result<W> {
        let mut inner = self.inner.take().ok_or_else(|| {
            Error::Io(std::io::Error::other(
                "MCAP session writer already finished",
            ))
        })?;
        inner.finish().map_err(mcap_error)?;
        Ok(inner.into_inner())
    }
}

#[cfg(test)]
mod tests {
    use super::crc32;

    #[test]
    fn crc32_check_values() {
        // The CRC-32/ISO-HDLC check value, and lengths around the 8-byte blocks.
        assert_eq!(crc32(b"123456789"), 0xCBF4_3926);
        assert_eq!(crc32(b""), 0);
        assert_eq!(
            crc32(b"The quick brown fox jumps over the lazy dog"),
            0x414F_A339
        );
        let bitwise = |d: &[u8]| {
            let mut c = !0u32;
            for &b in d {
                c ^= u32::from(b);
                for _ in 0..8 {
                    c = if c & 1 != 0 {
                        0xEDB8_8320 ^ (c >> 1)
                    } else {
                        c >> 1
                    };
                }
            }
            !c
        };
        let data: Vec<u8> = (0..100u32).map(|i| (i * 37 + 11) as u8).collect();
        for n in 0..data.len() {
            assert_eq!(crc32(&data[..n]), bitwise(&data[..n]), "length {n}");
        }
    }
}
