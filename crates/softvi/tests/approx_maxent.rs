//! Approximate `MaxEnt` IOC (Huang et al. 2015) against exact inference: exact when every
//! action is backed up, error shrinking with the number of sampled actions / outcomes,
//! reproducible from its seed, typed errors for divergent weights and bad input, and bounded
//! in time and memory on a 20,000-node full graph.

use std::time::Duration;

use ioc_core::exact::{self, ExactOptions};
use ioc_core::explicit::{ExplicitGraph, RandomGraphParams, random_graph};
use ioc_core::synthetic::FullGraph;
use ioc_core::{Guided, Inference, InferenceEngine};
use proptest::prelude::*;
use softvi::{ApproxMaxEnt, ApproxMaxEntParams, Error, SoftViParams, TabularMdp};

/// Backs every state of the random graphs (at most 5 actions) up exactly.
fn exhaustive(initial_value: f64, with_replacement: bool) -> ApproxMaxEnt {
    ApproxMaxEntParams {
        action_samples: 8,
        with_replacement,
        max_iterations: 100_000,
        tolerance: 1e-12,
        initial_value,
        expected_features: false,
        ..ApproxMaxEntParams::default()
    }
    .validate()
    .expect("valid parameters")
}

fn graph_params() -> impl Strategy<Value = (u64, RandomGraphParams)> {
    (
        any::<u64>(),
        2usize..=40,
        1usize..=4,
        1usize..=3,
        0.05f64..1.0,
        any::<bool>(),
    )
        .prop_map(
            |(seed, nodes, out_degree, num_features, margin, dead_ends)| {
                (
                    seed,
                    RandomGraphParams {
                        nodes,
                        out_degree,
                        num_features,
                        stochastic: false,
                        goals: 1,
                        dead_ends,
                        margin,
                    },
                )
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 48, ..ProptestConfig::default() })]

    /// (a) With every action sampled, approximate value iteration is soft value iteration:
    /// ln Z equals the exact path-distribution ln Z within 1e-6, and the run converges.
    /// (From an optimistic V_0 = 0, states that cannot reach a goal would drift to +inf
    /// forever, so graphs with dead ends start from V_0 = +inf.)
    #[test]
    fn exact_when_every_action_is_sampled(
        (seed, p) in graph_params(),
        pessimistic in any::<bool>(),
        with_replacement in any::<bool>(),
    ) {
        let graph = random_graph(seed, p);
        let theta = p.convergent_theta();
        let want = exact::dense(&graph, &theta, &ExactOptions::default()).unwrap();
        let v0 = if pessimistic || p.dead_ends { f64::INFINITY } else { 0.0 };
        let got = exhaustive(v0, with_replacement).run(&graph, &theta).unwrap();
        prop_assert!((got.log_partition - want.log_partition).abs() <= 1e-6,
            "ln Z {} vs exact {}", got.log_partition, want.log_partition);
        prop_assert!(got.converged);
        prop_assert!(got.bound == f64::INFINITY);
    }

    /// (a) On stochastic graphs (exact outcome expectations) it is causal-entropy soft VI.
    /// From `V_0 = 0` (from `+inf`, an action that may return to a state still at `+inf`
    /// could never become finite; see `initial_value`). Dead ends would make values drift
    /// from 0 forever, so those graphs are left out here.
    #[test]
    fn stochastic_graphs_match_soft_vi((seed, p) in graph_params()) {
        let p = RandomGraphParams { stochastic: true, dead_ends: false, ..p };
        let graph = random_graph(seed, p);
        let theta = p.convergent_theta();
        let (mdp, _) = TabularMdp::from_model(&graph, 10_000).unwrap();
        let want = SoftViParams::default().validate().unwrap().solve(&mdp, &theta).unwrap();
        let got = exhaustive(0.0, false).run(&graph, &theta).unwrap();
        prop_assert!((got.log_partition - want.log_partition).abs() <= 1e-6,
            "ln Z {} vs soft VI {}", got.log_partition, want.log_partition);
        prop_assert!(got.converged);
    }
}

