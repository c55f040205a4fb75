//! Generates the simulated demonstration data set (default: the thesis's 3 tasks x 4 users x
//! 16 demonstrations) and reports time, attempts, clearances, task scores and smoothness.
//!
//! ```text
//! cargo run --release -p domains-wam --example demonstrations -- [--users N] [--demos N]
//!     [--seed S] [--out DIR]
//! ```
//! With `--out`, the set is written there ([`write_dataset`]), re-loaded and compared.

use std::time::Instant;

use domains_wam::demonstrator::{
    Dataset, DatasetParams, DemoStats, default_users, generate_dataset, load_dataset, measure,
    write_dataset,
};
use domains_wam::{Arm, Task, TaskParams};

fn stats(v: &[f64]) -> (f64, f64, f64) {
    let min = v.iter().copied().fold(f64::INFINITY, f64::min);
    let max = v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    (min, v.iter().sum::<f64>() / v.len() as f64, max)
}

/// Prints the measurements of one task's demonstrations, over all and per user.
fn report(arm: &Arm, dataset: &Dataset, task: Task) -> Result<(), Box<dyn std::error::Error>> {
    let task_params = TaskParams::default().validate()?;
    let records: Vec<_> = dataset.task(task).collect();
    if records.is_empty() {
        return Ok(());
    }
    let measured: Vec<DemoStats> = records
        .iter()
        .map(|r| measure(arm, &r.demonstration, &task_params))
        .collect::<Result<_, _>>()?;
    let attempts: Vec<f64> = records.iter().map(|r| r.attempts as f64).collect();
    let first_try = records.iter().filter(|r| r.attempts == 1).count();
    let col = |f: fn(&DemoStats) -> f64| measured.iter().map(f).collect::<Vec<_>>();
    println!("\n{} ({} demonstrations)", task.name(), records.len());
    let (_, a_mean, a_max) = stats(&attempts);
    println!(
        "  attempts: mean {a_mean:.2}, max {a_max}, accepted at the first attempt {first_try}/{}",
        records.len()
    );
    let ok = measured
        .iter()
        .filter(|s| s.collision_free && s.completes_task)
        .count();
    println!(
        "  collision-free and completing the task: {ok}/{}",
        records.len()
    );
    for (label, values) in [
        ("task score", col(|s| s.score.value())),
        ("min clearance, all objects (m)", col(|s| s.min_clearance)),
        (
            "min clearance, obstacles (m)",
            col(|s| s.min_obstacle_clearance),
        ),
        (
            "mean clearance, obstacles (m)",
            col(|s| s.mean_obstacle_clearance),
        ),
        ("min self distance (m)", col(|s| s.min_self_distance)),
        ("steps", col(|s| s.steps as f64)),
        ("duration (s)", col(|s| s.duration)),
        ("max joint speed (rad/s)", col(|s| s.max_velocity)),
        (
            "max joint acceleration (rad/s^2)",
            col(|s| s.max_acceleration),
        ),
        ("end-effector path (m)", col(|s| s.ee_path_length)),
    ] {
        let (lo, mean, hi) = stats(&values);
        println!("  {label:34} min {lo:8.4}  mean {mean:8.4}  max {hi:8.4}");
    }
    // Per user: the style shows in the numbers.
    for (u, user) in dataset.users.iter().enumerate() {
        let mine: Vec<&DemoStats> = records
            .iter()
            .zip(&measured)
            .filter(|(r, _)| r.user == u)
            .map(|(_, s)| s)
            .collect();
        if mine.is_empty() {
            continue;
        }
        let mean =
            |f: fn(&DemoStats) -> f64| mine.iter().map(|s| f(s)).sum::<f64>() / mine.len() as f64;
        println!(
            "  user {u} {:18} score {:.3}  obstacle clearance min {:.3} mean {:.3}  duration {:5.2} s  path {:.2} m  elbow {:.3} m",
            user.name,
            mean(|s| s.score.value()),
            mean(|s| s.min_obstacle_clearance),
            mean(|s| s.mean_obstacle_clearance),
            mean(|s| s.duration),
            mean(|s| s.ee_path_length),
            mean(|s| s.mean_elbow_height),
        );
    }
    Ok(())
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut params = DatasetParams::default();
    let mut out = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().ok_or(format!("{a} needs a value"));
        match a.as_str() {
            "--users" => {
                let n: usize = value()?.parse()?;
                params.users = default_users().into_iter().take(n).collect();
            }
            "--demos" => params.demos_per_user = value()?.parse()?,
            "--seed" => params.seed = value()?.parse()?,
            "--out" => out = Some(std::path::PathBuf::from(value()?)),
            other => return Err(format!("unknown argument {other}").into()),
        }
    }
    let arm = Arm::wam();
    let valid = params.validate()?;
    let started = Instant::now();
    let dataset = generate_dataset(&arm, &valid)?;
    let elapsed = started.elapsed().as_secs_f64();
    println!(
        "generated {} demonstrations ({} tasks x {} users x {}) in {elapsed:.2} s on {} threads",
        dataset.records.len(),
        valid.tasks().len(),
        valid.users().len(),
        valid.demos_per_user(),
        rayon::current_num_threads()
    );
    for task in Task::ALL {
        report(&arm, &dataset, task)?;
    }
    if let Some(dir) = out {
        let started = Instant::now();
        write_dataset(&dir, &dataset)?;
        let back = load_dataset(&dir)?;
        println!(
            "\nwrote and re-loaded {} in {:.2} s: identical = {}",
            dir.display(),
            started.elapsed().as_secs_f64(),
            back == dataset
        );
    }
    Ok(())
}
