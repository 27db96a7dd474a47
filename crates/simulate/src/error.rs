//! The crate's one error type.

use std::path::PathBuf;

/// What can go wrong while reading a scene or writing a simulation.
#[derive(Debug, thiserror::Error)]
#[non_exhaustive]
pub enum Error {
    /// The scene file is not valid TOML or has an unknown key or a wrong type.
    #[error("scene: {message}")]
    SceneToml {
        /// The TOML parser's message (line, column, key).
        message: String,
    },
    /// A scene value is out of range or inconsistent.
    #[error("scene: invalid `{key}`: {message}")]
    Scene {
        /// Dotted key.
        key: String,
        /// What is wrong.
        message: String,
    },
    /// Reading or writing a file failed.
    #[error("{}: {source}", path.display())]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An encoder of the sensors crate refused a message.
    #[error("encoding {what}: {source}")]
    Encode {
        /// Which stream.
        what: &'static str,
        /// The cause.
        source: sensors::Error,
    },
    /// The rig could not be serialised.
    #[error("rig: {0}")]
    Rig(#[from] georef::Error),
    /// A truth file could not be serialised.
    #[error("truth.toml: {0}")]
    Truth(String),
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
