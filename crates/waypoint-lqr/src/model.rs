//! The waypoint model (eq. 7.1 on top of eqs. 6.1–6.2, cost form with a factor 1/2) and
//! demonstrations that carry their waypoints.

use ilqr_intent::model::{check_finite, check_len, check_psd, check_shape, check_symmetric};
use ilqr_intent::{Demonstration, Dynamics, LqrModel};
use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::waypoints::Waypoints;

/// A MaxEnt LQR model with a waypoint penalty: ilqr-intent's stage cost `(1/2) x^T M x` on
/// `x = [a; s]` and final cost `(1/2) (s_T - s_G)^T M_f (s_T - s_G)`, plus
/// `(1/2) (s_t - s_{w_t})^T M_w (s_t - s_{w_t})` at every time `t` a waypoint is attached to
/// (eq. 7.1), with one `M_w` shared by all waypoints.
///
/// The thesis (and DESIGN §3) write the costs without the 1/2: our `M_w` is twice theirs,
/// like `M` and `M_f` (see `docs/waypoint-lqr.md`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "WaypointModelData", into = "WaypointModelData")]
pub struct WaypointModel {
    base: LqrModel,
    m_w: DMatrix<f64>,
}

/// The serialised form of [`WaypointModel`], validated on deserialisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointModelData {
    /// The dynamics.
    pub dynamics: Dynamics,
    /// `M`, `(m+n) x (m+n)`.
    pub m: DMatrix<f64>,
    /// `M_f`, `n x n`.
    pub m_f: DMatrix<f64>,
    /// `M_w`, `n x n`.
    pub m_w: DMatrix<f64>,
}

impl TryFrom<WaypointModelData> for WaypointModel {
    type Error = Error;

    fn try_from(d: WaypointModelData) -> Result<Self> {
        Self::new(LqrModel::new(d.dynamics, d.m, d.m_f)?, d.m_w)
    }
}

impl From<WaypointModel> for WaypointModelData {
    fn from(w: WaypointModel) -> Self {
        Self {
            dynamics: w.base.dynamics().clone(),
            m: w.base.m().clone(),
            m_f: w.base.m_f().clone(),
            m_w: w.m_w,
        }
    }
}

impl WaypointModel {
    /// Validated model: `base` (dynamics, `M`, `M_f`, validated by [`LqrModel::new`]) and
    /// `m_w`, `n x n`, finite, symmetric positive semi-definite (so that the waypoint terms
    /// only increase every `C_aa`). O(n^3).
    pub fn new(base: LqrModel, m_w: DMatrix<f64>) -> Result<Self> {
        let n = base.state_dim();
        check_shape("M_w", &m_w, n, n)?;
        check_finite("M_w", &m_w)?;
        check_symmetric("M_w", &m_w)?;
        check_psd("M_w", &m_w)?;
        Ok(Self { base, m_w })
    }

    /// The model with `M_w = 0`: ilqr-intent's model, whatever the waypoints. O(n^2).
    #[must_use]
    pub fn without_waypoint_cost(base: LqrModel) -> Self {
        let n = base.state_dim();
        Self {
            base,
            m_w: DMatrix::zeros(n, n),
        }
    }

    /// The model without its waypoint cost (dynamics, `M`, `M_f`).
    #[must_use]
    pub fn base(&self) -> &LqrModel {
        &self.base
    }

    /// The dynamics.
    #[must_use]
    pub fn dynamics(&self) -> &Dynamics {
        self.base.dynamics()
    }

    /// The stage cost matrix `M` on `x = [a; s]`.
    #[must_use]
    pub fn m(&self) -> &DMatrix<f64> {
        self.base.m()
    }

    /// The final cost matrix `M_f`.
    #[must_use]
    pub fn m_f(&self) -> &DMatrix<f64> {
        self.base.m_f()
    }

    /// The waypoint cost matrix `M_w`.
    #[must_use]
    pub fn m_w(&self) -> &DMatrix<f64> {
        &self.m_w
    }

    /// State dimension `n`.
    #[must_use]
    pub fn state_dim(&self) -> usize {
        self.base.state_dim()
    }

