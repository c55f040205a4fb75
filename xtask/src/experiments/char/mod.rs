//! The character experiment (thesis ch. 5, Figures 5.2 left and 5.3 left): MaxEnt IOC of pen
//! stroke order on real Omniglot drawings, trained with SoftStar, heuristic-guided sampling
//! and approximate MaxEnt; test log-loss per epoch, inference efficiency on one test drawing,
//! SoftStar's convergence time over the test set, the learned weights and a stroke-order page.

mod data;
mod strokes;

use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context as _, Result, anyhow};
use domains_char::{CharProcess, FEATURE_NAMES, NUM_FEATURES};
use ioc_core::{Example, InferenceEngine};
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;

use self::data::{CharData, Item};
use super::comparison::{
    self, Convergence, Evaluation, Method, TestCase, Trace, TracePlan, TrainPlan, Trained,
    evaluate, train_method,
};
use super::{Context, Experiment, ExperimentReport};
use crate::report::{fmt_count, fmt_seconds, thesis_f64};

/// Seed of the split, the learner's shuffling and every sampling engine.
const SEED: u64 = 20_150_502;
/// SoftStar's tolerance `eps` (nats) in training and evaluation: a log-loss known to 0.01.
const EPSILON: f64 = 1e-2;
/// Longest greedy dive SoftStar takes before its best-first search
/// (`SoftStarParams::dive_steps`): it stops at the first goal, after about `|E|` steps, so
/// every search holds a complete drawing from the start, and a work-capped inference always
/// has a finite estimate and expected features (without it, large skeletons reached no goal
/// within the cap and their examples were left out of training).
const DIVE_STEPS: usize = 1_000;
/// Beam width of the beam-search trace (as the synthetic experiment).
const BEAM_WIDTH: usize = 1_000;

/// The starting weights: every feature 0.5, except a draw constant of 5 and a lift constant of
/// 8. Costs must be large enough that `Z` is finite (every cycle of retraces and lifts must
/// lose mass); with these the free-move bound `rho` is about `1e-3` on real skeletons, so every
/// engine starts where it can work. The learner keeps `theta >= 0` (so every cost is `>= 0`).
fn theta0() -> Vec<f64> {
    let mut t = vec![0.5; NUM_FEATURES];
    t[domains_char::features::DRAW + 8] = 5.0;
    t[domains_char::features::LIFT + 8] = 8.0;
    t
}

/// Sizes and time caps of one run.
#[derive(Debug, Clone, Serialize)]
struct Plan {
    train: usize,
    test: usize,
    epochs: usize,
    batch_size: usize,
    step_size: f64,
    /// SoftStar's work cap per training inference: states popped (expanded). A work cap, not
    /// a clock, so that SoftStar's results do not change from run to run.
    softstar_max_pops: u64,
    /// SoftStar's work cap per test evaluation after each epoch.
    eval_max_pops: u64,
    /// Upper limit of a sampling baseline's wall-clock budget per training inference (they get
    /// SoftStar's mean time per inference, up to this); a tenth of SoftStar's safety net.
    train_cap_seconds: f64,
    /// Cap of one SoftStar inference when evaluating test log-loss.
    eval_cap_seconds: f64,
    /// Cap of one method in the inference-efficiency trace.
    trace_cap_seconds: f64,
    /// Cap of one SoftStar run when timing convergence over the test set.
    convergence_cap_seconds: f64,
    /// Largest number of states the most-likely-path planner may discover.
    planner_max_states: usize,
    /// Training drawings on which each engine's expected move counts are compared at the start.
    probe: usize,
}

impl Plan {
    fn new(quick: bool) -> Self {
        if quick {
            Self {
                train: 40,
                test: 13,
                epochs: 3,
                batch_size: 8,
                step_size: 0.5,
                softstar_max_pops: 10_000,
                eval_max_pops: 20_000,
                train_cap_seconds: 0.1,
                eval_cap_seconds: 0.2,
                trace_cap_seconds: 1.0,
                convergence_cap_seconds: 1.0,
                planner_max_states: 300_000,
                probe: 8,
            }
        } else {
            Self {
                train: 400,
                test: 52,
                epochs: 10,
                batch_size: 16,
                step_size: 0.5,
                softstar_max_pops: 15_000,
                eval_max_pops: 50_000,
                train_cap_seconds: 1.0,
                eval_cap_seconds: 2.0,
                trace_cap_seconds: 20.0,
                convergence_cap_seconds: 30.0,
                planner_max_states: 4_000_000,
                probe: 32,
            }
        }
    }

    /// The learner's settings for all three methods.
    fn train_plan(&self) -> TrainPlan {
        TrainPlan {
            epochs: self.epochs,
            batch_size: self.batch_size,
            step_size: self.step_size,
            seed: SEED,
            theta0: theta0(),
            theta_upper: 1e3,
        }
    }
}

