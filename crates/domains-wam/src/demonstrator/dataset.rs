//! The demonstration data set on disk: a manifest plus one recorded-demonstration pair
//! (`<name>.json` scene, `<name>.csv` joint angles) per demonstration, in one folder per task.
//!
//! ```text
//! <dir>/dataset.json                  manifest (format "wam-dataset/1")
//! <dir>/approach-right/approach-right-u0-00.json, .csv
//! <dir>/approach-left/...
//! <dir>/can-moving/...
//! ```

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::ee_path;
use super::users::UserStyle;
use crate::arm::Arm;
use crate::config::JointLimits;
use crate::error::{Error, Result};
use crate::scene::Task;
use crate::trajectory::{Demonstration, load_demonstration, write_demonstration};

/// The manifest's format tag.
pub const DATASET_FORMAT: &str = "wam-dataset/1";
/// The manifest's file name inside the data set folder.
pub const MANIFEST_FILE: &str = "dataset.json";

/// One demonstration of the data set.
#[derive(Debug, Clone, PartialEq)]
pub struct DemoRecord {
    /// The task (equal to the scene's).
    pub task: Task,
    /// The user, an index into [`Dataset::users`].
    pub user: usize,
    /// The demonstration's index among the user's demonstrations of the task.
    pub index: usize,
    /// Planning attempts it took (1 = the first attempt was accepted).
    pub attempts: usize,
    /// Scene and trajectory; the name is the file stem.
    pub demonstration: Demonstration,
}

/// A generated or loaded data set.
#[derive(Debug, Clone, PartialEq)]
pub struct Dataset {
    /// The master seed it was generated from.
    pub seed: u64,
    /// The sampling interval of every trajectory (seconds).
    pub dt: f64,
    /// The users, with their style parameters.
    pub users: Vec<UserStyle>,
    /// The demonstrations, ordered by task, user, index.
    pub records: Vec<DemoRecord>,
}

impl Dataset {
    /// The records of one task, in order.
    pub fn task(&self, task: Task) -> impl Iterator<Item = &DemoRecord> {
        self.records.iter().filter(move |r| r.task == task)
    }

    /// The demonstrations of one task, in order.
    #[must_use]
    pub fn demonstrations(&self, task: Task) -> Vec<&Demonstration> {
        self.task(task).map(|r| &r.demonstration).collect()
    }

