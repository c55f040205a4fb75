//! The decision process of one scene on the roadmap, for ioc-core's engines and learner.

use std::collections::HashMap;
use std::sync::{Arc, Mutex, OnceLock, PoisonError, RwLock};

use ioc_core::hash::FxBuild;
use ioc_core::{ActionId, CostToGoBound, StateSpace, Successors, Transition, TransitionFeatures};
use nalgebra::Vector3;

use super::features::{EdgeFeaturizer, NUM_FEATURES, combine_destination};
use super::heuristic::{
    BoundCoefficients, DEFAULT_FLOOR_MARGIN, DEFAULT_MASS_SWEEPS, SceneBounds, floor_for,
};
use crate::roadmap_scene::SceneRoadmap;

/// Memoised features, as `f32`. Per state (dense index, [`NO_ROW`] until computed): its
/// destination contributions ([`EdgeFeaturizer::destination_contributions`]) and end-effector
/// position, shared by every transition into (and, for the position, out of) it. Per
/// transition, only with more than one sample per edge (whose interior samples cost poses):
/// the full row, keyed `(action, state)`.
#[derive(Debug, Default)]
struct Memo {
    node_index: Vec<u32>,
    node_rows: Vec<f32>,
    node_ee: Vec<Vector3<f64>>,
    edge_index: HashMap<u64, u32, FxBuild>,
    edge_rows: Vec<f32>,
}

/// A state without a memoised row.
const NO_ROW: u32 = u32::MAX;

impl Memo {
    fn node(&self, s: u32) -> Option<usize> {
        match self.node_index.get(s as usize) {
            Some(&r) if r != NO_ROW => Some(r as usize),
            _ => None,
        }
    }

    /// Row `r`'s end-effector position, and its destination contributions into `row` (as
    /// `f64`) when asked for.
    fn terms(&self, r: usize, row: Option<&mut [f64; NUM_FEATURES]>) -> Vector3<f64> {
        if let Some(row) = row {
            let stored = &self.node_rows[r * NUM_FEATURES..(r + 1) * NUM_FEATURES];
            for (o, &x) in row.iter_mut().zip(stored) {
                *o = f64::from(x);
            }
        }
        self.node_ee[r]
    }
}

/// Weights and their `D_theta` table.
type ThetaTable = (Vec<f64>, Arc<Vec<f64>>);

