//! Bad input gives typed errors, never a panic.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{random_model, rng};
use ilqr_intent::{
    AcceleratedAdagrad, Candidate, Definiteness, Demonstration, DistancePrior, Dynamics, Error,
    FitParams, FitSpec, FlatPrior, IntentionModel, LinearPass, LqrModel, Mask, Observation, Policy,
    Predictor, ProductPrior, QuadraticPass, average_step_distance, gradient, hand,
    log_likelihood_many, prefix_log_likelihood,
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

#[test]
fn prior_components_and_intention_dynamics_are_checked() {
    let mut r = rng(5);
    let model = random_model(&mut r, 3, 1);
    let demo = common::random_demo(&mut rng(6), 3, 1, 4);
    let obs = Observation::new(demo.states().clone(), demo.actions().clone()).unwrap();
    let im = |model: LqrModel| IntentionModel {
        model,
        avg_step_distance: 1.0,
    };
    let predictor = Predictor::new(vec![im(model.clone())], 10, vec![0]).unwrap();
    let c = Candidate {
        goal: DVector::zeros(3),
        intention: 0,
        duration: Some(6),
    };
    let far = DistancePrior::new(1.0, vec![0, 50]).unwrap();
    assert!(matches!(
        predictor.posterior(&obs, std::slice::from_ref(&c), &far, &[]),
        Err(Error::Index {
            index: 50,
            len: 3,
            ..
        })
    ));
    assert!(matches!(
        predictor.posterior(
            &obs,
            std::slice::from_ref(&c),
            &ProductPrior(FlatPrior, far),
            &[]
        ),
        Err(Error::Index { index: 50, .. })
    ));
    // Same dimensions, other dynamics: the omitted p(s'|s,a) would not cancel.
    let other = random_model(&mut r, 3, 1);
    assert!(matches!(
        Predictor::new(vec![im(model.clone()), im(other.clone())], 10, vec![0]),
        Err(Error::Mismatch { .. })
    ));
    // Other costs on the same dynamics are fine.
    let costs = common::with_costs(&model, other.m().clone(), other.m_f().clone());
    Predictor::new(vec![im(model), im(costs)], 10, vec![0]).unwrap();
}

#[test]
fn policy_and_pass_accessors_check_their_arguments() {
    let mut r = rng(8);
    let model = random_model(&mut r, 3, 2);
    let other = common::with_costs(
        &model,
        DMatrix::identity(5, 5) * 2.0,
        DMatrix::identity(3, 3),
    );
    let g = DVector::zeros(3);
    let policy = Policy::new(&model, 4, &g).unwrap();
    let (s, a) = (DVector::zeros(3), DVector::zeros(2));
    assert!(matches!(
        policy.gain(4),
        Err(Error::Index {
            index: 4,
            len: 4,
            ..
        })
    ));
    assert!(matches!(policy.feed_forward(9), Err(Error::Index { .. })));
    assert!(matches!(policy.covariance(4), Err(Error::Index { .. })));
    assert!(matches!(policy.mean(4, &s), Err(Error::Index { .. })));
    assert!(matches!(policy.mean(0, &a), Err(Error::Shape { .. })));
    assert!(matches!(
        policy.log_prob(0, &s, &s),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        policy.log_prob(4, &s, &a),
        Err(Error::Index { .. })
    ));
    assert!(matches!(
        policy.q_value(0, &a, &a),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(policy.value(5, &s), Err(Error::Index { .. })));
    assert!(policy.value(4, &s).unwrap().is_finite());
    assert!(matches!(policy.value(0, &a), Err(Error::Shape { .. })));
    let quad = QuadraticPass::new(&model, 4).unwrap();
    assert!(quad.gain(0).is_none() && quad.covariance(0).is_none());
    assert!(quad.gain(5).is_none() && quad.value_hessian(5).is_none());
    assert!(quad.gain(4).is_some() && quad.value_hessian(0).is_some());
    let lin = LinearPass::new(&model, &quad, &g).unwrap();
    assert!(lin.feed_forward(0).is_none() && lin.feed_forward(5).is_none());
    assert!(lin.value_gradient(5).is_none() && lin.value_constant(5).is_none());
    assert!(lin.feed_forward(1).is_some() && lin.value_constant(4).is_some());
    // A pass of another model.
    assert!(matches!(
        LinearPass::new(&other, &quad, &g),
        Err(Error::Mismatch { .. })
    ));
    assert!(matches!(
        Policy::with_pass(&other, &quad, 3, &g),
        Err(Error::Mismatch { .. })
    ));
    let small = random_model(&mut r, 2, 1);
    assert!(matches!(
        Policy::with_pass(&small, &quad, 3, &DVector::zeros(2)),
        Err(Error::Mismatch { .. })
    ));
    assert!(matches!(
        Policy::with_pass(&model, &quad, 5, &g),
        Err(Error::Horizon { horizon: 5, .. })
    ));
    // Costs and moments.
    assert!(matches!(model.stage_cost(&a, &a), Err(Error::Shape { .. })));
    assert!(matches!(model.final_cost(&s, &a), Err(Error::Shape { .. })));
    assert!(model.stage_cost(&s, &a).unwrap().abs() < 1e-15);
    assert!(matches!(
        policy.moments(&s, &-DMatrix::identity(3, 3)),
        Err(Error::NotPositiveDefinite {
            kind: Definiteness::SemiDefinite,
            ..
        })
    ));
    let mut asym = DMatrix::identity(3, 3);
    asym[(0, 1)] = 0.5;
    assert!(matches!(
        policy.moments(&s, &asym),
        Err(Error::NotSymmetric { .. })
    ));
    // Demonstration statistics.
    let demos = policy.sample_many(&s, 2, 1).unwrap();
    assert_eq!(demos[0].goal(), &g);
    assert!(matches!(
        average_step_distance(&demos, &[]),
        Err(Error::Empty { .. })
    ));
    assert!(matches!(
        average_step_distance(&demos, &[3]),
        Err(Error::Index { index: 3, .. })
    ));
}

#[test]
fn optimiser_is_validated() {
    let theta = [0.0, 1.0];
    assert!(matches!(
        AcceleratedAdagrad::new(&theta, f64::NAN, 0.5, 0.0),
        Err(Error::InvalidParameter { name: "rate", .. })
    ));
    assert!(matches!(
        AcceleratedAdagrad::new(&theta, 0.1, 1.0, 0.0),
        Err(Error::InvalidParameter {
            name: "momentum",
            ..
        })
    ));
    assert!(matches!(
        AcceleratedAdagrad::new(&theta, 0.1, 0.5, -1.0),
        Err(Error::InvalidParameter { name: "l1", .. })
    ));
    assert!(matches!(
        AcceleratedAdagrad::new(&[f64::INFINITY], 0.1, 0.5, 0.0),
        Err(Error::NonFinite { .. })
    ));
    let mut opt = AcceleratedAdagrad::new(&theta, 0.1, 0.5, 0.0).unwrap();
    let mut id = |_: &mut [f64]| {};
    assert!(matches!(
        opt.look_ahead(&[0.0], &mut id),
        Err(Error::Shape { .. })
    ));
    let mut x = theta.to_vec();
    assert!(matches!(
        opt.step(&mut x, &theta, &[1.0], &mut id),
        Err(Error::Shape { .. })
    ));
    assert!(matches!(
        opt.step(&mut x, &theta, &[1.0, f64::NAN], &mut id),
        Err(Error::NonFinite { .. })
    ));
    assert_eq!(x, theta);
    opt.step(&mut x, &theta, &[1.0, -1.0], &mut id).unwrap();
    assert!(x[0] < 0.0 && x[1] > 1.0);
    assert!(matches!(opt.reset_momentum(&[]), Err(Error::Shape { .. })));
}
