//! Shortcut smoothing of a graph path for evaluation, and its conversion to a trajectory.
//!
//! A roadmap path zig-zags between nodes about a radian apart; before the task metrics judge
//! it, consecutive waypoints are short-cut where the straight joint-space segment is free:
//! from each kept waypoint the farthest later waypoint reachable by a free segment is kept
//! next (greedy, deterministic). Segments are checked against the whole scene — self, table,
//! target, obstacles — at the given resolution with the same certified-then-discrete check as
//! the roadmap (answers identical to [`CollisionWorld::motion_free`]). Waypoint to waypoint
//! segments of the input that are not free are kept as they are (smoothing never adds a
//! collision; it cannot remove one).

use crate::config::Config;
use crate::error::{Error, Result};
use crate::roadmap::segment_free;
use crate::trajectory::Trajectory;
use crate::world::CollisionWorld;

/// The greedy shortcut of `path` in `world` at `resolution` metres of arm motion: a
/// subsequence of `path` with its first and last waypoints. O(n^2) segment checks in the
/// worst case (n waypoints), O(n) when long shortcuts succeed.
#[must_use]
pub fn shortcut(world: &CollisionWorld, path: &[Config], resolution: f64) -> Vec<Config> {
    let Some(first) = path.first() else {
        return Vec::new();
    };
    let mut out = vec![*first];
    let mut i = 0;
    while i + 1 < path.len() {
        let mut next = i + 1;
        for j in (i + 2..path.len()).rev() {
            if segment_free(world, &path[i], &path[j], resolution) {
                next = j;
                break;
            }
        }
        out.push(path[next]);
        i = next;
    }
    out
}

/// Samples the piecewise-linear joint path through `waypoints` at most `step` radians apart
/// (joint-space distance), timed at a constant joint speed `speed` (rad/s). Every waypoint is
/// a sample. Errors: [`Error::InvalidParameter`] for a non-positive or non-finite `step` or
/// `speed`, [`Error::InvalidTrajectory`] for fewer than two waypoints or a path of zero
/// length.
pub fn to_trajectory(waypoints: &[Config], step: f64, speed: f64) -> Result<Trajectory> {
    if !(step.is_finite() && step > 0.0 && speed.is_finite() && speed > 0.0) {
        return Err(Error::param(
            "step",
            format!("step ({step}) and speed ({speed}) must be finite and > 0"),
        ));
    }
    if waypoints.len() < 2 {
        return Err(Error::InvalidTrajectory {
            what: format!("{} waypoints (need at least 2)", waypoints.len()),
        });
    }
    let mut times = vec![0.0];
    let mut configs = vec![waypoints[0]];
    let mut t = 0.0;
    for w in waypoints.windows(2) {
        let len = w[0].distance(&w[1]);
        if len <= 0.0 {
            continue;
        }
        let n = (len / step).ceil().max(1.0) as usize;
        for k in 1..=n {
            configs.push(w[0].lerp(&w[1], k as f64 / n as f64));
            times.push(t + len / speed * k as f64 / n as f64);
        }
        t += len / speed;
    }
    if configs.len() < 2 {
        return Err(Error::InvalidTrajectory {
            what: "the waypoints do not move".into(),
        });
    }
    Trajectory::new(times, configs)
}
