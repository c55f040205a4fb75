//! The two directions a SoftStar search can run in, behind one small trait, so the forward
//! search (Algorithm 4) and the reverse half of bidirectional search (Algorithm 5) share code.

use ioc_core::{CostFromStartBound, Model, Predecessors, Transition};

/// What the search engine needs from a direction.
pub(crate) trait Direction: Sync {
    type State: Copy + Eq + std::hash::Hash + std::fmt::Debug + Send + Sync;
    /// Where mass starts (forward: start; reverse: goal).
    fn source(&self) -> Self::State;
    /// The graph's start state (named in errors, whichever direction runs).
    fn start(&self) -> Self::State;
    /// Whether reaching `s` completes a path (forward: a goal; reverse: the start).
    fn is_target(&self, s: &Self::State) -> bool;
    /// Whether a target is terminal (forward: goals are; reverse: paths may revisit the start).
    fn target_is_terminal(&self) -> bool;
    /// Neighbours in this direction.
    fn neighbours(&self, s: &Self::State, out: &mut Vec<Transition<Self::State>>);
    /// Admissible lower bound on the soft cost from `s` to the target in this direction.
    fn heuristic(&self, s: &Self::State) -> f64;
    /// `ln` of a lower bound on the target mass of the paths from `s` (`-inf`: none known).
    fn goal_mass_lower(&self, _s: &Self::State) -> f64 {
        f64::NEG_INFINITY
    }
    /// Whether `goal_mass_lower` is the weight of known paths (completions) whose expected
    /// features [`Self::completion_features`] adds: then it serves feature passes too.
    fn has_completions(&self) -> bool {
        false
    }
    /// Adds the completions' expected features of `s` to `out` (see `has_completions`).
    fn completion_features(&self, _s: &Self::State, _out: &mut [f64]) {}
    /// Cost of the forward transition behind the edge `s -> tr.next` of this direction.
    fn cost(&self, s: &Self::State, tr: &Transition<Self::State>) -> f64;
    /// Features of the forward transition behind the edge `s -> tr.next`.
    fn features(&self, s: &Self::State, tr: &Transition<Self::State>, out: &mut [f64]);
    /// Feature count.
    fn num_features(&self) -> usize;
}

/// Forward search from the start towards the goals.
pub(crate) struct Forward<'a, G> {
    pub graph: &'a G,
    pub theta: &'a [f64],
    pub guided: bool,
}

impl<G: Model> Direction for Forward<'_, G> {
    type State = G::State;
    fn source(&self) -> G::State {
        self.graph.start()
    }
    fn start(&self) -> G::State {
        self.graph.start()
    }
    fn is_target(&self, s: &G::State) -> bool {
        self.graph.is_goal(s)
    }
    fn target_is_terminal(&self) -> bool {
        true
    }
    fn neighbours(&self, s: &G::State, out: &mut Vec<Transition<G::State>>) {
        self.graph.successors(s, out);
    }
    fn heuristic(&self, s: &G::State) -> f64 {
        if self.guided {
            self.graph.cost_to_go_bound(s, self.theta)
        } else {
            0.0
        }
    }
    /// From the graph's upper bound on the cost-to-go (guided searches only: the unguided
    /// baseline uses no domain knowledge).
    fn goal_mass_lower(&self, s: &G::State) -> f64 {
        if self.guided {
            let up = self.graph.cost_to_go_upper_bound(s, self.theta);
            if up.is_nan() { f64::NEG_INFINITY } else { -up }
        } else {
            f64::NEG_INFINITY
        }
    }
    fn has_completions(&self) -> bool {
        self.guided && G::COMPLETIONS
    }
    fn completion_features(&self, s: &G::State, out: &mut [f64]) {
        self.graph.completion_features(s, self.theta, out);
    }
    fn cost(&self, s: &G::State, tr: &Transition<G::State>) -> f64 {
        self.graph.cost(s, tr.action, self.theta)
    }
    fn features(&self, s: &G::State, tr: &Transition<G::State>, out: &mut [f64]) {
        self.graph.features(s, tr.action, out);
    }
    fn num_features(&self) -> usize {
        self.graph.num_features()
    }
}

/// Reverse search from the (single) goal towards the start over reversed transitions.
pub(crate) struct Reverse<'a, G> {
    pub graph: &'a G,
    pub theta: &'a [f64],
    pub guided: bool,
}

impl<G: Model + Predecessors + CostFromStartBound> Direction for Reverse<'_, G> {
    type State = G::State;
    fn source(&self) -> G::State {
        self.graph.goal()
    }
    fn start(&self) -> G::State {
        self.graph.start()
    }
    fn is_target(&self, s: &G::State) -> bool {
        *s == self.graph.start()
    }
    fn target_is_terminal(&self) -> bool {
        false
    }
    fn neighbours(&self, s: &G::State, out: &mut Vec<Transition<G::State>>) {
        self.graph.predecessors(s, out);
    }
    fn heuristic(&self, s: &G::State) -> f64 {
        if self.guided {
            self.graph.cost_from_start_bound(s, self.theta)
        } else {
            0.0
        }
    }
    fn cost(&self, _s: &G::State, tr: &Transition<G::State>) -> f64 {
        // The reversed edge s <- p stands for the forward transition p -> s.
        self.graph.cost(&tr.next, tr.action, self.theta)
    }
    fn features(&self, _s: &G::State, tr: &Transition<G::State>, out: &mut [f64]) {
        self.graph.features(&tr.next, tr.action, out);
    }
    fn num_features(&self) -> usize {
        self.graph.num_features()
    }
}
