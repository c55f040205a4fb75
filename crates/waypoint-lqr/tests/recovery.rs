//! Parameter recovery: trajectories sampled from a known (`M`, `M_f`, `M_w`) with waypoints
//! resampled from random paths are fitted back from a neutral start; the fitted model's
//! held-out log-likelihood is within 1% of the true model's, and ignoring the waypoints
//! (`M_w` fixed at 0) does measurably worse.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_base, random_psd, rng};
use ilqr_intent::{FitParams, LqrModel, Mask};
use nalgebra::DMatrix;
use waypoint_lqr::{
    PathTiming, WaypointDemo, WaypointFitSpec, WaypointModel, WaypointPolicy, Waypoints,
    log_likelihood_many,
};

const HORIZON: usize = 15;

/// Demonstrations from random starts and goals, each guided by 3 waypoints resampled (arc
/// length) from a random 4-point path between them.
fn sample(model: &WaypointModel, count: usize, seed: u64) -> Vec<WaypointDemo> {
    let n = model.state_dim();
    let mut r = rng(seed);
    (0..count)
        .map(|i| {
            let start = gaussian_vector(&mut r, n, 1.0);
            let goal = gaussian_vector(&mut r, n, 1.0);
            let mut path = vec![start.clone()];
            path.extend((0..2).map(|_| gaussian_vector(&mut r, n, 1.5)));
            path.push(goal.clone());
            let wps = Waypoints::resample(&path, HORIZON, 3, PathTiming::ArcLength).unwrap();
            let policy = WaypointPolicy::new(model, &wps, &goal).unwrap();
            policy
                .sample_many(&start, 1, seed * 1000 + i as u64)
                .unwrap()
                .remove(0)
        })
        .collect()
}

fn steps_of(demos: &[WaypointDemo]) -> f64 {
    demos.iter().map(WaypointDemo::horizon).sum::<usize>() as f64
}

/// 150 training demonstrations of 15 steps, 300 iterations at base step 1.0 (the default 0.2
/// needs about 1000 from this start). Over seeds 11-22 of the truth the ratio stayed below
/// 0.72% (release runs); this is seed 11.
#[test]
fn fitted_model_recovers_held_out_likelihood_within_one_percent() {
    let (n, m) = (4, 2);
    let mut r = rng(11);
    let base = random_base(&mut r, n, m);
    // Full-rank M_f and M_w: an optimum inside the PSD cone (on its boundary the projected
    // Adagrad of ilqr-intent converges much more slowly).
    let base = LqrModel::new(
        base.dynamics().clone(),
        base.m().clone(),
        random_psd(&mut r, n, n, 0.3),
    )
    .unwrap();
    let truth = WaypointModel::new(base, random_psd(&mut r, n, n, 0.3) * 2.0).unwrap();
    let train = sample(&truth, 150, 1);
    let test = sample(&truth, 60, 2);
    let mut m0 = DMatrix::zeros(n + m, n + m);
    for i in 0..m {
        m0[(i, i)] = 1.0;
    }
    let start = WaypointModel::new(
        LqrModel::new(truth.dynamics().clone(), m0, DMatrix::identity(n, n)).unwrap(),
        DMatrix::identity(n, n) * 0.1,
    )
    .unwrap();
    let params = FitParams {
        iterations: 300,
        learning_rate: 1.0,
        ..FitParams::default()
    }
    .validate()
    .unwrap();
    let spec = WaypointFitSpec::new(
        start.clone(),
        Mask::full(n + m),
        Mask::full(n),
        Mask::full(n),
    )
    .unwrap();
    let fitted = spec.fit(&params, &train).unwrap();
    // The same fit with M_w fixed at 0: the waypoints ignored (converged by 100 iterations:
    // 1000 change its held-out log-likelihood per step by 0.002 nats).
    let no_wp = WaypointModel::new(start.base().clone(), DMatrix::zeros(n, n)).unwrap();
    let blind_params = FitParams {
        iterations: 100,
        ..FitParams::default()
    }
    .validate()
    .unwrap();
    let blind = WaypointFitSpec::new(
        no_wp,
        Mask::full(n + m),
        Mask::full(n),
        Mask::from_fn(n, |_, _| false),
    )
    .unwrap()
    .fit(&blind_params, &train)
    .unwrap();
    assert_eq!(blind.model.m_w(), &DMatrix::zeros(n, n));
    let ll_true = log_likelihood_many(&truth, &test).unwrap();
    let ll_fit = log_likelihood_many(&fitted.model, &test).unwrap();
    let ll_start = log_likelihood_many(&start, &test).unwrap();
    let ll_blind = log_likelihood_many(&blind.model, &test).unwrap();
    let ratio = ll_fit / ll_true;
    let steps = steps_of(&test);
    eprintln!(
        "held-out log-likelihood: true {ll_true:.3}, fitted {ll_fit:.3}, start {ll_start:.3}, \
         M_w = 0 fit {ll_blind:.3}, ratio {ratio:.5}; per step: true {:.4}, fitted {:.4}, \
         M_w = 0 fit {:.4} nats; backoffs {}",
        ll_true / steps,
        ll_fit / steps,
        ll_blind / steps,
        fitted.backoffs,
    );
    eprintln!(
        "M_w eigenvalues: true {:?}, fitted {:?}",
        truth.m_w().clone().symmetric_eigenvalues().as_slice(),
        fitted
            .model
            .m_w()
            .clone()
            .symmetric_eigenvalues()
            .as_slice()
    );
    // The 1% ratio is only meaningful for a log-likelihood of fixed (negative) sign.
    assert!(ll_true < 0.0);
    assert!((ratio - 1.0).abs() < 0.01, "ratio {ratio}");
    // Neither the start nor the waypoint-blind fit is close, so the check is not vacuous.
    assert!((ll_start / ll_true - 1.0).abs() > 0.05);
    assert!(
        ll_blind < ll_fit - 0.05 * ll_true.abs(),
        "blind {ll_blind} vs fitted {ll_fit}"
    );
    // The reported training log-likelihood is the returned model's.
    let ll_train = log_likelihood_many(&fitted.model, &train).unwrap();
    assert!((ll_train - fitted.log_likelihood).abs() < 1e-9 * ll_train.abs());
}
