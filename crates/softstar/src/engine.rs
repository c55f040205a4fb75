//! Running SoftStar: forward (Algorithm 4) and bidirectional (Algorithm 5).

use std::sync::Mutex;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::time::Instant;

use ioc_core::{CostFromStartBound, Inference, InferenceEngine, Model, Predecessors, TracePoint};

use crate::direction::{Direction, Forward, Reverse};
use crate::error::{Error, Result};
use crate::params::SoftStar;
use crate::search::{Search, Status};

/// How often (in pops) the wall clock is consulted for the time limit.
const CLOCK_EVERY: u64 = 1024;

/// Gauss–Seidel sweeps per bound refresh (values are sound after any number of sweeps, and
/// warm-started, so a few per refresh suffice).
const REFRESH_SWEEPS: usize = 4;

/// Push and bound sweeps per round of explore-and-sweep mode (measured on 300 x 300 and
/// 1000 x 1000 grids: 4 + 2 beat 2 + 4, 2 + 2, 4 + 4 and 1 + 1).
const PUSH_SWEEPS: usize = 4;
const BACK_SWEEPS: usize = 2;

/// A bound refresh (fixed-heuristic mode with refresh) or a round (sweep mode) is due once the
/// work since the last one reaches this multiple of the explored transitions.
/// (Rounds are more frequent: between two of them the explored set grows by about a quarter,
/// so it overshoots what the bound needs by at most that much.)
const REFRESH_RATIO: f64 = 4.0;
const ROUND_RATIO: f64 = 0.25;

/// Rounds in a row with an empty queue and no narrowing of the bound after which a sweep-mode
/// search stops: the explored graph is complete and rounding noise is all that is left.
const STALLED_ROUNDS: u32 = 3;

/// Rounding slack (nats) allowed between the lower and upper bound before they count as
/// crossed.
const BOUNDS_SLACK: f64 = 1e-9;

/// Why a search loop stopped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Stop {
    /// Own bound within tolerance, or the queue is empty.
    Converged,
    /// The other direction of a bidirectional search (or the combined bound) finished it.
    Partner,
    /// Pop or time budget spent.
    Budget,
}

/// Shared state of a bidirectional search: each side's `ln Z` interval as `f64` bits.
struct Shared {
    lower: [AtomicU64; 2],
    upper: [AtomicU64; 2],
    done: AtomicBool,
    trace: Mutex<Vec<TracePoint>>,
    started: Instant,
    want_features: bool,
    epsilon: f64,
}

impl Shared {
    fn publish(&self, side: usize, status: &Status, work: u64) -> (f64, f64) {
        self.lower[side].store(status.lower.to_bits(), Ordering::Relaxed);
        self.upper[side].store(status.upper.to_bits(), Ordering::Relaxed);
        let (lower, upper) = self.combined();
        if let Ok(mut trace) = self.trace.lock() {
            trace.push(TracePoint {
                seconds: self.started.elapsed().as_secs_f64(),
                log_partition: lower,
                bound: combined_bound(lower, upper),
                work,
            });
        }
        (lower, upper)
    }

    fn combined(&self) -> (f64, f64) {
        let l0 = f64::from_bits(self.lower[0].load(Ordering::Relaxed));
        let l1 = f64::from_bits(self.lower[1].load(Ordering::Relaxed));
        let u0 = f64::from_bits(self.upper[0].load(Ordering::Relaxed));
        let u1 = f64::from_bits(self.upper[1].load(Ordering::Relaxed));
        (l0.max(l1), u0.min(u1))
    }
}

fn combined_bound(lower: f64, upper: f64) -> f64 {
    if lower == f64::NEG_INFINITY {
        f64::INFINITY
    } else {
        (upper - lower).max(0.0)
    }
}

