//! An admissible heuristic for `SoftStar` on the roadmap: a lower bound `h_hat(v) <= h_soft(v)
//! = -ln sum_{paths v -> goal} e^{-cost(path)}` (which can be *below* the least path cost when
//! many paths exist).
//!
//! # Per-transition lower bound
//!
//! Every feature is non-negative and has a known kind ([`super::features::FeatureKind`]), so
//! for weights `theta` every transition `e` costs at least
//!
//! ```text
//! cost(e) >= c0 + c1 len(e)
//! ```
//!
//! - `c0 = theta_constant + sum over unit features and flags of min(0, theta_i) + sum over
//!   counts of m min(0, theta_i) + sum over histograms of m min_b theta_b` (each of the `m`
//!   samples falls in exactly one bin of a histogram), plus `theta_length l_max /
//!   LENGTH_SCALE` when `theta_length < 0` (`l_max` bounds every transition's length) and
//!   `theta_goal_distance` when that is negative (the feature is at most 1);
//! - `c1 = max(theta_length, 0) / LENGTH_SCALE` per radian of joint-space length.
//!
//! A positive goal-distance weight is charged through the destination terms below (the
//! feature `f_goal(t) = |t - goal| / diameter` is a property of the destination `t`).
//!
//! # Path bound
//!
//! Consider the *unblocked* graph of a scene: every roadmap edge (whether or not the scene's
//! boxes block it) plus the scene's start and goal links. Its paths include every path of the
//! scene graph, so bounds over it are bounds over the scene's paths, and they need no
//! collision check and no edge feature. Per scene (and independent of `theta`) we compute,
//! from the goal backwards over the reversed edges:
//!
//! - `H(v)`: the fewest transitions from `v` to the goal (breadth-first search);
//! - `W(v)`: the total weight `sum_paths e^{-c_f n(path)}` of the paths from `v` with a fixed
//!   per-transition cost `c_f` (the *floor*, `> ln K`, `K` bounding every out-degree): the
//!   solution of `W = e^{-c_f} (A W + b)` (`A` the adjacency, `b` the goal links), by
//!   Gauss–Seidel sweeps in breadth-first order started from the upper bound
//!   `rho^H / (1 - rho)`, `rho = K e^{-c_f}` (at most `K^n` paths have `n` transitions). The
//!   map is monotone and the start is above its fixed point, so every sweep's values stay
//!   upper bounds: any number of sweeps is sound.
//!
//! # Destination terms
//!
//! A transition's last sample is its destination `t` (`lerp(s, t, 1) = t` exactly), so every
//! transition into `t` costs at least `c0 + c1 len + phi_theta(t)`: `phi_theta(t)` is
//! `max(theta_i, 0)` times `t`'s own contribution for each non-histogram feature
//! ([`EdgeFeaturizer::destination_contributions`]; it includes the goal distance) plus
//! `theta_{bin of t} - min_b theta_b` per histogram (the other `m - 1` samples are in `c0`;
//! with the default `m = 1` there are none and the bound is exact on every sample). Per weight
//! vector one Dijkstra gives `D_theta(v) = min over paths of sum (c1 len + phi_theta(dest))`
//! ([`SceneBounds::theta_distances`]).
//!
//! Every path `p` from `v` has `n(p) >= H(v)` transitions and costs at least `c0 n(p) +
//! D_theta(v)`, so when `c0 >= c_f`
//!
//! ```text
//! sum_p e^{-cost(p)} <= e^{-D_theta(v)} sum_p e^{-c0 n(p)}
//!                     <= e^{-D_theta(v) - (c0 - c_f) H(v)} W(v),
//! h_hat(v) = D_theta(v) + (c0 - c_f) H(v) - ln W(v).
//! ```
//!
//! For `ln K < c0 < c_f` the counting bound `sum_p e^{-c0 n(p)} <= rho0^H / (1 - rho0)`,
//! `rho0 = K e^{-c0}`, gives `h_hat = D_theta + H (c0 - ln K) + ln(1 - rho0)` instead (also
//! used, through a maximum, when `c0 >= c_f`). For `c0 <= ln K` no bound of this form holds
//! (`Z` may even diverge) and the heuristic is `-inf`, always admissible but useless to
//! `SoftStar`. [`theta_lower_bounds`] gives the learner's box that keeps the weights where the
//! `W` bound holds: every weight `>= 0` and the constant `>= c_f`, so `c0 >= theta_constant >=
//! c_f`. States with no path to the goal even in the unblocked graph get `+inf` (their exact
//! value). (Earlier versions also kept the `theta`-independent least length `D` and goal
//! distance sum `G`; `D_theta >= c1 D + max(theta_goal_distance, 0) G` always, up to the `f32`
//! rounding of the stored destination terms, so they were dropped: two Dijkstra searches,
//! about 0.3 s per scene at 210,000 nodes.)
//!
//! `h_hat` may be negative near the goal (`-ln W` counts the many paths); it is `0` at the
//! goal. The memoised feature rows are stored as `f32`, so `c1` and the destination terms are
//! shrunk by a relative `1e-6`: the rounding of the stored features (at most `6e-8` relative)
//! cannot push a cost below the bound.

