//! The crate's error type.

use std::path::PathBuf;

/// Errors of domains-soccer.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A data file or folder could not be read.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A malformed or partial event file: what is wrong, in which file and where (a 1-based
    /// line for CSV, a 1-based line and column or an event index for JSON).
    #[error("{path}: {position}: {what}")]
    Parse {
        /// The file.
        path: PathBuf,
        /// Where in the file, e.g. `line 12`, `line 3 column 40`, `event 1021`.
        position: String,
        /// What is wrong.
        what: String,
    },
    /// A data folder without the expected layout.
    #[error("{path}: {what}")]
    Layout {
        /// The offending folder or file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// Parameters out of their documented range.
    #[error("invalid parameter: {what}")]
    InvalidParameter {
        /// What is wrong.
        what: String,
    },
    /// A possession that is not a valid path of the decision process.
    #[error("invalid demonstration: {what}")]
    InvalidDemonstration {
        /// What is wrong.
        what: String,
    },
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;
