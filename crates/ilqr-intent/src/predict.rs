//! Real-time Bayesian intention, target and duration prediction (eq. 6.7):
//! `P(G, I, T | s_{0:t}) ∝ prod_{tau < t} pi(a_tau | s_tau, G, I, T) P(G, I, T)`,
//! normalised in log space, with duration inference `T = t + dist(s_t, s_G) / avgdist_I` and
//! next-target prediction.
//!
//! Goal precomputation: the quadratic part of the backward pass does not depend on the goal
//! and the feed-forward term is linear in it, `k_k = L_k s_G` with
//! `L_k = -C_aa^{-1} B^T H_{k-1}`, `H_0 = -M_f`, `H_k = (A + B K_k)^T H_{k-1}`. With
//! `e_tau = a_tau - K s_tau`, the prefix log-likelihood is the quadratic in the goal
//! `c - alpha/2 + beta^T g - g^T Gamma g / 2`, where `Gamma` and `c` are prefix sums over steps to go
//! (O(n^2) per hypothesis) and `alpha`, `beta` one O(t mn) sweep per distinct
//! (intention, duration). [`Predictor::posterior_exhaustive`] recomputes everything per
//! hypothesis, for reference.

use ioc_core::numerics::log_sum_exp;
use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::error::{Error, Result};
use crate::likelihood::{check_prefix, prefix_log_likelihood};
use crate::model::{LqrModel, check_finite, check_len};
use crate::prior::{Hypothesis, Prior, PriorContext, distance};
use crate::recursion::{QuadraticPass, half_log_2pi};

/// One intention's model and its mean distance covered per step (`avgdist`).
#[derive(Debug, Clone, PartialEq)]
pub struct IntentionModel {
    /// The fitted model.
    pub model: LqrModel,
    /// Mean per-step distance over the predictor's distance dimensions
    /// ([`crate::average_step_distance`]).
    pub avg_step_distance: f64,
}

/// A candidate: goal and intention, with the duration given or inferred (`None`).
#[derive(Debug, Clone, PartialEq)]
pub struct Candidate {
    /// Goal state.
    pub goal: DVector<f64>,
    /// Intention index.
    pub intention: usize,
    /// Total duration `T`, or `None` for `T = t + round(dist(s_t, s_G) / avgdist)`.
    pub duration: Option<usize>,
}

/// An observed partial trajectory `s_0..s_t`, `a_0..a_{t-1}`.
#[derive(Debug, Clone, PartialEq)]
pub struct Observation {
    states: DMatrix<f64>,
    actions: DMatrix<f64>,
}

impl Observation {
    /// `states` is `n x (t+1)`, `actions` is `m x t` (`t` may be 0); all finite.
    pub fn new(states: DMatrix<f64>, actions: DMatrix<f64>) -> Result<Self> {
        if states.ncols() != actions.ncols() + 1 {
            return Err(Error::Shape {
                what: "observed states".into(),
                got_rows: states.nrows(),
                got_cols: states.ncols(),
                expected_rows: states.nrows(),
                expected_cols: actions.ncols() + 1,
            });
        }
        check_finite("observed states", &states)?;
        check_finite("observed actions", &actions)?;
        Ok(Self { states, actions })
    }

    /// Observed steps `t`.
    #[must_use]
    pub fn steps(&self) -> usize {
        self.actions.ncols()
    }

    /// The current state `s_t`.
    #[must_use]
    pub fn current_state(&self) -> DVector<f64> {
        self.states.column(self.steps()).into_owned()
    }
}

/// Per-intention tables by steps to go `k = 1..=max_horizon`, flat row-major for the hot loop.
#[derive(Debug, Clone)]
struct Tables {
    gain: Vec<f64>,
    c_aa: Vec<f64>,
    cl: Vec<f64>,
    gamma_prefix: Vec<DMatrix<f64>>,
    const_prefix: Vec<f64>,
}

impl Tables {
    fn new(model: &LqrModel, horizon: usize) -> Result<Self> {
        let (n, na) = (model.state_dim(), model.action_dim());
        let quad = QuadraticPass::new(model, horizon)?;
        let mut t = Self {
            gain: Vec::with_capacity(horizon * na * n),
            c_aa: Vec::with_capacity(horizon * na * na),
            cl: Vec::with_capacity(horizon * na * n),
            gamma_prefix: vec![DMatrix::zeros(n, n)],
            const_prefix: vec![0.0],
        };
        let half_log_2pi = half_log_2pi(na);
        let mut gamma = DMatrix::zeros(n, n);
        // C_aa L_k = -B^T H_{k-1} =: cl.
        quad.for_each_feed_forward_map(horizon, |k, cl, l| {
            let st = quad.step(k);
            gamma.gemm_tr(1.0, l, cl, 0.0);
            push_row_major(&mut t.gain, &st.gain);
            push_row_major(&mut t.c_aa, &st.c_aa);
            push_row_major(&mut t.cl, cl);
            let next = &t.gamma_prefix[k - 1] + &gamma;
            t.gamma_prefix.push(next);
            t.const_prefix
                .push(t.const_prefix[k - 1] + 0.5 * st.log_det - half_log_2pi);
        });
        Ok(t)
    }
}

fn push_row_major(out: &mut Vec<f64>, m: &DMatrix<f64>) {
    for i in 0..m.nrows() {
        for j in 0..m.ncols() {
            out.push(m[(i, j)]);
        }
    }
}

/// Posterior over hypotheses (eq. 6.7).
#[derive(Debug, Clone, PartialEq)]
pub struct Posterior {
    /// The hypotheses, in candidate order, with resolved durations.
    pub hypotheses: Vec<Hypothesis>,
    /// `log prod_tau pi(a_tau | s_tau, G, I, T)`.
    pub log_likelihood: Vec<f64>,
    /// Log prior.
    pub log_prior: Vec<f64>,
    /// Normalised log posterior.
    pub log_posterior: Vec<f64>,
    /// Posterior probabilities (sum to 1).
    pub probabilities: Vec<f64>,
}

/// Normalises log weights; errors if all are `-inf` or any is NaN / `+inf`.
fn normalise(log_w: &[f64]) -> Result<(Vec<f64>, Vec<f64>)> {
    if log_w.iter().any(|x| x.is_nan() || *x == f64::INFINITY) {
        return Err(Error::Numerical {
            what: "unnormalised log posterior".into(),
        });
    }
    let z = log_sum_exp(log_w);
    if z == f64::NEG_INFINITY {
        return Err(Error::ZeroPosterior);
    }
    let lp: Vec<f64> = log_w.iter().map(|x| x - z).collect();
    let p = lp.iter().map(|x| x.exp()).collect();
    Ok((lp, p))
}

impl Posterior {
    /// The same hypotheses with the likelihood raised to the power `beta` (a "tempered" or
    /// power posterior): `log P_beta(h) = beta log L(h) + log prior(h) - log Z_beta`.
    ///
    /// Eq. 6.7 multiplies one policy factor per observed step, as if the deviations of a
    /// demonstration from the policy mean were independent from step to step. When they are
    /// correlated (smooth human motion: lag-1 correlation about 0.5 on CAD-120-like reaches),
    /// the evidence is counted several times over and the posterior grows over-confident as
    /// more is observed; `beta < 1`, chosen on training data, corrects for that. `beta = 1`
    /// returns the posterior unchanged. O(|hypotheses|).
    ///
    /// Errors: `beta` not finite and positive ([`Error::InvalidParameter`]), or every
    /// tempered hypothesis at zero probability.
    pub fn tempered(&self, beta: f64) -> Result<Self> {
        if !(beta.is_finite() && beta > 0.0) {
            return Err(Error::InvalidParameter {
                name: "beta",
                reason: format!("likelihood temperature must be finite and positive, got {beta}"),
            });
        }
        let joint: Vec<f64> = self
            .log_likelihood
            .iter()
            .zip(&self.log_prior)
            .map(|(l, p)| beta * l + p)
            .collect();
        let (log_posterior, probabilities) = normalise(&joint)?;
        Ok(Self {
            hypotheses: self.hypotheses.clone(),
            log_likelihood: self.log_likelihood.clone(),
            log_prior: self.log_prior.clone(),
            log_posterior,
            probabilities,
        })
    }

