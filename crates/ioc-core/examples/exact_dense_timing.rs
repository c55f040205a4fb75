//! Times the exact methods on the synthetic graphs of thesis section 4.
//!
//! ```text
//! cargo run --release -p ioc-core --example exact_dense_timing -- dense 20000   # full graph, n nodes
//! cargo run --release -p ioc-core --example exact_dense_timing -- sparse 1000   # 1000 x 1000 grid
//! cargo run --release -p ioc-core --example exact_dense_timing -- lu 20000      # faer LU alone
//! ```
//!
//! Run it under `/usr/bin/time -v` for the peak resident memory.

use std::time::Instant;

use faer::dyn_stack::{MemBuffer, MemStack};
use faer::linalg::lu::partial_pivoting::factor;
use faer::{MatMut, Par, Spec};
use ioc_core::exact::{ExactOptions, ExactSolution, dense, sparse};
use ioc_core::synthetic::{FullGraph, GridGraph};

fn report<S>(what: &str, solution: &ExactSolution<S>) {
    println!(
        "{what}: {} states, {} transitions, log Z = {:.12}, rho = {:.6}, {:.2} s",
        solution.states.len(),
        solution.transitions(),
        solution.log_partition,
        solution.spectral_radius,
        solution.seconds
    );
}

/// Factors a diagonally dominant `n x n` matrix in place, for the LU's share of the time.
fn lu_alone(n: usize) {
    let mut buf: Vec<f64> = (0..n * n)
        .map(|k| {
            ((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f64 / 16_777_216.0 / n as f64
        })
        .collect();
    for i in 0..n {
        buf[i * n + i] += 1.0;
    }
    let par = Par::rayon(0);
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let mut scratch = MemBuffer::new(factor::lu_in_place_scratch::<usize, f64>(
        n,
        n,
        par,
        Spec::default(),
    ));
    let started = Instant::now();
    let _ = factor::lu_in_place(
        MatMut::from_column_major_slice_mut(&mut buf, n, n),
        &mut perm,
        &mut perm_inv,
        par,
        MemStack::new(&mut scratch),
        Spec::default(),
    );
    let seconds = started.elapsed().as_secs_f64();
    let gflops = 2.0 / 3.0 * (n as f64).powi(3) / seconds / 1e9;
    println!("lu alone: n = {n}, {seconds:.2} s ({gflops:.1} GFLOP/s)");
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let mode = args.next().unwrap_or_else(|| "dense".into());
    let size: u32 = args.next().map(|s| s.parse()).transpose()?.unwrap_or(2000);
    let options = ExactOptions::default();
    match mode.as_str() {
        "dense" => {
            let graph = FullGraph::new(size, 1);
            report(
                &format!("dense, full graph n = {size}"),
                &dense(&graph, &[1.0], &options)?,
            );
        }
        "sparse" => {
            let graph = GridGraph::new(size, size, 1);
            report(
                &format!("sparse, {size} x {size} grid"),
                &sparse(&graph, &[1.0], &options)?,
            );
        }
        "both" => {
            let graph = FullGraph::new(size, 1);
            let a = dense(&graph, &[1.0], &options)?;
            let b = sparse(&graph, &[1.0], &options)?;
            report("dense", &a);
            report("sparse", &b);
            let worst = a
                .h_soft
                .iter()
                .zip(&b.h_soft)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f64::max);
            println!("largest |h_soft dense - sparse| = {worst:e}");
        }
        "lu" => lu_alone(size as usize),
        other => {
            return Err(format!("unknown mode {other:?}: use dense, sparse, both or lu").into());
        }
    }
    Ok(())
}
