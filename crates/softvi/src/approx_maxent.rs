//! Approximate `MaxEnt` IOC (Huang, Farahmand, Kitani and Bagnell, AAAI 2015, "Approximate
//! `MaxEnt` Inverse Optimal Control and its Application for Mental Simulation of Human
//! Interactions"; thesis ref. 32): approximate soft value iteration with Monte Carlo sampled
//! backups, followed by trajectory sampling for the expected feature counts. A baseline engine
//! for the inference comparisons of thesis ch. 5 ("approximate max ent IOC").
//!
//! # What the paper does
//!
//! The thesis (ch. 2, "Approximate Maximum Entropy Inverse Optimal Control") summarises it as
//! replacing the exact computation of the softened value function (eq. 2.13) by approximate
//! value iteration (AVI) with the expectations estimated by Monte Carlo sampling; the paper's
//! abstract names the same two components (approximate dynamic programming and Monte Carlo
//! sampling) and a finite-sample upper bound on the excess loss. Its procedure, in the
//! reward/softmax form of the paper:
//!
//! 1. *Backward pass (AVI).* Start from some `V_0`. At iteration `k`, draw `N` states
//!    `X_1..X_N` from a sampling distribution `nu` over the state space; at each `X_i` draw `M`
//!    actions from a known proposal over the action space, obtain their next states from the
//!    (generative) dynamics, and form the Monte Carlo estimate of the soft Bellman backup
//!    `V(x) = log ∫ exp(r(x, a) + E V_k(x')) da` as the log of the importance-weighted sample
//!    mean of `exp(Q)`. Fit `V_{k+1}` to the `N` targets by regression in a function space `F`.
//!    Repeat for `K` iterations.
//! 2. *Forward pass.* Sample trajectories from the start under the approximate soft-optimal
//!    policy `pi(a | x) ∝ exp(Q(x, a) - V(x))` and average their feature counts: the model's
//!    feature expectation in the `MaxEnt` gradient (eq. 2.16 / 4.9).
//!
//! The error of the result comes from the regression (approximation error of `F`, `N`), the
//! Monte Carlo backup (`M`; note that the log of an unbiased estimate of the sum is biased: by
//! Jensen's inequality the estimated soft value is too pessimistic on average, by about half
//! the relative variance of the estimate) and the trajectory sample size. No bound on `ln Z`
//! is available at run time.
//!
//! (Source note: the stored copy of the paper available while writing this module held only its
//! abstract and introduction, which cite fitted value iteration (Ernst et al. 2005; Riedmiller
//! 2005) as the inspiration. The two steps above are the method as described there and in the
//! thesis; the estimator details (state distribution `nu`, uniform action proposal, log of the
//! importance-weighted sample mean, trajectory sampling) are the standard construction of AVI
//! with Monte Carlo backups and could not be checked against the paper's algorithm box. Every
//! mapping below is stated explicitly so that it can be.)
//!
//! # How it maps to a discrete implicit graph
//!
//! Cost convention of this crate: `Q(s, a) = theta . f(s, a) + E_{s' ~ p(.|s,a)} V(s')`,
//! `V(s) = softmin_a Q(s, a) = -ln sum_a exp(-Q(s, a))`, `V(goal) = 0`; `ln Z = -V(start)`.
//! On deterministic graphs `V` is `h_soft` and `ln Z` is the path-distribution log-partition of
//! ioc-core's exact solvers; on stochastic ones it is the causal-entropy value of
//! [`SoftVi`](crate::SoftVi).
//!
//! - **Value function representation.** A table over a *pool* of discovered non-goal states
//!   (a `HashMap` from state to slot, with [`FxBuild`]), at most
//!   [`max_states`](ApproxMaxEntParams::max_states) entries. Least-squares regression in the
//!   tabular class is the mean of the targets drawn at each state in the iteration (states not
//!   drawn keep `V_k`: the regression has no data there). States outside the table take the
//!   prior `V_0`.
//! - **Initial value `V_0` (prior).** The graph's admissible heuristic
//!   `graph.cost_to_go_bound(s, theta)` when
//!   [`heuristic_prior`](ApproxMaxEntParams::heuristic_prior) is set and it is finite (or
//!   `+inf`, which proves that no goal is reachable), else
//!   [`initial_value`](ApproxMaxEntParams::initial_value). The paper has no heuristic; this is
//!   the one place an implicit graph's heuristic (e.g. `alpha * h_soft` in the synthetic
//!   experiments) can enter, and it is what unexpanded states are valued at.
//! - **State sampling `nu`.** The state space of an implicit graph is unknown, so `nu` is the
//!   uniform distribution over the pool: either a sweep over every pool state in discovery
//!   order (`states_per_iteration = None`, a stratified draw of `N = |pool|`) or `N` i.i.d.
//!   uniform draws (`Some(N)`). The pool starts as `{start}` and grows by the next states the
//!   sampled backups reach (lazily generated states), so it is the part of the graph the
//!   sampled actions have explored; new states join at their prior and are first backed up in
//!   the next iteration.
//! - **Action sampling.** At each drawn state the transitions are generated
//!   ([`Successors`](ioc_core::Successors) can only list them all; this is memory traffic, not
//!   cost or value evaluation) and grouped by action id. With `A` actions and `M =`
//!   [`action_samples`](ApproxMaxEntParams::action_samples), `M` actions are drawn uniformly,
//!   and `sum_a exp(-Q(s, a))` is estimated by `(A / M) sum_{sampled} exp(-Q)` (the paper's
//!   importance-weighted estimator with the uniform proposal, in log space). By default the `M`
//!   actions are distinct (uniform without replacement, Floyd's algorithm): the estimate is
//!   still unbiased for the sum, has a smaller variance (finite-population correction), and
//!   becomes the exact backup at `M = A`;
//!   [`with_replacement`](ApproxMaxEntParams::with_replacement) gives the paper's i.i.d. draws.
//!   A state with `A <= M` actions is always backed up exactly.
//! - **Goal stratification (option, off by default).** With
//!   [`stratify_goals`](ApproxMaxEntParams::stratify_goals), the actions with an outcome at a
//!   goal form a stratum that is always evaluated, and the `M` draws are taken from the other
//!   `R` actions with weight `R / M`. The estimate stays unbiased for the sum; its variance
//!   drops sharply when a single goal edge carries much of a state's mass (on
//!   `FullGraph::new(n, _)` one edge in `n` carries about 45%, which uniform draws mostly
//!   miss). The goal test on the generated transitions is the only information used.
//! - **Next-state sampling.** For a stochastic action with more than
//!   [`outcome_samples`](ApproxMaxEntParams::outcome_samples) outcomes, `E V(s')` is the mean
//!   of that many i.i.d. draws from `p(.|s, a)`; otherwise (and by default) it is the exact
//!   expectation over the listed outcomes.
//! - **Update order.** Synchronous, as in AVI: every target of iteration `k` is computed from
//!   `V_k` and the table is overwritten once the iteration ends.
//! - **Forward pass.** [`trajectories`](ApproxMaxEntParams::trajectories) paths from the
//!   start. Each step picks an action with probability `∝ exp(-Q(s, a))`, `Q` from the final
//!   table (prior outside it; the forward pass does not grow the table), i.e. the locally
//!   normalised soft policy of the approximate values (the fitted `V(s)` need not normalise
//!   `exp(V(s) - Q(s, a))` exactly), then the next state from the true `p(.|s, a)`. By default
//!   every action is evaluated (`O(A)` per step, the same order as generating the
//!   transitions); with [`policy_samples`](ApproxMaxEntParams::policy_samples) `= Some(m)` the
//!   choice is among `m` candidates drawn like a backup's actions, weighted by `(stratum
//!   weight) x exp(-Q)` (sampling-importance-resampling: `O(m)` evaluations, biased towards
//!   the uniform proposal for small `m`). Expected features are the mean of `sum_t f(s_t, a_t)`
//!   over the paths that reach a goal; paths longer than
//!   [`max_trajectory_steps`](ApproxMaxEntParams::max_trajectory_steps), entering a dead end
//!   (probability zero under the exact policy) or cut by the time limit are discarded.
//!
//! # Arguments and returns
//!
//! [`ApproxMaxEnt::run`] (and [`InferenceEngine::infer`]) take any [`Model`] and cost weights
//! `theta`, and return an [`Inference`]: `log_partition = -V(start)`; `bound = +inf` (no
//! guarantee); `converged` (see below); `expected_features` from the forward pass (when
//! [`expected_features`](ApproxMaxEntParams::expected_features) is set; if the time limit
//! ran out before any forward path reached a goal, the run fails with [`Error::TimeLimit`]);
//! `states` empty (the table holds
//! `h_soft` estimates only, no `d_soft`);
//! `expanded` = distinct states backed up, `expansions` = backups; `trace` = `(seconds,
//! -V_k(start), +inf, work)` after iteration 0 (the prior) and then at geometrically spaced
//! amounts of work (factor [`TRACE_FACTOR`]) and at the end; `work` counts evaluated
//! transitions (one per outcome whose value is looked up), not generated ones.
//!
//! **`converged`** is true only when the run stopped on the tolerance rule: an iteration that
//! swept the whole pool, backed every state up exactly (no action or outcome was sampled,
//! because `A <= M` everywhere), discovered no new state, never hit the state cap, and whose
//! largest value change, times `r / (1 - r)` with `r` the observed contraction, was at most
//! [`tolerance`](ApproxMaxEntParams::tolerance). The table is then exact soft value iteration
//! on the reachable graph to that tolerance. A run that samples never converges in this sense
//! (its values keep moving by the Monte Carlo noise); it stops on `max_iterations` or
//! `time_limit` with `converged = false` and reports the estimate it has.
//!
//! # Complexity
//!
//! Per backup: `O(T)` to generate and group the `T` transitions of the state, plus
//! `O(M x outcomes)` cost evaluations and table look-ups. Per iteration: `N` (or `|pool|`)
//! backups. Forward pass: `O(trajectories x length x (T + A x outcomes))` (`m` instead of `A`
//! with `policy_samples = Some(m)`). Memory:
//! `O(min(reachable states, max_states))` for the table plus `O(max T)` scratch; nothing is
//! allocated per backup once the buffers have grown.
//!
//! # Deviations from the paper, and why
//!
//! - Tabular value function over the discovered states instead of a regression in a feature
//!   space (the synthetic graphs have no state features to regress on; a tabular class is the
//!   natural function space on a discrete graph, and the exact limit is then soft VI).
//! - `nu` = uniform over the discovered pool (the state space of an implicit graph cannot be
//!   sampled directly).
//! - Actions drawn without replacement by default (same unbiased inner estimate, lower
//!   variance, exact at `M = A`); the paper's i.i.d. draws are an option.
//! - The heuristic as `V_0` (optional; the paper starts from an arbitrary `V_0`).
//! - Goal stratification: an option, off by default, not in the paper.
//! - The forward policy evaluates every action by default (exact sampling from the policy of
//!   the approximate values); candidate sampling is an option. With few candidates on graphs
//!   where one action carries much of the mass, paths grow long and the features are badly
//!   biased (expected cost 274 instead of 8.6 on `FullGraph::new(100, 5)` with 2 candidates).
//! - [`Successors`](ioc_core::Successors) lists every transition of a state, so each backup
//!   still pays `O(T)` to generate and group them; sampling saves the cost evaluations and
//!   value look-ups only. A model that could draw one transition at random would make a
//!   backup `O(M)`.