impl TestCase for Item {
    type Graph = CharProcess;

    fn example(&self) -> &Example<CharProcess> {
        &self.example
    }

    fn label(&self) -> String {
        Item::label(self)
    }
}

/// SoftStar to `eps`, stopped after `max_pops` expansions (if any) or `cap` seconds (a safety
/// net far above what the work cap takes, so it does not decide results).
fn softstar(
    eps: f64,
    max_pops: Option<u64>,
    cap: f64,
    expected_features: bool,
) -> Result<softstar::SoftStar> {
    comparison::softstar_engine(eps, DIVE_STEPS, max_pops, cap, expected_features)
}

/// What the learned weights say, computed from them (thesis: start top-left, edge draws
/// preferred to pen lifts, smooth angles preferred when drawing).
#[derive(Debug, Clone, Serialize)]
struct Interpretation {
    /// Pen-down cost at the four corners of the unit frame.
    start_cost: [(&'static str, f64); 4],
    /// Mean cost of an edge draw and of a pen lift, over every move of the test skeletons
    /// after a draw.
    mean_draw_cost: f64,
    mean_lift_cost: f64,
    /// Edge-draw cost, after a draw, of the turn angles 0, pi/2 and pi (turn terms only).
    turn_cost: [f64; 3],
    sentences: Vec<String>,
}

#[allow(clippy::cast_precision_loss, reason = "counts of moves")]
fn interpret(theta: &[f64], test: &[&Item]) -> Interpretation {
    use domains_char::features::{DRAW, INITIAL, INVERSE_OFFSET};
    let init = |x: f64, y: f64| {
        theta[INITIAL] * x
            + theta[INITIAL + 1] * (1.0 - x)
            + theta[INITIAL + 2] * y
            + theta[INITIAL + 3] * (1.0 - y)
    };
    let start_cost = [
        ("top-left", init(0.0, 1.0)),
        ("top-right", init(1.0, 1.0)),
        ("bottom-left", init(0.0, 0.0)),
        ("bottom-right", init(1.0, 0.0)),
    ];
    let (mut draws, mut lifts) = ((0.0, 0usize), (0.0, 0usize));
    for item in test {
        let p = item.process();
        let g = p.geometry();
        let n = u8::try_from(p.num_nodes()).unwrap_or(u8::MAX);
        for &(a, b) in item.skeleton().edges() {
            for (prev, cur) in [(a, b), (b, a)] {
                for dest in (0..n).filter(|&d| d != cur) {
                    let c = g.cost(prev, cur, dest, theta);
                    if item.skeleton().edge_between(cur, dest).is_some() {
                        draws = (draws.0 + c, draws.1 + 1);
                    } else {
                        lifts = (lifts.0 + c, lifts.1 + 1);
                    }
                }
            }
        }
    }
    let mean = |(s, n): (f64, usize)| if n == 0 { f64::NAN } else { s / n as f64 };
    let (mean_draw_cost, mean_lift_cost) = (mean(draws), mean(lifts));
    let turn = |a: f64| theta[DRAW] * a + theta[DRAW + 4] / (a + INVERSE_OFFSET);
    let pi = std::f64::consts::PI;
    let turn_cost = [turn(0.0), turn(pi / 2.0), turn(pi)];

    let mut sentences = Vec::new();
    let best = start_cost
        .iter()
        .min_by(|a, b| a.1.total_cmp(&b.1))
        .copied()
        .unwrap_or(("?", f64::NAN));
    let worst = start_cost
        .iter()
        .max_by(|a, b| a.1.total_cmp(&b.1))
        .copied()
        .unwrap_or(("?", f64::NAN));
    sentences.push(format!(
        "Pen down: the cheapest corner is {} ({:.2} nats; the dearest, {}, costs {:.2}), so strokes {} start top-left.",
        best.0,
        best.1,
        worst.0,
        worst.1,
        if best.0 == "top-left" { "do" } else { "do not" }
    ));
    sentences.push(format!(
        "Moves: an edge draw costs {mean_draw_cost:.2} nats on average and a pen lift {mean_lift_cost:.2}, so edge draws are {} to pen lifts (by {:.2} nats).",
        if mean_draw_cost < mean_lift_cost {
            "preferred"
        } else {
            "not preferred"
        },
        (mean_lift_cost - mean_draw_cost).abs()
    ));
    sentences.push(format!(
        "Angles: continuing straight costs {:.2} nats, a right-angle turn {:.2}, a reversal {:.2} (turn terms of an edge draw after a draw), so smooth continuation is {}.",
        turn_cost[0],
        turn_cost[1],
        turn_cost[2],
        if turn_cost[0] < turn_cost[1] && turn_cost[1] < turn_cost[2] {
            "preferred"
        } else if turn_cost[0] < turn_cost[2] {
            "preferred over reversals, though not monotonically"
        } else {
            "not preferred"
        }
    ));
    Interpretation {
        start_cost,
        mean_draw_cost,
        mean_lift_cost,
        turn_cost,
        sentences,
    }
}

/// The most likely stroke order: the least-cost path (on a deterministic graph the path of
/// largest probability `e^{-cost} / Z`), by A* with the process's admissible heuristic; `None`
/// if it needs more than the plan's state limit.
fn most_likely(item: &Item, theta: &[f64], plan: &Plan) -> Option<Vec<u8>> {
    let process = item.process();
    let search = ioc_core::PathSearch {
        max_states: Some(plan.planner_max_states),
        ..ioc_core::PathSearch::default()
    };
    // The process's admissible soft bound is also a lower bound on the least cost.
    let path = ioc_core::least_cost_path(
        process,
        theta,
        |s| ioc_core::CostToGoBound::cost_to_go_bound(process, s, theta),
        &search,
    )
    .ok()?;
    path.actions.iter().map(|&a| u8::try_from(a).ok()).collect()
}

/// Mean edge draws and pen lifts per drawing: demonstrated (`engine = None`) or expected by
/// `engine` under the starting weights (see [`comparison::mean_counts`]).
#[derive(Debug, Clone, Serialize)]
struct MoveCounts {
    source: &'static str,
    draws: f64,
    lifts: f64,
    /// Drawings the engine returned no expected counts for.
    failed: usize,
}

fn move_counts<E: InferenceEngine>(
    source: &'static str,
    engine: Option<&E>,
    items: &[&Item],
) -> MoveCounts {
    use domains_char::features::{DRAW, LIFT};
    let c = comparison::mean_counts(source, engine, items, &theta0(), &[DRAW + 8, LIFT + 8]);
    MoveCounts {
        source,
        draws: c.means[0],
        lifts: c.means[1],
        failed: c.failed,
    }
}

/// The character experiment.
pub struct Char;

impl Experiment for Char {
    fn name(&self) -> &'static str {
        "char"
    }

    fn description(&self) -> &'static str {
        "stroke order of Omniglot characters: SoftStar vs sampling baselines (thesis Figs. 5.2-5.3 left)"
    }

