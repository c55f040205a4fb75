//! The arm model: kinematics, joint limits and the links as capsules, with self-collision
//! queries and a bound on how far any arm point moves along a joint-space segment.

use nalgebra::Vector3;

use crate::config::{Config, DOF, JointLimits};
use crate::error::{Error, Result};
use crate::geometry::{Capsule, Segment, capsule_capsule_signed, segment_segment_sq};
use crate::kinematics::{DhRow, Frames, NUM_FRAMES, WAM_DH, forward_with};

/// Most capsules an arm model may have (fixed so an [`ArmPose`] lives on the stack).
pub const MAX_CAPSULES: usize = 8;
/// Most self-collision pairs (all pairs of `MAX_CAPSULES`).
pub const MAX_SELF_PAIRS: usize = MAX_CAPSULES * (MAX_CAPSULES - 1) / 2;

/// A capsule end: a point fixed in frame `frame` (0 = world, 7 = end effector), given in that
/// frame's coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Attachment {
    /// Frame index, `0..=7`.
    pub frame: usize,
    /// Point in that frame (metres).
    pub local: Vector3<f64>,
}

impl Attachment {
    /// The origin of frame `frame`.
    #[must_use]
    pub const fn origin(frame: usize) -> Self {
        Self {
            frame,
            local: Vector3::new(0.0, 0.0, 0.0),
        }
    }
}

/// A link capsule of the arm model: the segment between two attachments, and a radius.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CapsuleSpec {
    /// A short name (`upper_arm`).
    pub name: &'static str,
    /// First end.
    pub from: Attachment,
    /// Second end.
    pub to: Attachment,
    /// Radius (metres).
    pub radius: f64,
}

/// Height of the WAM base below the shoulder (frame 0): the base capsule's lower end.
pub const WAM_BASE_DEPTH: f64 = 0.346;
/// Length of the hand capsule beyond the tool flange (frame 7), the `BarrettHand`'s palm and
/// closed fingers (`OpenRAVE`'s WAM model puts the grasp point 0.16 m past the flange).
pub const WAM_HAND_LENGTH: f64 = 0.16;

/// The WAM's capsules (see the crate docs for the rationale of each radius):
///
/// | # | name        | from                      | to                       | radius |
/// |---|-------------|---------------------------|--------------------------|--------|
/// | 0 | `base`      | world `(0, 0, -0.346)`    | world origin (shoulder)  | 0.12   |
/// | 1 | `upper_arm` | frame 2 origin (shoulder) | frame 3 origin (elbow)   | 0.06   |
/// | 2 | `elbow`     | frame 3 origin            | frame 4 origin           | 0.055  |
/// | 3 | `forearm`   | frame 4 origin            | frame 5 origin (wrist)   | 0.045  |
/// | 4 | `wrist`     | frame 5 origin            | frame 7 origin (flange)  | 0.045  |
/// | 5 | `hand`      | frame 7 origin            | frame 7 `(0, 0, 0.16)`   | 0.06   |
pub const WAM_CAPSULES: [CapsuleSpec; 6] = [
    CapsuleSpec {
        name: "base",
        from: Attachment {
            frame: 0,
            local: Vector3::new(0.0, 0.0, -WAM_BASE_DEPTH),
        },
        to: Attachment::origin(0),
        radius: 0.12,
    },
    CapsuleSpec {
        name: "upper_arm",
        from: Attachment::origin(2),
        to: Attachment::origin(3),
        radius: 0.06,
    },
    CapsuleSpec {
        name: "elbow",
        from: Attachment::origin(3),
        to: Attachment::origin(4),
        radius: 0.055,
    },
    CapsuleSpec {
        name: "forearm",
        from: Attachment::origin(4),
        to: Attachment::origin(5),
        radius: 0.045,
    },
    CapsuleSpec {
        name: "wrist",
        from: Attachment::origin(5),
        to: Attachment::origin(7),
        radius: 0.045,
    },
    CapsuleSpec {
        name: "hand",
        from: Attachment::origin(7),
        to: Attachment {
            frame: 7,
            local: Vector3::new(0.0, 0.0, WAM_HAND_LENGTH),
        },
        radius: 0.06,
    },
];

/// Self-collision pairs of the WAM model: every pair of capsules except those joined at a
/// joint or through one short link (base-upper arm, upper arm-elbow, upper arm-forearm,
/// elbow-forearm, forearm-wrist, forearm-hand, wrist-hand), whose capsules overlap at the
/// joint by construction and which the joint limits keep apart on the real arm.
pub const WAM_SELF_PAIRS: [(usize, usize); 8] = [
    (0, 2),
    (0, 3),
    (0, 4),
    (0, 5),
    (1, 4),
    (1, 5),
    (2, 4),
    (2, 5),
];

/// The arm: DH table, joint limits, capsules and self-collision pairs.
#[derive(Debug, Clone, PartialEq)]
pub struct Arm {
    dh: [DhRow; DOF],
    limits: JointLimits,
    capsules: [CapsuleSpec; MAX_CAPSULES],
    num_capsules: usize,
    pairs: [(usize, usize); MAX_SELF_PAIRS],
    num_pairs: usize,
    lipschitz: [f64; DOF],
}

