//! The sparse exact method: rescaled Gauss–Seidel sweeps on compressed adjacency lists.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::ops::Range;
use std::time::Instant;

use super::spectral::{Rows, Spectral, spectral_radius};
use super::{
    CostCache, ExactOptions, ExactSolution, Reachable, co_reachable, compact, divergent, enumerate,
    finish, unreachable, validate,
};
use crate::error::{Error, Result};
use crate::graph::{Successors, TransitionFeatures};
use crate::numerics::LogSumExp;

/// Largest `|ln A(s, t)|` for which the spectral estimate uses the soft adjacency itself; beyond
/// it, the rescaled factors (same spectrum, always in range, but a Perron vector spread over as
/// many orders of magnitude as the masses, so the estimate converges slowly).
const UNSCALED_LOG_WEIGHT: f64 = 300.0;
/// Re-anchor the per-state scales when a scaled mass exceeds this.
const RESCALE_ABOVE: f64 = 1e150;
/// Sweeps between the divergence checks of the Gauss–Seidel iteration.
const CHECK_EVERY: usize = 64;
/// Relative changes below this are rounding noise.
const NOISE: f64 = 64.0 * f64::EPSILON;
/// Multiply-adds the spectral estimate may spend per component (its iteration count is this
/// over the number of edges, within `50..=2000`).
const SPECTRAL_WORK: usize = 400_000_000;

