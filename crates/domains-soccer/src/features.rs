//! The 168 transition features of the ball-handler process (thesis ch. 5: "28 Euclidean
//! features for each action type and 29 that apply to all action types resulting in 168
//! total features. We use the same features as the character drawing model").
//!
//! # Reading
//! `5 x 28 + 29 = 169`, not 168; the count works out if the shot group has 27, which is what a
//! shot's geometry gives: a shot always ends on the goal line, inside the penalty area, so the
//! "destination in the penalty area" indicator is identically 1 for shots (collinear with the
//! shot constant) and is left out of the shot group. So: pass, cross, dribble and clear have 28
//! each, shot 27, and a shared group of 29 (the 28 geometric features again, firing for every
//! ball action whatever its type, plus the constant of the *end* transition that closes a
//! possession without a shot; see [`crate::process`]).
//!
//! # The 28 geometric features of a move
//! The move goes from the ball's position `o` (the centre of its cell) to the action's point
//! `d`; `G = (105, 0)` is the opponent's goal; `v` is the direction of the previous move (from
//! the previous ball position to `o`; none at the start of a possession). Distances are in tens
//! of metres; `inv(z) = 1 / (z + 0.1)`; angles in radians; "does not apply" cases (no previous
//! move, a zero-length move) are 0 together with their inverse.
//!
//! | # | name | formula |
//! |---|------|---------|
//! | 0 | `length` | `abs(d - o) / 10` |
//! | 1 | `dest_goal_distance` | `abs(G - d) / 10` |
//! | 2 | `origin_goal_distance` | `abs(G - o) / 10` |
//! | 3 | `angle_to_goal` | angle between `d - o` and `G - o`, `[0, pi]` (0 = straight at goal) |
//! | 4 | `turn` | angle between `v` and `d - o`, `[0, pi]` (0 = straight on) |
//! | 5 | `dest_goal_bearing` | `atan2(abs(y_d), 105 - x_d)`, `[0, pi/2]` (0 = in front of goal) |
//! | 6 | `dest_progress` | `x_d / 105` |
//! | 7 | `dest_width` | `abs(y_d) / 34` (0 = centre, 1 = touchline) |
//! | 8 | `gain` | `max(0, abs(G - o) - abs(G - d)) / 10` (closer to goal) |
//! | 9 | `retreat` | `max(0, abs(G - d) - abs(G - o)) / 10` |
//! | 10 | `forward` | `max(0, x_d - x_o) / 10` |
//! | 11 | `backward` | `max(0, x_o - x_d) / 10` |
//! | 12 | `lateral` | `abs(y_d - y_o) / 10` |
//! | 13 | `dest_in_box` | 1 if `d` is in the opponent's penalty area (not in the shot group) |
//! | 14-26 | `inv_length` ... `inv_lateral` | `inv(#0)` ... `inv(#12)` |
//! | 27 | `constant` | 1 |
//!
//! Group offsets: pass `0..28`, cross `28..56`, dribble `56..84`, clear `84..112`, shot
//! `112..139`, shared `139..167`, end `167`. Every feature is `>= 0` and every transition has
//! a positive constant, so `theta > 0` makes every cost positive (as in the character domain).

use crate::grid::{ActionId, Grid};
use crate::pitch::{ActionKind, PENALTY_DEPTH, PENALTY_HALF_WIDTH, PitchPoint, WIDTH};

/// Number of features.
pub const NUM_FEATURES: usize = 168;
/// Geometric features of a move.
pub const GEOMETRIC: usize = 28;
/// Index of `dest_in_box` within the geometric block (left out of the shot group).
pub const DEST_IN_BOX: usize = 13;
/// Index of `turn` within the geometric block.
pub const TURN: usize = 4;
/// Index of the inverse turn within the geometric block.
pub const INV_TURN: usize = 14 + TURN;
/// First index of the shared group.
pub const SHARED: usize = 4 * GEOMETRIC + GEOMETRIC - 1;
/// Index of the end transition's constant.
pub const END: usize = SHARED + GEOMETRIC;
/// The offset of every inverse feature `1 / (z + c0)`.
pub const INVERSE_OFFSET: f64 = 0.1;

