//! The soft backward recursion with waypoint terms (ch. 7's update rules, in cost form;
//! derivation in `docs/waypoint-lqr.md`).
//!
//! Indexing is by steps to go `k = T - t`, as in ilqr-intent, and each step is ilqr-intent's
//! [`Step`]. A waypoint at time `t` adds `M_w` to the value Hessian `D_k` and `-M_w s_w` to the
//! value gradient `G_k` at `k = T - t`, after that step's soft minimum over the action. So the
//! quadratic terms (gains, covariances) depend on *when* the waypoints are, not on where:
//! [`WaypointPass`] is computed once per (model, set of waypoint steps to go) and serves
//! every goal and every choice of targets with that timing, while the linear terms are
//! per trajectory (O(T n^2)).

use std::borrow::Cow;

use ilqr_intent::model::{check_finite, check_len};
use ilqr_intent::{LinearGaussianPolicy, Moments, Step, propagate_moments, sample_trajectory};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::error::Result;
use crate::model::{WaypointDemo, WaypointModel};
use crate::waypoints::Waypoints;

/// The target-independent part of the backward pass for one waypoint timing: `D_k` for
/// `k = 0..=len` and ilqr-intent's [`Step`] (gain `K_k`, covariance `C_aa^{-1}`, ...) for
/// `k = 1..=len`.
///
/// Recursion: `D_0 = M_f (+ M_w)`, and for `k >= 1`
/// `C = M + [B A]^T D_{k-1} [B A]`, `K_k = -C_aa^{-1} C_as`, `D_k = C_ss + C_as^T K_k (+ M_w)`,
/// where `(+ M_w)` applies at the waypoint steps to go. The pass keeps a copy of its model and
/// its timing: using it with another model or another timing is
/// [`ilqr_intent::Error::Mismatch`].
#[derive(Debug, Clone)]
pub struct WaypointPass {
    model: WaypointModel,
    /// Steps to go carrying a waypoint, ascending.
    waypoint_steps: Vec<usize>,
    d: Vec<DMatrix<f64>>,
    /// `(1/2) tr(D_{k-1} Sigma)` at index `k - 1`: the noise term of the value constants,
    /// the same for every trajectory.
    noise: Vec<f64>,
    steps: Vec<Step>,
}

impl WaypointPass {
    /// The pass for the waypoints' horizon and times (their targets do not matter).
    /// O(T (m+n)^3).
    ///
    /// [`ilqr_intent::Error::Shape`] for targets of the wrong length,
    /// [`ilqr_intent::Error::NotPositiveDefinite`] naming the step if some `C_aa` is not
    /// positive definite, [`ilqr_intent::Error::Numerical`] if the recursion overflows.
    pub fn new(model: &WaypointModel, waypoints: &Waypoints) -> Result<Self> {
        waypoints.check_dim(model.state_dim())?;
        Self::build(model, waypoints.horizon(), waypoints.steps_to_go())
    }

    /// The pass to `len` steps with waypoints at the (ascending) steps to go `waypoint_steps`.
    pub(crate) fn build(
        model: &WaypointModel,
        len: usize,
        waypoint_steps: Vec<usize>,
    ) -> Result<Self> {
        let base = model.base();
        let sigma = model.dynamics().sigma();
        let mut d = Vec::with_capacity(len + 1);
        let mut d0 = base.m_f().clone();
        if waypoint_steps.first() == Some(&0) {
            d0 += model.m_w();
        }
        d.push(d0);
        let mut noise = Vec::with_capacity(len);
        let mut steps = Vec::with_capacity(len);
        let mut next_waypoint = waypoint_steps
            .iter()
            .copied()
            .skip_while(|&k| k == 0)
            .peekable();
        for k in 1..=len {
            let (step, mut dk) = Step::quadratic(base, &d[k - 1], k)?;
            if next_waypoint.next_if_eq(&k).is_some() {
                dk += model.m_w();
            }
            noise.push(0.5 * d[k - 1].component_mul(sigma).sum());
            d.push(dk);
            steps.push(step);
        }
        Ok(Self {
            model: model.clone(),
            waypoint_steps,
            d,
            noise,
            steps,
        })
    }

    /// The largest horizon this pass serves.
    #[must_use]
    pub fn horizon(&self) -> usize {
        self.steps.len()
    }

    /// The model the pass was computed for.
    #[must_use]
    pub fn model(&self) -> &WaypointModel {
        &self.model
    }

    /// The steps to go `T - t_j` carrying a waypoint, ascending.
    #[must_use]
    pub fn waypoint_steps(&self) -> &[usize] {
        &self.waypoint_steps
    }

    /// `D_k` (value Hessian at `k` steps to go), `k <= horizon`; `None` beyond.
    #[must_use]
    pub fn value_hessian(&self, k: usize) -> Option<&DMatrix<f64>> {
        self.d.get(k)
    }

