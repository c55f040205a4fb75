//! The SoftStar search core: best-first mass propagation with the Theorem-3 bound, and the
//! backward pass over the explored subgraph.
//!
//! Reading of Algorithm 4 (see `docs/softstar.md`): every discovered state `s` carries a settled
//! mass `m(s)` and an unpropagated residual `r(s)` (both as logarithms). Popping the state with
//! the largest `r(s) e^{-h_hat(s)}` (smallest `f_soft = d_soft + h_hat`) moves its residual into
//! `m(s)` and pushes `r(s) e^{-cost}` to each successor. Mass reaching a target is counted in
//! `arrived`, the estimate of `Z`. With an admissible heuristic the uncounted mass of target
//! paths is at most `R = sum_{queued s} r(s) e^{-h_hat(s)}` — Theorem 3's bound — so
//! `ln Z` lies in `[ln arrived, ln(arrived + R)]`.

use std::collections::HashMap;
use std::time::Instant;

use ioc_core::numerics::{log_add_exp, log_sum_exp};
use ioc_core::{StateValues, TracePoint, Transition};

use crate::direction::Direction;
use crate::error::{Error, Result};
use crate::params::SoftStar;
use crate::queue::IndexedMaxHeap;

mod expand;
mod rounds;

type FxMap<K, V> = HashMap<K, V, ioc_core::hash::FxBuild>;

const UNEXPANDED: u64 = u64::MAX;

/// Linear-space pushes stay exact in `f64` as long as every factor is above `e^{-LINEAR_SPAN}`:
/// a state whose edge weights span more than this many nats stores them as logarithms, and a
/// batch source whose push is this far below the batch's largest is pushed in log space, so
/// products of two factors stay above `e^{-2 LINEAR_SPAN}`, far from underflow (`e^{-708}`).
const LINEAR_SPAN: f64 = 300.0;

/// The exact bound is recomputed (O(queue)) once the work since the last recomputation reaches
/// this multiple of the queue length, so upkeep costs at most 1/4 of the search itself.
const CHECK_WORK_RATIO: u64 = 4;

/// Where a search stands: `ln Z` lies in `[lower, upper]`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Status {
    pub lower: f64,
    pub upper: f64,
    pub exhausted: bool,
}

impl Status {
    /// `ln(1 + R / arrived)`: the error bound on `lower` in nats.
    pub fn own_bound(&self) -> f64 {
        if self.lower == f64::NEG_INFINITY {
            f64::INFINITY
        } else {
            (self.upper - self.lower).max(0.0)
        }
    }
}

/// `(ln sum_e A_e U_e, ln sum_e A_e low_e)` over one state's edges, given per edge its encoded
/// weight (linear relative to `e^{scale}`, or a logarithm when `scale` is `NaN`) and the
/// successor's `ln U` and `ln low`. Linear rows take two passes — the largest term, then one
/// `exp` and multiply-add per edge; terms ~700 nats below the largest are dropped, a relative
/// change below `e^{-400}` since linear weights are `>= e^{-300}`.
/// How far a log-space value moved in a sweep: `0` when unchanged (both `-inf` included),
/// `inf` when it appeared or vanished, else the absolute difference.
fn log_change(old: f64, new: f64) -> f64 {
    if new.to_bits() == old.to_bits() {
        0.0
    } else if old == f64::NEG_INFINITY || new == f64::NEG_INFINITY {
        f64::INFINITY
    } else {
        (new - old).abs()
    }
}

fn row_backup<I>(scale: f64, edges: I) -> (f64, f64)
where
    I: Iterator<Item = (f64, f64, f64)> + Clone,
{
    if scale.is_nan() {
        let mut up = ioc_core::numerics::LogSumExp::new();
        let mut low = ioc_core::numerics::LogSumExp::new();
        for (log_w, u, l) in edges {
            up.add(log_w + u);
            low.add(log_w + l);
        }
        return (up.value(), low.value());
    }
    let (mut mu, mut ml) = (f64::NEG_INFINITY, f64::NEG_INFINITY);
    for (_, u, l) in edges.clone() {
        mu = mu.max(u);
        ml = ml.max(l);
    }
    let finite = |m: f64| m > f64::NEG_INFINITY && m < f64::INFINITY;
    let (mut su, mut sl) = (0.0, 0.0);
    if finite(mu) || finite(ml) {
        // Most columns are frontier states, whose `low` is `-inf`: skipping those terms saves
        // an `exp` call each (`e^{-inf} = 0` adds nothing).
        for (w, u, l) in edges {
            if finite(mu) && u > f64::NEG_INFINITY {
                su += w * (u - mu).exp();
            }
            if finite(ml) && l > f64::NEG_INFINITY {
                sl += w * (l - ml).exp();
            }
        }
    }
    let combine = |m: f64, sum: f64| if finite(m) { scale + m + sum.ln() } else { m };
    (combine(mu, su), combine(ml, sl))
}

