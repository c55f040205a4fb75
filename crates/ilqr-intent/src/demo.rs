//! Demonstrations: one trajectory of states and actions with the goal it was aimed at.

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::model::{LqrModel, check_finite, check_len, check_shape};

/// A demonstrated trajectory `s_0, a_0, s_1, ..., a_{T-1}, s_T` towards goal `s_G`.
///
/// States are the columns of an `n x (T+1)` matrix, actions the columns of an `m x T` matrix;
/// the horizon `T` is the number of actions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Demonstration {
    states: DMatrix<f64>,
    actions: DMatrix<f64>,
    goal: DVector<f64>,
}

impl Demonstration {
    /// Validated demonstration: finite, `T >= 1` actions, one more state than actions, goal of
    /// the state's length.
    pub fn new(states: DMatrix<f64>, actions: DMatrix<f64>, goal: DVector<f64>) -> Result<Self> {
        if actions.ncols() == 0 {
            return Err(Error::Empty {
                what: "demonstration (no actions)".into(),
            });
        }
        check_shape(
            "demonstration states",
            &states,
            states.nrows(),
            actions.ncols() + 1,
        )?;
        check_len("demonstration goal", &goal, states.nrows())?;
        check_finite("demonstration states", &states)?;
        check_finite("demonstration actions", &actions)?;
        check_finite("demonstration goal", &goal)?;
        Ok(Self {
            states,
            actions,
            goal,
        })
    }

    /// The horizon `T` (number of actions).
    #[must_use]
    pub fn horizon(&self) -> usize {
        self.actions.ncols()
    }

    /// States as columns (`n x (T+1)`).
    #[must_use]
    pub fn states(&self) -> &DMatrix<f64> {
        &self.states
    }

    /// Actions as columns (`m x T`).
    #[must_use]
    pub fn actions(&self) -> &DMatrix<f64> {
        &self.actions
    }

    /// The goal state `s_G`.
    #[must_use]
    pub fn goal(&self) -> &DVector<f64> {
        &self.goal
    }

    /// Checks the dimensions against a model; `index` names the demonstration in errors.
    pub(crate) fn check_against(&self, model: &LqrModel, index: usize) -> Result<()> {
        check_shape(
            &format!("states of demonstration {index}"),
            &self.states,
            model.state_dim(),
            self.horizon() + 1,
        )?;
        check_shape(
            &format!("actions of demonstration {index}"),
            &self.actions,
            model.action_dim(),
            self.horizon(),
        )
    }
}

/// Mean Euclidean distance covered per step over `dims` of the state (`avgdist` of the
/// duration inference `T = t + dist(s_t, s_G) / avgdist`). O(total steps * |dims|).
/// [`Error::Empty`] for no demonstrations or no dimensions, [`Error::Index`] for a dimension
/// out of range.
pub fn average_step_distance(demos: &[Demonstration], dims: &[usize]) -> Result<f64> {
    if demos.is_empty() {
        return Err(Error::Empty {
            what: "demonstrations".into(),
        });
    }
    if dims.is_empty() {
        return Err(Error::Empty {
            what: "distance dimensions".into(),
        });
    }
    let (mut total, mut steps) = (0.0, 0usize);
    for d in demos {
        let s = d.states();
        for &i in dims {
            if i >= s.nrows() {
                return Err(Error::Index {
                    what: "distance dimension".into(),
                    index: i,
                    len: s.nrows(),
                });
            }
        }
        for t in 0..d.horizon() {
            total += dims
                .iter()
                .map(|&i| (s[(i, t + 1)] - s[(i, t)]).powi(2))
                .sum::<f64>()
                .sqrt();
        }
        steps += d.horizon();
    }
    Ok(total / steps as f64)
}
