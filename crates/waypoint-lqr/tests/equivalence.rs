//! With `M_w = 0` (any waypoints) or without waypoints (any `M_w`), the waypoint model is
//! ilqr-intent's: compared against ilqr-intent's own functions. The policy (gains,
//! feed-forward terms, covariances, `log pi`, `V`, `Q`), the forward moments, the
//! log-likelihood and sampled trajectories agree bitwise (`assert_eq!`: the same steps and
//! arithmetic in the same order); the `M` / `M_f` gradients, computed here by a different
//! aggregation (per timing group instead of ilqr-intent's goal-linear statistics), agree to
//! 1e-10 relative.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_base, random_demo, random_psd, random_waypoints, rng};
use ilqr_intent::{Demonstration, LqrModel, Policy};
use nalgebra::DMatrix;
use proptest::prelude::*;
use waypoint_lqr::{WaypointDemo, WaypointModel, WaypointPolicy, Waypoints};

/// Which of the two degenerate cases.
#[derive(Debug, Clone, Copy)]
enum Case {
    /// `M_w = 0` with random waypoints (also at `t = T`).
    ZeroCost,
    /// A random PSD `M_w` and no waypoints.
    NoWaypoints,
}

fn setup(
    seed: u64,
    n: usize,
    m: usize,
    case: Case,
) -> (LqrModel, WaypointModel, impl FnMut(usize) -> Waypoints) {
    let mut r = rng(seed);
    let base = random_base(&mut r, n, m);
    let mw = match case {
        Case::ZeroCost => DMatrix::zeros(n, n),
        Case::NoWaypoints => random_psd(&mut r, n, n, 0.1),
    };
    let model = WaypointModel::new(base.clone(), mw).unwrap();
    let mut r2 = rng(seed ^ 0x5eed);
    let waypoints = move |horizon: usize| match case {
        Case::ZeroCost => random_waypoints(&mut r2, n, horizon, 0.5),
        Case::NoWaypoints => Waypoints::none(horizon).unwrap(),
    };
    (base, model, waypoints)
}

