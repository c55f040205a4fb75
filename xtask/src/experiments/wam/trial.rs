//! One seeded trial of one task: split, graph IOC learning, the waypoint-LQR fit, and the
//! evaluation of both predictors on the held-out demonstration scenes and on random scenes.

use std::time::Instant;

use anyhow::{Context as _, Result};
use domains_wam::continuous::{self, ContinuousModel, ContinuousParams};
use domains_wam::demonstrator::ee_path;
use domains_wam::ioc::{
    GraphPath, NUM_FEATURES, WamProcess, feature_table, most_likely_path, theta_lower_bounds,
    weighted_path,
};
use domains_wam::roadmap_smooth::{shortcut, to_trajectory};
use domains_wam::{
    Arm, Config, Reference, Scene, Task, TaskEvaluator, TaskParams, Trajectory, ValidTaskParams,
    generate_scene,
};
use ilqr_intent::FitParams;
use indicatif::ProgressBar;
use ioc_core::InferenceEngine;
use ioc_core::learner::{Example, LearnerParams, Progress, ThetaBox};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use softstar::SoftStarParams;

use super::figure::{Panel, Path3};
use super::{Plan, SEED, TaskData};
use crate::experiments::Context;

/// Joint-space step (rad) and speed (rad/s) at which a smoothed graph path is sampled for the
/// metrics (the metrics are time-invariant; the step only needs to be fine).
const GRAPH_STEP: f64 = 0.05;
const GRAPH_SPEED: f64 = 1.0;
/// Time limit (s) of the uncapped `SoftStar` runs that measure inference at the learned weights.
const INFERENCE_TIME_LIMIT: f64 = 10.0;
/// Attempts at drawing one random scene before the trial fails.
const SCENE_ATTEMPTS: u64 = 20;

/// How one trajectory fared.
#[derive(Debug, Clone, Copy, Serialize)]
pub struct Outcome {
    pub collision_free: bool,
    pub completes_task: bool,
    pub success: bool,
    /// The task score (side share or maximum tilt) and what it was compared with.
    pub score: f64,
    pub threshold: f64,
}

impl Outcome {
    /// A prediction that could not be made counts as failing every metric.
    const FAILED: Self = Self {
        collision_free: false,
        completes_task: false,
        success: false,
        score: f64::NAN,
        threshold: f64::NAN,
    };
}

/// Both predictors on one scene.
#[derive(Debug, Clone, Serialize)]
pub struct SceneEval {
    pub scene: String,
    /// The graph IOC alone: the most likely path, shortcut-smoothed.
    pub graph: Outcome,
    /// Waypoint LQR guided by the most likely path: one outcome per sampled trajectory.
    pub lqr: Vec<Outcome>,
    /// The waypoint LQR's mean trajectory (forward moments), for comparison.
    pub lqr_mean: Outcome,
    /// States of the most likely path (0 if none was found).
    pub path_states: usize,
    /// The A* weight the path was found with: 1 (the most likely path) or the plan's
    /// fallback weight when exact A* ran out of its budget.
    pub path_weight: f64,
    /// Why a prediction is missing, if one is.
    pub failure: Option<String>,
    #[serde(skip)]
    pub drawn: Option<Drawn>,
}

impl SceneEval {
    /// A scene before (or without) a prediction: every outcome fails; `failure` is set by
    /// whoever knows why.
    fn unpredicted(scene: &str, samples: usize) -> Self {
        Self {
            scene: scene.to_owned(),
            graph: Outcome::FAILED,
            lqr: vec![Outcome::FAILED; samples],
            lqr_mean: Outcome::FAILED,
            path_states: 0,
            path_weight: 1.0,
            failure: None,
            drawn: None,
        }
    }
}

/// Trajectories kept for the figure.
#[derive(Debug, Clone)]
pub struct Drawn {
    pub graph: Trajectory,
    pub lqr: Vec<Trajectory>,
}

/// `SoftStar` at the learned weights on one held-out scene (cold: its first inference).
#[derive(Debug, Clone, Copy, Serialize)]
pub struct InferenceTiming {
    pub seconds: f64,
    pub expanded: u64,
    pub converged: bool,
}

