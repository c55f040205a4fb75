//! What the ch. 5 experiments (characters, soccer) share: the three training methods
//! (SoftStar, heuristic-guided sampling, approximate MaxEnt) run epoch by epoch from one
//! starting point, the test log-loss of every method's weights evaluated by the same SoftStar,
//! the inference-efficiency trace (SoftStar, unguided, beam, MCMC) and SoftStar's convergence
//! time over a test set.

use std::fmt::Display;
use std::path::Path;
use std::time::{Duration, Instant};

use anyhow::Result;
use indicatif::ProgressBar;
use ioc_core::learner::{EpochStats, Progress};
use ioc_core::{Example, Inference, InferenceEngine, LearnerParams, Model, ThetaBox};
use rayon::prelude::*;
use serde::Serialize;
use softstar::SoftStarParams;

use super::Context;
use crate::plot::{LineChart, Series};

/// A test example with a name for reports.
pub trait TestCase: Sync {
    /// The decision process.
    type Graph: Model;
    /// The demonstration on its process.
    fn example(&self) -> &Example<Self::Graph>;
    /// A short name, e.g. `character 11, drawer 3`.
    fn label(&self) -> String;
}

/// A training method.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Method {
    SoftStar,
    HeuristicSampling,
    ApproxMaxEnt,
}

impl Method {
    pub const ALL: [Self; 3] = [Self::SoftStar, Self::HeuristicSampling, Self::ApproxMaxEnt];

    /// Key in the results JSON.
    pub const fn key(self) -> &'static str {
        match self {
            Self::SoftStar => "softstar",
            Self::HeuristicSampling => "heuristic_sampling",
            Self::ApproxMaxEnt => "approx_maxent",
        }
    }

    /// Name in reports.
    pub const fn label(self) -> &'static str {
        match self {
            Self::SoftStar => "SoftStar",
            Self::HeuristicSampling => "heuristic-guided sampling (Algorithm 3)",
            Self::ApproxMaxEnt => "approximate MaxEnt (Huang et al. 2015)",
        }
    }
}

/// How the methods are trained: the learner's settings, shared by all three.
#[derive(Debug, Clone, Serialize)]
pub struct TrainPlan {
    pub epochs: usize,
    pub batch_size: usize,
    pub step_size: f64,
    /// Seed of the learner's shuffling.
    pub seed: u64,
    /// Where every method starts.
    pub theta0: Vec<f64>,
    /// Box `0 <= theta <= theta_upper` (non-negative weights keep every cost positive).
    pub theta_upper: f64,
}

/// The inference-efficiency trace's settings.
#[derive(Debug, Clone, Serialize)]
pub struct TracePlan {
    /// Wall-clock cap of each method.
    pub cap_seconds: f64,
    /// SoftStar's greedy dive (`SoftStarParams::dive_steps`).
    pub dive_steps: usize,
    pub beam_width: usize,
    /// Seed of the MCMC chain.
    pub seed: u64,
}

/// The sampling baselines with a wall-clock budget of `seconds` per inference (equal compute
/// with SoftStar, see [`equal_compute`]).
pub fn baselines(seconds: f64, seed: u64) -> Result<(softvi::HeuristicVi, softvi::ApproxMaxEnt)> {
    let cap = Duration::from_secs_f64(seconds);
    let hvi = softvi::HeuristicViParams {
        max_iterations: u64::MAX / 2,
        time_limit: Some(cap),
        seed,
        ..softvi::HeuristicViParams::default()
    }
    .validate()?;
    let amax = softvi::ApproxMaxEntParams {
        max_iterations: usize::MAX / 2,
        time_limit: Some(cap),
        seed,
        ..softvi::ApproxMaxEntParams::default()
    }
    .validate()?;
    Ok((hvi, amax))
}

