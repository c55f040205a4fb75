//! Shared generators for the integration tests: random models, waypoints and trajectories
//! from a seed.
#![allow(clippy::unwrap_used, reason = "tests")]
#![allow(dead_code)]

use ilqr_intent::{Demonstration, Dynamics, LqrModel};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use waypoint_lqr::{WaypointDemo, WaypointModel, Waypoints};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

pub fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

pub fn gaussian_matrix(rng: &mut impl Rng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
    DMatrix::from_fn(r, c, |_, _| scale * normal(rng))
}

pub fn gaussian_vector(rng: &mut impl Rng, n: usize, scale: f64) -> DVector<f64> {
    DVector::from_fn(n, |_, _| scale * normal(rng))
}

/// A random PSD matrix `R R^T / rank` of rank `rank` plus `floor * I`.
pub fn random_psd(rng: &mut impl Rng, d: usize, rank: usize, floor: f64) -> DMatrix<f64> {
    let r = gaussian_matrix(rng, d, rank, 1.0);
    let m = &r * r.transpose() / rank.max(1) as f64 + DMatrix::identity(d, d) * floor;
    (&m + m.transpose()) * 0.5
}

/// A random symmetric direction.
pub fn random_symmetric(rng: &mut impl Rng, d: usize) -> DMatrix<f64> {
    let r = gaussian_matrix(rng, d, d, 1.0);
    (&r + r.transpose()) * 0.5
}

/// A random ilqr-intent model: stable-ish A, random B, PSD noise, PSD M with action block
/// >= 0.5 I, PSD `M_f` (possibly low rank).
pub fn random_base(rng: &mut impl Rng, n: usize, m: usize) -> LqrModel {
    let a = DMatrix::identity(n, n) + gaussian_matrix(rng, n, n, 0.3 / (n as f64).sqrt());
    let b = gaussian_matrix(rng, n, m, 1.0 / (n as f64).sqrt());
    let sigma = random_psd(rng, n, n, 0.01) * 0.1;
    let dynm = Dynamics::new(a, b, sigma).unwrap();
    let d = n + m;
    let mut cost = random_psd(rng, d, d, 0.05);
    for i in 0..m {
        cost[(i, i)] += 0.5;
    }
    let rank = 1 + rng.random_range(0..n);
    let mf = random_psd(rng, n, rank, 0.0);
    LqrModel::new(dynm, cost, mf).unwrap()
}

/// A random waypoint model: [`random_base`] plus a PSD `M_w` of random rank.
pub fn random_model(rng: &mut impl Rng, n: usize, m: usize) -> WaypointModel {
    let base = random_base(rng, n, m);
    let rank = 1 + rng.random_range(0..n);
    let mw = random_psd(rng, n, rank, 0.0);
    WaypointModel::new(base, mw).unwrap()
}

pub fn with_costs(
    model: &WaypointModel,
    m: &DMatrix<f64>,
    mf: &DMatrix<f64>,
    mw: &DMatrix<f64>,
) -> WaypointModel {
    let base = LqrModel::new(model.dynamics().clone(), m.clone(), mf.clone()).unwrap();
    WaypointModel::new(base, mw.clone()).unwrap()
}

/// Random waypoints over `horizon`: each time in `1..=horizon` carries one with probability
/// `p`, targets standard normal.
pub fn random_waypoints(rng: &mut impl Rng, n: usize, horizon: usize, p: f64) -> Waypoints {
    let mut points = Vec::new();
    for t in 1..=horizon {
        if rng.random::<f64>() < p {
            points.push((t, gaussian_vector(rng, n, 1.0)));
        }
    }
    Waypoints::new(horizon, points).unwrap()
}

/// A random trajectory that does not follow the dynamics, with random waypoints.
pub fn random_demo(rng: &mut impl Rng, n: usize, m: usize, horizon: usize) -> WaypointDemo {
    let demo = Demonstration::new(
        gaussian_matrix(rng, n, horizon + 1, 1.0),
        gaussian_matrix(rng, m, horizon, 1.0),
        gaussian_vector(rng, n, 1.0),
    )
    .unwrap();
    let wps = random_waypoints(rng, n, horizon, 0.4);
    WaypointDemo::new(demo, wps).unwrap()
}

/// Richardson-extrapolated central difference of `f(h)` at 0.
pub fn derivative(f: impl Fn(f64) -> f64, h: f64) -> f64 {
    let d1 = (f(h) - f(-h)) / (2.0 * h);
    let d2 = (f(h / 2.0) - f(-h / 2.0)) / h;
    (4.0 * d2 - d1) / 3.0
}

pub fn relative(a: f64, b: f64) -> f64 {
    (a - b).abs() / a.abs().max(b.abs()).max(1e-8)
}
