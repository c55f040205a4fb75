//! The dense exact method: one in-place LU factorisation of the soft adjacency system.

use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::{factor, solve};
use faer::{MatMut, MatRef, Par};
use rayon::prelude::*;

use super::spectral::power_iteration;
use super::{
    CostCache, ExactOptions, ExactSolution, co_reachable, compact, divergent, enumerate, finish, unreachable,
    validate,
};
use crate::error::{Error, Result};
use crate::graph::{Successors, TransitionFeatures};
use crate::numerics::log_add_exp;

/// Largest number of power-iteration products the dense method spends on its spectral-radius
/// estimate (each one reads the whole matrix).
const DENSE_POWER_ITERATIONS: usize = 100;

/// Exact inference by a dense direct solve (eq. 4.6), for graphs with up to a few ten thousand
/// relevant states; `G::State` values are enumerated breadth-first from the start.
///
/// Steps, with `n` relevant states:
/// 1. enumerate the reachable states (`O(edges)`, sequential) and keep those that can reach a
///    goal; fail with [`Error::GoalUnreachable`] if the start cannot;
/// 2. fill one `n x n` column-major matrix straight from [`Successors::successors`] (in
///    parallel, one column per state, no edge list): the log soft adjacency
///    `ln A(s, t) = ln sum_a exp(-cost(s, a)) p(t | s, a)`;
/// 3. compute hard distances `d(s)` from the start on it (`O(n^2)` Dijkstra, negative
///    lengths clamped to 0) and overwrite it, in place, with `K = (I - A')^T` where
///    `A' = D A D^{-1}`, `D = diag(e^{-d})`: a similarity transform, so `A'` has the spectrum of
///    `A` but entries at most 1, and the solutions below stay in floating-point range;
/// 4. estimate `rho(A)` by power iteration (at most 100 products) and fail with
///    [`Error::Divergent`] if it is `>= 1`;
/// 5. factor `K` in place (faer partial-pivoting LU, all rayon threads) and solve
///    `K^T x~ = e^{d* - d} e_goals` and `K y~ = e_start` (`d*` the nearest goal's hard distance),
///    so that `h_soft = -ln x~ - d + d*` and `d_soft = d - ln y~`;
/// 6. fail with [`Error::Divergent`] if a mass is non-finite or clearly negative (a nonnegative
///    solution exists iff `rho < 1`), then sum expected features if requested (parallel,
///    `O(edges)`).
///
/// Memory: the matrix (`8 n^2` bytes; 3.2 GB for `n = 20,000`) plus `O(n^2 / 8)` bytes of
/// predecessor bits during enumeration (freed before the matrix is allocated) and `O(n)` vectors.
/// Time: `O(n^3)` for the factorisation, `O(edges)` for the rest.
///
/// Accuracy: the solve is normwise backward stable, so each scaled mass is accurate relative to
/// the largest one. States whose paths cost far more than the best path (`d + h_soft - d*`
/// beyond ~30 nats) get correspondingly less accurate `h_soft`, and those beyond the `f64`
/// resolution (~36 nats, where the solve returns rounding noise) get `h_soft = +inf`; their
/// share of `Z` is below `1e-15`. Use [`sparse`](super::sparse) for entrywise accuracy.
///
/// Fails with [`Error::TooLarge`] beyond `options.max_states` reachable states or if the matrix
/// cannot be allocated, [`Error::NonFinite`] on a non-finite cost, and
/// [`Error::InvalidParameter`] on a bad `theta` or options.
pub fn dense<G>(graph: &G, theta: &[f64], options: &ExactOptions) -> Result<ExactSolution<G::State>>
where
    G: Successors + TransitionFeatures + Sync,
{
    let started = Instant::now();
    validate(graph, theta, options)?;

    // 1. Reachable states, with predecessor bit rows for the co-reachability search.
    let mut pred: Vec<Vec<u64>> = vec![Vec::new()];
    let reach = enumerate(graph, options.max_states, |from, _, _, to| {
        let to = to as usize;
        if pred.len() <= to {
            pred.resize_with(to + 1, Vec::new);
        }
        let row = &mut pred[to];
        let word = from as usize / 64;
        if row.len() <= word {
            row.resize(word + 1, 0);
        }
        row[word] |= 1u64 << (from % 64);
        Ok(())
    })?;
    pred.resize_with(reach.states.len(), Vec::new);
    let relevant = co_reachable(&reach.goal, |t, visit| {
        for (w, &word) in pred[t].iter().enumerate() {
            let mut bits = word;
            while bits != 0 {
                visit(w * 64 + bits.trailing_zeros() as usize);
                bits &= bits - 1;
            }
        }
    });
    drop(pred);
    if !relevant[0] {
        return Err(unreachable(&reach.states[0]));
    }
    let (kept, position) = compact(&relevant);
    let n = kept.len();
    let goal: Vec<bool> = kept.iter().map(|&i| reach.goal[i as usize]).collect();

    // 2. The log soft adjacency, column s = row s of ln A.
    let mut matrix: Vec<f64> = Vec::new();
    let cells = n.checked_mul(n).ok_or(Error::TooLarge { limit: n - 1 })?;
    matrix.try_reserve_exact(cells).map_err(|_| Error::TooLarge { limit: n - 1 })?;
    matrix.par_extend(rayon::iter::repeat_n(f64::NEG_INFINITY, cells));
    matrix.par_chunks_mut(n).enumerate().try_for_each_init(Vec::new, |buf, (j, column)| -> Result<()> {
        let old = kept[j] as usize;
        if reach.goal[old] {
            return Ok(());
        }
        let s = reach.states[old];
        buf.clear();
        graph.successors(&s, buf);
        let mut cache = CostCache::new();
        for tr in buf.iter() {
            if tr.log_prob == f64::NEG_INFINITY {
                continue;
            }
            let Some(&t) = reach.index.get(&tr.next) else { continue };
            let i = position[t as usize];
            if i == u32::MAX {
                continue;
            }
            let lw = cache.log_weight(graph, &s, tr, theta)?;
            let cell = &mut column[i as usize];
            *cell = log_add_exp(*cell, lw);
        }
        Ok(())
    })?;

    // 3. Hard distances from the start and the scaled system matrix K = (I - A')^T.
    let d = dijkstra_dense(&matrix, n);
    if let Some(i) = d.iter().position(|x| !x.is_finite()) {
        return Err(Error::NonFinite {
            what: format!(
                "state {:?} was reachable when enumerated but not when the matrix was filled (successors changed between calls)",
                reach.states[kept[i] as usize]
            ),
        });
    }
    matrix.par_chunks_mut(n).enumerate().for_each(|(j, column)| {
        let dj = d[j];
        for (i, cell) in column.iter_mut().enumerate() {
            let a = if *cell == f64::NEG_INFINITY { 0.0 } else { (*cell + d[i] - dj).exp() };
            *cell = if i == j { 1.0 - a } else { -a };
        }
    });

    // 4. Spectral radius of A' on the non-goal states: (A' v)_j = v_j - K[:, j] . v.
    let active: Vec<bool> = goal.iter().map(|g| !g).collect();
    let spectral = power_iteration(&active, options.max_iterations.min(DENSE_POWER_ITERATIONS), |v, w| {
        w.par_iter_mut().zip(matrix.par_chunks(n)).enumerate().for_each(|(j, (wj, column))| {
            *wj = if active[j] { v[j] - fast_dot(column, v) } else { 0.0 };
        });
    });
    if spectral.divergent() {
        return Err(divergent(
            spectral.estimate.max(spectral.lower),
            format!("power iteration on the soft adjacency of the {n} states between start and goal"),
        ));
    }

    // 5. Factor in place and solve both systems.
    let par = Par::rayon(0);
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut scratch = MemBuffer::new(
        factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default())
            .or(solve::solve_in_place_scratch::<usize, f64>(n, 1, par))
            .or(solve::solve_transpose_in_place_scratch::<usize, f64>(n, 1, par)),
    );
    let (_, perm_ref) = factor::lu_in_place(
        MatMut::from_column_major_slice_mut(&mut matrix, n, n),
        &mut perm,
        &mut perm_inv,
        par,
        MemStack::new(&mut scratch),
        Default::default(),
    );
    let lu = MatRef::from_column_major_slice(&matrix, n, n);
    let d_star = (0..n).filter(|&i| goal[i]).map(|i| d[i]).fold(f64::INFINITY, f64::min);
    let mut x: Vec<f64> = (0..n).map(|i| if goal[i] { (d_star - d[i]).exp() } else { 0.0 }).collect();
    solve::solve_transpose_in_place(
        lu,
        lu,
        perm_ref,
        MatMut::from_column_major_slice_mut(&mut x, n, 1),
        par,
        MemStack::new(&mut scratch),
    );
    let mut y = vec![0.0; n];
    y[0] = 1.0;
    solve::solve_in_place(
        lu,
        lu,
        perm_ref,
        MatMut::from_column_major_slice_mut(&mut y, n, 1),
        par,
        MemStack::new(&mut scratch),
    );
    drop(matrix);

    // 6. Check the masses and convert to soft values.
    let rho = spectral.estimate;
    check_masses(&x, "goal", rho)?;
    check_masses(&y, "start", rho)?;
    if x[0] <= 0.0 {
        return Err(divergent(rho, "the start's goal mass is not positive".into()));
    }
    let h_soft: Vec<f64> =
        (0..n).map(|i| if goal[i] { 0.0 } else { soft_value(x[i]) - d[i] + d_star }).collect();
    let d_soft: Vec<f64> = (0..n).map(|i| d[i] + soft_value(y[i])).collect();
    let states: Vec<G::State> = kept.iter().map(|&i| reach.states[i as usize]).collect();
    let solution = ExactSolution::new(states, -h_soft[0], h_soft, d_soft, rho.min(1.0 - f64::EPSILON));
    finish(graph, theta, options, solution, &goal, reach.transitions, started)
}

