//! The discrete features of a roadmap transition (thesis ch. 7, "we trained our discrete
//! planner using the following features"; 95 in the thesis, [`NUM_FEATURES`] = 96 here).
//!
//! A transition `s -> t` is evaluated at its configurations: the poses at
//! `lerp(s, t, j / m)` for `j = 1..=m`, `m` the featurizer's samples per transition
//! ([`EdgeFeaturizer::samples`], default [`DEFAULT_SAMPLES_PER_EDGE`] = 1: the destination
//! only; the destination is always the last sample and the source is the previous
//! transition's last sample, so along a path every configuration after the start counts
//! once), plus the pose at `s` for the end-effector travel.
//!
//! Why `m = 1` by default (measured, `docs/wam-domain.md`): the admissible heuristic knows each
//! node's own sample exactly but can only bound the interior samples of an edge it has not
//! evaluated by each histogram's cheapest bin, so with `m = 4` it missed about 100 of 169 nats
//! of a held-out scene's soft cost and `SoftStar` expanded up to 67,000 states (7 s); with
//! `m = 1` the bound is exact on every sample and the graph IOC predicts as well (the WAM
//! experiment's success rates). Edges are still checked for collisions along their length.
//! The destination sample of every transition into a node is the same, so it is computed once
//! per node ([`crate::ioc::WamProcess`] memoises it).
//!
//! Per sample: the arm's exact signed distance to each object (table, target, obstacles), the
//! smallest self-pair distance, the end-effector (flange) position relative to the target in
//! the target's approach frame, and the flange orientation relative to the start
//! configuration's.
//!
//! The approach frame of the target: `u` the horizontal unit vector from the base axis to the
//! target centre, `n = z x u` (the target's left, [`crate::Scene::side_normal`]), `z` up;
//! `lateral = (p - c) . n` (negative = right of the target), `longitudinal = (p - c) . u`
//! (negative = between the base and the target), `vertical = p_z - c_z`.
//!
//! Every feature is non-negative. Kinds (see [`FeatureKind`]): histogram bins count the
//! samples whose value falls in the bin (integers `0..=m`; the bins of one histogram
//! partition the real line, so they sum to `m`), counts are integers `0..=m`, flags `0/1`,
//! unit features lie in `[0, 1]`, the constant is 1 and the length is the joint-space length
//! over [`LENGTH_SCALE`]. The full table (index, name, meaning, range) is
//! [`feature_table`] and `docs/wam-domain.md`.

use std::f64::consts::PI;
use std::sync::LazyLock;

use nalgebra::{Matrix3, Vector3};

use crate::arm::ArmPose;
use crate::config::{Config, DOF};
use crate::error::{Error, Result};
use crate::scene::Scene;
use crate::world::CollisionWorld;

/// Samples per transition (`m`) of [`EdgeFeaturizer::new`]: the destination only.
pub const DEFAULT_SAMPLES_PER_EDGE: usize = 1;
/// The most samples per transition [`EdgeFeaturizer::with_samples`] accepts (counts and bins
/// stay small integers, exact in `f32`).
pub const MAX_SAMPLES_PER_EDGE: usize = 64;
/// Number of features.
pub const NUM_FEATURES: usize = 96;
/// The length feature is the joint-space length over this (radians).
pub const LENGTH_SCALE: f64 = 2.0;

/// What values a feature takes; the heuristic's per-transition lower bound uses it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FeatureKind {
    /// Always 1.
    Constant,
    /// Joint-space length / [`LENGTH_SCALE`], in `[0, max edge / LENGTH_SCALE]`.
    Length,
    /// A real value in `[0, 1]`.
    Unit,
    /// The joint-space distance of the destination to the goal over the limit box's
    /// diagonal, in `[0, 1]` (a unit feature with a progress structure the heuristic uses).
    GoalDistance,
    /// A count of samples, integer in `0..=m`.
    Count,
    /// One bin of histogram `group`: the bins of a group count each sample exactly once.
    Bin {
        /// Histogram index (0-based, in table order).
        group: u8,
    },
    /// 0 or 1.
    Flag,
}

