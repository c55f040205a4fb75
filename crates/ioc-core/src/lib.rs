#![doc = include_str!("../README.md")]

pub mod demo;
pub mod error;
pub mod graph;
pub mod inference;
pub mod numerics;

pub use demo::Demonstration;
pub use error::{Error, Result};
pub use graph::{
    ActionId, CostFromStartBound, CostToGoBound, Guided, Model, Predecessors, StateSpace, Successors, Transition,
    TransitionFeatures,
};
pub use inference::{Inference, InferenceEngine, StateValues, TracePoint};
