//! Forward Gaussian moment propagation under the MaxEnt policy (the state/action Gaussians
//! derived after eq. 6.6): the state, action and joint `x = [a; s]` distributions at every
//! time, from a Gaussian start.

use nalgebra::{DMatrix, DVector};

use crate::error::{Error, Result};
use crate::model::{check_finite, check_len, check_psd, check_shape, check_symmetric};
use crate::recursion::{LinearGaussianPolicy, Policy, Step, symmetrize};

/// Means and covariances of `x_t = [a_t; s_t]` for `t < T` and of `s_T`.
#[derive(Debug, Clone)]
pub struct Moments {
    /// `E[x_t]`, `t = 0..T`.
    pub x_mean: Vec<DVector<f64>>,
    /// `Cov[x_t]`, `t = 0..T`.
    pub x_cov: Vec<DMatrix<f64>>,
    /// `E[s_T]`.
    pub final_mean: DVector<f64>,
    /// `Cov[s_T]`.
    pub final_cov: DMatrix<f64>,
}

impl Moments {
    /// Second moment `E[x_t x_t^T] = Cov + mean mean^T` (the feature expectation of eq. 6.3);
    /// `None` for `t` past the horizon.
    #[must_use]
    pub fn x_second_moment(&self, t: usize) -> Option<DMatrix<f64>> {
        let (cov, mean) = (self.x_cov.get(t)?, self.x_mean.get(t)?);
        Some(cov + mean * mean.transpose())
    }
}

impl Policy<'_> {
    /// Propagates `s_0 ~ N(start_mean, start_cov)` through the policy and the noisy dynamics:
    /// `a = K s + k + eps`, `s' = A s + B a + w`. `start_cov` must be symmetric positive
    /// semi-definite ([`crate::Error::NotSymmetric`], [`crate::Error::NotPositiveDefinite`]).
    /// O(T (m+n)^2 n). See [`propagate_moments`].
    pub fn moments(&self, start_mean: &DVector<f64>, start_cov: &DMatrix<f64>) -> Result<Moments> {
        propagate_moments(self, start_mean, start_cov)
    }
}

/// Forward moments of any [`LinearGaussianPolicy`] from `s_0 ~ N(start_mean, start_cov)`:
/// `a_t = K_t s_t + k_t + eps`, `eps ~ N(0, C_t^{-1})`, `s_{t+1} = A s_t + B a_t + w`.
/// [`Error::Shape`] / [`Error::NonFinite`] / [`Error::NotSymmetric`] /
/// [`Error::NotPositiveDefinite`] for a bad start, [`Error::Mismatch`] if a step of the policy
/// does not have the dynamics' dimensions. O(T (m+n)^2 n).
pub fn propagate_moments<P: LinearGaussianPolicy + ?Sized>(
    policy: &P,
    start_mean: &DVector<f64>,
    start_cov: &DMatrix<f64>,
) -> Result<Moments> {
    let dynm = policy.dynamics();
    let (n, na) = (dynm.state_dim(), dynm.action_dim());
    check_len("start mean", start_mean, n)?;
    check_shape("start covariance", start_cov, n, n)?;
    check_finite("start mean", start_mean)?;
    check_finite("start covariance", start_cov)?;
    check_symmetric("start covariance", start_cov)?;
    check_psd("start covariance", start_cov)?;
    let w = dynm.stacked();
    let mut mean = start_mean.clone();
    let mut cov = start_cov.clone();
    let horizon = policy.horizon();
    let mut x_mean = Vec::with_capacity(horizon);
    let mut x_cov = Vec::with_capacity(horizon);
    for t in 0..horizon {
        let (step, ff) = checked_step(policy, t)?;
        let gain = &step.gain;
        let mut ma = ff.clone();
        ma.gemv(1.0, gain, &mean, 1.0);
        let c_as = gain * &cov;
        let c_aa = &step.cov + &c_as * gain.transpose();
        let mut xc = DMatrix::zeros(n + na, n + na);
        xc.view_mut((0, 0), (na, na)).copy_from(&c_aa);
        xc.view_mut((0, na), (na, n)).copy_from(&c_as);
        xc.view_mut((na, 0), (n, na)).tr_copy_from(&c_as);
        xc.view_mut((na, na), (n, n)).copy_from(&cov);
        symmetrize(&mut xc);
        let mut xm = DVector::zeros(n + na);
        xm.rows_mut(0, na).copy_from(&ma);
        xm.rows_mut(na, n).copy_from(&mean);
        mean = &w * &xm;
        cov = &w * &xc * w.transpose() + dynm.sigma();
        symmetrize(&mut cov);
        x_mean.push(xm);
        x_cov.push(xc);
    }
    Ok(Moments {
        x_mean,
        x_cov,
        final_mean: mean,
        final_cov: cov,
    })
}

/// The step at time `t < T` of a policy, checked against its dynamics' dimensions.
pub(crate) fn checked_step<P: LinearGaussianPolicy + ?Sized>(
    policy: &P,
    t: usize,
) -> Result<(&Step, &DVector<f64>)> {
    let dynm = policy.dynamics();
    let (n, na) = (dynm.state_dim(), dynm.action_dim());
    let Some((step, ff)) = policy.step_at(t) else {
        return Err(Error::Index {
            what: "time".into(),
            index: t,
            len: policy.horizon(),
        });
    };
    if step.gain.shape() != (na, n) || ff.len() != na {
        return Err(Error::Mismatch {
            what: format!("the policy's step at time {t} does not have the dynamics' dimensions"),
        });
    }
    Ok((step, ff))
}
