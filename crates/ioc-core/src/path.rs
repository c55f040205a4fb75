//! The most likely path of a deterministic decision process: the least-cost start-to-goal
//! path (its probability is `e^{-cost} / Z`), by A* or weighted A*.
//!
//! The heuristic is the caller's: any lower bound on the least cost to go is admissible. An
//! admissible *soft* bound ([`CostToGoBound`](crate::CostToGoBound)) is one
//! (`h_hat <= h_soft = -ln sum_paths e^{-cost} <= min cost`), but it is looser than a bound on
//! the least cost itself by the log of the number of near-optimal paths, so a domain that can
//! bound the least cost directly should pass that. Heuristics need not be consistent: a state
//! reached more cheaply is queued again, so the first goal popped is optimal (weighted A*:
//! within `weight` times the optimum). Costs must be non-negative. Stochastic transitions are
//! treated as separate deterministic edges.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::collections::hash_map::{Entry, HashMap};

use crate::error::{Error, Result};
use crate::graph::{ActionId, Successors, TransitionFeatures};
use crate::hash::FxBuild;

/// How a least-cost path is searched: the heuristic's inflation and the budgets. Validate
/// with [`PathSearch::validate`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PathSearch {
    /// Weight `w >= 1` on the heuristic: the path found costs at most `w` times the least
    /// (Pohl's bound). `1` (default) is A*: the least-cost path.
    pub weight: f64,
    /// Stop after this many expansions (states popped and expanded). Default: none.
    pub max_expansions: Option<usize>,
    /// Stop when this many states have been discovered. Default: none.
    pub max_states: Option<usize>,
}

impl Default for PathSearch {
    fn default() -> Self {
        Self {
            weight: 1.0,
            max_expansions: None,
            max_states: None,
        }
    }
}

impl PathSearch {
    /// Checks `weight` (finite, `>= 1`). [`Error::InvalidParameter`] otherwise.
    pub fn validate(self) -> Result<Self> {
        if !(self.weight.is_finite() && self.weight >= 1.0) {
            return Err(Error::InvalidParameter {
                name: "weight",
                reason: format!("must be finite and at least 1, got {}", self.weight),
            });
        }
        Ok(self)
    }
}

/// A start-to-goal path with its cost.
#[derive(Debug, Clone, PartialEq)]
pub struct LeastCostPath<S> {
    /// States, the start first and the goal last.
    pub states: Vec<S>,
    /// `actions[k]` leads from `states[k]` to `states[k + 1]`.
    pub actions: Vec<ActionId>,
    /// `theta . f` summed over the path.
    pub cost: f64,
}

/// A queue entry ordered by `f = g + w h`, smallest first, then by discovery order.
struct Open {
    f: f64,
    g: f64,
    id: u32,
}

