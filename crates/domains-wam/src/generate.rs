//! Seeded random scenes (thesis ch. 7, "randomly generated scenes"): a table, a random number
//! of random boxes on it, a target object, and start and goal configurations sampled subject
//! to the task's constraints.

use std::f64::consts::PI;

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::arm::Arm;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::ik::{IkGoal, IkOrientation, ValidIkParams, solve};
use crate::kinematics::tilt_deviation;
use crate::scene::{BoxShape, Scene, SceneFormat, Task};
use crate::world::CollisionWorld;

/// Parameters of random scenes (metres, radians; world frame = the arm's shoulder, +x ahead).
#[derive(Debug, Clone, PartialEq)]
pub struct SceneParams {
    /// Table centre; its top is `table_center[2] + table_half_extents[2]`.
    pub table_center: [f64; 3],
    /// Table half extents.
    pub table_half_extents: [f64; 3],
    /// The table top height varies uniformly by up to this much either way.
    pub table_height_jitter: f64,
    /// Fewest obstacle boxes.
    pub min_obstacles: usize,
    /// Most obstacle boxes.
    pub max_obstacles: usize,
    /// Smallest obstacle half extents.
    pub obstacle_half_min: [f64; 3],
    /// Largest obstacle half extents.
    pub obstacle_half_max: [f64; 3],
    /// Horizontal region `[x_min, x_max]` for obstacles and end-effector placements.
    pub region_x: [f64; 2],
    /// Horizontal region `[y_min, y_max]`.
    pub region_y: [f64; 2],
    /// Target object half extents (default: a 0.066 m wide, 0.12 m tall can's upright
    /// bounding box).
    pub target_half_extents: [f64; 3],
    /// Region of the target centre, x.
    pub target_x: [f64; 2],
    /// Region of the target centre, y.
    pub target_y: [f64; 2],
    /// Obstacles keep their horizontal bounding circle this far from the target centre, so
    /// every side of the target stays reachable.
    pub target_clearance: f64,
    /// Goal: distance of the end effector (flange) beyond the target's face, `[min, max]`;
    /// the hand (0.16 m + 0.06 m radius) then ends 0.03-0.10 m short of the target.
    pub standoff: [f64; 2],
    /// Approach goal: flange height above the target centre, `[min, max]`.
    pub approach_height: [f64; 2],
    /// Approach start: flange height above the table top, `[min, max]`.
    pub start_height: [f64; 2],
    /// Starts keep the flange at least this far (horizontally) from the target centre.
    pub start_min_distance: f64,
    /// Can-Moving start and goal: flange height above the table top, `[min, max]`.
    pub carry_height: [f64; 2],
    /// Start and goal need at least this clearance (objects and self).
    pub clearance: f64,
    /// Placement attempts per object and per start/goal.
    pub attempts: usize,
    /// IK seeds per attempted end-effector placement.
    pub ik_restarts: usize,
}

impl Default for SceneParams {
    fn default() -> Self {
        Self {
            table_center: [0.75, 0.0, -0.325],
            table_half_extents: [0.5, 0.75, 0.025],
            table_height_jitter: 0.03,
            min_obstacles: 1,
            max_obstacles: 6,
            obstacle_half_min: [0.03, 0.03, 0.03],
            obstacle_half_max: [0.12, 0.12, 0.2],
            region_x: [0.35, 1.0],
            region_y: [-0.6, 0.6],
            target_half_extents: [0.033, 0.033, 0.06],
            target_x: [0.4, 0.65],
            target_y: [-0.3, 0.3],
            target_clearance: 0.25,
            standoff: [0.25, 0.32],
            approach_height: [0.0, 0.06],
            start_height: [0.15, 0.45],
            start_min_distance: 0.3,
            carry_height: [0.12, 0.25],
            clearance: 0.01,
            attempts: 200,
            ik_restarts: 8,
        }
    }
}

/// [`SceneParams`] that passed [`SceneParams::validate`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct ValidSceneParams(SceneParams);

impl ValidSceneParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &SceneParams {
        &self.0
    }
}

