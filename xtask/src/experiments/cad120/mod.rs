//! The CAD-120 experiment (thesis ch. 6, Figures 6.1-6.2, Table 6.I and the execution-time
//! paragraph): inverse LQR intent and target prediction for household activities, on a real
//! CAD-120 folder (`--cad120 DIR`) or on data from the seeded simulator of `domains-cad120`.
//! See `docs/cad120-experiment.md` for every choice.

mod eval;
mod intent;
mod report;

use std::collections::{BTreeMap, BTreeSet};
use std::time::Instant;

use anyhow::{Context as _, Result, anyhow, bail};
use domains_cad120::{
    Dataset, HandSegment, Intention, NUM_INTENTIONS, PreprocessParams, SimulatorParams,
    TargetModel, figure_tracks, load_dataset, preprocess, simulate, training_demonstrations,
};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use serde::Serialize;
use serde_json::json;

use super::{Context, Experiment, ExperimentReport};
use crate::plot::{LineChart, Series};

use self::eval::{Models, RepResult, Split};

/// Seed of the simulator, the splits, the fits and the target sampling.
const SEED: u64 = 20_160_612;
/// The Markov prior's start symbol (index after the nine intentions).
const START: usize = NUM_INTENTIONS;
/// Additive smoothing of the Markov counts (eq. 6.9 has none; without it an unseen triple
/// would give the true next intention probability 0 and an infinite log-loss).
const MARKOV_SMOOTHING: f64 = 0.1;
/// Ridge of the endpoint Gaussians (m^2: a 1 cm floor).
const TARGET_RIDGE: f64 = 1e-4;
/// Strengths of the distance prior tried on the training data (per metre).
const ALPHA_GRID: [f64; 7] = [0.5, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0];
/// Share of the training videos held out to choose the prior strength and the temperature.
const CALIBRATION_FRACTION: f64 = 0.3;
/// Likelihood temperatures tried (1 = eq. 6.7 as printed).
const BETA_GRID: [f64; 8] = [1.0, 0.5, 0.25, 0.1, 0.05, 0.02, 0.01, 0.005];
/// Observed fractions of the log-loss curves (the table's are a subset).
const CURVE_FRACTIONS: [f64; 10] = [0.1, 0.2, 0.3, 0.4, 0.5, 0.6, 0.7, 0.8, 0.9, 1.0];
/// Observed fractions of Table 6.I.
const TABLE_FRACTIONS: [f64; 5] = [0.2, 0.4, 0.6, 0.8, 1.0];

/// Sizes of one run.
#[derive(Debug, Clone, Serialize)]
pub struct Plan {
    /// Simulated subjects and videos per subject and activity (ignored for real data).
    pub subjects: usize,
    pub videos_per_activity: usize,
    /// Seeded repetitions (split, fit, targets) for the standard errors.
    pub repetitions: usize,
    /// Target samples per (intention, anchor) group.
    pub samples_per_group: usize,
    /// Fitting iterations per intention model.
    pub fit_iterations: usize,
    /// L1 weight of the fit (cost units per demonstrated step).
    pub fit_l1: f64,
    /// Keep every `frame_step`-th frame (30 fps recordings).
    pub frame_step: usize,
    /// Test fraction of the videos.
    pub test_fraction: f64,
    /// Simulated videos drawn in the trajectory figure.
    pub figure_videos: usize,
}

impl Plan {
    fn new(quick: bool) -> Self {
        if quick {
            Self {
                subjects: 4,
                videos_per_activity: 1,
                repetitions: 2,
                samples_per_group: 4,
                fit_iterations: 400,
                fit_l1: 5e-2,
                frame_step: 2,
                test_fraction: 0.1,
                figure_videos: 3,
            }
        } else {
            Self {
                subjects: 4,
                videos_per_activity: 3,
                repetitions: 10,
                samples_per_group: 8,
                fit_iterations: 500,
                fit_l1: 5e-2,
                frame_step: 2,
                test_fraction: 0.1,
                figure_videos: 4,
            }
        }
    }
}

