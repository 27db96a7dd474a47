//! The crate's one error type.
//!
//! Every variant names the cloud file; those about its content name the
//! byte offset (header fields, VLRs, the LAZ chunk table) or the point
//! record.

use std::path::PathBuf;

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong while writing or reading a LAS/LAZ cloud.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A cloud was asked for where a directory is.
    #[error("{}: is a directory, not a LAS/LAZ file", path.display())]
    IsDirectory {
        /// The directory.
        path: PathBuf,
    },
    /// The `las` or `laz` crate failed while building, writing or reading
    /// a cloud.
    #[error("{}: LAS", path.display())]
    Las {
        /// The cloud file.
        path: PathBuf,
        /// The library's error.
        #[source]
        source: Box<las::Error>,
    },
    /// A header field, VLR or the LAZ chunk table declares something the
    /// file cannot hold (a size past its end, a count its bytes cannot
    /// hold): found before anything is allocated from it.
    #[error("{}: byte {offset}: {field}: {message}", path.display())]
    Malformed {
        /// The cloud file.
        path: PathBuf,
        /// Byte offset of the offending field in the file.
        offset: u64,
        /// The field, as the LAS specification names it.
        field: &'static str,
        /// What is wrong, with the declared value and the limit.
        message: String,
    },
    /// A point record could not be read.
    #[error("{}: point record {record} (byte {offset})", path.display())]
    Record {
        /// The cloud file.
        path: PathBuf,
        /// Zero-based index of the first record of the read that failed.
        record: u64,
        /// Byte offset of that record (of the compressed point data for LAZ:
        /// the start of the point data).
        offset: u64,
        /// The library's error.
        #[source]
        source: Box<las::Error>,
    },
    /// A point's coordinate cannot be stored with the file's scale and offset.
    #[error(
        "{}: point {index}: {axis} = {value} does not fit the LAS scale {scale} and offset {offset}",
        path.display()
    )]
    CoordinateOutOfRange {
        /// The cloud file being written.
        path: PathBuf,
        /// Index of the point in the output.
        index: u64,
        /// `x`, `y` or `z`.
        axis: &'static str,
        /// The coordinate, metres.
        value: f64,
        /// The file's scale on that axis.
        scale: f64,
        /// The file's offset on that axis.
        offset: f64,
    },
    /// Points handed to the writer do not match its layout (columns of
    /// unequal length, extra bytes of another length, a slab packed for
    /// another cloud, more extra bytes than a record holds).
    #[error("{}: {what}: {message}", path.display())]
    Layout {
        /// The cloud file being written.
        path: PathBuf,
        /// What does not match (`cloud columns`, `cloud extra bytes`, …).
        what: &'static str,
        /// The mismatch, in words.
        message: String,
    },
    /// The Extra Bytes VLR is malformed.
    #[error("{}: byte {offset}: extra bytes descriptor {index}: {message}", path.display())]
    ExtraBytes {
        /// The cloud file.
        path: PathBuf,
        /// Byte offset of the descriptor in the file.
        offset: u64,
        /// Index of the descriptor in the VLR.
        index: usize,
        /// What is wrong.
        message: String,
    },
    /// A dimension asked for by name is not in the cloud.
    #[error("{}: no dimension `{name}` (have: {available})", path.display())]
    UnknownDimension {
        /// The cloud file.
        path: PathBuf,
        /// The name asked for.
        name: String,
        /// The dimensions the cloud has, comma separated.
        available: String,
    },
}
