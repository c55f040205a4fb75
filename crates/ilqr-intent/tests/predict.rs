//! Bayesian prediction (eq. 6.7): the posterior sums to 1 and equals the brute-force
//! recomputation without the goal precomputation, for every prior; priors, duration inference
//! and next-target prediction behave as specified.
//!
//! The brute force ([`Predictor::posterior_exhaustive`], i.e. `prefix_log_likelihood`) shares
//! the `QuadraticPass` (`D_k`, `K_k`, `C_aa`) with the fast path. That is acceptable: the pass
//! is checked independently (tests/recursion.rs: its policy mean against a classical batch LQR
//! solve, its normalisation and `V = -log int exp(-Q)` by quadrature, its moments by Monte
//! Carlo, and the likelihood's gradient by finite differences), so what this comparison tests
//! is the goal precomputation (`H_k`, `L_k`, `Gamma`, the prefix sums, the `alpha`/`beta`
//! sweep) against the direct per-goal linear pass.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_costs_like, random_model, rng};
use ilqr_intent::{
    Candidate, DistancePrior, FlatPrior, Hypothesis, IntentionModel, LqrModel,
    MarkovDistanceTransition, MarkovPrior, NextTargetCache, Observation, Policy, Posterior,
    Predictor, Prior, ProductPrior, StreamingPosterior, TargetPoints, hand,
};
use nalgebra::{DMatrix, DVector};
use proptest::prelude::*;

fn setup(
    seed: u64,
    n: usize,
    m: usize,
    observed: usize,
) -> (Predictor, Observation, Vec<Candidate>, usize) {
    let (predictor, demo, candidates) = fixture(seed, n, m, observed, false);
    let obs = Observation::new(
        demo.states().columns(0, observed + 1).into_owned(),
        demo.actions().columns(0, observed).into_owned(),
    )
    .unwrap();
    (predictor, obs, candidates, observed + 5)
}

/// Three intentions sharing random dynamics, a trajectory of intention 1 towards the first
/// candidate's goal (horizon `steps + 5`), and twelve candidates; with `sparse_goals`, some
/// candidate goals get a zero component (as hand goals have), which takes the sparse path of
/// the quadratic term. The random draws are the same either way.
fn fixture(
    seed: u64,
    n: usize,
    m: usize,
    steps: usize,
    sparse_goals: bool,
) -> (Predictor, ilqr_intent::Demonstration, Vec<Candidate>) {
    let mut r = rng(seed);
    // Intentions share the dynamics (required by the predictor) and differ in their costs.
    let base = random_model(&mut r, n, m);
    let models: Vec<_> = (0..3).map(|_| random_costs_like(&mut r, &base)).collect();
    let goal = gaussian_vector(&mut r, n, 1.0);
    let horizon = steps + 5;
    let demo = Policy::new(&models[1], horizon, &goal)
        .unwrap()
        .sample(&gaussian_vector(&mut r, n, 1.0), &mut r)
        .unwrap();
    let predictor = Predictor::new(
        models
            .into_iter()
            .map(|model| IntentionModel {
                model,
                avg_step_distance: 0.3,
            })
            .collect(),
        steps + 20,
        vec![0, 1],
    )
    .unwrap();
    let mut candidates = vec![Candidate {
        goal,
        intention: 1,
        duration: Some(horizon),
    }];
    for i in 0..11 {
        let mut goal = gaussian_vector(&mut r, n, 1.0);
        if sparse_goals && i % 3 == 0 {
            goal[n - 1] = 0.0;
        }
        candidates.push(Candidate {
            goal,
            intention: i % 3,
            duration: if i % 2 == 0 { None } else { Some(steps + i) },
        });
    }
    (predictor, demo, candidates)
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(32))]

    #[test]
    fn posterior_sums_to_one_and_equals_brute_force(
        seed in any::<u64>(), n in 2usize..=8, m in 1usize..=4, observed in 0usize..=12,
    ) {
        let (predictor, obs, candidates, _) = setup(seed, n, m, observed);
        let markov = MarkovPrior::from_sequences(3, &[vec![0, 1, 2, 0, 1, 1], vec![2, 0, 1]], 0.5).unwrap();
        let distance = DistancePrior::new(0.7, vec![0, 1]).unwrap();
        let priors: Vec<Box<dyn Prior>> = vec![
            Box::new(FlatPrior),
            Box::new(distance.clone()),
            Box::new(markov.clone()),
            Box::new(ProductPrior(markov, distance)),
        ];
        for prior in &priors {
            let fast = predictor.posterior(&obs, &candidates, prior.as_ref(), &[0, 1]).unwrap();
            let slow = predictor.posterior_exhaustive(&obs, &candidates, prior.as_ref(), &[0, 1]).unwrap();
            let total: f64 = fast.probabilities.iter().sum();
            prop_assert!((total - 1.0).abs() < 1e-12, "sum {total}");
            prop_assert_eq!(&fast.hypotheses, &slow.hypotheses);
            for (a, b) in fast.log_likelihood.iter().zip(&slow.log_likelihood) {
                prop_assert!((a - b).abs() < 1e-8 * (1.0 + b.abs()), "log-lik {a} vs {b}");
            }
            for (a, b) in fast.probabilities.iter().zip(&slow.probabilities) {
                prop_assert!((a - b).abs() < 1e-9, "posterior {a} vs {b}");
            }
        }
    }
}

