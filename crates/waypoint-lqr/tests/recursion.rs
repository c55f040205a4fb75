//! The backward recursion with waypoint terms: its mean is the classical (deterministic)
//! optimal controller of the waypoint-penalised cost (checked against an independent batch
//! quadratic program over all actions), and in 1-D the soft value is the soft minimum of `Q`
//! (numerical quadrature), `Q` is the expected next value (quadrature over the noise), and
//! `log pi = V - penalty - Q`; a precomputed pass is reused exactly and only for its timing.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_model, random_waypoints, rng};
use ilqr_intent::{Dynamics, LqrModel};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;
use waypoint_lqr::{Error, WaypointModel, WaypointPass, WaypointPolicy, Waypoints};

/// Deterministic optimal control of `sum_t (1/2) x_t^T M x_t + sum_w (1/2) (s_t - w)^T M_w
/// (s_t - w) + (1/2) (s_T - g)^T M_f (s_T - g)` by one linear solve over all actions, with
/// `s_t = P_t u + p_t`.
fn batch_lqr(
    model: &WaypointModel,
    wps: &Waypoints,
    s0: &DVector<f64>,
    goal: &DVector<f64>,
) -> Vec<DVector<f64>> {
    let (n, m) = (model.state_dim(), model.action_dim());
    let (a, b) = (model.dynamics().a(), model.dynamics().b());
    let horizon = wps.horizon();
    let nu = m * horizon;
    let mut hess = DMatrix::zeros(nu, nu);
    let mut lin = DVector::zeros(nu);
    let mut p_mat = DMatrix::zeros(n, nu);
    let mut p_vec = s0.clone();
    let mut add_state_cost =
        |p_mat: &DMatrix<f64>, p_vec: &DVector<f64>, q: &DMatrix<f64>, target: &DVector<f64>| {
            hess += p_mat.transpose() * q * p_mat;
            lin += p_mat.transpose() * q * (p_vec - target);
        };
    for t in 0..horizon {
        if let Some(w) = wps.target_at(t) {
            add_state_cost(&p_mat, &p_vec, model.m_w(), w);
        }
        let mut e = DMatrix::zeros(n + m, nu);
        e.view_mut((0, t * m), (m, m))
            .copy_from(&DMatrix::identity(m, m));
        e.view_mut((m, 0), (n, nu)).copy_from(&p_mat);
        let mut c = DVector::zeros(n + m);
        c.rows_mut(m, n).copy_from(&p_vec);
        add_state_cost(&e, &c, model.m(), &DVector::zeros(n + m));
        let mut sel = DMatrix::zeros(n, nu);
        sel.view_mut((0, t * m), (n, m)).copy_from(b);
        p_mat = a * &p_mat + sel;
        p_vec = a * &p_vec;
    }
    if let Some(w) = wps.target_at(horizon) {
        add_state_cost(&p_mat, &p_vec, model.m_w(), w);
    }
    add_state_cost(&p_mat, &p_vec, model.m_f(), goal);
    let u = hess.cholesky().unwrap().solve(&(-lin));
    (0..horizon)
        .map(|t| u.rows(t * m, m).into_owned())
        .collect()
}