    /// Index of the most probable hypothesis (the first on ties; 0 for an empty posterior).
    /// O(|hypotheses|).
    #[must_use]
    pub fn argmax(&self) -> usize {
        let mut best = 0;
        for (i, p) in self.probabilities.iter().enumerate() {
            if *p > self.probabilities[best] {
                best = i;
            }
        }
        best
    }

    /// Next-target prediction ("Next Target"): with no trajectory observed towards the next
    /// target, `P(next | s_{0:t}) ∝ sum_h P(h | s_{0:t}) P(next | h)`, with the transition prior
    /// given as `log_transition(current, next)`. O(|hypotheses| |next|).
    pub fn next_target(
        &self,
        next: &[Hypothesis],
        log_transition: impl Fn(&Hypothesis, &Hypothesis) -> f64,
    ) -> Result<Vec<f64>> {
        if next.is_empty() {
            return Err(Error::Empty {
                what: "next-target candidates".into(),
            });
        }
        let mut terms = vec![0.0; self.hypotheses.len()];
        let log_w: Vec<f64> = next
            .iter()
            .map(|nh| {
                for (i, h) in self.hypotheses.iter().enumerate() {
                    terms[i] = self.log_posterior[i] + log_transition(h, nh);
                }
                log_sum_exp(&terms)
            })
            .collect();
        Ok(normalise(&log_w)?.1)
    }
}

/// The Bayesian predictor over a set of intention models sharing the same dynamics
/// (`A`, `B`, `Sigma`), precomputed to a largest duration.
///
/// Eq. 6.7's likelihood of the observed prefix is
/// `prod_tau pi(a_tau | s_tau, G, I, T) p(s_{tau+1} | s_tau, a_tau)`; the posterior keeps only
/// the policy factors. The dynamics factors are common to every hypothesis, and so cancel in
/// the normalisation, only if every intention has the same dynamics; hence
/// [`Predictor::new`] requires them to be equal.
#[derive(Debug, Clone)]
pub struct Predictor {
    intentions: Vec<IntentionModel>,
    tables: Vec<Tables>,
    max_horizon: usize,
    distance_dims: Vec<usize>,
}

impl Predictor {
    /// Precomputes every intention to `max_horizon` steps (O(I T (m+n)^3), parallel).
    /// `distance_dims` are the state components of `dist` (positions `[0, 1, 2]` for the hand
    /// model); `avg_step_distance` must be positive and finite.
    ///
    /// Every intention must have exactly the dynamics of intention 0 ([`Error::Mismatch`]
    /// otherwise; see the type's documentation), and every `C_aa` up to `max_horizon` must be
    /// positive definite ([`Error::NotPositiveDefinite`] naming the step; a fit only checks
    /// up to [`crate::FitParams::check_horizon`]).
    pub fn new(
        intentions: Vec<IntentionModel>,
        max_horizon: usize,
        distance_dims: Vec<usize>,
    ) -> Result<Self> {
        let first = intentions.first().ok_or_else(|| Error::Empty {
            what: "intention models".into(),
        })?;
        let (n, na) = (first.model.state_dim(), first.model.action_dim());
        for (i, im) in intentions.iter().enumerate() {
            if im.model.state_dim() != n || im.model.action_dim() != na {
                return Err(Error::InvalidParameter {
                    name: "intentions",
                    reason: format!(
                        "intention {i} has dimensions ({}, {}), intention 0 ({n}, {na})",
                        im.model.state_dim(),
                        im.model.action_dim()
                    ),
                });
            }
            if im.model.dynamics() != first.model.dynamics() {
                return Err(Error::Mismatch {
                    what: format!(
                        "intention {i} has other dynamics (A, B, Sigma) than intention 0; the \
                         posterior omits p(s'|s,a), which cancels only for shared dynamics"
                    ),
                });
            }
            if !(im.avg_step_distance.is_finite() && im.avg_step_distance > 0.0) {
                return Err(Error::InvalidParameter {
                    name: "avg_step_distance",
                    reason: format!(
                        "intention {i}: must be positive and finite, got {}",
                        im.avg_step_distance
                    ),
                });
            }
        }
        if let Some(&bad) = distance_dims.iter().find(|&&d| d >= n) {
            return Err(Error::Index {
                what: "distance dimension".into(),
                index: bad,
                len: n,
            });
        }
        if distance_dims.is_empty() {
            return Err(Error::Empty {
                what: "distance dimensions".into(),
            });
        }
        let tables = intentions
            .par_iter()
            .map(|im| Tables::new(&im.model, max_horizon))
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            intentions,
            tables,
            max_horizon,
            distance_dims,
        })
    }

    /// The largest duration served.
    #[must_use]
    pub fn max_horizon(&self) -> usize {
        self.max_horizon
    }

    /// The intention models.
    #[must_use]
    pub fn intentions(&self) -> &[IntentionModel] {
        &self.intentions
    }

    /// Resolves durations: explicit ones must be in `max(t, 1)..=max_horizon`; inferred ones
    /// are `t + round(dist / avgdist)`, raised to 1 when `t = 0` and the goal is reached, and
    /// lowered to `max_horizon` when beyond it (recorded in [`Hypothesis::clamped_from`]).
    fn resolve(&self, obs: &Observation, candidates: &[Candidate]) -> Result<Vec<Hypothesis>> {
        let (t, lo) = self.check_observation(obs, candidates)?;
        let current = obs.current_state();
        candidates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let (duration, clamped_from) = self.resolve_one(t, lo, &current, i, c)?;
                Ok(Hypothesis {
                    goal: c.goal.clone(),
                    intention: c.intention,
                    duration,
                    clamped_from,
                })
            })
            .collect()
    }

    /// The checks of [`Predictor::resolve`] on the observation: candidates present, the
    /// prefix's shape, and a largest duration of at least `max(t, 1)`. Returns `(t, max(t, 1))`.
    fn check_observation(
        &self,
        obs: &Observation,
        candidates: &[Candidate],
    ) -> Result<(usize, usize)> {
        if candidates.is_empty() {
            return Err(Error::Empty {
                what: "candidates".into(),
            });
        }
        check_prefix(&self.intentions[0].model, &obs.states, &obs.actions)?;
        let t = obs.steps();
        let lo = t.max(1);
        if lo > self.max_horizon {
            return Err(Error::Horizon {
                horizon: self.max_horizon,
                reason: format!(
                    "the predictor's largest duration is shorter than the observed prefix of {t} steps"
                ),
            });
        }
        Ok((t, lo))
    }

    /// Candidate `i`'s duration and, when the inferred one was clamped, its unclamped value
    /// (see [`Predictor::resolve`]); `current` is `s_t`, `lo = max(t, 1)`.
    fn resolve_one(
        &self,
        t: usize,
        lo: usize,
        current: &DVector<f64>,
        i: usize,
        c: &Candidate,
    ) -> Result<(usize, Option<usize>)> {
        let im = self
            .intentions
            .get(c.intention)
            .ok_or_else(|| Error::Index {
                what: format!("intention of candidate {i}"),
                index: c.intention,
                len: self.intentions.len(),
            })?;
        // The error messages name the candidate; format them only on failure.
        let n = self.intentions[0].model.state_dim();
        if c.goal.len() != n || c.goal.iter().any(|x| !x.is_finite()) {
            check_len(&format!("goal of candidate {i}"), &c.goal, n)?;
            check_finite(&format!("goal of candidate {i}"), &c.goal)?;
        }
        match c.duration {
            Some(d) if d < lo || d > self.max_horizon => Err(Error::Horizon {
                horizon: d,
                reason: format!(
                    "candidate {i}: must be in {lo}..={} (observed prefix {t} steps)",
                    self.max_horizon
                ),
            }),
            Some(d) => Ok((d, None)),
            None => {
                let dist = distance(current, &c.goal, &self.distance_dims);
                let extra = (dist / im.avg_step_distance).round();
                let extra = if extra.is_finite() {
                    extra as usize
                } else {
                    usize::MAX
                };
                let inferred = t.saturating_add(extra);
                let clamped_from = (inferred > self.max_horizon).then_some(inferred);
                Ok((inferred.clamp(lo, self.max_horizon), clamped_from))
            }
        }
    }

    fn finish(
        obs: &Observation,
        hypotheses: Vec<Hypothesis>,
        log_likelihood: Vec<f64>,
        prior: &dyn Prior,
        previous_intentions: &[usize],
    ) -> Result<Posterior> {
        prior.check(obs.states.nrows())?;
        let current = obs.current_state();
        let ctx = PriorContext {
            current_state: &current,
            previous_intentions,
        };
        let log_prior: Vec<f64> = hypotheses
            .iter()
            .map(|h| prior.log_prior(&ctx, h))
            .collect();
        let joint: Vec<f64> = log_likelihood
            .iter()
            .zip(&log_prior)
            .map(|(l, p)| l + p)
            .collect();
        let (log_posterior, probabilities) = normalise(&joint)?;
        Ok(Posterior {
            hypotheses,
            log_likelihood,
            log_prior,
            log_posterior,
            probabilities,
        })
    }

    /// The posterior over `candidates` given the observed prefix (eq. 6.7), with the goal
    /// precomputation: O(D t mn + H n^2) for `D` distinct (intention, duration) pairs and `H`
    /// hypotheses. `previous_intentions` (oldest first) is passed to the prior.
    /// [`StreamingPosterior`] computes the same numbers without allocating per call and
    /// reuses the sweeps over a growing prefix.
    pub fn posterior(
        &self,
        obs: &Observation,
        candidates: &[Candidate],
        prior: &dyn Prior,
        previous_intentions: &[usize],
    ) -> Result<Posterior> {
        let mut stream = StreamingPosterior::new(self);
        stream.update(obs, candidates, prior, previous_intentions, 1.0)?;
        Ok(stream.to_posterior(candidates))
    }

    /// The same posterior computed the slow way: a full backward pass and a direct
    /// likelihood per hypothesis (O(H T (m+n)^3)). A reference for tests.
    pub fn posterior_exhaustive(
        &self,
        obs: &Observation,
        candidates: &[Candidate],
        prior: &dyn Prior,
        previous_intentions: &[usize],
    ) -> Result<Posterior> {
        let hypotheses = self.resolve(obs, candidates)?;
        let log_likelihood = hypotheses
            .iter()
            .map(|h| {
                prefix_log_likelihood(
                    &self.intentions[h.intention].model,
                    &obs.states,
                    &obs.actions,
                    &h.goal,
                    h.duration,
                )
            })
            .collect::<Result<Vec<_>>>()?;
        Self::finish(obs, hypotheses, log_likelihood, prior, previous_intentions)
    }
}

