//! Parameter recovery: trajectories sampled from a known (`M`, `M_f`) are fitted back from a
//! neutral start; the fitted model's held-out log-likelihood is within 1% of the true model's.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_model, rng};
use ilqr_intent::{
    Demonstration, FitParams, FitSpec, LqrModel, Mask, Policy, hand, log_likelihood_many,
};
use nalgebra::DMatrix;

fn sample(model: &LqrModel, count: usize, horizon: usize, seed: u64) -> Vec<Demonstration> {
    let n = model.state_dim();
    let mut r = rng(seed);
    (0..count)
        .map(|i| {
            let goal = gaussian_vector(&mut r, n, 1.0);
            let start = gaussian_vector(&mut r, n, 1.0);
            let policy = Policy::new(model, horizon, &goal).unwrap();
            policy
                .sample_many(&start, 1, seed ^ (i as u64 + 1))
                .unwrap()
                .remove(0)
        })
        .collect()
}

fn steps_of(demos: &[Demonstration]) -> f64 {
    demos.iter().map(Demonstration::horizon).sum::<usize>() as f64
}

#[test]
fn fitted_model_recovers_held_out_likelihood_within_one_percent() {
    let (n, m) = (4, 2);
    let truth = random_model(&mut rng(11), n, m);
    let train = sample(&truth, 200, 15, 1);
    let test = sample(&truth, 100, 15, 2);
    let mut m0 = DMatrix::zeros(n + m, n + m);
    for i in 0..m {
        m0[(i, i)] = 1.0;
    }
    let start = LqrModel::new(truth.dynamics().clone(), m0, DMatrix::identity(n, n)).unwrap();
    let spec = FitSpec::new(start.clone(), Mask::full(n + m), Mask::full(n)).unwrap();
    let params = FitParams {
        iterations: 400,
        ..FitParams::default()
    }
    .validate()
    .unwrap();
    let fitted = params.fit(&spec, &train).unwrap();
    let ll_true = log_likelihood_many(&truth, &test).unwrap();
    let ll_fit = log_likelihood_many(&fitted.model, &test).unwrap();
    let ll_start = log_likelihood_many(&start, &test).unwrap();
    let ratio = ll_fit / ll_true;
    let steps = steps_of(&test);
    eprintln!(
        "held-out log-likelihood: true {ll_true:.3}, fitted {ll_fit:.3}, start {ll_start:.3}, ratio {ratio:.5}; \
         per step: true {:.4}, fitted {:.4} nats",
        ll_true / steps,
        ll_fit / steps
    );
    // The 1% ratio is only meaningful for a log-likelihood of fixed (negative) sign.
    assert!(ll_true < 0.0);
    assert!((ratio - 1.0).abs() < 0.01, "ratio {ratio}");
    // The start is far off, so the check is not vacuous.
    assert!((ll_start / ll_true - 1.0).abs() > 0.05);
}

