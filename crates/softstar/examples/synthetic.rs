//! SoftStar on the synthetic graphs of the thesis's Figure 4.2, against exact inference:
//!
//! ```text
//! cargo run -p softstar --release --example synthetic -- grid 300 0.75        # 300 x 300 grid
//! cargo run -p softstar --release --example synthetic -- full 5000 0.75 6.9   # batch width 6.9
//! ```
//!
//! Arguments: graph (`grid` or `full`), size, `alpha` (the heuristic is `alpha * h_soft`),
//! optional batch width in nats (default [`softstar::DEFAULT_BATCH_WIDTH`]), optional `sweep`
//! or `fixed` (only that mode: explore-and-sweep or fixed heuristic, forward only). Prints `ln Z`, the
//! bound, the true error and the work, forward and bidirectional, with and without bound refresh.
//! `SOFTSTAR_TIME_LIMIT=<seconds>` caps each run.

use ioc_core::exact::{self, ExactOptions, ExactSolution};
use ioc_core::synthetic::{FullGraph, GridGraph};
use ioc_core::{Guided, Model};
use softstar::{DEFAULT_BATCH_WIDTH, SoftStarParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let kind = args.next().unwrap_or_else(|| "grid".into());
    let size: u32 = args.next().map_or(Ok(100), |a| a.parse())?;
    let alpha: f64 = args.next().map_or(Ok(0.0), |a| a.parse())?;
    let width: f64 = args.next().map_or(Ok(DEFAULT_BATCH_WIDTH), |a| a.parse())?;
    // `sweep` / `fixed`: only that mode, forward.
    let only = args.next();
    let options = ExactOptions {
        expected_features: false,
        ..ExactOptions::default()
    };
    match kind.as_str() {
        "grid" => {
            let grid = GridGraph::new(size, size, 7);
            let solution = exact::sparse(&grid, &[1.0], &options)?;
            compare(&grid, &solution, size * size, alpha, width, only.as_deref())
        }
        "full" => {
            let full = FullGraph::new(size, 7);
            let solution = exact::dense(&full, &[1.0], &options)?;
            compare(&full, &solution, size, alpha, width, only.as_deref())
        }
        other => Err(format!("unknown graph {other:?}: use grid or full").into()),
    }
}

fn compare<G>(
    graph: &G,
    solution: &ExactSolution<u32>,
    nodes: u32,
    alpha: f64,
    width: f64,
    only: Option<&str>,
) -> Result<(), Box<dyn std::error::Error>>
where
    G: Model<State = u32> + ioc_core::Predecessors + ioc_core::CostFromStartBound + Sync,
{
    println!(
        "exact:  ln Z = {:.6} in {:.2}s",
        solution.log_partition, solution.seconds
    );
    let h: Vec<f64> = (0..nodes).map(|s| solution.h_soft_of(&s)).collect();
    let guided = Guided {
        graph,
        heuristic: |s: &u32| alpha * h[*s as usize],
    };
    let theta = [1.0];
    let limit = std::env::var("SOFTSTAR_TIME_LIMIT")
        .ok()
        .and_then(|v| v.parse::<f64>().ok());
    let modes: &[bool] = match only {
        Some("sweep") => &[true],
        Some("fixed") => &[false],
        _ => &[false, true],
    };
    let only_forward = only.is_some();
    for &refine in modes {
        let mut params = SoftStarParams::new(1e-3);
        params.time_limit = limit.map(std::time::Duration::from_secs_f64);
        params.expected_features = false;
        params.refine_heuristic = refine;
        params.batch_width = width;
        let engine = params.validate()?;
        let mut runs = vec![("forward", engine.run(&guided, &theta)?)];
        if !only_forward {
            runs.push(("bidirectional", engine.run_bidirectional(&guided, &theta)?));
        }
        for (name, out) in runs {
            println!(
                "{name:>13} refresh={refine}: ln Z = {:.6} (bound {:.2e}, |err| {:.2e}) expanded={} pops={} in {:.2}s",
                out.log_partition,
                out.bound,
                (out.log_partition - solution.log_partition).abs(),
                out.expanded,
                out.expansions,
                out.seconds
            );
        }
    }
    Ok(())
}
