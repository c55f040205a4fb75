//! The soccer experiment (thesis ch. 5, Figures 5.2 right and 5.3 right): MaxEnt IOC of the
//! ball-handler decision process on real StatsBomb and Metrica events, trained with SoftStar,
//! heuristic-guided sampling and approximate MaxEnt on every game but one and tested on the
//! held-out game; inference efficiency on one test possession, SoftStar's convergence time
//! over the test possessions, the learned weights and a pitch figure of predictions.

mod data;
mod pitch_svg;

use std::fmt::Write as _;
use std::path::Path;
use std::time::Instant;

use anyhow::{Context as _, Result, anyhow};
use domains_soccer::{ActionKind, NUM_FEATURES, PitchPoint, SoccerProcess, feature_name, features};
use ioc_core::{Example, StateSpace, TransitionFeatures};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::Serialize;
use serde_json::json;

use self::data::{Item, SoccerData};
use super::comparison::{
    self, Convergence, Evaluation, Guarded, Method, TestCase, Trace, TracePlan, TrainPlan, Trained,
    evaluate, train_method,
};
use super::{Context, Experiment, ExperimentReport};
use crate::report::{fmt_seconds, thesis_f64};

/// Seed of the subsampling, the learner's shuffling and every sampling engine.
const SEED: u64 = 20_150_503;
/// SoftStar's tolerance `eps` (nats) in training and evaluation.
const EPSILON: f64 = 1e-2;
/// SoftStar's greedy dive before its best-first search (stops at the goal, after a few steps).
const DIVE_STEPS: usize = 200;
/// Beam width of the beam-search trace.
const BEAM_WIDTH: usize = 1_000;

/// The starting weights: every feature 0.2 and the end transition 3. With these an action
/// costs ~8-12 nats, so the 1,433 actions of a step weigh far less than 1 together, `Z` is
/// finite and the heuristic certified; a possession is predicted to stop early, and training
/// lowers the costs of the actions players choose.
fn theta0() -> Vec<f64> {
    let mut t = vec![0.2; NUM_FEATURES];
    t[domains_soccer::features::END] = 3.0;
    t
}

/// Sizes and caps of one run.
#[derive(Debug, Clone, Serialize)]
struct Plan {
    /// Training possessions (a seeded random subset of the training games'; `None` = all).
    train: Option<usize>,
    /// Test possessions (a seeded random subset of the test game's; `None` = all).
    test: Option<usize>,
    epochs: usize,
    batch_size: usize,
    step_size: f64,
    /// SoftStar's work cap per training inference (expanded states; each has 1,434 moves).
    softstar_max_pops: u64,
    /// SoftStar's work cap per test evaluation after each epoch.
    eval_max_pops: u64,
    /// Upper limit of a baseline's wall-clock budget per training inference.
    train_cap_seconds: f64,
    trace_cap_seconds: f64,
    convergence_cap_seconds: f64,
    /// Test possessions drawn on the pitch figure.
    figure_possessions: usize,
    /// Training possessions on which the engines' expected action counts are compared.
    probe: usize,
}

