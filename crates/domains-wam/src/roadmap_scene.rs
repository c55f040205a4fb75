//! A roadmap in one scene: lazy, memoised validity of nodes and edges against the scene's
//! boxes, and the scene's start and goal connected to the roadmap.
//!
//! # States
//!
//! `u32` keys: roadmap node ids `0..n`, then [`SceneRoadmap::start_state`] `= n` (the scene's
//! start configuration) and [`SceneRoadmap::goal_state`] `= n + 1` (its goal configuration).
//! The goal is terminal (ioc-core's convention); the start has no incoming edges.
//!
//! # Edges (actions)
//!
//! - From the start: action `i` goes to the `i`-th of its *start links*, the `connect` nearest
//!   roadmap nodes (joint-space distance) that are free in the scene and joined to the start by
//!   a free segment (nearest first, found among the `connect_candidates` nearest nodes).
//! - From node `v`: action `i < degree(v)` is the roadmap edge to its `i`-th neighbour; it
//!   exists in the scene when the neighbour node and the segment are free of the scene's boxes.
//!   Action `degree(v)` goes to the goal when `v` is one of the goal's links (chosen like the
//!   start's).
//!
//! Action ids do not depend on which edges are blocked, so a path's actions are stable.
//!
//! # Laziness
//!
//! The roadmap already checked self-collision and the table envelope; here only the objects it
//! did not cover are checked — the target and the obstacles, and the table only if the scene's
//! table sticks out of the envelope. A node is checked the first time it is a successor
//! candidate, a segment (per unordered pair, so `u -> v` and `v -> u` share it) the first time
//! a search asks for the successors of one of its ends. Results are memoised in per-scene atomic
//! arrays (one byte per node and per pair), so the graph is `Sync` and concurrent searches on
//! the same scene share the work (a race only repeats a deterministic check). Segments use the
//! roadmap's resolution with [`crate::roadmap`]'s certified pre-pass (answers identical to the
//! discrete check, [`crate::CollisionWorld::motion_free`]); start and goal links are checked
//! against everything (self, table, boxes) when the scene graph is built.

use std::sync::Arc;
use std::sync::atomic::{AtomicU8, AtomicU64, Ordering};

use ioc_core::{StateSpace, Successors, Transition};

use crate::arm::Arm;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::geometry::Obb;
use crate::roadmap::{Roadmap, segment_free};
use crate::scene::Scene;
use crate::world::CollisionWorld;

const UNKNOWN: u8 = 0;
const FREE: u8 = 1;
const BLOCKED: u8 = 2;

/// Clearance below which the objects-only certified pre-pass gives up (metres).
const CERTIFY_CLEARANCE: f64 = 1e-4;

/// How a scene is joined to a roadmap.
#[derive(Debug, Clone, PartialEq)]
pub struct SceneRoadmapParams {
    /// Links of the start and of the goal (the `k` of "k nearest valid nodes"). Default 15.
    pub connect: usize,
    /// Nearest nodes examined for links (in distance order) before giving up. Default 256.
    pub connect_candidates: usize,
}

impl Default for SceneRoadmapParams {
    fn default() -> Self {
        Self {
            connect: 15,
            connect_candidates: 256,
        }
    }
}

/// Work counters of a scene graph (lazy checks done so far).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct SceneStats {
    /// Nodes checked against the scene's boxes.
    pub node_checks: u64,
    /// Of those, blocked.
    pub nodes_blocked: u64,
    /// Pairs (segments) checked against the scene's boxes.
    pub pair_checks: u64,
    /// Of those, blocked.
    pub pairs_blocked: u64,
}

/// A roadmap in a scene (see the [module docs](self)). Implements ioc-core's `StateSpace` and
/// `Successors` with `u32` states.
#[derive(Debug)]
pub struct SceneRoadmap {
    roadmap: Arc<Roadmap>,
    scene: Scene,
    world: CollisionWorld,
    boxes: CollisionWorld,
    resolution: f64,
    node_memo: Vec<AtomicU8>,
    pair_memo: Vec<AtomicU8>,
    start_links: Vec<u32>,
    goal_links: Vec<u32>,
    max_edge_length: f64,
    max_out_degree: usize,
    node_checks: AtomicU64,
    nodes_blocked: AtomicU64,
    pair_checks: AtomicU64,
    pairs_blocked: AtomicU64,
}

