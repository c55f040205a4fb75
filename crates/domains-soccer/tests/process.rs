//! The ball-handler process on reduced grids small enough to solve exactly: tabulated costs equal
//! `theta . f`, both heuristics are admissible (the abstraction bound never looser than the
//! thesis's), SoftStar agrees with exact inference, and possessions become valid paths.

#![allow(clippy::unwrap_used, reason = "tests")]

use domains_soccer::{
    ActionKind, BallAction, Grid, HeuristicKind, NUM_FEATURES, PitchPoint, Possession,
    PossessionEnd, SoccerProcess, SoccerState, Source,
};
use ioc_core::exact::{ExactOptions, sparse};
use ioc_core::{CostToGoBound, Example, StateSpace, Successors, Transition, TransitionFeatures};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use softstar::SoftStarParams;

/// Random non-negative weights scaled by `scale` (larger = costlier actions, lighter paths).
fn random_theta(seed: u64, scale: f64) -> Vec<f64> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..NUM_FEATURES)
        .map(|_| scale * rng.random_range(0.0..1.0))
        .collect()
}

/// Every state reachable from the start (the reduced grids are small).
fn reachable(p: &SoccerProcess) -> Vec<SoccerState> {
    let mut seen = std::collections::HashSet::new();
    let mut stack = vec![p.start()];
    let mut out = Vec::new();
    let mut buf: Vec<Transition<SoccerState>> = Vec::new();
    while let Some(s) = stack.pop() {
        if !seen.insert(s) {
            continue;
        }
        out.push(s);
        if p.is_goal(&s) {
            continue;
        }
        buf.clear();
        p.successors(&s, &mut buf);
        stack.extend(buf.iter().map(|t| t.next));
    }
    out
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 24, ..ProptestConfig::default() })]

    /// The cost table (per-`theta` base cost plus turn terms) equals `theta . f` to rounding.
    #[test]
    fn tabulated_costs_equal_theta_dot_f(seed in any::<u64>(), cols in 1usize..8, rows in 1usize..6, start in 0u16..48) {
        let grid = Grid::new(cols, rows).unwrap();
        let cell = start % grid.num_cells() as u16;
        let p = SoccerProcess::new(grid, cell).unwrap();
        let theta = random_theta(seed, 1.0);
        let mut f = vec![0.0; NUM_FEATURES];
        let mut buf = Vec::new();
        for s in reachable(&p).into_iter().take(200) {
            if p.is_goal(&s) { continue; }
            buf.clear();
            p.successors(&s, &mut buf);
            prop_assert_eq!(buf.len(), grid.num_actions() + 1);
            for t in &buf {
                p.features(&s, t.action, &mut f);
                prop_assert!(f.iter().all(|v| v.is_finite() && *v >= 0.0));
                let direct: f64 = f.iter().zip(&theta).map(|(x, w)| x * w).sum();
                let got = p.cost(&s, t.action, &theta);
                prop_assert!((got - direct).abs() <= 1e-12 * direct.abs().max(1.0), "{got} vs {direct}");
            }
        }
    }
}

/// On reduced grids: both heuristics are below exact `h_soft` at every state and the upper bound
/// (ending at once) above it, the abstraction
/// bound at least as tight as the thesis's wherever both hold, and SoftStar matches exact `ln Z`
/// and expected features.
#[test]
fn heuristics_are_admissible_and_softstar_matches_exact() {
    let mut cases = 0;
    let (mut gap_abs, mut gap_thesis, mut n_abs, mut n_thesis) = (0.0, 0.0, 0usize, 0usize);
    for (i, (cols, rows)) in [(2, 1), (3, 2), (2, 3), (4, 2), (3, 3)]
        .into_iter()
        .enumerate()
    {
        let grid = Grid::new(cols, rows).unwrap();
        for (j, scale) in [0.03, 0.08, 0.3].into_iter().enumerate() {
            let theta = random_theta((i * 10 + j) as u64, scale);
            let p = SoccerProcess::new(grid, 0).unwrap();
            let options = ExactOptions {
                expected_features: true,
                ..ExactOptions::default()
            };
            let Ok(exact) = sparse(&p, &theta, &options) else {
                // Divergent weights: no finite Z to compare against.
                continue;
            };
            let status = p.heuristic_status(&theta).unwrap();
            assert!(
                status.abstraction_certified,
                "{cols}x{rows} scale {scale}: not certified"
            );
            let thesis = p.clone().with_heuristic(HeuristicKind::Thesis);
            for (k, s) in exact.states.iter().enumerate() {
                let truth = exact.h_soft[k];
                let h = p.cost_to_go_bound(s, &theta);
                assert!(
                    h <= truth + 1e-9,
                    "{cols}x{rows} scale {scale} {s:?}: abstraction {h} > h_soft {truth}"
                );
                let up = p.cost_to_go_upper_bound(s, &theta);
                assert!(
                    up >= truth - 1e-9,
                    "{cols}x{rows} scale {scale} {s:?}: upper bound {up} < h_soft {truth}"
                );
                if !p.is_goal(s) {
                    assert_completions_end_at_once(&p, *s, &theta, up);
                }
                let h1 = thesis.cost_to_go_bound(s, &theta);
                assert!(
                    h1 <= truth + 1e-9,
                    "{cols}x{rows} scale {scale} {s:?}: thesis {h1} > h_soft {truth}"
                );
                if status.unit_bounded {
                    assert!(h >= h1 - 1e-9, "abstraction {h} looser than thesis {h1}");
                }
                if !p.is_goal(s) {
                    gap_abs += truth - h;
                    n_abs += 1;
                    if h1.is_finite() {
                        gap_thesis += truth - h1;
                        n_thesis += 1;
                    }
                }
            }
            let engine = SoftStarParams::new(1e-9).validate().unwrap();
            let got = engine.run(&p, &theta).unwrap();
            assert!(got.converged);
            assert!(
                (got.log_partition - exact.log_partition).abs() <= 1e-6,
                "{cols}x{rows} scale {scale}: ln Z {} vs exact {}",
                got.log_partition,
                exact.log_partition
            );
            let want = exact.expected_features.as_ref().unwrap();
            for (k, (g, w)) in got.expected_features.unwrap().iter().zip(want).enumerate() {
                assert!(
                    (g - w).abs() <= 1e-6 * w.abs().max(1.0),
                    "feature {k}: {g} vs {w}"
                );
            }
            // Cut short, the estimate (completions of unexpanded states included) stays below.
            let mut short = SoftStarParams::new(1e-9);
            short.max_pops = Some(3);
            if let Ok(cut) = short.validate().unwrap().run(&p, &theta) {
                assert!(cut.log_partition <= exact.log_partition + 1e-9);
            }
            cases += 1;
        }
    }
    println!(
        "{cases} cases; mean gap to h_soft: abstraction {:.3} nats over {n_abs} states, thesis {:.3} over {n_thesis}",
        gap_abs / n_abs.max(1) as f64,
        gap_thesis / n_thesis.max(1) as f64
    );
    assert!(cases >= 10, "only {cases} convergent cases");
}

