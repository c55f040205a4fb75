//! Tests of the exact methods: against brute-force path enumeration, against each other, against
//! finite differences, and on the error cases.

use proptest::prelude::*;

use super::*;
use crate::explicit::{ExplicitGraph, RandomGraphParams, random_graph};
use crate::graph::StateSpace;

type Solver = fn(&ExplicitGraph, &[f64], &ExactOptions) -> Result<ExactSolution<u32>>;
const METHODS: [(&str, Solver); 2] = [
    ("dense", dense::<ExplicitGraph>),
    ("sparse", sparse::<ExplicitGraph>),
];

/// Within `tol` relative; equal infinities are close, an infinity is close to nothing else
/// (a relative test alone would call `inf` close to anything: it hid a dense-solver bug).
#[allow(clippy::float_cmp)] // exact equality makes equal infinities close
fn close(a: f64, b: f64, tol: f64) -> bool {
    a == b
        || (a.is_finite() && b.is_finite() && (a - b).abs() <= tol * (1.0 + a.abs().max(b.abs())))
}

/// All paths from `s` to a goal of a DAG: (total mass, mass-weighted feature sums).
fn paths_down(g: &ExplicitGraph, theta: &[f64], s: u32, k: usize) -> (f64, Vec<f64>) {
    if g.is_goal(&s) {
        return (1.0, vec![0.0; k]);
    }
    let mut out = Vec::new();
    g.successors(&s, &mut out);
    let mut mass = 0.0;
    let mut feats = vec![0.0; k];
    let mut f = vec![0.0; k];
    for tr in out {
        let w = (-g.cost(&s, tr.action, theta) + tr.log_prob).exp();
        let (m, fs) = paths_down(g, theta, tr.next, k);
        g.features(&s, tr.action, &mut f);
        mass += w * m;
        for i in 0..k {
            feats[i] += w * (fs[i] + m * f[i]);
        }
    }
    (mass, feats)
}

/// Adds the weight of every path of a DAG from `s` (reached with `weight`) to `y` of its end.
fn paths_up(g: &ExplicitGraph, theta: &[f64], s: u32, weight: f64, y: &mut [f64]) {
    y[s as usize] += weight;
    if g.is_goal(&s) {
        return;
    }
    let mut out = Vec::new();
    g.successors(&s, &mut out);
    for tr in out {
        let w = (-g.cost(&s, tr.action, theta) + tr.log_prob).exp();
        paths_up(g, theta, tr.next, weight * w, y);
    }
}

/// Brute force on a DAG: `(log Z, h_soft, d_soft, E[f])` by enumerating every path.
fn brute_force(g: &ExplicitGraph, theta: &[f64]) -> (f64, Vec<f64>, Vec<f64>, Vec<f64>) {
    let n = g.num_nodes();
    let k = g.num_features();
    let (z, feats) = paths_down(g, theta, g.start(), k);
    let h: Vec<f64> = (0..n as u32)
        .map(|s| -paths_down(g, theta, s, k).0.ln())
        .collect();
    let mut y = vec![0.0; n];
    paths_up(g, theta, g.start(), 1.0, &mut y);
    let d: Vec<f64> = y.iter().map(|m| -m.ln()).collect();
    (z.ln(), h, d, feats.iter().map(|f| f / z).collect())
}

/// A small DAG with a stochastic action, a negative-cost edge, a dead end and two goals.
fn small_dag() -> ExplicitGraph {
    ExplicitGraph::builder(7, 2)
        .edge(0, 1, &[1.0, 0.0])
        .edge(0, 2, &[0.5, 1.0])
        .action(1, &[0.2, 0.3], &[(3, 0.3), (4, 0.7)])
        .edge(1, 3, &[1.0, 1.0])
        .edge(2, 3, &[0.0, -1.0])
        .edge(2, 6, &[0.1, 0.1])
        .edge(3, 4, &[0.3, 0.3])
        .edge(3, 5, &[2.0, 0.0])
        .build(0, &[4, 5])
        .expect("valid")
}

