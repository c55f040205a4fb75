//! Exact inference on finite graphs: `log Z`, `h_soft`, `d_soft` and expected feature counts
//! over all start-to-goal paths (thesis ch. 4, eq. 4.6), the reference every approximate
//! engine is tested against.
//!
//! Semantics (path-probability `MaxEnt`, object (a) of the design notes): a path from the start to
//! its *first* goal state has weight `exp(-sum of costs) * product of transition
//! probabilities`; goal states are terminal. With the soft adjacency
//! `A(s, t) = sum_a exp(-cost(s, a)) p(t | s, a)` (goal rows zero), the masses
//! `x(s) = sum of weights of paths s -> goal` and `y(s) = sum of weights of paths start -> s`
//! solve `(I - A) x = e_goals` and `(I - A)^T y = e_start`; `h_soft = -ln x`,
//! `d_soft = -ln y`, and `log Z = -h_soft(start)` (`= -d_soft(goal)` for a single goal).
//!
//! Only *relevant* states — reachable from the start and able to reach a goal — carry goal-path
//! mass, and the solution covers exactly those (every path from the start to a relevant state
//! stays among relevant states, so their `d_soft` is exact too). `Z` is finite iff the soft
//! adjacency restricted to them has spectral radius `< 1`; otherwise the methods return
//! [`Error::Divergent`]. Negative-cost cycles are one such case.
//!
//! Two methods, same answer:
//! - [`dense`]: a direct solve with an in-place partial-pivoting LU (faer) of the dense
//!   `n x n` matrix, refined against the graph; `8 n^2` bytes, `O(n^3)` time; for up to a few
//!   ten thousand states;
//! - [`sparse`]: Gauss–Seidel sweeps on compressed adjacency lists, rescaled per state so that
//!   masses like `e^{-3000}` do not underflow; for millions of states and edges.
//!
//! [`ExactEngine`] wraps both as an [`InferenceEngine`].

mod iterative;
mod lu;
mod sample;
mod spectral;
#[cfg(test)]
mod tests;

use std::collections::HashMap;
use std::collections::hash_map::Entry;
use std::fmt::Debug;
use std::hash::Hash;

use rayon::prelude::*;

pub use iterative::sparse;
pub use lu::dense;

use crate::error::{Error, Result};
use crate::graph::{ActionId, Model, Successors, Transition, TransitionFeatures};
use crate::inference::{Inference, InferenceEngine, StateValues, TracePoint};

/// Options shared by [`dense`] and [`sparse`].
#[derive(Debug, Clone, PartialEq)]
pub struct ExactOptions {
    /// Largest number of reachable states enumerated before failing with
    /// [`Error::TooLarge`]. [`dense`] also fails with `TooLarge` when its `8 n^2`-byte matrix
    /// cannot be allocated.
    pub max_states: usize,
    /// Target relative accuracy of every mass. [`sparse`]: stop when the largest relative
    /// change of a sweep, scaled by `r / (1 - r)` with `r` the estimated contraction rate, is
    /// below this. [`dense`]: refine the LU solution until the largest relative correction,
    /// times the assumed error reduction per step, is below this.
    pub tolerance: f64,
    /// [`sparse`]: largest number of sweeps per direction before [`Error::NotConverged`]; both
    /// methods also cap their spectral-radius power iteration by it.
    pub max_iterations: usize,
    /// Whether to compute expected feature counts (eq. 4.4, summed over transitions).
    pub expected_features: bool,
}

impl Default for ExactOptions {
    /// `max_states` 16,000,000, `tolerance` 1e-12, `max_iterations` 100,000, expected features
    /// on.
    fn default() -> Self {
        Self {
            max_states: 16_000_000,
            tolerance: 1e-12,
            max_iterations: 100_000,
            expected_features: true,
        }
    }
}

/// The exact soft values of every relevant state (reachable from the start and able to reach a
/// goal), in breadth-first order from the start (so `states[0]` is the start).
#[derive(Debug, Clone)]
pub struct ExactSolution<S> {
    /// The relevant states; `states[0]` is the start.
    pub states: Vec<S>,
    /// `log Z = -h_soft(start)`, summed over all goals.
    pub log_partition: f64,
    /// `h_soft(states[i])`; `0` at goals.
    pub h_soft: Vec<f64>,
    /// `d_soft(states[i])`; the empty path counts, so `d_soft(start) <= 0`.
    pub d_soft: Vec<f64>,
    /// `E[sum_t f(s_t, a_t)]` under the path distribution, when requested.
    pub expected_features: Option<Vec<f64>>,
    /// Estimated spectral radius of the soft adjacency on the relevant states (power
    /// iteration; `< 1` whenever a solution is returned).
    pub spectral_radius: f64,
    /// Wall-clock seconds spent.
    pub seconds: f64,
    index: HashMap<S, usize, FxBuild>,
    transitions: u64,
}

