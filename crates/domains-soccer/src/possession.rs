//! Single-possession open-play sequences of ball actions (thesis ch. 5, "Demonstrated data").

use serde::{Deserialize, Serialize};

use crate::event::Source;
use crate::pitch::{ActionKind, PitchPoint};

/// How a possession ended.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum PossessionEnd {
    /// With a shot (the possession's last action).
    Shot,
    /// The other team won the ball (interception, tackle, failed pass, clearance to them).
    Lost,
    /// The ball went out of play, a foul or another stoppage.
    Stoppage,
    /// The period ended.
    PeriodEnd,
}

/// One ball action of a possession, in the possessing team's frame.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct BallAction {
    /// The action type.
    pub kind: ActionKind,
    /// Where the ball was.
    pub from: PitchPoint,
    /// Where the ball went (for a shot, the recorded end point; the decision process aims
    /// every shot at the goal).
    pub to: PitchPoint,
}

/// A single-possession open-play sequence.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Possession {
    /// Data source.
    pub source: Source,
    /// Match id.
    pub match_id: String,
    /// Ordinal of the possession within its match (0-based, over extracted possessions).
    pub index: usize,
    /// The team in possession.
    pub team: String,
    /// Match period.
    pub period: u8,
    /// Where the ball was when the possession started (the first action's origin).
    pub start: PitchPoint,
    /// The ball actions, in order (at least one).
    pub actions: Vec<BallAction>,
    /// How it ended.
    pub end: PossessionEnd,
}
