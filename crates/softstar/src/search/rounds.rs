//! Rounds of explore-and-sweep mode on a compact copy of the explored subgraph.
//!
//! A round visits every expanded state several times (push sweeps forward, bound sweeps
//! backward). Visiting them through the search's own arrays — indexed by state id, with the
//! sweep order a permutation of the ids — costs a cache miss per array per edge on large
//! graphs (about 90 ns per edge on a 10^6-state grid). So each round first lays the explored
//! subgraph out in sweep order: rows are the expanded states by decreasing reached mass,
//! columns their successors' positions (frontier and target states after the rows), and every
//! per-state quantity a sweep touches lives in a dense array indexed by position. Edge weights
//! are read in place (each row's edges are contiguous). The layout costs one pass over the
//! edges; the sweeps then read memory almost sequentially.

use super::{Direction, Error, Result, Search, UNEXPANDED, log_add_exp, log_change, row_backup};

const NONE: u32 = u32::MAX;

/// A target's scale is re-anchored when a push would exceed it by this many nats, so linear
/// values stay far from overflow.
const REANCHOR: f64 = 300.0;

/// See [`Search::push_rounds`].
const ROUND_PUSH_TOL: f64 = 1e-3;

/// Buffers of one round, kept between rounds so a round allocates nothing once warm.
#[derive(Default)]
pub(super) struct RoundScratch {
    /// State id -> position, or [`NONE`].
    pos: Vec<u32>,
    /// Position -> state id (rows first).
    pos_id: Vec<u32>,
    /// Per row: `(first edge, end edge, first column)`.
    rows: Vec<(usize, usize, usize)>,
    /// Column position of each edge of each row, row by row.
    col: Vec<u32>,
    /// Per position: whether a push there counts as arrival, and whether it ends the path.
    target: Vec<bool>,
    /// Per position: scale `ln(settled + residual)` at the start of the round; residual,
    /// mass pushed and mass arrived, all relative to `e^{sigma}`.
    sigma: Vec<f64>,
    rho: Vec<f64>,
    pushed: Vec<f64>,
    arrived: Vec<f64>,
    /// Per position: `ln U` (`-h_hat`, or `0` at a terminal target) and `ln low`.
    up: Vec<f64>,
    low: Vec<f64>,
}

