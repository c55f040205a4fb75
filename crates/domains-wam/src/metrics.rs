//! The task metrics of thesis ch. 7: collision-free, completes-task, and overall success.
//!
//! - **Collision-free**: every sample and the joint-space interpolation between consecutive
//!   samples, at a resolution in metres of arm motion ([`TaskParams::collision_resolution`],
//!   see [`CollisionWorld::motion_free`]), has signed distance `>= collision_margin` to every
//!   object and between self pairs.
//! - **Approach-Right / Approach-Left**: the share of the samples in the final
//!   `final_fraction` (25%) of the trajectory's duration with the end effector on the required
//!   side of the target (`sign * (p - target) . n > side_margin`, `n` from
//!   [`Scene::side_normal`]). Completes the task when the share matches or exceeds the
//!   demonstration's share, or — for random scenes without a demonstration — a fixed
//!   threshold chosen a priori ([`TaskParams::min_side_share`]).
//! - **Can-Moving**: the largest roll or pitch deviation of the end effector from its start
//!   orientation over the trajectory ([`crate::kinematics::tilt_deviation`]). Completes the
//!   task when it is no more than the demonstration's ("less than that of the demonstration";
//!   equality counts, so reproducing the demonstration succeeds), or for random scenes no
//!   more than [`TaskParams::max_tilt`].
//! - **Success**: collision-free and completes the task.

use nalgebra::Vector3;

use crate::arm::Arm;
use crate::error::{Error, Result};
use crate::kinematics::tilt_deviation;
use crate::scene::{Scene, Task};
use crate::trajectory::Trajectory;
use crate::world::CollisionWorld;

/// Metric parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TaskParams {
    /// Final share of the duration the approach metric looks at (thesis: 0.25).
    pub final_fraction: f64,
    /// How far (metres) past the target centre's side plane the end effector must be to count
    /// as on the side (default 0: the plane itself).
    pub side_margin: f64,
    /// Random scenes: the least approach share that completes the task. Default 0.8, chosen
    /// a priori (four fifths of the final quarter on the required side).
    pub min_side_share: f64,
    /// Random scenes: the largest roll/pitch deviation (radians) that completes Can-Moving.
    /// Default 0.2 rad (11.5 degrees), a small tilt chosen a priori.
    pub max_tilt: f64,
    /// Collision-check resolution: the most any capsule axis point moves between checked
    /// poses (metres). Default 0.01.
    pub collision_resolution: f64,
    /// Safety margin of the collision check (metres). Default 0.
    pub collision_margin: f64,
}

impl Default for TaskParams {
    fn default() -> Self {
        Self {
            final_fraction: 0.25,
            side_margin: 0.0,
            min_side_share: 0.8,
            max_tilt: 0.2,
            collision_resolution: 0.01,
            collision_margin: 0.0,
        }
    }
}

/// [`TaskParams`] that passed [`TaskParams::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ValidTaskParams(TaskParams);

impl ValidTaskParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &TaskParams {
        &self.0
    }
}

impl TaskParams {
    /// Ranges: `final_fraction` and `min_side_share` in `(0, 1]` and `[0, 1]`; `side_margin`,
    /// `collision_margin` finite and `>= 0`; `max_tilt` in `[0, pi]`; `collision_resolution`
    /// positive and finite.
    pub fn validate(self) -> Result<ValidTaskParams> {
        let check = |name: &'static str, v: f64, ok: bool| {
            if v.is_finite() && ok {
                Ok(())
            } else {
                Err(Error::param(name, format!("{v} out of range")))
            }
        };
        check(
            "final_fraction",
            self.final_fraction,
            self.final_fraction > 0.0 && self.final_fraction <= 1.0,
        )?;
        check("side_margin", self.side_margin, self.side_margin >= 0.0)?;
        check(
            "min_side_share",
            self.min_side_share,
            (0.0..=1.0).contains(&self.min_side_share),
        )?;
        check(
            "max_tilt",
            self.max_tilt,
            (0.0..=std::f64::consts::PI).contains(&self.max_tilt),
        )?;
        check(
            "collision_resolution",
            self.collision_resolution,
            self.collision_resolution > 0.0,
        )?;
        check(
            "collision_margin",
            self.collision_margin,
            self.collision_margin >= 0.0,
        )?;
        Ok(ValidTaskParams(self))
    }
}

