//! The ball-handler decision process (thesis ch. 5, "State and feature representation") as an
//! implicit, lazily expanded `ioc-core` graph.
//!
//! # States, actions, goal
//! - A *token* is what the ball last did: one of the grid's ball actions (`0..A`, `A = 1,433` on
//!   the thesis's grid, see [`crate::grid`]) or "the possession starts in cell `c`" (`A + c`).
//! - A state is the two most recent tokens `(previous, current)` ([`SoccerState`], a 4-byte
//!   `Copy` key): the current one holds the ball's cell, the pair gives the direction of the
//!   last move (for the turn features). `A^2 = 2.05` million action pairs, as in the thesis, plus
//!   the start states. Only reachable states are ever built.
//! - A possession's start is `(NONE, start cell)`.
//! - From every non-goal state the actions are the `A` ball actions (action id = the ball
//!   action's id) and the **end** transition (action id `A`): the possession ends without a
//!   shot (the ball is lost, goes out, or play stops). A shot and the end transition lead to
//!   the single goal state [`SoccerState::GOAL`]; any other action `a` leads to
//!   `(current, a)`. So every possession is a path start -> ball actions -> goal, ending either
//!   with its shot or with the end transition (which carries only the `end` feature: the model
//!   learns how likely a possession is to stop, not where; the rest is left to the ball actions).
//!
//! Every state has `A + 1` successors. Costs come from a per-`theta` table over
//! `(ball cell, action)` plus the turn terms, which need the previous move's direction
//! ([`crate::features`]); features are computed directly.
//!
//! # Complexity
//! `successors` is `O(A)` with no allocation beyond `out`; `cost` O(1) after an
//! `O(cells * A)` table per `theta` (built on first use, cached, shared by every possession's
//! process); `features` O(168); the heuristic O(1) after its table ([`crate::heuristic`]).

use std::sync::Arc;

use ioc_core::{
    ActionId as CoreAction, CostToGoBound, Demonstration, StateSpace, Successors, Transition,
    TransitionFeatures,
};

use crate::error::{Error, Result};
use crate::features::{self, NUM_FEATURES};
use crate::grid::{ActionId, Cell, Grid};
use crate::heuristic::{Cache, HeuristicKind};
use crate::pitch::{ActionKind, PitchPoint};
use crate::possession::{Possession, PossessionEnd};

/// "No token" (the start state has no previous token).
pub const NONE: u16 = u16::MAX;
/// The goal's token.
const GOAL_TOKEN: u16 = u16::MAX - 1;

/// A state key: the previous and the current token (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub struct SoccerState {
    prev: u16,
    cur: u16,
}

impl SoccerState {
    /// The goal: the possession has ended.
    pub const GOAL: Self = Self {
        prev: NONE,
        cur: GOAL_TOKEN,
    };

    /// The previous token, if any.
    #[must_use]
    pub const fn prev(self) -> Option<u16> {
        if self.prev == NONE {
            None
        } else {
            Some(self.prev)
        }
    }

    /// The current token.
    #[must_use]
    pub const fn cur(self) -> u16 {
        self.cur
    }

    /// Whether this is the goal.
    #[must_use]
    pub const fn is_goal(self) -> bool {
        self.cur == GOAL_TOKEN
    }
}

/// What every possession's process shares: the grid, token geometry and the per-`theta`
/// tables.
#[derive(Debug)]
pub(crate) struct Shared {
    pub(crate) grid: Grid,
    /// Ball position after each token (`A` actions, then `cells` start tokens).
    pub(crate) points: Vec<PitchPoint>,
    /// Ball cell after each token.
    pub(crate) cells: Vec<Cell>,
    /// The geometric features of each shot from each cell (`cells * shot targets` rows,
    /// cell-major), turn terms left at zero: they need the previous move. Lets the completions
    /// (ending at once), evaluated for every unexpanded state of a feature pass, skip most of
    /// the geometry.
    pub(crate) shot_geometry: Vec<[f64; features::GEOMETRIC]>,
    /// The turn angle of each shot after each move between cell centres (`NaN`: no turn,
    /// the move had no length), indexed `(from * cells + to) * shot targets + k`; empty on
    /// grids where it would exceed [`SHOT_TURN_TABLE_MAX`] entries. The upper bound and the
    /// completions need five of these per discovered state, and `atan2` dominated them.
    pub(crate) shot_turns: Vec<f64>,
    pub(crate) cache: Cache,
}

