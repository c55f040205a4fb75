#![doc = include_str!("../README.md")]

pub mod activity;
pub mod error;
pub mod format;
pub mod intentions;
pub mod preprocess;
pub mod simulate;
pub mod targets;

pub use activity::{Activity, SubActivity};
pub use error::{Error, Result};
pub use format::dataset::{Dataset, Video, load_dataset, write_dataset};
pub use format::labels::{ActivityLabel, ObjectInfo, SegmentLabel};
pub use format::objects::ObjectPosition;
pub use format::skeleton::{Joint, Orientation, Position, SkeletonFrame};
pub use intentions::{Anchor, Intention, NUM_INTENTIONS};
pub use preprocess::{
    HandSegment, PreprocessParams, Preprocessed, Skipped, ValidPreprocessParams, pipeline,
    preprocess, training_demonstrations,
};
pub use simulate::{
    FigureTrack, Hand, SimulatorParams, SubjectStyle, ValidSimulatorParams, figure_tracks,
    simulate, simulate_to_dir,
};
pub use targets::{EndpointFrame, Gaussian3, TargetModel};
