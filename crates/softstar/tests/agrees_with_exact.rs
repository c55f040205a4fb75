//! SoftStar against exact inference on small random graphs with cycles (deterministic and
//! stochastic): `ln Z`, expected feature counts, the bound, beam search and bad input.

use ioc_core::exact::{self, ExactOptions, ExactSolution};
use ioc_core::explicit::{ExplicitGraph, RandomGraphParams, random_graph};
use ioc_core::{
    CostFromStartBound, CostToGoBound, Predecessors, StateSpace, Successors, Transition,
    TransitionFeatures,
};
use proptest::prelude::*;
use softstar::{Error, SoftStarParams};

/// An explicit graph guided by `alpha` times the exact soft values in both directions, with
/// the upper bound `h_soft + slack` on the cost-to-go (`slack = inf`: none); or, with
/// `COMPLETE`, the weight of the transitions straight into the goal as the upper bound, with
/// their features (the domain completions of `CostToGoBound::COMPLETIONS`).
struct Scaled<'a, const COMPLETE: bool = false> {
    graph: &'a ExplicitGraph,
    h: Vec<f64>,
    d: Vec<f64>,
    up: Vec<f64>,
}

impl<'a, const COMPLETE: bool> Scaled<'a, COMPLETE> {
    fn with_upper(
        graph: &'a ExplicitGraph,
        exact: &ExactSolution<u32>,
        alpha: f64,
        slack: f64,
    ) -> Self {
        let n = graph.num_nodes();
        let mut h = vec![f64::INFINITY; n];
        let mut d = vec![f64::INFINITY; n];
        let mut up = vec![f64::INFINITY; n];
        for (i, s) in exact.states.iter().enumerate() {
            // alpha * v is admissible for v >= 0; a negative soft value is kept as it is.
            let scale = |v: f64| if v > 0.0 { alpha * v } else { v };
            h[*s as usize] = scale(exact.h_soft[i]);
            d[*s as usize] = scale(exact.d_soft[i]);
            up[*s as usize] = exact.h_soft[i] + slack;
        }
        Self { graph, h, d, up }
    }
}

impl<const C: bool> Scaled<'_, C> {
    /// The transitions of `s` straight into the goal: `(ln weight, action)` each.
    fn completions(&self, s: u32, theta: &[f64]) -> Vec<(f64, u32)> {
        let mut out = Vec::new();
        self.graph.successors(&s, &mut out);
        let mut f = vec![0.0; self.graph.num_features()];
        out.iter()
            .filter(|tr| self.graph.is_goal(&tr.next))
            .map(|tr| {
                self.graph.features(&s, tr.action, &mut f);
                let cost: f64 = f.iter().zip(theta).map(|(a, b)| a * b).sum();
                (tr.log_prob - cost, tr.action)
            })
            .collect()
    }
}

impl<const C: bool> StateSpace for Scaled<'_, C> {
    type State = u32;
    fn start(&self) -> u32 {
        self.graph.start()
    }
    fn is_goal(&self, s: &u32) -> bool {
        self.graph.is_goal(s)
    }
}
impl<const C: bool> Successors for Scaled<'_, C> {
    fn successors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        self.graph.successors(s, out);
    }
}
impl<const C: bool> Predecessors for Scaled<'_, C> {
    fn goal(&self) -> u32 {
        self.graph.goal()
    }
    fn predecessors(&self, s: &u32, out: &mut Vec<Transition<u32>>) {
        self.graph.predecessors(s, out);
    }
}
impl<const C: bool> TransitionFeatures for Scaled<'_, C> {
    fn num_features(&self) -> usize {
        self.graph.num_features()
    }
    fn features(&self, s: &u32, a: u32, out: &mut [f64]) {
        self.graph.features(s, a, out);
    }
}
impl<const C: bool> CostToGoBound for Scaled<'_, C> {
    fn cost_to_go_bound(&self, s: &u32, _theta: &[f64]) -> f64 {
        self.h[*s as usize]
    }
    fn cost_to_go_upper_bound(&self, s: &u32, theta: &[f64]) -> f64 {
        if C {
            let weights: Vec<f64> = self.completions(*s, theta).iter().map(|c| c.0).collect();
            -ioc_core::numerics::log_sum_exp(&weights)
        } else {
            self.up[*s as usize]
        }
    }
    const COMPLETIONS: bool = C;
    fn completion_features(&self, s: &u32, theta: &[f64], out: &mut [f64]) {
        let completions = self.completions(*s, theta);
        let weights: Vec<f64> = completions.iter().map(|c| c.0).collect();
        let total = ioc_core::numerics::log_sum_exp(&weights);
        let mut f = vec![0.0; out.len()];
        for (w, a) in completions {
            self.graph.features(s, a, &mut f);
            for (o, v) in out.iter_mut().zip(&f) {
                *o += (w - total).exp() * v;
            }
        }
    }
}
impl<const C: bool> CostFromStartBound for Scaled<'_, C> {
    fn cost_from_start_bound(&self, s: &u32, _theta: &[f64]) -> f64 {
        self.d[*s as usize]
    }
}