/// One row of the feature table.
#[derive(Debug, Clone, PartialEq)]
pub struct FeatureInfo {
    /// Short name (`obstacle_dist_bin[0.02,0.05)`).
    pub name: String,
    /// What it measures.
    pub meaning: String,
    /// Its kind (and so its range).
    pub kind: FeatureKind,
}

// Layout. Scalars first, then the histograms in blocks.
/// Constant 1.
pub const F_CONSTANT: usize = 0;
/// Joint-space length / [`LENGTH_SCALE`].
pub const F_LENGTH: usize = 1;
/// End-effector travel over the transition's samples.
pub const F_EE_TRAVEL: usize = 2;
const F_OBSTACLE_PROX_MAX: usize = 3;
const F_OBSTACLE_PROX_MEAN: usize = 4;
const F_TABLE_PROX_MAX: usize = 5;
const F_TABLE_PROX_MEAN: usize = 6;
const F_TARGET_PROX_MAX: usize = 7;
const F_TARGET_PROX_MEAN: usize = 8;
const F_EE_TARGET_DIST: usize = 9;
const H_OBSTACLE: usize = 10;
const H_TABLE: usize = 16;
const H_TARGET: usize = 22;
const F_SELF_PROX_MAX: usize = 28;
const F_SELF_PROX_MEAN: usize = 29;
const H_SELF: usize = 30;
const H_LATERAL: usize = 36;
const H_LONGITUDINAL: usize = 44;
const H_VERTICAL: usize = 52;
const H_HORIZONTAL: usize = 57;
const F_RIGHT: usize = 62;
const F_LEFT: usize = 63;
const F_RIGHT_NEAR: usize = 64;
const F_LEFT_NEAR: usize = 65;
const H_TILT: usize = 66;
const H_ROLL: usize = 73;
const H_PITCH: usize = 78;
const H_ROTATION: usize = 83;
const F_TILT_MAX: usize = 89;
/// Joint-space distance of the destination to the goal over the limit box's diagonal.
pub const F_GOAL_DISTANCE: usize = 90;
const F_GOAL_EE_DIST: usize = 91;
const F_GOAL_ROTATION: usize = 92;
const F_START_EE_DIST: usize = 93;
const F_APPROACH_MISALIGN: usize = 94;
const F_REACHES_GOAL: usize = 95;

/// Distance histogram bin edges (metres): 6 bins.
const DIST_EDGES: [f64; 5] = [0.02, 0.05, 0.1, 0.2, 0.4];
/// Lateral and longitudinal offset edges (metres): 8 bins.
const OFFSET_EDGES: [f64; 7] = [-0.3, -0.15, -0.05, 0.0, 0.05, 0.15, 0.3];
/// Vertical offset edges (metres): 5 bins.
const VERTICAL_EDGES: [f64; 4] = [-0.05, 0.05, 0.15, 0.3];
/// Horizontal distance edges (metres): 5 bins.
const HORIZONTAL_EDGES: [f64; 4] = [0.1, 0.2, 0.3, 0.5];
/// Tilt (max of roll and pitch deviation) edges (radians): 7 bins.
const TILT_EDGES: [f64; 6] = [0.05, 0.1, 0.2, 0.35, 0.5, 0.8];
/// Roll / pitch deviation edges (radians): 5 bins.
const RP_EDGES: [f64; 4] = [0.05, 0.15, 0.3, 0.6];
/// Rotation angle from the start orientation edges (radians): 6 bins.
const ROTATION_EDGES: [f64; 5] = [0.1, 0.25, 0.5, 1.0, 2.0];
/// Proximity `clamp(1 - d / D)` ranges (metres): objects and self.
const PROX_OBJECT: f64 = 0.3;
const PROX_SELF: f64 = 0.2;
/// End-effector distances are scaled by this (metres).
const EE_SCALE: f64 = 1.5;
/// End-effector travel per transition is scaled by this (metres).
const TRAVEL_SCALE: f64 = 1.0;
/// "Near" the target for the near side flags (horizontal metres).
const NEAR: f64 = 0.4;

