//! The continuous side of chapter 7: waypoint-guided inverse LQR on the WAM's joint space.
//!
//! State `[q, q_dot, q_ddot, 1]` (22-dim), action the joint velocity over the next step (7),
//! from [`waypoint_lqr::arm`]. A trajectory is resampled to a fixed number of steps `T` over
//! its own duration (phase time: step `t` is the fraction `t / T` of the motion, so
//! demonstrations of different durations share one model), and its states are rolled out
//! through the exact arm bookkeeping from rest, so every demonstration is a path of the
//! model's dynamics. Waypoints come from a discrete planner's path (a graph path, a list of
//! configurations), resampled to `waypoints` targets over the horizon
//! ([`waypoint_lqr::Waypoints::resample`]).
//!
//! [`fit`] learns `M`, `M_f` and `M_w` (the thesis's masks: `M` on everything but positions,
//! `M_f` and `M_w` on positions) from demonstrations paired with their graph paths;
//! [`ContinuousModel::sample`] draws seeded trajectories for a new scene from its start, its
//! goal and a planner's path, [`ContinuousModel::mean`] the mean trajectory.

use ilqr_intent::{Demonstration as LqrDemonstration, FitParams};
use nalgebra::{DMatrix, DVector};
use waypoint_lqr::{
    PathTiming, WaypointDemo, WaypointFitSpec, WaypointModel, WaypointPolicy, Waypoints, arm,
};

use crate::config::{Config, DOF};
use crate::error::{Error, Result};
use crate::trajectory::Trajectory;

/// Parameters of the continuous model.
#[derive(Debug, Clone, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct ContinuousParams {
    /// Steps `T` every trajectory is resampled to. Default 50.
    pub steps: usize,
    /// Waypoints per trajectory, from its graph path. Default 10.
    pub waypoints: usize,
    /// How a path's configurations are spread over the waypoint times. Default arc length.
    pub timing: PathTiming,
    /// Process noise standard deviation of the arm dynamics (radians per step). Default 1e-3.
    pub noise_std: f64,
    /// The fit (ilqr-intent's optimiser). Default: 300 full-batch iterations, step 0.5.
    pub fit: FitParams,
    /// How waypoint times relate to progress along the path. Default
    /// [`ProgressProfile::Uniform`].
    pub progress: ProgressProfile,
    /// Where the fit starts: `M = w[0] I` on the actions, `M_f = w[1] I` and `M_w = w[2] I`
    /// on the positions ([`waypoint_lqr::arm::initial_model_scaled`]). Default `[1, 1, 1]`.
    pub initial_weights: [f64; 3],
}

impl Default for ContinuousParams {
    fn default() -> Self {
        Self {
            steps: 50,
            waypoints: 10,
            timing: PathTiming::ArcLength,
            noise_std: 1e-3,
            fit: FitParams {
                iterations: 300,
                learning_rate: 0.5,
                ..FitParams::default()
            },
            initial_weights: [1.0; 3],
            progress: ProgressProfile::Uniform,
        }
    }
}

/// Where along a planner's path the waypoint at phase `t / T` is put.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ProgressProfile {
    /// At fraction `t / T` of the path (constant speed along the path's timing).
    Uniform,
    /// At the fraction of their own joint-space path that the training demonstrations have
    /// covered by phase `t / T`, averaged over them ([`demonstrated_progress`]): demonstrations
    /// start and end slowly (a bell-shaped speed profile), so at a quarter of the time they have
    /// covered much less than a quarter of their path, and uniform waypoints would sit ahead
    /// of them.
    Demonstrated,
}

