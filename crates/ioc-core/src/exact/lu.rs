//! The dense exact method: one in-place LU factorisation of the soft adjacency system, refined
//! against the graph.

use std::collections::HashMap;
use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::perm::PermRef;
use faer::{MatMut, MatRef, Par, Spec};
use rayon::prelude::*;

use super::spectral::{Rows, Spectral, spectral_radius};
use super::{
    CostCache, ExactOptions, ExactSolution, FxBuild, Reachable, add_features, co_reachable,
    compact, divergent, enumerate, finish, unreachable, validate,
};
use crate::error::{Error, Result};
use crate::graph::{ActionId, Successors, Transition, TransitionFeatures};
use crate::numerics::log_add_exp;

/// Largest number of power-iteration products the dense method spends on its spectral-radius
/// estimate (each one reads the whole matrix), and the relative accuracy it aims for (the
/// estimate only reports `rho` and catches divergence early; the solve decides).
const DENSE_POWER_ITERATIONS: usize = 100;
const DENSE_SPECTRAL_TOLERANCE: f64 = 1e-6;

/// Scaled masses `x~` below this have underflowed or lost precision (a subnormal keeps fewer
/// digits): their soft values are recomputed in log space (`System::repair_tiny_masses`).
const TINY_MASS: f64 = 1e-290;

/// Most refinement passes (each gains up to ~16 digits on the smallest masses).
const MAX_REFINEMENTS: usize = 4;

/// Assumed bound on the error reduction of one refinement pass, `eps * cond`, with the
/// condition number of `I - A'` taken as `1000 n / (1 - rho)` (a thousandfold margin over the
/// `n / (1 - rho)` of a row-stochastic-like M-matrix), kept within `[1e-12, 1e-2]`.
fn refinement_contraction(n: usize, rho: f64) -> f64 {
    let gap = (1.0 - rho).max(1e-9);
    (1e3 * n as f64 * f64::EPSILON / gap).clamp(1e-12, 1e-2)
}

