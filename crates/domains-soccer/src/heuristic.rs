//! Cost-to-go bounds for the ball-handler process, and the per-`theta` cost table they share.
//!
//! Notation: `w(s, a) = e^{-cost(s, a)}`, `x(s)` the total weight of all paths from `s` to the
//! goal (`h_soft(s) = -ln x(s)`; `x(goal) = 1`). Both heuristics work on the ball's *cell*: a
//! cost depends on the previous move only through the turn terms ([`crate::features`]), so
//! `w(s, a) <= w_bar(cell(s), a)`, the weight with the turn terms replaced by their minimum
//! over all turn angles in `[0, pi]` and "does not apply" (0), per action type (a 1-D convex
//! minimisation, done exactly).
//!
//! # The thesis's heuristic ([`HeuristicKind::Thesis`])
//! "The softmin cost over all possible actions from the current state ... assumes that the next
//! state will always be the goal": `h_1(s) = -ln sum_a w_bar(cell(s), a)` (over the 1,433 ball
//! actions and the end transition). It is a lower bound on `h_soft` only if every state's paths
//! weigh at most 1 in total (`x <= 1`), so that following any action costs at least the
//! action: with `x <= 1`, `x(s) = sum_a w(s, a) x(next) <= sum_a w_bar(cell, a) = e^{-h_1}`. We
//! check the sufficient condition per `theta`: if `h_1 >= 0` at every cell, the constant `1` is a
//! super-solution of `x = [goal] + sum w x`, so `x <= 1` everywhere (least fixed point). If not,
//! the thesis's heuristic is not known to be admissible and `-inf` is returned.
//!
//! # The abstraction bound ([`HeuristicKind::Abstraction`], the default)
//! Lump states by ball cell: the abstract chain over cells has
//! `x_bar(o) = b(o) + sum_{o'} W(o, o') x_bar(o')` with `b(o)` the weight of ending from `o` (the
//! end transition and the shots, which lead to the goal) and `W(o, o')` the total weight of the
//! four field action types from `o` into cell `o'`. Every path of the real process maps to a
//! path of the chain with at least its weight (real successors of one state map to distinct
//! abstract moves, and `w <= w_bar`), so by induction on the value iteration from 0,
//! `x(s) <= x_bar(cell(s))` wherever the chain's least solution is finite. The table solves the
//! chain by value iteration from 0 and then *certifies* the result: it scales the iterate up
//! slightly until `y >= b + W y` holds with margin in every cell (a super-solution: then
//! `x_bar <= y`, and `W` has spectral radius `< 1`); `h(s) = -ln y(cell(s))`. If no
//! super-solution is found (the chain diverges, or costs so large that weights underflow) the
//! bound is `-inf` (admissible, useless).
//!
//! This is exact soft inference on a 357-state relaxation: it charges every future action
//! (the thesis's heuristic charges one), and gives up only the turn terms. It is never looser
//! than the thesis's when both hold (`y <= b + W 1` when `y <= 1`; measured in the tests).
//!
//! # Cost
//! Per `theta`: the cost table, `cells x (A + 1)` entries (`O(cells * A)`, ~40 ms on the
//! thesis's grid); the chain, `O(cells^2)` per sweep. Per state: O(1).

use std::cell::RefCell;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, PoisonError, RwLock};

use crate::features::{self, GEOMETRIC, INV_TURN, NUM_FEATURES, SHARED, TURN, index_in_group};
use crate::grid::{ActionId, Cell};
use crate::pitch::{ActionKind, PitchPoint};
use crate::process::{Shared, SoccerProcess};

/// Which heuristic a [`SoccerProcess`] reports as its `CostToGoBound`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum HeuristicKind {
    /// Exact soft values of the cell-level relaxation (use this for SoftStar).
    #[default]
    Abstraction,
    /// The thesis's one-step softmin (admissible only where checked, see the module docs).
    Thesis,
}

/// Largest number of value-iteration sweeps of the cell chain.
const MAX_SWEEPS: usize = 100_000;
/// Relative slack (rounding of the sums) a certified super-solution must have in every cell.
const MARGIN: f64 = 1e-11;
/// Sweeps between extrapolated candidates for the certificate (and divergence checks).
const CHECK_EVERY: usize = 50;
/// Sweeps after which increments that do not shrink are taken as divergence (before, a
/// non-normal chain's increments may still grow for a while).
const DIVERGENCE_SWEEPS: usize = 500;
/// Relative change at which the chain's value iteration stops.
const SWEEP_TOLERANCE: f64 = 1e-13;

