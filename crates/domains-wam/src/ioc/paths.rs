//! Paths of a learned model on a scene: the most likely graph path (A*) and the MaxEnt path
//! distribution (samples from `SoftStar`'s explored subgraph).

use std::collections::HashMap;

use ioc_core::hash::FxBuild;
use ioc_core::{
    Demonstration, Inference, PathSearch, StateSpace, Successors, TransitionFeatures,
    least_cost_path,
};
use rand::Rng;
use softstar::SoftStarParams;

use super::process::WamProcess;
use crate::config::Config;
use crate::error::{Error, Result};
use crate::roadmap_scene::SceneRoadmap;

/// A start-to-goal path of a scene graph.
#[derive(Debug, Clone, PartialEq)]
pub struct GraphPath {
    /// States, the scene's start first and its goal last.
    pub states: Vec<u32>,
    /// `actions[k]` leads from `states[k]` to `states[k + 1]`.
    pub actions: Vec<u32>,
    /// The path's cost `theta . sum f` under the weights it was found for.
    pub cost: f64,
}

impl GraphPath {
    /// The path as an ioc-core demonstration.
    #[must_use]
    pub fn demonstration(&self) -> Demonstration<u32> {
        Demonstration {
            states: self.states.clone(),
            actions: self.actions.clone(),
        }
    }

    /// The configurations of its states.
    pub fn configs(&self, graph: &SceneRoadmap) -> Result<Vec<Config>> {
        self.states
            .iter()
            .map(|&s| {
                graph.config(s).copied().ok_or_else(|| Error::Roadmap {
                    what: format!("state {s} is not in the scene graph"),
                })
            })
            .collect()
    }
}

/// The most likely path under `theta` — the least-cost start-to-goal path, since
/// `P(path) ∝ e^{-cost}` — by A* with [`WamProcess::path_cost_bound`], a lower bound on the
/// least cost to go (the soft bound's per-transition and destination terms without its
/// path-counting terms; the soft bound itself, `h_hat <= h_soft <=` the least cost, is also
/// admissible but looser by about `ln K` per remaining transition, which made A* at learned
/// weights expand hundreds of thousands of states on some scenes). States are re-opened when
/// reached more cheaply, so consistency is not needed. Costs must be
/// non-negative (true inside [`super::heuristic::theta_lower_bounds`]'s box).
///
/// `max_expansions` caps the work (`None`: no cap). Errors: [`Error::Roadmap`] for a
/// negative or non-finite cost, an unreachable goal or an exhausted budget. O(E log V) for
/// the E transitions relaxed, plus their lazy checks and features.
pub fn most_likely_path(
    process: &WamProcess,
    theta: &[f64],
    max_expansions: Option<usize>,
) -> Result<GraphPath> {
    weighted_path(process, theta, 1.0, max_expansions)
}

/// A near-most-likely path by weighted A*: the heuristic of [`most_likely_path`] inflated by
/// `weight >= 1`, so the path's cost is at most `weight` times the least (Pohl's bound; with
/// re-opening it holds for any admissible heuristic) while the search expands far fewer
/// states when the heuristic is loose. `weight = 1` is [`most_likely_path`]. Errors as
/// [`most_likely_path`], and [`Error::InvalidParameter`] for a weight below 1 or not finite.
pub fn weighted_path(
    process: &WamProcess,
    theta: &[f64],
    weight: f64,
    max_expansions: Option<usize>,
) -> Result<GraphPath> {
    if !(weight.is_finite() && weight >= 1.0) {
        return Err(Error::param(
            "weight",
            format!("must be finite and at least 1, got {weight}"),
        ));
    }
    let search = PathSearch {
        weight,
        max_expansions,
        max_states: None,
    };
    match least_cost_path(
        process,
        theta,
        |s| process.path_cost_bound(*s, theta),
        &search,
    ) {
        Ok(p) => Ok(GraphPath {
            states: p.states,
            actions: p.actions,
            cost: p.cost,
        }),
        Err(ioc_core::Error::TooLarge { limit }) => Err(Error::Roadmap {
            what: format!("most likely path: no goal within {limit} expansions"),
        }),
        Err(ioc_core::Error::GoalUnreachable { .. }) => Err(Error::Roadmap {
            what: "most likely path: the goal is not reachable in the scene graph".into(),
        }),
        Err(ioc_core::Error::InvalidParameter { reason, .. }) => Err(Error::Roadmap {
            what: format!("most likely path: {reason}"),
        }),
        Err(e) => Err(e.into()),
    }
}