/// `log int exp(f(x)) dx` over `[lo, hi]` by the trapezoid rule on a fine grid, stabilised.
fn log_integral(f: impl Fn(f64) -> f64, lo: f64, hi: f64, points: usize) -> f64 {
    let h = (hi - lo) / (points - 1) as f64;
    let vals: Vec<f64> = (0..points).map(|i| f(lo + h * i as f64)).collect();
    let top = vals.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let sum: f64 = vals
        .iter()
        .enumerate()
        .map(|(i, v)| {
            let w = if i == 0 || i == points - 1 { 0.5 } else { 1.0 };
            w * (v - top).exp()
        })
        .sum();
    top + (sum * h).ln()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn policy_mean_is_the_classical_waypoint_lqr_controller(
        seed in any::<u64>(), n in 2usize..=6, m in 1usize..=3, horizon in 1usize..=8,
    ) {
        let mut r = rng(seed);
        let model = random_model(&mut r, n, m);
        let wps = random_waypoints(&mut r, n, horizon, 0.5);
        let s0 = gaussian_vector(&mut r, n, 1.0);
        let goal = gaussian_vector(&mut r, n, 1.0);
        let policy = WaypointPolicy::new(&model, &wps, &goal).unwrap();
        let u = batch_lqr(&model, &wps, &s0, &goal);
        // Certainty equivalence: along the optimal noise-free path the soft policy's mean is
        // the optimal action.
        let mut s = s0;
        for (t, ut) in u.iter().enumerate() {
            let mu = policy.mean(t, &s).unwrap();
            let err = (&mu - ut).amax();
            prop_assert!(err < 1e-7 * (1.0 + ut.amax()), "t {t}: mean {mu} vs lqr {ut}");
            s = model.dynamics().a() * &s + model.dynamics().b() * ut;
        }
    }

    #[test]
    fn one_dimensional_value_is_the_soft_minimum_with_waypoint_terms(
        a in 0.5f64..1.5, b in 0.2f64..2.0, maa in 0.3f64..3.0, mas in -0.5f64..0.5,
        mss in 0.0f64..2.0, mf in 0.0f64..3.0, mw in 0.0f64..3.0, sigma in 0.0f64..0.5,
        goal in -2.0f64..2.0, s in -2.0f64..2.0, horizon in 2usize..=6, seed in any::<u64>(),
    ) {
        let one = |x: f64| DMatrix::from_element(1, 1, x);
        let dynm = Dynamics::new(one(a), one(b), one(sigma * sigma)).unwrap();
        let mut m = DMatrix::zeros(2, 2);
        m[(0, 0)] = maa;
        m[(0, 1)] = mas;
        m[(1, 0)] = mas;
        m[(1, 1)] = mss.max(mas * mas / maa);
        let model = WaypointModel::new(LqrModel::new(dynm, m, one(mf)).unwrap(), one(mw)).unwrap();
        let mut r = rng(seed);
        let wps = random_waypoints(&mut r, 1, horizon, 0.6);
        let g = DVector::from_element(1, goal);
        let policy = WaypointPolicy::new(&model, &wps, &g).unwrap();
        let sv = DVector::from_element(1, s);
        // V_T = final cost + a waypoint at T.
        let final_cost = 0.5 * mf * (s - goal).powi(2)
            + wps.target_at(horizon).map_or(0.0, |w| 0.5 * mw * (s - w[0]).powi(2));
        let v_final = policy.value(horizon, &sv).unwrap();
        prop_assert!((v_final - final_cost).abs() < 1e-10 * (1.0 + final_cost.abs()));
        for t in 0..horizon {
            let q = |act: f64| policy.q_value(t, &sv, &DVector::from_element(1, act)).unwrap();
            let mean = policy.mean(t, &sv).unwrap()[0];
            let sd = policy.covariance(t).unwrap()[(0, 0)].sqrt();
            // V_t - penalty_t = -log int exp(-Q) da.
            let soft = -log_integral(|x| -q(x), mean - 12.0 * sd, mean + 12.0 * sd, 4001);
            let v = policy.value(t, &sv).unwrap() - policy.waypoint_penalty(t, &sv).unwrap();
            prop_assert!((soft - v).abs() < 1e-6 * (1.0 + v.abs()), "t {t}: soft-min {soft} vs {v}");
            // Q = (1/2) x^T M x + E[V_{t+1}(a s + b u + w)], by quadrature over w.
            let act = mean + 0.7 * sd;
            let x = DVector::from_vec(vec![act, s]);
            let stage = 0.5 * x.dot(&(model.m() * &x));
            let next_mean = a * s + b * act;
            let expected_next = if sigma > 1e-3 {
                let lo = next_mean - 10.0 * sigma;
                let h = 20.0 * sigma / 4000.0;
                (0..=4000)
                    .map(|i| {
                        let y = lo + h * f64::from(i);
                        let wgt = if i == 0 || i == 4000 { 0.5 } else { 1.0 };
                        let dens = (-(y - next_mean).powi(2) / (2.0 * sigma * sigma)).exp()
                            / (sigma * (2.0 * std::f64::consts::PI).sqrt());
                        wgt * h * dens * policy.value(t + 1, &DVector::from_element(1, y)).unwrap()
                    })
                    .sum::<f64>()
            } else {
                policy.value(t + 1, &DVector::from_element(1, next_mean)).unwrap()
                    + 0.5 * policy_value_hessian(&policy, t + 1) * sigma * sigma
            };
            let qv = q(act);
            prop_assert!((qv - stage - expected_next).abs() < 1e-6 * (1.0 + qv.abs()), "t {t}: Q");
            // log pi = V - penalty - Q.
            let lp = policy.log_prob(t, &sv, &DVector::from_element(1, act)).unwrap();
            prop_assert!((lp - (v - qv)).abs() < 1e-9 * (1.0 + lp.abs()), "t {t}: log pi");
        }
    }
}

