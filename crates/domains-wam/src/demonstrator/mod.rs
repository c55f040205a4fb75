//! Simulated demonstrators: the thesis's data set (ch. 7: "16 demonstrations each from four
//! different users with different start, goal and obstacle configurations", recorded as joint
//! angles by kinesthetic teaching) reproduced by four simulated users per task.
//!
//! Each demonstration is planned in its own random scene ([`generate_scene`]) by a pipeline
//! with a hidden cost of its own (not a graph-IOC feature model):
//! 1. Approach tasks: a via point — inverse kinematics for the hand lined up on the required
//!    side, the user's `via_standoff` beyond the goal (along the side normal, i.e. backwards
//!    along the approach axis) and `via_height` above it, pointing as at the goal (position
//!    only when the goal's wrist sits at a limit) — joined to the goal by a straight,
//!    collision-free segment.
//! 2. RRT-Connect in joint space from the start to the via point (Approach) or the goal
//!    (Can-Moving: every node projected onto a level hand, every edge and shortcut kept
//!    within `edge_tilt`), edges checked by [`CollisionWorld::motion_free`] at the metrics'
//!    collision resolution (1 cm of arm motion); random shortcutting.
//! 3. Timing at the fixed rate `dt` = 0.1 s: the transit by a minimum-jerk profile over
//!    `1.875 L / speed` seconds (`L` its joint-space length, so the peak speed is the user's
//!    `speed`), then the approach from the via point taking the user's `approach_phase` share
//!    of the duration; 50-150 samples (5-15 s).
//! 4. Covariant gradient descent (CHOMP-style, the `optimize` module) on the samples under
//!    the task cost (the `cost` module: obstacle and self-collision hinges with the user's
//!    clearance; Approach: the required side over the final `side_window` = 35% of the
//!    duration and the via point; Can-Moving: the can's tilt with the user's tolerance; the
//!    squared-acceleration integral; joint limits) plus the user's style terms (elbow height,
//!    rest posture, arc height).
//! 5. The user's tremor, faded out at both ends.
//! 6. Acceptance: within the joint limits; collision-free by the crate's own trajectory check
//!    ([`TaskEvaluator::collision`]); completes its task against the fixed a-priori
//!    thresholds ([`Reference::Fixed`]: side share of the final 25% `>= 0.8`, tilt
//!    `<= 0.2` rad); joint speeds `<= 1.5` rad/s and accelerations `<= 6` rad/s^2. A rejected
//!    attempt re-plans with the next planner seed (up to `plans_per_scene` per scene; a scene
//!    without a free via point is left at once), then draws the next scene (up to
//!    `max_scenes`), all seeds derived deterministically; the attempts are reported.
//!
//! The users' parameters are in [`default_users`]; the data set files in [`write_dataset`].
//!
//! ```
//! use domains_wam::demonstrator::{DemoParams, Demonstrator, default_users, demo_seed, ee_path};
//! use domains_wam::{Arm, Reference, SceneParams, Task, TaskEvaluator, TaskParams};
//!
//! let arm = Arm::wam();
//! let demonstrator = Demonstrator::new(
//!     arm.clone(),
//!     SceneParams::default().validate()?,
//!     DemoParams::default().validate()?,
//! );
//! let user = &default_users()[1];
//! let g = demonstrator.demonstrate(Task::ApproachLeft, user, demo_seed(7, Task::ApproachLeft, 1, 0), "demo")?;
//! let (scene, traj) = (&g.demonstration.scene, &g.demonstration.trajectory);
//! assert!((50..=150).contains(&traj.len()) && g.attempts >= 1);
//! // The crate's own metrics accept it.
//! let eval = TaskEvaluator::new(arm.clone(), scene, &TaskParams::default().validate()?)?;
//! let e = eval.evaluate(traj, Reference::Fixed);
//! assert!(e.collision.collision_free && e.completes_task);
//! // End-effector points for plotting.
//! assert_eq!(ee_path(&arm, traj).len(), traj.len());
//! # Ok::<(), domains_wam::Error>(())
//! ```

mod cost;
mod dataset;
mod optimize;
mod plan;
mod timing;
mod users;

use nalgebra::Vector3;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;

