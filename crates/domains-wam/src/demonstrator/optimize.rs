//! Covariant (CHOMP-style) gradient descent on a fixed-rate joint trajectory.
//!
//! The trajectory `q_0..q_{n-1}` (fixed ends, at rest: padded with `q_{-1} = q_0`,
//! `q_n = q_{n-1}`) has the cost
//! `U = w / (2 dt^3) sum_{k=0}^{n-1} |q_{k+1} - 2 q_k + q_{k-1}|^2 + dt sum_{k=1}^{n-2} c_k(q_k)`:
//! the time integral of the squared acceleration plus the time integral of the per-sample
//! cost ([`super::cost::CostModel`]). Steps follow the gradient in the metric
//! `M = (w / dt^3) A + mu I`, `d = -M^{-1} grad U`, with `A = K^T K` (`K` the
//! second-difference matrix on the interior samples): the metric of the smoothness term
//! spreads a local push over a smooth stretch of the trajectory instead of denting one sample
//! (Ratliff et al., CHOMP, 2009); the damping `mu` bounds the step of trajectory-wide pulls,
//! to which `A` alone is nearly blind (its smallest eigenvalue is about `(pi / n)^4`). `M` is
//! pentadiagonal: its banded Cholesky factor costs O(n) and each solve O(n) per joint. Each
//! step is accepted by Armijo backtracking, so the cost never increases.

use super::cost::CostModel;
use crate::config::{Config, DOF, JointLimits};

/// Per-joint largest change of any sample in one step (radians): keeps steps local where the
/// hinge costs are only piecewise smooth.
const MAX_STEP: f64 = 0.15;

/// One value per interior sample and joint.
type Rows = Vec<[f64; DOF]>;

/// The smoothness term's value; its gradient for the interior samples is added to `grad`.
fn smoothness(traj: &[[f64; DOF]], scale: f64, grad: &mut [[f64; DOF]]) -> f64 {
    let n = traj.len();
    let mut acc = vec![[0.0; DOF]; n];
    let mut value = 0.0;
    for (k, a) in acc.iter_mut().enumerate() {
        // At rest before the first and after the last sample.
        let (prev, cur, next) = (
            &traj[k.saturating_sub(1)],
            &traj[k],
            &traj[(k + 1).min(n - 1)],
        );
        for i in 0..DOF {
            a[i] = next[i] - 2.0 * cur[i] + prev[i];
            value += a[i] * a[i];
        }
    }
    for j in 1..n - 1 {
        for i in 0..DOF {
            grad[j - 1][i] += scale * (acc[j - 1][i] - 2.0 * acc[j][i] + acc[j + 1][i]);
        }
    }
    0.5 * scale * value
}

/// Row `row` of `K`: `(interior column, coefficient)` for the samples `row - 1`, `row`,
/// `row + 1` (coefficients +1, -2, +1) that are interior, i.e. in `1..=n-2`.
fn k_row(row: usize, n: usize) -> ([(usize, f64); 3], usize) {
    let mut entries = [(0usize, 0.0f64); 3];
    let mut len = 0;
    for (j, coef) in [
        (row.checked_sub(1), 1.0),
        (Some(row), -2.0),
        (Some(row + 1), 1.0),
    ] {
        if let Some(j) = j.filter(|&j| j >= 1 && j + 2 <= n) {
            entries[len] = (j - 1, coef);
            len += 1;
        }
    }
    (entries, len)
}

/// The band of `A = K^T K` on the `n - 2` interior samples: row `i` holds
/// `[A(i, i-2), A(i, i-1), A(i, i)]` (zero outside the matrix).
fn metric_band(n: usize) -> Vec<[f64; 3]> {
    let m = n - 2;
    let mut band = vec![[0.0; 3]; m];
    for row in 0..n {
        let (entries, len) = k_row(row, n);
        for &(a, ca) in &entries[..len] {
            for &(b, cb) in &entries[..len] {
                if b <= a && a - b <= 2 {
                    band[a][2 - (a - b)] += ca * cb;
                }
            }
        }
    }
    band
}

