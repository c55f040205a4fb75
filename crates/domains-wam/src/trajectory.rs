//! Joint-space trajectories, their CSV file (`t,q1,...,q7`) and recorded demonstrations
//! (a scene file plus a trajectory file).

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use crate::config::{Config, DOF, JointLimits};
use crate::error::{Error, Result};
use crate::scene::{Scene, load_scene, write_scene};

/// The CSV header.
pub const CSV_HEADER: [&str; DOF + 1] = ["t", "q1", "q2", "q3", "q4", "q5", "q6", "q7"];

/// A trajectory: configurations at strictly increasing, finite times (seconds).
#[derive(Debug, Clone, PartialEq)]
pub struct Trajectory {
    times: Vec<f64>,
    configs: Vec<Config>,
}

impl Trajectory {
    /// At least one sample, as many times as configurations, times finite and strictly
    /// increasing. O(n).
    pub fn new(times: Vec<f64>, configs: Vec<Config>) -> Result<Self> {
        if times.is_empty() {
            return Err(Error::InvalidTrajectory {
                what: "no samples".into(),
            });
        }
        if times.len() != configs.len() {
            return Err(Error::InvalidTrajectory {
                what: format!("{} times for {} configurations", times.len(), configs.len()),
            });
        }
        for (i, t) in times.iter().enumerate() {
            if !t.is_finite() {
                return Err(Error::InvalidTrajectory {
                    what: format!("time {i} is {t}"),
                });
            }
            if i > 0 && *t <= times[i - 1] {
                return Err(Error::InvalidTrajectory {
                    what: format!(
                        "time {i} ({t}) does not exceed time {} ({})",
                        i - 1,
                        times[i - 1]
                    ),
                });
            }
        }
        Ok(Self { times, configs })
    }

    /// `n` samples of the straight joint-space path from `a` to `b` over `duration` seconds
    /// (`n >= 2`, `duration > 0`). A baseline and test helper.
    pub fn straight(a: &Config, b: &Config, n: usize, duration: f64) -> Result<Self> {
        if n < 2 || !(duration.is_finite() && duration > 0.0) {
            return Err(Error::param(
                "straight",
                format!("need n >= 2 and a positive duration, got n = {n}, duration = {duration}"),
            ));
        }
        let last = (n - 1) as f64;
        let times = (0..n).map(|k| duration * k as f64 / last).collect();
        let configs = (0..n).map(|k| a.lerp(b, k as f64 / last)).collect();
        Self::new(times, configs)
    }

    /// Sample times.
    #[must_use]
    pub fn times(&self) -> &[f64] {
        &self.times
    }

    /// Configurations.
    #[must_use]
    pub fn configs(&self) -> &[Config] {
        &self.configs
    }

    /// Number of samples (>= 1).
    #[must_use]
    pub fn len(&self) -> usize {
        self.times.len()
    }

    /// Always false (a trajectory has at least one sample); for clippy's `len` convention.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.times.is_empty()
    }

    /// The first sample outside `limits`, as `(sample, 0-based joint, angle)`.
    #[must_use]
    pub fn limit_violation(&self, limits: &JointLimits) -> Option<(usize, usize, f64)> {
        self.configs
            .iter()
            .enumerate()
            .find_map(|(k, q)| limits.violation(q).map(|(j, v)| (k, j, v)))
    }

    /// The CSV text: the header, then one `t,q1,...,q7` row per sample in Rust's shortest
    /// round-trip float form (so [`Trajectory::from_csv`] restores it bit for bit).
    #[must_use]
    pub fn to_csv(&self) -> String {
        let mut s = CSV_HEADER.join(",");
        s.push('\n');
        for (t, q) in self.times.iter().zip(&self.configs) {
            let _ = write!(s, "{t}");
            for v in q.as_array() {
                let _ = write!(s, ",{v}");
            }
            s.push('\n');
        }
        s
    }

    /// Parses CSV text (`path` names the source in errors). The first non-blank line must be
    /// the header `t,q1,...,q7` (case-insensitive); then one row of 8 numbers per sample.
    /// Spaces around fields, `\r\n` line ends and blank lines are tolerated. Errors name the
    /// 1-based line and the field (`t`, `q3`): wrong field count, non-numeric or non-finite
    /// values, non-increasing times, an empty file.
    pub fn from_csv(text: &str, path: &Path) -> Result<Self> {
        let mut times = Vec::new();
        let mut configs = Vec::new();
        let mut header_seen = false;
        for (idx, raw) in text.lines().enumerate() {
            let line_no = idx + 1;
            let line = raw.trim();
            if line.is_empty() {
                continue;
            }
            let fields: Vec<&str> = line.split(',').map(str::trim).collect();
            if !header_seen {
                let ok = fields.len() == CSV_HEADER.len()
                    && fields
                        .iter()
                        .zip(CSV_HEADER)
                        .all(|(f, h)| f.eq_ignore_ascii_case(h));
                if !ok {
                    return Err(Error::parse(
                        path,
                        line_no,
                        format!(
                            "expected the header {:?}, got {line:?}",
                            CSV_HEADER.join(",")
                        ),
                    ));
                }
                header_seen = true;
                continue;
            }
            if fields.len() != CSV_HEADER.len() {
                return Err(Error::parse(
                    path,
                    line_no,
                    format!("expected {} fields, got {}", CSV_HEADER.len(), fields.len()),
                ));
            }
            let mut values = [0.0; DOF + 1];
            for (k, (v, f)) in values.iter_mut().zip(&fields).enumerate() {
                *v = match f.parse::<f64>() {
                    Ok(x) if x.is_finite() => x,
                    Ok(x) => {
                        return Err(Error::parse_field(
                            path,
                            line_no,
                            CSV_HEADER[k],
                            format!("non-finite value {x}"),
                        ));
                    }
                    Err(_) => {
                        return Err(Error::parse_field(
                            path,
                            line_no,
                            CSV_HEADER[k],
                            format!("expected a number, got {f:?}"),
                        ));
                    }
                };
            }
            if let Some(&prev) = times.last() {
                if values[0] <= prev {
                    return Err(Error::parse_field(
                        path,
                        line_no,
                        "t",
                        format!("time {} does not exceed the previous {prev}", values[0]),
                    ));
                }
            }
            let mut q = [0.0; DOF];
            q.copy_from_slice(&values[1..]);
            let config = Config::new(q).map_err(|e| {
                let what = e.to_string();
                // Name the joint: the first out-of-range one.
                let j = q
                    .iter()
                    .position(|v| v.abs() > crate::config::MAX_ABS_ANGLE)
                    .unwrap_or(0);
                Error::parse_field(path, line_no, CSV_HEADER[j + 1], what)
            })?;
            times.push(values[0]);
            configs.push(config);
        }
        if !header_seen {
            return Err(Error::parse(path, 1, "empty file: no header"));
        }
        if times.is_empty() {
            return Err(Error::parse(
                path,
                text.lines().count().max(1),
                "no samples after the header",
            ));
        }
        Self::new(times, configs).map_err(|e| Error::parse(path, 1, e.to_string()))
    }
}

