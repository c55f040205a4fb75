//! Graph-based MaxEnt IOC on the thesis-size roadmap, end to end, with timings.
//!
//! `cargo run --release -p domains-wam --example roadmap_ioc -- [CACHE] [EPSILON]`
//! (defaults: `target/wam-roadmap-210k.postcard`, 0.1 nats).
//!
//! 1. Loads (or builds) the 210,000-node roadmap.
//! 2. Per task, generates training and held-out scenes, joins each to the roadmap and
//!    projects a straight-line demonstration (eq. 7.2) to time the projection.
//! 3. Demonstrations: the least-cost graph paths under hidden weights (a simulated
//!    demonstrator that prefers few, short transitions away from obstacles and the table, and
//!    — per task — the right side, the left side, or a level hand).
//! 4. Learns with ioc-core's learner (L2 0.05) and `SoftStar` (tolerance EPSILON), timing
//!    every epoch, then reports on the held-out scenes: `SoftStar` inference time (first,
//!    cold, and warm), the learned most likely path and whether it is collision-free after
//!    shortcut smoothing.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use domains_wam::ioc::{
    NUM_FEATURES, WamProcess, feature_table, floor_for, most_likely_path, theta_lower_bounds,
};
use domains_wam::projection::{ProjectionParams, project};
use domains_wam::roadmap::{Roadmap, RoadmapParams};
use domains_wam::roadmap_scene::{SceneRoadmap, SceneRoadmapParams};
use domains_wam::roadmap_smooth::{shortcut, to_trajectory};
use domains_wam::{
    Arm, Reference, SceneParams, Task, TaskEvaluator, TaskParams, Trajectory, ValidSceneParams,
    ValidTaskParams, generate_scene,
};
use ioc_core::InferenceEngine;
use ioc_core::learner::{Example, LearnerParams, ThetaBox};
use softstar::{SoftStar, SoftStarParams};

fn hidden_weights(task: Task, floor: f64) -> Vec<f64> {
    let names: Vec<&str> = feature_table().iter().map(|f| f.name.as_str()).collect();
    let at = |name: &str| names.iter().position(|n| *n == name).unwrap_or(0);
    let mut w = theta_lower_bounds(floor);
    w[0] = floor + 1.0;
    w[1] = 4.0;
    w[at("obstacle_proximity_max")] = 4.0;
    w[at("table_proximity_mean")] = 2.0;
    match task {
        Task::ApproachRight => w[at("left_near")] = 1.5,
        Task::ApproachLeft => w[at("right_near")] = 1.5,
        Task::CanMoving => w[at("tilt_max")] = 6.0,
    }
    w
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "target/wam-roadmap-210k.postcard".into()),
    );
    let epsilon: f64 = args.next().map_or(Ok(0.1), |s| s.parse())?;
    let arm = Arm::wam();
    let t = Instant::now();
    let (roadmap, status) =
        Roadmap::load_or_build(&path, &arm, &RoadmapParams::default().validate()?)?;
    println!(
        "roadmap: {status:?} in {:.2} s, {} nodes, {} edges",
        t.elapsed().as_secs_f64(),
        roadmap.len(),
        roadmap.num_edges()
    );
    let roadmap = Arc::new(roadmap);
    let scene_params = SceneParams::default().validate()?;
    let engine = SoftStarParams::new(epsilon).validate()?;
    let task_params = TaskParams::default().validate()?;
    for task in Task::ALL {
        run_task(&arm, &roadmap, task, &scene_params, &engine, &task_params)?;
    }
    Ok(())
}