/// Most never-expanded states one step pops. Expanding a state costs far more than re-popping
/// one (successors, their heuristic values, hashing), and on flat priority landscapes (the
/// character process after a round raises thousands of frontier states at once) a batch of
/// width `batch_width` can hold tens of thousands of them: a single step then ran for a
/// quarter of a second, past the time limit and past the bound check that would have stopped
/// the search. Any batch is sound (see [`Search::step`]); this only bounds a step's latency.
/// The cap grows with the explored set (an eighth of it), so that a step never costs more than
/// a fraction of the search so far and steps do not become so small that the per-step bound
/// upkeep (a round when the interior dominates the bound) swamps them.
const MAX_FRESH_PER_STEP: usize = 1024;

/// Transitions whose marginal `P(s -> t)` is below this are left out of the expected feature
/// counts. Evaluating a transition's features is the costly part of the backward pass, and
/// most explored transitions are negligible: on a 128,000-state character search, 635,000 of
/// 1.8 M explored transitions have a non-zero marginal and 140,000 one above `1e-17`. The
/// marginals left out sum to at most `1e-17` per explored transition (under `2e-11` there),
/// so each expected count moves by at most that times the largest feature magnitude: far
/// below the `1e-13` backward tolerance's effect on the counts of a path with tens of steps,
/// and the `1e-6` agreement the exact tests ask for.
const NEGLIGIBLE_MARGINAL: f64 = 1e-17;

/// Edges in a dense batch above which its pushes are split over two threads.
const PARALLEL_EDGES: u64 = 1 << 20;

/// `acc[t] += c * w` over the edges of each source: the inner loop of a dense batch.
fn accumulate(sources: &[(usize, usize, f64)], targets: &[u32], weights: &[f64], acc: &mut [f64]) {
    for &(lo, hi, c) in sources {
        for (&t, &w) in targets[lo..hi].iter().zip(&weights[lo..hi]) {
            acc[t as usize] += c * w;
        }
    }
}

/// One run of SoftStar in one direction.
pub(crate) struct Search<'d, D: Direction> {
    dir: &'d D,
    cfg: &'d SoftStar,
    index: FxMap<D::State, u32>,
    states: Vec<D::State>,
    h_hat: Vec<f64>,
    /// `ln` of a lower bound on the target mass of paths from each state (incl. the empty path
    /// at a target), from the explored subgraph; `-inf` where unknown.
    h_low: Vec<f64>,
    /// `ln(e^{-h_hat} - low)` per state (see [`Self::gap`]), kept in step with both.
    log_gap: Vec<f64>,
    /// Relaxations at the last bound refresh.
    relaxations_at_refresh: u64,
    /// `ln` of the mass lower bound of the queue, `sum r(s) low(s)`, at the last check.
    log_low: f64,
    /// Whether each state is a target (cached: the check may be costly for domains).
    target: Vec<bool>,
    settled: Vec<f64>,
    resid: Vec<f64>,
    edge_start: Vec<u64>,
    edge_len: Vec<u32>,
    /// Expanded states: in expansion order, or (sweep mode) by reached mass, largest first.
    order: Vec<u32>,
    order_keys: Vec<(f64, u32)>,
    round_scratch: rounds::RoundScratch,
    /// Batch states to expand, and the two workers' buffers for expanding them in parallel.
    fresh: Vec<u32>,
    generated: [expand::Generated<D::State>; 2],
    e_target: Vec<u32>,
    /// Edge weights: `A(s,t) e^{-scale(s)}` in linear space (so a push is one multiply-add),
    /// or `ln A(s,t)` for the rare states whose weights span more than [`LINEAR_SPAN`] nats.
    e_w: Vec<f64>,
    /// Per state: `ln` of its largest edge weight, or `NaN` if its edges are stored as logs.
    edge_scale: Vec<f64>,
    e_action: Vec<u32>,
    /// Batch scratch: `(id, ln amount)` popped this step, linear accumulators per state, and
    /// the states they touched.
    batch: Vec<(u32, f64)>,
    acc: Vec<f64>,
    /// Second accumulator, for the other thread of a large dense batch.
    acc2: Vec<f64>,
    /// `(first edge, end edge, factor)` of the batch's linearly pushed sources.
    linear_sources: Vec<(usize, usize, f64)>,
    /// Threads a large dense batch may use.
    threads: usize,
    touched: Vec<u32>,
    heap: IndexedMaxHeap,
    /// `ln` of the mass that has reached a target.
    arrived: f64,
    /// `ln R` at the last check.
    log_r: f64,
    pub pops: u64,
    pub expanded: u64,
    pub relaxations: u64,
    work_since_check: u64,
    pub pruned: bool,
    /// Explore-and-sweep mode (bound refresh on, no beam): the queue holds only unexpanded
    /// states; residual returning to expanded states is propagated by sweeps in rounds.
    sweep_mode: bool,
    /// Sweep mode: whether, at the last check, residual held by expanded states accounted for
    /// more of the bound's width than the frontier did (then rounds, not expansions, narrow it).
    interior_dominates: bool,
    removed: Vec<(f64, u32)>,
    pub trace: Vec<TracePoint>,
    trace_every: u64,
    last_trace_pops: u64,
    started: Instant,
}

