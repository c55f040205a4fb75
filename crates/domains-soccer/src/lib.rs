#![doc = include_str!("../README.md")]

pub mod error;
pub mod event;
pub mod extract;
pub mod features;
pub mod grid;
pub mod heuristic;
pub mod loader;
pub mod pitch;
pub mod possession;
pub mod process;

pub use error::{Error, Result};
pub use event::{Event, EventKind, Match, Source};
pub use extract::{Dropped, ExtractParams, ExtractStats, ImpliedCarries, possessions};
pub use features::{NUM_FEATURES, feature_name};
pub use grid::Grid;
pub use heuristic::{HeuristicKind, HeuristicStatus};
pub use loader::{
    Format, MatchFile, MatchStream, derive_possessions, load_dir, match_files, metrica_games,
    read_metrica_csv, read_metrica_json, read_statsbomb, statsbomb_files,
};
pub use pitch::{ActionKind, PitchPoint, RawPitch};
pub use possession::{BallAction, Possession, PossessionEnd};
pub use process::{SoccerProcess, SoccerState};
