//! Exact softened value iteration (thesis eq. 2.13 / 4.2, maximum causal entropy) on sparse
//! tabular MDPs, time-invariant and finite-horizon, with the forward pass for state and
//! state-action visitation and feature expectations.
//!
//! Cost convention: `Q(s, a) = theta . f(s, a) + sum_s' p(s' | s, a) V(s')`,
//! `V(s) = softmin_a Q(s, a) = -ln sum_a exp(-Q(s, a))`, `V(goal) = 0` (goals are terminal),
//! and the soft-optimal policy is `pi(a | s) = exp(V(s) - Q(s, a))`. On deterministic MDPs
//! `V(s)` is `h_soft(s)` of the path distribution (ioc-core's exact solvers); on stochastic ones
//! it is the causal-entropy value, which differs from the path-probability reading.

use std::time::Instant;

use ioc_core::numerics::LogSumExp;

use crate::error::{Error, Result};
use crate::mdp::TabularMdp;

/// User-facing parameters; validate with [`SoftViParams::validate`].
#[derive(Debug, Clone, PartialEq)]
pub struct SoftViParams {
    /// Stop when the estimated remaining error of every value (in nats) is below this.
    pub tolerance: f64,
    /// Sweep limit for the values and for the visitation pass.
    pub max_sweeps: usize,
    /// A value below `-divergence_limit` is reported as divergence. (Values of divergent
    /// weights fall by a roughly constant amount per sweep; weights that diverge slowly may
    /// reach `max_sweeps` first and end as [`Error::NotConverged`].)
    pub divergence_limit: f64,
}

impl Default for SoftViParams {
    fn default() -> Self {
        Self {
            tolerance: 1e-12,
            max_sweeps: 1_000_000,
            divergence_limit: 1e6,
        }
    }
}

impl SoftViParams {
    /// Checks every field.
    pub fn validate(self) -> Result<SoftVi> {
        if !(self.tolerance.is_finite() && self.tolerance > 0.0) {
            return Err(Error::InvalidParameter {
                name: "tolerance",
                reason: format!("must be finite and > 0, got {}", self.tolerance),
            });
        }
        if self.max_sweeps == 0 {
            return Err(Error::InvalidParameter {
                name: "max_sweeps",
                reason: "must be at least 1".into(),
            });
        }
        if !(self.divergence_limit.is_finite() && self.divergence_limit > 0.0) {
            return Err(Error::InvalidParameter {
                name: "divergence_limit",
                reason: format!("must be finite and > 0, got {}", self.divergence_limit),
            });
        }
        Ok(SoftVi { params: self })
    }
}

/// Validated soft value iteration.
#[derive(Debug, Clone, PartialEq)]
pub struct SoftVi {
    params: SoftViParams,
}

/// Result of time-invariant soft value iteration.
#[derive(Debug, Clone)]
pub struct SoftValues {
    /// `V(s)` per state (`+inf` where no goal is reachable).
    pub values: Vec<f64>,
    /// `Q(s, a)` per global action.
    pub q: Vec<f64>,
    /// `ln Z = ln sum_s mu0(s) e^{-V(s)}`.
    pub log_partition: f64,
    /// Expected number of visits of each state (goals: probability of ending there).
    pub visitation: Vec<f64>,
    /// Expected number of times each global action is taken.
    pub action_visitation: Vec<f64>,
    /// `sum_a action_visitation(a) f(a)`.
    pub expected_features: Vec<f64>,
    /// Value sweeps and visitation sweeps done.
    pub sweeps: (usize, usize),
    /// Wall-clock seconds.
    pub seconds: f64,
}

/// Result of finite-horizon soft value iteration.
#[derive(Debug, Clone)]
pub struct FiniteHorizonValues {
    /// Horizon `T`: paths must reach a goal within `T` steps.
    pub horizon: usize,
    /// `V_t(s)` at `values[t * n + s]`, `t = 0..=T` (`+inf`: no goal within `T - t` steps).
    pub values: Vec<f64>,
    /// `ln Z = ln sum_s mu0(s) e^{-V_0(s)}`.
    pub log_partition: f64,
    /// Expected visits of each state over all time steps.
    pub visitation: Vec<f64>,
    /// Expected uses of each global action over all time steps.
    pub action_visitation: Vec<f64>,
    /// `sum_a action_visitation(a) f(a)`.
    pub expected_features: Vec<f64>,
    /// Wall-clock seconds.
    pub seconds: f64,
}