impl<S> ExactSolution<S> {
    /// Transitions enumerated (out of all reachable non-goal states).
    #[must_use]
    pub fn transitions(&self) -> u64 {
        self.transitions
    }
}

impl<S: Copy + Eq + Hash> ExactSolution<S> {
    fn new(
        states: Vec<S>,
        log_partition: f64,
        h_soft: Vec<f64>,
        d_soft: Vec<f64>,
        spectral_radius: f64,
    ) -> Self {
        let index = index_map(&states);
        Self {
            states,
            log_partition,
            h_soft,
            d_soft,
            expected_features: None,
            spectral_radius,
            seconds: 0.0,
            index,
            transitions: 0,
        }
    }

    /// Position of `s` in [`states`](Self::states), if it is a relevant state.
    #[must_use]
    pub fn index_of(&self, s: &S) -> Option<usize> {
        self.index.get(s).copied()
    }

    /// `h_soft(s)`; `+inf` for states not in the solution (unreachable from the start, or unable
    /// to reach a goal — for the latter `+inf` is the exact value).
    #[must_use]
    pub fn h_soft_of(&self, s: &S) -> f64 {
        self.index_of(s).map_or(f64::INFINITY, |i| self.h_soft[i])
    }

    /// `d_soft(s)`; `+inf` for states not in the solution (for states that cannot reach a
    /// goal this is "not computed": they carry no goal-path mass).
    #[must_use]
    pub fn d_soft_of(&self, s: &S) -> f64 {
        self.index_of(s).map_or(f64::INFINITY, |i| self.d_soft[i])
    }

    /// The solution as an [`Inference`]: bound `0`, converged, one trace point, every state's
    /// values, `expanded` = number of states.
    #[must_use]
    pub fn into_inference(self) -> Inference<S> {
        let states = self
            .states
            .iter()
            .zip(self.h_soft.iter().zip(&self.d_soft))
            .map(|(&state, (&h_soft, &d_soft))| StateValues {
                state,
                d_soft,
                h_soft,
            })
            .collect();
        let expanded = self.states.len() as u64;
        Inference {
            log_partition: self.log_partition,
            bound: 0.0,
            converged: true,
            expected_features: self.expected_features,
            states,
            expanded,
            expansions: expanded,
            trace: vec![TracePoint {
                seconds: self.seconds,
                log_partition: self.log_partition,
                bound: 0.0,
                work: self.transitions,
            }],
            seconds: self.seconds,
        }
    }
}

/// Which exact method an [`ExactEngine`] uses.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum ExactMethod {
    /// [`dense`]: direct LU solve.
    Dense,
    /// [`sparse`]: rescaled Gauss–Seidel iteration.
    #[default]
    Sparse,
}

/// Exact inference as an [`InferenceEngine`] (always computes expected feature counts).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct ExactEngine {
    /// The method.
    pub method: ExactMethod,
    /// Its options (`expected_features` is forced on by [`InferenceEngine::infer`]).
    pub options: ExactOptions,
}

impl ExactEngine {
    /// A dense engine with default options.
    #[must_use]
    pub fn dense() -> Self {
        Self {
            method: ExactMethod::Dense,
            options: ExactOptions::default(),
        }
    }

    /// A sparse engine with default options.
    #[must_use]
    pub fn sparse() -> Self {
        Self {
            method: ExactMethod::Sparse,
            options: ExactOptions::default(),
        }
    }

    /// Runs the configured method with the configured options.
    pub fn solve<G>(&self, graph: &G, theta: &[f64]) -> Result<ExactSolution<G::State>>
    where
        G: Successors + TransitionFeatures + Sync,
    {
        match self.method {
            ExactMethod::Dense => dense(graph, theta, &self.options),
            ExactMethod::Sparse => sparse(graph, theta, &self.options),
        }
    }
}

impl InferenceEngine for ExactEngine {
    type Error = Error;
    fn infer<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
        let engine = Self {
            method: self.method,
            options: ExactOptions {
                expected_features: true,
                ..self.options.clone()
            },
        };
        Ok(engine.solve(graph, theta)?.into_inference())
    }
}

// ---------------------------------------------------------------------------------------------
// Shared internals.

pub(crate) use crate::hash::FxBuild;

fn index_map<S: Copy + Eq + Hash>(states: &[S]) -> HashMap<S, usize, FxBuild> {
    let mut index = HashMap::with_capacity_and_hasher(states.len(), FxBuild);
    for (i, &s) in states.iter().enumerate() {
        index.insert(s, i);
    }
    index
}

