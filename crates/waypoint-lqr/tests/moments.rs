//! Sampled trajectories against the propagated moments (seeded Monte Carlo): every component
//! of the empirical mean and variance of `x_t = [a_t; s_t]` and of `s_T` lies within 5
//! standard errors of the propagated mean and variance, for a model with waypoints.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_model, rng};
use nalgebra::{DMatrix, DVector};
use waypoint_lqr::{WaypointPolicy, Waypoints};

/// Checks component means and variances of `samples` (rows: draws) against `mean`, `cov`;
/// returns the largest deviation in standard errors.
fn deviation(samples: &[DVector<f64>], mean: &DVector<f64>, cov: &DMatrix<f64>) -> f64 {
    let count = samples.len() as f64;
    let mut worst: f64 = 0.0;
    for i in 0..mean.len() {
        let var = cov[(i, i)];
        let emp_mean = samples.iter().map(|x| x[i]).sum::<f64>() / count;
        let emp_var = samples
            .iter()
            .map(|x| (x[i] - mean[i]).powi(2))
            .sum::<f64>()
            / count;
        if var < 1e-12 {
            // A deterministic component (e.g. the first state): exact up to rounding.
            assert!((emp_mean - mean[i]).abs() < 1e-9 * (1.0 + mean[i].abs()));
            continue;
        }
        // Standard errors of a Gaussian's mean and (known-mean) variance.
        worst = worst.max((emp_mean - mean[i]).abs() / (var / count).sqrt());
        worst = worst.max((emp_var - var).abs() / (var * (2.0 / count).sqrt()));
    }
    worst
}

#[test]
fn sampled_moments_match_propagated_moments() {
    let count = 4000;
    for (seed, n, m, horizon) in [(1, 3, 2, 8), (2, 5, 1, 6), (3, 4, 3, 10)] {
        let mut r = rng(seed);
        let model = random_model(&mut r, n, m);
        let wps = Waypoints::new(
            horizon,
            vec![
                (2, gaussian_vector(&mut r, n, 1.0)),
                (horizon / 2 + 1, gaussian_vector(&mut r, n, 1.0)),
                (horizon, gaussian_vector(&mut r, n, 1.0)),
            ],
        )
        .unwrap();
        let goal = gaussian_vector(&mut r, n, 1.0);
        let start = gaussian_vector(&mut r, n, 1.0);
        let policy = WaypointPolicy::new(&model, &wps, &goal).unwrap();
        let moments = policy.moments(&start, &DMatrix::zeros(n, n)).unwrap();
        let draws = policy.sample_many(&start, count, seed).unwrap();
        let mut worst: f64 = 0.0;
        for t in 0..horizon {
            let xs: Vec<DVector<f64>> = draws
                .iter()
                .map(|d| {
                    let mut x = DVector::zeros(n + m);
                    x.rows_mut(0, m).copy_from(&d.actions().column(t));
                    x.rows_mut(m, n).copy_from(&d.states().column(t));
                    x
                })
                .collect();
            worst = worst.max(deviation(&xs, &moments.x_mean[t], &moments.x_cov[t]));
        }
        let finals: Vec<DVector<f64>> = draws
            .iter()
            .map(|d| d.states().column(horizon).into_owned())
            .collect();
        worst = worst.max(deviation(&finals, &moments.final_mean, &moments.final_cov));
        eprintln!("n {n}, m {m}, T {horizon}: largest deviation {worst:.2} standard errors");
        assert!(worst < 5.0, "deviation {worst} standard errors");
        // The samples carry the policy's waypoints and goal.
        assert!(
            draws
                .iter()
                .all(|d| d.waypoints() == &wps && d.goal() == &goal)
        );
    }
}

#[test]
fn sampling_is_seeded() {
    let mut r = rng(7);
    let model = random_model(&mut r, 3, 2);
    let wps = Waypoints::new(5, vec![(3, gaussian_vector(&mut r, 3, 1.0))]).unwrap();
    let goal = gaussian_vector(&mut r, 3, 1.0);
    let start = gaussian_vector(&mut r, 3, 1.0);
    let policy = WaypointPolicy::new(&model, &wps, &goal).unwrap();
    let a = policy.sample_many(&start, 4, 11).unwrap();
    assert_eq!(a, policy.sample_many(&start, 4, 11).unwrap());
    assert_ne!(a, policy.sample_many(&start, 4, 12).unwrap());
}