use std::collections::HashMap;
use std::time::{Duration, Instant};

use ioc_core::hash::FxBuild;
use ioc_core::numerics::LogSumExp;
use ioc_core::{Inference, InferenceEngine, Model, TracePoint, Transition};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::{Error, Result};
use crate::mdp::PROBABILITY_TOLERANCE;

/// Trace points are pushed whenever the work (evaluated transitions) has grown by this factor
/// since the last one.
pub const TRACE_FACTOR: f64 = 1.25;

/// Backups between two looks at the wall clock.
const CLOCK_EVERY: u64 = 16;

/// User-facing parameters; validate with [`ApproxMaxEntParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct ApproxMaxEntParams {
    /// `M`: actions sampled per backup (and candidate actions per forward step). A state with
    /// at most `M` actions is backed up exactly. At least 1.
    pub action_samples: usize,
    /// Draw the `M` actions i.i.d. (the paper's estimator) instead of without replacement.
    pub with_replacement: bool,
    /// Back up the actions that can reach a goal in one step exactly and sample only among
    /// the others (stratified sampling; see the [module docs](self)). Off by default: the
    /// paper samples all actions alike.
    pub stratify_goals: bool,
    /// Outcomes sampled per stochastic action (i.i.d. from `p(.|s, a)`) when it has more than
    /// this many; `None`: always the exact expectation over the listed outcomes.
    pub outcome_samples: Option<usize>,
    /// `N`: states backed up per iteration, drawn uniformly (with replacement) from the pool;
    /// `None`: sweep every pool state once per iteration.
    pub states_per_iteration: Option<usize>,
    /// `K`: iteration limit.
    pub max_iterations: usize,
    /// Wall-clock limit of the backups (checked every few backups); the forward pass for the
    /// features may take up to a further 10% of it (checked every few steps). Forward paths
    /// unfinished then are discarded; if none has reached a goal, the run is an
    /// [`Error::TimeLimit`].
    pub time_limit: Option<Duration>,
    /// Largest number of states in the value table (bounded memory); states beyond it are
    /// valued at the prior and never backed up.
    pub max_states: usize,
    /// Tolerance of the exact-mode stopping rule (see the [module docs](self)).
    pub tolerance: f64,
    /// Use `graph.cost_to_go_bound` as the initial value `V_0` where it is not `-inf`.
    pub heuristic_prior: bool,
    /// `V_0` where the heuristic is not used or is `-inf`: finite, or `+inf` ("no path
    /// known": values then fall monotonically under exact backups, and states that cannot
    /// reach a goal stay `+inf`). Caveat of `+inf`: a stochastic action that may return to a
    /// state still at `+inf` (e.g. to its own state) never becomes finite, so such actions are
    /// lost and `ln Z` is under-estimated; [`SoftVi`](crate::SoftVi) avoids this by first
    /// computing which states can reach a goal with probability 1. Use a finite `V_0` (or
    /// the heuristic) on MDPs with such actions.
    pub initial_value: f64,
    /// Candidate actions per forward step: `None` (default) evaluates every action, so paths
    /// follow the soft policy of the approximate values exactly; `Some(m)` draws `m` of them
    /// like a backup and picks one by sampling-importance-resampling (`O(m)` evaluations per
    /// step, biased towards the uniform proposal when `m` is small).
    pub policy_samples: Option<usize>,
    /// Whether to run the forward pass for expected feature counts.
    pub expected_features: bool,
    /// Forward paths sampled for the expected feature counts (at least 1).
    pub trajectories: usize,
    /// Steps after which a forward path is abandoned (discarded).
    pub max_trajectory_steps: usize,
    /// A value below `-divergence_limit` is reported as [`Error::Divergent`]: the weights give
    /// the soft Bellman operator no finite fixed point. (Values of divergent weights fall by a
    /// roughly constant amount per iteration.)
    pub divergence_limit: f64,
    /// Seed of every random draw (same seed, same result).
    pub seed: u64,
}