use crate::arm::Arm;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::generate::{SceneParams, ValidSceneParams, generate_scene};
use crate::ik::{IkGoal, IkOrientation, ValidIkParams, solve};
use crate::metrics::{Reference, TaskEvaluator, TaskParams, TaskScore, ValidTaskParams};
use crate::scene::{Scene, Task};
use crate::trajectory::{Demonstration, Trajectory};
use crate::world::CollisionWorld;

pub use dataset::{
    DATASET_FORMAT, Dataset, DemoRecord, MANIFEST_FILE, load_dataset, write_dataset,
};
pub use timing::max_derivatives;
pub use users::{UserStyle, default_users};

use cost::{BoxTerm, CostModel, Shared, Style, TaskTerm, Via};
use plan::{Planner, TiltConstraint};

/// Parameters of the demonstrators' planner and task cost (shared by all users).
#[derive(Debug, Clone, PartialEq)]
pub struct DemoParams {
    /// Sampling interval of the recorded trajectories (seconds). Default 0.1 (10 Hz): the
    /// random scenes' start and goal are 2-8 rad apart in joint space (their IK solutions
    /// differ in the redundant and wrist joints), so demonstrations last 5-15 s.
    pub dt: f64,
    /// Fewest samples per trajectory. Default 50.
    pub min_steps: usize,
    /// Most samples per trajectory. Default 150.
    pub max_steps: usize,
    /// Safety margin of the planner's collision world (metres). Default 0.005.
    pub plan_margin: f64,
    /// RRT-Connect extension step (radians). Default 0.25.
    pub rrt_step: f64,
    /// RRT-Connect samples before a planning attempt fails. Default 3000.
    pub rrt_samples: usize,
    /// Most samples are drawn from the box around start and goal widened by this much per
    /// joint (radians; the rest from the whole limit box). Default 1.0.
    pub sample_pad: f64,
    /// Shortcutting rounds. Default 60.
    pub shortcut_rounds: usize,
    /// Accepted gradient steps of the trajectory optimiser. Default 40.
    pub iterations: usize,
    /// Weight of the squared-acceleration integral. Default 0.02.
    pub smooth_weight: f64,
    /// Damping `mu` of the optimiser's metric `(w / dt^3) A + mu I`: bounds how far a smooth,
    /// trajectory-wide pull (posture, elbow) moves the trajectory per step. Default 1.
    pub metric_damping: f64,
    /// Weight of the obstacle and self-collision hinges. Default 60.
    pub obstacle_weight: f64,
    /// Hinge width (clearance wanted) for the table and the target, which the goal is close
    /// to by design (metres). Default 0.02.
    pub support_clearance: f64,
    /// Hinge width for self pairs (metres). Default 0.03.
    pub self_clearance: f64,
    /// Joint-limit cost starts this far inside the limits (radians). Default 0.05.
    pub limit_margin: f64,
    /// Weight of the joint-limit cost. Default 100.
    pub limit_weight: f64,
    /// Approach: the final share of the duration in which the hand should stay on the
    /// required side (more than the metric's 25%, `(0, 1]`). Default 0.35.
    pub side_window: f64,
    /// Approach: how far on the required side the hand should stay in the side window
    /// (metres). Default 0.04.
    pub side_margin: f64,
    /// Approach: weight of the side hinge. Default 500.
    pub side_weight: f64,
    /// Approach: weight of the via-point pull. Default 200.
    pub via_weight: f64,
    /// Can-Moving: weight of `1 - cos(tilt)`. Default 50.
    pub tilt_weight: f64,
    /// Can-Moving: weight of the squared excess of `cos(tolerance) - cos(tilt)` beyond the
    /// user's tolerance. Default 1e5.
    pub tilt_hinge: f64,
    /// Weight of the arc-height preference. Default 20.
    pub lift_weight: f64,
    /// Can-Moving planner: projected nodes tilt at most this much (radians). Default 0.02.
    pub node_tilt: f64,
    /// Can-Moving planner: edges and shortcuts tilt at most this much (radians). Default
    /// 0.08.
    pub edge_tilt: f64,
    /// Acceptance: largest joint speed (rad/s). Default 1.5.
    pub max_velocity: f64,
    /// Acceptance: largest joint acceleration (rad/s^2). Default 6.
    pub max_acceleration: f64,
    /// Planning attempts per scene. Default 3.
    pub plans_per_scene: usize,
    /// Scenes drawn before a demonstration fails. Default 4.
    pub max_scenes: usize,
    /// The metrics' parameters: collision resolution, the fixed a-priori thresholds
    /// (side share `>= 0.8`, tilt `<= 0.2` rad). Default [`TaskParams::default`].
    pub task: TaskParams,
}

