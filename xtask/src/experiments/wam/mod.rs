//! The WAM experiment (thesis ch. 7, Table 7.I and the waypoint-LQR ablation): graph-based
//! MaxEnt IOC with `SoftStar` on a 210,000-node roadmap gives each scene a most likely path;
//! waypoint-guided inverse LQR turns it into continuous trajectories; both are judged by the
//! task metrics on held-out demonstration scenes and on random scenes. Data: the seeded
//! simulated demonstrators of `domains-wam` (the thesis's recordings are not public), or a
//! user's recorded demonstrations (`--wam DIR`). See `docs/wam-experiment.md` for every choice.

mod figure;
mod report;
mod trial;

use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{Context as _, Result, bail};
use domains_wam::demonstrator::{DatasetParams, MANIFEST_FILE, generate_dataset, load_dataset};
use domains_wam::ioc::heuristic::DEFAULT_FLOOR_MARGIN;
use domains_wam::ioc::{WamProcess, floor_for};
use domains_wam::projection::{Projection, ProjectionParams, project};
use domains_wam::roadmap::{CacheStatus, Roadmap, RoadmapParams};
use domains_wam::roadmap_scene::{SceneRoadmap, SceneRoadmapParams};
use domains_wam::{Arm, Demonstration, ProgressProfile, SceneParams, Task, load_demonstrations};
use rayon::prelude::*;
use serde::Serialize;

use super::{Context, Experiment, ExperimentReport};

use self::trial::TrialResult;

/// Seed of the splits, the learners, the random scenes and the trajectory samples.
const SEED: u64 = 20_170_707;

/// Sizes of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// Roadmap nodes (the thesis: 210,000 with 15-NN edges).
    pub roadmap_nodes: usize,
    /// Simulated demonstrations per user and task (the thesis: 16 from each of 4 users).
    pub demos_per_user: usize,
    /// Seeded trials (split, learning, random scenes; the thesis: 6).
    pub trials: usize,
    /// Share of each task's demonstrations used for training (the thesis: 70%).
    pub train_fraction: f64,
    /// Random scenes per trial and task (the thesis: 20).
    pub random_scenes: usize,
    /// Graph IOC: epochs, mini-batch size, step size and L2 weight of ioc-core's learner.
    pub epochs: usize,
    pub batch_size: usize,
    pub step_size: f64,
    pub l2: f64,
    /// `SoftStar`'s tolerance on `ln Z` (nats) during learning.
    pub epsilon: f64,
    /// `SoftStar`'s greedy dive during learning (at most this many expansions; the explored
    /// set then holds a complete path from the start). Inference runs to `epsilon`, without a
    /// pop budget (docs/wam-experiment.md: why there is none any more).
    pub dive_steps: usize,
    /// A* budgets: the most likely path is searched exactly for at most `exact_expansions`;
    /// beyond, weighted A* with `fallback_weight` (a path within that factor of the least
    /// cost) for at most `max_expansions`.
    pub exact_expansions: usize,
    pub fallback_weight: f64,
    pub max_expansions: usize,
    /// Waypoint LQR: steps per trajectory, waypoints per path, fitting iterations.
    pub lqr_steps: usize,
    pub lqr_waypoints: usize,
    pub lqr_iterations: usize,
    pub lqr_learning_rate: f64,
    /// Where the waypoint-LQR fit starts: `M`, `M_f`, `M_w` as multiples of the identity.
    pub lqr_initial_weights: [f64; 3],
    /// Where along a path the waypoint at phase `t / T` sits (the training demonstrations'
    /// mean progress profile, or uniform).
    pub lqr_progress: ProgressProfile,
    /// Continuous trajectories sampled per scene (each is judged by the metrics).
    pub lqr_samples: usize,
}

impl Plan {
    fn new(quick: bool) -> Self {
        let full = Self {
            roadmap_nodes: 210_000,
            demos_per_user: 16,
            trials: 6,
            train_fraction: 0.7,
            random_scenes: 20,
            epochs: 3,
            batch_size: 15,
            step_size: 0.1,
            l2: 0.05,
            epsilon: 0.1,
            dive_steps: 400,
            exact_expansions: 30_000,
            fallback_weight: 2.0,
            max_expansions: 400_000,
            lqr_steps: 50,
            lqr_waypoints: 10,
            lqr_iterations: 600,
            lqr_learning_rate: 5.0,
            lqr_initial_weights: [0.02, 1000.0, 100.0],
            lqr_progress: ProgressProfile::Demonstrated,
            lqr_samples: 5,
        };
        if quick {
            Self {
                roadmap_nodes: 20_000,
                demos_per_user: 4,
                trials: 1,
                random_scenes: 4,
                batch_size: 6,
                lqr_iterations: 200,
                lqr_samples: 3,
                ..full
            }
        } else {
            full
        }
    }
}

/// Where the demonstrations came from.
struct Source {
    kind: &'static str,
    detail: String,
    demos: Vec<(Task, Vec<Demonstration>)>,
}