/// The task measure of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum TaskScore {
    /// Approach tasks: share of final-window samples on the required side, in `[0, 1]`.
    SideShare(f64),
    /// Can-Moving: the largest absolute roll and pitch deviation from the start orientation.
    Tilt {
        /// Largest roll deviation (radians).
        roll: f64,
        /// Largest pitch deviation (radians).
        pitch: f64,
    },
}

impl TaskScore {
    /// The compared number: the share, or `max(roll, pitch)`.
    #[must_use]
    pub fn value(&self) -> f64 {
        match *self {
            Self::SideShare(s) => s,
            Self::Tilt { roll, pitch } => roll.max(pitch),
        }
    }
}

/// What a trajectory's task score is compared with.
#[derive(Debug, Clone, Copy)]
pub enum Reference<'a> {
    /// A test scene: the demonstration of the scene.
    Demonstration(&'a Trajectory),
    /// A random scene: the fixed thresholds of [`TaskParams`].
    Fixed,
}

/// The collision part of an evaluation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CollisionReport {
    /// No collision at any checked pose.
    pub collision_free: bool,
    /// Time of the first colliding pose (interpolated between samples), if any.
    pub first_collision: Option<f64>,
    /// Number of poses checked (fewer when stopped at the first collision).
    pub checks: usize,
    /// Smallest signed clearance (objects and self pairs) over the samples themselves.
    pub min_sample_clearance: f64,
    /// First sample outside the joint limits, as `(sample, 0-based joint)`. Reported, not
    /// part of success (the thesis's metrics do not test limits).
    pub limit_violation: Option<(usize, usize)>,
}

/// The full evaluation of one trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Evaluation {
    /// Collision check.
    pub collision: CollisionReport,
    /// The trajectory's task score.
    pub score: TaskScore,
    /// The value it was compared with (the demonstration's score value or the fixed
    /// threshold).
    pub threshold: f64,
    /// Whether the task metric is met.
    pub completes_task: bool,
    /// Collision-free and completes the task.
    pub success: bool,
}

/// Evaluates trajectories in one scene.
#[derive(Debug, Clone)]
pub struct TaskEvaluator {
    world: CollisionWorld,
    task: Task,
    target: Vector3<f64>,
    normal: Vector3<f64>,
    params: TaskParams,
}

impl TaskEvaluator {
    /// The scene's collision world (with `collision_margin`) and task geometry.
    pub fn new(arm: Arm, scene: &Scene, params: &ValidTaskParams) -> Result<Self> {
        let params = *params.get();
        let world = CollisionWorld::new(arm, scene, params.collision_margin)?;
        Ok(Self {
            world,
            task: scene.task,
            target: Vector3::from(scene.target.center),
            normal: scene.side_normal(),
            params,
        })
    }

    /// The collision world.
    #[must_use]
    pub fn world(&self) -> &CollisionWorld {
        &self.world
    }

    /// The task.
    #[must_use]
    pub fn task(&self) -> Task {
        self.task
    }

    /// Signed side coordinate of a point: `sign * (p - target) . n`, positive on the required
    /// side (`None` for Can-Moving).
    #[must_use]
    pub fn side_coordinate(&self, p: &Vector3<f64>) -> Option<f64> {
        self.task
            .side_sign()
            .map(|sign| sign * (p - self.target).dot(&self.normal))
    }