/// Exact inference by a dense direct solve (eq. 4.6), for graphs with up to a few ten thousand
/// relevant states; `G::State` values are enumerated breadth-first from the start.
///
/// Steps, with `n` relevant states:
/// 1. enumerate the reachable states (`O(edges)`, sequential) and keep those that can reach a
///    goal; fail with [`Error::GoalUnreachable`] if the start cannot;
/// 2. fill one `n x n` column-major matrix straight from [`Successors::successors`] (in
///    parallel, one column per state, no edge list): the log soft adjacency
///    `ln A(s, t) = ln sum_a exp(-cost(s, a)) p(t | s, a)`;
/// 3. compute hard distances `d(s)` from the start on it (`O(n^2)` Dijkstra, negative
///    lengths clamped to 0) and overwrite it, in place, with `K = (I - A')^T` where
///    `A' = D A D^{-1}`, `D = diag(e^{-d})`: a similarity transform, so `A'` has the spectrum of
///    `A` but entries at most 1, and the solutions below stay in floating-point range;
/// 4. estimate `rho(A)` (strongly connected components, then power iteration with
///    Collatz–Wielandt bounds on each, to 1e-6 relative and at most 100 products per
///    component) and fail with [`Error::Divergent`] if it is `>= 1`;
/// 5. factor `K` in place (faer partial-pivoting LU, all rayon threads) and solve
///    `K^T x~ = e^{d* - d} e_goals` and `K y~ = e_start` (`d*` the nearest goal's hard distance),
///    so that `h_soft = -ln x~ - d + d*` and `d_soft = d - ln y~`;
/// 6. refine both solutions iteratively, with residuals recomputed from the graph in one
///    parallel pass over the transitions per step, until the largest relative correction times
///    an assumed bound on the error reduction per step (`1000 n eps / (1 - rho)`, at least
///    1e-12) is below `options.tolerance` (usually one pass, at most 4). The LU solve alone is
///    only normwise accurate, so masses far below the largest (states whose paths cost ~30
///    nats more than the best) would be inaccurate; refinement makes every mass accurate to
///    about `1e-15` relative (`I - A` is an M-matrix, well conditioned entrywise). The first
///    pass also sums the expected features (they need the masses only normwise, which the LU
///    solve already gives);
/// 7. fail with [`Error::Divergent`] if a mass is non-finite or negative (a nonnegative
///    solution exists iff `rho < 1`);
/// 8. recompute, by log-space backups, `h_soft` of the states whose scaled mass `x~` is below
///    `1e-290` (their best path through the start costs ~670 nats more than the best overall:
///    `x~` underflowed to 0, which read as `h_soft = inf`, or lost digits as a subnormal).
///
/// Memory: the matrix (`8 n^2` bytes; 3.2 GB for `n = 20,000`), factored in place, plus
/// `O(n^2 / 8)` bytes of predecessor bits during enumeration (freed before the matrix is
/// allocated) and `O(64 n)` during refinement. Time: `2/3 n^3` flops for the factorisation,
/// `O(n^2)` per solve and `O(edges)` per pass over the transitions (fill and refinement).
///
/// Range: masses are scaled by the hard distance from the start, so `log Z` may exceed
/// `-d*` (minus the hard start-goal distance; the gap is the "entropy" of the near-optimal
/// paths) by at most ~700 nats; beyond that the method fails with [`Error::NonFinite`] rather
/// than return a wrong number. [`sparse`](super::sparse) has no such limit.
///
/// Fails with [`Error::TooLarge`] beyond `options.max_states` reachable states or if the matrix
/// cannot be allocated, [`Error::NonFinite`] on a non-finite cost or out-of-range masses, and
/// [`Error::InvalidParameter`] on a bad `theta` or options.
pub fn dense<G>(graph: &G, theta: &[f64], options: &ExactOptions) -> Result<ExactSolution<G::State>>
where
    G: Successors + TransitionFeatures + Sync,
{
    let started = Instant::now();
    validate(graph, theta, options)?;

    // 1. Reachable states that can reach a goal.
    let (reach, kept, position) = relevant_states(graph, options.max_states)?;
    let n = kept.len();
    let goal: Vec<bool> = kept.iter().map(|&i| reach.goal[i as usize]).collect();
    let mut system = System {
        graph,
        theta,
        states: &reach.states,
        index: &reach.index,
        kept: &kept,
        position: &position,
        goal: &goal,
        d: Vec::new(),
    };

    // 2-3. The log soft adjacency, hard distances, then K = (I - A')^T in place.
    let mut matrix = system.log_adjacency()?;
    system.d = dijkstra_dense(&matrix);
    if let Some(i) = system.d.iter().position(|x| !x.is_finite()) {
        return Err(Error::NonFinite {
            what: format!(
                "state {:?} was reachable when enumerated but not when the matrix was filled (successors changed between calls)",
                reach.states[kept[i] as usize]
            ),
        });
    }
    scale_in_place(&mut matrix, &system.d);

    // 4. Spectral radius of A' (goals are sinks, so they do not matter).
    let spectral = spectral_radius(
        &DenseRows::new(&matrix, &system.d),
        options.max_iterations.min(DENSE_POWER_ITERATIONS),
        DENSE_SPECTRAL_TOLERANCE,
    );
    if spectral.divergent() {
        return Err(divergent(
            spectral.estimate.max(spectral.lower),
            format!(
                "power iteration on the soft adjacency of the {n} states between start and goal"
            ),
        ));
    }

    // 5-7. Factor, solve, refine, check.
    let masses = system.solve_refined(Factored::new(matrix, n), &spectral, options)?;
    let Masses { x, y, features } = masses;
    let d = &system.d;
    let d_star = system.nearest_goal();
    let mut h_soft: Vec<f64> = (0..n)
        .map(|i| {
            if goal[i] {
                0.0
            } else {
                soft_value(x[i]) - d[i] + d_star
            }
        })
        .collect();
    system.repair_tiny_masses(&x, &mut h_soft, options)?;
    let d_soft: Vec<f64> = (0..n).map(|i| d[i] + soft_value(y[i])).collect();
    let states: Vec<G::State> = kept.iter().map(|&i| reach.states[i as usize]).collect();
    let rho = spectral.estimate.min(1.0 - f64::EPSILON);
    let mut solution = ExactSolution::new(states, -h_soft[0], h_soft, d_soft, rho);
    // Normally the refinement pass has summed the expected features already.
    let missing = options.expected_features && features.is_none();
    if options.expected_features {
        solution.expected_features = features;
    }
    finish(
        graph,
        theta,
        missing,
        solution,
        &goal,
        reach.transitions,
        started,
    )
}

