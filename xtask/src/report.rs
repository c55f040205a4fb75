//! `report.md`: the header (date, commit, machine, mode), each experiment's section, and the
//! thesis's own numbers (a copy inside the project, so a fresh clone can build the report).

use std::fmt::Write as _;
use std::path::Path;
use std::sync::OnceLock;
use std::time::{Instant, SystemTime, UNIX_EPOCH};

use anyhow::{Context as _, Result};
use serde_json::Value;

use crate::experiments::{Context, Experiment};

/// The thesis numbers, transcribed from the thesis text (see its `_about` field).
const THESIS_NUMBERS: &str = include_str!("../data/thesis-numbers.json");

/// The parsed thesis numbers.
pub fn thesis_numbers() -> &'static Value {
    static PARSED: OnceLock<Value> = OnceLock::new();
    PARSED.get_or_init(|| serde_json::from_str(THESIS_NUMBERS).unwrap_or(Value::Null))
}

/// A thesis number by JSON pointer (e.g. `/synthetic_fig_4_2/nodes`), as `f64`.
pub fn thesis_f64(pointer: &str) -> Option<f64> {
    thesis_numbers().pointer(pointer).and_then(Value::as_f64)
}

/// Seconds as a short human string: `812 µs`, `12.3 ms`, `4.56 s`, `3.2 min`.
pub fn fmt_seconds(s: f64) -> String {
    if !s.is_finite() {
        return format!("{s}");
    }
    if s < 1e-3 {
        format!("{:.0} µs", s * 1e6)
    } else if s < 1.0 {
        format!("{:.1} ms", s * 1e3)
    } else if s < 120.0 {
        format!("{s:.2} s")
    } else {
        format!("{:.1} min", s / 60.0)
    }
}

/// A number in compact scientific notation (`1.2e-5`), or fixed when moderate.
pub fn fmt_num(x: f64) -> String {
    if x == 0.0 || !x.is_finite() {
        return format!("{x}");
    }
    let a = x.abs();
    if (1e-3..1e5).contains(&a) {
        format!("{x:.4}")
    } else {
        format!("{x:.2e}")
    }
}

/// An integer with thousands separators: `3,998,000`.
pub fn fmt_count(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::with_capacity(digits.len() + digits.len() / 3);
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i) % 3 == 0 {
            out.push(',');
        }
        out.push(c);
    }
    out
}

/// Today's UTC date and time, `YYYY-MM-DD HH:MM UTC` (no date crate needed).
fn utc_now() -> String {
    let secs = SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs());
    let days = i64::try_from(secs / 86_400).unwrap_or(0);
    let rem = secs % 86_400;
    // Howard Hinnant's civil_from_days.
    let z = days + 719_468;
    let era = z.div_euclid(146_097);
    let doe = z.rem_euclid(146_097);
    let yoe = (doe - doe / 1460 + doe / 36_524 - doe / 146_096) / 365;
    let doy = doe - (365 * yoe + yoe / 4 - yoe / 100);
    let mp = (5 * doy + 2) / 153;
    let day = doy - (153 * mp + 2) / 5 + 1;
    let month = if mp < 10 { mp + 3 } else { mp - 9 };
    let year = yoe + era * 400 + i64::from(month <= 2);
    format!(
        "{year:04}-{month:02}-{day:02} {:02}:{:02} UTC",
        rem / 3600,
        (rem % 3600) / 60
    )
}

/// `git rev-parse` of the workspace, with a note when the tree has uncommitted changes.
fn git_commit(root: &Path) -> String {
    let run = |args: &[&str]| {
        std::process::Command::new("git")
            .arg("-C")
            .arg(root)
            .args(args)
            .output()
            .ok()
            .filter(|o| o.status.success())
            .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_owned())
    };
    match run(&["rev-parse", "--short=12", "HEAD"]) {
        Some(hash) if !hash.is_empty() => {
            let dirty = run(&["status", "--porcelain", "--untracked-files=no"])
                .is_some_and(|s| !s.is_empty());
            if dirty {
                format!("`{hash}` (with uncommitted changes)")
            } else {
                format!("`{hash}`")
            }
        }
        _ => "unknown (not a git checkout)".to_owned(),
    }
}

/// `nproc`, CPU model and total memory from `/proc`.
fn machine() -> String {
    let cpus = std::thread::available_parallelism().map_or(1, std::num::NonZero::get);
    let model = std::fs::read_to_string("/proc/cpuinfo").ok().and_then(|s| {
        s.lines()
            .find(|l| l.starts_with("model name"))
            .and_then(|l| l.split_once(':'))
            .map(|(_, v)| v.trim().to_owned())
    });
    let mem_gib = std::fs::read_to_string("/proc/meminfo").ok().and_then(|s| {
        s.lines()
            .find(|l| l.starts_with("MemTotal:"))
            .and_then(|l| l.split_whitespace().nth(1))
            .and_then(|kb| kb.parse::<f64>().ok())
            .map(|kb| kb / (1024.0 * 1024.0))
    });
    let mut out = format!("{cpus} CPU(s)");
    if let Some(m) = model {
        let _ = write!(out, " ({m})");
    }
    match mem_gib {
        Some(g) => {
            let _ = write!(out, ", {g:.1} GiB memory");
        }
        None => out.push_str(", memory unknown"),
    }
    out
}