/// Equal compute: the wall-clock time one SoftStar inference took on average in training
/// (threads x training time / inferences), clamped to `[0.01 s, cap]`.
#[allow(clippy::cast_precision_loss, reason = "counts of inferences")]
pub fn equal_compute(soft: &Trained, train_len: usize, cap: f64) -> f64 {
    let per_inference = soft.train_seconds * rayon::current_num_threads() as f64
        / (soft.test.len().max(1) * train_len.max(1)) as f64;
    per_inference.clamp(0.01, cap)
}

/// Test log-loss of one weight vector, evaluated by SoftStar.
#[derive(Debug, Clone, Serialize)]
pub struct Evaluation {
    /// Mean `-ln P(demo)` over the test drawings SoftStar could evaluate: SoftStar's estimate,
    /// which is a lower bound (`ln Z >= lower`; each drawing's loss is also at least 0).
    pub mean_log_loss: f64,
    /// The certified upper end: the mean of each drawing's `loss + bound` (`inf` if any
    /// evaluated drawing has no bound).
    pub mean_log_loss_upper: f64,
    /// Drawings SoftStar could not evaluate within the cap (no mass reached the goal).
    pub failed: usize,
    /// Drawings where SoftStar stopped at the cap before its tolerance.
    pub unconverged: usize,
    /// Mean of SoftStar's error bounds (nats) over the evaluated drawings.
    pub mean_bound: f64,
    /// Why the first failed drawing failed.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub first_failure: Option<String>,
}

/// One drawing's test log-loss `cost(demo) + ln Z` from SoftStar's answer: the lower end
/// (SoftStar's estimate is a lower bound on `ln Z`, and a log-loss is never negative), whether
/// it converged, and the upper end (lower + bound); or why there is none.
pub type Term = std::result::Result<(f64, bool, f64), String>;

pub fn loss_term<I: TestCase, E: Display>(
    item: &I,
    answer: std::result::Result<Inference<<I::Graph as ioc_core::StateSpace>::State>, E>,
    theta: &[f64],
) -> Term {
    let inf = answer.map_err(|e| format!("{}: {e}", item.label()))?;
    let cost = ioc_core::numerics::dot(theta, item.example().feature_counts());
    let loss = cost + inf.log_partition;
    if loss.is_finite() {
        Ok((loss.max(0.0), inf.converged, loss + inf.bound))
    } else {
        Err(format!(
            "{}: no mass reached the goal within the budget",
            item.label()
        ))
    }
}

impl Evaluation {
    #[allow(clippy::cast_precision_loss, reason = "counts of drawings")]
    pub fn of(terms: &[Term]) -> Self {
        let ok: Vec<(f64, bool, f64)> = terms
            .iter()
            .filter_map(|t| t.as_ref().ok())
            .copied()
            .collect();
        let n = ok.len().max(1) as f64;
        Self {
            mean_log_loss: if ok.is_empty() {
                f64::NAN
            } else {
                ok.iter().map(|t| t.0).sum::<f64>() / n
            },
            failed: terms.len() - ok.len(),
            mean_log_loss_upper: if ok.is_empty() {
                f64::NAN
            } else {
                ok.iter().map(|t| t.2).sum::<f64>() / n
            },
            unconverged: ok.iter().filter(|t| !t.1).count(),
            mean_bound: ok.iter().map(|t| t.2 - t.0).sum::<f64>() / n,
            first_failure: terms.iter().find_map(|t| t.as_ref().err().cloned()),
        }
    }
}

/// Test log-loss of `theta` over `items`, with SoftStar (configure it without expected features:
/// the loss needs only `ln Z`, and then a domain's upper bound on the cost-to-go may tighten
/// the estimate); in parallel.
pub fn evaluate<I: TestCase>(
    items: &[&I],
    engine: &softstar::SoftStar,
    theta: &[f64],
) -> Evaluation {
    let terms: Vec<Term> = items
        .par_iter()
        .map(|item| loss_term(*item, engine.run(item.example().graph(), theta), theta))
        .collect();
    Evaluation::of(&terms)
}

