//! The most likely path of a deterministic decision process: the least-cost start-to-goal
//! path (its probability is `e^{-cost} / Z`), by A* guided by the model's soft heuristic.
//!
//! An admissible *soft* heuristic is also admissible for the least cost (`h_hat <= h_soft =
//! -ln sum_paths e^{-cost} <= min cost`), but not necessarily consistent, so a state whose cost
//! from the start improves is queued again; the first goal popped is optimal. Costs must be
//! `>= 0`. Memory: one entry per discovered state, at most `max_states`.

use std::cmp::Ordering;
use std::collections::BinaryHeap;
use std::collections::hash_map::{Entry, HashMap};
use std::hash::Hash;

use ioc_core::{ActionId, Model};

/// A queue entry ordered by `f = g + h`, smallest first.
struct Open {
    f: f64,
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

/// The actions of a least-cost path from the start to a goal and its cost, or `None` if none
/// was found within `max_states` discovered states (or no goal is reachable).
pub fn least_cost_path<G>(
    graph: &G,
    theta: &[f64],
    max_states: usize,
) -> Option<(Vec<ActionId>, f64)>
where
    G: Model,
    G::State: Hash + Eq,
{
    let mut ids: HashMap<G::State, u32> = HashMap::new();
    let mut states: Vec<G::State> = Vec::new();
    // Per state: best cost from the start, parent and the action from it.
    let mut g: Vec<f64> = Vec::new();
    let mut parent: Vec<(u32, ActionId)> = Vec::new();
    let mut open = BinaryHeap::new();
    let start = graph.start();
    let h0 = graph.cost_to_go_bound(&start, theta).max(0.0);
    ids.insert(start, 0);
    states.push(start);
    g.push(0.0);
    parent.push((u32::MAX, 0));
    open.push(Open { f: h0, id: 0 });
    let mut succ = Vec::new();
    while let Some(Open { f, id }) = open.pop() {
        let i = id as usize;
        let s = states[i];
        let h = graph.cost_to_go_bound(&s, theta).max(0.0);
        if f > g[i] + h + 1e-12 * f.abs().max(1.0) {
            continue; // a stale entry: the state was queued again with a better cost
        }
        if graph.is_goal(&s) {
            let mut actions = Vec::new();
            let mut j = id;
            while parent[j as usize].0 != u32::MAX {
                let (p, a) = parent[j as usize];
                actions.push(a);
                j = p;
            }
            actions.reverse();
            return Some((actions, g[i]));
        }
        succ.clear();
        graph.successors(&s, &mut succ);
        for t in &succ {
            let c = graph.cost(&s, t.action, theta);
            if !(c.is_finite() && c >= 0.0) {
                return None;
            }
            let cand = g[i] + c;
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
                    if states.len() >= max_states {
                        return None;
                    }
                    let j = u32::try_from(states.len()).ok()?;
                    e.insert(j);
                    states.push(t.next);
                    g.push(cand);
                    parent.push((id, t.action));
                    j
                }
            };
            let hj = graph.cost_to_go_bound(&t.next, theta).max(0.0);
            open.push(Open {
                f: cand + hj,
                id: j,
            });
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use domains_char::{CharProcess, Skeleton};
    use softvi::{NoLoss, PlannerParams};

    use super::*;

    #[test]
    fn least_cost_path_matches_dijkstra() {
        // A 'K'-like skeleton small enough for plain Dijkstra.
        let sk = Skeleton::new(
            vec![
                [0.2, 0.9],
                [0.2, 0.5],
                [0.2, 0.1],
                [0.8, 0.9],
                [0.8, 0.1],
                [0.5, 0.5],
            ],
            vec![(0, 1), (1, 2), (1, 5), (5, 3), (5, 4)],
        )
        .expect("valid skeleton");
        let p = CharProcess::new(sk);
        for scale in [1.0, 3.0] {
            let theta: Vec<f64> = (0..domains_char::NUM_FEATURES)
                .map(|i| scale * (0.3 + 0.1 * (i % 7) as f64))
                .collect();
            let (actions, cost) = least_cost_path(&p, &theta, 1_000_000).expect("found");
            let planned = PlannerParams::default()
                .validate()
                .expect("valid")
                .plan(&p, &theta, &NoLoss)
                .expect("planned");
            assert!(
                (cost - planned.cost).abs() <= 1e-9 * cost,
                "{cost} vs {}",
                planned.cost
            );
            assert_eq!(actions.len(), planned.path.actions.len());
        }
    }
}