/// The reachable states, the relevant ones among them (old indices) and every state's new
/// index (`u32::MAX` if not relevant).
type Relevant<S> = (Reachable<S>, Vec<u32>, Vec<u32>);

/// Sweeps of the bit-parallel co-reachability search before it falls back to a reverse
/// breadth-first search.
const COREACH_SWEEPS: usize = 8;

/// The reachable states (breadth-first), which of them can reach a goal, and the relevant
/// ones with their new indices.
///
/// Successor sets are kept as bit rows (`O(n^2 / 8)` bytes, freed on return; row `s` is
/// written while `s` is expanded, so the writes stay local). A state can reach a goal iff its
/// row meets the set of states known to, which sweeps in reverse breadth-first order settle in
/// one or two rounds on dense graphs (`O(n^2 / 64)` word operations each); after
/// [`COREACH_SWEEPS`] rounds the rows are transposed for an exact reverse search.
fn relevant_states<G: Successors>(graph: &G, max_states: usize) -> Result<Relevant<G::State>> {
    let mut succ: Vec<Vec<u64>> = Vec::new();
    let reach = enumerate(graph, max_states, |from, _, _, to| {
        let from = from as usize;
        if succ.len() <= from {
            succ.resize_with(from + 1, Vec::new);
        }
        let row = &mut succ[from];
        let word = to as usize / 64;
        if row.len() <= word {
            row.resize(word + 1, 0);
        }
        row[word] |= 1u64 << (to % 64);
        Ok(())
    })?;
    let n = reach.states.len();
    succ.resize_with(n, Vec::new);
    let mut known = vec![0u64; n.div_ceil(64)];
    for (i, _) in reach.goal.iter().enumerate().filter(|(_, g)| **g) {
        known[i / 64] |= 1u64 << (i % 64);
    }
    let mut settled = false;
    for _ in 0..COREACH_SWEEPS {
        let mut changed = false;
        for s in (0..n).rev() {
            if known[s / 64] >> (s % 64) & 1 == 0
                && succ[s].iter().zip(&known).any(|(row, k)| row & k != 0)
            {
                known[s / 64] |= 1u64 << (s % 64);
                changed = true;
            }
        }
        if !changed {
            settled = true;
            break;
        }
    }
    let relevant = if settled {
        (0..n).map(|s| known[s / 64] >> (s % 64) & 1 == 1).collect()
    } else {
        let mut pred: Vec<Vec<u32>> = vec![Vec::new(); n];
        for (s, row) in succ.iter().enumerate() {
            for (w, &word) in row.iter().enumerate() {
                let mut bits = word;
                while bits != 0 {
                    pred[w * 64 + bits.trailing_zeros() as usize].push(s as u32);
                    bits &= bits - 1;
                }
            }
        }
        drop(succ);
        co_reachable(&reach.goal, |t, visit| {
            for &s in &pred[t] {
                visit(s as usize);
            }
        })
    };
    if !relevant[0] {
        return Err(unreachable(&reach.states[0]));
    }
    let (kept, position) = compact(&relevant);
    Ok((reach, kept, position))
}

/// Overwrites `ln A` (column `j` = row `j` of `ln A`) with `K = (I - A')^T`,
/// `A'(s, t) = A(s, t) e^{d(t) - d(s)}`.
fn scale_in_place(matrix: &mut [f64], d: &[f64]) {
    let n = d.len();
    matrix
        .par_chunks_mut(n)
        .enumerate()
        .for_each(|(j, column)| {
            let dj = d[j];
            for (i, cell) in column.iter_mut().enumerate() {
                let a = if *cell == f64::NEG_INFINITY {
                    0.0
                } else {
                    (*cell + d[i] - dj).exp()
                };
                *cell = if i == j { 1.0 - a } else { -a };
            }
        });
}

