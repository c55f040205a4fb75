//! Cost-to-go heuristics for the character process (thesis ch. 5, eq. 5.1): the thesis's
//! heuristic and an admissible bound derived here. **Experiments should use
//! [`HeuristicKind::Admissible`]** (the default): eq. 5.1 is *not* admissible (a
//! counterexample is in the tests), and SoftStar's error bound (Theorem 3) holds only for
//! admissible heuristics. It is also the tighter of the two for moderate and large costs
//! (mean gap to `h_soft` 2.4-2.9 vs 4.5-8.5 nats on small skeletons at `rho <= 0.5`, 5.5 vs 18
//! at large costs, `tests/heuristic_admissibility.rs`); eq. 5.1 is tighter near divergence
//! (`rho >= 0.9`), where it is also not admissible. On real Omniglot skeletons at learner-like
//! weights the remaining gap at the start is about 1 nat per edge (12 nats for 9-10 edges, 27
//! for 15); it is dominated by pen lifts (a needed lift costs ~14-16 nats, the bound credits
//! it with `-ln rho` less a combinatorial term, ~5-7 nats) and by turn costs (`gamma_e` takes
//! the best previous node; the drawn stroke's turns cost 1-7 nats more on some edges).
//!
//! Notation: `w(p, c, d) = exp(-cost)` of the move `c -> d` after `p -> c` (features in
//! [`crate::features`]); a state `(p, c, U)` has previous node `p`, current node `c` and
//! uncovered edges `U`, `k = |U|`; `v(p, c) > 0` is a weight on *node states* `(p, c)`
//! (`p != c`, both nodes).
//!
//! # Eq. 5.1 ([`HeuristicKind::Thesis`])
//!
//! `h_5.1(s) = sum_{e in U} softmin_e cost(e)`, the softmin of edge `e = {a, b}` running over
//! every way of first covering it: both directions, after every possible previous transition
//! (none, or a previous node `p` other than `a` and `b`; `p = b` is excluded because the move
//! `b -> a` would itself have covered `e`):
//! `sigma_e = -ln sum_{(a, b) in {(a, b), (b, a)}} sum_{p in {NONE} + V \ {a, b}} w(p, a, b)`.
//! Every other move (lifts, retraces, the initial transition) counts as free. `sigma_e` is
//! computed once per `theta` (`O(|E| |V|)`), the heuristic in `O(|E|)` per state.
//!
//! It is not admissible: "free" moves of cost 0 still *add* mass in the soft sense (a softmin
//! over `n` zero-cost alternatives is `-ln n`), so many cheap pen lifts can carry more mass than
//! the per-edge softmins. The tests measure violations against exact `h_soft`: none with the
//! free-move bound `rho` (below) at 0.9 or less, a few near divergence (`rho >= 0.99`), and a
//! hand-made counterexample (one edge, five isolated nodes) exceeding `h_soft` by 0.34 nats.
//! Summing over all previous nodes also makes it loose by about `ln(2 |V|)` per edge.
//!
//! # The admissible bound ([`HeuristicKind::Admissible`])
//!
//! Let `M` be the soft adjacency over node states in which every move is allowed:
//! `M[(p, c), (c, d)] = w(p, c, d)` for all `d != c`, and `rho = max_{(p, c)} (M v)(p, c) / v(p, c)`
//! (`>=` the spectral radius of `M`, Collatz–Wielandt), `v` normalised to `min v = 1`. For each
//! edge let
//! `gamma_e = min over (a, b) in both directions, p in V \ {a, b} of cost(p, a, b) + ln v(p, a) - ln v(a, b)`
//! (`g_e = e^{-gamma_e}`), and for a first cover of `f = {x, y}` from `x` after `p` its relative
//! weight `r_f(p, x) = w(p, x, y) v(x, y) / (g_f v(p, x))` (`<= 1`; `0` for `p = y`). The *load*
//! of node `x` under `U` is `N_x(U) = max_p sum_{f in U at x} r_f(p, x)` (`<= deg_U(x)`;
//! tabulated per subset of `x`'s edges), and `nu_e(U) = max(N_a(U), N_b(U))`. Finally `L(c, U)`
//! is the fewest free moves (lifts or retraces) of any completion from `c` when free moves may
//! go anywhere: with `T(U)` the fewest trails covering the uncovered subgraph
//! (`sum over its components of max(1, odd nodes / 2)`), `L = T - 1`, plus 1 if `c` is not on it
//! or is an even node of a component with odd nodes. If `rho < 1`:
//!
//! ```text
//! h_adm(p, c, U) = -ln v(p, c) + sum_{e in U} (gamma_e - ln nu_e(U)) - ln Psi(k, L(c, U))
//! ```
//!
//! where `Psi` is the least solution of `Psi(0, 0) = 1`, `Psi(0, L) = 0` for `L >= 1`, and for
//! `k >= 1`: `Psi(k, 0) = Psi(k - 1, 0) / (1 - rho)`, `Psi(k, L) = rho Psi(k, L - 1) + Psi(k - 1, L)`
//! (tabulated per `theta` in log space, `O(|E|^2)`). `Psi(k, L)` is the weight of placing the
//! `L` needed free moves (each worth at most `rho`) among `k` first covers, none after the last
//! one; roughly `C(k + L - 1, L) rho^L`. States right after the initial transition
//! (`p = NONE`) and the start get one exact backup of this over their moves; goals get 0. If
//! `rho >= 1`, non-goal states get `-inf` (admissible, but useless).
//!
//! (An earlier form used `Psi_phi(k, L) = (1 - phi)^{-k} (rho / phi)^L`, maximised over
//! `phi in [rho, 1)`. `Psi_phi` satisfies the same recursion with `>=` and the same or larger
//! boundary values, so by induction `Psi <= Psi_phi` for every `phi`: the table is never
//! looser, and it is ~1 nat tighter per needed free move, e.g. 1.1 nats at the start of a
//! 10-edge skeleton needing one lift; that cut the states a converged search expands by a
//! third on real skeletons.)
//!
//! **Proof.** Write `x(s)` for the mass of all paths from `s` to a goal (`h_soft = -ln x`). `x` is
//! the least non-negative solution of `x(goal) = 1`, `x(s) = sum_t w(s, t) x(t)` (the limit of
//! the iterates from `x_0 = [s is a goal]`), so any `X >= 0` with `X(goal) >= 1` and
//! `X(s) >= sum_t w(s, t) X(t)` at non-goals bounds `x` (induction; the map is monotone). It is
//! enough to check this on *consistent* states, those where an edge joining `p` and `c` is
//! covered: they include the start and are closed under moves. Take
//! `X(p, c, U) = v(p, c) Psi(k, L(c, U)) prod_{e in U} nu_e(U) g_e`, and `X = 1` at goals
//! (`<= v Psi(0, 0)` there, as `min v = 1`). `Psi` is non-increasing in `L` (induction on `k`:
//! `Psi(k, 1) - Psi(k, 0) = Psi(k - 1, 1) - Psi(k - 1, 0)`, and for `L >= 2` the difference is
//! `rho` times the previous one plus the row below's). Split the moves out of a consistent
//! non-goal node state with `k = |U|`, `L = L(c, U)`:
//! - *free* moves keep `U` and reach `L(d, U) >= max(L - 1, 0)` (a free move is one), so their
//!   part is at most `prod (nu g) (M v)(p, c) Psi(k, max(L - 1, 0)) <= v prod (nu g) rho Psi(k, max(L - 1, 0))`;
//! - a first cover of `e = {c, d} in U` leads to `X(c, d, U \ e) <= v(c, d) Psi(k - 1, L) prod_{U \ e} nu_f(U) g_f`,
//!   because `L(d, U \ e) >= L` (a completion from `d` extends to one from `c`), `Psi` is
//!   non-increasing in `L`, loads only shrink (`nu_f(U \ e) <= nu_f(U)`) and, at a goal
//!   (`k = 1`, where `L = 0` as `c` is an end of the last edge), `1 <= v(c, d) Psi(0, 0)`. With
//!   `w(p, c, d) v(c, d) = r_e(p, c) g_e v(p, c)` its part is at most
//!   `v prod (nu g) Psi(k - 1, L) r_e(p, c) / nu_e(U)` (`p = d`, which `gamma_e` leaves out,
//!   cannot occur: at a consistent state `e` would be covered); since
//!   `nu_e(U) >= N_c(U) >= sum_{f in U at c} r_f(p, c)`, all first covers together are at most
//!   `v prod (nu g) Psi(k - 1, L)`.
//!
//! So `sum_t w X(t) <= v prod (nu g) (rho Psi(k, max(L - 1, 0)) + Psi(k - 1, L)) = X`, the
//! recursion of `Psi` (for `L = 0`: `rho Psi(k, 0) + Psi(k - 1, 0) = Psi(k, 0)`). For
//! `p = NONE` and the start the value is the exact backup `-ln sum_d w(s, d) X(next)`,
//! admissible because `x(s) = sum w x(next) <= sum w X(next)`. QED.
//!
//! Tightness: `-ln nu_e` and `Psi(k, 0) = (1 - rho)^{-k}` are what the bound pays for not
//! knowing the order of first covers and for the free moves between them; `-ln Psi(k, L)`
//! credits the free moves every completion needs. `v` trades a tighter `rho` against the `ln v` ratios in `gamma`: each
//! `theta`'s table tries `v = v_perron^beta kappa^[(p, c) is a lift state]` for a small grid of
//! `beta` and `kappa` (`v_perron` a power-iteration estimate of `M`'s Perron vector;
//! `kappa > 1` charges first covers after a pen lift for that lift). Each candidate is an
//! admissible bound on its own (the proof holds for any `v > 0` with `rho < 1`), so their
//! maximum is one too: the value at the start is that of the candidate best there, and every
//! other state takes the maximum of it and up to [`MAX_EXTRA_BOUNDS`] more, chosen per `theta`
//! by how much they raise the bound along one greedy drawing (the candidate best at the start
//! is often not best deeper in; on real skeletons this cut the expansions a converged search
//! needs by 10-70%, and the mean gap over all states of a 12-node skeleton from 25 to 13.5
//! nats). `rho < 1` is sufficient for a finite `Z`; `rho >= 1` does not
//! prove divergence (a layer with uncovered edges lacks their draws), so near divergence the
//! bound can be `-inf` while `Z` is finite.
//!
//! # Cost
//! Per `theta`, once (cached in the process, rebuilt when `theta` changes): `O(|V|^3)` weights,
//! up to [`PERRON_ITERATIONS`] products with `M`, and per candidate `O(|V|^3 + |E| |V| +
//! |V| 2^deg)`; about 4 ms for 16 nodes. For `|V|^3 >` [`MAX_TABLE`] only `v = 1` is tried; nodes
//! of degree above [`MAX_LOCAL_DEGREE`] use `N_x <= deg_U(x)`; choosing the extra candidates
//! evaluates every candidate on a corridor of `~|E|` states. Per state: `O(|E|)` per selected
//! candidate (bit
//! iteration, union-find over the uncovered edges, fixed-size stack arrays, no allocation),
//! plus `O(|V| |E|)` for the rare `(NONE, c, U)` states; about 0.3 us for 15 edges.