impl FiniteHorizonValues {
    /// `V_t(s)`.
    #[must_use]
    pub fn value(&self, t: usize, s: usize) -> f64 {
        self.values[t * (self.visitation.len()) + s]
    }
}

/// `softmin_a Q(s, a)` with `Q` from `next_value`, writing `Q` into `q`.
fn backup(mdp: &TabularMdp, costs: &[f64], s: usize, next_value: &[f64], q: &mut [f64]) -> f64 {
    let mut acc = LogSumExp::new();
    for a in mdp.actions(s) {
        let mut expected = 0.0;
        for (t, p) in mdp.outcomes(a) {
            expected += p * next_value[t];
        }
        // A positive chance of a state with no way to a goal makes the action unusable.
        let qa = costs[a] + expected;
        q[a] = qa;
        acc.add(-qa);
    }
    -acc.value()
}

/// `ln sum_s mu0(s) e^{-V(s)}`, failing if a start state has no way to a goal.
fn start_log_partition(
    mdp: &TabularMdp,
    values: impl Fn(usize) -> f64,
    within: &str,
) -> Result<f64> {
    let mut acc = LogSumExp::new();
    for &(s, p) in mdp.start() {
        let v = values(s as usize);
        if v == f64::INFINITY {
            return Err(Error::GoalUnreachable {
                within: format!(" (from start state {s}){within}"),
            });
        }
        acc.add(p.ln() - v);
    }
    Ok(acc.value())
}

impl SoftVi {
    /// Time-invariant soft value iteration to convergence, then the forward pass.
    ///
    /// Values start at `+inf` (no path known) and decrease monotonically to the fixed point
    /// by Gauss–Seidel sweeps ordered by distance to the nearest goal, in alternating
    /// directions; iteration stops when the largest change of a sweep times
    /// `r / (1 - r)` (`r` the observed contraction) is below `tolerance`. The forward pass
    /// pushes the start distribution through the soft-optimal policy by sweeps until the mass
    /// still in transit is below `tolerance` of the total.
    ///
    /// Complexity: O(transitions) per sweep; memory O(states + actions).
    /// Errors: [`Error::Divergent`] when a value falls below `-divergence_limit` (the soft
    /// Bellman operator has no finite fixed point for these weights), [`Error::NotConverged`]
    /// after `max_sweeps`, [`Error::GoalUnreachable`] if a start state cannot reach a goal, and
    /// the errors of [`TabularMdp::costs`].
    pub fn solve(&self, mdp: &TabularMdp, theta: &[f64]) -> Result<SoftValues> {
        let started = Instant::now();
        let costs = mdp.costs(theta)?;
        let n = mdp.num_states();
        let p = &self.params;
        let mut values: Vec<f64> = (0..n)
            .map(|s| if mdp.is_goal(s) { 0.0 } else { f64::INFINITY })
            .collect();
        let mut q = vec![f64::INFINITY; mdp.num_actions()];
        let order = goal_distance_order(mdp);
        let mut previous = f64::INFINITY;
        let mut sweeps = 0;
        loop {
            if sweeps == p.max_sweeps {
                return Err(Error::NotConverged {
                    iterations: sweeps,
                    last_change: previous,
                });
            }
            sweeps += 1;
            let mut change: f64 = 0.0;
            // Values flow backwards from the goals: odd sweeps visit states nearest a goal
            // first, even sweeps the reverse (symmetric Gauss–Seidel), so values travel along
            // near-optimal paths in one sweep whichever way they run.
            let reverse = sweeps % 2 == 0;
            for k in 0..n {
                let s = order[if reverse { n - 1 - k } else { k }] as usize;
                if mdp.is_goal(s) {
                    continue;
                }
                let new = backup(mdp, &costs, s, &values, &mut q);
                if new < -p.divergence_limit || new.is_nan() {
                    return Err(Error::Divergent {
                        state: s,
                        value: new,
                        iterations: sweeps,
                    });
                }
                let old = values[s];
                let d = if new.to_bits() == old.to_bits() {
                    0.0
                } else if old == f64::INFINITY {
                    f64::INFINITY
                } else {
                    (new - old).abs()
                };
                change = change.max(d);
                values[s] = new;
            }
            if change == 0.0 {
                break;
            }
            if change.is_finite() && previous.is_finite() {
                let r = change / previous;
                if r < 1.0 && change * r / (1.0 - r) <= p.tolerance {
                    break;
                }
            }
            previous = change;
        }
        // Q from the final values (the sweeps computed each from values still moving).
        for s in 0..n {
            if !mdp.is_goal(s) {
                backup(mdp, &costs, s, &values, &mut q);
            }
        }
        let log_partition = start_log_partition(mdp, |s| values[s], "")?;
        let (visitation, action_visitation, visit_sweeps) =
            self.forward(mdp, &values, &q, &order)?;
        let expected_features = feature_expectations(mdp, &action_visitation);
        Ok(SoftValues {
            values,
            q,
            log_partition,
            visitation,
            action_visitation,
            expected_features,
            sweeps: (sweeps, visit_sweeps),
            seconds: started.elapsed().as_secs_f64(),
        })
    }