/// Scaled masses, and the expected features summed from them if a refinement pass did so.
struct Masses {
    x: Vec<f64>,
    y: Vec<f64>,
    features: Option<Vec<f64>>,
}

/// The LU factors of `K` (in place of `K`), ready to solve with.
struct Factored {
    n: usize,
    lu: Vec<f64>,
    perm: Vec<usize>,
    perm_inv: Vec<usize>,
    par: Par,
    scratch: MemBuffer,
}

impl Factored {
    /// Factors the column-major `n x n` matrix in place.
    fn new(mut lu: Vec<f64>, n: usize) -> Self {
        let par = Par::rayon(0);
        let mut scratch = MemBuffer::new(
            factor::lu_in_place_scratch::<usize, f64>(n, n, par, Spec::default())
                .or(solve::solve_in_place_scratch::<usize, f64>(n, 1, par))
                .or(solve::solve_transpose_in_place_scratch::<usize, f64>(
                    n, 1, par,
                )),
        );
        let mut perm = vec![0; n];
        let mut perm_inv = vec![0; n];
        let _ = factor::lu_in_place(
            MatMut::from_column_major_slice_mut(&mut lu, n, n),
            &mut perm,
            &mut perm_inv,
            par,
            MemStack::new(&mut scratch),
            Spec::default(),
        );
        Self {
            n,
            lu,
            perm,
            perm_inv,
            par,
            scratch,
        }
    }

    /// `v <- K^{-1} v` (`transpose`: `K^{-T}`).
    fn solve(&mut self, v: &mut [f64], transpose: bool) {
        let n = self.n;
        let perm = PermRef::new_checked(&self.perm, &self.perm_inv, n);
        let stack = MemStack::new(&mut self.scratch);
        let lu = MatRef::from_column_major_slice(&self.lu, n, n);
        let rhs = MatMut::from_column_major_slice_mut(v, n, 1);
        if transpose {
            solve::solve_transpose_in_place(lu, lu, perm, rhs, self.par, stack);
        } else {
            solve::solve_in_place(lu, lu, perm, rhs, self.par, stack);
        }
    }
}

/// `v += correction`; returns the largest relative change `|correction_i| / |v_i|` and the
/// normwise one `max |correction| / max |v|`.
fn apply_correction(v: &mut [f64], correction: &[f64]) -> (f64, f64) {
    let mut change = 0.0f64;
    let (mut largest_c, mut largest_v) = (0.0f64, 0.0f64);
    for (vi, &c) in v.iter_mut().zip(correction) {
        *vi += c;
        largest_c = largest_c.max(c.abs());
        largest_v = largest_v.max(vi.abs());
        if c != 0.0 {
            change = change.max(c.abs() / vi.abs());
        }
    }
    (change, largest_c / largest_v)
}

/// The scaled system `(I - A') x = bx`, `(I - A')^T y = by` over the relevant states, read
/// from the graph.
struct System<'a, G: Successors> {
    graph: &'a G,
    theta: &'a [f64],
    states: &'a [G::State],
    index: &'a HashMap<G::State, u32, FxBuild>,
    kept: &'a [u32],
    position: &'a [u32],
    goal: &'a [bool],
    /// Hard distances from the start (the scaling), once known.
    d: Vec<f64>,
}

/// What one pass over the transitions computes: `sum_t A'(s, t) x(t)` for each row `s`,
/// `sum_s A'(s, t) y(s)` for each column `t`, and optionally `sum A'(s, t) y(s) x(t) f(s, a)`.
struct PassSums {
    rows: Vec<f64>,
    columns: Vec<f64>,
    features: Option<Vec<f64>>,
}