use std::sync::{Arc, PoisonError, RwLock};

use ioc_core::exact::{ExactOptions, sparse};
use ioc_core::numerics::LogSumExp;

use crate::features::{NONE, NUM_FEATURES};
use crate::process::{CharProcess, CharState};

/// Largest number of power-iteration steps for the Perron vector of the free-move adjacency.
pub const PERRON_ITERATIONS: usize = 200;

/// Largest `|V|^3` for which the free-move adjacency is tabulated and power-iterated; above it
/// `v = 1` (so `rho` is the largest row sum).
pub const MAX_TABLE: usize = 1 << 21;

/// Which heuristic a [`CharProcess`] reports as its `CostToGoBound`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default)]
pub enum HeuristicKind {
    /// The admissible bound derived in the module docs (use this for SoftStar).
    #[default]
    Admissible,
    /// The thesis's eq. 5.1 (not admissible; for comparison).
    Thesis,
}

/// Per-`theta` tables of both heuristics.
#[derive(Debug)]
pub(crate) struct Table {
    theta_bits: Vec<u64>,
    n: usize,
    full: u64,
    edges: Vec<(u8, u8)>,
    /// `edge[c * n + d]` or `u8::MAX`.
    edge: Vec<u8>,
    /// `ln k` for `k <= 64`.
    ln_int: [f64; 65],
    /// `incident[x]`: the edges at node `x` and their other ends.
    incident: Vec<Vec<(usize, u8)>>,
    /// `local[e]`: the index of edge `e` in `incident[a]` and in `incident[b]`.
    local: Vec<[u8; 2]>,
    /// Eq. 5.1: `sigma_e`; and their sum (the value at the start).
    sigma: Vec<f64>,
    h51_start: f64,
    /// The admissible bound: the candidate with the largest value at the start.
    bound: Bound,
    /// Further candidates whose maximum with `bound` is taken at every state (see
    /// [`Table::select_extra`]).
    extra: Vec<Bound>,
    /// Move costs `theta . f(p, c, d)` at `[(slot(p) * (n + 1) + slot(c)) * n + d]`, where
    /// `slot(NONE) = n` (see [`Table::cost`]): the search asks for one cost per transition, and
    /// a lookup replaces 28 features (with an `atan2`) and a dot product. Filled by the same
    /// function the features use, so every entry is bit-identical to the direct computation.
    costs: Vec<f64>,
}