impl<'d, D: Direction> Search<'d, D> {
    pub fn new(dir: &'d D, cfg: &'d SoftStar) -> Result<Self> {
        let mut search = Self {
            dir,
            cfg,
            index: FxMap::default(),
            states: Vec::new(),
            h_hat: Vec::new(),
            target: Vec::new(),
            h_low: Vec::new(),
            log_gap: Vec::new(),
            relaxations_at_refresh: 0,
            log_low: f64::NEG_INFINITY,
            settled: Vec::new(),
            resid: Vec::new(),
            edge_start: Vec::new(),
            edge_len: Vec::new(),
            order: Vec::new(),
            order_keys: Vec::new(),
            round_scratch: rounds::RoundScratch::default(),
            fresh: Vec::new(),
            generated: Default::default(),
            e_target: Vec::new(),
            e_w: Vec::new(),
            edge_scale: Vec::new(),
            e_action: Vec::new(),
            batch: Vec::new(),
            acc: Vec::new(),
            acc2: Vec::new(),
            linear_sources: Vec::new(),
            threads: std::thread::available_parallelism().map_or(1, std::num::NonZero::get),
            touched: Vec::new(),
            heap: IndexedMaxHeap::new(),
            arrived: f64::NEG_INFINITY,
            log_r: f64::NEG_INFINITY,
            pops: 0,
            expanded: 0,
            relaxations: 0,
            work_since_check: 0,
            pruned: false,
            sweep_mode: cfg.refine_heuristic && cfg.beam_width.is_none(),
            interior_dominates: false,
            removed: Vec::new(),
            trace: Vec::new(),
            trace_every: cfg.trace_every,
            last_trace_pops: 0,
            started: Instant::now(),
        };
        let source = dir.source();
        let id = search.intern(source)?;
        if dir.is_target(&source) {
            search.arrived = 0.0;
        }
        if !(dir.is_target(&source) && dir.target_is_terminal()) {
            search.add_residual(id, 0.0);
        }
        Ok(search)
    }

    /// Id of `s`, creating it (with its heuristic) on first sight.
    fn intern(&mut self, s: D::State) -> Result<u32> {
        if let Some(&id) = self.index.get(&s) {
            return Ok(id);
        }
        let id = u32::try_from(self.states.len()).map_err(|_| Error::TooManyStates)?;
        let h = self.dir.heuristic(&s);
        if h.is_nan() {
            return Err(Error::NonFinite {
                what: format!("heuristic of state {s:?} is NaN"),
            });
        }
        self.index.insert(s, id);
        self.states.push(s);
        self.h_hat.push(h);
        let target = self.dir.is_target(&s);
        self.target.push(target);
        // A target's empty path; elsewhere what the domain guarantees (`-inf` by default),
        // but with expected features asked for only if the domain knows the features of the
        // paths behind it (its completions): features come from explored paths, completions
        // included, so the estimate they are normalised against must too.
        let low = if target && self.dir.target_is_terminal() {
            0.0
        } else if target || (self.cfg.expected_features && !self.dir.has_completions()) {
            f64::NEG_INFINITY
        } else {
            self.dir.goal_mass_lower(&s)
        };
        self.h_low.push(low);
        self.log_gap.push(Self::gap(h, low));
        self.settled.push(f64::NEG_INFINITY);
        self.resid.push(f64::NEG_INFINITY);
        self.edge_start.push(UNEXPANDED);
        self.edge_len.push(0);
        self.edge_scale.push(f64::NAN);
        Ok(id)
    }

    #[inline]
    fn add_residual(&mut self, id: u32, log_amount: f64) {
        let i = id as usize;
        let r = log_add_exp(self.resid[i], log_amount);
        self.resid[i] = r;
        if !(self.sweep_mode && self.edge_start[i] != UNEXPANDED) {
            self.heap.push_or_increase(id, r + self.log_gap[i]);
        }
    }

    /// `ln(U(s) - low(s))`, `U = e^{-h_hat}`: how much a unit of residual at `s` contributes to
    /// the width of the bound. Queue priorities are `ln r(s) + gap(s)`, so the search spends
    /// its pops where the bound is loose: a state whose goal mass is already pinned down
    /// (`low = U`) can hold residual without widening the interval.
    fn gap(h_hat: f64, h_low: f64) -> f64 {
        let up = -h_hat;
        if h_low == f64::NEG_INFINITY {
            up
        } else if h_low >= up {
            f64::NEG_INFINITY
        } else {
            ioc_core::numerics::log_sub_exp(up, h_low)
        }
    }

    /// `ln A` of edge `e`, which leaves state `i`.
    #[inline]
    fn log_weight(&self, i: usize, e: usize) -> f64 {
        let scale = self.edge_scale[i];
        if scale.is_nan() {
            self.e_w[e]
        } else {
            scale + self.e_w[e].ln()
        }
    }

    /// Adds `e^{push}` to state `t`: to `arrived` (and, at a terminal target, its settled
    /// mass) or to its residual.
    #[inline]
    fn deliver(&mut self, t: u32, push: f64, terminal: bool) {
        if self.target[t as usize] {
            self.arrived = log_add_exp(self.arrived, push);
            if terminal {
                self.settled[t as usize] = log_add_exp(self.settled[t as usize], push);
                return;
            }
        }
        self.add_residual(t, push);
    }