/// Banded Cholesky factor `L` (row `i`: `[L(i, i-2), L(i, i-1), L(i, i)]`) of a symmetric
/// positive definite pentadiagonal matrix; `None` if it is not positive definite.
fn band_cholesky(band: &[[f64; 3]]) -> Option<Vec<[f64; 3]>> {
    let m = band.len();
    let mut l = vec![[0.0; 3]; m];
    for i in 0..m {
        for j in i.saturating_sub(2)..=i {
            // sum_{k < j, |i-k|, |j-k| <= 2} L(i, k) L(j, k)
            let mut s = band[i][2 - (i - j)];
            for k in i.saturating_sub(2)..j {
                s -= l[i][2 - (i - k)] * l[j][2 - (j - k)];
            }
            if i == j {
                if !(s > 0.0 && s.is_finite()) {
                    return None;
                }
                l[i][2] = s.sqrt();
            } else {
                l[i][2 - (i - j)] = s / l[j][2];
            }
        }
    }
    Some(l)
}

/// Solves `L L^T x = b` for every joint column, in place.
fn band_solve(l: &[[f64; 3]], b: &mut [[f64; DOF]]) {
    let m = l.len();
    for i in 0..m {
        let (done, rest) = b.split_at_mut(i);
        for (c, v) in rest[0].iter_mut().enumerate() {
            let mut s = *v;
            for k in i.saturating_sub(2)..i {
                s -= l[i][2 - (i - k)] * done[k][c];
            }
            *v = s / l[i][2];
        }
    }
    for i in (0..m).rev() {
        let (head, done) = b.split_at_mut(i + 1);
        for (c, v) in head[i].iter_mut().enumerate() {
            let mut s = *v;
            for k in i + 1..(i + 3).min(m) {
                s -= l[k][2 - (k - i)] * done[k - i - 1][c];
            }
            *v = s / l[i][2];
        }
    }
}

/// Total cost and its gradient (rows: interior samples). `None` when a sample is not a
/// valid configuration (non-finite) or the cost is not finite.
fn evaluate(model: &CostModel, traj: &[[f64; DOF]], dt: f64, scale: f64) -> Option<(f64, Rows)> {
    let n = traj.len();
    let mut grad = vec![[0.0; DOF]; n - 2];
    let mut value = smoothness(traj, scale, &mut grad);
    for (k, q) in traj.iter().enumerate().take(n - 1).skip(1) {
        let config = Config::new(*q).ok()?;
        let mut g = [0.0; DOF];
        value += dt * model.sample(k, &config, &mut g);
        for i in 0..DOF {
            grad[k - 1][i] += dt * g[i];
        }
    }
    value.is_finite().then_some((value, grad))
}

/// What the optimiser did.
#[derive(Debug, Clone, Copy)]
pub(crate) struct OptimizeReport {
    pub(crate) initial_cost: f64,
    pub(crate) final_cost: f64,
    pub(crate) iterations: usize,
}