impl Default for DemoParams {
    fn default() -> Self {
        Self {
            dt: 0.1,
            min_steps: 50,
            max_steps: 150,
            plan_margin: 0.005,
            rrt_step: 0.25,
            rrt_samples: 3000,
            sample_pad: 1.0,
            shortcut_rounds: 60,
            iterations: 40,
            smooth_weight: 1.0,
            metric_damping: 1.0,
            obstacle_weight: 60.0,
            support_clearance: 0.02,
            self_clearance: 0.03,
            limit_margin: 0.05,
            limit_weight: 100.0,
            side_window: 0.35,
            side_margin: 0.04,
            side_weight: 500.0,
            via_weight: 200.0,
            tilt_weight: 5.0,
            tilt_hinge: 1e5,
            lift_weight: 20.0,
            node_tilt: 0.02,
            edge_tilt: 0.08,
            max_velocity: 1.5,
            max_acceleration: 6.0,
            plans_per_scene: 3,
            max_scenes: 4,
            task: TaskParams::default(),
        }
    }
}

/// [`DemoParams`] that passed [`DemoParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidDemoParams {
    params: DemoParams,
    task: ValidTaskParams,
}

impl ValidDemoParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &DemoParams {
        &self.params
    }

    /// The validated metric parameters.
    #[must_use]
    pub fn task(&self) -> &ValidTaskParams {
        &self.task
    }
}

impl Default for ValidDemoParams {
    fn default() -> Self {
        DemoParams::default()
            .validate()
            .unwrap_or_else(|_| unreachable!("the defaults are valid"))
    }
}

impl DemoParams {
    /// Positive finite `dt`, step sizes, weights, clearances and bounds (margins and weights
    /// may be 0); `3 <= min_steps <= max_steps`; at least one sample, iteration, plan and
    /// scene; tilts below pi/2; valid [`TaskParams`].
    pub fn validate(self) -> Result<ValidDemoParams> {
        let positive = [
            ("dt", self.dt),
            ("rrt_step", self.rrt_step),
            ("smooth_weight", self.smooth_weight),
            ("metric_damping", self.metric_damping),
            ("support_clearance", self.support_clearance),
            ("self_clearance", self.self_clearance),
            ("node_tilt", self.node_tilt),
            ("edge_tilt", self.edge_tilt),
            ("max_velocity", self.max_velocity),
            ("max_acceleration", self.max_acceleration),
        ];
        for (name, v) in positive {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(
                    name,
                    format!("{v} must be positive and finite"),
                ));
            }
        }
        let non_negative = [
            ("plan_margin", self.plan_margin),
            ("sample_pad", self.sample_pad),
            ("obstacle_weight", self.obstacle_weight),
            ("limit_margin", self.limit_margin),
            ("limit_weight", self.limit_weight),
            ("side_margin", self.side_margin),
            ("side_weight", self.side_weight),
            ("via_weight", self.via_weight),
            ("tilt_weight", self.tilt_weight),
            ("tilt_hinge", self.tilt_hinge),
            ("lift_weight", self.lift_weight),
        ];
        for (name, v) in non_negative {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(name, format!("{v} must be finite and >= 0")));
            }
        }
        if self.node_tilt >= std::f64::consts::FRAC_PI_2
            || self.edge_tilt >= std::f64::consts::FRAC_PI_2
        {
            return Err(Error::param("edge_tilt", "tilts must be below pi/2"));
        }
        if !(self.side_window > 0.0 && self.side_window <= 1.0) {
            return Err(Error::param(
                "side_window",
                format!("{} outside (0, 1]", self.side_window),
            ));
        }
        if self.min_steps < 3 || self.min_steps > self.max_steps {
            return Err(Error::param(
                "min_steps",
                format!(
                    "need 3 <= min_steps <= max_steps, got {} and {}",
                    self.min_steps, self.max_steps
                ),
            ));
        }
        for (name, v) in [
            ("rrt_samples", self.rrt_samples),
            ("iterations", self.iterations),
            ("plans_per_scene", self.plans_per_scene),
            ("max_scenes", self.max_scenes),
        ] {
            if v == 0 {
                return Err(Error::param(name, "must be >= 1"));
            }
        }
        let task = self.task.validate()?;
        Ok(ValidDemoParams { params: self, task })
    }
}