/// (a) Expected features from 20,000 paths of the exact soft policy: within 3% of the exact
/// expectation (measured: at most 0.75% off).
#[test]
fn forward_paths_estimate_expected_features() {
    for seed in [1, 2, 3] {
        let p = RandomGraphParams {
            nodes: 25,
            out_degree: 3,
            num_features: 3,
            ..RandomGraphParams::default()
        };
        let graph = random_graph(seed, p);
        let theta = p.convergent_theta();
        let want = exact::dense(&graph, &theta, &ExactOptions::default()).unwrap();
        let engine = ApproxMaxEntParams {
            action_samples: 8,
            trajectories: 20_000,
            seed,
            ..ApproxMaxEntParams::default()
        }
        .validate()
        .unwrap();
        let got = engine.infer(&graph, &theta).unwrap();
        assert!((got.log_partition - want.log_partition).abs() <= 1e-6);
        let (got, want) = (
            got.expected_features.unwrap(),
            want.expected_features.unwrap(),
        );
        for (g, w) in got.iter().zip(&want) {
            assert!(
                (g - w).abs() <= 0.03 * w.abs(),
                "seed {seed}: feature {g} vs exact {w}"
            );
        }
    }
}

/// The heuristic is the initial value: with `h_hat = h_soft` the prior is already the fixed
/// point, with `0.75 h_soft` the trace starts at `-0.75 h_soft(start)`.
#[test]
fn heuristic_is_the_initial_value() {
    let graph = FullGraph::new(60, 2);
    let theta = [1.0];
    let want = exact::dense(&graph, &theta, &ExactOptions::default()).unwrap();
    for alpha in [1.0, 0.75] {
        let guided = Guided {
            graph: &graph,
            heuristic: |s: &u32| alpha * want.h_soft_of(s),
        };
        let got = ApproxMaxEntParams {
            action_samples: 60,
            max_iterations: 1,
            expected_features: false,
            ..ApproxMaxEntParams::default()
        }
        .validate()
        .unwrap()
        .infer(&guided, &theta)
        .unwrap();
        let first = got.trace[0].log_partition;
        assert!((first + alpha * want.h_soft_of(&graph.start)).abs() <= 1e-12);
        if alpha >= 1.0 {
            assert!((got.log_partition - want.log_partition).abs() <= 1e-9);
        }
    }
}

fn rms_error(
    graph: &FullGraph,
    want: f64,
    params: &ApproxMaxEntParams,
    seeds: std::ops::Range<u64>,
) -> f64 {
    let n = seeds.end - seeds.start;
    let total: f64 = seeds
        .map(|seed| {
            let engine = ApproxMaxEntParams {
                seed,
                ..params.clone()
            }
            .validate()
            .expect("valid parameters");
            let got = engine.infer(graph, &[1.0]).expect("convergent weights");
            (got.log_partition - want).powi(2)
        })
        .sum();
    (total / n as f64).sqrt()
}

/// (b) With fewer sampled actions than the 200 of each state, the RMS error of ln Z over six
/// seeds falls strictly as M grows through 4, 16, 64, 128, and at M = 128 it is below half
/// that at M = 4; for the paper's i.i.d. draws, for draws without replacement and for
/// goal-stratified draws. (Measured: 2.50, 1.61, 0.97, 0.66 without replacement; 2.14, 1.64,
/// 1.13, 0.81 i.i.d.; 0.141, 0.063, 0.032, 0.010 stratified. The unstratified errors stay large
/// because one action in 200, the goal's, carries about 45% of each state's mass.)
#[test]
fn error_shrinks_as_action_samples_grow() {
    let graph = FullGraph::new(200, 5);
    let want = exact::dense(&graph, &[1.0], &ExactOptions::default())
        .unwrap()
        .log_partition;
    for (with_replacement, stratify_goals) in [(false, false), (true, false), (false, true)] {
        let errors: Vec<f64> = [4, 16, 64, 128]
            .iter()
            .map(|&m| {
                let params = ApproxMaxEntParams {
                    action_samples: m,
                    with_replacement,
                    stratify_goals,
                    max_iterations: 20,
                    expected_features: false,
                    ..ApproxMaxEntParams::default()
                };
                rms_error(&graph, want, &params, 0..6)
            })
            .collect();
        let label = format!("replacement {with_replacement}, stratified {stratify_goals}");
        for w in errors.windows(2) {
            assert!(w[1] < w[0], "{label}: errors {errors:?} do not shrink");
        }
        assert!(errors[3] < 0.5 * errors[0], "{label}: errors {errors:?}");
    }
}

