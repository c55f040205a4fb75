//! Explicit finite decision processes stored as a [`petgraph`] graph, and a seeded generator of
//! random ones for tests.
//!
//! An [`ExplicitGraph`] has nodes `0..num_nodes` (the states, as `u32`), a start node and one or
//! more goal nodes. Each non-goal node has zero or more *actions*; an action has a feature vector
//! and one or more probability-weighted outcomes (a deterministic edge is one outcome with
//! probability 1). Action ids are local to their node: the `i`-th action added for a node has id
//! `i`. Goal nodes are terminal and may have no actions.
//!
//! Build one with [`ExplicitGraph::builder`], which validates everything at
//! [`build`](ExplicitGraphBuilder::build) and reports the first problem as
//! [`Error::MalformedGraph`] naming the offending action or node.
//!
//! ```
//! use ioc_core::explicit::ExplicitGraph;
//! # fn main() -> ioc_core::Result<()> {
//! // 0 -> 1 -> 2 (goal), plus a stochastic action out of 0.
//! let graph = ExplicitGraph::builder(3, 1)
//!     .edge(0, 1, &[1.0])
//!     .edge(1, 2, &[1.0])
//!     .action(0, &[2.0], &[(1, 0.5), (2, 0.5)])
//!     .build(0, &[2])?;
//! assert_eq!(graph.num_actions(0), 2);
//! # Ok(())
//! # }
//! ```

use petgraph::Direction;
use petgraph::graph::{DiGraph, NodeIndex};
use petgraph::visit::EdgeRef;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::graph::{
    ActionId, CostFromStartBound, CostToGoBound, Predecessors, StateSpace, Successors, Transition,
    TransitionFeatures,
};
use crate::numerics::dot;

/// Tolerance on `|sum_outcomes p - 1|` for one action.
pub const PROBABILITY_SUM_TOLERANCE: f64 = 1e-9;

/// Weight of one petgraph edge: one outcome of one action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Outcome {
    /// The action (local to the edge's source node) this outcome belongs to.
    pub action: ActionId,
    /// `ln p(target | source, action)`; `0.0` for a deterministic edge.
    pub log_prob: f64,
}

/// An explicit finite decision process backed by a `petgraph::graph::DiGraph`.
///
/// States are node indices (`u32`). See the [module documentation](self) for the model.
#[derive(Debug, Clone)]
pub struct ExplicitGraph {
    graph: DiGraph<(), Outcome, u32>,
    /// `action_offset[s]..action_offset[s + 1]` are the global indices of node `s`'s actions.
    action_offset: Vec<usize>,
    /// Row-major `num_actions x num_features` feature matrix, by global action index.
    features: Vec<f64>,
    num_features: usize,
    start: u32,
    goals: Vec<u32>,
    goal_flags: Vec<bool>,
    cost_to_go_bound: Option<Vec<f64>>,
    cost_from_start_bound: Option<Vec<f64>>,
}

/// One action recorded by the builder, validated at [`ExplicitGraphBuilder::build`].
#[derive(Debug, Clone)]
struct PendingAction {
    from: u32,
    features: std::ops::Range<usize>,
    outcomes: std::ops::Range<usize>,
}

/// Validating builder for [`ExplicitGraph`]; created by [`ExplicitGraph::builder`].
///
/// Adding actions never fails; all checks run in [`build`](Self::build), which reports the first
/// problem in the order the actions were added.
#[derive(Debug, Clone)]
#[must_use = "a builder does nothing until `build` is called"]
pub struct ExplicitGraphBuilder {
    num_nodes: usize,
    num_features: usize,
    actions: Vec<PendingAction>,
    features: Vec<f64>,
    outcomes: Vec<(u32, f64)>,
}

impl ExplicitGraphBuilder {
    /// Adds an action out of `from` with feature vector `features` and the given
    /// `(to, probability)` outcomes. Its id is the number of actions added for `from` before it.
    pub fn action(mut self, from: u32, features: &[f64], outcomes: &[(u32, f64)]) -> Self {
        let f0 = self.features.len();
        self.features.extend_from_slice(features);
        let o0 = self.outcomes.len();
        self.outcomes.extend_from_slice(outcomes);
        self.actions.push(PendingAction {
            from,
            features: f0..self.features.len(),
            outcomes: o0..self.outcomes.len(),
        });
        self
    }