/// The report header.
fn header(ctx: &Context, names: &[&str]) -> String {
    let root = crate::workspace_root();
    let mode = if ctx.quick {
        "quick (`--quick`: small instances, short time caps; not the thesis's sizes)"
    } else {
        "full"
    };
    let about = thesis_numbers()
        .get("_about")
        .and_then(Value::as_str)
        .unwrap_or("");
    let mut h = String::new();
    let _ = writeln!(
        h,
        "# Reproduction report: Methods in Large Scale Inverse Optimal Control\n"
    );
    let _ = writeln!(h, "- Date: {}", utc_now());
    let _ = writeln!(h, "- Commit: {}", git_commit(&root));
    let _ = writeln!(h, "- Machine: {}", machine());
    let _ = writeln!(h, "- Mode: {mode}");
    let _ = writeln!(h, "- Experiments: {}", names.join(", "));
    let _ = writeln!(h, "- Dataset root: `{}`", ctx.datasets_dir.display());
    let _ = writeln!(
        h,
        "\nThesis numbers come from `xtask/data/thesis-numbers.json`. {about}\n"
    );
    h
}

/// Runs `selected` in order, writing `DIR/<name>.json` after each and `DIR/report.md` at the
/// end. A failing experiment is reported (in its section and on stderr) and the others still
/// run. Returns whether every experiment succeeded.
pub fn run_all(ctx: &Context, selected: &[&dyn Experiment]) -> Result<bool> {
    let names: Vec<&str> = selected.iter().map(|e| e.name()).collect();
    let mut report = header(ctx, &names);
    let mut all_ok = true;
    let overall = ctx.bar(selected.len() as u64, "experiments");
    for exp in selected {
        overall.set_message(format!("running {}", exp.name()));
        let started = Instant::now();
        match exp.run(ctx) {
            Ok(out) => {
                let path = ctx.out_dir.join(format!("{}.json", exp.name()));
                let text =
                    serde_json::to_string_pretty(&out.json).context("serializing results")?;
                std::fs::write(&path, text + "\n")
                    .with_context(|| format!("writing {}", path.display()))?;
                report.push_str(out.markdown.trim_end());
                let _ = writeln!(
                    report,
                    "\n\nNumbers: [`{}.json`]({}.json). Figures: {}. Wall time of this experiment: {}.\n",
                    exp.name(),
                    exp.name(),
                    if out.figures.is_empty() {
                        "none".to_owned()
                    } else {
                        out.figures
                            .iter()
                            .filter_map(|p| p.file_name().map(|f| f.to_string_lossy().into_owned()))
                            .map(|f| format!("[`{f}`]({f})"))
                            .collect::<Vec<_>>()
                            .join(", ")
                    },
                    fmt_seconds(started.elapsed().as_secs_f64())
                );
                ctx.log(format!(
                    "{}: done in {}",
                    exp.name(),
                    fmt_seconds(started.elapsed().as_secs_f64())
                ));
            }
            Err(e) => {
                all_ok = false;
                let _ = writeln!(report, "## {}\n\n**FAILED**: {e:#}\n", exp.name());
                ctx.log(format!("{}: FAILED: {e:#}", exp.name()));
            }
        }
        overall.inc(1);
    }
    overall.finish_with_message("done");
    let path = ctx.out_dir.join("report.md");
    std::fs::write(&path, report).with_context(|| format!("writing {}", path.display()))?;
    ctx.log(format!("wrote {}", path.display()));
    Ok(all_ok)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn thesis_numbers_parse() {
        assert!(thesis_numbers().is_object());
        assert_eq!(thesis_f64("/synthetic_fig_4_2/nodes"), Some(20_000.0));
    }

    #[test]
    fn formats() {
        assert_eq!(fmt_seconds(0.0123), "12.3 ms");
        assert_eq!(fmt_seconds(3.0), "3.00 s");
        assert_eq!(fmt_seconds(600.0), "10.0 min");
        assert_eq!(fmt_num(1.5e-7), "1.50e-7");
        assert_eq!(fmt_count(3_998_000), "3,998,000");
        assert_eq!(fmt_count(999), "999");
        assert_eq!(fmt_count(0), "0");
        assert!(utc_now().ends_with("UTC"));
    }
}