/// An engine that refuses weights outside a domain's certified region (where `Z(theta)` is
/// not known to be finite), so that the learner treats a step there as divergent: it steps
/// back and shrinks its step (see `ioc_core::learner`, "Divergent steps"). Truncated
/// inference cannot see divergence itself — its lower bound on `Z` stays finite however far
/// the weights go past the boundary — so without the guard training walks out of the region
/// where any test log-loss can be certified.
pub struct Guarded<'a, E> {
    pub engine: &'a E,
    /// Whether `theta` is inside the certified region.
    pub certified: &'a (dyn Fn(&[f64]) -> bool + Sync),
}

impl<'a, E> Guarded<'a, E> {
    pub fn new(engine: &'a E, certified: &'a (dyn Fn(&[f64]) -> bool + Sync)) -> Self {
        Self { engine, certified }
    }
}

/// A guarded engine's error: the weights were refused, or the engine failed.
#[derive(Debug)]
pub enum GuardedError<E> {
    Uncertified,
    Engine(E),
}

impl<E: std::error::Error> Display for GuardedError<E> {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            Self::Uncertified => write!(f, "weights outside the certified region (Z may diverge)"),
            Self::Engine(e) => write!(f, "{e}"),
        }
    }
}

impl<E: std::error::Error + 'static> std::error::Error for GuardedError<E> {
    fn source(&self) -> Option<&(dyn std::error::Error + 'static)> {
        match self {
            Self::Uncertified => None,
            Self::Engine(e) => Some(e),
        }
    }
}

impl<E: InferenceEngine> InferenceEngine for Guarded<'_, E> {
    type Error = GuardedError<E::Error>;
    fn infer<G: Model>(
        &self,
        graph: &G,
        theta: &[f64],
    ) -> std::result::Result<Inference<G::State>, Self::Error> {
        if !(self.certified)(theta) {
            return Err(GuardedError::Uncertified);
        }
        self.engine
            .infer(graph, theta)
            .map_err(GuardedError::Engine)
    }
}

/// Mean counts of some features per example — demonstrated (`engine = None`) or expected by
/// `engine` under `theta` — and how many examples the engine gave no expectation for (failed)
/// or gave one without converging. The gradient of each feature is `demonstrated - expected`,
/// so an engine that under-counts a kind of move pushes its cost down.
#[derive(Debug, Clone, Serialize)]
pub struct MeanCounts {
    pub source: String,
    pub means: Vec<f64>,
    pub failed: usize,
    pub unconverged: usize,
}

#[allow(clippy::cast_precision_loss, reason = "counts of examples")]
pub fn mean_counts<E: InferenceEngine, I: TestCase>(
    source: &str,
    engine: Option<&E>,
    items: &[&I],
    theta: &[f64],
    features: &[usize],
) -> MeanCounts {
    let rows: Vec<Option<(Vec<f64>, bool)>> = items
        .par_iter()
        .map(|item| {
            let (f, converged) = match engine {
                None => (item.example().feature_counts().to_vec(), true),
                Some(e) => {
                    let out = e.infer(item.example().graph(), theta).ok()?;
                    (out.expected_features?, out.converged)
                }
            };
            Some((features.iter().map(|&k| f[k]).collect(), converged))
        })
        .collect();
    let ok: Vec<&(Vec<f64>, bool)> = rows.iter().flatten().collect();
    let n = ok.len() as f64; // no estimate at all: NaN means (null in JSON)
    MeanCounts {
        source: source.to_string(),
        means: (0..features.len())
            .map(|k| ok.iter().map(|r| r.0[k]).sum::<f64>() / n)
            .collect(),
        failed: rows.len() - ok.len(),
        unconverged: ok.iter().filter(|r| !r.1).count(),
    }
}

/// A progress bar over the mini-batches of one method's training.
struct Bar<'a>(&'a ProgressBar);

