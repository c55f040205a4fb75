//! Time parametrisation of geometric paths at a fixed rate, the tremor, and finite-difference
//! velocity and acceleration bounds.

use std::f64::consts::PI;

use rand::Rng;

use crate::config::{Config, DOF};

/// The minimum-jerk profile `10 t^3 - 15 t^4 + 6 t^5`: 0 to 1 with zero velocity and
/// acceleration at both ends (Flash and Hogan's model of point-to-point human reaching).
#[must_use]
pub(crate) fn min_jerk(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// Euclidean joint-space length of a polyline.
#[must_use]
pub(crate) fn path_length(path: &[Config]) -> f64 {
    path.windows(2).map(|w| w[0].distance(&w[1])).sum()
}

/// The point at arc length `s` along a polyline (clamped to its ends).
fn point_at(path: &[Config], s: f64) -> [f64; DOF] {
    let mut left = s.max(0.0);
    for w in path.windows(2) {
        let len = w[0].distance(&w[1]);
        if left <= len && len > 0.0 {
            return *w[0].lerp(&w[1], left / len).as_array();
        }
        left -= len;
    }
    *path[path.len() - 1].as_array()
}

/// Appends `steps + 1` samples (or `steps` when `skip_first`) of `path` timed by the
/// minimum-jerk profile: sample `j` sits at arc length `min_jerk(j / steps) * length`.
pub(crate) fn sample_min_jerk(
    path: &[Config],
    steps: usize,
    skip_first: bool,
    out: &mut Vec<[f64; DOF]>,
) {
    let len = path_length(path);
    let first = usize::from(skip_first);
    for j in first..=steps {
        let s = min_jerk(j as f64 / steps.max(1) as f64) * len;
        out.push(point_at(path, s));
    }
}

/// Adds a smooth tremor: per joint, three sines at frequencies within ±30% of `hz` with
/// random phases, amplitude `amplitude` shared among them, faded in and out by
/// `sin^2(pi tau)` so the ends (start, goal, at rest) are unchanged.
pub(crate) fn add_tremor<R: Rng>(
    traj: &mut [[f64; DOF]],
    amplitude: f64,
    hz: f64,
    dt: f64,
    rng: &mut R,
) {
    if amplitude <= 0.0 || traj.len() < 3 {
        return;
    }
    let last = (traj.len() - 1) as f64;
    for i in 0..DOF {
        let waves: [(f64, f64, f64); 3] = std::array::from_fn(|_| {
            (
                hz * rng.random_range(0.7..1.3),
                rng.random_range(0.0..2.0 * PI),
                amplitude * rng.random_range(0.2..0.45),
            )
        });
        for (k, q) in traj.iter_mut().enumerate() {
            let t = k as f64 * dt;
            let fade = (PI * k as f64 / last).sin().powi(2);
            let wobble: f64 = waves
                .iter()
                .map(|(f, phase, a)| a * (2.0 * PI * f * t + phase).sin())
                .sum();
            q[i] += fade * wobble;
        }
    }
}

/// Largest absolute joint velocity and acceleration by finite differences at step `dt`:
/// velocities `(q_{k+1} - q_k) / dt` between samples, accelerations
/// `(q_{k+1} - 2 q_k + q_{k-1}) / dt^2`, with the trajectory at rest before its first and
/// after its last sample (the demonstrations start and end still). O(n).
#[must_use]
pub fn max_derivatives(configs: &[Config], dt: f64) -> (f64, f64) {
    let n = configs.len();
    let (mut v, mut a) = (0.0f64, 0.0f64);
    for k in 0..n {
        let (prev, cur, next) = (
            configs[k.saturating_sub(1)].as_array(),
            configs[k].as_array(),
            configs[(k + 1).min(n - 1)].as_array(),
        );
        for i in 0..DOF {
            v = v.max(((next[i] - cur[i]) / dt).abs());
            a = a.max(((next[i] - 2.0 * cur[i] + prev[i]) / (dt * dt)).abs());
        }
    }
    (v, a)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn min_jerk_runs_zero_to_one_at_rest() {
        assert!(min_jerk(0.0).abs() < 1e-15 && (min_jerk(1.0) - 1.0).abs() < 1e-15);
        let h = 1e-5;
        assert!(min_jerk(h) / h < 1e-8);
        assert!((1.0 - min_jerk(1.0 - h)) / h < 1e-8);
        // Monotone.
        let mut prev = 0.0;
        for k in 1..=100 {
            let v = min_jerk(f64::from(k) / 100.0);
            assert!(v >= prev);
            prev = v;
        }
    }

    #[test]
    fn samples_follow_the_path_with_fixed_ends() {
        let a = Config::new([0.0; DOF]).expect("q");
        let b = Config::new([1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0]).expect("q");
        let c = Config::new([1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0]).expect("q");
        let mut out = Vec::new();
        sample_min_jerk(&[a, b, c], 20, false, &mut out);
        assert_eq!(out.len(), 21);
        assert_eq!(Config::new(out[0]).expect("q"), a);
        assert_eq!(Config::new(out[20]).expect("q"), c);
        // Every sample lies on one of the two legs.
        for q in &out {
            assert!(q[1].abs() < 1e-12 || (q[0] - 1.0).abs() < 1e-12);
        }
    }
}