#[test]
fn true_hypothesis_wins_with_enough_observation() {
    let (predictor, obs, candidates, _) = setup(5, 4, 2, 25);
    let post = predictor
        .posterior(&obs, &candidates, &FlatPrior, &[])
        .unwrap();
    assert_eq!(post.argmax(), 0, "probabilities {:?}", post.probabilities);
}

#[test]
fn tempered_posterior_scales_the_likelihood_only() {
    let (predictor, obs, candidates, _) = setup(11, 4, 2, 8);
    let prior = DistancePrior::new(0.7, vec![0, 1]).unwrap();
    let post = predictor.posterior(&obs, &candidates, &prior, &[]).unwrap();
    let same = post.tempered(1.0).unwrap();
    for (a, b) in same.probabilities.iter().zip(&post.probabilities) {
        assert!((a - b).abs() < 1e-12, "beta = 1 changed {b} to {a}");
    }
    for beta in [0.5, 0.1, 3.0] {
        let t = post.tempered(beta).unwrap();
        let w: Vec<f64> = post
            .log_likelihood
            .iter()
            .zip(&post.log_prior)
            .map(|(l, p)| (beta * l + p).exp())
            .collect();
        let z: f64 = w.iter().sum();
        for (a, b) in t.probabilities.iter().zip(&w) {
            assert!((a - b / z).abs() < 1e-9, "beta {beta}: {a} vs {}", b / z);
        }
        assert_eq!(t.log_likelihood, post.log_likelihood);
    }
    // A smaller temperature flattens the posterior towards the prior.
    let entropy = |p: &[f64]| {
        -p.iter()
            .filter(|x| **x > 0.0)
            .map(|x| x * x.ln())
            .sum::<f64>()
    };
    assert!(entropy(&post.tempered(0.1).unwrap().probabilities) > entropy(&post.probabilities));
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(post.tempered(bad).is_err(), "beta {bad} accepted");
    }
}

#[test]
fn duration_is_inferred_from_remaining_distance() {
    let (predictor, obs, _, _) = setup(7, 3, 1, 4);
    let s = obs.current_state();
    let mut goal = s.clone();
    goal[0] += 0.3 * 6.0; // six average steps away along a distance dimension
    let c = Candidate {
        goal,
        intention: 0,
        duration: None,
    };
    let post = predictor.posterior(&obs, &[c], &FlatPrior, &[]).unwrap();
    assert_eq!(post.hypotheses[0].duration, 4 + 6);
    assert_eq!(post.hypotheses[0].clamped_from, None);
}