/// The admissible bound for one weight vector `v`.
#[derive(Debug, Clone)]
struct Bound {
    /// `rho < 1`.
    bounded: bool,
    rho: f64,
    /// `gamma_e`.
    gamma: Vec<f64>,
    /// `ln v` at `[p * n + c]` (`min v = 1`).
    ln_v: Vec<f64>,
    /// `-cost(NONE, c, d) + ln v(c, d)` at `[c * n + d]`.
    ln_a: Vec<f64>,
    /// `ln_load[x][mask]`: `ln max_p sum_{i in mask} r_{incident[x][i]}(p, x)`, the largest
    /// first-cover load at node `x` with uncovered incident edges `mask` (empty for nodes of
    /// degree above [`MAX_LOCAL_DEGREE`], which use `ln popcount(mask)`).
    ln_load: Vec<Vec<f64>>,
    /// `ln Psi(k, L)` at `[k * psi_width + L]` ([`psi_table`]; empty unless `bounded`).
    ln_psi: Vec<f64>,
    psi_width: usize,
    /// The value at the start.
    h_start: f64,
}

/// Exponents `beta` of the candidate weight vectors `v = v_perron^beta kappa^[lift state]`
/// (`beta = 0`, `kappa = 1` is `v = 1` with `rho` the largest row sum; `beta = 1` has the
/// smallest `rho` but its `ln v` ratios enter every `gamma_e`).
const BETAS: [f64; 3] = [0.0, 0.5, 1.0];

/// Candidate `ln kappa`: the weight of *lift states* (`(p, c)` not joined by an edge) relative
/// to draw states. `kappa > 1` charges every first cover that follows a pen lift `ln kappa`
/// more in `gamma_e` (standing in for the lift it needs), at the price of a larger `rho`.
const LN_KAPPAS: [f64; 12] = [
    0.0, 0.5, 1.0, 2.0, 3.0, 4.0, 6.0, 8.0, 11.0, 15.0, 20.0, 30.0,
];

/// Costs above this are clamped when forming free-move weights `e^{-cost}`, so that no weight
/// underflows to 0 (a larger weight keeps `rho` an upper bound).
const MAX_FREE_COST: f64 = 700.0;

/// Most candidates [`Table::select_extra`] adds to the one best at the start (each costs
/// `O(|E|)` table lookups per state).
const MAX_EXTRA_BOUNDS: usize = 3;

/// Least total gain (nats, summed over the corridor) for which a candidate is added.
const MIN_EXTRA_GAIN: f64 = 0.5;

/// Nodes of at most this degree get a table of first-cover loads (`2^degree` entries); above
/// it the load is bounded by the number of uncovered incident edges.
pub const MAX_LOCAL_DEGREE: usize = 10;

/// The free-move soft adjacency `M` over node states `(p, c)`, `p != c` (row `p * n + c`).
struct FreeMoves<'a> {
    n: usize,
    /// `w[(p * n + c) * n + d]` when tabulated.
    weights: Vec<f64>,
    cost: &'a dyn Fn(u8, usize, usize) -> f64,
}

impl FreeMoves<'_> {
    fn rows(&self) -> impl Iterator<Item = (usize, usize)> + '_ {
        let n = self.n;
        (0..n).flat_map(move |p| (0..n).filter(move |&c| c != p).map(move |c| (p, c)))
    }

    fn weight(&self, p: usize, c: usize, d: usize) -> f64 {
        if self.weights.is_empty() {
            (-(self.cost)(p as u8, c, d).min(MAX_FREE_COST)).exp()
        } else {
            self.weights[(p * self.n + c) * self.n + d]
        }
    }

    /// `u = M v`.
    fn apply(&self, v: &[f64], u: &mut [f64]) {
        let n = self.n;
        for (p, c) in self.rows() {
            u[p * n + c] = (0..n)
                .filter(|&d| d != c)
                .map(|d| self.weight(p, c, d) * v[c * n + d])
                .sum();
        }
    }

    /// `(max, min)` of `u / v` over the rows.
    fn ratios(&self, v: &[f64], u: &[f64]) -> (f64, f64) {
        let (mut hi, mut lo) = (0.0f64, f64::INFINITY);
        for (p, c) in self.rows() {
            let r = u[p * self.n + c] / v[p * self.n + c];
            hi = hi.max(r);
            lo = lo.min(r);
        }
        (hi, lo)
    }

    /// A power-iteration estimate of the Perron vector (the iterate with the smallest
    /// Collatz–Wielandt ratio), at most `iterations` steps of `v <- (M / r + I) v` (same
    /// Perron vector as `M`, aperiodic).
    fn perron(&self, iterations: usize) -> Vec<f64> {
        let n = self.n;
        let mut v = vec![1.0; n * n];
        let mut u = vec![0.0; n * n];
        self.apply(&v, &mut u);
        let (mut hi, mut lo) = self.ratios(&v, &u);
        let mut rho = hi;
        let mut best = v.clone();
        for _ in 0..iterations {
            if hi <= 0.0 || hi - lo <= 1e-9 * hi {
                break;
            }
            let mut top = 0.0f64;
            for (x, y) in v.iter_mut().zip(&u) {
                *x += y / hi;
                top = top.max(*x);
            }
            for x in &mut v {
                *x /= top;
            }
            self.apply(&v, &mut u);
            (hi, lo) = self.ratios(&v, &u);
            if hi < rho {
                rho = hi;
                best.copy_from_slice(&v);
            }
        }
        best
    }
}

impl Table {
    fn matches(&self, theta: &[f64]) -> bool {
        self.theta_bits.len() == theta.len()
            && self
                .theta_bits
                .iter()
                .zip(theta)
                .all(|(&b, t)| b == t.to_bits())
    }