/// `-ln m` for a mass `m` known to be at least rounding noise below zero; `+inf` at or below 0.
fn soft_value(mass: f64) -> f64 {
    if mass > 0.0 { -mass.ln() } else { f64::INFINITY }
}

/// Fails unless every mass is finite and none is negative beyond rounding noise (relative to
/// the largest).
fn check_masses(masses: &[f64], which: &str, rho: f64) -> Result<()> {
    if let Some(i) = masses.iter().position(|m| !m.is_finite()) {
        return Err(divergent(rho, format!("the LU solve for the {which} masses gave a non-finite value at state #{i} (singular system)")));
    }
    let largest = masses.iter().fold(0.0f64, |a, m| a.max(m.abs()));
    let noise = 1e-9 * largest;
    if let Some((i, m)) = masses.iter().enumerate().find(|(_, m)| **m < -noise) {
        return Err(divergent(
            rho,
            format!("the LU solve for the {which} masses gave a negative mass {m:e} at state #{i}, so no finite solution exists"),
        ));
    }
    Ok(())
}

/// Hard shortest distances from state 0 over the lengths `max(0, -ln A(s, t))` stored
/// column-wise (`matrix[s * n + t] = ln A(s, t)`); `O(n^2)`, `+inf` if unreachable.
fn dijkstra_dense(matrix: &[f64], n: usize) -> Vec<f64> {
    let mut d = vec![f64::INFINITY; n];
    let mut done = vec![false; n];
    d[0] = 0.0;
    for _ in 0..n {
        let mut best = usize::MAX;
        let mut best_d = f64::INFINITY;
        for (i, (&di, &fin)) in d.iter().zip(&done).enumerate() {
            if !fin && di < best_d {
                best = i;
                best_d = di;
            }
        }
        if best == usize::MAX {
            break;
        }
        done[best] = true;
        let column = &matrix[best * n..(best + 1) * n];
        for (di, &lw) in d.iter_mut().zip(column) {
            let candidate = best_d + (-lw).max(0.0);
            if candidate < *di {
                *di = candidate;
            }
        }
    }
    d
}

/// A dot product with eight independent accumulators, so that it vectorises.
fn fast_dot(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0f64; 8];
    let (ca, cb) = (a.chunks_exact(8), b.chunks_exact(8));
    let tail: f64 = ca.remainder().iter().zip(cb.remainder()).map(|(x, y)| x * y).sum();
    for (x, y) in ca.zip(cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    acc.iter().sum::<f64>() + tail
}
