//! The pen-stroke decision process of a character skeleton (thesis ch. 5, "State and feature
//! representation"), as an implicit, lazily expanded `ioc-core` graph.
//!
//! # States, actions, goal
//! - A state is `(previous node, current node, covered-edge bitmap)` ([`CharState`], a 16-byte
//!   `Copy` key; [`NONE`] stands for "no node"). There are `2^|E| (|V| + 1)^2` keys
//!   ([`Skeleton::state_space_size`]); only the reachable ones are ever built.
//! - The start has no node and nothing covered. Its actions are the *initial transitions*: put
//!   the pen down at any node `d` (action id `d`), giving `(NONE, d, 0)`.
//! - From a node state `(p, c, B)` the actions go to every *other* node `d` (action id `d`): to a
//!   neighbour along an edge it is an *edge draw* (`B | bit(edge)`, retracing a covered edge is
//!   allowed and covers nothing new), otherwise a *pen lift* (`B` unchanged). The new state is
//!   `(c, d, B')`. Transitions are deterministic.
//! - Goals: every state whose bitmap covers all edges (any current node); goals are terminal.
//!
//! Decisions the thesis leaves open ("any transition between nodes in the skeleton is allowed"):
//! - no move from a node to itself (a "lift" that goes nowhere would be a free self-loop of the
//!   state, adding only a geometric factor to every path's weight);
//! - a move between neighbours is always the edge draw, never also offered as a lift (one
//!   action per destination, so a demonstration's path is unique given its node sequence).
//!
//! So the start has `|V|` successors and every node state `|V| - 1`.
//!
//! # Complexity
//! [`CharProcess::new`] is `O(|V|^2 + |E|)`; `successors` is `O(|V|)` with no allocation beyond
//! `out`; `features` and `cost` are O(1); the heuristic is `O(|E|)` per state after an
//! `O(|V|^3)` table per `theta` (see [`crate::heuristic`]).

use ioc_core::{
    ActionId, CostToGoBound, Demonstration, StateSpace, Successors, Transition, TransitionFeatures,
};

use crate::demo::CharDemo;
use crate::error::{Error, Result};
pub use crate::features::NONE;
use crate::features::{Geometry, MoveKind, NUM_FEATURES};
use crate::heuristic::{Cache, HeuristicKind};
use crate::skeleton::Skeleton;

/// A state key: previous node, current node (each [`NONE`] for "no node") and the covered-edge
/// bitmap (bit `i` = edge `i` of the skeleton).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
#[repr(C)]
pub struct CharState {
    pub(crate) covered: u64,
    pub(crate) prev: u8,
    pub(crate) cur: u8,
}

impl CharState {
    /// The start state: no node, nothing covered.
    pub const START: Self = Self {
        covered: 0,
        prev: NONE,
        cur: NONE,
    };

    /// The state at node `cur`, arrived from `prev` (`None` right after the initial transition),
    /// with the edges of `covered` drawn. `cur` must be a node id (not [`NONE`]).
    #[must_use]
    pub const fn at(prev: Option<u8>, cur: u8, covered: u64) -> Self {
        Self {
            covered,
            prev: match prev {
                Some(p) => p,
                None => NONE,
            },
            cur,
        }
    }

    /// The previous node, if any.
    #[must_use]
    pub const fn prev(self) -> Option<u8> {
        if self.prev == NONE {
            None
        } else {
            Some(self.prev)
        }
    }

    /// The current node (`None` at the start).
    #[must_use]
    pub const fn cur(self) -> Option<u8> {
        if self.cur == NONE {
            None
        } else {
            Some(self.cur)
        }
    }

    /// The covered-edge bitmap.
    #[must_use]
    pub const fn covered(self) -> u64 {
        self.covered
    }

    /// Whether this is the start state.
    #[must_use]
    pub const fn is_start(self) -> bool {
        self.cur == NONE
    }

    /// The key as one integer: bits 0-63 the bitmap, 64-71 the previous node, 72-79 the
    /// current node.
    #[must_use]
    pub const fn pack(self) -> u128 {
        self.covered as u128 | (self.prev as u128) << 64 | (self.cur as u128) << 72
    }

    /// The inverse of [`pack`](Self::pack); `None` if bits above 79 are set.
    #[must_use]
    pub const fn unpack(key: u128) -> Option<Self> {
        if key >> 80 != 0 {
            return None;
        }
        Some(Self {
            covered: key as u64,
            prev: (key >> 64) as u8,
            cur: (key >> 72) as u8,
        })
    }
}

/// The decision process of one skeleton. Implements `StateSpace`, `Successors`,
/// `TransitionFeatures` (the 28 features of [`crate::features`]) and `CostToGoBound` (the
/// heuristic selected by [`with_heuristic`](Self::with_heuristic), by default the admissible
/// bound of [`crate::heuristic`]), hence `ioc_core::Model`.
#[derive(Debug)]
pub struct CharProcess {
    skeleton: Skeleton,
    geometry: Geometry,
    full: u64,
    heuristic: HeuristicKind,
    cache: Cache,
}

impl Clone for CharProcess {
    /// Clones the process; the per-`theta` heuristic table is rebuilt on first use.
    fn clone(&self) -> Self {
        Self {
            skeleton: self.skeleton.clone(),
            geometry: self.geometry.clone(),
            full: self.full,
            heuristic: self.heuristic,
            cache: Cache::default(),
        }
    }
}

