//! The crate's error type.

/// Errors of waypoint-lqr. Every bad input is reported here, naming what and where.
///
/// Shape, finiteness, symmetry and definiteness problems, empty sets, invalid parameters and
/// mismatched objects are reported with ilqr-intent's variants (wrapped in [`Error::Lqr`]),
/// whether they come from this crate's checks or from ilqr-intent's constructors, so that each
/// kind of problem has one variant to match on.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Error {
    /// A problem of a kind ilqr-intent reports: a wrong shape ([`ilqr_intent::Error::Shape`]),
    /// a non-finite entry ([`ilqr_intent::Error::NonFinite`]), an empty set of demonstrations
    /// or path ([`ilqr_intent::Error::Empty`]), a bad horizon, a matrix that is not symmetric
    /// or positive (semi-)definite (also `C_aa` at a backward step), a parameter out of range,
    /// a pass used with another model or waypoint timing ([`ilqr_intent::Error::Mismatch`]),
    /// or a numerical failure.
    #[error(transparent)]
    Lqr(#[from] ilqr_intent::Error),
    /// A waypoint time outside `1..=T` (the start state is not controlled, so a penalty at
    /// `t = 0` could not change anything) or not strictly after the previous waypoint's.
    #[error("waypoint {index} at time {time} (horizon {horizon}): {reason}")]
    WaypointTime {
        /// The waypoint's position in the sequence.
        index: usize,
        /// Its time step.
        time: usize,
        /// The horizon `T` of the sequence.
        horizon: usize,
        /// What is wrong.
        reason: &'static str,
    },
}

/// Result alias of waypoint-lqr.
pub type Result<T> = std::result::Result<T, Error>;