impl SceneParams {
    /// Finite values, positive sizes, ordered ranges, `min_obstacles <= max_obstacles <= 64`,
    /// at least one attempt and one IK restart.
    pub fn validate(self) -> Result<ValidSceneParams> {
        let finite = |name: &'static str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite()) {
                Ok(())
            } else {
                Err(Error::param(name, format!("{v:?} must be finite")))
            }
        };
        let positive = |name: &'static str, v: &[f64]| {
            if v.iter().all(|x| x.is_finite() && *x > 0.0) {
                Ok(())
            } else {
                Err(Error::param(name, format!("{v:?} must be positive")))
            }
        };
        let range = |name: &'static str, r: &[f64; 2]| {
            if r[0].is_finite() && r[1].is_finite() && r[0] <= r[1] {
                Ok(())
            } else {
                Err(Error::param(
                    name,
                    format!("{r:?} must be an ordered finite range"),
                ))
            }
        };
        finite("table_center", &self.table_center)?;
        positive("table_half_extents", &self.table_half_extents)?;
        finite("table_height_jitter", &[self.table_height_jitter])?;
        if self.table_height_jitter < 0.0 {
            return Err(Error::param("table_height_jitter", "must be >= 0"));
        }
        if self.min_obstacles > self.max_obstacles || self.max_obstacles > 64 {
            return Err(Error::param(
                "max_obstacles",
                format!(
                    "need min_obstacles <= max_obstacles <= 64, got {} and {}",
                    self.min_obstacles, self.max_obstacles
                ),
            ));
        }
        positive("obstacle_half_min", &self.obstacle_half_min)?;
        positive("obstacle_half_max", &self.obstacle_half_max)?;
        if (0..3).any(|i| self.obstacle_half_min[i] > self.obstacle_half_max[i]) {
            return Err(Error::param(
                "obstacle_half_max",
                "must be >= obstacle_half_min",
            ));
        }
        positive("target_half_extents", &self.target_half_extents)?;
        for (name, r) in [
            ("region_x", &self.region_x),
            ("region_y", &self.region_y),
            ("target_x", &self.target_x),
            ("target_y", &self.target_y),
            ("standoff", &self.standoff),
            ("approach_height", &self.approach_height),
            ("start_height", &self.start_height),
            ("carry_height", &self.carry_height),
        ] {
            range(name, r)?;
        }
        for (name, v) in [
            ("target_clearance", self.target_clearance),
            ("start_min_distance", self.start_min_distance),
            ("clearance", self.clearance),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(Error::param(name, format!("{v} must be finite and >= 0")));
            }
        }
        if self.target_x[0] < 0.05 {
            return Err(Error::param(
                "target_x",
                "targets must be ahead of the base (x >= 0.05 m)",
            ));
        }
        if self.attempts == 0 || self.ik_restarts == 0 {
            return Err(Error::param(
                "attempts",
                "attempts and ik_restarts must be >= 1",
            ));
        }
        Ok(ValidSceneParams(self))
    }
}

fn uniform<R: Rng>(rng: &mut R, r: [f64; 2]) -> f64 {
    if r[0] < r[1] {
        rng.random_range(r[0]..r[1])
    } else {
        r[0]
    }
}

/// Extent of a yawed box along a horizontal unit direction (its support half-width).
fn support(b: &BoxShape, dir: &Vector3<f64>) -> f64 {
    let (s, c) = b.yaw.sin_cos();
    let ax = Vector3::new(c, s, 0.0);
    let ay = Vector3::new(-s, c, 0.0);
    dir.dot(&ax).abs() * b.half_extents[0] + dir.dot(&ay).abs() * b.half_extents[1]
}

fn rot_z(angle: f64) -> Matrix3<f64> {
    let (s, c) = angle.sin_cos();
    Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0)
}