    /// Pops a batch of the best queued states and propagates their residuals. Returns `false`
    /// when the queue is empty.
    ///
    /// The batch is every queued state whose priority is within `batch_width` nats of the
    /// best (at least one state, at most `max_pops` in all). Order does not affect soundness:
    /// every push only moves mass, so the bound holds after any set of pops. Batching lets the
    /// pushes of the batch accumulate in linear space (one multiply-add per edge) with one
    /// heap update per touched state instead of one per edge.
    pub fn step(&mut self) -> Result<bool> {
        let Some((top, first)) = self.heap.pop() else {
            return Ok(false);
        };
        let mut batch = std::mem::take(&mut self.batch);
        batch.clear();
        batch.push((first, f64::NEG_INFINITY));
        let floor = top - self.cfg.batch_width;
        let cap = self
            .cfg
            .max_pops
            .map_or(usize::MAX, |m| {
                usize::try_from(m.saturating_sub(self.pops)).unwrap_or(usize::MAX)
            })
            .max(1);
        let mut fresh = usize::from(self.edge_start[first as usize] == UNEXPANDED);
        let max_fresh = MAX_FRESH_PER_STEP.max(self.expanded as usize / 8);
        while batch.len() < cap
            && fresh < max_fresh
            && self.heap.peek_priority().is_some_and(|p| p >= floor)
        {
            let (_, id) = self.heap.pop().expect("peeked");
            fresh += usize::from(self.edge_start[id as usize] == UNEXPANDED);
            batch.push((id, f64::NEG_INFINITY));
        }
        let outcome = self.push_batch(&mut batch);
        self.batch = batch;
        outcome?;
        if let Some(k) = self.cfg.beam_width {
            if self.heap.len() > k + k / 4 + 1 {
                let mut removed = std::mem::take(&mut self.removed);
                self.heap.truncate_to_best(k, &mut removed);
                for &(_, dropped) in &removed {
                    self.resid[dropped as usize] = f64::NEG_INFINITY;
                }
                self.pruned |= !removed.is_empty();
                self.removed = removed;
            }
        }
        Ok(true)
    }

    /// The greedy dive of [`crate::SoftStarParams::dive_steps`]: from the source, pop and expand
    /// the current state, then move to the successor not yet visited by the dive with the
    /// largest `ln A(s, t) - h_hat(t)`; stop at a target, a dead end, the pop budget or after
    /// `max_steps` expansions. Out-of-order pops are sound (see [`Self::step`]).
    pub fn dive(&mut self, max_steps: usize) -> Result<()> {
        let mut cur = 0u32; // the source is interned first
        let mut visited: Vec<u32> = Vec::new();
        let mut batch = std::mem::take(&mut self.batch);
        let mut outcome = Ok(());
        for _ in 0..max_steps {
            let i = cur as usize;
            if self.target[i]
                || self.edge_start[i] != UNEXPANDED
                || self.cfg.max_pops.is_some_and(|m| self.pops >= m)
            {
                break;
            }
            self.heap.remove(cur);
            batch.clear();
            batch.push((cur, f64::NEG_INFINITY));
            outcome = self.push_batch(&mut batch);
            if outcome.is_err() {
                break;
            }
            visited.push(cur);
            let lo = self.edge_start[i] as usize;
            let hi = lo + self.edge_len[i] as usize;
            let mut best = (f64::NEG_INFINITY, None);
            for e in lo..hi {
                let t = self.e_target[e];
                let score = self.log_weight(i, e) - self.h_hat[t as usize];
                if score > best.0 && !visited.contains(&t) {
                    best = (score, Some(t));
                }
            }
            match best.1 {
                Some(t) => cur = t,
                None => break,
            }
        }
        self.batch = batch;
        outcome
    }

    /// Settles and propagates the residuals of the (already popped) states in `batch`.
    fn push_batch(&mut self, batch: &mut [(u32, f64)]) -> Result<()> {
        for entry in batch.iter_mut() {
            let i = entry.0 as usize;
            let amount = std::mem::replace(&mut self.resid[i], f64::NEG_INFINITY);
            if amount > self.cfg.divergence_log_mass {
                return Err(Error::Divergent {
                    log_mass: amount,
                    state: format!("{:?}", self.states[i]),
                });
            }
            self.settled[i] = log_add_exp(self.settled[i], amount);
            entry.1 = amount;
            self.pops += 1;
        }
        let mut fresh = std::mem::take(&mut self.fresh);
        fresh.clear();
        fresh.extend(
            batch
                .iter()
                .map(|&(id, _)| id)
                .filter(|&id| self.edge_start[id as usize] == UNEXPANDED),
        );
        let expanded = self.expand_all(&fresh);
        self.fresh = fresh;
        expanded?;
        // The batch's common scale: its largest push (amount + scale of the source's weights).
        let top = batch
            .iter()
            .map(|&(id, amount)| amount + self.edge_scale[id as usize])
            .filter(|x| !x.is_nan())
            .fold(f64::NEG_INFINITY, f64::max);
        let n = self.states.len();
        if self.acc.len() < n {
            self.acc.resize(n, 0.0);
        }
        let terminal = self.dir.target_is_terminal();
        let mut relaxed = 0u64;
        let mut linear = std::mem::take(&mut self.linear_sources);
        linear.clear();
        for &(id, amount) in batch.iter() {
            let i = id as usize;
            let lo = self.edge_start[i] as usize;
            let hi = lo + self.edge_len[i] as usize;
            relaxed += (hi - lo) as u64;
            let offset = amount + self.edge_scale[i] - top;
            if offset >= -LINEAR_SPAN {
                // Linear accumulation: c * w stays above e^{-2 LINEAR_SPAN}.
                linear.push((lo, hi, offset.exp()));
            } else if amount > f64::NEG_INFINITY {
                // Log-encoded weights, or a push far below the batch's scale.
                for e in lo..hi {
                    let push = amount + self.log_weight(i, e);
                    self.deliver(self.e_target[e], push, terminal);
                }
            }
        }
        self.push_linear(&linear, relaxed, top, terminal);
        self.linear_sources = linear;
        self.relaxations += relaxed;
        self.work_since_check += relaxed + batch.len() as u64;
        Ok(())
    }