/// One generated demonstration and what it took.
#[derive(Debug, Clone, PartialEq)]
pub struct Generated {
    /// The scene and trajectory.
    pub demonstration: Demonstration,
    /// Planning attempts, including scenes that could not be generated (1 = first try).
    pub attempts: usize,
    /// Scenes drawn.
    pub scenes: usize,
    /// Why each rejected attempt was rejected, in order.
    pub rejections: Vec<String>,
}

/// Why one planning attempt was rejected.
#[derive(Debug, Clone)]
enum Failure {
    NoVia,
    NoPath,
    NonFinite,
    Limits(usize, usize),
    Collision(f64),
    Task(f64),
    Rough(f64, f64),
}

impl std::fmt::Display for Failure {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::NoVia => write!(f, "no free via point on the required side"),
            Self::NoPath => write!(f, "RRT-Connect found no path"),
            Self::NonFinite => write!(f, "the optimiser produced a non-finite configuration"),
            Self::Limits(k, j) => write!(f, "sample {k} violates the limit of joint {}", j + 1),
            Self::Collision(t) => write!(f, "collision at t = {t:.3} s"),
            Self::Task(s) => write!(f, "task score {s:.4} misses the fixed threshold"),
            Self::Rough(v, a) => write!(f, "too fast: {v:.3} rad/s, {a:.3} rad/s^2"),
        }
    }
}

/// `SplitMix64`'s finaliser chained over the parts: deterministic, well-mixed seeds per
/// demonstration, scene and planning attempt.
fn mix(parts: &[u64]) -> u64 {
    let mut h: u64 = 0x6a09_e667_f3bc_c909;
    for &p in parts {
        let mut z = (h ^ p).wrapping_add(0x9e37_79b9_7f4a_7c15);
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        h = z ^ (z >> 31);
    }
    h
}

/// A simulated demonstrator for one arm: scenes from the crate's generator, the planner and
/// the task cost.
#[derive(Debug, Clone)]
pub struct Demonstrator {
    arm: Arm,
    scene: ValidSceneParams,
    params: ValidDemoParams,
}

impl Demonstrator {
    /// A demonstrator with the given scene and planner parameters.
    #[must_use]
    pub fn new(arm: Arm, scene: ValidSceneParams, params: ValidDemoParams) -> Self {
        Self { arm, scene, params }
    }

    /// The arm.
    #[must_use]
    pub fn arm(&self) -> &Arm {
        &self.arm
    }

    /// One demonstration of `task` by `user` (validated here), named `name` (a file stem),
    /// from `seed`: identical inputs give an identical result. Fails with
    /// [`Error::Demonstration`] when no attempt within the budget (`plans_per_scene` x
    /// `max_scenes`) passes the acceptance checks; the message names the demonstration and
    /// lists every rejection. O(RRT samples + shortcut rounds + optimiser steps x samples);
    /// measured 6-13 ms per demonstration in release builds.
    pub fn demonstrate(
        &self,
        task: Task,
        user: &UserStyle,
        seed: u64,
        name: &str,
    ) -> Result<Generated> {
        user.validate()?;
        let p = self.params.get();
        let mut attempts = 0;
        let mut rejections = Vec::new();
        for scene_try in 0..p.max_scenes {
            let scene_seed = mix(&[seed, scene_try as u64, 0]);
            let mut scene = match generate_scene(&self.arm, task, &self.scene, scene_seed) {
                Ok(s) => s,
                Err(Error::Sampling { what }) => {
                    attempts += 1;
                    rejections.push(format!("scene: {what}"));
                    continue;
                }
                Err(e) => return Err(e),
            };
            scene.name = name.to_string();
            let eval = TaskEvaluator::new(self.arm.clone(), &scene, self.params.task())?;
            for plan_try in 0..p.plans_per_scene {
                attempts += 1;
                let mut rng =
                    ChaCha8Rng::seed_from_u64(mix(&[seed, scene_try as u64, 1 + plan_try as u64]));
                match self.plan_once(&scene, user, &eval, &mut rng)? {
                    Ok(trajectory) => {
                        return Ok(Generated {
                            demonstration: Demonstration {
                                name: name.to_string(),
                                scene,
                                trajectory,
                            },
                            attempts,
                            scenes: scene_try + 1,
                            rejections,
                        });
                    }
                    Err(f) => {
                        rejections.push(f.to_string());
                        // The via point depends on the scene only: the next scene.
                        if matches!(f, Failure::NoVia) {
                            break;
                        }
                    }
                }
            }
        }
        Err(Error::Demonstration {
            name: name.to_string(),
            what: format!(
                "all {attempts} attempts rejected ({})",
                rejections.join("; ")
            ),
        })
    }