const BASE_NAMES: [&str; 14] = [
    "length",
    "dest_goal_distance",
    "origin_goal_distance",
    "angle_to_goal",
    "turn",
    "dest_goal_bearing",
    "dest_progress",
    "dest_width",
    "gain",
    "retreat",
    "forward",
    "backward",
    "lateral",
    "dest_in_box",
];

/// First index of `kind`'s group.
#[must_use]
pub const fn group(kind: ActionKind) -> usize {
    kind.index() * GEOMETRIC
}

/// Index of geometric feature `k` in `kind`'s group, or `None` for the shot's missing
/// `dest_in_box`.
#[must_use]
pub const fn index_in_group(kind: ActionKind, k: usize) -> Option<usize> {
    match kind {
        ActionKind::Shot if k == DEST_IN_BOX => None,
        ActionKind::Shot if k > DEST_IN_BOX => Some(group(kind) + k - 1),
        _ => Some(group(kind) + k),
    }
}

/// The name of feature `i` (`i < 168`), e.g. `cross.dest_width`, `shared.inv_length`, `end`.
#[must_use]
pub fn feature_name(i: usize) -> String {
    if i == END {
        return "end".into();
    }
    let (prefix, k) = if i >= SHARED {
        ("shared", i - SHARED)
    } else {
        let kind = ActionKind::ALL[(i / GEOMETRIC).min(4)];
        let mut k = i - group(kind);
        if kind == ActionKind::Shot && k >= DEST_IN_BOX {
            k += 1;
        }
        (kind.name(), k)
    };
    let name = match k {
        0..14 => BASE_NAMES[k].to_string(),
        14..27 => format!("inv_{}", BASE_NAMES[k - 14]),
        _ => "constant".into(),
    };
    format!("{prefix}.{name}")
}

/// `1 / (z + c0)`.
#[inline]
#[must_use]
pub fn inverse(z: f64) -> f64 {
    1.0 / (z + INVERSE_OFFSET)
}

/// Angle between two vectors, `None` if either is (nearly) zero.
#[inline]
fn angle(ax: f64, ay: f64, bx: f64, by: f64) -> Option<f64> {
    // Squared norms against EPS^2: the same test as `hypot(..) < EPS` without two square
    // roots (this runs for every cost with a turn term).
    const EPS_SQ: f64 = 1e-18;
    if ax * ax + ay * ay < EPS_SQ || bx * bx + by * by < EPS_SQ {
        return None;
    }
    Some((ax * by - ay * bx).abs().atan2(ax * bx + ay * by))
}

/// The turn angle of the move `o -> d` after the move `q -> o`, `None` where it does not apply.
#[inline]
#[must_use]
pub fn turn(q: Option<PitchPoint>, o: PitchPoint, d: PitchPoint) -> Option<f64> {
    let q = q?;
    angle(o.x - q.x, o.y - q.y, d.x - o.x, d.y - o.y)
}