impl Plan {
    fn new(quick: bool) -> Self {
        if quick {
            Self {
                train: Some(60),
                test: Some(12),
                epochs: 2,
                batch_size: 12,
                step_size: 0.05,
                softstar_max_pops: 200,
                eval_max_pops: 400,
                train_cap_seconds: 0.1,
                trace_cap_seconds: 0.5,
                convergence_cap_seconds: 0.5,
                figure_possessions: 3,
                probe: 8,
            }
        } else {
            Self {
                train: None,
                test: None,
                epochs: 6,
                batch_size: 32,
                step_size: 0.02,
                softstar_max_pops: 150,
                eval_max_pops: 300,
                train_cap_seconds: 1.0,
                trace_cap_seconds: 20.0,
                convergence_cap_seconds: 5.0,
                figure_possessions: 4,
                probe: 32,
            }
        }
    }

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

/// SoftStar to `eps` with the dive, stopped after `max_pops` expansions (if any) or `cap`
/// seconds (a safety net).
fn softstar(
    max_pops: Option<u64>,
    cap: f64,
    expected_features: bool,
) -> Result<softstar::SoftStar> {
    comparison::softstar_engine(EPSILON, DIVE_STEPS, max_pops, cap, expected_features)
}

/// `k` items in seeded random order (all when `k` is `None`).
fn sample(items: Vec<&Item>, k: Option<usize>, seed: u64) -> Vec<&Item> {
    let mut items = items;
    if let Some(k) = k {
        items.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
        items.truncate(k);
    }
    items
}

/// What the learned weights say (thesis: close-range shots in front of goal, crosses from the
/// sides, short moves toward goal), as costs of typical actions computed from the weights (no
/// previous move, so no turn terms).
#[derive(Debug, Clone, Serialize)]
struct Interpretation {
    /// `(description, cost)` of shots from a few places.
    shots: Vec<(String, f64)>,
    /// Crosses into the six-yard box from the wing and from the centre.
    crosses: Vec<(String, f64)>,
    /// Passes from the centre circle: short and long, forward, back and sideways.
    passes: Vec<(String, f64)>,
    sentences: Vec<String>,
}

fn action_cost(
    model: &SoccerProcess,
    kind: ActionKind,
    from: PitchPoint,
    to: PitchPoint,
    theta: &[f64],
) -> f64 {
    let grid = *model.grid();
    let Ok(p) = model.starting_in(grid.cell_of(from)) else {
        return f64::NAN;
    };
    p.cost(&p.start(), u32::from(grid.action(kind, to)), theta)
}

fn interpret(model: &SoccerProcess, theta: &[f64]) -> Interpretation {
    let pt = |x, y| PitchPoint { x, y };
    let shot = |label: &str, from| {
        (
            label.to_owned(),
            action_cost(model, ActionKind::Shot, from, pt(105.0, 0.0), theta),
        )
    };
    let shots = vec![
        shot("11 m, central", pt(94.0, 0.0)),
        shot("20 m, central", pt(85.0, 0.0)),
        shot("30 m, central", pt(75.0, 0.0)),
        shot("10 m out, 18 m wide (tight angle)", pt(95.0, 18.0)),
    ];
    let cross = |label: &str, from| {
        (
            label.to_owned(),
            action_cost(model, ActionKind::Cross, from, pt(100.0, 0.0), theta),
        )
    };
    let crosses = vec![
        cross("from the right wing (90, -28)", pt(90.0, -28.0)),
        cross("from the left wing (90, 28)", pt(90.0, 28.0)),
        cross("from the centre (80, 0)", pt(80.0, 0.0)),
    ];
    let pass = |label: &str, to| {
        (
            label.to_owned(),
            action_cost(model, ActionKind::Pass, pt(52.0, 0.0), to, theta),
        )
    };
    let passes = vec![
        pass("10 m forward", pt(62.0, 0.0)),
        pass("35 m forward", pt(87.0, 0.0)),
        pass("10 m back", pt(42.0, 0.0)),
        pass("10 m sideways", pt(52.0, 10.0)),
    ];
    let mut sentences = Vec::new();
    let c = |v: &[(String, f64)], i: usize| v[i].1;
    sentences.push(if c(&shots, 0) < c(&shots, 2) && c(&shots, 0) < c(&shots, 3) {
        format!(
            "Close-range shots in front of goal are preferred (as the thesis found): {:.1} nats from 11 m central vs {:.1} from 30 m and {:.1} from a tight angle.",
            c(&shots, 0), c(&shots, 2), c(&shots, 3)
        )
    } else {
        format!(
            "Close-range shots in front of goal are NOT the cheapest here (the thesis found they are): {:.1} nats from 11 m central vs {:.1} from 30 m and {:.1} from a tight angle.",
            c(&shots, 0), c(&shots, 2), c(&shots, 3)
        )
    });
    let wing = c(&crosses, 0).min(c(&crosses, 1));
    sentences.push(format!(
        "Crosses from the sides {} crosses from the centre (thesis: preferred): {wing:.1} nats from a wing vs {:.1} from the centre.",
        if wing < c(&crosses, 2) { "are preferred to" } else { "are NOT preferred to" },
        c(&crosses, 2)
    ));
    let short_forward = c(&passes, 0);
    sentences.push(format!(
        "Short moves toward goal {} (thesis: preferred): a 10 m forward pass costs {short_forward:.1} nats, 35 m forward {:.1}, 10 m back {:.1}, 10 m sideways {:.1}.",
        if short_forward < c(&passes, 1) && short_forward < c(&passes, 2) { "are preferred" } else { "are NOT the cheapest" },
        c(&passes, 1), c(&passes, 2), c(&passes, 3)
    ));
    Interpretation {
        shots,
        crosses,
        passes,
        sentences,
    }
}

/// The model's greedy most likely continuation from `item`'s start, as drawable moves: at each
/// step the ball action with the largest `-cost(s, a) - h(next)` (the next state's cost-to-go
/// taken from the heuristic: SoftStar's dive), for as many steps as the players took, stopping
/// at a shot. (The single most likely *path* is of little interest here: ending the possession
/// at once is cheaper than any action followed by the end, so it is "stop now".)
fn predicted_moves(item: &Item, theta: &[f64]) -> (Vec<pitch_svg::Move>, &'static str) {
    use ioc_core::{CostToGoBound, Successors};
    let process = item.example.graph();
    let grid = process.grid();
    let mut s = process.start();
    let mut at = grid.centre(grid.cell_of(item.possession.start));
    let mut out = Vec::new();
    let mut buf = Vec::new();
    for _ in 0..item.possession.actions.len() {
        buf.clear();
        process.successors(&s, &mut buf);
        let best = buf
            .iter()
            .filter(|t| t.action != process.end_action())
            .map(|t| {
                let h = process.cost_to_go_bound(&t.next, theta).max(0.0);
                (-process.cost(&s, t.action, theta) - h, t)
            })
            .max_by(|a, b| a.0.total_cmp(&b.0));
        let Some((_, t)) = best else { break };
        let Ok(id) = u16::try_from(t.action) else {
            break;
        };
        let (kind, to) = (grid.kind(id), grid.point(id));
        out.push(pitch_svg::Move { kind, from: at, to });
        if kind == ActionKind::Shot {
            return (out, "ends with a shot");
        }
        at = to;
        s = t.next;
    }
    (out, "stopped after as many actions as the players")
}

/// The soccer experiment.
pub struct Soccer;

impl Experiment for Soccer {
    fn name(&self) -> &'static str {
        "soccer"
    }