#[test]
fn hand_model_with_thesis_masks_recovers_held_out_likelihood() {
    let dt = 0.1;
    let base = hand::initial_model(dt, 0.0).unwrap();
    let (mask_m, mask_f) = hand::masks();
    // A known cost: action effort, velocity / acceleration damping, a cross term, and a goal
    // pull on position.
    let mut mtrue = DMatrix::zeros(13, 13);
    for i in 0..3 {
        mtrue[(i, i)] = 2.0;
        mtrue[(6 + i, 6 + i)] = 0.5;
        mtrue[(9 + i, 9 + i)] = 0.05;
        mtrue[(i, 6 + i)] = 0.3;
        mtrue[(6 + i, i)] = 0.3;
    }
    let mut mftrue = DMatrix::zeros(10, 10);
    for i in 0..3 {
        mftrue[(i, i)] = 10.0;
    }
    let truth = LqrModel::new(base.dynamics().clone(), mtrue, mftrue).unwrap();
    let sample_hand = |count: usize, seed: u64| -> Vec<Demonstration> {
        let mut r = rng(seed);
        (0..count)
            .map(|i| {
                let target = [
                    common::normal(&mut r),
                    common::normal(&mut r),
                    common::normal(&mut r),
                ];
                let start = hand::state(
                    [common::normal(&mut r), common::normal(&mut r), 0.0],
                    [0.0; 3],
                    [0.0; 3],
                );
                let goal = hand::goal(target);
                let policy = Policy::new(&truth, 20, &goal).unwrap();
                policy
                    .sample_many(&start, 1, seed * 1000 + i as u64)
                    .unwrap()
                    .remove(0)
            })
            .collect()
    };
    // 600 x 20 steps: the fit is converged by ~1600 iterations; what remains of the gap is
    // estimation error of the 61 free parameters (with 150 demonstrations the converged fit
    // sat at 0.89%, beating the true model on its training set by 24 nats).
    let train = sample_hand(600, 3);
    let test = sample_hand(60, 4);
    let spec = FitSpec::new(base.clone(), mask_m.clone(), mask_f.clone()).unwrap();
    let fitted = FitParams {
        iterations: 2000,
        ..FitParams::default()
    }
    .validate()
    .unwrap()
    .fit(&spec, &train)
    .unwrap();
    // Masked entries stay at zero.
    for i in 0..13 {
        for j in 0..13 {
            if !mask_m.is_free(i, j) {
                assert!(fitted.model.m()[(i, j)].abs() < 1e-9);
            }
        }
    }
    for i in 0..10 {
        for j in 0..10 {
            if !mask_f.is_free(i, j) {
                assert!(fitted.model.m_f()[(i, j)].abs() < 1e-9);
            }
        }
    }
    let ll_true = log_likelihood_many(&truth, &test).unwrap();
    let ll_fit = log_likelihood_many(&fitted.model, &test).unwrap();
    let ll_start = log_likelihood_many(&base, &test).unwrap();
    let ratio = ll_fit / ll_true;
    let steps = steps_of(&test);
    eprintln!(
        "hand model held-out log-likelihood: true {ll_true:.3}, fitted {ll_fit:.3}, start {ll_start:.3}, ratio {ratio:.5}; \
         per step: true {:.4}, fitted {:.4} nats",
        ll_true / steps,
        ll_fit / steps
    );
    // The 1% ratio is only meaningful for a log-likelihood of fixed (negative) sign.
    assert!(ll_true < 0.0, "true held-out log-likelihood {ll_true}");
    assert!((ratio - 1.0).abs() < 0.01, "ratio {ratio}");
    assert!((ll_start / ll_true - 1.0).abs() > 0.05);
}

#[test]
fn minibatch_fit_is_seeded_and_improves_on_the_start() {
    let (n, m) = (4, 2);
    let truth = random_model(&mut rng(11), n, m);
    let train = sample(&truth, 120, 15, 1);
    let test = sample(&truth, 60, 15, 2);
    let mut m0 = DMatrix::zeros(n + m, n + m);
    for i in 0..m {
        m0[(i, i)] = 1.0;
    }
    let start = LqrModel::new(truth.dynamics().clone(), m0, DMatrix::identity(n, n)).unwrap();
    let spec = FitSpec::new(start.clone(), Mask::full(n + m), Mask::full(n)).unwrap();
    let params = FitParams {
        iterations: 300,
        batch_size: 30,
        seed: 9,
        ..FitParams::default()
    }
    .validate()
    .unwrap();
    let a = params.fit(&spec, &train).unwrap();
    let b = params.fit(&spec, &train).unwrap();
    assert_eq!(a, b);
    let ll_true = log_likelihood_many(&truth, &test).unwrap();
    let ll_fit = log_likelihood_many(&a.model, &test).unwrap();
    let ll_start = log_likelihood_many(&start, &test).unwrap();
    let steps = steps_of(&test);
    eprintln!(
        "minibatch: true {ll_true:.3}, fitted {ll_fit:.3}, start {ll_start:.3}; per step: true {:.4}, fitted {:.4} nats",
        ll_true / steps,
        ll_fit / steps
    );
    assert!(ll_true < 0.0);
    assert!((ll_fit / ll_true - 1.0).abs() < 0.5 * (ll_start / ll_true - 1.0).abs());
}
