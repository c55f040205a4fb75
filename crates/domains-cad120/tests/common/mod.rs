#![allow(dead_code)]

use std::path::PathBuf;
use std::sync::atomic::{AtomicUsize, Ordering};

use domains_cad120::{Activity, SimulatorParams, ValidSimulatorParams};

static COUNTER: AtomicUsize = AtomicUsize::new(0);

/// A fresh, empty temporary folder.
pub fn temp_dir(name: &str) -> PathBuf {
    let n = COUNTER.fetch_add(1, Ordering::Relaxed);
    let dir =
        std::env::temp_dir().join(format!("domains-cad120-{}-{n}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("temp dir");
    dir
}

/// A small simulated set: every activity, `subjects` subjects, one video each.
pub fn small_params(subjects: usize) -> ValidSimulatorParams {
    SimulatorParams {
        subjects,
        repetitions: 1,
        activities: Activity::ALL.to_vec(),
        ..SimulatorParams::default()
    }
    .validate()
    .expect("valid parameters")
}

/// A valid skeleton frame line with the given frame number.
pub fn skeleton_line(frame: u32) -> String {
    let mut f = vec![frame.to_string()];
    for j in 0..15 {
        if j < 11 {
            f.extend(["1", "0", "0", "0", "1", "0", "0", "0", "1", "1"].map(String::from));
        }
        f.push(format!("{}.5", 10 * j));
        f.push("-20.25".into());
        f.push("2500".into());
        f.push("1".into());
    }
    f.join(",")
}
