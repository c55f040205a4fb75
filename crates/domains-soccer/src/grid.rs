//! Cells of the normalised pitch and the ball actions over them (thesis ch. 5, "State and
//! feature representation").
//!
//! # Cells
//! The thesis's grid ([`Grid::THESIS`]) has `21 x 17 = 357` cells of 5 m (along `x`) by 4 m
//! (along `y`); cell `col * rows + row`, `col = floor(x / cell_x)`, `row = floor((y + 34) /
//! cell_y)`, both clamped to the pitch (a point on the far touchline belongs to the last cell).
//! Coarser grids (any `cols x rows` covering the pitch) give reduced action spaces small enough
//! for exact inference in tests.
//!
//! # Actions
//! A ball action is a type and a destination: pass, cross, dribble (a carry) and clear(ance)
//! to any cell, and a shot aimed at the goal: one of the *shot targets*, the cells of the last
//! column whose rows overlap `|y| < 10 m` (the width of the goal area; rows 6-10, so 5 targets,
//! on the thesis's grid). `4 * 357 + 5 = 1,433` actions, as in the thesis. Action ids:
//! `kind * cells + cell` for the four field types, `4 * cells + k` for the `k`-th shot target.
//! A shot's destination point is on the goal line (`x = 105`) at its row's centre.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::pitch::{ActionKind, LENGTH, PitchPoint, WIDTH};

/// Half the width of the band of rows that shots may be aimed at (the goal area, metres).
pub const SHOT_BAND: f64 = 10.0;

/// A cell id.
pub type Cell = u16;

/// A ball action id (see the module docs for the layout).
pub type ActionId = u16;

/// A rectangular grid over the normalised pitch.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct Grid {
    cols: u16,
    rows: u16,
    /// First shot row and number of shot targets.
    first_shot_row: u16,
    shot_targets: u16,
}

impl Grid {
    /// The thesis's grid: 21 x 17 cells of 5 x 4 m, 1,433 actions.
    pub const THESIS: Self = Self {
        cols: 21,
        rows: 17,
        first_shot_row: 6,
        shot_targets: 5,
    };

    /// A `cols x rows` grid over the 105 x 68 m pitch (each at least 1; at most 4,096 actions
    /// so that ids fit the compact state key).
    pub fn new(cols: usize, rows: usize) -> Result<Self> {
        if cols == 0 || rows == 0 || 4 * cols * rows + rows > 4096 {
            return Err(Error::InvalidParameter {
                what: format!(
                    "grid {cols} x {rows}: need at least one cell and at most ~1,000 cells"
                ),
            });
        }
        let cell_y = WIDTH / rows as f64;
        let overlaps = |row: usize| {
            let lo = row as f64 * cell_y - WIDTH / 2.0;
            lo < SHOT_BAND && lo + cell_y > -SHOT_BAND
        };
        let first = (0..rows).find(|&r| overlaps(r)).unwrap_or(rows / 2);
        let count = (first..rows).take_while(|&r| overlaps(r)).count().max(1);
        let to_u16 = |v: usize| u16::try_from(v).expect("bounded above");
        Ok(Self {
            cols: to_u16(cols),
            rows: to_u16(rows),
            first_shot_row: to_u16(first),
            shot_targets: to_u16(count),
        })
    }

    /// Columns (along `x`).
    #[must_use]
    pub const fn cols(&self) -> usize {
        self.cols as usize
    }

    /// Rows (along `y`).
    #[must_use]
    pub const fn rows(&self) -> usize {
        self.rows as usize
    }

    /// Number of cells.
    #[must_use]
    pub const fn num_cells(&self) -> usize {
        self.cols as usize * self.rows as usize
    }

    /// Number of shot targets.
    #[must_use]
    pub const fn shot_targets(&self) -> usize {
        self.shot_targets as usize
    }

    /// Number of ball actions: `4 * cells + shot targets`.
    #[must_use]
    pub const fn num_actions(&self) -> usize {
        4 * self.num_cells() + self.shot_targets()
    }

    /// Cell length along `x` (metres).
    #[must_use]
    pub fn cell_x(&self) -> f64 {
        LENGTH / f64::from(self.cols)
    }

    /// Cell width along `y` (metres).
    #[must_use]
    pub fn cell_y(&self) -> f64 {
        WIDTH / f64::from(self.rows)
    }