/// Reads a trajectory CSV file.
pub fn load_trajectory(path: &Path) -> Result<Trajectory> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Trajectory::from_csv(&text, path)
}

/// Writes a trajectory CSV file.
pub fn write_trajectory(path: &Path, trajectory: &Trajectory) -> Result<()> {
    std::fs::write(path, trajectory.to_csv()).map_err(|e| Error::io(path, e))
}

/// A recorded demonstration: its scene and its joint trajectory. On disk, `<name>.json` (the
/// scene) beside `<name>.csv` (the trajectory).
#[derive(Debug, Clone, PartialEq)]
pub struct Demonstration {
    /// The file stem.
    pub name: String,
    /// The scene.
    pub scene: Scene,
    /// The demonstrated trajectory.
    pub trajectory: Trajectory,
}

/// Reads one demonstration from its scene file and trajectory file.
pub fn load_demonstration(
    scene_path: &Path,
    csv_path: &Path,
    limits: &JointLimits,
) -> Result<Demonstration> {
    let scene = load_scene(scene_path, limits)?;
    let trajectory = load_trajectory(csv_path)?;
    let name = csv_path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    Ok(Demonstration {
        name,
        scene,
        trajectory,
    })
}

/// Writes `<dir>/<name>.json` and `<dir>/<name>.csv` (the folder is created if needed).
pub fn write_demonstration(dir: &Path, demo: &Demonstration) -> Result<()> {
    if demo.name.is_empty() || demo.name.contains(['/', '\\']) {
        return Err(Error::param(
            "name",
            format!("{:?} is not a plain file stem", demo.name),
        ));
    }
    std::fs::create_dir_all(dir).map_err(|e| Error::io(dir, e))?;
    write_scene(&dir.join(format!("{}.json", demo.name)), &demo.scene)?;
    write_trajectory(&dir.join(format!("{}.csv", demo.name)), &demo.trajectory)
}

/// Reads every demonstration of a folder: each `<name>.csv` with its `<name>.json`, sorted by
/// name. A trajectory without its scene file, or a scene without its trajectory, is a
/// [`Error::Layout`] error naming the file.
pub fn load_demonstrations(dir: &Path, limits: &JointLimits) -> Result<Vec<Demonstration>> {
    let mut stems: Vec<(String, bool, bool)> = Vec::new();
    let entries = std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))?;
    for entry in entries {
        let path = entry.map_err(|e| Error::io(dir, e))?.path();
        let (Some(stem), Some(ext)) = (path.file_stem(), path.extension()) else {
            continue;
        };
        let stem = stem.to_string_lossy().into_owned();
        let (csv, json) = (ext == "csv", ext == "json");
        if !(csv || json) {
            continue;
        }
        match stems.iter_mut().find(|(s, _, _)| *s == stem) {
            Some(e) => {
                e.1 |= csv;
                e.2 |= json;
            }
            None => stems.push((stem, csv, json)),
        }
    }
    stems.sort();
    let mut out = Vec::with_capacity(stems.len());
    for (stem, csv, json) in stems {
        let csv_path: PathBuf = dir.join(format!("{stem}.csv"));
        let json_path: PathBuf = dir.join(format!("{stem}.json"));
        match (csv, json) {
            (true, true) => out.push(load_demonstration(&json_path, &csv_path, limits)?),
            (true, false) => {
                return Err(Error::Layout {
                    path: csv_path,
                    what: format!("trajectory without its scene file {stem}.json"),
                });
            }
            _ => {
                return Err(Error::Layout {
                    path: json_path,
                    what: format!("scene without its trajectory file {stem}.csv"),
                });
            }
        }
    }
    Ok(out)
}