    fn description(&self) -> &'static str {
        "ball-handler decision process of professional soccer: SoftStar vs sampling baselines (thesis Figs. 5.2-5.3 right)"
    }

    #[allow(clippy::too_many_lines, reason = "the experiment's steps, in order")]
    fn run(&self, ctx: &Context) -> Result<ExperimentReport> {
        let started = Instant::now();
        let plan = Plan::new(ctx.quick);
        let folders = data::folders(
            ctx.statsbomb.as_deref(),
            ctx.metrica.as_deref(),
            &ctx.datasets_dir,
        );
        let model = data::model()?;
        let spinner = ctx.spinner("loading soccer matches");
        let data = data::load(&folders, &model)?;
        spinner.finish_and_clear();
        for (source, s) in &data.sources {
            ctx.log(format!(
                "soccer: {source}: {} matches, {} possessions, {:.2} actions each (max {})",
                s.matches, s.stats.possessions, s.stats.mean_actions, s.stats.max_actions
            ));
        }
        // The held-out game: the last one read (Metrica's last game with the default data).
        let (test_game, train_games) = data
            .games
            .split_last()
            .ok_or_else(|| anyhow!("no matches"))?;
        let all_train: Vec<&Item> = train_games.iter().flat_map(|g| &g.items).collect();
        let full_sizes = (all_train.len(), test_game.items.len());
        let train_items = sample(all_train, plan.train, SEED);
        let test = sample(test_game.items.iter().collect(), plan.test, SEED + 1);
        if train_items.is_empty() || test.is_empty() {
            return Err(anyhow!(
                "need possessions in at least two games (train {}, test {})",
                train_items.len(),
                test.len()
            ));
        }
        let train: Vec<Example<SoccerProcess>> =
            train_items.iter().map(|i| i.example.clone()).collect();
        ctx.log(format!(
            "soccer: train {} possessions from {} games, test {} from {} ({})",
            train.len(),
            train_games.len(),
            test.len(),
            test_game.id,
            test_game.source
        ));

        let eval = softstar(
            Some(plan.eval_max_pops),
            10.0 * plan.trace_cap_seconds,
            false,
        )?;
        let checkpoints = ctx.out_dir.join("soccer-checkpoints");
        std::fs::create_dir_all(&checkpoints)
            .with_context(|| format!("creating {}", checkpoints.display()))?;
        let ckpt = |m: Method| checkpoints.join(format!("{}.postcard", m.key()));
        let at_theta0 = evaluate(&test, &eval, &theta0());
        let train_plan = plan.train_plan();
        let ss = softstar(
            Some(plan.softstar_max_pops),
            10.0 * plan.train_cap_seconds,
            true,
        )?;
        // Every method trains inside the region where the heuristic certifies `Z` finite
        // (see `comparison::Guarded`); the test log-loss can be certified only there.
        let certified = |theta: &[f64]| {
            model
                .heuristic_status(theta)
                .is_some_and(|s| s.abstraction_certified)
        };
        let soft = train_method(
            ctx,
            Method::SoftStar,
            &Guarded::new(&ss, &certified),
            &train,
            &test,
            &eval,
            &train_plan,
            &ckpt(Method::SoftStar),
        );
        let baseline_cap = comparison::equal_compute(&soft, train.len(), plan.train_cap_seconds);
        ctx.log(format!(
            "  baselines get {} per inference (SoftStar's mean in training)",
            fmt_seconds(baseline_cap)
        ));
        let (hvi, amax) = comparison::baselines(baseline_cap, SEED)?;
        let [hvi_run, amax_run] = comparison::train_baselines(
            ctx,
            (
                &Guarded::new(&hvi, &certified),
                &Guarded::new(&amax, &certified),
            ),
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
            &softstar(None, plan.convergence_cap_seconds, false)?,
            &TracePlan {
                cap_seconds: plan.trace_cap_seconds,
                dive_steps: DIVE_STEPS,
                beam_width: BEAM_WIDTH,
                seed: SEED,
            },
        )?;
        let (trace_item, traces, conv, finals) =
            (after.trace_item, after.traces, after.conv, after.finals);
        let interp = interpret(&model, &theta);

        // What each engine's gradient sees at SoftStar's learned weights: expected ball
        // actions, shots and ends per possession, against the demonstrations and a SoftStar
        // with 20 times the training budget.
        let spinner = ctx.spinner("expected action counts at the learned weights");
        let probe = sample(train_items.clone(), Some(plan.probe), SEED ^ 0x5eed);
        let counted = [
            features::SHARED + features::GEOMETRIC - 1,
            features::index_in_group(ActionKind::Shot, features::GEOMETRIC - 1)
                .expect("the shot group has a constant"),
            features::END,
        ];
        let wide = softstar(
            Some(20 * plan.softstar_max_pops),
            10.0 * plan.train_cap_seconds,
            true,
        )?;
        let counts = vec![
            comparison::mean_counts(
                "demonstrations",
                None::<&softstar::SoftStar>,
                &probe,
                &theta,
                &counted,
            ),
            comparison::mean_counts(Method::SoftStar.key(), Some(&ss), &probe, &theta, &counted),
            comparison::mean_counts("softstar_20x_budget", Some(&wide), &probe, &theta, &counted),
            comparison::mean_counts(
                Method::HeuristicSampling.key(),
                Some(&hvi),
                &probe,
                &theta,
                &counted,
            ),
            comparison::mean_counts(
                Method::ApproxMaxEnt.key(),
                Some(&amax),
                &probe,
                &theta,
                &counted,
            ),
        ];
        spinner.finish_and_clear();

        // The pitch figure: the first test possessions (in test order) with at least 3 actions.
        let spinner = ctx.spinner("most likely possessions");
        let chosen: Vec<&Item> = test
            .iter()
            .copied()
            .filter(|i| i.possession.actions.len() >= 3)
            .take(plan.figure_possessions)
            .collect();
        let predicted: Vec<Option<(Vec<pitch_svg::Move>, &'static str)>> = chosen
            .par_iter()
            .map(|i| Some(predicted_moves(i, &theta)))
            .collect();
        spinner.finish_and_clear();

        let mut figures = Vec::new();
        let mut figure = |name: &str, write: &dyn Fn(&Path) -> Result<()>| {
            let path = ctx.out_dir.join(name);
            match write(&path) {
                Ok(()) => figures.push(path),
                Err(e) => ctx.log(format!("warning: figure {name} not written: {e:#}")),
            }
        };
        figure("soccer_test_logloss.svg", &|p| {
            comparison::loss_chart(&trained, at_theta0.mean_log_loss, "Fig. 5.2 right")
                .write_svg(p, (900, 560))
        });
        figure("soccer_inference_trace.svg", &|p| {
            comparison::trace_chart(&traces, &trace_item.label(), "Fig. 5.3 right")
                .write_svg(p, (900, 560))
        });
        figure("soccer_predictions.svg", &|p| {
            let panels: Vec<pitch_svg::Panel> = chosen
                .iter()
                .zip(&predicted)
                .map(|(i, pred)| pitch_svg::Panel {
                    title: i.label(),
                    human: i
                        .possession
                        .actions
                        .iter()
                        .map(|a| pitch_svg::Move {
                            kind: a.kind,
                            from: a.from,
                            to: a.to,
                        })
                        .collect(),
                    human_ends: if i.possession.end == domains_soccer::PossessionEnd::Shot {
                        "ends with a shot"
                    } else {
                        "ends without a shot"
                    },
                    predicted: pred.as_ref().map(|(m, _)| {
                        m.iter()
                            .map(|m| pitch_svg::Move {
                                kind: m.kind,
                                from: m.from,
                                to: m.to,
                            })
                            .collect()
                    }),
                    predicted_ends: pred.as_ref().map_or("", |(_, e)| e),
                })
                .collect();
            pitch_svg::write_page(
                p,
                "Players' possessions vs the model's greedy most likely continuation from the same start (SoftStar-trained costs)",
                &panels,
            )
        });

        let weights: serde_json::Map<String, serde_json::Value> = (0..NUM_FEATURES)
            .map(|i| (feature_name(i), json!(theta[i])))
            .collect();
        let grid = model.grid();
        let json = json!({
            "config": plan,
            "folders": folders.iter().map(|(s, d)| (s.to_string(), json!(d.display().to_string()))).collect::<serde_json::Map<_, _>>(),
            "seed": SEED,
            "epsilon": EPSILON,
            "theta0": theta0(),
            "sources": data.sources,
            "rejected_possessions": data.rejected,
            "load_seconds": data.load_seconds,
            "test_game": test_game.id,
            "train_games": train_games.iter().map(|g| g.id.clone()).collect::<Vec<_>>(),
            "full_split": { "train": full_sizes.0, "test": full_sizes.1 },
            "train_possessions": train.len(),
            "test_possessions": test.len(),
            "actions_per_step": grid.num_actions(),
            "states": grid.num_actions() * grid.num_actions(),
            "features": NUM_FEATURES,
            "epochs": plan.epochs,
            "test_logloss_at_theta0": at_theta0.mean_log_loss,
            "test_logloss": trained.iter().map(|t| (t.method.to_owned(), json!(t.test.iter().map(|e| e.mean_log_loss).collect::<Vec<_>>()))).collect::<serde_json::Map<_, _>>(),
            "final_test_logloss": trained.iter().zip(&finals).map(|(t, e)| (t.method.to_owned(), json!(e))).collect::<serde_json::Map<_, _>>(),
            "train_seconds": trained.iter().map(|t| (t.method.to_owned(), json!(t.train_seconds))).collect::<serde_json::Map<_, _>>(),
            "epoch_seconds": trained.iter().map(|t| (t.method.to_owned(), json!(t.train_seconds / t.test.len().max(1) as f64))).collect::<serde_json::Map<_, _>>(),
            "training": trained,
            "baseline_seconds_per_inference": baseline_cap,
            "inference_trace_possession": trace_item.label(),
            "inference_trace": traces.iter().map(|t| (t.method.clone(), json!(t.points))).collect::<serde_json::Map<_, _>>(),
            "inference_trace_runs": traces,
            "softstar_mean_test_convergence_seconds": conv.mean_seconds,
            "softstar_max_test_convergence_seconds": conv.max_seconds,
            "softstar_test_convergence": conv,
            "weights": weights,
            "expected_counts_at_learned_weights": { "features": ["ball actions", "shots", "ends"], "rows": counts },
            "interpretation": interp,
            "predictions": { "possessions": chosen.len(), "found": predicted.iter().filter(|p| p.is_some()).count() },
            "seconds": started.elapsed().as_secs_f64(),
        });
        check_json(&json)?;
        let markdown = markdown(&MarkdownInput {
            quick: ctx.quick,
            plan: &plan,
            data: &data,
            test_game: &test_game.id,
            sizes: (train.len(), test.len(), full_sizes),
            trained: &trained,
            finals: &finals,
            traces: &traces,
            trace_item,
            conv: &conv,
            interp: &interp,
            counts: &counts,
            baseline_cap,
            at_theta0: at_theta0.mean_log_loss,
            figures: &figures,
        });
        Ok(ExperimentReport {
            markdown,
            json,
            figures,
        })
    }
}

