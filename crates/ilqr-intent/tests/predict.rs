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
    Candidate, DistancePrior, FlatPrior, Hypothesis, IntentionModel, LqrModel, MarkovPrior,
    Observation, Policy, Predictor, Prior, ProductPrior, hand,
};
use nalgebra::DMatrix;
use proptest::prelude::*;

fn setup(
    seed: u64,
    n: usize,
    m: usize,
    observed: usize,
) -> (Predictor, Observation, Vec<Candidate>, usize) {
    let mut r = rng(seed);
    // Intentions share the dynamics (required by the predictor) and differ in their costs.
    let base = random_model(&mut r, n, m);
    let models: Vec<_> = (0..3).map(|_| random_costs_like(&mut r, &base)).collect();
    let goal = gaussian_vector(&mut r, n, 1.0);
    let horizon = observed + 5;
    let policy = Policy::new(&models[1], horizon, &goal).unwrap();
    let demo = policy
        .sample(&gaussian_vector(&mut r, n, 1.0), &mut r)
        .unwrap();
    let obs = Observation::new(
        demo.states().columns(0, observed + 1).into_owned(),
        demo.actions().columns(0, observed).into_owned(),
    )
    .unwrap();
    let predictor = Predictor::new(
        models
            .into_iter()
            .map(|model| IntentionModel {
                model,
                avg_step_distance: 0.3,
            })
            .collect(),
        observed + 20,
        vec![0, 1],
    )
    .unwrap();
    let mut candidates = vec![Candidate {
        goal,
        intention: 1,
        duration: Some(horizon),
    }];
    for i in 0..11 {
        candidates.push(Candidate {
            goal: gaussian_vector(&mut r, n, 1.0),
            intention: i % 3,
            duration: if i % 2 == 0 { None } else { Some(observed + i) },
        });
    }
    (predictor, obs, candidates, horizon)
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