    /// The backward step at `k` steps to go, `1 <= k <= horizon`; `None` outside.
    #[must_use]
    pub fn step(&self, k: usize) -> Option<&Step> {
        k.checked_sub(1).and_then(|i| self.steps.get(i))
    }

    /// The step at `k` steps to go; callers guarantee `1 <= k <= horizon`.
    pub(crate) fn step_unchecked(&self, k: usize) -> &Step {
        &self.steps[k - 1]
    }

    /// [`ilqr_intent::Error::Mismatch`] unless the pass belongs to `model`, reaches the
    /// waypoints' horizon and has their timing (its waypoint steps up to that horizon are
    /// theirs). O((m+n)^2 + count).
    pub(crate) fn check_compatible(
        &self,
        model: &WaypointModel,
        waypoints: &Waypoints,
    ) -> Result<()> {
        let mismatch = |what: &str| {
            Err(ilqr_intent::Error::Mismatch {
                what: what.to_owned(),
            }
            .into())
        };
        if self.model != *model {
            return mismatch("the waypoint pass was computed for a different model");
        }
        let horizon = waypoints.horizon();
        if horizon > self.horizon() {
            return Err(ilqr_intent::Error::Horizon {
                horizon,
                reason: format!("beyond the waypoint pass's {}", self.horizon()),
            }
            .into());
        }
        let own: Vec<usize> = self
            .waypoint_steps
            .iter()
            .copied()
            .filter(|&k| k <= horizon)
            .collect();
        if own != waypoints.steps_to_go() {
            return mismatch("the waypoint pass was computed for a different waypoint timing");
        }
        Ok(())
    }
}

/// The target-dependent part of the backward pass for one trajectory: value gradients `G_k`,
/// feed-forward terms `k_k` and value constants `c_k`, `k <= T`.
///
/// `G_0 = -M_f s_G (- M_w s_w)`, `c_0 = (1/2) s_G^T M_f s_G (+ (1/2) s_w^T M_w s_w)`, then
/// ilqr-intent's [`Step::linear`] and, at a waypoint's steps to go, `G_k -= M_w s_w`,
/// `c_k += (1/2) s_w^T M_w s_w`: linear in the goal and the targets.
#[derive(Debug, Clone)]
pub(crate) struct LinearTerms {
    pub(crate) g: Vec<DVector<f64>>,
    pub(crate) ff: Vec<DVector<f64>>,
    pub(crate) c: Vec<f64>,
}

impl LinearTerms {
    /// The linear recursion to the waypoints' horizon. The caller has checked the pass's
    /// compatibility with the waypoints and the lengths of the goal and targets. O(T n^2).
    pub(crate) fn new(
        model: &WaypointModel,
        pass: &WaypointPass,
        waypoints: &Waypoints,
        goal: &DVector<f64>,
    ) -> Result<Self> {
        let horizon = waypoints.horizon();
        let mut g = Vec::with_capacity(horizon + 1);
        let mut ff = Vec::with_capacity(horizon);
        let mut c = Vec::with_capacity(horizon + 1);
        let m_w = model.m_w();
        // Targets by steps to go, ascending (the waypoints are in ascending time).
        let mut targets = waypoints
            .iter()
            .rev()
            .map(|(t, w)| (horizon - t, w))
            .peekable();
        let mf_goal = model.m_f() * goal;
        let mut g0 = -&mf_goal;
        let mut c0 = 0.5 * goal.dot(&mf_goal);
        if let Some((_, w)) = targets.next_if(|&(k, _)| k == 0) {
            let mw_w = m_w * w;
            g0 -= &mw_w;
            c0 += 0.5 * w.dot(&mw_w);
        }
        g.push(g0);
        c.push(c0);
        for k in 1..=horizon {
            let step = pass.step_unchecked(k);
            let (f, mut gk, mut ck) =
                step.linear(model.dynamics(), &g[k - 1], c[k - 1], pass.noise[k - 1])?;
            if let Some((_, w)) = targets.next_if(|&(kw, _)| kw == k) {
                let mw_w = m_w * w;
                gk -= &mw_w;
                ck += 0.5 * w.dot(&mw_w);
            }
            g.push(gk);
            ff.push(f);
            c.push(ck);
        }
        Ok(Self { g, ff, c })
    }
}

/// The soft-optimal (MaxEnt) policy of a waypoint model for one goal, waypoint sequence and
/// its horizon `T`: `pi_t(a | s) = N(a; K_{T-t} s + k_{T-t}, C_aa^{-1})`, `t < T`.
///
/// Every accessor checks its time index and vector lengths and reports an error instead of
/// panicking.
#[derive(Debug, Clone)]
pub struct WaypointPolicy<'a> {
    model: &'a WaypointModel,
    pass: Cow<'a, WaypointPass>,
    lin: LinearTerms,
    waypoints: Waypoints,
    goal: DVector<f64>,
}