    /// The cell holding `p` (clamped to the pitch).
    #[must_use]
    pub fn cell_of(&self, p: PitchPoint) -> Cell {
        let p = p.clamped();
        let col = ((p.x / self.cell_x()).floor() as usize).min(self.cols() - 1);
        let row = (((p.y + WIDTH / 2.0) / self.cell_y()).floor() as usize).min(self.rows() - 1);
        (col * self.rows() + row) as Cell
    }

    /// `(col, row)` of a cell.
    #[must_use]
    pub const fn col_row(&self, cell: Cell) -> (usize, usize) {
        (cell as usize / self.rows(), cell as usize % self.rows())
    }

    /// The centre of a cell.
    #[must_use]
    pub fn centre(&self, cell: Cell) -> PitchPoint {
        let (col, row) = self.col_row(cell);
        PitchPoint {
            x: (col as f64 + 0.5) * self.cell_x(),
            y: (row as f64 + 0.5) * self.cell_y() - WIDTH / 2.0,
        }
    }

    /// The action of `kind` towards `p`: its cell for field kinds; for a shot the target whose
    /// row is nearest `p.y` (whatever the recorded end point, shots are aimed at the goal).
    #[must_use]
    pub fn action(&self, kind: ActionKind, p: PitchPoint) -> ActionId {
        let cells = self.num_cells();
        match kind {
            ActionKind::Shot => {
                let (_, row) = self.col_row(self.cell_of(PitchPoint { x: LENGTH, y: p.y }));
                let first = self.first_shot_row as usize;
                let k = row.clamp(first, first + self.shot_targets() - 1) - first;
                (4 * cells + k) as ActionId
            }
            _ => (kind.index() * cells) as ActionId + self.cell_of(p),
        }
    }

    /// The type of action `a` (`a < num_actions`).
    #[must_use]
    pub const fn kind(&self, a: ActionId) -> ActionKind {
        match a as usize / self.num_cells() {
            0 => ActionKind::Pass,
            1 => ActionKind::Cross,
            2 => ActionKind::Dribble,
            3 => ActionKind::Clear,
            _ => ActionKind::Shot,
        }
    }

    /// The destination cell of action `a` (for a shot, its goal-line cell).
    #[must_use]
    pub const fn cell(&self, a: ActionId) -> Cell {
        let cells = self.num_cells();
        let id = a as usize;
        if id >= 4 * cells {
            ((self.cols() - 1) * self.rows() + self.first_shot_row as usize + (id - 4 * cells))
                as Cell
        } else {
            (id % cells) as Cell
        }
    }

    /// Where action `a` sends the ball: its cell's centre; for a shot, the goal line at its
    /// row's centre.
    #[must_use]
    pub fn point(&self, a: ActionId) -> PitchPoint {
        let c = self.centre(self.cell(a));
        if matches!(self.kind(a), ActionKind::Shot) {
            PitchPoint { x: LENGTH, y: c.y }
        } else {
            c
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn thesis_counts() {
        let g = Grid::THESIS;
        assert_eq!(Grid::new(21, 17).unwrap(), g);
        assert_eq!(g.num_cells(), 357);
        assert_eq!(g.num_actions(), 1433);
        // Two-action states: about 2.05 million (thesis).
        assert_eq!(g.num_actions() * g.num_actions(), 2_053_489);
        let ys: Vec<f64> = (4 * 357..1433).map(|a| g.point(a as ActionId).y).collect();
        assert_eq!(ys.len(), 5);
        for (y, want) in ys.iter().zip([-8.0, -4.0, 0.0, 4.0, 8.0]) {
            assert!((y - want).abs() < 1e-12, "{ys:?}");
        }
    }

    #[test]
    fn bad_grids_are_errors() {
        assert!(Grid::new(0, 3).is_err());
        assert!(Grid::new(100, 100).is_err());
    }

    proptest! {
        #[test]
        fn every_action_round_trips(cols in 1usize..25, rows in 1usize..20) {
            let g = Grid::new(cols, rows).unwrap();
            prop_assert!(g.shot_targets() >= 1);
            for a in 0..g.num_actions() as ActionId {
                prop_assert_eq!(g.action(g.kind(a), g.point(a)), a);
            }
        }

        #[test]
        fn cells_contain_their_points(x in 0.0f64..=LENGTH, y in -WIDTH / 2.0..=WIDTH / 2.0) {
            let g = Grid::THESIS;
            let p = PitchPoint { x, y };
            let c = g.centre(g.cell_of(p));
            prop_assert!((c.x - x).abs() <= g.cell_x() / 2.0 + 1e-9);
            prop_assert!((c.y - y).abs() <= g.cell_y() / 2.0 + 1e-9);
        }
    }
}