use std::cmp::Ordering;
use std::collections::{BinaryHeap, VecDeque};
use std::time::Instant;

use super::features::{EdgeFeaturizer, F_CONSTANT, F_EE_TRAVEL, FeatureKind, LENGTH_SCALE};
use super::features::{NUM_FEATURES, feature_table};
use crate::roadmap_scene::SceneRoadmap;

/// Relative shrink of the distance coefficients (see the module docs).
const ROUNDING_SLACK: f64 = 1e-6;
/// More histograms than the table has (12).
const MAX_GROUPS: usize = 32;
/// Default margin of the floor above `ln K` (nats).
pub const DEFAULT_FLOOR_MARGIN: f64 = 0.5;
/// Default Gauss–Seidel sweeps for `W` (they stop earlier once the largest relative change
/// falls below `1e-6`). Measured on 19 held-out scenes at 210,000 nodes: 20 sweeps lose at
/// most 1.2 nats of `h_hat(start)` against the earlier cap of 60, which stopped after about
/// 40 (about 6% more expansions), and save 0.25 s of
/// the per-scene tables; 10 sweeps lose up to 19 nats (four times the expansions).
pub const DEFAULT_MASS_SWEEPS: usize = 20;

/// The per-`theta` coefficients of the per-transition lower bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BoundCoefficients {
    /// Lower bound on every transition's cost apart from its length and destination terms.
    pub c0: f64,
    /// Cost per radian of joint-space length.
    pub c1: f64,
}

impl BoundCoefficients {
    /// The coefficients for `theta` (length [`NUM_FEATURES`]) with `max_edge_length` bounding
    /// every transition's length and `samples` feature samples per transition
    /// ([`EdgeFeaturizer::samples`]); `None` when `theta` has the wrong length or a
    /// non-finite entry. O(features), no allocation.
    #[must_use]
    pub fn new(theta: &[f64], max_edge_length: f64, samples: usize) -> Option<Self> {
        if theta.len() != NUM_FEATURES || theta.iter().any(|t| !t.is_finite()) {
            return None;
        }
        let m = samples as f64;
        let mut c0 = 0.0;
        let mut c1 = 0.0;
        let mut group_min = [f64::INFINITY; MAX_GROUPS];
        let mut groups = 0;
        for (info, &w) in feature_table().iter().zip(theta) {
            match info.kind {
                FeatureKind::Constant => c0 += w,
                FeatureKind::Length => {
                    if w >= 0.0 {
                        c1 = w / LENGTH_SCALE * (1.0 - ROUNDING_SLACK);
                    } else {
                        c0 += w * max_edge_length / LENGTH_SCALE;
                    }
                }
                // Positive weights are charged at the destination (`phi`), negative ones at
                // the feature's largest value, 1 (the goal distance is a unit feature too).
                FeatureKind::Unit | FeatureKind::Flag | FeatureKind::GoalDistance => {
                    c0 += w.min(0.0);
                }
                FeatureKind::Count => c0 += m * w.min(0.0),
                FeatureKind::Bin { group } => {
                    let gi = usize::from(group);
                    groups = groups.max(gi + 1);
                    group_min[gi] = group_min[gi].min(w);
                }
            }
        }
        c0 += group_min[..groups].iter().map(|w| m * w).sum::<f64>();
        Some(Self { c0, c1 })
    }
}