impl<'a> WaypointPolicy<'a> {
    /// The policy for `goal` guided by `waypoints` over their horizon. O(T (m+n)^3).
    ///
    /// [`ilqr_intent::Error::Shape`] / [`ilqr_intent::Error::NonFinite`] for a bad goal or
    /// targets of the wrong length, and the errors of [`WaypointPass::new`].
    pub fn new(
        model: &'a WaypointModel,
        waypoints: &Waypoints,
        goal: &DVector<f64>,
    ) -> Result<Self> {
        check_goal(model, goal)?;
        let pass = WaypointPass::new(model, waypoints)?;
        let lin = LinearTerms::new(model, &pass, waypoints, goal)?;
        Ok(Self {
            model,
            pass: Cow::Owned(pass),
            lin,
            waypoints: waypoints.clone(),
            goal: goal.clone(),
        })
    }

    /// The policy reusing a precomputed pass of the same model and waypoint timing (its
    /// horizon at least the waypoints'): O(T n^2) instead of O(T (m+n)^3).
    /// [`ilqr_intent::Error::Mismatch`] for another model or timing,
    /// [`ilqr_intent::Error::Horizon`] beyond the pass, and the goal / target errors of
    /// [`Self::new`].
    pub fn with_pass(
        model: &'a WaypointModel,
        pass: &'a WaypointPass,
        waypoints: &Waypoints,
        goal: &DVector<f64>,
    ) -> Result<Self> {
        check_goal(model, goal)?;
        waypoints.check_dim(model.state_dim())?;
        pass.check_compatible(model, waypoints)?;
        let lin = LinearTerms::new(model, pass, waypoints, goal)?;
        Ok(Self {
            model,
            pass: Cow::Borrowed(pass),
            lin,
            waypoints: waypoints.clone(),
            goal: goal.clone(),
        })
    }

    /// The model.
    #[must_use]
    pub fn model(&self) -> &WaypointModel {
        self.model
    }

    /// The horizon `T`.
    #[must_use]
    pub fn horizon(&self) -> usize {
        self.waypoints.horizon()
    }

    /// The goal `s_G`.
    #[must_use]
    pub fn goal(&self) -> &DVector<f64> {
        &self.goal
    }

    /// The waypoints guiding the policy.
    #[must_use]
    pub fn waypoints(&self) -> &Waypoints {
        &self.waypoints
    }

    /// Steps to go at time `t`; [`ilqr_intent::Error::Index`] unless `t < T`.
    fn steps_to_go(&self, t: usize) -> Result<usize> {
        let horizon = self.horizon();
        if t < horizon {
            Ok(horizon - t)
        } else {
            Err(ilqr_intent::Error::Index {
                what: "time".into(),
                index: t,
                len: horizon,
            }
            .into())
        }
    }

    fn check_state(&self, s: &DVector<f64>) -> Result<()> {
        Ok(check_len("state", s, self.model.state_dim())?)
    }

    fn check_action(&self, a: &DVector<f64>) -> Result<()> {
        Ok(check_len("action", a, self.model.action_dim())?)
    }

    /// Feedback gain `K` at time `t < T`.
    pub fn gain(&self, t: usize) -> Result<&DMatrix<f64>> {
        Ok(self.pass.step_unchecked(self.steps_to_go(t)?).gain())
    }

    /// Feed-forward term `k` at time `t < T`.
    pub fn feed_forward(&self, t: usize) -> Result<&DVector<f64>> {
        Ok(&self.lin.ff[self.steps_to_go(t)? - 1])
    }

    /// Action covariance `C_aa^{-1}` at time `t < T`.
    pub fn covariance(&self, t: usize) -> Result<&DMatrix<f64>> {
        Ok(self.pass.step_unchecked(self.steps_to_go(t)?).covariance())
    }

    fn mean_at(&self, k: usize, s: &DVector<f64>) -> DVector<f64> {
        let mut mu = self.lin.ff[k - 1].clone();
        mu.gemv(1.0, self.pass.step_unchecked(k).gain(), s, 1.0);
        mu
    }

    /// Mean action `K s + k` at time `t < T`, `s` of length `n`. O(mn).
    pub fn mean(&self, t: usize, s: &DVector<f64>) -> Result<DVector<f64>> {
        let k = self.steps_to_go(t)?;
        self.check_state(s)?;
        Ok(self.mean_at(k, s))
    }

    /// Exact `log pi_t(a | s) = -(1/2) r^T C_aa r + (1/2) log |C_aa| - (m/2) log 2 pi`,
    /// `r = a - K s - k`, `t < T`. O(mn + m^2).
    pub fn log_prob(&self, t: usize, s: &DVector<f64>, a: &DVector<f64>) -> Result<f64> {
        let k = self.steps_to_go(t)?;
        self.check_state(s)?;
        self.check_action(a)?;
        let r = a - self.mean_at(k, s);
        Ok(self.pass.step_unchecked(k).log_density(&r)?)
    }

