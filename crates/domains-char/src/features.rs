//! The 28 transition features of the character-drawing decision process (thesis ch. 5, "State
//! and feature representation").
//!
//! # What the thesis says, and the reading used here
//!
//! The thesis lists "28 Euclidean features including inverse features" in three groups:
//! - "Four initial transition features: destination node distance from each edge" (of the unit
//!   character frame);
//! - "Nine edge draw features: angles of the edge being drawn, with respect to the previous
//!   transition angle, to the horizontal, to the vertical, the inverse of these 4 features, and
//!   a constant edge draw feature";
//! - "15 pen lift features: each of the edge draw features and initial transition features as
//!   well as the distance of the lift and the inverse of the distance of the lift".
//!
//! The edge-draw sentence names three angles but speaks of "these 4"; `4 + 4 + 1 = 9` needs four.
//! The pen-lift group (`9 + 4 + 2 = 15`) already adds the lift distance on its own, so the
//! fourth quantity is not a length. **Choice made here:** the angle "with respect to the previous
//! transition" is split by the kind of that previous transition, an edge draw or a pen lift
//! (the state's two-node history tells which: a move between neighbours is always a draw). The
//! four angles are therefore *turn after a draw*, *turn after a lift*, *angle to the horizontal*
//! and *angle to the vertical*. This lets a model prefer smooth continuation of a stroke without
//! also preferring that a new stroke continues the direction of the lift that started it.
//!
//! # The table
//!
//! Notation: the move goes from the current node `c` to the destination `d`, with unit direction
//! `u = (d - c) / |d - c|`; `v` is the unit direction of the previous move `p -> c`; positions
//! are in the unit frame (`x` right, `y` up, both in `[0, 1]`); `inv(z) = 1 / (z + c0)` with
//! `c0 =` [`INVERSE_OFFSET`] `= 0.1` (so every inverse lies in `(0, 10]`);
//! `turn = angle(v, u) = atan2(|v x u|, v . u)` in `[0, pi]` (`0` = straight on, `pi` = reverse).
//!
//! | # | name | group | formula |
//! |---|------|-------|---------|
//! | 0 | `init_dist_left` | initial | `x_d` (distance of the destination from the left frame edge) |
//! | 1 | `init_dist_right` | initial | `1 - x_d` |
//! | 2 | `init_dist_bottom` | initial | `y_d` |
//! | 3 | `init_dist_top` | initial | `1 - y_d` |
//! | 4 | `draw_turn_after_draw` | edge draw | `turn` if the previous move was an edge draw, else `0` |
//! | 5 | `draw_turn_after_lift` | edge draw | `turn` if the previous move was a pen lift, else `0` |
//! | 6 | `draw_angle_horizontal` | edge draw | `angle(u, +x) = atan2(abs(u_y), u_x)` in `[0, pi]` (`0` = drawn rightwards) |
//! | 7 | `draw_angle_vertical` | edge draw | `angle(u, -y) = atan2(abs(u_x), -u_y)` in `[0, pi]` (`0` = drawn downwards) |
//! | 8 | `draw_inv_turn_after_draw` | edge draw | `inv(#4)` when #4 applies, else `0` |
//! | 9 | `draw_inv_turn_after_lift` | edge draw | `inv(#5)` when #5 applies, else `0` |
//! | 10 | `draw_inv_angle_horizontal` | edge draw | `inv(#6)` |
//! | 11 | `draw_inv_angle_vertical` | edge draw | `inv(#7)` |
//! | 12 | `draw_constant` | edge draw | `1` |
//! | 13-21 | `lift_turn_after_draw` ... `lift_constant` | pen lift | #4-#12 computed for the lift's straight segment `c -> d` |
//! | 22-25 | `lift_dest_dist_left` ... `lift_dest_dist_top` | pen lift | #0-#3 of the lift's destination (where the new stroke starts) |
//! | 26 | `lift_distance` | pen lift | `abs(d - c)` (Euclidean, in frame units) |
//! | 27 | `lift_inv_distance` | pen lift | `inv(#26)` |
//!
//! A transition fires only its own group; all other entries are `0`. "Does not apply" cases are
//! `0` together with their inverse: the turn features of the first move after the initial
//! transition (it has no previous direction), and every angle of a zero-length move (two nodes
//! at the same position; such a move has no direction, and a move after it has no turn).
//!
//! # Why every feature is non-negative
//!
//! All 28 are `>= 0` and every transition has a strictly positive entry (the draw and lift
//! constants; for an initial transition `x_d + (1 - x_d) = 1`). So every `theta > 0`
//! (component-wise; e.g. a learner box with lower bound `0` and a positive start) makes every
//! transition cost `theta . f > 0`. That matters because retracing covered edges and pen lifts
//! make the graph cyclic within each covered-edge layer, so there are infinitely many paths:
//! `Z = sum over paths of e^{-cost}` can only converge if every cycle has positive cost
//! (necessary; sufficient once the soft adjacency of each layer has spectral radius `< 1`,
//! which larger costs ensure, see [`crate::heuristic`]). Positive costs are also what the
//! admissible heuristic's bound is built on.
//!
//! # Deviations and notes
//! - Angles to the horizontal and vertical are *directed* (`[0, pi]`, not `[0, pi/2]`): undirected
//!   they would sum to `pi/2` and be collinear with the constant; directed, the pair fixes the
//!   drawing direction (left-to-right, top-to-bottom preferences).
//! - The four frame distances of a group sum pairwise to 1 (`x + (1 - x) = 1`), so within the
//!   pen-lift group they are collinear with the lift constant (one flat direction of the loss,
//!   harmless for gradient descent). Kept because the thesis lists them.
//!
//! Complexity: O(1) per transition from a table of per-pair geometry built in
//! `O(|V|^2)` ([`Geometry::new`]).

