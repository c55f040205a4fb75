//! Spectral-radius estimation of a nonnegative matrix by shifted power iteration, with
//! Collatz–Wielandt bounds.

/// What the power iteration found about `rho(B)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Spectral {
    /// Best estimate of `rho(B)` (the growth rate of the iterates).
    pub estimate: f64,
    /// Rigorous lower bound: `min_{v_i > 0} (B v)_i / v_i` for a nonnegative `v` (subinvariance).
    pub lower: f64,
    /// Collatz–Wielandt upper bound `max_i (B v)_i / v_i` for a positive `v` (`+inf` if none).
    pub upper: f64,
    /// Whether the estimate settled (or the bounds met) before the iteration cap.
    pub converged: bool,
}

impl Spectral {
    /// Whether `rho(B) >= 1` is established: rigorously by the lower bound, or by a settled
    /// estimate.
    pub fn divergent(&self) -> bool {
        self.lower >= 1.0 || (self.converged && self.estimate >= 1.0) || self.estimate.is_nan()
    }
}

/// Power iteration on `B + alpha I` restricted to the `active` indices, where
/// `apply(v, w)` writes `w = B v` (entries of `v` outside `active` are zero and the matching
/// entries of `w` are ignored). The shift `alpha` (a tenth of the current estimate) keeps the
/// iterates positive and makes periodic (e.g. bipartite) matrices converge.
///
/// Stops when the Collatz–Wielandt bounds agree to 1e-9, when the estimate changes by less than
/// 1e-10 relative, or after `max_iterations` products. Cost: one `apply` per iteration.
pub(super) fn power_iteration(
    active: &[bool],
    max_iterations: usize,
    mut apply: impl FnMut(&[f64], &mut [f64]),
) -> Spectral {
    let n = active.len();
    let count = active.iter().filter(|&&a| a).count();
    if count == 0 {
        return Spectral { estimate: 0.0, lower: 0.0, upper: 0.0, converged: true };
    }
    let mut v: Vec<f64> = active.iter().map(|&a| if a { 1.0 / count as f64 } else { 0.0 }).collect();
    let mut w = vec![0.0; n];
    let mut result = Spectral { estimate: f64::NAN, lower: 0.0, upper: f64::INFINITY, converged: false };
    for _ in 0..max_iterations {
        apply(&v, &mut w);
        let (mut sum_v, mut sum_w) = (0.0, 0.0);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let mut all_positive = true;
        for i in 0..n {
            if !active[i] {
                continue;
            }
            let (vi, wi) = (v[i], w[i]);
            sum_v += vi;
            sum_w += wi;
            if vi > 0.0 {
                let r = wi / vi;
                lo = lo.min(r);
                hi = hi.max(r);
            } else {
                all_positive = false;
            }
        }
        let estimate = sum_w / sum_v;
        if !estimate.is_finite() || !lo.is_finite() {
            // Overflow: the matrix has huge entries, so its spectral radius is huge too.
            return Spectral { estimate: f64::INFINITY, lower: result.lower, upper: f64::INFINITY, converged: true };
        }
        result.lower = result.lower.max(lo);
        if all_positive {
            result.upper = result.upper.min(hi);
        }
        let settled = (estimate - result.estimate).abs() <= 1e-10 * estimate.max(1e-3);
        result.estimate = estimate.clamp(result.lower, result.upper.max(result.lower));
        if settled || result.upper - result.lower <= 1e-9 * result.upper.max(1e-12) {
            result.converged = true;
            return result;
        }
        let alpha = 0.1 * estimate.max(1e-3);
        let mut total = 0.0;
        for i in 0..n {
            v[i] = if active[i] { w[i] + alpha * v[i] } else { 0.0 };
            total += v[i];
        }
        let scale = 1.0 / total;
        v.iter_mut().for_each(|x| *x *= scale);
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dense_apply(b: &[Vec<f64>]) -> impl FnMut(&[f64], &mut [f64]) + '_ {
        move |v, w| {
            for (wi, row) in w.iter_mut().zip(b) {
                *wi = row.iter().zip(v).map(|(a, x)| a * x).sum();
            }
        }
    }

    #[test]
    fn known_spectra() {
        // Bipartite 2-cycle with weights 0.5 and 2: rho = 1 (periodic, needs the shift).
        let b = vec![vec![0.0, 0.5], vec![2.0, 0.0]];
        let s = power_iteration(&[true, true], 1000, dense_apply(&b));
        assert!(s.converged && (s.estimate - 1.0).abs() < 1e-8, "{s:?}");
        assert!(s.lower <= 1.0 + 1e-12 && s.upper >= 1.0 - 1e-12);
        // Triangular (reducible): rho = max diagonal = 0.7.
        let b = vec![vec![0.7, 0.3, 0.0], vec![0.0, 0.2, 0.5], vec![0.0, 0.0, 0.4]];
        let s = power_iteration(&[true; 3], 5000, dense_apply(&b));
        assert!((s.estimate - 0.7).abs() < 1e-6, "{s:?}");
        assert!(s.lower <= 0.7 + 1e-12 && s.upper >= 0.7 - 1e-12);
        // Inactive entries are ignored; empty matrices have radius 0.
        let b = vec![vec![0.5, 9.0], vec![9.0, 9.0]];
        let s = power_iteration(&[true, false], 100, dense_apply(&b));
        assert!((s.estimate - 0.5).abs() < 1e-9, "{s:?}");
        let s = power_iteration(&[false, false], 100, dense_apply(&b));
        assert!(s.estimate.abs() < f64::EPSILON && !s.divergent());
        // A self-loop above 1 is divergent by the rigorous bound.
        let b = vec![vec![1.5]];
        assert!(power_iteration(&[true], 3, dense_apply(&b)).divergent());
    }
}
