//! Criterion benchmarks of the simulated demonstrators: `cargo bench -p domains-wam --bench
//! demonstrator`.
//!
//! - `demonstrate/<task>`: one complete demonstration (scene, via point, RRT-Connect,
//!   shortcutting, timing, trajectory optimisation, tremor, acceptance checks) of the first
//!   default user, from the data set's seed for index 0;
//! - `dataset/1x4x2`: 1 task (Approach-Right) x 4 users x 2 demonstrations, in parallel.

use std::hint::black_box;

use criterion::{Criterion, criterion_group, criterion_main};
use domains_wam::demonstrator::{
    DatasetParams, DemoParams, Demonstrator, default_users, demo_name, demo_seed, generate_dataset,
};
use domains_wam::{Arm, SceneParams, Task};

fn demonstrate(c: &mut Criterion) {
    let demonstrator = Demonstrator::new(
        Arm::wam(),
        SceneParams::default().validate().expect("scene"),
        DemoParams::default().validate().expect("demo"),
    );
    let user = &default_users()[0];
    let mut group = c.benchmark_group("demonstrate");
    group.sample_size(20);
    for task in Task::ALL {
        let seed = demo_seed(7, task, 0, 0);
        let name = demo_name(task, 0, 0);
        group.bench_function(task.name(), |b| {
            b.iter(|| {
                demonstrator
                    .demonstrate(black_box(task), user, seed, &name)
                    .expect("demonstration")
            });
        });
    }
    group.finish();
}

fn dataset(c: &mut Criterion) {
    let arm = Arm::wam();
    let params = DatasetParams {
        demos_per_user: 2,
        tasks: vec![Task::ApproachRight],
        ..DatasetParams::default()
    }
    .validate()
    .expect("params");
    let mut group = c.benchmark_group("dataset");
    group.sample_size(10);
    group.bench_function("1x4x2", |b| {
        b.iter(|| generate_dataset(&arm, black_box(&params)).expect("set"));
    });
    group.finish();
}

criterion_group!(benches, demonstrate, dataset);
criterion_main!(benches);
