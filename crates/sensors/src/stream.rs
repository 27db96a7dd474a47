//! Incremental framing of a device byte stream that arrives in arbitrary
//! pieces (serial reads, TCP segments): [`StreamFramer`] keeps the bytes of
//! a frame that a read split, and hands out each complete frame once, byte
//! for byte, using the protocols' own whole-stream framers
//! ([`crate::mip::MipFramer`], [`crate::sbp::SbpFramer`],
//! [`crate::nmea::Framer`], [`crate::novatel::Framer`]) on its buffer.
//!
//! Cutting a stream into pieces anywhere gives the same frames as framing
//! the whole stream at once; the counts ([`FramingStats`]) are those of the
//! bytes settled so far (bytes still waiting for the rest of a frame are
//! [`StreamFramer::pending_bytes`]).
//!
//! ```
//! use sensors::stream::{DeviceProtocol, StreamFramer};
//! let mut a = Vec::new();
//! sensors::nmea::finish_sentence("GPGGA,120000.00,,,,,0,00,,,M,,M,,", &mut a);
//! let mut framer = StreamFramer::new(DeviceProtocol::Nmea);
//! let mut frames: Vec<Vec<u8>> = Vec::new();
//! // A read that splits the sentence, then the rest.
//! framer.push(&a[..10], |f| frames.push(f.to_vec()));
//! assert!(frames.is_empty());
//! framer.push(&a[10..], |f| frames.push(f.to_vec()));
//! assert_eq!(frames, vec![a.clone()]);
//! assert_eq!(framer.stats().frames, 1);
//! ```

use crate::mcap::SessionStream;
use crate::stats::FramingStats;

/// The framed device protocols of a serial or TCP stream.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum DeviceProtocol {
    /// LORD MicroStrain MIP packets.
    Mip,
    /// Swift Navigation SBP frames.
    Sbp,
    /// NMEA 0183 sentences.
    Nmea,
    /// NovAtel binary and ASCII logs.
    Novatel,
}

impl DeviceProtocol {
    /// The DESIGN §6 session stream its frames are recorded on.
    pub fn session_stream(self) -> SessionStream {
        match self {
            DeviceProtocol::Mip => SessionStream::Mip,
            DeviceProtocol::Sbp => SessionStream::Sbp,
            DeviceProtocol::Nmea => SessionStream::Nmea,
            DeviceProtocol::Novatel => SessionStream::Novatel,
        }
    }

    /// Short name (`mip`, `sbp`, `nmea`, `novatel`).
    pub fn name(self) -> &'static str {
        match self {
            DeviceProtocol::Mip => "mip",
            DeviceProtocol::Sbp => "sbp",
            DeviceProtocol::Nmea => "nmea",
            DeviceProtocol::Novatel => "novatel",
        }
    }
}

/// Largest number of bytes kept while waiting for the rest of a frame; a
/// pending candidate longer than this (noise that looks like a huge NovAtel
/// header) is given up and counted as skipped. Bytes.
pub const MAX_PENDING_BYTES: usize = 1 << 17;

/// One frame found in the buffer: where, how long, and the counts right after it.
#[derive(Debug, Clone, Copy)]
struct Found {
    start: usize,
    len: usize,
    /// The frame is text and its line end may still be coming.
    may_grow: bool,
    stats_after: FramingStats,
}

/// Cuts a byte stream that arrives in pieces into frames of one protocol.
#[derive(Debug, Clone)]
pub struct StreamFramer {
    protocol: DeviceProtocol,
    buffer: Vec<u8>,
    found: Vec<Found>,
    stats: FramingStats,
}

impl StreamFramer {
    /// A framer with an empty buffer.
    pub fn new(protocol: DeviceProtocol) -> Self {
        StreamFramer {
            protocol,
            buffer: Vec::with_capacity(4096),
            found: Vec::new(),
            stats: FramingStats::default(),
        }
    }

    /// The protocol framed.
    pub fn protocol(&self) -> DeviceProtocol {
        self.protocol
    }

    /// Counts of the settled bytes: frames handed out, bad checksums,
    /// skipped bytes (`truncated_tail_bytes` is only set by [`Self::finish`]).
    pub fn stats(&self) -> FramingStats {
        self.stats
    }

    /// Bytes kept for a frame not yet complete.
    pub fn pending_bytes(&self) -> usize {
        self.buffer.len()
    }

