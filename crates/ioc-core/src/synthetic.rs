//! Synthetic graphs for the inference comparisons of thesis section 4 ("Inference Comparisons
//! on Synthetic Data", Figure 4.2): a random full cost matrix and a random 4-connected grid.
//!
//! Both generators are fixed (chosen before any timing and not tuned afterwards):
//!
//! - [`FullGraph`] `{ n, seed, start, goal }`: a random full cost matrix over `n` nodes (every
//!   `i -> j`, self-loops included; the goal is terminal). `cost(i, j) = ln(n) + X_ij` with
//!   `X_ij ~ Exponential(1)`.
//! - [`GridGraph`] `{ width, height, seed }`: a 4-connected grid with directed edges to the
//!   up / down / left / right neighbours that exist; `cost(u -> v) = ln(4) + X_uv` with
//!   `X_uv ~ Exponential(1)`. Start is the corner `(0, 0)`, goal the opposite corner
//!   `(width - 1, height - 1)`; state `y * width + x`.
//!
//! # Randomness
//!
//! Nothing is stored: each `X` is drawn from a counter-based hash of `(seed, i, j)`
//! (splitmix64-style mixing) turned into a uniform `u` in `(0, 1]`, and `X = -ln u`. Any edge
//! is therefore reproducible on its own, in any order, from any thread.
//!
//! # Why the `ln(out-degree)` shift
//!
//! With `D` the out-degree (`n` on the full graph; 4, the largest, on the grid), the soft
//! adjacency of an edge is `e^{-cost} = e^{-X} / D = u / D`. Because `u <= 1`, every row sum
//! `sum_j u_ij / D` is at most 1 for every draw. Restricted to the non-goal states the matrix
//! is irreducible (both graphs stay strongly connected without the goal) and the rows of the
//! goal's predecessors lose their goal edge's mass, so its spectral radius is below 1 and the
//! series `Z = sum_k A^k` converges. `ln(D)` is the smallest shift that guarantees this for every
//! draw (a row sum can come arbitrarily close to 1). In expectation a full row sums to
//! `E[e^{-X}] = E[u] = 1/2`, so the spectral radius of the soft adjacency is about
//! 0.5. (Measured: 0.500 on a 2,000-node full graph, where all row sums concentrate at 1/2;
//! 0.59 on a 300 x 300 grid, where each row has only four random weights and the spectral
//! radius sits above the mean row sum.)
//!
//! Each graph has one feature per transition, equal to its cost, so `theta = [1.0]` gives the
//! costs above. Both bounds ([`CostToGoBound`], [`CostFromStartBound`]) are `-inf`, which is
//! always admissible; the experiments replace the heuristic with `alpha * h_soft` via
//! [`Guided`](crate::Guided).

use crate::graph::{
    ActionId, CostFromStartBound, CostToGoBound, Predecessors, StateSpace, Successors, Transition,
    TransitionFeatures,
};

/// splitmix64 finaliser: a bijective avalanche mix of 64 bits.
#[inline]
const fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
    z ^ (z >> 31)
}

/// Golden-ratio increment of splitmix64, used to separate the seed from the counter.
const GAMMA: u64 = 0x9e37_79b9_7f4a_7c15;

/// Uniform `u` in `(0, 1]` for the edge `(i, j)` under `seed`: 53 hashed bits, plus one, over
/// `2^53`.
#[inline]
fn edge_uniform(seed: u64, i: u32, j: u32) -> f64 {
    let counter = (u64::from(i) << 32) | u64::from(j);
    let h = mix64(mix64(seed.wrapping_add(GAMMA)) ^ counter.wrapping_mul(GAMMA));
    ((h >> 11) + 1) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// `X ~ Exponential(1)` for the edge `(i, j)`: `-ln u`, which is `>= 0`.
#[inline]
fn edge_exponential(seed: u64, i: u32, j: u32) -> f64 {
    -edge_uniform(seed, i, j).ln()
}

/// A random full cost matrix over `n` nodes: every node has an edge to every node (self-loops
/// included) of cost `ln(n) + X_ij`, `X_ij ~ Exponential(1)`; the goal is terminal. See the
/// [module docs](self) for the rationale.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FullGraph {
    /// Number of nodes; states are `0..n`.
    pub n: u32,
    /// Seed of the edge costs and of the start / goal choice.
    pub seed: u64,
    /// Start node.
    pub start: u32,
    /// Goal node (terminal), distinct from `start`.
    pub goal: u32,
    /// `ln(n)`, computed once: it is added to every one of the `n^2` edge costs.
    log_n: f64,
}