/// Generates one random scene for `task` from `seed` (identical output for identical
/// inputs). Fails with [`Error::Sampling`] when a constraint cannot be met within the attempt
/// budget (e.g. parameters that leave no reachable goal).
///
/// Steps: the table (top height jittered); the target, upright with a random yaw, on the
/// table in the target region; the start and goal by IK from random seeds, each within the
/// limits with `clearance` to table, target and itself (below); then a uniform number of
/// obstacle boxes in `[min_obstacles, max_obstacles]` with uniform sizes and yaws, resting on
/// the table, clear of the target and of each other (horizontal bounding circles) and at
/// least `clearance` from the arm at the start and at the goal:
/// - approach tasks: the goal puts the flange `standoff` beyond the target's face on the
///   required side, the hand pointing horizontally at the target; the start puts the flange
///   anywhere in the region above the table, `start_min_distance` from the target;
/// - Can-Moving: the start holds the hand horizontal (the can upright) `start_min_distance`
///   from the target; the goal puts the flange `standoff` beyond the target's face on the
///   side facing the base (within 60 degrees) in the start orientation turned about the
///   vertical only, so the goal's roll and pitch deviation is zero (up to 0.01 rad).
pub fn generate_scene(
    arm: &Arm,
    task: Task,
    params: &ValidSceneParams,
    seed: u64,
) -> Result<Scene> {
    let p = params.get();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut table = BoxShape {
        center: p.table_center,
        half_extents: p.table_half_extents,
        yaw: 0.0,
    };
    if p.table_height_jitter > 0.0 {
        table.center[2] += rng.random_range(-p.table_height_jitter..=p.table_height_jitter);
    }
    let top = table.top();
    let target = BoxShape {
        center: [
            uniform(&mut rng, p.target_x),
            uniform(&mut rng, p.target_y),
            top + p.target_half_extents[2],
        ],
        half_extents: p.target_half_extents,
        yaw: rng.random_range(-PI..PI),
    };
    let mut scene = Scene {
        format: SceneFormat::V1,
        name: format!("random-{}-{seed}", task.name()),
        task,
        table,
        target,
        obstacles: Vec::new(),
        start: Config::ZERO,
        goal: Config::ZERO,
    };
    // Start and goal first, among table and target only; obstacles then avoid both poses, so
    // clutter never makes the task's own constraints unsatisfiable.
    let placer = Placer {
        arm,
        world: CollisionWorld::new(arm.clone(), &scene, p.clearance)?,
        p,
        ik: ValidIkParams::default(),
        top,
        target,
    };
    let (start, goal) = match task.side_sign() {
        Some(sign) => placer.approach(&mut rng, sign, &scene.side_normal())?,
        None => placer.can_moving(&mut rng)?,
    };
    scene.start = start;
    scene.goal = goal;
    let poses = [arm.pose(&start), arm.pose(&goal)];
    let blocks = |b: &BoxShape| -> Result<bool> {
        let o = b.obb()?;
        Ok(poses.iter().any(|pose| {
            pose.capsules()
                .iter()
                .any(|c| o.capsule_signed_distance(c) < p.clearance)
        }))
    };
    scene.obstacles = place_obstacles(p, &mut rng, top, &target, &blocks)?;
    scene.validate(arm.limits())?;
    Ok(scene)
}

/// Obstacles resting on the table, clear of the target, of each other and (`blocks`) of the
/// arm at the start and goal.
fn place_obstacles(
    p: &SceneParams,
    rng: &mut ChaCha8Rng,
    top: f64,
    target: &BoxShape,
    blocks: &dyn Fn(&BoxShape) -> Result<bool>,
) -> Result<Vec<BoxShape>> {
    let (tx, ty) = (target.center[0], target.center[1]);
    let count = rng.random_range(p.min_obstacles..=p.max_obstacles);
    let mut obstacles: Vec<BoxShape> = Vec::with_capacity(count);
    let mut tries = 0;
    while obstacles.len() < count {
        tries += 1;
        if tries > p.attempts * count {
            return Err(Error::Sampling {
                what: format!("placed {} of {count} obstacles", obstacles.len()),
            });
        }
        let mut h = [0.0; 3];
        for (i, v) in h.iter_mut().enumerate() {
            *v = uniform(rng, [p.obstacle_half_min[i], p.obstacle_half_max[i]]);
        }
        let (x, y) = (uniform(rng, p.region_x), uniform(rng, p.region_y));
        let circle = h[0].hypot(h[1]);
        if (x - tx).hypot(y - ty) < circle + p.target_clearance {
            continue;
        }
        let overlaps = obstacles.iter().any(|o| {
            (x - o.center[0]).hypot(y - o.center[1])
                < circle + o.half_extents[0].hypot(o.half_extents[1])
        });
        if overlaps {
            continue;
        }
        let b = BoxShape {
            center: [x, y, top + h[2]],
            half_extents: h,
            yaw: rng.random_range(-PI..PI),
        };
        if blocks(&b)? {
            continue;
        }
        obstacles.push(b);
    }
    Ok(obstacles)
}

/// Start and goal placement by IK in a fixed set of boxes.
struct Placer<'a> {
    arm: &'a Arm,
    world: CollisionWorld,
    p: &'a SceneParams,
    ik: ValidIkParams,
    top: f64,
    target: BoxShape,
}

