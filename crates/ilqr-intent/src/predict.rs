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

use std::collections::HashMap;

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
        if candidates.is_empty() {
            return Err(Error::Empty {
                what: "candidates".into(),
            });
        }
        let model = &self.intentions[0].model;
        check_prefix(model, &obs.states, &obs.actions)?;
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
        let current = obs.current_state();
        candidates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let im = self
                    .intentions
                    .get(c.intention)
                    .ok_or_else(|| Error::Index {
                        what: format!("intention of candidate {i}"),
                        index: c.intention,
                        len: self.intentions.len(),
                    })?;
                check_len(
                    &format!("goal of candidate {i}"),
                    &c.goal,
                    model.state_dim(),
                )?;
                check_finite(&format!("goal of candidate {i}"), &c.goal)?;
                let mut clamped_from = None;
                let duration = match c.duration {
                    Some(d) if d < lo || d > self.max_horizon => {
                        return Err(Error::Horizon {
                            horizon: d,
                            reason: format!(
                                "candidate {i}: must be in {lo}..={} (observed prefix {t} steps)",
                                self.max_horizon
                            ),
                        });
                    }
                    Some(d) => d,
                    None => {
                        let dist = distance(&current, &c.goal, &self.distance_dims);
                        let extra = (dist / im.avg_step_distance).round();
                        let extra = if extra.is_finite() {
                            extra as usize
                        } else {
                            usize::MAX
                        };
                        let inferred = t.saturating_add(extra);
                        if inferred > self.max_horizon {
                            clamped_from = Some(inferred);
                        }
                        inferred.clamp(lo, self.max_horizon)
                    }
                };
                Ok(Hypothesis {
                    goal: c.goal.clone(),
                    intention: c.intention,
                    duration,
                    clamped_from,
                })
            })
            .collect()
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
    /// hypotheses; no allocation per time step.
    /// `previous_intentions` (oldest first) is passed to the prior.
    pub fn posterior(
        &self,
        obs: &Observation,
        candidates: &[Candidate],
        prior: &dyn Prior,
        previous_intentions: &[usize],
    ) -> Result<Posterior> {
        let hypotheses = self.resolve(obs, candidates)?;
        let model = &self.intentions[0].model;
        let (n, na) = (model.state_dim(), model.action_dim());
        let t = obs.steps();
        let states = obs.states.as_slice();
        let actions = obs.actions.as_slice();
        let mut sweeps: HashMap<(usize, usize), (f64, DVector<f64>)> = HashMap::new();
        let mut e = vec![0.0; na];
        let mut w = vec![0.0; na];
        let mut gamma_g = DVector::zeros(n);
        let mut log_likelihood = Vec::with_capacity(hypotheses.len());
        for h in &hypotheses {
            let tab = &self.tables[h.intention];
            let (alpha, beta) = sweeps.entry((h.intention, h.duration)).or_insert_with(|| {
                let mut alpha = 0.0;
                let mut beta = DVector::zeros(n);
                let b = beta.as_mut_slice();
                for tau in 0..t {
                    let k = h.duration - tau;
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
                        w[i] = row.iter().zip(&e).map(|(x, y)| x * y).sum::<f64>();
                        alpha += e[i] * w[i];
                    }
                    for i in 0..na {
                        let row = &cl[i * n..(i + 1) * n];
                        let ei = e[i];
                        for (bj, r) in b.iter_mut().zip(row) {
                            *bj += r * ei;
                        }
                    }
                }
                (alpha, beta)
            });
            let (hi, lo) = (h.duration, h.duration - t);
            gamma_g.gemv(1.0, &tab.gamma_prefix[hi], &h.goal, 0.0);
            gamma_g.gemv(-1.0, &tab.gamma_prefix[lo], &h.goal, 1.0);
            let constant = tab.const_prefix[hi] - tab.const_prefix[lo];
            log_likelihood
                .push(constant - 0.5 * *alpha + beta.dot(&h.goal) - 0.5 * h.goal.dot(&gamma_g));
        }
        Self::finish(obs, hypotheses, log_likelihood, prior, previous_intentions)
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
