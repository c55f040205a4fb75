//! The crate's error type.

/// Everything that can go wrong in `ioc-core`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// An explicit graph failed validation.
    #[error("malformed graph: {what}")]
    MalformedGraph {
        /// What is wrong, and where.
        what: String,
    },
    /// The partition function diverges (thesis ch. 4, regimes 1 and 2): the soft adjacency
    /// matrix of the part of the graph between start and goal has spectral radius >= 1.
    #[error(
        "the path distribution diverges: spectral radius of the soft adjacency is {spectral_radius:.6} (>= 1); {detail}"
    )]
    Divergent {
        /// Estimated spectral radius (`+inf` if unknown).
        spectral_radius: f64,
        /// What was observed.
        detail: String,
    },
    /// No path leads from the start to a goal.
    #[error("no goal state is reachable from the start state {start}")]
    GoalUnreachable {
        /// The start state, formatted.
        start: String,
    },
    /// A demonstration with no states.
    #[error("empty demonstration: a demonstration needs at least the start state")]
    EmptyDemonstration,
    /// A demonstration that is not a start-to-goal path of the graph.
    #[error("invalid demonstration at step {step}: {reason}")]
    InvalidDemonstration {
        /// Step index (0-based) where the problem was found.
        step: usize,
        /// What is wrong.
        reason: String,
    },
    /// A parameter outside its valid range.
    #[error("invalid parameter `{name}`: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// A non-finite number where a finite one is required.
    #[error("non-finite value: {what}")]
    NonFinite {
        /// Where.
        what: String,
    },
    /// The graph is too large for the requested exact method.
    #[error("graph too large for exact inference: more than {limit} states")]
    TooLarge {
        /// The state limit that was exceeded.
        limit: usize,
    },
    /// An iterative method did not converge.
    #[error(
        "{method} did not converge after {iterations} iterations (last change {last_change:e})"
    )]
    NotConverged {
        /// Which method.
        method: &'static str,
        /// Iterations performed.
        iterations: usize,
        /// Last change observed.
        last_change: f64,
    },
    /// An inference engine failed while the learner was using it.
    #[error("inference failed on demonstration {example}: {source}")]
    Engine {
        /// Index of the example.
        example: usize,
        /// The engine's error.
        #[source]
        source: Box<dyn std::error::Error + Send + Sync>,
    },
    /// Reading or writing a file failed.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: String,
        /// The I/O error.
        #[source]
        source: std::io::Error,
    },
    /// A checkpoint file could not be decoded.
    #[error("{path}: not a valid checkpoint: {source}")]
    Checkpoint {
        /// The file.
        path: String,
        /// The decoding error.
        #[source]
        source: postcard::Error,
    },
    /// The learner was given no examples.
    #[error("no examples: the learner needs at least one demonstration")]
    NoExamples,
    /// Two lengths that must agree do not (parameter vector, feature vectors, checkpoint).
    #[error("dimension mismatch in {what}: expected {expected}, found {found}")]
    DimensionMismatch {
        /// What was compared.
        what: String,
        /// The length required.
        expected: usize,
        /// The length found.
        found: usize,
    },
    /// An engine returned no expected feature counts where the learner needs them.
    #[error("the inference engine returned no expected feature counts for demonstration {example}")]
    NoExpectedFeatures {
        /// Index of the example.
        example: usize,
    },
    /// The learner could not take a finite step even after stepping back and shrinking it.
    #[error(
        "learning diverged at epoch {epoch}, batch {batch} after {retries} step-backs: {source}"
    )]
    LearningDiverged {
        /// Epoch (0-based) of the failed step.
        epoch: usize,
        /// Mini-batch (0-based) within the epoch.
        batch: usize,
        /// Step-backs tried for this step.
        retries: usize,
        /// The last failure.
        #[source]
        source: Box<Error>,
    },
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
