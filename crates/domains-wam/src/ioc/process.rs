//! The decision process of one scene on the roadmap, for ioc-core's engines and learner.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock, PoisonError, RwLock};

use ioc_core::hash::FxBuild;
use ioc_core::{ActionId, CostToGoBound, StateSpace, Successors, Transition, TransitionFeatures};

use super::features::{EdgeFeaturizer, NUM_FEATURES};
use super::heuristic::{
    BoundCoefficients, DEFAULT_FLOOR_MARGIN, DEFAULT_MASS_SWEEPS, SceneBounds, floor_for,
};
use crate::roadmap_scene::SceneRoadmap;

/// Memoised transition features: `(state, action)` to a row of `f32`s.
#[derive(Debug, Default)]
struct Memo {
    index: HashMap<u64, u32, FxBuild>,
    rows: Vec<f32>,
}

/// Weights and their `D_theta` table.
type ThetaTable = (Vec<f64>, Arc<Vec<f64>>);

/// The roadmap decision process of one scene: states are [`SceneRoadmap`] states (`u32`
/// roadmap node ids, then the scene's start and goal), transitions its free edges
/// (deterministic, checked lazily), features the [`NUM_FEATURES`] of
/// [`super::features`] (computed on first use and memoised per transition, as `f32`), the
/// goal the scene's goal state, and the heuristic the admissible bound of
/// [`super::heuristic`]. Implements ioc-core's `Model` (so `SoftStar`, the exact engines and
/// the learner run on it) and is `Sync`.
#[derive(Debug)]
pub struct WamProcess {
    graph: SceneRoadmap,
    featurizer: EdgeFeaturizer,
    memo: Mutex<Memo>,
    floor: f64,
    bounds: OnceLock<SceneBounds>,
    /// `D_theta` of the last weights asked for, with those weights.
    theta_table: RwLock<Option<ThetaTable>>,
}

impl WamProcess {
    /// The process of a scene graph with the heuristic's floor at `ln K + 0.5`
    /// ([`DEFAULT_FLOOR_MARGIN`], `K` = [`SceneRoadmap::max_out_degree`]). O(1): everything
    /// else is lazy (the heuristic's per-scene tables on its first use).
    #[must_use]
    pub fn new(graph: SceneRoadmap) -> Self {
        let floor = floor_for(graph.max_out_degree(), DEFAULT_FLOOR_MARGIN);
        Self::with_floor(graph, floor)
    }

    /// The process with the heuristic's floor `c_f` (see [`super::heuristic`]); learn with the
    /// constant's weight bounded below by it ([`super::theta_lower_bounds`]).
    #[must_use]
    pub fn with_floor(graph: SceneRoadmap, floor: f64) -> Self {
        let featurizer = EdgeFeaturizer::new(graph.world().clone(), graph.scene());
        Self {
            graph,
            featurizer,
            memo: Mutex::new(Memo::default()),
            floor,
            bounds: OnceLock::new(),
            theta_table: RwLock::new(None),
        }
    }

    /// The heuristic's floor `c_f`.
    #[must_use]
    pub fn floor(&self) -> f64 {
        self.floor
    }

    /// The heuristic's per-scene tables (computed on first use).
    pub fn scene_bounds(&self) -> &SceneBounds {
        self.bounds.get_or_init(|| {
            SceneBounds::new(
                &self.graph,
                &self.featurizer,
                self.floor,
                DEFAULT_MASS_SWEEPS,
            )
        })
    }

    /// The scene graph.
    #[must_use]
    pub fn graph(&self) -> &SceneRoadmap {
        &self.graph
    }

    /// The feature evaluator.
    #[must_use]
    pub fn featurizer(&self) -> &EdgeFeaturizer {
        &self.featurizer
    }

    /// Transitions whose features have been computed so far.
    #[must_use]
    pub fn memoised_transitions(&self) -> usize {
        self.memo
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .index
            .len()
    }

    /// The heuristic's per-weights distance table `D_theta`
    /// ([`SceneBounds::theta_distances`]), cached for the last `theta` (one Dijkstra over the
    /// roadmap when `theta` changes).
    pub fn theta_distances(&self, theta: &[f64], c: &BoundCoefficients) -> Arc<Vec<f64>> {
        let same = |t: &[f64]| {
            t.len() == theta.len() && t.iter().zip(theta).all(|(a, b)| a.to_bits() == b.to_bits())
        };
        {
            let guard = self
                .theta_table
                .read()
                .unwrap_or_else(PoisonError::into_inner);
            if let Some((t, d)) = guard.as_ref()
                && same(t)
            {
                return d.clone();
            }
        }
        let d = Arc::new(self.scene_bounds().theta_distances(&self.graph, theta, c));
        *self
            .theta_table
            .write()
            .unwrap_or_else(PoisonError::into_inner) = Some((theta.to_vec(), d.clone()));
        d
    }