/// The arm at one configuration: all frames and the capsules in world coordinates. Built by
/// [`Arm::pose`] on the stack; the input of every collision and feature query, so one forward
/// kinematics pass serves any number of queries.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ArmPose {
    frames: Frames,
    capsules: [Capsule; MAX_CAPSULES],
    len: usize,
}

impl ArmPose {
    /// All frames.
    #[must_use]
    #[inline]
    pub fn frames(&self) -> &Frames {
        &self.frames
    }

    /// The capsules in world coordinates, in the arm model's order.
    #[must_use]
    #[inline]
    pub fn capsules(&self) -> &[Capsule] {
        &self.capsules[..self.len]
    }

    /// End-effector position (frame 7 origin, the tool flange).
    #[must_use]
    #[inline]
    pub fn ee_position(&self) -> Vector3<f64> {
        self.frames.end_effector().origin
    }
}

impl Default for Arm {
    fn default() -> Self {
        Self::wam()
    }
}

impl Arm {
    /// The Barrett WAM 7-DOF: [`WAM_DH`], [`JointLimits::wam`], [`WAM_CAPSULES`],
    /// [`WAM_SELF_PAIRS`].
    #[must_use]
    pub fn wam() -> Self {
        Self::new(WAM_DH, JointLimits::wam(), &WAM_CAPSULES, &WAM_SELF_PAIRS)
            .unwrap_or_else(|_| unreachable!("the built-in WAM model is valid"))
    }

    /// A custom arm model (e.g. the WAM with a carried object as an extra capsule).
    /// Capsules: 1 to [`MAX_CAPSULES`], frames `0..=7`, finite points, radius `>= 0`.
    /// Pairs: distinct capsule indices.
    pub fn new(
        dh: [DhRow; DOF],
        limits: JointLimits,
        capsules: &[CapsuleSpec],
        self_pairs: &[(usize, usize)],
    ) -> Result<Self> {
        for (i, r) in dh.iter().enumerate() {
            let ok = [r.a, r.d, r.cos_alpha, r.sin_alpha]
                .iter()
                .all(|v| v.is_finite())
                && (r.cos_alpha.hypot(r.sin_alpha) - 1.0).abs() < 1e-9;
            if !ok {
                return Err(Error::param(
                    "dh",
                    format!(
                        "row {}: need finite a, d and a unit (cos, sin) alpha",
                        i + 1
                    ),
                ));
            }
        }
        if capsules.is_empty() || capsules.len() > MAX_CAPSULES {
            return Err(Error::param(
                "capsules",
                format!("need 1 to {MAX_CAPSULES}, got {}", capsules.len()),
            ));
        }
        for c in capsules {
            let ends_ok = [c.from, c.to]
                .iter()
                .all(|e| e.frame < NUM_FRAMES && e.local.iter().all(|v| v.is_finite()));
            if !(ends_ok && c.radius.is_finite() && c.radius >= 0.0) {
                return Err(Error::param(
                    "capsules",
                    format!(
                        "{}: frames must be 0..=7, points finite, radius >= 0",
                        c.name
                    ),
                ));
            }
        }
        let mut pairs = [(0, 0); MAX_SELF_PAIRS];
        if self_pairs.len() > MAX_SELF_PAIRS {
            return Err(Error::param("self_pairs", "too many pairs"));
        }
        for (k, &(i, j)) in self_pairs.iter().enumerate() {
            if i == j || i >= capsules.len() || j >= capsules.len() {
                return Err(Error::param(
                    "self_pairs",
                    format!("pair ({i}, {j}): need two distinct capsule indices"),
                ));
            }
            pairs[k] = (i, j);
        }
        let mut caps = [capsules[0]; MAX_CAPSULES];
        caps[..capsules.len()].copy_from_slice(capsules);
        let lipschitz = lipschitz_bounds(&dh, capsules);
        Ok(Self {
            dh,
            limits,
            capsules: caps,
            num_capsules: capsules.len(),
            pairs,
            num_pairs: self_pairs.len(),
            lipschitz,
        })
    }

    /// The DH table.
    #[must_use]
    pub fn dh(&self) -> &[DhRow; DOF] {
        &self.dh
    }

    /// Joint limits.
    #[must_use]
    pub fn limits(&self) -> &JointLimits {
        &self.limits
    }

    /// Capsule specifications.
    #[must_use]
    pub fn capsules(&self) -> &[CapsuleSpec] {
        &self.capsules[..self.num_capsules]
    }

    /// Self-collision pairs (capsule indices).
    #[must_use]
    pub fn self_pairs(&self) -> &[(usize, usize)] {
        &self.pairs[..self.num_pairs]
    }

    /// Forward kinematics of all frames. O(DOF), no allocation.
    #[must_use]
    #[inline]
    pub fn frames(&self, q: &Config) -> Frames {
        forward_with(&self.dh, q)
    }