impl Progress for Bar<'_> {
    fn on_batch(&self, _epoch: usize, _batch: usize, _batches: usize, loss: f64) {
        self.0.inc(1);
        self.0.set_message(format!("batch log-loss {loss:.2}"));
    }
}

/// One method's training run.
#[derive(Debug, Clone, Serialize)]
pub struct Trained {
    pub method: &'static str,
    /// Seconds spent in training (not in evaluation).
    pub train_seconds: f64,
    /// Per epoch: mean training log-loss (at the look-ahead points).
    pub train_log_loss: Vec<f64>,
    /// Per epoch: test log-loss and how it was evaluated.
    pub test: Vec<Evaluation>,
    /// Per epoch: examples left out of their step (inference stopped before reaching the goal).
    pub skipped: Vec<usize>,
    /// Per epoch: step-backs after divergent evaluations.
    pub retries: Vec<usize>,
    pub theta: Vec<f64>,
    /// Why training stopped early, if it did.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

/// Trains `method` epoch by epoch (resuming from a checkpoint after each, so the test loss can
/// be measured between epochs), evaluating the test log-loss after every epoch.
#[allow(
    clippy::too_many_arguments,
    reason = "one call site; all are distinct inputs"
)]
pub fn train_method<E: InferenceEngine, I: TestCase>(
    ctx: &Context,
    method: Method,
    engine: &E,
    train: &[Example<I::Graph>],
    test: &[&I],
    eval: &softstar::SoftStar,
    plan: &TrainPlan,
    checkpoint: &Path,
) -> Trained
where
    I::Graph: Clone,
{
    // A fresh run every time: the timing must cover all epochs.
    let _ = std::fs::remove_file(checkpoint);
    let batches = train.len().div_ceil(plan.batch_size.min(train.len()));
    let bar = ctx.bar((batches * plan.epochs) as u64, method.label());
    let mut out = Trained {
        method: method.key(),
        train_seconds: 0.0,
        train_log_loss: Vec::new(),
        test: Vec::new(),
        skipped: Vec::new(),
        retries: Vec::new(),
        theta: plan.theta0.clone(),
        error: None,
    };
    for epoch in 1..=plan.epochs {
        let learner = LearnerParams::new()
            .epochs(epoch)
            .batch_size(plan.batch_size)
            .step_size(plan.step_size)
            .seed(plan.seed)
            .max_skipped_fraction(0.75)
            .theta_box(ThetaBox::Uniform {
                lower: 0.0,
                upper: plan.theta_upper,
            })
            .checkpoint(checkpoint)
            .validate();
        let started = Instant::now();
        let fitted = learner
            .map_err(anyhow::Error::from)
            .and_then(|l| Ok(l.fit_with_progress(train, engine, &plan.theta0, &Bar(&bar))?));
        out.train_seconds += started.elapsed().as_secs_f64();
        let fitted = match fitted {
            Ok(f) => f,
            Err(e) => {
                ctx.log(format!(
                    "  {}: training stopped at epoch {epoch}: {e:#}",
                    method.label()
                ));
                out.error = Some(format!("epoch {epoch}: {e:#}"));
                break;
            }
        };
        let last: Option<&EpochStats> = fitted.history.last();
        out.train_log_loss
            .push(last.map_or(f64::NAN, |h| h.mean_train_log_loss));
        out.skipped.push(last.map_or(0, |h| h.skipped));
        out.retries.push(last.map_or(0, |h| h.retries));
        out.theta = reported_weights(engine, train, fitted.theta, checkpoint);
        let ev = evaluate(test, eval, &out.theta);
        ctx.log(format!(
            "  {} epoch {epoch}: train {:.3}, test {:.3} nats ({} skipped in training; test: {} failed, {} unconverged, mean bound {:.3})",
            method.label(),
            out.train_log_loss.last().copied().unwrap_or(f64::NAN),
            ev.mean_log_loss,
            out.skipped.last().copied().unwrap_or(0),
            ev.failed,
            ev.unconverged,
            ev.mean_bound
        ));
        out.test.push(ev);
    }
    bar.finish_and_clear();
    out
}

