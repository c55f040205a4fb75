//! Shared generators for the integration tests: random models and trajectories from a seed.
#![allow(clippy::unwrap_used, reason = "tests")]
#![allow(dead_code)]

use ilqr_intent::{Demonstration, Dynamics, LqrModel};
use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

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

/// A random PSD matrix `R R^T / d` of rank `rank` plus `floor * I`.
pub fn random_psd(rng: &mut impl Rng, d: usize, rank: usize, floor: f64) -> DMatrix<f64> {
    let r = gaussian_matrix(rng, d, rank, 1.0);
    let mut m = &r * r.transpose() / rank.max(1) as f64 + DMatrix::identity(d, d) * floor;
    m = (&m + m.transpose()) * 0.5;
    m
}

/// A random model: stable-ish A, random B, PSD noise, PSD M with action block >= 0.5 I,
/// PSD `M_f` (possibly low rank).
pub fn random_model(rng: &mut impl Rng, n: usize, m: usize) -> LqrModel {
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

/// A random trajectory that does not follow the dynamics.
pub fn random_demo(rng: &mut impl Rng, n: usize, m: usize, horizon: usize) -> Demonstration {
    Demonstration::new(
        gaussian_matrix(rng, n, horizon + 1, 1.0),
        gaussian_matrix(rng, m, horizon, 1.0),
        gaussian_vector(rng, n, 1.0),
    )
    .unwrap()
}

pub fn with_costs(model: &LqrModel, m: DMatrix<f64>, mf: DMatrix<f64>) -> LqrModel {
    LqrModel::new(model.dynamics().clone(), m, mf).unwrap()
}

/// A random symmetric direction.
pub fn random_symmetric(rng: &mut impl Rng, d: usize) -> DMatrix<f64> {
    let r = gaussian_matrix(rng, d, d, 1.0);
    (&r + r.transpose()) * 0.5
}

/// A random cost pair (`M` PSD with action block >= 0.5 I, `M_f` PSD, possibly low rank) on
/// the dynamics of `base`: intentions of one predictor must share their dynamics.
pub fn random_costs_like(rng: &mut impl Rng, base: &LqrModel) -> LqrModel {
    let (n, m) = (base.state_dim(), base.action_dim());
    let d = n + m;
    let mut cost = random_psd(rng, d, d, 0.05);
    for i in 0..m {
        cost[(i, i)] += 0.5;
    }
    let rank = 1 + rng.random_range(0..n);
    let mf = random_psd(rng, n, rank, 0.0);
    with_costs(base, cost, mf)
}
