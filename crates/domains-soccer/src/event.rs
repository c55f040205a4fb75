//! One typed event model for every data source (StatsBomb open-data JSON, Metrica CSV and
//! JSON): what the loaders produce and the possession extraction reads.

use serde::{Deserialize, Serialize};

use crate::pitch::PitchPoint;

/// Where a match came from.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Source {
    /// StatsBomb open-data event JSON (`data/events/<match_id>.json`).
    StatsBomb,
    /// Metrica Sports sample data (`RawEventsData.csv` or `_events.json`).
    Metrica,
}

impl Source {
    /// Lower-case name.
    #[must_use]
    pub const fn name(self) -> &'static str {
        match self {
            Self::StatsBomb => "statsbomb",
            Self::Metrica => "metrica",
        }
    }
}

/// What happened, reduced to what possessions need.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum EventKind {
    /// A pass (any height); `cross` if the provider marks it a cross.
    Pass {
        /// Marked as a cross.
        cross: bool,
        /// Reached a team-mate (StatsBomb: no `outcome`; Metrica: a `PASS` row; a pass that
        /// lost the ball is `complete: false`).
        complete: bool,
    },
    /// The ball handler moves with the ball (StatsBomb `Carry`, Metrica game 3 `CARRY`).
    Carry,
    /// A shot.
    Shot,
    /// A clearance.
    Clearance,
    /// The team lost the ball (Metrica `BALL LOST`; StatsBomb `Dispossessed`, `Miscontrol`).
    BallLost,
    /// The team won the ball (Metrica `RECOVERY`; StatsBomb `Ball Recovery`, `Interception`).
    Recovery,
    /// The ball left the pitch (Metrica `BALL OUT`).
    BallOut,
    /// A restart: kick-off, free kick, corner, throw-in, goal kick (Metrica `SET PIECE`).
    SetPiece,
    /// A foul (stops play).
    Foul,
    /// Anything else of a known type that possessions ignore (pressure, duel, receipt, ...).
    Other,
}

impl EventKind {
    /// Whether the event moves the ball as one of the decision process's actions.
    #[must_use]
    pub const fn is_ball_action(self) -> bool {
        matches!(
            self,
            Self::Pass { .. } | Self::Carry | Self::Shot | Self::Clearance
        )
    }
}

/// One event, with coordinates already normalised to the **acting team's** frame
/// ([`crate::pitch`]: origin at the centre of that team's own goal, attacking towards
/// `x = 105`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Event {
    /// Match period (1, 2; extra time 3, 4; 5 penalties).
    pub period: u8,
    /// Seconds since the start of the period.
    pub time: f64,
    /// The acting team, an index into [`Match::teams`].
    pub team: u8,
    /// What happened.
    pub kind: EventKind,
    /// Where (acting team's frame), if recorded.
    pub start: Option<PitchPoint>,
    /// Where the ball went (acting team's frame), if recorded.
    pub end: Option<PitchPoint>,
    /// The possession number: StatsBomb's own; for Metrica derived by the loader
    /// ([`crate::loader::derive_possessions`]).
    pub possession: Option<u32>,
    /// The team in possession (StatsBomb `possession_team`; derived for Metrica), if known.
    pub possession_team: Option<u8>,
    /// Whether the provider marks the event's phase as open play (StatsBomb `play_pattern`
    /// "Regular Play" or "From Counter"; Metrica: not following a set piece of its possession).
    pub open_play: bool,
}

/// One match's events in time order.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Match {
    /// The provider's match id (the file stem for StatsBomb, `Sample_Game_N` for Metrica).
    pub id: String,
    /// The data source.
    pub source: Source,
    /// Team names (index = [`Event::team`]).
    pub teams: Vec<String>,
    /// Events in time order.
    pub events: Vec<Event>,
    /// Events of unknown type: type name -> count (skipped, not fatal).
    pub skipped: std::collections::BTreeMap<String, usize>,
}
