//! The roadmap: build (determinism, validity, nearest neighbours), the cache file, per-scene
//! lazy validity, start/goal links, projection of a demonstration, shortcut smoothing.

mod common;
mod graph_common;

use std::collections::HashSet;
use std::sync::{Arc, OnceLock};

use domains_wam::projection::{ProjectionParams, project};
use domains_wam::roadmap::{CacheStatus, Roadmap, RoadmapParams, table_envelope};
use domains_wam::roadmap_scene::{SceneRoadmap, SceneRoadmapParams};
use domains_wam::roadmap_smooth::{shortcut, to_trajectory};
use domains_wam::{Arm, Config, Error, SceneParams, Task, Trajectory};
use graph_common::{TEST_RESOLUTION, local_params, local_roadmap, scene, scene_graph};
use ioc_core::{StateSpace, Successors, Transition};

/// The shared test roadmap (220 nodes around one scene), built once per test binary.
fn small() -> (Arc<Roadmap>, domains_wam::Scene) {
    static F: OnceLock<(Arc<Roadmap>, domains_wam::Scene)> = OnceLock::new();
    F.get_or_init(|| {
        let s = scene(Task::ApproachRight, 11, 4);
        (local_roadmap(&[&s], 220, 5, 0.6), s)
    })
    .clone()
}

/// Whether a segment is free in `world` at the test resolution: certified by the continuous
/// check (which implies every discrete pose is free), else by the discrete check itself.
fn free(world: &domains_wam::CollisionWorld, a: &Config, b: &Config) -> bool {
    world.motion_free_certified(a, b, 1e-4) || world.motion_free(a, b, TEST_RESOLUTION)
}

#[test]
fn build_is_deterministic_and_every_node_and_edge_is_free() {
    let (a, s) = small();
    let b = local_roadmap(&[&s], 220, 5, 0.6);
    assert_eq!(a.nodes(), b.nodes());
    for v in 0..a.len() as u32 {
        assert_eq!(a.neighbours(v), b.neighbours(v));
        assert_eq!(a.pair_ids(v), b.pair_ids(v));
    }
    let arm = Arm::wam();
    let env = a.envelope_world(&arm).expect("envelope");
    let (lo, hi) = a.params().sample_box.expect("box");
    for (i, q) in a.nodes().iter().enumerate() {
        assert!(!env.in_collision(q), "node {i} collides");
        for j in 0..7 {
            assert!(q.get(j) >= lo[j] && q.get(j) <= hi[j]);
        }
    }
    let mut longest = 0.0f64;
    for v in 0..a.len() as u32 {
        assert!(a.neighbours(v).len() <= 15);
        for &u in a.neighbours(v) {
            assert_ne!(u, v);
            // Every fourth row is re-checked (debug builds are slow).
            if v % 4 == 0 {
                assert!(
                    free(&env, a.node(v), a.node(u)),
                    "edge {v} -> {u} is blocked"
                );
            }
            longest = longest.max(a.node(v).distance(a.node(u)));
        }
    }
    assert!((longest - a.max_edge_length()).abs() < 1e-12);
    assert!(a.max_degree() <= 15 && a.num_pairs() <= a.num_edges());
}

