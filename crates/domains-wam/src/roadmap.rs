//! The scene-independent roadmap of thesis ch. 7 ("Discrete Path Generation": "the discrete
//! graph had 210,000 nodes with 15NN edges"): configurations sampled uniformly within the joint
//! limits, each joined to its nearest neighbours in joint space, with everything that does not
//! depend on the scene checked once, at build time.
//!
//! # What is checked when
//!
//! - **At build time (scene-independent):** the joint limits (nodes are drawn inside them and
//!   straight segments between two nodes stay inside), self-collision of every node and along
//!   every edge, and the *table envelope*: the union of every table a scene can have (by default
//!   the [`SceneParams`] table with its top raised and its bottom lowered by the height jitter).
//!   A node or edge clear of the envelope is clear of every scene's table.
//! - **Per scene, lazily ([`crate::roadmap_scene::SceneRoadmap`]):** the scene's target and
//!   obstacle boxes (and its table only if it sticks out of the envelope), each node and edge
//!   the first time a search touches it, memoised per scene.
//!
//! Edges are checked by [`CollisionWorld::motion_free`] at
//! [`RoadmapParams::edge_resolution`] metres of arm motion (default 0.01 m, the crate's metric
//! resolution, [`crate::TaskParams`]), so the whole graph is checked at the resolution the
//! task metrics use. An edge `i -> j` exists when `j` is one of the `neighbours` nearest nodes
//! of `i` (Euclidean joint-space distance, a k-d tree) and the segment is free: out-degrees are
//! at most `neighbours`, blocked candidates are dropped (not replaced). Each unordered pair is
//! checked once and carries one *pair id*, shared by `i -> j` and `j -> i` when both exist, so
//! per-scene memos are per pair.
//!
//! # Cache
//!
//! [`Roadmap::load_or_build`] keeps the roadmap in a postcard file: a header (magic, format
//! version, the full [`RoadmapParams`] including the seed, and a fingerprint of the arm model)
//! then the body. A file whose header differs from the request is stale and is rebuilt; a
//! write goes to a temporary file in the same folder, synced, then renamed over the target, so
//! a reader never sees half a file.

use std::io::Write as _;
use std::num::NonZero;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::Instant;

use kiddo::{ImmutableKdTree, SquaredEuclidean};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::arm::Arm;
use crate::config::{Config, DOF, JointLimits};
use crate::error::{Error, Result};
use crate::generate::SceneParams;
use crate::scene::BoxShape;
use crate::world::CollisionWorld;

/// Version of the cache file layout (bumped whenever the header or body changes).
pub const ROADMAP_FORMAT_VERSION: u32 = 1;
const MAGIC: [u8; 8] = *b"WAMRMAP\0";
/// Candidates drawn per random stream while sampling nodes (one `ChaCha8` stream per chunk,
/// so the result does not depend on the number of threads).
const SAMPLE_CHUNK: usize = 4096;

/// The box that contains every table [`crate::generate_scene`] can draw with `params`: the
/// table's centre and horizontal extents, its thickness grown by the height jitter on both
/// sides (the jitter moves the whole table up or down).
#[must_use]
pub fn table_envelope(params: &SceneParams) -> BoxShape {
    let mut half = params.table_half_extents;
    half[2] += params.table_height_jitter.max(0.0);
    BoxShape {
        center: params.table_center,
        half_extents: half,
        yaw: 0.0,
    }
}

/// Roadmap parameters. Validate with [`RoadmapParams::validate`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RoadmapParams {
    /// Number of nodes (collision-free configurations). Default 210,000 (the thesis).
    pub num_nodes: usize,
    /// Nearest neighbours each node connects to. Default 15 (the thesis).
    pub neighbours: usize,
    /// Seed of the node sampler.
    pub seed: u64,
    /// Edge check resolution: metres of arm motion between checked poses (see
    /// [`CollisionWorld::motion_free`]). Default 0.01.
    pub edge_resolution: f64,
    /// Safety margin (metres) for every check. Default 0.
    pub margin: f64,
    /// The scene-independent table envelope, or `None` to check self-collision only. Default
    /// [`table_envelope`] of the default [`SceneParams`].
    pub table: Option<BoxShape>,
    /// Sample inside this sub-box of the joint limits instead of all of them (lower, upper);
    /// `None` (default) samples the arm's limits. Small test roadmaps use it to get dense
    /// graphs around the scenes they test.
    pub sample_box: Option<([f64; DOF], [f64; DOF])>,
}