impl SceneRoadmap {
    /// Joins `scene` to `roadmap` (built for `arm`): checks that the scene's start and goal are
    /// valid (limits and collision), that the roadmap was built for this arm, and links start
    /// and goal to their nearest connectable nodes. Errors: [`Error::InvalidScene`] for an
    /// invalid start or goal, [`Error::Roadmap`] when either has no link or the roadmap's arm
    /// differs. O(`connect_candidates`) node checks and up to that many full segment checks.
    pub fn new(
        roadmap: Arc<Roadmap>,
        arm: &Arm,
        scene: &Scene,
        params: &SceneRoadmapParams,
    ) -> Result<Self> {
        if params.connect == 0 || params.connect_candidates < params.connect {
            return Err(Error::param(
                "connect",
                "need 1 <= connect <= connect_candidates",
            ));
        }
        if crate::roadmap::arm_fingerprint(arm) != roadmap.arm_fingerprint() {
            return Err(Error::Roadmap {
                what: "the roadmap was built for another arm model".into(),
            });
        }
        let n = roadmap.len();
        let rp = roadmap.params().clone();
        let world = CollisionWorld::new(arm.clone(), scene, rp.margin)?;
        for (field, q) in [("start", &scene.start), ("goal", &scene.goal)] {
            if !world.is_valid(q) {
                return Err(Error::scene(
                    field,
                    "in collision or outside the joint limits",
                ));
            }
        }
        // Objects the roadmap did not check: target, obstacles, and the table unless the
        // envelope contains it.
        let mut objects: Vec<Obb> = Vec::with_capacity(2 + scene.obstacles.len());
        let table = scene.table.obb()?;
        let covered = match &rp.table {
            Some(env) => contains(&env.obb()?, &table),
            None => false,
        };
        if !covered {
            objects.push(table);
        }
        objects.push(scene.target.obb()?);
        for b in &scene.obstacles {
            objects.push(b.obb()?);
        }
        let boxes = CollisionWorld::from_objects(arm.clone(), objects, rp.margin)?;
        let mut graph = Self {
            node_memo: (0..n).map(|_| AtomicU8::new(UNKNOWN)).collect(),
            pair_memo: (0..roadmap.num_pairs())
                .map(|_| AtomicU8::new(UNKNOWN))
                .collect(),
            roadmap,
            scene: scene.clone(),
            world,
            boxes,
            resolution: rp.edge_resolution,
            start_links: Vec::new(),
            goal_links: Vec::new(),
            max_edge_length: 0.0,
            max_out_degree: 0,
            node_checks: AtomicU64::new(0),
            nodes_blocked: AtomicU64::new(0),
            pair_checks: AtomicU64::new(0),
            pairs_blocked: AtomicU64::new(0),
        };
        graph.start_links = graph.links(&scene.start, params, "start")?;
        let mut goal_links = graph.links(&scene.goal, params, "goal")?;
        let link_length = |links: &[u32], q: &Config, g: &Self| {
            links
                .iter()
                .map(|&v| g.roadmap.node(v).distance(q))
                .fold(0.0, f64::max)
        };
        graph.max_edge_length = graph
            .roadmap
            .max_edge_length()
            .max(link_length(&graph.start_links, &scene.start, &graph))
            .max(link_length(&goal_links, &scene.goal, &graph));
        goal_links.sort_unstable();
        graph.goal_links = goal_links;
        graph.max_out_degree = (graph.roadmap.max_degree() + 1).max(graph.start_links.len());
        Ok(graph)
    }

    /// The `connect` nearest nodes free in the scene with a free segment to `q`.
    fn links(&self, q: &Config, params: &SceneRoadmapParams, what: &str) -> Result<Vec<u32>> {
        let mut out = Vec::with_capacity(params.connect);
        for (v, _) in self.roadmap.nearest(q, params.connect_candidates) {
            if self.node_free(v)
                && segment_free(&self.world, q, self.roadmap.node(v), self.resolution)
            {
                out.push(v);
                if out.len() == params.connect {
                    break;
                }
            }
        }
        if out.is_empty() {
            return Err(Error::Roadmap {
                what: format!(
                    "the scene's {what} connects to none of its {} nearest roadmap nodes",
                    params.connect_candidates
                ),
            });
        }
        Ok(out)
    }