#[test]
fn edges_are_the_nearest_neighbours_and_pairs_are_shared() {
    let (r, _) = small();
    let arm = Arm::wam();
    let env = r.envelope_world(&arm).expect("envelope");
    let n = r.len();
    for v in (0..n as u32).step_by(7) {
        // Brute force: the 15 nearest other nodes.
        let mut d: Vec<(f64, u32)> = (0..n as u32)
            .filter(|&u| u != v)
            .map(|u| (r.node(v).distance(r.node(u)), u))
            .collect();
        d.sort_by(|a, b| a.0.total_cmp(&b.0));
        let knn: Vec<u32> = d[..15].iter().map(|x| x.1).collect();
        // Kept edges are those of the 15 that are free, in distance order.
        let kept: Vec<u32> = knn
            .iter()
            .copied()
            .filter(|&u| free(&env, r.node(v), r.node(u)))
            .collect();
        assert_eq!(r.neighbours(v), kept.as_slice(), "node {v}");
        // The tree query agrees with brute force.
        let q: Vec<u32> = r.nearest(r.node(v), 16).iter().map(|x| x.0).collect();
        assert_eq!(q[0], v);
        assert_eq!(&q[1..], knn.as_slice());
    }
    // A pair id is shared by both directions and by nothing else.
    let mut owner = std::collections::HashMap::new();
    for v in 0..n as u32 {
        for (&u, &p) in r.neighbours(v).iter().zip(r.pair_ids(v)) {
            let key = (v.min(u), v.max(u));
            let prev = owner.insert(p, key);
            assert!(prev.is_none() || prev == Some(key), "pair {p} reused");
        }
    }
    assert_eq!(owner.len(), r.num_pairs());
    // Predecessors invert the rows.
    for u in 0..n as u32 {
        for &v in r.predecessors(u) {
            assert!(r.neighbours(v).contains(&u));
        }
    }
    let total: usize = (0..n as u32).map(|u| r.predecessors(u).len()).sum();
    assert_eq!(total, r.num_edges());
}

