//! Criterion benchmarks: `cargo bench -p waypoint-lqr`. All on the 22-dim WAM-like arm
//! (7 joints: state `[q, q_dot, q_ddot, 1]`, action the joint velocity), horizon 100, 10
//! waypoints resampled from a random 12-node configuration path.
//!
//! - `pass/backward_forward_T100_10wp`: one soft backward pass with the waypoint terms
//!   (`WaypointPolicy::new`) plus the forward moment propagation from a Gaussian start.
//! - `pass/linear_only_T100_10wp`: the same policy from a precomputed `WaypointPass` (the
//!   per-goal / per-target cost once the timing's pass exists).
//! - `fit/gradient_20_demos`: one fitting iteration's work: log-likelihood and gradients for
//!   `M`, `M_f`, `M_w` on 20 demonstrations sharing the timing.
//! - `fit/one_iteration_20_demos`: `WaypointFitSpec::fit` with one iteration (statistics,
//!   layout and one evaluation + step).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ilqr_intent::FitParams;
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use waypoint_lqr::{
    PathTiming, WaypointDemo, WaypointFitSpec, WaypointModel, WaypointPass, WaypointPolicy,
    Waypoints, arm,
};

const HORIZON: usize = 100;
const WAYPOINTS: usize = 10;

fn truth() -> WaypointModel {
    let j = arm::WAM_JOINTS;
    let base = arm::initial_model(j, 0.05, 0.01).expect("arm model");
    let n = arm::state_dim(j);
    let mut m = DMatrix::zeros(n + j, n + j);
    let mut mf = DMatrix::zeros(n, n);
    let mut mw = DMatrix::zeros(n, n);
    for i in 0..j {
        m[(i, i)] = 1.0;
        m[(2 * j + i, 2 * j + i)] = 0.5;
        m[(3 * j + i, 3 * j + i)] = 0.01;
        mf[(i, i)] = 50.0;
        mw[(i, i)] = 5.0;
    }
    let lqr = ilqr_intent::LqrModel::new(base.dynamics().clone(), m, mf).expect("valid");
    WaypointModel::new(lqr, mw).expect("valid")
}

fn random_q(rng: &mut ChaCha8Rng) -> DVector<f64> {
    DVector::from_fn(arm::WAM_JOINTS, |_, _| rng.random::<f64>() * 2.0 - 1.0)
}

/// A random configuration path from `start` to `end` through 10 random intermediate nodes,
/// resampled to the horizon and lifted to states at rest.
fn waypoints(rng: &mut ChaCha8Rng, start: &DVector<f64>, end: &DVector<f64>) -> Waypoints {
    let mut path = vec![start.clone()];
    path.extend((0..10).map(|_| random_q(rng)));
    path.push(end.clone());
    Waypoints::resample(&path, HORIZON, WAYPOINTS, PathTiming::ArcLength)
        .expect("resample")
        .map_targets(arm::goal)
        .expect("lift")
}

fn demos(model: &WaypointModel, count: usize, seed: u64) -> Vec<WaypointDemo> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let (q0, q1) = (random_q(&mut rng), random_q(&mut rng));
            let wps = waypoints(&mut rng, &q0, &q1);
            let policy = WaypointPolicy::new(model, &wps, &arm::goal(&q1)).expect("policy");
            policy.sample(&arm::goal(&q0), &mut rng).expect("sample")
        })
        .collect()
}

fn bench_pass(c: &mut Criterion) {
    let model = truth();
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    let (q0, q1) = (random_q(&mut rng), random_q(&mut rng));
    let wps = waypoints(&mut rng, &q0, &q1);
    let (start, goal) = (arm::goal(&q0), arm::goal(&q1));
    let n = arm::state_dim(arm::WAM_JOINTS);
    let start_cov = DMatrix::identity(n, n) * 1e-4;
    let pass = WaypointPass::new(&model, &wps).expect("pass");
    let mut group = c.benchmark_group("pass");
    group.bench_function("backward_forward_T100_10wp", |b| {
        b.iter(|| {
            let policy = WaypointPolicy::new(&model, &wps, &goal).expect("policy");
            black_box(policy.moments(&start, &start_cov).expect("moments"))
        });
    });
    group.bench_function("linear_only_T100_10wp", |b| {
        b.iter(|| {
            black_box(WaypointPolicy::with_pass(&model, &pass, &wps, &goal).expect("policy"))
        });
    });
    group.finish();
}

fn bench_fit(c: &mut Criterion) {
    let model = truth();
    let train = demos(&model, 20, 3);
    let (mask_m, mask_f, mask_w) = arm::masks(arm::WAM_JOINTS);
    let initial = arm::initial_model(arm::WAM_JOINTS, 0.05, 0.01).expect("arm");
    let spec = WaypointFitSpec::new(initial, mask_m, mask_f, mask_w).expect("spec");
    let params = FitParams {
        iterations: 1,
        ..FitParams::default()
    }
    .validate()
    .expect("params");
    let mut group = c.benchmark_group("fit");
    group.sample_size(20);
    group.bench_function("gradient_20_demos", |b| {
        b.iter(|| black_box(waypoint_lqr::gradient(&model, &train).expect("gradient")));
    });
    group.bench_function("one_iteration_20_demos", |b| {
        b.iter(|| black_box(spec.fit(&params, &train).expect("fit")));
    });
    group.finish();
}

criterion_group!(benches, bench_pass, bench_fit);
criterion_main!(benches);