impl Default for ApproxMaxEntParams {
    /// `M = 64` without replacement, exact outcome expectations, full sweeps, 1,000
    /// iterations, no time limit, 4,194,304 states, tolerance `1e-10`, heuristic prior (else
    /// 0), 256 forward paths of at most 100,000 steps, divergence below `-1e6`, seed 0.
    fn default() -> Self {
        Self {
            action_samples: 64,
            with_replacement: false,
            stratify_goals: false,
            outcome_samples: None,
            states_per_iteration: None,
            max_iterations: 1_000,
            time_limit: None,
            max_states: 1 << 22,
            tolerance: 1e-10,
            heuristic_prior: true,
            initial_value: 0.0,
            policy_samples: None,
            expected_features: true,
            trajectories: 256,
            max_trajectory_steps: 100_000,
            divergence_limit: 1e6,
            seed: 0,
        }
    }
}

fn invalid(name: &'static str, reason: String) -> Error {
    Error::InvalidParameter { name, reason }
}

impl ApproxMaxEntParams {
    /// Checks every field.
    pub fn validate(self) -> Result<ApproxMaxEnt> {
        if self.action_samples == 0 {
            return Err(invalid("action_samples", "must be at least 1".into()));
        }
        if self.outcome_samples == Some(0) {
            return Err(invalid("outcome_samples", "must be at least 1".into()));
        }
        if self.states_per_iteration == Some(0) {
            return Err(invalid("states_per_iteration", "must be at least 1".into()));
        }
        if self.max_iterations == 0 {
            return Err(invalid("max_iterations", "must be at least 1".into()));
        }
        if self.max_states == 0 || self.max_states > u32::MAX as usize {
            return Err(invalid(
                "max_states",
                format!("must be in 1..=2^32 - 1, got {}", self.max_states),
            ));
        }
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(invalid(
                "tolerance",
                format!("must be finite and > 0, got {}", self.tolerance),
            ));
        }
        if self.initial_value.is_nan() || self.initial_value == f64::NEG_INFINITY {
            return Err(invalid(
                "initial_value",
                format!("must be finite or +inf, got {}", self.initial_value),
            ));
        }
        if self.policy_samples == Some(0) {
            return Err(invalid("policy_samples", "must be at least 1".into()));
        }
        if self.trajectories == 0 {
            return Err(invalid("trajectories", "must be at least 1".into()));
        }
        if self.max_trajectory_steps == 0 {
            return Err(invalid("max_trajectory_steps", "must be at least 1".into()));
        }
        if !(self.divergence_limit.is_finite() && self.divergence_limit > 0.0) {
            return Err(invalid(
                "divergence_limit",
                format!("must be finite and > 0, got {}", self.divergence_limit),
            ));
        }
        Ok(ApproxMaxEnt { params: self })
    }
}