/// [`normalise`] into reused buffers (the same arithmetic).
fn normalise_into(log_w: &[f64], log_p: &mut Vec<f64>, p: &mut Vec<f64>) -> Result<()> {
    if log_w.iter().any(|x| x.is_nan() || *x == f64::INFINITY) {
        return Err(Error::Numerical {
            what: "unnormalised log posterior".into(),
        });
    }
    let z = log_sum_exp(log_w);
    if z == f64::NEG_INFINITY {
        return Err(Error::ZeroPosterior);
    }
    log_p.clear();
    log_p.extend(log_w.iter().map(|x| x - z));
    p.clear();
    p.extend(log_p.iter().map(|x| x.exp()));
    Ok(())
}

/// Advances one (intention, duration) sweep of the goal precomputation over the observed
/// steps `from..to`: `alpha += e^T C_aa e` and `beta += (C_aa L_k)^T e` with
/// `e = a_tau - K_k s_tau`, `k = duration - tau`. Splitting `0..t` into pieces performs the
/// same floating-point operations in the same order as one pass. Action dimensions up to 4
/// run with the action-sized vectors in registers (the same operations, row by row, in the
/// same order).
#[allow(
    clippy::too_many_arguments,
    reason = "the sweep's state and scratch, kept flat"
)]
fn advance_sweep(
    tab: &Tables,
    (n, na): (usize, usize),
    (states, actions): (&[f64], &[f64]),
    duration: usize,
    (from, to): (usize, usize),
    alpha: &mut f64,
    beta: &mut [f64],
    (e, w): (&mut [f64], &mut [f64]),
) {
    let fixed = (states, actions, duration, (from, to));
    match (na, n) {
        // The hand model (`crate::hand`): everything in registers.
        (3, 10) => advance_sweep_sized::<3, 10>(tab, fixed, alpha, beta),
        _ => advance_sweep_by_action(tab, (n, na), fixed, alpha, beta, (e, w)),
    }
}

/// [`advance_sweep`] for any state dimension.
#[allow(
    clippy::type_complexity,
    reason = "the sweep's inputs, as advance_sweep takes them"
)]
fn advance_sweep_by_action(
    tab: &Tables,
    (n, na): (usize, usize),
    fixed: (&[f64], &[f64], usize, (usize, usize)),
    alpha: &mut f64,
    beta: &mut [f64],
    (e, w): (&mut [f64], &mut [f64]),
) {
    match na {
        1 => advance_sweep_fixed::<1>(tab, n, fixed, alpha, beta),
        2 => advance_sweep_fixed::<2>(tab, n, fixed, alpha, beta),
        3 => advance_sweep_fixed::<3>(tab, n, fixed, alpha, beta),
        4 => advance_sweep_fixed::<4>(tab, n, fixed, alpha, beta),
        _ => advance_sweep_general(tab, (n, na), fixed, alpha, beta, (e, w)),
    }
}

/// [`advance_sweep`] with slices of any size: the reference loop.
#[allow(
    clippy::type_complexity,
    reason = "the sweep's inputs, as advance_sweep takes them"
)]
fn advance_sweep_general(
    tab: &Tables,
    (n, na): (usize, usize),
    (states, actions, duration, (from, to)): (&[f64], &[f64], usize, (usize, usize)),
    alpha: &mut f64,
    beta: &mut [f64],
    (e, w): (&mut [f64], &mut [f64]),
) {
    for tau in from..to {
        let k = duration - tau;
        let s = &states[tau * n..(tau + 1) * n];
        let a = &actions[tau * na..(tau + 1) * na];
        let gain = &tab.gain[(k - 1) * na * n..k * na * n];
        let c = &tab.c_aa[(k - 1) * na * na..k * na * na];
        let cl = &tab.cl[(k - 1) * na * n..k * na * n];
        for i in 0..na {
            let row = &gain[i * n..(i + 1) * n];
            e[i] = a[i] - row.iter().zip(s).map(|(x, y)| x * y).sum::<f64>();
        }
        for i in 0..na {
            let row = &c[i * na..(i + 1) * na];
            w[i] = row.iter().zip(&*e).map(|(x, y)| x * y).sum::<f64>();
            *alpha += e[i] * w[i];
        }
        for i in 0..na {
            let row = &cl[i * n..(i + 1) * n];
            let ei = e[i];
            for (bj, r) in beta.iter_mut().zip(row) {
                *bj += r * ei;
            }
        }
    }
}

/// [`advance_sweep`] for `NA` action dimensions. Each row's dot product accumulates from
/// `-0.0` (the identity of `Iterator::sum` for `f64`) over the columns in order, as the
/// general loop does; only the rows are interleaved.
fn advance_sweep_fixed<const NA: usize>(
    tab: &Tables,
    n: usize,
    (states, actions, duration, (from, to)): (&[f64], &[f64], usize, (usize, usize)),
    alpha: &mut f64,
    beta: &mut [f64],
) {
    for tau in from..to {
        let k = duration - tau;
        let s = &states[tau * n..(tau + 1) * n];
        let a = &actions[tau * NA..(tau + 1) * NA];
        let gain = &tab.gain[(k - 1) * NA * n..k * NA * n];
        let c = &tab.c_aa[(k - 1) * NA * NA..k * NA * NA];
        let cl = &tab.cl[(k - 1) * NA * n..k * NA * n];
        let mut dot = [-0.0f64; NA];
        for (j, &sj) in s.iter().enumerate() {
            for (i, d) in dot.iter_mut().enumerate() {
                *d += gain[i * n + j] * sj;
            }
        }
        let e: [f64; NA] = std::array::from_fn(|i| a[i] - dot[i]);
        for i in 0..NA {
            let mut wi = -0.0f64;
            for (l, el) in e.iter().enumerate() {
                wi += c[i * NA + l] * el;
            }
            *alpha += e[i] * wi;
        }
        for (i, &ei) in e.iter().enumerate() {
            let row = &cl[i * n..(i + 1) * n];
            for (bj, r) in beta.iter_mut().zip(row) {
                *bj += r * ei;
            }
        }
    }
}

