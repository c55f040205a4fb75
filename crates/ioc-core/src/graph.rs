//! Small capability traits for implicit, lazily expanded state graphs.
//!
//! A decision process is described by what an engine may ask of it:
//! - [`StateSpace`]: the state type, the start state and which states are goals;
//! - [`Successors`]: the transitions out of a state (deterministic edges, or stochastic
//!   outcomes as probability-weighted successors of one action);
//! - [`Predecessors`]: the reversed transitions, for bidirectional search;
//! - [`TransitionFeatures`]: the feature vector of a transition, and so its linear cost
//!   `theta . f(s, a)` (eq. 2.11);
//! - [`CostToGoBound`] / [`CostFromStartBound`]: admissible heuristics (lower bounds on
//!   `h_soft` and `d_soft`).
//!
//! Goal states are terminal: a path ends at its first goal state, and engines never ask a goal
//! for its successors. Paths may revisit the start and any other non-goal state.

use std::fmt::Debug;
use std::hash::Hash;

use crate::numerics::dot;

/// Identifier of an action, local to the state it is taken in.
pub type ActionId = u32;

/// One outcome of taking `action` in some state: the next state and the probability of
/// reaching it, as `ln p` (`0.0` for a deterministic edge).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Transition<S> {
    /// Action taken.
    pub action: ActionId,
    /// Resulting state (for [`Predecessors`], the previous state instead).
    pub next: S,
    /// `ln p(next | state, action)`; `0.0` for deterministic transitions.
    pub log_prob: f64,
}

impl<S> Transition<S> {
    /// A deterministic transition.
    pub const fn deterministic(action: ActionId, next: S) -> Self {
        Self {
            action,
            next,
            log_prob: 0.0,
        }
    }
}

/// The states of a decision process, its start and its goals.
pub trait StateSpace {
    /// A compact, copyable state key.
    type State: Copy + Eq + Hash + Debug + Send + Sync;
    /// The initial state `s_1`.
    fn start(&self) -> Self::State;
    /// Whether `s` is a goal (terminal) state.
    fn is_goal(&self, s: &Self::State) -> bool;
}

/// Forward transitions of an implicit graph, generated on demand.
pub trait Successors: StateSpace {
    /// Appends every transition out of the non-goal state `s` to `out` (which the caller
    /// clears). Implementations must not allocate per call beyond growing `out`.
    fn successors(&self, s: &Self::State, out: &mut Vec<Transition<Self::State>>);
}

/// Reversed transitions, for searching from the goal towards the start.
pub trait Predecessors: StateSpace {
    /// The single goal state the reverse search starts from.
    fn goal(&self) -> Self::State;
    /// Appends every transition *into* `s` to `out`: `next` is the predecessor `p`, `action`
    /// and `log_prob` are those of the forward transition `p -> s`. Goal states are terminal,
    /// so a goal never appears as a predecessor.
    fn predecessors(&self, s: &Self::State, out: &mut Vec<Transition<Self::State>>);
}

/// Per-transition features and the linear cost `theta . f(s, a)` (eq. 2.11).
pub trait TransitionFeatures: StateSpace {
    /// Length of every feature vector.
    fn num_features(&self) -> usize;
    /// Writes `f(s, action)` into `out` (length [`num_features`](Self::num_features)).
    fn features(&self, s: &Self::State, action: ActionId, out: &mut [f64]);
    /// The cost `theta . f(s, action)`. The default computes the features into a
    /// thread-local buffer; domains with a faster direct form should override it.
    fn cost(&self, s: &Self::State, action: ActionId, theta: &[f64]) -> f64 {
        thread_local! {
            static SCRATCH: std::cell::RefCell<Vec<f64>> = const { std::cell::RefCell::new(Vec::new()) };
        }
        SCRATCH.with(|buf| {
            let mut buf = buf.borrow_mut();
            buf.clear();
            buf.resize(self.num_features(), 0.0);
            self.features(s, action, &mut buf);
            dot(theta, &buf)
        })
    }
}

/// An admissible heuristic: a lower bound `h_hat(s) <= h_soft(s)` on the soft cost-to-go, i.e.
/// `e^{-h_hat(s)}` is at least the total weight of all paths from `s` to a goal.
pub trait CostToGoBound: StateSpace {
    /// `h_hat(s)` under cost weights `theta`. Returning `0.0` is always admissible when all
    /// path masses from `s` are at most 1; `f64::NEG_INFINITY` is always admissible.
    fn cost_to_go_bound(&self, s: &Self::State, theta: &[f64]) -> f64;

    /// An *upper* bound `h_up(s) >= h_soft(s)`: `e^{-h_up(s)}` is at most the total weight of
    /// the paths from `s` to a goal (e.g. the cost of ending at once, where a domain allows it).
    /// The default, `+inf`, claims nothing. Engines may use it to raise their lower estimate of
    /// `Z` (SoftStar, when no expected features are asked for, counts `e^{-h_up}` of goal
    /// mass for every unexpanded state).
    fn cost_to_go_upper_bound(&self, _s: &Self::State, _theta: &[f64]) -> f64 {
        f64::INFINITY
    }

    /// Whether [`cost_to_go_upper_bound`](Self::cost_to_go_upper_bound) is the exact total
    /// weight of a set of paths from `s` to a goal (its *completions*, e.g. the transitions
    /// that end at once) whose expected features
    /// [`completion_features`](Self::completion_features) gives. Engines that need expected
    /// features may then count the completions of unexpanded states as explored paths
    /// (SoftStar does). Default `false`.
    const COMPLETIONS: bool = false;

