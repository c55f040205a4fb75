//! The soft (maximum-entropy) LQR backward recursion in cost form (thesis eqs. 6.4–6.6 and the
//! matrix updates after them; derivation in `docs/inverse-lqr.md`).
//!
//! Everything is indexed by *steps to go* `k = T - t`, not by time: the dynamics and costs are
//! stationary, so one pass to the largest horizon serves every shorter horizon. The pass is
//! split in two because the quadratic terms (`D_k`, `C_k`, the gain `K_k`, the covariance) do
//! not depend on the goal, while the linear terms (`G_k`, the feed-forward `k_k`) are linear in
//! it: [`QuadraticPass`] is computed once per (model, horizon), [`LinearPass`] per goal in
//! O(T n^2).

use std::borrow::Cow;
use std::f64::consts::PI;

use nalgebra::{Cholesky, DMatrix, DVector, Dyn};

use crate::error::{Definiteness, Error, Result};
use crate::model::{
    Dynamics, LqrModel, check_finite, check_len, check_shape, min_eigenvalue, stack,
};

/// One step of the soft backward recursion at `k` steps to go: the quadratic terms that
/// define the policy there, `pi_k(a | s) = N(a; K_k s + k_k, C_aa^{-1})` (eq. 6.4 in cost form).
///
/// [`QuadraticPass`] is a sequence of these; [`Step::quadratic`] and [`Step::linear`] are its
/// two halves, public so that models with time-varying state costs (e.g. waypoints, ch. 7) can
/// run the same recursion with their own additions to `D_k` and `G_k` between steps.
#[derive(Debug, Clone)]
pub struct Step {
    /// `C_aa = M_aa + B^T D_{k-1} B`: the policy's precision.
    pub(crate) c_aa: DMatrix<f64>,
    pub(crate) chol: Cholesky<f64, Dyn>,
    /// `C_aa^{-1}`: the policy's covariance.
    pub(crate) cov: DMatrix<f64>,
    /// `K_k = -C_aa^{-1} C_as`.
    pub(crate) gain: DMatrix<f64>,
    /// `K_k^T`.
    pub(crate) gain_t: DMatrix<f64>,
    /// `A + B K_k`: the closed-loop state matrix.
    pub(crate) closed: DMatrix<f64>,
    /// `log |C_aa|`.
    pub(crate) log_det: f64,
}

impl Step {
    /// The quadratic half of one backward step from the next value Hessian `d_next = D_{k-1}`
    /// (`n x n`): `C = M + [B A]^T D_{k-1} [B A]`, the gain `K_k = -C_aa^{-1} C_as`, the
    /// covariance `C_aa^{-1}`, and `D_k = C_ss + C_as^T K_k` (the Schur complement of `C_aa`),
    /// returned beside the step. `k` only names the step in errors. O((m+n)^3).
    ///
    /// [`Error::Shape`] for a wrong `d_next`, [`Error::NotPositiveDefinite`] if `C_aa` is not
    /// positive definite, [`Error::Numerical`] if `D_k` or `log |C_aa|` is not finite.
    pub fn quadratic(
        model: &LqrModel,
        d_next: &DMatrix<f64>,
        k: usize,
    ) -> Result<(Self, DMatrix<f64>)> {
        let (n, na) = (model.state_dim(), model.action_dim());
        check_shape("next value Hessian D", d_next, n, n)?;
        let (a, b, m) = (model.dynamics().a(), model.dynamics().b(), model.m());
        let maa = m.view((0, 0), (na, na));
        let mas = m.view((0, na), (na, n));
        let mss = m.view((na, na), (n, n));
        let mut btd = DMatrix::zeros(na, n);
        let mut atd = DMatrix::zeros(n, n);
        btd.gemm_tr(1.0, b, d_next, 0.0);
        atd.gemm_tr(1.0, a, d_next, 0.0);
        let mut c_aa = maa.into_owned();
        c_aa.gemm(1.0, &btd, b, 1.0);
        let mut c_as = mas.into_owned();
        c_as.gemm(1.0, &btd, a, 1.0);
        let mut c_ss = mss.into_owned();
        c_ss.gemm(1.0, &atd, a, 1.0);
        symmetrize(&mut c_aa);
        let Some(chol) = c_aa.clone().cholesky() else {
            return Err(Error::NotPositiveDefinite {
                what: format!("C_aa at {k} steps to go"),
                kind: Definiteness::Definite,
                min_eigenvalue: min_eigenvalue(&c_aa),
            });
        };
        let mut gain = chol.solve(&c_as);
        gain.neg_mut();
        // D_k = C_ss + C_as^T K_k (the Schur complement of C_aa).
        let mut dk = c_ss;
        dk.gemm_tr(1.0, &c_as, &gain, 1.0);
        symmetrize(&mut dk);
        let mut closed = a.clone();
        closed.gemm(1.0, b, &gain, 1.0);
        let cov = chol.inverse();
        let log_det = 2.0
            * chol
                .l_dirty()
                .diagonal()
                .iter()
                .map(|x| x.ln())
                .sum::<f64>();
        if !log_det.is_finite() || dk.iter().any(|x| !x.is_finite()) {
            return Err(Error::Numerical {
                what: format!("backward recursion at {k} steps to go"),
            });
        }
        let step = Self {
            c_aa,
            chol,
            cov,
            gain_t: gain.transpose(),
            gain,
            closed,
            log_det,
        };
        Ok((step, dk))
    }