    /// Builds both heuristics' tables for `theta`.
    fn build(process: &CharProcess, theta: &[f64]) -> Self {
        let geometry = process.geometry();
        let n = geometry.num_nodes();
        let edges = process.skeleton().edges().to_vec();
        let mut edge = vec![u8::MAX; n * n];
        for (i, &(a, b)) in edges.iter().enumerate() {
            edge[usize::from(a) * n + usize::from(b)] = i as u8;
            edge[usize::from(b) * n + usize::from(a)] = i as u8;
        }
        let mut incident: Vec<Vec<(usize, u8)>> = vec![Vec::new(); n];
        let mut local = vec![[0u8; 2]; edges.len()];
        for (i, &(a, b)) in edges.iter().enumerate() {
            local[i] = [
                incident[usize::from(a)].len() as u8,
                incident[usize::from(b)].len() as u8,
            ];
            incident[usize::from(a)].push((i, b));
            incident[usize::from(b)].push((i, a));
        }
        let slots = n + 1;
        let slot = |x: u8| if x == NONE { n } else { usize::from(x) };
        let mut costs = vec![0.0; slots * slots * n];
        for p in (0..n as u8).chain([NONE]) {
            for c in (0..n as u8).chain([NONE]) {
                let row = (slot(p) * slots + slot(c)) * n;
                for d in 0..n {
                    costs[row + d] = geometry.cost(p, c, d as u8, theta);
                }
            }
        }
        let cost = |p: u8, c: usize, d: usize| costs[(slot(p) * slots + c) * n + d];
        let mut ln_int = [0.0; 65];
        for (k, x) in ln_int.iter_mut().enumerate().skip(1) {
            *x = (k as f64).ln();
        }

        let sigma = thesis_softmins(&edges, n, &cost);
        let h51_start = sigma.iter().sum();

        let mut table = Self {
            theta_bits: theta.iter().map(|t| t.to_bits()).collect(),
            n,
            full: process.full_mask(),
            edges,
            edge,
            ln_int,
            sigma,
            h51_start,
            bound: Bound {
                bounded: false,
                rho: f64::INFINITY,
                gamma: Vec::new(),
                ln_v: Vec::new(),
                ln_a: Vec::new(),
                ln_load: Vec::new(),
                ln_psi: Vec::new(),
                psi_width: 0,
                h_start: f64::NEG_INFINITY,
            },
            incident,
            local,
            costs: Vec::new(),
            extra: Vec::new(),
        };

        let candidates = table.candidates(&cost, geometry, theta);
        if let Some(best) = candidates
            .iter()
            .max_by(|a, b| a.h_start.total_cmp(&b.h_start))
            .cloned()
        {
            table.bound = best;
        }
        table.extra = table.select_extra(&candidates, &cost);
        table.costs = costs;
        table
    }

    /// The cost of the move `c -> d` after `p -> c` (`p`, `c` node ids or [`NONE`]), or `None`
    /// when some id is out of range (the caller then computes it directly).
    #[inline]
    fn cost(&self, p: u8, c: u8, d: u8) -> Option<f64> {
        let n = self.n;
        let slot = |x: u8| {
            if x == NONE {
                Some(n)
            } else {
                (usize::from(x) < n).then_some(usize::from(x))
            }
        };
        let (p, c) = (slot(p)?, slot(c)?);
        let d = usize::from(d);
        (d < n).then(|| self.costs[(p * (n + 1) + c) * n + d])
    }

    /// The admissible bound for every candidate weight vector (see the module docs).
    fn candidates(
        &self,
        cost: &dyn Fn(u8, usize, usize) -> f64,
        geometry: &crate::features::Geometry,
        theta: &[f64],
    ) -> Vec<Bound> {
        let n = self.n;
        let tabulate = n.saturating_mul(n).saturating_mul(n) <= MAX_TABLE;
        let mut moves = FreeMoves {
            n,
            weights: Vec::new(),
            cost,
        };
        if tabulate {
            let mut w = vec![0.0; n * n * n];
            for (p, c) in moves.rows() {
                for d in (0..n).filter(|&d| d != c) {
                    w[(p * n + c) * n + d] = (-cost(p as u8, c, d).min(MAX_FREE_COST)).exp();
                }
            }
            moves.weights = w;
        }
        let perron_v = if tabulate {
            moves.perron(PERRON_ITERATIONS)
        } else {
            vec![1.0; n * n]
        };
        let (betas, kappas): (&[f64], &[f64]) = if tabulate {
            (&BETAS, &LN_KAPPAS)
        } else {
            (&BETAS[..1], &LN_KAPPAS[..1])
        };
        let mut u = vec![0.0; n * n];
        let mut v = vec![0.0; n * n];
        let mut all = Vec::with_capacity(betas.len() * kappas.len());
        for &beta in betas {
            for &ln_kappa in kappas {
                for (i, x) in v.iter_mut().enumerate() {
                    let lift = self.edge[i] == u8::MAX;
                    *x = (beta * perron_v[i].max(f64::MIN_POSITIVE).ln()
                        + if lift { ln_kappa } else { 0.0 })
                    .exp();
                }
                moves.apply(&v, &mut u);
                let rho = moves.ratios(&v, &u).0;
                all.push(self.candidate(&moves, &v, rho, cost, geometry, theta));
            }
        }
        all
    }

    /// Up to [`MAX_EXTRA_BOUNDS`] candidates to take the maximum with at every state, chosen
    /// greedily by how much they raise the bound along a *corridor*: the states of one
    /// plausible drawing (from the cheapest first draw, always the cheapest uncovered edge at
    /// the current node, else the cheapest move to the start of an uncovered edge). The
    /// candidate best at the start is often not the best deeper in: on real skeletons the
    /// maximum over all candidates needs 20-70% fewer expansions to converge, and a few
    /// chosen ones get most of that at a fraction of the cost. Any set is sound (each
    /// candidate is an admissible bound, and so is their maximum).
    fn select_extra(
        &self,
        candidates: &[Bound],
        cost: &dyn Fn(u8, usize, usize) -> f64,
    ) -> Vec<Bound> {
        if !self.bound.bounded {
            return Vec::new();
        }
        let corridor = self.corridor(cost);
        let mut best: Vec<f64> = corridor
            .iter()
            .map(|s| self.admissible_with(&self.bound, s))
            .collect();
        let candidates: Vec<&Bound> = candidates.iter().filter(|b| b.bounded).collect();
        let values: Vec<Vec<f64>> = candidates
            .iter()
            .map(|b| {
                corridor
                    .iter()
                    .map(|s| self.admissible_with(b, s))
                    .collect()
            })
            .collect();
        let mut extra = Vec::new();
        for _ in 0..MAX_EXTRA_BOUNDS {
            let gain = |vals: &[f64]| -> f64 {
                vals.iter()
                    .zip(&best)
                    .map(|(v, b)| (v - b).max(0.0))
                    .filter(|g| g.is_finite())
                    .sum()
            };
            let Some((i, g)) = values
                .iter()
                .map(|vals| gain(vals))
                .enumerate()
                .max_by(|a, b| a.1.total_cmp(&b.1))
            else {
                break;
            };
            if g < MIN_EXTRA_GAIN {
                break;
            }
            for (b, v) in best.iter_mut().zip(&values[i]) {
                *b = b.max(*v);
            }
            extra.push(candidates[i].clone());
        }
        extra
    }

