//! Exact log-likelihood gradients with respect to `M`, `M_f` and `M_w`: expectation matching
//! (ch. 7's gradients), with ilqr-intent's innovation corrections so that they are exact for
//! any demonstration (derivation in `docs/waypoint-lqr.md`).
//!
//! With `mu_t` the signed measure that starts as a point mass at `s~_0` and is pushed through
//! the policy and dynamics, corrected at every step by `+delta(s~_{t+1}) - N(A s~_t + B a~_t,
//! Sigma)`:
//!
//! - `dL/dM   = (1/2) sum_t (E_mu_t[x x^T] - x~_t x~_t^T)`,
//! - `dL/dM_f = (1/2) (E_mu_T[(s-g)(s-g)^T] - (s~_T-g)(s~_T-g)^T)`,
//! - `dL/dM_w = (1/2) sum_{t in t_w} (E_mu_t[(s-w_t)(s-w_t)^T] - (s~_t-w_t)(s~_t-w_t)^T)`.
//!
//! **Aggregation.** Demonstrations with the same waypoint timing share the gains and
//! covariances; they differ in their feed-forward terms and in the means of their measures,
//! which are computed per demonstration in O(T n (n + m)). The sum over the group's
//! demonstrations of the second moments then obeys one recursion over steps to go, driven by
//! per-step sums of the outer products of means and feed-forward terms: one
//! O(T (m+n)^3) recursion per timing, whatever the number of demonstrations.

use ilqr_intent::model::check_shape;
use nalgebra::{DMatrix, DVector};

use crate::error::Result;
use crate::likelihood::{Group, finite, group, trajectory_log_likelihood};
use crate::model::{WaypointDemo, WaypointModel, check_demos};
use crate::recursion::{LinearTerms, WaypointPass};

/// Log-likelihood and its gradient for a set of demonstrations.
///
/// `m`, `m_f` and `m_w` hold `dL/dM_ij` treating the entries of the quadratic forms as
/// independent, as in ilqr-intent: all are symmetric, the derivative along a symmetric
/// direction `E` is `<m, E>` (Frobenius), and for a symmetric parameter `M_ij = M_ji`
/// (`i != j`) it is `2 m[(i, j)]`.
#[derive(Debug, Clone, PartialEq)]
pub struct Gradient {
    /// Total log-likelihood `sum_demos sum_t log pi(a_t|s_t)`.
    pub log_likelihood: f64,
    /// `dL/dM`, `(m+n) x (m+n)`.
    pub m: DMatrix<f64>,
    /// `dL/dM_f`, `n x n`.
    pub m_f: DMatrix<f64>,
    /// `dL/dM_w`, `n x n`.
    pub m_w: DMatrix<f64>,
    /// Total number of actions (the natural normaliser).
    pub steps: usize,
    /// Total number of waypoints over the demonstrations.
    pub waypoints: usize,
}

/// Parameter-free statistics of one timing group, indexed by steps to go `k` (index `k-1`).
#[derive(Debug, Clone)]
struct GroupStats {
    group: Group,
    /// Number of members with `T_i >= k`.
    count: Vec<f64>,
    /// `sum (s~_{t+1} s~_{t+1}^T - y y^T)`, `y = A s~_t + B a~_t`: the innovation correction of
    /// the second moment.
    corr: Vec<DMatrix<f64>>,
    /// `sum s~_0 s~_0^T` over the members with `T_i = k`.
    start: Vec<Option<DMatrix<f64>>>,
}

/// Parameter-free statistics of a set of demonstrations, from which [`gradient`] is computed
/// for any model with their dynamics.
#[derive(Debug, Clone)]
pub(crate) struct Stats<'a> {
    n: usize,
    na: usize,
    demos: Vec<&'a WaypointDemo>,
    groups: Vec<GroupStats>,
    /// Per demonstration, the innovations `s~_{t+1} - A s~_t - B a~_t` as columns.
    innovations: Vec<DMatrix<f64>>,
    /// `sum_t x~_t x~_t^T`, `x = [a; s]`.
    xx: DMatrix<f64>,
    /// `sum (s~_T - g)(s~_T - g)^T`.
    ee: DMatrix<f64>,
    /// `sum g g^T`.
    gg: DMatrix<f64>,
    /// `sum over waypoints of w w^T`.
    ww: DMatrix<f64>,
    /// `sum over waypoints of (s~_t - w)(s~_t - w)^T`.
    ew: DMatrix<f64>,
    steps: usize,
    waypoints: usize,
}