#[test]
fn matches_brute_force_on_a_dag() -> Result<()> {
    let g = small_dag();
    let theta = [0.7, 0.4];
    let (log_z, h, d, ef) = brute_force(&g, &theta);
    for (name, solve) in METHODS {
        let sol = solve(&g, &theta, &ExactOptions::default())?;
        assert!(
            close(sol.log_partition, log_z, 1e-12),
            "{name}: {} vs {log_z}",
            sol.log_partition
        );
        // Node 6 is a dead end: not relevant.
        assert_eq!(sol.states.len(), 6, "{name}");
        assert_eq!(sol.index_of(&6), None);
        assert!(sol.h_soft_of(&6).is_infinite());
        for s in 0..6u32 {
            let i = sol.index_of(&s).expect("relevant");
            assert!(
                close(sol.h_soft[i], h[s as usize], 1e-12),
                "{name}: h({s}) {} vs {}",
                sol.h_soft[i],
                h[s as usize]
            );
            assert!(
                close(sol.d_soft[i], d[s as usize], 1e-12),
                "{name}: d({s}) {} vs {}",
                sol.d_soft[i],
                d[s as usize]
            );
        }
        let got = sol.expected_features.clone().expect("requested");
        for (a, b) in got.iter().zip(&ef) {
            assert!(close(*a, *b, 1e-12), "{name}: E[f] {got:?} vs {ef:?}");
        }
        // Two goals: Z is the sum of the goals' forward masses.
        let z_goals = (-sol.d_soft_of(&4)).exp() + (-sol.d_soft_of(&5)).exp();
        assert!(close(z_goals.ln(), log_z, 1e-12));
        assert!(
            sol.spectral_radius.abs() < 1e-6,
            "{name}: a DAG has spectral radius 0, got {}",
            sol.spectral_radius
        );
        assert_eq!(sol.transitions(), 9);
    }
    Ok(())
}

#[test]
fn single_cycle_closed_form() -> Result<()> {
    // 0 -> 0 (self-loop, weight a), 0 -> 1 goal (weight b): Z = b / (1 - a).
    let g = ExplicitGraph::builder(2, 1)
        .edge(0, 0, &[1.0])
        .edge(0, 1, &[2.0])
        .build(0, &[1])?;
    let theta = [0.5];
    let (a, b) = ((-0.5f64).exp(), (-1.0f64).exp());
    for (name, solve) in METHODS {
        let sol = solve(&g, &theta, &ExactOptions::default())?;
        assert!(
            close(sol.log_partition, (b / (1.0 - a)).ln(), 1e-11),
            "{name}"
        );
        assert!(
            close(sol.d_soft[0], -(1.0 / (1.0 - a)).ln(), 1e-11),
            "{name}"
        );
        assert!(
            close(sol.spectral_radius, a, 1e-8),
            "{name}: {}",
            sol.spectral_radius
        );
        // E[f] = E[#loops] * 1 + 1 * 2, E[#loops] = a / (1 - a).
        let ef = sol.expected_features.expect("requested")[0];
        assert!(close(ef, a / (1.0 - a) + 2.0, 1e-11), "{name}: {ef}");
    }
    Ok(())
}

