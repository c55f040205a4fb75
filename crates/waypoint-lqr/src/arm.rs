//! An `n`-joint arm in the thesis's representation (ch. 7, "Continuous state-action
//! representation"): ilqr-intent's hand model with joints in place of Cartesian axes.
//!
//! State `s = [q, q_dot, q_ddot, 1]` (`3 J + 1`), action `a = q_dot` over the next step (`J`);
//! with time step `dt` the bookkeeping is linear and exact: `q' = q + dt a`, `q_dot' = a`,
//! `q_ddot' = (a - q_dot) / dt`, `1' = 1`. `x = [a; s]`: indices `0..J` action, then
//! `J..2J` positions, `2J..3J` velocities, `3J..4J` accelerations, `4J` the constant. The
//! 7-joint Barrett WAM gives the 22-dim state of the thesis's experiments
//! ([`WAM_JOINTS`]); with 3 joints this is exactly ilqr-intent's hand model.

use ilqr_intent::model::check_finite;
use ilqr_intent::{Dynamics, LqrModel, Mask};
use nalgebra::{DMatrix, DVector};

use crate::error::Result;
use crate::model::WaypointModel;

/// Joints of the Barrett WAM (state dimension 22, action dimension 7).
pub const WAM_JOINTS: usize = 7;

/// State dimension `3 J + 1` of a `joints`-joint arm.
#[must_use]
pub fn state_dim(joints: usize) -> usize {
    3 * joints + 1
}

fn check(joints: usize, dt: f64) -> Result<()> {
    if joints == 0 {
        return Err(ilqr_intent::Error::InvalidParameter {
            name: "joints",
            reason: "an arm needs at least one joint".into(),
        }
        .into());
    }
    if !(dt.is_finite() && dt > 0.0) {
        return Err(ilqr_intent::Error::InvalidParameter {
            name: "dt",
            reason: format!("time step must be positive and finite, got {dt}"),
        }
        .into());
    }
    Ok(())
}

/// Arm dynamics with time step `dt` (seconds per step) and isotropic process noise of
/// standard deviation `noise_std` on positions, velocities and accelerations (none on the
/// constant). [`ilqr_intent::Error::InvalidParameter`] for no joints, a non-positive `dt` or
/// a negative `noise_std`. O(J^2).
pub fn dynamics(joints: usize, dt: f64, noise_std: f64) -> Result<Dynamics> {
    check(joints, dt)?;
    if !(noise_std.is_finite() && noise_std >= 0.0) {
        return Err(ilqr_intent::Error::InvalidParameter {
            name: "noise_std",
            reason: format!("must be non-negative and finite, got {noise_std}"),
        }
        .into());
    }
    let n = state_dim(joints);
    let mut a = DMatrix::zeros(n, n);
    let mut b = DMatrix::zeros(n, joints);
    for i in 0..joints {
        a[(i, i)] = 1.0; // q' = q + dt a
        b[(i, i)] = dt;
        b[(joints + i, i)] = 1.0; // q_dot' = a
        a[(2 * joints + i, joints + i)] = -1.0 / dt; // q_ddot' = (a - q_dot) / dt
        b[(2 * joints + i, i)] = 1.0 / dt;
    }
    a[(n - 1, n - 1)] = 1.0;
    let mut sigma = DMatrix::zeros(n, n);
    for i in 0..n - 1 {
        sigma[(i, i)] = noise_std * noise_std;
    }
    Ok(Dynamics::new(a, b, sigma)?)
}

/// The thesis's masks extended to waypoints: `M` trains every entry not involving a position
/// (action, velocity, acceleration and constant terms), `M_f` and `M_w` only the position
/// block. O(J^2).
#[must_use]
pub fn masks(joints: usize) -> (Mask, Mask, Mask) {
    let n = state_dim(joints);
    let positions = joints..2 * joints;
    let m = Mask::from_fn(n + joints, |i, j| {
        !positions.contains(&i) && !positions.contains(&j)
    });
    let f = Mask::from_fn(n, |i, j| i < joints && j < joints);
    (m, f.clone(), f)
}

/// A starting model: `M` the identity on the action block, `M_f` and `M_w` the identity on
/// the positions ([`initial_model_scaled`] with unit weights). Errors as [`dynamics`].
/// O(J^3).
pub fn initial_model(joints: usize, dt: f64, noise_std: f64) -> Result<WaypointModel> {
    initial_model_scaled(joints, dt, noise_std, [1.0; 3])
}

/// A starting model with `M = w[0] I` on the action block, `M_f = w[1] I` and
/// `M_w = w[2] I` on the positions. The scales matter to a gradient fit that starts there:
/// with unit weights a model over `T` steps of joint velocities (rad per unit phase) pays
/// about `T |v|^2` to move and 1 per squared radian to miss its goal, so it starts out
/// preferring to stay put and the fit must first grow `M_f` by orders of magnitude.
/// [`ilqr_intent::Error::InvalidParameter`] for a weight that is not finite and positive;
/// otherwise errors as [`dynamics`]. O(J^3).
pub fn initial_model_scaled(
    joints: usize,
    dt: f64,
    noise_std: f64,
    weights: [f64; 3],
) -> Result<WaypointModel> {
    if let Some(w) = weights.iter().find(|w| !(w.is_finite() && **w > 0.0)) {
        return Err(ilqr_intent::Error::InvalidParameter {
            name: "weights",
            reason: format!("initial weights must be finite and positive, got {w}"),
        }
        .into());
    }
    let dynm = dynamics(joints, dt, noise_std)?;
    let n = state_dim(joints);
    let mut m = DMatrix::zeros(n + joints, n + joints);
    let mut goal = DMatrix::zeros(n, n);
    let mut waypoint = DMatrix::zeros(n, n);
    for i in 0..joints {
        m[(i, i)] = weights[0];
        goal[(i, i)] = weights[1];
        waypoint[(i, i)] = weights[2];
    }
    WaypointModel::new(LqrModel::new(dynm, m, goal)?, waypoint)
}

/// The state `[q, q_dot, q_ddot, 1]` from three vectors of one length `J >= 1`.
/// [`ilqr_intent::Error::Shape`] / [`ilqr_intent::Error::NonFinite`] /
/// [`ilqr_intent::Error::InvalidParameter`] otherwise. O(J).
pub fn state(
    q: &DVector<f64>,
    q_dot: &DVector<f64>,
    q_ddot: &DVector<f64>,
) -> Result<DVector<f64>> {
    let joints = q.len();
    check(joints, 1.0)?;
    for (what, v) in [("q", q), ("q_dot", q_dot), ("q_ddot", q_ddot)] {
        ilqr_intent::model::check_len(what, v, joints)?;
        check_finite(what, v)?;
    }
    let mut s = DVector::zeros(state_dim(joints));
    s.rows_mut(0, joints).copy_from(q);
    s.rows_mut(joints, joints).copy_from(q_dot);
    s.rows_mut(2 * joints, joints).copy_from(q_ddot);
    s[3 * joints] = 1.0;
    Ok(s)
}

/// The state at rest at configuration `q`: `[q, 0, 0, 1]`, a goal or a waypoint target
/// (only its positions matter under the position masks of [`masks`]). Non-finite entries of
/// `q` are kept (and rejected where the state is validated). O(J).
#[must_use]
pub fn goal(q: &DVector<f64>) -> DVector<f64> {
    let joints = q.len();
    let mut s = DVector::zeros(state_dim(joints));
    s.rows_mut(0, joints).copy_from(q);
    s[3 * joints] = 1.0;
    s
}