    /// Frames plus capsules in world coordinates. O(DOF + capsules), no allocation.
    #[must_use]
    #[inline]
    pub fn pose(&self, q: &Config) -> ArmPose {
        self.pose_from_frames(self.frames(q))
    }

    /// Capsules placed by already computed frames.
    #[must_use]
    pub fn pose_from_frames(&self, frames: Frames) -> ArmPose {
        let mut capsules = [Capsule {
            segment: Segment {
                a: Vector3::zeros(),
                b: Vector3::zeros(),
            },
            radius: 0.0,
        }; MAX_CAPSULES];
        let place = |e: &Attachment| {
            let f = frames.frame(e.frame);
            // Most ends are frame origins: skip the rotation.
            if e.local == Vector3::zeros() {
                f.origin
            } else {
                f.transform_point(&e.local)
            }
        };
        for (out, spec) in capsules.iter_mut().zip(self.capsules()) {
            *out = Capsule {
                segment: Segment {
                    a: place(&spec.from),
                    b: place(&spec.to),
                },
                radius: spec.radius,
            };
        }
        ArmPose {
            frames,
            capsules,
            len: self.num_capsules,
        }
    }

    /// Whether any self-collision pair is closer than `margin` (signed distance `< margin`).
    /// Early exit; O(pairs).
    #[must_use]
    pub fn self_collision(&self, pose: &ArmPose, margin: f64) -> bool {
        let caps = pose.capsules();
        self.self_pairs().iter().any(|&(i, j)| {
            let (p, q) = (&caps[i], &caps[j]);
            let reach = p.radius + q.radius + margin;
            if reach <= 0.0 {
                return false;
            }
            // Bounding spheres first (most pairs are far apart).
            let (cp, rp) = p.bounding_sphere();
            let (cq, rq) = q.bounding_sphere();
            let far = rp + rq + margin;
            if (cp - cq).norm_squared() >= far * far {
                return false;
            }
            segment_segment_sq(&p.segment, &q.segment).0 < reach * reach
        })
    }

    /// Smallest signed self-collision distance and the pair index attaining it (`None`
    /// without pairs, distance `+inf` then). O(pairs).
    #[must_use]
    pub fn self_distance(&self, pose: &ArmPose) -> (f64, Option<usize>) {
        let caps = pose.capsules();
        let mut best = (f64::INFINITY, None);
        for (k, &(i, j)) in self.self_pairs().iter().enumerate() {
            let d = capsule_capsule_signed(&caps[i], &caps[j]);
            if d < best.0 {
                best = (d, Some(k));
            }
        }
        best
    }

    /// Signed distance of every self-collision pair, in [`Arm::self_pairs`] order, written to
    /// `out` (which must hold at least that many). Returns the number written. O(pairs).
    pub fn self_distances(&self, pose: &ArmPose, out: &mut [f64]) -> Result<usize> {
        let n = self.num_pairs;
        if out.len() < n {
            return Err(Error::param(
                "out",
                format!("buffer of {} for {n} self-collision pairs", out.len()),
            ));
        }
        let caps = pose.capsules();
        for (o, &(i, j)) in out.iter_mut().zip(self.self_pairs()) {
            *o = capsule_capsule_signed(&caps[i], &caps[j]);
        }
        Ok(n)
    }

    /// Per joint, an upper bound on the distance from that joint's axis to any capsule
    /// segment point it moves (metres per radian).
    #[must_use]
    pub fn lipschitz(&self) -> &[f64; DOF] {
        &self.lipschitz
    }

    /// Upper bound on how far any point of any capsule axis moves along the straight
    /// joint-space segment from `a` to `b`: `sum_i L_i |b_i - a_i|` with `L_i` from
    /// [`Arm::lipschitz`] (each point's speed is at most `sum_i L_i |dq_i/ds|`). Every capsule
    /// on the segment lies within this distance of the capsule at `a`. O(DOF).
    #[must_use]
    pub fn motion_bound(&self, a: &Config, b: &Config) -> f64 {
        (0..DOF)
            .map(|i| self.lipschitz[i] * (b.get(i) - a.get(i)).abs())
            .sum()
    }
}

/// `L_i = max` over capsule ends moved by joint `i` of (chain length from frame `i` to the
/// end's frame + the end's offset in its frame): consecutive frame origins are
/// `sqrt(a^2 + d^2)` apart whatever the joint angles.
fn lipschitz_bounds(dh: &[DhRow; DOF], capsules: &[CapsuleSpec]) -> [f64; DOF] {
    let link: Vec<f64> = dh.iter().map(|r| r.a.hypot(r.d)).collect();
    let mut l = [0.0f64; DOF];
    for c in capsules {
        for end in [c.from, c.to] {
            // Joint i (0-based) moves frames i+1.. ; its axis passes through frame i's origin.
            for (i, li) in l.iter_mut().enumerate().take(end.frame) {
                let reach: f64 = link[i..end.frame].iter().sum::<f64>() + end.local.norm();
                *li = (*li).max(reach);
            }
        }
    }
    l
}