/// Checks `theta` and the options.
fn validate<G: TransitionFeatures>(graph: &G, theta: &[f64], options: &ExactOptions) -> Result<()> {
    if theta.len() != graph.num_features() {
        return Err(Error::InvalidParameter {
            name: "theta",
            reason: format!(
                "has {} entries, the graph has {} features",
                theta.len(),
                graph.num_features()
            ),
        });
    }
    if let Some((i, x)) = theta.iter().enumerate().find(|(_, x)| !x.is_finite()) {
        return Err(Error::InvalidParameter {
            name: "theta",
            reason: format!("entry {i} is {x}, not finite"),
        });
    }
    if !(options.tolerance.is_finite() && options.tolerance > 0.0) {
        return Err(Error::InvalidParameter {
            name: "tolerance",
            reason: format!("{} is not a positive finite number", options.tolerance),
        });
    }
    if options.max_iterations == 0 {
        return Err(Error::InvalidParameter {
            name: "max_iterations",
            reason: "must be at least 1".into(),
        });
    }
    if options.max_states == 0 {
        return Err(Error::InvalidParameter {
            name: "max_states",
            reason: "must be at least 1".into(),
        });
    }
    Ok(())
}

/// The states reachable from the start, in breadth-first order (index 0 is the start).
struct Reachable<S> {
    states: Vec<S>,
    index: HashMap<S, u32, FxBuild>,
    goal: Vec<bool>,
    transitions: u64,
}

/// Breadth-first enumeration of the states reachable from the start; goals are not expanded and
/// transitions with probability 0 (`log_prob == -inf`) are skipped. Calls
/// `on_edge(from, &state, &transition, to)` for every transition, with `from` nondecreasing.
fn enumerate<G, F>(graph: &G, max_states: usize, mut on_edge: F) -> Result<Reachable<G::State>>
where
    G: Successors,
    F: FnMut(u32, &G::State, &Transition<G::State>, u32) -> Result<()>,
{
    let limit = max_states.min(u32::MAX as usize);
    let start = graph.start();
    let mut states = vec![start];
    let mut index = HashMap::with_hasher(FxBuild);
    index.insert(start, 0u32);
    let mut goal = vec![graph.is_goal(&start)];
    let mut transitions = 0u64;
    let mut buf = Vec::new();
    let mut head = 0usize;
    while head < states.len() {
        let s = states[head];
        let i = head as u32;
        head += 1;
        if goal[i as usize] {
            continue;
        }
        buf.clear();
        graph.successors(&s, &mut buf);
        for tr in &buf {
            if tr.log_prob == f64::NEG_INFINITY {
                continue;
            }
            if tr.log_prob.is_nan() {
                return Err(Error::NonFinite {
                    what: format!("log-probability of action {} in state {s:?}", tr.action),
                });
            }
            let j = match index.entry(tr.next) {
                Entry::Occupied(e) => *e.get(),
                Entry::Vacant(e) => {
                    if states.len() >= limit {
                        return Err(Error::TooLarge { limit });
                    }
                    let j = states.len() as u32;
                    e.insert(j);
                    states.push(tr.next);
                    goal.push(graph.is_goal(&tr.next));
                    j
                }
            };
            transitions += 1;
            on_edge(i, &s, tr, j)?;
        }
    }
    Ok(Reachable {
        states,
        index,
        goal,
        transitions,
    })
}

/// Caches the cost of the last action seen, for the outcomes of one action.
struct CostCache {
    action: Option<ActionId>,
    cost: f64,
}

impl CostCache {
    const fn new() -> Self {
        Self {
            action: None,
            cost: 0.0,
        }
    }

    /// `ln(p) - cost(s, a)` of a transition; fails on a non-finite cost.
    #[inline]
    fn log_weight<G: TransitionFeatures>(
        &mut self,
        graph: &G,
        s: &G::State,
        tr: &Transition<G::State>,
        theta: &[f64],
    ) -> Result<f64> {
        if self.action != Some(tr.action) {
            let cost = graph.cost(s, tr.action, theta);
            if !cost.is_finite() {
                return Err(Error::NonFinite {
                    what: format!("cost {cost} of action {} in state {s:?}", tr.action),
                });
            }
            self.action = Some(tr.action);
            self.cost = cost;
        }
        Ok(tr.log_prob - self.cost)
    }
}

/// States processed per parallel task when summing expected features (a fixed split, so the
/// floating-point sum does not depend on the thread count).
const FEATURE_CHUNK: usize = 256;

