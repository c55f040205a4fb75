//! Random scenes meet their task constraints; the task metrics on hand-built trajectories;
//! inverse kinematics.

mod common;

use std::f64::consts::FRAC_PI_2;

use common::{config_in_limits, q};
use domains_wam::ik::{IkGoal, IkOrientation, IkParams, solve};
use domains_wam::{
    Arm, BoxShape, CollisionWorld, Config, Reference, Scene, SceneFormat, SceneParams,
    TaskEvaluator, TaskParams, TaskScore, Trajectory, generate_scene, tilt_deviation,
};
use domains_wam::{Error, Task};
use nalgebra::Vector3;
use proptest::prelude::*;

#[test]
fn generated_scenes_meet_their_task_constraints() {
    let arm = Arm::wam();
    let params = SceneParams::default().validate().expect("params");
    for task in Task::ALL {
        for seed in 0..4 {
            let scene = generate_scene(&arm, task, &params, seed).expect("scene");
            scene.validate(arm.limits()).expect("valid");
            let p = params.get();
            assert!((p.min_obstacles..=p.max_obstacles).contains(&scene.obstacles.len()));
            // Boxes rest on the table.
            let top = scene.table.top();
            for b in scene.obstacles.iter().chain([&scene.target]) {
                assert!((b.center[2] - b.half_extents[2] - top).abs() < 1e-12);
            }
            // Start and goal within limits with the required clearance.
            let world = CollisionWorld::new(arm.clone(), &scene, p.clearance).expect("world");
            assert!(world.is_valid(&scene.start) && world.is_valid(&scene.goal));
            let ee = |c: &Config| arm.frames(c).end_effector().origin;
            let tc = Vector3::from(scene.target.center);
            let horizontal = |v: Vector3<f64>| v.x.hypot(v.y);
            assert!(horizontal(ee(&scene.start) - tc) >= p.start_min_distance - 1e-9);
            if let Some(sign) = task.side_sign() {
                // The goal is on the required side, the hand pointing at the target.
                let n = scene.side_normal();
                let side = sign * (ee(&scene.goal) - tc).dot(&n);
                assert!(side > p.standoff[0], "{task:?} {seed}: side {side}");
                let z = arm.frames(&scene.goal).end_effector().z_axis();
                assert!((z + sign * n).norm() < 2e-3);
            } else {
                let r = |c: &Config| arm.frames(c).end_effector().rotation;
                let [roll, pitch] = tilt_deviation(&r(&scene.start), &r(&scene.goal));
                assert!(roll.max(pitch) < 0.01);
                assert!(r(&scene.start).column(2).z.abs() < 2e-3, "hand horizontal");
            }
        }
    }
}

#[test]
fn generation_is_deterministic_per_seed() {
    let arm = Arm::wam();
    let params = SceneParams::default().validate().expect("params");
    let a = generate_scene(&arm, Task::CanMoving, &params, 42).expect("a");
    let b = generate_scene(&arm, Task::CanMoving, &params, 42).expect("b");
    let c = generate_scene(&arm, Task::CanMoving, &params, 43).expect("c");
    assert_eq!(a, b);
    assert_ne!(a, c);
}

#[test]
fn impossible_or_invalid_parameters_are_errors() {
    let arm = Arm::wam();
    // A target region out of reach: no goal configuration exists.
    let far = SceneParams {
        target_x: [3.0, 3.1],
        attempts: 3,
        ik_restarts: 2,
        ..SceneParams::default()
    }
    .validate()
    .expect("params");
    assert!(matches!(
        generate_scene(&arm, Task::ApproachLeft, &far, 0),
        Err(Error::Sampling { .. })
    ));
    for bad in [
        SceneParams {
            min_obstacles: 5,
            max_obstacles: 2,
            ..SceneParams::default()
        },
        SceneParams {
            obstacle_half_min: [0.0, 0.1, 0.1],
            ..SceneParams::default()
        },
        SceneParams {
            standoff: [0.3, 0.2],
            ..SceneParams::default()
        },
        SceneParams {
            clearance: f64::NAN,
            ..SceneParams::default()
        },
        SceneParams {
            attempts: 0,
            ..SceneParams::default()
        },
    ] {
        assert!(bad.validate().is_err());
    }
}