/// The roadmap decision process of one scene: states are [`SceneRoadmap`] states (`u32`
/// roadmap node ids, then the scene's start and goal), transitions its free edges
/// (deterministic, checked lazily), features the [`NUM_FEATURES`] of
/// [`super::features`] (each state's destination contributions computed on first use and
/// memoised as `f32`; full rows memoised per transition only with more than one sample), the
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
        Self::with_featurizer(graph, featurizer, floor)
    }

    /// The process with the heuristic's floor `floor` and `samples` feature samples per
    /// transition ([`EdgeFeaturizer::with_samples`]; the default is one, see
    /// [`super::features`] for why).
    ///
    /// # Errors
    /// [`crate::Error::InvalidParameter`] for `samples` out of range.
    pub fn with_samples(graph: SceneRoadmap, floor: f64, samples: usize) -> crate::Result<Self> {
        let featurizer =
            EdgeFeaturizer::new(graph.world().clone(), graph.scene()).with_samples(samples)?;
        Ok(Self::with_featurizer(graph, featurizer, floor))
    }

    fn with_featurizer(graph: SceneRoadmap, featurizer: EdgeFeaturizer, floor: f64) -> Self {
        let memo = Memo {
            node_index: vec![NO_ROW; graph.num_states()],
            ..Memo::default()
        };
        Self {
            graph,
            featurizer,
            memo: Mutex::new(memo),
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

    /// States whose destination contributions have been computed so far.
    #[must_use]
    pub fn memoised_states(&self) -> usize {
        self.lock().node_ee.len()
    }

    /// Transitions whose full feature rows are memoised (0 with one sample per transition,
    /// whose rows are assembled from the states' on every call).
    #[must_use]
    pub fn memoised_transitions(&self) -> usize {
        self.lock().edge_index.len()
    }

    fn lock(&self) -> std::sync::MutexGuard<'_, Memo> {
        self.memo.lock().unwrap_or_else(PoisonError::into_inner)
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
        self.scene_bounds().path_cost_bound(s, &c, &d)
    }

    /// The per-transition lower bound's coefficients for `theta` on this scene (`None` for a
    /// `theta` of the wrong length or with a non-finite entry).
    #[must_use]
    pub fn bound_coefficients(&self, theta: &[f64]) -> Option<BoundCoefficients> {
        BoundCoefficients::new(
            theta,
            self.graph.max_edge_length(),
            self.featurizer.samples(),
        )
    }

    /// The destination contributions (as `f64`, into `row`) and end-effector position of
    /// state `s`, computed on first use; `None` for a state that does not exist.
    fn node_terms(&self, s: u32, row: Option<&mut [f64; NUM_FEATURES]>) -> Option<Vector3<f64>> {
        {
            let memo = self.lock();
            if let Some(r) = memo.node(s) {
                return Some(memo.terms(r, row));
            }
        }
        let q = self.graph.config(s)?;
        let mut buf = [0.0f64; NUM_FEATURES];
        let ee = self
            .featurizer
            .destination_contributions(q, self.graph.is_goal(&s), &mut buf);
        let mut memo = self.lock();
        // Another thread may have stored the same state meanwhile: keep the first.
        let r = if let Some(r) = memo.node(s) {
            r
        } else {
            let r = memo.node_ee.len();
            memo.node_rows.extend(buf.iter().map(|&x| x as f32));
            memo.node_ee.push(ee);
            memo.node_index[s as usize] = r as u32;
            r
        };
        Some(memo.terms(r, row))
    }

    /// Runs `f` on the feature row of `s --action-->`: the destination's memoised
    /// contributions combined with the edge's terms (memoised as a full row when the edge has
    /// interior samples); `None` when `s` has no such action.
    fn with_row<R>(&self, s: u32, action: ActionId, f: impl FnOnce(&[f64]) -> R) -> Option<R> {
        let mut row = [0.0f64; NUM_FEATURES];
        let interior = self.featurizer.samples() > 1;
        // The state in the low bits: before `FxHasher::finish` mixed its output, the hash's
        // low bits (the table's bucket index) depended only on the key's low bits, so with the
        // state on top every transition with the same action id fell into one probe chain
        // (measured: a warm inference of 46,884 expansions spent 83% of its 10 s in this
        // lookup). Either order is fine now.
        let key = (u64::from(action) << 32) | u64::from(s);
        if interior {
            let memo = self.lock();
            if let Some(&r) = memo.edge_index.get(&key) {
                let r = r as usize * NUM_FEATURES;
                for (o, &x) in row.iter_mut().zip(&memo.edge_rows[r..r + NUM_FEATURES]) {
                    *o = f64::from(x);
                }
                drop(memo);
                return Some(f(&row));
            }
        }
        let t = self.graph.target(s, action)?;
        let (from, to) = (self.graph.config(s)?, self.graph.config(t)?);
        let mut dest = [0.0f64; NUM_FEATURES];
        // Both ends memoised (the usual case on a hot path): one lock for both.
        let known = {
            let memo = self.lock();
            match (memo.node(t), memo.node(s)) {
                (Some(rt), Some(rs)) => {
                    Some((memo.terms(rt, Some(&mut dest)), memo.terms(rs, None)))
                }
                _ => None,
            }
        };
        let (ee_to, ee_from) = match known {
            Some(ees) => ees,
            None => (
                self.node_terms(t, Some(&mut dest))?,
                self.node_terms(s, None)?,
            ),
        };
        self.featurizer
            .edge_terms(from, to, &ee_from, &ee_to, &mut row);
        combine_destination(&mut row, dest);
        if interior {
            // The caller sees the stored (f32) row, on this call as on later ones.
            for x in &mut row {
                *x = f64::from(*x as f32);
            }
            let mut memo = self.lock();
            if !memo.edge_index.contains_key(&key) {
                let r = (memo.edge_rows.len() / NUM_FEATURES) as u32;
                memo.edge_rows.extend(row.iter().map(|&x| x as f32));
                memo.edge_index.insert(key, r);
            }
        }
        Some(f(&row))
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
        let done = self.with_row(*s, action, |row| out[..NUM_FEATURES].copy_from_slice(row));
        if done.is_none() {
            out[..NUM_FEATURES].fill(0.0);
        }
    }

    fn cost(&self, s: &u32, action: ActionId, theta: &[f64]) -> f64 {
        self.with_row(*s, action, |row| {
            row.iter().zip(theta).map(|(&x, &t)| x * t).sum()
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
        self.scene_bounds().bound(*s, &c, &d)
    }
}
