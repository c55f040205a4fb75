//! Sampling demonstrations from the MaxEnt path distribution, given exact soft values.

use rand::Rng;

use super::ExactSolution;
use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::graph::{Successors, TransitionFeatures};

impl<S: Copy + Eq + std::hash::Hash + std::fmt::Debug> ExactSolution<S> {
    /// Samples a start-to-goal path from `P(path) ∝ e^{-cost(path)} Π p`, stepping by the soft
    /// policy `π(a, t | s) = e^{-cost(s,a)} p(t|s,a) e^{-h_soft(t)} / e^{-h_soft(s)}` (eq. 4.1)
    /// with this solution's exact `h_soft` (which must have been computed for the same `graph`
    /// and `theta`).
    ///
    /// Returns the demonstration, or [`Error::InvalidParameter`] if no goal is reached within
    /// `max_steps` steps. Complexity O(steps x out-degree).
    pub fn sample_path<G, R>(
        &self,
        graph: &G,
        theta: &[f64],
        rng: &mut R,
        max_steps: usize,
    ) -> Result<Demonstration<S>>
    where
        G: Successors<State = S> + TransitionFeatures<State = S>,
        R: Rng + ?Sized,
    {
        let mut s = graph.start();
        let (mut states, mut actions, mut buf, mut weights) =
            (vec![s], Vec::new(), Vec::new(), Vec::new());
        while !graph.is_goal(&s) {
            if actions.len() == max_steps {
                return Err(Error::InvalidParameter {
                    name: "max_steps",
                    reason: format!("no goal reached after {max_steps} steps"),
                });
            }
            buf.clear();
            graph.successors(&s, &mut buf);
            weights.clear();
            weights.extend(buf.iter().map(|tr| {
                (-graph.cost(&s, tr.action, theta) + tr.log_prob - self.h_soft_of(&tr.next)).exp()
            }));
            let total: f64 = weights.iter().sum();
            if !(total.is_finite() && total > 0.0) {
                return Err(Error::NonFinite {
                    what: format!("soft policy at state {s:?} has total weight {total}"),
                });
            }
            let mut u = rng.random::<f64>() * total;
            let pick = weights
                .iter()
                .position(|w| {
                    u -= w;
                    u < 0.0
                })
                .unwrap_or(buf.len() - 1);
            actions.push(buf[pick].action);
            s = buf[pick].next;
            states.push(s);
        }
        Ok(Demonstration { states, actions })
    }
}