fn bin(edges: &[f64], x: f64) -> usize {
    edges.iter().take_while(|&&e| x >= e).count()
}

fn range_label(edges: &[f64], b: usize) -> String {
    match (b.checked_sub(1).map(|i| edges[i]), edges.get(b)) {
        (None, Some(hi)) => format!("(-inf,{hi})"),
        (Some(lo), Some(hi)) => format!("[{lo},{hi})"),
        (Some(lo), None) => format!("[{lo},inf)"),
        (None, None) => "(-inf,inf)".into(),
    }
}

/// The feature table, in index order (names, meanings, kinds).
#[must_use]
pub fn feature_table() -> &'static [FeatureInfo] {
    &TABLE
}

static TABLE: LazyLock<Vec<FeatureInfo>> = LazyLock::new(build_table);

#[allow(clippy::too_many_lines, reason = "one entry per feature")]
fn build_table() -> Vec<FeatureInfo> {
    let mut t: Vec<FeatureInfo> = Vec::with_capacity(NUM_FEATURES);
    let mut push = |name: String, meaning: String, kind: FeatureKind| {
        t.push(FeatureInfo {
            name,
            meaning,
            kind,
        });
    };
    let unit = FeatureKind::Unit;
    push(
        "constant".into(),
        "1 per transition".into(),
        FeatureKind::Constant,
    );
    push(
        "length".into(),
        format!("joint-space length / {LENGTH_SCALE} rad"),
        FeatureKind::Length,
    );
    push(
        "ee_travel".into(),
        format!("end-effector path length over the samples / {TRAVEL_SCALE} m, capped at 1"),
        unit,
    );
    for (what, key) in [
        ("obstacle", "the nearest obstacle box"),
        ("table", "the table"),
        ("target", "the target object"),
    ] {
        push(
            format!("{what}_proximity_max"),
            format!(
                "max over samples of clamp(1 - d / {PROX_OBJECT} m), d = arm distance to {key}"
            ),
            unit,
        );
        push(
            format!("{what}_proximity_mean"),
            format!("mean over samples of the same proximity to {key}"),
            unit,
        );
    }
    push(
        "ee_target_distance".into(),
        format!("mean end-effector distance to the target centre / {EE_SCALE} m, capped at 1"),
        unit,
    );
    let mut group = 0u8;
    let hist = |t: &mut dyn FnMut(String, String, FeatureKind),
                name: &str,
                what: &str,
                edges: &[f64],
                group: &mut u8| {
        for b in 0..=edges.len() {
            t(
                format!("{name}_bin{}", range_label(edges, b)),
                format!("samples with {what} in {}", range_label(edges, b)),
                FeatureKind::Bin { group: *group },
            );
        }
        *group += 1;
    };
    hist(
        &mut push,
        "obstacle_dist",
        "arm-obstacle distance (m)",
        &DIST_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "table_dist",
        "arm-table distance (m)",
        &DIST_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "target_dist",
        "arm-target distance (m)",
        &DIST_EDGES,
        &mut group,
    );
    push(
        "self_proximity_max".into(),
        format!(
            "max over samples of clamp(1 - d / {PROX_SELF} m), d = smallest self-pair distance"
        ),
        unit,
    );
    push(
        "self_proximity_mean".into(),
        "mean over samples of the same self proximity".into(),
        unit,
    );
    hist(
        &mut push,
        "self_dist",
        "smallest self-pair distance (m)",
        &DIST_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "lateral",
        "end-effector lateral offset from the target (m, + = left)",
        &OFFSET_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "longitudinal",
        "end-effector offset along base-to-target (m, - = before the target)",
        &OFFSET_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "vertical",
        "end-effector height above the target centre (m)",
        &VERTICAL_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "horizontal",
        "end-effector horizontal distance to the target centre (m)",
        &HORIZONTAL_EDGES,
        &mut group,
    );
    push(
        "right".into(),
        "samples with the end effector right of the target (lateral < 0)".into(),
        FeatureKind::Count,
    );
    push(
        "left".into(),
        "samples with the end effector left of the target (lateral > 0)".into(),
        FeatureKind::Count,
    );
    push(
        "right_near".into(),
        format!("samples right of the target and within {NEAR} m of it horizontally"),
        FeatureKind::Count,
    );
    push(
        "left_near".into(),
        format!("samples left of the target and within {NEAR} m of it horizontally"),
        FeatureKind::Count,
    );
    hist(
        &mut push,
        "tilt",
        "max(|roll|, |pitch|) of the flange relative to the start orientation (rad)",
        &TILT_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "roll",
        "|roll| relative to the start orientation (rad)",
        &RP_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "pitch",
        "|pitch| relative to the start orientation (rad)",
        &RP_EDGES,
        &mut group,
    );
    hist(
        &mut push,
        "rotation",
        "rotation angle from the start orientation (rad)",
        &ROTATION_EDGES,
        &mut group,
    );
    push(
        "tilt_max".into(),
        "max over samples of the tilt / (pi/2), capped at 1".into(),
        unit,
    );
    push(
        "goal_distance".into(),
        "joint-space distance of the destination to the goal / the limit box's diagonal".into(),
        FeatureKind::GoalDistance,
    );
    push(
        "goal_ee_distance".into(),
        format!("end-effector distance of the destination to the goal's / {EE_SCALE} m, capped"),
        unit,
    );
    push(
        "goal_rotation".into(),
        "rotation angle between the destination's and the goal's flange / pi".into(),
        unit,
    );
    push(
        "start_ee_distance".into(),
        format!("end-effector distance of the destination to the start's / {EE_SCALE} m, capped"),
        unit,
    );
    push(
        "approach_misalignment".into(),
        "mean angle between the hand axis (flange z) and the horizontal direction to the target / pi"
            .into(),
        unit,
    );
    push(
        "reaches_goal".into(),
        "1 if the transition ends at the goal state".into(),
        FeatureKind::Flag,
    );
    debug_assert_eq!(t.len(), NUM_FEATURES);
    t
}