fn assert_agree(g: &ExplicitGraph, theta: &[f64]) -> std::result::Result<(), TestCaseError> {
    let options = ExactOptions::default();
    let a = dense(g, theta, &options).map_err(|e| TestCaseError::fail(format!("dense: {e}")))?;
    let b = sparse(g, theta, &options).map_err(|e| TestCaseError::fail(format!("sparse: {e}")))?;
    prop_assert!(
        close(a.log_partition, b.log_partition, 1e-9),
        "log Z {} vs {}",
        a.log_partition,
        b.log_partition
    );
    prop_assert_eq!(&a.states, &b.states);
    for i in 0..a.states.len() {
        prop_assert!(
            close(a.h_soft[i], b.h_soft[i], 1e-9),
            "h({}) {} vs {}",
            a.states[i],
            a.h_soft[i],
            b.h_soft[i]
        );
        prop_assert!(
            close(a.d_soft[i], b.d_soft[i], 1e-9),
            "d({}) {} vs {}",
            a.states[i],
            a.d_soft[i],
            b.d_soft[i]
        );
        prop_assert!(a.h_soft[i].is_finite() && a.d_soft[i].is_finite());
    }
    let (ea, eb) = (
        a.expected_features.expect("requested"),
        b.expected_features.expect("requested"),
    );
    for (x, y) in ea.iter().zip(&eb) {
        prop_assert!(close(*x, *y, 1e-9), "E[f] {:?} vs {:?}", ea, eb);
    }
    // Both spectral radii are power-iteration estimates that stop once they certify
    // convergence (< 1), so they need not agree to many digits; what both must do is certify.
    prop_assert!(a.spectral_radius < 1.0 && b.spectral_radius < 1.0);
    Ok(())
}

fn params_strategy() -> impl Strategy<Value = RandomGraphParams> {
    (
        2usize..=200,
        0usize..=6,
        1usize..=4,
        any::<bool>(),
        1usize..=3,
        any::<bool>(),
        0.05f64..1.0,
    )
        .prop_map(
            |(nodes, out_degree, num_features, stochastic, goals, dead_ends, margin)| {
                RandomGraphParams {
                    nodes,
                    out_degree,
                    num_features,
                    stochastic,
                    goals,
                    dead_ends,
                    margin,
                }
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 96, ..ProptestConfig::default() })]

    #[test]
    fn dense_and_sparse_agree(seed in any::<u64>(), params in params_strategy()) {
        let g = random_graph(seed, params);
        assert_agree(&g, &params.convergent_theta())?;
    }

    #[test]
    fn gradient_is_minus_expected_features(seed in any::<u64>(), params in params_strategy()) {
        let g = random_graph(seed, params);
        let theta = params.convergent_theta();
        let options = ExactOptions::default();
        let sol = sparse(&g, &theta, &options).map_err(|e| TestCaseError::fail(e.to_string()))?;
        let ef = sol.expected_features.expect("requested");
        let step = 1e-5;
        for k in 0..theta.len() {
            let mut plus = theta.clone();
            plus[k] += step;
            let mut minus = theta.clone();
            minus[k] -= step;
            let lp = sparse(&g, &plus, &options).map_err(|e| TestCaseError::fail(e.to_string()))?.log_partition;
            let lm = sparse(&g, &minus, &options).map_err(|e| TestCaseError::fail(e.to_string()))?.log_partition;
            let fd = (lp - lm) / (2.0 * step);
            prop_assert!((fd + ef[k]).abs() <= 1e-6 * (1.0 + ef[k].abs()), "k={}: d logZ = {}, E[f] = {}", k, fd, ef[k]);
        }
    }

    #[test]
    fn scaled_theta_either_converges_or_reports_divergence(seed in any::<u64>(), params in params_strategy(), scale in 0.0f64..1.5) {
        // Shrinking theta towards 0 eventually makes graphs with cycles diverge; whatever
        // happens, no NaN escapes and both methods agree on the outcome.
        let g = random_graph(seed, params);
        let theta: Vec<f64> = params.convergent_theta().iter().map(|t| t * scale).collect();
        let options = ExactOptions { max_iterations: 20_000, ..ExactOptions::default() };
        let a = dense(&g, &theta, &options);
        let b = sparse(&g, &theta, &options);
        match (&a, &b) {
            (Ok(a), Ok(b)) => {
                prop_assert!(a.log_partition.is_finite() && a.spectral_radius < 1.0);
                prop_assert!(close(a.log_partition, b.log_partition, 1e-6), "{} vs {}", a.log_partition, b.log_partition);
            }
            (Err(Error::Divergent { spectral_radius: r1, .. }), Err(Error::Divergent { spectral_radius: r2, .. })) => {
                prop_assert!(*r1 >= 1.0 && *r2 >= 1.0);
            }
            // Within rounding of rho = 1 the methods may disagree; the iteration may also run out.
            (_, Err(Error::NotConverged { .. })) => {}
            (Ok(s), Err(Error::Divergent { .. })) | (Err(Error::Divergent { .. }), Ok(s)) => {
                prop_assert!(s.spectral_radius > 0.999, "disagreement far from rho = 1: {}", s.spectral_radius);
            }
            (a, b) => prop_assert!(false, "unexpected outcomes {:?} / {:?}", a.as_ref().err(), b.as_ref().err()),
        }
    }
}