/// Everything one trial produced.
#[derive(Debug, Clone, Serialize)]
pub struct TrialResult {
    pub trial: usize,
    pub train: Vec<usize>,
    pub test: Vec<usize>,
    pub theta: Vec<f64>,
    /// Mean training log-loss after each epoch.
    pub train_log_loss: Vec<f64>,
    pub learn_seconds: f64,
    /// Training scenes whose least-cost path was found and paired with the demonstration.
    pub lqr_pairs: usize,
    pub lqr_log_likelihood: f64,
    pub lqr_seconds: f64,
    pub test_scenes: Vec<SceneEval>,
    pub random_scenes: Vec<SceneEval>,
    pub eval_seconds: f64,
    /// `SoftStar` timings on the held-out scenes (trial 1 only: the scenes are cold there).
    pub inference: Vec<InferenceTiming>,
}

/// Fractions of trajectories meeting each metric (each scene weighs equally; within a scene,
/// the sampled trajectories share its weight).
#[derive(Debug, Clone, Copy, Default, Serialize)]
pub struct Rates {
    pub collision_free: f64,
    pub completes_task: f64,
    pub overall_success: f64,
}

impl Rates {
    fn of(outcomes: &[&[Outcome]]) -> Self {
        let n = outcomes.len().max(1) as f64;
        let mut r = Self::default();
        for os in outcomes {
            let m = os.len().max(1) as f64;
            let share = |f: fn(&Outcome) -> bool| os.iter().filter(|o| f(o)).count() as f64 / m;
            r.collision_free += share(|o| o.collision_free) / n;
            r.completes_task += share(|o| o.completes_task) / n;
            r.overall_success += share(|o| o.success) / n;
        }
        r
    }

    /// The waypoint-LQR rates of `scenes`.
    pub fn lqr(scenes: &[SceneEval]) -> Self {
        Self::of(&scenes.iter().map(|s| s.lqr.as_slice()).collect::<Vec<_>>())
    }

    /// The waypoint-LQR mean trajectory's rates of `scenes`.
    pub fn lqr_mean(scenes: &[SceneEval]) -> Self {
        Self::of(
            &scenes
                .iter()
                .map(|s| std::slice::from_ref(&s.lqr_mean))
                .collect::<Vec<_>>(),
        )
    }

    /// The graph-path rates of `scenes`.
    pub fn graph(scenes: &[SceneEval]) -> Self {
        Self::of(
            &scenes
                .iter()
                .map(|s| std::slice::from_ref(&s.graph))
                .collect::<Vec<_>>(),
        )
    }
}

/// Learning progress: the mini-batches on a spinner, one log line per epoch.
struct Bar<'a> {
    spinner: &'a ProgressBar,
    ctx: &'a Context,
    label: String,
}

impl Progress for Bar<'_> {
    fn on_epoch(&self, stats: &ioc_core::learner::EpochStats) {
        self.ctx.log(format!(
            "{}: epoch {} train log-loss {:.3}, {:.1} s ({} skipped, {} retries)",
            self.label,
            stats.epoch + 1,
            stats.mean_train_log_loss,
            stats.seconds,
            stats.skipped,
            stats.retries
        ));
    }

    fn on_batch(&self, epoch: usize, batch: usize, batches: usize, loss: f64) {
        self.spinner.set_message(format!(
            "epoch {} batch {}/{batches}: log-loss {loss:.2}",
            epoch + 1,
            batch + 1
        ));
    }
}

/// The task's index in [`Task::ALL`], for seeds.
fn task_index(task: Task) -> u64 {
    Task::ALL.iter().position(|t| *t == task).unwrap_or(0) as u64
}

/// A seeded 70/30 split of `n` demonstrations (at least one on each side).
fn split(n: usize, fraction: f64, seed: u64) -> (Vec<usize>, Vec<usize>) {
    let mut idx: Vec<usize> = (0..n).collect();
    idx.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let k = ((n as f64 * fraction).round() as usize).clamp(1, n.saturating_sub(1).max(1));
    let (a, b) = idx.split_at(k);
    let (mut a, mut b) = (a.to_vec(), b.to_vec());
    a.sort_unstable();
    b.sort_unstable();
    (a, b)
}

