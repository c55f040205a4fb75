//! Projection of a demonstrated trajectory onto the roadmap (thesis ch. 7, eq. 7.2):
//! "Trajectories are projected through a coarse graph by computing the shortest path through
//! the graph that most closely matches the demonstrated trajectory using a modified Dijkstra
//! algorithm. Path nodes are chosen based on a mixed transition cost."
//!
//! # Our reading of eq. 7.2
//!
//! The printed equation is garbled; its text defines the two terms. From the current node
//! `V_i` the search moves to a neighbour `V_j` at the transition cost
//!
//! ```text
//! c(V_i -> V_j) = min_{k in [k_i, g]} dist(V_j, xi_k) + gamma |V_j - V_i|
//! ```
//!
//! where `xi` is the demonstrated trajectory, `k_i` the trajectory position matched to `V_i`
//! and `g` its end: the first term is the distance from `V_j` to its closest point on the
//! *rest* of the demonstration, the second the (joint-space) length of the edge. Dijkstra's
//! algorithm then minimises the sum from the scene's start state to its goal state. The
//! "modification" is the progress index: each label carries the trajectory position `k` its
//! node was matched to, and a successor is matched only at or after it, so the path follows
//! the demonstration in order instead of jumping back to a nearer, earlier part (which matters
//! when a demonstration passes near itself). The cost of an edge depends on the label it is
//! relaxed from, so this is a label-setting search, not an exact shortest path over nodes;
//! each node is settled once, by its first (cheapest) label.
//!
//! We measure "closest point" on the trajectory's polyline (its straight joint-space segments,
//! exact point-segment distances), not only at its samples, so the result does not depend on
//! how densely it was recorded; `k` is then a segment index.
//!
//! `gamma` (default 0.5) trades path length against fidelity: `0` minimises only the summed
//! deviation of the path's nodes (each extra node still adds its own deviation, so detours do
//! not come for free); large values approach the shortest path and ignore the demonstration.
//! With roadmap nodes about 1 rad apart and deviations of a few tenths of a radian, 0.5 makes
//! one radian of extra path cost about as much as one node a half radian off the
//! demonstration.

use std::collections::{BinaryHeap, HashMap, HashSet};

use ioc_core::hash::FxBuild;
use ioc_core::{StateSpace, Successors, Transition};

use crate::config::{Config, DOF};
use crate::error::{Error, Result};
use crate::ioc::paths::GraphPath;
use crate::roadmap_scene::SceneRoadmap;
use crate::trajectory::Trajectory;

/// Projection parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ProjectionParams {
    /// Weight of the edge length against the deviation (eq. 7.2's `gamma`, `>= 0`). Default
    /// 0.5.
    pub gamma: f64,
    /// Most node expansions before giving up (`>= 1`). Default 1,000,000.
    pub max_expansions: usize,
}

impl Default for ProjectionParams {
    fn default() -> Self {
        Self {
            gamma: 0.5,
            max_expansions: 1_000_000,
        }
    }
}

/// [`ProjectionParams`] that passed validation.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidProjectionParams(ProjectionParams);

impl ValidProjectionParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &ProjectionParams {
        &self.0
    }
}

impl ProjectionParams {
    /// Checks `gamma` finite and `>= 0`, `max_expansions >= 1`.
    pub fn validate(self) -> Result<ValidProjectionParams> {
        if !(self.gamma.is_finite() && self.gamma >= 0.0) {
            return Err(Error::param(
                "gamma",
                format!("{} must be finite and >= 0", self.gamma),
            ));
        }
        if self.max_expansions == 0 {
            return Err(Error::param("max_expansions", "must be at least 1"));
        }
        Ok(ValidProjectionParams(self))
    }
}

/// A demonstration projected onto the graph.
#[derive(Debug, Clone, PartialEq)]
pub struct Projection {
    /// The graph path, scene start to scene goal; its `cost` is the projection cost (sum of
    /// eq. 7.2's transition costs), not a learned cost.
    pub path: GraphPath,
    /// Per path state, its distance to the closest point of the whole demonstration (radians).
    pub deviations: Vec<f64>,
}

impl Projection {
    /// Largest deviation of a path state from the demonstration.
    #[must_use]
    pub fn max_deviation(&self) -> f64 {
        self.deviations.iter().copied().fold(0.0, f64::max)
    }

    /// Mean deviation of the path states.
    #[must_use]
    pub fn mean_deviation(&self) -> f64 {
        self.deviations.iter().sum::<f64>() / self.deviations.len().max(1) as f64
    }
}

/// Squared distance from `q` to the segment `[a, b]` in joint space. O(DOF).
fn point_segment_sq(q: &Config, a: &Config, b: &Config) -> f64 {
    let (q, a, b) = (q.as_array(), a.as_array(), b.as_array());
    let mut ab2 = 0.0;
    let mut aq_ab = 0.0;
    for i in 0..DOF {
        let ab = b[i] - a[i];
        ab2 += ab * ab;
        aq_ab += (q[i] - a[i]) * ab;
    }
    let t = if ab2 > 0.0 {
        (aq_ab / ab2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (0..DOF)
        .map(|i| {
            let d = q[i] - (a[i] + t * (b[i] - a[i]));
            d * d
        })
        .sum()
}

/// The trajectory as segments (a single sample is one degenerate segment).
struct Polyline<'a> {
    points: &'a [Config],
}

impl Polyline<'_> {
    fn segments(&self) -> usize {
        self.points.len().saturating_sub(1).max(1)
    }

    fn segment_sq(&self, q: &Config, k: usize) -> f64 {
        let a = &self.points[k];
        let b = self.points.get(k + 1).unwrap_or(a);
        point_segment_sq(q, a, b)
    }

    /// Closest distance from `q` to segments `from..` and the segment attaining it.
    fn closest_from(&self, q: &Config, from: usize) -> (f64, usize) {
        let mut best = (f64::INFINITY, from);
        for k in from..self.segments() {
            let d = self.segment_sq(q, k);
            if d < best.0 {
                best = (d, k);
            }
        }
        (best.0.sqrt(), best.1)
    }
}