#[test]
fn divergent_graphs_are_reported() {
    // A self-loop with negative cost before the goal.
    let self_loop = ExplicitGraph::builder(3, 1)
        .edge(0, 1, &[1.0])
        .edge(1, 1, &[-0.1])
        .edge(1, 2, &[1.0])
        .build(0, &[2])
        .expect("valid");
    // Large out-degree with zero costs.
    let mut b = ExplicitGraph::builder(10, 1);
    for s in 0..9 {
        for t in 0..10 {
            b = b.edge(s, t, &[0.0]);
        }
    }
    let full = b.build(0, &[9]).expect("valid");
    for (graph, theta) in [(&self_loop, [1.0]), (&full, [1.0])] {
        for (name, solve) in METHODS {
            match solve(graph, &theta, &ExactOptions::default()) {
                Err(Error::Divergent {
                    spectral_radius,
                    detail,
                }) => {
                    assert!(
                        spectral_radius >= 1.0 && !spectral_radius.is_nan(),
                        "{name}: {spectral_radius} ({detail})"
                    );
                }
                other => panic!("{name}: expected Divergent, got {other:?}"),
            }
        }
    }
}

#[test]
fn divergent_trap_that_cannot_reach_the_goal_is_harmless() -> Result<()> {
    // 0 -> 1 (goal), 0 -> 2, and 2 <-> 3 a cycle of weight e^{+2} that never reaches the goal.
    let g = ExplicitGraph::builder(4, 1)
        .edge(0, 1, &[1.0])
        .edge(0, 2, &[1.0])
        .edge(2, 3, &[-1.0])
        .edge(3, 2, &[-1.0])
        .build(0, &[1])?;
    for (name, solve) in METHODS {
        let sol = solve(&g, &[1.0], &ExactOptions::default())?;
        assert!(close(sol.log_partition, -1.0, 1e-14), "{name}");
        assert_eq!(sol.states, vec![0, 1], "{name}");
    }
    Ok(())
}

#[test]
fn unreachable_goal_and_trivial_start() -> Result<()> {
    let g = ExplicitGraph::builder(3, 1)
        .edge(0, 1, &[1.0])
        .edge(1, 0, &[1.0])
        .build(0, &[2])?;
    let g_start_goal = ExplicitGraph::builder(2, 1)
        .edge(1, 0, &[1.0])
        .build(0, &[0])?;
    for (name, solve) in METHODS {
        assert!(
            matches!(
                solve(&g, &[1.0], &ExactOptions::default()),
                Err(Error::GoalUnreachable { .. })
            ),
            "{name}"
        );
        let sol = solve(&g_start_goal, &[1.0], &ExactOptions::default())?;
        assert!(
            sol.log_partition.abs() < f64::EPSILON && sol.states == vec![0],
            "{name}"
        );
        assert_eq!(sol.expected_features, Some(vec![0.0]));
    }
    Ok(())
}