/// Per-`theta` tables.
#[derive(Debug)]
pub(crate) struct Table {
    theta: Vec<f64>,
    cells: usize,
    actions: usize,
    /// `base[cell * (actions + 1) + a]`: the cost of `a` from `cell` without its turn terms;
    /// `a = actions` is the end transition.
    base: Vec<f64>,
    /// Per action type: coefficients `(alpha, beta)` of `turn` and `inv(turn)`.
    turn: [(f64, f64); 5],
    /// `-ln y(cell)` (abstraction bound) and `h_1(cell)` (thesis), `-inf` where not certified.
    h_abstraction: Vec<f64>,
    h_thesis: Vec<f64>,
    /// Whether the abstraction bound was certified (else every entry is `-inf`).
    pub(crate) certified: bool,
    /// Whether `x <= 1` was established (the thesis's heuristic is then admissible).
    pub(crate) unit_bounded: bool,
}

/// The smallest value of `alpha t + beta inv(t)` over `t in [0, pi]`, and 0 (the terms' value
/// where the turn does not apply).
fn min_turn_term(alpha: f64, beta: f64) -> f64 {
    let f = |t: f64| alpha * t + beta * features::inverse(t);
    let mut best = f(0.0).min(f(std::f64::consts::PI)).min(0.0);
    if alpha > 0.0 && beta > 0.0 {
        let t = (beta / alpha).sqrt() - features::INVERSE_OFFSET;
        if (0.0..=std::f64::consts::PI).contains(&t) {
            best = best.min(f(t));
        }
    }
    best
}

