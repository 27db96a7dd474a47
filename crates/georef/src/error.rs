//! The crate's one error type.
//!
//! Every variant says where the problem arose: a file with line and column
//! for configuration files, the offending quantity and value for geodesy.

use std::path::PathBuf;

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong while georeferencing, reading a rig file or projecting.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A rig file is not valid TOML, has an unknown or misspelt key, a value
    /// of the wrong type, or a value that fails validation.
    ///
    /// Displayed as `path:line:column: message`, like a compiler.
    #[error("{}:{line}:{column}: {message}", path.display())]
    Rig {
        /// The rig file (as given by the caller, for messages).
        path: PathBuf,
        /// One-based line of the offending key or value.
        line: usize,
        /// One-based column (in characters) of the offending key or value.
        column: usize,
        /// The offending key as a dotted path (`lidar.mount_rpy_deeg`), when known.
        key: Option<String>,
        /// What is wrong, in words.
        message: String,
    },
    /// A rig built in memory (not read from a file) fails validation.
    #[error("invalid rig: `{key}`: {message}")]
    RigValue {
        /// The offending key as a dotted path (`lidar.min_range_m`).
        key: String,
        /// What is wrong, in words.
        message: String,
    },
    /// A rig could not be written as TOML.
    #[error("cannot write rig as TOML: {reason}")]
    RigSerialize {
        /// The serializer's message.
        reason: String,
    },
    /// A numeric input is outside the domain where a computation is valid
    /// (a latitude beyond ±90°, a UTM zone 61, a point too far from the
    /// central meridian, a NaN).
    #[error("{quantity} = {value} is outside {valid}")]
    OutOfRange {
        /// The quantity, with its unit (e.g. `latitude_deg`).
        quantity: &'static str,
        /// The value given.
        value: f64,
        /// The valid domain, in words (e.g. `[-90, 90]`).
        valid: &'static str,
    },
    /// A cloud could not be written (or read back).
    #[error(transparent)]
    Cloud(#[from] las_io::Error),
    /// A container or device stream could not be read.
    #[error(transparent)]
    Sensors(#[from] sensors::Error),
    /// A Velodyne packet could not be decoded.
    #[error("record {record_index} (byte {offset})")]
    Packet {
        /// Zero-based index of the record (pcap record, MCAP message) holding the packet.
        record_index: u64,
        /// Byte offset of that record in the input.
        offset: u64,
        /// The decoder's error.
        #[source]
        source: ::velodyne::Error,
    },
    /// The Velodyne decoder could not be set up (model, calibration).
    #[error(transparent)]
    Velodyne(#[from] ::velodyne::Error),
    /// A navigation log or session could not be opened.
    #[error("cannot open {}", path.display())]
    Open {
        /// The file.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A navigation log or session could not be read (the source says
    /// where in the file).
    #[error("{}", path.display())]
    NavigationFile {
        /// The file.
        path: PathBuf,
        /// What went wrong in it.
        #[source]
        source: Box<Error>,
    },
    /// The input holds nothing this operation can use.
    #[error("{0}")]
    NoData(String),
    /// A worker job panicked (a bug); the run stopped without output.
    #[error("{what} panicked; no output written")]
    Panicked {
        /// Which job.
        what: &'static str,
    },
}