#[test]
fn parameter_and_size_errors() {
    let g = random_graph(1, RandomGraphParams::default());
    let theta = RandomGraphParams::default().convergent_theta();
    for (name, solve) in METHODS {
        assert!(matches!(
            solve(&g, &[1.0], &ExactOptions::default()),
            Err(Error::InvalidParameter { name: "theta", .. })
        ));
        let bad = vec![f64::NAN; theta.len()];
        assert!(
            matches!(
                solve(&g, &bad, &ExactOptions::default()),
                Err(Error::InvalidParameter { .. })
            ),
            "{name}"
        );
        let small = ExactOptions {
            max_states: 5,
            ..ExactOptions::default()
        };
        assert!(
            matches!(solve(&g, &theta, &small), Err(Error::TooLarge { limit: 5 })),
            "{name}"
        );
        let bad_tol = ExactOptions {
            tolerance: 0.0,
            ..ExactOptions::default()
        };
        assert!(matches!(
            solve(&g, &theta, &bad_tol),
            Err(Error::InvalidParameter {
                name: "tolerance",
                ..
            })
        ));
    }
    // Overflowing costs are reported, not propagated.
    let huge = ExplicitGraph::builder(2, 1)
        .edge(0, 1, &[1e300])
        .build(0, &[1])
        .expect("valid");
    for (name, solve) in METHODS {
        assert!(
            matches!(
                solve(&huge, &[1e300], &ExactOptions::default()),
                Err(Error::NonFinite { .. })
            ),
            "{name}"
        );
    }
}

#[test]
fn sparse_reports_not_converged() {
    let params = RandomGraphParams {
        nodes: 50,
        out_degree: 5,
        margin: 0.01,
        ..RandomGraphParams::default()
    };
    let g = random_graph(3, params);
    let options = ExactOptions {
        max_iterations: 1,
        ..ExactOptions::default()
    };
    assert!(matches!(
        sparse(&g, &params.convergent_theta(), &options),
        Err(Error::NotConverged { .. })
    ));
}

/// A ladder of `steps` rungs: two parallel edges per step, plus a back edge on every rung.
fn ladder(steps: u32, cost: f64, back: bool) -> ExplicitGraph {
    let mut b = ExplicitGraph::builder(steps as usize + 1, 1);
    for s in 0..steps {
        b = b.edge(s, s + 1, &[cost]).edge(s, s + 1, &[cost]);
        if back && s > 0 {
            b = b.edge(s, s - 1, &[cost + 3.0]);
        }
    }
    b.build(0, &[steps]).expect("valid")
}

#[test]
fn huge_soft_values_do_not_underflow() -> Result<()> {
    // log Z = steps * (ln 2 - cost): e^{-3000} and e^{+1000} masses both leave the f64 range.
    for (cost, steps) in [(5.0, 800u32), (0.0, 1500)] {
        let g = ladder(steps, cost, false);
        let expected = f64::from(steps) * (2f64.ln() - cost);
        for (name, solve) in METHODS {
            let sol = match solve(&g, &[1.0], &ExactOptions::default()) {
                // The dense method scales by hard distances only: an entropy of 1040 nats
                // (log Z above minus the hard distance) is beyond its range, and it says so.
                Err(Error::NonFinite { what }) if name == "dense" && cost == 0.0 => {
                    assert!(what.contains("exact::sparse"), "{what}");
                    continue;
                }
                other => other?,
            };
            assert!(
                close(sol.log_partition, expected, 1e-12),
                "{name}: {} vs {expected}",
                sol.log_partition
            );
            let ef = sol.expected_features.expect("requested")[0];
            assert!(close(ef, f64::from(steps) * cost, 1e-9), "{name}: {ef}");
            assert!(sol.h_soft.iter().chain(&sol.d_soft).all(|v| v.is_finite()));
        }
    }
    // With back edges (cycles everywhere) the two methods still agree.
    let g = ladder(600, 4.0, true);
    let a = dense(&g, &[1.0], &ExactOptions::default())?;
    let b = sparse(&g, &[1.0], &ExactOptions::default())?;
    assert!(
        close(a.log_partition, b.log_partition, 1e-10),
        "{} vs {}",
        a.log_partition,
        b.log_partition
    );
    assert!(a.log_partition < -1000.0);
    Ok(())
}