    /// The node states (previous node set, not a goal) of one greedy drawing; see
    /// [`Table::select_extra`]. `O(|E| (|V| + |E|))`.
    fn corridor(&self, cost: &dyn Fn(u8, usize, usize) -> f64) -> Vec<CharState> {
        let directed = || {
            self.edges
                .iter()
                .enumerate()
                .flat_map(|(e, &(a, b))| [(e, a, b), (e, b, a)])
        };
        let Some((e, a, b)) = directed().min_by(|x, y| {
            cost(NONE, usize::from(x.1), usize::from(x.2)).total_cmp(&cost(
                NONE,
                usize::from(y.1),
                usize::from(y.2),
            ))
        }) else {
            return Vec::new();
        };
        let mut states = Vec::new();
        let mut s = CharState::at(Some(a), b, 1u64 << e);
        while s.covered & self.full != self.full {
            states.push(s);
            let (p, c) = (s.prev, usize::from(s.cur));
            let here = directed()
                .filter(|&(f, x, _)| usize::from(x) == c && s.covered >> f & 1 == 0)
                .min_by(|x, y| {
                    cost(p, c, usize::from(x.2)).total_cmp(&cost(p, c, usize::from(y.2)))
                });
            if let Some((f, _, d)) = here {
                s = CharState::at(Some(s.cur), d, s.covered | 1u64 << f);
                continue;
            }
            let via = |&(_, x, y): &(usize, u8, u8)| {
                cost(p, c, usize::from(x)) + cost(s.cur, usize::from(x), usize::from(y))
            };
            let Some((f, x, y)) = directed()
                .filter(|&(f, x, _)| s.covered >> f & 1 == 0 && usize::from(x) != c)
                .min_by(|u, w| via(u).total_cmp(&via(w)))
            else {
                break;
            };
            states.push(CharState::at(Some(s.cur), x, s.covered));
            s = CharState::at(Some(x), y, s.covered | 1u64 << f);
        }
        states
    }

    /// The bound for weight vector `v` with Collatz–Wielandt ratio `rho`.
    fn candidate(
        &self,
        moves: &FreeMoves<'_>,
        v: &[f64],
        rho: f64,
        cost: &dyn Fn(u8, usize, usize) -> f64,
        geometry: &crate::features::Geometry,
        theta: &[f64],
    ) -> Bound {
        let n = self.n;
        let bounded = rho < 1.0 && rho.is_finite();
        let min_v = moves
            .rows()
            .map(|(p, c)| v[p * n + c])
            .fold(f64::INFINITY, f64::min);
        let ln_v: Vec<f64> = v.iter().map(|x| (x / min_v).ln()).collect();
        let gamma: Vec<f64> = self
            .edges
            .iter()
            .map(|&(a, b)| {
                let mut best = f64::INFINITY;
                for (x, y) in [
                    (usize::from(a), usize::from(b)),
                    (usize::from(b), usize::from(a)),
                ] {
                    for p in (0..n).filter(|&p| p != x && p != y) {
                        let g = cost(p as u8, x, y) + ln_v[p * n + x] - ln_v[x * n + y];
                        best = best.min(g);
                    }
                }
                best
            })
            .collect();
        let mut ln_a = vec![f64::NEG_INFINITY; n * n];
        for c in 0..n {
            for d in (0..n).filter(|&d| d != c) {
                ln_a[c * n + d] = -cost(NONE, c, d) + ln_v[c * n + d];
            }
        }
        // First-cover loads: r_f(p, x) = w(p, x, y) v(x, y) / (g_f v(p, x)) <= 1 (0 for p = y,
        // whose move p -> x covered f), summed over subsets of x's edges, max over p.
        let ln_load: Vec<Vec<f64>> = (0..n)
            .map(|x| {
                let inc = &self.incident[x];
                if inc.len() > MAX_LOCAL_DEGREE {
                    return Vec::new();
                }
                let size = 1usize << inc.len();
                let mut best = vec![0.0f64; size];
                let mut sums = vec![0.0f64; size];
                for p in (0..n).filter(|&p| p != x) {
                    for mask in 1..size {
                        let i = mask.trailing_zeros() as usize;
                        let (f, y) = inc[i];
                        let y = usize::from(y);
                        let r = if p == y {
                            0.0
                        } else {
                            (gamma[f] - cost(p as u8, x, y) - ln_v[p * n + x] + ln_v[x * n + y])
                                .exp()
                                .min(1.0)
                        };
                        sums[mask] = sums[mask & (mask - 1)] + r;
                        best[mask] = best[mask].max(sums[mask]);
                    }
                }
                best.iter().map(|b| b.ln()).collect()
            })
            .collect();
        let (ln_psi, psi_width) = if bounded {
            psi_table(self.edges.len(), rho)
        } else {
            (Vec::new(), 0)
        };
        let mut bound = Bound {
            bounded,
            rho,
            gamma,
            ln_v,
            ln_a,
            ln_load,
            ln_psi,
            psi_width,
            h_start: f64::NEG_INFINITY,
        };
        if bounded {
            let mut acc = LogSumExp::new();
            for c in 0..n {
                let after = self.admissible_with(&bound, &CharState::at(None, c as u8, 0));
                acc.add(-geometry.cost(NONE, NONE, c as u8, theta) - after);
            }
            bound.h_start = -acc.value();
        }
        bound
    }

    /// Eq. 5.1 at `s`.
    fn thesis(&self, s: &CharState) -> f64 {
        let uncovered = !s.covered & self.full;
        if uncovered == 0 {
            return 0.0;
        }
        if s.cur == NONE {
            return self.h51_start;
        }
        let mut rest = uncovered;
        let mut h = 0.0;
        while rest != 0 {
            h += self.sigma[rest.trailing_zeros() as usize];
            rest &= rest - 1;
        }
        h
    }

    /// The admissible bound at `s`: the maximum over the selected candidates.
    fn admissible(&self, s: &CharState) -> f64 {
        let uncovered = !s.covered & self.full;
        if uncovered == 0 || !self.bound.bounded || s.cur == NONE {
            return self.admissible_with(&self.bound, s);
        }
        let info = Uncovered::new(&self.edges, &self.local, uncovered);
        self.extra
            .iter()
            .fold(self.value(&self.bound, s, uncovered, &info), |h, b| {
                h.max(self.value(b, s, uncovered, &info))
            })
    }

    fn admissible_with(&self, bound: &Bound, s: &CharState) -> f64 {
        let uncovered = !s.covered & self.full;
        if uncovered == 0 {
            return 0.0;
        }
        if !bound.bounded {
            return f64::NEG_INFINITY;
        }
        if s.cur == NONE {
            return bound.h_start;
        }
        let info = Uncovered::new(&self.edges, &self.local, uncovered);
        self.value(bound, s, uncovered, &info)
    }