    #[allow(clippy::too_many_lines, reason = "the experiment's steps, in order")]
    fn run(&self, ctx: &Context) -> Result<ExperimentReport> {
        let started = Instant::now();
        let plan = Plan::new(ctx.quick);
        let dir = ctx
            .char_data
            .clone()
            .unwrap_or_else(|| ctx.datasets_dir.join("omniglot-latin"));
        let spinner = ctx.spinner(format!("loading {}", dir.display()));
        let data = data::load(&dir)?;
        spinner.finish_and_clear();
        ctx.log(format!(
            "char: {} drawings ({} skipped), skeletons |V| mean {:.2}, |E| mean {:.2} (max {})",
            data.items.len(),
            data.skipped.len(),
            data.stats.mean_nodes,
            data.stats.mean_edges,
            data.stats.max_edges
        ));
        let characters: Vec<u32> = data.items.iter().map(|i| i.character).collect();
        let (mut train_idx, mut test_idx) = data::split(&characters, 2, 400, SEED);
        let full_sizes = (train_idx.len(), test_idx.len());
        train_idx.truncate(plan.train);
        test_idx.truncate(plan.test);
        let train: Vec<Example<CharProcess>> = train_idx
            .iter()
            .map(|&i| data.items[i].example.clone())
            .collect();
        let test: Vec<&Item> = test_idx.iter().map(|&i| &data.items[i]).collect();

        let eval = softstar(
            EPSILON,
            Some(plan.eval_max_pops),
            10.0 * plan.eval_cap_seconds,
            false,
        )?;
        let checkpoints = ctx.out_dir.join("char-checkpoints");
        std::fs::create_dir_all(&checkpoints)
            .with_context(|| format!("creating {}", checkpoints.display()))?;
        let ckpt = |m: Method| checkpoints.join(format!("{}.postcard", m.key()));
        // Every method starts here: epoch 0 of the loss figure.
        let at_theta0 = evaluate(&test, &eval, &theta0());
        let ss = softstar(
            EPSILON,
            Some(plan.softstar_max_pops),
            10.0 * plan.train_cap_seconds,
            true,
        )?;
        let train_plan = plan.train_plan();
        let soft = train_method(
            ctx,
            Method::SoftStar,
            &ss,
            &train,
            &test,
            &eval,
            &train_plan,
            &ckpt(Method::SoftStar),
        );
        // Equal compute: each baseline inference gets the wall-clock time a SoftStar inference
        // took on average in training, at most the cap.
        let baseline_cap = comparison::equal_compute(&soft, train.len(), plan.train_cap_seconds);
        ctx.log(format!(
            "  baselines get {} per inference (SoftStar's mean in training)",
            fmt_seconds(baseline_cap)
        ));
        let (hvi, amax) = comparison::baselines(baseline_cap, SEED)?;

        // What each engine's gradient sees at the start: expected draw and lift counts.
        let probe: Vec<&Item> = train_idx
            .iter()
            .take(plan.probe)
            .map(|&i| &data.items[i])
            .collect();
        let spinner = ctx.spinner("expected move counts at the starting weights");
        let counts = vec![
            move_counts("demonstrations", None::<&softstar::SoftStar>, &probe),
            move_counts(Method::SoftStar.key(), Some(&ss), &probe),
            move_counts(Method::HeuristicSampling.key(), Some(&hvi), &probe),
            move_counts(Method::ApproxMaxEnt.key(), Some(&amax), &probe),
        ];
        spinner.finish_and_clear();

        let [hvi_run, amax_run] = comparison::train_baselines(
            ctx,
            (&hvi, &amax),
            &train,
            &test,
            &eval,
            &train_plan,
            &ckpt,
        );
        let trained = [soft, hvi_run, amax_run];
        let theta = trained[0].theta.clone();
        let after = comparison::after_training(
            ctx,
            &test,
            &trained,
            &softstar(EPSILON, None, plan.convergence_cap_seconds, false)?,
            &TracePlan {
                cap_seconds: plan.trace_cap_seconds,
                dive_steps: DIVE_STEPS,
                beam_width: BEAM_WIDTH,
                seed: SEED,
            },
        )?;
        let (trace_item, traces, conv, finals) =
            (after.trace_item, after.traces, after.conv, after.finals);
        let interp = interpret(&theta, &test);

        // The stroke-order page: the first test drawing of each character.
        let spinner = ctx.spinner("most likely stroke orders");
        let mut seen = std::collections::BTreeSet::new();
        let page_items: Vec<&Item> = test
            .iter()
            .copied()
            .filter(|i| seen.insert(i.character))
            .collect();
        let predicted: Vec<Option<Vec<u8>>> = page_items
            .par_iter()
            .map(|i| most_likely(i, &theta, &plan))
            .collect();
        spinner.finish_and_clear();
        let found = predicted.iter().filter(|p| p.is_some()).count();
        let same_start = page_items
            .iter()
            .zip(&predicted)
            .filter(|(i, p)| {
                p.as_ref()
                    .is_some_and(|p| p.first() == i.demo.nodes.first())
            })
            .count();

        let mut figures = Vec::new();
        let mut figure = |name: &str, write: &dyn Fn(&Path) -> Result<()>| {
            let path = ctx.out_dir.join(name);
            match write(&path) {
                Ok(()) => figures.push(path),
                Err(e) => ctx.log(format!("warning: figure {name} not written: {e:#}")),
            }
        };
        figure("char_test_logloss.svg", &|p| {
            comparison::loss_chart(&trained, at_theta0.mean_log_loss, "Fig. 5.2 left")
                .write_svg(p, (900, 560))
        });
        figure("char_inference_trace.svg", &|p| {
            comparison::trace_chart(&traces, &trace_item.label(), "Fig. 5.3 left")
                .write_svg(p, (900, 560))
        });
        figure("char_stroke_order.svg", &|p| {
            let panels: Vec<strokes::Panel<'_>> = page_items
                .iter()
                .zip(&predicted)
                .map(|(i, pred)| strokes::Panel {
                    title: i.label(),
                    skeleton: i.skeleton(),
                    human: &i.demo.nodes,
                    predicted: pred.as_deref(),
                })
                .collect();
            strokes::write_page(
                p,
                "Predicted (SoftStar-trained) vs human stroke order",
                &panels,
            )
        });

        let weights: serde_json::Map<String, serde_json::Value> = FEATURE_NAMES
            .iter()
            .zip(&theta)
            .map(|(n, w)| ((*n).to_owned(), json!(w)))
            .collect();
        let json = json!({
            "config": plan,
            "data": dir.display().to_string(),
            "seed": SEED,
            "epsilon": EPSILON,
            "theta0": theta0(),
            "drawings": data.items.len(),
            "skipped_drawings": data.skipped,
            "full_split": { "train": full_sizes.0, "test": full_sizes.1 },
            "train": train.len(),
            "test": test.len(),
            "epochs": plan.epochs,
            "test_logloss_at_theta0": at_theta0.mean_log_loss,
            "final_test_logloss": trained.iter().zip(&finals).map(|(t, e)| (t.method.to_owned(), json!(e))).collect::<serde_json::Map<_, _>>(),
            "test_logloss": trained.iter().map(|t| (t.method.to_owned(), json!(t.test.iter().map(|e| e.mean_log_loss).collect::<Vec<_>>()))).collect::<serde_json::Map<_, _>>(),
            "train_seconds": trained.iter().map(|t| (t.method.to_owned(), json!(t.train_seconds))).collect::<serde_json::Map<_, _>>(),
            "training": trained,
            "baseline_seconds_per_inference": baseline_cap,
            "inference_trace_drawing": trace_item.label(),
            "inference_trace": traces.iter().map(|t| (t.method.clone(), json!(t.points))).collect::<serde_json::Map<_, _>>(),
            "inference_trace_runs": traces,
            "softstar_mean_test_convergence_seconds": conv.mean_seconds,
            "softstar_max_test_convergence_seconds": conv.max_seconds,
            "softstar_test_convergence": conv,
            "skeleton_stats": data.stats,
            "expected_moves_at_theta0": counts,
            "weights": weights,
            "interpretation": interp,
            "stroke_order": { "letters": page_items.len(), "found": found, "same_first_node_as_human": same_start },
            "seconds": started.elapsed().as_secs_f64(),
        });
        check_json(&json)?;
        let markdown = markdown(&MarkdownInput {
            quick: ctx.quick,
            plan: &plan,
            dir: &dir,
            data: &data,
            trained: &trained,
            traces: &traces,
            trace_item,
            conv: &conv,
            interp: &interp,
            counts: &counts,
            baseline_cap,
            at_theta0: at_theta0.mean_log_loss,
            finals: &finals,
            page: (page_items.len(), found, same_start),
            figures: &figures,
        });
        Ok(ExperimentReport {
            markdown,
            json,
            figures,
        })
    }
}

