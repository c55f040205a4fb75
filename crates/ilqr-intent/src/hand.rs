//! The thesis's hand model (ch. 6, "State Representation and Quadratic Cost Matrices").
//!
//! State `s = [x y z, vx vy vz, ax ay az, 1]` (10-dim), action `a = [vx vy vz]` (3-dim): the
//! velocity over the next step. With time step `dt` the bookkeeping is linear and exact:
//! `p' = p + dt a`, `v' = a`, `acc' = (a - v) / dt`, `1' = 1`.
//! `x = [a; s]` is 13-dim: indices 0–2 action, 3–5 position, 6–8 velocity, 9–11 acceleration,
//! 12 constant.

use nalgebra::{DMatrix, DVector};

use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::model::{Dynamics, LqrModel, Mask};

/// State dimension of the hand model.
pub const STATE_DIM: usize = 10;
/// Action dimension of the hand model.
pub const ACTION_DIM: usize = 3;

fn check_dt(dt: f64) -> Result<()> {
    if dt.is_finite() && dt > 0.0 {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "dt",
            reason: format!("time step must be positive and finite, got {dt}"),
        })
    }
}

/// Hand dynamics with time step `dt` (seconds per step) and isotropic process noise of
/// standard deviation `noise_std` on position, velocity and acceleration (none on the
/// constant). With `noise_std = 0`, `s_{t+1} = A s_t + B a_t` exactly.
pub fn dynamics(dt: f64, noise_std: f64) -> Result<Dynamics> {
    check_dt(dt)?;
    if !(noise_std.is_finite() && noise_std >= 0.0) {
        return Err(Error::InvalidParameter {
            name: "noise_std",
            reason: format!("must be non-negative and finite, got {noise_std}"),
        });
    }
    let mut a = DMatrix::zeros(STATE_DIM, STATE_DIM);
    let mut b = DMatrix::zeros(STATE_DIM, ACTION_DIM);
    for i in 0..3 {
        a[(i, i)] = 1.0; // p' = p + dt a
        b[(i, i)] = dt;
        b[(3 + i, i)] = 1.0; // v' = a
        a[(6 + i, 3 + i)] = -1.0 / dt; // acc' = (a - v) / dt
        b[(6 + i, i)] = 1.0 / dt;
    }
    a[(9, 9)] = 1.0;
    let mut sigma = DMatrix::zeros(STATE_DIM, STATE_DIM);
    for i in 0..9 {
        sigma[(i, i)] = noise_std * noise_std;
    }
    Dynamics::new(a, b, sigma)
}

/// The thesis's sparsity masks: `M` trains every entry not involving a position (action,
/// velocity, acceleration and constant terms); `M_f` trains only the position block.
#[must_use]
pub fn masks() -> (Mask, Mask) {
    let d = STATE_DIM + ACTION_DIM;
    let m = Mask::from_fn(d, |i, j| !(3..6).contains(&i) && !(3..6).contains(&j));
    let f = Mask::from_fn(STATE_DIM, |i, j| i < 3 && j < 3);
    (m, f)
}

/// A starting model: `M` = identity on the action block, `M_f` = identity on positions.
pub fn initial_model(dt: f64, noise_std: f64) -> Result<LqrModel> {
    let dynm = dynamics(dt, noise_std)?;
    let mut m = DMatrix::zeros(STATE_DIM + ACTION_DIM, STATE_DIM + ACTION_DIM);
    let mut mf = DMatrix::zeros(STATE_DIM, STATE_DIM);
    for i in 0..3 {
        m[(i, i)] = 1.0;
        mf[(i, i)] = 1.0;
    }
    LqrModel::new(dynm, m, mf)
}

/// The state `[p, v, acc, 1]`.
#[must_use]
pub fn state(p: [f64; 3], v: [f64; 3], acc: [f64; 3]) -> DVector<f64> {
    let mut s = DVector::zeros(STATE_DIM);
    for i in 0..3 {
        s[i] = p[i];
        s[3 + i] = v[i];
        s[6 + i] = acc[i];
    }
    s[9] = 1.0;
    s
}

/// The goal state for a target position: `[target, 0, 0, 1]` (only its position matters
/// under the thesis's `M_f` mask).
#[must_use]
pub fn goal(target: [f64; 3]) -> DVector<f64> {
    state(target, [0.0; 3], [0.0; 3])
}

/// A demonstration from observed hand positions `p_0..p_T` (at least two), starting at rest
/// (`v_0 = acc_0 = 0`): `a_t = (p_{t+1} - p_t) / dt`, and the states follow the noise-free
/// dynamics exactly.
pub fn demonstration(positions: &[[f64; 3]], dt: f64, target: [f64; 3]) -> Result<Demonstration> {
    check_dt(dt)?;
    if positions.len() < 2 {
        return Err(Error::Empty {
            what: "hand trajectory (needs at least two positions)".into(),
        });
    }
    let dynm = dynamics(dt, 0.0)?;
    let steps = positions.len() - 1;
    let mut states = DMatrix::zeros(STATE_DIM, steps + 1);
    let mut actions = DMatrix::zeros(ACTION_DIM, steps);
    let mut s = state(positions[0], [0.0; 3], [0.0; 3]);
    states.set_column(0, &s);
    for t in 0..steps {
        let a = DVector::from_fn(3, |i, _| (positions[t + 1][i] - positions[t][i]) / dt);
        s = dynm.a() * &s + dynm.b() * &a;
        actions.set_column(t, &a);
        states.set_column(t + 1, &s);
    }
    Demonstration::new(states, actions, goal(target))
}