/// Mean duration (seconds) of the demonstrations at `idx`.
fn mean_duration(td: &TaskData, idx: &[usize]) -> f64 {
    let d: f64 = idx
        .iter()
        .map(|&i| {
            let t = td.demos[i].trajectory.times();
            t[t.len() - 1] - t[0]
        })
        .sum();
    d / idx.len().max(1) as f64
}

/// The graph path a scene is given: the most likely path (exact A*) when it is found within
/// `plan.exact_expansions`, else the weighted-A* path (cost within `plan.fallback_weight`
/// times the least) within `plan.max_expansions`; with the weight used.
fn planned_path(
    process: &WamProcess,
    theta: &[f64],
    plan: &Plan,
) -> (domains_wam::Result<GraphPath>, f64) {
    match most_likely_path(process, theta, Some(plan.exact_expansions)) {
        Ok(p) => (Ok(p), 1.0),
        Err(_) => (
            weighted_path(
                process,
                theta,
                plan.fallback_weight,
                Some(plan.max_expansions),
            ),
            plan.fallback_weight,
        ),
    }
}

/// What the predictors need on every scene of a trial.
struct Predictor<'a> {
    arm: &'a Arm,
    theta: &'a [f64],
    model: &'a ContinuousModel,
    plan: &'a Plan,
    duration: f64,
    metrics: &'a ValidTaskParams,
}

impl Predictor<'_> {
    /// Both predictors on one scene; `seed` drives the trajectory samples.
    fn evaluate(
        &self,
        process: &WamProcess,
        reference: Reference<'_>,
        seed: u64,
        keep: bool,
    ) -> SceneEval {
        let scene = process.graph().scene();
        let mut out = SceneEval::unpredicted(&scene.name, self.plan.lqr_samples);
        let evaluator = match TaskEvaluator::new(self.arm.clone(), scene, self.metrics) {
            Ok(e) => e,
            Err(e) => {
                out.failure = Some(format!("evaluator: {e}"));
                return out;
            }
        };
        let judge = |traj: &Trajectory| {
            let e = evaluator.evaluate(traj, reference);
            Outcome {
                collision_free: e.collision.collision_free,
                completes_task: e.completes_task,
                success: e.success,
                score: e.score.value(),
                threshold: e.threshold,
            }
        };
        let (found, weight) = planned_path(process, self.theta, self.plan);
        out.path_weight = weight;
        let path = match found.and_then(|p| Ok((p.configs(process.graph())?, p.states.len()))) {
            Ok(p) => p,
            Err(e) => {
                out.failure = Some(format!("most likely path: {e}"));
                return out;
            }
        };
        let (configs, states) = path;
        out.path_states = states;
        let graph = process.graph();
        let smooth = shortcut(graph.world(), &configs, graph.resolution());
        let graph_traj = match to_trajectory(&smooth, GRAPH_STEP, GRAPH_SPEED) {
            Ok(t) => t,
            Err(e) => {
                out.failure = Some(format!("smoothing: {e}"));
                return out;
            }
        };
        out.graph = judge(&graph_traj);
        match self
            .model
            .mean(&scene.start, &scene.goal, &configs, self.duration)
        {
            Ok(m) => out.lqr_mean = judge(&m),
            Err(e) => out.failure = Some(format!("waypoint LQR mean: {e}")),
        }
        match self.model.sample(
            &scene.start,
            &scene.goal,
            &configs,
            self.plan.lqr_samples,
            self.duration,
            seed,
        ) {
            Ok(samples) => {
                out.lqr = samples.iter().map(judge).collect();
                if keep {
                    out.drawn = Some(Drawn {
                        graph: graph_traj,
                        lqr: samples,
                    });
                }
            }
            Err(e) => out.failure = Some(format!("waypoint LQR: {e}")),
        }
        out
    }
}