/// The model keys, in report order, with their labels.
pub const MODELS: [(&str, &str); N_MODELS] = [
    ("distance_prior", "distance prior"),
    ("activity_prior", "activity (Markov) prior"),
    ("full_prior", "full prior"),
    ("lqr_flat", "LQR, flat prior"),
    ("lqr_distance", "LQR + distance"),
    ("lqr_activity", "LQR + activity"),
    ("lqr_full", "LQR + full prior"),
    ("lqr_full_untempered", "LQR + full prior, untempered"),
];

/// Number of predictors compared. The LQR rows but the last use the likelihood temperature
/// chosen on training data; the last is eq. 6.7 as printed.
pub const N_MODELS: usize = 8;

/// Where the data came from.
fn data(ctx: &Context, plan: &Plan) -> Result<(Dataset, &'static str, String)> {
    if let Some(dir) = &ctx.cad120 {
        if !dir.is_dir() {
            bail!(
                "--cad120 folder {} does not exist (or is not a folder)",
                dir.display()
            );
        }
        let d =
            load_dataset(dir).with_context(|| format!("loading CAD-120 from {}", dir.display()))?;
        if d.videos.is_empty() {
            bail!("no CAD-120 videos found under {}", dir.display());
        }
        Ok((d, "real", dir.display().to_string()))
    } else {
        let params = SimulatorParams {
            subjects: plan.subjects,
            repetitions: plan.videos_per_activity,
            ..SimulatorParams::default()
        }
        .validate()?;
        Ok((
            simulate(&params, SEED),
            "simulated",
            format!(
                "seeded simulator of domains-cad120 (seed {SEED}, {} subjects x 10 activities x {})",
                plan.subjects, plan.videos_per_activity
            ),
        ))
    }
}

/// A seeded split of the videos: about `fraction` of them for testing, grown until every
/// intention present in the data has a test segment.
fn split(segments: &[HandSegment], videos: usize, fraction: f64, seed: u64) -> Result<Split> {
    let mut order: Vec<usize> = (0..videos)
        .filter(|v| segments.iter().any(|s| s.video == *v))
        .collect();
    order.shuffle(&mut ChaCha8Rng::seed_from_u64(seed));
    let present: BTreeSet<Intention> = segments.iter().map(|s| s.intention).collect();
    let n_test = ((fraction * order.len() as f64).round() as usize).max(1);
    let mut test: BTreeSet<usize> = order.iter().take(n_test).copied().collect();
    let covered = |test: &BTreeSet<usize>| -> BTreeSet<Intention> {
        segments
            .iter()
            .filter(|s| test.contains(&s.video))
            .map(|s| s.intention)
            .collect()
    };
    for &v in order.iter().skip(n_test) {
        let have = covered(&test);
        if have.len() == present.len() {
            break;
        }
        if segments
            .iter()
            .any(|s| s.video == v && !have.contains(&s.intention))
        {
            test.insert(v);
        }
    }
    let train: Vec<usize> = (0..segments.len())
        .filter(|&i| !test.contains(&segments[i].video))
        .collect();
    let test_segs: Vec<usize> = (0..segments.len())
        .filter(|&i| test.contains(&segments[i].video))
        .collect();
    for i in present {
        if !train.iter().any(|&k| segments[k].intention == i) {
            bail!("intention {i} has no training segment left after the test split");
        }
    }
    Ok(Split {
        train,
        test: test_segs,
        test_videos: test.len(),
    })
}

