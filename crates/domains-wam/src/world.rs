//! Collision checking of the arm against a scene: configurations, joint-space segments
//! (discrete at a resolution, or certified continuous), and exact clearances for features.

use nalgebra::Vector3;

use crate::arm::{Arm, ArmPose, MAX_CAPSULES};
use crate::config::Config;
use crate::error::{Error, Result};
use crate::geometry::Obb;
use crate::scene::Scene;

/// Which scene object an index of [`CollisionWorld::objects`] is.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ObjectId {
    /// The table (index 0).
    Table,
    /// The target object (index 1).
    Target,
    /// Obstacle `i` of the scene (index `2 + i`).
    Obstacle(usize),
}

impl ObjectId {
    /// The object at `index` of [`CollisionWorld::objects`].
    #[must_use]
    pub fn from_index(index: usize) -> Self {
        match index {
            0 => Self::Table,
            1 => Self::Target,
            i => Self::Obstacle(i - 2),
        }
    }

    /// Index in [`CollisionWorld::objects`].
    #[must_use]
    pub fn index(self) -> usize {
        match self {
            Self::Table => 0,
            Self::Target => 1,
            Self::Obstacle(i) => i + 2,
        }
    }
}

/// Exact clearances of one arm pose.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Clearance {
    /// Smallest signed capsule-object distance (`+inf` without objects).
    pub obstacle: f64,
    /// The object attaining it.
    pub object: Option<ObjectId>,
    /// The capsule attaining it (index into [`Arm::capsules`]).
    pub capsule: Option<usize>,
    /// Smallest signed self-collision distance (`+inf` without pairs).
    pub self_distance: f64,
    /// The self pair attaining it (index into [`Arm::self_pairs`]).
    pub self_pair: Option<usize>,
}

/// An arm in a scene, ready for collision queries. Construction copies the scene's boxes
/// into distance-ready form (one allocation); every query afterwards is allocation-free.
///
/// A configuration is in collision when any capsule's signed distance to an object, or any
/// self-collision pair's signed distance, is below `margin`. Joint limits are not part of
/// collision; [`CollisionWorld::is_valid`] checks both.
#[derive(Debug, Clone, PartialEq)]
pub struct CollisionWorld {
    arm: Arm,
    objects: Vec<Obb>,
    margin: f64,
}

impl CollisionWorld {
    /// The scene's table, target and obstacles (in that order, see [`ObjectId`]) with the
    /// given safety `margin` (metres, finite, `>= 0`).
    pub fn new(arm: Arm, scene: &Scene, margin: f64) -> Result<Self> {
        scene.validate(arm.limits())?;
        let mut objects = Vec::with_capacity(2 + scene.obstacles.len());
        objects.push(scene.table.obb()?);
        objects.push(scene.target.obb()?);
        for b in &scene.obstacles {
            objects.push(b.obb()?);
        }
        Self::from_objects(arm, objects, margin)
    }

    /// Any set of boxes (index `i` is reported as `ObjectId::from_index(i)`).
    pub fn from_objects(arm: Arm, objects: Vec<Obb>, margin: f64) -> Result<Self> {
        if !(margin.is_finite() && margin >= 0.0) {
            return Err(Error::param(
                "margin",
                format!("{margin} must be finite and >= 0"),
            ));
        }
        Ok(Self {
            arm,
            objects,
            margin,
        })
    }

    /// The arm.
    #[must_use]
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// The boxes: table, target, obstacles.
    #[must_use]
    pub fn objects(&self) -> &[Obb] {
        &self.objects
    }

    /// The safety margin.
    #[must_use]
    pub fn margin(&self) -> f64 {
        self.margin
    }

    /// Within the joint limits and collision-free. O(capsules x objects + pairs) worst case.
    #[must_use]
    pub fn is_valid(&self, q: &Config) -> bool {
        self.arm.limits().contains(q) && !self.in_collision(q)
    }

    /// Whether `q` collides (objects or self). Forward kinematics plus
    /// [`CollisionWorld::pose_in_collision`]; about a microsecond (see the crate's bench).
    #[must_use]
    pub fn in_collision(&self, q: &Config) -> bool {
        self.pose_in_collision(&self.arm.pose(q))
    }

