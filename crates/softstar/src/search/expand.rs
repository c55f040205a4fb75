//! Expanding many states at once on two threads.
//!
//! A batch on a dense graph (a full cost matrix, or a domain with thousands of actions per
//! state) expands thousands of states, each generating thousands of transitions whose costs
//! and successor ids must be computed. Worker threads generate chunks of states in parallel —
//! successors, costs, known successor ids (read-only lookups) and encoded weights — and the
//! search thread then appends them in order, interning only successors never seen before. The
//! result is identical to expanding the states one by one (which uses the same code on one
//! thread).

use ioc_core::Transition;

use super::{Direction, Error, FxMap, LINEAR_SPAN, Result, Search};

const NONE: u32 = u32::MAX;

/// States per worker per chunk: small enough that a chunk's buffers stay small (32 states of
/// a 20,000-successor graph is ~10 MB), large enough to amortise starting the threads.
const CHUNK: usize = 32;

/// Transitions a batch must generate before threads pay for themselves.
const PARALLEL_TRANSITIONS: usize = 1 << 16;

/// The edges of one worker's share of a chunk.
pub(super) struct Generated<S> {
    /// Per state: end of its edges in `target`.
    ends: Vec<usize>,
    /// Per state: `ln` of its largest weight, or `NaN` if its weights are stored as logs.
    scale: Vec<f64>,
    /// Per edge: successor id, or [`NONE`] if the successor was not known yet.
    target: Vec<u32>,
    /// Per edge: encoded weight (see `Search::e_w`).
    weight: Vec<f64>,
    action: Vec<u32>,
    /// Successors that were not known, in edge order.
    unknown: Vec<S>,
    /// The states to expand, and per-state scratch.
    states: Vec<S>,
    transitions: Vec<Transition<S>>,
    log_w: Vec<f64>,
}

impl<S> Default for Generated<S> {
    fn default() -> Self {
        Self {
            ends: Vec::new(),
            scale: Vec::new(),
            target: Vec::new(),
            weight: Vec::new(),
            action: Vec::new(),
            unknown: Vec::new(),
            states: Vec::new(),
            transitions: Vec::new(),
            log_w: Vec::new(),
        }
    }
}

impl<S: Copy + Eq + std::hash::Hash + std::fmt::Debug> Generated<S> {
    fn clear(&mut self) {
        self.ends.clear();
        self.scale.clear();
        self.target.clear();
        self.weight.clear();
        self.action.clear();
        self.unknown.clear();
    }

    /// Generates the edges of every state in `self.states`.
    fn generate<D: Direction<State = S>>(&mut self, dir: &D, index: &FxMap<S, u32>) -> Result<()> {
        self.clear();
        for k in 0..self.states.len() {
            let s = self.states[k];
            self.transitions.clear();
            dir.neighbours(&s, &mut self.transitions);
            self.log_w.clear();
            for tr in &self.transitions {
                let cost = dir.cost(&s, tr);
                let log_w = tr.log_prob - cost;
                if log_w.is_nan() || log_w == f64::INFINITY {
                    return Err(Error::NonFinite {
                        what: format!(
                            "transition {s:?} -> {:?} (action {}) has cost {cost}",
                            tr.next, tr.action
                        ),
                    });
                }
                self.log_w.push(log_w);
            }
            let scale = self.log_w.iter().copied().fold(f64::NEG_INFINITY, f64::max);
            let lowest = self.log_w.iter().copied().fold(f64::INFINITY, f64::min);
            let linear = scale > f64::NEG_INFINITY && scale - lowest <= LINEAR_SPAN;
            self.scale.push(if linear { scale } else { f64::NAN });
            for (tr, &log_w) in self.transitions.iter().zip(&self.log_w) {
                if log_w == f64::NEG_INFINITY {
                    continue;
                }
                let known = index.get(&tr.next).copied();
                if known.is_none() {
                    self.unknown.push(tr.next);
                }
                self.target.push(known.unwrap_or(NONE));
                self.weight
                    .push(if linear { (log_w - scale).exp() } else { log_w });
                self.action.push(tr.action);
            }
            self.ends.push(self.target.len());
        }
        Ok(())
    }
}

impl<D: Direction> Search<'_, D> {
    /// Expands state `id`: generates its successors and their weights and appends them to
    /// the edge store (the one-state case of [`Search::expand_all`], on this thread).
    pub(super) fn expand(&mut self, id: u32) -> Result<()> {
        let mut halves = std::mem::take(&mut self.generated);
        let generated = &mut halves[0];
        generated.states.clear();
        generated.states.push(self.states[id as usize]);
        let outcome = generated
            .generate(self.dir, &self.index)
            .and_then(|()| self.append(&[id], generated));
        self.generated = halves;
        outcome
    }

    /// Expands the states `ids` (none of them expanded yet), in order; the same as calling
    /// `expand` on each, but generated on two threads when there is enough work.
    pub(super) fn expand_all(&mut self, ids: &[u32]) -> Result<()> {
        let Some((&first, rest)) = ids.split_first() else {
            return Ok(());
        };
        self.expand(first)?;
        let degree = self.edge_len[first as usize] as usize;
        if self.threads < 2
            || rest.len() < 2
            || degree.saturating_mul(rest.len()) < PARALLEL_TRANSITIONS
        {
            return rest.iter().try_for_each(|&id| self.expand(id));
        }
        let mut halves = std::mem::take(&mut self.generated);
        let mut outcome = Ok(());
        for chunk in rest.chunks(2 * CHUNK) {
            let (a, b) = chunk.split_at(chunk.len() / 2);
            let [ga, gb] = &mut halves;
            ga.states.clear();
            ga.states
                .extend(a.iter().map(|&id| self.states[id as usize]));
            gb.states.clear();
            gb.states
                .extend(b.iter().map(|&id| self.states[id as usize]));
            let (dir, index) = (self.dir, &self.index);
            let (ra, rb) = std::thread::scope(|scope| {
                let worker = scope.spawn(|| gb.generate(dir, index));
                let ra = ga.generate(dir, index);
                let rb = worker.join().unwrap_or_else(|_| {
                    Err(Error::NonFinite {
                        what: "an expansion worker thread panicked".into(),
                    })
                });
                (ra, rb)
            });
            outcome = ra.and(rb).and_then(|()| {
                self.append(a, ga)?;
                self.append(b, gb)
            });
            if outcome.is_err() {
                break;
            }
        }
        self.generated = halves;
        outcome
    }

    /// Appends generated edges of the states `ids` to the edge store, interning new successors.
    fn append(&mut self, ids: &[u32], generated: &Generated<D::State>) -> Result<()> {
        let keep_actions = self.cfg.expected_features;
        let mut unknown = generated.unknown.iter();
        let mut begin = 0;
        for (k, &id) in ids.iter().enumerate() {
            let start = self.e_target.len() as u64;
            let end = generated.ends[k];
            for j in begin..end {
                let t = match generated.target[j] {
                    NONE => {
                        let next = *unknown.next().expect("one unknown state per NONE target");
                        self.intern(next)?
                    }
                    t => t,
                };
                self.e_target.push(t);
                self.e_w.push(generated.weight[j]);
                if keep_actions {
                    self.e_action.push(generated.action[j]);
                }
            }
            begin = end;
            let i = id as usize;
            self.edge_scale[i] = generated.scale[k];
            self.edge_start[i] = start;
            self.edge_len[i] = (self.e_target.len() as u64 - start) as u32;
            self.order.push(id);
            self.expanded += 1;
        }
        Ok(())
    }
}