    /// The linear half of the step: from the next value gradient `g_next = G_{k-1}` (length
    /// `n`) and constant `c_next = c_{k-1}`, with `noise = (1/2) tr(D_{k-1} Sigma)` (the same
    /// for every goal, so callers compute it once), returns the feed-forward term
    /// `k_k = -C_aa^{-1} F_a`, `F_a = B^T G_{k-1}`, the value gradient
    /// `G_k = (A + B K_k)^T G_{k-1}` and the value constant
    /// `c_k = c_{k-1} + noise + (1/2) F_a^T k_k - (m/2) log 2 pi + (1/2) log |C_aa|`.
    /// O(n^2 + mn + m^2).
    ///
    /// [`Error::Shape`] if `g_next` or `dynamics` do not have the step's dimensions.
    pub fn linear(
        &self,
        dynamics: &Dynamics,
        g_next: &DVector<f64>,
        c_next: f64,
        noise: f64,
    ) -> Result<(DVector<f64>, DVector<f64>, f64)> {
        let (na, n) = self.gain.shape();
        check_shape("B", dynamics.b(), n, na)?;
        check_len("next value gradient G", g_next, n)?;
        let mut fa = DVector::zeros(na);
        fa.gemv_tr(1.0, dynamics.b(), g_next, 0.0);
        let mut f = self.chol.solve(&fa);
        f.neg_mut();
        let mut gk = DVector::zeros(n);
        gk.gemv_tr(1.0, &self.closed, g_next, 0.0);
        // V constant: q - (1/2) F_a^T C_aa^{-1} F_a - (m/2) log 2 pi + (1/2) log |C_aa|.
        let ck = c_next + noise + 0.5 * fa.dot(&f) - half_log_2pi(na) + 0.5 * self.log_det;
        Ok((f, gk, ck))
    }

    /// The feedback gain `K_k` (`m x n`).
    #[must_use]
    pub fn gain(&self) -> &DMatrix<f64> {
        &self.gain
    }

    /// The policy covariance `C_aa^{-1}` (`m x m`).
    #[must_use]
    pub fn covariance(&self) -> &DMatrix<f64> {
        &self.cov
    }

    /// The policy precision `C_aa` (`m x m`).
    #[must_use]
    pub fn precision(&self) -> &DMatrix<f64> {
        &self.c_aa
    }

    /// The closed-loop state matrix `A + B K_k` (`n x n`).
    #[must_use]
    pub fn closed_loop(&self) -> &DMatrix<f64> {
        &self.closed
    }

    /// `log |C_aa|`.
    #[must_use]
    pub fn log_det(&self) -> f64 {
        self.log_det
    }