    /// Adds a deterministic edge `from -> to`: an action with one outcome of probability 1.
    pub fn edge(self, from: u32, to: u32, features: &[f64]) -> Self {
        self.action(from, features, &[(to, 1.0)])
    }

    /// Number of actions added so far.
    #[must_use]
    pub fn num_actions(&self) -> usize {
        self.actions.len()
    }

    /// Validates everything and builds the graph with the given start and goal nodes.
    ///
    /// Fails with [`Error::MalformedGraph`] when: the node count does not fit a `u32` index;
    /// there are no goals; the start or a goal is out of range; an action starts or ends at a
    /// node out of range, starts at a goal (goals are terminal), has a feature vector of the
    /// wrong length or with a non-finite entry, has no outcomes, has a probability outside
    /// `(0, 1]`, or has probabilities that do not sum to 1 (within
    /// [`PROBABILITY_SUM_TOLERANCE`]). Duplicate goals are ignored.
    pub fn build(&self, start: u32, goals: &[u32]) -> Result<ExplicitGraph> {
        let n = self.num_nodes;
        let k = self.num_features;
        let malformed = |what: String| Err(Error::MalformedGraph { what });
        // NodeIndex::end() (u32::MAX) is petgraph's sentinel, so at most u32::MAX nodes.
        if n >= u32::MAX as usize {
            return malformed(format!("{n} nodes do not fit 32-bit node indices"));
        }
        if start as usize >= n {
            return malformed(format!(
                "start node {start} is out of range (the graph has {n} nodes)"
            ));
        }
        if goals.is_empty() {
            return malformed("no goal nodes were given".into());
        }
        let mut goal_flags = vec![false; n];
        let mut goal_list = Vec::with_capacity(goals.len());
        for &g in goals {
            if g as usize >= n {
                return malformed(format!(
                    "goal node {g} is out of range (the graph has {n} nodes)"
                ));
            }
            if !goal_flags[g as usize] {
                goal_flags[g as usize] = true;
                goal_list.push(g);
            }
        }

        let mut per_node = vec![0usize; n];
        for (index, pending) in self.actions.iter().enumerate() {
            self.check_action(index, pending, &per_node, &goal_flags)?;
            per_node[pending.from as usize] += 1;
        }

        // Actions grouped by source node (stable, so local ids follow the order added).
        let mut action_offset = Vec::with_capacity(n + 1);
        action_offset.push(0usize);
        for count in &per_node {
            let last = action_offset[action_offset.len() - 1];
            action_offset.push(last + count);
        }
        let mut order: Vec<usize> = (0..self.actions.len()).collect();
        order.sort_by_key(|&i| self.actions[i].from);
        let mut features = Vec::with_capacity(self.actions.len() * k);
        for &i in &order {
            features.extend_from_slice(&self.features[self.actions[i].features.clone()]);
        }

        let mut graph = DiGraph::<(), Outcome, u32>::with_capacity(n, self.outcomes.len());
        for _ in 0..n {
            graph.add_node(());
        }
        // petgraph lists a node's edges most recently added first; adding them in reverse makes
        // `successors` list actions (and outcomes) in increasing order.
        let mut local_ids = vec![0u32; self.actions.len()];
        let mut next_local = vec![0u32; n];
        for &i in &order {
            let from = self.actions[i].from as usize;
            local_ids[i] = next_local[from];
            next_local[from] += 1;
        }
        for &i in order.iter().rev() {
            let pending = &self.actions[i];
            for &(to, p) in self.outcomes[pending.outcomes.clone()].iter().rev() {
                graph.add_edge(
                    NodeIndex::new(pending.from as usize),
                    NodeIndex::new(to as usize),
                    Outcome {
                        action: local_ids[i],
                        log_prob: p.ln(),
                    },
                );
            }
        }

        Ok(ExplicitGraph {
            graph,
            action_offset,
            features,
            num_features: k,
            start,
            goals: goal_list,
            goal_flags,
            cost_to_go_bound: None,
            cost_from_start_bound: None,
        })
    }
}