    /// The via point of an approach: the hand `via_standoff` beyond the goal along the
    /// required side and `via_height` above it, pointing as at the goal; IK from the goal
    /// configuration, so the via-to-goal segment is short. Shrinks the offsets when the point
    /// is blocked or unreachable.
    fn via(
        &self,
        planner: &Planner<'_>,
        scene: &Scene,
        user: &UserStyle,
        sign: f64,
    ) -> Option<Config> {
        let ee = *self.arm.frames(&scene.goal).end_effector();
        let n = scene.side_normal();
        let ik = ValidIkParams::default();
        for scale in [1.0, 0.7, 0.45] {
            let position = ee.origin
                + n * (sign * user.via_standoff * scale)
                + Vector3::z() * (user.via_height * scale);
            let aligned = IkGoal {
                position,
                orientation: IkOrientation::Axis {
                    local: Vector3::z(),
                    world: ee.z_axis(),
                },
            };
            // Goals with the wrist at a limit cannot keep the hand's axis; position only then
            // (from the goal, so the hand turns little).
            let free = IkGoal {
                position,
                orientation: IkOrientation::Free,
            };
            let found = solve(&self.arm, &scene.goal, &aligned, &ik)
                .or_else(|| solve(&self.arm, &scene.goal, &free, &ik));
            if let Some(q) = found {
                if planner.world.is_valid(&q) && planner.edge_ok(&q, &scene.goal) {
                    return Some(q);
                }
            }
        }
        None
    }

    /// One planning attempt: `Ok(Err(failure))` when the result is rejected.
    fn plan_once(
        &self,
        scene: &Scene,
        user: &UserStyle,
        eval: &TaskEvaluator,
        rng: &mut ChaCha8Rng,
    ) -> Result<std::result::Result<Trajectory, Failure>> {
        let p = self.params.get();
        let arm = &self.arm;
        let world = CollisionWorld::new(arm.clone(), scene, p.plan_margin)?;
        let r0 = arm.frames(&scene.start).end_effector().rotation;
        let can_axis = r0.transpose() * Vector3::z();
        let planner = Planner {
            world: &world,
            resolution: p.task.collision_resolution,
            step: p.rrt_step,
            max_samples: p.rrt_samples,
            pad: p.sample_pad,
            tilt: (scene.task == Task::CanMoving).then_some(TiltConstraint {
                axis: can_axis,
                node_sin: p.node_tilt.sin(),
                edge_tilt: p.edge_tilt,
            }),
        };
        let sign = scene.task.side_sign();
        let via = match sign {
            Some(s) => match self.via(&planner, scene, user, s) {
                Some(v) => Some(v),
                None => return Ok(Err(Failure::NoVia)),
            },
            None => None,
        };
        let Some(transit) = planner.rrt_connect(&scene.start, &via.unwrap_or(scene.goal), rng)
        else {
            return Ok(Err(Failure::NoPath));
        };
        let transit = planner.shortcut(transit, p.shortcut_rounds, rng);

        // Duration: the transit's peak joint-space speed is the user's speed (minimum jerk
        // peaks at 1.875 times the mean).
        let transit_time = 1.875 * timing::path_length(&transit) / user.speed;
        let total = if via.is_some() {
            transit_time / (1.0 - user.approach_phase)
        } else {
            transit_time
        };
        let steps = ((total / p.dt).round() as usize + 1).clamp(p.min_steps, p.max_steps);
        let k_via = ((1.0 - user.approach_phase) * (steps - 1) as f64).round() as usize;
        let mut traj = Vec::with_capacity(steps);
        match via {
            Some(v) => {
                timing::sample_min_jerk(&transit, k_via, false, &mut traj);
                timing::sample_min_jerk(&[v, scene.goal], steps - 1 - k_via, true, &mut traj);
            }
            None => timing::sample_min_jerk(&transit, steps - 1, false, &mut traj),
        }
        traj[0] = *scene.start.as_array();
        traj[steps - 1] = *scene.goal.as_array();

        let model = self.cost_model(scene, user, via.as_ref(), k_via, steps);
        let optimized = optimize::optimize(
            &model,
            arm.limits(),
            &mut traj,
            p.dt,
            p.smooth_weight,
            p.metric_damping,
            p.iterations,
        );
        let Some(report) = optimized else {
            return Ok(Err(Failure::NonFinite));
        };
        debug_assert!(
            report.final_cost <= report.initial_cost,
            "{} accepted steps raised the cost",
            report.iterations
        );
        timing::add_tremor(&mut traj, user.tremor, user.tremor_hz, p.dt, rng);
        let Ok(configs) = traj
            .iter()
            .map(|q| Config::new(*q))
            .collect::<Result<Vec<_>>>()
        else {
            return Ok(Err(Failure::NonFinite));
        };
        let times = (0..steps).map(|k| k as f64 * p.dt).collect();
        let trajectory = Trajectory::new(times, configs)?;
        Ok(self.accept(eval, &trajectory).map(|()| trajectory))
    }