/// Validated approximate `MaxEnt` IOC engine; see the [module docs](self).
#[derive(Debug, Clone, PartialEq)]
pub struct ApproxMaxEnt {
    params: ApproxMaxEntParams,
}

impl ApproxMaxEnt {
    /// The validated parameters.
    #[must_use]
    pub fn params(&self) -> &ApproxMaxEntParams {
        &self.params
    }

    /// Approximate soft value iteration from the start of `graph` under `theta`, then the
    /// forward pass. See the [module docs](self) for the algorithm, the returned fields and the
    /// complexity.
    ///
    /// Errors: [`Error::InvalidParameter`] if `theta` has the wrong length,
    /// [`Error::NonFinite`] for a non-finite weight, cost, heuristic value or log-probability,
    /// [`Error::Divergent`] when a value falls below `-divergence_limit` (its `state` is the
    /// table slot, 0 being the start),
    /// [`Error::GoalUnreachable`] when the start's value is `+inf` (every backed-up path from
    /// it ends in a dead end), and [`Error::Truncated`] when no forward path reaches a goal.
    pub fn run<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
        let started = Instant::now();
        check_theta(graph, theta)?;
        let k = graph.num_features();
        if graph.is_goal(&graph.start()) {
            // The empty path is the only one: Z = 1.
            return Ok(Inference {
                log_partition: 0.0,
                bound: f64::INFINITY,
                converged: true,
                expected_features: self.params.expected_features.then(|| vec![0.0; k]),
                states: Vec::new(),
                expanded: 0,
                expansions: 0,
                trace: vec![TracePoint {
                    seconds: started.elapsed().as_secs_f64(),
                    log_partition: 0.0,
                    bound: f64::INFINITY,
                    work: 0,
                }],
                seconds: started.elapsed().as_secs_f64(),
            });
        }
        let mut run = Run::new(graph, theta, &self.params, started)?;
        let converged = run.iterate()?;
        let v_start = run.table.values[0];
        if v_start == f64::INFINITY {
            return Err(Error::GoalUnreachable {
                within: " (the approximate value of the start is +inf: every backed-up path \
                         ends in a dead end)"
                    .into(),
            });
        }
        let expected_features = if self.params.expected_features {
            run.in_forward = true;
            // Asked for features but none in time: an error (recoverable for a learner, which
            // may leave the example out), not an answer without them.
            Some(run.forward()?.ok_or(Error::TimeLimit {
                seconds: self.params.time_limit.map_or(0.0, |t| t.as_secs_f64()),
                what: "any forward path reached a goal (no expected feature counts)",
            })?)
        } else {
            None
        };
        run.push_trace();
        Ok(Inference {
            log_partition: -v_start,
            bound: f64::INFINITY,
            converged,
            expected_features,
            states: Vec::new(),
            expanded: run.expanded,
            expansions: run.backups,
            trace: run.trace,
            seconds: started.elapsed().as_secs_f64(),
        })
    }
}

