//! Graph-based MaxEnt IOC on the roadmap: features, the admissible heuristic against exact
//! soft values, `SoftStar` against exact inference, the most likely path, path samples, and
//! learning end to end on simulated scenes.

mod common;
mod graph_common;

use std::collections::HashSet;
use std::sync::OnceLock;

use domains_wam::ioc::features::{F_CONSTANT, F_EE_TRAVEL, F_GOAL_DISTANCE, F_LENGTH};
use domains_wam::ioc::heuristic::DEFAULT_FLOOR_MARGIN;
use domains_wam::ioc::{
    EdgeFeaturizer, FeatureKind, NUM_FEATURES, PathDistribution, WamProcess, feature_table,
    floor_for, most_likely_path, theta_lower_bounds, weighted_path,
};
use domains_wam::roadmap_smooth::{shortcut, to_trajectory};
use domains_wam::{Arm, Task, TaskEvaluator, TaskParams};
use graph_common::{TEST_RESOLUTION, local_roadmap, scene, scene_graph};
use ioc_core::exact::ExactEngine;
use ioc_core::learner::{Example, LearnerParams, ThetaBox};
use ioc_core::{CostToGoBound, StateSpace, Successors, TransitionFeatures};
use proptest::prelude::*;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use softstar::SoftStarParams;

/// Small scene processes for the exact comparisons, built once per test binary and shared
/// (features and lazy checks are independent of the weights, so their memos carry over
/// between cases): fixtures 0-2 with the default one feature sample per transition, 3-5 the
/// same scenes with four (interior samples, memoised per transition).
fn processes() -> &'static [WamProcess] {
    static F: OnceLock<Vec<WamProcess>> = OnceLock::new();
    F.get_or_init(|| {
        let fixtures = [
            (Task::ApproachRight, 31u64, 120usize),
            (Task::ApproachLeft, 32, 140),
            (Task::CanMoving, 33, 120),
        ];
        [1usize, 4]
            .into_iter()
            .flat_map(|samples| fixtures.into_iter().map(move |f| (samples, f)))
            .map(|(samples, (task, seed, nodes))| {
                let s = scene(task, seed, 3);
                let r = local_roadmap(&[&s], nodes, seed, 0.5);
                let g = scene_graph(&r, &s);
                let floor = floor_for(g.max_out_degree(), DEFAULT_FLOOR_MARGIN);
                WamProcess::with_samples(g, floor, samples).expect("samples in range")
            })
            .collect()
    })
}

/// Fixtures of [`processes`].
const FIXTURES: usize = 6;

fn process(i: usize) -> &'static WamProcess {
    &processes()[i]
}

/// Random weights: inside the learning box, or (when `signed`) with some negative weights and
/// a constant raised so that the per-transition floor `c0` of `p` stays above `ln K`.
fn random_theta(p: &WamProcess, seed: u64, ln_k: f64, signed: bool) -> Vec<f64> {
    let floor = p.floor();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut theta = theta_lower_bounds(floor);
    for (i, t) in theta.iter_mut().enumerate() {
        if i == F_CONSTANT {
            *t += rng.random_range(0.0..2.0);
        } else if rng.random_bool(0.3) {
            *t = if signed {
                rng.random_range(-0.4..1.5)
            } else {
                rng.random_range(0.0..1.5)
            };
        }
    }
    if signed {
        let c = p.bound_coefficients(&theta).expect("finite");
        if c.c0 <= ln_k + 0.2 {
            theta[F_CONSTANT] += ln_k + 0.2 - c.c0;
        }
    }
    theta
}

#[test]
fn feature_table_and_values_are_as_documented() {
    let table = feature_table();
    assert_eq!(table.len(), NUM_FEATURES);
    let names: HashSet<&str> = table.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names.len(), NUM_FEATURES, "names are unique");
    assert_eq!(table[F_CONSTANT].kind, FeatureKind::Constant);
    assert_eq!(table[F_LENGTH].kind, FeatureKind::Length);
    assert_eq!(table[F_GOAL_DISTANCE].kind, FeatureKind::GoalDistance);
    let groups: HashSet<u8> = table
        .iter()
        .filter_map(|f| match f.kind {
            FeatureKind::Bin { group } => Some(group),
            _ => None,
        })
        .collect();
    assert_eq!(groups.len(), 12);
    for p in [process(0), process(3)] {
        check_feature_values(p, table);
    }
}

