//! The experiment registry: every experiment `reproduce-paper` can run, and what they share.

mod baselines;
mod cad120;
mod char;
mod comparison;
mod soccer;
mod synthetic;
mod wam;

use std::path::PathBuf;
use std::time::Duration;

use anyhow::{Result, bail};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};

/// What every experiment gets: the run mode, where to write and read, and the progress display.
pub struct Context {
    /// `--quick`: small instances and short time caps.
    pub quick: bool,
    /// Output directory (exists).
    pub out_dir: PathBuf,
    /// Dataset root (may not exist; experiments that need data report what is missing).
    pub datasets_dir: PathBuf,
    /// `--char-data DIR`: an Omniglot alphabet folder for the character experiment (default
    /// `<datasets>/omniglot-latin`).
    pub char_data: Option<PathBuf>,
    /// `--statsbomb DIR` / `--metrica DIR`: the soccer experiment's event data (defaults
    /// `<datasets>/statsbomb` and `<datasets>/metrica`; when only one is given, only it is used).
    pub statsbomb: Option<PathBuf>,
    pub metrica: Option<PathBuf>,
    /// `--cad120 DIR`: a real CAD-120 folder for the cad120 experiment (without it, the
    /// seeded simulator of `domains-cad120` generates the data in memory).
    pub cad120: Option<PathBuf>,
    /// `--wam DIR`: recorded WAM demonstrations for the wam experiment (a `wam-dataset/1`
    /// folder, or one folder of scene/trajectory pairs per task); without it, the seeded
    /// demonstrators of `domains-wam` generate them.
    pub wam: Option<PathBuf>,
    /// Shared progress display; add bars with [`Context::spinner`] / [`Context::bar`].
    pub progress: MultiProgress,
}

impl Context {
    /// A context with a fresh progress display.
    pub fn new(quick: bool, out_dir: PathBuf, datasets_dir: PathBuf) -> Self {
        Self {
            quick,
            out_dir,
            datasets_dir,
            char_data: None,
            statsbomb: None,
            metrica: None,
            cad120: None,
            wam: None,
            progress: MultiProgress::new(),
        }
    }

    /// A ticking spinner with elapsed time, for phases of unknown length.
    pub fn spinner(&self, message: impl Into<String>) -> ProgressBar {
        let style = ProgressStyle::with_template("{spinner} [{elapsed_precise}] {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_spinner());
        let pb = self
            .progress
            .add(ProgressBar::new_spinner().with_style(style));
        pb.set_message(message.into());
        pb.enable_steady_tick(Duration::from_millis(200));
        pb
    }

    /// A bar of `len` steps.
    pub fn bar(&self, len: u64, message: impl Into<String>) -> ProgressBar {
        let style = ProgressStyle::with_template("[{elapsed_precise}] {bar:30} {pos}/{len} {msg}")
            .unwrap_or_else(|_| ProgressStyle::default_bar());
        let pb = self.progress.add(ProgressBar::new(len).with_style(style));
        pb.set_message(message.into());
        pb
    }

    /// Prints a line above the progress bars (on stderr when they are hidden, e.g. in CI).
    pub fn log(&self, line: impl AsRef<str>) {
        if self.progress.is_hidden() || self.progress.println(line.as_ref()).is_err() {
            eprintln!("{}", line.as_ref());
        }
    }
}

/// CPU time (user + system) this process has used so far, in seconds, from `/proc/self/stat`
/// (Linux; `None` elsewhere). The thesis reports CPU time, and on a shared machine it is a
/// steadier measure than wall-clock time. Resolution: one clock tick (10 ms).
pub fn process_cpu_seconds() -> Option<f64> {
    /// `USER_HZ`, fixed at 100 by the Linux user-space ABI.
    const TICKS_PER_SECOND: f64 = 100.0;
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name, which may contain spaces.
    let rest = stat.rsplit_once(')')?.1;
    let mut fields = rest.split_whitespace();
    // `rest` starts at field 3 (state); utime and stime are fields 14 and 15.
    let utime: f64 = fields.nth(11)?.parse().ok()?;
    let stime: f64 = fields.next()?.parse().ok()?;
    Some((utime + stime) / TICKS_PER_SECOND)
}

/// Runs `f`, returning its result and the process CPU seconds it used (`None` if unknown).
pub fn with_cpu_time<T>(f: impl FnOnce() -> T) -> (T, Option<f64>) {
    let before = process_cpu_seconds();
    let out = f();
    let used = before.zip(process_cpu_seconds()).map(|(a, b)| b - a);
    (out, used)
}

/// What an experiment produced.
#[derive(Debug)]
pub struct ExperimentReport {
    /// Its section of `report.md` (Markdown, starting with a `##` heading).
    pub markdown: String,
    /// Machine-readable numbers, written to `DIR/<name>.json`.
    pub json: serde_json::Value,
    /// Figure files written (inside the output directory).
    pub figures: Vec<PathBuf>,
}

/// One reproducible experiment.
pub trait Experiment {
    /// Short name, used by `--only` and for `DIR/<name>.json`.
    fn name(&self) -> &'static str;
    /// One line describing what the experiment reproduces.
    fn description(&self) -> &'static str;
    /// Runs the experiment.
    fn run(&self, ctx: &Context) -> Result<ExperimentReport>;
}

/// Every experiment, in report order.
pub fn registry() -> Vec<Box<dyn Experiment>> {
    vec![
        Box::new(synthetic::Synthetic),
        Box::new(char::Char),
        Box::new(soccer::Soccer),
        Box::new(cad120::Cad120),
        Box::new(wam::Wam),
    ]
}

/// The experiments named by `--only` (all of them when `only` is empty), in registry order.
pub fn select<'a>(
    registry: &'a [Box<dyn Experiment>],
    only: &[String],
) -> Result<Vec<&'a dyn Experiment>> {
    let unknown: Vec<&str> = only
        .iter()
        .map(String::as_str)
        .filter(|name| !registry.iter().any(|e| e.name() == *name))
        .collect();
    if !unknown.is_empty() {
        let available: Vec<String> = registry
            .iter()
            .map(|e| format!("  {:<12} {}", e.name(), e.description()))
            .collect();
        bail!(
            "unknown experiment(s): {}\navailable experiments:\n{}",
            unknown.join(", "),
            available.join("\n")
        );
    }
    Ok(registry
        .iter()
        .filter(|e| only.is_empty() || only.iter().any(|n| n == e.name()))
        .map(AsRef::as_ref)
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn cpu_time_is_measured() {
        let (x, cpu) = with_cpu_time(|| (0..20_000_000u64).map(|i| i ^ (i >> 3)).sum::<u64>());
        assert!(x > 0);
        if cfg!(target_os = "linux") {
            assert!(cpu.is_some_and(|c| c >= 0.0), "{cpu:?}");
        }
    }

    #[test]
    fn selects_by_name_and_rejects_unknown() {
        let reg = registry();
        assert_eq!(select(&reg, &[]).expect("all").len(), reg.len());
        let one = select(&reg, &["synthetic".to_owned()]).expect("known");
        assert_eq!(one.len(), 1);
        let Err(err) = select(&reg, &["nope".to_owned()]) else {
            panic!("unknown name accepted")
        };
        let err = err.to_string();
        assert!(err.contains("nope") && err.contains("synthetic"), "{err}");
    }
}