use crate::skeleton::Skeleton;

/// Number of features.
pub const NUM_FEATURES: usize = 28;

/// The offset `c0` of every inverse feature `1 / (z + c0)`; keeps inverses finite (at most 10)
/// for zero angles and short lifts.
pub const INVERSE_OFFSET: f64 = 0.1;

/// First index of the initial-transition group (4 features).
pub const INITIAL: usize = 0;
/// First index of the edge-draw group (9 features).
pub const DRAW: usize = 4;
/// First index of the pen-lift group (15 features).
pub const LIFT: usize = 13;
/// Length of the motion block that opens both the draw and the lift group (turn after draw,
/// turn after lift, horizontal, vertical, their four inverses, constant).
pub const MOTION_LEN: usize = 9;
/// Index of the pen lift's destination frame distances (4 features).
pub const LIFT_DESTINATION: usize = LIFT + MOTION_LEN;
/// Index of the pen lift's distance.
pub const LIFT_DISTANCE: usize = LIFT_DESTINATION + 4;
/// Index of the pen lift's inverse distance.
pub const LIFT_INV_DISTANCE: usize = LIFT_DISTANCE + 1;

/// Names of the 28 features, in index order (see the table in the module docs).
pub const FEATURE_NAMES: [&str; NUM_FEATURES] = [
    "init_dist_left",
    "init_dist_right",
    "init_dist_bottom",
    "init_dist_top",
    "draw_turn_after_draw",
    "draw_turn_after_lift",
    "draw_angle_horizontal",
    "draw_angle_vertical",
    "draw_inv_turn_after_draw",
    "draw_inv_turn_after_lift",
    "draw_inv_angle_horizontal",
    "draw_inv_angle_vertical",
    "draw_constant",
    "lift_turn_after_draw",
    "lift_turn_after_lift",
    "lift_angle_horizontal",
    "lift_angle_vertical",
    "lift_inv_turn_after_draw",
    "lift_inv_turn_after_lift",
    "lift_inv_angle_horizontal",
    "lift_inv_angle_vertical",
    "lift_constant",
    "lift_dest_dist_left",
    "lift_dest_dist_right",
    "lift_dest_dist_bottom",
    "lift_dest_dist_top",
    "lift_distance",
    "lift_inv_distance",
];

/// Marker for "no node" (the start state has no current node; a state right after the initial
/// transition has no previous node). Node ids are below [`crate::MAX_NODES`] `= 255`.
pub const NONE: u8 = u8::MAX;

/// Marker for "no edge between these nodes" in [`Geometry::edge`].
const NO_EDGE: u8 = u8::MAX;

/// Moves shorter than this (frame units) have no direction.
const MIN_LENGTH: f64 = 1e-12;

/// The kind of a transition.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum MoveKind {
    /// From the start state to a node: the pen is put down.
    Initial,
    /// Along an edge between neighbours (covers it).
    Draw,
    /// To a non-neighbour, pen up (covers nothing).
    Lift,
}

/// `1 / (z + c0)`.
#[inline]
#[must_use]
pub fn inverse(z: f64) -> f64 {
    1.0 / (z + INVERSE_OFFSET)
}

/// Geometry of the ordered node pair `(c, d)`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Pair {
    /// Unit direction (zero for a zero-length pair).
    ux: f64,
    uy: f64,
    /// Euclidean length.
    len: f64,
    /// `angle(u, +x)`, `angle(u, -y)`.
    horizontal: f64,
    vertical: f64,
    /// Whether the pair has a direction (length above [`MIN_LENGTH`]).
    directed: bool,
}