/// Shot targets whose completion costs are kept on the stack (the thesis's grid has 5);
/// grids with more take the direct path.
const FAST_SHOTS: usize = 15;

/// Largest shot-turn table built (8 M entries, 64 MB; the thesis's grid needs 0.64 M).
const SHOT_TURN_TABLE_MAX: usize = 1 << 23;

/// The ball-handler process of one possession (its start cell) on a shared pitch model. Cheap
/// to clone: the tables are shared.
#[derive(Debug, Clone)]
pub struct SoccerProcess {
    shared: Arc<Shared>,
    start: u16,
    heuristic: HeuristicKind,
}

impl SoccerProcess {
    /// The process on `grid`, starting in `start_cell` (must be a cell of the grid).
    pub fn new(grid: Grid, start_cell: Cell) -> Result<Self> {
        let actions = grid.num_actions();
        let mut points = Vec::with_capacity(actions + grid.num_cells());
        let mut cells = Vec::with_capacity(points.capacity());
        for a in 0..actions {
            let a = a as ActionId;
            points.push(grid.point(a));
            cells.push(grid.cell(a));
        }
        for c in 0..grid.num_cells() {
            let c = c as Cell;
            points.push(grid.centre(c));
            cells.push(c);
        }
        let first_shot = 4 * grid.num_cells();
        let mut shot_geometry = Vec::with_capacity(grid.num_cells() * grid.shot_targets());
        for c in 0..grid.num_cells() {
            let o = grid.centre(c as Cell);
            for k in 0..grid.shot_targets() {
                let d = grid.point((first_shot + k) as ActionId);
                shot_geometry.push(features::geometric(None, o, d));
            }
        }
        let (n, shots) = (grid.num_cells(), grid.shot_targets());
        let mut shot_turns = Vec::new();
        if n * n * shots <= SHOT_TURN_TABLE_MAX {
            shot_turns.reserve(n * n * shots);
            for from in 0..n {
                let q = grid.centre(from as Cell);
                for to in 0..n {
                    let o = grid.centre(to as Cell);
                    for k in 0..shots {
                        let d = grid.point((first_shot + k) as ActionId);
                        shot_turns.push(features::turn(Some(q), o, d).unwrap_or(f64::NAN));
                    }
                }
            }
        }
        let shared = Arc::new(Shared {
            grid,
            points,
            cells,
            shot_geometry,
            shot_turns,
            cache: Cache::default(),
        });
        Self {
            shared,
            start: 0,
            heuristic: HeuristicKind::default(),
        }
        .starting_in(start_cell)
    }

    /// The same pitch model (shared tables) for a possession starting in `cell`.
    pub fn starting_in(&self, cell: Cell) -> Result<Self> {
        let grid = &self.shared.grid;
        if usize::from(cell) >= grid.num_cells() {
            return Err(Error::InvalidParameter {
                what: format!(
                    "start cell {cell} outside the {}-cell grid",
                    grid.num_cells()
                ),
            });
        }
        Ok(Self {
            start: (grid.num_actions() + usize::from(cell)) as u16,
            ..self.clone()
        })
    }

    /// The same process with heuristic `kind`.
    #[must_use]
    pub fn with_heuristic(mut self, kind: HeuristicKind) -> Self {
        self.heuristic = kind;
        self
    }

    /// The grid.
    #[must_use]
    pub fn grid(&self) -> &Grid {
        &self.shared.grid
    }