/// A seeded split of the training segments `train` by video: about `fraction` of their
/// videos for calibration (`test`), skipping any video whose removal would leave an
/// intention without a segment to fit on.
fn calibration_split(
    segments: &[HandSegment],
    train: &[usize],
    fraction: f64,
    seed: u64,
) -> Result<Split> {
    let mut videos: Vec<usize> = train.iter().map(|&i| segments[i].video).collect();
    videos.sort_unstable();
    videos.dedup();
    videos.shuffle(&mut ChaCha8Rng::seed_from_u64(seed ^ 0xca1b));
    let want = ((fraction * videos.len() as f64).round() as usize).max(1);
    let mut left: BTreeMap<Intention, usize> = BTreeMap::new();
    for &i in train {
        *left.entry(segments[i].intention).or_default() += 1;
    }
    let mut held: BTreeSet<usize> = BTreeSet::new();
    for v in videos {
        if held.len() == want {
            break;
        }
        let mut after = left.clone();
        for &i in train.iter().filter(|&&i| segments[i].video == v) {
            if let Some(c) = after.get_mut(&segments[i].intention) {
                *c -= 1;
            }
        }
        if after.values().all(|&c| c > 0) {
            left = after;
            held.insert(v);
        }
    }
    if held.is_empty() {
        bail!("no training video can be held out for calibration without losing an intention");
    }
    let (test, fit): (Vec<usize>, Vec<usize>) = train
        .iter()
        .partition(|&&i| held.contains(&segments[i].video));
    Ok(Split {
        train: fit,
        test,
        test_videos: held.len(),
    })
}

/// Trains everything one repetition needs.
fn train(
    pre_segments: &[HandSegment],
    split: &Split,
    dt: f64,
    plan: &Plan,
    seed: u64,
) -> Result<(Models, f64)> {
    let train_segs: Vec<HandSegment> = split
        .train
        .iter()
        .map(|&i| pre_segments[i].clone())
        .collect();
    let demos = training_demonstrations(&train_segs)?;
    if let Some(i) = demos.iter().position(Vec::is_empty) {
        let name = Intention::from_index(i).map_or("?", Intention::name);
        bail!("intention {name} has no training demonstrations");
    }
    let started = Instant::now();
    let longest = pre_segments
        .iter()
        .map(|s| s.actions.ncols())
        .max()
        .unwrap_or(1);
    let horizon = 2 * longest + 20;
    let fitted = intent::fit_all(&demos, dt, plan.fit_iterations, plan.fit_l1, seed, horizon)?;
    let train_seconds = started.elapsed().as_secs_f64();
    let shifts: Vec<f64> = fitted.iter().map(|f| f.1).collect();
    let models = fitted.into_iter().map(|f| f.0).collect();
    let targets = TargetModel::fit(&train_segs, TARGET_RIDGE)?;
    let mut sequences: Vec<Vec<usize>> = Vec::new();
    let mut last_video = usize::MAX;
    for s in &train_segs {
        if s.video != last_video {
            sequences.push(vec![START, START]);
            last_video = s.video;
        }
        if let Some(seq) = sequences.last_mut() {
            seq.push(s.intention.index());
        }
    }
    let markov = intent::markov_prior(NUM_INTENTIONS + 1, &sequences, MARKOV_SMOOTHING)?;
    let predictor = intent::predictor(models, horizon)?;
    Ok((
        Models {
            predictor,
            targets,
            markov,
            alpha: 1.0,
            beta: 1.0,
            shifts,
        },
        train_seconds,
    ))
}

/// The CAD-120 experiment.
pub struct Cad120;