/// The keys `soccer.json` promises (issue 5), with the type each must have.
const REQUIRED_KEYS: [(&str, &str); 13] = [
    ("train_possessions", "number"),
    ("test_possessions", "number"),
    ("actions_per_step", "number"),
    ("states", "number"),
    ("features", "number"),
    ("epochs", "number"),
    ("test_logloss", "object"),
    ("train_seconds", "object"),
    ("inference_trace", "object"),
    ("softstar_mean_test_convergence_seconds", "number"),
    ("softstar_max_test_convergence_seconds", "number"),
    ("weights", "object"),
    ("seconds", "number"),
];

fn check_json(json: &serde_json::Value) -> Result<()> {
    for (key, kind) in REQUIRED_KEYS {
        let v = json
            .get(key)
            .ok_or_else(|| anyhow!("soccer.json lacks `{key}`"))?;
        let ok = match kind {
            "number" => v.is_number(),
            "object" => v.is_object(),
            _ => false,
        };
        if !ok {
            return Err(anyhow!("soccer.json `{key}` is not a {kind}: {v}"));
        }
    }
    let methods = Method::ALL.map(Method::key);
    for key in ["test_logloss", "train_seconds"] {
        for m in methods {
            if json[key].get(m).is_none() {
                return Err(anyhow!("soccer.json `{key}` lacks method `{m}`"));
            }
        }
    }
    Ok(())
}