impl<D: Direction> Search<'_, D> {
    /// Lays the explored subgraph out in the current `order` (see the module docs).
    fn lay_out(&mut self, sc: &mut RoundScratch) {
        let n = self.states.len();
        let terminal = self.dir.target_is_terminal();
        sc.pos.clear();
        sc.pos.resize(n, NONE);
        sc.pos_id.clear();
        for &id in &self.order {
            sc.pos[id as usize] = sc.pos_id.len() as u32;
            sc.pos_id.push(id);
        }
        sc.rows.clear();
        sc.col.clear();
        for &id in &self.order {
            let i = id as usize;
            let lo = self.edge_start[i] as usize;
            let hi = lo + self.edge_len[i] as usize;
            sc.rows.push((lo, hi, sc.col.len()));
            for &t in &self.e_target[lo..hi] {
                let t = t as usize;
                if sc.pos[t] == NONE {
                    sc.pos[t] = sc.pos_id.len() as u32;
                    sc.pos_id.push(t as u32);
                }
                sc.col.push(sc.pos[t]);
            }
        }
        let p = sc.pos_id.len();
        for v in [&mut sc.sigma, &mut sc.rho, &mut sc.up, &mut sc.low] {
            v.clear();
        }
        sc.target.clear();
        let rows = sc.rows.len();
        for (q, &id) in sc.pos_id.iter().enumerate() {
            let i = id as usize;
            if q < rows {
                let sigma = log_add_exp(self.settled[i], self.resid[i]);
                sc.sigma.push(sigma);
                sc.rho.push(if self.resid[i] == f64::NEG_INFINITY {
                    0.0
                } else {
                    (self.resid[i] - sigma).exp()
                });
            } else {
                // Frontier and target columns only receive mass in a round: their scale is
                // anchored by the first push (`-inf` until then) and what arrives is added to
                // their residual in `write_back`. This keeps the layout free of transcendental
                // functions on the frontier, which is many times larger than the explored set.
                sc.sigma.push(f64::NEG_INFINITY);
                sc.rho.push(0.0);
            }
            sc.target.push(self.target[i]);
            sc.up.push(if self.target[i] && terminal {
                0.0
            } else {
                -self.h_hat[i]
            });
            sc.low.push(self.h_low[i]);
        }
        sc.pushed.clear();
        sc.pushed.resize(p, 0.0);
        sc.arrived.clear();
        sc.arrived.resize(p, 0.0);
    }

    /// One round: `push_sweeps` Gauss–Seidel push sweeps (linear space: a push is one `exp`
    /// and a multiply-add) move the residual held by expanded states on, to targets and to the
    /// frontier, then `back_sweeps` sweeps in reverse order tighten both ends of the bound
    /// (as [`Search::refresh_bounds`]), then everything is written back and the queue
    /// re-prioritised.
    pub(super) fn round_compact(&mut self, push_sweeps: usize, back_sweeps: usize) -> Result<()> {
        let mut sc = std::mem::take(&mut self.round_scratch);
        self.lay_out(&mut sc);
        let outcome = self.push_rounds(&mut sc, push_sweeps);
        if outcome.is_ok() {
            self.back_compact(&mut sc, back_sweeps);
        }
        self.write_back(&sc);
        self.round_scratch = sc;
        self.relaxations_at_refresh = self.relaxations;
        // Only expanded states' bounds moved, and in sweep mode none of them is queued: the
        // queue's priorities (frontier states, raised in `write_back`) are already current.
        for &id in &self.order {
            let i = id as usize;
            self.log_gap[i] = Self::gap(self.h_hat[i], self.h_low[i]);
        }
        debug_assert!(self.sweep_mode);
        outcome
    }

    /// Up to `sweeps` push sweeps, stopping once a sweep pushed no row's residual above
    /// [`ROUND_PUSH_TOL`]` * epsilon` of the mass that had reached it. What is left stays as
    /// residual of expanded states, which the bound counts (so any number of sweeps is
    /// sound); were it to matter, the interior would dominate the bound's width and the next
    /// round would come at once. On the character process the second sweep already moves
    /// only ~1e-6 of a row's mass and the third ~1e-12, where grids need all four.
    fn push_rounds(&mut self, sc: &mut RoundScratch, sweeps: usize) -> Result<()> {
        let tol = ROUND_PUSH_TOL * self.cfg.epsilon;
        for _ in 0..sweeps {
            if self.push_compact(sc, 1)? <= tol {
                break;
            }
        }
        Ok(())
    }

    /// `sweeps` push sweeps; returns the largest residual the last sweep pushed from a row,
    /// relative to the mass that had reached that row when the round began.
    fn push_compact(&mut self, sc: &mut RoundScratch, sweeps: usize) -> Result<f64> {
        let terminal = self.dir.target_is_terminal();
        let mut worst = 0.0f64;
        for _ in 0..sweeps {
            worst = 0.0;
            for k in 0..sc.rows.len() {
                let a = std::mem::replace(&mut sc.rho[k], 0.0);
                if a == 0.0 {
                    continue;
                }
                worst = worst.max(a);
                let level = sc.sigma[k] + a.ln();
                if level > self.cfg.divergence_log_mass {
                    return Err(Error::Divergent {
                        log_mass: level,
                        state: format!("{:?}", self.states[sc.pos_id[k] as usize]),
                    });
                }
                sc.pushed[k] += a;
                let (lo, hi, c0) = sc.rows[k];
                let scale = self.edge_scale[sc.pos_id[k] as usize];
                let log_encoded = scale.is_nan();
                let base = sc.sigma[k] + if log_encoded { 0.0 } else { scale };
                for (e, &q) in (lo..hi).zip(&sc.col[c0..c0 + (hi - lo)]) {
                    let q = q as usize;
                    // Linear weights are <= 1, so only the scale gap can overflow; log-encoded
                    // weights carry their own logarithm.
                    let log_w = if log_encoded { self.e_w[e] } else { 0.0 };
                    if sc.sigma[q] == f64::NEG_INFINITY {
                        // First mass ever to reach this state: anchor its scale here.
                        sc.sigma[q] = base + log_w;
                    }
                    let mut x = base - sc.sigma[q] + log_w;
                    if x > REANCHOR {
                        let shrink = (-x).exp();
                        sc.sigma[q] += x;
                        sc.rho[q] *= shrink;
                        sc.pushed[q] *= shrink;
                        sc.arrived[q] *= shrink;
                        x = 0.0;
                    }
                    let v = if log_encoded {
                        a * x.exp()
                    } else {
                        a * x.exp() * self.e_w[e]
                    };
                    if sc.target[q] {
                        sc.arrived[q] += v;
                        if terminal {
                            continue;
                        }
                    }
                    sc.rho[q] += v;
                }
                self.relaxations += (hi - lo) as u64;
            }
        }
        Ok(worst)
    }

    /// Backward sweeps over the rows in reverse order: `U(s) = [s target] + sum_t A U(t)` and
    /// the same for `low`, kept only where they tighten (so `U` stays an upper bound on the
    /// goal mass from `s` and `low` a lower one, whatever the number of sweeps).
    fn back_compact(&mut self, sc: &mut RoundScratch, sweeps: usize) {
        for _ in 0..sweeps {
            for k in (0..sc.rows.len()).rev() {
                let (lo, hi, c0) = sc.rows[k];
                let cols = &sc.col[c0..c0 + (hi - lo)];
                let (up, low) = row_backup(
                    self.edge_scale[sc.pos_id[k] as usize],
                    (lo..hi)
                        .zip(cols)
                        .map(|(e, &q)| (self.e_w[e], sc.up[q as usize], sc.low[q as usize])),
                );
                let base = if sc.target[k] { 0.0 } else { f64::NEG_INFINITY };
                let (up, low) = (log_add_exp(base, up), log_add_exp(base, low));
                if up < sc.up[k] {
                    sc.up[k] = up;
                }
                if low > sc.low[k] {
                    sc.low[k] = low;
                }
            }
        }
    }

    /// Copies a round's masses and bounds back to the search's per-state arrays, raising the
    /// priority of frontier states that received mass.
    fn write_back(&mut self, sc: &RoundScratch) {
        let terminal = self.dir.target_is_terminal();
        let rows = sc.rows.len();
        for (q, &id) in sc.pos_id.iter().enumerate() {
            let i = id as usize;
            let sigma = sc.sigma[q];
            if sc.pushed[q] > 0.0 {
                self.settled[i] = log_add_exp(self.settled[i], sigma + sc.pushed[q].ln());
            }
            if sc.arrived[q] > 0.0 {
                let inflow = sigma + sc.arrived[q].ln();
                self.arrived = log_add_exp(self.arrived, inflow);
                if terminal {
                    self.settled[i] = log_add_exp(self.settled[i], inflow);
                }
            }
            if q < rows {
                self.resid[i] = if sc.rho[q] > 0.0 {
                    sigma + sc.rho[q].ln()
                } else {
                    f64::NEG_INFINITY
                };
                let backed_up = -sc.up[q];
                if backed_up > self.h_hat[i] {
                    self.h_hat[i] = backed_up;
                }
                if sc.low[q] > self.h_low[i] {
                    self.h_low[i] = sc.low[q];
                }
            } else if sc.rho[q] > 0.0 {
                // A column's `rho` is only what this round pushed to it (see `lay_out`).
                let r = log_add_exp(self.resid[i], sigma + sc.rho[q].ln());
                self.resid[i] = r;
                if self.edge_start[i] == UNEXPANDED {
                    self.heap.push_or_increase(id, r + self.log_gap[i]);
                }
            }
        }
    }
}

