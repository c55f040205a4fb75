//! Bad input gives typed errors naming what is wrong, never a panic: dimension mismatches,
//! non-finite, non-symmetric or indefinite matrices, empty demonstration sets, times out of
//! range, horizons that disagree, infeasible models, corrupted serialised data; and the
//! n-joint arm is ilqr-intent's hand model at 3 joints.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_demo, random_model, rng};
use ilqr_intent::{Demonstration, Dynamics, FitParams, LqrModel, Mask, hand};
use nalgebra::{DMatrix, DVector};
use waypoint_lqr::{
    Error, WaypointDemo, WaypointFitSpec, WaypointModel, WaypointPolicy, Waypoints, arm, gradient,
    log_likelihood_many,
};

fn lqr(e: &Error) -> &ilqr_intent::Error {
    match e {
        Error::Lqr(inner) => inner,
        other @ Error::WaypointTime { .. } => {
            panic!("expected an ilqr-intent kind of error, got {other}")
        }
    }
}

#[test]
fn bad_waypoint_cost_matrices() {
    let model = random_model(&mut rng(1), 3, 2);
    let base = model.base().clone();
    let e = WaypointModel::new(base.clone(), DMatrix::zeros(2, 3)).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::Shape { what, .. } if what == "M_w"),
        "{e}"
    );
    let mut nan = DMatrix::identity(3, 3);
    nan[(1, 2)] = f64::NAN;
    let e = WaypointModel::new(base.clone(), nan).unwrap_err();
    assert!(
        matches!(
            lqr(&e),
            ilqr_intent::Error::NonFinite { row: 1, col: 2, .. }
        ),
        "{e}"
    );
    let mut asym = DMatrix::identity(3, 3);
    asym[(0, 1)] = 0.5;
    let e = WaypointModel::new(base.clone(), asym).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::NotSymmetric { .. }),
        "{e}"
    );
    let e = WaypointModel::new(base, -DMatrix::identity(3, 3)).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::NotPositiveDefinite { .. }),
        "{e}"
    );
}

#[test]
fn demonstrations_that_do_not_fit_their_waypoints_or_the_model() {
    let mut r = rng(2);
    let model = random_model(&mut r, 3, 2);
    let d = random_demo(&mut r, 3, 2, 6);
    // Waypoints of another horizon, or targets of another length.
    let e = WaypointDemo::new(d.demo().clone(), Waypoints::none(5).unwrap()).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::Horizon { horizon: 5, .. }),
        "{e}"
    );
    let wrong = Waypoints::new(6, vec![(2, DVector::zeros(4))]).unwrap();
    let e = WaypointDemo::new(d.demo().clone(), wrong).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Shape { .. }), "{e}");
    // Empty sets.
    for e in [
        log_likelihood_many(&model, &[]).unwrap_err(),
        gradient(&model, &[]).unwrap_err(),
    ] {
        assert!(matches!(lqr(&e), ilqr_intent::Error::Empty { .. }), "{e}");
    }
    let (mm, mf, mw) = (
        Mask::full(5),
        Mask::full(3),
        Mask::principal(3, &[0]).unwrap(),
    );
    let spec = WaypointFitSpec::new(model.clone(), mm.clone(), mf.clone(), mw.clone()).unwrap();
    let params = FitParams::default().validate().unwrap();
    let e = spec.fit(&params, &[]).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Empty { .. }), "{e}");
    // A demonstration of another state dimension, named by its index.
    let other = random_demo(&mut r, 4, 2, 6);
    let e = log_likelihood_many(&model, &[d.clone(), other.clone()]).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::Shape { what, .. } if what.contains("demonstration 1")),
        "{e}"
    );
    let e = spec.fit(&params, &[d, other]).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Shape { .. }), "{e}");
    // Masks of the wrong size.
    let e = WaypointFitSpec::new(model, mm, mf, Mask::full(4)).unwrap_err();
    assert!(
        matches!(
            lqr(&e),
            ilqr_intent::Error::InvalidParameter { name: "mask_w", .. }
        ),
        "{e}"
    );
}