impl Experiment for Cad120 {
    fn name(&self) -> &'static str {
        "cad120"
    }

    fn description(&self) -> &'static str {
        "household activities (CAD-120): inverse-LQR intent and target prediction (thesis Figs. 6.1-6.2, Table 6.I)"
    }

    #[allow(clippy::too_many_lines, reason = "the experiment's steps, in order")]
    fn run(&self, ctx: &Context) -> Result<ExperimentReport> {
        let started = Instant::now();
        let plan = Plan::new(ctx.quick);
        let spinner = ctx.spinner("cad120: data");
        let (dataset, source, source_note) = data(ctx, &plan)?;
        let params = PreprocessParams {
            frame_step: plan.frame_step,
            ..PreprocessParams::default()
        }
        .validate()?;
        let pre = preprocess(&dataset, &params)?;
        spinner.finish_and_clear();
        if pre.segments.is_empty() {
            bail!("preprocessing left no intention segments");
        }
        ctx.log(format!(
            "cad120: {source} data, {} videos, {} intention segments (counts {:?}), dt {:.4} s",
            dataset.videos.len(),
            pre.segments.len(),
            pre.counts(),
            pre.dt
        ));
        let mut reps: Vec<RepResult> = Vec::new();
        let bar = ctx.bar(plan.repetitions as u64, "cad120 repetitions");
        for r in 0..plan.repetitions {
            let seed = SEED + 1 + r as u64;
            let sp = split(
                &pre.segments,
                dataset.videos.len(),
                plan.test_fraction,
                seed,
            )?;
            let (mut models, train_seconds) = train(&pre.segments, &sp, pre.dt, &plan, seed)?;
            // The prior strength and the likelihood temperature are chosen on held-out
            // training videos, with models fitted on the rest: in-sample, the LQR likelihood
            // looks better than it is on new data and the temperature would come out too high.
            let cal = calibration_split(&pre.segments, &sp.train, CALIBRATION_FRACTION, seed)?;
            let (mut cal_models, _) = train(&pre.segments, &cal, pre.dt, &plan, seed)?;
            let calibration = |models: &Models, beta: bool| -> Result<f64> {
                let ev = eval::Evaluator {
                    dataset: &dataset,
                    segments: &pre.segments,
                    models,
                    plan: &plan,
                    dt: pre.dt,
                    seed,
                };
                if beta {
                    ev.choose_beta(&cal.test, &BETA_GRID)
                } else {
                    ev.choose_alpha(&cal.test, &ALPHA_GRID)
                }
            };
            let alpha = calibration(&cal_models, false)?;
            cal_models.alpha = alpha;
            models.alpha = alpha;
            models.beta = calibration(&cal_models, true)?;
            let ev = eval::Evaluator {
                dataset: &dataset,
                segments: &pre.segments,
                models: &models,
                plan: &plan,
                dt: pre.dt,
                seed,
            };
            let mut res = ev.run(&sp, &CURVE_FRACTIONS, &TABLE_FRACTIONS, r == 0)?;
            res.train_seconds = train_seconds;
            res.shifts.clone_from(&models.shifts);
            ctx.log(format!(
                "  repetition {r}: {} test trajectories from {} videos, fit {:.2} s, alpha {}, LQR+full log-loss at 100% {:.3}",
                sp.test.len(),
                sp.test_videos,
                train_seconds,
                models.alpha,
                res.current.get("lqr_full").and_then(|v| v.last()).copied().unwrap_or(f64::NAN)
            ));
            reps.push(res);
            bar.inc(1);
        }
        bar.finish_and_clear();
        let summary = report::Summary::new(&reps, &CURVE_FRACTIONS, &TABLE_FRACTIONS)?;

        // Figures.
        let mut figures = Vec::new();
        let mut figure = |name: &str, chart: &LineChart| -> Result<()> {
            let path = ctx.out_dir.join(name);
            chart.write_svg(&path, (900, 560))?;
            figures.push(path);
            Ok(())
        };
        let label = if source == "simulated" {
            " (simulated data)"
        } else {
            ""
        };
        for (key, fig, what) in [
            ("current", "6.1", "current target"),
            ("next", "6.2", "next target"),
        ] {
            let curves = if key == "current" {
                &summary.current
            } else {
                &summary.next
            };
            let series = MODELS
                .iter()
                .filter(|(m, _)| *m != "activity_prior" || key == "current")
                .filter_map(|(m, l)| {
                    curves.get(*m).map(|v| Series {
                        name: (*l).to_owned(),
                        points: CURVE_FRACTIONS
                            .iter()
                            .map(|f| 100.0 * f)
                            .zip(v.iter().copied())
                            .collect(),
                    })
                })
                .collect();
            figure(
                &format!("cad120_{key}_target_logloss.svg"),
                &LineChart {
                    title: format!("Fig. {fig}: mean log-loss of the {what}{label}"),
                    x_label: "% of the sub-activity observed".into(),
                    y_label: "mean log-loss (nats)".into(),
                    log_x: false,
                    log_y: false,
                    series,
                },
            )
            .with_context(|| format!("figure {fig}"))?;
        }
        let tracks = figure_tracks(&dataset, plan.figure_videos);
        if !tracks.is_empty() {
            let series = tracks
                .iter()
                .map(|t| Series {
                    name: format!("{} ({}, {:?} hand)", t.video_id, t.activity.label(), t.hand),
                    points: t.positions.iter().map(|p| (p[0], p[2])).collect(),
                })
                .collect();
            figure(
                "cad120_trajectories.svg",
                &LineChart {
                    title: format!(
                        "Hand tracks seen from above, first {} videos{label}",
                        tracks.len()
                    ),
                    x_label: "x (mm, right)".into(),
                    y_label: "z (mm, depth)".into(),
                    log_x: false,
                    log_y: false,
                    series,
                },
            )?;
        }

        let r0 = &reps[0];
        let json = json!({
            "data": source,
            "source": source_note,
            "config": plan,
            "seed": SEED,
            "videos": dataset.videos.len(),
            "segments": pre.segments.len(),
            "segments_per_intention": Intention::ALL.iter().map(|i| (i.name().to_owned(), json!(pre.counts()[i.index()]))).collect::<serde_json::Map<_, _>>(),
            "skipped_segments": pre.skipped,
            "dt": pre.dt,
            "test_trajectories": r0.test_trajectories,
            "test_trajectories_per_repetition": reps.iter().map(|r| r.test_trajectories).collect::<Vec<_>>(),
            "test_videos_per_repetition": reps.iter().map(|r| r.test_videos).collect::<Vec<_>>(),
            "distance_alpha_per_repetition": reps.iter().map(|r| r.alpha).collect::<Vec<_>>(),
            "likelihood_temperature_per_repetition": reps.iter().map(|r| r.beta).collect::<Vec<_>>(),
            "residual_lag1_autocorrelation_per_repetition": reps.iter().map(|r| r.residual_autocorrelation).collect::<Vec<_>>(),
            "stabilising_shift_per_repetition": reps.iter().map(|r| r.shifts.iter().map(|x| if x.is_finite() { json!(x) } else { json!("projected") }).collect::<Vec<_>>()).collect::<Vec<_>>(),
            "observed_fractions": CURVE_FRACTIONS,
            "table_fractions": TABLE_FRACTIONS,
            "current_target_logloss": summary.current,
            "next_target_logloss": summary.next,
            "next_target_trajectories": r0.next_trajectories,
            "skipped_evaluations": reps.iter().map(|r| r.skipped).sum::<usize>(),
            "table": summary.table_json(),
            "lqr_full_beats_both_priors_at_every_fraction": summary.lqr_full_beats_priors(),
            "inference_seconds_total": r0.inference_seconds,
            "inference_fractions": TABLE_FRACTIONS,
            "inference_targets_scored": r0.inference_targets,
            "targets_per_second": r0.inference_targets as f64 / r0.inference_seconds.max(1e-12),
            "trajectory_predictions_per_second": r0.inference_predictions as f64 / r0.inference_seconds.max(1e-12),
            "inference_check": {
                "current_log_posterior_max_abs_difference": r0.inference_current_max_difference,
                "next_target_probability_max_abs_difference": r0.inference_next_max_difference,
            },
            "train_seconds": r0.train_seconds,
            "train_seconds_per_repetition": reps.iter().map(|r| r.train_seconds).collect::<Vec<_>>(),
            "seconds": started.elapsed().as_secs_f64(),
        });
        check_json(&json)?;
        let markdown = report::markdown(&report::MarkdownInput {
            quick: ctx.quick,
            source,
            source_note: &source_note,
            plan: &plan,
            videos: dataset.videos.len(),
            segments: pre.segments.len(),
            reps: &reps,
            summary: &summary,
            figures: &figures,
            seconds: started.elapsed().as_secs_f64(),
        });
        Ok(ExperimentReport {
            markdown,
            json,
            figures,
        })
    }
}