/// Runs trial `k` of `td`'s task.
#[allow(clippy::too_many_lines, reason = "the trial's steps, in order")]
pub fn run(
    ctx: &Context,
    plan: &Plan,
    arm: &Arm,
    td: &TaskData,
    k: usize,
    floor: f64,
) -> Result<TrialResult> {
    let task = td.task;
    let ti = task_index(task);
    let trial_seed = SEED ^ (ti << 40) ^ ((k as u64) << 20);
    let (train, test) = split(td.demos.len(), plan.train_fraction, trial_seed);

    // Graph IOC: MaxEnt learning with SoftStar on the projected demonstrations.
    let t = Instant::now();
    let examples = train
        .iter()
        .map(|&i| {
            Example::new(&td.processes[i], td.projections[i].path.demonstration())
                .with_context(|| format!("graph demonstration of {}", td.demos[i].name))
        })
        .collect::<Result<Vec<_>>>()?;
    let engine = SoftStarParams {
        dive_steps: plan.dive_steps,
        ..SoftStarParams::new(plan.epsilon)
    }
    .validate()?;
    let lower = theta_lower_bounds(floor);
    let learner = LearnerParams::new()
        .epochs(plan.epochs)
        .batch_size(plan.batch_size)
        .step_size(plan.step_size)
        .l2(plan.l2)
        .seed(trial_seed)
        .theta_box(ThetaBox::PerCoordinate {
            lower: lower.clone(),
            upper: vec![f64::INFINITY; NUM_FEATURES],
        })
        .validate()?;
    let bar = ctx.spinner(format!("wam {} trial {}: learning", task.name(), k + 1));
    let fitted = learner
        .fit_with_progress(
            &examples,
            &engine,
            &lower,
            &Bar {
                spinner: &bar,
                ctx,
                label: format!("wam {} trial {}", task.name(), k + 1),
            },
        )
        .with_context(|| format!("graph IOC learning ({}, trial {})", task.name(), k + 1))?;
    bar.finish_and_clear();
    let learn_seconds = t.elapsed().as_secs_f64();
    let theta = fitted.theta;

    // Waypoint LQR on the fly: each training demonstration paired with its projection onto
    // the graph (eq. 7.2: the least-cost path under the projection's cost), so the fit learns
    // how demonstrations relate to the coarse paths that guide them.
    let t = Instant::now();
    let paths: Vec<Option<Vec<Config>>> = train
        .par_iter()
        .map(|&i| td.projections[i].path.configs(td.processes[i].graph()).ok())
        .collect();
    let pairs: Vec<(&Trajectory, &[Config])> = train
        .iter()
        .zip(&paths)
        .filter_map(|(&i, p)| p.as_deref().map(|p| (&td.demos[i].trajectory, p)))
        .collect();
    let lqr_params = ContinuousParams {
        steps: plan.lqr_steps,
        waypoints: plan.lqr_waypoints,
        fit: FitParams {
            iterations: plan.lqr_iterations,
            learning_rate: plan.lqr_learning_rate,
            ..FitParams::default()
        },
        initial_weights: plan.lqr_initial_weights,
        progress: plan.lqr_progress,
        ..ContinuousParams::default()
    }
    .validate()?;
    let model = continuous::fit(&pairs, &lqr_params)
        .with_context(|| format!("waypoint LQR fit ({}, trial {})", task.name(), k + 1))?;
    let lqr_seconds = t.elapsed().as_secs_f64();

    // SoftStar at the learned weights on the held-out scenes (cold only in the first trial:
    // later trials' held-out scenes were trained on before and hold their tables and features).
    // Uncapped (up to a time limit), to measure what convergence to `eps` takes.
    let timing_engine = SoftStarParams {
        time_limit: Some(std::time::Duration::from_secs_f64(INFERENCE_TIME_LIMIT)),
        ..SoftStarParams::new(plan.epsilon)
    }
    .validate()?;
    let inference = if k == 0 {
        test.par_iter()
            .filter_map(|&i| {
                timing_engine
                    .infer(&td.processes[i], &theta)
                    .ok()
                    .map(|inf| InferenceTiming {
                        seconds: inf.seconds,
                        expanded: inf.expanded,
                        converged: inf.converged,
                    })
            })
            .collect()
    } else {
        Vec::new()
    };

    // Evaluation.
    let t = Instant::now();
    let metrics = TaskParams::default().validate()?;
    let predictor = Predictor {
        arm,
        theta: &theta,
        model: &model,
        plan,
        duration: mean_duration(td, &train),
        metrics: &metrics,
    };
    let test_scenes: Vec<SceneEval> = test
        .par_iter()
        .enumerate()
        .map(|(j, &i)| {
            predictor.evaluate(
                &td.processes[i],
                Reference::Demonstration(&td.demos[i].trajectory),
                trial_seed ^ (1 + i as u64),
                j == 0,
            )
        })
        .collect();
    let random_scenes: Vec<SceneEval> = td
        .random
        .par_iter()
        .enumerate()
        .map(|(r, scene)| match &scene.process {
            Ok(p) => predictor.evaluate(
                p,
                Reference::Fixed,
                trial_seed ^ (0x5eed_0000 + r as u64),
                false,
            ),
            Err(e) => SceneEval {
                failure: Some(format!("joining the roadmap: {e}")),
                ..SceneEval::unpredicted(&scene.name, plan.lqr_samples)
            },
        })
        .collect();
    Ok(TrialResult {
        trial: k,
        train,
        test,
        theta,
        train_log_loss: fitted
            .history
            .iter()
            .map(|e| e.mean_train_log_loss)
            .collect(),
        learn_seconds,
        lqr_pairs: pairs.len(),
        lqr_log_likelihood: model.log_likelihood,
        lqr_seconds,
        test_scenes,
        random_scenes,
        eval_seconds: t.elapsed().as_secs_f64(),
        inference,
    })
}