    /// Action dimension `m`.
    #[must_use]
    pub fn action_dim(&self) -> usize {
        self.base.action_dim()
    }

    /// Waypoint cost `(1/2) (s - w)^T M_w (s - w)` (eq. 7.1 in cost form); both of length `n`.
    /// [`ilqr_intent::Error::Shape`] on a wrong length. O(n^2).
    pub fn waypoint_cost(&self, s: &DVector<f64>, w: &DVector<f64>) -> Result<f64> {
        check_len("state", s, self.state_dim())?;
        check_len("waypoint", w, self.state_dim())?;
        let e = s - w;
        Ok(0.5 * e.dot(&(&self.m_w * &e)))
    }
}

/// A demonstrated trajectory with the waypoints it was guided by (e.g. a discrete planner's
/// path for its scene, resampled to the demonstration's horizon).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "WaypointDemoData", into = "WaypointDemoData")]
pub struct WaypointDemo {
    demo: Demonstration,
    waypoints: Waypoints,
}

/// The serialised form of [`WaypointDemo`], validated on deserialisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointDemoData {
    /// The trajectory and goal.
    pub demo: Demonstration,
    /// Its waypoints.
    pub waypoints: Waypoints,
}

impl TryFrom<WaypointDemoData> for WaypointDemo {
    type Error = Error;

    fn try_from(d: WaypointDemoData) -> Result<Self> {
        Self::new(d.demo, d.waypoints)
    }
}

impl From<WaypointDemo> for WaypointDemoData {
    fn from(d: WaypointDemo) -> Self {
        Self {
            demo: d.demo,
            waypoints: d.waypoints,
        }
    }
}

impl WaypointDemo {
    /// Validated pair: the waypoints' horizon is the demonstration's
    /// ([`ilqr_intent::Error::Horizon`] otherwise) and their targets have the state's length
    /// ([`ilqr_intent::Error::Shape`]). O(count n).
    pub fn new(demo: Demonstration, waypoints: Waypoints) -> Result<Self> {
        if waypoints.horizon() != demo.horizon() {
            return Err(ilqr_intent::Error::Horizon {
                horizon: waypoints.horizon(),
                reason: format!(
                    "the waypoints' horizon differs from the demonstration's {}",
                    demo.horizon()
                ),
            }
            .into());
        }
        waypoints.check_dim(demo.states().nrows())?;
        Ok(Self { demo, waypoints })
    }

    /// The trajectory and goal.
    #[must_use]
    pub fn demo(&self) -> &Demonstration {
        &self.demo
    }

    /// The waypoints.
    #[must_use]
    pub fn waypoints(&self) -> &Waypoints {
        &self.waypoints
    }

    /// The horizon `T` (number of actions).
    #[must_use]
    pub fn horizon(&self) -> usize {
        self.demo.horizon()
    }

    /// States as columns (`n x (T+1)`).
    #[must_use]
    pub fn states(&self) -> &DMatrix<f64> {
        self.demo.states()
    }

    /// Actions as columns (`m x T`).
    #[must_use]
    pub fn actions(&self) -> &DMatrix<f64> {
        self.demo.actions()
    }

    /// The goal state `s_G`.
    #[must_use]
    pub fn goal(&self) -> &DVector<f64> {
        self.demo.goal()
    }

    /// Checks the dimensions against a model; `index` names the demonstration in errors.
    pub(crate) fn check_against(&self, model: &WaypointModel, index: usize) -> Result<()> {
        check_shape(
            &format!("states of demonstration {index}"),
            self.states(),
            model.state_dim(),
            self.horizon() + 1,
        )?;
        check_shape(
            &format!("actions of demonstration {index}"),
            self.actions(),
            model.action_dim(),
            self.horizon(),
        )?;
        Ok(())
    }
}

/// Checks demonstrations against the model: not empty, dimensions. O(count).
pub(crate) fn check_demos(model: &WaypointModel, demos: &[&WaypointDemo]) -> Result<()> {
    if demos.is_empty() {
        return Err(ilqr_intent::Error::Empty {
            what: "demonstrations".into(),
        }
        .into());
    }
    for (i, d) in demos.iter().enumerate() {
        d.check_against(model, i)?;
    }
    Ok(())
}