/// Lower bounds for the learner's box (ioc-core `ThetaBox::PerCoordinate`): `0` for every
/// weight and `floor` for the constant. Inside this box `c0 >= theta_constant >= floor`, so
/// with `floor = ` [`SceneBounds::floor`] of every scene the heuristic's `W` bound holds and
/// `Z` is finite.
#[must_use]
pub fn theta_lower_bounds(floor: f64) -> Vec<f64> {
    let mut lower = vec![0.0; NUM_FEATURES];
    lower[F_CONSTANT] = floor;
    lower
}

/// The floor `ln K + margin` for an out-degree bound `K`.
#[must_use]
pub fn floor_for(max_degree: usize, margin: f64) -> f64 {
    (max_degree.max(1) as f64).ln() + margin
}

/// The `theta`-independent per-scene quantities of the bound (see the module docs), indexed
/// by state (`0..n` nodes, `n` start, `n + 1` goal).
#[derive(Debug, Clone)]
pub struct SceneBounds {
    hops: Vec<u32>,
    terms: NodeTerms,
    log_mass: Option<Vec<f64>>,
    floor: f64,
    ln_k: f64,
    max_edge_length: f64,
    samples: usize,
    sweeps: usize,
    seconds: f64,
}

#[derive(Clone, Copy)]
struct HeapItem(f64, u32);
impl PartialEq for HeapItem {
    fn eq(&self, o: &Self) -> bool {
        self.cmp(o) == Ordering::Equal
    }
}
impl Eq for HeapItem {}
impl PartialOrd for HeapItem {
    fn partial_cmp(&self, o: &Self) -> Option<Ordering> {
        Some(self.cmp(o))
    }
}
impl Ord for HeapItem {
    fn cmp(&self, o: &Self) -> Ordering {
        o.0.total_cmp(&self.0).then_with(|| o.1.cmp(&self.1))
    }
}

impl SceneBounds {
    /// Computes `H`, the destination terms of every state (one pose per node, rayon-parallel)
    /// and (when `floor > ln K`) `W` for `graph` with `featurizer`'s features, at most `sweeps`
    /// Gauss–Seidel sweeps for `W`. O(V + E) for the breadth-first search plus O(sweeps E),
    /// E = roadmap edges, plus one feature pose per node; no collision check.
    #[must_use]
    pub fn new(
        graph: &SceneRoadmap,
        featurizer: &EdgeFeaturizer,
        floor: f64,
        sweeps: usize,
    ) -> Self {
        let started = Instant::now();
        let terms = NodeTerms::new(graph, featurizer);
        let n = graph.roadmap().len();
        let start = n;
        let (mut hops, order) = hop_order(graph);
        let ln_k = (graph.max_out_degree().max(1) as f64).ln();
        // The start: one transition to each of its links.
        hops[start] = graph
            .start_links()
            .iter()
            .map(|&l| hops[l as usize].saturating_add(1))
            .min()
            .unwrap_or(u32::MAX);
        let mut used = 0;
        let log_mass =
            (floor > ln_k).then(|| path_mass(graph, &hops, &order, floor, sweeps, &mut used));
        Self {
            hops,
            terms,
            log_mass,
            floor,
            ln_k,
            max_edge_length: graph.max_edge_length(),
            samples: featurizer.samples(),
            sweeps: used,
            seconds: started.elapsed().as_secs_f64(),
        }
    }

    /// The floor `c_f` of the `W` bound.
    #[must_use]
    pub fn floor(&self) -> f64 {
        self.floor
    }

    /// Gauss–Seidel sweeps used for `W` (0 when the floor is not above `ln K`).
    #[must_use]
    pub fn sweeps(&self) -> usize {
        self.sweeps
    }

