//! The fit's options: L1 produces exact zeros, `fit_many` equals sequential fits in order,
//! iterates leaving the domain are backed off, and the check horizon guards prediction.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_model, rng};
use ilqr_intent::{Demonstration, FitParams, FitSpec, LqrModel, Mask, Policy, QuadraticPass};
use nalgebra::DMatrix;

fn sample(model: &LqrModel, count: usize, horizon: usize, seed: u64) -> Vec<Demonstration> {
    let n = model.state_dim();
    let mut r = rng(seed);
    (0..count)
        .map(|i| {
            let goal = gaussian_vector(&mut r, n, 1.0);
            let start = gaussian_vector(&mut r, n, 1.0);
            Policy::new(model, horizon, &goal)
                .unwrap()
                .sample_many(&start, 1, seed ^ (i as u64 + 1))
                .unwrap()
                .remove(0)
        })
        .collect()
}

fn neutral_spec(truth: &LqrModel) -> FitSpec {
    let (n, m) = (truth.state_dim(), truth.action_dim());
    let mut m0 = DMatrix::zeros(n + m, n + m);
    for i in 0..m {
        m0[(i, i)] = 1.0;
    }
    let start = LqrModel::new(truth.dynamics().clone(), m0, DMatrix::identity(n, n)).unwrap();
    FitSpec::new(start, Mask::full(n + m), Mask::full(n)).unwrap()
}

/// Free upper-triangle entries of the fitted `M` and `M_f` that are exactly zero.
fn exact_zeros(spec: &FitSpec, model: &LqrModel) -> usize {
    let zm = spec
        .mask_m()
        .upper_entries()
        .into_iter()
        .filter(|&(i, j)| model.m()[(i, j)] == 0.0)
        .count();
    let zf = spec
        .mask_f()
        .upper_entries()
        .into_iter()
        .filter(|&(i, j)| model.m_f()[(i, j)] == 0.0)
        .count();
    zm + zf
}

#[test]
fn l1_sets_entries_exactly_to_zero() {
    let truth = random_model(&mut rng(31), 4, 2);
    let demos = sample(&truth, 60, 10, 5);
    let spec = neutral_spec(&truth);
    let fit = |l1: f64| {
        FitParams {
            l1,
            iterations: 150,
            ..FitParams::default()
        }
        .validate()
        .unwrap()
        .fit(&spec, &demos)
        .unwrap()
    };
    let (plain, sparse) = (fit(0.0), fit(0.05));
    let (z0, z1) = (
        exact_zeros(&spec, &plain.model),
        exact_zeros(&spec, &sparse.model),
    );
    eprintln!("exact zeros: l1 = 0: {z0}, l1 = 0.05: {z1}");
    assert_eq!(z0, 0);
    assert!(z1 >= 3, "only {z1} exact zeros");
    // The penalised objective is what the trace records: its minimum is above the
    // unpenalised one, and the sparse model fits the data less well.
    let min = |t: &[f64]| t.iter().copied().fold(f64::INFINITY, f64::min);
    assert!(min(&sparse.trace) > min(&plain.trace));
    assert!(sparse.log_likelihood < plain.log_likelihood);
}

#[test]
fn fit_many_equals_sequential_fits_in_order() {
    let params = FitParams {
        iterations: 60,
        ..FitParams::default()
    }
    .validate()
    .unwrap();
    let jobs: Vec<(FitSpec, Vec<Demonstration>)> = (0..4)
        .map(|i| {
            let truth = random_model(&mut rng(40 + i), 3 + i as usize % 2, 2);
            (neutral_spec(&truth), sample(&truth, 20, 8 + i as usize, i))
        })
        .collect();
    let parallel = params.fit_many(&jobs).unwrap();
    let sequential: Vec<_> = jobs
        .iter()
        .map(|(spec, demos)| params.fit(spec, demos).unwrap())
        .collect();
    assert_eq!(parallel, sequential);
    // In order: each result has its own job's dimensions and step count.
    for ((spec, demos), fitted) in jobs.iter().zip(&parallel) {
        assert_eq!(fitted.model.state_dim(), spec.initial().state_dim());
        assert_eq!(
            fitted.steps,
            demos.iter().map(Demonstration::horizon).sum::<usize>()
        );
    }
}

#[test]
fn iterates_leaving_the_domain_are_backed_off() {
    let truth = random_model(&mut rng(11), 4, 2);
    let demos = sample(&truth, 40, 15, 1);
    let spec = neutral_spec(&truth);
    let fitted = FitParams {
        learning_rate: 20.0,
        iterations: 100,
        ..FitParams::default()
    }
    .validate()
    .unwrap()
    .fit(&spec, &demos)
    .unwrap();
    eprintln!("backoffs: {}", fitted.backoffs);
    assert!(fitted.backoffs > 0);
    assert!(fitted.trace.iter().all(|x| x.is_finite()));
    assert!(fitted.log_likelihood.is_finite());
    QuadraticPass::new(&fitted.model, 15).unwrap();
}

#[test]
fn check_horizon_keeps_every_iterate_valid_that_far() {
    let truth = random_model(&mut rng(11), 4, 2);
    let demos = sample(&truth, 40, 15, 1);
    let spec = neutral_spec(&truth);
    let fitted = FitParams {
        learning_rate: 20.0,
        iterations: 100,
        check_horizon: Some(200),
        ..FitParams::default()
    }
    .validate()
    .unwrap()
    .fit(&spec, &demos)
    .unwrap();
    // The returned (best) iterate was evaluated with a 200-step pass.
    QuadraticPass::new(&fitted.model, 200).unwrap();
    assert!(
        FitParams {
            check_horizon: Some(0),
            ..FitParams::default()
        }
        .validate()
        .is_err()
    );
}