    /// The end-effector paths of one task's demonstrations, with their user, for plotting.
    #[must_use]
    pub fn ee_paths(&self, arm: &Arm, task: Task) -> Vec<(usize, Vec<[f64; 3]>)> {
        self.task(task)
            .map(|r| (r.user, ee_path(arm, &r.demonstration.trajectory)))
            .collect()
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
enum Format {
    #[serde(rename = "wam-dataset/1")]
    V1,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Entry {
    name: String,
    task: Task,
    user: usize,
    index: usize,
    attempts: usize,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct Manifest {
    format: Format,
    seed: u64,
    dt: f64,
    users: Vec<UserStyle>,
    demos: Vec<Entry>,
}

fn plain_stem(name: &str) -> bool {
    !name.is_empty() && !name.contains(['/', '\\']) && name != "." && name != ".."
}

/// Writes the data set to `dir` (created if needed): the manifest [`MANIFEST_FILE`] and per
/// record `<dir>/<task>/<name>.json` + `.csv` ([`write_demonstration`]). Every value
/// re-loads bit for bit ([`load_dataset`]). Rejects records whose task differs from their
/// scene's, users out of range, names that are not plain file stems or repeat, invalid user
/// styles and a non-positive `dt`.
pub fn write_dataset(dir: &Path, dataset: &Dataset) -> Result<()> {
    if !(dataset.dt.is_finite() && dataset.dt > 0.0) {
        return Err(Error::param(
            "dt",
            format!("{} must be positive", dataset.dt),
        ));
    }
    for u in &dataset.users {
        u.validate()?;
    }
    let mut names: Vec<&str> = Vec::with_capacity(dataset.records.len());
    for r in &dataset.records {
        let name = r.demonstration.name.as_str();
        if !plain_stem(name) || names.contains(&name) {
            return Err(Error::param(
                "name",
                format!("{name:?} is not a plain, unique file stem"),
            ));
        }
        names.push(name);
        if r.demonstration.scene.task != r.task {
            return Err(Error::param(
                "task",
                format!(
                    "{name}: record task {} but scene task {}",
                    r.task.name(),
                    r.demonstration.scene.task.name()
                ),
            ));
        }
        if r.user >= dataset.users.len() {
            return Err(Error::param(
                "user",
                format!("{name}: user {} of {}", r.user, dataset.users.len()),
            ));
        }
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    for r in &dataset.records {
        write_demonstration(&dir.join(r.task.name()), &r.demonstration)?;
    }
    let manifest = Manifest {
        format: Format::V1,
        seed: dataset.seed,
        dt: dataset.dt,
        users: dataset.users.clone(),
        demos: dataset
            .records
            .iter()
            .map(|r| Entry {
                name: r.demonstration.name.clone(),
                task: r.task,
                user: r.user,
                index: r.index,
                attempts: r.attempts,
            })
            .collect(),
    };
    let path = dir.join(MANIFEST_FILE);
    // Strings, integers, finite floats: serialization cannot fail.
    let text = serde_json::to_string_pretty(&manifest)
        .unwrap_or_else(|_| unreachable!("manifest serializes"));
    std::fs::write(&path, text).map_err(|e| Error::io(&path, e))
}

/// Parses a manifest (the text of [`MANIFEST_FILE`]; `path` names it in errors).
fn parse_manifest(text: &str, path: &Path) -> Result<Manifest> {
    let m: Manifest = serde_json::from_str(text).map_err(|e| Error::Json {
        path: path.to_path_buf(),
        line: e.line(),
        column: e.column(),
        what: e.to_string(),
    })?;
    let layout = |what: String| Error::Layout {
        path: path.to_path_buf(),
        what,
    };
    if !(m.dt.is_finite() && m.dt > 0.0) {
        return Err(layout(format!("dt = {} must be positive", m.dt)));
    }
    for (i, u) in m.users.iter().enumerate() {
        u.validate()
            .map_err(|e| layout(format!("users[{i}]: {e}")))?;
    }
    for (i, d) in m.demos.iter().enumerate() {
        if !plain_stem(&d.name) {
            return Err(layout(format!(
                "demos[{i}].name {:?} is not a plain file stem",
                d.name
            )));
        }
        if m.demos[..i].iter().any(|o| o.name == d.name) {
            return Err(layout(format!("demos[{i}].name {:?} repeats", d.name)));
        }
        if d.user >= m.users.len() {
            return Err(layout(format!(
                "demos[{i}].user {} but {} users",
                d.user,
                m.users.len()
            )));
        }
    }
    Ok(m)
}

/// Reads a data set written by [`write_dataset`]: the manifest, then every listed
/// demonstration (scenes validated against the WAM's joint limits). Errors: a missing or
/// malformed manifest ([`Error::Io`], [`Error::Json`] with line and column, [`Error::Layout`]
/// for values out of range), a listed file missing or malformed (the trajectory and scene
/// readers' errors, naming file and line), a scene of another task than listed, or a
/// trajectory not sampled at the manifest's `dt` ([`Error::Layout`] naming the file).
pub fn load_dataset(dir: &Path) -> Result<Dataset> {
    let path = dir.join(MANIFEST_FILE);
    let text = std::fs::read_to_string(&path).map_err(|e| Error::io(&path, e))?;
    let m = parse_manifest(&text, &path)?;
    let limits = JointLimits::wam();
    let mut records = Vec::with_capacity(m.demos.len());
    for d in &m.demos {
        let folder = dir.join(d.task.name());
        let scene_path: PathBuf = folder.join(format!("{}.json", d.name));
        let csv_path: PathBuf = folder.join(format!("{}.csv", d.name));
        let demonstration = load_demonstration(&scene_path, &csv_path, &limits)?;
        if demonstration.scene.task != d.task {
            return Err(Error::Layout {
                path: scene_path,
                what: format!(
                    "scene task {} but the manifest lists {}",
                    demonstration.scene.task.name(),
                    d.task.name()
                ),
            });
        }
        let times = demonstration.trajectory.times();
        if let Some(k) = (1..times.len()).find(|&k| {
            ((times[k] - times[0]) - k as f64 * m.dt).abs() > 1e-9 * (1.0 + times[k].abs())
        }) {
            return Err(Error::Layout {
                path: csv_path,
                what: format!("sample {k} at t = {} is off the {} s grid", times[k], m.dt),
            });
        }
        records.push(DemoRecord {
            task: d.task,
            user: d.user,
            index: d.index,
            attempts: d.attempts,
            demonstration,
        });
    }
    Ok(Dataset {
        seed: m.seed,
        dt: m.dt,
        users: m.users,
        records,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::demonstrator::default_users;
    use proptest::prelude::*;

    fn manifest(seed: u64, dt: f64, entries: Vec<(String, usize, usize, usize)>) -> Manifest {
        Manifest {
            format: Format::V1,
            seed,
            dt,
            users: default_users(),
            demos: entries
                .into_iter()
                .enumerate()
                .map(|(i, (name, user, index, attempts))| Entry {
                    name,
                    task: Task::ALL[i % 3],
                    user,
                    index,
                    attempts,
                })
                .collect(),
        }
    }

    proptest! {
        #![proptest_config(ProptestConfig {
            cases: 64,
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x4d41_4e31),
            ..ProptestConfig::default()
        })]

        /// Any valid manifest re-parses to itself, bit for bit.
        #[test]
        fn manifests_round_trip(
            seed in any::<u64>(),
            dt in 1e-4f64..1.0,
            entries in proptest::collection::vec((0usize..4, 0usize..100, 1usize..20), 0..12),
        ) {
            let entries = entries
                .into_iter()
                .enumerate()
                .map(|(i, (u, k, a))| (format!("demo-{i}"), u, k, a))
                .collect();
            let m = manifest(seed, dt, entries);
            let text = serde_json::to_string_pretty(&m).expect("json");
            let back = parse_manifest(&text, Path::new("m.json")).expect("parse");
            prop_assert_eq!(back, m);
        }

        /// Truncating a manifest anywhere gives a JSON error with a position, never a panic.
        #[test]
        fn truncated_manifests_are_json_errors(cut in 0usize..2000) {
            let m = manifest(3, 0.05, vec![("a".into(), 1, 0, 1), ("b".into(), 2, 1, 3)]);
            let text = serde_json::to_string_pretty(&m).expect("json");
            let cut = cut.min(text.len() - 1);
            let err = parse_manifest(&text[..cut], Path::new("m.json")).expect_err("truncated");
            let is_json_error_with_position = matches!(err, Error::Json { line, .. } if line >= 1);
            prop_assert!(is_json_error_with_position, "{}", err);
        }
    }

    #[test]
    fn bad_manifest_values_are_layout_errors() {
        let p = Path::new("m.json");
        let base = manifest(1, 0.05, vec![("a".into(), 0, 0, 1)]);
        let text = |m: &Manifest| serde_json::to_string(m).expect("json");
        let mut m = base.clone();
        m.demos[0].user = 4;
        assert!(
            matches!(parse_manifest(&text(&m), p), Err(Error::Layout { what, .. }) if what.contains("user"))
        );
        let mut m = base.clone();
        m.demos.push(m.demos[0].clone());
        assert!(
            matches!(parse_manifest(&text(&m), p), Err(Error::Layout { what, .. }) if what.contains("repeats"))
        );
        let mut m = base.clone();
        m.demos[0].name = "../x".into();
        assert!(matches!(
            parse_manifest(&text(&m), p),
            Err(Error::Layout { .. })
        ));
        let mut m = base.clone();
        m.users[1].speed = -1.0;
        assert!(
            matches!(parse_manifest(&text(&m), p), Err(Error::Layout { what, .. }) if what.contains("users[1]"))
        );
        let mut m = base;
        m.dt = 0.0;
        assert!(matches!(
            parse_manifest(&text(&m), p),
            Err(Error::Layout { .. })
        ));
        // Wrong tag and unknown fields name line and column.
        let bad = text(&manifest(1, 0.05, vec![])).replace("wam-dataset/1", "wam-dataset/9");
        assert!(matches!(
            parse_manifest(&bad, p),
            Err(Error::Json { line: 1, .. })
        ));
        let extra = text(&manifest(1, 0.05, vec![])).replacen('{', "{\"extra\":1,", 1);
        assert!(matches!(parse_manifest(&extra, p), Err(Error::Json { .. })));
    }
}
