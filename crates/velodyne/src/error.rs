//! The crate's one error type.

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong while viewing, decoding or configuring Velodyne data.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A UDP payload has the wrong size for its kind.
    #[error("{what}: {found} bytes, expected {expected}")]
    PacketSize {
        /// "data packet" or "position packet".
        what: &'static str,
        /// Required size.
        expected: usize,
        /// Size found.
        found: usize,
    },
    /// A firing block does not start with the upper-bank flag 0xFFEE.
    #[error("data packet: block {block} has flag {found:#06x}, expected 0xffee")]
    BlockFlag {
        /// Index of the block (0–11).
        block: usize,
        /// The two flag bytes as read (big-endian).
        found: u16,
    },
    /// A firing block's azimuth is beyond a full turn (above 36000 centidegrees).
    #[error("data packet: block {block} has azimuth {found}, beyond 36000 centidegrees")]
    Azimuth {
        /// Index of the block (0–11).
        block: usize,
        /// The azimuth read, centidegrees.
        found: u16,
    },
    /// A model name or product byte this crate does not know.
    #[error("unknown Velodyne model {0}")]
    UnknownModel(String),
    /// A packet does not fit the configured model (e.g. lasers beyond the calibration).
    #[error("packet does not fit the model: {0}")]
    ModelMismatch(String),
    /// A calibration file could not be parsed.
    #[error("calibration, line {line}: {reason}")]
    Calibration {
        /// One-based line number in the file (0 when not tied to a line).
        line: usize,
        /// What is wrong.
        reason: String,
    },
}