/// Exact inference by iteration, for large sparse graphs (millions of states and edges).
///
/// Enumerates the reachable states breadth-first, storing each transition once as
/// `(target, ln p - cost)` in compressed rows, keeps the states that can reach a goal, and
/// solves the backward fixed point `x(s) = [s goal] + sum_t A(s, t) x(t)` and the forward one
/// `y(t) = [t = start] + sum_s A(s, t) y(s)` by Gauss–Seidel sweeps:
///
/// - sweeps visit states in order of increasing hard distance (Dijkstra from the goals over
///   reversed edges, resp. from the start; negative lengths are clamped to 0, which only affects
///   the order), so one sweep propagates mass along near-optimal paths; each direction keeps
///   its rows renumbered in its sweep order, so sweeps read memory sequentially;
/// - the first sweep runs in log space and its result `sigma(s)` becomes a per-state scale:
///   later sweeps update `x~(s) = x(s) e^{-sigma(s)}` (starting at 1) with precomputed factors
///   `A(s, t) e^{sigma(t) - sigma(s)}`, so masses like `e^{-3000}` never underflow (nor
///   overflow from path entropy) and the linear sweeps cost one multiply-add per edge. Scales
///   are re-anchored if a scaled mass passes `1e150`. Negative costs need no special case:
///   the log-space sweep and the scales handle any sign;
/// - iteration stops when the largest relative change of a sweep, times `r / (1 - r)` (the
///   remaining error of a geometric tail, `r` the larger of the settled spectral-radius
///   estimate and the observed contraction), is at most `options.tolerance`.
///
/// The spectral radius of the soft adjacency on the relevant states is estimated first
/// (strongly connected components, then power iteration with Collatz–Wielandt bounds on each,
/// capped at about `4e8` multiply-adds per component, so on very large graphs it is an estimate
/// that may not have settled); a rigorous or settled estimate `>= 1` gives
/// [`Error::Divergent`], as do masses that overflow or keep growing. More than
/// `options.max_iterations` sweeps in one direction give [`Error::NotConverged`].
///
/// Memory `O(states + transitions)`: about 100 bytes per transition at the peak (the rows, their
/// reverse and one renumbered copy per direction with its factors). Time `O(transitions)` per
/// sweep; a 1000 x 1000 grid (1e6 states, 4e6 transitions) takes about 15 s on 2 cores.
/// Other errors as for [`dense`](super::dense).
pub fn sparse<G>(
    graph: &G,
    theta: &[f64],
    options: &ExactOptions,
) -> Result<ExactSolution<G::State>>
where
    G: Successors + TransitionFeatures + Sync,
{
    let started = Instant::now();
    validate(graph, theta, options)?;

    let (reach, full) = enumerate_csr(graph, theta, options.max_states)?;
    let all = reach.states.len();
    let relevant = {
        let reversed = full.transpose(all);
        co_reachable(&reach.goal, |t, visit| {
            for e in reversed.row(t) {
                visit(reversed.col[e] as usize);
            }
        })
    };
    if !relevant[0] {
        return Err(unreachable(&reach.states[0]));
    }
    let (kept, position) = compact(&relevant);
    let forward = full.restricted(&kept, &position);
    drop(full);
    let n = kept.len();
    let reverse = forward.transpose(n);
    let goal: Vec<bool> = kept.iter().map(|&i| reach.goal[i as usize]).collect();

    // Backward masses: x(s) depends on its successors (rows of `forward`); forward masses:
    // y(t) depends on its predecessors (rows of `reverse`).
    let sources: Vec<f64> = goal
        .iter()
        .map(|&g| if g { 0.0 } else { f64::NEG_INFINITY })
        .collect();
    let mut backward = Scaled::prepare(&forward, &reverse, &sources);
    let mut sources = vec![f64::NEG_INFINITY; n];
    sources[0] = 0.0;
    let mut onward = Scaled::prepare(&reverse, &forward, &sources);
    let edges = forward.col.len();
    drop((forward, reverse));

    let spectral = backward.spectral(edges, options.max_iterations);
    if spectral.divergent() {
        return Err(divergent(
            spectral.estimate.max(spectral.lower),
            format!(
                "power iteration on the soft adjacency of the {n} states between start and goal"
            ),
        ));
    }
    // The estimate enters the stopping rule only once it has settled.
    let rho = spectral.estimate;
    let rate = if spectral.converged { rho } else { 0.0 };
    backward.iterate(options, rate, rho, "exact::sparse (masses to the goal)")?;
    onward.iterate(options, rate, rho, "exact::sparse (masses from the start)")?;

    let h_soft: Vec<f64> = (0..n)
        .map(|i| if goal[i] { 0.0 } else { -backward.log_mass(i) })
        .collect();
    let d_soft: Vec<f64> = (0..n).map(|i| -onward.log_mass(i)).collect();
    if let Some(i) = h_soft
        .iter()
        .chain(&d_soft)
        .position(|v| v.is_nan() || *v == f64::NEG_INFINITY)
    {
        return Err(divergent(
            rho,
            format!("non-finite soft value at state #{}", i % n),
        ));
    }
    let states: Vec<G::State> = kept.iter().map(|&i| reach.states[i as usize]).collect();
    let solution = ExactSolution::new(
        states,
        -h_soft[0],
        h_soft,
        d_soft,
        rho.min(1.0 - f64::EPSILON),
    );
    finish(
        graph,
        theta,
        options.expected_features,
        solution,
        &goal,
        reach.transitions,
        started,
    )
}

/// Breadth-first enumeration that stores every transition as `(target, ln p - cost)` in
/// compressed rows indexed like the enumerated states.
fn enumerate_csr<G>(
    graph: &G,
    theta: &[f64],
    max_states: usize,
) -> Result<(Reachable<G::State>, Csr)>
where
    G: Successors + TransitionFeatures,
{
    let mut start: Vec<usize> = Vec::new();
    let mut col: Vec<u32> = Vec::new();
    let mut logw: Vec<f64> = Vec::new();
    let mut cache = CostCache::new();
    let mut cached_state = u32::MAX;
    let reach = enumerate(graph, max_states, |from, s, tr, to| {
        while start.len() <= from as usize {
            start.push(col.len());
        }
        if cached_state != from {
            cache = CostCache::new();
            cached_state = from;
        }
        logw.push(cache.log_weight(graph, s, tr, theta)?);
        col.push(to);
        Ok(())
    })?;
    while start.len() <= reach.states.len() {
        start.push(col.len());
    }
    Ok((reach, Csr { start, col, logw }))
}