fn params() -> impl Strategy<Value = (u64, RandomGraphParams, f64)> {
    (
        any::<u64>(),
        2usize..=200,
        1usize..=4,
        1usize..=4,
        any::<bool>(),
        0.05f64..1.0,
        0.0f64..=1.0,
    )
        .prop_map(
            |(seed, nodes, out_degree, num_features, stochastic, margin, alpha)| {
                let p = RandomGraphParams {
                    nodes,
                    out_degree,
                    num_features,
                    stochastic,
                    goals: 1,
                    dead_ends: false,
                    margin,
                };
                (seed, p, alpha)
            },
        )
}

/// Batch widths: one state per pop (Algorithm 4 as printed), the default, and full sweeps.
fn batch_width() -> impl Strategy<Value = f64> {
    prop_oneof![
        Just(0.0),
        Just(softstar::DEFAULT_BATCH_WIDTH),
        Just(f64::INFINITY)
    ]
}

/// Slack of the upper bound on the cost-to-go: none (`inf`), exact, or loose.
fn upper_slack() -> impl Strategy<Value = f64> {
    prop_oneof![Just(f64::INFINITY), Just(0.0), 0.0f64..3.0]
}

/// Greedy dive lengths: off, and on (see `SoftStarParams::dive_steps`).
fn dive() -> impl Strategy<Value = usize> {
    prop_oneof![Just(0usize), 1usize..400]
}

