//! SoftStar on a random-cost grid (the synthetic companion of the thesis's Figure 4.2):
//! `cargo run -p softstar --release --example grid -- 300` runs unguided forward and
//! bidirectional search on a 300 x 300 grid and prints `ln Z`, bounds and work.

use ioc_core::synthetic::GridGraph;
use softstar::SoftStarParams;

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let side: u32 = std::env::args().nth(1).map_or(Ok(100), |a| a.parse())?;
    let grid = GridGraph::new(side, side, 7);
    let theta = [1.0];
    let mut params = SoftStarParams::new(1e-3).unguided();
    params.refine_heuristic = false;
    params.expected_features = false;
    let engine = params.clone().validate()?;
    let fwd = engine.run(&grid, &theta)?;
    println!(
        "forward:       ln Z = {:.6} (bound {:.2e}) converged={} expanded={} pops={} in {:.2}s",
        fwd.log_partition, fwd.bound, fwd.converged, fwd.expanded, fwd.expansions, fwd.seconds
    );
    params.refine_heuristic = true;
    let refined = params.clone().validate()?.run(&grid, &theta)?;
    println!(
        "refined h:     ln Z = {:.6} (bound {:.2e}) converged={} expanded={} pops={} in {:.2}s",
        refined.log_partition,
        refined.bound,
        refined.converged,
        refined.expanded,
        refined.expansions,
        refined.seconds
    );
    let bi = engine.run_bidirectional(&grid, &theta)?;
    println!(
        "bidirectional: ln Z = {:.6} (bound {:.2e}) converged={} expanded={} pops={} in {:.2}s",
        bi.log_partition, bi.bound, bi.converged, bi.expanded, bi.expansions, bi.seconds
    );
    Ok(())
}