    /// The bound of candidate `bound` at a node state `s` with uncovered edges `uncovered`
    /// (not empty; `bound.bounded`), given their subgraph `info`.
    fn value(&self, bound: &Bound, s: &CharState, uncovered: u64, info: &Uncovered) -> f64 {
        let ln_load = |x: usize| {
            let table = &bound.ln_load[x];
            if table.is_empty() {
                self.ln_int[usize::from(info.deg[x])]
            } else {
                table[info.mask[x] as usize]
            }
        };
        // -ln of the edge factors nu_e(U) g_e: gamma_e - ln nu_e(U).
        let term = |e: usize| {
            let (a, b) = self.edges[e];
            bound.gamma[e] - ln_load(usize::from(a)).max(ln_load(usize::from(b)))
        };
        let mut base = 0.0;
        let mut rest = uncovered;
        while rest != 0 {
            base += term(rest.trailing_zeros() as usize);
            rest &= rest - 1;
        }
        let k = uncovered.count_ones() as usize;
        let c = s.cur;
        let free_needed = info.free_moves_needed(c) as usize;
        if s.prev != NONE {
            // -ln X(p, c, U).
            return base
                - bound.ln_v[usize::from(s.prev) * self.n + usize::from(c)]
                - bound.ln_psi(k, free_needed);
        }
        // (NONE, c, U): one exact backup of X over the moves out of it, with
        // ln X(c, d, U') <= ln v(c, d) - sum_{f in U'} term(f) + ln Psi(|U'|, L'), where for a
        // first cover of e, U' = U \ e and L(c, U) <= L(d, U') = L' (Psi is non-increasing in
        // L), and for a free move U' = U and L' = L(d, U).
        let c = usize::from(c);
        let mut acc = LogSumExp::new();
        for d in (0..self.n).filter(|&d| d != c) {
            let e = self.edge[c * self.n + d];
            let t = if e != u8::MAX && uncovered >> e & 1 == 1 {
                let mut others = 0.0;
                let mut rest = uncovered & !(1u64 << e);
                while rest != 0 {
                    others -= term(rest.trailing_zeros() as usize);
                    rest &= rest - 1;
                }
                others + bound.ln_psi(k - 1, free_needed)
            } else {
                -base + bound.ln_psi(k, info.free_moves_needed(d as u8) as usize)
            };
            acc.add(bound.ln_a[c * self.n + d] + t);
        }
        -acc.value()
    }
}

impl Bound {
    /// `ln Psi(k, L)` (see the module docs). `L` is at most the number of edges; a larger one
    /// is clamped, which only lowers the bound (`Psi` is non-increasing in `L`).
    #[inline]
    fn ln_psi(&self, k: usize, free_needed: usize) -> f64 {
        let l = free_needed.min(self.psi_width - 1);
        self.ln_psi[k * self.psi_width + l]
    }
}

/// `ln Psi(k, L)` for `k <= edges`, `L < edges + 2` (row-major, `edges + 2` per row): the least
/// solution of `Psi(k, L) = rho Psi(k, max(L - 1, 0)) + Psi(k - 1, L)` for `k >= 1` with
/// `Psi(0, 0) = 1`, `Psi(0, L >= 1) = 0` (see the module docs), in log space so that `rho^L`
/// cannot underflow. `O(edges^2)`.
fn psi_table(edges: usize, rho: f64) -> (Vec<f64>, usize) {
    let width = edges + 2;
    let mut ln_psi = vec![f64::NEG_INFINITY; (edges + 1) * width];
    ln_psi[0] = 0.0;
    let ln_rho = rho.ln();
    // Psi(k, 0) = Psi(k - 1, 0) / (1 - rho).
    let ln_stay = -(-rho).ln_1p();
    for k in 1..=edges {
        let (done, row) = ln_psi.split_at_mut(k * width);
        let below = &done[(k - 1) * width..];
        row[0] = below[0] + ln_stay;
        for l in 1..width {
            row[l] = ioc_core::numerics::log_add_exp(ln_rho + row[l - 1], below[l]);
        }
    }
    (ln_psi, width)
}

/// The uncovered subgraph `G_U` of a state: node degrees, components and their odd nodes.
/// Fixed-size stack arrays, `O(|E|)` to build.
struct Uncovered {
    /// `deg_U(x)`.
    deg: [u8; 256],
    /// The uncovered edges at `x` as bits of their index in `incident[x]` (only read for
    /// nodes of degree at most [`MAX_LOCAL_DEGREE`]).
    mask: [u16; 256],
    /// Union-find parent (valid for nodes with `deg > 0`).
    parent: [u8; 256],
    /// At a component's root: its number of odd-degree nodes.
    odd: [u8; 256],
    /// `T(U) = sum over components of max(1, odd / 2)`: the fewest trails covering `G_U`.
    trails: u32,
}

impl Uncovered {
    fn new(edges: &[(u8, u8)], local: &[[u8; 2]], uncovered: u64) -> Self {
        let mut info = Self {
            deg: [0; 256],
            mask: [0; 256],
            parent: [0; 256],
            odd: [0; 256],
            trails: 0,
        };
        let mut rest = uncovered;
        while rest != 0 {
            let e = rest.trailing_zeros() as usize;
            let (a, b) = edges[e];
            for (x, i) in [(a, local[e][0]), (b, local[e][1])] {
                if info.deg[usize::from(x)] == 0 {
                    info.parent[usize::from(x)] = x;
                }
                info.deg[usize::from(x)] += 1;
                info.mask[usize::from(x)] |= 1u16 << (i & 15);
            }
            let (ra, rb) = (info.find(a), info.find(b));
            if ra != rb {
                info.parent[usize::from(ra)] = rb;
            }
            rest &= rest - 1;
        }
        // Odd nodes per component, then the trail count.
        let mut rest = uncovered;
        let mut seen = [false; 256];
        while rest != 0 {
            let (a, b) = edges[rest.trailing_zeros() as usize];
            for x in [a, b] {
                if !seen[usize::from(x)] {
                    seen[usize::from(x)] = true;
                    let r = info.find(x);
                    info.odd[usize::from(r)] += info.deg[usize::from(x)] & 1;
                }
            }
            rest &= rest - 1;
        }
        let mut rest = uncovered;
        let mut counted = [false; 256];
        while rest != 0 {
            let (a, _) = edges[rest.trailing_zeros() as usize];
            let r = info.find(a);
            if !counted[usize::from(r)] {
                counted[usize::from(r)] = true;
                info.trails += u32::from(info.odd[usize::from(r)] / 2).max(1);
            }
            rest &= rest - 1;
        }
        info
    }

    fn find(&mut self, mut x: u8) -> u8 {
        while self.parent[usize::from(x)] != x {
            let grand = self.parent[usize::from(self.parent[usize::from(x)])];
            self.parent[usize::from(x)] = grand;
            x = grand;
        }
        x
    }

    /// The root without path compression.
    fn root(&self, mut x: u8) -> u8 {
        while self.parent[usize::from(x)] != x {
            x = self.parent[usize::from(x)];
        }
        x
    }

    /// `L(c, U)`: the fewest free moves (lifts or retraces) of any completion from node `c`
    /// when free moves may go anywhere: `T(U) - 1`, plus 1 if `c` is not on `G_U` or is an
    /// even node of a component with odd nodes (a trail starting there is one more trail).
    fn free_moves_needed(&self, c: u8) -> u32 {
        if self.trails == 0 {
            return 0;
        }
        let x = usize::from(c);
        let extra =
            self.deg[x] == 0 || (self.deg[x] % 2 == 0 && self.odd[usize::from(self.root(c))] > 0);
        self.trails - 1 + u32::from(extra)
    }
}