#[test]
fn inferred_duration_beyond_the_largest_is_clamped_and_recorded() {
    // Largest duration 4 + 20 = 24; a goal 100 average steps away infers 104.
    let (predictor, obs, _, _) = setup(7, 3, 1, 4);
    let mut goal = obs.current_state();
    goal[0] += 0.3 * 100.0;
    let c = Candidate {
        goal,
        intention: 2,
        duration: None,
    };
    let post = predictor.posterior(&obs, &[c], &FlatPrior, &[]).unwrap();
    let h = &post.hypotheses[0];
    assert_eq!(h.duration, predictor.max_horizon());
    assert_eq!(h.clamped_from, Some(4 + 100));
}

#[test]
fn priors_follow_equations() {
    let s = nalgebra::DVector::from_vec(vec![0.0, 0.0, 5.0]);
    let ctx = ilqr_intent::PriorContext {
        current_state: &s,
        previous_intentions: &[2, 0],
    };
    let h = |x: f64, i: usize| Hypothesis {
        goal: nalgebra::DVector::from_vec(vec![x, 0.0, 0.0]),
        intention: i,
        duration: 3,
        clamped_from: None,
    };
    let d = DistancePrior::new(2.0, vec![0, 1]).unwrap();
    assert!((d.log_prior(&ctx, &h(1.5, 0)) + 3.0).abs() < 1e-12);
    // Counts: after (2, 0): 1 twice, 2 once.
    let mk = MarkovPrior::from_sequences(3, &[vec![2, 0, 1], vec![2, 0, 1], vec![2, 0, 2]], 0.0)
        .unwrap();
    assert!((mk.log_prior(&ctx, &h(0.0, 1)) - (2.0f64 / 3.0).ln()).abs() < 1e-12);
    assert!(mk.log_prior(&ctx, &h(0.0, 0)).is_infinite());
    // Unseen history: uniform.
    assert!((mk.log_prob(1, 1, 0) + 3.0f64.ln()).abs() < 1e-12);
    let both = ProductPrior(mk, d.clone());
    assert!((both.log_prior(&ctx, &h(1.5, 1)) - ((2.0f64 / 3.0).ln() - 3.0)).abs() < 1e-12);
}

#[test]
fn next_target_marginalises_the_current_target() {
    let (predictor, obs, candidates, _) = setup(9, 3, 2, 6);
    let post = predictor
        .posterior(&obs, &candidates[..4], &FlatPrior, &[])
        .unwrap();
    let next: Vec<Hypothesis> = (0..3)
        .map(|i| Hypothesis {
            goal: gaussian_vector(&mut rng(i), 3, 1.0),
            intention: i as usize,
            duration: 10,
            clamped_from: None,
        })
        .collect();
    // Deterministic transition: current intention i -> next intention (i + 1) % 3.
    let trans = |c: &Hypothesis, nx: &Hypothesis| {
        if nx.intention == (c.intention + 1) % 3 {
            0.0
        } else {
            f64::NEG_INFINITY
        }
    };
    let p = post.next_target(&next, trans).unwrap();
    for (j, pj) in p.iter().enumerate() {
        let expected: f64 = post
            .hypotheses
            .iter()
            .zip(&post.probabilities)
            .filter(|(h, _)| (h.intention + 1) % 3 == j)
            .map(|(_, q)| q)
            .sum();
        assert!(
            (pj - expected).abs() < 1e-12,
            "next {j}: {pj} vs {expected}"
        );
    }
}

fn hand_costs(base: &LqrModel, effort: f64, damping: f64) -> LqrModel {
    let mut m = DMatrix::zeros(13, 13);
    let mut mf = DMatrix::zeros(10, 10);
    for i in 0..3 {
        m[(i, i)] = effort;
        m[(6 + i, 6 + i)] = damping;
        m[(9 + i, 9 + i)] = 0.05;
        m[(i, 6 + i)] = 0.1;
        m[(6 + i, i)] = 0.1;
        mf[(i, i)] = 10.0;
    }
    LqrModel::new(base.dynamics().clone(), m, mf).unwrap()
}

