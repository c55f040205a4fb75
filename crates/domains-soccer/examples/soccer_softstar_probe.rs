//! SoftStar on the thesis's pitch grid (1,433 actions per step) from a few start cells: table
//! build time, work and time to converge, for tuning and profiling.
//!
//! ```sh
//! cargo run --release -p domains-soccer --example soccer_softstar_probe -- [--weight W] [--end E] [--eps EPS]
//! ```
//!
//! Every weight is `W` (default 0.5) except the end transition's, `E` (default 5). With
//! `--theta FILE` (a JSON array of 168 weights) the weights come from a file; with
//! `--data DIR` (a StatsBomb or Metrica folder) it runs on the first possessions of the first
//! match there instead; `--max-pops P` caps each run, `--batch-width W` sets SoftStar's batch width.

use std::time::Instant;

use domains_soccer::{Grid, NUM_FEATURES, PitchPoint, SoccerProcess};
use softstar::SoftStarParams;

fn main() {
    let (mut weight, mut end, mut eps) = (0.5f64, 5.0f64, 1e-2f64);
    let mut data: Option<std::path::PathBuf> = None;
    let mut max_pops: Option<u64> = None;
    let mut batch_width = softstar::DEFAULT_BATCH_WIDTH;
    let mut theta_file: Option<String> = None;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        if a == "--theta" {
            theta_file = Some(args.next().expect("a JSON file"));
            continue;
        }
        if a == "--data" {
            data = Some(args.next().expect("a folder").into());
            continue;
        }
        let mut value = || {
            args.next()
                .expect("a value after the flag")
                .parse::<f64>()
                .expect("a number")
        };
        match a.as_str() {
            "--weight" => weight = value(),
            "--end" => end = value(),
            "--eps" => eps = value(),
            "--max-pops" => max_pops = Some(value() as u64),
            "--batch-width" => batch_width = value(),
            other => panic!("unknown argument {other}"),
        }
    }
    let mut theta = vec![weight; NUM_FEATURES];
    theta[domains_soccer::features::END] = end;
    if let Some(f) = theta_file {
        // A JSON array of 168 weights, e.g. `training[0].theta` of a soccer.json.
        let text = std::fs::read_to_string(&f).expect("a readable file");
        theta = serde_json::from_str(&text).expect("a JSON array of numbers");
        assert_eq!(theta.len(), NUM_FEATURES, "168 weights");
    }
    let grid = Grid::THESIS;
    let model = SoccerProcess::new(grid, 0).expect("a cell");
    let t0 = Instant::now();
    let status = model.heuristic_status(&theta).expect("valid theta");
    println!("tables in {:.3} s: {status:?}", t0.elapsed().as_secs_f64());
    let engine = SoftStarParams {
        max_pops,
        batch_width,
        dive_steps: 200,
        ..SoftStarParams::new(eps)
    }
    .validate()
    .expect("valid");
    if let Some(dir) = data {
        // The first possessions of the first match in `dir` (a StatsBomb or Metrica folder).
        let m = domains_soccer::load_dir(&dir)
            .expect("a data folder")
            .next()
            .expect("a match")
            .expect("loads");
        let (poss, _) = domains_soccer::possessions(&m, &domains_soccer::ExtractParams::default());
        for p in poss.iter().take(8) {
            let (process, _) = model.for_possession(p).expect("a valid possession");
            let t = Instant::now();
            let out = engine.run(&process, &theta);
            println!(
                "{} possession {} ({} actions): {:?} in {:.3} s",
                p.match_id,
                p.index,
                p.actions.len(),
                out.map(|i| (i.log_partition, i.bound, i.converged, i.expanded)),
                t.elapsed().as_secs_f64()
            );
        }
        return;
    }
    for (x, y) in [(20.0, 0.0), (50.0, 20.0), (70.0, -10.0), (90.0, 5.0)] {
        let p = model
            .starting_in(grid.cell_of(PitchPoint { x, y }))
            .expect("a cell");
        let t = Instant::now();
        match engine.run(&p, &theta) {
            Ok(inf) => println!(
                "start ({x}, {y}): ln Z {:.4} bound {:.2e} converged {} expanded {} in {:.3} s",
                inf.log_partition,
                inf.bound,
                inf.converged,
                inf.expanded,
                t.elapsed().as_secs_f64()
            ),
            Err(e) => println!("start ({x}, {y}): {e}"),
        }
    }
}
