//! The normalised pitch frame and the ball-action types (thesis ch. 5, "Demonstrated data").
//! Cells and action ids are in [`crate::grid`].
//!
//! # The frame
//! Every possession is expressed in the frame of the team in possession: a standard
//! 105 x 68 m pitch with the origin at the centre of that team's **own** goal, `x` (metres,
//! `0..=105`) along the attacking direction and `y` (metres, `-34..=34`) across, positive on
//! the attacking team's left. So every possession attacks towards the opponent's goal at
//! `(105, 0)`, and the sign of `y` keeps which side of the goal the ball is on (the frame is a
//! rotation of the raw pitch by 180 degrees for a team attacking the other way, never a
//! mirror image, so left stays left).
//!
use serde::{Deserialize, Serialize};

/// Pitch length (metres).
pub const LENGTH: f64 = 105.0;
/// Pitch width (metres).
pub const WIDTH: f64 = 68.0;
/// Half the width of the goal mouth (metres).
pub const GOAL_HALF_WIDTH: f64 = 3.66;
/// Penalty area: depth from the goal line and half width (metres).
pub const PENALTY_DEPTH: f64 = 16.5;
/// Half the width of the penalty area (metres).
pub const PENALTY_HALF_WIDTH: f64 = 20.16;

/// A point in the normalised frame (metres).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PitchPoint {
    /// Distance from the own goal line along the attacking direction, `0..=105`.
    pub x: f64,
    /// Lateral offset from the centre line, positive on the attacking team's left, `-34..=34`.
    pub y: f64,
}

impl PitchPoint {
    /// The opponent's goal centre `(105, 0)`.
    pub const GOAL: Self = Self { x: LENGTH, y: 0.0 };

    /// Euclidean distance to `other`.
    #[must_use]
    pub fn distance(self, other: Self) -> f64 {
        (self.x - other.x).hypot(self.y - other.y)
    }

    /// Whether the point lies on the pitch (a small tolerance for rounding).
    #[must_use]
    pub fn on_pitch(self) -> bool {
        const TOL: f64 = 1e-9;
        (-TOL..=LENGTH + TOL).contains(&self.x)
            && (-WIDTH / 2.0 - TOL..=WIDTH / 2.0 + TOL).contains(&self.y)
    }

    /// The point clamped to the pitch.
    #[must_use]
    pub fn clamped(self) -> Self {
        Self {
            x: self.x.clamp(0.0, LENGTH),
            y: self.y.clamp(-WIDTH / 2.0, WIDTH / 2.0),
        }
    }
}

/// How a data source lays out raw coordinates.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RawPitch {
    /// Raw extent along the long axis (StatsBomb 120, Metrica 1).
    pub length: f64,
    /// Raw extent along the short axis (StatsBomb 80, Metrica 1).
    pub width: f64,
}

impl RawPitch {
    /// StatsBomb's 120 x 80 yard-like grid, `y` growing from the attacking team's left
    /// touchline (coordinates are given for the acting team attacking towards `x = 120`).
    pub const STATSBOMB: Self = Self {
        length: 120.0,
        width: 80.0,
    };
    /// Metrica's unit square, `(0, 0)` top-left, `y` growing downwards.
    pub const METRICA: Self = Self {
        length: 1.0,
        width: 1.0,
    };

    /// Normalises a raw point `(x, y)` (x along the long axis, y across from the top/left
    /// touchline as drawn, growing downwards) for a team that attacks towards raw `x = length`
    /// (`attacks_positive_x`) or towards raw `x = 0`. Scaling stretches each axis to 105 x 68
    /// (data providers use different pitch sizes; the thesis normalises all to the standard
    /// one). A team attacking towards `x = length` has its left at the top (`y = 0`); the
    /// other is rotated by 180 degrees. Returns `None` for a non-finite coordinate.
    #[must_use]
    pub fn normalise(self, x: f64, y: f64, attacks_positive_x: bool) -> Option<PitchPoint> {
        if !(x.is_finite() && y.is_finite()) {
            return None;
        }
        let (u, v) = (x / self.length, y / self.width);
        let (u, v) = if attacks_positive_x {
            (u, v)
        } else {
            (1.0 - u, 1.0 - v)
        };
        Some(PitchPoint {
            x: u * LENGTH,
            y: (0.5 - v) * WIDTH,
        })
    }
}

/// The type of a ball action.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum ActionKind {
    /// A pass along the ground or in the air (not a cross).
    Pass,
    /// A cross into the box.
    Cross,
    /// A carry: the ball handler moves with the ball.
    Dribble,
    /// A clearance.
    Clear,
    /// A shot, aimed at the goal.
    Shot,
}

impl ActionKind {
    /// Every kind, in index order.
    pub const ALL: [Self; 5] = [
        Self::Pass,
        Self::Cross,
        Self::Dribble,
        Self::Clear,
        Self::Shot,
    ];

    /// Index `0..5`.
    #[must_use]
    pub const fn index(self) -> usize {
        self as usize
    }

    /// Lower-case name.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::Pass => "pass",
            Self::Cross => "cross",
            Self::Dribble => "dribble",
            Self::Clear => "clear",
            Self::Shot => "shot",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use proptest::prelude::*;

    proptest! {
        /// Both teams, both halves: the same physical situation seen by a team attacking
        /// either way maps to the same frame, and a raw point and its 180-degree rotation
        /// (the same spot for the team attacking the other way) coincide.
        #[test]
        fn normalisation_is_a_rotation_per_direction(u in 0.0f64..=1.0, v in 0.0f64..=1.0) {
            for raw in [RawPitch::STATSBOMB, RawPitch::METRICA] {
                let (x, y) = (u * raw.length, v * raw.width);
                let forward = raw.normalise(x, y, true).unwrap();
                let rotated = raw.normalise(raw.length - x, raw.width - y, false).unwrap();
                prop_assert!((forward.x - rotated.x).abs() < 1e-9 && (forward.y - rotated.y).abs() < 1e-9);
                prop_assert!(forward.on_pitch());
                // The top-left corner as drawn is the attacking team's left at its own goal line.
                let corner = raw.normalise(0.0, 0.0, true).unwrap();
                prop_assert!(corner.x.abs() < 1e-12 && (corner.y - WIDTH / 2.0).abs() < 1e-12);
                // Attacking towards raw x = 0, the raw x = 0 goal is the opponent's.
                let goal = raw.normalise(0.0, raw.width / 2.0, false).unwrap();
                prop_assert!((goal.x - LENGTH).abs() < 1e-9 && goal.y.abs() < 1e-9);
            }
        }
    }
}
