//! Parameters, validated into a checked [`SoftStar`] engine.

use std::time::Duration;

use crate::error::{Error, Result};

/// Default [`SoftStarParams::batch_width`]: `ln 1000`, so a step propagates every state holding
/// at least a thousandth of the best state's priority.
pub const DEFAULT_BATCH_WIDTH: f64 = 6.907_755_278_982_137;

/// User-facing SoftStar parameters. Validate with [`SoftStarParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct SoftStarParams {
    /// Tolerance `eps` in nats: stop once `ln Z` is known to within `eps` (Theorem 3).
    pub epsilon: f64,
    /// Tighten both ends of the bound from the explored subgraph: soft Bellman backups of the
    /// heuristic (which stay admissible) and a lower bound on each state's goal mass. On (the
    /// default, without a beam) this is the *explore-and-sweep* mode: each state is expanded
    /// once, and the values inside the explored set are solved by sweeps in rounds (see
    /// `docs/softstar.md`). Off reproduces the thesis's fixed-heuristic search, which re-pops
    /// states as mass returns and whose estimate grows only as mass reaches the goal.
    pub refine_heuristic: bool,
    /// Use the graph's admissible heuristic; `false` gives the unguided search (`h_hat = 0`,
    /// "Dijkstra-like"), whose bound is valid when every state's goal mass is at most 1.
    pub guided: bool,
    /// Beam search: cap the queue at this many states, discarding the rest (no guarantee;
    /// the reported bound becomes `+inf` once anything is discarded).
    pub beam_width: Option<usize>,
    /// Before the best-first search, a greedy *dive* of at most this many expansions from the
    /// source: expand the current state, move to the unvisited successor with the largest
    /// `ln A(s, t) - h_hat(t)`, stop at a target (`0`, the default, is off). A dive that
    /// reaches a target gives the explored set a complete path from the start: a finite lower
    /// bound on `ln Z` (and, when the search is cut short by a budget, expected features) from
    /// the first check, where the best-first order may take many expansions to reach a target
    /// under a loose heuristic. Sound like any set of pops.
    pub dive_steps: usize,
    /// Stop after this many pops, unconverged.
    pub max_pops: Option<u64>,
    /// Stop after this much wall-clock time, unconverged.
    pub time_limit: Option<Duration>,
    /// Compute expected feature counts (backward pass over the explored subgraph).
    pub expected_features: bool,
    /// Return soft values of every discovered state.
    pub state_values: bool,
    /// Batch width in nats: each step pops every queued state whose priority is within this
    /// much of the best one and propagates them together (linear-space accumulation, one heap
    /// update per touched state). `0` pops one state at a time as in Algorithm 4; `inf` makes
    /// every step a sweep over all queued states. Any width gives the same guarantees.
    pub batch_width: f64,
    /// Minimum pops between anytime-trace points.
    pub trace_every: u64,
    /// A residual mass above `e^{divergence_log_mass}` is reported as divergence.
    pub divergence_log_mass: f64,
    /// Convergence tolerance (max change in log space) of the backward pass.
    pub backward_tolerance: f64,
    /// Sweep limit of the backward pass.
    pub backward_max_sweeps: usize,
}

impl SoftStarParams {
    /// Guided SoftStar to tolerance `epsilon`, with expected feature counts.
    #[must_use]
    pub fn new(epsilon: f64) -> Self {
        Self {
            epsilon,
            guided: true,
            refine_heuristic: true,
            beam_width: None,
            dive_steps: 0,
            max_pops: None,
            time_limit: None,
            expected_features: true,
            state_values: false,
            batch_width: DEFAULT_BATCH_WIDTH,
            trace_every: 1,
            divergence_log_mass: 500.0,
            backward_tolerance: 1e-13,
            backward_max_sweeps: 100_000,
        }
    }

    /// The unguided configuration (`h_hat = 0`).
    #[must_use]
    pub fn unguided(mut self) -> Self {
        self.guided = false;
        self
    }

    /// The beam-search configuration with queue cap `k`.
    #[must_use]
    pub fn beam(mut self, k: usize) -> Self {
        self.beam_width = Some(k);
        self
    }

    /// Checks every field and returns the engine.
    pub fn validate(self) -> Result<SoftStar> {
        if !(self.epsilon.is_finite() && self.epsilon > 0.0) {
            return Err(Error::InvalidParameter {
                name: "epsilon",
                reason: format!("must be finite and > 0, got {}", self.epsilon),
            });
        }
        if self.beam_width == Some(0) {
            return Err(Error::InvalidParameter {
                name: "beam_width",
                reason: "must be at least 1".into(),
            });
        }
        if self.max_pops == Some(0) {
            return Err(Error::InvalidParameter {
                name: "max_pops",
                reason: "must be at least 1".into(),
            });
        }
        if !(self.divergence_log_mass.is_finite() && self.divergence_log_mass > 0.0) {
            return Err(Error::InvalidParameter {
                name: "divergence_log_mass",
                reason: format!("must be finite and > 0, got {}", self.divergence_log_mass),
            });
        }
        if !(self.backward_tolerance.is_finite() && self.backward_tolerance > 0.0) {
            return Err(Error::InvalidParameter {
                name: "backward_tolerance",
                reason: format!("must be finite and > 0, got {}", self.backward_tolerance),
            });
        }
        if self.batch_width.is_nan() || self.batch_width < 0.0 {
            return Err(Error::InvalidParameter {
                name: "batch_width",
                reason: format!("must be >= 0 (nats; inf allowed), got {}", self.batch_width),
            });
        }
        if self.backward_max_sweeps == 0 {
            return Err(Error::InvalidParameter {
                name: "backward_max_sweeps",
                reason: "must be at least 1".into(),
            });
        }
        Ok(SoftStar {
            epsilon: self.epsilon,
            guided: self.guided,
            refine_heuristic: self.refine_heuristic,
            beam_width: self.beam_width,
            dive_steps: self.dive_steps,
            max_pops: self.max_pops,
            time_limit: self.time_limit,
            expected_features: self.expected_features,
            state_values: self.state_values,
            batch_width: self.batch_width,
            trace_every: self.trace_every.max(1),
            divergence_log_mass: self.divergence_log_mass,
            backward_tolerance: self.backward_tolerance,
            backward_max_sweeps: self.backward_max_sweeps,
        })
    }
}

/// A validated SoftStar engine; run it with [`SoftStar::run`] or
/// [`SoftStar::run_bidirectional`].
#[derive(Debug, Clone, PartialEq)]
pub struct SoftStar {
    pub(crate) epsilon: f64,
    pub(crate) guided: bool,
    pub(crate) refine_heuristic: bool,
    pub(crate) beam_width: Option<usize>,
    pub(crate) dive_steps: usize,
    pub(crate) max_pops: Option<u64>,
    pub(crate) time_limit: Option<Duration>,
    pub(crate) expected_features: bool,
    pub(crate) state_values: bool,
    pub(crate) batch_width: f64,
    pub(crate) trace_every: u64,
    pub(crate) divergence_log_mass: f64,
    pub(crate) backward_tolerance: f64,
    pub(crate) backward_max_sweeps: usize,
}

impl SoftStar {
    /// The tolerance `eps` in nats.
    #[must_use]
    pub fn epsilon(&self) -> f64 {
        self.epsilon
    }
}
