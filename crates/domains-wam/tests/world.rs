//! Collision world: the fast boolean check agrees with exact clearances, known collisions,
//! margins, self-collision, and segment checks (discrete vs certified).

mod common;

use std::sync::OnceLock;

use common::{config_in_limits, q};
use domains_wam::{
    Arm, BoxShape, CollisionWorld, Config, ObjectId, Scene, SceneFormat, SceneParams, Task,
    generate_scene,
};
use proptest::prelude::*;

/// A cluttered generated scene (10 obstacles), built once.
fn cluttered() -> &'static Scene {
    static SCENE: OnceLock<Scene> = OnceLock::new();
    SCENE.get_or_init(|| {
        let params = SceneParams {
            min_obstacles: 10,
            max_obstacles: 10,
            ..SceneParams::default()
        }
        .validate()
        .expect("params");
        generate_scene(&Arm::wam(), Task::ApproachRight, &params, 3).expect("scene")
    })
}

/// An empty table scene plus the given obstacles.
fn scene_with(obstacles: Vec<BoxShape>) -> Scene {
    Scene {
        format: SceneFormat::V1,
        name: "test".into(),
        task: Task::ApproachLeft,
        table: BoxShape {
            center: [0.75, 0.0, -0.325],
            half_extents: [0.5, 0.75, 0.025],
            yaw: 0.0,
        },
        target: BoxShape {
            center: [0.6, 0.4, -0.24],
            half_extents: [0.033, 0.033, 0.06],
            yaw: 0.0,
        },
        obstacles,
        start: Config::ZERO,
        goal: Config::ZERO,
    }
}

fn cube(center: [f64; 3], half: f64) -> BoxShape {
    BoxShape {
        center,
        half_extents: [half; 3],
        yaw: 0.3,
    }
}

proptest! {
    #![proptest_config(common::cases(256))]

    /// The broad-phase boolean check says "collision" exactly when an exact clearance is
    /// below the margin; the per-object and per-pair distance buffers agree with the minimum.
    #[test]
    fn boolean_check_agrees_with_exact_clearance(c in config_in_limits(), margin in prop_oneof![Just(0.0), 0.0f64..0.05]) {
        let world = CollisionWorld::new(Arm::wam(), cluttered(), margin).expect("world");
        let pose = world.arm().pose(&c);
        let cl = world.clearance(&pose);
        let expected = cl.obstacle < margin || cl.self_distance < margin;
        prop_assert_eq!(world.pose_in_collision(&pose), expected);
        prop_assert_eq!(world.in_collision(&c), expected);

        let mut per_object = vec![0.0; world.objects().len()];
        world.object_distances(&pose, &mut per_object).expect("buffer");
        let min = per_object.iter().copied().fold(f64::INFINITY, f64::min);
        prop_assert!((min - cl.obstacle).abs() < 1e-12);
        let idx = cl.object.expect("objects").index();
        prop_assert!((per_object[idx] - cl.obstacle).abs() < 1e-12);

        let caps = pose.capsules().len();
        let mut all = vec![0.0; caps * per_object.len()];
        world.capsule_object_distances(&pose, &mut all).expect("buffer");
        for (i, d) in per_object.iter().enumerate() {
            let m = (0..caps).map(|k| all[k * per_object.len() + i]).fold(f64::INFINITY, f64::min);
            prop_assert!((m - d).abs() < 1e-12);
        }
        let mut selfd = vec![0.0; world.arm().self_pairs().len()];
        world.arm().self_distances(&pose, &mut selfd).expect("buffer");
        let m = selfd.iter().copied().fold(f64::INFINITY, f64::min);
        prop_assert!((m - cl.self_distance).abs() < 1e-12);
    }
}

proptest! {
    #![proptest_config(common::cases(48))]

    /// A segment the certified check passes is free at a fine discrete resolution (2 mm),
    /// endpoints included; a segment the fine check blocks is never certified.
    #[test]
    fn certified_segments_are_free(a in config_in_limits(), d in proptest::array::uniform7(-0.4f64..0.4)) {
        let world = CollisionWorld::new(Arm::wam(), cluttered(), 0.0).expect("world");
        let mut bq = *a.as_array();
        for (v, dv) in bq.iter_mut().zip(d) {
            *v += dv;
        }
        let b = world.arm().limits().clamp(&q(bq));
        let fine = !world.in_collision(&a) && !world.in_collision(&b) && world.motion_free(&a, &b, 0.002);
        let certified = world.motion_free_certified(&a, &b, 1e-4);
        prop_assert!(!certified || fine, "certified but blocked at 2 mm");
    }
}

#[test]
fn box_around_the_hand_collides() {
    // Zero configuration: the hand capsule runs from z = 0.91 to 1.07 with radius 0.06.
    let arm = Arm::wam();
    let world = CollisionWorld::new(
        arm.clone(),
        &scene_with(vec![cube([0.0, 0.0, 1.0], 0.05)]),
        0.0,
    )
    .expect("world");
    assert!(world.in_collision(&Config::ZERO));
    let cl = world.clearance(&arm.pose(&Config::ZERO));
    assert_eq!(cl.object, Some(ObjectId::Obstacle(0)));
    assert_eq!(cl.capsule.map(|k| arm.capsules()[k].name), Some("hand"));
    assert!(cl.obstacle < 0.0);
    // Moved aside by 0.5 m it is clear.
    let world = CollisionWorld::new(arm, &scene_with(vec![cube([0.5, 0.0, 1.0], 0.05)]), 0.0)
        .expect("world");
    assert!(!world.in_collision(&Config::ZERO));
}