/// The weights an epoch reports: its last iterate, unless the engine refuses it (a guarded
/// engine outside its certified region, see [`Guarded`]: the learner only finds out at its
/// next evaluation, in the next epoch) — then the learner's last successfully evaluated
/// point, where that next step restarts from.
fn reported_weights<E: InferenceEngine, G: Model>(
    engine: &E,
    train: &[Example<G>],
    theta: Vec<f64>,
    checkpoint: &Path,
) -> Vec<f64> {
    let Some(first) = train.first() else {
        return theta;
    };
    if engine.infer(first.graph(), &theta).is_ok() {
        return theta;
    }
    ioc_core::Checkpoint::load(checkpoint)
        .ok()
        .and_then(|c| c.last_good)
        .map_or(theta, |good| good.point)
}

/// One method's anytime estimate of `d_soft(goal)` on the trace drawing.
#[derive(Debug, Clone, Serialize)]
pub struct Trace {
    pub method: String,
    pub seconds: f64,
    pub converged: bool,
    pub d_soft: f64,
    /// `[seconds, estimate of d_soft(goal)]` (finite estimates only).
    pub points: Vec<[f64; 2]>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub error: Option<String>,
}

pub fn trace_of<E: InferenceEngine, G: Model>(
    method: &str,
    engine: &E,
    graph: &G,
    theta: &[f64],
) -> Trace {
    match engine.infer(graph, theta) {
        Ok(inf) => Trace {
            method: method.to_owned(),
            seconds: inf.seconds,
            converged: inf.converged,
            d_soft: inf.d_soft_goal(),
            points: inf
                .trace
                .iter()
                .filter(|p| p.log_partition.is_finite())
                .map(|p| [p.seconds, -p.log_partition])
                .collect(),
            error: None,
        },
        Err(e) => Trace {
            method: method.to_owned(),
            seconds: f64::NAN,
            converged: false,
            d_soft: f64::NAN,
            points: Vec::new(),
            error: Some(e.to_string()),
        },
    }
}

/// The inference-efficiency comparison (thesis Fig. 5.3) on `graph` under `theta`: SoftStar
/// (with its dive), unguided search, beam search and reversible-jump MCMC, `cap` each.
pub fn traces<G: Model>(
    ctx: &Context,
    what: &str,
    graph: &G,
    theta: &[f64],
    plan: &TracePlan,
) -> Result<Vec<Trace>> {
    let cap = Duration::from_secs_f64(plan.cap_seconds);
    let spinner = ctx.spinner(format!("inference trace on {what}"));
    let mut out = Vec::new();
    let base = SoftStarParams {
        time_limit: Some(cap),
        expected_features: false,
        ..SoftStarParams::new(1e-3)
    };
    spinner.set_message("inference trace: SoftStar");
    out.push(trace_of(
        "SoftStar",
        &SoftStarParams {
            dive_steps: plan.dive_steps,
            ..base.clone()
        }
        .validate()?,
        graph,
        theta,
    ));
    spinner.set_message("inference trace: unguided search");
    out.push(trace_of(
        "unguided search (h = 0)",
        &base.clone().unguided().validate()?,
        graph,
        theta,
    ));
    spinner.set_message("inference trace: beam search");
    let beam = SoftStarParams {
        beam_width: Some(plan.beam_width),
        refine_heuristic: false,
        ..base
    }
    .validate()?;
    out.push(trace_of(
        &format!("beam search (width {})", plan.beam_width),
        &beam,
        graph,
        theta,
    ));
    spinner.set_message("inference trace: MCMC");
    let mcmc = softvi::McmcParams {
        samples: u64::MAX / 2,
        time_limit: Some(cap),
        seed: plan.seed,
        ..softvi::McmcParams::default()
    }
    .validate()?;
    out.push(trace_of("reversible-jump MCMC", &mcmc, graph, theta));
    spinner.finish_and_clear();
    Ok(out)
}