/// [`advance_sweep`] for `NA` action and `N` state dimensions, `beta` held in registers (the
/// same operations in the same order as [`advance_sweep_fixed`]).
fn advance_sweep_sized<const NA: usize, const N: usize>(
    tab: &Tables,
    (states, actions, duration, (from, to)): (&[f64], &[f64], usize, (usize, usize)),
    alpha: &mut f64,
    beta: &mut [f64],
) {
    let mut b: [f64; N] = std::array::from_fn(|j| beta[j]);
    let mut al = *alpha;
    for tau in from..to {
        let k = duration - tau;
        let s = &states[tau * N..(tau + 1) * N];
        let a = &actions[tau * NA..(tau + 1) * NA];
        let gain = &tab.gain[(k - 1) * NA * N..k * NA * N];
        let c = &tab.c_aa[(k - 1) * NA * NA..k * NA * NA];
        let cl = &tab.cl[(k - 1) * NA * N..k * NA * N];
        let mut dot = [-0.0f64; NA];
        for j in 0..N {
            for i in 0..NA {
                dot[i] += gain[i * N + j] * s[j];
            }
        }
        let e: [f64; NA] = std::array::from_fn(|i| a[i] - dot[i]);
        for i in 0..NA {
            let mut wi = -0.0f64;
            for l in 0..NA {
                wi += c[i * NA + l] * e[l];
            }
            al += e[i] * wi;
        }
        for i in 0..NA {
            for j in 0..N {
                b[j] += cl[i * N + j] * e[i];
            }
        }
    }
    *alpha = al;
    beta.copy_from_slice(&b);
}

/// `(hi - lo) g` as `posterior`'s two `gemv` calls compute it (`hi g`, then `- lo g` added),
/// on the rows and columns where `g` is non-zero only: a zero column adds `±0` to every row,
/// and a row where `g` is zero only meets `g` again in `g . ((hi - lo) g)`, as a `±0` term, so
/// the rows kept are bit for bit those of the full products and `g . ((hi - lo) g)` is
/// unchanged. Other rows are left at 0. O(nnz(g)^2) instead of O(n^2).
fn gamma_times_goal(
    hi: &DMatrix<f64>,
    lo: &DMatrix<f64>,
    g: &DVector<f64>,
    nonzero: &mut Vec<usize>,
    out: &mut DVector<f64>,
) {
    let n = g.len();
    let (g, hi, lo) = (g.as_slice(), hi.as_slice(), lo.as_slice());
    nonzero.clear();
    nonzero.extend(
        g.iter()
            .enumerate()
            .filter(|(_, x)| **x != 0.0)
            .map(|(j, _)| j),
    );
    out.fill(0.0);
    for &i in nonzero.iter() {
        // nalgebra's gemv: y = (alpha a_i0) x_0, then y = (alpha a_ij) x_j + y column by
        // column (alpha = 1, then -1 for `lo`); column-major storage.
        let mut y = 0.0;
        for (m, &j) in nonzero.iter().enumerate() {
            let term = hi[j * n + i] * g[j];
            y = if m == 0 { term } else { term + y };
        }
        for &j in nonzero.iter() {
            y += -lo[j * n + i] * g[j];
        }
        out[i] = y;
    }
}

/// One (intention, duration) sweep: `alpha` and `beta` over the first `steps` observed steps.
#[derive(Debug, Clone)]
struct Sweep {
    key: usize,
    steps: usize,
    alpha: f64,
    beta: DVector<f64>,
}

/// The posterior of eq. 6.7 for a sequence of calls, e.g. one prediction per frame of a
/// trajectory being observed: the numbers of [`Predictor::posterior`] followed by
/// [`Posterior::tempered`], bit for bit, into buffers reused from call to call, so a call
/// allocates nothing once the buffers have grown.
///
/// The `alpha`/`beta` sweep of each (intention, duration) is kept between calls: when the new
/// observation extends the one of the previous call (the same states and actions, compared
/// bit for bit, plus more steps), a sweep only advances over the new steps, which is the same
/// arithmetic as sweeping from the start; otherwise every sweep starts again. A call costs
/// O((n + m) t) for that comparison, O(D' mn) for the sweep steps not yet done (`D'` distinct
/// (intention, duration) pairs) and O(H n^2) per hypothesis, plus one prior evaluation per
/// hypothesis.
///
/// The results (durations, log-likelihoods, log-priors, tempered log-posterior and
/// probabilities, in candidate order) are read through the accessors after
/// [`StreamingPosterior::update`]; [`StreamingPosterior::to_posterior`] builds the
/// [`Posterior`].
#[derive(Debug, Clone)]
pub struct StreamingPosterior<'p> {
    predictor: &'p Predictor,
    /// The observed prefix the sweeps were advanced over (column-major, `t n` and `t m`).
    seen_states: Vec<f64>,
    seen_actions: Vec<f64>,
    /// `intention * (max_horizon + 1) + duration` -> index into `sweeps` plus one (0: none).
    slot_of: Vec<u32>,
    sweeps: Vec<Sweep>,
    active: usize,
    e: Vec<f64>,
    w: Vec<f64>,
    gamma_g: DVector<f64>,
    nonzero: Vec<usize>,
    current: DVector<f64>,
    scratch: Hypothesis,
    joint: Vec<f64>,
    durations: Vec<usize>,
    clamped_from: Vec<Option<usize>>,
    log_likelihood: Vec<f64>,
    log_prior: Vec<f64>,
    log_posterior: Vec<f64>,
    probabilities: Vec<f64>,
}

impl<'p> StreamingPosterior<'p> {
    /// Empty buffers for `predictor` (O(I T) for the sweep index).
    #[must_use]
    pub fn new(predictor: &'p Predictor) -> Self {
        let model = &predictor.intentions[0].model;
        let (n, na) = (model.state_dim(), model.action_dim());
        Self {
            predictor,
            seen_states: Vec::new(),
            seen_actions: Vec::new(),
            slot_of: vec![0; predictor.intentions.len() * (predictor.max_horizon + 1)],
            sweeps: Vec::new(),
            active: 0,
            e: vec![0.0; na],
            w: vec![0.0; na],
            gamma_g: DVector::zeros(n),
            nonzero: Vec::with_capacity(n),
            current: DVector::zeros(n),
            scratch: Hypothesis {
                goal: DVector::zeros(n),
                intention: 0,
                duration: 1,
                clamped_from: None,
            },
            joint: Vec::new(),
            durations: Vec::new(),
            clamped_from: Vec::new(),
            log_likelihood: Vec::new(),
            log_prior: Vec::new(),
            log_posterior: Vec::new(),
            probabilities: Vec::new(),
        }
    }