    /// Adds the bytes of one read and calls `emit` with every frame now
    /// complete, in stream order (sync bytes to checksum, NMEA and ASCII
    /// logs with their line end).
    pub fn push(&mut self, bytes: &[u8], emit: impl FnMut(&[u8])) {
        self.buffer.extend_from_slice(bytes);
        self.scan(false, emit);
    }

    /// Hands out a text frame held back for a line end that did not come
    /// (call when the stream has been idle for a while). Binary frames are
    /// never held back.
    pub fn flush_idle(&mut self, emit: impl FnMut(&[u8])) {
        self.scan(true, emit);
    }

    /// The end of the stream: hands out what is complete and counts the
    /// rest as a truncated tail.
    pub fn finish(&mut self, emit: impl FnMut(&[u8])) {
        self.scan(true, emit);
        self.stats.truncated_tail_bytes += self.buffer.len() as u64;
        self.buffer.clear();
    }

    fn scan(&mut self, at_end: bool, mut emit: impl FnMut(&[u8])) {
        self.found.clear();
        let (stats_at_end, tail) = frame_all(self.protocol, &self.buffer, at_end, &mut self.found);
        let len = self.buffer.len();
        // A text frame right at the end may still get its `\r\n`.
        let mut keep_from = len - tail.min(len);
        let mut settled = stats_at_end;
        settled.truncated_tail_bytes = 0;
        if !at_end
            && let Some(last) = self.found.last()
            && last.may_grow
            && len - (last.start + last.len) < 2
        {
            keep_from = last.start;
            settled = last.stats_after;
            settled.frames -= 1;
            settled.truncated_tail_bytes = 0;
            self.found.pop();
        }
        if len - keep_from > MAX_PENDING_BYTES {
            // Give up on a candidate that never completes.
            settled.skipped_bytes += (len - keep_from) as u64;
            keep_from = len;
        }
        for f in &self.found {
            if let Some(frame) = self.buffer.get(f.start..f.start + f.len) {
                emit(frame);
            }
        }
        self.stats.merge(&settled);
        self.buffer.drain(..keep_from);
    }
}

/// Frames the whole buffer; returns the final counts and the length of the
/// truncated tail (bytes of an incomplete frame at the end). Before the end
/// of the stream (`at_end` false) the scan stops at the first incomplete
/// frame, so that no frame is looked for inside one that is still arriving.
fn frame_all(
    protocol: DeviceProtocol,
    data: &[u8],
    at_end: bool,
    found: &mut Vec<Found>,
) -> (FramingStats, usize) {
    let stats = match protocol {
        DeviceProtocol::Mip => {
            let mut framer = if at_end {
                crate::mip::MipFramer::new(data)
            } else {
                crate::mip::MipFramer::incremental(data)
            };
            while let Some(p) = framer.next() {
                found.push(Found {
                    start: p.offset() as usize,
                    len: p.as_bytes().len(),
                    may_grow: false,
                    stats_after: framer.stats(),
                });
            }
            framer.stats()
        }
        DeviceProtocol::Sbp => {
            let mut framer = if at_end {
                crate::sbp::SbpFramer::new(data)
            } else {
                crate::sbp::SbpFramer::incremental(data)
            };
            while let Some(f) = framer.next() {
                found.push(Found {
                    start: f.offset() as usize,
                    len: f.as_bytes().len(),
                    may_grow: false,
                    stats_after: framer.stats(),
                });
            }
            framer.stats()
        }
        DeviceProtocol::Nmea => {
            let mut framer = if at_end {
                crate::nmea::Framer::new(data)
            } else {
                crate::nmea::Framer::incremental(data)
            };
            while let Some(s) = framer.next() {
                found.push(Found {
                    start: s.offset as usize,
                    len: s.raw.len(),
                    may_grow: !s.raw.ends_with(b"\n"),
                    stats_after: framer.stats(),
                });
            }
            framer.stats()
        }
        DeviceProtocol::Novatel => {
            let mut framer = if at_end {
                crate::novatel::Framer::new(data)
            } else {
                crate::novatel::Framer::incremental(data)
            };
            while let Some(m) = framer.next() {
                found.push(Found {
                    start: m.offset as usize,
                    len: m.raw.len(),
                    may_grow: m.raw.first() == Some(&b'#') && !m.raw.ends_with(b"\n"),
                    stats_after: framer.stats(),
                });
            }
            framer.stats()
        }
    };
    (stats, stats.truncated_tail_bytes as usize)
}