    /// The roadmap.
    #[must_use]
    pub fn roadmap(&self) -> &Arc<Roadmap> {
        &self.roadmap
    }

    /// The scene.
    #[must_use]
    pub fn scene(&self) -> &Scene {
        &self.scene
    }

    /// The collision world of the whole scene (self, table, target, obstacles).
    #[must_use]
    pub fn world(&self) -> &CollisionWorld {
        &self.world
    }

    /// The edge check resolution (metres of arm motion; the roadmap's).
    #[must_use]
    pub fn resolution(&self) -> f64 {
        self.resolution
    }

    /// The start state, `n`.
    #[must_use]
    pub fn start_state(&self) -> u32 {
        self.roadmap.len() as u32
    }

    /// The goal state, `n + 1`.
    #[must_use]
    pub fn goal_state(&self) -> u32 {
        self.roadmap.len() as u32 + 1
    }

    /// Number of states (`n + 2`).
    #[must_use]
    pub fn num_states(&self) -> usize {
        self.roadmap.len() + 2
    }

    /// The configuration of a state (node, start or goal), or `None` for an id out of range.
    #[must_use]
    pub fn config(&self, s: u32) -> Option<&Config> {
        let n = self.roadmap.len() as u32;
        match s {
            _ if s < n => Some(self.roadmap.node(s)),
            _ if s == n => Some(&self.scene.start),
            _ if s == n + 1 => Some(&self.scene.goal),
            _ => None,
        }
    }

    /// The nodes the start links to (nearest first).
    #[must_use]
    pub fn start_links(&self) -> &[u32] {
        &self.start_links
    }

    /// The nodes linked to the goal (sorted by id).
    #[must_use]
    pub fn goal_links(&self) -> &[u32] {
        &self.goal_links
    }

    /// Longest edge of the scene graph (roadmap edges and links, radians): every transition's
    /// joint-space length is at most this.
    #[must_use]
    pub fn max_edge_length(&self) -> f64 {
        self.max_edge_length
    }

    /// An upper bound on any state's number of successors: the roadmap's largest out-degree
    /// plus the goal link, or the start's links if more.
    #[must_use]
    pub fn max_out_degree(&self) -> usize {
        self.max_out_degree
    }

    /// The state action `action` of `s` leads to, whether or not the scene blocks it (`None`
    /// if `s` has no such action). O(log links).
    #[must_use]
    pub fn target(&self, s: u32, action: u32) -> Option<u32> {
        let n = self.roadmap.len() as u32;
        let a = action as usize;
        if s == n {
            return self.start_links.get(a).copied();
        }
        if s >= n {
            return None;
        }
        let row = self.roadmap.neighbours(s);
        if a < row.len() {
            Some(row[a])
        } else if a == row.len() && self.goal_links.binary_search(&s).is_ok() {
            Some(n + 1)
        } else {
            None
        }
    }

    /// Whether roadmap node `v` is free of the scene's boxes (memoised).
    #[must_use]
    pub fn node_free(&self, v: u32) -> bool {
        let slot = &self.node_memo[v as usize];
        match slot.load(Ordering::Relaxed) {
            FREE => true,
            BLOCKED => false,
            _ => {
                let free = !self
                    .boxes
                    .pose_hits_objects(&self.boxes.arm().pose(self.roadmap.node(v)));
                self.node_checks.fetch_add(1, Ordering::Relaxed);
                if !free {
                    self.nodes_blocked.fetch_add(1, Ordering::Relaxed);
                }
                slot.store(if free { FREE } else { BLOCKED }, Ordering::Relaxed);
                free
            }
        }
    }

    /// Whether the roadmap segment `u -> v` with pair id `pair` is free of the scene's boxes
    /// (memoised per pair; the endpoints are not checked here).
    fn pair_free(&self, pair: u32, u: u32, v: u32) -> bool {
        let slot = &self.pair_memo[pair as usize];
        match slot.load(Ordering::Relaxed) {
            FREE => true,
            BLOCKED => false,
            _ => {
                let (a, b) = (self.roadmap.node(u), self.roadmap.node(v));
                let free = self.boxes_certified(a, b) || self.boxes_discrete(a, b);
                self.pair_checks.fetch_add(1, Ordering::Relaxed);
                if !free {
                    self.pairs_blocked.fetch_add(1, Ordering::Relaxed);
                }
                slot.store(if free { FREE } else { BLOCKED }, Ordering::Relaxed);
                free
            }
        }
    }

