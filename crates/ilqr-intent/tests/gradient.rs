//! The exact log-likelihood gradient against central finite differences (Richardson
//! extrapolated), for random PSD costs, dimensions (state 2-12, action 1-7) and horizons, on
//! trajectories that do not follow the dynamics (so the innovation corrections matter) and on
//! trajectories sampled from the policy.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{random_demo, random_model, random_symmetric, rng, with_costs};
use ilqr_intent::{Demonstration, LqrModel, Policy, gradient, log_likelihood_many};
use nalgebra::DMatrix;
use proptest::prelude::*;

fn ll(model: &LqrModel, m: &DMatrix<f64>, mf: &DMatrix<f64>, demos: &[Demonstration]) -> f64 {
    log_likelihood_many(&with_costs(model, m.clone(), mf.clone()), demos).unwrap()
}

/// Richardson-extrapolated central difference of `f(h)` at 0.
fn derivative(f: impl Fn(f64) -> f64, h: f64) -> f64 {
    let d1 = (f(h) - f(-h)) / (2.0 * h);
    let d2 = (f(h / 2.0) - f(-h / 2.0)) / h;
    (4.0 * d2 - d1) / 3.0
}

fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-8)
}

fn check(
    seed: u64,
    n: usize,
    m: usize,
    horizon: usize,
    sampled: bool,
) -> Result<(), TestCaseError> {
    let mut r = rng(seed);
    let model = random_model(&mut r, n, m);
    let demos: Vec<Demonstration> = if sampled {
        let goal = common::gaussian_vector(&mut r, n, 1.0);
        let policy = Policy::new(&model, horizon, &goal).unwrap();
        policy
            .sample_many(&common::gaussian_vector(&mut r, n, 1.0), 3, seed)
            .unwrap()
    } else {
        (0..3)
            .map(|i| random_demo(&mut r, n, m, horizon + i))
            .collect()
    };
    let g = gradient(&model, &demos).unwrap();
    let base = log_likelihood_many(&model, &demos).unwrap();
    prop_assert!(relative(g.log_likelihood, base) < 1e-12);
    let (m0, f0) = (model.m().clone(), model.m_f().clone());
    // Steps small relative to the smallest eigenvalue of the action block (>= 0.5).
    let h = 1e-3;
    for _ in 0..3 {
        let e = random_symmetric(&mut r, n + m);
        let analytic = g.m.component_mul(&e).sum();
        let fd = derivative(|x| ll(&model, &(&m0 + &e * x), &f0, &demos), h);
        prop_assert!(
            relative(analytic, fd) < 1e-5,
            "dM: analytic {analytic} vs fd {fd} (rel {:e})",
            relative(analytic, fd)
        );
        // M_f directions keep M_f PSD: a PSD direction with a positive step from f0 + e.
        let ef = random_symmetric(&mut r, n);
        let ef = &ef * ef.transpose();
        let shifted = &f0 + &ef;
        let g2 = gradient(&with_costs(&model, m0.clone(), shifted.clone()), &demos).unwrap();
        let analytic = g2.m_f.component_mul(&ef).sum();
        let fd = derivative(|x| ll(&model, &m0, &(&shifted + &ef * x), &demos), h);
        prop_assert!(
            relative(analytic, fd) < 1e-5,
            "dM_f: analytic {analytic} vs fd {fd} (rel {:e})",
            relative(analytic, fd)
        );
    }
    // One coordinate of each: an off-diagonal symmetric pair counts twice.
    let (i, j) = (m.min(n + m - 1), 0);
    let mut e = DMatrix::zeros(n + m, n + m);
    e[(i, j)] = 1.0;
    e[(j, i)] = 1.0;
    let fd = derivative(|x| ll(&model, &(&m0 + &e * x), &f0, &demos), h);
    prop_assert!(
        relative(2.0 * g.m[(i, j)], fd) < 1e-5,
        "coordinate ({i},{j})"
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn gradient_matches_finite_differences_off_dynamics(
        seed in any::<u64>(), n in 2usize..=12, m in 1usize..=7, horizon in 1usize..=12,
    ) {
        check(seed, n, m, horizon, false)?;
    }

    #[test]
    fn gradient_matches_finite_differences_on_sampled_trajectories(
        seed in any::<u64>(), n in 2usize..=12, m in 1usize..=7, horizon in 1usize..=12,
    ) {
        check(seed, n, m, horizon, true)?;
    }
}