impl<G: Successors + TransitionFeatures + Sync> System<'_, G> {
    /// The `n x n` column-major matrix of `ln A` (column `s` is row `s` of `ln A`), filled in
    /// parallel straight from `successors`. Fails with [`Error::TooLarge`] if it cannot be
    /// allocated.
    fn log_adjacency(&self) -> Result<Vec<f64>> {
        let n = self.kept.len();
        let too_large = || Error::TooLarge {
            limit: n.saturating_sub(1),
        };
        let cells = n.checked_mul(n).ok_or_else(too_large)?;
        let mut matrix: Vec<f64> = Vec::new();
        matrix.try_reserve_exact(cells).map_err(|_| too_large())?;
        matrix.par_extend(rayon::iter::repeat_n(f64::NEG_INFINITY, cells));
        matrix.par_chunks_mut(n).enumerate().try_for_each_init(
            Vec::new,
            |buf, (j, column)| -> Result<()> {
                if self.goal[j] {
                    return Ok(());
                }
                let s = self.states[self.kept[j] as usize];
                buf.clear();
                self.graph.successors(&s, buf);
                let mut cache = CostCache::new();
                for tr in buf.iter() {
                    if let Some(i) = self.relevant_index(tr) {
                        let lw = cache.log_weight(self.graph, &s, tr, self.theta)?;
                        let cell = &mut column[i];
                        *cell = if *cell == f64::NEG_INFINITY {
                            lw
                        } else {
                            log_add_exp(*cell, lw)
                        };
                    }
                }
                Ok(())
            },
        )?;
        Ok(matrix)
    }

    /// The relevant index of a transition's target, if it has one (and positive probability).
    #[inline]
    fn relevant_index(&self, tr: &Transition<G::State>) -> Option<usize> {
        if tr.log_prob == f64::NEG_INFINITY {
            return None;
        }
        let &t = self.index.get(&tr.next)?;
        let i = self.position[t as usize];
        (i != u32::MAX).then_some(i as usize)
    }

    /// Recomputes `h_soft` of the states whose scaled mass `x~` is below [`TINY_MASS`] (their
    /// best path through the start costs ~670 nats more than the best path overall, so `x~`
    /// has underflowed or lost its precision) by log-space Gauss–Seidel backups
    /// `h(s) = -ln sum_t A(s, t) e^{-h(t)}` over those states, the others' values fixed. Started
    /// from `+inf`, the backups increase every mass monotonically to the least fixed point
    /// (the soft values; `rho < 1` was checked). Fails with [`Error::NotConverged`] after
    /// `options.max_iterations` sweeps.
    fn repair_tiny_masses(
        &self,
        x: &[f64],
        h_soft: &mut [f64],
        options: &ExactOptions,
    ) -> Result<()> {
        let bad: Vec<usize> = (0..x.len())
            .filter(|&i| {
                !self.goal[i] && x[i].partial_cmp(&TINY_MASS) != Some(std::cmp::Ordering::Greater)
            })
            .collect();
        if bad.is_empty() {
            return Ok(());
        }
        // Each bad state's row of the log soft adjacency: (target, ln A(s, t)).
        let mut rows: Vec<Vec<(usize, f64)>> = Vec::with_capacity(bad.len());
        let mut buf = Vec::new();
        for &i in &bad {
            let s = self.states[self.kept[i] as usize];
            buf.clear();
            self.graph.successors(&s, &mut buf);
            let mut cache = CostCache::new();
            let mut row = Vec::with_capacity(buf.len());
            for tr in &buf {
                if let Some(j) = self.relevant_index(tr) {
                    row.push((j, cache.log_weight(self.graph, &s, tr, self.theta)?));
                }
            }
            rows.push(row);
            h_soft[i] = f64::INFINITY;
        }
        let mut terms = Vec::new();
        let mut last_change = f64::INFINITY;
        for _ in 0..options.max_iterations {
            let mut change: f64 = 0.0;
            for (&i, row) in bad.iter().zip(&rows) {
                terms.clear();
                terms.extend(row.iter().map(|&(j, lw)| lw - h_soft[j]));
                let new = -crate::numerics::log_sum_exp(&terms);
                let old = h_soft[i];
                change = change.max(if new.to_bits() == old.to_bits() {
                    0.0
                } else if old.is_infinite() || new.is_infinite() {
                    f64::INFINITY
                } else {
                    (new - old).abs()
                });
                h_soft[i] = new;
            }
            last_change = change;
            if change <= options.tolerance {
                return Ok(());
            }
        }
        Err(Error::NotConverged {
            method: "dense (log-space repair of underflowed soft values)",
            iterations: options.max_iterations,
            last_change,
        })
    }

    /// `d*`, the hard distance of the nearest goal.
    fn nearest_goal(&self) -> f64 {
        (0..self.d.len())
            .filter(|&i| self.goal[i])
            .map(|i| self.d[i])
            .fold(f64::INFINITY, f64::min)
    }

    /// Solves for the scaled masses `x~` and `y~` with the factors and refines them against
    /// the graph; fails on non-finite or negative masses.
    fn solve_refined(
        &self,
        mut factored: Factored,
        spectral: &Spectral,
        options: &ExactOptions,
    ) -> Result<Masses> {
        let n = self.d.len();
        let d_star = self.nearest_goal();
        let bx: Vec<f64> = (0..n)
            .map(|i| {
                if self.goal[i] {
                    (d_star - self.d[i]).exp()
                } else {
                    0.0
                }
            })
            .collect();
        let mut by = vec![0.0; n];
        by[0] = 1.0;
        let mut x = bx.clone();
        factored.solve(&mut x, true);
        let mut y = by.clone();
        factored.solve(&mut y, false);
        let rho = spectral.estimate;
        if x.iter().chain(&y).any(|m| !m.is_finite()) {
            if spectral.upper < 1.0 {
                return Err(Error::NonFinite {
                    what: format!(
                        "exact::dense: the scaled masses leave the f64 range (log Z exceeds minus the hard start-goal distance by more than ~700 nats, rho <= {:.6}); use exact::sparse",
                        spectral.upper
                    ),
                });
            }
            return Err(divergent(
                rho,
                "the LU solve gave non-finite masses (singular system)".into(),
            ));
        }

        let bound = if spectral.upper < 1.0 {
            spectral.upper
        } else {
            rho
        };
        let contraction = refinement_contraction(n, bound);
        let mut refined = false;
        let mut features = None;
        let mut previous = f64::INFINITY;
        for step in 0..MAX_REFINEMENTS {
            // Expected features need the masses only normwise: the LU solution already serves.
            let want = options.expected_features && (step == 0 || features.is_none());
            let sums = self.pass(&x, &y, want)?;
            let mut rx: Vec<f64> = (0..n).map(|i| bx[i] - x[i] + sums.rows[i]).collect();
            let mut ry: Vec<f64> = (0..n).map(|i| by[i] - y[i] + sums.columns[i]).collect();
            factored.solve(&mut rx, true);
            factored.solve(&mut ry, false);
            let x0 = x[0];
            let (cx, nx) = apply_correction(&mut x, &rx);
            let (cy, ny) = apply_correction(&mut y, &ry);
            let (change, normwise) = (cx.max(cy), nx.max(ny));
            if let Some(f) = sums.features {
                // Summed from this pass's inputs, which were accurate to `normwise`.
                if normwise <= options.tolerance {
                    features = Some(f.iter().map(|v| v / x0).collect());
                }
            }
            if !change.is_finite() || change > previous {
                break;
            }
            previous = change;
            if change * contraction <= options.tolerance {
                refined = true;
                break;
            }
        }
        let noise = if refined { 0.0 } else { 1e-9 };
        check_masses(&x, "goal", rho, noise)?;
        check_masses(&y, "start", rho, noise)?;
        if x[0] <= 0.0 {
            return Err(divergent(
                rho,
                "the start's goal mass is not positive".into(),
            ));
        }
        Ok(Masses { x, y, features })
    }

    /// One parallel pass over the transitions of the relevant states (in fixed chunks reduced
    /// in a fixed order, so the sums do not depend on the thread count).
    fn pass(&self, x: &[f64], y: &[f64], with_features: bool) -> Result<PassSums> {
        let n = x.len();
        let k = if with_features {
            self.graph.num_features()
        } else {
            0
        };
        let chunk = (n / 64).max(256);
        let parts = (0..n.div_ceil(chunk))
            .into_par_iter()
            .map_init(
                || (Vec::new(), vec![0.0; k]),
                |(buf, f), c| -> Result<PassSums> {
                    let rows = c * chunk..((c + 1) * chunk).min(n);
                    let mut part = PassSums {
                        rows: vec![0.0; rows.len()],
                        columns: vec![0.0; n],
                        features: with_features.then(|| vec![0.0; k]),
                    };
                    for (offset, j) in rows.enumerate() {
                        if !self.goal[j] {
                            part.rows[offset] = self.row(j, x, y, buf, f, &mut part)?;
                        }
                    }
                    Ok(part)
                },
            )
            .collect::<Result<Vec<_>>>()?;
        let mut total = PassSums {
            rows: Vec::with_capacity(n),
            columns: vec![0.0; n],
            features: with_features.then(|| vec![0.0; k]),
        };
        for part in parts {
            total.rows.extend(part.rows);
            for (t, p) in total.columns.iter_mut().zip(part.columns) {
                *t += p;
            }
            if let (Some(t), Some(p)) = (&mut total.features, part.features) {
                for (a, b) in t.iter_mut().zip(p) {
                    *a += b;
                }
            }
        }
        Ok(total)
    }

    /// Row `j` of one pass: returns `sum_t A'(j, t) x(t)` and adds the column and feature sums
    /// into `part`.
    fn row(
        &self,
        j: usize,
        x: &[f64],
        y: &[f64],
        buf: &mut Vec<Transition<G::State>>,
        f: &mut [f64],
        part: &mut PassSums,
    ) -> Result<f64> {
        let s = self.states[self.kept[j] as usize];
        buf.clear();
        self.graph.successors(&s, buf);
        let mut cache = CostCache::new();
        let mut sum = 0.0;
        let mut current: Option<ActionId> = None;
        let mut weight = 0.0;
        for tr in buf.iter() {
            let Some(i) = self.relevant_index(tr) else {
                continue;
            };
            let a =
                (cache.log_weight(self.graph, &s, tr, self.theta)? + self.d[i] - self.d[j]).exp();
            sum += a * x[i];
            part.columns[i] += a * y[j];
            if let Some(acc) = &mut part.features {
                if current != Some(tr.action) {
                    if let Some(action) = current {
                        add_features(self.graph, &s, action, weight, f, acc);
                    }
                    current = Some(tr.action);
                    weight = 0.0;
                }
                // P(s, a, t) Z / x~(start) = y~(s) A'(s, t) x~(t).
                weight += y[j] * a * x[i];
            }
        }
        if let (Some(acc), Some(action)) = (&mut part.features, current) {
            add_features(self.graph, &s, action, weight, f, acc);
        }
        Ok(sum)
    }
}

