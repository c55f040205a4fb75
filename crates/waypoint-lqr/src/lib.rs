#![doc = include_str!("../README.md")]

pub mod arm;
pub mod error;
pub mod fit;
pub mod gradient;
pub mod likelihood;
pub mod model;
pub mod recursion;
pub mod waypoints;

pub use error::{Error, Result};
pub use fit::{WaypointFit, WaypointFitSpec};
pub use gradient::{Gradient, gradient};
pub use likelihood::{log_likelihood, log_likelihood_many};
pub use model::{WaypointDemo, WaypointModel};
pub use recursion::{WaypointPass, WaypointPolicy};
pub use waypoints::{PathTiming, Waypoints};
