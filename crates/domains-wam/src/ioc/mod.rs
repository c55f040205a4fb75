//! Graph-based maximum-entropy inverse optimal control on the roadmap (thesis ch. 7,
//! "Discrete Path Generation", after Ratliff et al.'s graph IOC and thesis ch. 4's
//! `SoftStar`):
//!
//! - [`features`]: the discrete features of a transition (96, the thesis's five groups plus
//!   start / goal / target features and a constant) and their table;
//! - [`process`]: [`WamProcess`], one scene's decision process for ioc-core (states = roadmap
//!   nodes plus the scene's start and goal, lazily checked deterministic edges, memoised
//!   features, goal = the scene's goal state);
//! - [`heuristic`]: the admissible bound on the soft cost-to-go `SoftStar` needs, and the
//!   learner's box that keeps the weights where it holds;
//! - [`paths`]: the most likely graph path (A*) and samples of the path distribution.
//!
//! Learning is ioc-core's `Learner` with `SoftStar` as the engine on demonstrations projected
//! onto the graph ([`crate::projection`]); see the crate README for an end-to-end example.

pub mod features;
pub mod heuristic;
pub mod paths;
pub mod process;

pub use features::{EdgeFeaturizer, FeatureInfo, FeatureKind, NUM_FEATURES, feature_table};
pub use heuristic::{BoundCoefficients, SceneBounds, floor_for, theta_lower_bounds};
pub use paths::{GraphPath, PathDistribution, most_likely_path, weighted_path};
pub use process::WamProcess;
