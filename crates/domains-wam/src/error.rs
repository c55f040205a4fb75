//! The crate's error type.

use std::path::{Path, PathBuf};

/// Errors of domains-wam.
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
    /// A malformed line of a text file (trajectory CSV): the file, its 1-based line, the field
    /// (if one is at fault) and what is wrong.
    #[error("{path}: line {line}{}: {what}", field.as_ref().map(|f| format!(", field {f}")).unwrap_or_default())]
    Parse {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// The offending field by its header name (`t`, `q3`), if one is at fault.
        field: Option<String>,
        /// What is wrong.
        what: String,
    },
    /// A scene file that is not valid JSON or does not have the scene layout.
    #[error("{path}: line {line}, column {column}: {what}")]
    Json {
        /// The file.
        path: PathBuf,
        /// 1-based line (0 when the reader could not tell).
        line: usize,
        /// 1-based column (0 when the reader could not tell).
        column: usize,
        /// What is wrong.
        what: String,
    },
    /// A scene whose values are out of range (a non-positive box size, a configuration outside
    /// the joint limits, ...): the file when it came from one, the field and what is wrong.
    #[error("{}{field}: {what}", path.as_ref().map(|p| format!("{}: ", p.display())).unwrap_or_default())]
    InvalidScene {
        /// The file, when the scene was loaded from one.
        path: Option<PathBuf>,
        /// The field, e.g. `obstacles[2].half_extents[1]`.
        field: String,
        /// What is wrong.
        what: String,
    },
    /// A folder or file set without the expected layout, or files that disagree with each other
    /// (a trajectory without its scene file).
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
    /// A joint configuration with a non-finite or absurdly large angle.
    #[error("invalid configuration: {what}")]
    InvalidConfig {
        /// What is wrong.
        what: String,
    },
    /// A trajectory that is empty, has non-increasing or non-finite times, or mismatched lengths.
    #[error("invalid trajectory: {what}")]
    InvalidTrajectory {
        /// What is wrong.
        what: String,
    },
    /// Random scene generation found no configuration satisfying the task constraints within
    /// its attempt budget.
    #[error("scene generation failed: {what}")]
    Sampling {
        /// Which constraint could not be met.
        what: String,
    },
    /// A simulated demonstrator found no acceptable demonstration within its attempt budget.
    #[error("no demonstration {name}: {what}")]
    Demonstration {
        /// The demonstration's name.
        name: String,
        /// Why every attempt was rejected.
        what: String,
    },
    /// The continuous (waypoint inverse-LQR) model failed: invalid input to it, or a fit or
    /// policy that left its domain.
    #[error("continuous model: {0}")]
    Lqr(#[from] waypoint_lqr::Error),
    /// A roadmap that cannot serve a request: a scene whose start or goal connects to no
    /// roadmap node, a goal no graph path reaches, a state that is not in the graph.
    #[error("roadmap: {what}")]
    Roadmap {
        /// What is wrong.
        what: String,
    },
    /// An error of the inverse-optimal-control core (demonstrations, learning, exact inference).
    #[error(transparent)]
    Ioc(#[from] ioc_core::Error),
    /// A `SoftStar` inference error.
    #[error(transparent)]
    SoftStar(#[from] softstar::Error),
}

/// Result with [`Error`].
pub type Result<T> = std::result::Result<T, Error>;

impl Error {
    pub(crate) fn io(path: &Path, source: std::io::Error) -> Self {
        Self::Io {
            path: path.to_path_buf(),
            source,
        }
    }

    pub(crate) fn parse(path: &Path, line: usize, what: impl Into<String>) -> Self {
        Self::Parse {
            path: path.to_path_buf(),
            line,
            field: None,
            what: what.into(),
        }
    }

    pub(crate) fn parse_field(
        path: &Path,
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

    pub(crate) fn param(name: &'static str, reason: impl Into<String>) -> Self {
        Self::InvalidParameter {
            name,
            reason: reason.into(),
        }
    }

    pub(crate) fn scene(field: impl Into<String>, what: impl Into<String>) -> Self {
        Self::InvalidScene {
            path: None,
            field: field.into(),
            what: what.into(),
        }
    }
}
