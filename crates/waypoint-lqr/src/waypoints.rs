//! Timed waypoint sequences (the `s_{w_t}` of eq. 7.1), validated or resampled from the path
//! of a discrete planner.

use ilqr_intent::model::{check_finite, check_len};
use nalgebra::DVector;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// A validated timed sequence of waypoints `(t_j, s_{w_j})` over a horizon `T`: times strictly
/// increasing in `1..=T`, targets finite and of one common length (checked against the state
/// dimension where a model uses them).
///
/// A waypoint at `t = T` adds its penalty to the final cost; `t = 0` is rejected because the
/// start state is given, so a penalty there would change neither the policy nor the likelihood.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "WaypointsData", into = "WaypointsData")]
pub struct Waypoints {
    horizon: usize,
    times: Vec<usize>,
    targets: Vec<DVector<f64>>,
}

/// The serialised form of [`Waypoints`], validated on deserialisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointsData {
    /// The horizon `T`.
    pub horizon: usize,
    /// `(time, target)` pairs.
    pub points: Vec<(usize, DVector<f64>)>,
}

impl TryFrom<WaypointsData> for Waypoints {
    type Error = Error;

    fn try_from(data: WaypointsData) -> Result<Self> {
        Self::new(data.horizon, data.points)
    }
}

impl From<Waypoints> for WaypointsData {
    fn from(w: Waypoints) -> Self {
        Self {
            horizon: w.horizon,
            points: w.times.into_iter().zip(w.targets).collect(),
        }
    }
}

/// How a discrete path's points are spread over time in [`Waypoints::resample`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum PathTiming {
    /// Every segment between consecutive path points takes the same time (e.g. one planner
    /// edge per time unit): point `i` of `L` sits at time `i T / (L - 1)`.
    EvenSegments,
    /// The path is traversed at constant speed: the time at a point is proportional to the
    /// Euclidean arc length (over all of the points' components) covered before it.
    ArcLength,
}

impl Waypoints {
    /// Validated waypoints over `horizon` from `(time, target)` pairs in order.
    /// [`ilqr_intent::Error::Horizon`] for `horizon = 0`, [`Error::WaypointTime`] for a time
    /// outside `1..=horizon` or not after its predecessor, [`ilqr_intent::Error::Shape`] /
    /// [`ilqr_intent::Error::NonFinite`] for targets of differing lengths or non-finite
    /// entries. O(total target length).
    pub fn new(horizon: usize, points: Vec<(usize, DVector<f64>)>) -> Result<Self> {
        check_horizon(horizon)?;
        let dim = points.first().map(|(_, w)| w.len());
        let mut times = Vec::with_capacity(points.len());
        let mut targets = Vec::with_capacity(points.len());
        for (index, (time, target)) in points.into_iter().enumerate() {
            if !(1..=horizon).contains(&time) {
                return Err(Error::WaypointTime {
                    index,
                    time,
                    horizon,
                    reason: "time outside 1..=T",
                });
            }
            if times.last().is_some_and(|&prev| time <= prev) {
                return Err(Error::WaypointTime {
                    index,
                    time,
                    horizon,
                    reason: "time not after the previous waypoint's",
                });
            }
            let what = format!("target of waypoint {index}");
            if let Some(dim) = dim {
                check_len(&what, &target, dim)?;
            }
            check_finite(&what, &target)?;
            times.push(time);
            targets.push(target);
        }
        Ok(Self {
            horizon,
            times,
            targets,
        })
    }

    /// No waypoints over `horizon` (the model is then ilqr-intent's). [`ilqr_intent::Error::Horizon`]
    /// for `horizon = 0`. O(1).
    pub fn none(horizon: usize) -> Result<Self> {
        check_horizon(horizon)?;
        Ok(Self {
            horizon,
            times: Vec::new(),
            targets: Vec::new(),
        })
    }