/// The fraction of its joint-space arc length a trajectory has covered at each of the
/// `steps + 1` evenly spaced phase times (from 0 to 1; linear for a trajectory that does not
/// move). O(n + steps).
#[must_use]
pub fn demonstrated_progress(traj: &Trajectory, steps: usize) -> Vec<f64> {
    let qs = resample(traj.times(), traj.configs(), steps);
    let mut at = Vec::with_capacity(qs.len());
    let mut total = 0.0;
    at.push(0.0);
    for w in qs.windows(2) {
        total += w[0].distance(&w[1]);
        at.push(total);
    }
    if total > 0.0 && total.is_finite() {
        for x in &mut at {
            *x /= total;
        }
        at[steps] = 1.0;
    } else {
        for (k, x) in at.iter_mut().enumerate() {
            *x = k as f64 / steps as f64;
        }
    }
    at
}

/// [`ContinuousParams`] checked by [`ContinuousParams::validate`].
#[derive(Debug, Clone)]
pub struct ValidContinuousParams {
    params: ContinuousParams,
    fit: ilqr_intent::ValidFitParams,
}

impl ValidContinuousParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &ContinuousParams {
        &self.params
    }
}

impl ContinuousParams {
    /// Checks `steps >= 2`, `1 <= waypoints < steps`, a finite non-negative noise and the fit
    /// parameters ([`Error::InvalidParameter`], [`Error::Lqr`]).
    pub fn validate(self) -> Result<ValidContinuousParams> {
        if self.steps < 2 {
            return Err(Error::param(
                "steps",
                format!("need at least 2, got {}", self.steps),
            ));
        }
        if self.waypoints == 0 || self.waypoints >= self.steps {
            return Err(Error::param(
                "waypoints",
                format!("need 1..{} (steps), got {}", self.steps, self.waypoints),
            ));
        }
        if !(self.noise_std.is_finite() && self.noise_std >= 0.0) {
            return Err(Error::param(
                "noise_std",
                format!("must be finite and non-negative, got {}", self.noise_std),
            ));
        }
        let fit = self.fit.clone();
        let fit = fit.validate().map_err(waypoint_lqr::Error::from)?;
        Ok(ValidContinuousParams { params: self, fit })
    }
}

/// Time step of the phase-time model: `T` steps cover the motion.
fn dt(steps: usize) -> f64 {
    1.0 / steps as f64
}

/// `configs` at `times` linearly interpolated at `steps + 1` evenly spaced times from the first
/// to the last. O(n + steps).
fn resample(times: &[f64], configs: &[Config], steps: usize) -> Vec<Config> {
    let (t0, t1) = (times[0], times[times.len() - 1]);
    let mut j = 0;
    (0..=steps)
        .map(|k| {
            let t = t0 + (t1 - t0) * k as f64 / steps as f64;
            while j + 2 < times.len() && times[j + 1] < t {
                j += 1;
            }
            if times.len() == 1 {
                return configs[0];
            }
            let span = times[j + 1] - times[j];
            configs[j].lerp(&configs[j + 1], (t - times[j]) / span)
        })
        .collect()
}

fn vector(q: &Config) -> DVector<f64> {
    DVector::from_column_slice(q.as_array())
}

/// A trajectory resampled to `steps` steps, as the arm model's states (rolled out from rest
/// at the first configuration through the exact bookkeeping) and joint-velocity actions,
/// with the goal at rest at its last configuration. O(steps).
///
/// [`Error::InvalidTrajectory`] for fewer than two samples.
pub fn lqr_demonstration(traj: &Trajectory, steps: usize) -> Result<LqrDemonstration> {
    if traj.len() < 2 {
        return Err(Error::InvalidTrajectory {
            what: format!("need at least 2 samples to fit, got {}", traj.len()),
        });
    }
    let qs = resample(traj.times(), traj.configs(), steps);
    let h = dt(steps);
    let n = arm::state_dim(DOF);
    let mut states = DMatrix::zeros(n, steps + 1);
    let mut actions = DMatrix::zeros(DOF, steps);
    let mut prev_velocity = [0.0; DOF];
    for (t, q) in qs.iter().enumerate() {
        let qa = q.as_array();
        for i in 0..DOF {
            states[(i, t)] = qa[i];
        }
        states[(n - 1, t)] = 1.0;
        if t > 0 {
            for i in 0..DOF {
                let v = actions[(i, t - 1)];
                states[(DOF + i, t)] = v;
                states[(2 * DOF + i, t)] = (v - prev_velocity[i]) / h;
                prev_velocity[i] = v;
            }
        }
        if t < steps {
            let next = qs[t + 1].as_array();
            for i in 0..DOF {
                actions[(i, t)] = (next[i] - qa[i]) / h;
            }
        }
    }
    let goal = arm::goal(&vector(&qs[steps]));
    Ok(LqrDemonstration::new(states, actions, goal).map_err(waypoint_lqr::Error::from)?)
}

