#![doc = include_str!("../README.md")]

pub mod error;
pub mod event;
pub mod features;
pub mod grid;
pub mod heuristic;
pub mod pitch;
pub mod possession;
pub mod process;

pub use error::{Error, Result};
pub use event::{Event, EventKind, Match, Source};
pub use features::{NUM_FEATURES, feature_name};
pub use grid::Grid;
pub use heuristic::{HeuristicKind, HeuristicStatus};
pub use pitch::{ActionKind, PitchPoint, RawPitch};
pub use possession::{BallAction, Possession, PossessionEnd};
pub use process::{SoccerProcess, SoccerState};