    /// The predictor.
    #[must_use]
    pub fn predictor(&self) -> &'p Predictor {
        self.predictor
    }

    /// Computes `predictor.posterior(obs, candidates, prior, previous_intentions)?
    /// .tempered(beta)?` into the buffers (`beta = 1`: the posterior of eq. 6.7 as printed).
    /// The same errors as those two calls; after an error the results are unspecified (the
    /// kept sweeps stay valid).
    pub fn update(
        &mut self,
        obs: &Observation,
        candidates: &[Candidate],
        prior: &dyn Prior,
        previous_intentions: &[usize],
        beta: f64,
    ) -> Result<()> {
        if !(beta.is_finite() && beta > 0.0) {
            return Err(Error::InvalidParameter {
                name: "beta",
                reason: format!("likelihood temperature must be finite and positive, got {beta}"),
            });
        }
        let p = self.predictor;
        let (t, lo) = p.check_observation(obs, candidates)?;
        let model = &p.intentions[0].model;
        let (n, na) = (model.state_dim(), model.action_dim());
        self.current.copy_from(&obs.states.column(t));
        self.durations.clear();
        self.clamped_from.clear();
        for (i, c) in candidates.iter().enumerate() {
            let (d, clamped) = p.resolve_one(t, lo, &self.current, i, c)?;
            self.durations.push(d);
            self.clamped_from.push(clamped);
        }
        self.keep_or_reset_sweeps(obs);
        let states = obs.states.as_slice();
        let actions = obs.actions.as_slice();
        self.log_likelihood.clear();
        for (idx, c) in candidates.iter().enumerate() {
            let duration = self.durations[idx];
            let tab = &p.tables[c.intention];
            let key = c.intention * (p.max_horizon + 1) + duration;
            let slot = self.slot(key, n);
            let sw = &mut self.sweeps[slot];
            if sw.steps < t {
                advance_sweep(
                    tab,
                    (n, na),
                    (states, actions),
                    duration,
                    (sw.steps, t),
                    &mut sw.alpha,
                    sw.beta.as_mut_slice(),
                    (&mut self.e, &mut self.w),
                );
                sw.steps = t;
            }
            let (hi, lo) = (duration, duration - t);
            gamma_times_goal(
                &tab.gamma_prefix[hi],
                &tab.gamma_prefix[lo],
                &c.goal,
                &mut self.nonzero,
                &mut self.gamma_g,
            );
            let constant = tab.const_prefix[hi] - tab.const_prefix[lo];
            self.log_likelihood.push(
                constant - 0.5 * sw.alpha + sw.beta.dot(&c.goal) - 0.5 * c.goal.dot(&self.gamma_g),
            );
        }
        prior.check(n)?;
        let ctx = PriorContext {
            current_state: &self.current,
            previous_intentions,
        };
        self.log_prior.clear();
        for ((c, &duration), clamped) in candidates
            .iter()
            .zip(&self.durations)
            .zip(&self.clamped_from)
        {
            self.scratch.goal.copy_from(&c.goal);
            self.scratch.intention = c.intention;
            self.scratch.duration = duration;
            self.scratch.clamped_from = *clamped;
            self.log_prior.push(prior.log_prior(&ctx, &self.scratch));
        }
        self.joint.clear();
        self.joint.extend(
            self.log_likelihood
                .iter()
                .zip(&self.log_prior)
                .map(|(l, p)| beta * l + p),
        );
        normalise_into(
            &self.joint,
            &mut self.log_posterior,
            &mut self.probabilities,
        )
    }

    /// The sweep of `key` (`intention * (max_horizon + 1) + duration`), a new one at step 0
    /// (reusing a slot's allocation) when there is none.
    fn slot(&mut self, key: usize, n: usize) -> usize {
        if let Some(s) = self.slot_of[key].checked_sub(1) {
            return s as usize;
        }
        if self.active == self.sweeps.len() {
            self.sweeps.push(Sweep {
                key,
                steps: 0,
                alpha: 0.0,
                beta: DVector::zeros(n),
            });
        }
        let sw = &mut self.sweeps[self.active];
        sw.key = key;
        sw.steps = 0;
        sw.alpha = 0.0;
        sw.beta.fill(0.0);
        self.active += 1;
        self.slot_of[key] = self.active as u32;
        self.active - 1
    }

    /// Keeps the sweeps when `obs` extends the prefix they were advanced over (bit for bit),
    /// forgets them otherwise; then records `obs`'s steps as the prefix.
    fn keep_or_reset_sweeps(&mut self, obs: &Observation) {
        let states = obs.states.as_slice();
        let actions = obs.actions.as_slice();
        let (ns, na) = (self.seen_states.len(), self.seen_actions.len());
        let same = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits());
        // Sweeps read s_tau and a_tau for tau < t: states[..t n] and actions[..t m].
        let t = obs.steps();
        let n = obs.states.nrows();
        let extends = na <= actions.len()
            && ns <= t * n
            && same(&self.seen_actions, &actions[..na])
            && same(&self.seen_states, &states[..ns]);
        if !extends {
            for sw in &self.sweeps[..self.active] {
                self.slot_of[sw.key] = 0;
            }
            self.active = 0;
            self.seen_states.clear();
            self.seen_actions.clear();
        }
        let (ns, na) = (self.seen_states.len(), self.seen_actions.len());
        self.seen_states.extend_from_slice(&states[ns..t * n]);
        self.seen_actions.extend_from_slice(&actions[na..]);
    }

    /// Durations of the last update, in candidate order.
    #[must_use]
    pub fn durations(&self) -> &[usize] {
        &self.durations
    }

    /// Unclamped inferred durations of the last update ([`Hypothesis::clamped_from`]).
    #[must_use]
    pub fn clamped_from(&self) -> &[Option<usize>] {
        &self.clamped_from
    }

    /// `log prod_tau pi(a_tau | s_tau, G, I, T)` of the last update (untempered).
    #[must_use]
    pub fn log_likelihood(&self) -> &[f64] {
        &self.log_likelihood
    }

    /// Log priors of the last update.
    #[must_use]
    pub fn log_prior(&self) -> &[f64] {
        &self.log_prior
    }

    /// Normalised (tempered) log posterior of the last update.
    #[must_use]
    pub fn log_posterior(&self) -> &[f64] {
        &self.log_posterior
    }

    /// Posterior probabilities of the last update (sum to 1).
    #[must_use]
    pub fn probabilities(&self) -> &[f64] {
        &self.probabilities
    }

    /// Index of the most probable hypothesis of the last update (as [`Posterior::argmax`]).
    #[must_use]
    pub fn argmax(&self) -> usize {
        let mut best = 0;
        for (i, p) in self.probabilities.iter().enumerate() {
            if *p > self.probabilities[best] {
                best = i;
            }
        }
        best
    }

    /// The last update as a [`Posterior`] over `candidates` (the ones passed to it; goals are
    /// cloned). O(H n).
    #[must_use]
    pub fn to_posterior(&self, candidates: &[Candidate]) -> Posterior {
        Posterior {
            hypotheses: candidates
                .iter()
                .zip(&self.durations)
                .zip(&self.clamped_from)
                .map(|((c, &duration), &clamped_from)| Hypothesis {
                    goal: c.goal.clone(),
                    intention: c.intention,
                    duration,
                    clamped_from,
                })
                .collect(),
            log_likelihood: self.log_likelihood.clone(),
            log_prior: self.log_prior.clone(),
            log_posterior: self.log_posterior.clone(),
            probabilities: self.probabilities.clone(),
        }
    }
}

/// Targets as points over the distance dimensions with their intentions, stored one
/// coordinate array per dimension, the layout of [`MarkovDistanceTransition::next_target`]'s
/// pair loop. A point may carry an anchor (an id, e.g. the object its target is sampled
/// around) and its offset from the anchor: the distance of two points with the same anchor is
/// then the distance of their offsets, which does not change when the anchor moves (see
/// [`NextTargetCache`]). Reusable: [`TargetPoints::clear`] keeps the allocations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TargetPoints {
    coords: Vec<Vec<f64>>,
    offsets: Vec<Vec<f64>>,
    anchors: Vec<usize>,
    intentions: Vec<usize>,
}

/// The anchor of a point without one ([`TargetPoints::push`]).
const NO_ANCHOR: usize = usize::MAX;

impl TargetPoints {
    /// No points, of dimension `dim` (the number of distance dimensions).
    #[must_use]
    pub fn new(dim: usize) -> Self {
        Self {
            coords: vec![Vec::new(); dim],
            offsets: vec![Vec::new(); dim],
            anchors: Vec::new(),
            intentions: Vec::new(),
        }
    }

    /// The points of `hypotheses` over the state components `dims` (as
    /// [`DistancePrior`](crate::DistancePrior) and [`Predictor::new`] take them), without
    /// anchors. O(H |dims|). Errors: a component outside a goal ([`Error::Index`]).
    pub fn from_hypotheses(hypotheses: &[Hypothesis], dims: &[usize]) -> Result<Self> {
        let mut out = Self::new(dims.len());
        let mut point = vec![0.0; dims.len()];
        for h in hypotheses {
            for (p, &d) in point.iter_mut().zip(dims) {
                *p = *h.goal.get(d).ok_or_else(|| Error::Index {
                    what: "distance dimension of a hypothesis goal".into(),
                    index: d,
                    len: h.goal.len(),
                })?;
            }
            out.push(&point, h.intention)?;
        }
        Ok(out)
    }

    /// Forgets the points, keeping the dimension and the allocations.
    pub fn clear(&mut self) {
        for c in self.coords.iter_mut().chain(&mut self.offsets) {
            c.clear();
        }
        self.anchors.clear();
        self.intentions.clear();
    }

    /// Appends a point without an anchor. Errors: `point.len() != dim` ([`Error::Shape`]).
    pub fn push(&mut self, point: &[f64], intention: usize) -> Result<()> {
        self.push_point(point, None, intention)
    }