impl Table {
    /// Whether this table is `theta`'s. Compared as numbers (`-0.0 == 0.0` gives the same costs;
    /// tables are only built for finite weights, so no `NaN` is involved).
    #[allow(
        clippy::float_cmp,
        reason = "exact equality of the weights is what is asked"
    )]
    #[allow(
        clippy::needless_bitwise_bool,
        reason = "no early exit, so the comparison vectorises"
    )]
    fn matches(&self, theta: &[f64]) -> bool {
        // Without early exit, so the comparison vectorises (it runs twice per generated state).
        self.theta.len() == theta.len()
            && self
                .theta
                .iter()
                .zip(theta)
                .fold(true, |same, (a, b)| same & (a == b))
    }

    fn build(shared: &Shared, theta: &[f64]) -> Self {
        let grid = &shared.grid;
        let (cells, actions) = (grid.num_cells(), grid.num_actions());
        // Per type: the combined weight of each geometric feature (own group + shared).
        let mut coef = [[0.0; GEOMETRIC]; 5];
        let mut turn = [(0.0, 0.0); 5];
        for kind in ActionKind::ALL {
            let c = &mut coef[kind.index()];
            for (k, ck) in c.iter_mut().enumerate() {
                *ck = index_in_group(kind, k).map_or(0.0, |i| theta[i]) + theta[SHARED + k];
            }
            turn[kind.index()] = (c[TURN], c[INV_TURN]);
            // The base cost leaves the turn terms out (they are added per transition).
            c[TURN] = 0.0;
            c[INV_TURN] = 0.0;
        }
        let end_cost = theta[features::END];
        let width = actions + 1;
        let mut base = vec![0.0; cells * width];
        for o in 0..cells {
            let origin = grid.centre(o as Cell);
            let row = &mut base[o * width..(o + 1) * width];
            for (a, slot) in row.iter_mut().take(actions).enumerate() {
                let a = a as ActionId;
                let g = features::geometric(None, origin, grid.point(a));
                let c = &coef[grid.kind(a).index()];
                *slot = g.iter().zip(c).map(|(x, w)| x * w).sum();
            }
            row[actions] = end_cost;
        }
        let mut table = Self {
            theta: theta.to_vec(),
            cells,
            actions,
            base,
            turn,
            h_abstraction: vec![f64::NEG_INFINITY; cells],
            h_thesis: vec![f64::NEG_INFINITY; cells],
            certified: false,
            unit_bounded: false,
        };
        table.solve_chain(shared);
        table
    }

    /// Builds the cell chain `(b, W)` with turn terms at their minimum, solves it and certifies
    /// a super-solution (module docs).
    fn solve_chain(&mut self, shared: &Shared) {
        let grid = &shared.grid;
        let (n, actions) = (self.cells, self.actions);
        let width = actions + 1;
        let min_turn: Vec<f64> = self
            .turn
            .iter()
            .map(|&(a, b)| min_turn_term(a, b))
            .collect();
        let mut b = vec![0.0; n];
        let mut w = vec![0.0; n * n];
        for o in 0..n {
            let row = &self.base[o * width..(o + 1) * width];
            let mut end = (-row[actions]).exp();
            for (a, &c) in row.iter().take(actions).enumerate() {
                let a = a as ActionId;
                let kind = grid.kind(a);
                let weight = (-(c + min_turn[kind.index()])).exp();
                if kind == ActionKind::Shot {
                    end += weight;
                } else {
                    w[o * n + usize::from(grid.cell(a))] += weight;
                }
            }
            b[o] = end;
        }
        // Thesis: one step from the trivial bound 1.
        let one_step: Vec<f64> = (0..n)
            .map(|o| b[o] + w[o * n..(o + 1) * n].iter().sum::<f64>())
            .collect();
        self.unit_bounded = one_step.iter().all(|&v| v <= 1.0 && v.is_finite());
        if self.unit_bounded {
            self.h_thesis = one_step.iter().map(|v| -v.ln()).collect();
        }
        // Weights that underflow would make the chain lighter than the process: give up.
        if !b.iter().all(|&v| v > 1e-290 && v.is_finite()) || !w.iter().all(|v| v.is_finite()) {
            return;
        }
        let apply = |x: &[f64], out: &mut [f64]| {
            for (o, slot) in out.iter_mut().enumerate() {
                let row = &w[o * n..(o + 1) * n];
                *slot = b[o] + row.iter().zip(x).map(|(wi, xi)| wi * xi).sum::<f64>();
            }
        };
        // Value iteration from 0 increases monotonically to the least fixed point, its
        // increments shrinking by the chain's spectral radius `rho` per sweep. Near `rho = 1`
        // that takes many sweeps, so every `CHECK_EVERY` sweeps the limit is extrapolated
        // (`x + d rho / (1 - rho)`) and offered to the certificate, which is exact whatever
        // the candidate; increments that stop shrinking mean no finite fixed point is near.
        let mut x = vec![0.0; n];
        let mut next = vec![0.0; n];
        let mut candidate = vec![0.0; n];
        let mut last_step = f64::INFINITY;
        for sweep in 1..=MAX_SWEEPS {
            apply(&x, &mut next);
            let change = x
                .iter()
                .zip(&next)
                .map(|(a, b)| (b - a).abs() / b.abs().max(f64::MIN_POSITIVE))
                .fold(0.0, f64::max);
            let step = x
                .iter()
                .zip(&next)
                .map(|(a, b)| (b - a).abs())
                .fold(0.0, f64::max);
            std::mem::swap(&mut x, &mut next);
            if !x.iter().all(|v| v.is_finite() && *v < 1e300) {
                return;
            }
            if change <= SWEEP_TOLERANCE {
                break;
            }
            let rho = step / last_step;
            last_step = step;
            if sweep % CHECK_EVERY == 0 {
                if rho >= 1.0 && sweep >= DIVERGENCE_SWEEPS {
                    return; // increments no longer shrink: divergent, or too close to tell
                }
                let gain = if rho < 1.0 { rho / (1.0 - rho) } else { 0.0 };
                for ((c, xi), prev) in candidate.iter_mut().zip(&x).zip(&next) {
                    *c = xi + (xi - prev) * gain;
                }
                if self.certify(&candidate, &apply, &mut next) {
                    return;
                }
            }
        }
        self.certify(&x, &apply, &mut next);
    }

    /// Certifies `y = x (1 + eta)` for the smallest `eta` in `1e-10, 1e-9, ..., 1e-3` with
    /// `b + W y <= y (1 - margin)` in every cell: then the chain's values are at most `y`, and
    /// `-ln y` is an admissible heuristic. Returns whether one was found (and stores it).
    fn certify(
        &mut self,
        x: &[f64],
        apply: &impl Fn(&[f64], &mut [f64]),
        scratch: &mut [f64],
    ) -> bool {
        if !x.iter().all(|v| v.is_finite() && *v > 0.0) {
            return false;
        }
        let mut eta = 1e-10;
        while eta <= 1e-3 {
            let y: Vec<f64> = x.iter().map(|v| v * (1.0 + eta)).collect();
            apply(&y, scratch);
            if scratch
                .iter()
                .zip(&y)
                .all(|(by, yi)| *by <= yi * (1.0 - MARGIN))
            {
                self.h_abstraction = y.iter().map(|v| -v.ln()).collect();
                self.certified = true;
                return true;
            }
            eta *= 10.0;
        }
        false
    }

    /// The cost of action `a` (or the end transition, `a = actions`) from ball position `o` in
    /// `cell`, after the move `q -> o`.
    #[inline]
    pub(crate) fn cost(
        &self,
        shared: &Shared,
        q: Option<PitchPoint>,
        o: PitchPoint,
        cell: Cell,
        a: u32,
    ) -> f64 {
        let turn = if (a as usize) < self.actions {
            features::turn(q, o, shared.points[a as usize])
        } else {
            None
        };
        self.cost_with_turn(shared, cell, a, turn)
    }

    /// [`Self::cost`] given the turn angle of the move (`None`: no turn term), for callers
    /// that have it tabulated.
    #[inline]
    pub(crate) fn cost_with_turn(
        &self,
        shared: &Shared,
        cell: Cell,
        a: u32,
        turn: Option<f64>,
    ) -> f64 {
        let a = a as usize;
        let base = self.base[usize::from(cell) * (self.actions + 1) + a.min(self.actions)];
        if a >= self.actions {
            return base;
        }
        match turn {
            Some(t) => {
                let (alpha, beta) = self.turn[shared.grid.kind(a as ActionId).index()];
                base + alpha * t + beta * features::inverse(t)
            }
            None => base,
        }
    }

    pub(crate) fn heuristic(&self, kind: HeuristicKind, cell: Cell) -> f64 {
        match kind {
            HeuristicKind::Abstraction => self.h_abstraction[usize::from(cell)],
            HeuristicKind::Thesis => self.h_thesis[usize::from(cell)],
        }
    }
}