    /// Seconds the precomputation took.
    #[must_use]
    pub fn seconds(&self) -> f64 {
        self.seconds
    }

    /// `H(s)` (`u32::MAX` when no path reaches the goal even in the unblocked graph).
    #[must_use]
    pub fn hops(&self, s: u32) -> u32 {
        self.hops.get(s as usize).copied().unwrap_or(u32::MAX)
    }

    /// The coefficients of `theta` on this scene.
    #[must_use]
    pub fn coefficients(&self, theta: &[f64]) -> Option<BoundCoefficients> {
        BoundCoefficients::new(theta, self.max_edge_length, self.samples)
    }

    /// `h_hat(s)` for coefficients `c` (see the module docs) with `theta_distances` from
    /// [`SceneBounds::theta_distances`] for the same weights: `0` at the goal, `+inf` where no
    /// path exists, `-inf` when `c.c0 <= ln K`. O(1).
    #[must_use]
    pub fn bound(&self, s: u32, c: &BoundCoefficients, theta_distances: &[f64]) -> f64 {
        let i = s as usize;
        let Some(&h) = self.hops.get(i) else {
            return f64::NEG_INFINITY;
        };
        if h == 0 {
            return 0.0;
        }
        if h == u32::MAX {
            return f64::INFINITY;
        }
        if c.c0.partial_cmp(&self.ln_k) != Some(Ordering::Greater) {
            return f64::NEG_INFINITY;
        }
        let h = f64::from(h);
        let base = theta_distances[i];
        let gap = c.c0 - self.ln_k;
        // ln(1 - rho0), rho0 = e^{-gap}, without cancellation.
        let counting = base + h * gap + (-(-gap).exp()).ln_1p();
        match &self.log_mass {
            Some(lw) if c.c0 >= self.floor => counting.max(base + (c.c0 - self.floor) * h - lw[i]),
            _ => counting,
        }
    }

    /// A lower bound on the least *cost* of a path from `s` to the goal (not the soft value):
    /// `c0 H(s) + D_theta(s)` for `c0 >= 0` — every transition costs at
    /// least `c0` plus its length and destination terms, and a path has at least `H(s)`
    /// transitions — else the terms without `c0`, floored at 0 (costs are non-negative where a
    /// least-cost path is asked for). It omits the soft bound's path-counting terms (`ln K` per
    /// hop and `-ln W`), so for A* it is tighter than [`SceneBounds::bound`] by about `ln K` per
    /// remaining transition. `0` at the goal, `+inf` where no path exists even unblocked. O(1).
    #[must_use]
    pub fn path_cost_bound(&self, s: u32, c: &BoundCoefficients, theta_distances: &[f64]) -> f64 {
        let i = s as usize;
        let Some(&h) = self.hops.get(i) else {
            return 0.0;
        };
        if h == 0 {
            return 0.0;
        }
        if h == u32::MAX {
            return f64::INFINITY;
        }
        (c.c0.max(0.0) * f64::from(h) + theta_distances[i]).max(0.0)
    }

    /// The least weight `D_theta(s)` of a path from each state to the goal in the unblocked
    /// graph, a transition into `t` weighing `c1 len + phi_theta(t)`, where `phi_theta(t)` is
    /// what every transition into `t` costs beyond `c0` because of its last sample (its
    /// destination `t`): `sum over non-histogram features of max(theta_i, 0)` times `t`'s
    /// contribution ([`EdgeFeaturizer::destination_contributions`]), plus per histogram
    /// `theta_{bin of t} - min_b theta_b` (the other samples are counted in `c0`). Every
    /// path's cost is at least `c0 n + D_theta`. O(E log V) (one Dijkstra), no collision
    /// check and no feature.
    #[must_use]
    pub fn theta_distances(
        &self,
        graph: &SceneRoadmap,
        theta: &[f64],
        c: &BoundCoefficients,
    ) -> Vec<f64> {
        let phi = self.terms.phi(theta);
        let n = graph.roadmap().len();
        let config = |s: usize| state_config(graph, s);
        let mut dist =
            reverse_dijkstra(graph, &|v, u| c.c1 * config(v).distance(config(u)) + phi[u]);
        dist[n] = graph
            .start_links()
            .iter()
            .map(|&l| {
                let l = l as usize;
                c.c1 * config(n).distance(config(l)) + phi[l] + dist[l]
            })
            .fold(f64::INFINITY, f64::min);
        dist
    }
}