impl<'a> Stats<'a> {
    /// Statistics of `demos` (checked against `model`, whose dynamics define the
    /// innovations). O(total steps (m+n)^2).
    pub(crate) fn new(model: &WaypointModel, demos: Vec<&'a WaypointDemo>) -> Result<Self> {
        check_demos(model, &demos)?;
        let (n, na) = (model.state_dim(), model.action_dim());
        let (a, b) = (model.dynamics().a(), model.dynamics().b());
        let (groups, _) = group(&demos);
        let mut out = Self {
            n,
            na,
            groups: Vec::with_capacity(groups.len()),
            innovations: Vec::with_capacity(demos.len()),
            xx: DMatrix::zeros(n + na, n + na),
            ee: DMatrix::zeros(n, n),
            gg: DMatrix::zeros(n, n),
            ww: DMatrix::zeros(n, n),
            ew: DMatrix::zeros(n, n),
            steps: 0,
            waypoints: 0,
            demos: Vec::new(),
        };
        let mut x = DVector::zeros(n + na);
        let mut y = DVector::zeros(n);
        for d in &demos {
            let (states, actions, goal) = (d.states(), d.actions(), d.goal());
            let mut innov = DMatrix::zeros(n, d.horizon());
            for t in 0..d.horizon() {
                x.rows_mut(0, na).copy_from(&actions.column(t));
                x.rows_mut(na, n).copy_from(&states.column(t));
                out.xx.ger(1.0, &x, &x, 1.0);
                y.gemv(1.0, a, &states.column(t), 0.0);
                y.gemv(1.0, b, &actions.column(t), 1.0);
                innov.set_column(t, &(states.column(t + 1) - &y));
            }
            out.innovations.push(innov);
            let e = states.column(d.horizon()) - goal;
            out.ee.ger(1.0, &e, &e, 1.0);
            out.gg.ger(1.0, goal, goal, 1.0);
            for (t, w) in d.waypoints().iter() {
                let e = states.column(t) - w;
                out.ew.ger(1.0, &e, &e, 1.0);
                out.ww.ger(1.0, w, w, 1.0);
            }
            out.steps += d.horizon();
            out.waypoints += d.waypoints().len();
        }
        for g in groups {
            let len = g.len;
            let mut gs = GroupStats {
                count: vec![0.0; len],
                corr: vec![DMatrix::zeros(n, n); len],
                start: vec![None; len],
                group: g,
            };
            for &i in &gs.group.members {
                let d = demos[i];
                let (states, actions) = (d.states(), d.actions());
                let horizon = d.horizon();
                for t in 0..horizon {
                    let k = horizon - t;
                    y.gemv(1.0, a, &states.column(t), 0.0);
                    y.gemv(1.0, b, &actions.column(t), 1.0);
                    let s_next = states.column(t + 1);
                    let corr = &mut gs.corr[k - 1];
                    corr.ger(1.0, &s_next, &s_next, 1.0);
                    corr.ger(-1.0, &y, &y, 1.0);
                    gs.count[k - 1] += 1.0;
                }
                let s0 = states.column(0);
                gs.start[horizon - 1]
                    .get_or_insert_with(|| DMatrix::zeros(n, n))
                    .ger(1.0, &s0, &s0, 1.0);
            }
            out.groups.push(gs);
        }
        out.demos = demos;
        Ok(out)
    }

    /// Total number of demonstrated actions.
    pub(crate) fn steps(&self) -> usize {
        self.steps
    }

    /// The longest horizon.
    pub(crate) fn horizon(&self) -> usize {
        self.groups.iter().map(|g| g.group.len).max().unwrap_or(0)
    }
}

/// Log-likelihood and exact gradient of a set of demonstrations (sequential, so the result is
/// identical run to run).
///
/// Per distinct waypoint timing one backward pass and one aggregated second-moment recursion,
/// O(T (m+n)^3); per demonstration its linear terms and the mean of its measure,
/// O(T n (n + m)); plus O(total steps (m+n)^2) once for the statistics.
///
/// Errors as [`crate::log_likelihood_many`].
pub fn gradient(model: &WaypointModel, demos: &[WaypointDemo]) -> Result<Gradient> {
    let stats = Stats::new(model, demos.iter().collect())?;
    gradient_with_stats(model, &stats)
}

/// Per-step sums over a group's demonstrations of the parameter-dependent first-moment terms.
struct FirstMoments {
    /// `sum m k^T` (`n x m`) at index `k - 1`, `m` the mean of the state, `k` the
    /// feed-forward.
    mean_ff: Vec<DMatrix<f64>>,
    /// `sum k (K m + k)^T` (`m x m`) at index `k - 1`.
    ff_action: Vec<DMatrix<f64>>,
    /// `sum m w^T` at the group's waypoint steps (index as in `waypoint_steps`).
    mean_target: Vec<DMatrix<f64>>,
    /// `sum m_T g^T`.
    mean_goal: DMatrix<f64>,
}