fn check_feature_values(p: &WamProcess, table: &[domains_wam::ioc::FeatureInfo]) {
    let m = p.featurizer().samples() as f64;
    let mut f = vec![0.0; NUM_FEATURES];
    let mut out = Vec::new();
    let mut checked = 0;
    for s in (0..p.graph().num_states() as u32).step_by(5) {
        if p.is_goal(&s) {
            continue;
        }
        out.clear();
        p.successors(&s, &mut out);
        for tr in &out {
            p.features(&s, tr.action, &mut f);
            checked += 1;
            let mut group_sum = vec![0.0; 12];
            for (i, info) in table.iter().enumerate() {
                let x = f[i];
                assert!(x.is_finite() && x >= 0.0, "{}: {x}", info.name);
                match info.kind {
                    FeatureKind::Constant => assert!((x - 1.0).abs() < 1e-12),
                    FeatureKind::Unit | FeatureKind::GoalDistance => assert!(x <= 1.0 + 1e-6),
                    FeatureKind::Count => assert!(x <= m && x.fract() == 0.0),
                    FeatureKind::Flag => assert!(x.abs() < 1e-12 || (x - 1.0).abs() < 1e-12),
                    FeatureKind::Bin { group } => {
                        assert!(x.fract() == 0.0);
                        group_sum[usize::from(group)] += x;
                    }
                    FeatureKind::Length => {
                        let (a, b) = (
                            p.graph().config(s).expect("state"),
                            p.graph().config(tr.next).expect("state"),
                        );
                        assert!((x - a.distance(b) / 2.0).abs() < 1e-6);
                    }
                }
            }
            for g in group_sum {
                assert!(
                    (g - m).abs() < 1e-12,
                    "a histogram counts every sample once"
                );
            }
            // Memoised values are the direct evaluation rounded to f32.
            let mut direct = vec![0.0; NUM_FEATURES];
            p.featurizer().features(
                p.graph().config(s).expect("state"),
                p.graph().config(tr.next).expect("state"),
                p.is_goal(&tr.next),
                &mut direct,
            );
            for (a, b) in f.iter().zip(&direct) {
                assert!((a - b).abs() <= 1e-6 * b.abs().max(1.0));
            }
            let flag = if p.is_goal(&tr.next) { 1.0 } else { 0.0 };
            assert!((f[95] - flag).abs() < 1e-12);
        }
    }
    assert!(checked > 100);
    if m > 1.0 {
        assert!(p.memoised_transitions() >= checked);
    } else {
        assert_eq!(
            p.memoised_transitions(),
            0,
            "rows assembled from the states'"
        );
        assert!(p.memoised_states() > 10);
    }
    // The cost is the dot product of the memoised features.
    let theta = random_theta(p, 1, 16f64.ln(), false);
    let s = p.start();
    out.clear();
    p.successors(&s, &mut out);
    p.features(&s, out[0].action, &mut f);
    let dot: f64 = f.iter().zip(&theta).map(|(a, b)| a * b).sum();
    assert!((p.cost(&s, out[0].action, &theta) - dot).abs() < 1e-9);
}

/// Checks `h_hat <= h_soft` on every relevant state of fixture `i` under `theta`, and (for
/// weights inside the learning box, `informative`) that the bound is not trivial.
fn check_admissible(i: usize, theta: &[f64], informative: bool) -> Result<(), TestCaseError> {
    let p = process(i);
    let exact = ExactEngine::sparse()
        .solve(&p, theta)
        .map_err(|e| TestCaseError::fail(format!("exact: {e}")))?;
    let mut tight: f64 = f64::INFINITY;
    for (k, s) in exact.states.iter().enumerate() {
        let h = exact.h_soft[k];
        let bound = p.cost_to_go_bound(s, theta);
        prop_assert!(bound <= h + 1e-9, "state {s}: h_hat {bound} > h_soft {h}");
        if !p.is_goal(s) {
            tight = tight.min(h - bound);
        }
    }
    // The bound is informative: at the start it recovers a good part of h_soft (most of it
    // with one sample per transition, where it is exact on every sample).
    let h0 = exact.h_soft_of(&p.start());
    let b0 = p.cost_to_go_bound(&p.start(), theta);
    if informative {
        let share = if p.featurizer().samples() == 1 {
            0.6
        } else {
            0.2
        };
        prop_assert!(b0 > share * h0, "h_hat(start) {b0} vs h_soft {h0}");
    }
    prop_assert!(tight >= -1e-9);
    Ok(())
}