/// `E[f] = sum over transitions (s, a, t) of exp(-d(s) - cost(s, a) + ln p - h(t) - log Z) f(s, a)`
/// (eq. 4.4, where `d_soft(goal) = -log Z`), over relevant `s` and `t`.
fn expected_features<G>(
    graph: &G,
    theta: &[f64],
    solution: &ExactSolution<G::State>,
    goal: &[bool],
) -> Result<Vec<f64>>
where
    G: Successors + TransitionFeatures + Sync,
{
    let k = graph.num_features();
    let log_z = solution.log_partition;
    let partials = solution
        .states
        .par_chunks(FEATURE_CHUNK)
        .enumerate()
        .map_init(
            || (Vec::new(), vec![0.0; k]),
            |(buf, f), (c, chunk)| -> Result<Vec<f64>> {
                let mut acc = vec![0.0; k];
                for (offset, s) in chunk.iter().enumerate() {
                    let i = c * FEATURE_CHUNK + offset;
                    if goal[i] {
                        continue;
                    }
                    buf.clear();
                    graph.successors(s, buf);
                    let mut cache = CostCache::new();
                    let base = -log_z - solution.d_soft[i];
                    let mut current: Option<ActionId> = None;
                    let mut weight = 0.0;
                    for tr in buf.iter() {
                        if tr.log_prob == f64::NEG_INFINITY {
                            continue;
                        }
                        let Some(t) = solution.index_of(&tr.next) else {
                            continue;
                        };
                        if current != Some(tr.action) {
                            if let Some(a) = current {
                                add_features(graph, s, a, weight, f, &mut acc);
                            }
                            current = Some(tr.action);
                            weight = 0.0;
                        }
                        let lw = cache.log_weight(graph, s, tr, theta)?;
                        weight += (base + lw - solution.h_soft[t]).exp();
                    }
                    if let Some(a) = current {
                        add_features(graph, s, a, weight, f, &mut acc);
                    }
                }
                Ok(acc)
            },
        )
        .collect::<Result<Vec<_>>>()?;
    let mut total = vec![0.0; k];
    for part in partials {
        for (t, p) in total.iter_mut().zip(part) {
            *t += p;
        }
    }
    Ok(total)
}

/// `acc += weight * f(s, a)`.
#[inline]
pub(crate) fn add_features<G: TransitionFeatures>(
    graph: &G,
    s: &G::State,
    a: ActionId,
    weight: f64,
    f: &mut [f64],
    acc: &mut [f64],
) {
    if weight == 0.0 {
        return;
    }
    f.fill(0.0);
    graph.features(s, a, f);
    for (t, x) in acc.iter_mut().zip(f.iter()) {
        *t += weight * x;
    }
}

/// Adds expected features (if `with_features`), timing and work counts to a solution.
fn finish<G>(
    graph: &G,
    theta: &[f64],
    with_features: bool,
    mut solution: ExactSolution<G::State>,
    goal: &[bool],
    transitions: u64,
    started: std::time::Instant,
) -> Result<ExactSolution<G::State>>
where
    G: Successors + TransitionFeatures + Sync,
{
    if with_features {
        solution.expected_features = Some(expected_features(graph, theta, &solution, goal)?);
    }
    solution.transitions = transitions;
    solution.seconds = started.elapsed().as_secs_f64();
    Ok(solution)
}

/// The error for a start state from which no goal can be reached.
fn unreachable<S: Debug>(start: &S) -> Error {
    Error::GoalUnreachable {
        start: format!("{start:?}"),
    }
}

/// Marks the states that can reach a goal, by a reverse breadth-first search from the goals over
/// `predecessors(t)`, which must call its callback for every predecessor index of `t`.
fn co_reachable(
    goal: &[bool],
    mut predecessors: impl FnMut(usize, &mut dyn FnMut(usize)),
) -> Vec<bool> {
    let mut marked = goal.to_vec();
    let mut queue: Vec<usize> = (0..goal.len()).filter(|&i| goal[i]).collect();
    while let Some(t) = queue.pop() {
        predecessors(t, &mut |s| {
            if !marked[s] {
                marked[s] = true;
                queue.push(s);
            }
        });
    }
    marked
}

/// Relevant states (`relevant[i]`) in index order, and the map from old to new indices
/// (`u32::MAX` for the others).
fn compact(relevant: &[bool]) -> (Vec<u32>, Vec<u32>) {
    let mut kept = Vec::new();
    let mut position = vec![u32::MAX; relevant.len()];
    for (i, &r) in relevant.iter().enumerate() {
        if r {
            position[i] = kept.len() as u32;
            kept.push(i as u32);
        }
    }
    (kept, position)
}

/// The Divergent error with a spectral radius reported as at least 1.
fn divergent(spectral_radius: f64, detail: String) -> Error {
    let spectral_radius = if spectral_radius.is_nan() {
        f64::INFINITY
    } else {
        spectral_radius.max(1.0)
    };
    Error::Divergent {
        spectral_radius,
        detail,
    }
}
