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
    pub(crate) cache: Cache,
}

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
        let shared = Arc::new(Shared {
            grid,
            points,
            cells,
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
        let grid = &self.shared.grid;
        let (q, o) = self.positions(*s);
        let cell = self.shared.cells[usize::from(s.cur)];
        // One table lookup for the six costs (this runs once per discovered state).
        let up = self.shared.cache.with(self, theta, |t| {
            let mut mass = ioc_core::numerics::LogSumExp::new();
            mass.add(-t.cost(&self.shared, q, o, cell, self.end_action()));
            for a in 4 * grid.num_cells()..grid.num_actions() {
                mass.add(-t.cost(&self.shared, q, o, cell, a as CoreAction));
            }
            -mass.value()
        });
        // Weights that are not 168 finite numbers: `+inf` claims nothing.
        up.filter(|u| !u.is_nan()).unwrap_or(f64::INFINITY)
    }
}