proptest! {
    #![proptest_config(common::cases(6))]

    /// Every fixture (one and four samples per transition) in every case.
    #[test]
    fn heuristic_is_admissible_against_exact_soft_values(
        seed in 0u64..1000, signed in any::<bool>()
    ) {
        for i in 0..FIXTURES {
            let p = process(i);
            let ln_k = (p.graph().max_out_degree() as f64).ln();
            let theta = random_theta(p, seed, ln_k, signed);
            check_admissible(i, &theta, !signed)?;
        }
    }

    #[test]
    fn softstar_agrees_with_exact_inference(seed in 0u64..1000) {
        for i in 0..FIXTURES {
            softstar_matches_exact(process(i), seed)?;
        }
    }
}

fn softstar_matches_exact(p: &WamProcess, seed: u64) -> Result<(), TestCaseError> {
    let theta = random_theta(p, seed, 0.0, false);
    let exact = ExactEngine::sparse()
        .solve(p, &theta)
        .map_err(|e| TestCaseError::fail(format!("exact: {e}")))?;
    let engine = SoftStarParams::new(1e-7).validate().expect("params");
    let ss = engine
        .run(p, &theta)
        .map_err(|e| TestCaseError::fail(format!("softstar: {e}")))?;
    prop_assert!(ss.converged);
    prop_assert!(
        (ss.log_partition - exact.log_partition).abs() <= ss.bound + 1e-9,
        "ln Z {} vs exact {} (bound {})",
        ss.log_partition,
        exact.log_partition,
        ss.bound
    );
    let ef = ss.expected_features.expect("features");
    let ex = exact.expected_features.as_ref().expect("features");
    for (k, (a, b)) in ef.iter().zip(ex).enumerate() {
        prop_assert!(
            (a - b).abs() <= 1e-4 * (1.0 + b.abs()),
            "feature {k}: {a} vs {b}"
        );
    }
    // SoftStar explored only part of the graph.
    prop_assert!(ss.expanded as usize <= exact.states.len());
    Ok(())
}

#[test]
fn heuristic_is_neg_inf_outside_its_region_and_zero_at_the_goal() {
    let p = process(0);
    let mut theta = theta_lower_bounds(p.floor());
    assert!(p.cost_to_go_bound(&p.graph().goal_state(), &theta).abs() < 1e-300);
    theta[F_CONSTANT] = 1.0; // below ln K
    assert!(p.cost_to_go_bound(&p.start(), &theta) == f64::NEG_INFINITY);
    assert!(p.cost_to_go_bound(&p.start(), &theta[..3]) == f64::NEG_INFINITY);
    // Between ln K and the floor the counting bound still holds.
    let ln_k = (p.graph().max_out_degree() as f64).ln();
    theta[F_CONSTANT] = ln_k + 0.1;
    theta[F_LENGTH] = 1.0;
    let b = p.cost_to_go_bound(&p.start(), &theta);
    assert!(b.is_finite());
    let exact = ExactEngine::sparse().solve(&p, &theta).expect("exact");
    assert!(b <= exact.h_soft_of(&p.start()) + 1e-9);
}