impl<D: Direction> Search<'_, D> {
    /// The backward pass of explore-and-sweep mode, on the compact layout in linear space:
    /// what [`Search::settle_explored`] and [`Search::backward_values`] compute (and to the
    /// same tolerances), at one `exp` and a multiply-add per edge instead of a log-add-exp.
    ///
    /// 1. Push sweeps until no row pushes more than `tol` of the mass that had reached it
    ///    (relative to the mass at the start of the pass, which is at most the mass reached
    ///    when it is pushed, so this is at least as strict as `settle_explored`'s test).
    /// 2. `ln Y`, the mass of target paths through explored states (targets 1, unexpanded
    ///    states 0), by sweeps in reverse order until no value moves by more than `tol` nats.
    ///    This is the recursion of the lower bound `h_low`, whose values are the masses of
    ///    subsets of those paths (so at most `Y`): starting from them instead of from 0 gives
    ///    the same least fixed point in fewer sweeps.
    ///
    /// Returns `ln Y` per state id and whether `deadline` cut either stage short (at least one
    /// sweep of each runs).
    pub(crate) fn finish_compact(
        &mut self,
        tol: f64,
        max_sweeps: usize,
        deadline: Option<f64>,
    ) -> Result<(Vec<f64>, bool)> {
        // States expanded since the last round sit at the end of `order`; re-sorting by reached
        // mass lets the push sweep follow the mass and the reverse sweeps the goal values.
        self.order_by_reached_mass();
        let mut sc = std::mem::take(&mut self.round_scratch);
        self.lay_out(&mut sc);
        let outcome = self.finish_sweeps(&mut sc, tol, max_sweeps, deadline);
        self.write_back(&sc);
        let y = outcome.map(|cut| {
            let mut y = self.frontier_values();
            for (q, &id) in sc.pos_id.iter().enumerate().take(sc.rows.len()) {
                y[id as usize] = sc.low[q];
            }
            (y, cut)
        });
        self.round_scratch = sc;
        y
    }

    fn finish_sweeps(
        &mut self,
        sc: &mut RoundScratch,
        tol: f64,
        max_sweeps: usize,
        deadline: Option<f64>,
    ) -> Result<bool> {
        let late = |s: &Self| deadline.is_some_and(|d| s.elapsed() >= d);
        // After a sweep whose largest change was `change`: `Some(cut)` stops (converged, or
        // cut by the deadline), `None` goes on; the sweep limit is an error.
        let verdict = |s: &Self, change: f64, sweep: usize| -> Result<Option<bool>> {
            if change <= tol {
                Ok(Some(false))
            } else if late(s) {
                Ok(Some(true))
            } else if sweep + 1 >= max_sweeps {
                Err(Error::BackwardPassNotConverged {
                    sweeps: max_sweeps,
                    last_change: change,
                })
            } else {
                Ok(None)
            }
        };
        let mut cut = false;
        for sweep in 0.. {
            let worst = self.push_compact(sc, 1)?;
            if let Some(c) = verdict(self, worst, sweep)? {
                cut = c;
                break;
            }
        }
        // Columns: targets 1 (reverse searches' targets are not terminal, so `h_low` may not
        // say so), unexpanded states their completions' mass, as in `backward_values` (`0`
        // unless the domain's completions serve feature passes: these are the values of
        // paths whose features are known). Rows started from bounds that counted more
        // converge down to the same fixed point.
        for q in sc.rows.len()..sc.pos_id.len() {
            let id = sc.pos_id[q] as usize;
            sc.low[q] = if sc.target[q] {
                0.0
            } else if self.edge_start[id] == UNEXPANDED {
                self.h_low[id]
            } else {
                f64::NEG_INFINITY
            };
        }
        for sweep in 0.. {
            let mut change: f64 = 0.0;
            for k in (0..sc.rows.len()).rev() {
                let (lo, hi, c0) = sc.rows[k];
                let cols = &sc.col[c0..c0 + (hi - lo)];
                let (_, low) = row_backup(
                    self.edge_scale[sc.pos_id[k] as usize],
                    (lo..hi)
                        .zip(cols)
                        .map(|(e, &q)| (self.e_w[e], f64::NEG_INFINITY, sc.low[q as usize])),
                );
                let base = if sc.target[k] { 0.0 } else { f64::NEG_INFINITY };
                let new = log_add_exp(base, low);
                change = change.max(log_change(sc.low[k], new));
                sc.low[k] = new;
            }
            if let Some(c) = verdict(self, change, sweep)? {
                cut |= c;
                break;
            }
        }
        Ok(cut)
    }
}