    /// `log N(r; 0, C_aa^{-1})` of a residual `r = a - K_k s - k_k` (length `m`): the exact
    /// `log pi_k(a | s)`. [`Error::Shape`] on a wrong length. O(m^2).
    pub fn log_density(&self, r: &DVector<f64>) -> Result<f64> {
        check_len("action residual", r, self.c_aa.nrows())?;
        Ok(log_gaussian(self, r))
    }
}

/// A time-varying linear-Gaussian policy `pi_t(a | s) = N(a; K_t s + k_t, C_t^{-1})`,
/// `t < T`, over linear-Gaussian dynamics: what forward moment propagation
/// ([`crate::moments::propagate_moments`]) and sampling ([`crate::sample::sample_trajectory`])
/// need. [`Policy`] implements it; so can models with extra time-varying costs.
pub trait LinearGaussianPolicy {
    /// The dynamics the policy acts on.
    fn dynamics(&self) -> &Dynamics;
    /// The horizon `T`.
    fn horizon(&self) -> usize;
    /// The goal `s_G` (carried by sampled demonstrations).
    fn goal(&self) -> &DVector<f64>;
    /// The backward step and the feed-forward term `k_t` in force at time `t`; `None` for
    /// `t >= T`.
    fn step_at(&self, t: usize) -> Option<(&Step, &DVector<f64>)>;
}

/// The goal-independent part of the backward pass up to a horizon: `D_k` for
/// `k = 0..=horizon` and, for `k = 1..=horizon`, `C_aa`, the gain `K_k` and the policy
/// covariance `C_aa^{-1}`.
///
/// Recursion (cost form, `x = [a; s]`): `D_0 = M_f`;
/// `C = M + [B A]^T D_{k-1} [B A]`, `K_k = -C_aa^{-1} C_as`, `D_k = C_ss + C_sa K_k`.
///
/// The pass keeps a copy of its model, so that using it with another model (in
/// [`LinearPass::new`], [`Policy::with_pass`]) is reported as [`Error::Mismatch`].
#[derive(Debug, Clone)]
pub struct QuadraticPass {
    pub(crate) model: LqrModel,
    pub(crate) d: Vec<DMatrix<f64>>,
    pub(crate) steps: Vec<Step>,
}