/// The destination contributions of every state, compactly: the non-histogram features
/// that can be non-zero at a destination (as `f32`, shrunk by `1e-6` relative so that the
/// rounding of the memoised features cannot undercut them) and each histogram's bin.
#[derive(Debug, Clone)]
struct NodeTerms {
    /// Feature indices of the stored scalars.
    scalars: Vec<usize>,
    /// Per histogram, its feature indices.
    groups: Vec<Vec<usize>>,
    values: Vec<f32>,
    bins: Vec<u8>,
}

impl NodeTerms {
    fn new(graph: &SceneRoadmap, featurizer: &EdgeFeaturizer) -> Self {
        use rayon::prelude::*;
        let table = feature_table();
        let mut scalars = Vec::new();
        let mut groups: Vec<Vec<usize>> = Vec::new();
        for (i, f) in table.iter().enumerate() {
            match f.kind {
                FeatureKind::Bin { group } => {
                    let g = usize::from(group);
                    if groups.len() <= g {
                        groups.resize(g + 1, Vec::new());
                    }
                    groups[g].push(i);
                }
                FeatureKind::Constant | FeatureKind::Length => {}
                _ if i == F_EE_TRAVEL => {}
                _ => scalars.push(i),
            }
        }
        let states = graph.roadmap().len() + 2;
        let (ns, ng) = (scalars.len(), groups.len());
        let mut values = vec![0.0f32; states * ns];
        let mut bins = vec![0u8; states * ng];
        let start = graph.start_state() as usize;
        values
            .par_chunks_mut(ns)
            .zip(bins.par_chunks_mut(ng))
            .enumerate()
            .for_each(|(s, (vals, bs))| {
                if s == start {
                    return; // never a destination
                }
                let mut f = [0.0f64; NUM_FEATURES];
                let q = state_config(graph, s);
                let _ = featurizer.destination_contributions(q, s == start + 1, &mut f);
                for (v, &i) in vals.iter_mut().zip(&scalars) {
                    *v = (f[i] * (1.0 - ROUNDING_SLACK)) as f32;
                }
                for (b, g) in bs.iter_mut().zip(&groups) {
                    *b = g.iter().position(|&i| f[i] > 0.5).unwrap_or(0) as u8;
                }
            });
        Self {
            scalars,
            groups,
            values,
            bins,
        }
    }

    /// `phi_theta` of every state (see [`SceneBounds::theta_distances`]).
    fn phi(&self, theta: &[f64]) -> Vec<f64> {
        let (ns, ng) = (self.scalars.len(), self.groups.len());
        let w: Vec<f64> = self.scalars.iter().map(|&i| theta[i].max(0.0)).collect();
        let mins: Vec<f64> = self
            .groups
            .iter()
            .map(|g| g.iter().map(|&i| theta[i]).fold(f64::INFINITY, f64::min))
            .collect();
        let states = self.values.len() / ns.max(1);
        (0..states)
            .map(|s| {
                let vals = &self.values[s * ns..(s + 1) * ns];
                let bins = &self.bins[s * ng..(s + 1) * ng];
                let scalar: f64 = vals.iter().zip(&w).map(|(&v, w)| f64::from(v) * w).sum();
                let hist: f64 = bins
                    .iter()
                    .zip(&self.groups)
                    .zip(&mins)
                    .map(|((&b, g), m)| theta[g[usize::from(b)]] - m)
                    .sum();
                // f32 products can round a hair up; the shrink of the stored values covers it.
                scalar + hist
            })
            .collect()
    }
}

/// The configuration of a state of `graph` (`0..n` nodes, `n` start, `n + 1` goal).
fn state_config(graph: &SceneRoadmap, s: usize) -> &crate::config::Config {
    match s.cmp(&graph.roadmap().len()) {
        Ordering::Less => graph.roadmap().node(s as u32),
        Ordering::Equal => &graph.scene().start,
        Ordering::Greater => &graph.scene().goal,
    }
}

