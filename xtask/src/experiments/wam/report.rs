//! The WAM experiment's report section and JSON: Table 7.I beside the thesis's, the
//! waypoint-LQR ablation, learning and timing details.

use std::fmt::Write as _;
use std::path::Path;

use domains_wam::Task;
use domains_wam::roadmap::{CacheStatus, Roadmap};
use serde_json::{Value, json};

use super::trial::{Rates, SceneEval, TrialResult, top_weights};
use super::{Plan, TaskData};
use crate::report::{fmt_seconds, thesis_numbers};

/// The run-wide facts the report states.
pub struct RunInfo<'a> {
    pub plan: &'a Plan,
    pub source_kind: &'static str,
    pub source_detail: &'a str,
    pub roadmap: &'a Roadmap,
    pub roadmap_status: CacheStatus,
    pub roadmap_seconds: f64,
    pub data_seconds: f64,
    pub floor: f64,
    pub seconds: f64,
}

/// Per-trial rates of one predictor on one scene set, with their mean and standard error.
#[derive(Debug, Clone, Copy, Default)]
pub struct Summary {
    pub mean: Rates,
    pub se: Rates,
}

impl Summary {
    fn of(per_trial: &[Rates]) -> Self {
        let n = per_trial.len().max(1) as f64;
        // Mean and standard error (sample s.d. / sqrt(n); 0 for a single trial) of one rate.
        let stat = |f: fn(&Rates) -> f64| {
            let m = per_trial.iter().map(f).sum::<f64>() / n;
            let var = if per_trial.len() > 1 {
                per_trial.iter().map(|r| (f(r) - m).powi(2)).sum::<f64>() / (n - 1.0)
            } else {
                0.0
            };
            (m, (var / n).sqrt())
        };
        let (cf, ct, os) = (
            stat(|r| r.collision_free),
            stat(|r| r.completes_task),
            stat(|r| r.overall_success),
        );
        Self {
            mean: Rates {
                collision_free: cf.0,
                completes_task: ct.0,
                overall_success: os.0,
            },
            se: Rates {
                collision_free: cf.1,
                completes_task: ct.1,
                overall_success: os.1,
            },
        }
    }
}

/// One task's trials and their summaries.
pub struct TaskResult {
    pub task: Task,
    pub demos: usize,
    pub prepare_seconds: f64,
    pub random_seeds_rejected: u64,
    pub mean_projection_deviation: f64,
    pub trials: Vec<TrialResult>,
    pub lqr_test: Summary,
    pub lqr_random: Summary,
    pub graph_test: Summary,
    pub graph_random: Summary,
    pub mean_test: Summary,
    pub mean_random: Summary,
}

impl TaskResult {
    pub fn new(td: &TaskData, trials: Vec<TrialResult>) -> Self {
        let sum = |f: fn(&[SceneEval]) -> Rates, test: bool| {
            Summary::of(
                &trials
                    .iter()
                    .map(|t| {
                        f(if test {
                            &t.test_scenes
                        } else {
                            &t.random_scenes
                        })
                    })
                    .collect::<Vec<_>>(),
            )
        };
        Self {
            task: td.task,
            demos: td.demos.len(),
            prepare_seconds: td.seconds,
            random_seeds_rejected: td.random_seeds_rejected,
            mean_projection_deviation: td
                .projections
                .iter()
                .map(domains_wam::projection::Projection::mean_deviation)
                .sum::<f64>()
                / td.projections.len().max(1) as f64,
            lqr_test: sum(Rates::lqr, true),
            lqr_random: sum(Rates::lqr, false),
            graph_test: sum(Rates::graph, true),
            graph_random: sum(Rates::graph, false),
            mean_test: sum(Rates::lqr_mean, true),
            mean_random: sum(Rates::lqr_mean, false),
            trials,
        }
    }

    fn key(&self) -> String {
        self.task.name().replace('-', "_")
    }

    fn failures(&self) -> Vec<String> {
        let mut f: Vec<String> = self
            .trials
            .iter()
            .flat_map(|t| t.test_scenes.iter().chain(&t.random_scenes))
            .filter_map(|s| s.failure.clone())
            .collect();
        f.sort();
        f.dedup();
        f
    }
}

fn rates_json(r: &Rates) -> Value {
    json!({
        "collision_free": r.collision_free,
        "completes_task": r.completes_task,
        "overall_success": r.overall_success,
    })
}