#[test]
fn cache_round_trips_and_stale_or_corrupt_files_are_rebuilt() {
    let s = scene(Task::ApproachLeft, 3, 2);
    let dir = common::temp_dir("roadmap-cache");
    let path = dir.join("roadmap.postcard");
    let arm = Arm::wam();
    let params = local_params(&[&s], 60, 9, 0.5).validate().expect("params");
    let (built, status) = Roadmap::load_or_build(&path, &arm, &params).expect("build");
    assert_eq!(
        status,
        CacheStatus::Built {
            reason: "missing".into()
        }
    );
    let (loaded, status) = Roadmap::load_or_build(&path, &arm, &params).expect("load");
    assert_eq!(status, CacheStatus::Loaded);
    assert_eq!(built.nodes(), loaded.nodes());
    for v in 0..built.len() as u32 {
        assert_eq!(built.neighbours(v), loaded.neighbours(v));
        assert_eq!(built.pair_ids(v), loaded.pair_ids(v));
    }
    assert_eq!(built.stats(), loaded.stats());
    // Only the cache is left: the temporary file was renamed.
    let files: Vec<_> = std::fs::read_dir(&dir).expect("dir").collect();
    assert_eq!(files.len(), 1);

    // Another seed: stale, rebuilt, and the new file serves the new parameters.
    let other = local_params(&[&s], 60, 10, 0.5).validate().expect("params");
    match Roadmap::load(&path, &arm, &other) {
        Err(Error::Layout { what, .. }) => assert!(what.starts_with("stale"), "{what}"),
        other => panic!("expected a stale cache, got {other:?}"),
    }
    let (_, status) = Roadmap::load_or_build(&path, &arm, &other).expect("rebuild");
    assert!(matches!(status, CacheStatus::Built { reason } if reason.starts_with("stale")));
    assert!(matches!(
        Roadmap::load_or_build(&path, &arm, &other),
        Ok((_, CacheStatus::Loaded))
    ));
    // Another arm model is stale too.
    let mut caps = domains_wam::WAM_CAPSULES;
    caps[5].radius = 0.07;
    let fat = Arm::new(
        domains_wam::WAM_DH,
        *arm.limits(),
        &caps,
        &domains_wam::WAM_SELF_PAIRS,
    )
    .expect("arm");
    assert!(matches!(
        Roadmap::load(&path, &fat, &other),
        Err(Error::Layout { what, .. }) if what.contains("arm")
    ));
    // A truncated file is unreadable, and rebuilt.
    let bytes = std::fs::read(&path).expect("read");
    std::fs::write(&path, &bytes[..bytes.len() / 2]).expect("write");
    assert!(matches!(
        Roadmap::load(&path, &arm, &other),
        Err(Error::Layout { what, .. }) if what.starts_with("unreadable")
    ));
    let (_, status) = Roadmap::load_or_build(&path, &arm, &other).expect("rebuild");
    assert!(matches!(status, CacheStatus::Built { reason } if reason.starts_with("unreadable")));
    std::fs::write(&path, b"not a roadmap").expect("write");
    assert!(Roadmap::load(&path, &arm, &other).is_err());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn parameters_are_validated() {
    let bad = [
        RoadmapParams {
            neighbours: 0,
            ..RoadmapParams::default()
        },
        RoadmapParams {
            num_nodes: 10,
            ..RoadmapParams::default()
        },
        RoadmapParams {
            edge_resolution: 0.0,
            ..RoadmapParams::default()
        },
        RoadmapParams {
            margin: f64::NAN,
            ..RoadmapParams::default()
        },
        RoadmapParams {
            sample_box: Some(([0.0; 7], [0.0; 7])),
            ..RoadmapParams::default()
        },
    ];
    for p in bad {
        assert!(
            matches!(p.clone().validate(), Err(Error::InvalidParameter { .. })),
            "{p:?}"
        );
    }
    // A sample box outside the limits is refused by the build.
    let p = RoadmapParams {
        num_nodes: 100,
        sample_box: Some(([-9.0; 7], [9.0; 7])),
        ..RoadmapParams::default()
    }
    .validate()
    .expect("finite box");
    assert!(matches!(
        Roadmap::build(&Arm::wam(), &p),
        Err(Error::InvalidParameter {
            name: "sample_box",
            ..
        })
    ));
    // The envelope contains every table the generator draws.
    let env = table_envelope(&SceneParams::default()).obb().expect("obb");
    for seed in 0..4 {
        let t = scene(Task::ApproachLeft, seed, 1).table;
        for dz in [-1.0, 1.0] {
            let top = nalgebra::Vector3::new(
                t.center[0],
                t.center[1],
                t.center[2] + dz * t.half_extents[2],
            );
            assert!(env.point_signed_distance(&top) <= 1e-12);
        }
    }
}

#[test]
fn scene_checks_are_lazy_memoised_and_agree_with_full_checks() {
    let (r, s) = small();
    let arm = Arm::wam();
    let g = scene_graph(&r, &s);
    assert_eq!(g.stats().pair_checks, 0);
    let world = g.world();
    let mut out: Vec<Transition<u32>> = Vec::new();
    let v = g.start_links()[0];
    g.successors(&v, &mut out);
    let after_one = g.stats();
    // Only v's row was touched: at most one check per neighbour.
    assert!(after_one.pair_checks as usize <= r.neighbours(v).len());
    assert!(after_one.node_checks as usize <= r.neighbours(v).len() + 2 * 256);
    out.clear();
    g.successors(&v, &mut out);
    assert_eq!(g.stats().pair_checks, after_one.pair_checks, "memoised");
    // Every edge the scene keeps is free in the whole scene at the resolution; every edge it
    // drops collides with a box (node or segment).
    let boxes_only = {
        let mut objects = vec![s.target.obb().expect("obb")];
        objects.extend(s.obstacles.iter().map(|b| b.obb().expect("obb")));
        domains_wam::CollisionWorld::from_objects(arm.clone(), objects, 0.0).expect("world")
    };
    let mut kept = 0;
    let mut dropped = 0;
    // Every third row (debug builds are slow); blocked nodes are all checked.
    for v in 0..r.len() as u32 {
        if g.node_free(v) && v % 3 != 0 {
            continue;
        }
        if !g.node_free(v) {
            assert!(boxes_only.in_collision(r.node(v)) || world.in_collision(r.node(v)));
            continue;
        }
        assert!(!world.in_collision(r.node(v)), "node {v}");
        out.clear();
        g.successors(&v, &mut out);
        let next: HashSet<u32> = out.iter().map(|t| t.next).collect();
        for (a, &u) in r.neighbours(v).iter().enumerate() {
            assert_eq!(g.target(v, a as u32), Some(u));
            if next.contains(&u) {
                kept += 1;
                assert!(free(world, r.node(v), r.node(u)));
                assert!(g.edge_free(v, a as u32));
            } else {
                dropped += 1;
                let blocked_node = boxes_only.in_collision(r.node(u));
                let blocked_seg = !free(&boxes_only, r.node(v), r.node(u));
                assert!(
                    blocked_node || blocked_seg,
                    "edge {v} -> {u} dropped while free"
                );
            }
        }
    }
    assert!(kept > 0);
    println!("kept {kept}, dropped {dropped}, {:?}", g.stats());
    assert!(g.is_goal(&g.goal_state()) && !g.is_goal(&g.start_state()));
    out.clear();
    g.successors(&g.goal_state(), &mut out);
    assert!(out.is_empty(), "the goal is terminal");
}

#[test]
fn start_and_goal_link_to_their_nearest_connectable_nodes() {
    let (r, s) = small();
    let arm = Arm::wam();
    let params = SceneRoadmapParams {
        connect: 6,
        connect_candidates: 40,
    };
    let g = SceneRoadmap::new(r.clone(), &arm, &s, &params).expect("graph");
    let world = g.world();
    for (q, links) in [
        (&s.start, g.start_links().to_vec()),
        (&s.goal, g.goal_links().to_vec()),
    ] {
        assert!(!links.is_empty() && links.len() <= 6);
        let link_set: HashSet<u32> = links.iter().copied().collect();
        let farthest = links
            .iter()
            .map(|&v| r.node(v).distance(q))
            .fold(0.0, f64::max);
        for &v in &links {
            assert!(!world.in_collision(r.node(v)));
            assert!(free(world, q, r.node(v)));
        }
        // Nearer nodes that are not links cannot be connected.
        for (v, d) in r.nearest(q, 40) {
            if d < farthest && !link_set.contains(&v) {
                let ok = !world.in_collision(r.node(v)) && free(world, q, r.node(v));
                assert!(!ok, "node {v} at {d} should have been a link");
            }
        }
        assert!(g.max_edge_length() >= farthest);
    }
    // Start transitions are the links, in order; goal links lead to the goal.
    let mut out = Vec::new();
    g.successors(&g.start_state(), &mut out);
    let next: Vec<u32> = out.iter().map(|t| t.next).collect();
    assert_eq!(next, g.start_links());
    let v = g.goal_links()[0];
    out.clear();
    g.successors(&v, &mut out);
    assert_eq!(out.last().map(|t| t.next), Some(g.goal_state()));
    assert_eq!(
        out.last().map(|t| t.action as usize),
        Some(r.neighbours(v).len())
    );
    // A scene whose start collides is refused; a roadmap of another arm model too.
    let mut bad = s.clone();
    bad.obstacles.push(domains_wam::BoxShape {
        center: arm.pose(&s.start).ee_position().into(),
        half_extents: [0.05; 3],
        yaw: 0.0,
    });
    assert!(matches!(
        SceneRoadmap::new(r.clone(), &arm, &bad, &params),
        Err(Error::InvalidScene { .. })
    ));
    let mut caps = domains_wam::WAM_CAPSULES;
    caps[0].radius = 0.13;
    let other = Arm::new(
        domains_wam::WAM_DH,
        *arm.limits(),
        &caps,
        &domains_wam::WAM_SELF_PAIRS,
    )
    .expect("arm");
    assert!(matches!(
        SceneRoadmap::new(r, &other, &s, &params),
        Err(Error::Roadmap { .. })
    ));
}

/// Distance from `q` to the straight segment `[a, b]` in joint space.
fn to_line(q: &Config, a: &Config, b: &Config) -> f64 {
    let mut best = f64::INFINITY;
    for k in 0..=1000 {
        best = best.min(q.distance(&a.lerp(b, f64::from(k) / 1000.0)));
    }
    best
}

#[test]
fn projection_of_a_straight_demonstration_stays_near_it() {
    // A scene with one small obstacle, a dense roadmap around the start-goal segment.
    let s = scene(Task::ApproachLeft, 21, 1);
    let r = local_roadmap(&[&s], 400, 3, 0.35);
    let g = scene_graph(&r, &s);
    let demo = Trajectory::straight(&s.start, &s.goal, 40, 4.0).expect("straight");
    let p = project(
        &g,
        &demo,
        &ProjectionParams::default().validate().expect("params"),
    )
    .expect("projection");
    let path = &p.path;
    assert_eq!(path.states.first(), Some(&g.start_state()));
    assert_eq!(path.states.last(), Some(&g.goal_state()));
    // A valid path of the scene graph.
    let demo_states = ioc_core::Demonstration::from_states(&g, path.states.clone()).expect("path");
    demo_states.validate(&g).expect("valid");
    assert_eq!(demo_states.actions, path.actions);
    // The bound: every node of the projection is within the roadmap's coverage of the line —
    // the largest distance from a point of the line to its nearest scene-free node — plus half
    // the longest edge. (A node farther than that is beaten by a nearer node on the way.)
    let coverage = (0..=100)
        .map(|k| {
            let q = s.start.lerp(&s.goal, f64::from(k) / 100.0);
            r.nearest(&q, 50)
                .into_iter()
                .find(|&(v, _)| g.node_free(v))
                .map_or(f64::INFINITY, |(_, d)| d)
        })
        .fold(0.0, f64::max);
    let bound = coverage + 0.5 * r.max_edge_length();
    let configs = path.configs(&g).expect("configs");
    for (q, dev) in configs.iter().zip(&p.deviations) {
        let d = to_line(q, &s.start, &s.goal);
        assert!((d - dev).abs() < 1e-3, "deviation {dev} vs {d}");
        assert!(d <= bound, "node {d} rad off the line (bound {bound})");
    }
    println!(
        "projection: {} states, max deviation {:.3}, mean {:.3}, coverage {coverage:.3}, bound {bound:.3}",
        path.states.len(),
        p.max_deviation(),
        p.mean_deviation()
    );
    // Following the demonstration beats ignoring it: the shortest path (large gamma) deviates
    // at least as much on average.
    let far = project(
        &g,
        &demo,
        &ProjectionParams {
            gamma: 1e6,
            ..ProjectionParams::default()
        }
        .validate()
        .expect("params"),
    )
    .expect("shortest");
    assert!(p.mean_deviation() <= far.mean_deviation() + 1e-9);
    assert!(
        ProjectionParams {
            gamma: -1.0,
            ..ProjectionParams::default()
        }
        .validate()
        .is_err()
    );
}

#[test]
fn shortcuts_keep_the_path_free_and_never_longer() {
    let (r, s) = small();
    let g = scene_graph(&r, &s);
    let demo = Trajectory::straight(&s.start, &s.goal, 30, 3.0).expect("straight");
    let p = project(
        &g,
        &demo,
        &ProjectionParams::default().validate().expect("params"),
    )
    .expect("projection");
    let path = p.path.configs(&g).expect("configs");
    let smooth = shortcut(g.world(), &path, TEST_RESOLUTION);
    assert_eq!(smooth.first(), path.first());
    assert_eq!(smooth.last(), path.last());
    assert!(smooth.len() <= path.len());
    let length = |p: &[Config]| p.windows(2).map(|w| w[0].distance(&w[1])).sum::<f64>();
    assert!(length(&smooth) <= length(&path) + 1e-9);
    for w in smooth.windows(2) {
        assert!(free(g.world(), &w[0], &w[1]));
    }
    // A subsequence of the input.
    let mut it = path.iter();
    assert!(smooth.iter().all(|q| it.any(|p| p == q)));
    // As a trajectory: samples at most 0.05 rad apart, times increasing, collision-free by the
    // task metric.
    let traj = to_trajectory(&smooth, 0.05, 1.0).expect("trajectory");
    for w in traj.configs().windows(2) {
        assert!(w[0].distance(&w[1]) <= 0.05 + 1e-12);
    }
    let eval = domains_wam::TaskEvaluator::new(
        Arm::wam(),
        &s,
        &domains_wam::TaskParams {
            collision_resolution: TEST_RESOLUTION,
            ..domains_wam::TaskParams::default()
        }
        .validate()
        .expect("params"),
    )
    .expect("evaluator");
    assert!(eval.collision(&traj).collision_free);
    assert!(to_trajectory(&smooth[..1], 0.05, 1.0).is_err());
    assert!(to_trajectory(&smooth, 0.0, 1.0).is_err());
}