impl ExplicitGraphBuilder {
    /// Validates action `index` (see [`build`](Self::build)); `per_node` counts the actions of
    /// each node before it.
    fn check_action(
        &self,
        index: usize,
        pending: &PendingAction,
        per_node: &[usize],
        goal_flags: &[bool],
    ) -> Result<()> {
        let n = self.num_nodes;
        let k = self.num_features;
        let malformed = |what: String| Err(Error::MalformedGraph { what });
        let from = pending.from;
        if from as usize >= n {
            return malformed(format!(
                "action #{index} (in the order added) starts at node {from}, which is out of range (the graph has {n} nodes)"
            ));
        }
        let local = per_node[from as usize];
        let name = format!("action {local} of node {from} (#{index} in the order added)");
        if goal_flags[from as usize] {
            return malformed(format!(
                "{name}: node {from} is a goal, and goal states are terminal"
            ));
        }
        let features = &self.features[pending.features.clone()];
        if features.len() != k {
            return malformed(format!(
                "{name}: has {} features, expected {k}",
                features.len()
            ));
        }
        if let Some((i, x)) = features.iter().enumerate().find(|(_, x)| !x.is_finite()) {
            return malformed(format!("{name}: feature {i} is {x}, not finite"));
        }
        let outcomes = &self.outcomes[pending.outcomes.clone()];
        if outcomes.is_empty() {
            return malformed(format!("{name}: has no outcomes"));
        }
        let mut total = 0.0;
        for &(to, p) in outcomes {
            if to as usize >= n {
                return malformed(format!(
                    "{name}: outcome node {to} is out of range (the graph has {n} nodes)"
                ));
            }
            if !(p > 0.0 && p <= 1.0) {
                return malformed(format!(
                    "{name}: probability {p} of the outcome to node {to} is not in (0, 1]"
                ));
            }
            total += p;
        }
        if (total - 1.0).abs() > PROBABILITY_SUM_TOLERANCE {
            return malformed(format!(
                "{name}: outcome probabilities sum to {total}, not 1"
            ));
        }
        Ok(())
    }
}

impl ExplicitGraph {
    /// Starts a builder for a graph with `num_nodes` nodes and `num_features` features per action.
    pub fn builder(num_nodes: usize, num_features: usize) -> ExplicitGraphBuilder {
        ExplicitGraphBuilder {
            num_nodes,
            num_features,
            actions: Vec::new(),
            features: Vec::new(),
            outcomes: Vec::new(),
        }
    }

    /// Sets the admissible cost-to-go bound `h_hat(s)` returned by [`CostToGoBound`] (one value
    /// per node; `-inf` entries are allowed). The values are used as given for every `theta`, so
    /// they must be lower bounds on `h_soft` for the weights the graph is used with.
    ///
    /// Fails with [`Error::InvalidParameter`] on a length mismatch or a `NaN`/`+inf` entry.
    pub fn with_heuristic(mut self, bound: Vec<f64>) -> Result<Self> {
        self.cost_to_go_bound = Some(self.check_bound("heuristic", bound)?);
        Ok(self)
    }

    /// Sets the lower bound `d_hat(s)` on the soft distance from the start returned by
    /// [`CostFromStartBound`]; as [`with_heuristic`](Self::with_heuristic).
    pub fn with_start_bound(mut self, bound: Vec<f64>) -> Result<Self> {
        self.cost_from_start_bound = Some(self.check_bound("start_bound", bound)?);
        Ok(self)
    }

    fn check_bound(&self, name: &'static str, bound: Vec<f64>) -> Result<Vec<f64>> {
        if bound.len() != self.num_nodes() {
            return Err(Error::InvalidParameter {
                name,
                reason: format!("has {} entries for {} nodes", bound.len(), self.num_nodes()),
            });
        }
        if let Some((i, x)) = bound
            .iter()
            .enumerate()
            .find(|(_, x)| x.is_nan() || **x == f64::INFINITY)
        {
            return Err(Error::InvalidParameter {
                name,
                reason: format!("entry {i} is {x}"),
            });
        }
        Ok(bound)
    }

    /// Number of nodes (states).
    #[must_use]
    pub fn num_nodes(&self) -> usize {
        self.graph.node_count()
    }

