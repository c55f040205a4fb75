//! SoftStar on a random-cost grid (the synthetic companion of the thesis's Figure 4.2):
//! `cargo run -p softstar --release --example grid -- 300 0.75` solves a 300 x 300 grid exactly,
//! then runs SoftStar with `h_hat = 0.75 h_soft`, with and without bound refresh, forward and
//! bidirectional, and prints `ln Z`, bounds and work.

use ioc_core::Guided;
use ioc_core::exact::{self, ExactOptions};
use ioc_core::synthetic::GridGraph;
use softstar::SoftStarParams;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let side: u32 = args.next().map_or(Ok(100), |a| a.parse())?;
    let alpha: f64 = args.next().map_or(Ok(0.0), |a| a.parse())?;
    let grid = GridGraph::new(side, side, 7);
    let theta = [1.0];
    let options = ExactOptions {
        expected_features: false,
        ..ExactOptions::default()
    };
    let solution = exact::sparse(&grid, &theta, &options)?;
    println!(
        "exact sparse:  ln Z = {:.6} in {:.2}s",
        solution.log_partition, solution.seconds
    );
    let h: Vec<f64> = (0..grid.num_nodes() as u32)
        .map(|s| solution.h_soft_of(&s))
        .collect();
    let guided = Guided {
        graph: &grid,
        heuristic: |s: &u32| alpha * h[*s as usize],
    };
    for refine in [false, true] {
        let mut params = SoftStarParams::new(1e-3);
        params.expected_features = false;
        params.refine_heuristic = refine;
        let engine = params.validate()?;
        for (name, out) in [
            ("forward", engine.run(&guided, &theta)?),
            ("bidirectional", engine.run_bidirectional(&guided, &theta)?),
        ] {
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