    /// Accumulates the linear pushes of a batch (`(first edge, end edge, factor)` per source,
    /// relative to `e^{top}`) and delivers the sums: densely (no touched list; two threads for
    /// large batches) when the batch relaxes at least as many edges as there are states,
    /// sparsely otherwise.
    fn push_linear(
        &mut self,
        linear: &[(usize, usize, f64)],
        relaxed: u64,
        top: f64,
        terminal: bool,
    ) {
        let n = self.states.len();
        let mut acc = std::mem::take(&mut self.acc);
        if relaxed as usize >= n {
            // Dense batch (e.g. a sweep of a full graph): no touched list, and the sources split
            // over two threads with one accumulator each when the batch is large.
            let mut acc2 = std::mem::take(&mut self.acc2);
            let parallel = relaxed >= PARALLEL_EDGES && self.threads > 1;
            let (targets, weights) = (&self.e_target[..], &self.e_w[..]);
            if parallel {
                acc2.resize(n, 0.0);
                let mut seen = 0u64;
                let split = linear
                    .iter()
                    .position(|&(lo, hi, _)| {
                        seen += (hi - lo) as u64;
                        2 * seen >= relaxed
                    })
                    .map_or(linear.len(), |k| k + 1);
                let (first, second) = linear.split_at(split);
                std::thread::scope(|scope| {
                    let acc2 = &mut acc2;
                    scope.spawn(move || accumulate(second, targets, weights, acc2));
                    accumulate(first, targets, weights, &mut acc);
                });
            } else {
                accumulate(linear, targets, weights, &mut acc);
            }
            for t in 0..n {
                let mut a = std::mem::replace(&mut acc[t], 0.0);
                if parallel {
                    a += std::mem::replace(&mut acc2[t], 0.0);
                }
                if a > 0.0 {
                    self.deliver(t as u32, top + a.ln(), terminal);
                }
            }
            self.acc2 = acc2;
        } else {
            let mut touched = std::mem::take(&mut self.touched);
            for &(lo, hi, c) in linear {
                for e in lo..hi {
                    let t = self.e_target[e] as usize;
                    if acc[t] == 0.0 {
                        touched.push(t as u32);
                    }
                    acc[t] += c * self.e_w[e];
                }
            }
            for &t in &touched {
                let a = std::mem::replace(&mut acc[t as usize], 0.0);
                if a > 0.0 {
                    self.deliver(t, top + a.ln(), terminal);
                }
            }
            touched.clear();
            self.touched = touched;
        }
        self.acc = acc;
    }

    /// Whether no state is queued.
    pub fn queue_empty(&self) -> bool {
        self.heap.is_empty()
    }

    /// Whether explore-and-sweep mode is on (see [`Self::round`]).
    pub fn sweep_mode(&self) -> bool {
        self.sweep_mode
    }

    /// Re-orders the expanded states by the mass that has reached them, largest first: a proxy
    /// for increasing distance from the source, so that a push sweep in this order carries
    /// mass along near-optimal paths in one pass and a backward sweep (reverse order) carries
    /// goal values back the same way. (Expansion order is a poor proxy under a good heuristic:
    /// states on the optimal corridor tie on `f` and are expanded in no particular order.)
    fn order_by_reached_mass(&mut self) {
        let mut keyed = std::mem::take(&mut self.order_keys);
        keyed.clear();
        keyed.extend(self.order.iter().map(|&id| {
            let i = id as usize;
            (log_add_exp(self.settled[i], self.resid[i]), id)
        }));
        keyed.sort_unstable_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
        self.order.clear();
        self.order.extend(keyed.iter().map(|&(_, id)| id));
        self.order_keys = keyed;
    }

    /// Whether a bound refresh (or, in sweep mode, a round) is due: the search has done
    /// `ratio` times as much work since the last one as there are explored transitions, so
    /// the upkeep costs a fixed multiple of the search while following the explored set's growth.
    pub fn refresh_due(&self, ratio: f64) -> bool {
        self.cfg.refine_heuristic
            && self.relaxations as f64
                >= self.relaxations_at_refresh as f64 + ratio * self.e_target.len() as f64
    }

    /// One round of explore-and-sweep mode: `push_sweeps` sweeps in expansion order move the
    /// residual held by expanded states on (to targets and to the frontier, whose priorities
    /// rise), then `back_sweeps` refresh sweeps tighten both ends of the bound.
    ///
    /// This is Theorem 2's reading of the bound made incremental: the explored set grows one
    /// best-first frontier expansion at a time (each state is popped once), and the values
    /// inside it are solved by sweeps rather than by re-popping states as mass returns around
    /// cycles, which on large grids costs hundreds of pops per state.
    pub fn round(&mut self, push_sweeps: usize, back_sweeps: usize) -> Result<()> {
        self.order_by_reached_mass();
        self.round_compact(push_sweeps, back_sweeps)
    }