/// The demonstrations: a user's folder (`--wam DIR`: a `wam-dataset/1` folder with its
/// manifest, or one sub-folder of recorded pairs per task) or the simulated demonstrators.
fn data(ctx: &Context, plan: &Plan, arm: &Arm) -> Result<Source> {
    if let Some(dir) = &ctx.wam {
        return load_user_data(dir, arm);
    }
    let params = DatasetParams {
        demos_per_user: plan.demos_per_user,
        ..DatasetParams::default()
    }
    .validate()?;
    let users = params.users().len();
    let set = generate_dataset(arm, &params).context("generating the demonstrations")?;
    let demos = Task::ALL
        .iter()
        .map(|&t| (t, set.demonstrations(t).into_iter().cloned().collect()))
        .collect();
    Ok(Source {
        kind: "simulated",
        detail: format!(
            "domains-wam demonstrators: {users} users x {} demonstrations per task, master seed {}",
            plan.demos_per_user, set.seed
        ),
        demos,
    })
}

fn load_user_data(dir: &Path, arm: &Arm) -> Result<Source> {
    if !dir.is_dir() {
        bail!(
            "--wam folder {} does not exist (or is not a folder)",
            dir.display()
        );
    }
    let demos: Vec<(Task, Vec<Demonstration>)> = if dir.join(MANIFEST_FILE).is_file() {
        let set =
            load_dataset(dir).with_context(|| format!("loading the data set {}", dir.display()))?;
        Task::ALL
            .iter()
            .map(|&t| (t, set.demonstrations(t).into_iter().cloned().collect()))
            .collect()
    } else {
        let mut out = Vec::new();
        for t in Task::ALL {
            let sub = dir.join(t.name());
            if sub.is_dir() {
                let d = load_demonstrations(&sub, arm.limits())
                    .with_context(|| format!("loading demonstrations from {}", sub.display()))?;
                out.push((t, d));
            }
        }
        out
    };
    let demos: Vec<_> = demos.into_iter().filter(|(_, d)| !d.is_empty()).collect();
    if demos.is_empty() {
        bail!(
            "no demonstrations under {}: expected {MANIFEST_FILE} or task folders {}",
            dir.display(),
            Task::ALL.map(Task::name).join(", ")
        );
    }
    for (t, d) in &demos {
        if let Some(bad) = d.iter().find(|x| x.scene.task != *t) {
            bail!(
                "demonstration {} in the {} folder has a {} scene",
                bad.name,
                t.name(),
                bad.scene.task.name()
            );
        }
        if d.len() < 3 {
            bail!(
                "task {} has {} demonstration(s); a train/test split needs at least 3",
                t.name(),
                d.len()
            );
        }
    }
    Ok(Source {
        kind: "recorded",
        detail: dir.display().to_string(),
        demos,
    })
}

/// A task's demonstrations joined to the roadmap: one process (scene graph, features,
/// heuristic) per demonstration scene, kept across trials, and each demonstration's
/// projection onto its graph (eq. 7.2), the graph demonstration the IOC learns from.
pub struct TaskData {
    pub task: Task,
    pub demos: Vec<Demonstration>,
    pub processes: Vec<WamProcess>,
    pub projections: Vec<Projection>,
    /// The task's random scenes, joined to the roadmap once and shared by every trial (each
    /// trial's model is judged on the same scenes; their features and collision checks are
    /// memoised across trials).
    pub random: Vec<RandomScene>,
    /// Random-scene seeds the generator rejected (constraints not met) before the scenes.
    pub random_seeds_rejected: u64,
    /// Seconds to join the scenes and project the demonstrations.
    pub seconds: f64,
}

/// A random scene: its process, or why it could not be joined to the roadmap (then every
/// trial counts it as a failed prediction).
pub struct RandomScene {
    pub name: String,
    pub process: std::result::Result<WamProcess, String>,
}

/// The scene-graph floor shared by every scene (training and random), so one weight box fits
/// all: `ln K + 0.5` for the largest out-degree any scene graph can have.
fn shared_floor(roadmap: &Roadmap, scene: &SceneRoadmapParams) -> f64 {
    floor_for(
        (roadmap.max_degree() + 1).max(scene.connect),
        DEFAULT_FLOOR_MARGIN,
    )
}

fn prepare_task(
    arm: &Arm,
    roadmap: &Arc<Roadmap>,
    task: Task,
    demos: Vec<Demonstration>,
    floor: f64,
    random_scenes: usize,
) -> Result<TaskData> {
    let t = Instant::now();
    let proj = ProjectionParams::default().validate()?;
    let joined: Vec<(WamProcess, Projection)> = demos
        .par_iter()
        .map(|d| {
            let g = SceneRoadmap::new(
                roadmap.clone(),
                arm,
                &d.scene,
                &SceneRoadmapParams::default(),
            )
            .with_context(|| format!("joining scene {} to the roadmap", d.name))?;
            let p = project(&g, &d.trajectory, &proj)
                .with_context(|| format!("projecting demonstration {}", d.name))?;
            Ok((WamProcess::with_floor(g, floor), p))
        })
        .collect::<Result<_>>()?;
    let (processes, projections) = joined.into_iter().unzip();
    let scene_params = SceneParams::default().validate()?;
    let drawn: Vec<(RandomScene, u64)> = (0..random_scenes)
        .into_par_iter()
        .map(|r| {
            let (scene, rejected) = trial::random_scene(arm, task, &scene_params, r)?;
            let process =
                SceneRoadmap::new(roadmap.clone(), arm, &scene, &SceneRoadmapParams::default())
                    .map(|g| WamProcess::with_floor(g, floor))
                    .map_err(|e| e.to_string());
            Ok((
                RandomScene {
                    name: scene.name,
                    process,
                },
                rejected,
            ))
        })
        .collect::<Result<_>>()?;
    let random_seeds_rejected = drawn.iter().map(|d| d.1).sum();
    Ok(TaskData {
        task,
        demos,
        processes,
        projections,
        random: drawn.into_iter().map(|d| d.0).collect(),
        random_seeds_rejected,
        seconds: t.elapsed().as_secs_f64(),
    })
}

