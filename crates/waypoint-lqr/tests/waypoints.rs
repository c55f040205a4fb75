//! Waypoint sequences: validation (typed errors for times out of range or not increasing,
//! mismatched or non-finite targets), resampling of discrete paths (times strictly increasing
//! inside the horizon, targets on the path, constant speed under arc-length timing, equal
//! segment durations under even timing), and serde round trips that re-validate.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, rng};
use nalgebra::DVector;
use proptest::prelude::*;
use waypoint_lqr::{Error, PathTiming, Waypoints};

fn v(x: &[f64]) -> DVector<f64> {
    DVector::from_column_slice(x)
}

#[test]
fn invalid_sequences_are_typed_errors() {
    let ok = Waypoints::new(5, vec![(1, v(&[0.0])), (5, v(&[1.0]))]).unwrap();
    assert_eq!(ok.times(), &[1, 5]);
    assert_eq!(ok.target_at(5), Some(&v(&[1.0])));
    assert_eq!(ok.target_at(3), None);
    let time_err = |r: waypoint_lqr::Result<Waypoints>| match r.unwrap_err() {
        Error::WaypointTime { index, time, .. } => (index, time),
        e @ Error::Lqr(_) => panic!("unexpected {e}"),
    };
    assert_eq!(time_err(Waypoints::new(5, vec![(0, v(&[0.0]))])), (0, 0));
    assert_eq!(time_err(Waypoints::new(5, vec![(6, v(&[0.0]))])), (0, 6));
    assert_eq!(
        time_err(Waypoints::new(5, vec![(2, v(&[0.0])), (2, v(&[0.0]))])),
        (1, 2)
    );
    assert_eq!(
        time_err(Waypoints::new(5, vec![(3, v(&[0.0])), (2, v(&[0.0]))])),
        (1, 2)
    );
    let e = Waypoints::new(5, vec![(1, v(&[0.0])), (2, v(&[0.0, 1.0]))]).unwrap_err();
    assert!(
        matches!(&e, Error::Lqr(ilqr_intent::Error::Shape { what, .. }) if what.contains("waypoint 1")),
        "{e}"
    );
    let e = Waypoints::new(5, vec![(1, v(&[f64::NAN]))]).unwrap_err();
    assert!(
        matches!(e, Error::Lqr(ilqr_intent::Error::NonFinite { .. })),
        "{e}"
    );
    let e = Waypoints::new(0, vec![]).unwrap_err();
    assert!(
        matches!(e, Error::Lqr(ilqr_intent::Error::Horizon { .. })),
        "{e}"
    );
    let e = Waypoints::none(0).unwrap_err();
    assert!(
        matches!(e, Error::Lqr(ilqr_intent::Error::Horizon { .. })),
        "{e}"
    );
}

#[test]
fn invalid_paths_are_typed_errors() {
    let e = Waypoints::resample(&[], 10, 2, PathTiming::ArcLength).unwrap_err();
    assert!(
        matches!(e, Error::Lqr(ilqr_intent::Error::Empty { .. })),
        "{e}"
    );
    let e = Waypoints::resample(
        &[v(&[0.0]), v(&[1.0, 2.0])],
        10,
        2,
        PathTiming::EvenSegments,
    )
    .unwrap_err();
    assert!(
        matches!(e, Error::Lqr(ilqr_intent::Error::Shape { .. })),
        "{e}"
    );
    let e = Waypoints::resample(
        &[v(&[0.0]), v(&[f64::INFINITY])],
        10,
        2,
        PathTiming::ArcLength,
    )
    .unwrap_err();
    assert!(
        matches!(e, Error::Lqr(ilqr_intent::Error::NonFinite { .. })),
        "{e}"
    );
    let e = Waypoints::resample(&[v(&[0.0]), v(&[1.0])], 4, 4, PathTiming::ArcLength).unwrap_err();
    assert!(
        matches!(
            e,
            Error::Lqr(ilqr_intent::Error::InvalidParameter { name: "count", .. })
        ),
        "{e}"
    );
    let e =
        Waypoints::resample(&[v(&[-1e300]), v(&[1e300])], 4, 1, PathTiming::ArcLength).unwrap_err();
    assert!(
        matches!(e, Error::Lqr(ilqr_intent::Error::Numerical { .. })),
        "{e}"
    );
    // Degenerate but valid: one point, or a path of zero length.
    for path in [vec![v(&[2.0, 3.0])], vec![v(&[2.0, 3.0]); 4]] {
        let w = Waypoints::resample(&path, 10, 3, PathTiming::ArcLength).unwrap();
        assert!(w.targets().iter().all(|t| t == &v(&[2.0, 3.0])));
    }
    assert!(
        Waypoints::resample(&[v(&[0.0]), v(&[1.0])], 4, 0, PathTiming::ArcLength)
            .unwrap()
            .is_empty()
    );
}

#[test]
fn serde_round_trips_and_rejects_invalid_data() {
    let w = Waypoints::new(7, vec![(2, v(&[0.5, 1.0])), (7, v(&[1.5, -1.0]))]).unwrap();
    let json = serde_json::to_string(&w).unwrap();
    assert_eq!(serde_json::from_str::<Waypoints>(&json).unwrap(), w);
    let bad = json.replace("\"horizon\":7", "\"horizon\":5");
    assert_ne!(bad, json);
    let err = serde_json::from_str::<Waypoints>(&bad)
        .unwrap_err()
        .to_string();
    assert!(err.contains("waypoint 1 at time 7"), "{err}");
}