#[test]
fn most_likely_path_is_the_least_cost_path() {
    for i in 0..FIXTURES {
        let p = process(i);
        let theta = random_theta(p, 7 + i as u64, 0.0, false);
        let best = most_likely_path(p, &theta, None).expect("path");
        let demo = best.demonstration();
        demo.validate(&p).expect("a path of the graph");
        assert!((demo.cost(&p, &theta) - best.cost).abs() < 1e-9);
        // Plain Dijkstra over the whole graph gives the same cost.
        let n = p.graph().num_states();
        let mut dist = vec![f64::INFINITY; n];
        dist[p.start() as usize] = 0.0;
        let mut done = vec![false; n];
        let mut out = Vec::new();
        while let Some(s) = (0..n)
            .filter(|&s| !done[s] && dist[s].is_finite())
            .min_by(|&a, &b| dist[a].total_cmp(&dist[b]))
        {
            done[s] = true;
            if p.is_goal(&(s as u32)) {
                continue;
            }
            out.clear();
            p.successors(&(s as u32), &mut out);
            for tr in &out {
                let d = dist[s] + p.cost(&(s as u32), tr.action, &theta);
                if d < dist[tr.next as usize] {
                    dist[tr.next as usize] = d;
                }
            }
        }
        let goal = p.graph().goal_state() as usize;
        assert!(
            (dist[goal] - best.cost).abs() < 1e-9,
            "A* {} vs Dijkstra {}",
            best.cost,
            dist[goal]
        );
        // ... and, being one path, costs at least the soft minimum over all paths.
        let exact = ExactEngine::sparse().solve(&p, &theta).expect("exact");
        assert!(best.cost >= -exact.log_partition - 1e-9);
        // Weighted A*: a path of the graph within `weight` times the least cost.
        for w in [1.0, 1.5, 3.0] {
            let near = weighted_path(p, &theta, w, None).expect("weighted path");
            near.demonstration()
                .validate(&p)
                .expect("a path of the graph");
            assert!(
                near.cost >= best.cost - 1e-9 && near.cost <= w * best.cost + 1e-9,
                "weight {w}: {} vs least {}",
                near.cost,
                best.cost
            );
        }
        assert!(weighted_path(p, &theta, 0.5, None).is_err());
        assert!(weighted_path(p, &theta, f64::NAN, None).is_err());
    }
}

proptest! {
    #![proptest_config(common::cases(6))]

    /// The A* heuristic never exceeds the least cost to go (Bellman-Ford over the scene
    /// graph), and is informative at the start.
    #[test]
    fn path_cost_bound_is_below_the_least_cost_to_go(seed in 0u64..1000) {
        for i in 0..FIXTURES {
            path_cost_bound_holds(process(i), seed)?;
        }
    }
}

fn path_cost_bound_holds(p: &WamProcess, seed: u64) -> Result<(), TestCaseError> {
    let theta = random_theta(p, seed, 0.0, false);
    let n = p.graph().num_states();
    let mut to_go = vec![f64::INFINITY; n];
    to_go[p.graph().goal_state() as usize] = 0.0;
    let mut out = Vec::new();
    for _ in 0..n {
        let mut changed = false;
        for s in 0..n as u32 {
            if p.is_goal(&s) {
                continue;
            }
            out.clear();
            p.successors(&s, &mut out);
            for tr in &out {
                let d = p.cost(&s, tr.action, &theta) + to_go[tr.next as usize];
                if d < to_go[s as usize] {
                    to_go[s as usize] = d;
                    changed = true;
                }
            }
        }
        if !changed {
            break;
        }
    }
    for s in 0..n as u32 {
        let b = p.path_cost_bound(s, &theta);
        prop_assert!(
            b <= to_go[s as usize] + 1e-9,
            "state {s}: bound {b} > {}",
            to_go[s as usize]
        );
    }
    let s0 = p.start();
    let (b0, c0) = (p.path_cost_bound(s0, &theta), to_go[s0 as usize]);
    prop_assert!(b0 > 0.3 * c0, "bound at the start {b0} vs least cost {c0}");
    // Tighter than the soft bound wherever both are finite.
    prop_assert!(b0 >= p.cost_to_go_bound(&s0, &theta).max(0.0) - 1e-9);
    Ok(())
}