/// `D` at time `t` in 1-D, by second differences of the (quadratic) value.
fn policy_value_hessian(policy: &WaypointPolicy<'_>, t: usize) -> f64 {
    let v = |x: f64| policy.value(t, &DVector::from_element(1, x)).unwrap();
    v(1.0) - 2.0 * v(0.0) + v(-1.0)
}

#[test]
fn a_pass_is_reused_exactly_and_only_for_its_model_and_timing() {
    let mut r = rng(9);
    let (n, m, horizon) = (4, 2, 9);
    let model = random_model(&mut r, n, m);
    let wps = Waypoints::new(
        horizon,
        vec![
            (2, gaussian_vector(&mut r, n, 1.0)),
            (6, gaussian_vector(&mut r, n, 1.0)),
        ],
    )
    .unwrap();
    let pass = WaypointPass::new(&model, &wps).unwrap();
    assert_eq!(pass.waypoint_steps(), &[3, 7]);
    assert_eq!(pass.horizon(), horizon);
    // Other targets and goal, same timing.
    let other = Waypoints::new(
        horizon,
        vec![
            (2, gaussian_vector(&mut r, n, 1.0)),
            (6, gaussian_vector(&mut r, n, 1.0)),
        ],
    )
    .unwrap();
    let goal = gaussian_vector(&mut r, n, 1.0);
    let fresh = WaypointPolicy::new(&model, &other, &goal).unwrap();
    let reused = WaypointPolicy::with_pass(&model, &pass, &other, &goal).unwrap();
    let s = gaussian_vector(&mut r, n, 1.0);
    for t in 0..horizon {
        assert_eq!(fresh.gain(t).unwrap(), reused.gain(t).unwrap());
        assert_eq!(
            fresh.feed_forward(t).unwrap(),
            reused.feed_forward(t).unwrap()
        );
        assert_eq!(
            fresh.value(t, &s).unwrap().to_bits(),
            reused.value(t, &s).unwrap().to_bits()
        );
    }
    // A shorter horizon whose waypoint steps to go are the pass's up to it (steps to go
    // 5 - 2 = 3) reuses the pass too, and matches a fresh policy.
    let shorter = Waypoints::new(5, vec![(2, gaussian_vector(&mut r, n, 1.0))]).unwrap();
    let fresh = WaypointPolicy::new(&model, &shorter, &goal).unwrap();
    let reused = WaypointPolicy::with_pass(&model, &pass, &shorter, &goal).unwrap();
    for t in 0..=5 {
        assert_eq!(
            fresh.value(t, &s).unwrap().to_bits(),
            reused.value(t, &s).unwrap().to_bits()
        );
    }
    // Another timing, another model, a longer horizon: typed errors.
    let moved = Waypoints::new(horizon, vec![(3, gaussian_vector(&mut r, n, 1.0))]).unwrap();
    let err = WaypointPolicy::with_pass(&model, &pass, &moved, &goal).unwrap_err();
    assert!(
        matches!(err, Error::Lqr(ilqr_intent::Error::Mismatch { .. })),
        "{err}"
    );
    let model2 = random_model(&mut r, n, m);
    let err = WaypointPolicy::with_pass(&model2, &pass, &other, &goal).unwrap_err();
    assert!(
        matches!(err, Error::Lqr(ilqr_intent::Error::Mismatch { .. })),
        "{err}"
    );
    let longer = Waypoints::none(horizon + 1).unwrap();
    let err = WaypointPolicy::with_pass(&model, &pass, &longer, &goal).unwrap_err();
    assert!(
        matches!(err, Error::Lqr(ilqr_intent::Error::Horizon { .. })),
        "{err}"
    );
}