/// `-ln m`; `+inf` at or below 0.
fn soft_value(mass: f64) -> f64 {
    if mass > 0.0 {
        -mass.ln()
    } else {
        f64::INFINITY
    }
}

/// Fails unless every mass is finite and none is negative beyond `noise` times the largest.
fn check_masses(masses: &[f64], which: &str, rho: f64, noise: f64) -> Result<()> {
    if let Some(i) = masses.iter().position(|m| !m.is_finite()) {
        return Err(divergent(
            rho,
            format!(
                "the LU solve for the {which} masses gave a non-finite value at state #{i} (singular system)"
            ),
        ));
    }
    let largest = masses.iter().fold(0.0f64, |a, m| a.max(m.abs()));
    let noise = noise * largest;
    if let Some((i, m)) = masses.iter().enumerate().find(|(_, m)| **m < -noise) {
        return Err(divergent(
            rho,
            format!(
                "the LU solve for the {which} masses gave a negative mass {m:e} at state #{i}, so no finite solution exists"
            ),
        ));
    }
    Ok(())
}

/// Hard shortest distances from state 0 over the lengths `max(0, -ln A(s, t))` stored
/// column-wise (`matrix[s * n + t] = ln A(s, t)`); `O(n^2)`, `+inf` if unreachable.
fn dijkstra_dense(matrix: &[f64]) -> Vec<f64> {
    let n = matrix.len().isqrt();
    let mut d = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    d[0] = 0.0;
    for _ in 0..n {
        let mut best = usize::MAX;
        let mut best_d = f64::INFINITY;
        for (i, (&di, &fin)) in d.iter().zip(&done).enumerate() {
            if !fin && di < best_d {
                best = i;
                best_d = di;
            }
        }
        if best == usize::MAX {
            break;
        }
        done[best] = true;
        for (di, &lw) in d.iter_mut().zip(&matrix[best * n..(best + 1) * n]) {
            let candidate = best_d + (-lw).max(0.0);
            if candidate < *di {
                *di = candidate;
            }
        }
    }
    d
}

