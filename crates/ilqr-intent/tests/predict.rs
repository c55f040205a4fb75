//! Bayesian prediction (eq. 6.7): the posterior sums to 1 and equals the brute-force
//! recomputation without the goal precomputation, for every prior; priors, duration inference
//! and next-target prediction behave as specified.

#![allow(clippy::unwrap_used, reason = "tests")]

mod common;

use common::{gaussian_vector, random_model, rng};
use ilqr_intent::{
    Candidate, DistancePrior, FlatPrior, Hypothesis, IntentionModel, MarkovPrior, Observation,
    Policy, Predictor, Prior, ProductPrior,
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
    let models: Vec<_> = (0..3).map(|_| random_model(&mut r, n, m)).collect();
    let goal = gaussian_vector(&mut r, n, 1.0);
    let horizon = observed + 5;
    let policy = Policy::new(&models[1], horizon, &goal).unwrap();
    let demo = policy
        .sample(&gaussian_vector(&mut r, n, 1.0), &goal, &mut r)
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
    let _ = DMatrix::<f64>::zeros(1, 1);
}