impl Default for RoadmapParams {
    fn default() -> Self {
        Self {
            num_nodes: 210_000,
            neighbours: 15,
            seed: 0,
            edge_resolution: 0.01,
            margin: 0.0,
            table: Some(table_envelope(&SceneParams::default())),
            sample_box: None,
        }
    }
}

/// [`RoadmapParams`] that passed [`RoadmapParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidRoadmapParams(RoadmapParams);

impl ValidRoadmapParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &RoadmapParams {
        &self.0
    }
}

impl RoadmapParams {
    /// Checks: `1 <= neighbours <= 64`, `neighbours < num_nodes < 2^32 - 2` (two state ids are
    /// reserved for a scene's start and goal), a finite positive resolution, a finite margin
    /// `>= 0`, a table with finite values and positive half extents, a sample box with finite
    /// `lower < upper` per joint (containment in the arm's limits is checked by
    /// [`Roadmap::build`]).
    pub fn validate(self) -> Result<ValidRoadmapParams> {
        if !(1..=64).contains(&self.neighbours) {
            return Err(Error::param(
                "neighbours",
                format!("{} must be in 1..=64", self.neighbours),
            ));
        }
        if self.num_nodes <= self.neighbours || self.num_nodes >= (u32::MAX - 2) as usize {
            return Err(Error::param(
                "num_nodes",
                format!(
                    "{} must exceed neighbours ({}) and be below 2^32 - 2",
                    self.num_nodes, self.neighbours
                ),
            ));
        }
        if !(self.edge_resolution.is_finite() && self.edge_resolution > 0.0) {
            return Err(Error::param(
                "edge_resolution",
                format!("{} must be finite and > 0", self.edge_resolution),
            ));
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            return Err(Error::param(
                "margin",
                format!("{} must be finite and >= 0", self.margin),
            ));
        }
        if let Some(t) = &self.table {
            t.obb().map_err(|_| {
                Error::param(
                    "table",
                    format!("{t:?}: needs finite values, positive sizes"),
                )
            })?;
        }
        if let Some((lo, hi)) = &self.sample_box {
            JointLimits::new(*lo, *hi).map_err(|_| {
                Error::param("sample_box", "needs finite lower < upper for every joint")
            })?;
        }
        Ok(ValidRoadmapParams(self))
    }
}

/// What building took (seconds are wall-clock on the building machine).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct BuildStats {
    /// Configurations drawn (in whole sampling chunks).
    pub samples_drawn: u64,
    /// Of those, rejected by self-collision or the table envelope.
    pub samples_rejected: u64,
    /// Distinct unordered neighbour pairs checked.
    pub candidate_pairs: u64,
    /// Of those, blocked (self-collision or table envelope along the segment).
    pub blocked_pairs: u64,
    /// Sampling and node checks.
    pub sample_seconds: f64,
    /// Building the k-d tree.
    pub tree_seconds: f64,
    /// All k-nearest-neighbour queries.
    pub query_seconds: f64,
    /// Edge checks.
    pub edge_seconds: f64,
    /// Everything.
    pub total_seconds: f64,
}

/// Whether [`Roadmap::load_or_build`] loaded the cache or had to build.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum CacheStatus {
    /// The cache matched the request and was loaded.
    Loaded,
    /// The roadmap was built and written; why the cache could not be used.
    Built {
        /// `missing`, `stale: ...` or `unreadable: ...`.
        reason: String,
    },
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct Header {
    magic: [u8; 8],
    version: u32,
    params: RoadmapParams,
    arm: u64,
}

#[derive(Serialize, Deserialize)]
struct Body {
    nodes: Vec<Config>,
    offsets: Vec<u32>,
    targets: Vec<u32>,
    pairs: Vec<u32>,
    num_pairs: u32,
    max_edge_length: f64,
    max_degree: u32,
    stats: BuildStats,
}