impl Placer<'_> {
    /// `goal_for` proposes an end-effector goal (or `None` to redraw); IK from random seeds;
    /// the first valid (limits, clearance) solution wins.
    fn place(
        &self,
        rng: &mut ChaCha8Rng,
        what: &str,
        goal_for: &mut dyn FnMut(&mut ChaCha8Rng) -> Option<IkGoal>,
    ) -> Result<Config> {
        for _ in 0..self.p.attempts {
            let Some(goal) = goal_for(rng) else { continue };
            for _ in 0..self.p.ik_restarts {
                let seed_q = self.arm.limits().sample(rng);
                if let Some(q) = solve(self.arm, &seed_q, &goal, &self.ik) {
                    if self.world.is_valid(&q) {
                        return Ok(q);
                    }
                }
            }
        }
        Err(Error::Sampling {
            what: format!(
                "no valid {what} configuration in {} attempts",
                self.p.attempts
            ),
        })
    }

    /// A flange position in the region at `heights` above the table, away from the target.
    fn away_from_target(&self, rng: &mut ChaCha8Rng, heights: [f64; 2]) -> Option<Vector3<f64>> {
        let p = self.p;
        let (x, y) = (uniform(rng, p.region_x), uniform(rng, p.region_y));
        let (tx, ty) = (self.target.center[0], self.target.center[1]);
        if (x - tx).hypot(y - ty) < p.start_min_distance {
            return None;
        }
        Some(Vector3::new(x, y, self.top + uniform(rng, heights)))
    }

    fn approach(
        &self,
        rng: &mut ChaCha8Rng,
        sign: f64,
        n: &Vector3<f64>,
    ) -> Result<(Config, Config)> {
        let p = self.p;
        let tc = Vector3::from(self.target.center);
        let reach = support(&self.target, n);
        let goal = self.place(rng, "goal", &mut |rng| {
            let mut pos = tc + n * (sign * (reach + uniform(rng, p.standoff)));
            pos.z += uniform(rng, p.approach_height);
            Some(IkGoal {
                position: pos,
                orientation: IkOrientation::Axis {
                    local: Vector3::z(),
                    world: -sign * n,
                },
            })
        })?;
        let start = self.place(rng, "start", &mut |rng| {
            self.away_from_target(rng, p.start_height)
                .map(|position| IkGoal {
                    position,
                    orientation: IkOrientation::Free,
                })
        })?;
        Ok((start, goal))
    }

    fn can_moving(&self, rng: &mut ChaCha8Rng) -> Result<(Config, Config)> {
        let p = self.p;
        let tc = Vector3::from(self.target.center);
        // Start: holding the can upright, the hand's approach axis horizontal.
        let start = self.place(rng, "start", &mut |rng| {
            let psi: f64 = rng.random_range(-PI..PI);
            self.away_from_target(rng, p.carry_height)
                .map(|position| IkGoal {
                    position,
                    orientation: IkOrientation::Axis {
                        local: Vector3::z(),
                        world: Vector3::new(psi.cos(), psi.sin(), 0.0),
                    },
                })
        })?;
        let r_start = self.arm.frames(&start).end_effector().rotation;
        let axis = r_start.column(2).into_owned();
        let base_dir = Vector3::new(tc.x, tc.y, 0.0).normalize();
        let goal = self.place(rng, "goal", &mut |rng| {
            let out = rot_z(rng.random_range(-PI / 3.0..PI / 3.0)) * (-base_dir);
            let mut pos = tc + out * (support(&self.target, &out) + uniform(rng, p.standoff));
            pos.z = self.top + uniform(rng, p.carry_height);
            // Turn the start's (horizontal) approach axis about the vertical onto -out.
            let want = -out;
            let delta =
                (axis.x * want.y - axis.y * want.x).atan2(axis.x * want.x + axis.y * want.y);
            Some(IkGoal {
                position: pos,
                orientation: IkOrientation::Full(rot_z(delta) * r_start),
            })
        })?;
        let [roll, pitch] =
            tilt_deviation(&r_start, &self.arm.frames(&goal).end_effector().rotation);
        if roll.max(pitch) > 0.01 {
            return Err(Error::Sampling {
                what: format!("goal tilt {} rad from the start", roll.max(pitch)),
            });
        }
        Ok((start, goal))
    }
}