impl InferenceEngine for ApproxMaxEnt {
    type Error = Error;
    fn infer<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
        self.run(graph, theta)
    }
}

fn check_theta<G: Model>(graph: &G, theta: &[f64]) -> Result<()> {
    if theta.len() != graph.num_features() {
        return Err(invalid(
            "theta",
            format!(
                "has {} entries, the graph has {} features",
                theta.len(),
                graph.num_features()
            ),
        ));
    }
    if let Some((i, v)) = theta.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("theta[{i}] = {v}"),
        });
    }
    Ok(())
}

/// The value table: discovered non-goal states, their slots and current values.
struct Table<S> {
    index: HashMap<S, u32, FxBuild>,
    states: Vec<S>,
    values: Vec<f64>,
    /// Whether each slot has been backed up at least once.
    backed_up: Vec<bool>,
    /// A state could not be added because the table was full.
    overflowed: bool,
}

/// Scratch buffers and the chosen actions of one backup or forward step.
struct Sampler {
    /// `stamp[a] == generation` marks action index `a` as drawn (Floyd's algorithm).
    stamp: Vec<u32>,
    generation: u32,
}

impl Sampler {
    /// Writes `m` action indices drawn uniformly from `0..a` into `out` (`m < a`): distinct
    /// (Floyd's algorithm) unless `with_replacement`.
    fn draw(
        &mut self,
        a: usize,
        m: usize,
        with_replacement: bool,
        rng: &mut ChaCha8Rng,
        out: &mut Vec<u32>,
    ) {
        out.clear();
        if with_replacement {
            out.extend((0..m).map(|_| rng.random_range(0..a) as u32));
            return;
        }
        if self.stamp.len() < a {
            self.stamp.resize(a, 0);
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.stamp.fill(0);
            self.generation = 1;
        }
        for j in a - m..a {
            let t = rng.random_range(0..=j);
            let pick = if self.stamp[t] == self.generation {
                j
            } else {
                t
            };
            self.stamp[pick] = self.generation;
            out.push(pick as u32);
        }
    }
}

/// One run of the engine: the graph, the table, the random stream and all scratch space.
struct Run<'a, G: Model> {
    graph: &'a G,
    theta: &'a [f64],
    params: &'a ApproxMaxEntParams,
    started: Instant,
    /// Set for the forward pass, which may run a further 10% of the time limit, so that a
    /// run whose backups used the whole limit still returns expected features.
    in_forward: bool,
    rng: ChaCha8Rng,
    table: Table<G::State>,
    /// Transitions of the state being backed up, grouped by action.
    buf: Vec<Transition<G::State>>,
    /// `runs[i]..runs[i + 1]`: the outcomes of action `i` in `buf`.
    runs: Vec<u32>,
    sampler: Sampler,
    /// Candidate action indices of a backup or forward step, and their log stratum weights.
    chosen: Vec<u32>,
    log_weight: Vec<f64>,
    /// Positions drawn by the sampler.
    drawn: Vec<u32>,
    /// Stratified action order (goal actions first) and scratch for it.
    order: Vec<u32>,
    rest: Vec<u32>,
    /// Targets of the current iteration: `(slot, V)`.
    pending: Vec<(u32, f64)>,
    /// Per-slot sum and count of targets, for states drawn more than once in an iteration.
    sum: Vec<f64>,
    count: Vec<u32>,
    /// `ln w - Q` of the candidates of a forward step.
    candidate_q: Vec<f64>,
    features: Vec<f64>,
    work: u64,
    backups: u64,
    expanded: u64,
    iterations: usize,
    trace: Vec<TracePoint>,
    next_trace: u64,
    timed_out: bool,
}

impl<'a, G: Model> Run<'a, G> {
    fn new(
        graph: &'a G,
        theta: &'a [f64],
        params: &'a ApproxMaxEntParams,
        started: Instant,
    ) -> Result<Self> {
        let mut run = Self {
            graph,
            theta,
            params,
            started,
            in_forward: false,
            rng: ChaCha8Rng::seed_from_u64(params.seed),
            table: Table {
                index: HashMap::with_hasher(FxBuild),
                states: Vec::new(),
                values: Vec::new(),
                backed_up: Vec::new(),
                overflowed: false,
            },
            buf: Vec::new(),
            runs: Vec::new(),
            sampler: Sampler {
                stamp: Vec::new(),
                generation: 0,
            },
            chosen: Vec::new(),
            log_weight: Vec::new(),
            drawn: Vec::new(),
            order: Vec::new(),
            rest: Vec::new(),
            pending: Vec::new(),
            sum: Vec::new(),
            count: Vec::new(),
            candidate_q: Vec::new(),
            features: vec![0.0; graph.num_features()],
            work: 0,
            backups: 0,
            expanded: 0,
            iterations: 0,
            trace: Vec::new(),
            next_trace: 0,
            timed_out: false,
        };
        // Slot 0 is the start (not a goal: checked by the caller).
        run.value_of(graph.start(), true)?;
        run.push_trace();
        Ok(run)
    }

    fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    fn over_time(&self) -> bool {
        self.params.time_limit.is_some_and(|t| {
            let limit = if self.in_forward { t + t / 10 } else { t };
            self.started.elapsed() >= limit
        })
    }

    fn push_trace(&mut self) {
        self.trace.push(TracePoint {
            seconds: self.elapsed(),
            log_partition: -self.table.values[0],
            bound: f64::INFINITY,
            work: self.work,
        });
        self.next_trace = ((self.work as f64 * TRACE_FACTOR) as u64).max(self.work + 1);
    }

    /// `V_0(s)`: the heuristic where enabled and not `-inf`, else `initial_value`.
    fn prior(&self, s: &G::State) -> Result<f64> {
        if self.params.heuristic_prior {
            let h = self.graph.cost_to_go_bound(s, self.theta);
            if h.is_nan() {
                return Err(Error::NonFinite {
                    what: format!("heuristic of state {s:?} is NaN"),
                });
            }
            if h != f64::NEG_INFINITY {
                return Ok(h);
            }
        }
        Ok(self.params.initial_value)
    }

    /// The current value of `s`: 0 at goals, the table entry, or the prior (adding `s` to the
    /// table at its prior if `insert` and there is room).
    fn value_of(&mut self, s: G::State, insert: bool) -> Result<f64> {
        if self.graph.is_goal(&s) {
            return Ok(0.0);
        }
        if let Some(&slot) = self.table.index.get(&s) {
            return Ok(self.table.values[slot as usize]);
        }
        let prior = self.prior(&s)?;
        if insert {
            let len = self.table.states.len();
            if len >= self.params.max_states {
                self.table.overflowed = true;
            } else {
                self.table.index.insert(s, len as u32);
                self.table.states.push(s);
                self.table.values.push(prior);
                self.table.backed_up.push(false);
            }
        }
        Ok(prior)
    }

    /// Generates the transitions of `s` into `buf` grouped by action id, and their action
    /// boundaries into `runs`. With `stratify_goals`, also lists the actions with a goal
    /// outcome first in `order`, the others after them. Returns the number of actions and of
    /// goal actions (0 without stratification).
    fn expand(&mut self, s: &G::State) -> Result<(usize, usize)> {
        self.buf.clear();
        self.graph.successors(s, &mut self.buf);
        if !self.buf.is_sorted_by_key(|t| t.action) {
            // Stable: outcomes keep their order within an action.
            self.buf.sort_by_key(|t| t.action);
        }
        self.runs.clear();
        let mut previous = None;
        for (i, t) in self.buf.iter().enumerate() {
            // ln p may exceed 0 by rounding of a probability of 1 (within the tolerance).
            if t.log_prob.is_nan() || t.log_prob > PROBABILITY_TOLERANCE {
                return Err(Error::NonFinite {
                    what: format!(
                        "log-probability {} of action {} in state {s:?}",
                        t.log_prob, t.action
                    ),
                });
            }
            if previous != Some(t.action) {
                self.runs.push(i as u32);
                previous = Some(t.action);
            }
        }
        let actions = self.runs.len();
        self.runs.push(self.buf.len() as u32);
        if !self.params.stratify_goals {
            return Ok((actions, 0));
        }
        self.order.clear();
        self.rest.clear();
        for a in 0..actions {
            let (lo, hi) = (self.runs[a] as usize, self.runs[a + 1] as usize);
            if self.buf[lo..hi].iter().any(|t| self.graph.is_goal(&t.next)) {
                self.order.push(a as u32);
            } else {
                self.rest.push(a as u32);
            }
        }
        let goals = self.order.len();
        self.order.extend_from_slice(&self.rest);
        Ok((actions, goals))
    }

    /// Action index at position `j` of the stratified order (the identity without
    /// stratification).
    fn action_at(&self, j: usize) -> usize {
        if self.params.stratify_goals {
            self.order[j] as usize
        } else {
            j
        }
    }

