//! Bad input gives typed errors, never a panic.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{random_model, rng};
use ilqr_intent::{
    Candidate, Demonstration, Dynamics, Error, FitParams, FitSpec, FlatPrior, IntentionModel,
    LqrModel, Mask, Observation, Policy, Predictor, gradient, hand, log_likelihood_many,
    prefix_log_likelihood,
};
use nalgebra::{DMatrix, DVector};

#[test]
fn non_finite_and_wrongly_sized_matrices() {
    let ok = || {
        (
            DMatrix::identity(2, 2),
            DMatrix::from_element(2, 1, 1.0),
            DMatrix::zeros(2, 2),
        )
    };
    let (a, b, s) = ok();
    let mut bad = a.clone();
    bad[(1, 0)] = f64::NAN;
    assert!(matches!(
        Dynamics::new(bad, b.clone(), s.clone()),
        Err(Error::NonFinite { row: 1, col: 0, .. })
    ));
    assert!(matches!(
        Dynamics::new(a.clone(), DMatrix::zeros(3, 1), s.clone()),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        Dynamics::new(a.clone(), b.clone(), DMatrix::identity(3, 3)),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        Dynamics::new(a.clone(), b.clone(), -DMatrix::identity(2, 2)),
        Err(Error::NotPositiveDefinite { .. })
    ));
    let dynm = Dynamics::new(a, b, s).unwrap();
    assert!(matches!(
        LqrModel::new(dynm.clone(), DMatrix::identity(2, 2), DMatrix::zeros(2, 2)),
        Err(Error::Shape { .. })
    ));
    let mut inf = DMatrix::identity(3, 3);
    inf[(2, 2)] = f64::INFINITY;
    assert!(matches!(
        LqrModel::new(dynm.clone(), inf, DMatrix::zeros(2, 2)),
        Err(Error::NonFinite { .. })
    ));
    let mut asym = DMatrix::identity(3, 3);
    asym[(0, 1)] = 1.0;
    assert!(matches!(
        LqrModel::new(dynm.clone(), asym, DMatrix::zeros(2, 2)),
        Err(Error::NotSymmetric { .. })
    ));
    // User-fixed action block not positive definite.
    let mut m = DMatrix::identity(3, 3);
    m[(0, 0)] = 0.0;
    assert!(matches!(
        LqrModel::new(dynm, m, DMatrix::zeros(2, 2)),
        Err(Error::NotPositiveDefinite { .. })
    ));
    assert!(matches!(
        Demonstration::new(
            DMatrix::zeros(2, 3),
            DMatrix::from_element(1, 2, f64::NAN),
            DVector::zeros(2)
        ),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        Demonstration::new(
            DMatrix::zeros(2, 2),
            DMatrix::zeros(1, 2),
            DVector::zeros(2)
        ),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        hand::dynamics(0.0, 0.0),
        Err(Error::InvalidParameter { name: "dt", .. })
    ));
}

#[test]
fn demonstrations_of_the_wrong_model_and_empty_sets() {
    let model = random_model(&mut rng(1), 3, 2);
    let other = common::random_demo(&mut rng(2), 4, 2, 5);
    assert!(matches!(
        log_likelihood_many(&model, std::slice::from_ref(&other)),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(gradient(&model, &[]), Err(Error::Empty { .. })));
    let spec = FitSpec::new(model.clone(), Mask::full(5), Mask::full(3)).unwrap();
    let params = FitParams::default().validate().unwrap();
    assert!(matches!(params.fit(&spec, &[]), Err(Error::Empty { .. })));
    assert!(matches!(
        params.fit(&spec, &[other]),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        FitSpec::new(model, Mask::full(4), Mask::full(3)),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        FitParams {
            momentum: 1.0,
            ..FitParams::default()
        }
        .validate(),
        Err(Error::InvalidParameter {
            name: "momentum",
            ..
        })
    ));
    assert!(matches!(
        FitParams {
            learning_rate: f64::NAN,
            ..FitParams::default()
        }
        .validate(),
        Err(Error::InvalidParameter { .. })
    ));
}

#[test]
fn horizons_shorter_than_the_observed_prefix() {
    let model = random_model(&mut rng(3), 3, 1);
    let demo = common::random_demo(&mut rng(4), 3, 1, 6);
    let g = DVector::zeros(3);
    assert!(matches!(
        prefix_log_likelihood(&model, demo.states(), demo.actions(), &g, 4),
        Err(Error::Horizon { horizon: 4, .. })
    ));
    assert!(matches!(
        Policy::new(&model, 0, &g),
        Err(Error::Horizon { .. })
    ));
    let predictor = Predictor::new(
        vec![IntentionModel {
            model,
            avg_step_distance: 1.0,
        }],
        10,
        vec![0],
    )
    .unwrap();
    let obs = Observation::new(demo.states().clone(), demo.actions().clone()).unwrap();
    let c = |d| Candidate {
        goal: g.clone(),
        intention: 0,
        duration: d,
    };
    assert!(matches!(
        predictor.posterior(&obs, &[c(Some(5))], &FlatPrior, &[]),
        Err(Error::Horizon { horizon: 5, .. })
    ));
    assert!(matches!(
        predictor.posterior(&obs, &[c(Some(11))], &FlatPrior, &[]),
        Err(Error::Horizon { .. })
    ));
    assert!(matches!(
        predictor.posterior(&obs, &[], &FlatPrior, &[]),
        Err(Error::Empty { .. })
    ));
    let wrong = Candidate {
        goal: g.clone(),
        intention: 3,
        duration: None,
    };
    assert!(matches!(
        predictor.posterior(&obs, &[wrong], &FlatPrior, &[]),
        Err(Error::Index { index: 3, .. })
    ));
    let nan_goal = Candidate {
        goal: DVector::from_element(3, f64::NAN),
        intention: 0,
        duration: None,
    };
    assert!(matches!(
        predictor.posterior(&obs, &[nan_goal], &FlatPrior, &[]),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        Predictor::new(vec![], 10, vec![0]),
        Err(Error::Empty { .. })
    ));
}

#[test]
fn hand_model_bookkeeping_is_exact() {
    let dt = 0.05;
    let positions: Vec<[f64; 3]> = (0..12)
        .map(|t| {
            let t = f64::from(t);
            [t.sin(), 0.5 * t, (0.3 * t).cos()]
        })
        .collect();
    let demo = hand::demonstration(&positions, dt, [1.0, 2.0, 3.0]).unwrap();
    let dynm = hand::dynamics(dt, 0.0).unwrap();
    for t in 0..demo.horizon() {
        let s = demo.states().column(t);
        let a = demo.actions().column(t);
        let next = dynm.a() * s + dynm.b() * a;
        assert!((next - demo.states().column(t + 1)).amax() < 1e-12);
        let sn = demo.states().column(t + 1);
        for i in 0..3 {
            assert!((sn[i] - positions[t + 1][i]).abs() < 1e-12, "position");
            assert!((sn[3 + i] - a[i]).abs() < 1e-12, "velocity");
            assert!(
                (sn[6 + i] - (a[i] - s[3 + i]) / dt).abs() < 1e-9,
                "acceleration"
            );
        }
        assert!((sn[9] - 1.0).abs() < 1e-15);
    }
    let (mm, mf) = hand::masks();
    assert!(!mm.is_free(0, 3) && mm.is_free(0, 6) && mm.is_free(12, 12) && !mm.is_free(4, 4));
    assert!(mf.is_free(0, 2) && !mf.is_free(0, 3) && !mf.is_free(9, 9));
}