/// Precomputed per-pair geometry and edge lookup of a skeleton, from which features are
/// computed in O(1).
#[derive(Debug, Clone, PartialEq)]
pub struct Geometry {
    n: usize,
    nodes: Vec<[f64; 2]>,
    /// `edge[c * n + d]`: the edge between `c` and `d`, or [`NO_EDGE`].
    edge: Vec<u8>,
    /// `pairs[c * n + d]`.
    pairs: Vec<Pair>,
    /// `turns[(p * n + c) * n + d]`: the turn angle of `c -> d` after `p -> c` ([`NO_TURN`]
    /// where it does not apply), when `n^3 <=` [`MAX_TURN_TABLE`]; empty otherwise. The `atan2` behind a
    /// turn dominated feature evaluation, which the backward pass does once per explored edge.
    turns: Vec<f64>,
}

/// Marks "no turn" in the turn table (turn angles lie in `[0, pi]`; a sentinel rather than
/// `NaN` keeps `Geometry: PartialEq` meaningful).
const NO_TURN: f64 = -1.0;

/// Largest `n^3` for which [`Geometry`] tabulates turn angles (8 bytes each: 16 MiB).
const MAX_TURN_TABLE: usize = 1 << 21;

impl Geometry {
    /// Tables for `skeleton`: `O(|V|^2 + |E|)` time and memory.
    #[must_use]
    pub fn new(skeleton: &Skeleton) -> Self {
        let nodes = skeleton.nodes().to_vec();
        let n = nodes.len();
        let mut edge = vec![NO_EDGE; n * n];
        for (i, &(a, b)) in skeleton.edges().iter().enumerate() {
            let (a, b) = (usize::from(a), usize::from(b));
            edge[a * n + b] = i as u8;
            edge[b * n + a] = i as u8;
        }
        let mut pairs = vec![Pair::default(); n * n];
        for c in 0..n {
            for d in 0..n {
                let dx = nodes[d][0] - nodes[c][0];
                let dy = nodes[d][1] - nodes[c][1];
                let len = dx.hypot(dy);
                let directed = len > MIN_LENGTH;
                let (ux, uy) = if directed {
                    (dx / len, dy / len)
                } else {
                    (0.0, 0.0)
                };
                pairs[c * n + d] = Pair {
                    ux,
                    uy,
                    len,
                    horizontal: uy.abs().atan2(ux),
                    vertical: ux.abs().atan2(-uy),
                    directed,
                };
            }
        }
        let mut geometry = Self {
            n,
            nodes,
            edge,
            pairs,
            turns: Vec::new(),
        };
        if n.saturating_pow(3) <= MAX_TURN_TABLE {
            let mut turns = vec![NO_TURN; n * n * n];
            for p in 0..n {
                for c in 0..n {
                    for d in 0..n {
                        let pair = geometry.pairs[c * n + d];
                        if let Some((turn, _)) = geometry.compute_turn(p as u8, c as u8, &pair) {
                            turns[(p * n + c) * n + d] = turn;
                        }
                    }
                }
            }
            geometry.turns = turns;
        }
        geometry
    }

    /// Number of nodes.
    #[must_use]
    pub fn num_nodes(&self) -> usize {
        self.n
    }

    /// The edge between nodes `c` and `d` (either orientation), if any. O(1).
    #[inline]
    #[must_use]
    pub fn edge(&self, c: u8, d: u8) -> Option<usize> {
        let (c, d) = (usize::from(c), usize::from(d));
        if c >= self.n || d >= self.n {
            return None;
        }
        let e = self.edge[c * self.n + d];
        (e != NO_EDGE).then_some(usize::from(e))
    }

    /// The kind of the move from `cur` to `dest` ([`NONE`] `cur` = from the start), or `None`
    /// if it is not a move of the process (`dest == cur`, or a node out of range).
    #[inline]
    #[must_use]
    pub fn move_kind(&self, cur: u8, dest: u8) -> Option<MoveKind> {
        if usize::from(dest) >= self.n {
            return None;
        }
        if cur == NONE {
            return Some(MoveKind::Initial);
        }
        if usize::from(cur) >= self.n || cur == dest {
            return None;
        }
        Some(if self.edge(cur, dest).is_some() {
            MoveKind::Draw
        } else {
            MoveKind::Lift
        })
    }