/// A possession becomes a start-to-goal path of its process, ending with its shot or with the
/// end transition; inconsistent or empty possessions are errors.
#[test]
fn possessions_are_valid_paths() {
    let grid = Grid::THESIS;
    let model = SoccerProcess::new(grid, 0).unwrap();
    let pt = |x, y| PitchPoint { x, y };
    let act = |kind, from, to| BallAction { kind, from, to };
    let mut possession = Possession {
        source: Source::StatsBomb,
        match_id: "test".into(),
        index: 0,
        team: "A".into(),
        period: 1,
        start: pt(30.0, 5.0),
        actions: vec![
            act(ActionKind::Pass, pt(30.0, 5.0), pt(50.0, -10.0)),
            act(ActionKind::Dribble, pt(50.0, -10.0), pt(62.0, -12.0)),
            act(ActionKind::Cross, pt(62.0, -12.0), pt(98.0, 3.0)),
            act(ActionKind::Shot, pt(98.0, 3.0), pt(120.0, 1.0)),
        ],
        end: PossessionEnd::Shot,
    };
    let theta = random_theta(1, 1.0);
    let (p, demo) = model.for_possession(&possession).unwrap();
    assert_eq!(demo.states.len(), 5);
    assert_eq!(demo.states[0], p.start());
    assert!(demo.states[4].is_goal());
    let example = Example::new(p, demo).unwrap();
    let cost: f64 = example
        .feature_counts()
        .iter()
        .zip(&theta)
        .map(|(f, t)| f * t)
        .sum();
    assert!(cost.is_finite() && cost > 0.0);

    possession.actions.pop();
    possession.end = PossessionEnd::Lost;
    let (p, demo) = model.for_possession(&possession).unwrap();
    assert_eq!(demo.actions.last().copied(), Some(p.end_action()));
    assert_eq!(demo.states.len(), 5);
    Example::new(p, demo).unwrap();

    possession.end = PossessionEnd::Shot;
    assert!(
        model.for_possession(&possession).is_err(),
        "claims a shot it lacks"
    );
    possession.actions.clear();
    assert!(
        model.for_possession(&possession).is_err(),
        "empty possession"
    );
}

/// The completions behind the upper bound are the transitions of `s` straight into the goal:
/// their total weight is `e^{-up}` and `completion_features` their weighted mean features.
fn assert_completions_end_at_once(p: &SoccerProcess, s: SoccerState, theta: &[f64], up: f64) {
    let mut succ = Vec::new();
    p.successors(&s, &mut succ);
    let into_goal: Vec<_> = succ.iter().filter(|t| p.is_goal(&t.next)).collect();
    let weights: Vec<f64> = into_goal
        .iter()
        .map(|t| -p.cost(&s, t.action, theta))
        .collect();
    let total = ioc_core::numerics::log_sum_exp(&weights);
    assert!(
        (total + up).abs() <= 1e-9,
        "{s:?}: -ln weight {} vs upper bound {up}",
        -total
    );
    let n = p.num_features();
    let (mut want, mut f) = (vec![0.0; n], vec![0.0; n]);
    for (t, w) in into_goal.iter().zip(&weights) {
        p.features(&s, t.action, &mut f);
        for (a, v) in want.iter_mut().zip(&f) {
            *a += (w - total).exp() * v;
        }
    }
    let mut got = vec![0.0; n];
    p.completion_features(&s, theta, &mut got);
    for (k, (g, w)) in got.iter().zip(&want).enumerate() {
        assert!(
            (g - w).abs() <= 1e-12 * w.abs().max(1.0),
            "{s:?} feature {k}: {g} vs {w}"
        );
    }
}