/// `DIR/wam.json`.
pub fn json(run: &RunInfo<'_>, tasks: &[TaskResult]) -> Value {
    let mut by_task = serde_json::Map::new();
    let mut ablation = serde_json::Map::new();
    let mut details = serde_json::Map::new();
    for t in tasks {
        by_task.insert(
            t.key(),
            json!({
                "test": rates_json(&t.lqr_test.mean),
                "random": rates_json(&t.lqr_random.mean),
                "test_se": rates_json(&t.lqr_test.se),
                "random_se": rates_json(&t.lqr_random.se),
            }),
        );
        ablation.insert(
            t.key(),
            json!({
                "with_lqr": t.lqr_test.mean.overall_success,
                "without_lqr": t.graph_test.mean.overall_success,
                "random_with_lqr": t.lqr_random.mean.overall_success,
                "random_without_lqr": t.graph_random.mean.overall_success,
                "graph_test": rates_json(&t.graph_test.mean),
                "graph_random": rates_json(&t.graph_random.mean),
                "lqr_mean_test": rates_json(&t.mean_test.mean),
                "lqr_mean_random": rates_json(&t.mean_random.mean),
            }),
        );
        details.insert(
            t.key(),
            json!({
                "demonstrations": t.demos,
                "prepare_seconds": t.prepare_seconds,
                "random_seeds_rejected": t.random_seeds_rejected,
                "mean_projection_deviation_rad": t.mean_projection_deviation,
                "failures": t.failures(),
                "trials": t.trials,
            }),
        );
    }
    json!({
        "tasks": by_task,
        "ablation": ablation,
        "trials": run.plan.trials,
        "seconds": run.seconds,
        "plan": run.plan,
        "data": { "kind": run.source_kind, "detail": run.source_detail, "seconds": run.data_seconds },
        "roadmap": {
            "nodes": run.roadmap.len(),
            "edges": run.roadmap.num_edges(),
            "loaded_from_cache": run.roadmap_status == CacheStatus::Loaded,
            "seconds": run.roadmap_seconds,
        },
        "theta_floor": run.floor,
        "details": details,
    })
}

fn pct(x: f64) -> String {
    format!("{:.0}", 100.0 * x)
}

fn pct_se(m: f64, se: f64, trials: usize) -> String {
    if trials > 1 {
        format!("{:.0} ± {:.0}", 100.0 * m, 100.0 * se)
    } else {
        pct(m)
    }
}

/// One predictor's three rates on test and random scenes, per task:
/// `task test cf/ct/os, random cf/ct/os; ...` (percent).
fn metrics_line(tasks: &[TaskResult], pick: fn(&TaskResult) -> (&Summary, &Summary)) -> String {
    let triple = |r: &Rates| {
        format!(
            "{}/{}/{}",
            pct(r.collision_free),
            pct(r.completes_task),
            pct(r.overall_success)
        )
    };
    tasks
        .iter()
        .map(|t| {
            let (test, random) = pick(t);
            format!(
                "{} test {}, random {}",
                t.task.name(),
                triple(&test.mean),
                triple(&random.mean)
            )
        })
        .collect::<Vec<_>>()
        .join("; ")
}

/// The thesis's Table 7.I cell (percent), if transcribed.
fn thesis_cell(task: &str, set: &str, column: usize) -> String {
    thesis_numbers()
        .pointer(&format!("/wam/table_7_1/{task}/{set}/{column}"))
        .and_then(Value::as_f64)
        .map_or_else(|| "–".into(), |x| format!("{x:.0}"))
}