#[test]
fn hand_model_long_horizons_fast_equals_brute_force() {
    // The thesis's setting: hand model, a 100-step observed prefix, durations up to 350 with a
    // largest duration of 400 (long backward passes: the prefix sums and H_k run far).
    let base = hand::initial_model(0.1, 0.0).unwrap();
    let models: Vec<LqrModel> = [(1.0, 0.5), (2.0, 0.2), (4.0, 1.0)]
        .iter()
        .map(|&(e, d)| hand_costs(&base, e, d))
        .collect();
    let goal = hand::goal([0.8, -0.4, 0.3]);
    let start = hand::state([-0.5, 0.2, 0.0], [0.0; 3], [0.0; 3]);
    let demo = Policy::new(&models[1], 300, &goal)
        .unwrap()
        .sample_many(&start, 1, 3)
        .unwrap()
        .remove(0);
    let obs = Observation::new(
        demo.states().columns(0, 101).into_owned(),
        demo.actions().columns(0, 100).into_owned(),
    )
    .unwrap();
    let predictor = Predictor::new(
        models
            .into_iter()
            .map(|model| IntentionModel {
                model,
                avg_step_distance: 0.004,
            })
            .collect(),
        400,
        vec![0, 1, 2],
    )
    .unwrap();
    let mut r = rng(17);
    let mut candidates = vec![Candidate {
        goal: goal.clone(),
        intention: 1,
        duration: Some(300),
    }];
    for (i, duration) in [
        Some(100),
        Some(101),
        Some(180),
        Some(260),
        Some(349),
        Some(350),
        None,
        None,
        None,
    ]
    .into_iter()
    .enumerate()
    {
        let p = gaussian_vector(&mut r, 3, 0.7);
        candidates.push(Candidate {
            goal: hand::goal([p[0], p[1], p[2]]),
            intention: i % 3,
            duration,
        });
    }
    let fast = predictor
        .posterior(&obs, &candidates, &FlatPrior, &[])
        .unwrap();
    let slow = predictor
        .posterior_exhaustive(&obs, &candidates, &FlatPrior, &[])
        .unwrap();
    assert_eq!(fast.hypotheses, slow.hypotheses);
    assert!(fast.hypotheses.iter().any(|h| h.duration > 300));
    for (h, (a, b)) in fast
        .hypotheses
        .iter()
        .zip(fast.log_likelihood.iter().zip(&slow.log_likelihood))
    {
        assert!(
            (a - b).abs() < 1e-8 * (1.0 + b.abs()),
            "T = {}: fast {a} vs brute force {b}",
            h.duration
        );
    }
    for (a, b) in fast.probabilities.iter().zip(&slow.probabilities) {
        assert!((a - b).abs() < 1e-9, "posterior {a} vs {b}");
    }
}

/// The observation of the first `t` steps of a trajectory.
fn prefix(states: &DMatrix<f64>, actions: &DMatrix<f64>, t: usize) -> Observation {
    Observation::new(
        states.columns(0, t + 1).into_owned(),
        actions.columns(0, t).into_owned(),
    )
    .unwrap()
}

fn bits(x: &[f64]) -> Vec<u64> {
    x.iter().map(|v| v.to_bits()).collect()
}

/// `StreamingPosterior` against a fresh `posterior(..).tempered(beta)` per call, bit for bit.
fn assert_stream_matches(
    stream: &mut StreamingPosterior<'_>,
    predictor: &Predictor,
    obs: &Observation,
    candidates: &[Candidate],
    prior: &dyn Prior,
    previous: &[usize],
    beta: f64,
) {
    stream
        .update(obs, candidates, prior, previous, beta)
        .unwrap();
    let reference = predictor
        .posterior(obs, candidates, prior, previous)
        .unwrap()
        .tempered(beta)
        .unwrap();
    assert_eq!(
        bits(stream.log_likelihood()),
        bits(&reference.log_likelihood)
    );
    assert_eq!(bits(stream.log_prior()), bits(&reference.log_prior));
    assert_eq!(bits(stream.log_posterior()), bits(&reference.log_posterior));
    assert_eq!(bits(stream.probabilities()), bits(&reference.probabilities));
    let durations: Vec<usize> = reference.hypotheses.iter().map(|h| h.duration).collect();
    assert_eq!(stream.durations(), &durations[..]);
    assert_eq!(stream.argmax(), reference.argmax());
    assert_eq!(stream.to_posterior(candidates), reference);
}