fn check(seed: u64, n: usize, m: usize, horizon: usize, case: Case) -> Result<(), TestCaseError> {
    let (base, model, mut waypoints) = setup(seed, n, m, case);
    let mut r = rng(seed.wrapping_add(1));
    let goal = gaussian_vector(&mut r, n, 1.0);
    let wps = waypoints(horizon);
    let ours = WaypointPolicy::new(&model, &wps, &goal).unwrap();
    let theirs = Policy::new(&base, horizon, &goal).unwrap();
    let s = gaussian_vector(&mut r, n, 1.0);
    let a = gaussian_vector(&mut r, m, 1.0);
    for t in 0..horizon {
        prop_assert_eq!(ours.gain(t).unwrap(), theirs.gain(t).unwrap());
        prop_assert_eq!(
            ours.feed_forward(t).unwrap(),
            theirs.feed_forward(t).unwrap()
        );
        prop_assert_eq!(ours.covariance(t).unwrap(), theirs.covariance(t).unwrap());
        prop_assert_eq!(ours.mean(t, &s).unwrap(), theirs.mean(t, &s).unwrap());
        prop_assert_eq!(
            ours.log_prob(t, &s, &a).unwrap().to_bits(),
            theirs.log_prob(t, &s, &a).unwrap().to_bits()
        );
        prop_assert_eq!(
            ours.q_value(t, &s, &a).unwrap().to_bits(),
            theirs.q_value(t, &s, &a).unwrap().to_bits()
        );
    }
    for t in 0..=horizon {
        prop_assert_eq!(
            ours.value(t, &s).unwrap().to_bits(),
            theirs.value(t, &s).unwrap().to_bits()
        );
    }
    // Moments from a Gaussian start.
    let start_cov = random_psd(&mut r, n, n, 0.0) * 0.1;
    let mo = ours.moments(&s, &start_cov).unwrap();
    let mt = theirs.moments(&s, &start_cov).unwrap();
    prop_assert_eq!(&mo.x_mean, &mt.x_mean);
    prop_assert_eq!(&mo.x_cov, &mt.x_cov);
    prop_assert_eq!(&mo.final_mean, &mt.final_mean);
    prop_assert_eq!(&mo.final_cov, &mt.final_cov);
    // Sampling: the same draws give the same trajectories.
    let so: Vec<Demonstration> = ours
        .sample_many(&s, 3, seed)
        .unwrap()
        .into_iter()
        .map(|d| d.demo().clone())
        .collect();
    prop_assert_eq!(so, theirs.sample_many(&s, 3, seed).unwrap());
    // Likelihood and gradients over demonstrations of several horizons and timings.
    let demos: Vec<WaypointDemo> = (0..5)
        .map(|i| {
            let h = horizon + i % 3;
            let d = random_demo(&mut r, n, m, h);
            WaypointDemo::new(d.demo().clone(), waypoints(h)).unwrap()
        })
        .collect();
    let plain: Vec<Demonstration> = demos.iter().map(|d| d.demo().clone()).collect();
    prop_assert_eq!(
        waypoint_lqr::log_likelihood_many(&model, &demos)
            .unwrap()
            .to_bits(),
        ilqr_intent::log_likelihood_many(&base, &plain)
            .unwrap()
            .to_bits()
    );
    let go = waypoint_lqr::gradient(&model, &demos).unwrap();
    let gt = ilqr_intent::gradient(&base, &plain).unwrap();
    prop_assert_eq!(go.steps, gt.steps);
    let scale = 1.0 + gt.m.amax().max(gt.m_f.amax());
    prop_assert!((go.log_likelihood - gt.log_likelihood).abs() < 1e-10 * gt.log_likelihood.abs());
    prop_assert!(
        (&go.m - &gt.m).amax() < 1e-10 * scale,
        "M: {}",
        (&go.m - &gt.m).amax()
    );
    prop_assert!(
        (&go.m_f - &gt.m_f).amax() < 1e-10 * scale,
        "M_f: {}",
        (&go.m_f - &gt.m_f).amax()
    );
    if let Case::NoWaypoints = case {
        prop_assert_eq!(go.m_w, DMatrix::zeros(n, n));
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    #[test]
    fn zero_waypoint_cost_is_ilqr_intent_exactly(
        seed in any::<u64>(), n in 1usize..=6, m in 1usize..=3, horizon in 1usize..=10,
    ) {
        check(seed, n, m, horizon, Case::ZeroCost)?;
    }

    #[test]
    fn no_waypoints_is_ilqr_intent_exactly(
        seed in any::<u64>(), n in 1usize..=6, m in 1usize..=3, horizon in 1usize..=10,
    ) {
        check(seed, n, m, horizon, Case::NoWaypoints)?;
    }
}

/// A positive `M_w` with waypoints does change the policy (the comparison above is not
/// vacuous): the feed-forward terms before a waypoint and the gains differ.
#[test]
fn a_positive_waypoint_cost_changes_the_policy() {
    let (n, m, horizon) = (3, 2, 6);
    let mut r = rng(4);
    let base = random_base(&mut r, n, m);
    let model = WaypointModel::new(base.clone(), DMatrix::identity(n, n)).unwrap();
    let goal = gaussian_vector(&mut r, n, 1.0);
    let wps = Waypoints::new(horizon, vec![(3, gaussian_vector(&mut r, n, 1.0))]).unwrap();
    let ours = WaypointPolicy::new(&model, &wps, &goal).unwrap();
    let theirs = Policy::new(&base, horizon, &goal).unwrap();
    for t in 0..3 {
        assert!((ours.gain(t).unwrap() - theirs.gain(t).unwrap()).amax() > 1e-6);
        assert!((ours.feed_forward(t).unwrap() - theirs.feed_forward(t).unwrap()).amax() > 1e-6);
    }
    // After the waypoint the future is the same.
    for t in 3..horizon {
        assert_eq!(ours.gain(t).unwrap(), theirs.gain(t).unwrap());
        assert_eq!(
            ours.feed_forward(t).unwrap(),
            theirs.feed_forward(t).unwrap()
        );
    }
}
