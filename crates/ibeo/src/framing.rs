//! Cutting a byte stream into messages: find the magic word 0xAFFEC0C2,
//! check the header, take `24 + size` bytes, and resynchronise one byte at a
//! time after anything that is not a message, counting what was skipped.
//!
//! The protocol has no checksum, so a header is trusted when no magic word
//! occurs inside the payload it claims, or else when its size leads to the
//! next magic word or to the end of the input (a size that swallows the
//! next header is rejected, and the scan resumes one byte after it). The previous-size chain of `.idc` files is
//! checked and its breaks counted.
//!
//! [`MessageReader`] works on a whole input in memory (an `.idc` file, a
//! reassembled TCP stream); [`StreamFramer`] on a stream arriving in chunks
//! (live TCP). Both share one scan, so they cut the same bytes the same way.
//!
//! `sensors::framing::Resync` is single-start-byte and whole-slice only
//! (and private to `sensors`); this scan adds the chunked mode.

use crate::message::Message;
use crate::raw::{MAGIC_BYTES, MESSAGE_HEADER_SIZE};

/// The largest payload a header may declare, bytes (16 MiB); larger sizes
/// are taken for a corrupt header.
pub const MAX_PAYLOAD_SIZE: u32 = 16 << 20;

/// What the framer saw, so that nothing is dropped silently.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct FramingCounts {
    /// Messages handed out.
    pub messages: u64,
    /// Bytes skipped while looking for a magic word (noise, rejected headers).
    pub skipped_bytes: u64,
    /// Magic words whose header was rejected (size beyond [`MAX_PAYLOAD_SIZE`],
    /// or a size that swallows the next header).
    pub rejected_headers: u64,
    /// Bytes of an incomplete message at the end of the input (0 when clean).
    pub truncated_tail_bytes: u64,
    /// Headers whose previous-size field is neither 0 nor the previous payload size.
    pub previous_size_mismatches: u64,
}

impl FramingCounts {
    /// Adds another stream's counts to these.
    pub fn merge(&mut self, other: &FramingCounts) {
        self.messages += other.messages;
        self.skipped_bytes += other.skipped_bytes;
        self.rejected_headers += other.rejected_headers;
        self.truncated_tail_bytes += other.truncated_tail_bytes;
        self.previous_size_mismatches += other.previous_size_mismatches;
    }
}

/// Position of the next magic word at or after `from`.
fn find_magic(buf: &[u8], from: usize) -> Option<usize> {
    let rest = buf.get(from..)?;
    let mut i = 0;
    while let Some(k) = rest.get(i..)?.iter().position(|&b| b == MAGIC_BYTES[0]) {
        let at = i + k;
        if rest.get(at..at + 4)? == MAGIC_BYTES {
            return Some(from + at);
        }
        i = at + 1;
    }
    None
}

enum Candidate {
    Accept(usize),
    Reject,
    Incomplete,
}

/// Judges the header at `k` (where a magic word is). The verdict depends
/// only on the bytes from `k` to 4 bytes past the message's end, so a
/// stream cut into chunks is judged as the whole input is.
fn candidate(buf: &[u8], k: usize, at_eof: bool) -> Candidate {
    let Some(size) = buf
        .get(k + 8..k + 12)
        .and_then(|s| <[u8; 4]>::try_from(s).ok())
        .map(u32::from_be_bytes)
    else {
        return Candidate::Incomplete;
    };
    if buf.len() - k < MESSAGE_HEADER_SIZE {
        return Candidate::Incomplete;
    }
    if size > MAX_PAYLOAD_SIZE {
        return Candidate::Reject;
    }
    let len = MESSAGE_HEADER_SIZE + size as usize;
    let end = k + len;
    if end > buf.len() {
        return Candidate::Incomplete;
    }
    // A payload without a magic word inside is taken as it stands; one with
    // a magic word inside may have swallowed the next header, so its size
    // must lead to a magic word (or to the end of the input).
    if find_magic(&buf[..end], k + MESSAGE_HEADER_SIZE).is_none() {
        return Candidate::Accept(len);
    }
    match buf.get(end..end + 4) {
        Some(next) if next == MAGIC_BYTES => Candidate::Accept(len),
        Some(_) => Candidate::Reject,
        None if at_eof => Candidate::Accept(len),
        None => Candidate::Incomplete,
    }
}