impl PartialEq for Open {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other) == Ordering::Equal
    }
}
impl Eq for Open {}
impl PartialOrd for Open {
    fn partial_cmp(&self, other: &Self) -> Option<Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Open {
    fn cmp(&self, other: &Self) -> Ordering {
        other.f.total_cmp(&self.f).then(other.id.cmp(&self.id))
    }
}

/// The least-cost path from the start to a goal under `theta` (weighted A* when
/// `search.weight > 1`), guided by `heuristic(s)`, a lower bound on the least cost from `s`
/// to a goal (values below 0, NaN and `-inf` count as 0; `+inf` marks a state with no path to
/// a goal, which is not expanded).
///
/// Errors: [`Error::InvalidParameter`] for a bad weight or a negative or non-finite transition
/// cost, [`Error::GoalUnreachable`] when no goal is reachable, [`Error::TooLarge`] when a
/// budget runs out first. O(E log E) for the E transitions relaxed, plus their costs and
/// heuristic values; memory one entry per discovered state.
pub fn least_cost_path<G, H>(
    graph: &G,
    theta: &[f64],
    heuristic: H,
    search: &PathSearch,
) -> Result<LeastCostPath<G::State>>
where
    G: Successors + TransitionFeatures,
    H: Fn(&G::State) -> f64,
{
    let search = search.validate()?;
    let w = search.weight;
    let h = |s: &G::State| {
        let v = heuristic(s);
        if v.is_infinite() && v > 0.0 {
            v
        } else if v > 0.0 {
            w * v
        } else {
            0.0
        }
    };
    let start = graph.start();
    let mut ids: HashMap<G::State, u32, FxBuild> = HashMap::default();
    let mut states = vec![start];
    // Per state: best cost from the start, parent and the action from it.
    let mut g = vec![0.0];
    let mut parent: Vec<(u32, ActionId)> = vec![(u32::MAX, 0)];
    ids.insert(start, 0);
    let mut open = BinaryHeap::new();
    let h0 = h(&start);
    if h0 < f64::INFINITY {
        open.push(Open {
            f: h0,
            g: 0.0,
            id: 0,
        });
    }
    let mut succ = Vec::new();
    let mut expansions = 0usize;
    while let Some(Open { g: gi, id, .. }) = open.pop() {
        let i = id as usize;
        if gi > g[i] {
            continue; // stale: the state was queued again with a better cost
        }
        let s = states[i];
        if graph.is_goal(&s) {
            return Ok(reconstruct(&states, &parent, id, g[i]));
        }
        expansions += 1;
        if let Some(limit) = search.max_expansions.filter(|&m| expansions > m) {
            return Err(Error::TooLarge { limit });
        }
        succ.clear();
        graph.successors(&s, &mut succ);
        for t in &succ {
            let c = graph.cost(&s, t.action, theta);
            if !(c.is_finite() && c >= 0.0) {
                return Err(Error::InvalidParameter {
                    name: "theta",
                    reason: format!(
                        "a least-cost path needs non-negative finite costs; {s:?} --{}--> {:?} costs {c}",
                        t.action, t.next
                    ),
                });
            }
            let cand = gi + c;
            let j = match ids.entry(t.next) {
                Entry::Occupied(e) => {
                    let j = *e.get();
                    if cand >= g[j as usize] {
                        continue;
                    }
                    g[j as usize] = cand;
                    parent[j as usize] = (id, t.action);
                    j
                }
                Entry::Vacant(e) => {
                    if let Some(limit) = search.max_states.filter(|&m| states.len() >= m) {
                        return Err(Error::TooLarge { limit });
                    }
                    let j = u32::try_from(states.len()).map_err(|_| Error::TooLarge {
                        limit: u32::MAX as usize,
                    })?;
                    e.insert(j);
                    states.push(t.next);
                    g.push(cand);
                    parent.push((id, t.action));
                    j
                }
            };
            let hj = h(&t.next);
            if hj < f64::INFINITY {
                open.push(Open {
                    f: cand + hj,
                    g: cand,
                    id: j,
                });
            }
        }
    }
    Err(Error::GoalUnreachable {
        start: format!("{start:?}"),
    })
}

fn reconstruct<S: Copy>(
    states: &[S],
    parent: &[(u32, ActionId)],
    goal: u32,
    cost: f64,
) -> LeastCostPath<S> {
    let mut path = vec![states[goal as usize]];
    let mut actions = Vec::new();
    let mut j = goal;
    while parent[j as usize].0 != u32::MAX {
        let (p, a) = parent[j as usize];
        actions.push(a);
        path.push(states[p as usize]);
        j = p;
    }
    path.reverse();
    actions.reverse();
    LeastCostPath {
        states: path,
        actions,
        cost,
    }
}

#[cfg(test)]
mod tests {
    use proptest::prelude::*;

    use super::*;
    use crate::explicit::{RandomGraphParams, random_graph};
    use crate::graph::{CostToGoBound, StateSpace};

    /// Least cost to a goal from every node by Bellman-Ford (`+inf` where none is reachable).
    fn least_costs(graph: &crate::ExplicitGraph, theta: &[f64]) -> Vec<f64> {
        let n = graph.num_nodes();
        let mut d = vec![f64::INFINITY; n];
        for &goal in graph.goals() {
            d[goal as usize] = 0.0;
        }
        let mut out = Vec::new();
        for _ in 0..n {
            let mut changed = false;
            for s in 0..n as u32 {
                if graph.is_goal(&s) {
                    continue;
                }
                out.clear();
                graph.successors(&s, &mut out);
                for t in &out {
                    let c = graph.cost(&s, t.action, theta) + d[t.next as usize];
                    if c < d[s as usize] {
                        d[s as usize] = c;
                        changed = true;
                    }
                }
            }
            if !changed {
                break;
            }
        }
        d
    }

    fn params(nodes: usize) -> RandomGraphParams {
        RandomGraphParams {
            nodes,
            out_degree: 3,
            num_features: 3,
            stochastic: false,
            goals: 2,
            dead_ends: true,
            ..RandomGraphParams::default()
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig::with_cases(48))]