    /// A lower bound on the least cost from `s` to the goal under `theta`
    /// ([`SceneBounds::path_cost_bound`]): the A* heuristic of
    /// [`super::most_likely_path`]. `0` for a `theta` the bound does not cover.
    #[must_use]
    pub fn path_cost_bound(&self, s: u32, theta: &[f64]) -> f64 {
        if self.graph.is_goal(&s) {
            return 0.0;
        }
        let Some(c) = self.bound_coefficients(theta) else {
            return 0.0;
        };
        let d = self.theta_distances(theta, &c);
        self.scene_bounds().path_cost_bound(s, &c, Some(&d))
    }

    /// The per-transition lower bound's coefficients for `theta` on this scene (`None` for a
    /// `theta` of the wrong length or with a non-finite entry).
    #[must_use]
    pub fn bound_coefficients(&self, theta: &[f64]) -> Option<BoundCoefficients> {
        BoundCoefficients::new(theta, self.graph.max_edge_length())
    }

    /// Runs `f` on the memoised feature row of `s --action-->` (computing it first); `None`
    /// when `s` has no such action.
    fn with_row<R>(&self, s: u32, action: ActionId, f: impl FnOnce(&[f32]) -> R) -> Option<R> {
        // The state in the low bits: the Fx hash's low bits (the table's bucket index) depend
        // only on the key's low bits, so with the state on top every transition with the same
        // action id fell into one probe chain (measured: a warm inference of 46,884
        // expansions spent 83% of its 10 s in this lookup).
        let key = (u64::from(action) << 32) | u64::from(s);
        {
            let memo = self.memo.lock().unwrap_or_else(PoisonError::into_inner);
            if let Some(&row) = memo.index.get(&key) {
                let start = row as usize * NUM_FEATURES;
                return Some(f(&memo.rows[start..start + NUM_FEATURES]));
            }
        }
        let t = self.graph.target(s, action)?;
        let (from, to) = (self.graph.config(s)?, self.graph.config(t)?);
        let mut buf = [0.0f64; NUM_FEATURES];
        self.featurizer
            .features(from, to, t == self.graph.goal_state(), &mut buf);
        let mut memo = self.memo.lock().unwrap_or_else(PoisonError::into_inner);
        // Another thread may have stored the same row meanwhile: keep the first.
        let row = if let Some(&row) = memo.index.get(&key) {
            row
        } else {
            let row = (memo.rows.len() / NUM_FEATURES) as u32;
            memo.rows.extend(buf.iter().map(|&x| x as f32));
            memo.index.insert(key, row);
            row
        };
        let start = row as usize * NUM_FEATURES;
        Some(f(&memo.rows[start..start + NUM_FEATURES]))
    }
}

impl StateSpace for WamProcess {
    type State = u32;

    fn start(&self) -> u32 {
        self.graph.start_state()
    }

    fn is_goal(&self, s: &u32) -> bool {
        self.graph.is_goal(s)
    }
}

impl Successors for WamProcess {
    fn successors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        self.graph.successors(s, out);
    }
}

impl TransitionFeatures for WamProcess {
    fn num_features(&self) -> usize {
        NUM_FEATURES
    }

    /// The memoised features of `s --action-->` (all zeros for an action that does not
    /// exist).
    fn features(&self, s: &u32, action: ActionId, out: &mut [f64]) {
        let done = self.with_row(*s, action, |row| {
            for (o, &x) in out.iter_mut().zip(row) {
                *o = f64::from(x);
            }
        });
        if done.is_none() {
            out[..NUM_FEATURES].fill(0.0);
        }
    }

    fn cost(&self, s: &u32, action: ActionId, theta: &[f64]) -> f64 {
        self.with_row(*s, action, |row| {
            row.iter().zip(theta).map(|(&x, &t)| f64::from(x) * t).sum()
        })
        .unwrap_or(0.0)
    }
}

impl CostToGoBound for WamProcess {
    /// The bound of [`super::heuristic`]: `0` at the goal, `+inf` for states that cannot
    /// reach it, `-inf` where the bound does not hold.
    fn cost_to_go_bound(&self, s: &u32, theta: &[f64]) -> f64 {
        if self.graph.is_goal(s) {
            return 0.0;
        }
        let Some(c) = self.bound_coefficients(theta) else {
            return f64::NEG_INFINITY;
        };
        let d = self.theta_distances(theta, &c);
        self.scene_bounds().bound(*s, &c, Some(&d))
    }
}