    /// Pushes the start distribution through `pi(a | s) = exp(V(s) - Q(s, a))`.
    fn forward(
        &self,
        mdp: &TabularMdp,
        values: &[f64],
        q: &[f64],
        order: &[u32],
    ) -> Result<(Vec<f64>, Vec<f64>, usize)> {
        let n = mdp.num_states();
        let mut residual = vec![0.0; n];
        for &(s, p) in mdp.start() {
            residual[s as usize] += p;
        }
        let mut visits = vec![0.0; n];
        let mut action_visits = vec![0.0; mdp.num_actions()];
        for sweep in 1..=self.params.max_sweeps {
            // Mass flows towards the goals: odd sweeps visit states farthest from a goal first.
            let reverse = sweep % 2 == 1;
            for k in 0..n {
                let s = order[if reverse { n - 1 - k } else { k }] as usize;
                let r = std::mem::replace(&mut residual[s], 0.0);
                if r == 0.0 {
                    continue;
                }
                visits[s] += r;
                if mdp.is_goal(s) {
                    continue;
                }
                for a in mdp.actions(s) {
                    let w = r * (values[s] - q[a]).exp();
                    if w == 0.0 {
                        continue;
                    }
                    action_visits[a] += w;
                    for (t, p) in mdp.outcomes(a) {
                        residual[t] += w * p;
                    }
                }
            }
            let in_transit: f64 = residual.iter().sum();
            let total: f64 = visits.iter().sum();
            if in_transit <= self.params.tolerance * total {
                // Count what is still in transit as visits where it sits (at most `tol`).
                for (v, r) in visits.iter_mut().zip(&residual) {
                    *v += r;
                }
                return Ok((visits, action_visits, sweep));
            }
            if !in_transit.is_finite() {
                return Err(Error::NonFinite {
                    what: "visitation mass overflowed (the soft policy does not terminate)".into(),
                });
            }
        }
        Err(Error::NotConverged {
            iterations: self.params.max_sweeps,
            last_change: residual.iter().sum(),
        })
    }