/// The keys `char.json` promises (issue 4), with the type each must have.
const REQUIRED_KEYS: [(&str, &str); 11] = [
    ("train", "number"),
    ("test", "number"),
    ("epochs", "number"),
    ("test_logloss", "object"),
    ("train_seconds", "object"),
    ("inference_trace", "object"),
    ("softstar_mean_test_convergence_seconds", "number"),
    ("softstar_max_test_convergence_seconds", "number"),
    ("skeleton_stats", "object"),
    ("weights", "object"),
    ("interpretation", "object"),
];

/// Checks that `json` has every promised key with the right type, and the nested ones.
fn check_json(json: &serde_json::Value) -> Result<()> {
    let kind = |v: &serde_json::Value| match v {
        serde_json::Value::Number(_) => "number",
        serde_json::Value::Object(_) => "object",
        serde_json::Value::Array(_) => "array",
        serde_json::Value::String(_) => "string",
        serde_json::Value::Bool(_) => "bool",
        serde_json::Value::Null => "null",
    };
    for (key, want) in REQUIRED_KEYS {
        let got = json.get(key).map_or("missing", kind);
        if got != want {
            return Err(anyhow!("char.json: `{key}` is {got}, expected {want}"));
        }
    }
    for key in ["mean_nodes", "mean_edges", "max_edges"] {
        if json["skeleton_stats"].get(key).map_or("missing", kind) != "number" {
            return Err(anyhow!("char.json: `skeleton_stats.{key}` is not a number"));
        }
    }
    let methods = Method::ALL.map(Method::key);
    for key in ["test_logloss", "train_seconds"] {
        if let Some(m) = methods.iter().find(|m| json[key].get(**m).is_none()) {
            return Err(anyhow!("char.json: `{key}` has no entry for {m}"));
        }
    }
    if json["weights"].as_object().map_or(0, serde_json::Map::len) != NUM_FEATURES {
        return Err(anyhow!(
            "char.json: `weights` must name all {NUM_FEATURES} features"
        ));
    }
    Ok(())
}