impl FullGraph {
    /// A full graph over `n >= 2` nodes with start and goal drawn (distinct) from `seed`.
    #[must_use]
    pub fn new(n: u32, seed: u64) -> Self {
        assert!(n >= 2, "a full graph needs at least two nodes");
        let start = (mix64(seed ^ 0x5354_4152_5400_0001) % u64::from(n)) as u32;
        let offset = 1 + (mix64(seed ^ 0x474f_414c_0000_0002) % u64::from(n - 1)) as u32;
        let goal = ((u64::from(start) + u64::from(offset)) % u64::from(n)) as u32;
        Self {
            n,
            seed,
            start,
            goal,
            log_n: f64::from(n).ln(),
        }
    }

    /// `ln(n)`: the per-edge shift.
    #[inline]
    #[must_use]
    pub fn shift(&self) -> f64 {
        self.log_n
    }

    /// Cost of the edge `i -> j` (reproducible, always `>= ln(n) > 0`).
    #[inline]
    #[must_use]
    pub fn edge_cost(&self, i: u32, j: u32) -> f64 {
        self.shift() + edge_exponential(self.seed, i, j)
    }

    /// Number of directed edges out of non-goal states: `(n - 1) * n`.
    #[must_use]
    pub fn num_edges(&self) -> u64 {
        u64::from(self.n - 1) * u64::from(self.n)
    }
}

impl StateSpace for FullGraph {
    type State = u32;
    fn start(&self) -> u32 {
        self.start
    }
    fn is_goal(&self, s: &u32) -> bool {
        *s == self.goal
    }
}

impl Successors for FullGraph {
    fn successors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        if *s == self.goal {
            return;
        }
        out.reserve(self.n as usize);
        out.extend((0..self.n).map(|j| Transition::deterministic(j, j)));
    }
}

impl Predecessors for FullGraph {
    fn goal(&self) -> u32 {
        self.goal
    }
    fn predecessors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        let target = *s;
        out.reserve(self.n as usize);
        out.extend(
            (0..self.n)
                .filter(|&i| i != self.goal)
                .map(|i| Transition::deterministic(target, i)),
        );
    }
}

impl TransitionFeatures for FullGraph {
    fn num_features(&self) -> usize {
        1
    }
    fn features(&self, s: &u32, action: ActionId, out: &mut [f64]) {
        out[0] = self.edge_cost(*s, action);
    }
    fn cost(&self, s: &u32, action: ActionId, theta: &[f64]) -> f64 {
        theta[0] * self.edge_cost(*s, action)
    }
}

impl CostToGoBound for FullGraph {
    fn cost_to_go_bound(&self, _s: &u32, _theta: &[f64]) -> f64 {
        f64::NEG_INFINITY
    }
}

impl CostFromStartBound for FullGraph {
    fn cost_from_start_bound(&self, _s: &u32, _theta: &[f64]) -> f64 {
        f64::NEG_INFINITY
    }
}

/// Direction of a grid move; its discriminant is the [`ActionId`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Dir {
    Up = 0,
    Down = 1,
    Left = 2,
    Right = 3,
}

impl Dir {
    const ALL: [Self; 4] = [Self::Up, Self::Down, Self::Left, Self::Right];

    const fn from_action(action: ActionId) -> Self {
        match action {
            0 => Self::Up,
            1 => Self::Down,
            2 => Self::Left,
            _ => Self::Right,
        }
    }

    const fn opposite(self) -> Self {
        match self {
            Self::Up => Self::Down,
            Self::Down => Self::Up,
            Self::Left => Self::Right,
            Self::Right => Self::Left,
        }
    }
}

/// A 4-connected `width x height` grid with directed edges to the neighbours that exist, of
/// cost `ln(4) + X_uv`, `X_uv ~ Exponential(1)`. Start `(0, 0)`, goal
/// `(width - 1, height - 1)` (terminal); state `y * width + x`. Action ids: 0 up (`y - 1`),
/// 1 down (`y + 1`), 2 left (`x - 1`), 3 right (`x + 1`). See the [module docs](self).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GridGraph {
    /// Number of columns.
    pub width: u32,
    /// Number of rows.
    pub height: u32,
    /// Seed of the edge costs.
    pub seed: u64,
}

impl GridGraph {
    /// A `width x height` grid with at least two cells, costs drawn from `seed`.
    #[must_use]
    pub fn new(width: u32, height: u32, seed: u64) -> Self {
        assert!(width >= 1 && height >= 1, "empty grid");
        assert!(
            u64::from(width) * u64::from(height) >= 2,
            "a grid needs at least two cells"
        );
        assert!(
            u32::try_from(u64::from(width) * u64::from(height)).is_ok(),
            "grid too large for u32 states"
        );
        Self {
            width,
            height,
            seed,
        }
    }

    /// Number of cells (states).
    #[must_use]
    pub fn num_nodes(&self) -> u64 {
        u64::from(self.width) * u64::from(self.height)
    }

