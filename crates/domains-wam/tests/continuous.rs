//! The continuous (waypoint inverse-LQR) pipeline on the WAM: demonstrations become exact
//! paths of the arm model, fitting recovers a waypoint pull, sampling is seeded.

#![allow(clippy::unwrap_used, reason = "tests")]

use domains_wam::continuous::{self, ContinuousParams, ProgressProfile};
use domains_wam::{Config, DOF, Trajectory};
use waypoint_lqr::arm;

fn config(f: impl Fn(usize) -> f64) -> Config {
    let mut q = [0.0; DOF];
    for (i, v) in q.iter_mut().enumerate() {
        *v = f(i);
    }
    Config::new(q).unwrap()
}

/// A smooth detour from `a` to `b` through `via` (quadratic Bezier in joint space), `n`
/// samples over `duration` seconds with a non-uniform time stamping.
fn detour(a: &Config, via: &Config, b: &Config, n: usize, duration: f64) -> Trajectory {
    let times: Vec<f64> = (0..n)
        .map(|k| {
            let u = k as f64 / (n - 1) as f64;
            duration * (u + 0.05 * (std::f64::consts::PI * u).sin())
        })
        .collect();
    let configs = (0..n)
        .map(|k| {
            // Minimum-jerk-like phase so the motion starts and ends at rest.
            let u = k as f64 / (n - 1) as f64;
            let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            config(|i| {
                let (p, v, q) = (a.get(i), via.get(i), b.get(i));
                (1.0 - s) * (1.0 - s) * p + 2.0 * s * (1.0 - s) * v + s * s * q
            })
        })
        .collect();
    Trajectory::new(times, configs).unwrap()
}

#[test]
fn demonstrations_are_exact_paths_of_the_arm_model() {
    let a = config(|i| 0.1 * i as f64);
    let b = config(|i| -0.2 + 0.05 * i as f64);
    let via = config(|i| 0.4 - 0.03 * i as f64);
    let traj = detour(&a, &via, &b, 37, 2.5);
    let steps = 40;
    let demo = continuous::lqr_demonstration(&traj, steps).unwrap();
    assert_eq!(demo.horizon(), steps);
    let dynamics = arm::dynamics(DOF, 1.0 / steps as f64, 0.0).unwrap();
    for t in 0..steps {
        let predicted =
            dynamics.a() * demo.states().column(t) + dynamics.b() * demo.actions().column(t);
        let err = (predicted - demo.states().column(t + 1)).abs().max();
        assert!(err < 1e-9, "step {t}: dynamics residual {err}");
    }
    // Starts at rest at the first configuration, the goal is the last one at rest.
    for i in 0..DOF {
        assert!((demo.states()[(i, 0)] - a.get(i)).abs() < 1e-12);
        assert!(demo.states()[(DOF + i, 0)].abs() < 1e-12);
        assert!((demo.goal()[i] - b.get(i)).abs() < 1e-12);
        assert!((demo.states()[(i, steps)] - b.get(i)).abs() < 1e-9);
    }
}

#[test]
fn fitted_waypoint_cost_pulls_samples_through_the_detour() {
    // Demonstrations detour through `via`; their "graph path" is [start, via, goal]. A model
    // fitted on them must follow a new scene's detour only when its waypoints say so.
    let params = ContinuousParams {
        steps: 30,
        waypoints: 5,
        fit: ilqr_intent::FitParams {
            iterations: 120,
            learning_rate: 0.5,
            ..ilqr_intent::FitParams::default()
        },
        ..ContinuousParams::default()
    }
    .validate()
    .unwrap();
    let mut trajs = Vec::new();
    let mut paths = Vec::new();
    for k in 0..6 {
        let off = 0.05 * k as f64;
        let a = config(|i| off + 0.02 * i as f64);
        let b = config(|i| 1.0 - off - 0.01 * i as f64);
        let via = config(|i| if i % 2 == 0 { 1.2 + off } else { -0.3 - off });
        trajs.push(detour(&a, &via, &b, 60, 2.0 + 0.1 * k as f64));
        // The planner's coarse path: the detour's control points' curve at a few phases.
        let coarse: Vec<Config> = (0..=6)
            .map(|j| {
                let i = (j * 59) / 6;
                trajs[k].configs()[i]
            })
            .collect();
        paths.push(coarse);
    }
    let demos: Vec<(&Trajectory, &[Config])> = trajs
        .iter()
        .zip(&paths)
        .map(|(t, p)| (t, p.as_slice()))
        .collect();
    let model = continuous::fit(&demos, &params).unwrap();
    assert!(model.log_likelihood.is_finite());
    // A new detour: the mean passes near its middle waypoint with the waypoints and far from
    // it without.
    let a = config(|_| 0.0);
    let b = config(|_| 0.8);
    let via = config(|i| if i % 2 == 0 { 1.5 } else { -0.5 });
    let new = detour(&a, &via, &b, 60, 2.0);
    let path: Vec<Config> = (0..=6).map(|j| new.configs()[(j * 59) / 6]).collect();
    let mid = new.configs()[30];
    let closest = |t: &Trajectory| {
        t.configs()
            .iter()
            .map(|q| q.distance(&mid))
            .fold(f64::INFINITY, f64::min)
    };
    let guided = model.mean(&a, &b, &path, 2.0).unwrap();
    let straight = Trajectory::straight(&a, &b, 31, 2.0).unwrap();
    let (dg, ds) = (closest(&guided), closest(&straight));
    assert!(
        dg < 0.25 * ds,
        "guided passes {dg} from the detour's middle, the straight line {ds}"
    );
    let end = guided.configs().last().unwrap().distance(&b);
    // The goal pulls the mean most of the way (M_f generalises from the training goals,
    // which differ from this one).
    let span = a.distance(&b);
    assert!(
        end < 0.3 * span,
        "mean ends {end} from the goal ({span} from the start)"
    );
    // Seeded sampling: same seed, same trajectories; another seed, others.
    let s1 = model.sample(&a, &b, &path, 3, 2.0, 7).unwrap();
    let s2 = model.sample(&a, &b, &path, 3, 2.0, 7).unwrap();
    let s3 = model.sample(&a, &b, &path, 3, 2.0, 8).unwrap();
    assert_eq!(s1, s2);
    assert_ne!(s1, s3);
    assert_eq!(s1[0].len(), 31);
    assert!((s1[0].times()[30] - 2.0).abs() < 1e-12);
}