    /// Number of actions of node `s` (0 for goals and out-of-range nodes).
    #[must_use]
    pub fn num_actions(&self, s: u32) -> usize {
        let s = s as usize;
        if s + 1 < self.action_offset.len() {
            self.action_offset[s + 1] - self.action_offset[s]
        } else {
            0
        }
    }

    /// Total number of actions.
    #[must_use]
    pub fn total_actions(&self) -> usize {
        self.action_offset.last().copied().unwrap_or(0)
    }

    /// Total number of transitions (action outcomes, i.e. petgraph edges).
    #[must_use]
    pub fn num_transitions(&self) -> usize {
        self.graph.edge_count()
    }

    /// The goal nodes, in the order first given to [`build`](ExplicitGraphBuilder::build).
    #[must_use]
    pub fn goals(&self) -> &[u32] {
        &self.goals
    }

    /// The underlying petgraph graph: one edge per action outcome.
    #[must_use]
    pub fn graph(&self) -> &DiGraph<(), Outcome, u32> {
        &self.graph
    }

    /// The feature vector of `action` in node `s`, if both exist.
    #[must_use]
    pub fn action_features(&self, s: u32, action: ActionId) -> Option<&[f64]> {
        let global = self.global_action(s, action)?;
        let k = self.num_features;
        Some(&self.features[global * k..(global + 1) * k])
    }

    fn global_action(&self, s: u32, action: ActionId) -> Option<usize> {
        (usize::try_from(action).ok()? < self.num_actions(s))
            .then(|| self.action_offset[s as usize] + action as usize)
    }
}

impl StateSpace for ExplicitGraph {
    type State = u32;
    fn start(&self) -> u32 {
        self.start
    }
    fn is_goal(&self, s: &u32) -> bool {
        self.goal_flags.get(*s as usize).copied().unwrap_or(false)
    }
}

impl Successors for ExplicitGraph {
    /// Lists actions in increasing id order, each action's outcomes in the order given.
    /// Out-of-range nodes have no successors.
    fn successors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        out.extend(
            self.graph
                .edges(NodeIndex::new(*s as usize))
                .map(|e| Transition {
                    action: e.weight().action,
                    next: e.target().index() as u32,
                    log_prob: e.weight().log_prob,
                }),
        );
    }
}

impl Predecessors for ExplicitGraph {
    /// The first goal given to [`build`](ExplicitGraphBuilder::build). With several goals a
    /// reverse search from this one alone sees only part of the paths; use
    /// [`ExplicitGraph::goals`] for all of them.
    fn goal(&self) -> u32 {
        self.goals[0]
    }
    fn predecessors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        out.extend(
            self.graph
                .edges_directed(NodeIndex::new(*s as usize), Direction::Incoming)
                .map(|e| Transition {
                    action: e.weight().action,
                    next: e.source().index() as u32,
                    log_prob: e.weight().log_prob,
                }),
        );
    }
}

impl TransitionFeatures for ExplicitGraph {
    fn num_features(&self) -> usize {
        self.num_features
    }
    /// Copies the stored features; for an action that does not exist (never produced by
    /// [`successors`](Successors::successors)) it writes zeros.
    fn features(&self, s: &u32, action: ActionId, out: &mut [f64]) {
        if let Some(f) = self.action_features(*s, action) {
            out[..f.len()].copy_from_slice(f);
        } else {
            debug_assert!(
                false,
                "features of a nonexistent action {action} of node {s}"
            );
            out.fill(0.0);
        }
    }
    fn cost(&self, s: &u32, action: ActionId, theta: &[f64]) -> f64 {
        self.action_features(*s, action)
            .map_or(0.0, |f| dot(theta, f))
    }
}

impl CostToGoBound for ExplicitGraph {
    /// The bound set by [`ExplicitGraph::with_heuristic`], else `-inf` (always admissible).
    /// `theta` is ignored.
    fn cost_to_go_bound(&self, s: &u32, _theta: &[f64]) -> f64 {
        self.cost_to_go_bound
            .as_ref()
            .and_then(|h| h.get(*s as usize).copied())
            .unwrap_or(f64::NEG_INFINITY)
    }
}