/// Test log-loss against epochs, from the shared starting weights (epoch 0).
struct MarkdownInput<'a> {
    quick: bool,
    plan: &'a Plan,
    dir: &'a Path,
    data: &'a CharData,
    trained: &'a [Trained],
    traces: &'a [Trace],
    trace_item: &'a Item,
    conv: &'a Convergence,
    interp: &'a Interpretation,
    counts: &'a [MoveCounts],
    /// Wall-clock budget of one baseline inference.
    baseline_cap: f64,
    /// Test log-loss at the starting weights.
    at_theta0: f64,
    /// Per method (in `trained` order): the final weights' test log-loss, SoftStar to eps.
    finals: &'a [Evaluation],
    /// Letters on the page, paths found, same first node as the drawer.
    page: (usize, usize, usize),
    figures: &'a [PathBuf],
}

#[allow(
    clippy::too_many_lines,
    reason = "one report section, in reading order"
)]
fn markdown(m: &MarkdownInput<'_>) -> String {
    let t = |k: &str| thesis_f64(&format!("/char/{k}"));
    // Thesis figures are whole numbers or short decimals: print them as written.
    let tn = |k: &str| t(k).map_or_else(|| "?".to_owned(), |v| format!("{v}"));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Character stroke order (thesis ch. 5, Figures 5.2 and 5.3 left)\n"
    );
    let _ = writeln!(
        s,
        "Data: `{}` ({} drawings usable{}). Skeletons: |V| mean {:.2} (max {}), |E| mean {:.2} (max {}), state space median {:.2e} (max {:.2e}); thesis 'K': {} nodes, {} edges, {} million states.\n",
        m.dir.display(),
        m.data.items.len(),
        if m.data.skipped.is_empty() {
            String::new()
        } else {
            format!(", {} skipped: see `char.json`", m.data.skipped.len())
        },
        m.data.stats.mean_nodes,
        m.data.stats.max_nodes,
        m.data.stats.mean_edges,
        m.data.stats.max_edges,
        m.data.stats.median_states,
        m.data.stats.max_states,
        tn("example_K/nodes"),
        tn("example_K/edges"),
        tn("example_K/states_millions"),
    );
    if m.quick {
        let _ = writeln!(
            s,
            "**Quick mode**: {} training and {} test drawings (prefixes of the seeded 400/52 split), {} epochs, small inference budgets. Not the thesis's sizes.\n",
            m.plan.train, m.plan.test, m.plan.epochs,
        );
    }
    let _ = writeln!(
        s,
        "Training: {} drawings, {} epochs, mini-batches of {}, Adagrad step {} with Nesterov momentum, theta >= 0. Budget of one inference: SoftStar (eps = {EPSILON} nats, a greedy dive first so that every search holds a complete drawing) {} expansions (a work cap, so its results repeat exactly), each sampling baseline the wall-clock time SoftStar took per inference on average, {} (equal compute; the baselines are seeded, but how far they get depends on the machine); examples whose inference reached no goal within budget are left out of their step and counted. Test log-loss `cost(demo) + ln Z` over {} drawings: every method's weights are evaluated by the same SoftStar ({} expansions).\n",
        m.plan.train,
        m.plan.epochs,
        m.plan.batch_size,
        m.plan.step_size,
        fmt_count(m.plan.softstar_max_pops),
        fmt_seconds(m.baseline_cap),
        m.plan.test,
        fmt_count(m.plan.eval_max_pops),
    );
    let _ = writeln!(
        s,
        "Test log-loss at the shared starting weights: {:.2} nats.\n",
        m.at_theta0
    );
    let _ = writeln!(
        s,
        "| method | test log-loss after each epoch (nats; budgeted SoftStar) | final weights, SoftStar to eps | training time | thesis training time | skipped examples (all epochs) |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for (tr, fin) in m.trained.iter().zip(m.finals) {
        let losses: Vec<String> = tr
            .test
            .iter()
            .map(|e| {
                if e.failed == 0 {
                    format!("{:.2}", e.mean_log_loss)
                } else if e.mean_log_loss.is_finite() {
                    format!("{:.2} ({} failed)", e.mean_log_loss, e.failed)
                } else {
                    "none evaluated".to_owned()
                }
            })
            .collect();
        let thesis = t(&format!("train_hours_10_epochs/{}", tr.method))
            .map_or("?".into(), |h| format!("about {h} h"));
        let fin = if fin.mean_log_loss.is_finite() {
            format!(
                "{}{}",
                comparison::interval(fin),
                if fin.unconverged > 0 {
                    format!(", {} unconverged", fin.unconverged)
                } else {
                    String::new()
                }
            )
        } else {
            "none evaluated".to_owned()
        };
        let _ = writeln!(
            s,
            "| {} | {}{} | {fin} | {} | {thesis} | {} |",
            comparison::label_of(tr.method),
            losses.join(", "),
            if tr.error.is_some() {
                format!("; stopped after epoch {}", tr.test.len())
            } else {
                String::new()
            },
            fmt_seconds(tr.train_seconds),
            tr.skipped.iter().sum::<usize>()
        );
    }
    for tr in m.trained {
        if let Some(e) = &tr.error {
            let _ = writeln!(s, "\n{} stopped: {e}", comparison::label_of(tr.method));
        }
    }
    // The comparison uses the final weights evaluated to SoftStar's tolerance, as certified
    // intervals: a difference counts only where the intervals do not overlap.
    if let Some(ss) = m
        .trained
        .iter()
        .zip(m.finals)
        .find(|(t, _)| t.method == Method::SoftStar.key())
        .map(|(_, e)| e)
    {
        let others: Vec<String> = m
            .trained
            .iter()
            .zip(m.finals)
            .filter(|(t, _)| t.method != Method::SoftStar.key())
            .map(|(t, e)| {
                let name = comparison::label_of(t.method);
                if !e.mean_log_loss.is_finite() {
                    format!("{name}: no finite test log-loss (its weights could not be evaluated)")
                } else if ss.mean_log_loss_upper < e.mean_log_loss {
                    format!("{name} {}: worse, certified", comparison::interval(e))
                } else if e.mean_log_loss_upper < ss.mean_log_loss {
                    format!("{name} {}: better, certified", comparison::interval(e))
                } else {
                    format!(
                        "{name} {}: the intervals overlap, no certified difference",
                        comparison::interval(e)
                    )
                }
            })
            .collect();
        let _ = writeln!(
            s,
            "\nFinal weights, test log-loss by SoftStar to eps (mean over the drawings it could evaluate; lower end = SoftStar's estimate, upper end = estimate + its bound): SoftStar {}; {} (thesis: SoftStar lowest).\n",
            comparison::interval(ss),
            others.join("; ")
        );
    }
    let _ = writeln!(
        s,
        "Inference efficiency on {} under the SoftStar-trained weights (cap {} each; thesis Fig. 5.3 left: MCMC does not converge in {} s):\n",
        m.trace_item.label(),
        fmt_seconds(m.plan.trace_cap_seconds),
        tn("mcmc_fails_to_converge_after_seconds")
    );
    let _ = writeln!(
        s,
        "| method | final estimate of d_soft(goal) | seconds | converged |"
    );
    let _ = writeln!(s, "|---|---|---|---|");
    for tr in m.traces {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            tr.method,
            if tr.d_soft.is_finite() {
                format!("{:.3}", tr.d_soft)
            } else {
                tr.error.clone().unwrap_or_else(|| "no goal reached".into())
            },
            fmt_seconds(tr.seconds),
            if tr.converged { "yes" } else { "no" }
        );
    }
    let _ = writeln!(
        s,
        "\nSoftStar convergence (eps = {EPSILON}) over the {} test drawings: mean {}, median {}, max {}; {} of {} converged within {} (unconverged runs count at the cap). Thesis: about {} s on average.\n",
        m.conv.seconds.len(),
        fmt_seconds(m.conv.mean_seconds),
        fmt_seconds(m.conv.median_seconds),
        fmt_seconds(m.conv.max_seconds),
        m.conv.converged,
        m.conv.seconds.len(),
        fmt_seconds(m.plan.convergence_cap_seconds),
        tn("softstar_mean_test_convergence_seconds_about")
    );
    let _ = writeln!(
        s,
        "Why the methods differ: mean edge draws and pen lifts per drawing at the starting weights, demonstrated and as each engine expects them within its training budget (the gradient of the draw and lift constants is `demonstrated - expected`, so an engine that under-counts pushes every cost down, towards weights with infinite `Z`):\n"
    );
    let _ = writeln!(
        s,
        "| source | draws | lifts | drawings without an estimate |"
    );
    let _ = writeln!(s, "|---|---|---|---|");
    for c in m.counts {
        let _ = writeln!(
            s,
            "| {} | {:.2} | {:.2} | {} |",
            if c.source == "demonstrations" {
                "demonstrations"
            } else {
                comparison::label_of(c.source)
            },
            c.draws,
            c.lifts,
            c.failed
        );
    }
    let _ = writeln!(s, "\nLearned weights (SoftStar), and what they say:\n");
    for line in &m.interp.sentences {
        let _ = writeln!(s, "- {line}");
    }
    let _ = writeln!(
        s,
        "\nMost likely stroke orders (least-cost paths) for {} test letters: {} found within the planner's limit, {} start at the drawer's first node.\n",
        m.page.0, m.page.1, m.page.2
    );
    for f in m.figures {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            let _ = writeln!(s, "![{name}]({name})");
        }
    }
    s
}