/// Eq. 5.1's `sigma_e`: softmin over both directions and every previous transition (none, or a
/// node other than the edge's ends).
fn thesis_softmins(
    edges: &[(u8, u8)],
    n: usize,
    cost: &dyn Fn(u8, usize, usize) -> f64,
) -> Vec<f64> {
    edges
        .iter()
        .map(|&(a, b)| {
            let mut acc = LogSumExp::new();
            for (x, y) in [
                (usize::from(a), usize::from(b)),
                (usize::from(b), usize::from(a)),
            ] {
                acc.add(-cost(NONE, x, y));
                for p in (0..n).filter(|&p| p != x && p != y) {
                    acc.add(-cost(p as u8, x, y));
                }
            }
            -acc.value()
        })
        .collect()
}

/// The per-`theta` table of a process, rebuilt when `theta` changes (bit-exact comparison).
#[derive(Debug, Default)]
pub(crate) struct Cache {
    slot: RwLock<Option<Arc<Table>>>,
}

impl Cache {
    /// Runs `f` on the table of `theta`, building it first if the cached one is for another
    /// `theta`. Only ever called with a valid `theta` ([`valid_theta`]), so a cached table
    /// always belongs to one.
    fn with<R>(&self, process: &CharProcess, theta: &[f64], f: impl FnOnce(&Table) -> R) -> R {
        {
            let guard = self.slot.read().unwrap_or_else(PoisonError::into_inner);
            if let Some(table) = guard.as_ref().filter(|t| t.matches(theta)) {
                return f(table);
            }
        }
        let table = Arc::new(Table::build(process, theta));
        let out = f(&table);
        *self.slot.write().unwrap_or_else(PoisonError::into_inner) = Some(table);
        out
    }
}

fn valid_theta(theta: &[f64]) -> bool {
    theta.len() == NUM_FEATURES && theta.iter().all(|t| t.is_finite())
}

impl CharProcess {
    /// The cost `theta . f` of the move `s -> d`, looked up in the per-`theta` table (built on
    /// first use, shared with the heuristic); computed directly for an invalid `theta` or an
    /// out-of-range key. Bit-identical to [`crate::features::Geometry::cost`] either way.
    #[inline]
    pub(crate) fn tabulated_cost(&self, s: &CharState, d: u8, theta: &[f64]) -> f64 {
        let direct = || self.geometry().cost(s.prev, s.cur, d, theta);
        if !valid_theta(theta) {
            return direct();
        }
        self.cache()
            .with(self, theta, |t| t.cost(s.prev, s.cur, d))
            .unwrap_or_else(direct)
    }

    /// The heuristic `kind` at `s` under `theta`: `0` at goals; `-inf` at non-goals when `theta`
    /// does not have 28 finite entries (and, for the admissible bound, when `rho >= 1`); never
    /// `NaN`. The admissible bound holds at every *consistent* state (an edge joining the
    /// previous and current node is covered), which includes every reachable one; a key that
    /// breaks this may get `+inf`. The first call for a new `theta` builds its table (see the
    /// module docs); later calls are `O(|E|)`.
    #[must_use]
    pub fn heuristic_value(&self, kind: HeuristicKind, s: &CharState, theta: &[f64]) -> f64 {
        if self.full_mask() & !s.covered == 0 {
            return 0.0;
        }
        if !valid_theta(theta) {
            return f64::NEG_INFINITY;
        }
        self.cache().with(self, theta, |t| match kind {
            HeuristicKind::Admissible => t.admissible(s),
            HeuristicKind::Thesis => t.thesis(s),
        })
    }

    /// `rho`, the admissible bound's upper bound on the spectral radius of the free-move soft
    /// adjacency under `theta` (the bound is finite iff `rho < 1`); `NaN` for an invalid `theta`.
    #[must_use]
    pub fn free_move_spectral_bound(&self, theta: &[f64]) -> f64 {
        if !valid_theta(theta) {
            return f64::NAN;
        }
        self.cache().with(self, theta, |t| t.bound.rho)
    }
}

/// Admissibility of a heuristic measured against exact `h_soft` on every relevant state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AdmissibilityStats {
    /// Relevant states compared (reachable from the start and able to reach a goal).
    pub states: usize,
    /// States where `h_hat > h_soft` (beyond `1e-9 (1 + |h_soft|)`).
    pub violations: usize,
    /// Largest `h_hat - h_soft` (nats; `<= 0` for an admissible heuristic).
    pub worst: f64,
    /// Mean `h_soft - h_hat` over states where `h_hat` is finite (the looseness).
    pub mean_gap: f64,
    /// `h_soft(start)` and `h_hat(start)`.
    pub start_h_soft: f64,
    /// `h_hat(start)`.
    pub start_h_hat: f64,
}