    /// Writes the 28 features of the move `cur -> dest` after the move `prev -> cur` into
    /// `out[..28]` (zeroing it first). `prev` and `cur` may be [`NONE`] as in the state
    /// key; an invalid move (see [`move_kind`](Self::move_kind)) gives all zeros. O(1).
    pub fn write_features(&self, prev: u8, cur: u8, dest: u8, out: &mut [f64]) {
        let out = &mut out[..NUM_FEATURES];
        out.fill(0.0);
        let Some(kind) = self.move_kind(cur, dest) else {
            return;
        };
        let [x, y] = self.nodes[usize::from(dest)];
        let frame = [x, 1.0 - x, y, 1.0 - y];
        if kind == MoveKind::Initial {
            out[INITIAL..INITIAL + 4].copy_from_slice(&frame);
            return;
        }
        let base = if kind == MoveKind::Draw { DRAW } else { LIFT };
        let pair = self.pairs[usize::from(cur) * self.n + usize::from(dest)];
        let block = &mut out[base..base + MOTION_LEN];
        if pair.directed {
            if let Some((turn, after_draw)) = self.turn(prev, cur, dest, &pair) {
                let i = usize::from(!after_draw);
                block[i] = turn;
                block[4 + i] = inverse(turn);
            }
            block[2] = pair.horizontal;
            block[3] = pair.vertical;
            block[6] = inverse(pair.horizontal);
            block[7] = inverse(pair.vertical);
        }
        block[8] = 1.0;
        if kind == MoveKind::Lift {
            out[LIFT_DESTINATION..LIFT_DESTINATION + 4].copy_from_slice(&frame);
            out[LIFT_DISTANCE] = pair.len;
            out[LIFT_INV_DISTANCE] = inverse(pair.len);
        }
    }

    /// The cost `theta . f` of the move, without materialising `f`. O(1).
    #[inline]
    #[must_use]
    pub fn cost(&self, prev: u8, cur: u8, dest: u8, theta: &[f64]) -> f64 {
        let mut f = [0.0; NUM_FEATURES];
        self.write_features(prev, cur, dest, &mut f);
        theta.iter().zip(&f).map(|(t, x)| t * x).sum()
    }

    /// The turn angle between the previous move `prev -> cur` and `pair` (`cur -> dest`), and
    /// whether the previous move was an edge draw; `None` when it does not apply.
    #[inline]
    fn turn(&self, prev: u8, cur: u8, dest: u8, pair: &Pair) -> Option<(f64, bool)> {
        if prev == NONE || usize::from(prev) >= self.n {
            return None;
        }
        if !self.turns.is_empty() {
            let n = self.n;
            let turn =
                self.turns[(usize::from(prev) * n + usize::from(cur)) * n + usize::from(dest)];
            #[allow(clippy::float_cmp, reason = "an exact sentinel")]
            let none = turn == NO_TURN;
            return (!none).then(|| (turn, self.edge(prev, cur).is_some()));
        }
        self.compute_turn(prev, cur, pair)
    }

    /// [`Self::turn`] without the table.
    fn compute_turn(&self, prev: u8, cur: u8, pair: &Pair) -> Option<(f64, bool)> {
        if prev == NONE || usize::from(prev) >= self.n {
            return None;
        }
        let before = self.pairs[usize::from(prev) * self.n + usize::from(cur)];
        if !before.directed {
            return None;
        }
        let cross = before.ux * pair.uy - before.uy * pair.ux;
        let dot = before.ux * pair.ux + before.uy * pair.uy;
        Some((cross.abs().atan2(dot), self.edge(prev, cur).is_some()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The turn table gives bit-identical turns to computing them (`atan2`) on the fly.
    #[test]
    fn turn_table_is_exact() {
        #[allow(clippy::unwrap_used, reason = "test")]
        let skeleton = Skeleton::new(
            vec![
                [0.1, 0.1],
                [0.9, 0.1],
                [0.5, 0.9],
                [0.5, 0.5],
                [0.5, 0.5],
                [0.2, 0.7],
            ],
            vec![(0, 1), (1, 2), (2, 0), (3, 4), (4, 5)],
        )
        .unwrap();
        let g = Geometry::new(&skeleton);
        assert!(!g.turns.is_empty());
        let n = g.num_nodes() as u8;
        for p in (0..n).chain([NONE]) {
            for c in 0..n {
                for d in 0..n {
                    let pair = g.pairs[usize::from(c) * g.n + usize::from(d)];
                    let table = g.turn(p, c, d, &pair).map(|(t, k)| (t.to_bits(), k));
                    let direct = g.compute_turn(p, c, &pair).map(|(t, k)| (t.to_bits(), k));
                    assert_eq!(table, direct, "{p} {c} {d}");
                }
            }
        }
    }
}