#[cfg(test)]
mod tests {
    use domains_char::{CharDemo, Skeleton};

    use super::*;

    /// An 'L' skeleton and the demonstration down-then-right (a unit-test fixture for the
    /// interpretation arithmetic, not a stand-in for Omniglot data).
    fn item() -> Item {
        let skeleton = Skeleton::new(
            vec![[0.0, 1.0], [0.0, 0.0], [1.0, 0.0]],
            vec![(0, 1), (1, 2)],
        )
        .expect("valid");
        let demo = CharDemo {
            nodes: vec![0, 1, 2],
        };
        let process = CharProcess::new(skeleton);
        let path = process.demonstration(&demo).expect("valid demonstration");
        Item {
            character: 1,
            drawer: 1,
            demo,
            example: Example::new(process, path).expect("valid example"),
        }
    }

    #[test]
    fn interpretation_follows_the_weights() {
        use domains_char::features::{DRAW, INITIAL, LIFT};
        let it = item();
        // Costs grow away from the left and the top; lifts dear; turns penalised.
        let mut theta = vec![0.0; NUM_FEATURES];
        theta[INITIAL] = 2.0; // distance from the left edge
        theta[INITIAL + 3] = 3.0; // distance from the top
        theta[DRAW + 8] = 1.0;
        theta[LIFT + 8] = 4.0;
        theta[DRAW] = 1.0;
        let r = interpret(&theta, &[&it]);
        assert!(r.sentences[0].contains("top-left") && r.sentences[0].contains("do start"));
        assert!(r.mean_draw_cost < r.mean_lift_cost);
        assert!(r.sentences[1].contains("are preferred"));
        assert!(r.turn_cost[0] < r.turn_cost[1] && r.turn_cost[1] < r.turn_cost[2]);
        assert!(r.sentences[2].contains("continuation is preferred."));
        // The mirror image: bottom-right first, lifts cheap, reversals rewarded.
        let mut theta = vec![0.0; NUM_FEATURES];
        theta[INITIAL + 1] = 2.0;
        theta[INITIAL + 2] = 3.0;
        theta[DRAW + 8] = 4.0;
        theta[LIFT + 8] = 0.5;
        theta[DRAW + 4] = 1.0; // inverse turn: dear for small turns
        let r = interpret(&theta, &[&it]);
        assert!(r.sentences[0].contains("bottom-right") && r.sentences[0].contains("do not"));
        assert!(r.sentences[1].contains("not preferred"));
        assert!(r.sentences[2].contains("not preferred"));
    }

