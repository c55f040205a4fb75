//! Criterion benchmarks: `cargo bench -p softstar`.
//!
//! - `queue/*`: the engine's indexed heap against the `priority-queue` crate on SoftStar's
//!   access pattern (many priority increases per pop).
//! - `grid/*`: SoftStar on a 100 x 100 random-cost grid with `alpha * h_soft`, in the default
//!   explore-and-sweep mode and the fixed-heuristic mode.
//! - `full/*`: SoftStar on a 2,000-node random full cost matrix: fixed-heuristic mode batched and
//!   one pop at a time, and explore-and-sweep mode.
//! - `exact/*`: the exact solvers the engines are checked against, on the same graphs.
//!
//! Every group is measured in one run, so ratios between its members are meaningful.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ioc_core::Guided;
use ioc_core::exact::{self, ExactOptions};
use ioc_core::synthetic::{FullGraph, GridGraph};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use softstar::SoftStarParams;
use softstar::queue::IndexedMaxHeap;

/// SoftStar's queue workload: pop one id, raise the priority of `fanout` random ids.
fn queue_workload(n: u32, pops: usize, fanout: usize) -> Vec<(u32, f64)> {
    let mut rng = ChaCha8Rng::seed_from_u64(1);
    (0..pops * fanout)
        .map(|_| (rng.random_range(0..n), rng.random::<f64>()))
        .collect()
}

fn bench_queue(c: &mut Criterion) {
    let ops = queue_workload(100_000, 20_000, 8);
    let mut group = c.benchmark_group("queue");
    group.bench_function("indexed_heap", |b| {
        b.iter(|| {
            let mut heap = IndexedMaxHeap::new();
            let mut bump = 0.0;
            for chunk in ops.chunks(8) {
                for &(id, p) in chunk {
                    heap.push_or_increase(id, p + bump);
                }
                bump += 1e-3;
                black_box(heap.pop());
            }
            heap.len()
        });
    });
    group.bench_function("priority_queue_crate", |b| {
        b.iter(|| {
            let mut heap: priority_queue::PriorityQueue<u32, Ordered> =
                priority_queue::PriorityQueue::new();
            let mut bump = 0.0;
            for chunk in ops.chunks(8) {
                for &(id, p) in chunk {
                    heap.push_increase(id, Ordered(p + bump));
                }
                bump += 1e-3;
                black_box(heap.pop());
            }
            heap.len()
        });
    });
    group.finish();
}

/// Total order on finite priorities for the `priority-queue` crate.
#[derive(Clone, Copy)]
struct Ordered(f64);
impl PartialEq for Ordered {
    fn eq(&self, other: &Self) -> bool {
        self.cmp(other).is_eq()
    }
}
impl Eq for Ordered {}
impl PartialOrd for Ordered {
    fn partial_cmp(&self, other: &Self) -> Option<std::cmp::Ordering> {
        Some(self.cmp(other))
    }
}
impl Ord for Ordered {
    fn cmp(&self, other: &Self) -> std::cmp::Ordering {
        self.0.total_cmp(&other.0)
    }
}

fn bench_grid(c: &mut Criterion) {
    let grid = GridGraph::new(100, 100, 7);
    let theta = [1.0];
    let exact = exact::sparse(&grid, &theta, &ExactOptions::default()).expect("grid solves");
    let mut h = vec![f64::INFINITY; grid.num_nodes() as usize];
    for (i, s) in exact.states.iter().enumerate() {
        h[*s as usize] = exact.h_soft[i];
    }
    let mut params = SoftStarParams::new(1e-3);
    params.expected_features = false;
    let engine = params.clone().validate().expect("valid");
    params.refine_heuristic = false;
    let fixed = params.validate().expect("valid");
    let mut group = c.benchmark_group("grid");
    group.sample_size(10);
    for alpha in [0.0, 0.75, 1.0] {
        let guided = Guided {
            graph: &grid,
            heuristic: |s: &u32| alpha * h[*s as usize],
        };
        group.bench_function(format!("softstar_alpha_{alpha}"), |b| {
            b.iter(|| engine.run(&guided, &theta).expect("runs"));
        });
        group.bench_function(format!("fixed_heuristic_alpha_{alpha}"), |b| {
            b.iter(|| fixed.run(&guided, &theta).expect("runs"));
        });
    }
    let guided = Guided {
        graph: &grid,
        heuristic: |s: &u32| 0.75 * h[*s as usize],
    };
    group.bench_function("softstar_bidirectional_alpha_0.75", |b| {
        b.iter(|| engine.run_bidirectional(&guided, &theta).expect("runs"));
    });
    group.bench_function("exact_sparse", |b| {
        b.iter(|| exact::sparse(&grid, &theta, &ExactOptions::default()).expect("solves"));
    });
    group.finish();
}

fn bench_full(c: &mut Criterion) {
    let full = FullGraph::new(2000, 3);
    let theta = [1.0];
    let exact = exact::dense(&full, &theta, &ExactOptions::default()).expect("full graph solves");
    let mut h = vec![f64::INFINITY; 2000];
    for (i, s) in exact.states.iter().enumerate() {
        h[*s as usize] = exact.h_soft[i];
    }
    // The fixed-heuristic mode (what the synthetic experiment uses on full graphs), one pop at
    // a time (Algorithm 4 as printed) and batched, and the default explore-and-sweep mode.
    let mut params = SoftStarParams::new(1e-3);
    params.expected_features = false;
    let sweep = params.clone().validate().expect("valid");
    params.refine_heuristic = false;
    let fixed = params.clone().validate().expect("valid");
    params.batch_width = 0.0;
    let one_by_one = params.validate().expect("valid");
    let mut group = c.benchmark_group("full");
    group.sample_size(10);
    for alpha in [0.0, 0.75] {
        let guided = Guided {
            graph: &full,
            heuristic: |s: &u32| alpha * h[*s as usize],
        };
        group.bench_function(format!("fixed_heuristic_alpha_{alpha}"), |b| {
            b.iter(|| fixed.run(&guided, &theta).expect("runs"));
        });
        group.bench_function(format!("fixed_one_pop_at_a_time_alpha_{alpha}"), |b| {
            b.iter(|| one_by_one.run(&guided, &theta).expect("runs"));
        });
        group.bench_function(format!("softstar_alpha_{alpha}"), |b| {
            b.iter(|| sweep.run(&guided, &theta).expect("runs"));
        });
    }
    group.bench_function("exact_dense", |b| {
        b.iter(|| exact::dense(&full, &theta, &ExactOptions::default()).expect("solves"));
    });
    group.finish();
}

criterion_group!(benches, bench_queue, bench_grid, bench_full);
criterion_main!(benches);