/// Compressed rows: row `i` holds edges `start[i]..start[i + 1]` with target `col[e]` and log
/// weight `logw[e]`.
#[derive(Debug, Clone)]
struct Csr {
    start: Vec<usize>,
    col: Vec<u32>,
    logw: Vec<f64>,
}

impl Csr {
    fn rows(&self) -> usize {
        self.start.len() - 1
    }

    fn row(&self, i: usize) -> Range<usize> {
        self.start[i]..self.start[i + 1]
    }

    /// The reversed rows (edge `s -> t` becomes `t -> s`), for `columns` target indices.
    fn transpose(&self, columns: usize) -> Self {
        let mut start = vec![0usize; columns + 1];
        for &c in &self.col {
            start[c as usize + 1] += 1;
        }
        for i in 0..columns {
            start[i + 1] += start[i];
        }
        let mut next = start[..columns].to_vec();
        let mut col = vec![0u32; self.col.len()];
        let mut logw = vec![0.0; self.col.len()];
        for i in 0..self.rows() {
            for e in self.row(i) {
                let t = self.col[e] as usize;
                col[next[t]] = i as u32;
                logw[next[t]] = self.logw[e];
                next[t] += 1;
            }
        }
        Self { start, col, logw }
    }

    /// The rows of the `kept` states with targets renumbered by `position` (edges to states
    /// with `position == u32::MAX` dropped).
    fn restricted(&self, kept: &[u32], position: &[u32]) -> Self {
        let mut start = Vec::with_capacity(kept.len() + 1);
        let mut col = Vec::new();
        let mut logw = Vec::new();
        start.push(0);
        for &old in kept {
            for e in self.row(old as usize) {
                let p = position[self.col[e] as usize];
                if p != u32::MAX {
                    col.push(p);
                    logw.push(self.logw[e]);
                }
            }
            start.push(col.len());
        }
        Self { start, col, logw }
    }
}

/// Rows with one weight per edge: the soft adjacency itself, or the scaled factors
/// `A(s, t) e^{sigma(t) - sigma(s)}` (similar to it, so with the same spectrum).
struct ScaledRows<'a> {
    rows: &'a Csr,
    factor: &'a [f64],
}

impl Rows for ScaledRows<'_> {
    fn len(&self) -> usize {
        self.rows.rows()
    }
    fn slots(&self, s: usize) -> usize {
        self.rows.row(s).len()
    }
    fn entry(&self, s: usize, k: usize) -> Option<usize> {
        Some(self.rows.col[self.rows.start[s] + k] as usize)
    }
    fn row_dot(&self, s: usize, v: &[f64]) -> f64 {
        self.rows
            .row(s)
            .map(|e| self.factor[e] * v[self.rows.col[e] as usize])
            .sum()
    }
}

/// A min-heap entry for Dijkstra.
#[derive(Debug, Clone, Copy)]
struct Queued {
    dist: f64,
    state: u32,
}