/// The roadmap: nodes, directed nearest-neighbour edges in compressed rows, pair ids, and a
/// k-d tree over the nodes for nearest-node queries. Immutable once built; share it between
/// scenes with an `Arc`.
pub struct Roadmap {
    params: RoadmapParams,
    arm: u64,
    nodes: Vec<Config>,
    offsets: Vec<u32>,
    targets: Vec<u32>,
    pairs: Vec<u32>,
    num_pairs: u32,
    max_edge_length: f64,
    max_degree: u32,
    stats: BuildStats,
    tree: ImmutableKdTree<f64, DOF>,
    reverse: OnceLock<(Vec<u32>, Vec<u32>)>,
}

impl std::fmt::Debug for Roadmap {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Roadmap")
            .field("nodes", &self.nodes.len())
            .field("edges", &self.targets.len())
            .field("pairs", &self.num_pairs)
            .field("max_degree", &self.max_degree)
            .field("max_edge_length", &self.max_edge_length)
            .field("params", &self.params)
            .finish_non_exhaustive()
    }
}

/// A fingerprint of everything in the arm model that decides collisions: DH table, joint
/// limits, capsules and self pairs (FNV-1a over the bit patterns). A cache built for another
/// arm model is stale.
#[must_use]
pub fn arm_fingerprint(arm: &Arm) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            h ^= u64::from(b);
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for r in arm.dh() {
        for v in [r.a, r.d, r.cos_alpha, r.sin_alpha] {
            eat(v.to_bits());
        }
    }
    for v in arm.limits().lower().iter().chain(arm.limits().upper()) {
        eat(v.to_bits());
    }
    for c in arm.capsules() {
        for e in [c.from, c.to] {
            eat(e.frame as u64);
            for v in e.local.iter() {
                eat(v.to_bits());
            }
        }
        eat(c.radius.to_bits());
    }
    for &(i, j) in arm.self_pairs() {
        eat(i as u64);
        eat(j as u64);
    }
    h
}

fn key(a: u32, b: u32) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    (u64::from(lo) << 32) | u64::from(hi)
}

impl Roadmap {
    /// Builds the roadmap (rayon: sampling, the neighbour queries and the edge checks run in
    /// parallel; the result does not depend on the number of threads).
    ///
    /// 1. Nodes: uniform draws in the sample box (default the arm's limits), one `ChaCha8`
    ///    stream per chunk of 4096 candidates from `seed`; kept when free of self-collision and
    ///    the table envelope (at `margin`), in draw order, until `num_nodes`.
    /// 2. A k-d tree (kiddo's immutable tree) and a `neighbours`-nearest query per node.
    /// 3. Every distinct unordered candidate pair checked once with
    ///    [`CollisionWorld::motion_free`] (self-collision and the envelope) at
    ///    `edge_resolution`; free pairs get consecutive pair ids in key order.
    ///
    /// Complexity: O(n log n) for the tree, O(n k log n) for the queries (in 7 dimensions the
    /// tree prunes poorly, so the constant is large), O(n k m) collision checks for edges
    /// needing `m` poses. Memory: about 110 bytes per node plus 8 per edge.
    pub fn build(arm: &Arm, params: &ValidRoadmapParams) -> Result<Self> {
        let started = Instant::now();
        let p = params.get();
        let mut stats = BuildStats::default();
        let sampler = sample_limits(arm, p)?;
        let world = envelope_world(arm, p)?;
        let nodes = sample_nodes(&sampler, &world, p, &mut stats)?;
        stats.sample_seconds = started.elapsed().as_secs_f64();

        let t = Instant::now();
        let points: Vec<[f64; DOF]> = nodes.iter().map(|q| *q.as_array()).collect();
        let tree: ImmutableKdTree<f64, DOF> = ImmutableKdTree::new_from_slice(&points);
        stats.tree_seconds = t.elapsed().as_secs_f64();
        let t = Instant::now();
        let knn = nearest_rows(&tree, &points, p.neighbours);
        stats.query_seconds = t.elapsed().as_secs_f64();

        let t = Instant::now();
        let rows = check_rows(&world, &nodes, &knn, p, &mut stats);
        stats.edge_seconds = t.elapsed().as_secs_f64();
        stats.total_seconds = started.elapsed().as_secs_f64();
        Ok(Self {
            params: p.clone(),
            arm: arm_fingerprint(arm),
            nodes,
            offsets: rows.offsets,
            targets: rows.targets,
            pairs: rows.pairs,
            num_pairs: rows.num_pairs,
            max_edge_length: rows.max_edge_length,
            max_degree: rows.max_degree,
            stats,
            tree,
            reverse: OnceLock::new(),
        })
    }