/// Fewest transitions to the goal in the unblocked graph (breadth-first over reversed edges,
/// `u32::MAX` where none), and the nodes reached, nearest first. The start's entry is left
/// unset.
fn hop_order(graph: &SceneRoadmap) -> (Vec<u32>, Vec<u32>) {
    let roadmap = graph.roadmap();
    let n = roadmap.len();
    let mut hops = vec![u32::MAX; n + 2];
    hops[n + 1] = 0;
    let mut order: Vec<u32> = Vec::new();
    let mut queue: VecDeque<u32> = graph.goal_links().iter().copied().collect();
    for &v in graph.goal_links() {
        hops[v as usize] = 1;
    }
    while let Some(u) = queue.pop_front() {
        order.push(u);
        let h = hops[u as usize] + 1;
        for &v in roadmap.predecessors(u) {
            if hops[v as usize] == u32::MAX {
                hops[v as usize] = h;
                queue.push_back(v);
            }
        }
    }
    (hops, order)
}

/// Least path weight to the goal in the unblocked graph with transition weight
/// `weight(from, to)` (Dijkstra over reversed edges from the goal). The start's entry is left
/// at `+inf`.
fn reverse_dijkstra(graph: &SceneRoadmap, weight: &dyn Fn(usize, usize) -> f64) -> Vec<f64> {
    let roadmap = graph.roadmap();
    let n = roadmap.len();
    let goal = n + 1;
    let mut dist = vec![f64::INFINITY; n + 2];
    dist[goal] = 0.0;
    let mut heap = BinaryHeap::new();
    for &v in graph.goal_links() {
        let d = weight(v as usize, goal);
        if d < dist[v as usize] {
            dist[v as usize] = d;
            heap.push(HeapItem(d, v));
        }
    }
    while let Some(HeapItem(d, u)) = heap.pop() {
        if d > dist[u as usize] {
            continue;
        }
        for &v in roadmap.predecessors(u) {
            let nd = d + weight(v as usize, u as usize);
            if nd < dist[v as usize] {
                dist[v as usize] = nd;
                heap.push(HeapItem(nd, v));
            }
        }
    }
    dist
}

/// `ln W` (see the module docs): Gauss–Seidel sweeps in `order` from the counting upper
/// bound, at most `sweeps` of them (`used` counts them), stopping once the largest relative
/// change is below `1e-6`.
fn path_mass(
    graph: &SceneRoadmap,
    hops: &[u32],
    order: &[u32],
    floor: f64,
    sweeps: usize,
    used: &mut usize,
) -> Vec<f64> {
    let roadmap = graph.roadmap();
    let n = roadmap.len();
    let mut is_link = vec![false; n];
    for &v in graph.goal_links() {
        is_link[v as usize] = true;
    }
    let step = (-floor).exp();
    let rho = graph.max_out_degree() as f64 * step;
    let mut w = vec![0.0f64; n + 2];
    w[n + 1] = 1.0;
    for &v in order {
        w[v as usize] = rho.powf(f64::from(hops[v as usize])) / (1.0 - rho);
    }
    for _ in 0..sweeps {
        *used += 1;
        let mut change = 0.0f64;
        for &v in order {
            let vi = v as usize;
            let mut sum: f64 = roadmap.neighbours(v).iter().map(|&u| w[u as usize]).sum();
            if is_link[vi] {
                sum += 1.0;
            }
            // Both the old value and the update are upper bounds (the map is monotone and the
            // values start above its fixed point): keep the smaller.
            let new = (step * sum).min(w[vi]);
            if w[vi] > 0.0 {
                change = change.max((w[vi] - new) / w[vi]);
            }
            w[vi] = new;
        }
        if change < 1e-6 {
            break;
        }
    }
    w[n] = step
        * graph
            .start_links()
            .iter()
            .map(|&l| w[l as usize])
            .sum::<f64>();
    w.iter().map(|x| x.ln()).collect()
}