/// The Monte Carlo backup is unbiased for `Z`, not for `ln Z`: from the exact values (prior
/// `h_soft`), one sampled backup of the start gives `Z_hat` with `E[Z_hat] = Z`, and by
/// Jensen's inequality `E[ln Z_hat] < ln Z`. Means over 400 seeds, tolerances at least 4.5
/// standard errors: stratified `M = 16` (per-seed relative s.d. about 0.05) within 2%;
/// unstratified `M = 100` of 200, where the s.d. comes from the goal edge (45% of the mass)
/// being drawn or not: about 0.45 without replacement (within 12%) and 0.63 with (within 15%).
/// (Measured means 1.001, 1.017, 0.945.)
#[test]
fn one_backup_is_unbiased_for_the_partition_function() {
    let graph = FullGraph::new(200, 5);
    let exact = exact::dense(&graph, &[1.0], &ExactOptions::default()).unwrap();
    let guided = Guided {
        graph: &graph,
        heuristic: |s: &u32| exact.h_soft_of(s),
    };
    for (m, with_replacement, stratify_goals, tolerance) in [
        (16, false, true, 0.02),
        (100, false, false, 0.12),
        (100, true, false, 0.15),
    ] {
        let (mut ratio, mut log_error) = (0.0, 0.0);
        for seed in 0..400 {
            let got = ApproxMaxEntParams {
                action_samples: m,
                with_replacement,
                stratify_goals,
                max_iterations: 1,
                expected_features: false,
                seed,
                ..ApproxMaxEntParams::default()
            }
            .validate()
            .unwrap()
            .infer(&guided, &[1.0])
            .unwrap();
            ratio += (got.log_partition - exact.log_partition).exp() / 400.0;
            log_error += (got.log_partition - exact.log_partition) / 400.0;
        }
        let label = format!("M = {m}, replacement {with_replacement}, stratified {stratify_goals}");
        assert!(
            (ratio - 1.0).abs() <= tolerance,
            "{label}: E[Z_hat / Z] = {ratio}"
        );
        assert!(log_error < 0.0, "{label}: E[ln Z_hat - ln Z] = {log_error}");
    }
}

/// A state with one action whose ten outcomes lead to exits of different cost.
fn spread_graph() -> ExplicitGraph {
    let mut b = ExplicitGraph::builder(12, 1);
    let outcomes: Vec<(u32, f64)> = (1..=10).map(|i| (i, 0.1)).collect();
    b = b.action(0, &[1.0], &outcomes);
    for i in 1..=10u32 {
        b = b.edge(i, 11, &[0.4 * f64::from(i)]).edge(i, 0, &[2.5]);
    }
    b.build(0, &[11]).expect("a well-formed graph")
}

/// (b) Next-state sampling: the RMS error of ln Z over eight seeds falls strictly as the
/// outcome samples grow through 1, 3, 9 (measured 1.01, 0.49, 0.31), and exact expectations
/// give soft VI.
#[test]
fn error_shrinks_as_outcome_samples_grow() {
    let graph = spread_graph();
    let (mdp, _) = TabularMdp::from_model(&graph, 100).unwrap();
    let want = SoftViParams::default()
        .validate()
        .unwrap()
        .solve(&mdp, &[1.0])
        .unwrap()
        .log_partition;
    let run = |outcome_samples: Option<usize>, seed: u64| {
        ApproxMaxEntParams {
            outcome_samples,
            max_iterations: 200,
            expected_features: false,
            seed,
            ..ApproxMaxEntParams::default()
        }
        .validate()
        .unwrap()
        .infer(&graph, &[1.0])
        .unwrap()
        .log_partition
    };
    assert!((run(None, 0) - want).abs() <= 1e-6);
    let errors: Vec<f64> = [1, 3, 9]
        .iter()
        .map(|&k| {
            let total: f64 = (0..8).map(|seed| (run(Some(k), seed) - want).powi(2)).sum();
            (total / 8.0).sqrt()
        })
        .collect();
    for w in errors.windows(2) {
        assert!(w[1] < w[0], "errors {errors:?} do not shrink");
    }
}

/// (b) Forward paths by sampling-importance-resampling among `m` uniform candidates, under
/// exact values (prior `h_soft`, exact backups): the error of the expected cost falls strictly
/// as `m` grows through 2, 8, 32, and with every action a candidate it is within 3% (1,000
/// paths; measured errors 266, 64, 12, then 0.08 of 8.58).
#[test]
fn feature_error_shrinks_as_policy_samples_grow() {
    let graph = FullGraph::new(100, 5);
    let theta = [1.0];
    let exact = exact::dense(&graph, &theta, &ExactOptions::default()).unwrap();
    let want = exact.expected_features.clone().unwrap()[0];
    let guided = Guided {
        graph: &graph,
        heuristic: |s: &u32| exact.h_soft_of(s),
    };
    let error = |policy_samples: Option<usize>| {
        let got = ApproxMaxEntParams {
            action_samples: 100,
            policy_samples,
            max_iterations: 1,
            trajectories: 1_000,
            seed: 3,
            ..ApproxMaxEntParams::default()
        }
        .validate()
        .unwrap()
        .infer(&guided, &theta)
        .unwrap();
        (got.expected_features.unwrap()[0] - want).abs()
    };
    let errors: Vec<f64> = [Some(2), Some(8), Some(32)].map(error).to_vec();
    for w in errors.windows(2) {
        assert!(w[1] < w[0], "errors {errors:?} do not shrink");
    }
    assert!(error(None) <= 0.03 * want);
}