    /// The acceptance checks of a planned trajectory.
    fn accept(&self, eval: &TaskEvaluator, traj: &Trajectory) -> std::result::Result<(), Failure> {
        let p = self.params.get();
        if let Some((k, j, _)) = traj.limit_violation(self.arm.limits()) {
            return Err(Failure::Limits(k, j));
        }
        let e = eval.evaluate(traj, Reference::Fixed);
        if !e.collision.collision_free {
            return Err(Failure::Collision(
                e.collision.first_collision.unwrap_or(f64::NAN),
            ));
        }
        if !e.completes_task {
            return Err(Failure::Task(e.score.value()));
        }
        let (v, a) = max_derivatives(traj.configs(), p.dt);
        if v > p.max_velocity || a > p.max_acceleration {
            return Err(Failure::Rough(v, a));
        }
        Ok(())
    }

    fn cost_model(
        &self,
        scene: &Scene,
        user: &UserStyle,
        via: Option<&Config>,
        k_via: usize,
        steps: usize,
    ) -> CostModel {
        let p = self.params.get();
        let arm = &self.arm;
        let mut boxes = vec![
            BoxTerm::new(&scene.table, p.support_clearance),
            BoxTerm::new(&scene.target, p.support_clearance),
        ];
        boxes.extend(
            scene
                .obstacles
                .iter()
                .map(|b| BoxTerm::new(b, user.clearance)),
        );
        let shared = Shared {
            obstacle_weight: p.obstacle_weight,
            self_clearance: p.self_clearance,
            limit_margin: p.limit_margin,
            limit_weight: p.limit_weight,
        };
        let ee = |q: &Config| *arm.frames(q).end_effector();
        let task = match scene.task.side_sign() {
            Some(sign) => TaskTerm::Side {
                sign,
                target: Vector3::from(scene.target.center),
                normal: scene.side_normal(),
                from: ((1.0 - p.side_window) * (steps - 1) as f64).round() as usize,
                margin: p.side_margin,
                weight: p.side_weight,
            },
            None => TaskTerm::Tilt {
                axis: ee(&scene.start).rotation.transpose() * Vector3::z(),
                weight: p.tilt_weight,
                cos_tolerance: user.tilt_tolerance.cos(),
                hinge: p.tilt_hinge,
            },
        };
        let via = via.map(|v| Via {
            step: k_via,
            position: ee(v).origin,
            weight: p.via_weight,
        });
        let style = Style {
            elbow_height: user.elbow_height,
            elbow_weight: user.elbow_weight,
            posture: user.posture,
            posture_weight: user.posture_weight,
            z_start: ee(&scene.start).origin.z,
            z_goal: ee(&scene.goal).origin.z,
            lift: user.lift,
            lift_weight: p.lift_weight,
        };
        CostModel::new(arm, boxes, shared, task, via, style, steps)
    }
}

