//! Aggregation over repetitions (means, standard errors, Table 6.I metrics) and the report
//! section beside the thesis's numbers.

use std::collections::BTreeMap;
use std::fmt::Write as _;
use std::path::PathBuf;

use anyhow::{Result, anyhow};
use domains_cad120::{Intention, NUM_INTENTIONS};
use serde_json::{Value, json};

use super::eval::RepResult;
use super::{MODELS, Plan};
use crate::report::{fmt_count, fmt_seconds, thesis_f64, thesis_numbers};

/// `0.2` -> `"0.2"`, `1.0` -> `"1.0"` (the thesis-numbers keys).
pub fn fraction_key(f: f64) -> String {
    format!("{f:.1}")
}

/// Accuracy, macro precision and macro recall (percent) of `(true, predicted)` pairs. Macro
/// precision averages over the intentions predicted at least once, macro recall over those
/// present at least once.
pub fn metrics(pairs: &[(usize, usize)]) -> [f64; 3] {
    if pairs.is_empty() {
        return [f64::NAN; 3];
    }
    let acc = pairs.iter().filter(|(t, p)| t == p).count() as f64 / pairs.len() as f64;
    let mut prec = Vec::new();
    let mut rec = Vec::new();
    for c in 0..NUM_INTENTIONS {
        let tp = pairs.iter().filter(|&&(t, p)| t == c && p == c).count() as f64;
        let predicted = pairs.iter().filter(|&&(_, p)| p == c).count() as f64;
        let actual = pairs.iter().filter(|&&(t, _)| t == c).count() as f64;
        if predicted > 0.0 {
            prec.push(tp / predicted);
        }
        if actual > 0.0 {
            rec.push(tp / actual);
        }
    }
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len().max(1) as f64;
    [100.0 * acc, 100.0 * mean(&prec), 100.0 * mean(&rec)]
}

/// Per table fraction, `(true, predicted)` intention pairs.
type Pairs = Vec<Vec<(usize, usize)>>;

/// Mean and standard error of the finite values.
fn mean_se(xs: &[f64]) -> (f64, f64) {
    let v: Vec<f64> = xs.iter().copied().filter(|x| x.is_finite()).collect();
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    let n = v.len() as f64;
    let m = v.iter().sum::<f64>() / n;
    if v.len() < 2 {
        return (m, 0.0);
    }
    let var = v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / (n - 1.0);
    (m, (var / n).sqrt())
}

/// The numbers over all repetitions.
pub struct Summary {
    /// Model -> mean (over repetitions) log-loss per curve fraction.
    pub current: BTreeMap<String, Vec<f64>>,
    pub next: BTreeMap<String, Vec<f64>>,
    /// `[with, without]` segmentation -> per table fraction -> metric -> (mean, se).
    pub table: [Vec<[(f64, f64); 3]>; 2],
    pub curve_fractions: Vec<f64>,
    pub table_fractions: Vec<f64>,
}

impl Summary {
    pub fn new(reps: &[RepResult], curve: &[f64], table: &[f64]) -> Result<Self> {
        if reps.is_empty() {
            return Err(anyhow!("no repetitions"));
        }
        let avg = |get: &dyn Fn(&RepResult) -> Option<&Vec<f64>>| -> Vec<f64> {
            (0..curve.len())
                .map(|fi| {
                    let xs: Vec<f64> = reps
                        .iter()
                        .filter_map(|r| get(r).and_then(|v| v.get(fi)).copied())
                        .collect();
                    mean_se(&xs).0
                })
                .collect()
        };
        let mut current = BTreeMap::new();
        let mut next = BTreeMap::new();
        for (m, _) in MODELS {
            current.insert(m.to_owned(), avg(&|r| r.current.get(m)));
            if m != "activity_prior" {
                next.insert(m.to_owned(), avg(&|r| r.next.get(m)));
            }
        }
        let tab = |pick: &dyn Fn(&RepResult) -> &Pairs| {
            (0..table.len())
                .map(|ti| {
                    let per: Vec<[f64; 3]> = reps
                        .iter()
                        .map(|r| pick(r).get(ti).map_or([f64::NAN; 3], |p| metrics(p)))
                        .collect();
                    std::array::from_fn(|k| mean_se(&per.iter().map(|m| m[k]).collect::<Vec<_>>()))
                })
                .collect::<Vec<[(f64, f64); 3]>>()
        };
        Ok(Self {
            current,
            next,
            table: [tab(&|r| &r.with_seg), tab(&|r| &r.without_seg)],
            curve_fractions: curve.to_vec(),
            table_fractions: table.to_vec(),
        })
    }