    /// Finite-horizon soft value iteration: paths must reach a goal within `horizon` steps.
    /// `V_T = 0` on goals and `+inf` elsewhere; `V_t` by one backward pass; visitation and
    /// features by one forward pass of the time-indexed policy `pi_t(a | s)`.
    ///
    /// Complexity: O(horizon x transitions) time, O(horizon x states) memory.
    /// Errors: [`Error::GoalUnreachable`] if a start state cannot reach a goal within the
    /// horizon, and the errors of [`TabularMdp::costs`].
    pub fn solve_finite(
        &self,
        mdp: &TabularMdp,
        theta: &[f64],
        horizon: usize,
    ) -> Result<FiniteHorizonValues> {
        let started = Instant::now();
        let costs = mdp.costs(theta)?;
        let n = mdp.num_states();
        let mut values = vec![f64::INFINITY; (horizon + 1) * n];
        let mut q = vec![f64::INFINITY; mdp.num_actions()];
        for s in 0..n {
            if mdp.is_goal(s) {
                for t in 0..=horizon {
                    values[t * n + s] = 0.0;
                }
            }
        }
        for t in (0..horizon).rev() {
            let (now, later) = values.split_at_mut((t + 1) * n);
            let now = &mut now[t * n..];
            let later = &later[..n];
            for (s, v) in now.iter_mut().enumerate() {
                if !mdp.is_goal(s) {
                    *v = backup(mdp, &costs, s, later, &mut q);
                }
            }
        }
        let log_partition =
            start_log_partition(mdp, |s| values[s], &format!(" within horizon {horizon}"))?;
        let mut visitation = vec![0.0; n];
        let mut action_visitation = vec![0.0; mdp.num_actions()];
        let mut now = vec![0.0; n];
        for &(s, p) in mdp.start() {
            now[s as usize] += p;
        }
        let mut next = vec![0.0; n];
        for t in 0..=horizon {
            next.fill(0.0);
            for s in 0..n {
                let d = now[s];
                if d == 0.0 {
                    continue;
                }
                visitation[s] += d;
                if mdp.is_goal(s) || t == horizon {
                    continue;
                }
                let vs = values[t * n + s];
                let later = &values[(t + 1) * n..(t + 2) * n];
                for a in mdp.actions(s) {
                    // Q_t is recomputed rather than kept from the backward pass: keeping it
                    // would cost horizon x actions memory (4x the values on a grid) to save one
                    // pass over the transitions per step.
                    let expected: f64 = mdp.outcomes(a).map(|(u, p)| p * later[u]).sum();
                    let w = d * (vs - costs[a] - expected).exp();
                    if w == 0.0 {
                        continue;
                    }
                    action_visitation[a] += w;
                    for (u, p) in mdp.outcomes(a) {
                        next[u] += w * p;
                    }
                }
            }
            std::mem::swap(&mut now, &mut next);
        }
        let expected_features = feature_expectations(mdp, &action_visitation);
        Ok(FiniteHorizonValues {
            horizon,
            values,
            log_partition,
            visitation,
            action_visitation,
            expected_features,
            seconds: started.elapsed().as_secs_f64(),
        })
    }
}

/// States by increasing number of steps to the nearest goal (breadth-first over reversed
/// transitions; goals first, states that cannot reach a goal last). O(transitions).
fn goal_distance_order(mdp: &TabularMdp) -> Vec<u32> {
    let n = mdp.num_states();
    // Reverse adjacency in compressed rows: predecessors of each state.
    let mut start = vec![0usize; n + 1];
    for s in 0..n {
        for a in mdp.actions(s) {
            for (t, _) in mdp.outcomes(a) {
                start[t + 1] += 1;
            }
        }
    }
    for t in 0..n {
        start[t + 1] += start[t];
    }
    let mut fill = start.clone();
    let mut pred = vec![0u32; start[n]];
    for s in 0..n {
        for a in mdp.actions(s) {
            for (t, _) in mdp.outcomes(a) {
                pred[fill[t]] = s as u32;
                fill[t] += 1;
            }
        }
    }
    let mut seen = vec![false; n];
    let mut order: Vec<u32> = (0..n as u32).filter(|&s| mdp.is_goal(s as usize)).collect();
    for &g in &order {
        seen[g as usize] = true;
    }
    let mut head = 0;
    while head < order.len() {
        let t = order[head] as usize;
        head += 1;
        for &s in &pred[start[t]..start[t + 1]] {
            if !seen[s as usize] {
                seen[s as usize] = true;
                order.push(s);
            }
        }
    }
    order.extend((0..n as u32).filter(|&s| !seen[s as usize]));
    order
}

fn feature_expectations(mdp: &TabularMdp, action_visitation: &[f64]) -> Vec<f64> {
    let mut total = vec![0.0; mdp.num_features()];
    for (a, &w) in action_visitation.iter().enumerate() {
        if w == 0.0 {
            continue;
        }
        for (acc, f) in total.iter_mut().zip(mdp.features(a)) {
            *acc += w * f;
        }
    }
    total
}