/// SoftStar at eps = 1e-9 with this batch width and dive, in both modes (explore-and-sweep,
/// fixed heuristic), named.
fn tight_modes(width: f64, dive: usize) -> [(&'static str, SoftStarParams); 2] {
    let mut sweeping = SoftStarParams::new(1e-9);
    sweeping.batch_width = width;
    sweeping.dive_steps = dive;
    let mut fixed = sweeping.clone();
    fixed.refine_heuristic = false;
    [("explore-and-sweep", sweeping), ("fixed heuristic", fixed)]
}

fn exact_of(graph: &ExplicitGraph, theta: &[f64]) -> ExactSolution<u32> {
    let options = ExactOptions {
        expected_features: true,
        ..ExactOptions::default()
    };
    exact::dense(graph, theta, &options).expect("convergent random graphs solve exactly")
}

fn assert_features_close(got: &[f64], want: &[f64]) -> Result<(), TestCaseError> {
    for (k, (g, w)) in got.iter().zip(want).enumerate() {
        prop_assert!(
            (g - w).abs() <= 1e-6 * w.abs().max(1.0),
            "feature {k}: {g} vs exact {w}"
        );
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    /// At eps = 1e-9 forward and bidirectional SoftStar match exact ln Z within 1e-6 and the
    /// expected feature counts within 1e-6 relative.
    #[test]
    fn tight_tolerance_matches_exact((seed, p, alpha) in params(), width in batch_width(), dive in dive(), slack in upper_slack()) {
        let graph = random_graph(seed, p);
        let theta = p.convergent_theta();
        let exact = exact_of(&graph, &theta);
        let guided = Scaled::<false>::with_upper(&graph, &exact, alpha, slack);
        for (mode, settings) in tight_modes(width, dive) {
            let engine = settings.validate().unwrap();
            for (name, out) in [("forward", engine.run(&guided, &theta)), ("bidirectional", engine.run_bidirectional(&guided, &theta))] {
                let out = out.unwrap();
                prop_assert!(out.converged, "{mode} {name} did not converge");
                prop_assert!((out.log_partition - exact.log_partition).abs() <= 1e-6,
                    "{mode} {name}: ln Z {} vs exact {}", out.log_partition, exact.log_partition);
                assert_features_close(out.expected_features.as_ref().unwrap(), exact.expected_features.as_ref().unwrap())?;
            }
        }
    }

    /// With the domain's completions (here: the transitions straight into the goal) serving
    /// the feature pass, converged runs still match exact `ln Z` and expected features, and
    /// runs cut short by a tiny budget report a lower bound with finite features.
    #[test]
    fn completions_match_exact((seed, p, alpha) in params(), width in batch_width(), dive in dive(), pops in 1u64..30) {
        let graph = random_graph(seed, p);
        let theta = p.convergent_theta();
        let exact = exact_of(&graph, &theta);
        let guided = Scaled::<true>::with_upper(&graph, &exact, alpha, f64::INFINITY);
        for (mode, settings) in tight_modes(width, dive) {
            let engine = settings.clone().validate().unwrap();
            for (name, out) in [("forward", engine.run(&guided, &theta)), ("bidirectional", engine.run_bidirectional(&guided, &theta))] {
                let out = out.unwrap();
                prop_assert!(out.converged, "{mode} {name} did not converge");
                prop_assert!((out.log_partition - exact.log_partition).abs() <= 1e-6,
                    "{mode} {name}: ln Z {} vs exact {}", out.log_partition, exact.log_partition);
                assert_features_close(out.expected_features.as_ref().unwrap(), exact.expected_features.as_ref().unwrap())?;
            }
            let mut short = settings;
            short.max_pops = Some(pops);
            short.dive_steps = 0;
            if let Ok(out) = short.validate().unwrap().run(&guided, &theta) {
                prop_assert!(out.log_partition <= exact.log_partition + 1e-9);
                if out.log_partition.is_finite() {
                    prop_assert!(out.expected_features.unwrap().iter().all(|v| v.is_finite()));
                }
            }
        }
    }

    /// At any tolerance the reported bound covers the true error, the estimate is a lower
    /// bound, and a converged run is within eps; beam search never claims a bound it lacks.
    #[test]
    fn bound_covers_true_error((seed, p, alpha) in params(), eps in 1e-6f64..2.0, beam in 1usize..20, width in batch_width(), dive in dive(), slack in upper_slack()) {
        let graph = random_graph(seed, p);
        let theta = p.convergent_theta();
        let exact = exact_of(&graph, &theta);
        let guided = Scaled::<false>::with_upper(&graph, &exact, alpha, slack);
        let mut settings = SoftStarParams::new(eps);
        settings.expected_features = false;
        settings.batch_width = width;
        settings.dive_steps = dive;
        let engine = settings.clone().validate().unwrap();
        let unguided = settings.clone().unguided().validate().unwrap();
        let mut fixed = settings.clone();
        fixed.refine_heuristic = false;
        let fixed = fixed.validate().unwrap();
        let runs = [
            engine.run(&guided, &theta).unwrap(),
            fixed.run(&guided, &theta).unwrap(),
            engine.run_bidirectional(&guided, &theta).unwrap(),
            fixed.run_bidirectional(&guided, &theta).unwrap(),
            unguided.run(&guided, &theta).unwrap(),
        ];
        for out in &runs {
            let err = exact.log_partition - out.log_partition;
            prop_assert!(err >= -1e-9, "estimate {} above exact {}", out.log_partition, exact.log_partition);
            prop_assert!(out.bound + 1e-9 >= err, "bound {} < true error {err}", out.bound);
            if out.converged { prop_assert!(err <= eps + 1e-9); }
            for point in &out.trace {
                let e = exact.log_partition - point.log_partition;
                prop_assert!(point.bound + 1e-9 >= e, "trace bound {} < error {e}", point.bound);
            }
        }
        match settings.beam(beam).validate().unwrap().run(&guided, &theta) {
            Ok(beamed) => {
                let err = exact.log_partition - beamed.log_partition;
                prop_assert!(beamed.bound + 1e-9 >= err, "beam bound {} < true error {err}", beamed.bound);
                if beamed.converged { prop_assert!(err <= eps + 1e-9); }
            }
            // Beam search may lose every goal path; it must say so rather than guess.
            Err(Error::BeamLostGoal { .. }) => {}
            Err(other) => prop_assert!(false, "beam search failed: {other}"),
        }
    }
}

/// A dive gives a complete path, and so a finite lower bound and expected features, within a
/// pop budget that best-first order spends elsewhere: under the zero heuristic a two-wide
/// ladder 40 steps deep is explored level by level (80 pops to the goal); the dive goes
/// straight down.
#[test]
fn dive_reaches_the_goal_within_a_small_budget() {
    let depth = 40u32;
    let node = |k: u32, side: u32| 1 + 2 * (k - 1) + side;
    let goal = node(depth, 0);
    let mut b = ExplicitGraph::builder(goal as usize + 1, 1)
        .edge(0, node(1, 0), &[1.0])
        .edge(0, node(1, 1), &[1.0]);
    for k in 1..depth - 1 {
        for (from, to) in [(0, 0), (0, 1), (1, 0), (1, 1)] {
            b = b.edge(node(k, from), node(k + 1, to), &[1.0]);
        }
    }
    b = b
        .edge(node(depth - 1, 0), goal, &[1.0])
        .edge(node(depth - 1, 1), goal, &[1.0]);
    let graph = b.build(0, &[goal]).unwrap();
    let theta = [1.0];
    let exact = exact_of(&graph, &theta);
    let mut settings = SoftStarParams::new(1e-9).unguided();
    settings.max_pops = Some(u64::from(depth) + 5);
    let without = settings.clone().validate().unwrap().run(&graph, &theta);
    assert!(
        without
            .as_ref()
            .map_or(true, |out| out.log_partition == f64::NEG_INFINITY),
        "best-first order was expected to miss the goal: {without:?}"
    );
    settings.dive_steps = 100;
    let with = settings.validate().unwrap().run(&graph, &theta).unwrap();
    let err = exact.log_partition - with.log_partition;
    assert!(
        with.log_partition.is_finite() && err >= -1e-9,
        "{} vs exact {}",
        with.log_partition,
        exact.log_partition
    );
    assert!(
        with.bound + 1e-9 >= err,
        "bound {} < true error {err}",
        with.bound
    );
    // Every complete path has 40 steps, so the expected count is exact however few were found.
    let features = with.expected_features.unwrap();
    assert!(
        (features[0] - f64::from(depth)).abs() < 1e-9,
        "{features:?}"
    );
}

#[test]
fn divergent_graph_is_an_error_not_nan() {
    // A self-loop with negative cost: every extra lap multiplies the mass by e^{1}.
    let graph = ExplicitGraph::builder(2, 1)
        .edge(0, 0, &[-1.0])
        .edge(0, 1, &[1.0])
        .build(0, &[1])
        .unwrap();
    let engine = SoftStarParams::new(1e-6).unguided().validate().unwrap();
    for engine in [engine.clone(), {
        let mut fixed = SoftStarParams::new(1e-6).unguided();
        fixed.refine_heuristic = false;
        fixed.validate().unwrap()
    }] {
        match engine.run(&graph, &[1.0]) {
            // With bound refresh the lower bound overtakes the (necessarily inadmissible) upper one.
            Err(Error::Divergent { .. } | Error::BoundsCrossed { .. }) => {}
            other => panic!("expected Divergent or BoundsCrossed, got {other:?}"),
        }
    }
}

#[test]
fn unreachable_goal_is_an_error() {
    let graph = ExplicitGraph::builder(3, 1)
        .edge(0, 1, &[1.0])
        .edge(1, 0, &[1.0])
        .build(0, &[2])
        .unwrap();
    let engine = SoftStarParams::new(1e-6).unguided().validate().unwrap();
    match engine.run(&graph, &[1.0]) {
        Err(Error::GoalUnreachable { start }) => assert_eq!(start, "0"),
        other => panic!("expected GoalUnreachable, got {other:?}"),
    }
}

#[test]
fn bad_parameters_and_theta_are_typed_errors() {
    assert!(matches!(
        SoftStarParams::new(0.0).validate(),
        Err(Error::InvalidParameter {
            name: "epsilon",
            ..
        })
    ));
    assert!(matches!(
        SoftStarParams::new(f64::NAN).validate(),
        Err(Error::InvalidParameter { .. })
    ));
    assert!(matches!(
        SoftStarParams::new(1e-3).beam(0).validate(),
        Err(Error::InvalidParameter {
            name: "beam_width",
            ..
        })
    ));
    let graph = ExplicitGraph::builder(2, 1)
        .edge(0, 1, &[1.0])
        .build(0, &[1])
        .unwrap();
    let engine = SoftStarParams::new(1e-3).validate().unwrap();
    assert!(matches!(
        engine.run(&graph, &[f64::NAN]),
        Err(Error::NonFinite { .. })
    ));
}

/// A dense graph large enough for the engine's parallel paths (two-thread expansion of a batch,
/// two-thread dense accumulation): both modes, forward and bidirectional, still match exact
/// inference, expected features included.
#[test]
fn dense_graph_parallel_paths_match_exact() {
    let graph = ioc_core::synthetic::FullGraph::new(1100, 3);
    let theta = [1.0];
    let exact = exact::dense(
        &graph,
        &theta,
        &ExactOptions {
            expected_features: true,
            ..ExactOptions::default()
        },
    )
    .unwrap();
    let mut sweeping = SoftStarParams::new(1e-9);
    sweeping.guided = false; // h_hat = 0 is admissible here: every row sums to at most 1
    let mut fixed = sweeping.clone();
    fixed.refine_heuristic = false;
    for settings in [sweeping, fixed] {
        let engine = settings.validate().unwrap();
        for out in [
            engine.run(&graph, &theta).unwrap(),
            engine.run_bidirectional(&graph, &theta).unwrap(),
        ] {
            assert!(out.converged);
            assert!((out.log_partition - exact.log_partition).abs() <= 1e-6);
            let (got, want) = (
                out.expected_features.unwrap()[0],
                exact.expected_features.as_ref().unwrap()[0],
            );
            assert!((got - want).abs() <= 1e-6 * want.abs(), "{got} vs {want}");
        }
    }
}

/// One pop from the start of a star: the explored paths are the start's own edge into the goal
/// and, through each unexpanded leaf, that leaf's completion (its edge into the goal). `ln Z`
/// and the expected features must be those of exactly these paths, computed by hand.
#[test]
fn completions_of_unexpanded_states_count_as_paths() {
    // 0 -> goal (cost 3); 0 -> leaf k (cost k, feature 0); leaf k -> goal (feature 1, cost 1);
    // leaf k -> 0 (cost 1, feature 0): a cycle the completion does not take.
    let (leaves, goal) = (3u32, 4u32);
    let mut b = ExplicitGraph::builder(5, 2).edge(0, goal, &[3.0, 0.0]);
    for k in 1..=leaves {
        b = b
            .edge(0, k, &[f64::from(k), 0.0])
            .edge(k, goal, &[0.0, 1.0])
            .edge(k, 0, &[1.0, 0.0]);
    }
    let graph = b.build(0, &[goal]).unwrap();
    let theta = [1.0, 1.0];
    let exact = exact_of(&graph, &theta);
    let guided = Scaled::<true>::with_upper(&graph, &exact, 0.0, f64::INFINITY);
    // alpha = 0: h_hat = 0 (admissible: every state's paths weigh less than 1).
    let mut settings = SoftStarParams::new(1e-12);
    settings.max_pops = Some(1);
    settings.refine_heuristic = false;
    let out = settings.validate().unwrap().run(&guided, &theta).unwrap();
    // Paths: 0 -> goal (weight e^-3, features [3, 0]); 0 -> k -> goal (e^{-k-1}, [k, 1]).
    let mut z = (-3.0f64).exp();
    let mut f = [3.0 * (-3.0f64).exp(), 0.0];
    for k in 1..=leaves {
        let w = (-f64::from(k) - 1.0).exp();
        z += w;
        f[0] += f64::from(k) * w;
        f[1] += w;
    }
    assert!(
        (out.log_partition - z.ln()).abs() < 1e-12,
        "{} vs {}",
        out.log_partition,
        z.ln()
    );
    let got = out.expected_features.unwrap();
    for k in 0..2 {
        assert!(
            (got[k] - f[k] / z).abs() < 1e-12,
            "feature {k}: {} vs {}",
            got[k],
            f[k] / z
        );
    }
    assert!(out.log_partition < exact.log_partition);
}
