//! Trajectory log-likelihood `sum_t log pi(a_t | s_t)` under the waypoint-guided policy (the
//! objective the fit maximises).

use std::collections::BTreeMap;

use nalgebra::DVector;

use crate::error::Result;
use crate::model::{WaypointDemo, WaypointModel, check_demos};
use crate::recursion::{LinearTerms, WaypointPass};

/// Demonstrations sharing a waypoint timing (the same steps to go `T_i - t_j`): they share one
/// backward pass, to the longest member's horizon.
#[derive(Debug, Clone)]
pub(crate) struct Group {
    /// Waypoint steps to go, ascending.
    pub(crate) waypoint_steps: Vec<usize>,
    /// The longest member horizon.
    pub(crate) len: usize,
    /// Indices of the members, ascending.
    pub(crate) members: Vec<usize>,
}

/// Groups `demos` by timing, in ascending order of the timing (deterministic); returns the
/// groups and each demonstration's group. O(total waypoints log).
pub(crate) fn group(demos: &[&WaypointDemo]) -> (Vec<Group>, Vec<usize>) {
    let mut by_timing: BTreeMap<Vec<usize>, Group> = BTreeMap::new();
    for (i, d) in demos.iter().enumerate() {
        let key = d.waypoints().steps_to_go();
        let g = by_timing.entry(key.clone()).or_insert_with(|| Group {
            waypoint_steps: key,
            len: 0,
            members: Vec::new(),
        });
        g.len = g.len.max(d.horizon());
        g.members.push(i);
    }
    let groups: Vec<Group> = by_timing.into_values().collect();
    let mut of = vec![0; demos.len()];
    for (gi, g) in groups.iter().enumerate() {
        for &i in &g.members {
            of[i] = gi;
        }
    }
    (groups, of)
}

/// `sum_t log pi_t(a~_t | s~_t)` of one demonstration given its pass and linear terms.
/// O(T (mn + m^2)).
pub(crate) fn trajectory_log_likelihood(
    pass: &WaypointPass,
    lin: &LinearTerms,
    demo: &WaypointDemo,
) -> Result<f64> {
    let (states, actions) = (demo.states(), demo.actions());
    let horizon = demo.horizon();
    let mut r = DVector::zeros(actions.nrows());
    let mut total = 0.0;
    for t in 0..horizon {
        let k = horizon - t;
        let st = pass.step_unchecked(k);
        r.copy_from(&actions.column(t));
        r -= &lin.ff[k - 1];
        r.gemv(-1.0, st.gain(), &states.column(t), 1.0);
        total += st.log_density(&r)?;
    }
    Ok(total)
}

/// Log-likelihood of one demonstration under the model's policy for its goal, waypoints and
/// horizon. O(T (m+n)^3).
pub fn log_likelihood(model: &WaypointModel, demo: &WaypointDemo) -> Result<f64> {
    log_likelihood_many(model, std::slice::from_ref(demo))
}

/// Total log-likelihood of a set of demonstrations, summed in input order. One backward pass
/// per distinct waypoint timing (to its longest horizon) is shared by the demonstrations with
/// that timing; each demonstration adds O(T (n^2 + mn)). So the cost is
/// O(timings T (m+n)^3 + total steps n (n + m)).
///
/// [`ilqr_intent::Error::Empty`] for no demonstrations, [`ilqr_intent::Error::Shape`] for
/// demonstrations of other dimensions than the model's, [`ilqr_intent::Error::Numerical`] if
/// the result is not finite.
pub fn log_likelihood_many(model: &WaypointModel, demos: &[WaypointDemo]) -> Result<f64> {
    let refs: Vec<&WaypointDemo> = demos.iter().collect();
    check_demos(model, &refs)?;
    let (groups, of) = group(&refs);
    let passes = groups
        .iter()
        .map(|g| WaypointPass::build(model, g.len, g.waypoint_steps.clone()))
        .collect::<Result<Vec<_>>>()?;
    let mut total = 0.0;
    for (d, &gi) in demos.iter().zip(&of) {
        let pass = &passes[gi];
        let lin = LinearTerms::new(model, pass, d.waypoints(), d.goal())?;
        total += trajectory_log_likelihood(pass, &lin, d)?;
    }
    finite(total, "log-likelihood")
}

pub(crate) fn finite(x: f64, what: &str) -> Result<f64> {
    if x.is_finite() {
        Ok(x)
    } else {
        Err(ilqr_intent::Error::Numerical {
            what: format!("{what} is {x}"),
        }
        .into())
    }
}