/// Runs up to `iterations` accepted steps on the interior samples of `traj` (at least 3
/// samples), in place, each projected into `limits`. Stops early when no step along the
/// direction decreases the cost. Returns `None` if the cost is not finite at the start or
/// the metric is not positive definite. O(iterations x n x per-sample cost).
#[allow(clippy::too_many_arguments)] // the optimiser's inputs are independent numbers
pub(crate) fn optimize(
    model: &CostModel,
    limits: &JointLimits,
    traj: &mut [[f64; DOF]],
    dt: f64,
    smooth_weight: f64,
    damping: f64,
    iterations: usize,
) -> Option<OptimizeReport> {
    let n = traj.len();
    if n < 3 {
        return None;
    }
    let scale = smooth_weight / (dt * dt * dt);
    let mut band = metric_band(n);
    for row in &mut band {
        for v in row.iter_mut() {
            *v *= scale;
        }
        row[2] += damping;
    }
    let chol = band_cholesky(&band)?;
    let (mut value, mut grad) = evaluate(model, traj, dt, scale)?;
    let initial_cost = value;
    let mut alpha: f64 = 1.0;
    let mut done = 0;
    let mut trial = traj.to_vec();
    for _ in 0..iterations {
        let mut dir = grad.clone();
        band_solve(&chol, &mut dir);
        let mut slope = 0.0;
        let mut biggest = 0.0f64;
        for (d, g) in dir.iter_mut().zip(&grad) {
            for i in 0..DOF {
                d[i] = -d[i];
                slope += d[i] * g[i];
                biggest = biggest.max(d[i].abs());
            }
        }
        if slope >= 0.0 {
            break;
        }
        alpha = (2.0 * alpha).min(1.0);
        if alpha * biggest > MAX_STEP {
            alpha = MAX_STEP / biggest;
        }
        let mut accepted = None;
        for _ in 0..12 {
            for (j, q) in trial.iter_mut().enumerate().take(n - 1).skip(1) {
                for i in 0..DOF {
                    q[i] = (traj[j][i] + alpha * dir[j - 1][i])
                        .clamp(limits.lower()[i], limits.upper()[i]);
                }
            }
            if let Some((v, g)) = evaluate(model, &trial, dt, scale) {
                if v <= value + 1e-4 * alpha * slope {
                    accepted = Some((v, g));
                    break;
                }
            }
            alpha *= 0.5;
        }
        let Some((v, g)) = accepted else { break };
        traj.copy_from_slice(&trial);
        value = v;
        grad = g;
        done += 1;
    }
    Some(OptimizeReport {
        initial_cost,
        final_cost: value,
        iterations: done,
    })
}

#[cfg(test)]
mod tests {
    use super::super::cost::{BoxTerm, Shared, Style, TaskTerm};
    use super::*;
    use crate::arm::Arm;
    use crate::generate::{SceneParams, generate_scene};
    use crate::scene::Task;

    /// The dense `K^T K` for the tests.
    fn dense_metric(n: usize) -> Vec<Vec<f64>> {
        let m = n - 2;
        let mut k = vec![vec![0.0; m]; n];
        for (row, kr) in k.iter_mut().enumerate() {
            let (entries, len) = k_row(row, n);
            for &(j, coef) in &entries[..len] {
                kr[j] += coef;
            }
        }
        (0..m)
            .map(|a| {
                (0..m)
                    .map(|b| (0..n).map(|r| k[r][a] * k[r][b]).sum())
                    .collect()
            })
            .collect()
    }

    /// The smoothness gradient matches finite differences, the band is `K^T K` and its
    /// Hessian, and the banded solver inverts it.
    #[test]
    fn smoothness_gradient_metric_and_solver_agree() {
        let n = 9;
        let traj: Vec<[f64; DOF]> = (0..n)
            .map(|k| {
                let t = k as f64;
                [
                    t.sin(),
                    0.3 * t,
                    (0.7 * t).cos(),
                    0.1 * t * t,
                    -t,
                    0.2,
                    (t * 1.3).sin(),
                ]
            })
            .collect();
        let scale = 2.5;
        let mut g = vec![[0.0; DOF]; n - 2];
        let f0 = smoothness(&traj, scale, &mut g);
        let h = 1e-6;
        for j in 1..n - 1 {
            for i in 0..DOF {
                let mut p = traj.clone();
                let mut m = traj.clone();
                p[j][i] += h;
                m[j][i] -= h;
                let mut scratch = vec![[0.0; DOF]; n - 2];
                let fd = (smoothness(&p, scale, &mut scratch)
                    - smoothness(&m, scale, &mut scratch))
                    / (2.0 * h);
                assert!((fd - g[j - 1][i]).abs() < 1e-5 * (1.0 + fd.abs()));
            }
        }
        let band = metric_band(n);
        let dense = dense_metric(n);
        for (a, row) in dense.iter().enumerate() {
            for (b, v) in row.iter().enumerate() {
                let want = if a >= b && a - b <= 2 {
                    band[a][2 - (a - b)]
                } else if b > a && b - a <= 2 {
                    band[b][2 - (b - a)]
                } else {
                    0.0
                };
                assert!((v - want).abs() < 1e-12, "({a}, {b})");
            }
        }
        // Quadratic: f(x + e_j) - f(x) - g_j = scale / 2 * A_jj for a unit step in joint 0.
        for j in 1..n - 1 {
            let mut p = traj.clone();
            p[j][0] += 1.0;
            let mut scratch = vec![[0.0; DOF]; n - 2];
            let f1 = smoothness(&p, scale, &mut scratch);
            let want = 0.5 * scale * band[j - 1][2];
            assert!((f1 - f0 - g[j - 1][0] - want).abs() < 1e-9 * (1.0 + want));
        }
        // The solver: (A + 0.1 I) x = b, checked by multiplying back densely.
        let mut damped = band.clone();
        for r in &mut damped {
            r[2] += 0.1;
        }
        let l = band_cholesky(&damped).expect("positive definite");
        let b: Vec<[f64; DOF]> = (0..n - 2)
            .map(|i| [i as f64, 1.0, -2.0, 0.5, 3.0, -1.0, 0.25])
            .collect();
        let mut x = b.clone();
        band_solve(&l, &mut x);
        for a in 0..n - 2 {
            for c in 0..DOF {
                let ax: f64 = (0..n - 2)
                    .map(|k| (dense[a][k] + if a == k { 0.1 } else { 0.0 }) * x[k][c])
                    .sum();
                assert!((ax - b[a][c]).abs() < 1e-9, "row {a} joint {c}");
            }
        }
        assert!(band_cholesky(&[[0.0, 0.0, -1.0]]).is_none());
    }