#[test]
fn bad_input_is_a_typed_error() {
    let bad = |p: ContinuousParams| p.validate().is_err();
    assert!(bad(ContinuousParams {
        steps: 1,
        ..ContinuousParams::default()
    }));
    assert!(bad(ContinuousParams {
        waypoints: 0,
        ..ContinuousParams::default()
    }));
    assert!(bad(ContinuousParams {
        waypoints: 50,
        ..ContinuousParams::default()
    }));
    assert!(bad(ContinuousParams {
        noise_std: f64::NAN,
        ..ContinuousParams::default()
    }));
    assert!(bad(ContinuousParams {
        fit: ilqr_intent::FitParams {
            learning_rate: -1.0,
            ..ilqr_intent::FitParams::default()
        },
        ..ContinuousParams::default()
    }));
    let params = ContinuousParams::default().validate().unwrap();
    assert!(continuous::fit(&[], &params).is_err());
    let one = Trajectory::new(vec![0.0], vec![config(|_| 0.0)]).unwrap();
    assert!(continuous::lqr_demonstration(&one, 10).is_err());
    assert!(
        continuous::path_waypoints(&[], 10, 3, waypoint_lqr::PathTiming::ArcLength, &[0.0, 1.0])
            .is_err()
    );
}

#[test]
fn demonstrated_progress_follows_the_speed_profile_and_places_waypoints_better() {
    // A straight minimum-jerk motion sampled evenly in time: its progress is the minimum-jerk
    // profile 10u^3 - 15u^4 + 6u^5, far from uniform (0.10 at a quarter of the time).
    let a = config(|_| 0.0);
    let b = config(|i| 1.0 + 0.1 * i as f64);
    let n = 201;
    let configs = (0..n)
        .map(|k| {
            let u = f64::from(k) / f64::from(n - 1);
            let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
            a.lerp(&b, s)
        })
        .collect();
    let times = (0..n).map(|k| f64::from(k) * 0.01).collect();
    let traj = Trajectory::new(times, configs).unwrap();
    let p = continuous::demonstrated_progress(&traj, 20);
    assert_eq!(p.len(), 21);
    assert!(p[0].abs() < 1e-15 && (p[20] - 1.0).abs() < 1e-15);
    assert!(p.windows(2).all(|w| w[1] >= w[0]));
    for (k, x) in p.iter().enumerate() {
        let u = k as f64 / 20.0;
        let s = u * u * u * (10.0 - 15.0 * u + 6.0 * u * u);
        assert!((x - s).abs() < 1e-3, "phase {u}: {x} vs {s}");
    }
    // A motion that does not move: uniform.
    let still = Trajectory::new(vec![0.0, 1.0], vec![a, a]).unwrap();
    let q = continuous::demonstrated_progress(&still, 4);
    assert!(
        q.iter()
            .zip([0.0, 0.25, 0.5, 0.75, 1.0])
            .all(|(x, y)| (x - y).abs() < 1e-15)
    );

    // Fitting on detours whose coarse paths were taken evenly in time: placing the waypoints
    // by the demonstrated progress puts them where the demonstrations are at those times, and
    // the fit explains the demonstrations better than with uniform progress.
    let mut trajs = Vec::new();
    let mut paths = Vec::new();
    for k in 0..5 {
        let off = 0.04 * k as f64;
        let a = config(|i| off + 0.02 * i as f64);
        let b = config(|i| 1.0 - off - 0.01 * i as f64);
        let via = config(|i| if i % 2 == 0 { 1.2 + off } else { -0.3 - off });
        trajs.push(detour(&a, &via, &b, 60, 2.0));
        paths.push(
            (0..=6)
                .map(|j| trajs[k].configs()[(j * 59) / 6])
                .collect::<Vec<_>>(),
        );
    }
    let demos: Vec<(&Trajectory, &[Config])> = trajs
        .iter()
        .zip(&paths)
        .map(|(t, p)| (t, p.as_slice()))
        .collect();
    let fit = |progress| {
        let params = ContinuousParams {
            steps: 30,
            waypoints: 5,
            progress,
            fit: ilqr_intent::FitParams {
                iterations: 80,
                learning_rate: 0.5,
                ..ilqr_intent::FitParams::default()
            },
            ..ContinuousParams::default()
        }
        .validate()
        .unwrap();
        continuous::fit(&demos, &params).unwrap()
    };
    let uniform = fit(ProgressProfile::Uniform);
    let shown = fit(ProgressProfile::Demonstrated);
    assert_eq!(uniform.progress(), &[0.0, 1.0]);
    assert_eq!(shown.progress().len(), 31);
    assert!(shown.progress()[7] < 0.2, "{:?}", shown.progress());
    assert!(
        shown.log_likelihood > uniform.log_likelihood,
        "demonstrated {} vs uniform {}",
        shown.log_likelihood,
        uniform.log_likelihood
    );
}