/// Spread of hard distances up to which the dense spectral estimate runs in the basis of `A`
/// itself (scaling by `e^{-d}` and `e^{d}` stays in range).
const UNSCALED_SPREAD: f64 = 600.0;

/// The rows of `A'` read from `K = (I - A')^T`, stored column-major: row `j` of `A'` is
/// `e_j - K[:, j]`. With `basis`, products are taken with `A = D^{-1} A' D`
/// (`D = diag(e^{-d})`) instead: the same spectrum, but the Perron vector of `A'` is scaled by
/// `e^{-d}`, which spreads it over many orders of magnitude on graphs with long paths and slows
/// the power iteration down, while `A`'s usually is not.
struct DenseRows<'a> {
    matrix: &'a [f64],
    n: usize,
    /// `(e^{-d}, e^{d})`, when the spread of `d` allows.
    basis: Option<(Vec<f64>, Vec<f64>)>,
}

impl<'a> DenseRows<'a> {
    fn new(matrix: &'a [f64], d: &[f64]) -> Self {
        let spread = d.iter().fold(0.0f64, |a, &x| a.max(x));
        let basis = (spread <= UNSCALED_SPREAD).then(|| {
            (
                d.iter().map(|x| (-x).exp()).collect(),
                d.iter().map(|x| x.exp()).collect(),
            )
        });
        Self {
            matrix,
            n: d.len(),
            basis,
        }
    }