#[test]
fn engine_returns_an_inference() -> std::result::Result<(), Box<dyn std::error::Error>> {
    let g = small_dag();
    let theta = [0.7, 0.4];
    for engine in [ExactEngine::dense(), ExactEngine::sparse()] {
        let engine = ExactEngine {
            options: ExactOptions {
                expected_features: false,
                ..engine.options
            },
            ..engine
        };
        let inf = engine.infer(&g, &theta)?;
        assert!(inf.bound.abs() < f64::EPSILON && inf.converged);
        assert_eq!(inf.states.len(), 6);
        assert_eq!(inf.expanded, 6);
        assert!(
            inf.expected_features.is_some(),
            "the engine always computes expected features"
        );
        let (log_z, h, _, _) = brute_force(&g, &theta);
        assert!(close(inf.log_partition, log_z, 1e-12));
        for v in &inf.states {
            assert!(close(v.h_soft, h[v.state as usize], 1e-12));
        }
        assert_eq!(inf.trace.len(), 1);
    }
    Ok(())
}

#[test]
fn slow_co_reachability_propagation_falls_back_to_reverse_search() -> Result<()> {
    // 0 -> 1..=20, i -> i - 1, 1 -> goal 21, plus a dead end 22: each reverse sweep of the dense
    // method's bit-parallel search settles one more state, so it needs its exact fallback.
    let k = 20u32;
    let mut b = ExplicitGraph::builder(k as usize + 3, 1);
    for i in 1..=k {
        b = b.edge(0, i, &[1.0]);
        if i > 1 {
            b = b.edge(i, i - 1, &[0.5]);
        }
    }
    let g = b
        .edge(1, k + 1, &[1.0])
        .edge(0, k + 2, &[0.1])
        .build(0, &[k + 1])?;
    let (log_z, h, _, _) = brute_force(&g, &[1.0]);
    for (name, solve) in METHODS {
        let sol = solve(&g, &[1.0], &ExactOptions::default())?;
        assert_eq!(sol.states.len(), k as usize + 2, "{name}");
        assert!(close(sol.log_partition, log_z, 1e-12), "{name}");
        for (i, s) in sol.states.iter().enumerate() {
            assert!(
                close(sol.h_soft[i], h[*s as usize], 1e-12),
                "{name}: h({s})"
            );
        }
    }
    Ok(())
}

/// A state whose best path from the start costs far more (~800 nats) than the best path
/// overall: its scaled mass underflows in the dense solve, and its soft value must still be
/// exact (it came out `+inf` before the log-space repair). 0 -> goal costs 1, 0 -> 1 costs
/// 800, 1 -> goal 5, 1 -> 0 1; so h(1) = -ln(e^-5 + e^-(1 + h(0))) with h(0) ~ 1.
#[test]
fn far_off_path_states_keep_exact_soft_values() {
    let graph = ExplicitGraph::builder(3, 1)
        .edge(0, 2, &[1.0])
        .edge(0, 1, &[800.0])
        .edge(1, 2, &[5.0])
        .edge(1, 0, &[1.0])
        .build(0, &[2])
        .unwrap();
    let theta = [1.0];
    // h(0) = -ln(e^-1 + e^-800 e^-h(1)): e^-800 vanishes next to e^-1 in f64.
    let h0: f64 = 1.0;
    let h1 = -((-5.0f64).exp() + (-(1.0 + h0)).exp()).ln();
    for (name, solve) in METHODS {
        let sol = solve(&graph, &theta, &ExactOptions::default()).unwrap();
        let at = |s: u32| sol.states.iter().position(|&t| t == s).unwrap();
        let near = |a: f64, b: f64| close(a, b, 1e-12);
        assert!(
            near(sol.h_soft[at(0)], h0),
            "{name}: h(0) = {}",
            sol.h_soft[at(0)]
        );
        assert!(
            near(sol.h_soft[at(1)], h1),
            "{name}: h(1) = {} vs {h1}",
            sol.h_soft[at(1)]
        );
        assert!(
            near(sol.log_partition, -h0),
            "{name}: ln Z = {}",
            sol.log_partition
        );
    }
}