#[test]
fn policy_inputs_are_checked() {
    let mut r = rng(3);
    let model = random_model(&mut r, 3, 2);
    let wps = Waypoints::new(4, vec![(2, gaussian_vector(&mut r, 3, 1.0))]).unwrap();
    let goal = gaussian_vector(&mut r, 3, 1.0);
    let e = WaypointPolicy::new(&model, &wps, &DVector::zeros(2)).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::Shape { what, .. } if what == "goal"),
        "{e}"
    );
    let e = WaypointPolicy::new(&model, &wps, &DVector::from_element(3, f64::NAN)).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::NonFinite { .. }),
        "{e}"
    );
    let short = Waypoints::new(4, vec![(2, DVector::zeros(2))]).unwrap();
    let e = WaypointPolicy::new(&model, &short, &goal).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Shape { .. }), "{e}");
    let policy = WaypointPolicy::new(&model, &wps, &goal).unwrap();
    let s = gaussian_vector(&mut r, 3, 1.0);
    let a = gaussian_vector(&mut r, 2, 1.0);
    let e = policy.gain(4).unwrap_err();
    assert!(
        matches!(
            lqr(&e),
            ilqr_intent::Error::Index {
                index: 4,
                len: 4,
                ..
            }
        ),
        "{e}"
    );
    assert!(policy.value(4, &s).is_ok());
    let e = policy.value(5, &s).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Index { .. }), "{e}");
    let e = policy.log_prob(0, &s, &DVector::zeros(3)).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::Shape { what, .. } if what == "action"),
        "{e}"
    );
    let e = policy.q_value(0, &DVector::zeros(2), &a).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::Shape { what, .. } if what == "state"),
        "{e}"
    );
    let e = policy.moments(&s, &(-DMatrix::identity(3, 3))).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::NotPositiveDefinite { .. }),
        "{e}"
    );
    let e = policy.sample_many(&DVector::zeros(4), 1, 0).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Shape { .. }), "{e}");
    let e = model.waypoint_cost(&s, &DVector::zeros(1)).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Shape { .. }), "{e}");
}

/// An indefinite state cost makes `C_aa` fail at a later step: reported with the step, not a
/// panic or NaN, by the pass, the likelihood and the gradient.
#[test]
fn infeasible_models_report_the_failing_step() {
    let one = |x: f64| DMatrix::from_element(1, 1, x);
    let dynm = Dynamics::new(one(1.0), one(2.0), one(0.0)).unwrap();
    let mut m = DMatrix::zeros(2, 2);
    m[(0, 0)] = 0.1;
    m[(1, 1)] = -3.0;
    let model = WaypointModel::new(LqrModel::new(dynm, m, one(0.0)).unwrap(), one(0.0)).unwrap();
    let wps = Waypoints::none(5).unwrap();
    let e = WaypointPolicy::new(&model, &wps, &one(0.0).column(0).into_owned()).unwrap_err();
    assert!(
        matches!(lqr(&e), ilqr_intent::Error::NotPositiveDefinite { what, .. } if what.contains("steps to go")),
        "{e}"
    );
    let demo = WaypointDemo::new(
        Demonstration::new(
            DMatrix::zeros(1, 6),
            DMatrix::zeros(1, 5),
            DVector::zeros(1),
        )
        .unwrap(),
        wps,
    )
    .unwrap();
    for e in [
        log_likelihood_many(&model, std::slice::from_ref(&demo)).unwrap_err(),
        gradient(&model, &[demo]).unwrap_err(),
    ] {
        assert!(
            matches!(lqr(&e), ilqr_intent::Error::NotPositiveDefinite { .. }),
            "{e}"
        );
    }
}