fn same_bits(a: &Inference<u32>, b: &Inference<u32>) -> bool {
    let bits = |x: &[f64]| x.iter().map(|v| v.to_bits()).collect::<Vec<_>>();
    a.log_partition.to_bits() == b.log_partition.to_bits()
        && bits(a.expected_features.as_deref().unwrap_or(&[]))
            == bits(b.expected_features.as_deref().unwrap_or(&[]))
        && a.trace.len() == b.trace.len()
        && a.trace.iter().zip(&b.trace).all(|(p, q)| {
            p.log_partition.to_bits() == q.log_partition.to_bits() && p.work == q.work
        })
        && (a.expanded, a.expansions) == (b.expanded, b.expansions)
}

/// (c) The same seed gives bit-identical results; another seed gives another estimate.
#[test]
fn same_seed_same_result() {
    let graph = FullGraph::new(200, 3);
    for states_per_iteration in [None, Some(50)] {
        let engine = |seed| {
            ApproxMaxEntParams {
                action_samples: 16,
                states_per_iteration,
                max_iterations: 15,
                trajectories: 64,
                seed,
                ..ApproxMaxEntParams::default()
            }
            .validate()
            .unwrap()
        };
        let a = engine(11).infer(&graph, &[1.0]).unwrap();
        let b = engine(11).infer(&graph, &[1.0]).unwrap();
        let c = engine(12).infer(&graph, &[1.0]).unwrap();
        assert!(same_bits(&a, &b));
        assert!(!same_bits(&a, &c));
        assert!(a.log_partition.to_bits() != c.log_partition.to_bits());
        assert!(!a.converged, "a sampled run never claims convergence");
    }
}

/// Uniform state draws (`states_per_iteration = Some(N)`) converge too when backups are
/// exact, but never claim convergence (no sweep certifies it).
#[test]
fn uniform_state_draws_converge_with_exact_backups() {
    let p = RandomGraphParams {
        nodes: 20,
        ..RandomGraphParams::default()
    };
    let graph = random_graph(4, p);
    let theta = p.convergent_theta();
    let want = exact::dense(&graph, &theta, &ExactOptions::default())
        .unwrap()
        .log_partition;
    let got = ApproxMaxEntParams {
        action_samples: 8,
        states_per_iteration: Some(10),
        max_iterations: 5_000,
        expected_features: false,
        ..ApproxMaxEntParams::default()
    }
    .validate()
    .unwrap()
    .infer(&graph, &theta)
    .unwrap();
    assert!((got.log_partition - want).abs() <= 1e-6);
    assert!(!got.converged);
}

/// (d) Divergent weights are a typed error, never NaN, with exact and with sampled backups.
#[test]
fn divergent_weights_are_an_error() {
    let p = RandomGraphParams {
        nodes: 15,
        ..RandomGraphParams::default()
    };
    let graph = random_graph(9, p);
    let mut theta = p.convergent_theta();
    theta[0] = -1.0; // every action pays back at least 1 - 2 = -1 nat: mass grows per step
    let engine = |m: usize| {
        ApproxMaxEntParams {
            action_samples: m,
            max_iterations: 1_000_000,
            divergence_limit: 1e3,
            ..ApproxMaxEntParams::default()
        }
        .validate()
        .unwrap()
    };
    assert!(matches!(
        engine(8).infer(&graph, &theta),
        Err(Error::Divergent { .. })
    ));
    assert!(matches!(
        engine(2).infer(&graph, &theta),
        Err(Error::Divergent { .. })
    ));
    let full = FullGraph::new(100, 1);
    assert!(matches!(
        engine(10).infer(&full, &[-1.0]),
        Err(Error::Divergent { .. })
    ));
}

