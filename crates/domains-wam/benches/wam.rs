//! Criterion benchmarks: `cargo bench -p domains-wam`.
//!
//! Per-configuration costs on a generated scene with 10 obstacle boxes (plus table and
//! target), over 1024 configurations uniform in the joint limits:
//! - `fk/all_frames`: forward kinematics of all 8 frames;
//! - `fk/pose`: frames plus the 6 capsules in world coordinates;
//! - `collision/config`: the full boolean check (FK, broad phase, exact narrow phase, self
//!   pairs), early exit — the roadmap's node test (target: about a microsecond);
//! - `collision/config_free`: the same on collision-free configurations only (no early exit,
//!   the worst case);
//! - `clearance/exact`: all exact distances of one pose (features, certified checks);
//! - `edge/discrete_1cm`, `edge/discrete_5cm`, `edge/certified`: one joint-space segment
//!   between two free configurations about 0.5 rad apart per joint (roadmap edge checks).

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use domains_wam::{Arm, CollisionWorld, Config, SceneParams, Task, generate_scene};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

fn world() -> CollisionWorld {
    let params = SceneParams {
        min_obstacles: 10,
        max_obstacles: 10,
        ..SceneParams::default()
    }
    .validate()
    .expect("params");
    let arm = Arm::wam();
    let scene = generate_scene(&arm, Task::ApproachRight, &params, 3).expect("scene");
    CollisionWorld::new(arm, &scene, 0.0).expect("world")
}

fn configs(world: &CollisionWorld, n: usize, free_only: bool, seed: u64) -> Vec<Config> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let q = world.arm().limits().sample(&mut rng);
        if !free_only || !world.in_collision(&q) {
            out.push(q);
        }
    }
    out
}

fn edges(world: &CollisionWorld, n: usize) -> Vec<(Config, Config)> {
    let mut rng = ChaCha8Rng::seed_from_u64(9);
    let limits = *world.arm().limits();
    let mut out = Vec::with_capacity(n);
    while out.len() < n {
        let a = limits.sample(&mut rng);
        let mut b = *a.as_array();
        for v in &mut b {
            *v += rng.random_range(-0.5..0.5);
        }
        let b = limits.clamp(&Config::new(b).expect("finite"));
        if !world.in_collision(&a) && !world.in_collision(&b) {
            out.push((a, b));
        }
    }
    out
}

fn bench_kinematics(c: &mut Criterion) {
    let w = world();
    let qs = configs(&w, 1024, false, 1);
    let arm = w.arm().clone();
    let mut i = 0;
    c.bench_function("fk/all_frames", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(arm.frames(black_box(&qs[i])))
        });
    });
    c.bench_function("fk/pose", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(arm.pose(black_box(&qs[i])))
        });
    });
}

fn bench_collision(c: &mut Criterion) {
    let w = world();
    let all = configs(&w, 1024, false, 2);
    let free = configs(&w, 1024, true, 3);
    let mut i = 0;
    c.bench_function("collision/config", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(w.in_collision(black_box(&all[i])))
        });
    });
    c.bench_function("collision/config_free", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(w.in_collision(black_box(&free[i])))
        });
    });
    let poses: Vec<_> = all.iter().map(|q| w.arm().pose(q)).collect();
    c.bench_function("clearance/exact", |b| {
        b.iter(|| {
            i = (i + 1) & 1023;
            black_box(w.clearance(black_box(&poses[i])))
        });
    });
}

fn bench_edges(c: &mut Criterion) {
    let w = world();
    let es = edges(&w, 256);
    let mut i = 0;
    for (name, res) in [("edge/discrete_1cm", 0.01), ("edge/discrete_5cm", 0.05)] {
        c.bench_function(name, |b| {
            b.iter(|| {
                i = (i + 1) & 255;
                let (a, e) = &es[i];
                black_box(w.motion_free(a, e, res))
            });
        });
    }
    c.bench_function("edge/certified", |b| {
        b.iter(|| {
            i = (i + 1) & 255;
            let (a, e) = &es[i];
            black_box(w.motion_free_certified(a, e, 1e-4))
        });
    });
}

criterion_group!(benches, bench_kinematics, bench_collision, bench_edges);
criterion_main!(benches);
