//! The crate's one error type.

use std::path::PathBuf;

/// Everything that can go wrong while filtering a cloud.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A filter option is out of its valid range.
    #[error("{name}: {message}")]
    InvalidOption {
        /// The option.
        name: &'static str,
        /// What is wrong.
        message: String,
    },
    /// The cloud lacks a dimension a filter needs.
    #[error("{}: the {filter} filter needs {needs}", path.display())]
    MissingDimension {
        /// The cloud file (empty for in-memory clouds).
        path: PathBuf,
        /// The filter asking.
        filter: &'static str,
        /// What it needs.
        needs: &'static str,
    },
    /// Point columns of different lengths were given.
    #[error("column `{column}` has {got} values for {points} points")]
    ColumnLength {
        /// The column.
        column: &'static str,
        /// Its length.
        got: usize,
        /// The number of coordinates.
        points: usize,
    },
    /// A point has a non-finite coordinate.
    #[error("{}: point {index} has a non-finite coordinate", path.display())]
    NonFinite {
        /// The cloud file (empty for in-memory clouds).
        path: PathBuf,
        /// Index of the point in the cloud.
        index: u64,
    },
    /// An extra-bytes dimension the writer cannot reproduce.
    #[error("{}: extra dimension `{name}` cannot be written back (known: ring, azimuth, range)", path.display())]
    UnsupportedExtra {
        /// The cloud file.
        path: PathBuf,
        /// The dimension's name.
        name: String,
    },
    /// A temporary tile file could not be written or read.
    #[error("{}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The underlying error.
        source: std::io::Error,
    },
    /// Reading the input cloud or writing the output cloud failed.
    #[error(transparent)]
    Cloud(#[from] las_io::Error),
}

/// `Result` with this crate's [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
