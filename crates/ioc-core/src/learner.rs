//! The maximum-entropy IOC learner: stochastic accelerated gradient descent with Adagrad step
//! sizes and Nesterov momentum (thesis ch. 5, after Duchi et al. 2011 and Sutskever et al. 2013).
//!
//! # Objective
//!
//! For examples `n = 1..N`, each a demonstration on its own graph, the learner minimises
//!
//! ```text
//! J(theta) = (1/N) sum_n -ln P_theta(demo_n) + (l2 / 2) |theta|^2 + l1 |theta|_1,
//! -ln P_theta(demo) = cost_theta(demo) - sum_t ln p(s_{t+1} | s_t, a_t) + log Z(theta)
//! ```
//!
//! (eq. 2.12 with transition probabilities; on deterministic graphs the middle term is 0 and
//! the loss is `cost(demo) - d_soft(goal)`). The gradient of one term is
//! `f(demo) - E_model[f]` (eq. 2.16 / 4.9 with the sign of a loss to minimise): the demonstrated
//! feature counts, computed once per example, minus the expected counts an
//! [`InferenceEngine`] returns.
//!
//! # Update
//!
//! Each mini-batch step, with `theta` the iterate, `v` the velocity, `mu` the momentum and
//! `G` the Adagrad accumulators (all per coordinate):
//!
//! ```text
//! y      = P(theta + mu v)                         (Nesterov look-ahead, projected on the box)
//! g      = mean over the batch of (f(demo) - E_y[f]) + l2 y
//! G     += g^2
//! eps    = scale * eta / (sqrt(G) + delta)
//! theta' = P(soft_threshold(y - eps g, eps l1))     (proximal L1, then the box)
//! v      = theta' - theta
//! ```
//!
//! This is Sutskever's form of Nesterov momentum (`theta' = theta + mu v - eps g(theta + mu v)`)
//! with proximal soft-thresholding for L1 (exact zeros, unlike a subgradient) and a projection
//! on the optional box. Mini-batch terms are computed in parallel with rayon and summed in a
//! fixed order, so a run is bit-for-bit reproducible for a given seed.
//!
//! # Divergent steps
//!
//! `Z(theta)` is finite only where the soft adjacency has spectral radius below 1 (ch. 4), so
//! a step can land where an engine reports divergence. When evaluating a look-ahead point
//! fails with a recoverable error (any engine error except the structural kinds of
//! [`Error`], see below) or gives a non-finite `log Z`, loss or expectation, the learner steps
//! back to the last point it evaluated successfully, multiplies `scale` by
//! [`LearnerParams::shrink`] (permanently), resets the velocity and retakes that step, up to
//! [`LearnerParams::max_retries`] times; then it fails with [`Error::LearningDiverged`]. As
//! `scale -> 0` the retaken step returns to a point that was finite for the previous batch;
//! the initial `theta0` has nothing to step back to, so its failure is final at once.
//! Structural errors (an [`Error`] anywhere in the engine error's source chain other than
//! `Divergent`, `NonFinite`, `NotConverged` or `LearningDiverged`, e.g. `GoalUnreachable`)
//! are returned immediately as [`Error::Engine`]. With
//! [`LearnerParams::max_skipped_fraction`] above 0, a step tolerates that share of its batch
//! failing recoverably (anytime engines under a time limit) and uses the other examples.
//!
//! # Checkpoints
//!
//! With [`LearnerParams::checkpoint`] set, the whole optimiser state is written after every
//! epoch (postcard, atomically through a temporary file and a rename), and [`Learner::fit`]
//! resumes from an existing file at that path. Shuffling uses a `ChaCha8` stream per epoch
//! (seed, epoch index), so a resumed run reproduces the uninterrupted one bit for bit.
//! Resuming checks only the parameter dimension and the number of examples; every other
//! setting comes from the [`Learner`] (so resume with the settings of the interrupted run).
//! A checkpoint that already holds [`LearnerParams::epochs`] epochs is returned as is:
//! delete it to train afresh.

use std::fs;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::time::Instant;

use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::graph::{Model, StateSpace, Successors, TransitionFeatures};
use crate::inference::InferenceEngine;
use crate::numerics::dot;

/// One training or test example: a demonstration together with the graph it was demonstrated
/// on (each demonstration may have its own graph, e.g. one skeleton per handwritten
/// character). Its feature counts and transition log-probability are computed once, here.
#[derive(Debug, Clone)]
pub struct Example<G: StateSpace> {
    graph: G,
    demo: Demonstration<G::State>,
    features: Vec<f64>,
    log_transition_prob: f64,
}

impl<G: Successors + TransitionFeatures> Example<G> {
    /// Pairs `demo` with `graph` after checking that it is a start-to-goal path of `graph`
    /// with finite feature counts and non-zero probability.
    pub fn new(graph: G, demo: Demonstration<G::State>) -> Result<Self> {
        demo.validate(&graph)?;
        let features = demo.feature_counts(&graph);
        if let Some(i) = features.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("feature {i} of the demonstration is {}", features[i]),
            });
        }
        let log_transition_prob = demo.log_transition_prob(&graph);
        if !log_transition_prob.is_finite() {
            return Err(Error::InvalidDemonstration {
                step: 0,
                reason: format!("the path's transition log-probability is {log_transition_prob}"),
            });
        }
        Ok(Self {
            graph,
            demo,
            features,
            log_transition_prob,
        })
    }

    /// Builds the demonstration from a state path (see [`Demonstration::from_states`]) and
    /// pairs it with `graph`.
    pub fn from_states(graph: G, states: Vec<G::State>) -> Result<Self> {
        let demo = Demonstration::from_states(&graph, states)?;
        Self::new(graph, demo)
    }
}

impl<G: StateSpace> Example<G> {
    /// The graph the demonstration lives on.
    pub const fn graph(&self) -> &G {
        &self.graph
    }

    /// The demonstration.
    pub const fn demo(&self) -> &Demonstration<G::State> {
        &self.demo
    }

    /// The demonstration's feature counts `sum_t f(s_t, a_t)`.
    #[must_use]
    pub fn feature_counts(&self) -> &[f64] {
        &self.features
    }

    /// `sum_t ln p(s_{t+1} | s_t, a_t)` along the demonstration (0 on deterministic graphs).
    #[must_use]
    pub const fn log_transition_prob(&self) -> f64 {
        self.log_transition_prob
    }

    /// Number of features of the graph.
    #[must_use]
    pub fn num_features(&self) -> usize {
        self.features.len()
    }

    /// The graph and the demonstration, giving up the cached feature counts.
    pub fn into_parts(self) -> (G, Demonstration<G::State>) {
        (self.graph, self.demo)
    }
}

/// A box constraint on the parameters, applied by projection after every step (and to
/// `theta0`). Infinite bounds are allowed.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub enum ThetaBox {
    /// The same interval for every coordinate.
    Uniform {
        /// Lower bound.
        lower: f64,
        /// Upper bound.
        upper: f64,
    },
    /// One interval per coordinate; both vectors must have the parameter dimension.
    PerCoordinate {
        /// Lower bounds.
        lower: Vec<f64>,
        /// Upper bounds.
        upper: Vec<f64>,
    },
}

impl ThetaBox {
    fn validate(&self) -> Result<()> {
        let check = |lo: f64, hi: f64| {
            if lo.is_nan() || hi.is_nan() || lo > hi {
                Err(Error::InvalidParameter {
                    name: "theta_box",
                    reason: format!("need lower <= upper and no NaN, got [{lo}, {hi}]"),
                })
            } else {
                Ok(())
            }
        };
        match self {
            Self::Uniform { lower, upper } => check(*lower, *upper),
            Self::PerCoordinate { lower, upper } => {
                if lower.len() != upper.len() {
                    return Err(Error::InvalidParameter {
                        name: "theta_box",
                        reason: format!("{} lower but {} upper bounds", lower.len(), upper.len()),
                    });
                }
                lower
                    .iter()
                    .zip(upper)
                    .try_for_each(|(&lo, &hi)| check(lo, hi))
            }
        }
    }

    /// Lower and upper bound vectors of dimension `k`.
    fn resolve(&self, k: usize) -> Result<(Vec<f64>, Vec<f64>)> {
        match self {
            Self::Uniform { lower, upper } => Ok((vec![*lower; k], vec![*upper; k])),
            Self::PerCoordinate { lower, upper } => {
                if lower.len() == k {
                    Ok((lower.clone(), upper.clone()))
                } else {
                    Err(Error::DimensionMismatch {
                        what: "theta_box".into(),
                        expected: k,
                        found: lower.len(),
                    })
                }
            }
        }
    }
}