/// Per demonstration: the linear terms, the mean of its measure `mu_t` and its log-likelihood;
/// the first-moment sums of its group are accumulated into `fm`.
#[allow(
    clippy::too_many_arguments,
    reason = "internal helper with separate buffers"
)]
fn accumulate_demo(
    model: &WaypointModel,
    pass: &WaypointPass,
    group: &Group,
    demo: &WaypointDemo,
    innovations: &DMatrix<f64>,
    fm: &mut FirstMoments,
    mean: &mut DVector<f64>,
    next: &mut DVector<f64>,
    action: &mut DVector<f64>,
) -> Result<f64> {
    let (a, b) = (model.dynamics().a(), model.dynamics().b());
    let lin = LinearTerms::new(model, pass, demo.waypoints(), demo.goal())?;
    let ll = trajectory_log_likelihood(pass, &lin, demo)?;
    let horizon = demo.horizon();
    let slots = group.waypoint_steps.len();
    // The j-th waypoint in time order has the j-th largest steps to go.
    let mut waypoints = demo.waypoints().iter().enumerate().peekable();
    mean.copy_from(&demo.states().column(0));
    for t in 0..horizon {
        let k = horizon - t;
        let st = pass.step_unchecked(k);
        let ff = &lin.ff[k - 1];
        if let Some((j, (_, w))) = waypoints.next_if(|(_, (tw, _))| *tw == t) {
            fm.mean_target[slots - 1 - j].ger(1.0, mean, w, 1.0);
        }
        action.copy_from(ff);
        action.gemv(1.0, st.gain(), mean, 1.0);
        fm.mean_ff[k - 1].ger(1.0, mean, ff, 1.0);
        fm.ff_action[k - 1].ger(1.0, ff, action, 1.0);
        // mu_{t+1}: pushed through the dynamics, then the innovation correction moves the mean
        // by s~_{t+1} - A s~_t - B a~_t.
        next.copy_from(&innovations.column(t));
        next.gemv(1.0, a, mean, 1.0);
        next.gemv(1.0, b, action, 1.0);
        std::mem::swap(mean, next);
    }
    if let Some((j, (_, w))) = waypoints.next() {
        debug_assert_eq!(j, slots - 1);
        fm.mean_target[0].ger(1.0, mean, w, 1.0);
    }
    fm.mean_goal.ger(1.0, mean, demo.goal(), 1.0);
    Ok(ll)
}

/// The model-side sums of the three gradients, before the empirical terms.
struct Sums {
    /// `sum_t E[x x^T]`.
    m: DMatrix<f64>,
    /// `sum E[(s_T - g)(s_T - g)^T] - sum g g^T`.
    m_f: DMatrix<f64>,
    /// `sum_{t in t_w} E[(s_t - w)(s_t - w)^T] - sum w w^T`.
    m_w: DMatrix<f64>,
}

/// Log-likelihood and gradient from precomputed statistics (see the module documentation):
/// per timing group, the backward pass, the members' first moments ([`accumulate_demo`]) and
/// the aggregated second-moment recursion ([`second_moments`]).
pub(crate) fn gradient_with_stats(model: &WaypointModel, stats: &Stats<'_>) -> Result<Gradient> {
    let (n, na) = (stats.n, stats.na);
    check_shape(
        "dynamics B of the fitted model",
        model.dynamics().b(),
        n,
        na,
    )?;
    let mut sums = Sums {
        m: DMatrix::zeros(n + na, n + na),
        m_f: DMatrix::zeros(n, n),
        m_w: DMatrix::zeros(n, n),
    };
    let mut lls = vec![0.0; stats.demos.len()];
    let (mut mean, mut next, mut action) =
        (DVector::zeros(n), DVector::zeros(n), DVector::zeros(na));
    for gs in &stats.groups {
        let group = &gs.group;
        let len = group.len;
        let pass = WaypointPass::build(model, len, group.waypoint_steps.clone())?;
        let mut fm = FirstMoments {
            mean_ff: vec![DMatrix::zeros(n, na); len],
            ff_action: vec![DMatrix::zeros(na, na); len],
            mean_target: vec![DMatrix::zeros(n, n); group.waypoint_steps.len()],
            mean_goal: DMatrix::zeros(n, n),
        };
        for &i in &group.members {
            lls[i] = accumulate_demo(
                model,
                &pass,
                group,
                stats.demos[i],
                &stats.innovations[i],
                &mut fm,
                &mut mean,
                &mut next,
                &mut action,
            )?;
        }
        second_moments(model, gs, &pass, &fm, &mut sums);
    }
    let log_likelihood = finite(lls.iter().sum(), "log-likelihood")?;
    let Sums {
        m: mut gm,
        m_f: mut gf,
        m_w: mut gw,
    } = sums;
    gm -= &stats.xx;
    gf += &stats.gg;
    gf -= &stats.ee;
    gw += &stats.ww;
    gw -= &stats.ew;
    gm *= 0.5;
    gf *= 0.5;
    gw *= 0.5;
    if gm
        .iter()
        .chain(gf.iter())
        .chain(gw.iter())
        .any(|x| !x.is_finite())
    {
        return Err(ilqr_intent::Error::Numerical {
            what: "log-likelihood gradient".into(),
        }
        .into());
    }
    Ok(Gradient {
        log_likelihood,
        m: gm,
        m_f: gf,
        m_w: gw,
        steps: stats.steps,
        waypoints: stats.waypoints,
    })
}

