//! The crate's one error type.
//!
//! Every variant names where in the input it arose (a byte offset from the
//! start of the stream, or a record index); the caller adds the file name.

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong while reading or writing a container or device stream.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The input ends inside a structure.
    #[error("{what}: truncated at byte {offset}: {needed} bytes needed, {available} available")]
    Truncated {
        /// What was being read (e.g. "pcap record header", "MIP packet").
        what: &'static str,
        /// Byte offset of the structure's start.
        offset: u64,
        /// Bytes the structure needs.
        needed: usize,
        /// Bytes that were left.
        available: usize,
    },
    /// A checksum or CRC does not match.
    #[error("{what}: bad checksum at byte {offset}: stored {stored:#x}, computed {computed:#x}")]
    Checksum {
        /// What was checked (e.g. "SBP frame").
        what: &'static str,
        /// Byte offset of the frame's start.
        offset: u64,
        /// Checksum stored in the input.
        stored: u32,
        /// Checksum computed over the input.
        computed: u32,
    },
    /// A magic number or sync word is not what the format requires.
    #[error("{what}: bad magic at byte {offset}: found {found:#x}")]
    BadMagic {
        /// What was expected (e.g. "pcap file header").
        what: &'static str,
        /// Byte offset of the magic.
        offset: u64,
        /// The value found.
        found: u64,
    },
    /// A structure is well framed but its contents are invalid.
    #[error("{what}: malformed at byte {offset}: {reason}")]
    Malformed {
        /// What was being decoded.
        what: &'static str,
        /// Byte offset of the structure's start.
        offset: u64,
        /// Why it is invalid.
        reason: String,
    },
    /// A valid structure of a kind this crate does not handle.
    #[error("{what}: unsupported at byte {offset}: {reason}")]
    Unsupported {
        /// What was being decoded.
        what: &'static str,
        /// Byte offset of the structure's start.
        offset: u64,
        /// What is unsupported (e.g. "link type 147").
        reason: String,
    },
    /// A text record (NMEA sentence, CSV row, ASCII log) could not be parsed.
    #[error("{what}: record {record} (byte {offset}): {reason}")]
    Record {
        /// What was being parsed (e.g. "CSV trajectory").
        what: &'static str,
        /// Zero-based record index (line or message number).
        record: u64,
        /// Byte offset of the record's start.
        offset: u64,
        /// Why it failed.
        reason: String,
    },
    /// The content matches no format this crate knows.
    #[error("unrecognised format: {reason}")]
    UnknownFormat {
        /// What was seen.
        reason: String,
    },
    /// An I/O error from the underlying reader or writer.
    #[error("I/O error: {0}")]
    Io(#[from] std::io::Error),
}

impl Error {
    /// Byte offset in the input where the error arose, when known.
    pub fn offset(&self) -> Option<u64> {
        match self {
            Error::Truncated { offset, .. }
            | Error::Checksum { offset, .. }
            | Error::BadMagic { offset, .. }
            | Error::Malformed { offset, .. }
            | Error::Unsupported { offset, .. }
            | Error::Record { offset, .. } => Some(*offset),
            Error::UnknownFormat { .. } | Error::Io(_) => None,
        }
    }
}
