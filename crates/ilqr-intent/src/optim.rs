//! A small accelerated proximal stochastic gradient optimiser (ch. 6, "Estimating the
//! Quadratic Parameters"): Adagrad per-coordinate step sizes, Nesterov momentum, L1
//! regularisation by proximal soft-thresholding, and a projection hook that keeps the iterate
//! feasible (the fit uses it to keep the action block positive definite).
//!
//! Minimises `f(theta) + l1 * ||theta||_1`. One iteration, from iterate `theta` and previous
//! iterate `theta_prev`:
//! `y = project(theta + momentum (theta - theta_prev))`, gradient `g = grad f(y)`,
//! `h += g^2`, `eta = rate / sqrt(h + 1e-8)`,
//! `theta' = project(soft_threshold(y - eta g, eta l1))`.

/// Added to the squared-gradient history so that coordinates whose gradient is only rounding
/// noise (e.g. a constant feature) do not take full-size sign steps.
const ADAGRAD_FLOOR: f64 = 1e-8;

use crate::error::{Error, Result};

/// Optimiser state for one parameter vector of a fixed length.
#[derive(Debug, Clone)]
pub struct AcceleratedAdagrad {
    rate: f64,
    momentum: f64,
    l1: f64,
    history: Vec<f64>,
    previous: Vec<f64>,
}

impl AcceleratedAdagrad {
    /// A new optimiser starting at `theta` (finite): base step `rate` (positive, finite),
    /// Nesterov `momentum` in `[0, 1)`, L1 weight `l1` (non-negative, finite);
    /// [`Error::InvalidParameter`] / [`Error::NonFinite`] otherwise.
    pub fn new(theta: &[f64], rate: f64, momentum: f64, l1: f64) -> Result<Self> {
        let bad = |name, reason: String| Err(Error::InvalidParameter { name, reason });
        if !(rate.is_finite() && rate > 0.0) {
            return bad("rate", format!("must be positive and finite, got {rate}"));
        }
        if !(0.0..1.0).contains(&momentum) {
            return bad("momentum", format!("must be in [0, 1), got {momentum}"));
        }
        if !(l1.is_finite() && l1 >= 0.0) {
            return bad("l1", format!("must be non-negative and finite, got {l1}"));
        }
        check_finite_slice("theta", theta)?;
        Ok(Self {
            rate,
            momentum,
            l1,
            history: vec![0.0; theta.len()],
            previous: theta.to_vec(),
        })
    }

    /// The parameter vector's length.
    #[must_use]
    pub fn len(&self) -> usize {
        self.previous.len()
    }

    /// Whether the parameter vector is empty.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.previous.is_empty()
    }

    fn check(&self, what: &str, v: &[f64]) -> Result<()> {
        if v.len() == self.len() {
            Ok(())
        } else {
            Err(Error::Shape {
                what: what.to_owned(),
                got_rows: v.len(),
                got_cols: 1,
                expected_rows: self.len(),
                expected_cols: 1,
            })
        }
    }

    /// The look-ahead point `y = theta + momentum (theta - theta_prev)`, projected.
    /// [`Error::Shape`] if `theta` has another length than the optimiser's.
    pub fn look_ahead(
        &self,
        theta: &[f64],
        project: &mut impl FnMut(&mut [f64]),
    ) -> Result<Vec<f64>> {
        self.check("theta", theta)?;
        let mut y: Vec<f64> = theta
            .iter()
            .zip(&self.previous)
            .map(|(t, p)| t + self.momentum * (t - p))
            .collect();
        project(&mut y);
        Ok(y)
    }

    /// Forgets the momentum (after a failed look-ahead). [`Error::Shape`] on a wrong length.
    pub fn reset_momentum(&mut self, theta: &[f64]) -> Result<()> {
        self.check("theta", theta)?;
        self.previous.copy_from_slice(theta);
        Ok(())
    }

    /// One proximal Adagrad step from the look-ahead `y` with gradient `grad` (of the smooth
    /// part at `y`); updates `theta` in place. [`Error::Shape`] if a length differs from the
    /// optimiser's, [`Error::NonFinite`] if `grad` is not finite (nothing is changed then).
    /// O(len).
    pub fn step(
        &mut self,
        theta: &mut [f64],
        y: &[f64],
        grad: &[f64],
        project: &mut impl FnMut(&mut [f64]),
    ) -> Result<()> {
        self.check("theta", theta)?;
        self.check("look-ahead y", y)?;
        self.check("gradient", grad)?;
        check_finite_slice("gradient", grad)?;
        self.previous.copy_from_slice(theta);
        for i in 0..theta.len() {
            self.history[i] += grad[i] * grad[i];
            let eta = self.rate / (self.history[i] + ADAGRAD_FLOOR).sqrt();
            let z = y[i] - eta * grad[i];
            let shrink = eta * self.l1;
            theta[i] = z.signum() * (z.abs() - shrink).max(0.0);
        }
        project(theta);
        Ok(())
    }
}

fn check_finite_slice(what: &str, v: &[f64]) -> Result<()> {
    match v.iter().position(|x| !x.is_finite()) {
        Some(row) => Err(Error::NonFinite {
            what: what.to_owned(),
            row,
            col: 0,
        }),
        None => Ok(()),
    }
}