/// The per-`theta` table of a pitch model, rebuilt when `theta` changes.
///
/// Lookups happen twice per generated state (a cost and a heuristic value), 1,434 times per
/// expansion, from every thread of a parallel learner: behind a shared lock they took a third of
/// SoftStar's time (the lock's counter bounces between cores). So each thread keeps its own
/// handle on the last table it used, found without any shared write; the lock is taken only
/// when `theta` changes. A cache is told apart from others by a process-wide id (not its
/// address, which a later cache may reuse).
#[derive(Debug)]
pub(crate) struct Cache {
    id: u64,
    slot: RwLock<Option<Arc<Table>>>,
}

impl Default for Cache {
    fn default() -> Self {
        static NEXT: AtomicU64 = AtomicU64::new(0);
        Self {
            id: NEXT.fetch_add(1, Ordering::Relaxed),
            slot: RwLock::new(None),
        }
    }
}

thread_local! {
    /// This thread's last `(cache id, table)`.
    static LAST: RefCell<Option<(u64, Arc<Table>)>> = const { RefCell::new(None) };
}

impl Cache {
    /// Runs `f` on the table of `theta`, building it first if no table for `theta` is cached;
    /// `None` if `theta` is not [`NUM_FEATURES`] finite weights.
    pub(crate) fn with<R>(
        &self,
        process: &SoccerProcess,
        theta: &[f64],
        f: impl FnOnce(&Table) -> R,
    ) -> Option<R> {
        // The fast path borrows this thread's table in place (no reference count touched).
        let mut f = Some(f);
        let hit = LAST.with(|last| match last.borrow().as_ref() {
            Some((id, t)) if *id == self.id && t.matches(theta) => f.take().map(|f| f(t)),
            _ => None,
        });
        if hit.is_some() {
            return hit;
        }
        let f = f?;
        if theta.len() != NUM_FEATURES || !theta.iter().all(|t| t.is_finite()) {
            return None;
        }
        let shared = {
            let guard = self.slot.read().unwrap_or_else(PoisonError::into_inner);
            guard.as_ref().filter(|t| t.matches(theta)).map(Arc::clone)
        };
        let table = shared.unwrap_or_else(|| {
            let built = Arc::new(Table::build(process.shared(), theta));
            *self.slot.write().unwrap_or_else(PoisonError::into_inner) = Some(Arc::clone(&built));
            built
        });
        let out = f(&table);
        LAST.with(|last| *last.borrow_mut() = Some((self.id, table)));
        Some(out)
    }
}

/// What the heuristic table says about `theta` (for reports and tests).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct HeuristicStatus {
    /// The abstraction bound was certified (it is `-inf` otherwise).
    pub abstraction_certified: bool,
    /// Every state's paths weigh at most 1, so the thesis's heuristic is admissible.
    pub unit_bounded: bool,
    /// The abstraction bound at the start cell of the process.
    pub start_abstraction: f64,
    /// The thesis's heuristic at the start cell.
    pub start_thesis: f64,
}

impl SoccerProcess {
    /// The heuristic table's verdicts for `theta` (length 168, finite), at this process's start.
    #[must_use]
    pub fn heuristic_status(&self, theta: &[f64]) -> Option<HeuristicStatus> {
        let cell = self.shared().cells[usize::from(ioc_core::StateSpace::start(self).cur())];
        self.shared().cache.with(self, theta, |t| HeuristicStatus {
            abstraction_certified: t.certified,
            unit_bounded: t.unit_bounded,
            start_abstraction: t.heuristic(HeuristicKind::Abstraction, cell),
            start_thesis: t.heuristic(HeuristicKind::Thesis, cell),
        })
    }
}