    fn column(&self, j: usize) -> &[f64] {
        &self.matrix[j * self.n..(j + 1) * self.n]
    }
}

impl Rows for DenseRows<'_> {
    fn len(&self) -> usize {
        self.n
    }
    fn slots(&self, _s: usize) -> usize {
        self.n
    }
    fn entry(&self, j: usize, i: usize) -> Option<usize> {
        let k = self.matrix[j * self.n + i];
        let nonzero = if i == j { 1.0 - k != 0.0 } else { k != 0.0 };
        nonzero.then_some(i)
    }
    fn row_dot(&self, j: usize, v: &[f64]) -> f64 {
        match &self.basis {
            None => v[j] - fast_dot(self.column(j), v),
            Some((down, up)) => {
                let scaled: Vec<f64> = v.iter().zip(down).map(|(x, s)| x * s).collect();
                up[j] * (scaled[j] - fast_dot(self.column(j), &scaled))
            }
        }
    }
    fn product(&self, component: &[u32], v: &[f64], w: &mut [f64], parallel: bool) {
        let (u, up) = match &self.basis {
            None => (v.to_vec(), None),
            Some((down, up)) => (v.iter().zip(down).map(|(x, s)| x * s).collect(), Some(up)),
        };
        let row = |s: u32| {
            let j = s as usize;
            let a = u[j] - fast_dot(self.column(j), &u);
            up.map_or(a, |up| up[j] * a)
        };
        if parallel {
            w.par_iter_mut()
                .zip(component.par_iter())
                .for_each(|(wi, &s)| *wi = row(s));
        } else {
            for (wi, &s) in w.iter_mut().zip(component) {
                *wi = row(s);
            }
        }
    }
}

/// A dot product with eight independent accumulators, so that it vectorises.
fn fast_dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca
        .remainder()
        .iter()
        .zip(cb.remainder())
        .map(|(x, y)| x * y)
        .sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}