    /// Whether a pose collides. Broad phase: bounding spheres of capsule and box; narrow
    /// phase: exact segment-box and segment-segment distances, compared squared. Early exit.
    #[must_use]
    pub fn pose_in_collision(&self, pose: &ArmPose) -> bool {
        self.pose_hits_objects(pose) || self.arm.self_collision(pose, self.margin)
    }

    /// Whether a pose collides with an object (self-collision not checked).
    #[must_use]
    pub fn pose_hits_objects(&self, pose: &ArmPose) -> bool {
        let spheres = bounding_spheres(pose);
        let caps = pose.capsules();
        let m = self.margin;
        // Distal capsules (hand, wrist) first: they are the ones that usually touch things.
        for k in (0..caps.len()).rev() {
            let (c, rc) = spheres[k];
            let reach = caps[k].radius + m;
            for o in &self.objects {
                let far = rc + o.bounding_radius() + m;
                if (c - o.center()).norm_squared() >= far * far {
                    continue;
                }
                // Large boxes (the table) pass the sphere test for most capsules: the exact
                // sphere-box distance is a cheaper second filter than the segment.
                if o.point_signed_distance(&c) >= rc + m {
                    continue;
                }
                let sq = o.segment_distance_sq(&caps[k].segment);
                if sq < reach * reach {
                    return true;
                }
                // Only reached with a zero radius and margin: decide by the inside measure,
                // as the signed distance does.
                if sq <= 1e-24 && o.capsule_signed_distance(&caps[k]) < m {
                    return true;
                }
            }
        }
        false
    }

    /// Exact smallest signed distances of a pose to the objects and between self pairs.
    /// Pairs whose bounding spheres are farther apart than the best distance so far are
    /// skipped (their distance cannot be smaller). O(capsules x objects + pairs).
    #[must_use]
    pub fn clearance(&self, pose: &ArmPose) -> Clearance {
        let spheres = bounding_spheres(pose);
        let caps = pose.capsules();
        let mut best = Clearance {
            obstacle: f64::INFINITY,
            object: None,
            capsule: None,
            self_distance: f64::INFINITY,
            self_pair: None,
        };
        for (k, cap) in caps.iter().enumerate() {
            let (c, rc) = spheres[k];
            for (i, o) in self.objects.iter().enumerate() {
                let lower = (c - o.center()).norm() - rc - o.bounding_radius();
                if lower >= best.obstacle {
                    continue;
                }
                let d = o.capsule_signed_distance(cap);
                if d < best.obstacle {
                    best.obstacle = d;
                    best.object = Some(ObjectId::from_index(i));
                    best.capsule = Some(k);
                }
            }
        }
        let (d, pair) = self.arm.self_distance(pose);
        best.self_distance = d;
        best.self_pair = pair;
        best
    }

    /// Signed distance from the arm (smallest over capsules) to every object, in
    /// [`CollisionWorld::objects`] order, written to `out`; returns the count. Exact.
    /// O(capsules x objects).
    pub fn object_distances(&self, pose: &ArmPose, out: &mut [f64]) -> Result<usize> {
        let n = self.objects.len();
        if out.len() < n {
            return Err(Error::param(
                "out",
                format!("buffer of {} for {n} objects", out.len()),
            ));
        }
        let spheres = bounding_spheres(pose);
        for (slot, o) in out.iter_mut().zip(&self.objects) {
            let mut best = f64::INFINITY;
            for (k, cap) in pose.capsules().iter().enumerate() {
                let (c, rc) = spheres[k];
                if (c - o.center()).norm() - rc - o.bounding_radius() >= best {
                    continue;
                }
                best = best.min(o.capsule_signed_distance(cap));
            }
            *slot = best;
        }
        Ok(n)
    }

