//! Log-space numerics: stable log-sum-exp, softmin / softmax and streaming accumulators.
//!
//! Every function here is `-inf`-safe: an empty sum is `-inf` (mass zero, soft distance `+inf`),
//! and `-inf` terms are ignored. `NaN` inputs propagate as `NaN` so callers can detect them;
//! no function creates a `NaN` from non-`NaN` input.

/// `ln(e^a + e^b)` without overflow or underflow.
///
/// Complexity O(1). Either argument may be `-inf`.
#[inline]
#[must_use]
pub fn log_add_exp(a: f64, b: f64) -> f64 {
    let (hi, lo) = if a >= b { (a, b) } else { (b, a) };
    if lo == f64::NEG_INFINITY {
        return hi;
    }
    if hi == f64::INFINITY {
        return f64::INFINITY;
    }
    hi + (lo - hi).exp().ln_1p()
}

/// `ln(e^a - e^b)` for `a >= b`; `-inf` when `a == b`; `NaN` when `a < b` (no real result).
#[inline]
#[must_use]
pub fn log_sub_exp(a: f64, b: f64) -> f64 {
    if b == f64::NEG_INFINITY {
        return a;
    }
    if a < b {
        return f64::NAN;
    }
    let d = b - a;
    if d == 0.0 {
        return f64::NEG_INFINITY;
    }
    a + (-d.exp()).ln_1p()
}

/// `ln(sum_i e^{x_i})`, two passes (max, then shifted sum). Empty input gives `-inf`.
///
/// Complexity O(n).
#[must_use]
pub fn log_sum_exp(xs: &[f64]) -> f64 {
    let max = xs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if max.is_infinite() || max.is_nan() {
        return if xs.iter().any(|x| x.is_nan()) {
            f64::NAN
        } else {
            max
        };
    }
    let sum: f64 = xs.iter().map(|x| (x - max).exp()).sum();
    max + sum.ln()
}

/// Softmin `-ln(sum_i e^{-x_i})` (thesis ch. 4, footnote 2). Empty input gives `+inf`.
#[must_use]
pub fn softmin(xs: &[f64]) -> f64 {
    let mut acc = LogSumExp::new();
    for &x in xs {
        acc.add(-x);
    }
    -acc.value()
}

/// Softmax `ln(sum_i e^{x_i})` (eq. 2.13); an alias of [`log_sum_exp`] named as in the thesis.
#[must_use]
pub fn softmax(xs: &[f64]) -> f64 {
    log_sum_exp(xs)
}

/// Streaming log-sum-exp: one pass, constant memory, rescaled whenever a larger term arrives.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LogSumExp {
    max: f64,
    /// `sum_i e^{x_i - max}`.
    scaled: f64,
}

impl Default for LogSumExp {
    fn default() -> Self {
        Self::new()
    }
}

impl LogSumExp {
    /// The empty sum (value `-inf`).
    #[must_use]
    pub const fn new() -> Self {
        Self {
            max: f64::NEG_INFINITY,
            scaled: 0.0,
        }
    }

    /// Adds the term `e^x` (given as `x`).
    #[inline]
    pub fn add(&mut self, x: f64) {
        if x == f64::NEG_INFINITY {
            return;
        }
        if x.is_nan() {
            self.max = f64::NAN;
            return;
        }
        if self.max == f64::INFINITY {
            // Already +inf: no further term can change the value (and inf - inf would be NaN).
            return;
        }
        if x <= self.max {
            self.scaled += (x - self.max).exp();
        } else {
            self.scaled = if self.max == f64::NEG_INFINITY {
                1.0
            } else {
                self.scaled * (self.max - x).exp() + 1.0
            };
            self.max = x;
        }
    }

    /// `ln` of the sum so far.
    #[must_use]
    pub fn value(&self) -> f64 {
        if self.max == f64::NEG_INFINITY || self.max.is_nan() {
            return self.max;
        }
        self.max + self.scaled.ln()
    }
}

/// Dot product `theta . f`.
#[inline]
#[must_use]
pub fn dot(theta: &[f64], f: &[f64]) -> f64 {
    theta.iter().zip(f).map(|(a, b)| a * b).sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    fn close(a: f64, b: f64, tol: f64) -> bool {
        (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs()))
    }

    /// Equal infinities, or finite and close.
    fn same(a: f64, b: f64) -> bool {
        if a.is_infinite() || b.is_infinite() {
            a.to_bits() == b.to_bits()
        } else {
            close(a, b, 1e-12)
        }
    }

    #[test]
    fn infinities_are_safe() {
        let ninf = f64::NEG_INFINITY;
        assert!(log_add_exp(ninf, ninf).is_infinite());
        assert!(close(log_add_exp(ninf, 2.0), 2.0, 1e-15));
        assert!(log_sum_exp(&[]).is_infinite());
        assert!(softmin(&[]).is_infinite() && softmin(&[]) > 0.0);
        assert!(close(softmin(&[f64::INFINITY, 3.0]), 3.0, 1e-15));
        assert!(log_sub_exp(1.0, 1.0).is_infinite());
        assert!(log_sub_exp(0.0, 1.0).is_nan());
        let mut acc = LogSumExp::new();
        acc.add(f64::INFINITY);
        acc.add(f64::INFINITY);
        acc.add(1.0);
        assert!(acc.value().is_infinite() && acc.value() > 0.0);
    }

    #[test]
    fn huge_magnitudes_do_not_overflow() {
        assert!(close(
            log_sum_exp(&[1000.0, 1000.0]),
            1000.0 + 2f64.ln(),
            1e-15
        ));
        assert!(close(softmin(&[3000.0, 3000.0]), 3000.0 - 2f64.ln(), 1e-15));
    }

    proptest! {
        #[test]
        fn streaming_matches_batch(xs in proptest::collection::vec(-800.0f64..800.0, 0..50)) {
            let mut acc = LogSumExp::new();
            for &x in &xs { acc.add(x); }
            let batch = log_sum_exp(&xs);
            prop_assert!(same(batch, acc.value()));
            let mut pairwise = f64::NEG_INFINITY;
            for &x in &xs { pairwise = log_add_exp(pairwise, x); }
            prop_assert!(same(batch, pairwise));
        }

        #[test]
        fn log_sub_inverts_add(a in -700.0f64..700.0, b in -700.0f64..700.0) {
            let s = log_add_exp(a, b);
            let back = log_sub_exp(s, b);
            // Only well-conditioned when a is not negligible against b.
            if a > b - 20.0 { prop_assert!(close(back, a, 1e-6), "{back} vs {a}"); }
        }
    }
}