/// Unchecked learner settings; [`validate`](Self::validate) turns them into a [`Learner`].
///
/// Every field is public and has a same-named builder method:
/// `LearnerParams::default().epochs(30).step_size(0.5).l2(1e-3).validate()?`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LearnerParams {
    /// Passes over the examples (`>= 1`). Default 20.
    pub epochs: usize,
    /// Adagrad base step size `eta` (`> 0`, finite). Default 0.1.
    pub step_size: f64,
    /// Nesterov momentum `mu` in `[0, 1)`. Default 0.9.
    pub momentum: f64,
    /// Examples per mini-batch (`>= 1`; capped at the number of examples). Default 16.
    pub batch_size: usize,
    /// L1 penalty weight (`>= 0`), applied by proximal soft-thresholding. Default 0.
    pub l1: f64,
    /// L2 penalty weight (`>= 0`): the objective gains `l2 / 2 * |theta|^2`. Default 0.
    pub l2: f64,
    /// Adagrad's `delta` in `eta / (sqrt(G) + delta)` (`> 0`). Default 1e-8.
    pub adagrad_epsilon: f64,
    /// Seed for shuffling the examples each epoch. Default 0.
    pub seed: u64,
    /// Where to write a checkpoint after every epoch, and to resume from. Default none.
    pub checkpoint: Option<PathBuf>,
    /// Step-backs allowed per step after a divergent evaluation. Default 10.
    pub max_retries: usize,
    /// Factor in `(0, 1)` applied to the step size at each step-back. Default 0.5.
    pub shrink: f64,
    /// Optional box on `theta`. Default none.
    pub theta_box: Option<ThetaBox>,
    /// Largest fraction in `[0, 1)` of a mini-batch's examples whose evaluation may fail with
    /// a recoverable error (e.g. an anytime engine stopped by its time limit before any mass
    /// reached the goal) and be left out of that step: the step then uses the mean over the
    /// others, and the epoch counts them in [`EpochStats::skipped`]. More failures than this,
    /// or a batch where nothing succeeds, is a divergent step as before. Default 0 (every
    /// failure counts).
    pub max_skipped_fraction: f64,
}

impl Default for LearnerParams {
    fn default() -> Self {
        Self {
            epochs: 20,
            step_size: 0.1,
            momentum: 0.9,
            batch_size: 16,
            l1: 0.0,
            l2: 0.0,
            adagrad_epsilon: 1e-8,
            seed: 0,
            checkpoint: None,
            max_retries: 10,
            shrink: 0.5,
            theta_box: None,
            max_skipped_fraction: 0.0,
        }
    }
}

impl LearnerParams {
    /// The defaults (see each field).
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }

    /// Sets [`epochs`](Self::epochs).
    #[must_use]
    pub const fn epochs(mut self, epochs: usize) -> Self {
        self.epochs = epochs;
        self
    }

    /// Sets [`step_size`](Self::step_size).
    #[must_use]
    pub const fn step_size(mut self, step_size: f64) -> Self {
        self.step_size = step_size;
        self
    }

    /// Sets [`momentum`](Self::momentum).
    #[must_use]
    pub const fn momentum(mut self, momentum: f64) -> Self {
        self.momentum = momentum;
        self
    }

    /// Sets [`batch_size`](Self::batch_size).
    #[must_use]
    pub const fn batch_size(mut self, batch_size: usize) -> Self {
        self.batch_size = batch_size;
        self
    }

    /// Sets [`l1`](Self::l1).
    #[must_use]
    pub const fn l1(mut self, l1: f64) -> Self {
        self.l1 = l1;
        self
    }

    /// Sets [`l2`](Self::l2).
    #[must_use]
    pub const fn l2(mut self, l2: f64) -> Self {
        self.l2 = l2;
        self
    }

    /// Sets [`adagrad_epsilon`](Self::adagrad_epsilon).
    #[must_use]
    pub const fn adagrad_epsilon(mut self, adagrad_epsilon: f64) -> Self {
        self.adagrad_epsilon = adagrad_epsilon;
        self
    }

    /// Sets [`seed`](Self::seed).
    #[must_use]
    pub const fn seed(mut self, seed: u64) -> Self {
        self.seed = seed;
        self
    }

    /// Sets [`checkpoint`](Self::checkpoint).
    #[must_use]
    pub fn checkpoint(mut self, path: impl Into<PathBuf>) -> Self {
        self.checkpoint = Some(path.into());
        self
    }

    /// Sets [`max_skipped_fraction`](Self::max_skipped_fraction).
    #[must_use]
    pub const fn max_skipped_fraction(mut self, fraction: f64) -> Self {
        self.max_skipped_fraction = fraction;
        self
    }

    /// Sets [`max_retries`](Self::max_retries).
    #[must_use]
    pub const fn max_retries(mut self, max_retries: usize) -> Self {
        self.max_retries = max_retries;
        self
    }

    /// Sets [`shrink`](Self::shrink).
    #[must_use]
    pub const fn shrink(mut self, shrink: f64) -> Self {
        self.shrink = shrink;
        self
    }

    /// Sets [`theta_box`](Self::theta_box).
    #[must_use]
    pub fn theta_box(mut self, theta_box: ThetaBox) -> Self {
        self.theta_box = Some(theta_box);
        self
    }

    /// Checks every setting; an invalid one gives [`Error::InvalidParameter`] naming it.
    pub fn validate(self) -> Result<Learner> {
        fn bad(name: &'static str, reason: String) -> Result<()> {
            Err(Error::InvalidParameter { name, reason })
        }
        if self.epochs == 0 {
            bad("epochs", "must be at least 1".into())?;
        }
        if !(self.step_size.is_finite() && self.step_size > 0.0) {
            bad(
                "step_size",
                format!("must be finite and > 0, got {}", self.step_size),
            )?;
        }
        if !(0.0..1.0).contains(&self.momentum) {
            bad(
                "momentum",
                format!("must be in [0, 1), got {}", self.momentum),
            )?;
        }
        if self.batch_size == 0 {
            bad("batch_size", "must be at least 1".into())?;
        }
        for (name, value) in [("l1", self.l1), ("l2", self.l2)] {
            if !(value.is_finite() && value >= 0.0) {
                bad(name, format!("must be finite and >= 0, got {value}"))?;
            }
        }
        if !(self.adagrad_epsilon.is_finite() && self.adagrad_epsilon > 0.0) {
            bad(
                "adagrad_epsilon",
                format!("must be finite and > 0, got {}", self.adagrad_epsilon),
            )?;
        }
        if !(self.shrink > 0.0 && self.shrink < 1.0) {
            bad("shrink", format!("must be in (0, 1), got {}", self.shrink))?;
        }
        if !(0.0..1.0).contains(&self.max_skipped_fraction) {
            bad(
                "max_skipped_fraction",
                format!("must be in [0, 1), got {}", self.max_skipped_fraction),
            )?;
        }
        if let Some(b) = &self.theta_box {
            b.validate()?;
        }
        Ok(Learner { params: self })
    }
}

/// Validated learner settings; build with [`LearnerParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct Learner {
    params: LearnerParams,
}

/// Statistics of one epoch.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct EpochStats {
    /// Epoch index, from 0.
    pub epoch: usize,
    /// Mean over all examples of `-ln P(demo)`, each at the look-ahead point of its mini-batch
    /// (regularisers not included).
    pub mean_train_log_loss: f64,
    /// Euclidean norm of the example-weighted mean of the mini-batch gradients (with the L2
    /// term, without L1).
    pub grad_norm: f64,
    /// Wall-clock seconds the epoch took.
    pub seconds: f64,
    /// Step-backs after divergent evaluations during the epoch.
    pub retries: usize,
    /// Example evaluations left out of their step (see
    /// [`LearnerParams::max_skipped_fraction`]).
    pub skipped: usize,
}

/// The learned parameters and the training history.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedModel {
    /// Learned cost weights.
    pub theta: Vec<f64>,
    /// One entry per completed epoch (including epochs restored from a checkpoint).
    pub history: Vec<EpochStats>,
}

/// Callbacks during [`Learner::fit_with_progress`]; every method defaults to doing nothing.
pub trait Progress: Sync {
    /// After each mini-batch step, with that batch's mean log-loss.
    fn on_batch(&self, epoch: usize, batch: usize, batches: usize, loss: f64) {
        let _ = (epoch, batch, batches, loss);
    }
    /// After each epoch (and after its checkpoint is written).
    fn on_epoch(&self, stats: &EpochStats) {
        let _ = stats;
    }
    /// Asked after each epoch: `true` ends training early (the checkpoint is already written,
    /// so a later `fit` resumes from there).
    fn should_stop(&self) -> bool {
        false
    }
}

/// A [`Progress`] that ignores everything.
#[derive(Debug, Clone, Copy, Default)]
pub struct NoProgress;

impl Progress for NoProgress {}

/// The last point the learner evaluated successfully and its (regularised) gradient: where a
/// step-back restarts from.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LastGood {
    /// The evaluated look-ahead point.
    pub point: Vec<f64>,
    /// Its mini-batch gradient, L2 term included.
    pub gradient: Vec<f64>,
}

/// The complete optimiser state after an epoch.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Checkpoint {
    /// Epochs completed.
    pub epoch: usize,
    /// Current iterate.
    pub theta: Vec<f64>,
    /// Nesterov velocity.
    pub velocity: Vec<f64>,
    /// Adagrad accumulators (sums of squared gradients).
    pub accumulators: Vec<f64>,
    /// Step-size multiplier (1, shrunk at every step-back).
    pub step_scale: f64,
    /// Where a step-back restarts from.
    pub last_good: Option<LastGood>,
    /// The shuffling seed in use (each epoch reshuffles from `(seed, epoch)`).
    pub seed: u64,
    /// Number of examples trained on.
    pub num_examples: usize,
    /// Statistics of the completed epochs.
    pub history: Vec<EpochStats>,
}