/// The 28 geometric features of the move `o -> d` after `q -> o` (table in the module docs).
#[must_use]
pub fn geometric(q: Option<PitchPoint>, o: PitchPoint, d: PitchPoint) -> [f64; GEOMETRIC] {
    let goal = PitchPoint::GOAL;
    let (go, gd) = (o.distance(goal), d.distance(goal));
    let mut f = [0.0; GEOMETRIC];
    f[0] = o.distance(d) / 10.0;
    f[1] = gd / 10.0;
    f[2] = go / 10.0;
    let to_goal = angle(d.x - o.x, d.y - o.y, goal.x - o.x, goal.y - o.y);
    f[3] = to_goal.unwrap_or(0.0);
    let t = turn(q, o, d);
    f[TURN] = t.unwrap_or(0.0);
    f[5] = d.y.abs().atan2(goal.x - d.x);
    f[6] = d.x / goal.x;
    f[7] = d.y.abs() / (WIDTH / 2.0);
    f[8] = (go - gd).max(0.0) / 10.0;
    f[9] = (gd - go).max(0.0) / 10.0;
    f[10] = (d.x - o.x).max(0.0) / 10.0;
    f[11] = (o.x - d.x).max(0.0) / 10.0;
    f[12] = (d.y - o.y).abs() / 10.0;
    f[DEST_IN_BOX] = f64::from(u8::from(
        d.x >= goal.x - PENALTY_DEPTH && d.y.abs() <= PENALTY_HALF_WIDTH,
    ));
    for k in 0..13 {
        let applies = match k {
            3 => to_goal.is_some(),
            TURN => t.is_some(),
            _ => true,
        };
        f[14 + k] = if applies { inverse(f[k]) } else { 0.0 };
    }
    f[27] = 1.0;
    f
}

/// Writes the 168 features of ball action `a` from ball position `o` after `q -> o` into
/// `out` (zeroed first).
pub fn action_features(
    grid: &Grid,
    q: Option<PitchPoint>,
    o: PitchPoint,
    a: ActionId,
    out: &mut [f64],
) {
    out.fill(0.0);
    let kind = grid.kind(a);
    let g = geometric(q, o, grid.point(a));
    for (k, &v) in g.iter().enumerate() {
        if let Some(i) = index_in_group(kind, k) {
            out[i] = v;
        }
        out[SHARED + k] = v;
    }
}

/// Writes the features of the end transition (only the end constant) into `out`.
pub fn end_features(out: &mut [f64]) {
    out.fill(0.0);
    out[END] = 1.0;
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    #[test]
    fn layout_adds_up_to_168() {
        assert_eq!(SHARED, 139);
        assert_eq!(END, 167);
        assert_eq!(END + 1, NUM_FEATURES);
        let names: std::collections::BTreeSet<String> =
            (0..NUM_FEATURES).map(feature_name).collect();
        assert_eq!(names.len(), NUM_FEATURES, "names are unique");
        assert_eq!(feature_name(0), "pass.length");
        assert_eq!(feature_name(112 + 13), "shot.inv_length");
        assert_eq!(feature_name(138), "shot.constant");
        assert_eq!(feature_name(SHARED + 27), "shared.constant");
    }

    proptest! {
        /// Every feature of every action is finite and non-negative, each action fires its own
        /// group and the shared one, and the constants are 1.
        #[test]
        fn features_are_finite_non_negative_and_grouped(
            qx in 0.0f64..105.0, qy in -34.0f64..34.0, has_q in any::<bool>(),
            ox in 0.0f64..105.0, oy in -34.0f64..34.0, a in 0u16..1433,
        ) {
            let grid = Grid::THESIS;
            let q = has_q.then_some(PitchPoint { x: qx, y: qy });
            let mut f = vec![0.0; NUM_FEATURES];
            action_features(&grid, q, PitchPoint { x: ox, y: oy }, a, &mut f);
            prop_assert!(f.iter().all(|v| v.is_finite() && *v >= 0.0));
            let kind = grid.kind(a);
            let own = group(kind);
            let width = if kind == ActionKind::Shot { GEOMETRIC - 1 } else { GEOMETRIC };
            for (i, v) in f.iter().enumerate() {
                let in_own = (own..own + width).contains(&i);
                let shared = (SHARED..END).contains(&i);
                if !(in_own || shared) {
                    prop_assert!(*v == 0.0, "feature {} = {v} outside the action's groups", feature_name(i));
                }
            }
            prop_assert!((f[own + width - 1] - 1.0).abs() < 1e-15);
            prop_assert!((f[END - 1] - 1.0).abs() < 1e-15);
            prop_assert!(f[END] == 0.0);
        }
    }
}