/// Drives one search until its own bound meets the tolerance, its budget runs out, or (in a
/// bidirectional run) the partner or the combined interval finishes the job.
fn drive<D: Direction>(
    search: &mut Search<'_, D>,
    cfg: &SoftStar,
    shared: Option<(&Shared, usize)>,
) -> Result<(Status, Stop)> {
    let mut next_clock = CLOCK_EVERY;
    // Seconds the last round of explore-and-sweep mode took (0 before the first, and in the
    // fixed-heuristic mode).
    let mut last_round = 0.0;
    let mut stalled = 0;
    let mut previous_bound = f64::INFINITY;
    loop {
        let checked = search.check_due(ROUND_RATIO);
        if checked {
            if search.sweep_mode() {
                let before = search.elapsed();
                search.round(PUSH_SWEEPS, BACK_SWEEPS)?;
                last_round = search.elapsed() - before;
            } else if search.refresh_due(REFRESH_RATIO) {
                search.refresh_bounds(REFRESH_SWEEPS);
            }
            let status = search.check();
            if status.lower > status.upper + BOUNDS_SLACK {
                return Err(Error::BoundsCrossed {
                    lower: status.lower,
                    upper: status.upper,
                });
            }
            if status.exhausted || search.target_unreachable() {
                if status.lower == f64::NEG_INFINITY {
                    return Err(search.unreachable_error());
                }
                return Ok((status, Stop::Converged));
            }
            if search.beam_lost_target(cfg.divergence_log_mass) {
                return Err(Error::BeamLostGoal {
                    beam_width: cfg.beam_width.unwrap_or(0),
                });
            }
            // A beam search stops on the bound over the mass it kept; `finish` then reports
            // that it cannot guarantee anything.
            if status.own_bound() <= cfg.epsilon {
                return Ok((status, Stop::Converged));
            }
            if search.queue_empty() {
                stalled = if status.own_bound() < previous_bound {
                    0
                } else {
                    stalled + 1
                };
                previous_bound = status.own_bound();
                if stalled >= STALLED_ROUNDS {
                    return Ok((status, Stop::Budget));
                }
            }
            if let Some((shared, side)) = shared {
                let (lower, upper) = shared.publish(side, &status, search.relaxations);
                if shared.done.load(Ordering::Relaxed) {
                    return Ok((status, Stop::Partner));
                }
                if !shared.want_features && combined_bound(lower, upper) <= shared.epsilon {
                    return Ok((status, Stop::Partner));
                }
            }
        }
        search.step()?;
        let over_pops = cfg.max_pops.is_some_and(|m| search.pops >= m);
        // The clock is read every CLOCK_EVERY pops, and after every check (a sweep round can
        // take long on a large explored set).
        // In sweep mode a step expands up to thousands of states, so the clock is cheap
        // next to it and is read after every step.
        let clock_due = search.pops >= next_clock || checked || search.sweep_mode();
        if clock_due {
            next_clock = search.pops + CLOCK_EVERY;
        }
        // The time limit covers the whole run: stop early enough for what must still follow.
        // The next round costs ~1.25 rounds (the explored set grows by a quarter between
        // rounds); the backward pass (layout, a few sweeps, one pass for the features) about
        // 1.5 more (measured on character searches of 10^4-3*10^5 states).
        let reserve = if cfg.expected_features { 3.0 } else { 1.5 } * last_round;
        let over_time = clock_due
            && cfg
                .time_limit
                .is_some_and(|t| search.elapsed() + reserve >= t.as_secs_f64());
        if over_pops || over_time {
            let status = search.check();
            let stop = if status.own_bound() <= cfg.epsilon {
                Stop::Converged
            } else {
                Stop::Budget
            };
            return Ok((status, stop));
        }
    }
}

/// Turns a finished search into an [`Inference`]: backward pass, expected features, values.
fn finish<D: Direction>(
    mut search: Search<'_, D>,
    cfg: &SoftStar,
    status: Status,
    converged: bool,
    forward: bool,
) -> Result<Inference<D::State>> {
    // The time limit covers the backward pass too: cut short, the features are approximate
    // and the run is reported unconverged.
    let deadline = cfg.time_limit.map(|t| t.as_secs_f64());
    let mut cut = false;
    let compact = if cfg.expected_features && search.sweep_mode() {
        let (y, late) =
            search.finish_compact(cfg.backward_tolerance, cfg.backward_max_sweeps, deadline)?;
        cut |= late;
        Some(y)
    } else {
        None
    };
    if cfg.expected_features && compact.is_none() {
        cut |= search.settle_explored(cfg.backward_tolerance, cfg.backward_max_sweeps, deadline)?;
    }
    let x = search.reached();
    let y = if let Some(y) = compact {
        Some(y)
    } else if cfg.expected_features {
        let (y, late) =
            search.backward_values(cfg.backward_tolerance, cfg.backward_max_sweeps, deadline)?;
        cut |= late;
        Some(y)
    } else {
        None
    };
    let converged = converged && !cut;
    let expected_features = y.as_ref().map(|y| search.expected_features(&x, y));
    let states = if cfg.state_values {
        search.state_values(&x, y.as_deref(), forward)
    } else {
        Vec::new()
    };
    let bound = if search.pruned {
        f64::INFINITY
    } else {
        status.own_bound()
    };
    Ok(Inference {
        log_partition: status.lower,
        bound,
        converged: converged && !search.pruned,
        expected_features,
        states,
        expanded: search.expanded,
        expansions: search.pops,
        seconds: search.elapsed(),
        trace: search.trace,
    })
}

fn check_theta(theta: &[f64]) -> Result<()> {
    if let Some((k, v)) = theta.iter().enumerate().find(|(_, v)| !v.is_finite()) {
        return Err(Error::NonFinite {
            what: format!("theta[{k}] = {v}"),
        });
    }
    Ok(())
}

