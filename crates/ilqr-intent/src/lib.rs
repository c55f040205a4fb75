#![doc = include_str!("../README.md")]

pub mod demo;
pub mod error;
pub mod fit;
pub mod gradient;
pub mod hand;
pub mod likelihood;
pub mod model;
pub mod moments;
pub mod optim;
pub mod predict;
pub mod prior;
pub mod recursion;
pub mod sample;

pub use demo::{Demonstration, average_step_distance};
pub use error::{Definiteness, Error, Result};
pub use fit::{Descent, Evaluation, FitParams, FitSpec, FittedModel, ValidFitParams};
pub use gradient::{Gradient, gradient};
pub use likelihood::{log_likelihood, log_likelihood_many, prefix_log_likelihood};
pub use model::{Dynamics, LqrModel, Mask};
pub use moments::{Moments, propagate_moments};
pub use optim::AcceleratedAdagrad;
pub use predict::{
    Candidate, IntentionModel, MarkovDistanceTransition, NextTargetCache, Observation, Posterior,
    Predictor, StreamingPosterior, TargetPoints,
};
pub use prior::{
    DistancePrior, FlatPrior, Hypothesis, MarkovPrior, Prior, PriorContext, ProductPrior,
};
pub use recursion::{LinearGaussianPolicy, LinearPass, Policy, QuadraticPass, Step};
pub use sample::sample_trajectory;
