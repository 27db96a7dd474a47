//! The crate's one error type.

use std::path::{Path, PathBuf};

/// Result with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;

/// What went wrong while running a study or writing its report.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// A file or folder could not be read, written or created.
    #[error("{}", path.display())]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The operating system's error.
        #[source]
        source: std::io::Error,
    },
    /// A cloud could not be read back.
    #[error("{}", path.display())]
    Las {
        /// The cloud file.
        path: PathBuf,
        /// The LAS library's error.
        #[source]
        source: las::Error,
    },
    /// A point of a cloud read back could not be decoded.
    #[error("{}: point {index}", path.display())]
    LasPoint {
        /// The cloud file.
        path: PathBuf,
        /// Zero-based index of the point.
        index: usize,
        /// The LAS library's error.
        #[source]
        source: las::Error,
    },
    /// A point of a cloud read back lacks a field the study needs.
    #[error("{}: point {index} {lacks}", path.display())]
    PointLacks {
        /// The cloud file.
        path: PathBuf,
        /// Zero-based index of the point.
        index: usize,
        /// What it lacks, in words (`has no GPS time`).
        lacks: &'static str,
    },
    /// A simulated scene is invalid or could not be simulated.
    #[error(transparent)]
    Simulate(#[from] simulate::Error),
    /// Georeferencing, a rig file or a session failed.
    #[error(transparent)]
    Georef(#[from] georef::Error),
    /// Reading or writing a cloud.
    #[error(transparent)]
    Cloud(#[from] las_io::Error),
    /// Reading or comparing clouds failed.
    #[error(transparent)]
    Inspect(#[from] inspect::Error),
    /// Filtering a cloud failed.
    #[error(transparent)]
    Clean(#[from] clean::Error),
    /// Velodyne packets could not be decoded.
    #[error(transparent)]
    Velodyne(#[from] velodyne::Error),
    /// A step of the study failed: which step (scenario, cloud), and why.
    #[error("{step}")]
    Step {
        /// The step, in words (`simulating rig into work/rig`).
        step: String,
        /// Why it failed.
        #[source]
        source: Box<Error>,
    },
    /// A measurement the study cannot use (too few points tied to the
    /// truth, two clouds that do not pair): what was found, in words.
    #[error("{found}")]
    Unusable {
        /// What was found.
        found: String,
    },
}

/// The [`Error::Io`] of `path`, for `map_err`.
pub(crate) fn io_at(path: &Path) -> impl FnOnce(std::io::Error) -> Error + '_ {
    move |source| Error::Io {
        path: path.to_owned(),
        source,
    }
}

/// Reads a whole file, naming it in the error.
pub(crate) fn read_file(path: &Path) -> Result<Vec<u8>> {
    std::fs::read(path).map_err(io_at(path))
}

/// Names the step an error arose in.
pub(crate) trait StepContext<T> {
    /// Wraps the error in [`Error::Step`] with `step()`.
    fn step(self, step: impl FnOnce() -> String) -> Result<T>;
}

impl<T, E: Into<Error>> StepContext<T> for std::result::Result<T, E> {
    fn step(self, step: impl FnOnce() -> String) -> Result<T> {
        self.map_err(|e| Error::Step {
            step: step(),
            source: Box::new(e.into()),
        })
    }
}