const CHECKPOINT_MAGIC: u64 = u64::from_le_bytes(*b"IOCLEARN");
const CHECKPOINT_VERSION: u32 = 1;

#[derive(Serialize)]
struct EnvelopeRef<'a> {
    magic: u64,
    version: u32,
    checkpoint: &'a Checkpoint,
}

#[derive(Deserialize)]
struct Envelope {
    magic: u64,
    version: u32,
    checkpoint: Checkpoint,
}

fn io_error(path: &Path, source: std::io::Error) -> Error {
    Error::Io {
        path: path.display().to_string(),
        source,
    }
}

impl Checkpoint {
    /// Writes the checkpoint atomically: to `path` + `.tmp`, synced, then renamed over `path`.
    /// Missing parent directories are created.
    pub fn save(&self, path: &Path) -> Result<()> {
        let bytes = postcard::to_stdvec(&EnvelopeRef {
            magic: CHECKPOINT_MAGIC,
            version: CHECKPOINT_VERSION,
            checkpoint: self,
        })
        .map_err(|source| Error::Checkpoint {
            path: path.display().to_string(),
            source,
        })?;
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            fs::create_dir_all(dir).map_err(|e| io_error(dir, e))?;
        }
        let mut tmp = path.as_os_str().to_owned();
        tmp.push(".tmp");
        let tmp = PathBuf::from(tmp);
        let write = || -> std::io::Result<()> {
            let mut file = fs::File::create(&tmp)?;
            file.write_all(&bytes)?;
            file.sync_all()
        };
        write().map_err(|e| io_error(&tmp, e))?;
        fs::rename(&tmp, path).map_err(|e| io_error(path, e))
    }

    /// Reads a checkpoint written by [`save`](Self::save).
    pub fn load(path: &Path) -> Result<Self> {
        let bytes = fs::read(path).map_err(|e| io_error(path, e))?;
        Self::decode(path, &bytes)
    }

    /// Reads the checkpoint at `path`, or `None` when there is no file.
    fn load_if_exists(path: &Path) -> Result<Option<Self>> {
        match fs::read(path) {
            Ok(bytes) => Self::decode(path, &bytes).map(Some),
            Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
            Err(e) => Err(io_error(path, e)),
        }
    }

    fn decode(path: &Path, bytes: &[u8]) -> Result<Self> {
        let bad = |source| Error::Checkpoint {
            path: path.display().to_string(),
            source,
        };
        let (envelope, rest) = postcard::take_from_bytes::<Envelope>(bytes).map_err(bad)?;
        if envelope.magic != CHECKPOINT_MAGIC
            || envelope.version != CHECKPOINT_VERSION
            || !rest.is_empty()
        {
            return Err(bad(postcard::Error::DeserializeBadEncoding));
        }
        Ok(envelope.checkpoint)
    }
}

/// Why evaluating a point failed: recoverable by stepping back, or not.
enum Failure {
    Retryable(Error),
    Fatal(Error),
}

impl Failure {
    fn into_error(self) -> Error {
        match self {
            Self::Retryable(e) | Self::Fatal(e) => e,
        }
    }
}

