//! Criterion benchmarks: `cargo bench -p ilqr-intent`.
//!
//! - `posterior/100_steps_100_hypotheses`: the eq. 6.7 posterior of one 100-step partial
//!   hand trajectory over 100 (goal, intention, duration) candidates (3 intentions, durations
//!   inferred from distance, so most candidates have their own duration). Target < 1 ms.
//! - `posterior/precompute_3_intentions_400_steps`: `Predictor::new` alone, the per-intention
//!   tables (quadratic pass, feed-forward maps, prefix sums) for 3 hand intentions to 400
//!   steps (parallel over intentions on the rayon pool), to set next to the thesis's 1.05 s
//!   precomputation.
//! - `fit/100_demos_100_steps`: fitting one hand intention model on 100 demonstrations of
//!   100 steps with the default parameters (500 full-batch iterations). Target < 5 s.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use ilqr_intent::{
    Candidate, Demonstration, FitParams, FitSpec, FlatPrior, IntentionModel, LqrModel, Observation,
    Policy, Predictor, hand,
};
use nalgebra::DMatrix;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn hand_truth(effort: f64) -> LqrModel {
    let base = hand::initial_model(0.1, 0.0).expect("hand model");
    let mut m = DMatrix::zeros(13, 13);
    let mut mf = DMatrix::zeros(10, 10);
    for i in 0..3 {
        m[(i, i)] = effort;
        m[(6 + i, 6 + i)] = 0.5;
        m[(9 + i, 9 + i)] = 0.05;
        mf[(i, i)] = 10.0;
    }
    LqrModel::new(base.dynamics().clone(), m, mf).expect("valid")
}

fn demos(model: &LqrModel, count: usize, horizon: usize, seed: u64) -> Vec<Demonstration> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..count)
        .map(|_| {
            let mut r = || rng.random::<f64>() * 2.0 - 1.0;
            let goal = hand::goal([r(), r(), r()]);
            let start = hand::state([r(), r(), r()], [0.0; 3], [0.0; 3]);
            let policy = Policy::new(model, horizon, &goal).expect("policy");
            policy.sample(&start, &mut rng).expect("sample")
        })
        .collect()
}

fn bench_posterior(c: &mut Criterion) {
    let models: Vec<LqrModel> = [1.0, 2.0, 4.0].iter().map(|&e| hand_truth(e)).collect();
    let demo = demos(&models[1], 1, 160, 1).remove(0);
    let obs = Observation::new(
        demo.states().columns(0, 101).into_owned(),
        demo.actions().columns(0, 100).into_owned(),
    )
    .expect("observation");
    let intentions: Vec<IntentionModel> = models
        .into_iter()
        .map(|model| IntentionModel {
            model,
            avg_step_distance: 0.01,
        })
        .collect();
    let predictor = Predictor::new(intentions.clone(), 400, vec![0, 1, 2]).expect("predictor");
    let mut rng = ChaCha8Rng::seed_from_u64(2);
    let candidates: Vec<Candidate> = (0..100)
        .map(|i| Candidate {
            goal: hand::goal([
                rng.random::<f64>() * 2.0 - 1.0,
                rng.random::<f64>() * 2.0 - 1.0,
                rng.random::<f64>() * 2.0 - 1.0,
            ]),
            intention: i % 3,
            duration: None,
        })
        .collect();
    let post = predictor
        .posterior(&obs, &candidates, &FlatPrior, &[])
        .expect("posterior");
    let mut durations: Vec<(usize, usize)> = post
        .hypotheses
        .iter()
        .map(|h| (h.intention, h.duration))
        .collect();
    durations.sort_unstable();
    durations.dedup();
    eprintln!("distinct (intention, duration) pairs: {}", durations.len());
    let mut group = c.benchmark_group("posterior");
    group.bench_function("100_steps_100_hypotheses", |b| {
        b.iter(|| {
            black_box(
                predictor
                    .posterior(&obs, &candidates, &FlatPrior, &[])
                    .expect("posterior"),
            )
        });
    });
    group.bench_function("precompute_3_intentions_400_steps", |b| {
        b.iter(|| {
            black_box(Predictor::new(intentions.clone(), 400, vec![0, 1, 2]).expect("predictor"))
        });
    });
    group.finish();
}

fn bench_fit(c: &mut Criterion) {
    let truth = hand_truth(2.0);
    let train = demos(&truth, 100, 100, 3);
    let (mask_m, mask_f) = hand::masks();
    let spec =
        FitSpec::new(hand::initial_model(0.1, 0.0).expect("hand"), mask_m, mask_f).expect("spec");
    let params = FitParams::default().validate().expect("defaults");
    let mut group = c.benchmark_group("fit");
    group.sample_size(10);
    group.measurement_time(std::time::Duration::from_secs(20));
    group.bench_function("100_demos_100_steps", |b| {
        b.iter(|| black_box(params.fit(&spec, &train).expect("fit")));
    });
    group.finish();
}

criterion_group!(benches, bench_posterior, bench_fit);
criterion_main!(benches);