/// The scan state both framers share.
#[derive(Debug, Clone, Default)]
struct Scanner {
    pos: usize,
    /// End of the last message (bytes before it are accounted for).
    skip_start: usize,
    /// The first incomplete message since the last message (end-of-input mode).
    tail_start: Option<usize>,
    last_size: Option<u32>,
    counts: FramingCounts,
}

enum Step {
    Message(usize, usize),
    NeedMore,
    End,
}

impl Scanner {
    fn step(&mut self, buf: &[u8], at_eof: bool) -> Step {
        loop {
            let Some(k) = find_magic(buf, self.pos) else {
                if at_eof {
                    self.pos = buf.len();
                    return Step::End;
                }
                // Keep the last 3 bytes: they may begin a magic word.
                self.pos = self.pos.max(buf.len().saturating_sub(3));
                return Step::NeedMore;
            };
            self.pos = k;
            match candidate(buf, k, at_eof) {
                Candidate::Accept(len) => {
                    self.counts.skipped_bytes += (k - self.skip_start) as u64;
                    self.counts.messages += 1;
                    self.tail_start = None;
                    self.pos = k + len;
                    self.skip_start = self.pos;
                    let size = (len - MESSAGE_HEADER_SIZE) as u32;
                    let prev = buf
                        .get(k + 4..k + 8)
                        .and_then(|s| <[u8; 4]>::try_from(s).ok())
                        .map_or(0, u32::from_be_bytes);
                    if prev != 0 && self.last_size.is_some_and(|s| s != prev) {
                        self.counts.previous_size_mismatches += 1;
                    }
                    self.last_size = Some(size);
                    return Step::Message(k, len);
                }
                Candidate::Reject => {
                    self.counts.rejected_headers += 1;
                    self.pos = k + 1;
                }
                Candidate::Incomplete if at_eof => {
                    self.tail_start.get_or_insert(k);
                    self.pos = k + 1;
                }
                Candidate::Incomplete => return Step::NeedMore,
            }
        }
    }

    /// End-of-input accounting of the bytes after the last message.
    fn finish(&mut self, len: usize) {
        match self.tail_start.take() {
            Some(t) if t >= self.skip_start => {
                self.counts.skipped_bytes += (t - self.skip_start) as u64;
                self.counts.truncated_tail_bytes += (len - t) as u64;
            }
            _ => self.counts.skipped_bytes += len.saturating_sub(self.skip_start) as u64,
        }
        self.skip_start = len;
        self.pos = len;
    }
}

/// The messages of an input held in memory (an `.idc` file, a reassembled
/// stream), in order, borrowing from it.
///
/// ```
/// let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
///     "/../../tests/fixtures/ibeo/ldmrs_scan_2202_139pts.idc")).unwrap();
/// let mut noisy = vec![0x55; 7];
/// noisy.extend_from_slice(&bytes);
/// let mut reader = ibeo::MessageReader::new(&noisy);
/// let msg = reader.next().unwrap();
/// assert_eq!((msg.offset(), msg.data_type()), (7, 0x2202));
/// assert!(reader.next().is_none());
/// assert_eq!(reader.counts().skipped_bytes, 7);
/// ```
#[derive(Debug, Clone)]
pub struct MessageReader<'a> {
    bytes: &'a [u8],
    scanner: Scanner,
    done: bool,
}

impl<'a> MessageReader<'a> {
    /// A reader from the start of `bytes`.
    pub fn new(bytes: &'a [u8]) -> Self {
        MessageReader {
            bytes,
            scanner: Scanner::default(),
            done: false,
        }
    }

    /// Counts so far (final once the iterator returned `None`).
    pub fn counts(&self) -> FramingCounts {
        self.scanner.counts
    }

    /// Byte offset reached (end of the last message handed out).
    pub fn position(&self) -> usize {
        self.scanner.pos
    }
}