    /// Resamples a discrete path (e.g. a planner's graph path, its points being states or
    /// configurations) to `count` waypoints over `horizon` steps.
    ///
    /// The path runs from the start (time 0) to the goal (time `T`, which the final cost
    /// handles), so the waypoints take the interior, evenly spaced times
    /// `t_j = round(j T / (count + 1))`, `j = 1..=count` (strictly increasing in `1..T` when
    /// `count < T`), and target `p(t_j / T)`, the path's piecewise-linear interpolation at
    /// fraction `t_j / T` of its duration, where `timing` says how the duration is spread over
    /// the segments ([`PathTiming`]). A path of one point, or of zero length under
    /// [`PathTiming::ArcLength`], gives that point at every waypoint.
    ///
    /// [`ilqr_intent::Error::Empty`] for an empty path, [`ilqr_intent::Error::Shape`] /
    /// [`ilqr_intent::Error::NonFinite`] for points of differing lengths or non-finite entries,
    /// [`ilqr_intent::Error::InvalidParameter`] for `count >= horizon`,
    /// [`ilqr_intent::Error::Numerical`] if the arc length overflows. O(L d + count (d + log L))
    /// for `L` points of length `d`.
    pub fn resample(
        path: &[DVector<f64>],
        horizon: usize,
        count: usize,
        timing: PathTiming,
    ) -> Result<Self> {
        Self::resample_with_progress(path, horizon, count, timing, &[0.0, 1.0])
    }

    /// [`Waypoints::resample`] with a progress profile: the waypoint at time `t` takes the
    /// path point at fraction `progress(t / T)` of the path's duration (under `timing`), where
    /// `progress` is the piecewise-linear function through `(k / P, progress[k])`,
    /// `k = 0..=P`. `[0, 1]` is the identity (constant speed along the timing); a profile
    /// measured on demonstrations (the fraction of their path covered by each time) places
    /// the waypoints where demonstrations are at those times, e.g. slow starts and ends.
    ///
    /// [`ilqr_intent::Error::InvalidParameter`] for a profile of fewer than two entries, not
    /// finite, outside `[0, 1]`, decreasing, or not from 0 to 1; otherwise errors as
    /// [`Waypoints::resample`]. O(L d + count (d + log L) + P).
    pub fn resample_with_progress(
        path: &[DVector<f64>],
        horizon: usize,
        count: usize,
        timing: PathTiming,
        progress: &[f64],
    ) -> Result<Self> {
        check_progress(progress)?;
        check_horizon(horizon)?;
        let Some(first) = path.first() else {
            return Err(ilqr_intent::Error::Empty {
                what: "path".into(),
            }
            .into());
        };
        for (i, p) in path.iter().enumerate() {
            let what = format!("path point {i}");
            check_len(&what, p, first.len())?;
            check_finite(&what, p)?;
        }
        if count >= horizon {
            return Err(ilqr_intent::Error::InvalidParameter {
                name: "count",
                reason: format!(
                    "{count} waypoints do not fit strictly inside a horizon of {horizon} steps"
                ),
            }
            .into());
        }
        let knots = knots(path, timing)?;
        let points = (1..=count)
            .map(|j| {
                // round(j T / (count + 1)) in integers (half rounds up).
                let t = (2 * j * horizon + count + 1) / (2 * (count + 1));
                let u = along(progress, t as f64 / horizon as f64);
                (t, interpolate(path, knots.as_deref(), u))
            })
            .collect();
        Self::new(horizon, points)
    }

    /// The same times with every target replaced by `f(target)`, e.g. a configuration lifted
    /// to a full state ([`crate::arm::goal`]); the results are validated as in [`Self::new`].
    /// O(count * cost of f).
    pub fn map_targets(&self, f: impl Fn(&DVector<f64>) -> DVector<f64>) -> Result<Self> {
        Self::new(
            self.horizon,
            self.times
                .iter()
                .zip(&self.targets)
                .map(|(&t, w)| (t, f(w)))
                .collect(),
        )
    }

    /// The horizon `T`.
    #[must_use]
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// Number of waypoints.
    #[must_use]
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Whether there are no waypoints.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The waypoint times, strictly increasing in `1..=T`.
    #[must_use]
    pub fn times(&self) -> &[usize] {
        &self.times
    }

    /// The waypoint targets, in time order.
    #[must_use]
    pub fn targets(&self) -> &[DVector<f64>] {
        &self.targets
    }

    /// `(time, target)` pairs in time order.
    #[must_use]
    pub fn iter(
        &self,
    ) -> impl DoubleEndedIterator<Item = (usize, &DVector<f64>)> + ExactSizeIterator {
        self.times.iter().copied().zip(&self.targets)
    }

    /// The target attached to time `t`, if any. O(log count).
    #[must_use]
    pub fn target_at(&self, t: usize) -> Option<&DVector<f64>> {
        self.times.binary_search(&t).ok().map(|j| &self.targets[j])
    }