    /// The in-neighbours of node `i` (the nodes with an edge to `i`), in increasing id order.
    /// The reversed rows are built on first use (O(edges), 4 bytes per edge and node).
    #[must_use]
    pub fn predecessors(&self, i: u32) -> &[u32] {
        let (offsets, sources) = self.reverse.get_or_init(|| {
            let n = self.nodes.len();
            let mut count = vec![0u32; n + 1];
            for &t in &self.targets {
                count[t as usize + 1] += 1;
            }
            for k in 0..n {
                count[k + 1] += count[k];
            }
            let mut fill = count.clone();
            let mut sources = vec![0u32; self.targets.len()];
            for v in 0..n {
                let (a, b) = self.row(v as u32);
                for &t in &self.targets[a..b] {
                    sources[fill[t as usize] as usize] = v as u32;
                    fill[t as usize] += 1;
                }
            }
            (count, sources)
        });
        let i = i as usize;
        &sources[offsets[i] as usize..offsets[i + 1] as usize]
    }

    /// The parameters it was built with.
    #[must_use]
    pub fn params(&self) -> &RoadmapParams {
        &self.params
    }

    /// The [`arm_fingerprint`] of the arm model it was built for.
    #[must_use]
    pub fn arm_fingerprint(&self) -> u64 {
        self.arm
    }

    /// Build statistics (as recorded when it was built; a loaded roadmap keeps them).
    #[must_use]
    pub fn stats(&self) -> &BuildStats {
        &self.stats
    }

    /// Number of nodes.
    #[must_use]
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether there are no nodes (never, for a built roadmap).
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// All nodes, by id.
    #[must_use]
    pub fn nodes(&self) -> &[Config] {
        &self.nodes
    }

    /// Node `i`. Panics if `i >= len()` (ids come from the roadmap itself).
    #[must_use]
    pub fn node(&self, i: u32) -> &Config {
        &self.nodes[i as usize]
    }

    /// The out-neighbours of node `i`, nearest first.
    #[must_use]
    pub fn neighbours(&self, i: u32) -> &[u32] {
        let (a, b) = self.row(i);
        &self.targets[a..b]
    }

    /// The pair ids of node `i`'s out-edges (parallel to [`Roadmap::neighbours`]).
    #[must_use]
    pub fn pair_ids(&self, i: u32) -> &[u32] {
        let (a, b) = self.row(i);
        &self.pairs[a..b]
    }

    fn row(&self, i: u32) -> (usize, usize) {
        let i = i as usize;
        (self.offsets[i] as usize, self.offsets[i + 1] as usize)
    }

    /// Number of directed edges.
    #[must_use]
    pub fn num_edges(&self) -> usize {
        self.targets.len()
    }

    /// Number of distinct unordered free pairs (pair ids are `0..num_pairs`).
    #[must_use]
    pub fn num_pairs(&self) -> usize {
        self.num_pairs as usize
    }

    /// Largest out-degree.
    #[must_use]
    pub fn max_degree(&self) -> usize {
        self.max_degree as usize
    }

    /// Longest edge (joint-space distance, radians).
    #[must_use]
    pub fn max_edge_length(&self) -> f64 {
        self.max_edge_length
    }

    /// The `k` nodes nearest to `q` (joint-space distance), nearest first, as `(id, distance)`.
    /// O(log n) expected per result (worse in 7 dimensions).
    #[must_use]
    pub fn nearest(&self, q: &Config, k: usize) -> Vec<(u32, f64)> {
        let Some(k) = NonZero::new(k.min(self.nodes.len())) else {
            return Vec::new();
        };
        self.tree
            .nearest_n::<SquaredEuclidean>(q.as_array(), k)
            .into_iter()
            .map(|nb| (nb.item as u32, nb.distance.sqrt()))
            .collect()
    }

    /// The collision world of the build-time checks: the table envelope (if any) at the
    /// roadmap's margin, and the arm's self-collision pairs.
    pub fn envelope_world(&self, arm: &Arm) -> Result<CollisionWorld> {
        envelope_world(arm, &self.params)
    }