    /// Number of ball actions `A` (the end transition is action id `A`).
    #[must_use]
    pub fn num_actions(&self) -> usize {
        self.shared.grid.num_actions()
    }

    /// The action id of the end transition.
    #[must_use]
    pub fn end_action(&self) -> CoreAction {
        self.num_actions() as CoreAction
    }

    pub(crate) fn shared(&self) -> &Shared {
        &self.shared
    }

    /// The ball position in state `s` and the previous one (`None` at the start).
    fn positions(&self, s: SoccerState) -> (Option<PitchPoint>, PitchPoint) {
        let points = &self.shared.points;
        (
            s.prev().map(|p| points[usize::from(p)]),
            points[usize::from(s.cur)],
        )
    }

    /// The state after ball action `a` in `s` (`None` if `a` is not an action).
    #[must_use]
    pub fn step(&self, s: &SoccerState, a: CoreAction) -> Option<SoccerState> {
        let actions = self.num_actions();
        let a = usize::try_from(a).ok()?;
        if s.is_goal() || a > actions {
            return None;
        }
        if a == actions || self.shared.grid.kind(a as ActionId) == ActionKind::Shot {
            return Some(SoccerState::GOAL);
        }
        Some(SoccerState {
            prev: s.cur,
            cur: a as u16,
        })
    }

    /// The demonstration of `possession` on this process's pitch model (the process itself must
    /// start where the possession starts: use [`Self::for_possession`]).
    fn path_of(&self, possession: &Possession) -> Result<Demonstration<SoccerState>> {
        let grid = &self.shared.grid;
        if possession.actions.is_empty() {
            return Err(Error::InvalidDemonstration {
                what: format!(
                    "{} possession {}: no ball actions",
                    possession.match_id, possession.index
                ),
            });
        }
        let mut s = self.start();
        let mut states = vec![s];
        let mut actions = Vec::with_capacity(possession.actions.len() + 1);
        for (k, act) in possession.actions.iter().enumerate() {
            if s.is_goal() {
                return Err(Error::InvalidDemonstration {
                    what: format!(
                        "{} possession {}: action {k} follows a shot",
                        possession.match_id, possession.index
                    ),
                });
            }
            let a = CoreAction::from(grid.action(act.kind, act.to));
            s = self.step(&s, a).expect("a grid action");
            states.push(s);
            actions.push(a);
        }
        if !s.is_goal() {
            actions.push(self.end_action());
            states.push(SoccerState::GOAL);
        }
        if (possession.end == PossessionEnd::Shot)
            != (possession.actions.last().map(|a| a.kind) == Some(ActionKind::Shot))
        {
            return Err(Error::InvalidDemonstration {
                what: format!(
                    "{} possession {}: ends {:?} but its last action is not consistent with that",
                    possession.match_id, possession.index, possession.end
                ),
            });
        }
        Ok(Demonstration { states, actions })
    }

    /// This pitch model's process for `possession` (starting in the cell where it starts) and
    /// the possession as a path of it: start, one state per ball action, then the goal (after
    /// the shot, or by the end transition).
    pub fn for_possession(
        &self,
        possession: &Possession,
    ) -> Result<(Self, Demonstration<SoccerState>)> {
        let process = self.starting_in(self.shared.grid.cell_of(possession.start))?;
        let demo = process.path_of(possession)?;
        Ok((process, demo))
    }

    /// The cost of `a` in `s` from the per-`theta` table (see [`crate::heuristic::Table`]);
    /// computed directly if `theta` has the wrong length or is not finite.
    /// The turn angle of the `k`-th shot from `s` (see [`Shared::shot_turns`]).
    #[inline]
    fn shot_turn(&self, s: SoccerState, k: usize) -> Option<f64> {
        let sh = &self.shared;
        let prev = s.prev()?;
        let cur = usize::from(sh.cells[usize::from(s.cur)]);
        if sh.shot_turns.is_empty() {
            let (q, o) = self.positions(s);
            let first = 4 * sh.grid.num_cells();
            return features::turn(q, o, sh.points[first + k]);
        }
        let from = usize::from(sh.cells[usize::from(prev)]);
        let t = sh.shot_turns[(from * sh.grid.num_cells() + cur) * sh.grid.shot_targets() + k];
        (!t.is_nan()).then_some(t)
    }