    /// The state of cell `(x, y)`.
    #[inline]
    #[must_use]
    pub fn state(&self, x: u32, y: u32) -> u32 {
        y * self.width + x
    }

    /// The cell `(x, y)` of state `s`.
    #[inline]
    #[must_use]
    pub fn cell(&self, s: u32) -> (u32, u32) {
        (s % self.width, s / self.width)
    }

    /// The goal state, corner `(width - 1, height - 1)`.
    #[inline]
    #[must_use]
    pub fn goal_state(&self) -> u32 {
        self.state(self.width - 1, self.height - 1)
    }

    /// `ln(4)`: the per-edge shift (the largest out-degree).
    #[inline]
    #[must_use]
    pub fn shift() -> f64 {
        4f64.ln()
    }

    /// The neighbour of `s` in direction `d`, if it exists.
    #[inline]
    fn neighbour(&self, s: u32, d: Dir) -> Option<u32> {
        let (x, y) = self.cell(s);
        match d {
            Dir::Up if y > 0 => Some(s - self.width),
            Dir::Down if y + 1 < self.height => Some(s + self.width),
            Dir::Left if x > 0 => Some(s - 1),
            Dir::Right if x + 1 < self.width => Some(s + 1),
            _ => None,
        }
    }

    /// Cost of the edge `u -> v` between neighbouring cells (reproducible, `>= ln 4 > 0`).
    #[inline]
    #[must_use]
    pub fn edge_cost(&self, u: u32, v: u32) -> f64 {
        Self::shift() + edge_exponential(self.seed, u, v)
    }

    /// Number of directed edges out of non-goal states.
    #[must_use]
    pub fn num_edges(&self) -> u64 {
        let (w, h) = (u64::from(self.width), u64::from(self.height));
        // 2 * (horizontal + vertical) undirected edges, minus the goal's out-edges.
        let all = 2 * ((w - 1) * h + w * (h - 1));
        let goal_out = u64::from(w > 1) + u64::from(h > 1);
        all - goal_out
    }
}

impl StateSpace for GridGraph {
    type State = u32;
    fn start(&self) -> u32 {
        0
    }
    fn is_goal(&self, s: &u32) -> bool {
        *s == self.goal_state()
    }
}

impl Successors for GridGraph {
    fn successors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        if self.is_goal(s) {
            return;
        }
        for d in Dir::ALL {
            if let Some(v) = self.neighbour(*s, d) {
                out.push(Transition::deterministic(d as ActionId, v));
            }
        }
    }
}

impl Predecessors for GridGraph {
    fn goal(&self) -> u32 {
        self.goal_state()
    }
    fn predecessors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        let goal = self.goal_state();
        for d in Dir::ALL {
            if let Some(p) = self.neighbour(*s, d) {
                if p != goal {
                    // The forward move p -> s goes in the opposite direction.
                    out.push(Transition::deterministic(d.opposite() as ActionId, p));
                }
            }
        }
    }
}

impl TransitionFeatures for GridGraph {
    fn num_features(&self) -> usize {
        1
    }
    fn features(&self, s: &u32, action: ActionId, out: &mut [f64]) {
        out[0] = self.cost(s, action, &[1.0]);
    }
    fn cost(&self, s: &u32, action: ActionId, theta: &[f64]) -> f64 {
        let v = self
            .neighbour(*s, Dir::from_action(action))
            .expect("grid action leads off the grid");
        theta[0] * self.edge_cost(*s, v)
    }
}

impl CostToGoBound for GridGraph {
    fn cost_to_go_bound(&self, _s: &u32, _theta: &[f64]) -> f64 {
        f64::NEG_INFINITY
    }
}