    fn header(&self) -> Header {
        Header {
            magic: MAGIC,
            version: ROADMAP_FORMAT_VERSION,
            params: self.params.clone(),
            arm: self.arm,
        }
    }

    /// Writes the roadmap to `path` atomically (a temporary file beside it, synced, then
    /// renamed). Missing parent folders are created.
    pub fn save(&self, path: &Path) -> Result<()> {
        let bad = |what: String| Error::Layout {
            path: path.to_path_buf(),
            what,
        };
        let mut bytes = postcard::to_stdvec(&self.header())
            .map_err(|e| bad(format!("cannot encode the header: {e}")))?;
        let body = Body {
            nodes: self.nodes.clone(),
            offsets: self.offsets.clone(),
            targets: self.targets.clone(),
            pairs: self.pairs.clone(),
            num_pairs: self.num_pairs,
            max_edge_length: self.max_edge_length,
            max_degree: self.max_degree,
            stats: self.stats,
        };
        bytes = postcard::to_extend(&body, bytes)
            .map_err(|e| bad(format!("cannot encode the roadmap: {e}")))?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
        }
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(format!(".tmp{}", std::process::id()));
        let tmp = PathBuf::from(tmp);
        let write = || -> std::io::Result<()> {
            let mut file = std::fs::File::create(&tmp)?;
            file.write_all(&bytes)?;
            file.sync_all()
        };
        if let Err(e) = write() {
            std::fs::remove_file(&tmp).ok();
            return Err(Error::io(&tmp, e));
        }
        std::fs::rename(&tmp, path).map_err(|e| Error::io(path, e))
    }

    /// Reads a roadmap written by [`Roadmap::save`] and checks that it was built for `arm` and
    /// `params` (else [`Error::Layout`] naming the difference) and that its body is consistent
    /// (row offsets, ids in range). Rebuilds the k-d tree.
    pub fn load(path: &Path, arm: &Arm, params: &ValidRoadmapParams) -> Result<Self> {
        let bytes = std::fs::read(path).map_err(|e| Error::io(path, e))?;
        Self::decode(path, &bytes, arm, params)
    }

    /// Loads the cache at `path` if it matches `arm` and `params`, else builds the roadmap and
    /// writes it there (a missing, stale or unreadable cache is rebuilt, never an error; I/O
    /// errors writing the new one are).
    pub fn load_or_build(
        path: &Path,
        arm: &Arm,
        params: &ValidRoadmapParams,
    ) -> Result<(Self, CacheStatus)> {
        let reason = match std::fs::read(path) {
            Ok(bytes) => match Self::decode(path, &bytes, arm, params) {
                Ok(r) => return Ok((r, CacheStatus::Loaded)),
                Err(Error::Layout { what, .. }) => what,
                Err(e) => format!("unreadable: {e}"),
            },
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => "missing".to_string(),
            Err(e) => format!("unreadable: {e}"),
        };
        let roadmap = Self::build(arm, params)?;
        roadmap.save(path)?;
        Ok((roadmap, CacheStatus::Built { reason }))
    }

    fn decode(path: &Path, bytes: &[u8], arm: &Arm, params: &ValidRoadmapParams) -> Result<Self> {
        let bad = |what: String| Error::Layout {
            path: path.to_path_buf(),
            what,
        };
        let (header, rest) = postcard::take_from_bytes::<Header>(bytes)
            .map_err(|e| bad(format!("unreadable: not a roadmap cache ({e})")))?;
        if header.magic != MAGIC {
            return Err(bad("unreadable: not a roadmap cache (magic)".into()));
        }
        if header.version != ROADMAP_FORMAT_VERSION {
            return Err(bad(format!(
                "stale: format version {} (this build reads {ROADMAP_FORMAT_VERSION})",
                header.version
            )));
        }
        if header.params != *params.get() {
            return Err(bad(format!(
                "stale: built with {:?}, requested {:?}",
                header.params,
                params.get()
            )));
        }
        if header.arm != arm_fingerprint(arm) {
            return Err(bad("stale: built for another arm model".into()));
        }
        let (body, rest) = postcard::take_from_bytes::<Body>(rest)
            .map_err(|e| bad(format!("unreadable: corrupt body ({e})")))?;
        if !rest.is_empty() {
            return Err(bad(format!("unreadable: {} trailing bytes", rest.len())));
        }
        let n = body.nodes.len();
        let consistent = n == header.params.num_nodes
            && body.offsets.len() == n + 1
            && body.offsets.first() == Some(&0)
            && body.offsets.windows(2).all(|w| w[0] <= w[1])
            && body.offsets.last().map(|&e| e as usize) == Some(body.targets.len())
            && body.pairs.len() == body.targets.len()
            && body.targets.iter().all(|&t| (t as usize) < n)
            && body.pairs.iter().all(|&q| q < body.num_pairs)
            && body.nodes.iter().all(|q| arm.limits().contains(q))
            && body.max_edge_length.is_finite();
        if !consistent {
            return Err(bad("unreadable: inconsistent roadmap body".into()));
        }
        let points: Vec<[f64; DOF]> = body.nodes.iter().map(|q| *q.as_array()).collect();
        let tree = ImmutableKdTree::new_from_slice(&points);
        Ok(Self {
            params: header.params,
            arm: header.arm,
            nodes: body.nodes,
            offsets: body.offsets,
            targets: body.targets,
            pairs: body.pairs,
            num_pairs: body.num_pairs,
            max_edge_length: body.max_edge_length,
            max_degree: body.max_degree,
            stats: body.stats,
            tree,
            reverse: OnceLock::new(),
        })
    }
}

