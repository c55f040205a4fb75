//! The soft backward recursion: its mean is the classical LQR controller (checked against an
//! independent batch quadratic program), in 1-D the policy integrates to 1 and
//! `V = -log int exp(-Q) da` holds numerically, and forward moments match Monte Carlo.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_model, rng};
use ilqr_intent::{Dynamics, LqrModel, Policy};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

/// Deterministic optimal control by one linear solve over all actions: `x_t = E_t u + e_t`.
fn batch_lqr(
    model: &LqrModel,
    horizon: usize,
    s0: &DVector<f64>,
    goal: &DVector<f64>,
) -> Vec<DVector<f64>> {
    let (n, m) = (model.state_dim(), model.action_dim());
    let (a, b) = (model.dynamics().a(), model.dynamics().b());
    let nu = m * horizon;
    let mut hess = DMatrix::zeros(nu, nu);
    let mut lin = DVector::zeros(nu);
    // State as affine function of u: s_t = P u + p.
    let mut p_mat = DMatrix::zeros(n, nu);
    let mut p_vec = s0.clone();
    for t in 0..horizon {
        let mut e = DMatrix::zeros(n + m, nu);
        e.view_mut((0, t * m), (m, m))
            .copy_from(&DMatrix::identity(m, m));
        e.view_mut((m, 0), (n, nu)).copy_from(&p_mat);
        let mut c = DVector::zeros(n + m);
        c.rows_mut(m, n).copy_from(&p_vec);
        hess += e.transpose() * model.m() * &e;
        lin += e.transpose() * model.m() * &c;
        let mut sel = DMatrix::zeros(n, nu);
        sel.view_mut((0, t * m), (n, m)).copy_from(b);
        p_mat = a * &p_mat + sel;
        p_vec = a * &p_vec;
    }
    let resid = &p_vec - goal;
    hess += p_mat.transpose() * model.m_f() * &p_mat;
    lin += p_mat.transpose() * model.m_f() * resid;
    let u = hess.cholesky().unwrap().solve(&(-lin));
    (0..horizon)
        .map(|t| u.rows(t * m, m).into_owned())
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn policy_mean_is_the_classical_lqr_controller(
        seed in any::<u64>(), n in 2usize..=8, m in 1usize..=4, horizon in 1usize..=10,
    ) {
        let mut r = rng(seed);
        let model = random_model(&mut r, n, m);
        let s0 = gaussian_vector(&mut r, n, 1.0);
        let goal = gaussian_vector(&mut r, n, 1.0);
        let policy = Policy::new(&model, horizon, &goal).unwrap();
        let u = batch_lqr(&model, horizon, &s0, &goal);
        // Certainty equivalence: along the optimal noise-free path, the soft policy's mean is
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
    fn one_dimensional_policy_is_normalised_and_value_is_soft_min(
        a in 0.5f64..1.5, b in 0.2f64..2.0, maa in 0.3f64..3.0, mas in -0.5f64..0.5,
        mss in 0.0f64..2.0, mf in 0.0f64..3.0, sigma in 0.0f64..0.5, goal in -2.0f64..2.0,
        s in -2.0f64..2.0, horizon in 1usize..=6,
    ) {
        // Keep M PSD: mas^2 <= maa mss is not required, only M_aa > 0.
        let dynm = Dynamics::new(
            DMatrix::from_element(1, 1, a),
            DMatrix::from_element(1, 1, b),
            DMatrix::from_element(1, 1, sigma),
        ).unwrap();
        let mcost = DMatrix::from_row_slice(2, 2, &[maa, mas, mas, mss + mas * mas / maa]);
        let model = LqrModel::new(dynm, mcost, DMatrix::from_element(1, 1, mf)).unwrap();
        let g = DVector::from_element(1, goal);
        let policy = Policy::new(&model, horizon, &g).unwrap();
        let sv = DVector::from_element(1, s);
        for t in 0..horizon {
            let mu = policy.mean(t, &sv).unwrap()[0];
            let sd = policy.covariance(t).unwrap()[(0, 0)].sqrt();
            // Trapezoid over mean +- 12 sd.
            let steps = 4000_u32;
            let (lo, hi) = (mu - 12.0 * sd, mu + 12.0 * sd);
            let dx = (hi - lo) / f64::from(steps);
            let (mut mass, mut z) = (0.0, 0.0);
            // exp(-Q) relative to exp(-V) to avoid overflow: exp(V - Q) = pi.
            let v = policy.value(t, &sv).unwrap();
            for i in 0..=steps {
                let w = if i == 0 || i == steps { 0.5 } else { 1.0 };
                let av = DVector::from_element(1, lo + dx * f64::from(i));
                mass += w * policy.log_prob(t, &sv, &av).unwrap().exp() * dx;
                z += w * (v - policy.q_value(t, &sv, &av).unwrap()).exp() * dx;
            }
            prop_assert!((mass - 1.0).abs() < 1e-9, "t {t}: int pi = {mass}");
            // int exp(-Q) = exp(-V)  <=>  int exp(V - Q) = 1.
            prop_assert!((z - 1.0).abs() < 1e-9, "t {t}: int exp(V - Q) = {z}");
            // And log pi = V - Q pointwise.
            let av = DVector::from_element(1, mu + 0.7 * sd);
            let lp = policy.log_prob(t, &sv, &av).unwrap();
            let vq = v - policy.q_value(t, &sv, &av).unwrap();
            prop_assert!((lp - vq).abs() < 1e-9 * (1.0 + lp.abs()), "log pi {lp} vs V-Q {vq}");
        }
    }
}

#[test]
fn moments_match_monte_carlo_within_sampling_error() {
    moments_against_monte_carlo(false);
}

#[test]
fn moments_from_a_gaussian_start_match_monte_carlo() {
    moments_against_monte_carlo(true);
}

/// Forward moments against 4000 sampled trajectories, from a point start or from
/// `s_0 ~ N(mean, P)` with a random full-rank `P` (each trajectory draws its own start).
fn moments_against_monte_carlo(gaussian_start: bool) {
    for (seed, n, m, horizon) in [(1u64, 3usize, 2usize, 6usize), (2, 5, 1, 4), (3, 2, 3, 8)] {
        let mut r = rng(seed);
        let model = random_model(&mut r, n, m);
        let goal = gaussian_vector(&mut r, n, 1.0);
        let start = gaussian_vector(&mut r, n, 1.0);
        let policy = Policy::new(&model, horizon, &goal).unwrap();
        let root = if gaussian_start {
            common::gaussian_matrix(&mut r, n, n, 0.5)
        } else {
            DMatrix::zeros(n, n)
        };
        let start_cov = &root * root.transpose();
        let mom = policy.moments(&start, &start_cov).unwrap();
        let count = 4000;
        let mut sampler = rng(seed ^ 0x5eed);
        let demos: Vec<_> = (0..count)
            .map(|_| {
                let s0 = &start + &root * gaussian_vector(&mut sampler, n, 1.0);
                policy.sample(&s0, &mut sampler).unwrap()
            })
            .collect();
        let d = n + m;
        let mut worst: f64 = 0.0;
        for t in 0..=horizon {
            // Samples of the compared quantity: x_t for t < T, s_T at T.
            let samples: Vec<DVector<f64>> = demos
                .iter()
                .map(|dm| {
                    if t < horizon {
                        let mut x = DVector::zeros(d);
                        x.rows_mut(0, m).copy_from(&dm.actions().column(t));
                        x.rows_mut(m, n).copy_from(&dm.states().column(t));
                        x
                    } else {
                        dm.states().column(horizon).into_owned()
                    }
                })
                .collect();
            let (mean, second) = if t < horizon {
                (mom.x_mean[t].clone(), mom.x_second_moment(t).unwrap())
            } else {
                (
                    mom.final_mean.clone(),
                    &mom.final_cov + &mom.final_mean * mom.final_mean.transpose(),
                )
            };
            let dim = mean.len();
            // First moments and second moments, each within 5 standard errors.
            for i in 0..dim {
                let v: Vec<f64> = samples.iter().map(|x| x[i]).collect();
                worst = worst.max(z_score(&v, mean[i]));
                for j in 0..dim {
                    let v: Vec<f64> = samples.iter().map(|x| x[i] * x[j]).collect();
                    worst = worst.max(z_score(&v, second[(i, j)]));
                }
            }
        }
        assert!(
            worst < 5.0,
            "seed {seed} (gaussian start {gaussian_start}): worst z-score {worst}"
        );
    }
}

/// |sample mean - expected| / standard error (0 when the samples are constant and agree).
fn z_score(v: &[f64], expected: f64) -> f64 {
    let n = v.len() as f64;
    let mean = v.iter().sum::<f64>() / n;
    let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0);
    let se = (var / n).sqrt();
    let gap = (mean - expected).abs();
    if se < 1e-12 {
        if gap < 1e-9 * (1.0 + expected.abs()) {
            0.0
        } else {
            f64::INFINITY
        }
    } else {
        gap / se
    }
}