    /// Appends a point that is `offset` from anchor `anchor` (any id but `usize::MAX`; the
    /// caller guarantees `point = anchor position + offset` up to rounding). Errors: lengths
    /// other than `dim` ([`Error::Shape`]), `anchor == usize::MAX`
    /// ([`Error::InvalidParameter`]).
    pub fn push_anchored(
        &mut self,
        point: &[f64],
        anchor: usize,
        offset: &[f64],
        intention: usize,
    ) -> Result<()> {
        if anchor == NO_ANCHOR {
            return Err(Error::InvalidParameter {
                name: "anchor",
                reason: "usize::MAX is reserved for points without an anchor".into(),
            });
        }
        self.push_point(point, Some((anchor, offset)), intention)
    }

    fn push_point(
        &mut self,
        point: &[f64],
        anchor: Option<(usize, &[f64])>,
        intention: usize,
    ) -> Result<()> {
        let dim = self.coords.len();
        let bad = |len: usize, what: &str| Error::Shape {
            what: what.into(),
            got_rows: len,
            got_cols: 1,
            expected_rows: dim,
            expected_cols: 1,
        };
        if point.len() != dim {
            return Err(bad(point.len(), "target point"));
        }
        if let Some((_, offset)) = anchor {
            if offset.len() != dim {
                return Err(bad(offset.len(), "target offset from its anchor"));
            }
        }
        for (c, &x) in self.coords.iter_mut().zip(point) {
            c.push(x);
        }
        for (d, o) in self.offsets.iter_mut().enumerate() {
            o.push(anchor.map_or(0.0, |(_, off)| off[d]));
        }
        self.anchors.push(anchor.map_or(NO_ANCHOR, |(a, _)| a));
        self.intentions.push(intention);
        Ok(())
    }

    /// Number of points.
    #[must_use]
    pub fn len(&self) -> usize {
        self.intentions.len()
    }

    /// Whether there are no points.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.intentions.is_empty()
    }

    /// Number of coordinates per point.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.coords.len()
    }

    /// The intentions, in point order.
    #[must_use]
    pub fn intentions(&self) -> &[usize] {
        &self.intentions
    }

    /// Coordinate `d` of every point.
    #[must_use]
    pub fn coordinate(&self, d: usize) -> &[f64] {
        &self.coords[d]
    }

    /// Whether `other` has the same anchors, offsets and intentions bit for bit (the
    /// absolute coordinates may differ).
    fn same_layout(&self, other: &Self) -> bool {
        let bits = |a: &[f64], b: &[f64]| {
            a.len() == b.len() && a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits())
        };
        self.anchors == other.anchors
            && self.intentions == other.intentions
            && self.offsets.len() == other.offsets.len()
            && self
                .offsets
                .iter()
                .zip(&other.offsets)
                .all(|(a, b)| bits(a, b))
    }
}

/// What [`MarkovDistanceTransition::next_target_cached`] keeps between calls: the kernel
/// values `exp(-alpha dist)` of the (current, next) pairs that share an anchor, computed from
/// their offsets, with the point sets they belong to. While a later call has the same
/// anchors, offsets and intentions (compared bit for bit) and the same `alpha`, those values
/// are reused however the anchors have moved; otherwise they are recomputed.
#[derive(Debug, Clone, Default)]
pub struct NextTargetCache {
    current: TargetPoints,
    next: TargetPoints,
    alpha: f64,
    valid: bool,
    /// Per next point, where its shared-anchor kernel values start in `kernel`.
    start: Vec<usize>,
    kernel: Vec<f64>,
    // Scratch reused between calls.
    order: Vec<usize>,
    ranges: Vec<(usize, usize, usize)>,
    sorted: Vec<Vec<f64>>,
    sorted_offsets: Vec<Vec<f64>>,
    rows: Vec<usize>,
    log_weights: Vec<f64>,
    weights: Vec<f64>,
    terms: Vec<f64>,
    zeros: Vec<f64>,
}

impl NextTargetCache {
    /// An empty cache.
    #[must_use]
    pub fn new() -> Self {
        Self::default()
    }
}

/// The next-target transition of the full prior (distance times Markov):
/// `log P(next | current) = table[current.intention][next.intention] - alpha dist(current,
/// next)`, `dist` Euclidean over the points' coordinates, `table` row-major over `symbols`
/// intention symbols (e.g. `MarkovPrior::log_prob(previous_last, current, next)`); an
/// intention outside the table has transition probability 0.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovDistanceTransition {
    table: Vec<f64>,
    symbols: usize,
    alpha: f64,
    exp: ExpNonPositive,
}

/// `exp(x)` for `x <= 0` (`-inf` included) to a few units in the last place, branch-free so
/// that loops over it vectorise: `x = (64 e + j) ln 2 / 64 + r` with `|r| <= ln 2 / 128`,
/// `exp(x) = 2^e 2^(j/64) exp(r)`, `2^(j/64)` from a table and `exp(r)` by its Taylor
/// polynomial of degree 5 (truncation below 4e-17). Inputs below -708 give `exp(-708)` (about
/// 3e-308, the smallest value kept normal); callers treat sums that small separately.
#[derive(Debug, Clone, PartialEq)]
struct ExpNonPositive {
    /// `2^(j/64)`, `j = 0..64`.
    pow2: [f64; 64],
}

impl ExpNonPositive {
    // ln 2 / 64 in two parts; the high part has 32 significant bits, so `k * HI` is exact
    // for the `|k| < 2^17` that occur.
    const LN2_64_HI: f64 = f64::from_bits(0x3fe6_2e42_fee0_0000) / 64.0;
    const LN2_64_LO: f64 = f64::from_bits(0x3dea_39ef_3579_3c76) / 64.0;
    // 1.5 * 2^52: adding it rounds to an integer, held in the low mantissa bits.
    const ROUND: f64 = 6_755_399_441_055_744.0;
    /// Keeps `k + BIAS` positive so that shifts need not be arithmetic.
    const BIAS: u64 = 64 * 1024;

    fn new() -> Self {
        Self {
            pow2: std::array::from_fn(|j| (j as f64 / 64.0).exp2()),
        }
    }

    #[inline]
    fn eval(&self, x: f64) -> f64 {
        let x = x.max(-708.0);
        let shifted = x * (64.0 * std::f64::consts::LOG2_E) + Self::ROUND;
        let k = shifted - Self::ROUND;
        // The integer `k` in two's complement, plus the bias.
        let kb = shifted
            .to_bits()
            .wrapping_sub(Self::ROUND.to_bits())
            .wrapping_add(Self::BIAS);
        let r = (x - k * Self::LN2_64_HI) - k * Self::LN2_64_LO;
        let p =
            1.0 + r * (1.0 + r * (0.5 + r * (1.0 / 6.0 + r * (1.0 / 24.0 + r * (1.0 / 120.0)))));
        // 2^e with e = (kb >> 6) - 1024: exponent field e + 1023.
        let scale = f64::from_bits(((kb >> 6) - 1) << 52);
        self.pow2[(kb & 63) as usize] * p * scale
    }
}

/// The input checks of [`MarkovDistanceTransition::next_target_cached`].
fn check_next_target_inputs(
    log_posterior: &[f64],
    current: &TargetPoints,
    next: &TargetPoints,
) -> Result<()> {
    if log_posterior.len() != current.len() || current.dim() != next.dim() {
        return Err(Error::Shape {
            what: "next-target inputs (log posterior per current point, equal dimensions)".into(),
            got_rows: log_posterior.len(),
            got_cols: next.dim(),
            expected_rows: current.len(),
            expected_cols: current.dim(),
        });
    }
    if next.is_empty() {
        return Err(Error::Empty {
            what: "next-target candidates".into(),
        });
    }
    if log_posterior
        .iter()
        .any(|x| x.is_nan() || *x == f64::INFINITY)
    {
        return Err(Error::Numerical {
            what: "current log posterior".into(),
        });
    }
    Ok(())
}