    /// Chooses the actions whose Q-values estimate `ln sum_a exp(-Q(s, a))` of the expanded
    /// state: every goal action (stratum of weight 1; empty without stratification) and `m`
    /// uniform draws from the other `R` actions (weight `R / m`), or all of them when
    /// `R <= m`. Fills `chosen` (action indices) and `log_weight` (`0` or `ln(R / m)`);
    /// returns whether nothing was sampled.
    fn candidates(&mut self, actions: usize, goals: usize, m: usize) -> bool {
        let rest = actions - goals;
        self.chosen.clear();
        self.log_weight.clear();
        for j in 0..goals {
            let a = self.action_at(j) as u32;
            self.chosen.push(a);
            self.log_weight.push(0.0);
        }
        if rest <= m {
            for j in goals..actions {
                let a = self.action_at(j) as u32;
                self.chosen.push(a);
                self.log_weight.push(0.0);
            }
            return true;
        }
        let mut drawn = std::mem::take(&mut self.drawn);
        self.sampler.draw(
            rest,
            m,
            self.params.with_replacement,
            &mut self.rng,
            &mut drawn,
        );
        // (R / M) * sum over the sample estimates the sum over all R actions.
        let lw = (rest as f64).ln() - (m as f64).ln();
        for &j in &drawn {
            let a = self.action_at(goals + j as usize) as u32;
            self.chosen.push(a);
            self.log_weight.push(lw);
        }
        self.drawn = drawn;
        false
    }

    /// `Q(s, a)` for action index `a` of the expanded state `s`; whether it was exact (all
    /// outcomes evaluated).
    fn q_value(&mut self, s: &G::State, a: usize, insert: bool) -> Result<(f64, bool)> {
        let (lo, hi) = (self.runs[a] as usize, self.runs[a + 1] as usize);
        let action = self.buf[lo].action;
        let cost = self.graph.cost(s, action, self.theta);
        if !cost.is_finite() {
            return Err(Error::NonFinite {
                what: format!("cost {cost} of action {action} in state {s:?}"),
            });
        }
        let outcomes = hi - lo;
        if outcomes == 1 {
            self.work += 1;
            let next = self.buf[lo].next;
            return Ok((cost + self.value_of(next, insert)?, true));
        }
        let expected = match self.params.outcome_samples {
            Some(k) if outcomes > k => {
                let total: f64 = self.buf[lo..hi].iter().map(|t| t.log_prob.exp()).sum();
                let mut acc = 0.0;
                for _ in 0..k {
                    let mut u = self.rng.random::<f64>() * total;
                    let mut pick = hi - 1;
                    for i in lo..hi {
                        u -= self.buf[i].log_prob.exp();
                        if u < 0.0 {
                            pick = i;
                            break;
                        }
                    }
                    let next = self.buf[pick].next;
                    acc += self.value_of(next, insert)?;
                }
                self.work += k as u64;
                return Ok((cost + acc / k as f64, false));
            }
            _ => {
                let mut acc = 0.0;
                for i in lo..hi {
                    let t = self.buf[i];
                    if t.log_prob == f64::NEG_INFINITY {
                        continue; // probability 0: would give 0 * inf
                    }
                    acc += t.log_prob.exp() * self.value_of(t.next, insert)?;
                }
                self.work += outcomes as u64;
                acc
            }
        };
        Ok((cost + expected, true))
    }

    /// The Monte Carlo soft Bellman target of table slot `slot` under the current values, and
    /// whether it was exact.
    fn backup(&mut self, slot: u32) -> Result<(f64, bool)> {
        let s = self.table.states[slot as usize];
        let (actions, goals) = self.expand(&s)?;
        self.backups += 1;
        if !self.table.backed_up[slot as usize] {
            self.table.backed_up[slot as usize] = true;
            self.expanded += 1;
        }
        if actions == 0 {
            return Ok((f64::INFINITY, true)); // dead end: no path to a goal
        }
        let mut exact = self.candidates(actions, goals, self.params.action_samples);
        let mut acc = LogSumExp::new();
        for i in 0..self.chosen.len() {
            let (a, lw) = (self.chosen[i] as usize, self.log_weight[i]);
            let (q, e) = self.q_value(&s, a, true)?;
            exact &= e;
            acc.add(lw - q);
        }
        let target = -acc.value();
        if target.is_nan() {
            return Err(Error::NonFinite {
                what: format!("soft backup of state {s:?} is NaN"),
            });
        }
        if target < -self.params.divergence_limit {
            return Err(Error::Divergent {
                state: slot as usize,
                value: target,
                iterations: self.iterations,
            });
        }
        Ok((target, exact))
    }

    /// Runs AVI iterations until the tolerance rule, `max_iterations` or the time limit.
    /// Returns whether the tolerance rule stopped it.
    fn iterate(&mut self) -> Result<bool> {
        let mut previous_change = f64::INFINITY;
        let mut since_clock = 0u64;
        while self.iterations < self.params.max_iterations && !self.timed_out {
            self.iterations += 1;
            let pool = self.table.states.len();
            let draws = self.params.states_per_iteration.unwrap_or(pool);
            let sweep = self.params.states_per_iteration.is_none();
            let mut exact = true;
            self.pending.clear();
            for i in 0..draws {
                let slot = if sweep {
                    i as u32
                } else {
                    self.rng.random_range(0..pool) as u32
                };
                let (target, e) = self.backup(slot)?;
                exact &= e;
                self.pending.push((slot, target));
                since_clock += 1;
                if since_clock >= CLOCK_EVERY {
                    since_clock = 0;
                    if self.over_time() {
                        self.timed_out = true;
                        break;
                    }
                }
            }
            let change = self.apply(sweep);
            if self.work >= self.next_trace {
                self.push_trace();
            }
            let complete = sweep
                && !self.timed_out
                && exact
                && self.table.states.len() == pool
                && !self.table.overflowed;
            if complete {
                if change == 0.0 {
                    return Ok(true);
                }
                if change.is_finite() && previous_change.is_finite() {
                    let r = change / previous_change;
                    if r < 1.0 && change * r / (1.0 - r) <= self.params.tolerance {
                        return Ok(true);
                    }
                }
                previous_change = change;
            } else {
                previous_change = f64::INFINITY;
            }
            if self.over_time() {
                self.timed_out = true;
            }
        }
        Ok(false)
    }

