//! The crate's error type.

use std::path::PathBuf;

/// Errors of domains-cad120.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A file or folder could not be read or written.
    #[error("{path}: {source}")]
    Io {
        /// The file or folder.
        path: PathBuf,
        /// The I/O error.
        source: std::io::Error,
    },
    /// A malformed line: the file, its 1-based line, the field (if one is at fault) and what
    /// is wrong.
    #[error("{path}: line {line}{}: {what}", field.as_ref().map(|f| format!(", field {f}")).unwrap_or_default())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The offending field, e.g. `3` (1-based column) or `joint 12 (left hand) x`.
        field: Option<String>,
        /// What is wrong.
        what: String,
    },
    /// A folder or file set without the expected layout, or files that disagree with each other
    /// (a video listed in `activityLabel.txt` without its skeleton file, frames out of range).
    #[error("{path}: {what}")]
    Layout {
        /// The offending folder or file.
        path: PathBuf,
        /// What is wrong.
        what: String,
    },
    /// Parameters out of their documented range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Why it is rejected.
        reason: String,
    },
    /// Not enough data for the requested operation (e.g. fitting a Gaussian to no endpoints).
    #[error("not enough data: {what}")]
    Empty {
        /// What is missing.
        what: String,
    },
    /// An error of the inverse-LQR crate while building demonstrations.
    #[error(transparent)]
    Lqr(#[from] ilqr_intent::Error),
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    /// A parse error without a specific field.
    pub(crate) fn parse(path: &std::path::Path, line: usize, what: impl Into<String>) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            line,
            field: None,
            what: what.into(),
        }
    }

    /// A parse error naming the field.
    pub(crate) fn parse_field(
        path: &std::path::Path,
        line: usize,
        field: impl Into<String>,
        what: impl Into<String>,
    ) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            line,
            field: Some(field.into()),
            what: what.into(),
        }
    }

    pub(crate) fn io(path: &std::path::Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }
}
