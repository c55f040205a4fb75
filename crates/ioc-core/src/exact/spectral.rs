//! Spectral radius of a nonnegative matrix: strongly connected components, then shifted power
//! iteration with Collatz–Wielandt bounds on each one.
//!
//! `rho(B)` is the largest `rho(B_C)` over the strongly connected components `C` of `B`'s graph
//! (order the states by components and `B` is block triangular). A component without a cycle
//! (one state, no self-loop) has radius 0, so an acyclic graph has radius exactly 0. On an
//! irreducible block, power iteration on `B_C + alpha I` (the shift makes it primitive, so
//! periodic blocks converge too) drives the Collatz–Wielandt bounds
//! `min_i (B v)_i / v_i <= rho <= max_i (B v)_i / v_i` (valid for every positive `v`) together.

use rayon::prelude::*;

/// A nonnegative square matrix, row by row, as the spectral estimate reads it.
pub(super) trait Rows: Sync {
    /// Number of rows (and columns).
    fn len(&self) -> usize;
    /// Number of slots of row `s`; each slot holds at most one column.
    fn slots(&self, s: usize) -> usize;
    /// The column of slot `k` of row `s`, if that entry is nonzero.
    fn entry(&self, s: usize, k: usize) -> Option<usize>;
    /// `sum_t B(s, t) v(t)`.
    fn row_dot(&self, s: usize, v: &[f64]) -> f64;
    /// `w[k] = (B v)[component[k]]` for a `v` that is zero outside `component`. The default
    /// calls [`row_dot`](Self::row_dot) per row, in parallel when `parallel`.
    fn product(&self, component: &[u32], v: &[f64], w: &mut [f64], parallel: bool) {
        if parallel {
            w.par_iter_mut()
                .zip(component.par_iter())
                .for_each(|(wi, &s)| *wi = self.row_dot(s as usize, v));
        } else {
            for (wi, &s) in w.iter_mut().zip(component) {
                *wi = self.row_dot(s as usize, v);
            }
        }
    }
}

/// What the power iteration found about `rho(B)`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(super) struct Spectral {
    /// Best estimate of `rho(B)`.
    pub estimate: f64,
    /// Rigorous lower bound (Collatz–Wielandt / subinvariance on one component).
    pub lower: f64,
    /// Rigorous upper bound (Collatz–Wielandt on every component).
    pub upper: f64,
    /// Whether every component's bounds met (or its estimate settled) before the cap.
    pub converged: bool,
}

impl Spectral {
    /// Whether `rho(B) >= 1` is established: rigorously by the lower bound, or by a settled
    /// estimate.
    pub fn divergent(&self) -> bool {
        self.lower >= 1.0 || (self.converged && self.estimate >= 1.0) || self.estimate.is_nan()
    }
}

/// Work (multiply-adds) above which a power-iteration product runs in parallel.
const PARALLEL_WORK: usize = 1 << 16;

/// Estimates `rho(B)` to relative accuracy `tolerance` (the gap between the bounds), with at
/// most `max_iterations` products per component.
/// Cost: `O(slots)` for the components, then `O(iterations * slots)` per component with a cycle.
pub(super) fn spectral_radius<R: Rows>(
    rows: &R,
    max_iterations: usize,
    tolerance: f64,
) -> Spectral {
    let mut total = Spectral {
        estimate: 0.0,
        lower: 0.0,
        upper: 0.0,
        converged: true,
    };
    let mut v = vec![0.0; rows.len()];
    for component in cyclic_components(rows) {
        let s = power_iteration(rows, &component, max_iterations, tolerance, &mut v);
        total.estimate = total.estimate.max(s.estimate);
        total.lower = total.lower.max(s.lower);
        total.upper = total.upper.max(s.upper);
        total.converged &= s.converged;
        if total.estimate.is_nan() || total.lower >= 1.0 {
            break;
        }
    }
    total
}