#[test]
fn bad_input_is_a_typed_error() {
    let graph = FullGraph::new(10, 1);
    let engine = ApproxMaxEntParams::default().validate().unwrap();
    assert!(matches!(
        engine.infer(&graph, &[f64::NAN]),
        Err(Error::NonFinite { .. })
    ));
    assert!(matches!(
        engine.infer(&graph, &[1.0, 2.0]),
        Err(Error::InvalidParameter { name: "theta", .. })
    ));
    let nan_heuristic = Guided {
        graph: &graph,
        heuristic: |_: &u32| f64::NAN,
    };
    assert!(matches!(
        engine.infer(&nan_heuristic, &[1.0]),
        Err(Error::NonFinite { .. })
    ));
    let d = ApproxMaxEntParams::default;
    for bad in [
        ApproxMaxEntParams {
            action_samples: 0,
            ..d()
        },
        ApproxMaxEntParams {
            outcome_samples: Some(0),
            ..d()
        },
        ApproxMaxEntParams {
            states_per_iteration: Some(0),
            ..d()
        },
        ApproxMaxEntParams {
            max_iterations: 0,
            ..d()
        },
        ApproxMaxEntParams {
            max_states: 0,
            ..d()
        },
        ApproxMaxEntParams {
            tolerance: f64::NAN,
            ..d()
        },
        ApproxMaxEntParams {
            initial_value: f64::NEG_INFINITY,
            ..d()
        },
        ApproxMaxEntParams {
            trajectories: 0,
            ..d()
        },
        ApproxMaxEntParams {
            max_trajectory_steps: 0,
            ..d()
        },
        ApproxMaxEntParams {
            divergence_limit: -1.0,
            ..d()
        },
    ] {
        assert!(matches!(
            bad.validate(),
            Err(Error::InvalidParameter { .. })
        ));
    }
}

#[test]
fn dead_ends_and_truncation_are_typed_errors() {
    // 0 -> 1, and 1 has no actions: the goal 2 is unreachable.
    let dead = ExplicitGraph::builder(3, 1)
        .edge(0, 1, &[1.0])
        .build(0, &[2])
        .unwrap();
    let engine = ApproxMaxEntParams::default().validate().unwrap();
    assert!(matches!(
        engine.infer(&dead, &[1.0]),
        Err(Error::GoalUnreachable { .. })
    ));
    // 0 -> 1 -> 2 (goal): every path needs two steps.
    let chain = ExplicitGraph::builder(3, 1)
        .edge(0, 1, &[1.0])
        .edge(1, 2, &[1.0])
        .build(0, &[2])
        .unwrap();
    let short = ApproxMaxEntParams {
        max_trajectory_steps: 1,
        ..ApproxMaxEntParams::default()
    }
    .validate()
    .unwrap();
    assert!(matches!(
        short.infer(&chain, &[1.0]),
        Err(Error::Truncated { .. })
    ));
    let got = engine.infer(&chain, &[1.0]).unwrap();
    assert!((got.log_partition + 2.0).abs() <= 1e-12);
    assert!((got.expected_features.unwrap()[0] - 2.0).abs() <= 1e-12);
    assert!(got.converged);
}

/// A 20,000-node full graph (4e8 edges) under a 200 ms limit and a 3,000-state table: the
/// run returns in time with what it has, within its memory bound, and its trace is ordered.
#[test]
fn time_limit_and_state_cap_are_respected() {
    let graph = FullGraph::new(20_000, 1);
    let params = ApproxMaxEntParams {
        action_samples: 32,
        max_iterations: usize::MAX,
        time_limit: Some(Duration::from_millis(200)),
        max_states: 3_000,
        trajectories: 8,
        ..ApproxMaxEntParams::default()
    };
    // Paths under values this far from converged can take ~n steps of n evaluations each; the
    // limit may stop the forward pass before one ends: then the run is a TimeLimit error.
    match params.clone().validate().unwrap().infer(&graph, &[1.0]) {
        Ok(got) => assert!(got.expected_features.unwrap()[0].is_finite()),
        Err(e) => assert!(matches!(e, Error::TimeLimit { .. }), "{e}"),
    }
    let got = ApproxMaxEntParams {
        expected_features: false,
        ..params
    }
    .validate()
    .unwrap()
    .infer(&graph, &[1.0])
    .unwrap();
    assert!(!got.converged);
    assert!(got.seconds < 3.0, "took {} s", got.seconds);
    assert!(got.expanded <= 3_000);
    assert!(got.log_partition.is_finite());
    assert!(got.trace.len() >= 2);
    for w in got.trace.windows(2) {
        assert!(w[0].seconds <= w[1].seconds && w[0].work <= w[1].work);
        assert!(w[1].bound == f64::INFINITY);
    }
    let last = got.trace.last().unwrap();
    assert!(last.log_partition.to_bits() == got.log_partition.to_bits());
}