/// A table with the target straight ahead at (0.6, 0, z) and nothing else: the left normal
/// is +y, so "right" means y < 0.
fn open_scene(task: Task) -> Scene {
    Scene {
        format: SceneFormat::V1,
        name: "open".into(),
        task,
        table: BoxShape {
            center: [0.75, 0.0, -0.325],
            half_extents: [0.5, 0.75, 0.025],
            yaw: 0.0,
        },
        target: BoxShape {
            center: [0.6, 0.0, -0.24],
            half_extents: [0.033, 0.033, 0.06],
            yaw: 0.0,
        },
        obstacles: vec![],
        start: Config::ZERO,
        goal: Config::ZERO,
    }
}

/// The arm horizontal (q2 = pi/2) swinging with q1: the end effector is at
/// 0.91 (cos q1, sin q1, 0), so it is on the target's right exactly when q1 < 0.
fn swing(q1_from: f64, q1_to: f64, n: usize) -> Trajectory {
    let a = q([q1_from, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let b = q([q1_to, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0]);
    Trajectory::straight(&a, &b, n, 1.0).expect("traj")
}

#[test]
fn approach_share_counts_the_final_quarter() {
    let params = TaskParams::default().validate().expect("params");
    let right =
        TaskEvaluator::new(Arm::wam(), &open_scene(Task::ApproachRight), &params).expect("eval");
    let left =
        TaskEvaluator::new(Arm::wam(), &open_scene(Task::ApproachLeft), &params).expect("eval");
    // 101 samples at t = k/100, q1 = -0.6 + 0.7 k/100. The final quarter is k = 75..=100
    // (26 samples); q1 < 0 for k <= 85 (11 samples).
    let t = swing(-0.6, 0.1, 101);
    let share_r = 11.0 / 26.0;
    assert_eq!(right.score(&t), TaskScore::SideShare(share_r));
    assert_eq!(left.score(&t), TaskScore::SideShare(15.0 / 26.0));
    // Fixed threshold 0.8: neither completes; against itself as the demonstration, both do.
    let e = right.evaluate(&t, Reference::Fixed);
    assert!(!e.completes_task && !e.success && e.collision.collision_free);
    assert!((e.threshold - 0.8).abs() < 1e-15);
    assert!(right.evaluate(&t, Reference::Demonstration(&t)).success);
    // A trajectory staying right all along beats it; one ending left does not.
    let stays_right = swing(-0.6, -0.2, 101);
    let e = right.evaluate(&stays_right, Reference::Demonstration(&t));
    assert!(e.success && e.score == TaskScore::SideShare(1.0));
    let ends_left = swing(-0.6, 0.5, 101);
    assert!(
        !right
            .evaluate(&ends_left, Reference::Demonstration(&t))
            .completes_task
    );
}

#[test]
fn can_moving_measures_tilt_not_turning() {
    let params = TaskParams::default().validate().expect("params");
    let eval = TaskEvaluator::new(Arm::wam(), &open_scene(Task::CanMoving), &params).expect("eval");
    // From the zero configuration the flange points up; q7 turns the hand about the
    // vertical (no tilt), q6 tilts it about world y by q6 (a pitch).
    let turn = Trajectory::straight(
        &Config::ZERO,
        &q([0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 1.5]),
        20,
        1.0,
    )
    .expect("t");
    match eval.score(&turn) {
        TaskScore::Tilt { roll, pitch } => assert!(roll < 1e-12 && pitch < 1e-12),
        s @ TaskScore::SideShare(_) => panic!("{s:?}"),
    }
    let tilt = Trajectory::straight(
        &Config::ZERO,
        &q([0.0, 0.0, 0.0, 0.0, 0.0, 0.3, 0.0]),
        20,
        1.0,
    )
    .expect("t");
    let s = eval.score(&tilt);
    match s {
        TaskScore::Tilt { roll, pitch } => assert!(roll < 1e-12 && (pitch - 0.3).abs() < 1e-12),
        s @ TaskScore::SideShare(_) => panic!("{s:?}"),
    }
    // Fixed threshold 0.2 rad: fails; a demonstration tilting 0.35 rad: succeeds; turning
    // beats any demonstration.
    assert!(!eval.evaluate(&tilt, Reference::Fixed).completes_task);
    let demo = Trajectory::straight(
        &Config::ZERO,
        &q([0.0, 0.0, 0.0, 0.0, 0.0, -0.35, 0.0]),
        20,
        1.0,
    )
    .expect("d");
    assert!(
        eval.evaluate(&tilt, Reference::Demonstration(&demo))
            .success
    );
    assert!(
        !eval
            .evaluate(&demo, Reference::Demonstration(&tilt))
            .completes_task
    );
    assert!(eval.evaluate(&turn, Reference::Fixed).success);
}

#[test]
fn collisions_along_the_path_are_found_between_samples() {
    // Swinging the horizontal arm through q1 = 0 with a box in the way at (0.6, 0, 0): only
    // two samples, so the hit is between them.
    let mut scene = open_scene(Task::ApproachRight);
    scene.obstacles.push(BoxShape {
        center: [0.6, 0.0, 0.0],
        half_extents: [0.05, 0.05, 0.05],
        yaw: 0.0,
    });
    let params = TaskParams::default().validate().expect("params");
    let eval = TaskEvaluator::new(Arm::wam(), &scene, &params).expect("eval");
    let t = swing(-0.8, 0.8, 2);
    let r = eval.collision(&t);
    assert!(r.min_sample_clearance > 0.0, "both samples are clear");
    assert!(!r.collision_free);
    // The arm (radius <= 0.06 there) meets the box (half width 0.05 at distance 0.6) when
    // |q1| is about asin(0.11 / 0.6) = 0.18 rad: halfway in time is q1 = 0.
    let hit = r.first_collision.expect("time");
    let q1 = -0.8 + 1.6 * hit;
    assert!(q1 < 0.0 && q1 > -0.3, "first contact at q1 = {q1}");
    assert!(!eval.evaluate(&t, Reference::Fixed).success);
    // Above the arm it is clear.
    scene.obstacles[0].center[2] = 0.3;
    let eval = TaskEvaluator::new(Arm::wam(), &scene, &params).expect("eval");
    assert!(eval.collision(&t).collision_free);
}

#[test]
fn task_parameters_are_checked() {
    for bad in [
        TaskParams {
            final_fraction: 0.0,
            ..TaskParams::default()
        },
        TaskParams {
            min_side_share: 1.5,
            ..TaskParams::default()
        },
        TaskParams {
            collision_resolution: 0.0,
            ..TaskParams::default()
        },
        TaskParams {
            max_tilt: f64::NAN,
            ..TaskParams::default()
        },
    ] {
        assert!(bad.validate().is_err());
    }
}

proptest! {
    #![proptest_config(common::cases(32))]

    /// IK reaches the pose of a random configuration from a nearby seed (position and full
    /// orientation), and its answer is within the limits.
    #[test]
    fn ik_reaches_reachable_poses(target in config_in_limits(), d in proptest::array::uniform7(-0.3f64..0.3)) {
        let arm = Arm::wam();
        let f = arm.frames(&target);
        let goal = IkGoal {
            position: f.end_effector().origin,
            orientation: IkOrientation::Full(f.end_effector().rotation),
        };
        let mut s = *target.as_array();
        for (v, dv) in s.iter_mut().zip(d) {
            *v += dv;
        }
        let seed = arm.limits().clamp(&q(s));
        let params = IkParams::default().validate().expect("params");
        if let Some(sol) = solve(&arm, &seed, &goal, &params) {
            prop_assert!(arm.limits().contains(&sol));
            let g = arm.frames(&sol);
            prop_assert!((g.end_effector().origin - goal.position).norm() < 1e-4);
            let [r, p] = tilt_deviation(&f.end_effector().rotation, &g.end_effector().rotation);
            prop_assert!(r < 2e-3 && p < 2e-3);
        }
    }
}

/// IK succeeds from nearby seeds on most random poses (so the property above is not
/// vacuous): at least 90 of 100.
#[test]
fn ik_success_rate_from_nearby_seeds() {
    use rand::{Rng, SeedableRng};
    let arm = Arm::wam();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
    let params = IkParams::default().validate().expect("params");
    let mut ok = 0;
    for _ in 0..100 {
        let target = arm.limits().sample(&mut rng);
        let f = arm.frames(&target);
        let goal = IkGoal {
            position: f.end_effector().origin,
            orientation: IkOrientation::Full(f.end_effector().rotation),
        };
        let mut s = *target.as_array();
        for v in &mut s {
            *v += rng.random_range(-0.3..0.3);
        }
        ok += usize::from(solve(&arm, &arm.limits().clamp(&q(s)), &goal, &params).is_some());
    }
    assert!(ok >= 90, "{ok} of 100");
}