    /// `(ln sum_t A(s,t) U(t), ln sum_t A(s,t) low(t))` over the edges `edges` of state `i`
    /// (`U = e^{-h_hat}`, `1` at a terminal target); see [`row_backup`].
    fn backed_up_row(&self, i: usize, edges: std::ops::Range<usize>, terminal: bool) -> (f64, f64) {
        let up_of = |t: usize| {
            if self.target[t] && terminal {
                0.0
            } else {
                -self.h_hat[t]
            }
        };
        row_backup(
            self.edge_scale[i],
            edges.map(|e| {
                let t = self.e_target[e] as usize;
                (self.e_w[e], up_of(t), self.h_low[t])
            }),
        )
    }

    /// Tightens both sides of the bound with `sweeps` Gauss–Seidel sweeps over the explored
    /// subgraph in reverse expansion order, warm-started from the previous values:
    /// - upper: `U(s) = [s target] + sum_t A(s,t) U(t)` with `U = e^{-h_hat}` on unexpanded states.
    ///   Started from admissible values, every update keeps `U >= H` (the map is monotone and
    ///   `H` is its fixed point), so `h_hat := max(h_hat, -ln U)` stays admissible at any time;
    /// - lower: the same recursion with `0` on unexpanded states, started from below, so every
    ///   value is the mass of a subset of target paths: `low(s) <= H(s)` at any time.
    pub fn refresh_bounds(&mut self, sweeps: usize) {
        self.relaxations_at_refresh = self.relaxations;
        let terminal = self.dir.target_is_terminal();
        for _ in 0..sweeps {
            for k in (0..self.order.len()).rev() {
                let i = self.order[k] as usize;
                let lo = self.edge_start[i] as usize;
                let hi = lo + self.edge_len[i] as usize;
                let base = if self.target[i] {
                    0.0
                } else {
                    f64::NEG_INFINITY
                };
                let (up, low) = self.backed_up_row(i, lo..hi, terminal);
                let (up, low) = (log_add_exp(base, up), log_add_exp(base, low));
                let backed_up = -up;
                if backed_up > self.h_hat[i] {
                    self.h_hat[i] = backed_up;
                }
                if low > self.h_low[i] {
                    self.h_low[i] = low;
                }
            }
        }
        self.refresh_priorities();
    }

    /// Recomputes every state's gap from `h_hat` and `h_low`, and the queue's priorities.
    fn refresh_priorities(&mut self) {
        for (gap, (&h, &low)) in self
            .log_gap
            .iter_mut()
            .zip(self.h_hat.iter().zip(&self.h_low))
        {
            *gap = Self::gap(h, low);
        }
        let (resid, gap) = (&self.resid, &self.log_gap);
        self.heap
            .reprioritize(|id| resid[id as usize] + gap[id as usize]);
    }

    /// Whether enough work has happened since the last exact bound computation that another
    /// one costs at most as much as the work itself (keeps bound upkeep out of the hot loop).
    pub fn check_due(&self, round_ratio: f64) -> bool {
        if self.heap.is_empty() {
            return true;
        }
        if self.sweep_mode {
            self.interior_dominates || self.refresh_due(round_ratio)
        } else {
            self.work_since_check >= CHECK_WORK_RATIO * self.heap.len() as u64
        }
    }

    /// Recomputes `R` exactly from the queue and records a trace point.
    pub fn check(&mut self) -> Status {
        self.work_since_check = 0;
        // One pass over the queue: R (upper end) and the lower-bound mass still queued.
        let terminal = self.dir.target_is_terminal();
        let mut upper = ioc_core::numerics::LogSumExp::new();
        let mut low = ioc_core::numerics::LogSumExp::new();
        // Width of the bound held by expanded (interior) and unexpanded (frontier) states.
        let mut interior = ioc_core::numerics::LogSumExp::new();
        let mut frontier = ioc_core::numerics::LogSumExp::new();
        // Unexpanded states without a lower bound (nearly all of the frontier): their gap is
        // exactly `-h_hat` (see `gap`), so their upper and width terms coincide and they add
        // no lower-bound mass; summed once, they cost one `exp` each instead of three.
        let mut plain = ioc_core::numerics::LogSumExp::new();
        let mut add = |i: usize| {
            if self.h_low[i] == f64::NEG_INFINITY && self.edge_start[i] == UNEXPANDED {
                plain.add(self.resid[i] - self.h_hat[i]);
                return;
            }
            upper.add(self.resid[i] - self.h_hat[i]);
            let width = if self.edge_start[i] == UNEXPANDED {
                &mut frontier
            } else {
                &mut interior
            };
            width.add(self.resid[i] + self.log_gap[i]);
            // At a non-terminal target the empty path was counted on arrival: use only the
            // mass of paths that leave and come back (dropped here: a lower bound may omit it).
            if !self.target[i] || terminal {
                low.add(self.resid[i] + self.h_low[i]);
            }
        };
        if self.sweep_mode {
            // Expanded states hold residual outside the queue.
            (0..self.resid.len())
                .filter(|&i| self.resid[i] > f64::NEG_INFINITY)
                .for_each(&mut add);
        } else {
            self.heap.iter().for_each(|(_, id)| add(id as usize));
        }
        let plain = plain.value();
        let (interior_width, frontier_width) =
            (interior.value(), log_add_exp(frontier.value(), plain));
        self.log_r = log_add_exp(upper.value(), plain);
        self.log_low = low.value();
        self.interior_dominates = self.sweep_mode && interior_width > frontier_width;
        let status = self.status();
        if self.pops >= self.last_trace_pops + self.trace_every || status.exhausted {
            self.record_trace(&status);
        }
        status
    }

