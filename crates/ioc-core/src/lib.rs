#![doc = include_str!("../README.md")]

pub mod demo;
pub mod error;
pub mod exact;
pub mod explicit;
pub mod graph;
pub mod hash;
pub mod inference;
pub mod learner;
pub mod numerics;
pub mod path;
pub mod synthetic;

pub use demo::Demonstration;
pub use error::{Error, Result};
pub use exact::{ExactEngine, ExactMethod, ExactOptions, ExactSolution};
pub use explicit::{ExplicitGraph, ExplicitGraphBuilder, RandomGraphParams};
pub use graph::{
    ActionId, CostFromStartBound, CostToGoBound, Guided, Model, Predecessors, StateSpace,
    Successors, Transition, TransitionFeatures,
};
pub use inference::{Inference, InferenceEngine, StateValues, TracePoint};
pub use learner::{
    Checkpoint, EpochStats, Example, FittedModel, LastGood, Learner, LearnerParams, NoProgress,
    Progress, ThetaBox,
};
pub use path::{LeastCostPath, PathSearch, least_cost_path};
