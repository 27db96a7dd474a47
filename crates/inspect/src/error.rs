//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong while reading, comparing or drawing a cloud.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file could not be opened, read or written.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// A cloud file could not be read.
    #[error(transparent)]
    Cloud(#[from] las_io::Error),
    /// A cloud holds no points (nothing to measure or draw).
    #[error("{}: the cloud has no points", path.display())]
    EmptyCloud {
        /// The cloud file.
        path: PathBuf,
    },
    /// A cloud has more points than the k-d tree indexes (u32 items).
    #[error("{}: {points} points, more than the {max} a k-d tree indexes", path.display())]
    TooManyPoints {
        /// The cloud file.
        path: PathBuf,
        /// Its point count.
        points: u64,
        /// The largest supported count.
        max: u64,
    },
    /// A trajectory CSV line could not be read.
    #[error("{}: line {line}: {message}", path.display())]
    Trajectory {
        /// The CSV file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong.
        message: String,
    },
    /// An option value is out of its valid range.
    #[error("{name}: {message}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The PNG encoder failed.
    #[error("{}: PNG: {message}", path.display())]
    Png {
        /// The image file.
        path: PathBuf,
        /// The encoder's message.
        message: String,
    },
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