impl CharProcess {
    /// The process of `skeleton` (already validated by [`Skeleton::new`]), with the
    /// admissible heuristic. `O(|V|^2 + |E|)`.
    #[must_use]
    pub fn new(skeleton: Skeleton) -> Self {
        let m = skeleton.edges().len();
        let full = if m >= 64 { u64::MAX } else { (1u64 << m) - 1 };
        let geometry = Geometry::new(&skeleton);
        Self {
            skeleton,
            geometry,
            full,
            heuristic: HeuristicKind::default(),
            cache: Cache::default(),
        }
    }

    /// The same process with `kind` as its `CostToGoBound`.
    #[must_use]
    pub fn with_heuristic(mut self, kind: HeuristicKind) -> Self {
        self.heuristic = kind;
        self
    }

    /// The heuristic used as `CostToGoBound`.
    #[must_use]
    pub const fn heuristic_kind(&self) -> HeuristicKind {
        self.heuristic
    }

    /// The skeleton.
    #[must_use]
    pub const fn skeleton(&self) -> &Skeleton {
        &self.skeleton
    }

    /// The per-pair geometry the features are computed from.
    #[must_use]
    pub const fn geometry(&self) -> &Geometry {
        &self.geometry
    }

    /// The bitmap with every edge covered.
    #[must_use]
    pub const fn full_mask(&self) -> u64 {
        self.full
    }

    /// Number of nodes.
    #[must_use]
    pub fn num_nodes(&self) -> usize {
        self.geometry.num_nodes()
    }

    /// The kind of action `dest` in state `s`, or `None` if `dest` is not an action there
    /// (out of range, the current node itself, or `s` is a goal).
    #[must_use]
    pub fn move_kind(&self, s: &CharState, dest: u8) -> Option<MoveKind> {
        if self.is_goal(s) {
            return None;
        }
        self.geometry.move_kind(s.cur, dest)
    }

    /// The state reached by action `dest` from `s`, or `None` if it is not an action there.
    #[must_use]
    pub fn step(&self, s: &CharState, dest: u8) -> Option<CharState> {
        let kind = self.move_kind(s, dest)?;
        Some(self.next_state(s, dest, kind))
    }

    #[inline]
    fn next_state(&self, s: &CharState, dest: u8, kind: MoveKind) -> CharState {
        match kind {
            MoveKind::Initial => CharState::at(None, dest, s.covered),
            MoveKind::Lift => CharState::at(Some(s.cur), dest, s.covered),
            MoveKind::Draw => {
                let bit = self.geometry.edge(s.cur, dest).map_or(0, |e| 1u64 << e);
                CharState::at(Some(s.cur), dest, s.covered | bit)
            }
        }
    }

    /// `demo` as a path of this process (start first, goal last; action = destination node),
    /// the form ioc-core's learner takes. Errors: [`Error::InvalidDemonstration`] if `demo`
    /// is not a valid path to the goal on this skeleton ([`CharDemo::validate`]). `O(L |E|)`.
    pub fn demonstration(&self, demo: &CharDemo) -> Result<Demonstration<CharState>> {
        demo.validate(&self.skeleton)?;
        let mut s = CharState::START;
        let mut states = vec![s];
        let mut actions = Vec::with_capacity(demo.nodes.len());
        for &d in &demo.nodes {
            s = self
                .step(&s, d)
                .ok_or_else(|| Error::InvalidDemonstration {
                    what: format!("no move from {s:?} to node {d}"),
                })?;
            states.push(s);
            actions.push(ActionId::from(d));
        }
        Ok(Demonstration { states, actions })
    }

    /// The per-`theta` heuristic table cache (shared by every `CostToGoBound` call).
    pub(crate) const fn cache(&self) -> &Cache {
        &self.cache
    }
}

impl StateSpace for CharProcess {
    type State = CharState;

    fn start(&self) -> CharState {
        CharState::START
    }

    fn is_goal(&self, s: &CharState) -> bool {
        s.covered & self.full == self.full
    }
}

impl Successors for CharProcess {
    /// `|V|` initial transitions from the start, `|V| - 1` moves from a node state, in
    /// increasing destination order; nothing from a goal.
    fn successors(&self, s: &CharState, out: &mut Vec<Transition<CharState>>) {
        if self.is_goal(s) {
            return;
        }
        let n = self.num_nodes() as u8;
        out.reserve(usize::from(n));
        for d in 0..n {
            if let Some(kind) = self.geometry.move_kind(s.cur, d) {
                out.push(Transition::deterministic(
                    ActionId::from(d),
                    self.next_state(s, d, kind),
                ));
            }
        }
    }
}

impl TransitionFeatures for CharProcess {
    fn num_features(&self) -> usize {
        NUM_FEATURES
    }

    /// The features of action `action` in `s`; all zeros for an action that does not exist.
    fn features(&self, s: &CharState, action: ActionId, out: &mut [f64]) {
        match u8::try_from(action) {
            Ok(d) => self.geometry.write_features(s.prev, s.cur, d, out),
            Err(_) => out[..NUM_FEATURES].fill(0.0),
        }
    }

    fn cost(&self, s: &CharState, action: ActionId, theta: &[f64]) -> f64 {
        // A table lookup (see `heuristic::Table`): the search asks for one cost per transition.
        u8::try_from(action).map_or(0.0, |d| self.tabulated_cost(s, d, theta))
    }
}

impl CostToGoBound for CharProcess {
    /// The selected heuristic ([`HeuristicKind`]); `0` at goals.
    fn cost_to_go_bound(&self, s: &CharState, theta: &[f64]) -> f64 {
        self.heuristic_value(self.heuristic, s, theta)
    }
}
