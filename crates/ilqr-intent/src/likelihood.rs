//! Trajectory log-likelihood `sum_t log pi(a_t | s_t)` (the likelihood inside eq. 6.7 and the
//! objective the fit maximises).

use nalgebra::{DMatrix, DVector};

use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::model::{LqrModel, check_finite, check_len, check_shape};
use crate::recursion::{LinearPass, QuadraticPass, log_gaussian};

/// `sum_{t < observed} log pi_t(a_t | s_t)` for the first `actions.ncols()` steps of a
/// trajectory of total horizon `horizon`, time `t` using the policy at `horizon - t` steps to
/// go. O(observed (mn + m^2)), one small allocation.
pub(crate) fn prefix_sum(
    quad: &QuadraticPass,
    lin: &LinearPass,
    states: &DMatrix<f64>,
    actions: &DMatrix<f64>,
    horizon: usize,
) -> f64 {
    let mut r = DVector::zeros(actions.nrows());
    let mut total = 0.0;
    for t in 0..actions.ncols() {
        let k = horizon - t;
        let st = quad.step(k);
        r.copy_from(&actions.column(t));
        r -= &lin.ff[k - 1];
        r.gemv(-1.0, &st.gain, &states.column(t), 1.0);
        total += log_gaussian(st, &r);
    }
    total
}

/// Log-likelihood of one demonstration under the model's MaxEnt policy for its goal and
/// horizon. O(T (m+n)^3).
pub fn log_likelihood(model: &LqrModel, demo: &Demonstration) -> Result<f64> {
    log_likelihood_many(model, std::slice::from_ref(demo))
}

/// Total log-likelihood of a set of demonstrations. One quadratic pass to the longest horizon
/// is shared by all (steps-to-go indexing); each demonstration adds O(T (n^2 + mn)).
pub fn log_likelihood_many(model: &LqrModel, demos: &[Demonstration]) -> Result<f64> {
    let horizon = check_demos(model, demos)?;
    let quad = QuadraticPass::new(model, horizon)?;
    let mut total = 0.0;
    for d in demos {
        let lin = LinearPass::new(model, &quad, d.goal())?;
        total += prefix_sum(&quad, &lin, d.states(), d.actions(), d.horizon());
    }
    finite(total, "log-likelihood")
}

/// Log-likelihood of an observed prefix `s_0..s_t`, `a_0..a_{t-1}` (`states` has `t+1` or
/// `t` columns, `actions` `t`) under the hypothesis (goal, `horizon`): the likelihood factor of
/// eq. 6.7, computed directly (no goal precomputation). O(horizon (m+n)^3).
pub fn prefix_log_likelihood(
    model: &LqrModel,
    states: &DMatrix<f64>,
    actions: &DMatrix<f64>,
    goal: &DVector<f64>,
    horizon: usize,
) -> Result<f64> {
    let t = actions.ncols();
    check_prefix(model, states, actions)?;
    check_len("goal", goal, model.state_dim())?;
    if horizon < t.max(1) {
        return Err(Error::Horizon {
            horizon,
            reason: format!("shorter than the observed prefix of {t} steps"),
        });
    }
    let quad = QuadraticPass::new(model, horizon)?;
    let lin = LinearPass::new(model, &quad, goal)?;
    finite(
        prefix_sum(&quad, &lin, states, actions, horizon),
        "prefix log-likelihood",
    )
}

pub(crate) fn check_prefix(
    model: &LqrModel,
    states: &DMatrix<f64>,
    actions: &DMatrix<f64>,
) -> Result<()> {
    let t = actions.ncols();
    let cols = if states.ncols() == t { t } else { t + 1 };
    check_shape("observed states", states, model.state_dim(), cols)?;
    check_shape("observed actions", actions, model.action_dim(), t)?;
    check_finite("observed states", states)?;
    check_finite("observed actions", actions)
}

/// Checks demonstrations against the model; returns the longest horizon.
pub(crate) fn check_demos(model: &LqrModel, demos: &[Demonstration]) -> Result<usize> {
    if demos.is_empty() {
        return Err(Error::Empty {
            what: "demonstrations".into(),
        });
    }
    let mut horizon = 0;
    for (i, d) in demos.iter().enumerate() {
        d.check_against(model, i)?;
        horizon = horizon.max(d.horizon());
    }
    Ok(horizon)
}

pub(crate) fn finite(x: f64, what: &str) -> Result<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(Error::Numerical {
            what: format!("{what} is {x}"),
        })
    }
}
