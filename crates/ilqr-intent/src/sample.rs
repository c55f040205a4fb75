//! Sampling trajectories from the MaxEnt policy and the noisy dynamics (seeded).

use nalgebra::{DMatrix, DVector};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

use crate::demo::Demonstration;
use crate::error::Result;
use crate::model::{check_finite, check_len};
use crate::moments::checked_step;
use crate::recursion::{LinearGaussianPolicy, Policy};

/// A standard normal draw (Box–Muller; `rand` without `rand_distr` has none).
pub(crate) fn standard_normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>(); // (0, 1]: keeps ln finite
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
}

impl Policy<'_> {
    /// One trajectory from `start`: `a_t ~ pi_t(. | s_t)`, `s_{t+1} = A s_t + B a_t + w_t`.
    /// The returned demonstration carries the policy's goal. O(T (mn + n^2)). See
    /// [`sample_trajectory`].
    pub fn sample(&self, start: &DVector<f64>, rng: &mut impl Rng) -> Result<Demonstration> {
        sample_trajectory(self, start, rng)
    }

    /// `count` trajectories from `start`, reproducible from `seed` (`ChaCha8`).
    pub fn sample_many(
        &self,
        start: &DVector<f64>,
        count: usize,
        seed: u64,
    ) -> Result<Vec<Demonstration>> {
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        (0..count).map(|_| self.sample(start, &mut rng)).collect()
    }
}

/// One trajectory of any [`LinearGaussianPolicy`] from `start`:
/// `a_t ~ N(K_t s_t + k_t, C_t^{-1})`, `s_{t+1} = A s_t + B a_t + w_t`; the demonstration
/// carries the policy's goal. [`crate::Error::Shape`] / [`crate::Error::NonFinite`] for a bad
/// start, [`crate::Error::Mismatch`] for a policy step of the wrong dimensions. O(T (mn + n^2)).
pub fn sample_trajectory<P: LinearGaussianPolicy + ?Sized>(
    policy: &P,
    start: &DVector<f64>,
    rng: &mut impl Rng,
) -> Result<Demonstration> {
    let dynm = policy.dynamics();
    let (n, na) = (dynm.state_dim(), dynm.action_dim());
    check_len("start state", start, n)?;
    check_finite("start state", start)?;
    let horizon = policy.horizon();
    let mut states = DMatrix::zeros(n, horizon + 1);
    let mut actions = DMatrix::zeros(na, horizon);
    states.set_column(0, start);
    let mut s = start.clone();
    let mut za = DVector::zeros(na);
    let mut zs = DVector::zeros(n);
    for t in 0..horizon {
        let (step, ff) = checked_step(policy, t)?;
        za.iter_mut().for_each(|z| *z = standard_normal(rng));
        // C_aa = L L^T, so L^{-T} z has covariance C_aa^{-1}.
        let eps = step
            .chol
            .l_dirty()
            .tr_solve_lower_triangular(&za)
            .unwrap_or_else(|| za.clone());
        let mut mean = ff.clone();
        mean.gemv(1.0, &step.gain, &s, 1.0);
        let a = mean + eps;
        zs.iter_mut().for_each(|z| *z = standard_normal(rng));
        s = dynm.a() * &s + dynm.b() * &a + dynm.sigma_sqrt() * &zs;
        actions.set_column(t, &a);
        states.set_column(t + 1, &s);
    }
    Demonstration::new(states, actions, policy.goal().clone())
}
