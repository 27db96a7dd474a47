//! The crate's one error type.

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// Why a chunk could not be encoded.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The records do not split into whole records of the encoder's length.
    #[error("{len} bytes of records are not a whole number of {record_len}-byte records")]
    PartialRecord {
        /// Bytes handed to the encoder.
        len: usize,
        /// Bytes per record (30 + extra bytes).
        record_len: usize,
    },
    /// A chunk holds at least one point.
    #[error("a LASzip chunk holds at least one point")]
    EmptyChunk,
    /// A chunk's point count or a layer's byte count does not fit the
    /// format's 32-bit fields.
    #[error("{what} = {value} does not fit a LASzip chunk's 32-bit field")]
    TooLarge {
        /// The field (`point count`, `layer bytes`).
        what: &'static str,
        /// Its value.
        value: usize,
    },
}