/// The waypoints of a planner's `path` over `steps` steps: `count` targets at rest, spread by
/// `timing` and the `progress` profile ([`Waypoints::resample_with_progress`]; `[0, 1]` for
/// uniform progress). [`Error::Lqr`] for an empty path or an invalid profile.
pub fn path_waypoints(
    path: &[Config],
    steps: usize,
    count: usize,
    timing: PathTiming,
    progress: &[f64],
) -> Result<Waypoints> {
    let configs: Vec<DVector<f64>> = path.iter().map(vector).collect();
    Ok(
        Waypoints::resample_with_progress(&configs, steps, count, timing, progress)?
            .map_targets(arm::goal)?,
    )
}

/// A fitted continuous model.
#[derive(Debug, Clone)]
pub struct ContinuousModel {
    model: WaypointModel,
    params: ContinuousParams,
    /// Mean log-likelihood per training demonstration at the fitted parameters.
    pub log_likelihood: f64,
    /// The progress profile waypoints are placed by (`[0, 1]`: uniform).
    progress: Vec<f64>,
}

/// Fits the waypoint LQR on `demos`, each a demonstration with the graph path its waypoints
/// come from (the demonstration's projection onto the roadmap, or the least-cost graph path
/// of its scene). O(iterations * demos * T (m+n)^3) with demonstrations sharing a timing
/// sharing passes.
///
/// [`Error::InvalidTrajectory`] for an empty set or a demonstration under two samples;
/// [`Error::Lqr`] when the fit fails.
pub fn fit(
    demos: &[(&Trajectory, &[Config])],
    params: &ValidContinuousParams,
) -> Result<ContinuousModel> {
    let p = &params.params;
    if demos.is_empty() {
        return Err(Error::InvalidTrajectory {
            what: "no demonstrations to fit the continuous model on".into(),
        });
    }
    let progress = match p.progress {
        ProgressProfile::Uniform => vec![0.0, 1.0],
        ProgressProfile::Demonstrated => {
            let mut mean = vec![0.0; p.steps + 1];
            for (traj, _) in demos {
                for (m, x) in mean.iter_mut().zip(demonstrated_progress(traj, p.steps)) {
                    *m += x / demos.len() as f64;
                }
            }
            // The average of profiles from 0 to 1; pin the ends against rounding.
            mean[0] = 0.0;
            mean[p.steps] = 1.0;
            mean
        }
    };
    let guided: Vec<WaypointDemo> = demos
        .iter()
        .map(|(traj, path)| {
            let demo = lqr_demonstration(traj, p.steps)?;
            let wps = path_waypoints(path, p.steps, p.waypoints, p.timing, &progress)?;
            Ok(WaypointDemo::new(demo, wps)?)
        })
        .collect::<Result<_>>()?;
    let initial = arm::initial_model_scaled(DOF, dt(p.steps), p.noise_std, p.initial_weights)?;
    let (mask_m, mask_f, mask_w) = arm::masks(DOF);
    let spec = WaypointFitSpec::new(initial, mask_m, mask_f, mask_w)?;
    let fitted = spec.fit(&params.fit, &guided)?;
    Ok(ContinuousModel {
        log_likelihood: fitted.log_likelihood / guided.len() as f64,
        model: fitted.model,
        params: p.clone(),
        progress,
    })
}

