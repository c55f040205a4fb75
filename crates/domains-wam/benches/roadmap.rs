//! Criterion benchmarks of the roadmap and graph IOC on the thesis-size roadmap:
//! `cargo bench -p domains-wam --bench roadmap`.
//!
//! The 210,000-node roadmap is loaded from `target/wam-roadmap-210k.postcard` (built and
//! written there first if missing, about half a minute). On a generated Approach-Right scene:
//! - `roadmap/reload_210k`: reading the cache (postcard) and rebuilding the k-d tree;
//! - `scene/connect`: joining the scene (start and goal links);
//! - `scene/bounds`: the heuristic's per-scene tables (breadth-first search, every node's
//!   destination terms, the path-mass sweeps over the whole roadmap);
//! - `projection/straight`: projecting a straight-line demonstration (eq. 7.2) on a fresh
//!   scene graph (lazy checks included);
//! - `softstar/cold`: `SoftStar` (eps = 0.1) on a fresh process — bounds, lazy checks and
//!   features included;
//! - `softstar/warm`: `SoftStar` again on a process whose memos and bounds are filled;
//! - `astar/warm`: the most likely path on the warm process.

use std::hint::black_box;
use std::path::Path;
use std::sync::Arc;

use criterion::{BatchSize, Criterion, criterion_group, criterion_main};
use domains_wam::ioc::{WamProcess, feature_table, most_likely_path, theta_lower_bounds};
use domains_wam::projection::{ProjectionParams, project};
use domains_wam::roadmap::{Roadmap, RoadmapParams};
use domains_wam::roadmap_scene::{SceneRoadmap, SceneRoadmapParams};
use domains_wam::{Arm, Scene, SceneParams, Task, Trajectory, generate_scene};
use softstar::SoftStarParams;

const CACHE: &str = concat!(
    env!("CARGO_MANIFEST_DIR"),
    "/../../target/wam-roadmap-210k.postcard"
);

fn weights(floor: f64) -> Vec<f64> {
    let names: Vec<&str> = feature_table().iter().map(|f| f.name.as_str()).collect();
    let at = |name: &str| names.iter().position(|n| *n == name).unwrap_or(0);
    let mut w = theta_lower_bounds(floor);
    w[0] = floor + 1.0;
    w[1] = 4.0;
    w[at("obstacle_proximity_max")] = 4.0;
    w[at("table_proximity_mean")] = 2.0;
    w[at("left_near")] = 1.5;
    w
}

fn setup() -> (Arm, Arc<Roadmap>, Scene) {
    let arm = Arm::wam();
    let params = RoadmapParams::default().validate().expect("params");
    let (roadmap, _) =
        Roadmap::load_or_build(Path::new(CACHE), &arm, &params).expect("roadmap cache");
    let scene = generate_scene(
        &arm,
        Task::ApproachRight,
        &SceneParams::default().validate().expect("params"),
        1,
    )
    .expect("scene");
    (arm, Arc::new(roadmap), scene)
}

fn graph(arm: &Arm, roadmap: &Arc<Roadmap>, scene: &Scene) -> SceneRoadmap {
    SceneRoadmap::new(roadmap.clone(), arm, scene, &SceneRoadmapParams::default()).expect("graph")
}

fn bench_roadmap(c: &mut Criterion) {
    let (arm, roadmap, scene) = setup();
    let params = RoadmapParams::default().validate().expect("params");
    let mut group = c.benchmark_group("roadmap");
    group.sample_size(10);
    group.bench_function("reload_210k", |b| {
        b.iter(|| black_box(Roadmap::load(Path::new(CACHE), &arm, &params).expect("load")));
    });
    group.finish();

    let mut group = c.benchmark_group("scene");
    group.sample_size(10);
    group.bench_function("connect", |b| {
        b.iter(|| black_box(graph(&arm, &roadmap, &scene)));
    });
    group.bench_function("bounds", |b| {
        b.iter_batched(
            || WamProcess::new(graph(&arm, &roadmap, &scene)),
            |p| black_box(p.scene_bounds().sweeps()),
            BatchSize::LargeInput,
        );
    });
    group.finish();

    let demo = Trajectory::straight(&scene.start, &scene.goal, 60, 6.0).expect("demo");
    let pp = ProjectionParams::default().validate().expect("params");
    let mut group = c.benchmark_group("projection");
    group.sample_size(10);
    group.bench_function("straight", |b| {
        b.iter_batched(
            || graph(&arm, &roadmap, &scene),
            |g| black_box(project(&g, &demo, &pp).expect("projection").path.cost),
            BatchSize::LargeInput,
        );
    });
    group.finish();

    let engine = SoftStarParams::new(0.1).validate().expect("engine");
    let warm = WamProcess::new(graph(&arm, &roadmap, &scene));
    let theta = weights(warm.floor());
    let mut group = c.benchmark_group("softstar");
    group.sample_size(10);
    group.bench_function("cold", |b| {
        b.iter_batched(
            || WamProcess::new(graph(&arm, &roadmap, &scene)),
            |p| black_box(engine.run(&p, &theta).expect("softstar").log_partition),
            BatchSize::LargeInput,
        );
    });
    engine.run(&warm, &theta).expect("warm-up");
    group.bench_function("warm", |b| {
        b.iter(|| black_box(engine.run(&warm, &theta).expect("softstar").log_partition));
    });
    group.finish();

    let mut group = c.benchmark_group("astar");
    group.sample_size(10);
    group.bench_function("warm", |b| {
        b.iter(|| black_box(most_likely_path(&warm, &theta, None).expect("path").cost));
    });
    group.finish();
}

criterion_group!(benches, bench_roadmap);
criterion_main!(benches);