impl<'a> Iterator for MessageReader<'a> {
    type Item = Message<'a>;

    fn next(&mut self) -> Option<Message<'a>> {
        if self.done {
            return None;
        }
        loop {
            match self.scanner.step(self.bytes, true) {
                Step::Message(k, len) => {
                    if let Ok(m) = Message::parse(&self.bytes[k..k + len], k as u64) {
                        return Some(m);
                    }
                }
                Step::NeedMore | Step::End => {
                    self.scanner.finish(self.bytes.len());
                    self.done = true;
                    return None;
                }
            }
        }
    }
}

/// A framer for a stream arriving in chunks (live TCP): push bytes as they
/// come, take the complete messages out. Offsets are stream offsets (bytes
/// since the first push).
///
/// A header whose message has not fully arrived holds the scan until it
/// has (at most [`MAX_PAYLOAD_SIZE`] bytes later). At the end of the stream
/// call [`StreamFramer::finish`] and take the last messages: it then cuts
/// exactly what [`MessageReader`] cuts from the whole stream.
///
/// ```
/// let bytes = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"),
///     "/../../tests/fixtures/ibeo/ldmrs_scan_2202_139pts.idc")).unwrap();
/// let mut framer = ibeo::StreamFramer::new();
/// let mut scans = 0;
/// for chunk in bytes.chunks(100) {
///     framer.push(chunk);
///     while let Some(msg) = framer.next_message() {
///         scans += usize::from(msg.scan().unwrap().scan_number() == 936);
///     }
/// }
/// framer.finish();
/// assert!(framer.next_message().is_none());
/// assert_eq!(scans, 1);
/// assert_eq!(framer.counts().messages, 1);
/// ```
#[derive(Debug, Clone, Default)]
pub struct StreamFramer {
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    base: u64,
    scanner: Scanner,
    /// No more bytes will come.
    ended: bool,
    /// The end-of-stream accounting is done.
    done: bool,
}

impl StreamFramer {
    /// An empty framer.
    pub fn new() -> Self {
        StreamFramer::default()
    }

    /// Appends the next bytes of the stream (ignored after [`StreamFramer::finish`]).
    pub fn push(&mut self, chunk: &[u8]) {
        if self.ended {
            return;
        }
        self.compact();
        self.buf.extend_from_slice(chunk);
    }

    /// The next complete message, if one is buffered.
    pub fn next_message(&mut self) -> Option<Message<'_>> {
        if self.done {
            return None;
        }
        loop {
            match self.scanner.step(&self.buf, self.ended) {
                Step::Message(k, len) => {
                    let bytes = &self.buf[k..k + len];
                    if let Ok(m) = Message::parse(bytes, self.base + k as u64) {
                        return Some(m);
                    }
                }
                Step::NeedMore => return None,
                Step::End => {
                    self.scanner.finish(self.buf.len());
                    self.done = true;
                    return None;
                }
            }
        }
    }

    /// Bytes buffered and not yet handed out.
    pub fn buffered(&self) -> usize {
        self.buf.len() - self.scanner.pos.min(self.buf.len())
    }

    /// Counts so far (final once [`StreamFramer::next_message`] returned
    /// `None` after [`StreamFramer::finish`]).
    pub fn counts(&self) -> FramingCounts {
        self.scanner.counts
    }

    /// Ends the stream: no more bytes come. Messages still buffered (behind
    /// a header that will now never complete) are handed out by
    /// [`StreamFramer::next_message`]; what is left counts as a truncated
    /// tail (from an incomplete message) or as skipped.
    pub fn finish(&mut self) {
        self.ended = true;
    }

    /// Drops the bytes before the scan position, accounting skipped ones.
    fn compact(&mut self) {
        let pos = self.scanner.pos.min(self.buf.len());
        if pos == 0 {
            return;
        }
        let s = &mut self.scanner;
        s.counts.skipped_bytes += pos.saturating_sub(s.skip_start) as u64;
        self.buf.drain(..pos);
        self.base += pos as u64;
        s.pos = 0;
        s.skip_start = 0;
        s.tail_start = None;
    }
}
