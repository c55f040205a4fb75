//! The crate's error type.

/// Everything that can go wrong in `softstar`.
#[derive(Debug, thiserror::Error)]
pub enum Error {
    /// A parameter outside its valid range.
    #[error("invalid SoftStar parameter `{name}`: {reason}")]
    InvalidParameter {
        /// Parameter name.
        name: &'static str,
        /// Why it is invalid.
        reason: String,
    },
    /// Mass grew without bound: the path distribution diverges (thesis ch. 4, regimes 1/2:
    /// a negative-cost cycle, or more paths than their costs can discount).
    #[error(
        "the path distribution diverges: residual mass e^{log_mass:.1} at state {state} exceeds the divergence limit (a negative-cost cycle or a soft adjacency with spectral radius >= 1)"
    )]
    Divergent {
        /// `ln` of the offending mass.
        log_mass: f64,
        /// The state where it was seen, formatted.
        state: String,
    },
    /// The queue emptied without any mass reaching a goal.
    #[error("no goal state is reachable from the start state {start}")]
    GoalUnreachable {
        /// The start state, formatted.
        start: String,
    },
    /// The certified lower bound on `ln Z` rose above the upper bound: only possible when the
    /// heuristic is not admissible, or when `Z` diverges so no heuristic is.
    #[error(
        "the lower bound on ln Z ({lower:.6}) exceeds the upper bound ({upper:.6}): the heuristic is not admissible, or the path distribution diverges"
    )]
    BoundsCrossed {
        /// Lower bound on `ln Z`.
        lower: f64,
        /// Upper bound on `ln Z`.
        upper: f64,
    },
    /// Beam search discarded every path to a goal (it gives no guarantee of finding one).
    #[error("beam search with width {beam_width} discarded every path to a goal; widen the beam")]
    BeamLostGoal {
        /// The beam width.
        beam_width: usize,
    },
    /// A NaN or infinite cost or heuristic.
    #[error("non-finite value: {what}")]
    NonFinite {
        /// Where.
        what: String,
    },
    /// More than `u32::MAX` distinct states.
    #[error("more than 4,294,967,295 distinct states discovered")]
    TooManyStates,
    /// The backward pass over the explored subgraph did not settle.
    #[error("backward pass did not converge after {sweeps} sweeps (last change {last_change:e})")]
    BackwardPassNotConverged {
        /// Sweeps performed.
        sweeps: usize,
        /// Largest change in the last sweep.
        last_change: f64,
    },
}

/// `Result` with this crate's [`Error`].
pub type Result<T, E = Error> = std::result::Result<T, E>;