#[test]
fn sampled_paths_match_the_expected_features() {
    let p = process(1);
    let theta = random_theta(p, 3, 0.0, false);
    let dist = PathDistribution::new(p, &theta, &SoftStarParams::new(1e-6)).expect("inference");
    let expected = dist
        .inference()
        .expected_features
        .clone()
        .expect("features");
    let mut rng = ChaCha8Rng::seed_from_u64(5);
    let n = 400;
    let mut mean = vec![0.0; NUM_FEATURES];
    for _ in 0..n {
        let path = dist.sample(p, &theta, &mut rng, 1000).expect("sample");
        let demo = path.demonstration();
        demo.validate(&p).expect("valid path");
        assert!((demo.cost(&p, &theta) - path.cost).abs() < 1e-9);
        for (m, f) in mean.iter_mut().zip(demo.feature_counts(&p)) {
            *m += f / f64::from(n);
        }
    }
    // Hop count (the constant) and length: within a few standard errors of the expectation.
    for k in [F_CONSTANT, F_LENGTH, F_GOAL_DISTANCE] {
        let e = expected[k];
        assert!(
            (mean[k] - e).abs() <= 0.1 * e.max(0.1),
            "feature {k}: sample mean {} vs expected {e}",
            mean[k]
        );
    }
    assert!(dist.h_soft(p.start()).is_finite());
    assert!((dist.h_soft(p.start()) + dist.inference().log_partition).abs() < 1e-6);
}

/// The end-to-end check: demonstrations are least-cost paths under hidden weights on a few
/// training scenes; `SoftStar` inside ioc-core's learner recovers weights whose most likely
/// paths on held-out scenes are collision-free and cost (under the hidden weights) less than
/// the initial model's.
#[test]
fn learning_on_simulated_scenes_transfers_to_held_out_scenes() {
    let arm = Arm::wam();
    let make = |seed: u64| {
        let s = scene(Task::ApproachRight, seed, 4);
        let r = local_roadmap(&[&s], 160, seed, 0.5);
        scene_graph(&r, &s)
    };
    let train: Vec<_> = [41u64, 42, 43, 44].into_iter().map(make).collect();
    let test: Vec<_> = [45u64, 46].into_iter().map(make).collect();
    // One floor for all scenes (the learner's box is shared): the largest ln K + 0.5.
    let floor = train
        .iter()
        .chain(&test)
        .map(|g| floor_for(g.max_out_degree(), 0.5))
        .fold(0.0, f64::max);
    let train: Vec<WamProcess> = train
        .into_iter()
        .map(|g| WamProcess::with_floor(g, floor))
        .collect();
    let test: Vec<WamProcess> = test
        .into_iter()
        .map(|g| WamProcess::with_floor(g, floor))
        .collect();
    // Hidden weights: hops, length, staying clear of obstacles and the table, approaching from
    // the right.
    let names: Vec<&str> = feature_table().iter().map(|f| f.name.as_str()).collect();
    let at = |name: &str| names.iter().position(|n| *n == name).expect(name);
    let mut hidden = theta_lower_bounds(floor);
    hidden[F_CONSTANT] = floor + 1.0;
    hidden[F_LENGTH] = 4.0;
    hidden[at("obstacle_proximity_max")] = 6.0;
    hidden[at("table_proximity_mean")] = 3.0;
    hidden[at("left_near")] = 1.5;
    let examples: Vec<Example<&WamProcess>> = train
        .iter()
        .map(|p| {
            let path = most_likely_path(p, &hidden, None).expect("demo path");
            Example::new(p, path.demonstration()).expect("example")
        })
        .collect();
    let theta0 = theta_lower_bounds(floor);
    let learner = LearnerParams::new()
        .epochs(12)
        .batch_size(4)
        .step_size(0.5)
        .theta_box(ThetaBox::PerCoordinate {
            lower: theta_lower_bounds(floor),
            upper: vec![f64::INFINITY; NUM_FEATURES],
        })
        .validate()
        .expect("learner");
    let engine = SoftStarParams::new(1e-3).validate().expect("engine");
    let model = learner.fit(&examples, &engine, &theta0).expect("fit");
    let first = model.history.first().expect("epoch").mean_train_log_loss;
    let last = model.history.last().expect("epoch").mean_train_log_loss;
    println!("train log-loss {first:.3} -> {last:.3}");
    assert!(last < first - 1.0, "training log-loss {first} -> {last}");
    assert!(model.theta[F_CONSTANT] >= floor);
    let params = TaskParams {
        collision_resolution: TEST_RESOLUTION,
        ..TaskParams::default()
    }
    .validate()
    .expect("task params");
    let mut learned_total = 0.0;
    let mut initial_total = 0.0;
    for p in &test {
        let learned = most_likely_path(p, &model.theta, None).expect("learned path");
        let initial = most_likely_path(p, &theta0, None).expect("initial path");
        let cost = |path: &domains_wam::ioc::GraphPath| path.demonstration().cost(p, &hidden);
        learned_total += cost(&learned);
        initial_total += cost(&initial);
        let configs = learned.configs(p.graph()).expect("configs");
        for w in configs.windows(2) {
            assert!(p.graph().world().motion_free(&w[0], &w[1], TEST_RESOLUTION));
        }
        let smooth = shortcut(p.graph().world(), &configs, TEST_RESOLUTION);
        let traj = to_trajectory(&smooth, 0.05, 1.0).expect("trajectory");
        let eval = TaskEvaluator::new(arm.clone(), p.graph().scene(), &params).expect("eval");
        assert!(
            eval.collision(&traj).collision_free,
            "held-out path collides"
        );
    }
    println!("held-out hidden cost: learned {learned_total:.3}, initial {initial_total:.3}");
    assert!(learned_total < initial_total);
}