/// The keys `cad120.json` promises (issue 7), with the type each must have.
const REQUIRED_KEYS: [(&str, &str); 10] = [
    ("test_trajectories", "number"),
    ("observed_fractions", "array"),
    ("current_target_logloss", "object"),
    ("next_target_logloss", "object"),
    ("table", "object"),
    ("inference_seconds_total", "number"),
    ("targets_per_second", "number"),
    ("train_seconds", "number"),
    ("data", "string"),
    ("seconds", "number"),
];

fn check_json(json: &serde_json::Value) -> Result<()> {
    for (key, kind) in REQUIRED_KEYS {
        let v = json
            .get(key)
            .ok_or_else(|| anyhow!("cad120.json lacks `{key}`"))?;
        let ok = match kind {
            "number" => v.is_number(),
            "object" => v.is_object(),
            "array" => v.is_array(),
            "string" => v.is_string(),
            _ => false,
        };
        if !ok {
            return Err(anyhow!("cad120.json `{key}` is not a {kind}: {v}"));
        }
    }
    if !matches!(json["data"].as_str(), Some("simulated" | "real")) {
        return Err(anyhow!("cad120.json `data` must be `simulated` or `real`"));
    }
    let n = json["observed_fractions"].as_array().map_or(0, Vec::len);
    for key in ["current_target_logloss", "next_target_logloss"] {
        for (m, _) in MODELS {
            if m == "activity_prior" && key == "next_target_logloss" {
                continue;
            }
            let len = json[key]
                .get(m)
                .and_then(serde_json::Value::as_array)
                .map(Vec::len);
            if len != Some(n) {
                return Err(anyhow!(
                    "cad120.json `{key}` lacks a list of {n} values for `{m}`"
                ));
            }
        }
    }
    for seg in ["with_segmentation", "without_segmentation"] {
        for f in TABLE_FRACTIONS {
            let e = json["table"][seg]
                .get(report::fraction_key(f))
                .ok_or_else(|| anyhow!("cad120.json `table.{seg}` lacks fraction {f}"))?;
            for k in ["accuracy", "macro_precision", "macro_recall", "stderr"] {
                if e.get(k).is_none() {
                    return Err(anyhow!("cad120.json `table.{seg}.{f}` lacks `{k}`"));
                }
            }
        }
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn check_json_rejects_missing_keys() {
        let err = check_json(&json!({"data": "simulated"})).expect_err("incomplete");
        assert!(err.to_string().contains("test_trajectories"), "{err}");
    }

    #[test]
    fn split_covers_every_intention() {
        let params = SimulatorParams {
            subjects: 2,
            repetitions: 1,
            ..SimulatorParams::default()
        }
        .validate()
        .expect("valid");
        let d = simulate(&params, 3);
        let pre = preprocess(&d, &PreprocessParams::default().validate().expect("valid"))
            .expect("preprocess");
        let sp = split(&pre.segments, d.videos.len(), 0.1, 1).expect("split");
        let present: BTreeSet<Intention> = pre.segments.iter().map(|s| s.intention).collect();
        let test: BTreeSet<Intention> =
            sp.test.iter().map(|&i| pre.segments[i].intention).collect();
        assert_eq!(present, test);
        assert!(sp.train.iter().all(|i| !sp.test.contains(i)));
    }
}