    /// Writes the iteration's targets into the table (the mean where a slot was drawn more
    /// than once) and returns the largest change.
    fn apply(&mut self, sweep: bool) -> f64 {
        let mut change: f64 = 0.0;
        let mut update = |values: &mut [f64], slot: u32, new: f64| {
            let old = values[slot as usize];
            let d = if new.to_bits() == old.to_bits() {
                0.0
            } else if old.is_infinite() || new.is_infinite() {
                f64::INFINITY
            } else {
                (new - old).abs()
            };
            change = change.max(d);
            values[slot as usize] = new;
        };
        if sweep {
            // Each slot at most once.
            for &(slot, v) in &self.pending {
                update(&mut self.table.values, slot, v);
            }
            return change;
        }
        let n = self.table.states.len();
        self.sum.resize(n, 0.0);
        self.count.resize(n, 0);
        for &(slot, v) in &self.pending {
            self.sum[slot as usize] += v;
            self.count[slot as usize] += 1;
        }
        for &(slot, _) in &self.pending {
            let c = std::mem::take(&mut self.count[slot as usize]);
            if c == 0 {
                continue; // already written (a repeated draw)
            }
            let s = std::mem::take(&mut self.sum[slot as usize]);
            update(&mut self.table.values, slot, s / f64::from(c));
        }
        change
    }

    /// Samples forward paths under the approximate policy and averages their feature counts;
    /// `None` if the time limit ran out before any path reached a goal.
    fn forward(&mut self) -> Result<Option<Vec<f64>>> {
        let k = self.graph.num_features();
        let mut total = vec![0.0; k];
        let mut path = vec![0.0; k];
        let mut completed = 0usize;
        let mut sampled = 0usize;
        while sampled < self.params.trajectories && !self.over_time() {
            sampled += 1;
            if self.sample_path(&mut path)? {
                completed += 1;
                for (t, p) in total.iter_mut().zip(&path) {
                    *t += p;
                }
            }
        }
        if completed == 0 {
            if self.over_time() {
                return Ok(None);
            }
            return Err(Error::Truncated {
                paths: sampled,
                max_steps: self.params.max_trajectory_steps,
            });
        }
        for t in &mut total {
            *t /= completed as f64;
        }
        Ok(Some(total))
    }

    /// One forward path into `path` (its feature sum); false if it was abandoned (too long,
    /// a dead end, or over the time limit).
    fn sample_path(&mut self, path: &mut [f64]) -> Result<bool> {
        path.fill(0.0);
        let mut s = self.graph.start();
        for step in 0..self.params.max_trajectory_steps {
            if self.graph.is_goal(&s) {
                return Ok(true);
            }
            if step as u64 % CLOCK_EVERY == CLOCK_EVERY - 1 && self.over_time() {
                return Ok(false);
            }
            let (actions, goals) = self.expand(&s)?;
            if actions == 0 {
                return Ok(false);
            }
            let m = self.params.policy_samples.unwrap_or(usize::MAX);
            self.candidates(actions, goals, m);
            // Log-weights of the candidates: `ln w - Q`, w their stratum weight.
            let mut acc = LogSumExp::new();
            self.candidate_q.clear();
            for i in 0..self.chosen.len() {
                let (a, lw) = (self.chosen[i] as usize, self.log_weight[i]);
                let (q, _) = self.q_value(&s, a, false)?;
                acc.add(lw - q);
                self.candidate_q.push(lw - q);
            }
            let log_total = acc.value();
            if log_total == f64::NEG_INFINITY {
                return Ok(false); // every candidate leads to a dead end
            }
            let mut u = self.rng.random::<f64>();
            let mut pick = self.chosen.len() - 1;
            for (i, w) in self.candidate_q.iter().enumerate() {
                u -= (w - log_total).exp();
                if u < 0.0 {
                    pick = i;
                    break;
                }
            }
            let a = self.chosen[pick] as usize;
            let (lo, hi) = (self.runs[a] as usize, self.runs[a + 1] as usize);
            let action = self.buf[lo].action;
            self.features.fill(0.0);
            self.graph.features(&s, action, &mut self.features);
            for (p, f) in path.iter_mut().zip(&self.features) {
                *p += f;
            }
            // The next state from the true dynamics.
            let mut next = self.buf[hi - 1].next;
            if hi - lo > 1 {
                let mut u = self.rng.random::<f64>();
                for t in &self.buf[lo..hi] {
                    u -= t.log_prob.exp();
                    if u < 0.0 {
                        next = t.next;
                        break;
                    }
                }
            }
            s = next;
        }
        Ok(self.graph.is_goal(&s))
    }
}