/// What to generate: users, demonstrations per user and task, scenes, planner.
#[derive(Debug, Clone, PartialEq)]
pub struct DatasetParams {
    /// Master seed; each demonstration's seed is derived from it, the task, the user and the
    /// index, so any subset (fewer users, demonstrations or tasks) reproduces the same
    /// demonstrations bit for bit.
    pub seed: u64,
    /// The users (default: [`default_users`], four).
    pub users: Vec<UserStyle>,
    /// Demonstrations per user and task (default 16, as in the thesis).
    pub demos_per_user: usize,
    /// Tasks (default all three).
    pub tasks: Vec<Task>,
    /// Scene generator parameters (default [`SceneParams::default`]).
    pub scene: SceneParams,
    /// Planner and cost parameters.
    pub demo: DemoParams,
}

impl Default for DatasetParams {
    fn default() -> Self {
        Self {
            seed: 7,
            users: default_users(),
            demos_per_user: 16,
            tasks: Task::ALL.to_vec(),
            scene: SceneParams::default(),
            demo: DemoParams::default(),
        }
    }
}

/// [`DatasetParams`] that passed [`DatasetParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidDatasetParams {
    seed: u64,
    users: Vec<UserStyle>,
    demos_per_user: usize,
    tasks: Vec<Task>,
    scene: ValidSceneParams,
    demo: ValidDemoParams,
}

impl DatasetParams {
    /// At least one user (each valid), task (no repeats) and demonstration per user (at most
    /// 100, the file names' two digits); valid scene and planner parameters.
    pub fn validate(self) -> Result<ValidDatasetParams> {
        if self.users.is_empty() || self.tasks.is_empty() {
            return Err(Error::param("users", "need at least one user and one task"));
        }
        for u in &self.users {
            u.validate()?;
        }
        if !(1..=100).contains(&self.demos_per_user) {
            return Err(Error::param(
                "demos_per_user",
                format!("{} outside 1..=100", self.demos_per_user),
            ));
        }
        for (i, t) in self.tasks.iter().enumerate() {
            if self.tasks[..i].contains(t) {
                return Err(Error::param("tasks", format!("{} listed twice", t.name())));
            }
        }
        Ok(ValidDatasetParams {
            seed: self.seed,
            users: self.users,
            demos_per_user: self.demos_per_user,
            tasks: self.tasks,
            scene: self.scene.validate()?,
            demo: self.demo.validate()?,
        })
    }
}

impl ValidDatasetParams {
    /// The users.
    #[must_use]
    pub fn users(&self) -> &[UserStyle] {
        &self.users
    }

    /// The tasks.
    #[must_use]
    pub fn tasks(&self) -> &[Task] {
        &self.tasks
    }

    /// Demonstrations per user and task.
    #[must_use]
    pub fn demos_per_user(&self) -> usize {
        self.demos_per_user
    }
}

/// The file stem of a demonstration: `<task>-u<user>-<index, two digits>`.
#[must_use]
pub fn demo_name(task: Task, user: usize, index: usize) -> String {
    format!("{}-u{user}-{index:02}", task.name())
}

/// The seed of one demonstration, derived from the master seed, the task (its place in
/// [`Task::ALL`]), the user and the index.
#[must_use]
pub fn demo_seed(seed: u64, task: Task, user: usize, index: usize) -> u64 {
    let t = Task::ALL.iter().position(|x| *x == task).unwrap_or(0);
    mix(&[seed, t as u64, user as u64, index as u64])
}

/// Generates the data set: for every task, user and index one demonstration
/// ([`Demonstrator::demonstrate`] with [`demo_seed`]), in parallel over demonstrations
/// (rayon); records are ordered by task, user, index, and identical run to run whatever the
/// thread count. The first failure (in that order) is returned as the error. O(tasks x users
/// x demos) demonstrations; the thesis-sized 3 x 64 set takes about a second in release
/// builds on 2 cores.
pub fn generate_dataset(arm: &Arm, params: &ValidDatasetParams) -> Result<Dataset> {
    let demonstrator = Demonstrator::new(arm.clone(), params.scene.clone(), params.demo.clone());
    let mut jobs = Vec::new();
    for &task in &params.tasks {
        for user in 0..params.users.len() {
            for index in 0..params.demos_per_user {
                jobs.push((task, user, index));
            }
        }
    }
    let records: Vec<Result<DemoRecord>> = jobs
        .par_iter()
        .map(|&(task, user, index)| {
            let g = demonstrator.demonstrate(
                task,
                &params.users[user],
                demo_seed(params.seed, task, user, index),
                &demo_name(task, user, index),
            )?;
            Ok(DemoRecord {
                task,
                user,
                index,
                attempts: g.attempts,
                demonstration: g.demonstration,
            })
        })
        .collect();
    Ok(Dataset {
        seed: params.seed,
        dt: params.demo.get().dt,
        users: params.users.clone(),
        records: records.into_iter().collect::<Result<Vec<_>>>()?,
    })
}