struct MarkdownInput<'a> {
    quick: bool,
    plan: &'a Plan,
    data: &'a SoccerData,
    test_game: &'a str,
    /// Train, test, and the full split's (train, test).
    sizes: (usize, usize, (usize, usize)),
    trained: &'a [Trained],
    finals: &'a [Evaluation],
    traces: &'a [Trace],
    trace_item: &'a Item,
    conv: &'a Convergence,
    interp: &'a Interpretation,
    counts: &'a [comparison::MeanCounts],
    baseline_cap: f64,
    at_theta0: f64,
    figures: &'a [std::path::PathBuf],
}

#[allow(clippy::too_many_lines, reason = "one section of the report, in order")]
fn markdown(m: &MarkdownInput<'_>) -> String {
    let t = |k: &str| thesis_f64(&format!("/soccer/{k}"));
    let fmt_t = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v}"));
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## Soccer: the ball-handler decision process (thesis Figs. 5.2-5.3 right){}\n",
        if m.quick { " — quick run" } else { "" }
    );
    let _ = writeln!(s, "| | thesis | ours |\n|---|---|---|");
    let (train, test, full) = m.sizes;
    let _ = writeln!(
        s,
        "| games (train / test) | {} / {} | {} / 1 (held out: `{}`) |",
        fmt_t(t("train_games")),
        fmt_t(t("test_games")),
        m.data.games.len() - 1,
        m.test_game
    );
    let _ = writeln!(
        s,
        "| possessions (train / test) | {} / {} | {train} / {test} (of {} / {}) |",
        fmt_t(t("train_possessions")),
        fmt_t(t("test_possessions")),
        full.0,
        full.1
    );
    let _ = writeln!(
        s,
        "| actions per step | {} | 1433 |",
        fmt_t(t("actions_per_step"))
    );
    let _ = writeln!(
        s,
        "| states (millions) | {} | 2.05 |",
        fmt_t(t("states_millions"))
    );
    let _ = writeln!(
        s,
        "| features | {} | {NUM_FEATURES} |",
        fmt_t(t("features"))
    );
    let _ = writeln!(
        s,
        "| mean SoftStar test convergence | about {} s | {:.3} s (max {:.3} s; {} of {} converged within {}) |",
        fmt_t(t("softstar_mean_test_convergence_seconds_about")),
        m.conv.mean_seconds,
        m.conv.max_seconds,
        m.conv.converged,
        test,
        fmt_seconds(m.plan.convergence_cap_seconds)
    );
    for tr in m.trained {
        let hours = thesis_f64(&format!("/soccer/train_hours_25_epochs/{}", tr.method));
        let _ = writeln!(
            s,
            "| training time, {} | {} h for 25 epochs | {} for {} epochs ({} per epoch) |",
            comparison::label_of(tr.method),
            fmt_t(hours),
            fmt_seconds(tr.train_seconds),
            tr.test.len(),
            fmt_seconds(tr.train_seconds / tr.test.len().max(1) as f64)
        );
    }
    let _ = writeln!(
        s,
        "\nData: loaded and extracted in {} ({} possessions the process could not take).",
        fmt_seconds(m.data.load_seconds),
        m.data.rejected.len()
    );
    for (source, st) in &m.data.sources {
        let mix: Vec<String> = st
            .stats
            .action_mix
            .iter()
            .map(|(k, n)| format!("{} {n}", k.name()))
            .collect();
        let _ = writeln!(
            s,
            "- {source} (`{}`): {} matches, {} possessions, {:.2} actions each (max {}); {}",
            st.folder,
            st.matches,
            st.stats.possessions,
            st.stats.mean_actions,
            st.stats.max_actions,
            mix.join(", ")
        );
    }
    let _ = writeln!(
        s,
        "\nTraining: {} epochs, mini-batches of {}, Adagrad step {} with Nesterov momentum, theta >= 0, from every weight 0.2 and the end transition 3. Budget of one inference: SoftStar (eps = {EPSILON} nats, after a greedy dive) {} expansions (each state has 1,434 moves), each sampling baseline SoftStar's mean wall-clock time per inference, {} (equal compute). Test log-loss `cost(possession) + ln Z` by the same SoftStar ({} expansions) for every method's weights; at the starting weights {:.2} nats.\n",
        m.plan.epochs,
        m.plan.batch_size,
        m.plan.step_size,
        m.plan.softstar_max_pops,
        fmt_seconds(m.baseline_cap),
        m.plan.eval_max_pops,
        m.at_theta0
    );
    let _ = writeln!(
        s,
        "| method | test log-loss per epoch (lower end) | final, SoftStar to eps | training stopped |\n|---|---|---|---|"
    );
    for (tr, fin) in m.trained.iter().zip(m.finals) {
        let per: Vec<String> = tr
            .test
            .iter()
            .map(|e| format!("{:.2}", e.mean_log_loss))
            .collect();
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            comparison::label_of(tr.method),
            per.join(", "),
            comparison::interval(fin),
            tr.error.as_deref().unwrap_or("-")
        );
    }
    if let (Some(ss), Some(rest)) = (m.finals.first(), m.finals.get(1..)) {
        let verdicts: Vec<String> = m.trained[1..]
            .iter()
            .zip(rest)
            .map(|(tr, e)| {
                let name = comparison::label_of(tr.method);
                if e.mean_log_loss > ss.mean_log_loss_upper {
                    format!("{name}: worse, certified (intervals do not overlap)")
                } else if e.mean_log_loss_upper < ss.mean_log_loss {
                    format!("{name}: better, certified")
                } else if e.mean_log_loss.is_nan() {
                    format!("{name}: no finite test log-loss")
                } else {
                    format!("{name}: not separated (intervals overlap)")
                }
            })
            .collect();
        let _ = writeln!(
            s,
            "\nSoftStar's final test log-loss {} against: {}.\n",
            comparison::interval(ss),
            verdicts.join("; ")
        );
    }
    let _ = writeln!(
        s,
        "Inference efficiency (Fig. 5.3 right) on {}:\n",
        m.trace_item.label()
    );
    let _ = writeln!(
        s,
        "| method | final estimate of d_soft(goal) | seconds | converged |\n|---|---|---|---|"
    );
    for tr in m.traces {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} |",
            tr.method,
            tr.points.last().map_or_else(
                || tr.error.clone().unwrap_or_else(|| "-".into()),
                |p| format!("{:.3}", p[1])
            ),
            if tr.seconds.is_finite() {
                fmt_seconds(tr.seconds)
            } else {
                "-".into()
            },
            tr.converged
        );
    }
    let _ = writeln!(
        s,
        "\nWhy the methods differ: mean ball actions, shots and ends per possession at SoftStar's learned weights, demonstrated and as each engine expects them within its training budget (and a SoftStar with 20 times that budget). The gradient of each count is `demonstrated - expected`: an engine that under-counts actions keeps pushing their costs down, towards weights where `Z` cannot be certified finite, and the guard then refuses the step.\n"
    );
    let _ = writeln!(
        s,
        "| source | ball actions | shots | ends | no estimate | unconverged |"
    );
    let _ = writeln!(s, "|---|---|---|---|---|---|");
    for c in m.counts {
        let name = match c.source.as_str() {
            "demonstrations" => "demonstrations",
            "softstar_20x_budget" => "SoftStar, 20x budget",
            other => comparison::label_of(other),
        };
        let f = |v: f64, digits: usize| {
            if v.is_nan() {
                "-".to_owned()
            } else {
                format!("{v:.digits$}")
            }
        };
        let _ = writeln!(
            s,
            "| {name} | {} | {} | {} | {} | {} |",
            f(c.means[0], 2),
            f(c.means[1], 3),
            f(c.means[2], 3),
            c.failed,
            c.unconverged
        );
    }
    let _ = writeln!(s, "\nWhat the learned (SoftStar) weights say:\n");
    for line in &m.interp.sentences {
        let _ = writeln!(s, "- {line}");
    }
    let _ = writeln!(s);
    for f in m.figures {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            let _ = writeln!(s, "![{name}]({name})");
        }
    }
    s
}