    /// Checks every sample and the interpolation between consecutive samples, in time order,
    /// stopping at the first collision. O(total motion / resolution) collision checks.
    #[must_use]
    pub fn collision(&self, traj: &Trajectory) -> CollisionReport {
        let world = &self.world;
        let arm = world.arm();
        let res = self.params.collision_resolution;
        let (times, qs) = (traj.times(), traj.configs());
        let mut report = CollisionReport {
            collision_free: true,
            first_collision: None,
            checks: 0,
            min_sample_clearance: f64::INFINITY,
            limit_violation: traj.limit_violation(arm.limits()).map(|(k, j, _)| (k, j)),
        };
        for k in 0..qs.len() {
            let pose = arm.pose(&qs[k]);
            let c = world.clearance(&pose);
            report.min_sample_clearance = report
                .min_sample_clearance
                .min(c.obstacle.min(c.self_distance));
            report.checks += 1;
            if world.pose_in_collision(&pose) {
                report.collision_free = false;
                report.first_collision = Some(times[k]);
                return report;
            }
            if k + 1 == qs.len() {
                break;
            }
            let n = (arm.motion_bound(&qs[k], &qs[k + 1]) / res).ceil().max(1.0) as u64;
            for i in 1..n {
                let s = i as f64 / n as f64;
                report.checks += 1;
                if world.in_collision(&qs[k].lerp(&qs[k + 1], s)) {
                    report.collision_free = false;
                    report.first_collision = Some(times[k] + s * (times[k + 1] - times[k]));
                    return report;
                }
            }
        }
        report
    }

    /// The task score of a trajectory. O(samples).
    #[must_use]
    pub fn score(&self, traj: &Trajectory) -> TaskScore {
        let arm = self.world.arm();
        let (times, qs) = (traj.times(), traj.configs());
        if self.task.side_sign().is_some() {
            let (t0, t1) = (times[0], times[times.len() - 1]);
            let from = t1 - self.params.final_fraction * (t1 - t0);
            let (mut inside, mut total) = (0usize, 0usize);
            for (t, q) in times.iter().zip(qs) {
                if *t >= from {
                    total += 1;
                    let p = arm.frames(q).end_effector().origin;
                    if self
                        .side_coordinate(&p)
                        .is_some_and(|s| s > self.params.side_margin)
                    {
                        inside += 1;
                    }
                }
            }
            // The last sample is always in the window, so total >= 1.
            TaskScore::SideShare(inside as f64 / total as f64)
        } else {
            let start = arm.frames(&qs[0]).end_effector().rotation;
            let (mut roll, mut pitch) = (0.0f64, 0.0f64);
            for q in qs {
                let [r, p] = tilt_deviation(&start, &arm.frames(q).end_effector().rotation);
                roll = roll.max(r);
                pitch = pitch.max(p);
            }
            TaskScore::Tilt { roll, pitch }
        }
    }

    /// The value a score is compared with: the demonstration's score value or the fixed
    /// threshold.
    #[must_use]
    pub fn threshold(&self, reference: Reference<'_>) -> f64 {
        match reference {
            Reference::Demonstration(demo) => self.score(demo).value(),
            Reference::Fixed => {
                if self.task.side_sign().is_some() {
                    self.params.min_side_share
                } else {
                    self.params.max_tilt
                }
            }
        }
    }

    /// Whether a score completes the task against `threshold`: a side share `>=` it, a tilt
    /// `<=` it.
    #[must_use]
    pub fn completes(&self, score: &TaskScore, threshold: f64) -> bool {
        match score {
            TaskScore::SideShare(s) => *s >= threshold,
            TaskScore::Tilt { .. } => score.value() <= threshold,
        }
    }

    /// Collision check, task score, comparison and overall success.
    #[must_use]
    pub fn evaluate(&self, traj: &Trajectory, reference: Reference<'_>) -> Evaluation {
        let collision = self.collision(traj);
        let score = self.score(traj);
        let threshold = self.threshold(reference);
        let completes_task = self.completes(&score, threshold);
        Evaluation {
            collision,
            score,
            threshold,
            completes_task,
            success: collision.collision_free && completes_task,
        }
    }
}