/// Solves the process exactly ([`ioc_core::exact::sparse`]) and compares heuristic `kind` with
/// `h_soft` at every relevant state. Fails when the exact solve does (too many states,
/// divergent `Z`, ...). Cost: that of the exact solve plus `O(|E|)` per state.
pub fn measure_admissibility(
    process: &CharProcess,
    theta: &[f64],
    kind: HeuristicKind,
) -> ioc_core::Result<AdmissibilityStats> {
    let options = ExactOptions {
        expected_features: false,
        ..ExactOptions::default()
    };
    let exact = sparse(process, theta, &options)?;
    let mut violations = 0;
    let mut worst = f64::NEG_INFINITY;
    let (mut gap, mut finite) = (0.0, 0usize);
    for (s, &h) in exact.states.iter().zip(&exact.h_soft) {
        let hat = process.heuristic_value(kind, s, theta);
        if hat > h + 1e-9 * (1.0 + h.abs()) {
            violations += 1;
        }
        worst = worst.max(hat - h);
        if hat.is_finite() {
            gap += h - hat;
            finite += 1;
        }
    }
    Ok(AdmissibilityStats {
        states: exact.states.len(),
        violations,
        worst,
        mean_gap: if finite > 0 {
            gap / finite as f64
        } else {
            f64::INFINITY
        },
        start_h_soft: exact.h_soft[0],
        start_h_hat: process.heuristic_value(kind, &CharState::START, theta),
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::skeleton::Skeleton;

    /// The relaxed fewest free moves by dynamic programming over subsets (free moves may go
    /// to any other node): `L(c, {}) = 0`,
    /// `L(c, U) = min(min_{e = {c, d} in U} L(d, U \ e), 1 + min_{d != c} A(d, U))`.
    fn brute_force(n: usize, edges: &[(u8, u8)]) -> Vec<Vec<u32>> {
        let m = edges.len();
        let mut l = vec![vec![0u32; n]; 1 << m];
        for u in 1usize..1 << m {
            let direct: Vec<u32> = (0..n)
                .map(|c| {
                    (0..m)
                        .filter(|&e| u >> e & 1 == 1)
                        .filter_map(|e| {
                            let (a, b) = edges[e];
                            let d = if usize::from(a) == c {
                                b
                            } else if usize::from(b) == c {
                                a
                            } else {
                                return None;
                            };
                            Some(l[u & !(1 << e)][usize::from(d)])
                        })
                        .min()
                        .unwrap_or(u32::MAX)
                })
                .collect();
            for c in 0..n {
                let jump = (0..n)
                    .filter(|&d| d != c)
                    .map(|d| direct[d].saturating_add(1))
                    .min()
                    .unwrap_or(u32::MAX);
                l[u][c] = direct[c].min(jump);
            }
        }
        l
    }

    #[test]
    fn free_moves_needed_is_the_relaxed_minimum() {
        let graphs: Vec<(usize, Vec<(u8, u8)>)> = vec![
            (3, vec![(0, 1), (1, 2)]),
            (5, vec![(0, 1), (1, 2), (1, 3), (1, 4)]),
            (5, vec![(0, 1), (1, 2), (2, 0), (2, 3), (3, 4), (4, 2)]),
            (6, vec![(0, 1), (2, 3), (4, 5), (1, 2)]),
            (
                6,
                vec![(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3), (4, 5)],
            ),
            (
                7,
                vec![(0, 1), (1, 2), (3, 4), (4, 5), (1, 6), (6, 4), (2, 5)],
            ),
        ];
        for (n, edges) in graphs {
            let want = brute_force(n, &edges);
            let mut local = vec![[0u8; 2]; edges.len()];
            let mut count = vec![0u8; n];
            for (i, &(a, b)) in edges.iter().enumerate() {
                local[i] = [count[usize::from(a)], count[usize::from(b)]];
                count[usize::from(a)] += 1;
                count[usize::from(b)] += 1;
            }
            for u in 0u64..1 << edges.len() {
                let info = Uncovered::new(&edges, &local, u);
                for (c, &expected) in want[u as usize].iter().enumerate() {
                    assert_eq!(
                        info.free_moves_needed(c as u8),
                        expected,
                        "{edges:?} U {u:b} c {c}"
                    );
                }
            }
        }
    }

    /// `Psi` is non-increasing in `L`, solves its recursion, and is never above the closed form
    /// `(1 - phi)^{-k} (rho / phi)^L` it replaced, for any `phi in [rho, 1)`.
    #[test]
    fn psi_table_is_monotone_and_below_the_closed_form() {
        for rho in [1e-9, 1e-4, 0.02, 0.3, 0.9] {
            let edges = 12;
            let (ln_psi, width) = psi_table(edges, rho);
            let at = |k: usize, l: usize| ln_psi[k * width + l];
            for k in 0..=edges {
                for l in 1..width {
                    assert!(at(k, l) <= at(k, l - 1), "rho {rho} k {k} L {l}");
                }
                for phi in [rho, 0.05, 0.2, 0.5, 0.9, 0.99]
                    .into_iter()
                    .filter(|&f| f >= rho)
                {
                    for l in 0..width {
                        let closed = -(k as f64) * (-phi).ln_1p() + l as f64 * (rho / phi).ln();
                        assert!(at(k, l) <= closed + 1e-9, "rho {rho} phi {phi} k {k} L {l}");
                    }
                }
            }
            for k in 1..=edges {
                let want = (ln_psi[(k - 1) * width] - (-rho).ln_1p()).exp();
                assert!((at(k, 0).exp() - want).abs() <= 1e-12 * want);
                for l in 1..width {
                    let want = rho * at(k, l - 1).exp() + at(k - 1, l).exp();
                    assert!((at(k, l).exp() - want).abs() <= 1e-9 * want.max(1e-300));
                }
            }
        }
    }

    /// The tabulated move costs are bit-identical to the direct computation, for every key
    /// including the start and out-of-range ids.
    #[test]
    fn tabulated_costs_are_exact() {
        use ioc_core::TransitionFeatures;
        let skeleton = Skeleton::new(
            vec![[0.1, 0.1], [0.9, 0.1], [0.5, 0.9], [0.5, 0.5], [0.5, 0.5]],
            vec![(0, 1), (1, 2), (2, 0), (3, 4)],
        )
        .unwrap();
        let p = CharProcess::new(skeleton);
        let theta: Vec<f64> = (0..NUM_FEATURES).map(|i| 0.1 + 0.37 * i as f64).collect();
        for prev in [0, 1, 2, 3, 4, 7, NONE] {
            for cur in [0, 1, 2, 3, 4, 7, NONE] {
                let s = CharState {
                    covered: 0,
                    prev,
                    cur,
                };
                for d in 0..9u8 {
                    let direct = p.geometry().cost(prev, cur, d, &theta);
                    let looked_up = p.cost(&s, ioc_core::ActionId::from(d), &theta);
                    assert_eq!(direct.to_bits(), looked_up.to_bits(), "{s:?} -> {d}");
                }
            }
        }
    }

    /// No NaN for any key (consistent or not) and extreme weights; goals give 0.
    #[test]
    fn never_nan() {
        let skeleton = Skeleton::new(
            vec![[0.1, 0.1], [0.9, 0.1], [0.5, 0.9], [0.5, 0.5], [0.5, 0.5]],
            vec![(0, 1), (1, 2), (2, 0), (3, 4)],
        )
        .unwrap();
        let p = CharProcess::new(skeleton);
        let mut thetas = vec![
            vec![0.0; NUM_FEATURES],
            vec![1e6; NUM_FEATURES],
            vec![1.0; 28],
        ];
        thetas.push(
            (0..28)
                .map(|i| if i % 2 == 0 { 0.0 } else { 900.0 })
                .collect(),
        );
        for theta in &thetas {
            for prev in [0, 1, 2, 3, 4, NONE] {
                for cur in [0, 1, 2, 3, 4, NONE] {
                    for covered in 0u64..16 {
                        let s = CharState { covered, prev, cur };
                        for kind in [HeuristicKind::Admissible, HeuristicKind::Thesis] {
                            let h = p.heuristic_value(kind, &s, theta);
                            assert!(!h.is_nan(), "{s:?} {kind:?} {theta:?}");
                            if covered == 15 {
                                assert!(h.abs() < 1e-300);
                            }
                        }
                    }
                }
            }
        }
        assert!(
            p.heuristic_value(HeuristicKind::Admissible, &CharState::START, &[1.0])
                .is_infinite()
        );
        assert!(p.free_move_spectral_bound(&[f64::NAN; 28]).is_nan());
    }
}
