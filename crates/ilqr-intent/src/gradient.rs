//! Exact log-likelihood gradients with respect to `M` and `M_f`: expectation matching (the
//! gradient after eq. 6.3), with innovation corrections so that it is exact for any
//! demonstration.
//!
//! `d log pi_t(a_t|s_t) = dV_t(s_t) - dQ_t(s_t, a_t)`, and `dV_t(s)` is the expected future
//! cost gradient from `s` under the policy. Summing over `t`, the gradient is
//! `(1/2) (sum_t E_mu_t[x x^T] - sum_t x~_t x~_t^T)` for `M` and
//! `(1/2) (E_mu_T[(s-g)(s-g)^T] - (s~_T-g)(s~_T-g)^T)` for `M_f`, where the measure `mu_t`
//! starts as a point mass at the demonstrated `s~_0` and, at every step, is propagated through
//! the policy and dynamics and then corrected by `+delta(s~_{t+1}) - N(A s~_t + B a~_t, Sigma)`.
//! When the demonstration follows the noise-free dynamics (the hand model's bookkeeping), the
//! corrections cancel the noise only and this is the thesis's plain expectation matching.
//! Only the first two moments of `mu_t` are needed, propagated linearly (they are those of a
//! signed measure, so the "covariance" may be indefinite). See `docs/inverse-lqr.md`.

use nalgebra::{DMatrix, DVector};
use rayon::prelude::*;

use crate::demo::Demonstration;
use crate::error::Result;
use crate::likelihood::{check_demos, finite};
use crate::model::LqrModel;
use crate::recursion::{LinearPass, QuadraticPass, log_gaussian};

/// Log-likelihood and its gradient for a set of demonstrations.
///
/// `m` and `m_f` hold `dL/dM_ij` treating the entries of the quadratic forms as independent;
/// both are symmetric, so the derivative along a symmetric direction `E` is `<m, E>`
/// (Frobenius), and for a symmetric parameter `M_ij = M_ji` (`i != j`) it is `2 m[(i, j)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Gradient {
    /// Total log-likelihood `sum_demos sum_t log pi(a_t|s_t)`.
    pub log_likelihood: f64,
    /// `dL/dM`, `(m+n) x (m+n)`.
    pub m: DMatrix<f64>,
    /// `dL/dM_f`, `n x n`.
    pub m_f: DMatrix<f64>,
    /// Total number of actions (the natural normaliser).
    pub steps: usize,
}

struct Work {
    mean: DVector<f64>,
    ma: DVector<f64>,
    next: DVector<f64>,
    y: DVector<f64>,
    r: DVector<f64>,
    x: DVector<f64>,
    s2: DMatrix<f64>,
    s2_next: DMatrix<f64>,
    s_sa: DMatrix<f64>,
    s_aa: DMatrix<f64>,
    sx: DMatrix<f64>,
    tmp: DMatrix<f64>,
    w: DMatrix<f64>,
    w_t: DMatrix<f64>,
}

impl Work {
    fn new(model: &LqrModel) -> Self {
        let (n, na) = (model.state_dim(), model.action_dim());
        let d = n + na;
        let mut w = DMatrix::zeros(n, d);
        w.view_mut((0, 0), (n, na)).copy_from(model.dynamics().b());
        w.view_mut((0, na), (n, n)).copy_from(model.dynamics().a());
        Self {
            mean: DVector::zeros(n),
            ma: DVector::zeros(na),
            next: DVector::zeros(n),
            y: DVector::zeros(n),
            r: DVector::zeros(na),
            x: DVector::zeros(d),
            s2: DMatrix::zeros(n, n),
            s2_next: DMatrix::zeros(n, n),
            s_sa: DMatrix::zeros(n, na),
            s_aa: DMatrix::zeros(na, na),
            sx: DMatrix::zeros(d, d),
            tmp: DMatrix::zeros(n, d),
            w_t: w.transpose(),
            w,
        }
    }
}

/// Per-demonstration result: log-likelihood, `2 dL/dM`, `2 dL/dM_f`.
type Part = (f64, DMatrix<f64>, DMatrix<f64>);