/// The end-effector (tool flange) positions of a trajectory, one `[x, y, z]` per sample
/// (metres, world frame), for plotting. O(samples).
#[must_use]
pub fn ee_path(arm: &Arm, trajectory: &Trajectory) -> Vec<[f64; 3]> {
    trajectory
        .configs()
        .iter()
        .map(|q| arm.frames(q).end_effector().origin.into())
        .collect()
}

/// Measurements of one demonstration.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DemoStats {
    /// Samples.
    pub steps: usize,
    /// Duration (seconds).
    pub duration: f64,
    /// Smallest signed distance from the arm to any object (table, target, obstacles) over
    /// the samples (metres).
    pub min_clearance: f64,
    /// Smallest signed distance to an obstacle box over the samples (`+inf` without).
    pub min_obstacle_clearance: f64,
    /// Mean over the samples of the distance to the nearest obstacle box (`+inf` without).
    pub mean_obstacle_clearance: f64,
    /// Smallest self-collision pair distance over the samples.
    pub min_self_distance: f64,
    /// Collision-free by the crate's trajectory check.
    pub collision_free: bool,
    /// The task score.
    pub score: TaskScore,
    /// Completes the task against the fixed a-priori threshold.
    pub completes_task: bool,
    /// Largest joint speed (rad/s, [`max_derivatives`]).
    pub max_velocity: f64,
    /// Largest joint acceleration (rad/s^2).
    pub max_acceleration: f64,
    /// Length of the end-effector path (metres).
    pub ee_path_length: f64,
    /// Mean height of the elbow (frame 3 origin) above the shoulder over the samples
    /// (metres).
    pub mean_elbow_height: f64,
}

/// Measures a demonstration with the crate's evaluator ([`Reference::Fixed`]) and exact
/// clearances. The sampling interval is taken as the mean step. O(samples + collision
/// checks).
pub fn measure(arm: &Arm, demo: &Demonstration, params: &ValidTaskParams) -> Result<DemoStats> {
    let eval = TaskEvaluator::new(arm.clone(), &demo.scene, params)?;
    let e = eval.evaluate(&demo.trajectory, Reference::Fixed);
    let world = eval.world();
    let mut dist = vec![0.0; world.objects().len()];
    let (mut min_all, mut min_obs, mut sum_obs, mut min_self) =
        (f64::INFINITY, f64::INFINITY, 0.0, f64::INFINITY);
    let mut elbow = 0.0;
    let configs = demo.trajectory.configs();
    for q in configs {
        let pose = arm.pose(q);
        world.object_distances(&pose, &mut dist)?;
        let all = dist.iter().copied().fold(f64::INFINITY, f64::min);
        let obs = dist[2..].iter().copied().fold(f64::INFINITY, f64::min);
        min_all = min_all.min(all);
        min_obs = min_obs.min(obs);
        sum_obs += obs;
        min_self = min_self.min(arm.self_distance(&pose).0);
        elbow += pose.frames().frame(3).origin.z;
    }
    let times = demo.trajectory.times();
    let n = times.len();
    let duration = times[n - 1] - times[0];
    let (max_velocity, max_acceleration) = if n > 1 {
        max_derivatives(configs, duration / (n - 1) as f64)
    } else {
        (0.0, 0.0)
    };
    let path = ee_path(arm, &demo.trajectory);
    let ee_path_length = path
        .windows(2)
        .map(|w| (Vector3::from(w[1]) - Vector3::from(w[0])).norm())
        .sum();
    Ok(DemoStats {
        steps: n,
        duration,
        min_clearance: min_all,
        min_obstacle_clearance: min_obs,
        mean_obstacle_clearance: sum_obs / n as f64,
        min_self_distance: min_self,
        collision_free: e.collision.collision_free,
        score: e.score,
        completes_task: e.completes_task,
        max_velocity,
        max_acceleration,
        ee_path_length,
        mean_elbow_height: elbow / n as f64,
    })
}