/// Whether an engine error is structural (independent of `theta`, so retrying cannot help):
/// decided by the first of this crate's errors in its source chain; foreign errors retry.
fn is_structural(err: &(dyn std::error::Error + 'static)) -> bool {
    let mut cur = Some(err);
    while let Some(e) = cur {
        if let Some(ours) = e.downcast_ref::<Error>() {
            match ours {
                Error::Engine { .. } => {}
                Error::Divergent { .. }
                | Error::NonFinite { .. }
                | Error::NotConverged { .. }
                | Error::LearningDiverged { .. } => return false,
                _ => return true,
            }
        }
        cur = e.source();
    }
    false
}

/// `-ln P(demo)` and `f(demo) - E[f]` (the latter only when `with_gradient`) for one example.
fn example_term<G: Model, E: InferenceEngine>(
    example: &Example<G>,
    index: usize,
    engine: &E,
    theta: &[f64],
    with_gradient: bool,
) -> std::result::Result<(f64, Vec<f64>), Failure> {
    if let Some(i) = theta.iter().position(|x| !x.is_finite()) {
        return Err(Failure::Retryable(Error::NonFinite {
            what: format!("theta[{i}] = {}", theta[i]),
        }));
    }
    let inference = engine.infer(&example.graph, theta).map_err(|e| {
        let structural = is_structural(&e);
        let err = Error::Engine {
            example: index,
            source: Box::new(e),
        };
        if structural {
            Failure::Fatal(err)
        } else {
            Failure::Retryable(err)
        }
    })?;
    let log_z = inference.log_partition;
    let loss = dot(theta, &example.features) - example.log_transition_prob + log_z;
    if !log_z.is_finite() || !loss.is_finite() {
        return Err(Failure::Retryable(Error::NonFinite {
            what: format!("log Z = {log_z}, log-loss = {loss} on demonstration {index}"),
        }));
    }
    if !with_gradient {
        return Ok((loss, Vec::new()));
    }
    let expected = inference
        .expected_features
        .ok_or(Failure::Fatal(Error::NoExpectedFeatures { example: index }))?;
    if expected.len() != example.features.len() {
        return Err(Failure::Fatal(Error::DimensionMismatch {
            what: format!("expected feature counts of demonstration {index}"),
            expected: example.features.len(),
            found: expected.len(),
        }));
    }
    if let Some(i) = expected.iter().position(|x| !x.is_finite()) {
        return Err(Failure::Retryable(Error::NonFinite {
            what: format!(
                "expected feature {i} = {} on demonstration {index}",
                expected[i]
            ),
        }));
    }
    let grad = example
        .features
        .iter()
        .zip(&expected)
        .map(|(d, m)| d - m)
        .collect();
    Ok((loss, grad))
}

/// Mean loss and (when `with_gradient`) mean gradient over `indices`, in parallel, summed in
/// the order of `indices`, and how many examples were left out. The first fatal failure wins
/// over retryable ones; up to `max_skipped` retryable failures are left out of the means (as
/// long as one example succeeds), more are returned as the first of them.
fn batch_terms<G: Model, E: InferenceEngine>(
    examples: &[Example<G>],
    indices: &[usize],
    engine: &E,
    theta: &[f64],
    with_gradient: bool,
    max_skipped: usize,
) -> std::result::Result<(f64, Vec<f64>, usize), Failure> {
    let terms: Vec<_> = indices
        .par_iter()
        .map(|&i| example_term(&examples[i], i, engine, theta, with_gradient))
        .collect();
    let mut loss = 0.0;
    let mut grad = vec![0.0; if with_gradient { theta.len() } else { 0 }];
    let mut retryable = None;
    let mut skipped = 0;
    for term in terms {
        match term {
            Ok((l, g)) => {
                loss += l;
                grad.iter_mut().zip(&g).for_each(|(a, b)| *a += b);
            }
            Err(fatal @ Failure::Fatal(_)) => return Err(fatal),
            Err(r @ Failure::Retryable(_)) => {
                skipped += 1;
                retryable.get_or_insert(r);
            }
        }
    }
    if let Some(r) = retryable
        && (skipped > max_skipped || skipped == indices.len())
    {
        return Err(r);
    }
    let n = (indices.len() - skipped) as f64;
    for g in &mut grad {
        *g /= n;
    }
    Ok((loss / n, grad, skipped))
}

fn check_examples<G: StateSpace>(examples: &[Example<G>], theta: &[f64]) -> Result<()> {
    if examples.is_empty() {
        return Err(Error::NoExamples);
    }
    if let Some((i, ex)) = examples
        .iter()
        .enumerate()
        .find(|(_, ex)| ex.num_features() != theta.len())
    {
        return Err(Error::DimensionMismatch {
            what: format!("theta vs the features of example {i}"),
            expected: ex.num_features(),
            found: theta.len(),
        });
    }
    Ok(())
}

/// Test log-loss `-ln P_theta(demo) = cost(demo) - sum_t ln p(transitions) + log Z` of one
/// example (`cost(demo) - d_soft(goal)` on deterministic graphs). Engine failures are reported
/// as [`Error::Engine`] with `example: 0`; a non-finite result as [`Error::NonFinite`].
pub fn log_loss<G: Model, E: InferenceEngine>(
    example: &Example<G>,
    engine: &E,
    theta: &[f64],
) -> Result<f64> {
    check_examples(std::slice::from_ref(example), theta)?;
    example_term(example, 0, engine, theta, false)
        .map(|(l, _)| l)
        .map_err(Failure::into_error)
}

/// Mean test log-loss over `examples`, computed in parallel (see [`log_loss`]).
pub fn mean_log_loss<G: Model, E: InferenceEngine>(
    examples: &[Example<G>],
    engine: &E,
    theta: &[f64],
) -> Result<f64> {
    check_examples(examples, theta)?;
    let all: Vec<usize> = (0..examples.len()).collect();
    batch_terms(examples, &all, engine, theta, false, 0)
        .map(|(l, _, _)| l)
        .map_err(Failure::into_error)
}

/// Mean log-loss over `examples` and its gradient `mean_n (f(demo_n) - E_theta[f])`
/// (no regularisers), computed in parallel and reduced in a fixed order.
pub fn gradient<G: Model, E: InferenceEngine>(
    examples: &[Example<G>],
    engine: &E,
    theta: &[f64],
) -> Result<(f64, Vec<f64>)> {
    check_examples(examples, theta)?;
    let all: Vec<usize> = (0..examples.len()).collect();
    batch_terms(examples, &all, engine, theta, true, 0)
        .map(|(l, g, _)| (l, g))
        .map_err(Failure::into_error)
}

/// The optimiser's state, between steps.
struct State {
    theta: Vec<f64>,
    velocity: Vec<f64>,
    accum: Vec<f64>,
    scale: f64,
    last_good: Option<LastGood>,
    history: Vec<EpochStats>,
    /// Epochs completed.
    epoch: usize,
}

impl State {
    fn checkpoint(&self, seed: u64, num_examples: usize) -> Checkpoint {
        Checkpoint {
            epoch: self.epoch,
            theta: self.theta.clone(),
            velocity: self.velocity.clone(),
            accumulators: self.accum.clone(),
            step_scale: self.scale,
            last_good: self.last_good.clone(),
            seed,
            num_examples,
            history: self.history.clone(),
        }
    }
}

/// The box on `theta`, resolved to the parameter dimension.
struct Bounds {
    lower: Vec<f64>,
    upper: Vec<f64>,
}

impl Bounds {
    fn project(&self, x: &mut [f64]) {
        for (x, (&lo, &hi)) in x.iter_mut().zip(self.lower.iter().zip(&self.upper)) {
            *x = x.clamp(lo, hi);
        }
    }
}

/// What one mini-batch step reports.
struct StepOutcome {
    loss: f64,
    grad: Vec<f64>,
    retries: usize,
    skipped: usize,
}

impl Learner {
    /// The validated settings.
    #[must_use]
    pub const fn params(&self) -> &LearnerParams {
        &self.params
    }

    /// Fits cost weights to `examples`, starting from `theta0` (or resuming from the
    /// checkpoint file, if one is configured and exists). See the [module docs](self).
    pub fn fit<G: Model, E: InferenceEngine>(
        &self,
        examples: &[Example<G>],
        engine: &E,
        theta0: &[f64],
    ) -> Result<FittedModel> {
        self.fit_with_progress(examples, engine, theta0, &NoProgress)
    }

    /// [`fit`](Self::fit), reporting to `progress` after every mini-batch and epoch.
    pub fn fit_with_progress<G: Model, E: InferenceEngine, P: Progress + ?Sized>(
        &self,
        examples: &[Example<G>],
        engine: &E,
        theta0: &[f64],
        progress: &P,
    ) -> Result<FittedModel> {
        let p = &self.params;
        check_examples(examples, theta0)?;
        if let Some(i) = theta0.iter().position(|x| !x.is_finite()) {
            return Err(Error::NonFinite {
                what: format!("theta0[{i}] = {}", theta0[i]),
            });
        }
        let k = theta0.len();
        let (lower, upper) = match &p.theta_box {
            Some(b) => b.resolve(k)?,
            None => (vec![f64::NEG_INFINITY; k], vec![f64::INFINITY; k]),
        };
        let bounds = Bounds { lower, upper };
        let mut state = self.initial_state(examples.len(), theta0, &bounds)?;
        while state.epoch < p.epochs {
            let stats = self.run_epoch(&mut state, examples, engine, &bounds, progress)?;
            if let Some(path) = &p.checkpoint {
                state.checkpoint(p.seed, examples.len()).save(path)?;
            }
            progress.on_epoch(&stats);
            if progress.should_stop() {
                break;
            }
        }
        Ok(FittedModel {
            theta: state.theta,
            history: state.history,
        })
    }

    /// The state to start from: the checkpoint's if there is one, else the projected `theta0`.
    fn initial_state(&self, num_examples: usize, theta0: &[f64], bounds: &Bounds) -> Result<State> {
        if let Some(c) = self.resume(num_examples, theta0.len())? {
            return Ok(State {
                theta: c.theta,
                velocity: c.velocity,
                accum: c.accumulators,
                scale: c.step_scale,
                last_good: c.last_good,
                history: c.history,
                epoch: c.epoch,
            });
        }
        let k = theta0.len();
        let mut theta = theta0.to_vec();
        bounds.project(&mut theta);
        Ok(State {
            theta,
            velocity: vec![0.0; k],
            accum: vec![0.0; k],
            scale: 1.0,
            last_good: None,
            history: Vec::new(),
            epoch: 0,
        })
    }

    /// One pass over the examples in the epoch's shuffled order; appends to the history.
    fn run_epoch<G: Model, E: InferenceEngine, P: Progress + ?Sized>(
        &self,
        state: &mut State,
        examples: &[Example<G>],
        engine: &E,
        bounds: &Bounds,
        progress: &P,
    ) -> Result<EpochStats> {
        let p = &self.params;
        let started = Instant::now();
        let epoch = state.epoch;
        let n = examples.len();
        let batch_size = p.batch_size.min(n);
        let batches = n.div_ceil(batch_size);
        let mut order: Vec<usize> = (0..n).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
        rng.set_stream(epoch as u64);
        order.shuffle(&mut rng);

        let mut loss_sum = 0.0;
        let mut grad_sum = vec![0.0; state.theta.len()];
        let mut retries = 0;
        let mut skipped = 0;
        for (batch, indices) in order.chunks(batch_size).enumerate() {
            let out = self.step(state, examples, indices, engine, bounds, (epoch, batch))?;
            let w = indices.len() as f64;
            loss_sum += w * out.loss;
            for (a, g) in grad_sum.iter_mut().zip(&out.grad) {
                *a += w * g;
            }
            retries += out.retries;
            skipped += out.skipped;
            progress.on_batch(epoch, batch, batches, out.loss);
        }
        let n = n as f64;
        let stats = EpochStats {
            epoch,
            mean_train_log_loss: loss_sum / n,
            grad_norm: grad_sum.iter().map(|g| (g / n).powi(2)).sum::<f64>().sqrt(),
            seconds: started.elapsed().as_secs_f64(),
            retries,
            skipped,
        };
        state.history.push(stats);
        state.epoch += 1;
        Ok(stats)
    }

    /// The configured checkpoint, if it exists, after checking it fits this problem.
    fn resume(&self, num_examples: usize, k: usize) -> Result<Option<Checkpoint>> {
        let Some(path) = &self.params.checkpoint else {
            return Ok(None);
        };
        let Some(c) = Checkpoint::load_if_exists(path)? else {
            return Ok(None);
        };
        let what = |field: &str| format!("{field} of checkpoint {}", path.display());
        let mut lengths = vec![
            ("theta", c.theta.len()),
            ("velocity", c.velocity.len()),
            ("accumulators", c.accumulators.len()),
        ];
        if let Some(lg) = &c.last_good {
            lengths.extend([
                ("last_good.point", lg.point.len()),
                ("last_good.gradient", lg.gradient.len()),
            ]);
        }
        if let Some((field, len)) = lengths.into_iter().find(|&(_, len)| len != k) {
            return Err(Error::DimensionMismatch {
                what: what(field),
                expected: k,
                found: len,
            });
        }
        if c.num_examples != num_examples {
            return Err(Error::DimensionMismatch {
                what: what("number of examples"),
                expected: num_examples,
                found: c.num_examples,
            });
        }
        Ok(Some(c))
    }

    /// Adagrad step sizes for the current accumulators and scale.
    fn step_sizes(&self, state: &State) -> Vec<f64> {
        let p = &self.params;
        state
            .accum
            .iter()
            .map(|g| state.scale * p.step_size / (g.sqrt() + p.adagrad_epsilon))
            .collect()
    }

    /// `theta = P(soft_threshold(point - eps * grad, eps * l1))`.
    fn proximal_step(&self, point: &[f64], grad: &[f64], eps: &[f64], bounds: &Bounds) -> Vec<f64> {
        let l1 = self.params.l1;
        let mut next: Vec<f64> = point
            .iter()
            .zip(grad)
            .zip(eps)
            .map(|((&x, &g), &e)| {
                let z = x - e * g;
                if l1 > 0.0 {
                    z.signum() * (z.abs() - e * l1).max(0.0)
                } else {
                    z
                }
            })
            .collect();
        bounds.project(&mut next);
        next
    }

    /// One mini-batch step at `(epoch, batch)`, with step-backs after divergent evaluations.
    fn step<G: Model, E: InferenceEngine>(
        &self,
        state: &mut State,
        examples: &[Example<G>],
        indices: &[usize],
        engine: &E,
        bounds: &Bounds,
        (epoch, batch): (usize, usize),
    ) -> Result<StepOutcome> {
        let p = &self.params;
        let mut retries = 0;
        loop {
            let mut y: Vec<f64> = state
                .theta
                .iter()
                .zip(&state.velocity)
                .map(|(t, v)| t + p.momentum * v)
                .collect();
            bounds.project(&mut y);
            // Truncation is the documented meaning of a fraction of a batch.
            #[allow(clippy::cast_possible_truncation, clippy::cast_sign_loss)]
            let max_skipped = (p.max_skipped_fraction * indices.len() as f64) as usize;
            match batch_terms(examples, indices, engine, &y, true, max_skipped) {
                Ok((loss, mut grad, skipped)) => {
                    for ((g, x), a) in grad.iter_mut().zip(&y).zip(state.accum.iter_mut()) {
                        *g += p.l2 * x;
                        *a += *g * *g;
                    }
                    let eps = self.step_sizes(state);
                    let next = self.proximal_step(&y, &grad, &eps, bounds);
                    state.velocity = next.iter().zip(&state.theta).map(|(a, b)| a - b).collect();
                    state.theta = next;
                    state.last_good = Some(LastGood {
                        point: y,
                        gradient: grad.clone(),
                    });
                    return Ok(StepOutcome {
                        loss,
                        grad,
                        retries,
                        skipped,
                    });
                }
                Err(Failure::Fatal(e)) => return Err(e),
                Err(Failure::Retryable(e)) => {
                    if retries >= p.max_retries || state.last_good.is_none() {
                        return Err(Error::LearningDiverged {
                            epoch,
                            batch,
                            retries,
                            source: Box::new(e),
                        });
                    }
                    retries += 1;
                    state.scale *= p.shrink;
                    let eps = self.step_sizes(state);
                    if let Some(last) = &state.last_good {
                        state.theta = self.proximal_step(&last.point, &last.gradient, &eps, bounds);
                    }
                    state.velocity.fill(0.0);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]

    use std::collections::HashMap;

    use rand::Rng;

    use super::*;
    use crate::exact::ExactEngine;
    use crate::explicit::{ExplicitGraph, RandomGraphParams, random_graph};
    use crate::graph::{ActionId, CostToGoBound, Transition};
    use crate::inference::Inference;

    /// The engine the learner is tested with (deterministic, so runs are bit-reproducible).
    fn exact() -> ExactEngine {
        ExactEngine::sparse()
    }

    /// One outcome of an action of a small explicit test graph.
    #[derive(Debug, Clone)]
    struct Edge {
        action: ActionId,
        next: usize,
        log_prob: f64,
        features: Vec<f64>,
    }

    /// A small explicit graph over `0..n`, with possibly stochastic actions and cycles.
    #[derive(Debug, Clone)]
    struct TestGraph {
        start: usize,
        goals: Vec<bool>,
        edges: Vec<Vec<Edge>>,
        k: usize,
    }

    impl TestGraph {
        fn new(n: usize, k: usize, start: usize, goals: &[usize]) -> Self {
            let mut g = vec![false; n];
            for &s in goals {
                g[s] = true;
            }
            Self {
                start,
                goals: g,
                edges: vec![Vec::new(); n],
                k,
            }
        }
        /// Adds a deterministic action `from -> to`.
        fn edge(&mut self, from: usize, to: usize, features: &[f64]) -> &mut Self {
            let action = self.edges[from]
                .iter()
                .map(|e| e.action + 1)
                .max()
                .unwrap_or(0);
            self.edges[from].push(Edge {
                action,
                next: to,
                log_prob: 0.0,
                features: features.to_vec(),
            });
            self
        }
        /// Adds a stochastic action with `outcomes` (next, probability).
        fn stochastic(
            &mut self,
            from: usize,
            outcomes: &[(usize, f64)],
            features: &[f64],
        ) -> &mut Self {
            let action = self.edges[from]
                .iter()
                .map(|e| e.action + 1)
                .max()
                .unwrap_or(0);
            for &(next, p) in outcomes {
                self.edges[from].push(Edge {
                    action,
                    next,
                    log_prob: p.ln(),
                    features: features.to_vec(),
                });
            }
            self
        }
    }

    impl StateSpace for TestGraph {
        type State = usize;
        fn start(&self) -> usize {
            self.start
        }
        fn is_goal(&self, s: &usize) -> bool {
            self.goals[*s]
        }
    }
    impl Successors for TestGraph {
        fn successors(&self, s: &usize, out: &mut Vec<Transition<usize>>) {
            out.extend(self.edges[*s].iter().map(|e| Transition {
                action: e.action,
                next: e.next,
                log_prob: e.log_prob,
            }));
        }
    }
    impl TransitionFeatures for TestGraph {
        fn num_features(&self) -> usize {
            self.k
        }
        fn features(&self, s: &usize, action: ActionId, out: &mut [f64]) {
            let e = self.edges[*s].iter().find(|e| e.action == action).unwrap();
            out.copy_from_slice(&e.features);
        }
    }
    impl CostToGoBound for TestGraph {
        fn cost_to_go_bound(&self, _s: &usize, _theta: &[f64]) -> f64 {
            f64::NEG_INFINITY
        }
    }

    /// Forward masses `alpha(s) = sum over paths start -> s of e^{-cost} prod p` and backward
    /// masses `beta(s) = e^{-h_soft(s)}`, by fixed-point iteration (exact on DAGs; errors when
    /// the masses grow without bound, i.e. `Z` diverges).
    #[allow(clippy::type_complexity, reason = "test helper")]
    fn soft_masses<G: Model>(
        graph: &G,
        theta: &[f64],
    ) -> Result<(
        Vec<G::State>,
        HashMap<G::State, usize>,
        Vec<(usize, usize, f64, Vec<f64>)>,
        Vec<f64>,
        Vec<f64>,
    )> {
        let mut states = vec![graph.start()];
        let mut index = HashMap::from([(graph.start(), 0)]);
        let mut edges = Vec::new();
        let mut buf = Vec::new();
        let mut i = 0;
        while i < states.len() {
            let s = states[i];
            if !graph.is_goal(&s) {
                buf.clear();
                graph.successors(&s, &mut buf);
                for tr in &buf {
                    let j = *index.entry(tr.next).or_insert_with(|| {
                        states.push(tr.next);
                        states.len() - 1
                    });
                    let mut f = vec![0.0; graph.num_features()];
                    graph.features(&s, tr.action, &mut f);
                    let w = (-dot(theta, &f) + tr.log_prob).exp();
                    edges.push((i, j, w, f));
                }
            }
            i += 1;
        }
        let n = states.len();
        let iterate = |init: &dyn Fn(usize) -> f64, forward: bool| -> Result<Vec<f64>> {
            let mut x: Vec<f64> = (0..n).map(init).collect();
            for _ in 0..200_000 {
                let mut next: Vec<f64> = (0..n).map(init).collect();
                for (a, b, w, _) in &edges {
                    if forward {
                        next[*b] += x[*a] * w;
                    } else {
                        next[*a] += w * x[*b];
                    }
                }
                let scale = next.iter().fold(0.0f64, |m, v| m.max(v.abs()));
                let change = x
                    .iter()
                    .zip(&next)
                    .fold(0.0f64, |m, (a, b)| m.max((a - b).abs()));
                x = next;
                if !scale.is_finite() || scale > 1e150 {
                    break;
                }
                if change <= 1e-16 * scale {
                    return Ok(x);
                }
            }
            Err(Error::Divergent {
                spectral_radius: f64::INFINITY,
                detail: "test engine: masses grow".into(),
            })
        };
        let start = 0;
        let alpha = iterate(&|s| if s == start { 1.0 } else { 0.0 }, true)?;
        let beta = iterate(
            &|s| if graph.is_goal(&states[s]) { 1.0 } else { 0.0 },
            false,
        )?;
        Ok((states, index, edges, alpha, beta))
    }

    /// Brute-force engine for the tests: exact `log Z` and expectations on small graphs.
    struct TestEngine;

    impl InferenceEngine for TestEngine {
        type Error = Error;
        fn infer<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
            let (_, _, edges, alpha, beta) = soft_masses(graph, theta)?;
            let z = beta[0];
            if z <= 0.0 {
                return Err(Error::GoalUnreachable {
                    start: format!("{:?}", graph.start()),
                });
            }
            let mut expected = vec![0.0; graph.num_features()];
            for (a, b, w, f) in &edges {
                let marginal = alpha[*a] * w * beta[*b] / z;
                expected
                    .iter_mut()
                    .zip(f)
                    .for_each(|(e, x)| *e += marginal * x);
            }
            Ok(Inference {
                log_partition: z.ln(),
                bound: 0.0,
                converged: true,
                expected_features: Some(expected),
                states: Vec::new(),
                expanded: 0,
                expansions: 0,
                trace: Vec::new(),
                seconds: 0.0,
            })
        }
    }

    /// Samples a path by the soft policy `pi(a, s' | s) = e^{-cost(s, a)} p(s' | s, a) beta(s') /
    /// beta(s)` with the exact `beta = e^{-h_soft}`.
    fn sample_demo(graph: &TestGraph, theta: &[f64], rng: &mut ChaCha8Rng) -> Demonstration<usize> {
        let (_, index, _, _, beta) = soft_masses(graph, theta).unwrap();
        let mut s = graph.start;
        let mut states = vec![s];
        let mut actions = Vec::new();
        while !graph.goals[s] {
            let weights: Vec<f64> = graph.edges[s]
                .iter()
                .map(|e| {
                    (-dot(theta, &e.features) + e.log_prob).exp()
                        * index.get(&e.next).map_or(0.0, |&j| beta[j])
                })
                .collect();
            let total: f64 = weights.iter().sum();
            let mut u = rng.random::<f64>() * total;
            let mut pick = weights.len() - 1;
            for (i, w) in weights.iter().enumerate() {
                if u < *w {
                    pick = i;
                    break;
                }
                u -= w;
            }
            let e = &graph.edges[s][pick];
            actions.push(e.action);
            s = e.next;
            states.push(s);
        }
        Demonstration { states, actions }
    }

    /// A layered DAG: `layers` layers of `width` states, fully connected layer to layer, from a
    /// start to a goal, with random features in `[0, 1)^k`.
    fn layered_dag(layers: usize, width: usize, k: usize, rng: &mut ChaCha8Rng) -> TestGraph {
        let n = layers * width + 2;
        let goal = n - 1;
        let mut g = TestGraph::new(n, k, 0, &[goal]);
        let feat = |rng: &mut ChaCha8Rng| (0..k).map(|_| rng.random::<f64>()).collect::<Vec<_>>();
        for j in 0..width {
            let f = feat(rng);
            g.edge(0, 1 + j, &f);
        }
        for l in 0..layers - 1 {
            for a in 0..width {
                for b in 0..width {
                    let f = feat(rng);
                    g.edge(1 + l * width + a, 1 + (l + 1) * width + b, &f);
                }
            }
        }
        for a in 0..width {
            let f = feat(rng);
            g.edge(1 + (layers - 1) * width + a, goal, &f);
        }
        g
    }

    /// A cyclic graph with a stochastic action: 0 = start, 3 = goal.
    /// `0 -a-> 1`, `1 -b-> 0` (loop), `1 -c-> {2: 0.7, 0: 0.3}`, `2 -d-> 3`, `0 -e-> 3`, `2 -f-> 1`.
    /// The loop `0 -> 1 -> 0` has weight `e^{-(theta_0 + theta_1)}`, so `Z` diverges for
    /// `theta_0 + theta_1 <= 0`-ish.
    fn cyclic_graph() -> TestGraph {
        let mut g = TestGraph::new(4, 3, 0, &[3]);
        g.edge(0, 1, &[1.0, 0.0, 0.0])
            .edge(1, 0, &[0.0, 1.0, 0.0])
            .stochastic(1, &[(2, 0.7), (0, 0.3)], &[0.0, 0.5, 0.5])
            .edge(2, 3, &[0.2, 0.0, 1.0])
            .edge(0, 3, &[1.0, 1.0, 1.0])
            .edge(2, 1, &[0.5, 0.5, 0.0]);
        g
    }

    fn cosine(a: &[f64], b: &[f64]) -> f64 {
        dot(a, b) / (dot(a, a).sqrt() * dot(b, b).sqrt())
    }

    fn temp_path(name: &str) -> PathBuf {
        let dir = std::env::temp_dir().join(format!("ioc-core-learner-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        let path = dir.join(name);
        let _ = fs::remove_file(&path);
        path
    }

    fn bits(x: &[f64]) -> Vec<u64> {
        x.iter().map(|v| v.to_bits()).collect()
    }

    #[test]
    fn learner_test_engine_matches_hand_computation() {
        // Two paths 0 -> 1 -> 2 (cost 1 + 2) and 0 -> 2 (cost 4): Z = e^-3 + e^-4.
        let mut g = TestGraph::new(3, 1, 0, &[2]);
        g.edge(0, 1, &[1.0]).edge(1, 2, &[2.0]).edge(0, 2, &[4.0]);
        let inf = TestEngine.infer(&g, &[1.0]).unwrap();
        let z = (-3.0f64).exp() + (-4.0f64).exp();
        assert!((inf.log_partition - z.ln()).abs() < 1e-14);
        let ef = inf.expected_features.unwrap()[0];
        assert!((ef - (3.0 * (-3.0f64).exp() + 4.0 * (-4.0f64).exp()) / z).abs() < 1e-14);
        let ex = Example::from_states(g, vec![0, 2]).unwrap();
        let loss = log_loss(&ex, &TestEngine, &[1.0]).unwrap();
        assert!((loss - (4.0 + z.ln())).abs() < 1e-14);
    }

    #[test]
    fn learner_gradient_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        let dag = layered_dag(3, 3, 3, &mut rng);
        let cyc = cyclic_graph();
        let theta = [0.8, 1.3, 0.6];
        let mut examples = Vec::new();
        for _ in 0..3 {
            let d = sample_demo(&dag, &theta, &mut rng);
            examples.push(Example::new(dag.clone(), d).unwrap());
            let d = sample_demo(&cyc, &theta, &mut rng);
            examples.push(Example::new(cyc.clone(), d).unwrap());
        }
        check_finite_differences(&examples, &TestEngine, &theta);
        check_finite_differences(&examples, &ExactEngine::dense(), &theta);
        check_finite_differences(&examples, &ExactEngine::sparse(), &theta);
    }

    fn check_finite_differences<G: Model, E: InferenceEngine>(
        examples: &[Example<G>],
        engine: &E,
        theta: &[f64],
    ) {
        let (loss, grad) = gradient(examples, engine, theta).unwrap();
        let loss2 = mean_log_loss(examples, engine, theta).unwrap();
        assert!((loss - loss2).abs() <= 1e-12 * loss.abs());
        let h = 1e-5;
        for i in 0..theta.len() {
            let (mut up, mut down) = (theta.to_vec(), theta.to_vec());
            up[i] += h;
            down[i] -= h;
            let fd = (mean_log_loss(examples, engine, &up).unwrap()
                - mean_log_loss(examples, engine, &down).unwrap())
                / (2.0 * h);
            let rel = (grad[i] - fd).abs() / grad[i].abs().max(fd.abs()).max(1e-3);
            assert!(
                rel < 1e-5,
                "coordinate {i}: analytic {} vs finite difference {fd} (rel {rel:e})",
                grad[i]
            );
        }
    }

    /// [`TestEngine`], except that it fails (recoverably, as an engine stopped by its time
    /// limit would) on graphs whose start has `fail_width` successors.
    struct FailsOnWidth {
        fail_width: usize,
    }

    impl InferenceEngine for FailsOnWidth {
        type Error = Error;
        fn infer<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
            let mut out = Vec::new();
            graph.successors(&graph.start(), &mut out);
            if out.len() == self.fail_width {
                return Err(Error::NotConverged {
                    method: "test",
                    iterations: 0,
                    last_change: f64::INFINITY,
                });
            }
            TestEngine.infer(graph, theta)
        }
    }

    #[test]
    fn learner_leaves_out_failed_examples_up_to_the_allowed_fraction() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let good = layered_dag(3, 3, 3, &mut rng);
        let bad = layered_dag(3, 4, 3, &mut rng);
        let theta = [0.8, 1.3, 0.6];
        let mut examples: Vec<Example<TestGraph>> = (0..10)
            .map(|_| Example::new(good.clone(), sample_demo(&good, &theta, &mut rng)).unwrap())
            .collect();
        let only_good = examples.clone();
        examples.extend(
            (0..2).map(|_| Example::new(bad.clone(), sample_demo(&bad, &theta, &mut rng)).unwrap()),
        );
        let engine = FailsOnWidth { fail_width: 4 };
        let base = LearnerParams::new().epochs(3).batch_size(12).max_retries(0);
        // By default every failure counts: the first step has nothing to step back to.
        let err = base
            .clone()
            .validate()
            .unwrap()
            .fit(&examples, &engine, &[1.0; 3]);
        assert!(
            matches!(err, Err(Error::LearningDiverged { .. })),
            "{err:?}"
        );
        // 2 of 12 is below 0.2: each step uses the 10 others, exactly as training on them alone.
        let tolerant = base.clone().max_skipped_fraction(0.2).validate().unwrap();
        let model = tolerant.fit(&examples, &engine, &[1.0; 3]).unwrap();
        assert!(
            model.history.iter().all(|h| h.skipped == 2),
            "{:?}",
            model.history
        );
        let alone = base.batch_size(10).validate().unwrap();
        let reference = alone.fit(&only_good, &engine, &[1.0; 3]).unwrap();
        for (a, b) in model.theta.iter().zip(&reference.theta) {
            assert!(
                (a - b).abs() <= 1e-12,
                "{:?} vs {:?}",
                model.theta,
                reference.theta
            );
        }
        // A smaller allowance is exceeded.
        let strict = LearnerParams::new()
            .epochs(1)
            .batch_size(12)
            .max_retries(0)
            .max_skipped_fraction(0.1)
            .validate()
            .unwrap();
        assert!(strict.fit(&examples, &engine, &[1.0; 3]).is_err());
        assert!(
            LearnerParams::new()
                .max_skipped_fraction(1.0)
                .validate()
                .is_err()
        );
    }

    fn recovery_problem(n: usize) -> (Vec<Example<TestGraph>>, Vec<f64>) {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let theta_star = vec![1.5, 0.3, 0.8, 2.0];
        let graphs: Vec<TestGraph> = (0..4).map(|_| layered_dag(4, 3, 4, &mut rng)).collect();
        let examples = (0..n)
            .map(|i| {
                let g = &graphs[i % graphs.len()];
                let d = sample_demo(g, &theta_star, &mut rng);
                Example::new(g.clone(), d).unwrap()
            })
            .collect();
        (examples, theta_star)
    }

    #[test]
    fn learner_fit_recovers_known_theta() {
        let (examples, theta_star) = recovery_problem(1500);
        let learner = LearnerParams::new()
            .epochs(25)
            .batch_size(50)
            .step_size(0.3)
            .seed(3)
            .validate()
            .unwrap();
        let theta0 = vec![1.0; 4];
        let model = learner.fit(&examples, &exact(), &theta0).unwrap();
        let cos = cosine(&model.theta, &theta_star);
        assert!(
            cos > 0.99,
            "theta {:?} vs {theta_star:?}: cosine {cos}",
            model.theta
        );
        assert_eq!(model.history.len(), 25);
        let first = model.history[0].mean_train_log_loss;
        let last = model.history[24].mean_train_log_loss;
        assert!(last < first, "loss went from {first} to {last}");
        let at_star = mean_log_loss(&examples, &exact(), &theta_star).unwrap();
        let at_fit = mean_log_loss(&examples, &exact(), &model.theta).unwrap();
        // Stochastic steps end near, not at, the optimum.
        assert!(
            at_fit <= at_star + 0.02,
            "fitted loss {at_fit} vs loss at theta* {at_star}"
        );
    }

    #[test]
    fn learner_full_batch_reaches_the_optimum() {
        let (examples, theta_star) = recovery_problem(300);
        let learner = LearnerParams::new()
            .epochs(150)
            .batch_size(300)
            .step_size(0.5)
            .validate()
            .unwrap();
        let model = learner.fit(&examples, &exact(), &[1.0; 4]).unwrap();
        let (at_fit, grad) = gradient(&examples, &exact(), &model.theta).unwrap();
        let norm = dot(&grad, &grad).sqrt();
        assert!(norm < 1e-4, "gradient norm {norm} at {:?}", model.theta);
        let at_star = mean_log_loss(&examples, &exact(), &theta_star).unwrap();
        assert!(
            at_fit <= at_star,
            "maximum-likelihood loss {at_fit} above the loss at theta* {at_star}"
        );
    }

    #[test]
    fn learner_is_reproducible_and_l1_gives_zeros() {
        let (examples, _) = recovery_problem(200);
        let learner = LearnerParams::new()
            .epochs(3)
            .batch_size(7)
            .step_size(0.2)
            .validate()
            .unwrap();
        let a = learner.fit(&examples, &exact(), &[1.0; 4]).unwrap();
        let b = learner.fit(&examples, &exact(), &[1.0; 4]).unwrap();
        assert_eq!(bits(&a.theta), bits(&b.theta));
        let other_seed = learner.params().clone().seed(99).validate().unwrap();
        let c = other_seed.fit(&examples, &exact(), &[1.0; 4]).unwrap();
        assert_ne!(bits(&a.theta), bits(&c.theta));

        let sparse = LearnerParams::new()
            .epochs(5)
            .batch_size(20)
            .l1(5.0)
            .validate()
            .unwrap();
        let s = sparse.fit(&examples, &exact(), &[0.1; 4]).unwrap();
        assert!(
            s.theta.contains(&0.0),
            "strong L1 should zero some weights: {:?}",
            s.theta
        );

        let boxed = LearnerParams::new()
            .epochs(3)
            .theta_box(ThetaBox::PerCoordinate {
                lower: vec![1.2; 4],
                upper: vec![1.4; 4],
            })
            .validate()
            .unwrap();
        let m = boxed.fit(&examples, &exact(), &[0.0; 4]).unwrap();
        assert!(
            m.theta.iter().all(|t| (1.2..=1.4).contains(t)),
            "{:?}",
            m.theta
        );
    }

    /// Demonstrations that loop many times push `theta_0 + theta_1` down towards the region
    /// where `Z` diverges; a big step size jumps into it.
    fn looping_examples() -> Vec<Example<TestGraph>> {
        let g = cyclic_graph();
        let looped = |loops: usize| {
            let mut states = vec![0];
            for _ in 0..loops {
                states.extend([1, 0]);
            }
            states.extend([1, 2, 3]);
            Example::from_states(g.clone(), states).unwrap()
        };
        (0..8).map(|i| looped(6 + i % 3)).collect()
    }

    #[test]
    fn learner_recovers_from_divergent_steps() {
        let examples = looping_examples();
        let theta0 = [2.0, 2.0, 1.0];
        assert!(
            exact().infer(&cyclic_graph(), &[-0.5, 0.0, 1.0]).is_err(),
            "test setup: Z must diverge there"
        );
        let learner = LearnerParams::new()
            .epochs(15)
            .batch_size(4)
            .step_size(3.0)
            .validate()
            .unwrap();
        let model = learner.fit(&examples, &exact(), &theta0).unwrap();
        let retries: usize = model.history.iter().map(|h| h.retries).sum();
        assert!(
            retries > 0,
            "the huge step size should have forced step-backs"
        );
        assert!(model.theta.iter().all(|t| t.is_finite()));
        let loss = mean_log_loss(&examples, &exact(), &model.theta).unwrap();
        let start = mean_log_loss(&examples, &exact(), &theta0).unwrap();
        assert!(
            loss < start,
            "loss {loss} should be below the start's {start}"
        );

        // Without step-backs the same run fails with a typed error.
        let strict = learner.params().clone().max_retries(0).validate().unwrap();
        let err = strict.fit(&examples, &exact(), &theta0).unwrap_err();
        assert!(
            matches!(err, Error::LearningDiverged { retries: 0, .. }),
            "{err}"
        );

        // A divergent starting point has nothing to step back to.
        let err = learner
            .fit(&examples, &exact(), &[-1.0, -1.0, 0.0])
            .unwrap_err();
        match err {
            Error::LearningDiverged {
                epoch: 0,
                batch: 0,
                retries: 0,
                source,
            } => {
                assert!(matches!(*source, Error::Engine { .. }), "{source}");
            }
            other => panic!("unexpected {other}"),
        }
    }

    /// An engine that always fails with a structural error.
    struct Unreachable;
    impl InferenceEngine for Unreachable {
        type Error = Error;
        fn infer<G: Model>(&self, _graph: &G, _theta: &[f64]) -> Result<Inference<G::State>> {
            Err(Error::GoalUnreachable {
                start: "test".into(),
            })
        }
    }

    /// An engine that forgets the expectations.
    struct NoExpectations;
    impl InferenceEngine for NoExpectations {
        type Error = Error;
        fn infer<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
            let mut inf = TestEngine.infer(graph, theta)?;
            inf.expected_features = None;
            Ok(inf)
        }
    }

    #[test]
    fn learner_typed_errors() {
        let examples = looping_examples();
        let learner = LearnerParams::new().epochs(2).validate().unwrap();
        let none: &[Example<TestGraph>] = &[];
        assert!(matches!(
            learner.fit(none, &exact(), &[1.0; 3]),
            Err(Error::NoExamples)
        ));
        assert!(matches!(
            gradient(none, &exact(), &[1.0; 3]),
            Err(Error::NoExamples)
        ));
        assert!(matches!(
            mean_log_loss(none, &exact(), &[1.0; 3]),
            Err(Error::NoExamples)
        ));
        let wrong = [1.0; 2];
        assert!(matches!(
            learner.fit(&examples, &exact(), &wrong),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            gradient(&examples, &exact(), &wrong),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            log_loss(&examples[0], &exact(), &wrong),
            Err(Error::DimensionMismatch { .. })
        ));
        assert!(matches!(
            learner.fit(&examples, &exact(), &[f64::NAN, 1.0, 1.0]),
            Err(Error::NonFinite { .. })
        ));
        let boxed = learner.params().clone().theta_box(ThetaBox::PerCoordinate {
            lower: vec![0.0],
            upper: vec![1.0],
        });
        let boxed = boxed.validate().unwrap();
        assert!(matches!(
            boxed.fit(&examples, &exact(), &[1.0; 3]),
            Err(Error::DimensionMismatch { .. })
        ));

        // Structural engine errors fail at once, without step-backs.
        match learner.fit(&examples, &Unreachable, &[1.0; 3]) {
            Err(Error::Engine { example, source }) => {
                assert!(example < examples.len());
                assert!(source.to_string().contains("no goal state"), "{source}");
            }
            other => panic!("unexpected {other:?}"),
        }
        assert!(matches!(
            learner.fit(&examples, &NoExpectations, &[1.0; 3]),
            Err(Error::NoExpectedFeatures { .. })
        ));
        // ... but the log-loss does not need the expectations.
        assert!(mean_log_loss(&examples, &NoExpectations, &[1.0; 3]).is_ok());

        // Invalid demonstrations are rejected when the example is built.
        assert!(matches!(
            Example::from_states(cyclic_graph(), vec![0, 2]),
            Err(Error::InvalidDemonstration { .. })
        ));
        assert!(matches!(
            Example::from_states(cyclic_graph(), vec![0, 1]),
            Err(Error::InvalidDemonstration { .. })
        ));
        assert!(matches!(
            Example::from_states(cyclic_graph(), vec![]),
            Err(Error::EmptyDemonstration)
        ));
    }

    #[test]
    fn learner_params_are_validated() {
        let name = |p: LearnerParams| match p.validate() {
            Err(Error::InvalidParameter { name, .. }) => name,
            other => panic!("expected an invalid parameter, got {other:?}"),
        };
        let p = LearnerParams::new;
        assert_eq!(name(p().epochs(0)), "epochs");
        assert_eq!(name(p().step_size(0.0)), "step_size");
        assert_eq!(name(p().step_size(f64::INFINITY)), "step_size");
        assert_eq!(name(p().momentum(1.0)), "momentum");
        assert_eq!(name(p().momentum(-0.1)), "momentum");
        assert_eq!(name(p().batch_size(0)), "batch_size");
        assert_eq!(name(p().l1(-1.0)), "l1");
        assert_eq!(name(p().l2(f64::NAN)), "l2");
        assert_eq!(name(p().adagrad_epsilon(0.0)), "adagrad_epsilon");
        assert_eq!(name(p().shrink(1.0)), "shrink");
        assert_eq!(
            name(p().theta_box(ThetaBox::Uniform {
                lower: 1.0,
                upper: 0.0
            })),
            "theta_box"
        );
        assert_eq!(
            name(p().theta_box(ThetaBox::PerCoordinate {
                lower: vec![0.0],
                upper: vec![]
            })),
            "theta_box"
        );
        assert!(p().validate().is_ok());
    }

    #[test]
    fn learner_checkpoint_resume_is_bit_identical() {
        // The looping problem forces step-backs, so the resumed state includes a shrunk scale.
        let examples = looping_examples();
        let theta0 = [2.0, 2.0, 1.0];
        let params = LearnerParams::new().batch_size(3).step_size(3.0).seed(5);
        let straight = params
            .clone()
            .epochs(4)
            .validate()
            .unwrap()
            .fit(&examples, &exact(), &theta0)
            .unwrap();

        let path = temp_path("resume.ckpt");
        let first = params
            .clone()
            .epochs(2)
            .checkpoint(&path)
            .validate()
            .unwrap();
        let half = first.fit(&examples, &exact(), &theta0).unwrap();
        assert_eq!(half.history.len(), 2);
        let saved = Checkpoint::load(&path).unwrap();
        assert_eq!(saved.epoch, 2);
        assert_eq!(bits(&saved.theta), bits(&half.theta));

        let second = params
            .clone()
            .epochs(4)
            .checkpoint(&path)
            .validate()
            .unwrap();
        let resumed = second.fit(&examples, &exact(), &theta0).unwrap();
        assert_eq!(bits(&resumed.theta), bits(&straight.theta));
        assert_eq!(resumed.history.len(), 4);
        for (a, b) in resumed.history.iter().zip(&straight.history) {
            assert_eq!(
                a.mean_train_log_loss.to_bits(),
                b.mean_train_log_loss.to_bits()
            );
            assert_eq!(a.retries, b.retries);
        }
        assert!(straight.history.iter().map(|h| h.retries).sum::<usize>() > 0);

        // A finished checkpoint returns at once; a dimension mismatch and garbage are errors.
        let again = second.fit(&examples, &exact(), &theta0).unwrap();
        assert_eq!(bits(&again.theta), bits(&straight.theta));
        let (dag_examples, _) = recovery_problem(5);
        assert!(matches!(
            second.fit(&dag_examples, &exact(), &[1.0; 4]),
            Err(Error::DimensionMismatch { .. })
        ));
        fs::write(&path, b"not a checkpoint").unwrap();
        assert!(matches!(
            second.fit(&examples, &exact(), &theta0),
            Err(Error::Checkpoint { .. })
        ));
        let _ = fs::remove_file(&path);
        let dir_as_file = temp_path("a-directory");
        fs::create_dir_all(&dir_as_file).unwrap();
        let blocked = params
            .epochs(1)
            .checkpoint(&dir_as_file)
            .validate()
            .unwrap();
        assert!(matches!(
            blocked.fit(&examples, &exact(), &theta0),
            Err(Error::Io { .. })
        ));
        if let Some(dir) = path.parent() {
            let _ = fs::remove_dir_all(dir);
        }
    }

    #[test]
    fn learner_progress_hooks_are_called() {
        use std::sync::Mutex;
        #[derive(Default)]
        struct Recorder {
            batches: Mutex<Vec<(usize, usize, usize)>>,
            epochs: Mutex<Vec<usize>>,
        }
        impl Progress for Recorder {
            fn on_batch(&self, epoch: usize, batch: usize, batches: usize, loss: f64) {
                assert!(loss.is_finite());
                self.batches.lock().unwrap().push((epoch, batch, batches));
            }
            fn on_epoch(&self, stats: &EpochStats) {
                self.epochs.lock().unwrap().push(stats.epoch);
            }
            fn should_stop(&self) -> bool {
                self.epochs.lock().unwrap().len() >= 2
            }
        }
        let examples = looping_examples();
        let learner = LearnerParams::new()
            .epochs(5)
            .batch_size(3)
            .validate()
            .unwrap();
        let rec = Recorder::default();
        let model = learner
            .fit_with_progress(&examples, &exact(), &[2.0, 2.0, 1.0], &rec)
            .unwrap();
        assert_eq!(model.history.len(), 2);
        assert_eq!(*rec.epochs.lock().unwrap(), vec![0, 1]);
        let batches = rec.batches.lock().unwrap();
        assert_eq!(batches.len(), 6);
        assert_eq!(batches[5], (1, 2, 3));
    }

    fn assert_same_inference<G: Model>(graph: &G, theta: &[f64]) {
        let reference = TestEngine.infer(graph, theta).unwrap();
        let ref_ef = reference.expected_features.unwrap();
        for engine in [ExactEngine::dense(), ExactEngine::sparse()] {
            let got = engine.infer(graph, theta).unwrap();
            assert!(
                (got.log_partition - reference.log_partition).abs() < 1e-9,
                "{:?}: log Z {} vs {}",
                engine.method,
                got.log_partition,
                reference.log_partition
            );
            for (a, b) in got.expected_features.unwrap().iter().zip(&ref_ef) {
                assert!(
                    (a - b).abs() <= 1e-8 * b.abs().max(1.0),
                    "{:?}: E[f] {a} vs {b}",
                    engine.method
                );
            }
        }
    }

    #[test]
    fn learner_test_engine_agrees_with_exact_engines() {
        assert_same_inference(&cyclic_graph(), &[0.8, 1.3, 0.6]);
        let params = RandomGraphParams {
            nodes: 12,
            stochastic: true,
            ..RandomGraphParams::default()
        };
        assert_same_inference(&random_graph(3, params), &params.convergent_theta());
    }

    /// Samples a path of an explicit graph from the model (exact soft policy, eq. 4.1).
    fn sample_explicit(
        graph: &ExplicitGraph,
        theta: &[f64],
        rng: &mut ChaCha8Rng,
    ) -> Demonstration<u32> {
        let solution = ExactEngine::dense().solve(graph, theta).unwrap();
        solution.sample_path(graph, theta, rng, 100_000).unwrap()
    }

    #[test]
    fn learner_recovers_known_theta_on_stochastic_cyclic_explicit_graphs() {
        let params = RandomGraphParams {
            nodes: 12,
            out_degree: 2,
            num_features: 3,
            stochastic: true,
            ..Default::default()
        };
        let theta_star = [1.6, 0.4, 1.2];
        let graphs: Vec<ExplicitGraph> = (1..=4).map(|seed| random_graph(seed, params)).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let examples: Vec<Example<ExplicitGraph>> = (0..800)
            .map(|i| {
                let g = &graphs[i % graphs.len()];
                Example::new(g.clone(), sample_explicit(g, &theta_star, &mut rng)).unwrap()
            })
            .collect();
        let learner = LearnerParams::new()
            .epochs(20)
            .batch_size(40)
            .step_size(0.3)
            .validate()
            .unwrap();
        let model = learner.fit(&examples, &exact(), &[2.0, 2.0, 2.0]).unwrap();
        let cos = cosine(&model.theta, &theta_star);
        assert!(
            cos > 0.99,
            "theta {:?} vs {theta_star:?}: cosine {cos}",
            model.theta
        );
    }

    #[test]
    fn learner_fitted_model_round_trips_through_postcard() {
        let model = FittedModel {
            theta: vec![1.0, -2.5],
            history: vec![EpochStats {
                epoch: 0,
                mean_train_log_loss: 3.0,
                grad_norm: 0.5,
                seconds: 0.1,
                retries: 1,
                skipped: 0,
            }],
        };
        let bytes = postcard::to_stdvec(&model).unwrap();
        assert_eq!(postcard::from_bytes::<FittedModel>(&bytes).unwrap(), model);
    }
}