/// The strongly connected components that contain a cycle (two or more states, or a
/// self-loop), by an iterative Tarjan search. `O(slots)` time, `O(states)` memory.
fn cyclic_components<R: Rows>(rows: &R) -> Vec<Vec<u32>> {
    const NONE: u32 = u32::MAX;
    let n = rows.len();
    let mut index = vec![NONE; n];
    let mut low = vec![0u32; n];
    let mut on_stack = vec![false; n];
    let mut self_loop = vec![false; n];
    let mut stack: Vec<u32> = Vec::new();
    let mut frames: Vec<(u32, usize)> = Vec::new();
    let mut next = 0u32;
    let mut components = Vec::new();
    for root in 0..n {
        if index[root] != NONE {
            continue;
        }
        index[root] = next;
        low[root] = next;
        next += 1;
        stack.push(root as u32);
        on_stack[root] = true;
        frames.push((root as u32, 0));
        while let Some(&(v, k)) = frames.last() {
            let v = v as usize;
            if k < rows.slots(v) {
                if let Some(frame) = frames.last_mut() {
                    frame.1 += 1;
                }
                let Some(w) = rows.entry(v, k) else { continue };
                if w == v {
                    self_loop[v] = true;
                }
                if index[w] == NONE {
                    index[w] = next;
                    low[w] = next;
                    next += 1;
                    stack.push(w as u32);
                    on_stack[w] = true;
                    frames.push((w as u32, 0));
                } else if on_stack[w] {
                    low[v] = low[v].min(index[w]);
                }
            } else {
                frames.pop();
                if let Some(&(parent, _)) = frames.last() {
                    let p = parent as usize;
                    low[p] = low[p].min(low[v]);
                }
                if low[v] == index[v] {
                    let mut component = Vec::new();
                    while let Some(w) = stack.pop() {
                        on_stack[w as usize] = false;
                        component.push(w);
                        if w as usize == v {
                            break;
                        }
                    }
                    if component.len() > 1 || self_loop[v] {
                        // In index order, so products read rows and vectors sequentially.
                        component.sort_unstable();
                        components.push(component);
                    }
                }
            }
        }
    }
    components
}

/// Power iteration on `B_C + alpha I` for one component `C`. The shift starts at 1% of the
/// current estimate (fast for aperiodic blocks, whose other eigenvalues it barely lifts) and
/// doubles every 8 products up to half of it (so periodic blocks converge too). `v` is zero on
/// entry and on exit. Stops when the bounds agree to `tolerance` relative, when the estimate
/// changes by less than `tolerance / 10` relative, or after `max_iterations` products.
fn power_iteration<R: Rows>(
    rows: &R,
    component: &[u32],
    max_iterations: usize,
    tolerance: f64,
    v: &mut [f64],
) -> Spectral {
    let count = component.len();
    let work: usize = component.iter().map(|&s| rows.slots(s as usize)).sum();
    for &s in component {
        v[s as usize] = 1.0 / count as f64;
    }
    let mut w = vec![0.0; count];
    let mut result = Spectral {
        estimate: f64::NAN,
        lower: 0.0,
        upper: f64::INFINITY,
        converged: false,
    };
    for iteration in 0..max_iterations {
        rows.product(component, v, &mut w, work >= PARALLEL_WORK);
        let (mut sum_v, mut sum_w) = (0.0, 0.0);
        let (mut lo, mut hi) = (f64::INFINITY, 0.0f64);
        let mut all_positive = true;
        for (&wi, &s) in w.iter().zip(component) {
            let vi = v[s as usize];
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
            // Overflow: the block has huge entries, so its spectral radius is huge too.
            result = Spectral {
                estimate: f64::INFINITY,
                lower: result.lower,
                upper: f64::INFINITY,
                converged: true,
            };
            break;
        }
        result.lower = result.lower.max(lo);
        if all_positive {
            result.upper = result.upper.min(hi);
        }
        let settled = (estimate - result.estimate).abs() <= 0.1 * tolerance * estimate.max(1e-3);
        result.estimate = estimate.clamp(result.lower, result.upper.max(result.lower));
        if settled || result.upper - result.lower <= tolerance * result.upper.max(1e-12) {
            result.converged = true;
            break;
        }
        let alpha =
            estimate.max(1e-3) * (0.01 * f64::from(1u32 << (iteration / 8).min(6))).min(0.5);
        let mut total = 0.0;
        for (&wi, &s) in w.iter().zip(component) {
            let x = wi + alpha * v[s as usize];
            v[s as usize] = x;
            total += x;
        }
        let scale = 1.0 / total;
        for &s in component {
            v[s as usize] *= scale;
        }
    }
    for &s in component {
        v[s as usize] = 0.0;
    }
    result
}