/// A task's random scene `r`: the first seed (of [`SCENE_ATTEMPTS`]) the generator
/// accepts, and how many it rejected.
pub fn random_scene(
    arm: &Arm,
    task: Task,
    params: &domains_wam::ValidSceneParams,
    r: usize,
) -> Result<(Scene, u64)> {
    let task_seed = SEED ^ (task_index(task) << 40) ^ 0x00ab_cdef;
    let mut last = None;
    for attempt in 0..SCENE_ATTEMPTS {
        let seed = task_seed ^ (((r as u64) << 8) + attempt);
        match generate_scene(arm, task, params, seed) {
            Ok(mut s) => {
                s.name = format!("random-{}-{r:02}", task.name());
                return Ok((s, attempt));
            }
            Err(e) => last = Some(e),
        }
    }
    Err(anyhow::anyhow!(
        "no random {} scene in {SCENE_ATTEMPTS} seeds: {}",
        task.name(),
        last.map_or_else(String::new, |e| e.to_string())
    ))
}

/// One progress line per trial.
pub fn summary_line(td: &TaskData, r: &TrialResult) -> String {
    let (lt, lr) = (Rates::lqr(&r.test_scenes), Rates::lqr(&r.random_scenes));
    let (gt, gr) = (Rates::graph(&r.test_scenes), Rates::graph(&r.random_scenes));
    let (mt, mr) = (
        Rates::lqr_mean(&r.test_scenes),
        Rates::lqr_mean(&r.random_scenes),
    );
    format!(
        "wam {} trial {}: learned in {:.1} s (log-loss {}), LQR fit {:.1} s; success test {:.0}% \
         (LQR mean {:.0}%, graph {:.0}%), random {:.0}% (LQR mean {:.0}%, graph {:.0}%); \
         evaluation {:.1} s",
        td.task.name(),
        r.trial + 1,
        r.learn_seconds,
        r.train_log_loss
            .iter()
            .map(|x| format!("{x:.2}"))
            .collect::<Vec<_>>()
            .join(" -> "),
        r.lqr_seconds,
        100.0 * lt.overall_success,
        100.0 * mt.overall_success,
        100.0 * gt.overall_success,
        100.0 * lr.overall_success,
        100.0 * mr.overall_success,
        100.0 * gr.overall_success,
        r.eval_seconds
    )
}

/// The largest learned weights (feature name, weight), the constant excluded.
pub fn top_weights(theta: &[f64], n: usize) -> Vec<(String, f64)> {
    let table = feature_table();
    let mut w: Vec<(String, f64)> = theta
        .iter()
        .enumerate()
        .skip(1)
        .map(|(i, &x)| (table[i].name.clone(), x))
        .collect();
    w.sort_by(|a, b| b.1.total_cmp(&a.1));
    w.truncate(n);
    w
}

/// What the figure draws for one task: the first held-out scene of the first trial.
pub struct FigureCase {
    title: String,
    scene: Scene,
    demo: Vec<[f64; 3]>,
    graph: Vec<[f64; 3]>,
    lqr: Vec<Vec<[f64; 3]>>,
}