#[test]
fn margin_is_respected() {
    // The hand capsule's top is at 1.07 + 0.06 = 1.13; an axis-aligned box with its bottom
    // at 1.145 is 0.015 away.
    let box_above = BoxShape {
        center: [0.0, 0.0, 1.145 + 0.05],
        half_extents: [0.05; 3],
        yaw: 0.0,
    };
    let scene = scene_with(vec![box_above]);
    let arm = Arm::wam();
    let cl = CollisionWorld::new(arm.clone(), &scene, 0.0)
        .expect("world")
        .clearance(&arm.pose(&Config::ZERO));
    assert!((cl.obstacle - 0.015).abs() < 1e-12, "{}", cl.obstacle);
    for (margin, hit) in [(0.0, false), (0.01, false), (0.02, true)] {
        let world = CollisionWorld::new(arm.clone(), &scene, margin).expect("world");
        assert_eq!(world.in_collision(&Config::ZERO), hit, "margin {margin}");
    }
    assert!(CollisionWorld::new(arm.clone(), &scene, -0.1).is_err());
    assert!(CollisionWorld::new(arm, &scene, f64::NAN).is_err());
}

#[test]
fn folding_the_elbow_fully_brings_the_hand_to_the_shoulder() {
    let arm = Arm::wam();
    let pose = |q4: f64| arm.pose(&q([0.0, 0.0, 0.0, q4, 0.0, 0.0, 0.0]));
    assert!(!arm.self_collision(&pose(0.0), 0.0));
    assert!(!arm.self_collision(&pose(2.5), 0.0));
    assert!(arm.self_collision(&pose(3.1), 0.0));
    let (d, pair) = arm.self_distance(&pose(3.1));
    assert!(d < 0.0);
    let (i, j) = arm.self_pairs()[pair.expect("pairs")];
    assert_eq!(
        (arm.capsules()[i].name, arm.capsules()[j].name),
        ("base", "hand")
    );
}

#[test]
fn the_table_blocks_reaching_through_it() {
    // Arm horizontal (q2 = pi/2) at shoulder height is clear of a table 0.3 m below; the
    // arm pointing down (q2 = 2.0 rad, about 115 degrees from vertical) into the table is not.
    let world = CollisionWorld::new(Arm::wam(), &scene_with(vec![]), 0.0).expect("world");
    let level = q([0.0, std::f64::consts::FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0]);
    let down = q([0.0, 2.0, 0.0, 0.0, 0.0, 0.0, 0.0]);
    assert!(!world.in_collision(&level));
    assert!(world.in_collision(&down));
    let cl = world.clearance(&world.arm().pose(&down));
    assert_eq!(cl.object, Some(ObjectId::Table));
    assert!(!world.motion_free(&level, &down, 0.01));
    assert!(!world.motion_free_certified(&level, &down, 1e-4));
    let higher = q([0.5, 1.2, 0.0, 0.3, 0.0, 0.0, 0.0]);
    assert!(world.motion_free(&level, &higher, 0.01));
    assert!(world.motion_free_certified(&level, &higher, 1e-4));
    assert!(!world.motion_free(&level, &higher, 0.0));
    assert!(!world.motion_free(&level, &higher, f64::NAN));
}

#[test]
fn buffers_that_are_too_small_are_errors() {
    let world = CollisionWorld::new(Arm::wam(), &scene_with(vec![]), 0.0).expect("world");
    let pose = world.arm().pose(&Config::ZERO);
    assert!(world.object_distances(&pose, &mut [0.0; 1]).is_err());
    assert!(
        world
            .capsule_object_distances(&pose, &mut [0.0; 3])
            .is_err()
    );
    assert!(world.arm().self_distances(&pose, &mut [0.0; 2]).is_err());
}

/// Both outcomes occur on random short segments of the cluttered scene (so the property
/// above is not vacuous), and the certified check agrees with the fine discrete one on most
/// free segments (it gives up only within 0.1 mm of contact).
#[test]
fn certified_and_discrete_checks_mostly_agree() {
    use rand::{Rng, SeedableRng};
    let world = CollisionWorld::new(Arm::wam(), cluttered(), 0.0).expect("world");
    let limits = *world.arm().limits();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
    let (mut free, mut blocked, mut certified) = (0u32, 0u32, 0u32);
    while free + blocked < 100 {
        let a = limits.sample(&mut rng);
        if world.in_collision(&a) {
            continue;
        }
        let mut bq = *a.as_array();
        for v in &mut bq {
            *v += rng.random_range(-1.5..1.5);
        }
        let b = limits.clamp(&q(bq));
        if world.in_collision(&b) {
            continue;
        }
        if world.motion_free(&a, &b, 0.01) {
            free += 1;
            certified += u32::from(world.motion_free_certified(&a, &b, 1e-4));
        } else {
            blocked += 1;
            assert!(!world.motion_free_certified(&a, &b, 1e-4));
        }
    }
    assert!(free > 30 && blocked >= 3, "free {free} blocked {blocked}");
    assert!(
        f64::from(certified) >= 0.95 * f64::from(free),
        "certified {certified} of {free}"
    );
}
