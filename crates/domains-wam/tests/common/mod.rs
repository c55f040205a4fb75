//! Shared test helpers.
#![allow(dead_code)]

use domains_wam::{Config, JointLimits};
use proptest::prelude::*;

/// A configuration uniform in the WAM's joint limits.
pub fn config_in_limits() -> impl Strategy<Value = Config> {
    let l = JointLimits::wam();
    let (lo, hi) = (*l.lower(), *l.upper());
    (
        lo[0]..hi[0],
        lo[1]..hi[1],
        lo[2]..hi[2],
        lo[3]..hi[3],
        lo[4]..hi[4],
        lo[5]..hi[5],
        lo[6]..hi[6],
    )
        .prop_map(|(a, b, c, d, e, f, g)| Config::new([a, b, c, d, e, f, g]).expect("finite"))
}

/// A configuration from angles.
pub fn q(a: [f64; 7]) -> Config {
    Config::new(a).expect("finite")
}

/// A scratch folder unique to the test.
pub fn temp_dir(tag: &str) -> std::path::PathBuf {
    let d = std::env::temp_dir().join(format!("domains-wam-{tag}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).expect("temp dir");
    d
}

/// Property-test settings: `cases` cases from a fixed seed, so every run checks the same
/// inputs (the workspace's results are identical run to run; failures stay reproducible).
pub fn cases(cases: u32) -> ProptestConfig {
    ProptestConfig {
        cases,
        rng_seed: proptest::test_runner::RngSeed::Fixed(0x5741_4d31),
        ..ProptestConfig::default()
    }
}