    /// The waypoint penalty `(1/2) (s - s_w)^T M_w (s - s_w)` at time `t <= T` (0 where no
    /// waypoint is attached). O(n^2).
    pub fn waypoint_penalty(&self, t: usize, s: &DVector<f64>) -> Result<f64> {
        self.check_time_value(t)?;
        self.check_state(s)?;
        match self.waypoints.target_at(t) {
            Some(w) => self.model.waypoint_cost(s, w),
            None => Ok(0.0),
        }
    }

    fn check_time_value(&self, t: usize) -> Result<()> {
        if t > self.horizon() {
            return Err(ilqr_intent::Error::Index {
                what: "time (value)".into(),
                index: t,
                len: self.horizon() + 1,
            }
            .into());
        }
        Ok(())
    }

    /// Soft value `V_t(s) = (1/2) s^T D s + s^T G + c` at time `t <= T`: the expected cost to
    /// go from `s` *including* the waypoint penalty at `t` (`V_T` is the final cost plus a
    /// waypoint at `T`). So `log pi_t(a|s) = V_t(s) - penalty_t(s) - Q_t(s, a)`. O(n^2).
    pub fn value(&self, t: usize, s: &DVector<f64>) -> Result<f64> {
        self.check_time_value(t)?;
        self.check_state(s)?;
        let k = self.horizon() - t;
        Ok(0.5 * s.dot(&(&self.pass.d[k] * s)) + s.dot(&self.lin.g[k]) + self.lin.c[k])
    }

    /// Soft state-action value `Q_t(s, a) = (1/2) x^T M x + E[V_{t+1}(A s + B a + w)]`,
    /// `t < T`. O((m+n)^2).
    pub fn q_value(&self, t: usize, s: &DVector<f64>, a: &DVector<f64>) -> Result<f64> {
        let k = self.steps_to_go(t)?;
        self.check_state(s)?;
        self.check_action(a)?;
        let dynm = self.model.dynamics();
        let next = dynm.a() * s + dynm.b() * a;
        let mut x = DVector::zeros(a.len() + s.len());
        x.rows_mut(0, a.len()).copy_from(a);
        x.rows_mut(a.len(), s.len()).copy_from(s);
        Ok(0.5 * x.dot(&(self.model.m() * &x))
            + 0.5 * next.dot(&(&self.pass.d[k - 1] * &next))
            + next.dot(&self.lin.g[k - 1])
            + self.lin.c[k - 1]
            + self.pass.noise[k - 1])
    }

    /// Propagates `s_0 ~ N(start_mean, start_cov)` through the policy and the noisy dynamics
    /// (ilqr-intent's [`propagate_moments`]). `start_cov` must be symmetric positive
    /// semi-definite. O(T (m+n)^2 n).
    pub fn moments(&self, start_mean: &DVector<f64>, start_cov: &DMatrix<f64>) -> Result<Moments> {
        Ok(propagate_moments(self, start_mean, start_cov)?)
    }

    /// One trajectory from `start` (ilqr-intent's [`sample_trajectory`]), carrying the
    /// policy's goal and waypoints. O(T (mn + n^2)).
    pub fn sample(&self, start: &DVector<f64>, rng: &mut impl Rng) -> Result<WaypointDemo> {
        WaypointDemo::new(sample_trajectory(self, start, rng)?, self.waypoints.clone())
    }

    /// `count` trajectories from `start`, reproducible from `seed` (`ChaCha8`).
    pub fn sample_many(
        &self,
        start: &DVector<f64>,
        count: usize,
        seed: u64,
    ) -> Result<Vec<WaypointDemo>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..count).map(|_| self.sample(start, &mut rng)).collect()
    }
}

impl LinearGaussianPolicy for WaypointPolicy<'_> {
    fn dynamics(&self) -> &ilqr_intent::Dynamics {
        self.model.dynamics()
    }

    fn horizon(&self) -> usize {
        self.waypoints.horizon()
    }

    fn goal(&self) -> &DVector<f64> {
        &self.goal
    }

    fn step_at(&self, t: usize) -> Option<(&Step, &DVector<f64>)> {
        let k = self
            .waypoints
            .horizon()
            .checked_sub(t)
            .filter(|&k| k >= 1)?;
        Some((self.pass.step_unchecked(k), &self.lin.ff[k - 1]))
    }
}

fn check_goal(model: &WaypointModel, goal: &DVector<f64>) -> Result<()> {
    check_len("goal", goal, model.state_dim())?;
    check_finite("goal", goal)?;
    Ok(())
}