    /// Whether the transition `s --action-->` exists in the scene (its target free, its segment
    /// free). Checks lazily.
    #[must_use]
    pub fn edge_free(&self, s: u32, action: u32) -> bool {
        let n = self.roadmap.len() as u32;
        if s == n {
            return (action as usize) < self.start_links.len();
        }
        if s > n {
            return false;
        }
        let a = action as usize;
        let row = self.roadmap.neighbours(s);
        if a < row.len() {
            let v = row[a];
            self.node_free(v) && self.pair_free(self.roadmap.pair_ids(s)[a], s, v)
        } else {
            a == row.len() && self.goal_links.binary_search(&s).is_ok()
        }
    }

    /// Lazy-check counters so far.
    #[must_use]
    pub fn stats(&self) -> SceneStats {
        SceneStats {
            node_checks: self.node_checks.load(Ordering::Relaxed),
            nodes_blocked: self.nodes_blocked.load(Ordering::Relaxed),
            pair_checks: self.pair_checks.load(Ordering::Relaxed),
            pairs_blocked: self.pairs_blocked.load(Ordering::Relaxed),
        }
    }

    /// Certified continuous check of a segment against the boxes only (as
    /// [`CollisionWorld::motion_free_certified`] without the self pairs, which the roadmap
    /// checked): from each visited pose's exact box clearance `c` skip `c / motion_bound`.
    fn boxes_certified(&self, a: &Config, b: &Config) -> bool {
        let arm = self.boxes.arm();
        let total = arm.motion_bound(a, b);
        let m = self.boxes.margin();
        let mut s = 0.0;
        loop {
            let c = self.boxes.clearance(&arm.pose(&a.lerp(b, s))).obstacle - m;
            if c < CERTIFY_CLEARANCE {
                return false;
            }
            if total <= 0.0 {
                return true;
            }
            s += c / total;
            if s >= 1.0 {
                return true;
            }
        }
    }

    /// The discrete check of [`CollisionWorld::motion_free`] against the boxes only: interior
    /// poses so that no capsule point moves more than the resolution between them, midpoint
    /// first.
    fn boxes_discrete(&self, a: &Config, b: &Config) -> bool {
        let arm = self.boxes.arm();
        crate::world::interior_fractions(arm.motion_bound(a, b), self.resolution)
            .all(|u| !self.boxes.pose_hits_objects(&arm.pose(&a.lerp(b, u))))
    }
}

/// Whether box `inner` lies inside box `outer` (all eight corners inside; boxes are convex).
fn contains(outer: &Obb, inner: &Obb) -> bool {
    let r = inner.rotation();
    let h = inner.half_extents();
    (0..8).all(|corner| {
        let sign = |bit: usize| if corner >> bit & 1 == 1 { 1.0 } else { -1.0 };
        let local = nalgebra::Vector3::new(sign(0) * h.x, sign(1) * h.y, sign(2) * h.z);
        outer.point_signed_distance(&(inner.center() + r * local)) <= 1e-12
    })
}

impl StateSpace for SceneRoadmap {
    type State = u32;

    fn start(&self) -> u32 {
        self.start_state()
    }

    fn is_goal(&self, s: &u32) -> bool {
        *s == self.goal_state()
    }
}

impl Successors for SceneRoadmap {
    /// The scene's free transitions out of `s` in action order (checks lazily); nothing from
    /// the goal or an id out of range. O(degree) plus the first-touch checks.
    fn successors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        let n = self.roadmap.len() as u32;
        let s = *s;
        if s == n {
            out.extend(
                self.start_links
                    .iter()
                    .enumerate()
                    .map(|(a, &v)| Transition::deterministic(a as u32, v)),
            );
            return;
        }
        if s > n {
            return;
        }
        let row = self.roadmap.neighbours(s);
        let pairs = self.roadmap.pair_ids(s);
        for (a, (&v, &p)) in row.iter().zip(pairs).enumerate() {
            if self.node_free(v) && self.pair_free(p, s, v) {
                out.push(Transition::deterministic(a as u32, v));
            }
        }
        if self.goal_links.binary_search(&s).is_ok() {
            out.push(Transition::deterministic(row.len() as u32, n + 1));
        }
    }
}