fn demo_gradient(
    model: &LqrModel,
    quad: &QuadraticPass,
    demo: &Demonstration,
    ws: &mut Work,
) -> Result<Part> {
    let (n, na) = (model.state_dim(), model.action_dim());
    let d = n + na;
    let lin = LinearPass::new(model, quad, demo.goal())?;
    let (states, actions, goal) = (demo.states(), demo.actions(), demo.goal());
    let horizon = demo.horizon();
    let mut gm = DMatrix::zeros(d, d);
    let mut ll = 0.0;
    ws.mean.copy_from(&states.column(0));
    ws.s2.ger(1.0, &ws.mean, &ws.mean, 0.0);
    for t in 0..horizon {
        let st = quad.step(horizon - t);
        let ff = &lin.ff[horizon - t - 1];
        let (s_t, a_t) = (states.column(t), actions.column(t));
        // Likelihood of the demonstrated action.
        ws.r.copy_from(&a_t);
        ws.r -= ff;
        ws.r.gemv(-1.0, &st.gain, &s_t, 1.0);
        ll += log_gaussian(st, &ws.r);
        // Moments of x = [a; s] under mu_t: a = K s + k + eps, eps ~ N(0, C_aa^{-1}).
        ws.ma.copy_from(ff);
        ws.ma.gemv(1.0, &st.gain, &ws.mean, 1.0);
        // E[s a^T] = S K^T + m k^T; E[a a^T] = C_aa^{-1} + K E[s a^T] + k E[a]^T.
        ws.s_sa.gemm(1.0, &ws.s2, &st.gain_t, 0.0);
        ws.s_sa.ger(1.0, &ws.mean, ff, 1.0);
        ws.s_aa.copy_from(&st.cov);
        ws.s_aa.gemm(1.0, &st.gain, &ws.s_sa, 1.0);
        ws.s_aa.ger(1.0, ff, &ws.ma, 1.0);
        ws.sx.view_mut((0, 0), (na, na)).copy_from(&ws.s_aa);
        ws.sx.view_mut((na, 0), (n, na)).copy_from(&ws.s_sa);
        ws.sx.view_mut((0, na), (na, n)).tr_copy_from(&ws.s_sa);
        ws.sx.view_mut((na, na), (n, n)).copy_from(&ws.s2);
        gm += &ws.sx;
        ws.x.rows_mut(0, na).copy_from(&a_t);
        ws.x.rows_mut(na, n).copy_from(&s_t);
        gm.ger(-1.0, &ws.x, &ws.x, 1.0);
        // Propagate: s' = [B A] x (the noise Sigma cancels against the correction's).
        ws.next.gemv(1.0, model.dynamics().b(), &ws.ma, 0.0);
        ws.next.gemv(1.0, model.dynamics().a(), &ws.mean, 1.0);
        ws.tmp.gemm(1.0, &ws.w, &ws.sx, 0.0);
        ws.s2_next.gemm(1.0, &ws.tmp, &ws.w_t, 0.0);
        // Correction: + delta(s~_{t+1}) - delta(A s~_t + B a~_t).
        ws.y.gemv(1.0, &ws.w, &ws.x, 0.0);
        let s_next = states.column(t + 1);
        ws.next += &s_next;
        ws.next -= &ws.y;
        ws.s2_next.ger(1.0, &s_next, &s_next, 1.0);
        ws.s2_next.ger(-1.0, &ws.y, &ws.y, 1.0);
        std::mem::swap(&mut ws.mean, &mut ws.next);
        std::mem::swap(&mut ws.s2, &mut ws.s2_next);
    }
    // E[(s-g)(s-g)^T] - (s~_T - g)(s~_T - g)^T under the corrected final measure (mass 1).
    let mut gf = ws.s2.clone();
    gf.ger(-1.0, &ws.mean, goal, 1.0);
    gf.ger(-1.0, goal, &ws.mean, 1.0);
    gf.ger(1.0, goal, goal, 1.0);
    let e = states.column(horizon) - goal;
    gf.ger(-1.0, &e, &e, 1.0);
    Ok((ll, gm, gf))
}

/// Log-likelihood and exact gradient of a set of demonstrations.
///
/// One quadratic pass to the longest horizon is shared (O(T (m+n)^3)); each demonstration
/// costs O(T (m+n)^2 n) for its moment propagation. Demonstrations run in parallel (rayon);
/// the partial sums are added in input order, so the result is identical run to run.
pub fn gradient(model: &LqrModel, demos: &[Demonstration]) -> Result<Gradient> {
    let horizon = check_demos(model, demos)?;
    let quad = QuadraticPass::new(model, horizon)?;
    gradient_with_pass(model, &quad, demos)
}

pub(crate) fn gradient_with_pass(
    model: &LqrModel,
    quad: &QuadraticPass,
    demos: &[Demonstration],
) -> Result<Gradient> {
    let parts: Vec<Part> = demos
        .par_iter()
        .map_init(
            || Work::new(model),
            |ws, demo| demo_gradient(model, quad, demo, ws),
        )
        .collect::<Result<_>>()?;
    let (n, na) = (model.state_dim(), model.action_dim());
    let mut out = Gradient {
        log_likelihood: 0.0,
        m: DMatrix::zeros(n + na, n + na),
        m_f: DMatrix::zeros(n, n),
        steps: demos.iter().map(Demonstration::horizon).sum(),
    };
    for (ll, gm, gf) in parts {
        out.log_likelihood += ll;
        out.m += gm;
        out.m_f += gf;
    }
    out.m *= 0.5;
    out.m_f *= 0.5;
    finite(out.log_likelihood, "log-likelihood")?;
    if out.m.iter().chain(out.m_f.iter()).any(|x| !x.is_finite()) {
        return Err(crate::error::Error::Numerical {
            what: "log-likelihood gradient".into(),
        });
    }
    Ok(out)
}