/// The sampling box: the arm's limits, or the parameters' sub-box (which must lie inside them).
fn sample_limits(arm: &Arm, p: &RoadmapParams) -> Result<JointLimits> {
    let Some((lo, hi)) = p.sample_box else {
        return Ok(*arm.limits());
    };
    let (al, au) = (arm.limits().lower(), arm.limits().upper());
    if (0..DOF).any(|i| lo[i] < al[i] || hi[i] > au[i]) {
        return Err(Error::param(
            "sample_box",
            "must lie inside the arm's joint limits",
        ));
    }
    JointLimits::new(lo, hi)
}

fn envelope_world(arm: &Arm, p: &RoadmapParams) -> Result<CollisionWorld> {
    let objects = match &p.table {
        Some(t) => vec![t.obb()?],
        None => Vec::new(),
    };
    CollisionWorld::from_objects(arm.clone(), objects, p.margin)
}

/// Clearance below which the certified pre-pass of [`segment_free`] gives up (metres).
const CERTIFY_CLEARANCE: f64 = 1e-4;

/// [`CollisionWorld::motion_free`] at `resolution`, answered by the certified continuous check
/// first where it can: a segment the certified check passes is free at every point, hence at
/// every pose the discrete check would visit, so the answer is always the discrete check's
/// (only segments the certified check cannot pass — blocked or grazing — run the discrete
/// check). Free segments far from contact need a handful of poses instead of one per
/// `resolution` of motion.
pub(crate) fn segment_free(
    world: &CollisionWorld,
    a: &Config,
    b: &Config,
    resolution: f64,
) -> bool {
    world.motion_free_certified(a, b, CERTIFY_CLEARANCE) || world.motion_free(a, b, resolution)
}

/// Step 1 of [`Roadmap::build`]: `num_nodes` free configurations in draw order.
fn sample_nodes(
    sampler: &JointLimits,
    world: &CollisionWorld,
    p: &RoadmapParams,
    stats: &mut BuildStats,
) -> Result<Vec<Config>> {
    let n = p.num_nodes;
    let mut nodes: Vec<Config> = Vec::with_capacity(n);
    let mut next_chunk = 0u64;
    while nodes.len() < n {
        let missing = n - nodes.len();
        // Acceptance is about 90% in the WAM's limits; ask for a little more than needed.
        let chunks = (missing + missing / 4).div_ceil(SAMPLE_CHUNK).max(1) as u64;
        let batch: Vec<Vec<Config>> = (next_chunk..next_chunk + chunks)
            .into_par_iter()
            .map(|c| {
                let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
                rng.set_stream(c);
                (0..SAMPLE_CHUNK)
                    .map(|_| sampler.sample(&mut rng))
                    .filter(|q| !world.in_collision(q))
                    .collect()
            })
            .collect();
        next_chunk += chunks;
        for chunk in batch {
            stats.samples_drawn += SAMPLE_CHUNK as u64;
            stats.samples_rejected += (SAMPLE_CHUNK - chunk.len()) as u64;
            let take = chunk.len().min(n - nodes.len());
            nodes.extend_from_slice(&chunk[..take]);
        }
        if nodes.len() < n && stats.samples_drawn > 1000 * n as u64 + 100_000 {
            return Err(Error::Sampling {
                what: format!(
                    "only {} of {n} roadmap nodes are free after {} draws",
                    nodes.len(),
                    stats.samples_drawn
                ),
            });
        }
    }
    Ok(nodes)
}