impl QuadraticPass {
    /// Runs the quadratic recursion to `horizon` steps. O(horizon (m+n)^3).
    ///
    /// Fails with [`Error::NotPositiveDefinite`] naming the step if some `C_aa` is not
    /// positive definite, and with [`Error::Numerical`] if the recursion overflows.
    pub fn new(model: &LqrModel, horizon: usize) -> Result<Self> {
        if horizon == 0 {
            return Err(Error::Horizon {
                horizon,
                reason: "must be at least 1".into(),
            });
        }
        let mut d = Vec::with_capacity(horizon + 1);
        d.push(model.m_f().clone());
        let mut steps = Vec::with_capacity(horizon);
        for k in 1..=horizon {
            let (step, dk) = Step::quadratic(model, &d[k - 1], k)?;
            d.push(dk);
            steps.push(step);
        }
        Ok(Self {
            model: model.clone(),
            d,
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
    pub fn model(&self) -> &LqrModel {
        &self.model
    }

    /// [`Error::Mismatch`] unless `model` is (exactly) the pass's model. O((m+n)^2).
    pub(crate) fn check_model(&self, model: &LqrModel) -> Result<()> {
        if self.model == *model {
            Ok(())
        } else {
            Err(Error::Mismatch {
                what: "the quadratic pass was computed for a different model".into(),
            })
        }
    }

    /// `D_k` (value Hessian at `k` steps to go), `k <= horizon`; `None` beyond.
    #[must_use]
    pub fn value_hessian(&self, k: usize) -> Option<&DMatrix<f64>> {
        self.d.get(k)
    }

    /// Feedback gain `K_k` (`m x n`) at `k` steps to go, `1 <= k <= horizon`; `None` outside.
    #[must_use]
    pub fn gain(&self, k: usize) -> Option<&DMatrix<f64>> {
        self.get_step(k).map(|st| &st.gain)
    }

    /// Policy covariance `C_aa^{-1}` at `k` steps to go, `1 <= k <= horizon`; `None` outside.
    #[must_use]
    pub fn covariance(&self, k: usize) -> Option<&DMatrix<f64>> {
        self.get_step(k).map(|st| &st.cov)
    }

    fn get_step(&self, k: usize) -> Option<&Step> {
        k.checked_sub(1).and_then(|i| self.steps.get(i))
    }

    /// The step at `k` steps to go; callers guarantee `1 <= k <= horizon`.
    pub(crate) fn step(&self, k: usize) -> &Step {
        &self.steps[k - 1]
    }

    /// The feed-forward maps of the goal, for `k = 1..=horizon` (at most the pass's):
    /// `k_k = L_k g` with `L_k = C_aa^{-1} P_k`, `P_k = -B^T H_{k-1}`, `H_0 = -M_f`,
    /// `H_k = (A + B K_k)^T H_{k-1}`. Calls `visit(k, P_k, L_k)` in increasing `k`.
    /// O(horizon n^2 (n + m)), two `m x n` and two `n x n` buffers.
    pub(crate) fn for_each_feed_forward_map(
        &self,
        horizon: usize,
        mut visit: impl FnMut(usize, &DMatrix<f64>, &DMatrix<f64>),
    ) {
        let (n, na) = (self.model.state_dim(), self.model.action_dim());
        let b = self.model.dynamics().b();
        let mut h = -self.model.m_f();
        let mut h_next = DMatrix::zeros(n, n);
        let mut p = DMatrix::zeros(na, n);
        let mut l = DMatrix::zeros(na, n);
        for k in 1..=horizon.min(self.horizon()) {
            let st = self.step(k);
            p.gemm_tr(-1.0, b, &h, 0.0);
            l.copy_from(&p);
            st.chol.solve_mut(&mut l);
            visit(k, &p, &l);
            h_next.gemm_tr(1.0, &st.closed, &h, 0.0);
            std::mem::swap(&mut h, &mut h_next);
        }
    }
}

/// `(m/2) log(2 pi)`: the Gaussian normaliser of an `m`-dimensional action.
pub(crate) fn half_log_2pi(m: usize) -> f64 {
    0.5 * m as f64 * (2.0 * PI).ln()
}

/// The goal-dependent part of the backward pass: `G_k` (value gradient), the feed-forward
/// term `k_k = -C_aa^{-1} B^T G_{k-1}` and the value constants `c_k`, for one goal.
///
/// `G_0 = -M_f s_G`, `G_k = (A + B K_k)^T G_{k-1}`: linear in `s_G`.
#[derive(Debug, Clone)]
pub struct LinearPass {
    pub(crate) g: Vec<DVector<f64>>,
    pub(crate) ff: Vec<DVector<f64>>,
    pub(crate) c: Vec<f64>,
}

impl LinearPass {
    /// Runs the linear recursion for `goal` over the quadratic pass's horizon. O(T n^2).
    ///
    /// [`Error::Mismatch`] if `quad` was computed for another model, [`Error::Shape`] /
    /// [`Error::NonFinite`] for a bad goal.
    pub fn new(model: &LqrModel, quad: &QuadraticPass, goal: &DVector<f64>) -> Result<Self> {
        quad.check_model(model)?;
        let n = model.state_dim();
        check_len("goal", goal, n)?;
        check_finite("goal", goal)?;
        let sigma = model.dynamics().sigma();
        let h = quad.horizon();
        let mut g = Vec::with_capacity(h + 1);
        let mut ff = Vec::with_capacity(h);
        let mut c = Vec::with_capacity(h + 1);
        let mf_goal = model.m_f() * goal;
        g.push(-&mf_goal);
        c.push(0.5 * goal.dot(&mf_goal));
        for k in 1..=h {
            let noise = 0.5 * quad.d[k - 1].component_mul(sigma).sum();
            let (f, gk, ck) = quad
                .step(k)
                .linear(model.dynamics(), &g[k - 1], c[k - 1], noise)?;
            g.push(gk);
            ff.push(f);
            c.push(ck);
        }
        Ok(Self { g, ff, c })
    }

    /// Value gradient `G_k` at `k` steps to go, `k <= horizon`; `None` beyond.
    #[must_use]
    pub fn value_gradient(&self, k: usize) -> Option<&DVector<f64>> {
        self.g.get(k)
    }

    /// Feed-forward term `k_k` at `k` steps to go, `1 <= k <= horizon`; `None` outside.
    #[must_use]
    pub fn feed_forward(&self, k: usize) -> Option<&DVector<f64>> {
        k.checked_sub(1).and_then(|i| self.ff.get(i))
    }

    /// Value constant `c_k` at `k` steps to go, `k <= horizon`; `None` beyond.
    #[must_use]
    pub fn value_constant(&self, k: usize) -> Option<f64> {
        self.c.get(k).copied()
    }
}

/// The soft-optimal (MaxEnt) policy of a model for one goal and horizon `T`:
/// `pi_t(a | s) = N(a; K_{T-t} s + k_{T-t}, C_aa^{-1})` for `t = 0..T-1` (eq. 6.4).
///
/// Every accessor checks its time index and vector lengths and reports [`Error::Index`] /
/// [`Error::Shape`] instead of panicking.
#[derive(Debug, Clone)]
pub struct Policy<'a> {
    model: &'a LqrModel,
    quad: Cow<'a, QuadraticPass>,
    lin: LinearPass,
    horizon: usize,
    goal: DVector<f64>,
}

impl<'a> Policy<'a> {
    /// The policy for `goal` over `horizon` steps. O(horizon (m+n)^3).
    pub fn new(model: &'a LqrModel, horizon: usize, goal: &DVector<f64>) -> Result<Self> {
        let quad = QuadraticPass::new(model, horizon)?;
        let lin = LinearPass::new(model, &quad, goal)?;
        Ok(Self {
            model,
            quad: Cow::Owned(quad),
            lin,
            horizon,
            goal: goal.clone(),
        })
    }

    /// The policy reusing a precomputed quadratic pass of the same model (its horizon must
    /// be at least `horizon`). O(horizon n^2). [`Error::Mismatch`] if `quad` belongs to
    /// another model, [`Error::Horizon`] if `horizon` is 0 or beyond the pass.
    pub fn with_pass(
        model: &'a LqrModel,
        quad: &'a QuadraticPass,
        horizon: usize,
        goal: &DVector<f64>,
    ) -> Result<Self> {
        quad.check_model(model)?;
        if horizon == 0 || horizon > quad.horizon() {
            return Err(Error::Horizon {
                horizon,
                reason: format!("must be in 1..={}", quad.horizon()),
            });
        }
        let lin = LinearPass::new(model, quad, goal)?;
        Ok(Self {
            model,
            quad: Cow::Borrowed(quad),
            lin,
            horizon,
            goal: goal.clone(),
        })
    }

    /// The model.
    #[must_use]
    pub fn model(&self) -> &LqrModel {
        self.model
    }

    /// The horizon `T`.
    #[must_use]
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The goal `s_G` the policy aims at.
    #[must_use]
    pub fn goal(&self) -> &DVector<f64> {
        &self.goal
    }

    /// Steps to go at time `t`; [`Error::Index`] unless `t < T`.
    fn steps_to_go(&self, t: usize) -> Result<usize> {
        if t < self.horizon {
            Ok(self.horizon - t)
        } else {
            Err(Error::Index {
                what: "time".into(),
                index: t,
                len: self.horizon,
            })
        }
    }

    fn check_state(&self, s: &DVector<f64>) -> Result<()> {
        check_len("state", s, self.model.state_dim())
    }

    fn check_action(&self, a: &DVector<f64>) -> Result<()> {
        check_len("action", a, self.model.action_dim())
    }

    /// Feedback gain `K` at time `t < T`.
    pub fn gain(&self, t: usize) -> Result<&DMatrix<f64>> {
        Ok(&self.quad.step(self.steps_to_go(t)?).gain)
    }

    /// Feed-forward term `k` at time `t < T`.
    pub fn feed_forward(&self, t: usize) -> Result<&DVector<f64>> {
        Ok(&self.lin.ff[self.steps_to_go(t)? - 1])
    }

    /// Mean action `K s + k` at steps to go `k` (checked by the caller).
    pub(crate) fn mean_at(&self, k: usize, s: &DVector<f64>) -> DVector<f64> {
        let mut mu = self.lin.ff[k - 1].clone();
        mu.gemv(1.0, &self.quad.step(k).gain, s, 1.0);
        mu
    }

    /// Mean action `K s + k` at time `t < T`, `s` of length `n`. O(mn).
    pub fn mean(&self, t: usize, s: &DVector<f64>) -> Result<DVector<f64>> {
        let k = self.steps_to_go(t)?;
        self.check_state(s)?;
        Ok(self.mean_at(k, s))
    }

    /// Action covariance `C_aa^{-1}` at time `t < T`.
    pub fn covariance(&self, t: usize) -> Result<&DMatrix<f64>> {
        Ok(&self.quad.step(self.steps_to_go(t)?).cov)
    }

    /// Exact `log pi_t(a | s) = -(1/2) r^T C_aa r + (1/2) log |C_aa| - (m/2) log 2 pi`,
    /// `r = a - K s - k`. O(mn + m^2).
    pub fn log_prob(&self, t: usize, s: &DVector<f64>, a: &DVector<f64>) -> Result<f64> {
        let k = self.steps_to_go(t)?;
        self.check_state(s)?;
        self.check_action(a)?;
        let r = a - self.mean_at(k, s);
        Ok(log_gaussian(self.quad.step(k), &r))
    }

    /// Soft value `V_t(s) = (1/2) s^T D s + s^T G + c` at time `t <= T` (`V_T` is the final
    /// cost). O(n^2).
    pub fn value(&self, t: usize, s: &DVector<f64>) -> Result<f64> {
        if t > self.horizon {
            return Err(Error::Index {
                what: "time (value)".into(),
                index: t,
                len: self.horizon + 1,
            });
        }
        self.check_state(s)?;
        let k = self.horizon - t;
        Ok(0.5 * s.dot(&(&self.quad.d[k] * s)) + s.dot(&self.lin.g[k]) + self.lin.c[k])
    }

    /// Soft state-action value `Q_t(s, a) = (1/2) x^T M x + E[V_{t+1}(A s + B a + w)]`
    /// (eq. 6.5), `t < T`. O((m+n)^2).
    pub fn q_value(&self, t: usize, s: &DVector<f64>, a: &DVector<f64>) -> Result<f64> {
        let k = self.steps_to_go(t)?;
        self.check_state(s)?;
        self.check_action(a)?;
        let dynm = self.model.dynamics();
        let next = dynm.a() * s + dynm.b() * a;
        let noise = 0.5 * self.quad.d[k - 1].component_mul(dynm.sigma()).sum();
        let x = stack(a, s);
        Ok(0.5 * x.dot(&(self.model.m() * &x))
            + 0.5 * next.dot(&(&self.quad.d[k - 1] * &next))
            + next.dot(&self.lin.g[k - 1])
            + self.lin.c[k - 1]
            + noise)
    }
}

impl LinearGaussianPolicy for Policy<'_> {
    fn dynamics(&self) -> &Dynamics {
        self.model.dynamics()
    }

    fn horizon(&self) -> usize {
        self.horizon
    }

    fn goal(&self) -> &DVector<f64> {
        &self.goal
    }

    fn step_at(&self, t: usize) -> Option<(&Step, &DVector<f64>)> {
        let k = self.horizon.checked_sub(t).filter(|&k| k >= 1)?;
        Some((self.quad.step(k), &self.lin.ff[k - 1]))
    }
}

/// `log N(r; 0, C_aa^{-1})` with precision `C_aa`.
pub(crate) fn log_gaussian(step: &Step, r: &DVector<f64>) -> f64 {
    let quad = r.dot(&(&step.c_aa * r));
    -0.5 * quad + 0.5 * step.log_det - half_log_2pi(r.len())
}

pub(crate) fn symmetrize(m: &mut DMatrix<f64>) {
    let n = m.nrows();
    for i in 0..n {
        for j in (i + 1)..n {
            let v = 0.5 * (m[(i, j)] + m[(j, i)]);
            m[(i, j)] = v;
            m[(j, i)] = v;
        }
    }
}
