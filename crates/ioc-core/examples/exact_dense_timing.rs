//! Temporary: LU timing probe.
use std::time::Instant;
fn main() {
    let n: usize = std::env::args().nth(1).and_then(|s| s.parse().ok()).unwrap_or(2000);
    let mut buf = vec![0.0f64; n * n];
    for (k, x) in buf.iter_mut().enumerate() {
        *x = ((k as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15) >> 40) as f64 / 16_777_216.0 / n as f64;
    }
    for i in 0..n { buf[i * n + i] += 1.0; }
    let m = faer::MatMut::from_column_major_slice_mut(&mut buf, n, n);
    let mut perm = vec![0usize; n];
    let mut perm_inv = vec![0usize; n];
    let par = faer::Par::rayon(0);
    let t = Instant::now();
    let mut mem = faer::dyn_stack::MemBuffer::new(faer::linalg::lu::partial_pivoting::factor::lu_in_place_scratch::<usize, f64>(n, n, par, Default::default()));
    let stack = faer::dyn_stack::MemStack::new(&mut mem);
    let _ = faer::linalg::lu::partial_pivoting::factor::lu_in_place(m, &mut perm, &mut perm_inv, par, stack, Default::default());
    println!("n={n} lu {:.2}s", t.elapsed().as_secs_f64());
}