    /// The steps to go `T - t_j` of the waypoints, ascending: what the quadratic terms of the
    /// backward pass depend on.
    pub(crate) fn steps_to_go(&self) -> Vec<usize> {
        self.times.iter().rev().map(|&t| self.horizon - t).collect()
    }

    /// [`ilqr_intent::Error::Shape`] unless every target has length `n`.
    pub(crate) fn check_dim(&self, n: usize) -> Result<()> {
        for (j, w) in self.targets.iter().enumerate() {
            check_len(&format!("target of waypoint {j}"), w, n)?;
        }
        Ok(())
    }
}

fn check_horizon(horizon: usize) -> Result<()> {
    if horizon == 0 {
        return Err(ilqr_intent::Error::Horizon {
            horizon,
            reason: "must be at least 1".into(),
        }
        .into());
    }
    Ok(())
}

/// Fractions of the path's duration at its points (`0` first, `1` last, non-decreasing);
/// `None` when the path is a single point or has zero arc length (every interpolation is then
/// the first point).
fn knots(path: &[DVector<f64>], timing: PathTiming) -> Result<Option<Vec<f64>>> {
    let segments = path.len() - 1;
    if segments == 0 {
        return Ok(None);
    }
    let mut at = Vec::with_capacity(path.len());
    match timing {
        PathTiming::EvenSegments => at.extend((0..=segments).map(|i| i as f64 / segments as f64)),
        PathTiming::ArcLength => {
            let mut total = 0.0;
            at.push(0.0);
            for w in path.windows(2) {
                total += (&w[1] - &w[0]).norm();
                at.push(total);
            }
            if !total.is_finite() {
                return Err(ilqr_intent::Error::Numerical {
                    what: format!("path arc length is {total}"),
                }
                .into());
            }
            if total == 0.0 {
                return Ok(None);
            }
            for x in &mut at {
                *x /= total;
            }
            // Rounding may leave the last knot a hair off 1.
            at[segments] = 1.0;
        }
    }
    Ok(Some(at))
}

/// Checks a progress profile (see [`Waypoints::resample_with_progress`]).
fn check_progress(progress: &[f64]) -> Result<()> {
    let bad = |reason: String| -> Result<()> {
        Err(ilqr_intent::Error::InvalidParameter {
            name: "progress",
            reason,
        }
        .into())
    };
    if progress.len() < 2 {
        return bad(format!("needs at least 2 entries, got {}", progress.len()));
    }
    if let Some((k, x)) = progress
        .iter()
        .enumerate()
        .find(|(_, x)| !(x.is_finite() && (0.0..=1.0).contains(*x)))
    {
        return bad(format!("entry {k} is {x}, outside [0, 1]"));
    }
    if let Some(k) = progress.windows(2).position(|w| w[1] < w[0]) {
        return bad(format!("decreases after entry {k}"));
    }
    if progress[0] != 0.0 || (progress[progress.len() - 1] - 1.0).abs() > 1e-12 {
        return bad("must start at 0 and end at 1".into());
    }
    Ok(())
}

/// The piecewise-linear profile through `(k / P, progress[k])` at `u` in `[0, 1]`.
fn along(progress: &[f64], u: f64) -> f64 {
    let p = (progress.len() - 1) as f64;
    let x = (u * p).clamp(0.0, p);
    let k = (x.floor() as usize).min(progress.len() - 2);
    let frac = x - k as f64;
    progress[k] + (progress[k + 1] - progress[k]) * frac
}

/// The path's piecewise-linear interpolation at fraction `u` in `[0, 1]` of its duration.
fn interpolate(path: &[DVector<f64>], knots: Option<&[f64]>, u: f64) -> DVector<f64> {
    let Some(knots) = knots else {
        return path[0].clone();
    };
    // The segment [knots[i], knots[i+1]) holding u; knots[0] = 0 <= u < 1 = knots[last], so
    // the segment exists and has positive length.
    let i = knots.partition_point(|&k| k <= u).clamp(1, knots.len() - 1) - 1;
    let span = knots[i + 1] - knots[i];
    let frac = if span > 0.0 {
        ((u - knots[i]) / span).clamp(0.0, 1.0)
    } else {
        0.0
    };
    &path[i] + (&path[i + 1] - &path[i]) * frac
}