impl SoftStar {
    /// Forward SoftStar (thesis Algorithm 4): best-first mass propagation from the start under
    /// the admissible heuristic `graph.cost_to_go_bound`, stopping once Theorem 3's bound
    /// certifies `ln Z` to within `epsilon`, then (if requested) the backward pass over the
    /// explored subgraph and expected feature counts (eq. 4.4, 4.9).
    ///
    /// Arguments: the model and cost weights `theta`. Returns an [`Inference`] whose
    /// `log_partition` is a lower bound on `ln Z` with `ln Z - log_partition <= bound`.
    /// Complexity: O(P log Q + E) for P pops, queue size Q and E relaxed transitions; memory
    /// O(states + explored transitions).
    pub fn run<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
        check_theta(theta)?;
        let dir = Forward {
            graph,
            theta,
            guided: self.guided,
        };
        let mut search = Search::new(&dir, self)?;
        search.dive(self.dive_steps)?;
        let (status, stop) = drive(&mut search, self, None)?;
        finish(search, self, status, stop == Stop::Converged, true)
    }

    /// Bidirectional SoftStar (thesis Algorithm 5): a forward search from the start guided by
    /// `cost_to_go_bound` and a reverse search from the single goal guided by
    /// `cost_from_start_bound`, on two threads. `ln Z` lies in the intersection of the two
    /// certified intervals; the run ends when one side's own bound meets `epsilon` (or, when no
    /// features are requested, when the combined interval does). Expected features come from
    /// the side with the tighter bound.
    pub fn run_bidirectional<G>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>>
    where
        G: Model + Predecessors + CostFromStartBound,
    {
        check_theta(theta)?;
        if graph.is_goal(&graph.start()) {
            return self.run(graph, theta);
        }
        let shared = Shared {
            lower: [
                AtomicU64::new(f64::NEG_INFINITY.to_bits()),
                AtomicU64::new(f64::NEG_INFINITY.to_bits()),
            ],
            upper: [
                AtomicU64::new(f64::INFINITY.to_bits()),
                AtomicU64::new(f64::INFINITY.to_bits()),
            ],
            done: AtomicBool::new(false),
            trace: Mutex::new(Vec::new()),
            started: Instant::now(),
            want_features: self.expected_features,
            epsilon: self.epsilon,
        };
        let fwd = Forward {
            graph,
            theta,
            guided: self.guided,
        };
        let rev = Reverse {
            graph,
            theta,
            guided: self.guided,
        };
        let (f_out, r_out) = std::thread::scope(|scope| {
            let shared = &shared;
            let fwd = &fwd;
            let rev = &rev;
            let f = scope.spawn(move || {
                let mut search = Search::new(fwd, self)?;
                search.dive(self.dive_steps)?;
                let out = drive(&mut search, self, Some((shared, 0)));
                shared.done.store(true, Ordering::Relaxed);
                out.map(|(status, stop)| (search, status, stop))
            });
            let r = scope.spawn(move || {
                let mut search = Search::new(rev, self)?;
                search.dive(self.dive_steps)?;
                let out = drive(&mut search, self, Some((shared, 1)));
                shared.done.store(true, Ordering::Relaxed);
                out.map(|(status, stop)| (search, status, stop))
            });
            (f.join(), r.join())
        });
        let f_out = f_out.map_err(|_| Error::NonFinite {
            what: "forward search thread panicked".into(),
        })?;
        let r_out = r_out.map_err(|_| Error::NonFinite {
            what: "reverse search thread panicked".into(),
        })?;
        let (f_search, f_status, f_stop) = f_out?;
        let (r_search, r_status, r_stop) = r_out?;
        let lower = f_status.lower.max(r_status.lower);
        let upper = f_status.upper.min(r_status.upper);
        let bound = combined_bound(lower, upper);
        let both_out_of_budget = f_stop == Stop::Budget && r_stop == Stop::Budget;
        let trace = shared.trace.into_inner().unwrap_or_default();
        let expanded = f_search.expanded + r_search.expanded;
        let expansions = f_search.pops + r_search.pops;
        let forward_wins = f_status.own_bound() <= r_status.own_bound();
        let winner_bound = if forward_wins {
            f_status.own_bound()
        } else {
            r_status.own_bound()
        };
        let converged = !both_out_of_budget
            && if self.expected_features {
                winner_bound <= self.epsilon
            } else {
                bound <= self.epsilon
            };
        let mut out = if forward_wins {
            finish(f_search, self, f_status, converged, true)?
        } else {
            finish(r_search, self, r_status, converged, false)?
        };
        out.log_partition = lower;
        out.bound = bound;
        out.converged = converged;
        out.trace = trace;
        out.expanded = expanded;
        out.expansions = expansions;
        out.seconds = shared.started.elapsed().as_secs_f64();
        Ok(out)
    }
}

impl InferenceEngine for SoftStar {
    type Error = Error;

    /// Forward SoftStar with expected feature counts (what the MaxEnt learner needs).
    fn infer<G: Model>(&self, graph: &G, theta: &[f64]) -> Result<Inference<G::State>> {
        if self.expected_features {
            self.run(graph, theta)
        } else {
            let cfg = SoftStar {
                expected_features: true,
                ..self.clone()
            };
            cfg.run(graph, theta)
        }
    }
}