    /// Signed distance of every (capsule, object) pair, capsule-major
    /// (`out[k * objects + i]`); returns the count. Exact. O(capsules x objects).
    pub fn capsule_object_distances(&self, pose: &ArmPose, out: &mut [f64]) -> Result<usize> {
        let n = self.objects.len() * pose.capsules().len();
        if out.len() < n {
            return Err(Error::param(
                "out",
                format!("buffer of {} for {n} capsule-object pairs", out.len()),
            ));
        }
        let mut idx = 0;
        for cap in pose.capsules() {
            for o in &self.objects {
                out[idx] = o.capsule_signed_distance(cap);
                idx += 1;
            }
        }
        Ok(n)
    }

    /// Whether the straight joint-space segment from `a` to `b` is collision-free at
    /// `resolution`: with `n = ceil(motion_bound(a, b) / resolution)`, the interior points
    /// `a + k/n (b - a)`, `k = 1..n-1`, are checked, so consecutive checked poses differ by at
    /// most `resolution` metres at any capsule axis point ([`Arm::motion_bound`]). The
    /// endpoints are not checked (the caller has: roadmap nodes, trajectory samples). Points
    /// are visited in bit-reversed order (midpoint first), which finds a blocked segment
    /// early. `resolution` must be positive and finite (else the segment is reported blocked).
    /// O(n) collision checks, no allocation.
    #[must_use]
    pub fn motion_free(&self, a: &Config, b: &Config, resolution: f64) -> bool {
        if !(resolution.is_finite() && resolution > 0.0) {
            return false;
        }
        interior_fractions(self.arm.motion_bound(a, b), resolution)
            .all(|u| !self.in_collision(&a.lerp(b, u)))
    }

    /// Certified continuous check of the straight joint-space segment from `a` to `b`: at
    /// each visited point the exact clearance `c` (obstacle distance minus margin, and half
    /// the self distance minus margin, as both capsules of a pair move) is computed, and the
    /// next `c / motion_bound(a, b)` of the segment is skipped, since no capsule can travel
    /// farther than `c` there. Returns `false` as soon as a clearance is below
    /// `min_clearance` (metres, `> 0`; a touching or grazing segment counts as blocked, which
    /// also bounds the work by `motion_bound / min_clearance` steps). Unlike
    /// [`CollisionWorld::motion_free`] nothing between the visited points is assumed: `true`
    /// covers the whole closed segment, both endpoints included (the start is checked, the
    /// end lies inside the last step's certified stretch).
    #[must_use]
    pub fn motion_free_certified(&self, a: &Config, b: &Config, min_clearance: f64) -> bool {
        if !(min_clearance.is_finite() && min_clearance > 0.0) {
            return false;
        }
        let total = self.arm.motion_bound(a, b);
        let mut s = 0.0;
        loop {
            let pose = self.arm.pose(&a.lerp(b, s));
            let c = self.clearance(&pose);
            let free = (c.obstacle - self.margin).min(0.5 * (c.self_distance - self.margin));
            if free < min_clearance {
                return false;
            }
            if total <= 0.0 {
                return true;
            }
            s += free / total;
            if s >= 1.0 {
                return true;
            }
        }
    }
}

/// Capsule bounding spheres (centre, radius) of a pose, on the stack.
#[inline]
fn bounding_spheres(pose: &ArmPose) -> [(Vector3<f64>, f64); MAX_CAPSULES] {
    let mut out = [(Vector3::zeros(), 0.0); MAX_CAPSULES];
    for (o, c) in out.iter_mut().zip(pose.capsules()) {
        *o = c.bounding_sphere();
    }
    out
}

/// The interior fractions `k / n`, `k = 1..n-1`, of a segment along which a capsule point
/// moves at most `bound` metres, `n = ceil(bound / resolution)` (so consecutive poses differ
/// by at most `resolution`), in bit-reversed order of `k` (midpoint first: a blocked segment
/// is found early). Empty for `n <= 1`. O(n), no allocation.
pub(crate) fn interior_fractions(bound: f64, resolution: f64) -> impl Iterator<Item = f64> {
    let n = (bound / resolution).ceil();
    let n = if n > 1.0 { n as u64 } else { 1 };
    let m = n.next_power_of_two();
    let bits = m.trailing_zeros();
    (1..m).filter_map(move |i| {
        let k = i.reverse_bits() >> (64 - bits);
        (k != 0 && k < n).then(|| k as f64 / n as f64)
    })
}