/// Step 2: the `k` nearest other nodes of every node, nearest first (`k` per node, flat).
fn nearest_rows(tree: &ImmutableKdTree<f64, DOF>, points: &[[f64; DOF]], k: usize) -> Vec<u32> {
    let want = NonZero::new(k + 1).unwrap_or(NonZero::<usize>::MIN);
    (0..points.len())
        .into_par_iter()
        .flat_map_iter(|i| {
            let found = tree.nearest_n::<SquaredEuclidean>(&points[i], want);
            let mut row: Vec<u32> = found
                .iter()
                .map(|nb| nb.item as u32)
                .filter(|&j| j as usize != i)
                .collect();
            // Fewer than k distinct others only if n <= k, which validation excludes.
            row.truncate(k);
            row.resize(k, u32::MAX);
            row
        })
        .collect()
}

/// The compressed rows of the free edges.
struct Rows {
    offsets: Vec<u32>,
    targets: Vec<u32>,
    pairs: Vec<u32>,
    num_pairs: u32,
    max_edge_length: f64,
    max_degree: u32,
}

/// Step 3: every distinct unordered candidate pair checked once (in parallel); free pairs get
/// consecutive ids in key order; rows keep the free candidates in distance order.
fn check_rows(
    world: &CollisionWorld,
    nodes: &[Config],
    knn: &[u32],
    p: &RoadmapParams,
    stats: &mut BuildStats,
) -> Rows {
    let (n, k) = (nodes.len(), p.neighbours);
    let mut keys: Vec<u64> = (0..n)
        .flat_map(|i| {
            knn[i * k..(i + 1) * k]
                .iter()
                .filter(|&&j| j != u32::MAX)
                .map(move |&j| key(i as u32, j))
        })
        .collect();
    keys.par_sort_unstable();
    keys.dedup();
    let free: Vec<bool> = keys
        .par_iter()
        .map(|&kk| {
            let (a, b) = ((kk >> 32) as usize, (kk & 0xffff_ffff) as usize);
            segment_free(world, &nodes[a], &nodes[b], p.edge_resolution)
        })
        .collect();
    stats.candidate_pairs = keys.len() as u64;
    stats.blocked_pairs = free.iter().filter(|f| !**f).count() as u64;
    let mut pair_id = vec![u32::MAX; keys.len()];
    let mut num_pairs = 0u32;
    for (slot, f) in pair_id.iter_mut().zip(&free) {
        if *f {
            *slot = num_pairs;
            num_pairs += 1;
        }
    }
    let mut rows = Rows {
        offsets: Vec::with_capacity(n + 1),
        targets: Vec::with_capacity(n * k),
        pairs: Vec::with_capacity(n * k),
        num_pairs,
        max_edge_length: 0.0,
        max_degree: 0,
    };
    rows.offsets.push(0u32);
    for i in 0..n {
        for &j in &knn[i * k..(i + 1) * k] {
            if j == u32::MAX {
                continue;
            }
            let idx = keys
                .binary_search(&key(i as u32, j))
                .unwrap_or_else(|_| unreachable!("every candidate pair is in the key list"));
            if pair_id[idx] != u32::MAX {
                rows.targets.push(j);
                rows.pairs.push(pair_id[idx]);
                rows.max_edge_length = rows
                    .max_edge_length
                    .max(nodes[i].distance(&nodes[j as usize]));
            }
        }
        let end = rows.targets.len() as u32;
        rows.max_degree = rows.max_degree.max(end - rows.offsets[i]);
        rows.offsets.push(end);
    }
    rows
}