    /// The expected feature counts of the completions of `s` under their own distribution
    /// (each path's weight `e^{-cost}` divided by their total, `e^{-h_up(s)}`), *added* to
    /// `out`. Called only when [`COMPLETIONS`](Self::COMPLETIONS) is `true` and `h_up(s)` is
    /// finite. The default adds nothing.
    fn completion_features(&self, _s: &Self::State, _theta: &[f64], _out: &mut [f64]) {}
}

/// A lower bound `d_hat(s) <= d_soft(s)` on the soft distance from the start, guiding the
/// reverse direction of bidirectional search.
pub trait CostFromStartBound: StateSpace {
    /// `d_hat(s)` under cost weights `theta`.
    fn cost_from_start_bound(&self, s: &Self::State, theta: &[f64]) -> f64;
}

/// Everything an inference engine needs from a decision process to compute `log Z` and
/// expected feature counts. Blanket-implemented.
pub trait Model: Successors + TransitionFeatures + CostToGoBound + Sync {}
impl<G: Successors + TransitionFeatures + CostToGoBound + Sync> Model for G {}

/// A graph with its admissible heuristic replaced by `heuristic(s)` (in cost units, for the
/// `theta` it was computed for), e.g. `alpha * h_soft` in the synthetic experiments.
#[derive(Debug, Clone)]
pub struct Guided<G, H> {
    /// The wrapped graph.
    pub graph: G,
    /// The replacement heuristic.
    pub heuristic: H,
}

impl<G: StateSpace, H> StateSpace for Guided<G, H> {
    type State = G::State;
    fn start(&self) -> Self::State {
        self.graph.start()
    }
    fn is_goal(&self, s: &Self::State) -> bool {
        self.graph.is_goal(s)
    }
}
impl<G: Successors, H> Successors for Guided<G, H> {
    fn successors(&self, s: &Self::State, out: &mut Vec<Transition<Self::State>>) {
        self.graph.successors(s, out);
    }
}
impl<G: Predecessors, H> Predecessors for Guided<G, H> {
    fn goal(&self) -> Self::State {
        self.graph.goal()
    }
    fn predecessors(&self, s: &Self::State, out: &mut Vec<Transition<Self::State>>) {
        self.graph.predecessors(s, out);
    }
}
impl<G: TransitionFeatures, H> TransitionFeatures for Guided<G, H> {
    fn num_features(&self) -> usize {
        self.graph.num_features()
    }
    fn features(&self, s: &Self::State, action: ActionId, out: &mut [f64]) {
        self.graph.features(s, action, out);
    }
    fn cost(&self, s: &Self::State, action: ActionId, theta: &[f64]) -> f64 {
        self.graph.cost(s, action, theta)
    }
}
impl<G: StateSpace, H: Fn(&G::State) -> f64> CostToGoBound for Guided<G, H> {
    fn cost_to_go_bound(&self, s: &Self::State, _theta: &[f64]) -> f64 {
        (self.heuristic)(s)
    }
}
impl<G: CostFromStartBound, H> CostFromStartBound for Guided<G, H> {
    fn cost_from_start_bound(&self, s: &Self::State, theta: &[f64]) -> f64 {
        self.graph.cost_from_start_bound(s, theta)
    }
}

// A shared reference to a graph is a graph: lets wrappers such as `Guided` borrow large graphs.
impl<G: StateSpace + ?Sized> StateSpace for &G {
    type State = G::State;
    fn start(&self) -> Self::State {
        (**self).start()
    }
    fn is_goal(&self, s: &Self::State) -> bool {
        (**self).is_goal(s)
    }
}
impl<G: Successors + ?Sized> Successors for &G {
    fn successors(&self, s: &Self::State, out: &mut Vec<Transition<Self::State>>) {
        (**self).successors(s, out);
    }
}
impl<G: Predecessors + ?Sized> Predecessors for &G {
    fn goal(&self) -> Self::State {
        (**self).goal()
    }
    fn predecessors(&self, s: &Self::State, out: &mut Vec<Transition<Self::State>>) {
        (**self).predecessors(s, out);
    }
}
impl<G: TransitionFeatures + ?Sized> TransitionFeatures for &G {
    fn num_features(&self) -> usize {
        (**self).num_features()
    }
    fn features(&self, s: &Self::State, action: ActionId, out: &mut [f64]) {
        (**self).features(s, action, out);
    }
    fn cost(&self, s: &Self::State, action: ActionId, theta: &[f64]) -> f64 {
        (**self).cost(s, action, theta)
    }
}
impl<G: CostToGoBound + ?Sized> CostToGoBound for &G {
    fn cost_to_go_bound(&self, s: &Self::State, theta: &[f64]) -> f64 {
        (**self).cost_to_go_bound(s, theta)
    }
    fn cost_to_go_upper_bound(&self, s: &Self::State, theta: &[f64]) -> f64 {
        (**self).cost_to_go_upper_bound(s, theta)
    }
    const COMPLETIONS: bool = G::COMPLETIONS;
    fn completion_features(&self, s: &Self::State, theta: &[f64], out: &mut [f64]) {
        (**self).completion_features(s, theta, out);
    }
}
impl<G: CostFromStartBound + ?Sized> CostFromStartBound for &G {
    fn cost_from_start_bound(&self, s: &Self::State, theta: &[f64]) -> f64 {
        (**self).cost_from_start_bound(s, theta)
    }
}