/// `exp(lw_h - alpha |x_h - y_n|)` for `h` in `part` (`x` per dimension over the current
/// points, `y` over the next ones), into `out` (`lw`, `out` the part's slices). Three
/// dimensions run fused.
#[allow(
    clippy::too_many_arguments,
    reason = "the pair loop's inputs, kept flat"
)]
#[inline]
fn pair_terms(
    exp: &ExpNonPositive,
    alpha: f64,
    x: &[Vec<f64>],
    y: &[Vec<f64>],
    n: usize,
    part: std::ops::Range<usize>,
    lw: &[f64],
    out: &mut [f64],
) {
    if let ([x0, x1, x2], [y0, y1, y2]) = (x, y) {
        let (y0, y1, y2) = (y0[n], y1[n], y2[n]);
        let (x0, x1, x2) = (&x0[part.clone()], &x1[part.clone()], &x2[part]);
        for ((((t, &a0), &a1), &a2), &l) in out.iter_mut().zip(x0).zip(x1).zip(x2).zip(lw) {
            let (d0, d1, d2) = (a0 - y0, a1 - y1, a2 - y2);
            *t = exp.eval(l - alpha * (d0 * d0 + d1 * d1 + d2 * d2).sqrt());
        }
    } else {
        out.fill(0.0);
        for (xd, yd) in x.iter().zip(y) {
            let v = yd[n];
            for (q, &a) in out.iter_mut().zip(&xd[part.clone()]) {
                let d = a - v;
                *q += d * d;
            }
        }
        for (q, &l) in out.iter_mut().zip(lw) {
            *q = exp.eval(l - alpha * q.sqrt());
        }
    }
}

/// Below this, a next target's summed weight in [`MarkovDistanceTransition::next_target`] is
/// recomputed in log space (the linear-space sum may have lost precision to underflow).
const LINEAR_SUM_FLOOR: f64 = 1e-280;

impl MarkovDistanceTransition {
    /// `table` (`symbols x symbols`, row = current intention) with entries finite or `-inf`,
    /// `alpha` finite and non-negative. Errors: [`Error::Shape`], [`Error::InvalidParameter`].
    pub fn new(table: Vec<f64>, symbols: usize, alpha: f64) -> Result<Self> {
        if table.len() != symbols * symbols {
            return Err(Error::Shape {
                what: "Markov transition table".into(),
                got_rows: table.len(),
                got_cols: 1,
                expected_rows: symbols * symbols,
                expected_cols: 1,
            });
        }
        if let Some(bad) = table.iter().find(|x| x.is_nan() || **x == f64::INFINITY) {
            return Err(Error::InvalidParameter {
                name: "table",
                reason: format!("log transition probabilities must be finite or -inf, got {bad}"),
            });
        }
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "alpha",
                reason: format!("must be non-negative and finite, got {alpha}"),
            });
        }
        Ok(Self {
            table,
            symbols,
            alpha,
            exp: ExpNonPositive::new(),
        })
    }

    /// The log transition from intention `from` to intention `to` over distance `dist`.
    #[must_use]
    pub fn log_transition(&self, from: usize, to: usize, dist: f64) -> f64 {
        self.markov(from, to) - self.alpha * dist
    }

    fn markov(&self, from: usize, to: usize) -> f64 {
        if from < self.symbols && to < self.symbols {
            self.table[from * self.symbols + to]
        } else {
            f64::NEG_INFINITY
        }
    }

    /// [`Posterior::next_target`] with this transition: `P(next | s_{0:t}) ∝ sum_h P(h |
    /// s_{0:t}) P(next | h)` for every point of `next`, from the current hypotheses' log
    /// posterior (`log_posterior[h]` for point `h` of `current`), into `out` (`|next|`
    /// probabilities summing to 1). [`MarkovDistanceTransition::next_target_cached`] with a
    /// fresh cache.
    ///
    /// The Markov factor depends on the two intentions only, so the sum is taken in linear
    /// space: with `lw_h^J = log P(h) + table[I_h][J] - c` once per (hypothesis, next
    /// intention) (`c` their maximum), `sum_h exp(lw_h^J - alpha d_hn)` per next point, one
    /// exponential per pair instead of a log-sum-exp; a next target whose sum falls below
    /// 1e-280 is redone in log space. Equal to [`Posterior::next_target`] up to rounding
    /// (relative differences of a few units in the last place). O(|current| |next| dim).
    ///
    /// Errors: mismatched lengths or dimensions ([`Error::Shape`]), no next points
    /// ([`Error::Empty`]), NaN or `+inf` in `log_posterior` or every next target at zero
    /// probability ([`Error::Numerical`], [`Error::ZeroPosterior`]).
    pub fn next_target(
        &self,
        log_posterior: &[f64],
        current: &TargetPoints,
        next: &TargetPoints,
        out: &mut Vec<f64>,
    ) -> Result<()> {
        self.next_target_cached(
            log_posterior,
            current,
            next,
            &mut NextTargetCache::new(),
            out,
        )
    }

    /// [`MarkovDistanceTransition::next_target`], reusing the kernel values of the pairs that
    /// share an anchor from the previous call with `cache` when the anchors, offsets and
    /// intentions of both point sets are unchanged (see [`NextTargetCache`]): for a sequence
    /// of predictions along one trajectory, whose candidate targets keep their offsets while
    /// their anchors move, those pairs cost a multiply-add instead of a square root and an
    /// exponential. The distance of two points with the same anchor is taken between their
    /// offsets (the same number up to rounding). Same errors.
    pub fn next_target_cached(
        &self,
        log_posterior: &[f64],
        current: &TargetPoints,
        next: &TargetPoints,
        cache: &mut NextTargetCache,
        out: &mut Vec<f64>,
    ) -> Result<()> {
        check_next_target_inputs(log_posterior, current, next)?;
        let reuse = cache.valid
            && cache.alpha.to_bits() == self.alpha.to_bits()
            && cache.current.same_layout(current)
            && cache.next.same_layout(next);
        let h_len = current.len();
        let shift = self.prepare(log_posterior, current, next, cache)?;
        let c = &mut *cache;
        let exp = &self.exp;
        if !reuse {
            c.start.clear();
            c.kernel.clear();
        }
        c.terms.resize(h_len, 0.0);
        c.zeros.resize(h_len, 0.0);
        let alpha = self.alpha;
        out.clear();
        let mut log_space = false;
        for (n, &j) in next.intentions.iter().enumerate() {
            let row = c.rows[j.min(self.symbols)];
            let lw = &c.log_weights[row * h_len..(row + 1) * h_len];
            let w = &c.weights[row * h_len..(row + 1) * h_len];
            let b = next.anchors[n];
            let (s0, s1) = match c.ranges.iter().find(|r| r.0 == b && b != NO_ANCHOR) {
                Some(&(_, s0, s1)) => (s0, s1),
                None => (h_len, h_len),
            };
            // exp(lw - alpha d) over the points with another anchor, in loops without a
            // reduction so that they vectorise.
            let terms = &mut c.terms[..];
            for part in [0..s0, s1..h_len] {
                pair_terms(
                    exp,
                    alpha,
                    &c.sorted,
                    &next.coords,
                    n,
                    part.clone(),
                    &lw[part.clone()],
                    &mut terms[part],
                );
            }
            // The shared-anchor pairs: weight times the kernel of the offsets.
            if !reuse {
                c.start.push(c.kernel.len());
                let at = c.kernel.len();
                c.kernel.resize(at + (s1 - s0), 0.0);
                pair_terms(
                    exp,
                    alpha,
                    &c.sorted_offsets,
                    &next.offsets,
                    n,
                    s0..s1,
                    &c.zeros[s0..s1],
                    &mut c.kernel[at..],
                );
            }
            let at = c.start[n];
            for ((t, &wh), &k) in terms[s0..s1]
                .iter_mut()
                .zip(&w[s0..s1])
                .zip(&c.kernel[at..at + (s1 - s0)])
            {
                *t = wh * k;
            }
            let mut acc = [0.0; 4];
            let mut chunks = terms.chunks_exact(4);
            for ch in &mut chunks {
                for (a, x) in acc.iter_mut().zip(ch) {
                    *a += x;
                }
            }
            let sum =
                chunks.remainder().iter().sum::<f64>() + ((acc[0] + acc[1]) + (acc[2] + acc[3]));
            if sum < LINEAR_SUM_FLOOR {
                log_space = true;
            }
            out.push(sum);
        }
        if !reuse {
            c.current.clone_from(current);
            c.next.clone_from(next);
            c.alpha = self.alpha;
            c.valid = true;
        }
        if !log_space {
            let total: f64 = out.iter().sum();
            for p in out.iter_mut() {
                *p /= total;
            }
            return Ok(());
        }
        self.finish_in_log_space(log_posterior, current, next, shift, out)
    }

    /// Groups the current points by anchor (stable; `cache.ranges` holds (anchor, start,
    /// end) in `cache.order`), copies their coordinates and offsets in that order, and fills
    /// the log weights `lw_h^J` and weights `exp(lw_h^J)` per next intention present
    /// (`cache.rows[J]` indexes them). Returns the shift `c`.
    fn prepare(
        &self,
        log_posterior: &[f64],
        current: &TargetPoints,
        next: &TargetPoints,
        c: &mut NextTargetCache,
    ) -> Result<f64> {
        let h_len = current.len();
        let dim = current.dim();
        c.order.clear();
        c.order.extend(0..h_len);
        c.order.sort_by_key(|&h| current.anchors[h]);
        c.ranges.clear();
        for (pos, &h) in c.order.iter().enumerate() {
            let a = current.anchors[h];
            match c.ranges.last_mut() {
                Some(r) if r.0 == a => r.2 = pos + 1,
                _ => c.ranges.push((a, pos, pos + 1)),
            }
        }
        c.sorted.resize(dim, Vec::new());
        c.sorted_offsets.resize(dim, Vec::new());
        for d in 0..dim {
            c.sorted[d].clear();
            c.sorted[d].extend(c.order.iter().map(|&h| current.coords[d][h]));
            c.sorted_offsets[d].clear();
            c.sorted_offsets[d].extend(c.order.iter().map(|&h| current.offsets[d][h]));
        }
        c.rows.clear();
        c.rows.resize(self.symbols + 1, usize::MAX);
        c.log_weights.clear();
        let mut shift = f64::NEG_INFINITY;
        for &j in &next.intentions {
            let r = j.min(self.symbols);
            if c.rows[r] == usize::MAX {
                c.rows[r] = c.log_weights.len() / h_len.max(1);
                for &h in &c.order {
                    let x = log_posterior[h] + self.markov(current.intentions[h], j);
                    shift = shift.max(x);
                    c.log_weights.push(x);
                }
            }
        }
        if shift == f64::NEG_INFINITY {
            return Err(Error::ZeroPosterior);
        }
        for x in &mut c.log_weights {
            *x -= shift;
        }
        c.weights.clear();
        c.weights
            .extend(c.log_weights.iter().map(|&x| self.exp.eval(x)));
        Ok(shift)
    }

    /// Some linear-space sums in `out` underflowed: the log weights of the others
    /// (`ln sum + shift`), the small ones by a log-sum-exp over their pairs, normalised.
    fn finish_in_log_space(
        &self,
        log_posterior: &[f64],
        current: &TargetPoints,
        next: &TargetPoints,
        shift: f64,
        out: &mut Vec<f64>,
    ) -> Result<()> {
        let mut terms = vec![0.0; current.len()];
        for (n, &j) in next.intentions.iter().enumerate() {
            if out[n] >= LINEAR_SUM_FLOOR {
                out[n] = out[n].ln() + shift;
                continue;
            }
            for (h, term) in terms.iter_mut().enumerate() {
                let d2: f64 = current
                    .coords
                    .iter()
                    .zip(&next.coords)
                    .map(|(c, nc)| (c[h] - nc[n]).powi(2))
                    .sum();
                *term = log_posterior[h] + self.log_transition(current.intentions[h], j, d2.sqrt());
            }
            out[n] = log_sum_exp(&terms);
        }
        let lw = std::mem::take(out);
        let mut lp = Vec::with_capacity(lw.len());
        normalise_into(&lw, &mut lp, out)
    }
}