/// One group's aggregated second-moment recursion, over steps to go `k = K..1`, with
/// `S = sum E[s s^T]` over the members still running (each entering at `k = T_i` as a point
/// mass at `s~_0`), `N` of them, gain `K`:
///
/// - at a waypoint step, `sum E[(s-w)(s-w)^T] = S - sum (m w^T + w m^T) + sum w w^T`;
/// - `sum E[s a^T] = S K^T + sum m k^T`,
///   `sum E[a a^T] = N C_aa^{-1} + K sum E[s a^T] + sum k (K m + k)^T`;
/// - `S <- [B A] sum E[x x^T] [B A]^T + sum (s~' s~'^T - y y^T)`;
///
/// and at `k = 0` the `M_f` term `S - sum (m g^T + g m^T) + sum g g^T` (the `sum w w^T`,
/// `sum g g^T` parts are added once by the caller). O(K (m+n)^3).
fn second_moments(
    model: &WaypointModel,
    gs: &GroupStats,
    pass: &WaypointPass,
    fm: &FirstMoments,
    sums: &mut Sums,
) {
    let (n, na) = (model.state_dim(), model.action_dim());
    let d = n + na;
    let group = &gs.group;
    let mut w = DMatrix::zeros(n, d);
    w.view_mut((0, 0), (n, na)).copy_from(model.dynamics().b());
    w.view_mut((0, na), (n, n)).copy_from(model.dynamics().a());
    let w_t = w.transpose();
    let mut s = DMatrix::zeros(n, n);
    let mut ssa = DMatrix::zeros(n, na);
    let mut saa = DMatrix::zeros(na, na);
    let mut sx = DMatrix::zeros(d, d);
    let mut tmp = DMatrix::zeros(n, d);
    for k in (1..=group.len).rev() {
        let idx = k - 1;
        if let Some(s0) = &gs.start[idx] {
            s += s0;
        }
        if let Ok(slot) = group.waypoint_steps.binary_search(&k) {
            add_centred(&mut sums.m_w, &s, &fm.mean_target[slot]);
        }
        let st = pass.step_unchecked(k);
        let gain = st.gain();
        // E[s a^T] = S K^T + sum m k^T.
        let gain_t = gain.transpose();
        ssa.copy_from(&fm.mean_ff[idx]);
        ssa.gemm(1.0, &s, &gain_t, 1.0);
        // E[a a^T] = N C_aa^{-1} + K E[s a^T] + sum k (K m + k)^T.
        saa.copy_from(&fm.ff_action[idx]);
        saa.gemm(1.0, gain, &ssa, 1.0);
        let count = gs.count[idx];
        saa.zip_apply(st.covariance(), |x, c| *x += count * c);
        sx.view_mut((0, 0), (na, na)).copy_from(&saa);
        sx.view_mut((na, 0), (n, na)).copy_from(&ssa);
        sx.view_mut((0, na), (na, n)).tr_copy_from(&ssa);
        sx.view_mut((na, na), (n, n)).copy_from(&s);
        sums.m += &sx;
        // Propagate through [B A], then the innovation corrections.
        tmp.gemm(1.0, &w, &sx, 0.0);
        s.gemm(1.0, &tmp, &w_t, 0.0);
        s += &gs.corr[idx];
    }
    if group.waypoint_steps.first() == Some(&0) {
        add_centred(&mut sums.m_w, &s, &fm.mean_target[0]);
    }
    add_centred(&mut sums.m_f, &s, &fm.mean_goal);
}

/// `acc += S - P - P^T`: the second moment about the targets, less its `sum w w^T` part.
fn add_centred(acc: &mut DMatrix<f64>, s: &DMatrix<f64>, p: &DMatrix<f64>) {
    *acc += s;
    *acc -= p;
    *acc -= p.transpose();
}