impl CostFromStartBound for GridGraph {
    fn cost_from_start_bound(&self, _s: &u32, _theta: &[f64]) -> f64 {
        f64::NEG_INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::collections::HashMap;

    fn succ_map<G: Successors<State = u32> + TransitionFeatures>(
        g: &G,
        s: u32,
    ) -> HashMap<u32, f64> {
        let mut out = Vec::new();
        g.successors(&s, &mut out);
        out.iter()
            .map(|t| (t.next, g.cost(&s, t.action, &[1.0])))
            .collect()
    }

    fn pred_map<G: Predecessors<State = u32> + TransitionFeatures>(
        g: &G,
        s: u32,
    ) -> HashMap<u32, f64> {
        let mut out = Vec::new();
        g.predecessors(&s, &mut out);
        out.iter()
            .map(|t| (t.next, g.cost(&t.next, t.action, &[1.0])))
            .collect()
    }

    /// `t in succ(s)` with cost `c` iff `s in pred(t)` with cost `c`, over all states.
    fn check_consistency<G>(g: &G, nodes: u32)
    where
        G: Successors<State = u32> + Predecessors<State = u32> + TransitionFeatures,
    {
        let succs: Vec<_> = (0..nodes).map(|s| succ_map(g, s)).collect();
        let preds: Vec<_> = (0..nodes).map(|s| pred_map(g, s)).collect();
        for s in 0..nodes {
            for (&t, &c) in &succs[s as usize] {
                let back = preds[t as usize].get(&s).copied();
                assert_eq!(back.map(f64::to_bits), Some(c.to_bits()), "edge {s}->{t}");
            }
            for (&p, &c) in &preds[s as usize] {
                let fwd = succs[p as usize].get(&s).copied();
                assert_eq!(fwd.map(f64::to_bits), Some(c.to_bits()), "edge {p}->{s}");
            }
        }
    }

    fn row_mass<G: Successors<State = u32> + TransitionFeatures>(g: &G, s: u32) -> f64 {
        succ_map(g, s).values().map(|c| (-c).exp()).sum()
    }

    #[test]
    fn uniforms_are_in_unit_interval_and_exponentials_have_mean_one() {
        let k = 200_000u32;
        let mut sum = 0.0;
        for i in 0..k {
            let u = edge_uniform(7, i, i.wrapping_mul(31));
            assert!(u > 0.0 && u <= 1.0);
            sum += edge_exponential(7, i, i.wrapping_mul(31));
        }
        let mean = sum / f64::from(k);
        assert!((mean - 1.0).abs() < 0.01, "mean {mean}");
    }

    #[test]
    fn full_graph_costs_reproducible_and_positive() {
        let g = FullGraph::new(50, 3);
        let h = FullGraph::new(50, 3);
        assert_eq!(g, h);
        assert_ne!(g.start, g.goal);
        for i in 0..50 {
            for j in 0..50 {
                let c = g.edge_cost(i, j);
                assert!(c >= g.shift() && c.is_finite());
                assert_eq!(c.to_bits(), h.edge_cost(i, j).to_bits());
                let mut f = [0.0];
                g.features(&i, j, &mut f);
                assert_eq!(f[0].to_bits(), c.to_bits());
            }
        }
        assert_ne!(
            g.edge_cost(1, 2).to_bits(),
            FullGraph::new(50, 4).edge_cost(1, 2).to_bits()
        );
    }

    #[test]
    fn full_graph_row_sums_below_one() {
        let g = FullGraph::new(400, 11);
        let mut total = 0.0;
        for s in (0..400).filter(|&s| s != g.goal) {
            let m = row_mass(&g, s);
            assert!(m < 1.0, "row {s} mass {m}");
            total += m;
        }
        let mean = total / 399.0;
        assert!((mean - 0.5).abs() < 0.02, "mean row mass {mean}");
    }

    #[test]
    fn full_graph_successors_predecessors_consistent() {
        for seed in 0..3 {
            let g = FullGraph::new(17, seed);
            check_consistency(&g, 17);
            assert!(succ_map(&g, g.goal).is_empty());
            assert_eq!(succ_map(&g, g.start).len(), 17);
        }
    }

    #[test]
    fn grid_costs_reproducible_and_positive() {
        let g = GridGraph::new(9, 7, 5);
        for s in 0..63 {
            for (&t, &c) in &succ_map(&g, s) {
                assert!(c >= GridGraph::shift() && c.is_finite());
                assert_eq!(
                    c.to_bits(),
                    GridGraph::new(9, 7, 5).edge_cost(s, t).to_bits()
                );
            }
        }
        assert_eq!(g.start(), 0);
        assert_eq!(g.cell(g.goal_state()), (8, 6));
    }

    #[test]
    fn grid_row_sums_below_one() {
        let g = GridGraph::new(30, 20, 1);
        let mut total = 0.0;
        let mut count = 0.0;
        for s in (0..600).filter(|s| !g.is_goal(s)) {
            let m = row_mass(&g, s);
            assert!(m < 1.0, "row {s} mass {m}");
            let (x, y) = g.cell(s);
            if x > 0 && y > 0 && x + 1 < 30 && y + 1 < 20 {
                total += m;
                count += 1.0;
            }
        }
        let mean = total / count;
        assert!((mean - 0.5).abs() < 0.05, "mean interior row mass {mean}");
    }

    #[test]
    fn grid_successors_predecessors_consistent() {
        for (w, h) in [(1, 2), (2, 1), (2, 2), (5, 4), (7, 1)] {
            let g = GridGraph::new(w, h, 9);
            check_consistency(&g, w * h);
            let edges: usize = (0..w * h).map(|s| succ_map(&g, s).len()).sum();
            assert_eq!(edges as u64, g.num_edges(), "{w}x{h}");
        }
        let g = GridGraph::new(3, 3, 0);
        assert_eq!(succ_map(&g, 4).len(), 4);
        assert_eq!(succ_map(&g, 0).len(), 2);
    }
}