/// `setup`'s models and candidates (some goals sparse) with the whole sampled trajectory
/// (`steps` steps).
fn trajectory(
    seed: u64,
    n: usize,
    m: usize,
    steps: usize,
) -> (Predictor, DMatrix<f64>, DMatrix<f64>, Vec<Candidate>) {
    let (predictor, demo, candidates) = fixture(seed, n, m, steps, true);
    (
        predictor,
        demo.states().columns(0, steps + 1).into_owned(),
        demo.actions().columns(0, steps).into_owned(),
        candidates,
    )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(16))]

    /// Growing prefixes (sweeps continued), repeated prefixes (sweeps reused), a shorter
    /// prefix and another trajectory (sweeps restarted), for action sizes that take every
    /// sweep path (fixed sizes 1-4, the general loop for 5).
    #[test]
    fn streaming_posterior_equals_posterior_then_tempered_bit_for_bit(
        seed in any::<u64>(), n in 2usize..=7, m in 1usize..=5, beta in 0.01f64..=1.0,
    ) {
        let (predictor, states, actions, candidates) = trajectory(seed, n, m, 12);
        let markov = MarkovPrior::from_sequences(3, &[vec![0, 1, 2, 0, 1, 1]], 0.5).unwrap();
        let prior = ProductPrior(DistancePrior::new(0.7, vec![0, 1]).unwrap(), markov);
        let mut stream = StreamingPosterior::new(&predictor);
        for t in [0, 3, 3, 7, 12, 5, 9] {
            assert_stream_matches(&mut stream, &predictor, &prefix(&states, &actions, t), &candidates, &prior, &[0, 1], beta);
        }
        // Another trajectory of the same length: every sweep starts again.
        let moved = states.map(|x| x + 0.25);
        assert_stream_matches(&mut stream, &predictor, &prefix(&moved, &actions, 12), &candidates, &FlatPrior, &[], 1.0);
        assert_stream_matches(&mut stream, &predictor, &prefix(&states, &actions, 12), &candidates[..5], &prior, &[2], beta);
    }
}

#[test]
fn streaming_posterior_on_the_hand_model_equals_posterior_bit_for_bit() {
    // The hand model's sizes (3 actions, 10 states) take the sweep kept in registers.
    let base = hand::initial_model(0.1, 0.0).unwrap();
    let models: Vec<LqrModel> = [(1.0, 0.5), (2.0, 0.2)]
        .iter()
        .map(|&(e, d)| hand_costs(&base, e, d))
        .collect();
    let goal = hand::goal([0.8, -0.4, 0.3]);
    let start = hand::state([-0.5, 0.2, 0.0], [0.0; 3], [0.0; 3]);
    let demo = Policy::new(&models[1], 60, &goal)
        .unwrap()
        .sample_many(&start, 1, 3)
        .unwrap()
        .remove(0);
    let predictor = Predictor::new(
        models
            .into_iter()
            .map(|model| IntentionModel {
                model,
                avg_step_distance: 0.02,
            })
            .collect(),
        120,
        vec![0, 1, 2],
    )
    .unwrap();
    let mut r = rng(5);
    let candidates: Vec<Candidate> = (0..16)
        .map(|i| {
            let p = gaussian_vector(&mut r, 3, 0.7);
            Candidate {
                goal: hand::goal([p[0], p[1], p[2]]),
                intention: i % 2,
                duration: None,
            }
        })
        .collect();
    let markov = MarkovPrior::from_sequences(3, &[vec![0, 1, 0, 1, 1]], 0.1).unwrap();
    let prior = ProductPrior(DistancePrior::new(2.0, vec![0, 1, 2]).unwrap(), markov);
    let mut stream = StreamingPosterior::new(&predictor);
    for t in [6, 12, 18, 24, 30, 60] {
        let obs = prefix(demo.states(), demo.actions(), t);
        assert_stream_matches(
            &mut stream,
            &predictor,
            &obs,
            &candidates,
            &prior,
            &[2, 0],
            0.05,
        );
    }
}

