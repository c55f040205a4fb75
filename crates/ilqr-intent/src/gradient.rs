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
//!
//! **Aggregation.** The gradient is a sum over demonstrations of terms that are linear in
//! each demonstration's moments, the moments propagate linearly, and the policy at `k` steps
//! to go is the same for every demonstration except its feed-forward `k_k = L_k g`, linear in
//! the goal. So the sums over demonstrations of the second moment `S = sum E[s s^T]` and of
//! `sum E[s] g^T` obey one joint recursion over steps to go, driven by parameter-free
//! statistics of the data ([`DemoStats`]: per steps to go `k`, `sum z z^T` with
//! `z = [s~; a~; g]`, the innovation terms, and the start states entering at `k = T_i`).
//! One iteration of the fit therefore costs O(T (m+n)^3) whatever the number of
//! demonstrations; the statistics cost O(total steps (2n+m)^2) once.

use nalgebra::{DMatrix, DVector};

use crate::demo::Demonstration;
use crate::error::Result;
use crate::likelihood::{check_demos, finite};
use crate::model::LqrModel;
use crate::recursion::{QuadraticPass, half_log_2pi};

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

/// Parameter-free statistics of a set of demonstrations, indexed by steps to go, from which
/// [`gradient`] is computed for any model (see the module documentation).
///
/// For `k = 1..=K` (index `k - 1`), over the demonstrations `i` with `T_i >= k` at time
/// `t = T_i - k`, with `z = [s~_t; a~_t; g_i]` and `y = A s~_t + B a~_t`:
#[derive(Debug, Clone)]
pub(crate) struct DemoStats {
    n: usize,
    na: usize,
    /// `sum z z^T`, `(2n+m) x (2n+m)`.
    z2: Vec<DMatrix<f64>>,
    /// `sum (s~_{t+1} s~_{t+1}^T - y y^T)`: the innovation correction of the second moment.
    corr: Vec<DMatrix<f64>>,
    /// `sum (s~_{t+1} - y) g^T`.
    corr_g: Vec<DMatrix<f64>>,
    /// Number of demonstrations with `T_i >= k`.
    count: Vec<f64>,
    /// `(sum s~_0 s~_0^T, sum s~_0 g^T)` over the demonstrations with `T_i = k`.
    start: Vec<Option<(DMatrix<f64>, DMatrix<f64>)>>,
    /// `sum g g^T` over all demonstrations.
    gg: DMatrix<f64>,
    /// `sum (s~_T - g)(s~_T - g)^T`.
    ee: DMatrix<f64>,
    /// `sum_t x~_t x~_t^T`, `x = [a; s]`: the empirical feature sum.
    xx: DMatrix<f64>,
    steps: usize,
}

impl DemoStats {
    /// Statistics of `demos` (checked against `model`, whose dynamics define `y`). Sums run
    /// in input order. O(total steps (2n+m)^2).
    pub(crate) fn new(model: &LqrModel, demos: &[Demonstration]) -> Result<Self> {
        check_demos(model, demos)?;
        Self::from_refs(model, &demos.iter().collect::<Vec<_>>())
    }