impl PartialEq for Queued {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Queued {}
impl PartialOrd for Queued {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Queued {
    fn cmp(&self, other: &Self) -> Ordering {
        other
            .dist
            .total_cmp(&self.dist)
            .then_with(|| other.state.cmp(&self.state))
    }
}

/// States in the order Dijkstra settles them, from the states with a finite `source`, over
/// `expand` (from a settled `t`, the states `s` whose value depends on `t`) with lengths
/// `max(0, -ln w)`. States never reached are appended at the end.
fn dijkstra_order(expand: &Csr, source: &[f64]) -> Vec<u32> {
    let n = source.len();
    let mut dist = vec![f64::INFINITY; n];
    let mut settled = vec![false; n];
    let mut heap = BinaryHeap::new();
    for (i, &b) in source.iter().enumerate() {
        if b > f64::NEG_INFINITY {
            dist[i] = 0.0;
            heap.push(Queued {
                dist: 0.0,
                state: i as u32,
            });
        }
    }
    let mut order = Vec::with_capacity(n);
    while let Some(Queued { dist: d, state }) = heap.pop() {
        let t = state as usize;
        if settled[t] {
            continue;
        }
        settled[t] = true;
        order.push(state);
        for e in expand.row(t) {
            let s = expand.col[e] as usize;
            let candidate = d + (-expand.logw[e]).max(0.0);
            if candidate < dist[s] {
                dist[s] = candidate;
                heap.push(Queued {
                    dist: candidate,
                    state: s as u32,
                });
            }
        }
    }
    order.extend((0..n as u32).filter(|&i| !settled[i as usize]));
    order
}

/// One linear fixed point `m(s) = b(s) + sum_{e in row s} w_e m(col_e)`, kept as
/// `m(s) = e^{sigma(s)} x(s)`, with the states renumbered in sweep order (so that sweeps read
/// the rows sequentially).
struct Scaled {
    /// The rows in sweep order: row `k` is state `order[k]`, targets renumbered likewise.
    rows: Csr,
    /// `position[s]`: the sweep position of state `s`.
    position: Vec<u32>,
    /// `ln b` by sweep position (`-inf` where there is no source term).
    source: Vec<f64>,
    sigma: Vec<f64>,
    /// `w_e e^{sigma(col_e) - sigma(k)}` for every edge of `rows`.
    factor: Vec<f64>,
    /// `b(k) e^{-sigma(k)}`.
    rhs: Vec<f64>,
    x: Vec<f64>,
}

impl Scaled {
    /// Orders the states, renumbers the rows in that order, runs one log-space sweep to get the
    /// scales and precomputes the factors.
    fn prepare(rows: &Csr, expand: &Csr, source: &[f64]) -> Self {
        let order = dijkstra_order(expand, source);
        let n = source.len();
        let mut position = vec![0u32; n];
        for (k, &s) in order.iter().enumerate() {
            position[s as usize] = k as u32;
        }
        let mut permuted = Csr {
            start: Vec::with_capacity(n + 1),
            col: Vec::with_capacity(rows.col.len()),
            logw: Vec::with_capacity(rows.col.len()),
        };
        permuted.start.push(0);
        for &s in &order {
            for e in rows.row(s as usize) {
                permuted.col.push(position[rows.col[e] as usize]);
                permuted.logw.push(rows.logw[e]);
            }
            permuted.start.push(permuted.col.len());
        }
        let source: Vec<f64> = order.iter().map(|&s| source[s as usize]).collect();
        let mut sigma = vec![f64::NEG_INFINITY; n];
        for k in 0..n {
            let mut acc = LogSumExp::new();
            acc.add(source[k]);
            for e in permuted.row(k) {
                acc.add(permuted.logw[e] + sigma[permuted.col[e] as usize]);
            }
            sigma[k] = acc.value();
        }
        // Only states reached by no settled dependency (none, for relevant states) stay at -inf.
        for v in &mut sigma {
            if !v.is_finite() {
                *v = 0.0;
            }
        }
        let edges = permuted.col.len();
        let mut scaled = Self {
            rows: permuted,
            position,
            source,
            sigma,
            factor: vec![0.0; edges],
            rhs: vec![0.0; n],
            x: vec![1.0; n],
        };
        scaled.rescale();
        scaled
    }

    /// Recomputes factors and scaled sources for the current `sigma` and resets `x` to 1.
    fn rescale(&mut self) {
        for k in 0..self.sigma.len() {
            let sigma_k = self.sigma[k];
            for e in self.rows.row(k) {
                self.factor[e] =
                    (self.rows.logw[e] + self.sigma[self.rows.col[e] as usize] - sigma_k).exp();
            }
            self.rhs[k] = (self.source[k] - sigma_k).exp();
        }
        self.x.iter_mut().for_each(|x| *x = 1.0);
    }

