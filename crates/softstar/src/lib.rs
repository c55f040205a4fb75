#![doc = include_str!("../README.md")]

mod direction;
mod engine;
pub mod error;
mod params;
pub mod queue;
mod search;

pub use error::{Error, Result};
pub use params::{DEFAULT_BATCH_WIDTH, SoftStar, SoftStarParams};