    /// `table` as JSON: segmentation -> fraction -> `{accuracy, macro_precision,
    /// macro_recall, stderr}` (percent).
    pub fn table_json(&self) -> Value {
        let one = |rows: &[[(f64, f64); 3]]| -> serde_json::Map<String, Value> {
            self.table_fractions
                .iter()
                .zip(rows)
                .map(|(f, r)| {
                    (
                        fraction_key(*f),
                        json!({
                            "accuracy": r[0].0,
                            "macro_precision": r[1].0,
                            "macro_recall": r[2].0,
                            "stderr": { "accuracy": r[0].1, "macro_precision": r[1].1, "macro_recall": r[2].1 },
                        }),
                    )
                })
                .collect()
        };
        json!({
            "with_segmentation": one(&self.table[0]),
            "without_segmentation": one(&self.table[1]),
        })
    }

    /// Per curve fraction, whether LQR + full prior has a lower current-target log-loss than
    /// both the distance prior and the full prior alone.
    pub fn beats_per_fraction(&self) -> Vec<bool> {
        let get = |m: &str| self.current.get(m).cloned().unwrap_or_default();
        let (l, d, f) = (get("lqr_full"), get("distance_prior"), get("full_prior"));
        (0..self.curve_fractions.len())
            .map(|i| {
                matches!((l.get(i), d.get(i), f.get(i)), (Some(l), Some(d), Some(f)) if l < d && l < f)
            })
            .collect()
    }

    pub fn lqr_full_beats_priors(&self) -> bool {
        let b = self.beats_per_fraction();
        !b.is_empty() && b.iter().all(|x| *x)
    }
}

pub struct MarkdownInput<'a> {
    pub quick: bool,
    pub source: &'a str,
    pub source_note: &'a str,
    pub plan: &'a Plan,
    pub videos: usize,
    pub segments: usize,
    pub reps: &'a [RepResult],
    pub summary: &'a Summary,
    pub figures: &'a [PathBuf],
    pub seconds: f64,
}

fn thesis_cell(seg: &str, f: &str, metric: &str) -> String {
    thesis_numbers()
        .pointer(&format!("/cad120/table_6_1_{seg}/{f}/{metric}"))
        .and_then(Value::as_array)
        .and_then(|a| Some((a.first()?.as_f64()?, a.get(1)?.as_f64()?)))
        .map_or_else(|| "-".to_owned(), |(v, se)| format!("{v:.1} ± {se:.1}"))
}