    /// `(cost of ending, cost of each shot)` from `s` under the per-`theta` table, into
    /// `costs` (`1 + shot targets` long); `None` if the table rejects `theta`.
    fn completion_costs(&self, s: SoccerState, theta: &[f64], costs: &mut [f64]) -> Option<()> {
        let sh = &self.shared;
        let cell = sh.cells[usize::from(s.cur)];
        let first = 4 * sh.grid.num_cells();
        sh.cache.with(self, theta, |t| {
            costs[0] = t.cost_with_turn(sh, cell, self.end_action(), None);
            for (k, c) in costs[1..].iter_mut().enumerate() {
                *c = t.cost_with_turn(sh, cell, (first + k) as CoreAction, self.shot_turn(s, k));
            }
        })
    }

    /// The transitions straight into the goal: the end action, then the five shots.
    fn completion_actions(&self) -> impl Iterator<Item = CoreAction> + use<> {
        let grid = &self.shared.grid;
        std::iter::once(self.end_action())
            .chain((4 * grid.num_cells()..grid.num_actions()).map(|a| a as CoreAction))
    }

    /// [`CostToGoBound::completion_features`] from the features themselves (two passes over
    /// the completions): the reference the tabulated fast path is tested against, and its
    /// fallback for weights the table rejects or grids with many shot targets.
    fn completion_features_direct(&self, s: SoccerState, theta: &[f64], out: &mut [f64]) {
        let mut mass = ioc_core::numerics::LogSumExp::new();
        for a in self.completion_actions() {
            mass.add(-self.tabulated_cost(s, a, theta));
        }
        let total = -mass.value();
        let mut f = [0.0; NUM_FEATURES];
        for a in self.completion_actions() {
            let p = (total - self.tabulated_cost(s, a, theta)).exp();
            self.features(&s, a, &mut f);
            for (o, v) in out.iter_mut().zip(&f) {
                *o += p * v;
            }
        }
    }

    fn tabulated_cost(&self, s: SoccerState, a: CoreAction, theta: &[f64]) -> f64 {
        let direct = || {
            let mut f = [0.0; NUM_FEATURES];
            self.features(&s, a, &mut f);
            f.iter().zip(theta).map(|(x, t)| x * t).sum()
        };
        let (q, o) = self.positions(s);
        let cell = self.shared.cells[usize::from(s.cur)];
        self.shared
            .cache
            .with(self, theta, |t| t.cost(&self.shared, q, o, cell, a))
            .unwrap_or_else(direct)
    }
}

impl StateSpace for SoccerProcess {
    type State = SoccerState;

    fn start(&self) -> SoccerState {
        SoccerState {
            prev: NONE,
            cur: self.start,
        }
    }

    fn is_goal(&self, s: &SoccerState) -> bool {
        s.is_goal()
    }
}

impl Successors for SoccerProcess {
    fn successors(&self, s: &SoccerState, out: &mut Vec<Transition<SoccerState>>) {
        if s.is_goal() {
            return;
        }
        let grid = &self.shared.grid;
        let field = 4 * grid.num_cells();
        out.reserve(self.num_actions() + 1);
        for a in 0..field {
            out.push(Transition {
                action: a as CoreAction,
                next: SoccerState {
                    prev: s.cur,
                    cur: a as u16,
                },
                log_prob: 0.0,
            });
        }
        for a in field..=self.num_actions() {
            out.push(Transition {
                action: a as CoreAction,
                next: SoccerState::GOAL,
                log_prob: 0.0,
            });
        }
    }
}

impl TransitionFeatures for SoccerProcess {
    fn num_features(&self) -> usize {
        NUM_FEATURES
    }