    fn record_trace(&mut self, status: &Status) {
        self.last_trace_pops = self.pops;
        self.trace.push(TracePoint {
            seconds: self.started.elapsed().as_secs_f64(),
            log_partition: status.lower,
            bound: if self.pruned {
                f64::INFINITY
            } else {
                status.own_bound()
            },
            work: self.relaxations,
        });
        if self.trace.len() >= 4096 {
            // Thin the trace so memory stays bounded on long runs.
            let kept: Vec<TracePoint> = self.trace.iter().copied().step_by(2).collect();
            self.trace = kept;
            self.trace_every = self.trace_every.saturating_mul(2).max(1);
        }
    }

    /// Status as of the last [`check`](Self::check).
    pub fn status(&self) -> Status {
        let lower = log_add_exp(self.arrived, self.log_low);
        Status {
            lower,
            upper: log_add_exp(self.arrived, self.log_r),
            exhausted: self.heap.is_empty() && self.log_r == f64::NEG_INFINITY,
        }
    }

    /// Whether every discovered state has been expanded without any mass reaching a target:
    /// the discovered set is then closed under successors, so no target is reachable.
    pub fn target_unreachable(&self) -> bool {
        self.arrived == f64::NEG_INFINITY && self.expanded as usize == self.states.len()
    }

    /// Whether a beam search has discarded every path to a target: nothing has arrived and the
    /// mass it still holds has decayed below `e^{-limit}` of the initial bound.
    pub fn beam_lost_target(&self, limit: f64) -> bool {
        self.pruned && self.arrived == f64::NEG_INFINITY && self.log_r < -self.h_hat[0] - limit
    }

    /// The error for a search that found no path between start and goal.
    pub fn unreachable_error(&self) -> Error {
        Error::GoalUnreachable {
            start: format!("{:?}", self.dir.start()),
        }
    }