#[test]
fn streaming_posterior_reports_the_errors_of_posterior() {
    let (predictor, obs, candidates, _) = setup(3, 3, 2, 4);
    let mut stream = StreamingPosterior::new(&predictor);
    for bad in [0.0, -1.0, f64::NAN, f64::INFINITY] {
        assert!(
            stream
                .update(&obs, &candidates, &FlatPrior, &[], bad)
                .is_err()
        );
    }
    assert!(stream.update(&obs, &[], &FlatPrior, &[], 1.0).is_err());
    let mut wrong = candidates.clone();
    wrong[2].intention = 7;
    assert!(stream.update(&obs, &wrong, &FlatPrior, &[], 1.0).is_err());
    assert!(predictor.posterior(&obs, &wrong, &FlatPrior, &[]).is_err());
    wrong[2].intention = 0;
    wrong[2].duration = Some(1);
    assert!(stream.update(&obs, &wrong, &FlatPrior, &[], 1.0).is_err());
    // Still usable after the errors.
    assert_stream_matches(
        &mut stream,
        &predictor,
        &obs,
        &candidates,
        &FlatPrior,
        &[],
        0.3,
    );
}

/// Random next-target inputs: a tempered posterior over `setup`'s candidates, points over
/// its distance dimensions with anchors (three anchors, moved by `shift`), next points.
fn next_target_case(
    seed: u64,
    shift: f64,
) -> (Posterior, Vec<Hypothesis>, TargetPoints, TargetPoints) {
    let (predictor, obs, mut candidates, _) = setup(seed, 3, 2, 6);
    let mut r = rng(seed.wrapping_add(77));
    let anchor = |a: usize| [shift * (a as f64 + 1.0), -0.5 * a as f64 + shift, 0.3];
    let current_offsets: Vec<[f64; 3]> = (0..candidates.len())
        .map(|_| {
            let g = gaussian_vector(&mut r, 3, 0.2);
            [g[0], g[1], g[2]]
        })
        .collect();
    let mut current = TargetPoints::new(3);
    for (i, (c, o)) in candidates.iter_mut().zip(&current_offsets).enumerate() {
        let a = anchor(i % 3);
        let p: [f64; 3] = std::array::from_fn(|d| a[d] + o[d]);
        for (d, x) in p.iter().enumerate() {
            c.goal[d] = *x;
        }
        current.push_anchored(&p, i % 3, o, c.intention).unwrap();
    }
    let post = predictor
        .posterior(&obs, &candidates, &FlatPrior, &[])
        .unwrap()
        .tempered(0.2)
        .unwrap();
    let mut next = TargetPoints::new(3);
    let mut next_hyps = Vec::new();
    for i in 0..14 {
        let g = gaussian_vector(&mut r, 3, 0.2);
        let o = [g[0], g[1], g[2]];
        let a = anchor(i % 4);
        let p: [f64; 3] = std::array::from_fn(|d| a[d] + o[d]);
        // Anchor 3 is nobody's current anchor; some next points have none.
        if i % 5 == 4 {
            next.push(&p, i % 4).unwrap();
        } else {
            next.push_anchored(&p, i % 4, &o, i % 4).unwrap();
        }
        next_hyps.push(Hypothesis {
            goal: DVector::from_vec(vec![p[0], p[1], p[2]]),
            intention: i % 4,
            duration: 1,
            clamped_from: None,
        });
    }
    (post, next_hyps, current, next)
}

