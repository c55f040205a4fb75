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

/// Optimiser state for one parameter vector.
#[derive(Debug, Clone)]
pub struct AcceleratedAdagrad {
    rate: f64,
    momentum: f64,
    l1: f64,
    history: Vec<f64>,
    previous: Vec<f64>,
}

impl AcceleratedAdagrad {
    /// A new optimiser starting at `theta`: base step `rate`, Nesterov `momentum` in
    /// `[0, 1)`, L1 weight `l1 >= 0`.
    #[must_use]
    pub fn new(theta: &[f64], rate: f64, momentum: f64, l1: f64) -> Self {
        Self {
            rate,
            momentum,
            l1,
            history: vec![0.0; theta.len()],
            previous: theta.to_vec(),
        }
    }

    /// The look-ahead point `y = theta + momentum (theta - theta_prev)`, projected.
    pub fn look_ahead(&self, theta: &[f64], project: &mut impl FnMut(&mut [f64])) -> Vec<f64> {
        let mut y: Vec<f64> = theta
            .iter()
            .zip(&self.previous)
            .map(|(t, p)| t + self.momentum * (t - p))
            .collect();
        project(&mut y);
        y
    }

    /// Forgets the momentum (after a failed look-ahead).
    pub fn reset_momentum(&mut self, theta: &[f64]) {
        self.previous.copy_from_slice(theta);
    }

    /// One proximal Adagrad step from the look-ahead `y` with gradient `grad` (of the smooth
    /// part at `y`); updates `theta` in place. O(len).
    pub fn step(
        &mut self,
        theta: &mut [f64],
        y: &[f64],
        grad: &[f64],
        project: &mut impl FnMut(&mut [f64]),
    ) {
        self.previous.copy_from_slice(theta);
        for i in 0..theta.len() {
            self.history[i] += grad[i] * grad[i];
            let eta = self.rate / (self.history[i] + ADAGRAD_FLOOR).sqrt();
            let z = y[i] - eta * grad[i];
            let shrink = eta * self.l1;
            theta[i] = z.signum() * (z.abs() - shrink).max(0.0);
        }
        project(theta);
    }
}