/// SoftStar's convergence time on every test drawing under `theta` (one at a time, so the
/// times are not shared with other work).
#[derive(Debug, Clone, Serialize)]
pub struct Convergence {
    /// The test log-loss from the same runs.
    pub evaluation: Evaluation,
    pub seconds: Vec<f64>,
    pub converged: usize,
    pub mean_seconds: f64,
    pub max_seconds: f64,
    pub median_seconds: f64,
}

#[allow(clippy::cast_precision_loss, reason = "counts of drawings")]
pub fn convergence<I: TestCase>(
    ctx: &Context,
    test: &[&I],
    theta: &[f64],
    engine: &softstar::SoftStar,
) -> Convergence {
    let bar = ctx.bar(test.len() as u64, "SoftStar convergence over the test set");
    let mut seconds = Vec::new();
    let mut terms = Vec::new();
    for item in test {
        let started = Instant::now();
        let answer = engine.run(item.example().graph(), theta);
        seconds.push(started.elapsed().as_secs_f64());
        terms.push(loss_term(*item, answer, theta));
        bar.inc(1);
    }
    let evaluation = Evaluation::of(&terms);
    let converged = terms
        .iter()
        .filter(|t| t.as_ref().is_ok_and(|t| t.1))
        .count();
    bar.finish_and_clear();
    let mut sorted = seconds.clone();
    sorted.sort_by(f64::total_cmp);
    Convergence {
        evaluation,
        mean_seconds: seconds.iter().sum::<f64>() / seconds.len().max(1) as f64,
        max_seconds: sorted.last().copied().unwrap_or(f64::NAN),
        median_seconds: sorted.get(sorted.len() / 2).copied().unwrap_or(f64::NAN),
        seconds,
        converged,
    }
}

/// Test log-loss per epoch of every method (thesis Fig. 5.2; `figure` names the panel).
pub fn loss_chart(trained: &[Trained], at_theta0: f64, figure: &str) -> LineChart {
    LineChart {
        title: format!("Test log-loss per training epoch (thesis {figure})"),
        x_label: "epoch (0 = the shared starting weights)".into(),
        y_label: "mean test log-loss (nats), evaluated by SoftStar".into(),
        log_x: false,
        log_y: false,
        series: trained
            .iter()
            .map(|t| {
                let finite = t.test.iter().any(|ev| ev.mean_log_loss.is_finite());
                Series {
                    name: if finite {
                        label_of(t.method).to_owned()
                    } else {
                        format!("{} (no finite test log-loss)", label_of(t.method))
                    },
                    #[allow(clippy::cast_precision_loss, reason = "epoch numbers")]
                    points: std::iter::once((0.0, at_theta0))
                        .chain(
                            t.test
                                .iter()
                                .enumerate()
                                .map(|(e, ev)| ((e + 1) as f64, ev.mean_log_loss)),
                        )
                        .collect(),
                }
            })
            .collect(),
    }
}

/// `"[lower, upper] nats"` of an evaluation, with how many examples it could not evaluate.
pub fn interval(e: &Evaluation) -> String {
    let upper = if e.mean_log_loss_upper.is_finite() {
        format!("{:.2}", e.mean_log_loss_upper)
    } else {
        "inf".to_owned()
    };
    let failed = if e.failed > 0 {
        format!(", {} not evaluated", e.failed)
    } else {
        String::new()
    };
    format!("[{:.2}, {upper}] nats{failed}", e.mean_log_loss)
}

/// The report name of a method key.
pub fn label_of(key: &str) -> &'static str {
    Method::ALL
        .iter()
        .find(|m| m.key() == key)
        .map_or("?", |m| m.label())
}

