//! Exact soft value iteration on the synthetic random-cost grid, as a tabular MDP:
//! `cargo run -p softvi --release --example grid -- 1000` (a 1000 x 1000 grid: 10^6 states,
//! 4 * 10^6 transitions). Prints the sweeps, the time and the throughput, and checks the
//! result against ioc-core's exact sparse solver.

use std::time::Instant;

use ioc_core::exact::{self, ExactOptions};
use ioc_core::synthetic::GridGraph;
use softvi::{SoftViParams, TabularMdp};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let side: u32 = std::env::args().nth(1).map_or(Ok(300), |a| a.parse())?;
    let grid = GridGraph::new(side, side, 7);
    let started = Instant::now();
    let (mdp, _) = TabularMdp::from_model(&grid, usize::MAX)?;
    println!(
        "MDP: {} states, {} actions, {} transitions, built in {:.2}s",
        mdp.num_states(),
        mdp.num_actions(),
        mdp.num_transitions(),
        started.elapsed().as_secs_f64()
    );
    let out = SoftViParams::default().validate()?.solve(&mdp, &[1.0])?;
    let (value_sweeps, visit_sweeps) = out.sweeps;
    let work = (value_sweeps + visit_sweeps) as f64 * mdp.num_transitions() as f64;
    println!(
        "soft VI: ln Z = {:.9}, {value_sweeps} value sweeps + {visit_sweeps} visitation sweeps in {:.2}s ({:.1} M transitions/s)",
        out.log_partition,
        out.seconds,
        work / out.seconds / 1e6
    );
    let options = ExactOptions {
        expected_features: false,
        ..ExactOptions::default()
    };
    let exact = exact::sparse(&grid, &[1.0], &options)?;
    println!(
        "exact sparse: ln Z = {:.9} in {:.2}s; |difference| = {:.2e}",
        exact.log_partition,
        exact.seconds,
        (exact.log_partition - out.log_partition).abs()
    );
    Ok(())
}