/// The roadmap cache file for `nodes` nodes inside the output directory.
fn cache_path(out_dir: &Path, nodes: usize) -> PathBuf {
    out_dir
        .join("cache")
        .join(format!("wam-roadmap-{nodes}.postcard"))
}

/// The experiment.
pub struct Wam;

impl Experiment for Wam {
    fn name(&self) -> &'static str {
        "wam"
    }

    fn description(&self) -> &'static str {
        "Table 7.I: graph IOC + waypoint-guided inverse LQR on a 7-DOF WAM (simulated or --wam DIR)"
    }

    fn run(&self, ctx: &Context) -> Result<ExperimentReport> {
        let start = Instant::now();
        let plan = Plan::new(ctx.quick);
        let arm = Arm::wam();
        let spinner = ctx.spinner("wam: demonstrations");
        let source = data(ctx, &plan, &arm)?;
        let data_seconds = start.elapsed().as_secs_f64();
        spinner.set_message(format!("wam: roadmap ({} nodes)", plan.roadmap_nodes));
        let t = Instant::now();
        let cache = cache_path(&ctx.out_dir, plan.roadmap_nodes);
        if let Some(parent) = cache.parent() {
            std::fs::create_dir_all(parent)
                .with_context(|| format!("creating {}", parent.display()))?;
        }
        let roadmap_params = RoadmapParams {
            num_nodes: plan.roadmap_nodes,
            ..RoadmapParams::default()
        }
        .validate()?;
        let (roadmap, status) = Roadmap::load_or_build(&cache, &arm, &roadmap_params)
            .with_context(|| format!("roadmap cache {}", cache.display()))?;
        let roadmap_seconds = t.elapsed().as_secs_f64();
        spinner.finish_and_clear();
        ctx.log(format!(
            "wam: {} demonstrations ({}); roadmap {} nodes, {} edges ({}, {:.1} s)",
            source.demos.iter().map(|(_, d)| d.len()).sum::<usize>(),
            source.kind,
            roadmap.len(),
            roadmap.num_edges(),
            match status {
                CacheStatus::Loaded => "loaded from cache",
                CacheStatus::Built { .. } => "built and cached",
            },
            roadmap_seconds
        ));
        let roadmap = Arc::new(roadmap);
        let floor = shared_floor(&roadmap, &SceneRoadmapParams::default());
        let mut tasks = Vec::new();
        let mut figure_cases = Vec::new();
        for (task, demos) in source.demos {
            let spinner = ctx.spinner(format!(
                "wam {}: projecting demonstrations, drawing random scenes",
                task.name()
            ));
            let td = prepare_task(&arm, &roadmap, task, demos, floor, plan.random_scenes)?;
            spinner.finish_and_clear();
            let bar = ctx.bar(plan.trials as u64, format!("wam {}: trials", task.name()));
            let mut trials: Vec<TrialResult> = Vec::new();
            for k in 0..plan.trials {
                let r = trial::run(ctx, &plan, &arm, &td, k, floor)?;
                ctx.log(trial::summary_line(&td, &r));
                if k == 0 {
                    figure_cases.push(trial::figure_case(&arm, &td, &r)?);
                }
                trials.push(r);
                bar.inc(1);
            }
            bar.finish_and_clear();
            tasks.push(report::TaskResult::new(&td, trials));
        }
        let fig = ctx.out_dir.join("wam_trajectories.svg");
        figure::write(
            &fig,
            "Held-out scenes (trial 1): demonstration, graph IOC path (shortcut), waypoint-LQR samples",
            &figure_cases
                .iter()
                .map(trial::FigureCase::panel)
                .collect::<Vec<_>>(),
        )?;
        let seconds = start.elapsed().as_secs_f64();
        let run = report::RunInfo {
            plan: &plan,
            source_kind: source.kind,
            source_detail: &source.detail,
            roadmap: &roadmap,
            roadmap_status: status,
            roadmap_seconds,
            data_seconds,
            floor,
            seconds,
        };
        Ok(ExperimentReport {
            markdown: report::markdown(&run, &tasks, &fig),
            json: report::json(&run, &tasks),
            figures: vec![fig],
        })
    }
}