/// The rotation angle of `a b^T` (radians, in `[0, pi]`).
fn rotation_angle(a: &Matrix3<f64>, b: &Matrix3<f64>) -> f64 {
    let r = a * b.transpose();
    ((r.trace() - 1.0) * 0.5).clamp(-1.0, 1.0).acos()
}

fn clamp01(x: f64) -> f64 {
    if x.is_nan() { 1.0 } else { x.clamp(0.0, 1.0) }
}

/// Features that combine over samples by their maximum (the rest add up).
const MAX_FEATURES: [usize; 5] = [
    F_OBSTACLE_PROX_MAX,
    F_TABLE_PROX_MAX,
    F_TARGET_PROX_MAX,
    F_SELF_PROX_MAX,
    F_TILT_MAX,
];
const IS_MAX: [bool; NUM_FEATURES] = {
    let mut mask = [false; NUM_FEATURES];
    let mut k = 0;
    while k < MAX_FEATURES.len() {
        mask[MAX_FEATURES[k]] = true;
        k += 1;
    }
    mask
};

/// Per-scene constants of the features (the start and goal poses, the target frame) and the
/// samples per transition.
#[derive(Debug, Clone)]
pub struct EdgeFeaturizer {
    world: CollisionWorld,
    target: Vector3<f64>,
    left: Vector3<f64>,
    forward: Vector3<f64>,
    start_rotation: Matrix3<f64>,
    start_ee: Vector3<f64>,
    goal: Config,
    goal_ee: Vector3<f64>,
    goal_rotation: Matrix3<f64>,
    diameter: f64,
    samples: usize,
}