    #[test]
    fn json_check_names_what_is_missing() {
        let mut ok = json!({
            "train": 400, "test": 52, "epochs": 10,
            "test_logloss": { "softstar": [1.0], "heuristic_sampling": [2.0], "approx_maxent": [3.0] },
            "train_seconds": { "softstar": 1.0, "heuristic_sampling": 2.0, "approx_maxent": 3.0 },
            "inference_trace": { "SoftStar": [[0.1, 30.0]] },
            "softstar_mean_test_convergence_seconds": 0.2,
            "softstar_max_test_convergence_seconds": 0.9,
            "skeleton_stats": { "mean_nodes": 17.4, "mean_edges": 16.6, "max_edges": 31 },
            "weights": FEATURE_NAMES.iter().map(|n| ((*n).to_owned(), json!(1.0))).collect::<serde_json::Map<_, _>>(),
            "interpretation": { "sentences": [] },
        });
        check_json(&ok).expect("complete");
        ok["train_seconds"]
            .as_object_mut()
            .expect("object")
            .remove("approx_maxent");
        let err = check_json(&ok).expect_err("incomplete").to_string();
        assert!(
            err.contains("train_seconds") && err.contains("approx_maxent"),
            "{err}"
        );
        ok["epochs"] = json!("ten");
        let err = check_json(&ok).expect_err("wrong type").to_string();
        assert!(err.contains("`epochs` is string"), "{err}");
    }

