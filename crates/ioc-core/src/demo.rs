//! Demonstrations: observed paths through a decision process.

use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::graph::{ActionId, Successors, TransitionFeatures};
use crate::numerics::dot;

/// A demonstrated path `s_1, a_1, s_2, ..., s_T`: `states.len() == actions.len() + 1`, the first
/// state is the start and the last a goal.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Demonstration<S> {
    /// Visited states, start first, goal last.
    pub states: Vec<S>,
    /// `actions[t]` is taken in `states[t]` and leads to `states[t + 1]`.
    pub actions: Vec<ActionId>,
}

impl<S: Copy + Eq + std::fmt::Debug> Demonstration<S> {
    /// Builds a demonstration from a state path on a graph, choosing for each step the first
    /// action whose transitions reach the next state.
    pub fn from_states<G>(graph: &G, states: Vec<S>) -> Result<Self>
    where
        G: Successors<State = S>,
    {
        if states.is_empty() {
            return Err(Error::EmptyDemonstration);
        }
        let mut actions = Vec::with_capacity(states.len().saturating_sub(1));
        let mut buf = Vec::new();
        for (t, pair) in states.windows(2).enumerate() {
            buf.clear();
            graph.successors(&pair[0], &mut buf);
            let action = buf
                .iter()
                .find(|tr| tr.next == pair[1])
                .map(|tr| tr.action)
                .ok_or_else(|| Error::InvalidDemonstration {
                    step: t,
                    reason: format!("no transition from {:?} to {:?}", pair[0], pair[1]),
                })?;
            actions.push(action);
        }
        Ok(Self { states, actions })
    }

    /// Checks shape, start, goal and that every step is a transition of `graph`.
    pub fn validate<G>(&self, graph: &G) -> Result<()>
    where
        G: Successors<State = S>,
    {
        if self.states.is_empty() {
            return Err(Error::EmptyDemonstration);
        }
        if self.states.len() != self.actions.len() + 1 {
            return Err(Error::InvalidDemonstration {
                step: 0,
                reason: format!(
                    "{} states but {} actions",
                    self.states.len(),
                    self.actions.len()
                ),
            });
        }
        if self.states[0] != graph.start() {
            return Err(Error::InvalidDemonstration {
                step: 0,
                reason: format!(
                    "starts at {:?}, not at the start state {:?}",
                    self.states[0],
                    graph.start()
                ),
            });
        }
        let last = self.states.len() - 1;
        if !graph.is_goal(&self.states[last]) {
            return Err(Error::InvalidDemonstration {
                step: last,
                reason: format!("ends at {:?}, which is not a goal", self.states[last]),
            });
        }
        let mut buf = Vec::new();
        for t in 0..self.actions.len() {
            if t > 0 && graph.is_goal(&self.states[t]) {
                return Err(Error::InvalidDemonstration {
                    step: t,
                    reason: "passes through a goal state, which is terminal".into(),
                });
            }
            buf.clear();
            graph.successors(&self.states[t], &mut buf);
            if !buf
                .iter()
                .any(|tr| tr.action == self.actions[t] && tr.next == self.states[t + 1])
            {
                return Err(Error::InvalidDemonstration {
                    step: t,
                    reason: format!(
                        "action {} from {:?} cannot reach {:?}",
                        self.actions[t],
                        self.states[t],
                        self.states[t + 1]
                    ),
                });
            }
        }
        Ok(())
    }

    /// Summed feature vector `sum_t f(s_t, a_t)`.
    pub fn feature_counts<G>(&self, graph: &G) -> Vec<f64>
    where
        G: TransitionFeatures<State = S>,
    {
        let k = graph.num_features();
        let mut total = vec![0.0; k];
        let mut f = vec![0.0; k];
        for (s, &a) in self.states.iter().zip(&self.actions) {
            f.fill(0.0);
            graph.features(s, a, &mut f);
            for (t, x) in total.iter_mut().zip(&f) {
                *t += x;
            }
        }
        total
    }

    /// Path cost `theta . sum_t f(s_t, a_t)` (transition probabilities not included).
    pub fn cost<G>(&self, graph: &G, theta: &[f64]) -> f64
    where
        G: TransitionFeatures<State = S>,
    {
        dot(theta, &self.feature_counts(graph))
    }

    /// Sum of `ln p(s_{t+1} | s_t, a_t)` along the path (0 on deterministic graphs).
    pub fn log_transition_prob<G>(&self, graph: &G) -> f64
    where
        G: Successors<State = S>,
    {
        let mut buf = Vec::new();
        let mut total = 0.0;
        for t in 0..self.actions.len() {
            buf.clear();
            graph.successors(&self.states[t], &mut buf);
            total += buf
                .iter()
                .find(|tr| tr.action == self.actions[t] && tr.next == self.states[t + 1])
                .map_or(f64::NEG_INFINITY, |tr| tr.log_prob);
        }
        total
    }
}