#[test]
fn arm_parameters_are_checked_and_three_joints_are_the_hand_model() {
    for e in [
        arm::dynamics(0, 0.1, 0.0).unwrap_err(),
        arm::dynamics(2, 0.0, 0.0).unwrap_err(),
        arm::dynamics(2, 0.1, -1.0).unwrap_err(),
        arm::initial_model(2, f64::NAN, 0.0).unwrap_err(),
    ] {
        assert!(
            matches!(lqr(&e), ilqr_intent::Error::InvalidParameter { .. }),
            "{e}"
        );
    }
    let e = arm::state(&DVector::zeros(2), &DVector::zeros(3), &DVector::zeros(2)).unwrap_err();
    assert!(matches!(lqr(&e), ilqr_intent::Error::Shape { .. }), "{e}");
    assert_eq!(
        arm::dynamics(3, 0.1, 0.02).unwrap(),
        hand::dynamics(0.1, 0.02).unwrap()
    );
    let (mm, mf, mw) = arm::masks(3);
    let (hm, hf) = hand::masks();
    assert_eq!((&mm, &mf), (&hm, &hf));
    assert_eq!(mw, hf);
    let init = arm::initial_model(3, 0.1, 0.0).unwrap();
    assert_eq!(init.base(), &hand::initial_model(0.1, 0.0).unwrap());
    let q = DVector::from_vec(vec![0.1, 0.2, 0.3]);
    assert_eq!(
        arm::state(&q, &DVector::zeros(3), &DVector::zeros(3)).unwrap(),
        hand::state([0.1, 0.2, 0.3], [0.0; 3], [0.0; 3])
    );
    assert_eq!(arm::goal(&q), hand::goal([0.1, 0.2, 0.3]));
    // The WAM: 22-dim state, 7-dim action, exact bookkeeping.
    let wam = arm::dynamics(arm::WAM_JOINTS, 0.05, 0.0).unwrap();
    assert_eq!((wam.state_dim(), wam.action_dim()), (22, 7));
    let mut r = rng(5);
    let s = arm::state(
        &gaussian_vector(&mut r, 7, 1.0),
        &gaussian_vector(&mut r, 7, 1.0),
        &gaussian_vector(&mut r, 7, 1.0),
    )
    .unwrap();
    let a = gaussian_vector(&mut r, 7, 1.0);
    let next = wam.a() * &s + wam.b() * &a;
    for i in 0..7 {
        assert!((next[i] - (s[i] + 0.05 * a[i])).abs() < 1e-12);
        assert!((next[7 + i] - a[i]).abs() < 1e-12);
        assert!((next[14 + i] - (a[i] - s[7 + i]) / 0.05).abs() < 1e-9);
    }
    assert!((next[21] - 1.0).abs() < 1e-15);
}

/// Serialised models, demonstrations and fit specs are validated when read back.
#[test]
fn deserialisation_revalidates() {
    let mut r = rng(6);
    let model = random_model(&mut r, 3, 2);
    // Exact round trips through postcard (binary); corrupted data through JSON.
    let bytes = postcard::to_stdvec(&model).unwrap();
    assert_eq!(
        postcard::from_bytes::<WaypointModel>(&bytes).unwrap(),
        model
    );
    let json = serde_json::to_string(&model).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&json).unwrap();
    // Make M_w indefinite: a negative first diagonal entry (nalgebra serialises a matrix as
    // [column-major data, rows, columns]).
    value["m_w"][0][0] = serde_json::json!(-5.0);
    let err = serde_json::from_value::<WaypointModel>(value)
        .unwrap_err()
        .to_string();
    assert!(err.contains("M_w"), "{err}");
    let demo = random_demo(&mut r, 3, 2, 4);
    let bytes = postcard::to_stdvec(&demo).unwrap();
    assert_eq!(postcard::from_bytes::<WaypointDemo>(&bytes).unwrap(), demo);
    let spec = WaypointFitSpec::new(model, Mask::full(5), Mask::full(3), Mask::full(3)).unwrap();
    let bytes = postcard::to_stdvec(&spec).unwrap();
    assert_eq!(
        postcard::from_bytes::<WaypointFitSpec>(&bytes).unwrap(),
        spec
    );
    let json = serde_json::to_string(&spec).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&json).unwrap();
    value["mask_w"] = serde_json::to_value(Mask::full(4)).unwrap();
    let err = serde_json::from_value::<WaypointFitSpec>(value)
        .unwrap_err()
        .to_string();
    assert!(err.contains("mask_w"), "{err}");
}