#[cfg(test)]
mod tests {
    #![allow(clippy::unwrap_used, reason = "tests")]

    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn exp_nonpositive_is_within_a_few_ulps_of_exp() {
        let exp = ExpNonPositive::new();
        let mut worst = 0.0f64;
        for k in 0..=200_000 {
            let x = -708.0 * f64::from(k) / 200_000.0;
            let (a, b) = (exp.eval(x), x.exp());
            worst = worst.max(((a - b) / b).abs());
        }
        assert!(worst < 5e-16, "largest relative error {worst:e}");
        assert_eq!(exp.eval(0.0).to_bits(), 1.0f64.to_bits());
        assert_eq!(exp.eval(-1e-300).to_bits(), 1.0f64.to_bits());
        // Below -708 (and -inf): the floor, exp(-708).
        let floor = (-708.0f64).exp();
        for x in [-708.0, -745.0, -1e6, f64::NEG_INFINITY] {
            assert!(((exp.eval(x) - floor) / floor).abs() < 5e-16, "{x}");
        }
    }

    #[test]
    fn sparse_gamma_product_equals_nalgebra_bit_for_bit() {
        let mut r = ChaCha8Rng::seed_from_u64(3);
        let mut nonzero = Vec::new();
        for n in [1, 4, 10, 13] {
            let hi = DMatrix::from_fn(n, n, |_, _| r.random::<f64>() - 0.5);
            let lo = DMatrix::from_fn(n, n, |_, _| r.random::<f64>() - 0.5);
            for pattern in 0..8u32 {
                let g = DVector::from_fn(n, |i, _| {
                    if (i as u32 + pattern) % 3 == 0 {
                        0.0
                    } else {
                        r.random::<f64>() * 4.0 - 2.0
                    }
                });
                let mut dense = DVector::zeros(n);
                dense.gemv(1.0, &hi, &g, 0.0);
                dense.gemv(-1.0, &lo, &g, 1.0);
                let mut sparse = DVector::zeros(n);
                gamma_times_goal(&hi, &lo, &g, &mut nonzero, &mut sparse);
                for i in 0..n {
                    if g[i] != 0.0 {
                        assert_eq!(sparse[i].to_bits(), dense[i].to_bits(), "n {n} row {i}");
                    }
                }
                assert_eq!(g.dot(&sparse).to_bits(), g.dot(&dense).to_bits());
            }
        }
    }

    /// The three sweep loops (registers for the hand model's sizes, fixed action sizes, the
    /// general loop) give the same bits, in one piece or in several.
    #[test]
    fn sweep_paths_agree_bit_for_bit() {
        let mut r = ChaCha8Rng::seed_from_u64(8);
        for (n, na) in [(10, 3), (5, 2), (4, 1), (6, 4)] {
            let horizon = 30;
            let len = |rows: usize| horizon * rows;
            let mut rand_vec =
                |k: usize| -> Vec<f64> { (0..k).map(|_| r.random::<f64>() - 0.5).collect() };
            let tab = Tables {
                gain: rand_vec(len(na * n)),
                c_aa: rand_vec(len(na * na)),
                cl: rand_vec(len(na * n)),
                gamma_prefix: Vec::new(),
                const_prefix: Vec::new(),
            };
            let t = 12;
            let states = rand_vec(t * n);
            let actions = rand_vec(t * na);
            let duration = 25;
            let run = |pieces: &[(usize, usize)], path: u8| {
                let (mut alpha, mut beta) = (0.0, vec![0.0; n]);
                let (mut e, mut w) = (vec![0.0; na], vec![0.0; na]);
                for &range in pieces {
                    let fixed = (&states[..], &actions[..], duration, range);
                    match path {
                        0 => advance_sweep(
                            &tab,
                            (n, na),
                            (&states, &actions),
                            duration,
                            range,
                            &mut alpha,
                            &mut beta,
                            (&mut e, &mut w),
                        ),
                        1 => advance_sweep_by_action(
                            &tab,
                            (n, na),
                            fixed,
                            &mut alpha,
                            &mut beta,
                            (&mut e, &mut w),
                        ),
                        _ => advance_sweep_general(
                            &tab,
                            (n, na),
                            fixed,
                            &mut alpha,
                            &mut beta,
                            (&mut e, &mut w),
                        ),
                    }
                }
                let mut out = vec![alpha.to_bits()];
                out.extend(beta.iter().map(|b| b.to_bits()));
                out
            };
            let whole = run(&[(0, t)], 2);
            for path in 0..3 {
                assert_eq!(run(&[(0, t)], path), whole, "n {n} na {na} path {path}");
                assert_eq!(
                    run(&[(0, 4), (4, 5), (5, t)], path),
                    whole,
                    "pieces, path {path}"
                );
            }
        }
    }
}