/// The reference: `Posterior::next_target` with the same transition as a closure.
fn reference_next_target(
    post: &Posterior,
    next: &[Hypothesis],
    table: &[f64],
    symbols: usize,
    alpha: f64,
) -> Vec<f64> {
    post.next_target(next, |h, nh| {
        let markov = if h.intention < symbols && nh.intention < symbols {
            table[h.intention * symbols + nh.intention]
        } else {
            f64::NEG_INFINITY
        };
        let d: f64 = (0..3)
            .map(|i| (h.goal[i] - nh.goal[i]).powi(2))
            .sum::<f64>()
            .sqrt();
        markov - alpha * d
    })
    .unwrap()
}

fn assert_close(a: &[f64], b: &[f64], tol: f64) {
    assert_eq!(a.len(), b.len());
    for (x, y) in a.iter().zip(b) {
        assert!((x - y).abs() <= tol * y.abs().max(1e-300), "{x} vs {y}");
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(24))]

    /// Against `Posterior::next_target` (log-sum-exp per next target), with an impossible
    /// transition (`-inf`) and an intention outside the table; and the cached kernel of the
    /// shared-anchor pairs reused after the anchors moved.
    #[test]
    fn markov_distance_next_target_equals_the_log_sum_exp_mixture(
        seed in any::<u64>(), alpha in 0.0f64..=30.0, shift in -2.0f64..=2.0,
    ) {
        let symbols = 3;
        let mut r = rng(seed);
        let mut table: Vec<f64> = (0..symbols * symbols).map(|_| -3.0 * rng_unit(&mut r)).collect();
        table[1] = f64::NEG_INFINITY;
        let tr = MarkovDistanceTransition::new(table.clone(), symbols, alpha).unwrap();
        let (post, next_hyps, current, next) = next_target_case(seed, 0.0);
        let reference = reference_next_target(&post, &next_hyps, &table, symbols, alpha);
        let mut out = Vec::new();
        tr.next_target(&post.log_posterior, &current, &next, &mut out).unwrap();
        assert_close(&out, &reference, 1e-13);
        prop_assert!((out.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        // Intention 3 is outside the table: probability 0.
        for (p, h) in out.iter().zip(&next_hyps) {
            if h.intention == 3 {
                prop_assert_eq!(p.to_bits(), 0u64);
            }
        }
        // The cache: fill it, move the anchors (same offsets), reuse it.
        let mut cache = NextTargetCache::new();
        tr.next_target_cached(&post.log_posterior, &current, &next, &mut cache, &mut out).unwrap();
        assert_close(&out, &reference, 1e-13);
        let (post2, next_hyps2, current2, next2) = next_target_case(seed, shift);
        let reference2 = reference_next_target(&post2, &next_hyps2, &table, symbols, alpha);
        tr.next_target_cached(&post2.log_posterior, &current2, &next2, &mut cache, &mut out).unwrap();
        assert_close(&out, &reference2, 1e-13);
        let mut fresh = Vec::new();
        tr.next_target(&post2.log_posterior, &current2, &next2, &mut fresh).unwrap();
        prop_assert_eq!(bits(&out), bits(&fresh));
    }
}

fn rng_unit(r: &mut impl rand::Rng) -> f64 {
    r.random::<f64>()
}

#[test]
fn next_target_cache_notices_changed_offsets_and_alpha() {
    let table = vec![-1.0, -2.0, -0.5, -0.1, -3.0, -1.5, -0.7, -0.2, -2.2];
    let (post, next_hyps, current, next) = next_target_case(4, 0.5);
    let mut cache = NextTargetCache::new();
    let mut out = Vec::new();
    for alpha in [1.0, 3.0] {
        let tr = MarkovDistanceTransition::new(table.clone(), 3, alpha).unwrap();
        tr.next_target_cached(&post.log_posterior, &current, &next, &mut cache, &mut out)
            .unwrap();
        assert_close(
            &out,
            &reference_next_target(&post, &next_hyps, &table, 3, alpha),
            1e-13,
        );
    }
    // Other offsets with the same anchors and intentions (another seed's points).
    let (post2, next_hyps2, current2, next2) = next_target_case(9, 0.5);
    let tr = MarkovDistanceTransition::new(table.clone(), 3, 3.0).unwrap();
    tr.next_target_cached(
        &post2.log_posterior,
        &current2,
        &next2,
        &mut cache,
        &mut out,
    )
    .unwrap();
    assert_close(
        &out,
        &reference_next_target(&post2, &next_hyps2, &table, 3, 3.0),
        1e-13,
    );
}

#[test]
fn next_target_falls_back_to_log_space_when_sums_underflow() {
    // Next points 400 m away with alpha = 5: every exp(-alpha d) underflows.
    let (post, mut next_hyps, current, _) = next_target_case(2, 0.0);
    let mut next = TargetPoints::new(3);
    for (i, h) in next_hyps.iter_mut().enumerate() {
        h.goal[0] += 400.0 + i as f64 * 0.01;
        let p = [h.goal[0], h.goal[1], h.goal[2]];
        next.push(&p, h.intention).unwrap();
    }
    let table = vec![-1.0; 9];
    let tr = MarkovDistanceTransition::new(table.clone(), 3, 5.0).unwrap();
    let mut out = Vec::new();
    tr.next_target(&post.log_posterior, &current, &next, &mut out)
        .unwrap();
    let reference = reference_next_target(&post, &next_hyps, &table, 3, 5.0);
    assert!(reference.iter().any(|p| *p > 0.01), "{reference:?}");
    assert_close(&out, &reference, 1e-9);
}

#[test]
fn next_target_inputs_are_checked() {
    let (post, _, current, next) = next_target_case(1, 0.0);
    assert!(MarkovDistanceTransition::new(vec![0.0; 8], 3, 1.0).is_err());
    assert!(MarkovDistanceTransition::new(vec![f64::NAN; 9], 3, 1.0).is_err());
    assert!(MarkovDistanceTransition::new(vec![f64::INFINITY; 9], 3, 1.0).is_err());
    assert!(MarkovDistanceTransition::new(vec![0.0; 9], 3, -1.0).is_err());
    assert!(MarkovDistanceTransition::new(vec![0.0; 9], 3, f64::NAN).is_err());
    let tr = MarkovDistanceTransition::new(vec![f64::NEG_INFINITY; 9], 3, 1.0).unwrap();
    let mut out = Vec::new();
    // Every transition impossible.
    assert!(
        tr.next_target(&post.log_posterior, &current, &next, &mut out)
            .is_err()
    );
    let tr = MarkovDistanceTransition::new(vec![0.0; 9], 3, 1.0).unwrap();
    assert!(
        tr.next_target(&post.log_posterior[1..], &current, &next, &mut out)
            .is_err()
    );
    assert!(
        tr.next_target(
            &post.log_posterior,
            &current,
            &TargetPoints::new(3),
            &mut out
        )
        .is_err()
    );
    assert!(
        tr.next_target(
            &post.log_posterior,
            &current,
            &TargetPoints::new(2),
            &mut out
        )
        .is_err()
    );
    let mut nan = post.log_posterior.clone();
    nan[0] = f64::NAN;
    assert!(tr.next_target(&nan, &current, &next, &mut out).is_err());
    let mut p = TargetPoints::new(3);
    assert!(p.push(&[0.0; 2], 0).is_err());
    assert!(p.push_anchored(&[0.0; 3], 1, &[0.0; 2], 0).is_err());
    assert!(
        p.push_anchored(&[0.0; 3], usize::MAX, &[0.0; 3], 0)
            .is_err()
    );
    assert!(p.is_empty());
    p.push(&[1.0, 2.0, 3.0], 2).unwrap();
    assert_eq!((p.len(), p.dim(), p.intentions()), (1, 3, &[2][..]));
    assert_eq!(p.coordinate(1), &[2.0]);
    let from = TargetPoints::from_hypotheses(&post.hypotheses, &[0, 1, 2]).unwrap();
    assert_eq!(from.len(), post.hypotheses.len());
    assert!(TargetPoints::from_hypotheses(&post.hypotheses, &[0, 9]).is_err());
    p.clear();
    assert!(p.is_empty() && p.dim() == 3);
}