/// `m` samples per transition equal, feature by feature, the aggregate of `m` one-sample
/// evaluations along the segment: an oracle for the split into destination contributions and
/// edge terms, and for which features combine by their maximum (maxima by max, means by
/// average, counts and bins by sum, end-effector travel by sum, the destination features
/// from the last sample).
#[test]
fn samples_aggregate_like_single_sample_evaluations() {
    let p = process(1);
    let g = p.graph();
    let one = EdgeFeaturizer::new(g.world().clone(), g.scene());
    let table = feature_table();
    let destination = [
        "goal_distance",
        "goal_ee_distance",
        "goal_rotation",
        "start_ee_distance",
        "reaches_goal",
    ];
    let (mut out, mut checked) = (Vec::new(), 0);
    let (mut f, mut row, mut agg) = (
        vec![0.0; NUM_FEATURES],
        vec![0.0; NUM_FEATURES],
        vec![0.0; NUM_FEATURES],
    );
    for m in [2usize, 3, 4] {
        let many = EdgeFeaturizer::new(g.world().clone(), g.scene())
            .with_samples(m)
            .expect("samples in range");
        for s in (0..g.num_states() as u32).step_by(7) {
            if p.is_goal(&s) {
                continue;
            }
            out.clear();
            p.successors(&s, &mut out);
            for tr in out.iter().take(3) {
                let (a, b) = (
                    g.config(s).expect("state"),
                    g.config(tr.next).expect("state"),
                );
                let to_goal = p.is_goal(&tr.next);
                many.features(a, b, to_goal, &mut f);
                agg.fill(0.0);
                let mut prev = *a;
                for j in 1..=m {
                    let q = if j == m {
                        *b
                    } else {
                        a.lerp(b, j as f64 / m as f64)
                    };
                    one.features(&prev, &q, to_goal && j == m, &mut row);
                    for (k, info) in table.iter().enumerate() {
                        let name = info.name.as_str();
                        if destination.contains(&name) {
                            if j == m {
                                agg[k] = row[k];
                            }
                        } else if name.ends_with("_max") {
                            agg[k] = agg[k].max(row[k]);
                        } else if matches!(info.kind, FeatureKind::Unit) && name != "ee_travel" {
                            agg[k] += row[k] / m as f64;
                        } else if !matches!(info.kind, FeatureKind::Constant | FeatureKind::Length)
                        {
                            agg[k] += row[k];
                        }
                    }
                    prev = q;
                }
                agg[F_CONSTANT] = 1.0;
                agg[F_LENGTH] = a.distance(b) / 2.0;
                agg[F_EE_TRAVEL] = agg[F_EE_TRAVEL].min(1.0); // capped at 1 over the whole edge
                for (k, info) in table.iter().enumerate() {
                    assert!(
                        (f[k] - agg[k]).abs() <= 1e-9 * agg[k].abs().max(1.0),
                        "m = {m}, {}: {} vs aggregate {}",
                        info.name,
                        f[k],
                        agg[k]
                    );
                }
                checked += 1;
            }
        }
    }
    assert!(checked > 30, "{checked} transitions checked");
}