/// The MaxEnt path distribution of a scene as far as `SoftStar` explored it: its inference
/// (`ln Z`, bound, expected features) and the soft cost-to-go `h_soft` of every explored state
/// (over the explored paths), from which [`PathDistribution::sample`] draws paths.
#[derive(Debug, Clone)]
pub struct PathDistribution {
    inference: Inference<u32>,
    h_soft: HashMap<u32, f64, FxBuild>,
}

impl PathDistribution {
    /// Runs `SoftStar` with `params` (state values and expected features switched on) on
    /// `process` under `theta`.
    pub fn new(process: &WamProcess, theta: &[f64], params: &SoftStarParams) -> Result<Self> {
        let engine = SoftStarParams {
            state_values: true,
            expected_features: true,
            ..params.clone()
        }
        .validate()?;
        let inference = engine.run(process, theta)?;
        let h_soft = inference
            .states
            .iter()
            .filter(|v| v.h_soft.is_finite())
            .map(|v| (v.state, v.h_soft))
            .collect();
        Ok(Self { inference, h_soft })
    }

    /// The inference (`ln Z`, its bound, expected features, work, seconds).
    #[must_use]
    pub fn inference(&self) -> &Inference<u32> {
        &self.inference
    }

    /// `h_soft` of a state over the explored paths (`+inf` if no explored path reaches the
    /// goal from it).
    #[must_use]
    pub fn h_soft(&self, s: u32) -> f64 {
        self.h_soft.get(&s).copied().unwrap_or(f64::INFINITY)
    }

    /// Draws a path from the distribution over the explored paths: from each state, a
    /// transition with probability `e^{-cost - h_soft(next)}` normalised over the state's
    /// transitions (eq. 4.1 restricted to the explored subgraph). `process` and `theta` must be
    /// those of [`PathDistribution::new`]. Errors: [`Error::Roadmap`] when no goal is reached
    /// within `max_steps` or a state has no explored way on. O(steps x degree).
    pub fn sample<R: Rng + ?Sized>(
        &self,
        process: &WamProcess,
        theta: &[f64],
        rng: &mut R,
        max_steps: usize,
    ) -> Result<GraphPath> {
        let mut s = process.start();
        let mut path = GraphPath {
            states: vec![s],
            actions: Vec::new(),
            cost: 0.0,
        };
        let mut buf = Vec::new();
        let mut weights = Vec::new();
        while !process.is_goal(&s) {
            if path.actions.len() == max_steps {
                return Err(Error::Roadmap {
                    what: format!("sampled path did not reach the goal in {max_steps} steps"),
                });
            }
            buf.clear();
            process.successors(&s, &mut buf);
            weights.clear();
            let mut costs = Vec::with_capacity(buf.len());
            for tr in &buf {
                let c = process.cost(&s, tr.action, theta);
                let h = if process.is_goal(&tr.next) {
                    0.0
                } else {
                    self.h_soft(tr.next)
                };
                costs.push(c);
                weights.push(-c - h);
            }
            let top = weights.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            if !top.is_finite() {
                return Err(Error::Roadmap {
                    what: format!("state {s} has no explored transition towards the goal"),
                });
            }
            let total: f64 = weights.iter().map(|w| (w - top).exp()).sum();
            let mut u = rng.random::<f64>() * total;
            let mut pick = weights.iter().rposition(|w| w.is_finite()).unwrap_or(0);
            for (i, w) in weights.iter().enumerate() {
                u -= (w - top).exp();
                if u < 0.0 {
                    pick = i;
                    break;
                }
            }
            path.cost += costs[pick];
            path.actions.push(buf[pick].action);
            s = buf[pick].next;
            path.states.push(s);
        }
        Ok(path)
    }
}