        /// A* with the zero heuristic, with the least cost itself (perfect) and with the
        /// graph's soft bound finds a path of least cost; weighted A* one within its weight.
        #[test]
        fn finds_the_least_cost_path(seed in 0u64..10_000, nodes in 3usize..60) {
            let graph = random_graph(seed, params(nodes));
            let theta = params(nodes).convergent_theta();
            let d = least_costs(&graph, &theta);
            let best = d[graph.start() as usize];
            let found = least_cost_path(&graph, &theta, |_| 0.0, &PathSearch::default());
            if best.is_infinite() {
                prop_assert!(matches!(found, Err(Error::GoalUnreachable { .. })), "{found:?}");
                return Ok(());
            }
            let p = found.map_err(|e| TestCaseError::fail(e.to_string()))?;
            prop_assert!((p.cost - best).abs() <= 1e-9 * best.max(1.0), "{} vs {best}", p.cost);
            // The path is a start-to-goal path of the graph and costs what it says.
            prop_assert_eq!(p.states[0], graph.start());
            prop_assert!(graph.is_goal(p.states.last().expect("non-empty")));
            prop_assert_eq!(p.actions.len() + 1, p.states.len());
            let mut cost = 0.0;
            let mut out = Vec::new();
            for (k, &a) in p.actions.iter().enumerate() {
                out.clear();
                graph.successors(&p.states[k], &mut out);
                prop_assert!(out.iter().any(|t| t.action == a && t.next == p.states[k + 1]));
                cost += graph.cost(&p.states[k], a, &theta);
            }
            prop_assert!((cost - p.cost).abs() <= 1e-9 * cost.max(1.0));
            for (name, h) in [
                ("perfect", Box::new(|s: &u32| d[*s as usize]) as Box<dyn Fn(&u32) -> f64>),
                ("soft bound", Box::new(|s: &u32| graph.cost_to_go_bound(s, &theta))),
            ] {
                let q = least_cost_path(&graph, &theta, h, &PathSearch::default())
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
                prop_assert!((q.cost - best).abs() <= 1e-9 * best.max(1.0), "{name}: {} vs {best}", q.cost);
            }
            for w in [1.5, 3.0] {
                let search = PathSearch { weight: w, ..PathSearch::default() };
                let q = least_cost_path(&graph, &theta, |s| d[*s as usize], &search)
                    .map_err(|e| TestCaseError::fail(e.to_string()))?;
                prop_assert!(q.cost >= best - 1e-9 && q.cost <= w * best + 1e-9, "w {w}: {} vs {best}", q.cost);
            }
        }
    }

    #[test]
    fn budgets_bad_weights_and_negative_costs_are_typed_errors() {
        let p = params(40);
        let (graph, theta) = (0..50)
            .map(|seed| random_graph(seed, p))
            .map(|g| (g, p.convergent_theta()))
            .find(|(g, t)| {
                least_cost_path(g, t, |_| 0.0, &PathSearch::default())
                    .is_ok_and(|path| path.actions.len() >= 3)
            })
            .expect("a graph whose least-cost path has 3 steps");
        for search in [
            PathSearch {
                max_expansions: Some(1),
                ..PathSearch::default()
            },
            PathSearch {
                max_states: Some(2),
                ..PathSearch::default()
            },
        ] {
            let e = least_cost_path(&graph, &theta, |_| 0.0, &search).unwrap_err();
            assert!(matches!(e, Error::TooLarge { .. }), "{e}");
        }
        for w in [0.5, f64::NAN, f64::INFINITY] {
            let search = PathSearch {
                weight: w,
                ..PathSearch::default()
            };
            let e = least_cost_path(&graph, &theta, |_| 0.0, &search).unwrap_err();
            assert!(
                matches!(e, Error::InvalidParameter { name: "weight", .. }),
                "{e}"
            );
        }
        let negative: Vec<f64> = theta.iter().map(|x| -x).collect();
        let e = least_cost_path(&graph, &negative, |_| 0.0, &PathSearch::default()).unwrap_err();
        assert!(
            matches!(e, Error::InvalidParameter { name: "theta", .. }),
            "{e}"
        );
        // A heuristic of +inf everywhere (no state can reach a goal): nothing is expanded.
        let e =
            least_cost_path(&graph, &theta, |_| f64::INFINITY, &PathSearch::default()).unwrap_err();
        assert!(matches!(e, Error::GoalUnreachable { .. }), "{e}");
    }
}