impl CostFromStartBound for ExplicitGraph {
    /// The bound set by [`ExplicitGraph::with_start_bound`], else `-inf` (always admissible).
    /// `theta` is ignored.
    fn cost_from_start_bound(&self, s: &u32, _theta: &[f64]) -> f64 {
        self.cost_from_start_bound
            .as_ref()
            .and_then(|d| d.get(*s as usize).copied())
            .unwrap_or(f64::NEG_INFINITY)
    }
}

/// Parameters of [`random_graph`]. Out-of-range values are clamped (see each field).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RandomGraphParams {
    /// Number of nodes, clamped to `2..=`[`MAX_NODES`](Self::MAX_NODES).
    pub nodes: usize,
    /// Random actions per non-goal node, besides the chain edge (clamped to `0..=nodes`).
    pub out_degree: usize,
    /// Features per action, at least 1. Feature 0 is the constant 1; the others are uniform
    /// in `[0, 1)`.
    pub num_features: usize,
    /// Whether random actions have 1 to 3 outcomes with random probabilities (else 1).
    pub stochastic: bool,
    /// Number of goal nodes (the last `goals` nodes), clamped to `1..=nodes - 1`.
    pub goals: usize,
    /// Whether about a quarter of the non-goal nodes (never the start) get no chain edge, so
    /// some may be unable to reach a goal.
    pub dead_ends: bool,
    /// Convergence margin `m > 0` (at least 0.01): under
    /// [`convergent_theta`](Self::convergent_theta) every soft adjacency row sums to at most
    /// `e^{-m}`, so the spectral radius is at most `e^{-m}`.
    pub margin: f64,
}

impl Default for RandomGraphParams {
    fn default() -> Self {
        Self {
            nodes: 20,
            out_degree: 3,
            num_features: 3,
            stochastic: false,
            goals: 1,
            dead_ends: false,
            margin: 0.25,
        }
    }
}

impl RandomGraphParams {
    /// Largest supported node count.
    pub const MAX_NODES: usize = 200;

    /// The parameters with every field clamped to its documented range.
    #[must_use]
    pub fn clamped(&self) -> Self {
        let nodes = self.nodes.clamp(2, Self::MAX_NODES);
        Self {
            nodes,
            out_degree: self.out_degree.min(nodes),
            num_features: self.num_features.max(1),
            stochastic: self.stochastic,
            goals: self.goals.clamp(1, nodes - 1),
            dead_ends: self.dead_ends,
            margin: self.margin.max(0.01),
        }
    }

    /// Cost weights under which graphs from these parameters converge: `theta_0 =
    /// ln(1 + out_degree) + margin` on the constant feature and `1.0` on the others. Since all
    /// features are nonnegative, every action costs at least `theta_0`, so each row of the soft
    /// adjacency sums to at most `(1 + out_degree) e^{-theta_0} = e^{-margin} < 1`.
    #[must_use]
    pub fn convergent_theta(&self) -> Vec<f64> {
        let p = self.clamped();
        let mut theta = vec![1.0; p.num_features];
        theta[0] = ((1 + p.out_degree) as f64).ln() + p.margin;
        theta
    }
}

