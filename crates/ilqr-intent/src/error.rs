//! The crate's error type.

/// Errors of ilqr-intent. Every bad input is reported here, naming what and where.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A matrix or vector has the wrong shape.
    #[error("{what} has shape {got_rows}x{got_cols}, expected {expected_rows}x{expected_cols}")]
    Shape {
        /// Which argument (and, for demonstrations, which index).
        what: String,
        /// Rows received.
        got_rows: usize,
        /// Columns received.
        got_cols: usize,
        /// Rows expected.
        expected_rows: usize,
        /// Columns expected.
        expected_cols: usize,
    },
    /// A matrix or vector holds NaN or an infinity.
    #[error("{what} holds a non-finite value at ({row}, {col})")]
    NonFinite {
        /// Which argument.
        what: String,
        /// Row of the first offending entry.
        row: usize,
        /// Column of the first offending entry.
        col: usize,
    },
    /// A matrix that must be symmetric is not.
    #[error("{what} is not symmetric: entry ({row}, {col}) differs from its transpose by {gap:e}")]
    NotSymmetric {
        /// Which matrix.
        what: String,
        /// Row of the worst entry.
        row: usize,
        /// Column of the worst entry.
        col: usize,
        /// The absolute asymmetry.
        gap: f64,
    },
    /// A matrix that must be positive (semi-)definite is not. For the action block this is
    /// the user's fixed parameters being infeasible; at a backward step it names the step.
    #[error("{what} is not positive {kind}definite (smallest eigenvalue {min_eigenvalue:e})")]
    NotPositiveDefinite {
        /// Which matrix (e.g. "M action block", "`C_aa` at 3 steps to go").
        what: String,
        /// Whether definiteness or semi-definiteness was required.
        kind: Definiteness,
        /// The offending eigenvalue (or NaN when the Cholesky factorisation failed).
        min_eigenvalue: f64,
    },
    /// Zero-length or otherwise impossible horizon.
    #[error("horizon {horizon} is invalid: {reason}")]
    Horizon {
        /// The horizon asked for.
        horizon: usize,
        /// Why it is invalid (e.g. shorter than the observed prefix).
        reason: String,
    },
    /// A set that must not be empty is.
    #[error("{what} is empty")]
    Empty {
        /// What is empty (demonstrations, candidates, ...).
        what: String,
    },
    /// A parameter outside its valid range.
    #[error("invalid parameter {name}: {reason}")]
    InvalidParameter {
        /// The parameter.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// An index (intention, state component, ...) out of range.
    #[error("{what} index {index} out of range (have {len})")]
    Index {
        /// What is indexed.
        what: String,
        /// The index given.
        index: usize,
        /// The number of valid indices.
        len: usize,
    },
    /// Objects that must belong together do not: intention models with different dynamics
    /// in one predictor, or a precomputed pass used with another model than its own.
    #[error("mismatch: {what}")]
    Mismatch {
        /// What does not match what.
        what: String,
    },
    /// Every hypothesis has zero prior probability or zero likelihood.
    #[error("posterior is undefined: every hypothesis has zero probability")]
    ZeroPosterior,
    /// A computation produced a non-finite number (e.g. a diverging fit).
    #[error("numerical failure: {what}")]
    Numerical {
        /// What became non-finite.
        what: String,
    },
}

/// Which kind of positivity a matrix was required to have.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum Definiteness {
    /// Positive definite (all eigenvalues `> 0`, Cholesky succeeds).
    Definite,
    /// Positive semi-definite (all eigenvalues `>= 0` up to a relative tolerance).
    SemiDefinite,
}

impl std::fmt::Display for Definiteness {
    /// The prefix in "positive {kind}definite": empty or `"semi-"`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Definite => Ok(()),
            Self::SemiDefinite => f.write_str("semi-"),
        }
    }
}

/// Result alias of ilqr-intent.
pub type Result<T> = std::result::Result<T, Error>;