    /// On a kinked straight-line trajectory in a real scene the optimiser never increases
    /// the cost, takes steps, keeps the ends and the limits, and removes the kink.
    #[test]
    fn optimiser_descends_and_smooths_a_kink() {
        let arm = Arm::wam();
        let params = SceneParams::default().validate().expect("params");
        let scene = generate_scene(&arm, Task::ApproachRight, &params, 2).expect("scene");
        let boxes = std::iter::once(&scene.table)
            .chain([&scene.target])
            .chain(&scene.obstacles)
            .map(|b| BoxTerm::new(b, 0.05))
            .collect();
        let shared = Shared {
            obstacle_weight: 60.0,
            self_clearance: 0.03,
            limit_margin: 0.05,
            limit_weight: 100.0,
        };
        let task = TaskTerm::Side {
            sign: -1.0,
            target: nalgebra::Vector3::from(scene.target.center),
            normal: scene.side_normal(),
            from: 40,
            margin: 0.04,
            weight: 500.0,
        };
        let style = Style {
            elbow_height: 0.2,
            elbow_weight: 1.0,
            posture: [0.0; DOF],
            posture_weight: 0.02,
            z_start: 0.0,
            z_goal: 0.0,
            lift: 0.0,
            lift_weight: 0.0,
        };
        let n = 60;
        let model = CostModel::new(&arm, boxes, shared, task, None, style, n);
        let mut traj: Vec<[f64; DOF]> = (0..n)
            .map(|k| {
                *scene
                    .start
                    .lerp(&scene.goal, k as f64 / (n - 1) as f64)
                    .as_array()
            })
            .collect();
        traj[30][1] += 0.2;
        let dt = 0.1;
        let acc = |t: &[[f64; DOF]]| {
            let c: Vec<Config> = t.iter().map(|q| Config::new(*q).expect("finite")).collect();
            crate::demonstrator::max_derivatives(&c, dt).1
        };
        let before = acc(&traj);
        let report = optimize(&model, arm.limits(), &mut traj, dt, 1.0, 1.0, 40).expect("finite");
        assert!(report.iterations > 0);
        assert!(report.final_cost < report.initial_cost);
        assert_eq!(Config::new(traj[0]).expect("q"), scene.start);
        assert_eq!(Config::new(traj[n - 1]).expect("q"), scene.goal);
        assert!(
            traj.iter()
                .all(|q| arm.limits().contains(&Config::new(*q).expect("finite")))
        );
        let after = acc(&traj);
        assert!(
            after < 0.25 * before,
            "max acceleration {before} -> {after}"
        );
    }
}