/// The distance from `x` to the polyline `path`.
fn distance_to_path(path: &[DVector<f64>], x: &DVector<f64>) -> f64 {
    if path.len() == 1 {
        return (x - &path[0]).norm();
    }
    path.windows(2)
        .map(|w| {
            let d = &w[1] - &w[0];
            let len2 = d.norm_squared();
            let u = if len2 > 0.0 {
                ((x - &w[0]).dot(&d) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            (x - (&w[0] + d * u)).norm()
        })
        .fold(f64::INFINITY, f64::min)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn resampled_waypoints_are_valid_and_lie_on_the_path(
        seed in any::<u64>(), points in 1usize..12, dim in 1usize..5, horizon in 1usize..60,
        count in 0usize..30, arc in any::<bool>(),
    ) {
        let count = count.min(horizon - 1);
        let mut r = rng(seed);
        let path: Vec<DVector<f64>> = (0..points).map(|_| gaussian_vector(&mut r, dim, 1.0)).collect();
        let timing = if arc { PathTiming::ArcLength } else { PathTiming::EvenSegments };
        let w = Waypoints::resample(&path, horizon, count, timing).unwrap();
        prop_assert_eq!(w.len(), count);
        prop_assert_eq!(w.horizon(), horizon);
        prop_assert!(w.times().windows(2).all(|p| p[0] < p[1]));
        prop_assert!(w.times().iter().all(|&t| (1..horizon).contains(&t)));
        for (j, &t) in w.times().iter().enumerate() {
            // Evenly spaced: t_j = round(j T / (count + 1)).
            let exact = (j + 1) as f64 * horizon as f64 / (count + 1) as f64;
            prop_assert!((t as f64 - exact).abs() <= 0.5 + 1e-9);
        }
        for target in w.targets() {
            prop_assert!(distance_to_path(&path, target) < 1e-9);
        }
    }

    #[test]
    fn arc_length_timing_is_constant_speed_on_a_straight_path(
        seed in any::<u64>(), points in 2usize..10, horizon in 2usize..50, count in 1usize..20,
    ) {
        let count = count.min(horizon - 1);
        let mut r = rng(seed);
        // Points along a straight line at random, increasing positions (uneven segments).
        let (a, b) = (gaussian_vector(&mut r, 3, 1.0), gaussian_vector(&mut r, 3, 1.0));
        let mut fractions: Vec<f64> = (0..points - 2).map(|_| rand::Rng::random::<f64>(&mut r)).collect();
        fractions.sort_by(f64::total_cmp);
        let mut all = vec![0.0];
        all.extend(fractions);
        all.push(1.0);
        let path: Vec<DVector<f64>> = all.iter().map(|&f| &a + (&b - &a) * f).collect();
        let w = Waypoints::resample(&path, horizon, count, PathTiming::ArcLength).unwrap();
        for (t, target) in w.iter() {
            let expected = &a + (&b - &a) * (t as f64 / horizon as f64);
            prop_assert!((target - expected).amax() < 1e-9 * (1.0 + a.amax() + b.amax()));
        }
        // Even segments: point i at time i T / (L - 1).
        let w = Waypoints::resample(&path, horizon, count, PathTiming::EvenSegments).unwrap();
        for (t, target) in w.iter() {
            let u = t as f64 / horizon as f64 * (points - 1) as f64;
            let i = (u.floor() as usize).min(points - 2);
            let expected = &path[i] + (&path[i + 1] - &path[i]) * (u - i as f64);
            prop_assert!((target - expected).amax() < 1e-9 * (1.0 + a.amax() + b.amax()));
        }
    }
}

#[test]
fn progress_profiles_move_waypoints_along_the_path() {
    // A straight 1-D path from 0 to 10 over T = 10 with 4 waypoints at t = 2, 4, 6, 8.
    let path = [v(&[0.0]), v(&[10.0])];
    let at = |progress: &[f64]| -> Vec<f64> {
        Waypoints::resample_with_progress(&path, 10, 4, PathTiming::ArcLength, progress)
            .unwrap()
            .targets()
            .iter()
            .map(|w| w[0])
            .collect()
    };
    let plain = Waypoints::resample(&path, 10, 4, PathTiming::ArcLength).unwrap();
    assert_eq!(
        Waypoints::resample_with_progress(&path, 10, 4, PathTiming::ArcLength, &[0.0, 1.0])
            .unwrap(),
        plain
    );
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-12);
    assert!(close(&at(&[0.0, 0.5, 1.0]), &[2.0, 4.0, 6.0, 8.0]));
    // Slow start: a fifth of the time covers a tenth of the path, the rest is even.
    // Waypoints at u = 0.2, 0.4, 0.6, 0.8: 0.1, then 0.1 + 0.9 (u - 0.2) / 0.8.
    let slow = [0.0, 0.1, 0.325, 0.55, 0.775, 1.0];
    assert!(
        close(&at(&slow), &[1.0, 3.25, 5.5, 7.75]),
        "{:?}",
        at(&slow)
    );
    // A profile that is already at the end puts every later waypoint at the end.
    assert!(close(&at(&[0.0, 1.0, 1.0]), &[4.0, 8.0, 10.0, 10.0]));
    for bad in [
        &[0.0][..],
        &[0.0, 0.6, 0.5, 1.0],
        &[0.1, 1.0],
        &[0.0, 0.9],
        &[0.0, f64::NAN, 1.0],
        &[0.0, 1.5, 1.0],
    ] {
        let e = Waypoints::resample_with_progress(&path, 10, 4, PathTiming::ArcLength, bad)
            .unwrap_err();
        assert!(
            matches!(
                &e,
                Error::Lqr(ilqr_intent::Error::InvalidParameter { name, .. }) if *name == "progress"
            ),
            "{bad:?}: {e}"
        );
    }
}