/// Every method's anytime estimate of `d_soft(goal)` on `what` (thesis Fig. 5.3).
pub fn trace_chart(traces: &[Trace], what: &str, figure: &str) -> LineChart {
    LineChart {
        title: format!("Estimate of d_soft(goal) vs time on {what} (thesis {figure})"),
        x_label: "seconds".into(),
        y_label: "estimate of d_soft(goal) (nats)".into(),
        log_x: true,
        log_y: false,
        series: traces
            .iter()
            .map(|t| Series {
                name: t.method.clone(),
                points: t.points.iter().map(|p| (p[0], p[1])).collect(),
            })
            .collect(),
    }
}

/// SoftStar to `eps` after a greedy dive of `dive_steps`, stopped after `max_pops` expansions
/// (if any) or `cap` seconds (a safety net), with or without expected features (evaluations
/// need only `ln Z`).
pub fn softstar_engine(
    eps: f64,
    dive_steps: usize,
    max_pops: Option<u64>,
    cap: f64,
    expected_features: bool,
) -> Result<softstar::SoftStar> {
    SoftStarParams {
        max_pops,
        expected_features,
        time_limit: Some(Duration::from_secs_f64(cap)),
        dive_steps,
        ..SoftStarParams::new(eps)
    }
    .validate()
    .map_err(|e| anyhow::anyhow!("SoftStar parameters: {e}"))
}

/// Trains both sampling baselines (built by [`baselines`]), after SoftStar.
#[allow(
    clippy::too_many_arguments,
    reason = "the shared inputs of both experiments' training runs"
)]
pub fn train_baselines<I: TestCase, H: InferenceEngine, A: InferenceEngine>(
    ctx: &Context,
    (hvi, amax): (&H, &A),
    train: &[Example<I::Graph>],
    test: &[&I],
    eval: &softstar::SoftStar,
    plan: &TrainPlan,
    checkpoint: &dyn Fn(Method) -> std::path::PathBuf,
) -> [Trained; 2]
where
    I::Graph: Clone,
{
    let hvi_run = train_method(
        ctx,
        Method::HeuristicSampling,
        hvi,
        train,
        test,
        eval,
        plan,
        &checkpoint(Method::HeuristicSampling),
    );
    let amax_run = train_method(
        ctx,
        Method::ApproxMaxEnt,
        amax,
        train,
        test,
        eval,
        plan,
        &checkpoint(Method::ApproxMaxEnt),
    );
    [hvi_run, amax_run]
}

/// What both experiments measure after training, under SoftStar's learned `theta`: the
/// inference trace on one seeded random test example, SoftStar's convergence over the test set
/// (with `full_eval`: no work cap, a time cap as safety net), and the final comparison — every
/// method's weights evaluated by `full_eval` (SoftStar's own from the convergence runs).
pub struct AfterTraining<'a, I> {
    pub trace_item: &'a I,
    pub traces: Vec<Trace>,
    pub conv: Convergence,
    pub finals: Vec<Evaluation>,
}

/// See [`AfterTraining`].
pub fn after_training<'a, I: TestCase>(
    ctx: &Context,
    test: &[&'a I],
    trained: &[Trained],
    full_eval: &softstar::SoftStar,
    plan: &TracePlan,
) -> Result<AfterTraining<'a, I>> {
    use rand::SeedableRng;
    use rand::seq::IndexedRandom;
    let theta = &trained[0].theta;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(plan.seed);
    let trace_item = *test
        .choose(&mut rng)
        .ok_or_else(|| anyhow::anyhow!("no test example"))?;
    let traces = traces(
        ctx,
        &trace_item.label(),
        trace_item.example().graph(),
        theta,
        plan,
    )?;
    let conv = convergence(ctx, test, theta, full_eval);
    let spinner = ctx.spinner("final test log-loss of the baselines' weights");
    let finals = trained
        .iter()
        .map(|t| {
            if t.method == Method::SoftStar.key() {
                conv.evaluation.clone()
            } else {
                evaluate(test, full_eval, &t.theta)
            }
        })
        .collect();
    spinner.finish_and_clear();
    Ok(AfterTraining {
        trace_item,
        traces,
        conv,
        finals,
    })
}