/// A seeded random [`ExplicitGraph`] (`ChaCha8`; the same seed and parameters give the same graph).
///
/// Node 0 is the start and the last `goals` nodes are the goals. A deterministic chain edge
/// links each chain node to the next one up to the first goal, so a goal is always reachable
/// (with [`dead_ends`](RandomGraphParams::dead_ends), nodes `i % 4 == 3` are left out of the
/// chain). Every non-goal node also gets `out_degree` random actions to uniformly random nodes
/// (self-loops and back edges included, so the graph has cycles). Features are nonnegative;
/// pair the graph with [`RandomGraphParams::convergent_theta`] for a finite partition function.
/// Cost: `O(nodes * out_degree)`.
#[must_use]
pub fn random_graph(seed: u64, params: RandomGraphParams) -> ExplicitGraph {
    let p = params.clamped();
    let n = p.nodes as u32;
    let k = p.num_features;
    let first_goal = n - p.goals as u32;
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut features = vec![0.0; k];
    let draw_features = |rng: &mut ChaCha8Rng, f: &mut [f64]| {
        f[0] = 1.0;
        for x in &mut f[1..] {
            *x = rng.random::<f64>();
        }
    };
    let on_chain = |s: u32| !(p.dead_ends && s % 4 == 3) || s == 0;
    let mut builder = ExplicitGraph::builder(p.nodes, k);
    let mut outcomes: Vec<(u32, f64)> = Vec::with_capacity(3);
    for s in 0..first_goal {
        if on_chain(s) {
            let next = (s + 1..first_goal)
                .find(|&t| on_chain(t))
                .unwrap_or(first_goal);
            draw_features(&mut rng, &mut features);
            builder = builder.edge(s, next, &features);
        }
        for _ in 0..p.out_degree {
            draw_features(&mut rng, &mut features);
            outcomes.clear();
            let count = if p.stochastic {
                rng.random_range(1..=3usize)
            } else {
                1
            };
            let weights: Vec<f64> = (0..count).map(|_| 0.1 + rng.random::<f64>()).collect();
            let total: f64 = weights.iter().sum();
            for w in weights {
                outcomes.push((rng.random_range(0..n), w / total));
            }
            builder = builder.action(s, &features, &outcomes);
        }
    }
    let goals: Vec<u32> = (first_goal..n).collect();
    // Valid by construction: all nodes are in range, goals have no actions, probabilities are
    // positive and normalised.
    builder
        .build(0, &goals)
        .expect("random graphs are valid by construction")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn malformed_message(result: Result<ExplicitGraph>) -> String {
        match result {
            Err(Error::MalformedGraph { what }) => what,
            other => panic!("expected MalformedGraph, got {other:?}"),
        }
    }

    #[test]
    #[allow(clippy::float_cmp)] // stored values are copied exactly
    fn builds_and_answers_queries() -> Result<()> {
        let g = ExplicitGraph::builder(4, 2)
            .edge(0, 1, &[1.0, 0.0])
            .action(0, &[0.5, 2.0], &[(2, 0.25), (3, 0.75)])
            .edge(1, 3, &[1.0, 1.0])
            .edge(2, 0, &[0.0, 1.0])
            .build(0, &[3])?;
        assert_eq!(g.num_nodes(), 4);
        assert_eq!(g.total_actions(), 4);
        assert_eq!(g.num_transitions(), 5);
        assert_eq!(g.num_actions(0), 2);
        assert_eq!(g.num_actions(3), 0);
        assert!(g.is_goal(&3) && !g.is_goal(&0) && !g.is_goal(&99));
        assert_eq!(g.goal(), 3);
        let mut out = Vec::new();
        g.successors(&0, &mut out);
        let got: Vec<(u32, u32)> = out.iter().map(|t| (t.action, t.next)).collect();
        assert_eq!(got, vec![(0, 1), (1, 2), (1, 3)]);
        assert!((out[1].log_prob - 0.25f64.ln()).abs() < 1e-15);
        assert!(out[0].log_prob.abs() < f64::EPSILON);
        out.clear();
        g.predecessors(&3, &mut out);
        let mut preds: Vec<(u32, u32)> = out.iter().map(|t| (t.next, t.action)).collect();
        preds.sort_unstable();
        assert_eq!(preds, vec![(0, 1), (1, 0)]);
        let mut f = [0.0; 2];
        g.features(&0, 1, &mut f);
        assert_eq!(f, [0.5, 2.0]);
        assert!((g.cost(&0, 1, &[2.0, 1.0]) - 3.0).abs() < 1e-15);
        assert_eq!(g.cost_to_go_bound(&0, &[1.0, 1.0]), f64::NEG_INFINITY);
        let g = g
            .with_heuristic(vec![0.5, 1.0, 2.0, 0.0])?
            .with_start_bound(vec![0.0, 1.0, 1.0, 2.0])?;
        assert!((g.cost_to_go_bound(&2, &[]) - 2.0).abs() < f64::EPSILON);
        assert!((g.cost_from_start_bound(&3, &[]) - 2.0).abs() < f64::EPSILON);
        assert!(g.clone().with_heuristic(vec![0.0; 3]).is_err());
        assert!(g.with_heuristic(vec![f64::NAN; 4]).is_err());
        Ok(())
    }

    #[test]
    fn malformed_cases_name_the_problem() {
        let base = || ExplicitGraph::builder(3, 1);
        let cases: Vec<(Result<ExplicitGraph>, &str)> = vec![
            (base().edge(0, 1, &[1.0]).build(0, &[]), "no goal"),
            (
                base().edge(0, 1, &[1.0]).build(7, &[2]),
                "start node 7 is out of range",
            ),
            (
                base().edge(0, 1, &[1.0]).build(0, &[5]),
                "goal node 5 is out of range",
            ),
            (
                base().edge(9, 1, &[1.0]).build(0, &[2]),
                "starts at node 9, which is out of range",
            ),
            (
                base().edge(0, 1, &[1.0]).edge(0, 4, &[1.0]).build(0, &[2]),
                "action 1 of node 0",
            ),
            (
                base().edge(0, 4, &[1.0]).build(0, &[2]),
                "outcome node 4 is out of range",
            ),
            (
                base().edge(0, 1, &[1.0, 2.0]).build(0, &[2]),
                "has 2 features, expected 1",
            ),
            (
                base().edge(0, 1, &[f64::NAN]).build(0, &[2]),
                "feature 0 is NaN",
            ),
            (
                base().edge(0, 1, &[f64::INFINITY]).build(0, &[2]),
                "not finite",
            ),
            (base().action(0, &[1.0], &[]).build(0, &[2]), "no outcomes"),
            (
                base().action(0, &[1.0], &[(1, 1.5)]).build(0, &[2]),
                "probability 1.5",
            ),
            (
                base()
                    .action(0, &[1.0], &[(1, 0.0), (2, 1.0)])
                    .build(0, &[2]),
                "probability 0",
            ),
            (
                base()
                    .action(0, &[1.0], &[(1, -0.5), (2, 1.5)])
                    .build(0, &[2]),
                "not in (0, 1]",
            ),
            (
                base()
                    .action(0, &[1.0], &[(1, 0.5), (2, 0.4)])
                    .build(0, &[2]),
                "sum to 0.9",
            ),
            (base().edge(2, 1, &[1.0]).build(0, &[2]), "node 2 is a goal"),
        ];
        for (i, (result, needle)) in cases.into_iter().enumerate() {
            let what = malformed_message(result);
            assert!(
                what.contains(needle),
                "case {i}: {what:?} does not mention {needle:?}"
            );
        }
        // Within tolerance is accepted.
        assert!(
            base()
                .action(0, &[1.0], &[(1, 0.5), (2, 0.5 + 1e-12)])
                .build(0, &[2])
                .is_ok()
        );
    }

    #[test]
    fn random_graphs_are_seeded_and_well_formed() {
        for stochastic in [false, true] {
            for dead_ends in [false, true] {
                let params = RandomGraphParams {
                    nodes: 30,
                    out_degree: 4,
                    stochastic,
                    goals: 2,
                    dead_ends,
                    ..Default::default()
                };
                let a = random_graph(7, params);
                let b = random_graph(7, params);
                let c = random_graph(8, params);
                assert_eq!(a.num_transitions(), b.num_transitions());
                assert_eq!(a.features, b.features);
                assert_ne!(a.features, c.features);
                assert_eq!(a.goals(), &[28, 29]);
                let theta = params.convergent_theta();
                assert_eq!(theta.len(), 3);
                // Every row of the soft adjacency sums to at most e^{-margin}.
                for s in 0..30 {
                    let mut out = Vec::new();
                    a.successors(&s, &mut out);
                    let row: f64 = out
                        .iter()
                        .map(|t| (-a.cost(&s, t.action, &theta) + t.log_prob).exp())
                        .sum();
                    assert!(
                        row <= (-params.margin).exp() + 1e-12,
                        "row {s} sums to {row}"
                    );
                    assert_eq!(a.is_goal(&s), out.is_empty());
                }
            }
        }
        let p = RandomGraphParams {
            nodes: 1,
            goals: 5,
            num_features: 0,
            margin: f64::NAN,
            ..Default::default()
        }
        .clamped();
        assert_eq!((p.nodes, p.goals, p.num_features), (2, 1, 1));
        assert!((p.margin - 0.01).abs() < f64::EPSILON);
    }
}
