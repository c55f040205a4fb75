//! The exact gradients for `M`, `M_f` and `M_w` against central finite differences
//! (Richardson extrapolated), for random PSD costs, small random dimensions (state 2-6,
//! action 1-3), horizons and waypoint times (each demonstration its own, so several timing
//! groups and horizons are aggregated), on trajectories off the dynamics (the innovation
//! corrections matter) and on trajectories sampled from the policy.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{
    derivative, gaussian_vector, random_demo, random_model, random_symmetric, random_waypoints,
    relative, rng, with_costs,
};
use nalgebra::DMatrix;
use proptest::prelude::*;
use waypoint_lqr::{WaypointDemo, WaypointModel, WaypointPolicy, gradient, log_likelihood_many};

fn ll(
    model: &WaypointModel,
    m: &DMatrix<f64>,
    mf: &DMatrix<f64>,
    mw: &DMatrix<f64>,
    demos: &[WaypointDemo],
) -> f64 {
    log_likelihood_many(&with_costs(model, m, mf, mw), demos).unwrap()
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
    let demos: Vec<WaypointDemo> = if sampled {
        (0..3)
            .flat_map(|i| {
                let wps = random_waypoints(&mut r, n, horizon + i, 0.4);
                let goal = gaussian_vector(&mut r, n, 1.0);
                let start = gaussian_vector(&mut r, n, 1.0);
                let policy = WaypointPolicy::new(&model, &wps, &goal).unwrap();
                policy.sample_many(&start, 2, seed ^ i as u64).unwrap()
            })
            .collect()
    } else {
        (0..4)
            .map(|i| random_demo(&mut r, n, m, horizon + i % 3))
            .collect()
    };
    let g = gradient(&model, &demos).unwrap();
    // The same per-demonstration sums in the same order: bitwise equal.
    prop_assert_eq!(
        g.log_likelihood.to_bits(),
        log_likelihood_many(&model, &demos).unwrap().to_bits()
    );
    prop_assert_eq!(
        g.waypoints,
        demos.iter().map(|d| d.waypoints().len()).sum::<usize>()
    );
    let (m0, f0, w0) = (model.m().clone(), model.m_f().clone(), model.m_w().clone());
    // Steps small relative to the smallest eigenvalue of the action block (>= 0.5).
    let h = 1e-3;
    for _ in 0..2 {
        let e = random_symmetric(&mut r, n + m);
        let analytic = g.m.component_mul(&e).sum();
        let fd = derivative(|x| ll(&model, &(&m0 + &e * x), &f0, &w0, &demos), h);
        prop_assert!(
            relative(analytic, fd) < 1e-5,
            "dM: analytic {analytic} vs fd {fd}"
        );
        // PSD directions from a shifted PSD point keep M_f and M_w PSD for |x| < 1.
        let ef = random_symmetric(&mut r, n);
        let ef = &ef * ef.transpose();
        let shifted = &f0 + &ef;
        let g2 = gradient(&with_costs(&model, &m0, &shifted, &w0), &demos).unwrap();
        let analytic = g2.m_f.component_mul(&ef).sum();
        let fd = derivative(|x| ll(&model, &m0, &(&shifted + &ef * x), &w0, &demos), h);
        prop_assert!(
            relative(analytic, fd) < 1e-5,
            "dM_f: analytic {analytic} vs fd {fd}"
        );
        let ew = random_symmetric(&mut r, n);
        let ew = &ew * ew.transpose();
        let shifted = &w0 + &ew;
        let g3 = gradient(&with_costs(&model, &m0, &f0, &shifted), &demos).unwrap();
        let analytic = g3.m_w.component_mul(&ew).sum();
        let fd = derivative(|x| ll(&model, &m0, &f0, &(&shifted + &ew * x), &demos), h);
        prop_assert!(
            relative(analytic, fd) < 1e-5,
            "dM_w: analytic {analytic} vs fd {fd}"
        );
    }
    // One coordinate of M: an off-diagonal symmetric pair counts twice.
    let (i, j) = (m.min(n + m - 1), 0);
    let mut e = DMatrix::zeros(n + m, n + m);
    e[(i, j)] = 1.0;
    e[(j, i)] = 1.0;
    let fd = derivative(|x| ll(&model, &(&m0 + &e * x), &f0, &w0, &demos), h);
    prop_assert!(
        relative(2.0 * g.m[(i, j)], fd) < 1e-5,
        "coordinate ({i},{j})"
    );
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn gradients_match_finite_differences_off_dynamics(
        seed in any::<u64>(), n in 2usize..=6, m in 1usize..=3, horizon in 1usize..=8,
    ) {
        check(seed, n, m, horizon, false)?;
    }

    #[test]
    fn gradients_match_finite_differences_on_sampled_trajectories(
        seed in any::<u64>(), n in 2usize..=6, m in 1usize..=3, horizon in 1usize..=8,
    ) {
        check(seed, n, m, horizon, true)?;
    }
}

/// The `M_w` gradient vanishes exactly when no demonstration has a waypoint, and the
/// waypoint at the final time is covered (it enters the `k = 0` value function).
#[test]
fn m_w_gradient_is_zero_without_waypoints_and_nonzero_with_a_final_waypoint() {
    let mut r = rng(3);
    let (n, m, horizon) = (3, 2, 5);
    let model = random_model(&mut r, n, m);
    let mut demos: Vec<WaypointDemo> = (0..3)
        .map(|_| {
            let d = random_demo(&mut r, n, m, horizon);
            WaypointDemo::new(
                d.demo().clone(),
                waypoint_lqr::Waypoints::none(horizon).unwrap(),
            )
            .unwrap()
        })
        .collect();
    let g = gradient(&model, &demos).unwrap();
    assert_eq!(g.m_w, DMatrix::zeros(n, n));
    assert_eq!(g.waypoints, 0);
    let last =
        waypoint_lqr::Waypoints::new(horizon, vec![(horizon, gaussian_vector(&mut r, n, 1.0))])
            .unwrap();
    demos[0] = WaypointDemo::new(demos[0].demo().clone(), last).unwrap();
    let g = gradient(&model, &demos).unwrap();
    assert!(g.m_w.amax() > 1e-3);
    let ew = DMatrix::identity(n, n);
    let (m0, f0, w0) = (model.m().clone(), model.m_f().clone(), model.m_w().clone());
    let shifted = &w0 + &ew;
    let g3 = gradient(&with_costs(&model, &m0, &f0, &shifted), &demos).unwrap();
    let fd = derivative(
        |x| ll(&model, &m0, &f0, &(&shifted + &ew * x), &demos),
        1e-3,
    );
    assert!(relative(g3.m_w.trace(), fd) < 1e-6);
}