#[allow(clippy::too_many_lines, reason = "one section of the report, in order")]
pub fn markdown(m: &MarkdownInput<'_>) -> String {
    let t = |k: &str| thesis_f64(&format!("/cad120/{k}"));
    let fmt_t = |v: Option<f64>| v.map_or_else(|| "-".to_owned(), |v| format!("{v}"));
    let simulated = m.source == "simulated";
    let mut s = String::new();
    let _ = writeln!(
        s,
        "## CAD-120: intent and target prediction with inverse LQR (thesis Figs. 6.1-6.2, Table 6.I){}{}\n",
        if simulated { " — SIMULATED data" } else { "" },
        if m.quick { " — quick run" } else { "" }
    );
    if simulated {
        let _ = writeln!(
            s,
            "**All numbers in this section are on simulated data** ({}), not on the CAD-120 recordings; they test the pipeline and the method's behaviour and are not a reproduction of the thesis's numbers. Run with `--cad120 DIR` on the real dataset for that.\n",
            m.source_note
        );
    } else {
        let _ = writeln!(s, "Data: the real CAD-120 folder `{}`.\n", m.source_note);
    }
    let r0 = &m.reps[0];
    let fits: Vec<f64> = m.reps.iter().map(|r| r.train_seconds).collect();
    let max_fit = fits.iter().copied().fold(0.0, f64::max);
    let _ = writeln!(s, "| | thesis | ours |\n|---|---|---|");
    let _ = writeln!(s, "| videos | {} | {} |", fmt_t(t("videos")), m.videos);
    let _ = writeln!(
        s,
        "| intentions after relabelling | {} | {} |",
        fmt_t(t("intentions_after_relabel")),
        NUM_INTENTIONS
    );
    let _ = writeln!(
        s,
        "| test trajectories (10% split, every intention represented) | {} | {} (from {} of {} videos; {} intention segments in all) |",
        fmt_t(t("test_trajectories")),
        r0.test_trajectories,
        r0.test_videos,
        m.videos,
        m.segments
    );
    let _ = writeln!(
        s,
        "| training all nine intention models (parallel) | under {} h | {} (slowest of {} repetitions; 2 cores) |",
        fmt_t(t("train_all_nine_hours_under")),
        fmt_seconds(max_fit),
        m.reps.len()
    );
    let _ = writeln!(
        s,
        "| inference for the test set | {} s for 63 trajectories ({:.1} ms each) | {} for {} trajectories x {} observed fractions = {} predictions ({} per trajectory-prediction) |",
        fmt_t(t("inference_seconds_total")),
        t("inference_seconds_total").map_or(f64::NAN, |x| 1e3 * x / 63.0),
        fmt_seconds(r0.inference_seconds),
        r0.test_trajectories,
        m.summary.table_fractions.len(),
        r0.inference_predictions,
        fmt_seconds(r0.inference_seconds / r0.inference_predictions.max(1) as f64)
    );
    let rate = r0.inference_targets as f64 / r0.inference_seconds.max(1e-12);
    let _ = writeln!(
        s,
        "| target inference rate | over {} Hz | {} Hz ({} candidate targets, current and next, scored) |",
        fmt_t(t("target_inference_hz_over")),
        fmt_count(rate as u64),
        fmt_count(r0.inference_targets as u64)
    );
    if let Some(th) = t("inference_seconds_total") {
        let nf = m.summary.table_fractions.len().max(1) as f64;
        let _ = writeln!(
            s,
            "| speed-up vs the thesis's 1.052 s for its test set | | {:.0}x for our whole test set at all {} fractions; {:.0}x per fraction (acceptance asks for 100x) |",
            th / r0.inference_seconds.max(1e-12),
            m.summary.table_fractions.len(),
            th / (r0.inference_seconds / nf).max(1e-12)
        );
    }
    let _ = writeln!(
        s,
        "\nSetup: {} seeded repetitions (split, fit, candidate targets); {} target samples per (intention, anchor) group; fit {} iterations of accelerated Adagrad, L1 {}; every frame_step = {} frames (dt = {:.3} s); distance-prior strength and likelihood temperature chosen per repetition on held-out training videos with models fitted on the rest (alpha = {}; beta = {}). Evaluations skipped (true target object not tracked): {}.\n",
        m.reps.len(),
        m.plan.samples_per_group,
        m.plan.fit_iterations,
        m.plan.fit_l1,
        m.plan.frame_step,
        m.plan.frame_step as f64 / 30.0,
        m.reps
            .iter()
            .map(|r| format!("{}", r.alpha))
            .collect::<Vec<_>>()
            .join(", "),
        m.reps
            .iter()
            .map(|r| format!("{}", r.beta))
            .collect::<Vec<_>>()
            .join(", "),
        m.reps.iter().map(|r| r.skipped).sum::<usize>()
    );
    for (key, title) in [
        ("current", "Mean log-loss of the current target (Fig. 6.1)"),
        ("next", "Mean log-loss of the next target (Fig. 6.2)"),
    ] {
        let curves = if key == "current" {
            &m.summary.current
        } else {
            &m.summary.next
        };
        let _ = writeln!(s, "{title}, nats, by % of the sub-activity observed:\n");
        let head: Vec<String> = m
            .summary
            .curve_fractions
            .iter()
            .map(|f| format!("{:.0}%", 100.0 * f))
            .collect();
        let _ = writeln!(s, "| model | {} |", head.join(" | "));
        let _ = writeln!(s, "|---|{}", "---|".repeat(head.len()));
        for (mk, label) in MODELS {
            if let Some(v) = curves.get(mk) {
                let cells: Vec<String> = v.iter().map(|x| format!("{x:.2}")).collect();
                let _ = writeln!(s, "| {label} | {} |", cells.join(" | "));
            }
        }
        let _ = writeln!(s);
    }
    if let Some(a) = m.summary.current.get("activity_prior") {
        let mean = a.iter().sum::<f64>() / a.len().max(1) as f64;
        let _ = writeln!(
            s,
            "The activity prior alone: mean log-loss {mean:.2} nats over the fractions (thesis: {}; ours scores a target group of one intention and one anchor object among all candidate groups).\n",
            fmt_t(t("activity_prior_mean_logloss"))
        );
    }
    let rho = m
        .reps
        .iter()
        .map(|r| r.residual_autocorrelation)
        .sum::<f64>()
        / m.reps.len().max(1) as f64;
    let _ = writeln!(
        s,
        "Why the LQR rows are tempered: eq. 6.7 multiplies one policy factor per observed step, as if each step's deviation from the policy mean were independent. Under each test segment's true goal, duration and intention model the deviations have a mean lag-1 autocorrelation of {rho:.2} here (0 if independent; for an AR(1) process the evidence is then over-counted about {:.1}-fold), so the untempered posterior grows more confident, and more often confidently wrong, as more is observed (the untempered row). The LQR rows above use `Posterior::tempered(beta)`, the likelihood raised to the power beta chosen on held-out training videos (a power posterior; beta = 1 is eq. 6.7 as printed).\n",
        (1.0 + rho) / (1.0 - rho).max(1e-9)
    );
    let beats = m.summary.beats_per_fraction();
    let failing: Vec<String> = m
        .summary
        .curve_fractions
        .iter()
        .zip(&beats)
        .filter(|(_, b)| !**b)
        .map(|(f, _)| format!("{:.0}%", 100.0 * f))
        .collect();
    let _ = writeln!(
        s,
        "Thesis finding \"LQR + full prior beats both priors alone at every observed fraction\": **{}**.\n",
        if failing.is_empty() {
            "holds here".to_owned()
        } else {
            format!("does not hold at {}", failing.join(", "))
        }
    );
    let diffs: Vec<String> = (0..m.summary.curve_fractions.len())
        .map(|fi| {
            let d: Vec<f64> = m
                .reps
                .iter()
                .filter_map(|r| {
                    Some(
                        r.current.get("lqr_full")?.get(fi)?
                            - r.current.get("full_prior")?.get(fi)?,
                    )
                })
                .collect();
            let (mean, se) = mean_se(&d);
            format!("{mean:+.3} ± {se:.3}")
        })
        .collect();
    let _ = writeln!(
        s,
        "LQR + full prior minus the full prior alone, current-target log-loss per fraction (nats; mean ± standard error over repetitions, paired): {}.\n",
        diffs.join(", ")
    );
    for (si, (seg, title)) in [
        ("with_segmentation", "with ground-truth segmentation"),
        ("without_segmentation", "without ground-truth segmentation"),
    ]
    .iter()
    .enumerate()
    {
        let _ = writeln!(
            s,
            "Table 6.I, {title} (LQR + full prior; %, mean ± standard error over {} repetitions; thesis beside):\n",
            m.reps.len()
        );
        let _ = writeln!(
            s,
            "| observed | accuracy | thesis | macro precision | thesis | macro recall | thesis |\n|---|---|---|---|---|---|---|"
        );
        for (f, row) in m.summary.table_fractions.iter().zip(&m.summary.table[si]) {
            let fk = fraction_key(*f);
            let cell = |k: usize| format!("{:.1} ± {:.1}", row[k].0, row[k].1);
            let _ = writeln!(
                s,
                "| LQR {:.0}% | {} | {} | {} | {} | {} | {} |",
                100.0 * f,
                cell(0),
                thesis_cell(seg, &fk, "accuracy"),
                cell(1),
                thesis_cell(seg, &fk, "macro_precision"),
                cell(2),
                thesis_cell(seg, &fk, "macro_recall"),
            );
        }
        if si == 0 {
            let _ = writeln!(
                s,
                "| ATCRF 100% (thesis's quote) | - | {} | - | {} | - | {} |",
                thesis_cell(seg, "atcrf_1.0", "accuracy"),
                thesis_cell(seg, "atcrf_1.0", "macro_precision"),
                thesis_cell(seg, "atcrf_1.0", "macro_recall"),
            );
        }
        let _ = writeln!(s);
    }
    let _ = writeln!(
        s,
        "Intentions: {}. Whole section ran in {}.\n",
        Intention::ALL.map(Intention::name).join(", "),
        fmt_seconds(m.seconds)
    );
    for f in m.figures {
        if let Some(name) = f.file_name().and_then(|n| n.to_str()) {
            let _ = writeln!(s, "![{name}]({name})");
        }
    }
    s
}
