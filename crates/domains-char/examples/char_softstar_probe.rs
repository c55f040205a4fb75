//! SoftStar on real Omniglot skeletons: how much work a converged (or work-capped) inference
//! takes, for profiling and for tuning the heuristic.
//!
//! ```sh
//! cargo run --release -p domains-char --example char_softstar_probe -- [ALPHABET_DIR] [--n N] [--scale S] [--max-pops P] [--eps E] [--dive STEPS]
//! ```
//!
//! Runs SoftStar (expected features on, as in training) on `N` (default 40) drawings
//! spread evenly over the alphabet folder (every `len / N`-th), at the character experiment's starting
//! weights multiplied by `S` (default 1; larger values stand in for sharper learned weights),
//! and prints per drawing the pops, whether it converged, the bound and the time, then totals.

use std::path::{Path, PathBuf};
use std::time::Instant;

use domains_char::{CharDemo, CharProcess, CharState, NUM_FEATURES, SkeletonParams, load_alphabet};
use ioc_core::CostToGoBound;
use softstar::SoftStarParams;

fn default_dir() -> PathBuf {
    std::env::var_os("IOC_DATASETS")
        .map_or_else(
            || Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/datasets"),
            PathBuf::from,
        )
        .join("omniglot-latin")
}

fn main() {
    let mut dir = default_dir();
    let (mut n, mut scale, mut max_pops, mut eps, mut dive) =
        (40usize, 1.0f64, None, 1e-2f64, 0usize);
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        let mut value = || args.next().expect("a value after the flag");
        match a.as_str() {
            "--n" => n = value().parse().expect("--n N"),
            "--scale" => scale = value().parse().expect("--scale S"),
            "--max-pops" => max_pops = Some(value().parse().expect("--max-pops P")),
            "--eps" => eps = value().parse().expect("--eps E"),
            "--dive" => dive = value().parse().expect("--dive STEPS"),
            _ => dir = PathBuf::from(a),
        }
    }
    let alphabet = load_alphabet(&dir).expect("the alphabet loads");
    // The character experiment's theta0 (xtask/src/experiments/char/mod.rs).
    let mut theta = vec![0.5; NUM_FEATURES];
    theta[domains_char::features::DRAW + 8] = 5.0;
    theta[domains_char::features::LIFT + 8] = 8.0;
    for t in &mut theta {
        *t *= scale;
    }
    let engine = SoftStarParams {
        max_pops,
        dive_steps: dive,
        ..SoftStarParams::new(eps)
    }
    .validate()
    .expect("valid parameters");
    let (mut pops, mut seconds, mut converged, mut runs) = (0u64, 0.0f64, 0usize, 0usize);
    let mut max_seconds = 0.0f64;
    let stride = (alphabet.drawings.len() / n.max(1)).max(1);
    for d in alphabet.drawings.iter().step_by(stride).take(n) {
        let Ok((skeleton, _, _)) = CharDemo::from_drawing(&d.drawing, &SkeletonParams::default())
        else {
            continue;
        };
        let edges = skeleton.edges().len();
        let nodes = skeleton.nodes().len();
        let process = CharProcess::new(skeleton);
        let h0 = process.cost_to_go_bound(&CharState::START, &theta);
        let t0 = Instant::now();
        let result = engine.run(&process, &theta);
        let dt = t0.elapsed().as_secs_f64();
        match result {
            Ok(inf) => {
                println!(
                    "{:>12} |V| {nodes:>2} |E| {edges:>2}: pops {:>7} converged {:5} ln Z {:>9.3} gap at start {:>6.2} bound {:>9.3e} {dt:.3} s",
                    format!("{}/{}", d.character, d.drawer),
                    inf.expanded,
                    inf.converged,
                    inf.log_partition,
                    -inf.log_partition - h0,
                    inf.bound
                );
                pops += inf.expanded;
                converged += usize::from(inf.converged);
            }
            Err(e) => println!("{}/{}: error {e}", d.character, d.drawer),
        }
        runs += 1;
        seconds += dt;
        max_seconds = max_seconds.max(dt);
    }
    println!(
        "{runs} runs: {converged} converged, {pops} pops, {seconds:.2} s ({:.1} us/pop, mean {:.3} s, max {max_seconds:.3} s)",
        seconds / pops.max(1) as f64 * 1e6,
        seconds / runs.max(1) as f64
    );
}