#[derive(Debug, Clone, Copy)]
struct Label {
    cost: f64,
    parent: u32,
    action: u32,
}

#[derive(Debug, Clone, Copy)]
struct Entry {
    /// Priority: label cost plus the heuristic `gamma |q - goal|`.
    key: f64,
    cost: f64,
    state: u32,
    progress: usize,
}

impl PartialEq for Entry {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == std::cmp::Ordering::Equal
    }
}
impl Eq for Entry {}
impl PartialOrd for Entry {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Entry {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        other
            .key
            .total_cmp(&self.key)
            .then_with(|| other.state.cmp(&self.state))
    }
}

/// Projects `trajectory` onto `graph` by the modified Dijkstra of eq. 7.2 (see the module
/// docs): a path from the scene's start state to its goal state. The search is ordered by
/// label cost plus `gamma |q - goal|` (A*; the remaining path is at least that long, and the
/// term is consistent since an edge costs at least `gamma` times its length), which settles
/// far fewer nodes than plain Dijkstra and, for ordinary shortest paths, the same labels. Errors: [`Error::Roadmap`]
/// when the goal is unreachable in the scene graph or `max_expansions` is exhausted.
/// Complexity: O(E (log V + T)) for E relaxed edges and a trajectory of T samples, plus the
/// lazy checks of the touched edges.
pub fn project(
    graph: &SceneRoadmap,
    trajectory: &Trajectory,
    params: &ValidProjectionParams,
) -> Result<Projection> {
    let p = params.get();
    let line = Polyline {
        points: trajectory.configs(),
    };
    let start = graph.start();
    let mut labels: HashMap<u32, Label, FxBuild> = HashMap::default();
    let mut settled: HashSet<u32, FxBuild> = HashSet::default();
    let start_progress = line
        .closest_from(graph.config(start).unwrap_or(&Config::ZERO), 0)
        .1;
    labels.insert(
        start,
        Label {
            cost: 0.0,
            parent: u32::MAX,
            action: u32::MAX,
        },
    );
    let mut heap = BinaryHeap::new();
    let goal_q = graph.scene().goal;
    let heuristic = |q: &Config| p.gamma * q.distance(&goal_q);
    heap.push(Entry {
        key: heuristic(&graph.scene().start),
        cost: 0.0,
        state: start,
        progress: start_progress,
    });
    let mut buf: Vec<Transition<u32>> = Vec::new();
    let mut expansions = 0usize;
    while let Some(e) = heap.pop() {
        if !settled.insert(e.state) {
            continue;
        }
        if graph.is_goal(&e.state) {
            return Ok(finish(graph, &line, &labels, e.state));
        }
        expansions += 1;
        if expansions > p.max_expansions {
            return Err(Error::Roadmap {
                what: format!("projection: no goal within {} expansions", p.max_expansions),
            });
        }
        let Some(from) = graph.config(e.state) else {
            continue;
        };
        buf.clear();
        graph.successors(&e.state, &mut buf);
        for tr in &buf {
            if settled.contains(&tr.next) {
                continue;
            }
            let Some(to) = graph.config(tr.next) else {
                continue;
            };
            let (dev, progress) = line.closest_from(to, e.progress);
            let cost = e.cost + dev + p.gamma * from.distance(to);
            if labels.get(&tr.next).is_none_or(|l| cost < l.cost) {
                labels.insert(
                    tr.next,
                    Label {
                        cost,
                        parent: e.state,
                        action: tr.action,
                    },
                );
                heap.push(Entry {
                    key: cost + heuristic(to),
                    cost,
                    state: tr.next,
                    progress,
                });
            }
        }
    }
    Err(Error::Roadmap {
        what: "projection: the goal is not reachable in the scene graph".into(),
    })
}

fn finish(
    graph: &SceneRoadmap,
    line: &Polyline<'_>,
    labels: &HashMap<u32, Label, FxBuild>,
    goal: u32,
) -> Projection {
    let cost = labels.get(&goal).map_or(0.0, |l| l.cost);
    let mut states = vec![goal];
    let mut actions = Vec::new();
    let mut s = goal;
    while let Some(l) = labels.get(&s) {
        if l.parent == u32::MAX {
            break;
        }
        states.push(l.parent);
        actions.push(l.action);
        s = l.parent;
    }
    states.reverse();
    actions.reverse();
    let deviations = states
        .iter()
        .map(|&s| graph.config(s).map_or(0.0, |q| line.closest_from(q, 0).0))
        .collect();
    Projection {
        path: GraphPath {
            states,
            actions,
            cost,
        },
        deviations,
    }
}