    #[test]
    fn most_likely_stroke_order_matches_the_exact_planner() {
        // A 'K'-like skeleton small enough for the exact planner.
        let sk = Skeleton::new(
            vec![
                [0.2, 0.9],
                [0.2, 0.5],
                [0.2, 0.1],
                [0.8, 0.9],
                [0.8, 0.1],
                [0.5, 0.5],
            ],
            vec![(0, 1), (1, 2), (1, 5), (5, 3), (5, 4)],
        )
        .expect("valid skeleton");
        let p = CharProcess::new(sk);
        for scale in [1.0, 3.0] {
            let theta: Vec<f64> = (0..domains_char::NUM_FEATURES)
                .map(|i| scale * (0.3 + 0.1 * (i % 7) as f64))
                .collect();
            let found = ioc_core::least_cost_path(
                &p,
                &theta,
                |s| ioc_core::CostToGoBound::cost_to_go_bound(&p, s, &theta),
                &ioc_core::PathSearch::default(),
            )
            .expect("found");
            let planned = softvi::PlannerParams::default()
                .validate()
                .expect("valid")
                .plan(&p, &theta, &softvi::NoLoss)
                .expect("planned");
            assert!(
                (found.cost - planned.cost).abs() <= 1e-9 * found.cost,
                "{} vs {}",
                found.cost,
                planned.cost
            );
            assert_eq!(found.actions.len(), planned.path.actions.len());
        }
    }
}