    /// [`Self::new`] on borrowed demonstrations (a minibatch, without cloning them).
    pub(crate) fn from_refs(model: &LqrModel, demos: &[&Demonstration]) -> Result<Self> {
        if demos.is_empty() {
            return Err(crate::error::Error::Empty {
                what: "demonstrations".into(),
            });
        }
        let mut horizon = 0;
        for (i, d) in demos.iter().enumerate() {
            d.check_against(model, i)?;
            horizon = horizon.max(d.horizon());
        }
        let (n, na) = (model.state_dim(), model.action_dim());
        let (a, b) = (model.dynamics().a(), model.dynamics().b());
        let dz = 2 * n + na;
        let mut out = Self {
            n,
            na,
            z2: vec![DMatrix::zeros(dz, dz); horizon],
            corr: vec![DMatrix::zeros(n, n); horizon],
            corr_g: vec![DMatrix::zeros(n, n); horizon],
            count: vec![0.0; horizon],
            start: vec![None; horizon],
            gg: DMatrix::zeros(n, n),
            ee: DMatrix::zeros(n, n),
            xx: DMatrix::zeros(n + na, n + na),
            steps: 0,
        };
        let mut z = DVector::zeros(dz);
        let mut x = DVector::zeros(n + na);
        let mut y = DVector::zeros(n);
        for d in demos {
            let (states, actions, goal) = (d.states(), d.actions(), d.goal());
            let horizon = d.horizon();
            z.rows_mut(n + na, n).copy_from(goal);
            for t in 0..horizon {
                let k = horizon - t;
                z.rows_mut(0, n).copy_from(&states.column(t));
                z.rows_mut(n, na).copy_from(&actions.column(t));
                out.z2[k - 1].ger(1.0, &z, &z, 1.0);
                x.rows_mut(0, na).copy_from(&actions.column(t));
                x.rows_mut(na, n).copy_from(&states.column(t));
                out.xx.ger(1.0, &x, &x, 1.0);
                y.gemv(1.0, a, &states.column(t), 0.0);
                y.gemv(1.0, b, &actions.column(t), 1.0);
                let s_next = states.column(t + 1);
                let corr = &mut out.corr[k - 1];
                corr.ger(1.0, &s_next, &s_next, 1.0);
                corr.ger(-1.0, &y, &y, 1.0);
                y -= &s_next;
                out.corr_g[k - 1].ger(-1.0, &y, goal, 1.0);
                out.count[k - 1] += 1.0;
            }
            let s0 = states.column(0);
            let entry = out.start[horizon - 1]
                .get_or_insert_with(|| (DMatrix::zeros(n, n), DMatrix::zeros(n, n)));
            entry.0.ger(1.0, &s0, &s0, 1.0);
            entry.1.ger(1.0, &s0, goal, 1.0);
            out.gg.ger(1.0, goal, goal, 1.0);
            let e = states.column(horizon) - goal;
            out.ee.ger(1.0, &e, &e, 1.0);
            out.steps += horizon;
        }
        Ok(out)
    }

    /// The longest horizon.
    pub(crate) fn horizon(&self) -> usize {
        self.z2.len()
    }

    /// Total number of demonstrated actions.
    pub(crate) fn steps(&self) -> usize {
        self.steps
    }
}

/// Log-likelihood and exact gradient of a set of demonstrations.
///
/// One quadratic pass to the longest horizon is shared (O(T (m+n)^3)) and the moment
/// recursion runs once on statistics aggregated over the demonstrations (O(T (m+n)^3) plus
/// O(total steps (2n+m)^2) to gather them; see the module documentation). Sequential, so the
/// result is identical run to run.
pub fn gradient(model: &LqrModel, demos: &[Demonstration]) -> Result<Gradient> {
    let stats = DemoStats::new(model, demos)?;
    let quad = QuadraticPass::new(model, stats.horizon())?;
    gradient_with_stats(model, &quad, &stats)
}

/// Reusable buffers of [`gradient_with_stats`].
struct Buffers {
    s: DMatrix<f64>,
    mg: DMatrix<f64>,
    mg_next: DMatrix<f64>,
    ms: DMatrix<f64>,
    u: DMatrix<f64>,
    s_aa: DMatrix<f64>,
    sx: DMatrix<f64>,
    r: DMatrix<f64>,
    rz: DMatrix<f64>,
    crz: DMatrix<f64>,
    tmp: DMatrix<f64>,
    bl: DMatrix<f64>,
    w: DMatrix<f64>,
    w_t: DMatrix<f64>,
}

