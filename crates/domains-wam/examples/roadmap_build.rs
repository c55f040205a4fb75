//! Builds (or reloads) the thesis-size roadmap and reports its numbers.
//!
//! `cargo run --release -p domains-wam --example roadmap_build -- [CACHE] [NODES]`
//! (defaults: `target/wam-roadmap-210k.postcard`, 210,000 nodes). Run it twice: the first run
//! builds and writes the cache, the second reloads it.

use std::path::PathBuf;
use std::time::Instant;

use domains_wam::Arm;
use domains_wam::roadmap::{Roadmap, RoadmapParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let path = PathBuf::from(
        args.next()
            .unwrap_or_else(|| "target/wam-roadmap-210k.postcard".into()),
    );
    let nodes: usize = match args.next() {
        Some(s) => s.parse()?,
        None => 210_000,
    };
    let arm = Arm::wam();
    let params = RoadmapParams {
        num_nodes: nodes,
        ..RoadmapParams::default()
    }
    .validate()?;
    let t = Instant::now();
    let (roadmap, status) = Roadmap::load_or_build(&path, &arm, &params)?;
    let seconds = t.elapsed().as_secs_f64();
    let bytes = std::fs::metadata(&path)?.len();
    println!(
        "{status:?} in {seconds:.2} s ({} threads)",
        rayon::current_num_threads()
    );
    println!(
        "{} nodes, {} directed edges, {} pairs, max degree {}, max edge {:.3} rad, cache {:.1} MB",
        roadmap.len(),
        roadmap.num_edges(),
        roadmap.num_pairs(),
        roadmap.max_degree(),
        roadmap.max_edge_length(),
        bytes as f64 / 1e6
    );
    println!("{:#?}", roadmap.stats());
    Ok(())
}