    fn features(&self, s: &SoccerState, action: CoreAction, out: &mut [f64]) {
        if action == self.end_action() || s.is_goal() {
            features::end_features(out);
            return;
        }
        let (q, o) = self.positions(*s);
        features::action_features(&self.shared.grid, q, o, action as ActionId, out);
    }

    fn cost(&self, s: &SoccerState, action: CoreAction, theta: &[f64]) -> f64 {
        self.tabulated_cost(*s, action, theta)
    }
}

impl CostToGoBound for SoccerProcess {
    /// The selected heuristic ([`HeuristicKind`]); `0` at the goal.
    fn cost_to_go_bound(&self, s: &SoccerState, theta: &[f64]) -> f64 {
        if s.is_goal() {
            return 0.0;
        }
        let cell = self.shared.cells[usize::from(s.cur)];
        let kind = self.heuristic;
        // Weights that are not 168 finite numbers: `-inf` is always admissible.
        self.shared
            .cache
            .with(self, theta, |t| t.heuristic(kind, cell))
            .unwrap_or(f64::NEG_INFINITY)
    }

    /// `-ln` of the weight of ending at once: the end transition and the shots (each leads
    /// straight to the goal), an upper bound on `h_soft` that SoftStar counts towards its lower
    /// estimate of `Z` for unexpanded states. Six cost lookups.
    fn cost_to_go_upper_bound(&self, s: &SoccerState, theta: &[f64]) -> f64 {
        if s.is_goal() {
            return 0.0;
        }
        let shots = self.shared.grid.shot_targets();
        let mut mass = ioc_core::numerics::LogSumExp::new();
        let mut costs = [0.0; FAST_SHOTS + 1];
        if shots <= FAST_SHOTS {
            // One table lookup for the costs (this runs once per discovered state).
            if self
                .completion_costs(*s, theta, &mut costs[..=shots])
                .is_none()
            {
                return f64::INFINITY; // weights that are not 168 finite numbers: claim nothing
            }
            for c in &costs[..=shots] {
                mass.add(-c);
            }
        } else {
            self.completion_actions()
                .for_each(|a| mass.add(-self.tabulated_cost(*s, a, theta)));
        }
        let up = -mass.value();
        if up.is_nan() { f64::INFINITY } else { up }
    }

    /// The upper bound is exactly the weight of the transitions into the goal.
    const COMPLETIONS: bool = true;

    /// The features of ending at once (end, or one of the shots), each weighted by its
    /// share `e^{-cost}` of them: what SoftStar's feature pass adds for an unexpanded state.
    /// O(shot targets): costs from the per-`theta` table, shot geometry from a per-cell table,
    /// one turn angle per shot.
    fn completion_features(&self, s: &SoccerState, theta: &[f64], out: &mut [f64]) {
        if s.is_goal() {
            return;
        }
        let sh = &self.shared;
        let shots = sh.grid.shot_targets();
        let cell = sh.cells[usize::from(s.cur)];
        let mut costs = [0.0; FAST_SHOTS + 1];
        if shots > FAST_SHOTS
            || self
                .completion_costs(*s, theta, &mut costs[..=shots])
                .is_none()
        {
            self.completion_features_direct(*s, theta, out);
            return;
        }
        let costs = &costs[..=shots];
        let mut mass = ioc_core::numerics::LogSumExp::new();
        for c in costs {
            mass.add(-c);
        }
        let total = -mass.value();
        out[features::END] += (total - costs[0]).exp();
        for k in 0..shots {
            let p = (total - costs[k + 1]).exp();
            let mut g = sh.shot_geometry[usize::from(cell) * shots + k];
            if let Some(t) = self.shot_turn(*s, k) {
                g[features::TURN] = t;
                g[features::INV_TURN] = features::inverse(t);
            }
            for (j, &v) in g.iter().enumerate() {
                if let Some(i) = features::index_in_group(ActionKind::Shot, j) {
                    out[i] += p * v;
                }
                out[features::SHARED + j] += p * v;
            }
        }
    }
}
