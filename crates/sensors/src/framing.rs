//! The resynchronising scan shared by the framers: [`seek_sync`] for the
//! binary ones (MIP, SBP), and [`Resync`] for the text-and-binary ones (NMEA,
//! NovAtel): find a start byte, ask the protocol what is there, and keep the
//! byte accounting of [`FramingStats`] (frames, bad checksums, skipped bytes,
//! a truncated tail) in one place.

use crate::stats::FramingStats;

/// What a protocol's parser finds at a start byte.
pub(crate) enum Candidate<F> {
    /// A valid frame of this many bytes.
    Frame(F, usize),
    /// A complete frame whose checksum does not match.
    BadChecksum,
    /// A frame that the input ends inside of.
    Incomplete,
    /// Not a frame at all (a stray start byte).
    NotAFrame,
}

/// A scan over a whole stream, one start byte at a time.
#[derive(Debug, Clone)]
pub(crate) struct Resync<'a> {
    bytes: &'a [u8],
    pos: usize,
    /// Where the bytes not yet counted as skipped begin (end of the last frame).
    skip_start: usize,
    /// The first incomplete frame since the last frame, if any.
    tail_start: Option<usize>,
    stats: FramingStats,
    done: bool,
    /// Stop at the first incomplete frame (more bytes are coming).
    incremental: bool,
}

impl<'a> Resync<'a> {
    /// A scan from the start of `bytes`.
    pub(crate) fn new(bytes: &'a [u8]) -> Self {
        Resync {
            bytes,
            pos: 0,
            skip_start: 0,
            tail_start: None,
            stats: FramingStats::default(),
            done: false,
            incremental: false,
        }
    }

    /// A scan of bytes that more will follow: it stops at the first
    /// incomplete frame (the tail), rather than looking for frames inside it.
    pub(crate) fn incremental(bytes: &'a [u8]) -> Self {
        Resync {
            incremental: true,
            ..Resync::new(bytes)
        }
    }

    /// Counts so far (final once [`Resync::next_frame`] returned `None`).
    pub(crate) fn stats(&self) -> FramingStats {
        self.stats
    }

    /// The next valid frame: from each start byte (`is_start`) on, `parse`
    /// is given the whole input, the position and the frames found so far;
    /// after anything but a frame the scan moves on by one byte. At the end
    /// the bytes after the last frame are counted as skipped, or as a
    /// truncated tail from the first incomplete frame on.
    pub(crate) fn next_frame<F>(
        &mut self,
        is_start: impl Fn(u8) -> bool,
        mut parse: impl FnMut(&'a [u8], usize, u64) -> Candidate<F>,
    ) -> Option<F> {
        while self.pos < self.bytes.len() {
            let Some(found) = self.bytes[self.pos..].iter().position(|&b| is_start(b)) else {
                self.pos = self.bytes.len();
                break;
            };
            self.pos += found;
            match parse(self.bytes, self.pos, self.stats.frames) {
                Candidate::Frame(frame, len) => {
                    self.tail_start = None;
                    self.stats.skipped_bytes += (self.pos - self.skip_start) as u64;
                    self.stats.frames += 1;
                    self.pos += len;
                    self.skip_start = self.pos;
                    return Some(frame);
                }
                Candidate::BadChecksum => {
                    self.stats.bad_checksums += 1;
                    self.pos += 1;
                }
                Candidate::Incomplete => {
                    self.tail_start.get_or_insert(self.pos);
                    if self.incremental {
                        self.pos = self.bytes.len();
                        break;
                    }
                    self.pos += 1;
                }
                Candidate::NotAFrame => self.pos += 1,
            }
        }
        if !self.done {
            self.done = true;
            let len = self.bytes.len();
            match self.tail_start {
                Some(t) if t >= self.skip_start => {
                    self.stats.skipped_bytes += (t - self.skip_start) as u64;
                    self.stats.truncated_tail_bytes += (len - t) as u64;
                }
                _ => self.stats.skipped_bytes += len.saturating_sub(self.skip_start) as u64,
            }
        }
        None
    }
}

/// Moves `pos` to the next `sync` byte of `data`, counting the bytes passed
/// over as skipped; `false` (with `pos` at the end) when there is none.
pub(crate) fn seek_sync(data: &[u8], pos: &mut usize, sync: u8, stats: &mut FramingStats) -> bool {
    match data
        .get(*pos..)
        .and_then(|rest| rest.iter().position(|&b| b == sync))
    {
        Some(k) => {
            stats.skipped_bytes += k as u64;
            *pos += k;
            true
        }
        None => {
            stats.skipped_bytes += data.len().saturating_sub(*pos) as u64;
            *pos = data.len();
            false
        }
    }
}