#[cfg(test)]
mod tests {
    use super::*;

    struct Dense(Vec<Vec<f64>>);
    impl Rows for Dense {
        fn len(&self) -> usize {
            self.0.len()
        }
        fn slots(&self, _s: usize) -> usize {
            self.0.len()
        }
        fn entry(&self, s: usize, k: usize) -> Option<usize> {
            (self.0[s][k] != 0.0).then_some(k)
        }
        fn row_dot(&self, s: usize, v: &[f64]) -> f64 {
            self.0[s].iter().zip(v).map(|(a, x)| a * x).sum()
        }
    }

    fn radius(b: Vec<Vec<f64>>) -> Spectral {
        spectral_radius(&Dense(b), 5000, 1e-9)
    }

    #[test]
    fn known_spectra() {
        // Bipartite 2-cycles (periodic, need the shift): rho = sqrt(0.5 * 2.2) and sqrt(0.5 * 1.6).
        let s = radius(vec![vec![0.0, 0.5], vec![2.2, 0.0]]);
        assert!(
            s.converged && (s.estimate - 1.1f64.sqrt()).abs() < 1e-8,
            "{s:?}"
        );
        assert!(
            s.lower <= 1.1f64.sqrt() + 1e-12 && s.upper >= 1.1f64.sqrt() - 1e-12 && s.divergent()
        );
        let s = radius(vec![vec![0.0, 0.5], vec![1.6, 0.0]]);
        assert!(
            s.converged
                && (s.estimate - 0.8f64.sqrt()).abs() < 1e-8
                && s.upper < 1.0
                && !s.divergent(),
            "{s:?}"
        );
        // Triangular (reducible): rho = max diagonal = 0.7, found exactly per component.
        let s = radius(vec![
            vec![0.7, 0.3, 0.0],
            vec![0.0, 0.2, 0.5],
            vec![0.0, 0.0, 0.4],
        ]);
        assert!((s.estimate - 0.7).abs() < 1e-12 && s.converged, "{s:?}");
        assert!(s.lower <= 0.7 + 1e-12 && s.upper >= 0.7 - 1e-12);
        // Acyclic: exactly 0. A sink cycle downstream of a chain: its own radius.
        let s = radius(vec![
            vec![0.0, 5.0, 1.0],
            vec![0.0, 0.0, 3.0],
            vec![0.0, 0.0, 0.0],
        ]);
        assert!(s.estimate.abs() < f64::EPSILON && s.upper.abs() < f64::EPSILON && !s.divergent());
        let s = radius(vec![
            vec![0.0, 9.0, 0.0, 0.0],
            vec![0.0, 0.0, 1.0, 0.0],
            vec![0.0, 0.0, 0.0, 0.3],
            vec![0.0, 0.0, 0.3, 0.0],
        ]);
        assert!(
            (s.estimate - 0.3).abs() < 1e-9 && s.lower <= 0.3 + 1e-12 && s.upper >= 0.3 - 1e-12,
            "{s:?}"
        );
        // A self-loop above 1 is divergent by the rigorous bound.
        assert!(radius(vec![vec![1.5]]).divergent());
        assert!(radius(vec![vec![0.0; 3]; 3]).estimate.abs() < f64::EPSILON);
    }
}