    /// Folds the current `x` into `sigma` and rescales.
    fn reanchor(&mut self) {
        for (sigma, &x) in self.sigma.iter_mut().zip(&self.x) {
            if x > 0.0 && x.is_finite() {
                *sigma += x.ln();
            }
        }
        self.rescale();
    }

    /// The spectral estimate of the soft adjacency, in this direction's numbering (a
    /// permutation, so the same spectrum), with a budget of [`SPECTRAL_WORK`] multiply-adds.
    fn spectral(&self, edges: usize, max_iterations: usize) -> Spectral {
        let n = self.x.len();
        let budget = (SPECTRAL_WORK / (edges + n).max(1))
            .clamp(50, 2000)
            .min(max_iterations);
        if self
            .rows
            .logw
            .iter()
            .all(|w| w.abs() <= UNSCALED_LOG_WEIGHT)
        {
            let weight: Vec<f64> = self.rows.logw.iter().map(|w| w.exp()).collect();
            spectral_radius(
                &ScaledRows {
                    rows: &self.rows,
                    factor: &weight,
                },
                budget,
                1e-9,
            )
        } else {
            spectral_radius(
                &ScaledRows {
                    rows: &self.rows,
                    factor: &self.factor,
                },
                budget,
                1e-9,
            )
        }
    }

    /// `ln m(s)` of state `s` (original numbering).
    fn log_mass(&self, s: usize) -> f64 {
        let k = self.position[s] as usize;
        if self.x[k] > 0.0 {
            self.sigma[k] + self.x[k].ln()
        } else {
            f64::NEG_INFINITY
        }
    }

    /// Gauss–Seidel sweeps until the estimated remaining relative error is below the tolerance.
    /// `rate` is a known bound on the contraction (0 if none); `rho` is only reported.
    fn iterate(
        &mut self,
        options: &ExactOptions,
        rate: f64,
        rho: f64,
        method: &'static str,
    ) -> Result<()> {
        let mut previous = f64::NAN;
        let mut checkpoint = f64::INFINITY;
        let mut stalled = 0;
        let mut delta = f64::INFINITY;
        for sweep in 1..=options.max_iterations {
            delta = 0.0;
            let mut largest = 0.0f64;
            for s in 0..self.x.len() {
                let mut acc = self.rhs[s];
                for e in self.rows.row(s) {
                    acc += self.factor[e] * self.x[self.rows.col[e] as usize];
                }
                let old = self.x[s];
                let change = (acc - old).abs();
                if change > 0.0 {
                    delta = delta.max(change / acc.abs().max(old.abs()));
                }
                self.x[s] = acc;
                largest = largest.max(acc);
            }
            if !largest.is_finite() || delta.is_nan() {
                return Err(divergent(
                    rho,
                    format!("{method}: the masses overflowed in sweep {sweep}"),
                ));
            }
            // Remaining error of a geometric tail with ratio r: delta * r / (1 - r).
            let observed = if delta > NOISE && previous > 0.0 {
                delta / previous
            } else {
                0.0
            };
            let r = rate.max(observed).clamp(0.0, 1.0 - 1e-9);
            if delta <= NOISE || delta * (r / (1.0 - r)).max(1.0) <= options.tolerance {
                return Ok(());
            }
            previous = delta;
            if largest > RESCALE_ABOVE {
                self.reanchor();
            }
            if sweep % CHECK_EVERY == 0 {
                stalled = if delta > 1e-6 && delta >= 0.999 * checkpoint {
                    stalled + 1
                } else {
                    0
                };
                if stalled >= 3 {
                    return Err(divergent(
                        rho,
                        format!(
                            "{method}: the masses keep growing (relative change {delta:e} per sweep after {sweep} sweeps)"
                        ),
                    ));
                }
                checkpoint = delta;
            }
        }
        Err(Error::NotConverged {
            method,
            iterations: options.max_iterations,
            last_change: delta,
        })
    }
}