impl EdgeFeaturizer {
    /// The featurizer of `scene` in `world` (which must be the scene's collision world: table,
    /// target, obstacles in that order), with [`DEFAULT_SAMPLES_PER_EDGE`] samples per
    /// transition.
    #[must_use]
    pub fn new(world: CollisionWorld, scene: &Scene) -> Self {
        let arm = world.arm();
        let (lo, hi) = (arm.limits().lower(), arm.limits().upper());
        let diameter = (0..DOF)
            .map(|i| (hi[i] - lo[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        let start = arm.frames(&scene.start);
        let goal = arm.frames(&scene.goal);
        let target = Vector3::from(scene.target.center);
        let left = scene.side_normal();
        let forward = Vector3::new(left.y, -left.x, 0.0);
        Self {
            target,
            left,
            forward,
            start_rotation: start.end_effector().rotation,
            start_ee: start.end_effector().origin,
            goal: scene.goal,
            goal_ee: goal.end_effector().origin,
            goal_rotation: goal.end_effector().rotation,
            diameter,
            world,
            samples: DEFAULT_SAMPLES_PER_EDGE,
        }
    }

    /// The same featurizer with `samples` samples per transition (`1..=`
    /// [`MAX_SAMPLES_PER_EDGE`]; [`Error::InvalidParameter`] otherwise). More samples see
    /// along each edge but loosen the heuristic (see the module docs).
    ///
    /// # Errors
    /// [`Error::InvalidParameter`] for `samples` out of range.
    pub fn with_samples(mut self, samples: usize) -> Result<Self> {
        if !(1..=MAX_SAMPLES_PER_EDGE).contains(&samples) {
            return Err(Error::InvalidParameter {
                name: "samples_per_edge",
                reason: format!("{samples} is not in 1..={MAX_SAMPLES_PER_EDGE}"),
            });
        }
        self.samples = samples;
        Ok(self)
    }

    /// Samples per transition (`m`).
    #[must_use]
    pub fn samples(&self) -> usize {
        self.samples
    }

    /// The limit box's diagonal (radians), the scale of the goal distance feature.
    #[must_use]
    pub fn diameter(&self) -> f64 {
        self.diameter
    }

    /// The end-effector (flange) position at `q`, for [`EdgeFeaturizer::edge_terms`].
    #[must_use]
    pub fn ee_position(&self, q: &Config) -> Vector3<f64> {
        self.world.arm().frames(q).end_effector().origin
    }

    /// Writes the features of the transition `from -> to` into `out` (length
    /// [`NUM_FEATURES`]; `to_goal` marks a transition into the goal state). All values finite
    /// and non-negative. The sum of [`EdgeFeaturizer::destination_contributions`] of `to` and
    /// [`EdgeFeaturizer::edge_terms`], combined by [`combine_destination`]. O(m (capsules x
    /// objects + self pairs)), no allocation beyond a small distance buffer.
    pub fn features(&self, from: &Config, to: &Config, to_goal: bool, out: &mut [f64]) {
        let mut dest = [0.0f64; NUM_FEATURES];
        let ee_to = self.destination_contributions(to, to_goal, &mut dest);
        self.edge_terms(from, to, &self.ee_position(from), &ee_to, out);
        combine_destination(out, dest.iter().copied());
    }

    /// The terms of the transition `from -> to` that are not its destination's: its `m - 1`
    /// interior samples, the constant, the length and the end-effector travel (`ee_from`,
    /// `ee_to` the end-effector positions at the ends, [`EdgeFeaturizer::ee_position`]).
    /// Overwrites `out`. With one sample per transition this needs no pose at all.
    pub fn edge_terms(
        &self,
        from: &Config,
        to: &Config,
        ee_from: &Vector3<f64>,
        ee_to: &Vector3<f64>,
        out: &mut [f64],
    ) {
        let out = &mut out[..NUM_FEATURES];
        out.fill(0.0);
        let arm = self.world.arm();
        let mut buf = DistanceBuffer::new(self.world.objects().len());
        let m = self.samples as f64;
        let mut prev_ee = *ee_from;
        let mut travel = 0.0;
        for j in 1..self.samples {
            let pose = arm.pose(&from.lerp(to, j as f64 / m));
            let ee = pose.ee_position();
            travel += (ee - prev_ee).norm();
            prev_ee = ee;
            self.add_sample(&pose, buf.get(), out);
        }
        travel += (ee_to - prev_ee).norm();
        out[F_CONSTANT] = 1.0;
        out[F_LENGTH] = from.distance(to) / LENGTH_SCALE;
        out[F_EE_TRAVEL] = clamp01(travel / TRAVEL_SCALE);
    }

    /// The contribution of a transition's last sample — its destination `q` — to its
    /// features: the same for every transition into `q` (maxima take at least this value,
    /// sums and counts add this term, destination features are exactly it; the constant,
    /// length and travel are 0). `is_goal` marks the goal state. A transition's features are
    /// these combined with [`EdgeFeaturizer::edge_terms`] ([`combine_destination`]); the
    /// heuristic bounds every transition into `q` by them.
    /// Returns the end-effector position at `q` (as [`EdgeFeaturizer::ee_position`]).
    pub fn destination_contributions(
        &self,
        q: &Config,
        is_goal: bool,
        out: &mut [f64],
    ) -> Vector3<f64> {
        let out = &mut out[..NUM_FEATURES];
        out.fill(0.0);
        let pose = self.world.arm().pose(q);
        let mut buf = DistanceBuffer::new(self.world.objects().len());
        self.add_sample(&pose, buf.get(), out);
        self.add_destination(&pose, q, is_goal, out);
        pose.ee_position()
    }

    /// Adds one sample's terms: maxima, means (divided by `m`), histogram bins and counts.
    fn add_sample(&self, pose: &ArmPose, dist: &mut [f64], out: &mut [f64]) {
        let arm = self.world.arm();
        let m = self.samples as f64;
        // The buffer holds exactly the objects: cannot fail.
        let _ = self.world.object_distances(pose, dist);
        let table = dist[0];
        let target = dist[1];
        let obstacle = dist[2..].iter().copied().fold(f64::INFINITY, f64::min);
        let (self_d, _) = arm.self_distance(pose);
        let ee = pose.ee_position();
        for (max_i, mean_i, hist, d) in [
            (
                F_OBSTACLE_PROX_MAX,
                F_OBSTACLE_PROX_MEAN,
                H_OBSTACLE,
                obstacle,
            ),
            (F_TABLE_PROX_MAX, F_TABLE_PROX_MEAN, H_TABLE, table),
            (F_TARGET_PROX_MAX, F_TARGET_PROX_MEAN, H_TARGET, target),
        ] {
            let prox = clamp01(1.0 - d / PROX_OBJECT);
            out[max_i] = out[max_i].max(prox);
            out[mean_i] += prox / m;
            out[hist + bin(&DIST_EDGES, d)] += 1.0;
        }
        let prox = clamp01(1.0 - self_d / PROX_SELF);
        out[F_SELF_PROX_MAX] = out[F_SELF_PROX_MAX].max(prox);
        out[F_SELF_PROX_MEAN] += prox / m;
        out[H_SELF + bin(&DIST_EDGES, self_d)] += 1.0;

        let delta = ee - self.target;
        out[F_EE_TARGET_DIST] += clamp01(delta.norm() / EE_SCALE) / m;
        let lateral = delta.dot(&self.left);
        let longitudinal = delta.dot(&self.forward);
        let horizontal = delta.x.hypot(delta.y);
        out[H_LATERAL + bin(&OFFSET_EDGES, lateral)] += 1.0;
        out[H_LONGITUDINAL + bin(&OFFSET_EDGES, longitudinal)] += 1.0;
        out[H_VERTICAL + bin(&VERTICAL_EDGES, delta.z)] += 1.0;
        out[H_HORIZONTAL + bin(&HORIZONTAL_EDGES, horizontal)] += 1.0;
        let near = horizontal < NEAR;
        if lateral < 0.0 {
            out[F_RIGHT] += 1.0;
            if near {
                out[F_RIGHT_NEAR] += 1.0;
            }
        } else if lateral > 0.0 {
            out[F_LEFT] += 1.0;
            if near {
                out[F_LEFT_NEAR] += 1.0;
            }
        }

        let r = pose.frames().end_effector().rotation;
        let [roll, pitch] = crate::kinematics::tilt_deviation(&self.start_rotation, &r);
        let tilt = roll.max(pitch);
        out[H_TILT + bin(&TILT_EDGES, tilt)] += 1.0;
        out[H_ROLL + bin(&RP_EDGES, roll)] += 1.0;
        out[H_PITCH + bin(&RP_EDGES, pitch)] += 1.0;
        out[H_ROTATION + bin(&ROTATION_EDGES, rotation_angle(&r, &self.start_rotation))] += 1.0;
        out[F_TILT_MAX] = out[F_TILT_MAX].max(clamp01(tilt / (PI / 2.0)));

        let axis = r.column(2).into_owned();
        let to_target = Vector3::new(-delta.x, -delta.y, 0.0);
        let misalign = if horizontal > 1e-9 {
            (axis.dot(&to_target) / horizontal).clamp(-1.0, 1.0).acos() / PI
        } else {
            0.0
        };
        out[F_APPROACH_MISALIGN] += misalign / m;
    }

    /// Sets the destination features (goal and start relations, goal flag).
    fn add_destination(&self, pose: &ArmPose, to: &Config, to_goal: bool, out: &mut [f64]) {
        let ee = pose.ee_position();
        let r = pose.frames().end_effector().rotation;
        out[F_GOAL_EE_DIST] = clamp01((ee - self.goal_ee).norm() / EE_SCALE);
        out[F_GOAL_ROTATION] = rotation_angle(&r, &self.goal_rotation) / PI;
        out[F_START_EE_DIST] = clamp01((ee - self.start_ee).norm() / EE_SCALE);
        out[F_GOAL_DISTANCE] = clamp01(to.distance(&self.goal) / self.diameter);
        out[F_REACHES_GOAL] = if to_goal { 1.0 } else { 0.0 };
    }
}

/// Adds a destination's contributions (from [`EdgeFeaturizer::destination_contributions`],
/// in index order) to a transition's [`EdgeFeaturizer::edge_terms`]: maxima by their maximum,
/// the rest by addition.
pub fn combine_destination(out: &mut [f64], dest: impl IntoIterator<Item = f64>) {
    for ((o, d), &is_max) in out.iter_mut().zip(dest).zip(&IS_MAX) {
        if is_max {
            *o = o.max(d);
        } else {
            *o += d;
        }
    }
}

/// Per-object distance scratch: on the stack for up to 66 objects.
struct DistanceBuffer {
    stack: [f64; 66],
    heap: Vec<f64>,
    len: usize,
}

impl DistanceBuffer {
    fn new(len: usize) -> Self {
        Self {
            stack: [0.0; 66],
            heap: if len > 66 { vec![0.0; len] } else { Vec::new() },
            len,
        }
    }

    fn get(&mut self) -> &mut [f64] {
        if self.len <= self.stack.len() {
            &mut self.stack[..self.len]
        } else {
            &mut self.heap
        }
    }
}