/// `report.md`'s section.
#[allow(clippy::too_many_lines, reason = "one section of the report, in order")]
pub fn markdown(run: &RunInfo<'_>, tasks: &[TaskResult], figure: &Path) -> String {
    let plan = run.plan;
    let mut md = String::new();
    let _ = writeln!(
        md,
        "## WAM: graph IOC + waypoint-guided inverse LQR (thesis ch. 7, Table 7.I)\n"
    );
    let _ = writeln!(
        md,
        "Data: {} ({}). Roadmap: {} nodes, {} directed edges ({}, {}). Per task: {:.0}% of \
         the demonstrations train, the rest are held-out test scenes; {} random scenes per \
         task, shared by the trials; {} seeded trial(s). Graph IOC: ioc-core's learner with \
         `SoftStar` (eps = {} nats, run to it after a dive of at most {} expansions) on the \
         demonstrations' projections (eq. 7.2), {} epochs, batch {}, L2 {}, weights boxed below by the \
         heuristic's floor (constant >= {:.2}). Waypoint LQR: {} steps, {} waypoints from the \
         most likely path (placed by the demonstrations' progress profile), fitted for {} \
         iterations on the training demonstrations paired with their projections; {} sampled \
         trajectories judged per scene. Details: `docs/wam-experiment.md`. Total {}.\n",
        run.source_kind,
        run.source_detail,
        run.roadmap.len(),
        run.roadmap.num_edges(),
        if run.roadmap_status == CacheStatus::Loaded {
            "loaded from cache"
        } else {
            "built"
        },
        fmt_seconds(run.roadmap_seconds),
        100.0 * plan.train_fraction,
        plan.random_scenes,
        plan.trials,
        plan.epsilon,
        plan.dive_steps,
        plan.epochs,
        plan.batch_size,
        plan.l2,
        run.floor,
        plan.lqr_steps,
        plan.lqr_waypoints,
        plan.lqr_iterations,
        plan.lqr_samples,
        fmt_seconds(run.seconds)
    );
    let _ = writeln!(
        md,
        "### Table 7.I: waypoint LQR (percent; ours ± s.e. over trials | thesis)\n"
    );
    let _ = writeln!(
        md,
        "| task | scenes | collision-free | completes task | overall success |\n|---|---|---|---|---|"
    );
    for t in tasks {
        let key = t.key();
        for (set, s) in [("test", &t.lqr_test), ("random", &t.lqr_random)] {
            let cells: Vec<String> = [
                (s.mean.collision_free, s.se.collision_free),
                (s.mean.completes_task, s.se.completes_task),
                (s.mean.overall_success, s.se.overall_success),
            ]
            .iter()
            .enumerate()
            .map(|(c, (m, se))| {
                format!(
                    "{} \u{2502} {}",
                    pct_se(*m, *se, plan.trials),
                    thesis_cell(&key, set, c)
                )
            })
            .collect();
            let _ = writeln!(md, "| {} | {set} | {} |", t.task.name(), cells.join(" | "));
        }
    }
    let _ = writeln!(
        md,
        "\n(Each cell: ours \u{2502} thesis.)\n\n### Ablation: overall success with and without waypoint LQR (percent)\n"
    );
    let _ = writeln!(
        md,
        "| task | test: with LQR | test: graph path only | random: with LQR | random: graph path only | thesis (test) |\n|---|---|---|---|---|---|"
    );
    let thesis = thesis_numbers().pointer("/wam/can_moving_overall_success_pct");
    for t in tasks {
        let th = if t.task == Task::CanMoving {
            thesis.map_or_else(
                || "–".into(),
                |v| {
                    format!(
                        "{} vs {}",
                        v["with_waypoint_lqr"].as_f64().unwrap_or(f64::NAN),
                        v["without"].as_f64().unwrap_or(f64::NAN)
                    )
                },
            )
        } else {
            "–".into()
        };
        let cell = |x: &Summary| pct_se(x.mean.overall_success, x.se.overall_success, plan.trials);
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {th} |",
            t.task.name(),
            cell(&t.lqr_test),
            cell(&t.graph_test),
            cell(&t.lqr_random),
            cell(&t.graph_random),
        );
    }
    let _ = writeln!(
        md,
        "\nGraph path only, all metrics (collision-free / completes / success, percent): {}\n",
        metrics_line(tasks, |t| (&t.graph_test, &t.graph_random))
    );
    let _ = writeln!(
        md,
        "Waypoint LQR's mean trajectory instead of samples (collision-free / completes / success, percent): {}\n",
        metrics_line(tasks, |t| (&t.mean_test, &t.mean_random))
    );
    let _ = writeln!(
        md,
        "Task scores on the held-out scenes (median over trials and scenes; Approach: share of the \
         final quarter on the required side, higher is better; Can-Moving: largest roll/pitch \
         deviation in rad, lower is better), beside the demonstrations' own (the threshold):\n"
    );
    let _ = writeln!(
        md,
        "| task | demonstration | graph path | LQR mean | LQR samples | paths by weighted A* |\n|---|---|---|---|---|---|"
    );
    for t in tasks {
        let scenes: Vec<&SceneEval> = t.trials.iter().flat_map(|r| &r.test_scenes).collect();
        let med = |mut v: Vec<f64>| {
            v.retain(|x| x.is_finite());
            v.sort_by(f64::total_cmp);
            v.get(v.len() / 2)
                .map_or_else(|| "–".into(), |x| format!("{x:.3}"))
        };
        let weighted = t
            .trials
            .iter()
            .flat_map(|r| r.test_scenes.iter().chain(&r.random_scenes))
            .filter(|s| s.path_weight > 1.0)
            .count();
        let total: usize = t
            .trials
            .iter()
            .map(|r| r.test_scenes.len() + r.random_scenes.len())
            .sum();
        let _ = writeln!(
            md,
            "| {} | {} | {} | {} | {} | {weighted} of {total} |",
            t.task.name(),
            med(scenes.iter().map(|s| s.graph.threshold).collect()),
            med(scenes.iter().map(|s| s.graph.score).collect()),
            med(scenes.iter().map(|s| s.lqr_mean.score).collect()),
            med(scenes
                .iter()
                .flat_map(|s| s.lqr.iter().map(|o| o.score))
                .collect()),
        );
    }
    let _ = writeln!(md, "\n### Learning and timing\n");
    let _ = writeln!(
        md,
        "| task | demos | join + project | projection deviation (mean, rad) | learning per trial | final train log-loss | LQR fit | evaluation per trial | SoftStar at learned weights, held-out (median / max, s) |\n|---|---|---|---|---|---|---|---|---|"
    );
    for t in tasks {
        let n = t.trials.len().max(1) as f64;
        let mean = |f: fn(&TrialResult) -> f64| t.trials.iter().map(f).sum::<f64>() / n;
        let mut inf: Vec<f64> = t
            .trials
            .iter()
            .flat_map(|r| r.inference.iter().map(|i| i.seconds))
            .collect();
        inf.sort_by(f64::total_cmp);
        let inf_cell = if inf.is_empty() {
            "–".into()
        } else {
            format!("{:.2} / {:.2}", inf[inf.len() / 2], inf[inf.len() - 1])
        };
        let _ = writeln!(
            md,
            "| {} | {} | {} | {:.2} | {} | {:.2} | {} | {} | {inf_cell} |",
            t.task.name(),
            t.demos,
            fmt_seconds(t.prepare_seconds),
            t.mean_projection_deviation,
            fmt_seconds(mean(|r| r.learn_seconds)),
            mean(|r| r.train_log_loss.last().copied().unwrap_or(f64::NAN)),
            fmt_seconds(mean(|r| r.lqr_seconds)),
            fmt_seconds(mean(|r| r.eval_seconds)),
        );
    }
    let _ = writeln!(md, "\nLargest learned weights (trial 1):\n");
    for t in tasks {
        if let Some(r) = t.trials.first() {
            let w: Vec<String> = top_weights(&r.theta, 6)
                .iter()
                .map(|(n, x)| format!("`{n}` {x:.2}"))
                .collect();
            let _ = writeln!(md, "- {}: {}", t.task.name(), w.join(", "));
        }
    }
    let failures: Vec<String> = tasks
        .iter()
        .flat_map(|t| {
            t.failures()
                .into_iter()
                .map(move |f| format!("- {}: {f}", t.task.name()))
        })
        .collect();
    if !failures.is_empty() {
        let _ = writeln!(
            md,
            "\nPredictions that could not be made (counted as failing every metric):\n\n{}",
            failures.join("\n")
        );
    }
    let _ = writeln!(
        md,
        "\n![WAM trajectories]({})\n",
        figure
            .file_name()
            .map_or_else(String::new, |f| f.to_string_lossy().into_owned())
    );
    md
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn summary_gives_mean_and_standard_error() {
        let r = |x: f64| Rates {
            collision_free: x,
            completes_task: 1.0,
            overall_success: x / 2.0,
        };
        let s = Summary::of(&[r(0.2), r(0.4), r(0.6)]);
        assert!((s.mean.collision_free - 0.4).abs() < 1e-12);
        assert!((s.mean.overall_success - 0.2).abs() < 1e-12);
        // sample sd 0.2, s.e. 0.2 / sqrt(3)
        assert!((s.se.collision_free - 0.2 / 3f64.sqrt()).abs() < 1e-12);
        assert!(s.se.completes_task.abs() < 1e-12);
        let one = Summary::of(&[r(0.5)]);
        assert!(one.se.collision_free.abs() < 1e-12);
    }

    #[test]
    fn thesis_cells_are_transcribed() {
        assert_eq!(thesis_cell("can_moving", "test", 2), "66");
        assert_eq!(thesis_cell("approach_right", "random", 0), "96");
        assert_eq!(thesis_cell("nope", "test", 0), "–");
    }
}