impl ContinuousModel {
    /// The fitted waypoint model.
    #[must_use]
    pub fn model(&self) -> &WaypointModel {
        &self.model
    }

    /// The progress profile its waypoints are placed by (`k / P -> progress[k]`).
    #[must_use]
    pub fn progress(&self) -> &[f64] {
        &self.progress
    }

    /// A copy with the waypoint cost removed (`M_w = 0`): the same `M`, `M_f`, guided only
    /// by the goal. The fit keeps `C_aa` positive definite *with* the waypoints, which add to
    /// it, so policies of this copy may fail ([`Error::Lqr`]) where the fitted model's hold.
    #[must_use]
    pub fn without_waypoints(&self) -> Self {
        Self {
            model: WaypointModel::without_waypoint_cost(self.model.base().clone()),
            params: self.params.clone(),
            log_likelihood: self.log_likelihood,
            progress: self.progress.clone(),
        }
    }

    fn policy_inputs(&self, path: &[Config], goal: &Config) -> Result<(Waypoints, DVector<f64>)> {
        let p = &self.params;
        let wps = path_waypoints(path, p.steps, p.waypoints, p.timing, &self.progress)?;
        Ok((wps, arm::goal(&vector(goal))))
    }

    /// `count` trajectories from `start` towards `goal` guided by the planner's `path`,
    /// reproducible from `seed`; times are the phase `t / T` scaled to `duration` seconds.
    /// Sampled positions outside the joint limits are kept (the evaluation reports them).
    /// O(T (m+n)^3 + count T n^2).
    pub fn sample(
        &self,
        start: &Config,
        goal: &Config,
        path: &[Config],
        count: usize,
        duration: f64,
        seed: u64,
    ) -> Result<Vec<Trajectory>> {
        let (wps, g) = self.policy_inputs(path, goal)?;
        let policy = WaypointPolicy::new(&self.model, &wps, &g)?;
        let samples = policy.sample_many(&arm::goal(&vector(start)), count, seed)?;
        samples
            .iter()
            .map(|s| Self::to_trajectory(s.states(), duration))
            .collect()
    }

    /// The mean trajectory (forward moments) from `start` towards `goal` guided by `path`.
    pub fn mean(
        &self,
        start: &Config,
        goal: &Config,
        path: &[Config],
        duration: f64,
    ) -> Result<Trajectory> {
        let (wps, g) = self.policy_inputs(path, goal)?;
        let policy = WaypointPolicy::new(&self.model, &wps, &g)?;
        let n = self.model.state_dim();
        let moments = policy.moments(&arm::goal(&vector(start)), &DMatrix::zeros(n, n))?;
        let na = self.model.action_dim();
        let steps = moments.x_mean.len();
        let mut states = DMatrix::zeros(n, steps + 1);
        for (t, x) in moments.x_mean.iter().enumerate() {
            states.set_column(t, &x.rows(na, n));
        }
        states.set_column(steps, &moments.final_mean);
        Self::to_trajectory(&states, duration)
    }

    fn to_trajectory(states: &DMatrix<f64>, duration: f64) -> Result<Trajectory> {
        if !(duration.is_finite() && duration > 0.0) {
            return Err(Error::param(
                "duration",
                format!("must be positive, got {duration}"),
            ));
        }
        let cols = states.ncols();
        let last = (cols - 1).max(1) as f64;
        let times = (0..cols).map(|t| duration * t as f64 / last).collect();
        let configs = (0..cols)
            .map(|t| {
                let mut q = [0.0; DOF];
                for (i, v) in q.iter_mut().enumerate() {
                    *v = states[(i, t)];
                }
                Config::new(q)
            })
            .collect::<Result<_>>()?;
        Trajectory::new(times, configs)
    }
}
