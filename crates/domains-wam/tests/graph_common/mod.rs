//! Shared fixtures of the roadmap and IOC tests: generated scenes and small roadmaps sampled
//! around them (dense enough to connect start and goal with a few hundred nodes; the edge
//! resolution is 5 cm to keep debug builds fast — the 210,000-node roadmap at 1 cm is measured
//! by the `roadmap_build` example and the `roadmap` bench).
#![allow(dead_code)]

use std::sync::Arc;

use domains_wam::roadmap::{Roadmap, RoadmapParams};
use domains_wam::roadmap_scene::{SceneRoadmap, SceneRoadmapParams};
use domains_wam::{Arm, DOF, Scene, SceneParams, Task, generate_scene};

/// Edge resolution of the test roadmaps (metres of arm motion).
pub const TEST_RESOLUTION: f64 = 0.05;

/// A generated scene with at most `max_obstacles` boxes.
pub fn scene(task: Task, seed: u64, max_obstacles: usize) -> Scene {
    let params = SceneParams {
        min_obstacles: 1.min(max_obstacles),
        max_obstacles,
        ..SceneParams::default()
    }
    .validate()
    .expect("valid scene params");
    generate_scene(&Arm::wam(), task, &params, seed).expect("scene")
}

/// Parameters of a roadmap of `nodes` nodes sampled in the box spanned by `scenes`' start and
/// goal configurations, padded by `pad` radians and clipped to the joint limits.
pub fn local_params(scenes: &[&Scene], nodes: usize, seed: u64, pad: f64) -> RoadmapParams {
    let arm = Arm::wam();
    let (al, au) = (arm.limits().lower(), arm.limits().upper());
    let mut lo = [f64::INFINITY; DOF];
    let mut hi = [f64::NEG_INFINITY; DOF];
    for s in scenes {
        for q in [&s.start, &s.goal] {
            for i in 0..DOF {
                lo[i] = lo[i].min(q.get(i));
                hi[i] = hi[i].max(q.get(i));
            }
        }
    }
    for i in 0..DOF {
        lo[i] = (lo[i] - pad).max(al[i]);
        hi[i] = (hi[i] + pad).min(au[i]);
    }
    RoadmapParams {
        num_nodes: nodes,
        seed,
        edge_resolution: TEST_RESOLUTION,
        sample_box: Some((lo, hi)),
        ..RoadmapParams::default()
    }
}

/// A small roadmap around `scenes`.
pub fn local_roadmap(scenes: &[&Scene], nodes: usize, seed: u64, pad: f64) -> Arc<Roadmap> {
    let params = local_params(scenes, nodes, seed, pad)
        .validate()
        .expect("valid roadmap params");
    Arc::new(Roadmap::build(&Arm::wam(), &params).expect("roadmap"))
}

/// `scene` joined to `roadmap` with default links.
pub fn scene_graph(roadmap: &Arc<Roadmap>, scene: &Scene) -> SceneRoadmap {
    SceneRoadmap::new(
        roadmap.clone(),
        &Arm::wam(),
        scene,
        &SceneRoadmapParams::default(),
    )
    .expect("scene graph")
}