/// Log-likelihood and gradient from precomputed statistics; `quad` must reach
/// `stats.horizon()`.
///
/// Recursion over steps to go `k = K..1`, with `S = sum E[s s^T]` and `Mg = sum E[s] g^T`
/// over the demonstrations still running (each enters at `k = T_i` as a point mass at
/// `s~_0`), `N` of them, gain `K`, feed-forward map `L` (`k_k = L g`,
/// `L_k = -C_aa^{-1} B^T H_{k-1}`, `H_0 = -M_f`, `H_k = (A + B K_k)^T H_{k-1}`) and
/// `Gg = sum g g^T`:
///
/// - `sum E[x x^T]`: `E[s a^T] = S K^T + Mg L^T`,
///   `E[a a^T] = N C_aa^{-1} + K E[s a^T] + L (Mg^T K^T + Gg L^T)`, `E[s s^T] = S`;
/// - `sum log pi = -(1/2) tr(C_aa R Z R^T) + N ((1/2) log |C_aa| - (m/2) log 2 pi)` with
///   `R = [-K, I, -L]` and `Z = sum z z^T`;
/// - `S <- [B A] E[x x^T] [B A]^T + sum (s~' s~'^T - y y^T)`,
///   `Mg <- (A + B K) Mg + B L Gg + sum (s~' - y) g^T`.
pub(crate) fn gradient_with_stats(
    model: &LqrModel,
    quad: &QuadraticPass,
    stats: &DemoStats,
) -> Result<Gradient> {
    let (n, na) = (stats.n, stats.na);
    debug_assert_eq!((n, na), (model.state_dim(), model.action_dim()));
    debug_assert!(quad.horizon() >= stats.horizon());
    let d = n + na;
    let dz = 2 * n + na;
    let horizon = stats.horizon();
    let b = model.dynamics().b();
    let w = model.dynamics().stacked();
    let mut buf = Buffers {
        s: DMatrix::zeros(n, n),
        mg: DMatrix::zeros(n, n),
        mg_next: DMatrix::zeros(n, n),
        ms: DMatrix::zeros(n, na),
        u: DMatrix::zeros(n, na),
        s_aa: DMatrix::zeros(na, na),
        sx: DMatrix::zeros(d, d),
        r: DMatrix::zeros(na, dz),
        rz: DMatrix::zeros(na, dz),
        crz: DMatrix::zeros(na, dz),
        tmp: DMatrix::zeros(n, d),
        bl: DMatrix::zeros(n, n),
        w_t: w.transpose(),
        w,
    };
    let mut ls = Vec::with_capacity(horizon);
    quad.for_each_feed_forward_map(horizon, |_, _, l| ls.push((l.clone(), l.transpose())));
    let half_log_2pi = half_log_2pi(na);
    let mut gm = DMatrix::zeros(d, d);
    let mut ll = 0.0;
    buf.r.view_mut((0, n), (na, na)).fill_with_identity();
    for k in (1..=horizon).rev() {
        let idx = k - 1;
        if let Some((ss, sg)) = &stats.start[idx] {
            buf.s += ss;
            buf.mg += sg;
        }
        let st = quad.step(k);
        let (gain, (l, l_t)) = (&st.gain, &ls[idx]);
        let z2 = &stats.z2[idx];
        let count = stats.count[idx];
        let gg = z2.view((n + na, n + na), (n, n));
        // E[s a^T] = S K^T + Mg L^T.
        buf.ms.gemm(1.0, &buf.s, &st.gain_t, 0.0);
        buf.ms.gemm(1.0, &buf.mg, l_t, 1.0);
        // E[a a^T] = N C_aa^{-1} + K E[s a^T] + L (Mg^T K^T + Gg L^T).
        buf.u.gemm_tr(1.0, &buf.mg, &st.gain_t, 0.0);
        buf.u.gemm(1.0, &gg, l_t, 1.0);
        buf.s_aa.copy_from(&st.cov);
        buf.s_aa *= count;
        buf.s_aa.gemm(1.0, gain, &buf.ms, 1.0);
        buf.s_aa.gemm(1.0, l, &buf.u, 1.0);
        buf.sx.view_mut((0, 0), (na, na)).copy_from(&buf.s_aa);
        buf.sx.view_mut((na, 0), (n, na)).copy_from(&buf.ms);
        buf.sx.view_mut((0, na), (na, n)).tr_copy_from(&buf.ms);
        buf.sx.view_mut((na, na), (n, n)).copy_from(&buf.s);
        gm += &buf.sx;
        // Likelihood: residuals r = a - K s - L g = R z.
        let mut rs = buf.r.view_mut((0, 0), (na, n));
        rs.copy_from(gain);
        rs.neg_mut();
        let mut rg = buf.r.view_mut((0, n + na), (na, n));
        rg.copy_from(l);
        rg.neg_mut();
        // tr(C_aa R Z R^T) = <C_aa R Z, R>.
        buf.rz.gemm(1.0, &buf.r, z2, 0.0);
        buf.crz.gemm(1.0, &st.c_aa, &buf.rz, 0.0);
        ll += -0.5 * buf.crz.dot(&buf.r) + count * (0.5 * st.log_det - half_log_2pi);
        // Propagate through [B A], then the innovation corrections.
        buf.tmp.gemm(1.0, &buf.w, &buf.sx, 0.0);
        buf.s.gemm(1.0, &buf.tmp, &buf.w_t, 0.0);
        buf.s += &stats.corr[idx];
        buf.bl.gemm(1.0, b, l, 0.0);
        buf.mg_next.gemm(1.0, &st.closed, &buf.mg, 0.0);
        buf.mg_next.gemm(1.0, &buf.bl, &gg, 1.0);
        buf.mg_next += &stats.corr_g[idx];
        std::mem::swap(&mut buf.mg, &mut buf.mg_next);
    }
    // sum E[(s-g)(s-g)^T] - (s~_T - g)(s~_T - g)^T at k = 0 (every demonstration, mass 1).
    let mut gf = buf.s.clone();
    gf -= &buf.mg;
    gf -= buf.mg.transpose();
    gf += &stats.gg;
    gf -= &stats.ee;
    gm -= &stats.xx;
    gm *= 0.5;
    gf *= 0.5;
    let out = Gradient {
        log_likelihood: finite(ll, "log-likelihood")?,
        m: gm,
        m_f: gf,
        steps: stats.steps,
    };
    if out.m.iter().chain(out.m_f.iter()).any(|x| !x.is_finite()) {
        return Err(crate::error::Error::Numerical {
            what: "log-likelihood gradient".into(),
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    //! The aggregated recursion against the straightforward per-demonstration propagation.
    #![allow(clippy::unwrap_used, reason = "tests")]

    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::{Gradient, gradient};
    use crate::demo::Demonstration;
    use crate::error::Result;
    use crate::model::{Dynamics, LqrModel};
    use crate::recursion::{LinearPass, QuadraticPass, log_gaussian};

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
            let w = model.dynamics().stacked();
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

    fn reference(model: &LqrModel, demos: &[Demonstration]) -> Gradient {
        let horizon = demos.iter().map(Demonstration::horizon).max().unwrap();
        let quad = QuadraticPass::new(model, horizon).unwrap();
        let (n, na) = (model.state_dim(), model.action_dim());
        let mut out = Gradient {
            log_likelihood: 0.0,
            m: DMatrix::zeros(n + na, n + na),
            m_f: DMatrix::zeros(n, n),
            steps: demos.iter().map(Demonstration::horizon).sum(),
        };
        let mut ws = Work::new(model);
        for demo in demos {
            let (ll, gm, gf) = demo_gradient(model, &quad, demo, &mut ws).unwrap();
            out.log_likelihood += ll;
            out.m += gm;
            out.m_f += gf;
        }
        out.m *= 0.5;
        out.m_f *= 0.5;
        out
    }

    fn matrix(rng: &mut ChaCha8Rng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| scale * (rng.random::<f64>() * 2.0 - 1.0))
    }

    #[test]
    fn aggregated_gradient_matches_per_demonstration_propagation() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        for (n, na) in [(2, 1), (4, 2), (7, 3), (10, 3)] {
            let a = DMatrix::identity(n, n) + matrix(&mut rng, n, n, 0.2);
            let b = matrix(&mut rng, n, na, 0.5);
            let q = matrix(&mut rng, n, n, 0.3);
            let dynm = Dynamics::new(a, b, &q * q.transpose()).unwrap();
            let r = matrix(&mut rng, n + na, n + na, 1.0);
            let mut m = &r * r.transpose() * 0.3;
            for i in 0..na {
                m[(i, i)] += 0.5;
            }
            let f = matrix(&mut rng, n, n, 1.0);
            let model = LqrModel::new(dynm, m, &f * f.transpose()).unwrap();
            // Different horizons (entering the aggregated recursion at different steps to
            // go) and trajectories off the dynamics (the innovation terms matter).
            let demos: Vec<Demonstration> = (0..6)
                .map(|i| {
                    let horizon = 3 + (i * 5) % 11;
                    Demonstration::new(
                        matrix(&mut rng, n, horizon + 1, 1.0),
                        matrix(&mut rng, na, horizon, 1.0),
                        DVector::from_fn(n, |_, _| rng.random::<f64>() - 0.5),
                    )
                    .unwrap()
                })
                .collect();
            let fast = gradient(&model, &demos).unwrap();
            let slow = reference(&model, &demos);
            let scale = 1.0 + slow.m.amax().max(slow.m_f.amax());
            assert_eq!(fast.steps, slow.steps);
            assert!(
                (fast.log_likelihood - slow.log_likelihood).abs()
                    < 1e-10 * slow.log_likelihood.abs()
            );
            assert!((&fast.m - &slow.m).amax() < 1e-10 * scale, "M, n = {n}");
            assert!(
                (&fast.m_f - &slow.m_f).amax() < 1e-10 * scale,
                "M_f, n = {n}"
            );
        }
    }
}
