//! The one result type every inference engine returns, and the engine trait the learner uses.

use serde::{Deserialize, Serialize};

use crate::graph::Model;

/// One point of an engine's anytime trace.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct TracePoint {
    /// Wall-clock seconds since the engine started.
    pub seconds: f64,
    /// Current estimate of `log Z = -d_soft(goal)`.
    pub log_partition: f64,
    /// Current error bound on that estimate in nats (`+inf` when the engine has none).
    pub bound: f64,
    /// Transitions relaxed so far (a machine-independent measure of work).
    pub work: u64,
}

/// Soft values of one state, where the engine knows them.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StateValues<S> {
    /// The state.
    pub state: S,
    /// Soft distance from the start, `d_soft(s)` (eq. 4.3), over the paths the engine counted.
    pub d_soft: f64,
    /// Soft cost-to-go, `h_soft(s)` (eq. 4.2), over the paths the engine counted; `+inf` if
    /// the engine did not compute it.
    pub h_soft: f64,
}

/// What inference produced: `log Z`, its error bound, expected feature counts and work counts.
#[derive(Debug, Clone)]
pub struct Inference<S> {
    /// Estimate of `log Z = -d_soft(goal)`.
    pub log_partition: f64,
    /// Bound on the estimate's error in nats: `|log Z_true - log_partition| <= bound`
    /// (`+inf` when the engine cannot guarantee one, e.g. after beam pruning).
    pub bound: f64,
    /// Whether the engine met its requested tolerance.
    pub converged: bool,
    /// `E_model[sum_t f(s_t, a_t)]` (eq. 4.9), when requested.
    pub expected_features: Option<Vec<f64>>,
    /// Per-state soft values, when requested.
    pub states: Vec<StateValues<S>>,
    /// Distinct states expanded (successors generated).
    pub expanded: u64,
    /// Total expansions, counting re-expansions (pops of a state already expanded).
    pub expansions: u64,
    /// Anytime trace.
    pub trace: Vec<TracePoint>,
    /// Wall-clock seconds spent.
    pub seconds: f64,
}

impl<S> Inference<S> {
    /// Estimate of `d_soft(goal) = -log Z`.
    #[must_use]
    pub fn d_soft_goal(&self) -> f64 {
        -self.log_partition
    }
}

/// An inference engine: turns a model and cost weights into an [`Inference`] with expected
/// feature counts. The `MaxEnt` learner is generic over this trait.
pub trait InferenceEngine: Sync {
    /// The engine's error type.
    type Error: std::error::Error + Send + Sync + 'static;
    /// Computes `log Z` and expected feature counts for `graph` under `theta`.
    fn infer<G: Model>(&self, graph: &G, theta: &[f64])
    -> Result<Inference<G::State>, Self::Error>;
}