/// Steps 2-4 for one task.
fn run_task(
    arm: &Arm,
    roadmap: &Arc<Roadmap>,
    task: Task,
    scene_params: &ValidSceneParams,
    engine: &SoftStar,
    task_params: &ValidTaskParams,
) -> Result<(), Box<dyn std::error::Error>> {
    {
        let arm = arm.clone();
        println!("\n== {task:?} ==");
        let mut graphs: Vec<SceneRoadmap> = Vec::new();
        for seed in 0..6u64 {
            let scene = generate_scene(&arm, task, scene_params, 100 + seed)?;
            let t = Instant::now();
            let g = SceneRoadmap::new(
                roadmap.clone(),
                &arm,
                &scene,
                &SceneRoadmapParams::default(),
            )?;
            let connect = t.elapsed().as_secs_f64();
            let demo = Trajectory::straight(&scene.start, &scene.goal, 60, 6.0)?;
            let t = Instant::now();
            let p = project(&g, &demo, &ProjectionParams::default().validate()?)?;
            println!(
                "scene {seed}: connect {connect:.3} s; projection {:.3} s, {} states, deviation max {:.2} mean {:.2} rad",
                t.elapsed().as_secs_f64(),
                p.path.states.len(),
                p.max_deviation(),
                p.mean_deviation()
            );
            graphs.push(g);
        }
        let floor = graphs
            .iter()
            .map(|g| floor_for(g.max_out_degree(), 0.5))
            .fold(0.0, f64::max);
        let processes: Vec<WamProcess> = graphs
            .into_iter()
            .map(|g| WamProcess::with_floor(g, floor))
            .collect();
        let (train, test) = processes.split_at(4);
        let hidden = hidden_weights(task, floor);
        let mut examples = Vec::new();
        for p in train {
            let t = Instant::now();
            let path = most_likely_path(p, &hidden, None)?;
            println!(
                "demonstration: {} states, A* {:.3} s",
                path.states.len(),
                t.elapsed().as_secs_f64()
            );
            examples.push(Example::new(p, path.demonstration())?);
        }
        // Least-cost demonstrations are separable (their likelihood tends to 1 as the weights
        // grow without bound), so an L2 penalty keeps the weights — and the inference — finite.
        let learner = LearnerParams::new()
            .epochs(6)
            .batch_size(4)
            .step_size(0.3)
            .l2(0.05)
            .theta_box(ThetaBox::PerCoordinate {
                lower: theta_lower_bounds(floor),
                upper: vec![f64::INFINITY; NUM_FEATURES],
            })
            .validate()?;
        let t = Instant::now();
        let model = learner.fit(&examples, engine, &theta_lower_bounds(floor))?;
        let epochs: Vec<String> = model
            .history
            .iter()
            .map(|e| format!("{:.2} ({:.2} s)", e.mean_train_log_loss, e.seconds))
            .collect();
        let norm = model.theta.iter().map(|x| x * x).sum::<f64>().sqrt();
        println!(
            "learning: {:.1} s; log-loss (epoch seconds): {}; |theta| {norm:.2}",
            t.elapsed().as_secs_f64(),
            epochs.join(", ")
        );
        for p in test {
            held_out(&arm, p, &model.theta, engine, task_params)?;
        }
    }
    Ok(())
}

/// Inference (cold, then warm), the most likely path, smoothing and the task metrics on one
/// held-out scene.
fn held_out(
    arm: &Arm,
    p: &WamProcess,
    theta: &[f64],
    engine: &SoftStar,
    task_params: &ValidTaskParams,
) -> Result<(), Box<dyn std::error::Error>> {
    // The first inference on a held-out scene pays for its bounds, checks and features; the
    // second is warm.
    let mut times = Vec::new();
    let mut last = None;
    for _ in 0..2 {
        let t = Instant::now();
        let inf = engine.infer(p, theta)?;
        times.push(t.elapsed().as_secs_f64());
        last = Some(inf);
    }
    let inf = last.ok_or("no inference")?;
    let path = most_likely_path(p, theta, None)?;
    let configs = path.configs(p.graph())?;
    let smooth = shortcut(p.graph().world(), &configs, p.graph().resolution());
    let traj = to_trajectory(&smooth, 0.05, 1.0)?;
    let eval = TaskEvaluator::new(arm.clone(), p.graph().scene(), task_params)?;
    let e = eval.evaluate(&traj, Reference::Fixed);
    println!(
        "held-out: SoftStar cold {:.3} s, warm {:.3} s, ln Z {:.2} ± {:.1e}, {} expanded; \
         path {} states -> {} waypoints, collision-free {}, completes task {} ({:?})",
        times[0],
        times[1],
        inf.log_partition,
        inf.bound,
        inf.expanded,
        path.states.len(),
        smooth.len(),
        e.collision.collision_free,
        e.completes_task,
        e.score
    );
    Ok(())
}