impl FigureCase {
    /// The figure panel.
    pub fn panel(&self) -> Panel<'_> {
        let mut paths = vec![Path3 {
            label: "demonstration".into(),
            color: "#222222",
            width: 2.0,
            dashed: false,
            points: self.demo.clone(),
        }];
        paths.push(Path3 {
            label: "graph IOC path (shortcut)".into(),
            color: "#1f77b4",
            width: 1.6,
            dashed: true,
            points: self.graph.clone(),
        });
        for s in &self.lqr {
            paths.push(Path3 {
                label: "waypoint-LQR samples".into(),
                color: "#e07b00",
                width: 1.0,
                dashed: false,
                points: s.clone(),
            });
        }
        Panel {
            title: self.title.clone(),
            scene: &self.scene,
            paths,
        }
    }
}

/// The figure case of a trial (its first held-out scene's kept trajectories).
pub fn figure_case(arm: &Arm, td: &TaskData, r: &TrialResult) -> Result<FigureCase> {
    let i = *r
        .test
        .first()
        .context("the trial has no held-out scene to draw")?;
    let eval = &r.test_scenes[0];
    let demo = &td.demos[i];
    let (graph, lqr) = eval.drawn.as_ref().map_or_else(
        || (Vec::new(), Vec::new()),
        |d| {
            (
                ee_path(arm, &d.graph),
                d.lqr.iter().map(|t| ee_path(arm, t)).collect(),
            )
        },
    );
    let status = eval.failure.as_deref().unwrap_or("ok");
    Ok(FigureCase {
        title: format!(
            "{}: scene {} ({} obstacles; graph path {}, LQR success {}/{}; {status})",
            td.task.name(),
            demo.name,
            demo.scene.obstacles.len(),
            if eval.graph.success {
                "succeeds"
            } else {
                "fails"
            },
            eval.lqr.iter().filter(|o| o.success).count(),
            eval.lqr.len()
        ),
        scene: demo.scene.clone(),
        demo: ee_path(arm, &demo.trajectory),
        graph,
        lqr,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn outcome(cf: bool, ct: bool) -> Outcome {
        Outcome {
            collision_free: cf,
            completes_task: ct,
            success: cf && ct,
            score: 0.0,
            threshold: 0.0,
        }
    }

    #[test]
    fn split_is_seeded_disjoint_and_seventy_thirty() {
        let (a, b) = split(64, 0.7, 3);
        assert_eq!((a.len(), b.len()), (45, 19));
        let mut all: Vec<usize> = a.iter().chain(&b).copied().collect();
        all.sort_unstable();
        assert_eq!(all, (0..64).collect::<Vec<_>>());
        assert_eq!(split(64, 0.7, 3), (a.clone(), b));
        assert_ne!(split(64, 0.7, 4).0, a);
        // Tiny sets keep a scene on each side.
        let (a, b) = split(3, 0.99, 1);
        assert_eq!((a.len(), b.len()), (2, 1));
    }

    #[test]
    fn rates_weigh_scenes_equally_and_failures_count() {
        let scene = |lqr: Vec<Outcome>, graph: Outcome| SceneEval {
            scene: String::new(),
            graph,
            lqr,
            lqr_mean: Outcome::FAILED,
            path_states: 0,
            path_weight: 1.0,
            failure: None,
            drawn: None,
        };
        let scenes = [
            // Two of four samples succeed, one more is only collision-free.
            scene(
                vec![
                    outcome(true, true),
                    outcome(true, true),
                    outcome(true, false),
                    outcome(false, true),
                ],
                outcome(true, true),
            ),
            scene(vec![Outcome::FAILED; 4], outcome(false, true)),
        ];
        let r = Rates::lqr(&scenes);
        assert!((r.collision_free - 0.375).abs() < 1e-12, "{r:?}");
        assert!((r.completes_task - 0.375).abs() < 1e-12, "{r:?}");
        assert!((r.overall_success - 0.25).abs() < 1e-12, "{r:?}");
        let g = Rates::graph(&scenes);
        assert!((g.collision_free - 0.5).abs() < 1e-12, "{g:?}");
        assert!((g.completes_task - 1.0).abs() < 1e-12, "{g:?}");
        assert!((g.overall_success - 0.5).abs() < 1e-12, "{g:?}");
        assert!(Rates::lqr_mean(&scenes).overall_success.abs() < 1e-12);
    }
}