    pub fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// Backward pass over the explored subgraph (Algorithm 4's second loop): `ln Y(s)`, the mass
    /// of paths from `s` to a target using only explored states, by Gauss–Seidel sweeps in
    /// reverse expansion order until no value moves by more than `tol` (one sweep is exact on
    /// acyclic explored sets; cycles need a few more).
    ///
    /// Stops early, returning `cut = true` with the values so far, once a sweep ends after
    /// `deadline` seconds (at least one sweep runs).
    pub fn backward_values(
        &self,
        tol: f64,
        max_sweeps: usize,
        deadline: Option<f64>,
    ) -> Result<(Vec<f64>, bool)> {
        let n = self.states.len();
        let terminal = self.dir.target_is_terminal();
        let base: Vec<f64> = self
            .states
            .iter()
            .map(|s| {
                if self.dir.is_target(s) {
                    0.0
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect();
        // Unexpanded states keep their completions' mass (`-inf` without completions).
        let mut y = self.frontier_values();
        let mut terms: Vec<f64> = Vec::new();
        for sweep in 0..max_sweeps {
            let mut change: f64 = 0.0;
            for &id in self.order.iter().rev() {
                let i = id as usize;
                if terminal && base[i] == 0.0 {
                    continue;
                }
                let lo = self.edge_start[i] as usize;
                let hi = lo + self.edge_len[i] as usize;
                terms.clear();
                terms.push(base[i]);
                terms
                    .extend((lo..hi).map(|e| self.log_weight(i, e) + y[self.e_target[e] as usize]));
                let new = log_sum_exp(&terms);
                change = change.max(log_change(y[i], new));
                y[i] = new;
            }
            if change <= tol {
                return Ok((y, false));
            }
            if deadline.is_some_and(|d| self.elapsed() >= d) {
                return Ok((y, true));
            }
            if sweep + 1 == max_sweeps {
                return Err(Error::BackwardPassNotConverged {
                    sweeps: max_sweeps,
                    last_change: change,
                });
            }
        }
        debug_assert!(n == 0 || max_sweeps == 0);
        Ok((y, false))
    }

    /// Finishes propagating pending mass inside the explored subgraph (push sweeps in expansion
    /// order, no queue) until every expanded state's residual is below `tol` of the mass that
    /// reached it, so reached masses are the soft distances over the explored subgraph that the
    /// marginals (eq. 4.4) need. Mass pushed to unexpanded states waits there, as before.
    ///
    /// Stops early, returning `true`, once a sweep ends after `deadline` seconds (at least one
    /// sweep runs); the masses are then not settled to `tol`.
    pub fn settle_explored(
        &mut self,
        tol: f64,
        max_sweeps: usize,
        deadline: Option<f64>,
    ) -> Result<bool> {
        let log_tol = tol.ln();
        let terminal = self.dir.target_is_terminal();
        for sweep in 0..max_sweeps {
            let mut worst = f64::NEG_INFINITY;
            for k in 0..self.order.len() {
                let i = self.order[k] as usize;
                let amount = std::mem::replace(&mut self.resid[i], f64::NEG_INFINITY);
                if amount == f64::NEG_INFINITY {
                    continue;
                }
                self.settled[i] = log_add_exp(self.settled[i], amount);
                worst = worst.max(amount - self.settled[i]);
                let lo = self.edge_start[i] as usize;
                for e in lo..lo + self.edge_len[i] as usize {
                    let t = self.e_target[e] as usize;
                    let push = amount + self.log_weight(i, e);
                    if self.target[t] {
                        self.arrived = log_add_exp(self.arrived, push);
                        if terminal {
                            self.settled[t] = log_add_exp(self.settled[t], push);
                            continue;
                        }
                    }
                    self.resid[t] = log_add_exp(self.resid[t], push);
                }
            }
            if worst <= log_tol {
                return Ok(false);
            }
            if deadline.is_some_and(|d| self.elapsed() >= d) {
                return Ok(true);
            }
            if sweep + 1 == max_sweeps {
                return Err(Error::BackwardPassNotConverged {
                    sweeps: max_sweeps,
                    last_change: worst.exp(),
                });
            }
        }
        Ok(false)
    }

    /// Backward values before any sweep: `0` at targets, the completions' mass `h_low` at
    /// unexpanded states (set when they were discovered: `-inf` unless the domain's
    /// completions serve feature passes), `-inf` elsewhere.
    pub(crate) fn frontier_values(&self) -> Vec<f64> {
        (0..self.states.len())
            .map(|i| {
                if self.target[i] {
                    0.0
                } else if self.edge_start[i] == UNEXPANDED {
                    self.h_low[i]
                } else {
                    f64::NEG_INFINITY
                }
            })
            .collect()
    }

    /// `ln` of the mass that reached each state (settled plus pending residual).
    pub fn reached(&self) -> Vec<f64> {
        self.settled
            .iter()
            .zip(&self.resid)
            .map(|(&m, &r)| log_add_exp(m, r))
            .collect()
    }

    /// Expected feature counts (eq. 4.4 and 4.9) from reached masses `x` and backward values
    /// `y`, normalised by the explored-subgraph partition function `y(source)`. Transitions
    /// with a marginal below [`NEGLIGIBLE_MARGINAL`] are skipped (see there).
    pub fn expected_features(&self, x: &[f64], y: &[f64]) -> Vec<f64> {
        let k = self.dir.num_features();
        let mut total = vec![0.0; k];
        let mut f = vec![0.0; k];
        let log_z = y[0]; // the source has id 0
        for &id in &self.order {
            let i = id as usize;
            if x[i] == f64::NEG_INFINITY {
                continue;
            }
            let s = self.states[i];
            let lo = self.edge_start[i] as usize;
            for e in lo..lo + self.edge_len[i] as usize {
                let t = self.e_target[e] as usize;
                let p = (x[i] + self.log_weight(i, e) + y[t] - log_z).exp();
                if p < NEGLIGIBLE_MARGINAL || !p.is_finite() {
                    continue;
                }
                let tr = Transition {
                    action: self.e_action[e],
                    next: self.states[t],
                    log_prob: 0.0,
                };
                f.fill(0.0);
                self.dir.features(&s, &tr, &mut f);
                for (acc, v) in total.iter_mut().zip(&f) {
                    *acc += p * v;
                }
            }
        }
        if self.dir.has_completions() {
            // Paths that leave the explored subgraph at an unexpanded state and finish by one
            // of its completions: marginal `x(s) e^{-h_up(s)} / Z` each.
            for i in 0..self.states.len() {
                if self.edge_start[i] != UNEXPANDED || self.target[i] {
                    continue;
                }
                let p = (x[i] + y[i] - log_z).exp();
                if p < NEGLIGIBLE_MARGINAL || !p.is_finite() {
                    continue;
                }
                f.fill(0.0);
                self.dir.completion_features(&self.states[i], &mut f);
                for (acc, v) in total.iter_mut().zip(&f) {
                    *acc += p * v;
                }
            }
        }
        total
    }

    /// Per-state values: `forward` says whether this search ran from the start (so reached
    /// mass is `d_soft` and backward values are `h_soft`) or from the goal (the reverse).
    pub fn state_values(
        &self,
        x: &[f64],
        y: Option<&[f64]>,
        forward: bool,
    ) -> Vec<StateValues<D::State>> {
        self.states
            .iter()
            .enumerate()
            .map(|(i, &state)| {
                let pushed = -x[i];
                let pulled = y.map_or(f64::INFINITY, |y| -y[i]);
                if forward {
                    StateValues {
                        state,
                        d_soft: pushed,
                        h_soft: pulled,
                    }
                } else {
                    StateValues {
                        state,
                        d_soft: pulled,
                        h_soft: pushed,
                    }
                }
            })
            .collect()
    }
}
