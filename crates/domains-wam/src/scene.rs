//! Scenes: a table, a target object, obstacle boxes, the task and the start and goal
//! configurations; the JSON scene file (`wam-scene/1`).

use std::path::Path;

use nalgebra::Vector3;
use serde::{Deserialize, Serialize};

use crate::config::{Config, JointLimits};
use crate::error::{Error, Result};
use crate::geometry::Obb;

/// The three tasks of thesis ch. 7.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Task {
    /// T1: approach the target object from the right side (from the arm's perspective).
    ApproachRight,
    /// T2: approach the target object from the left side.
    ApproachLeft,
    /// T3: carry a liquid-filled can to a target destination without spilling.
    CanMoving,
}

impl Task {
    /// All tasks.
    pub const ALL: [Self; 3] = [Self::ApproachRight, Self::ApproachLeft, Self::CanMoving];

    /// The file name of the task (`approach-right`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::ApproachRight => "approach-right",
            Self::ApproachLeft => "approach-left",
            Self::CanMoving => "can-moving",
        }
    }

    /// For the approach tasks, the sign of the required side along the target's left normal
    /// (see [`Scene::side_normal`]): -1 right, +1 left; `None` for Can-Moving.
    #[must_use]
    pub fn side_sign(self) -> Option<f64> {
        match self {
            Self::ApproachRight => Some(-1.0),
            Self::ApproachLeft => Some(1.0),
            Self::CanMoving => None,
        }
    }
}

/// A box standing upright, rotated by `yaw` about the vertical (metres, radians).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BoxShape {
    /// Centre `[x, y, z]` in the world frame.
    pub center: [f64; 3],
    /// Half extents along the box's own x, y, z (all positive).
    pub half_extents: [f64; 3],
    /// Rotation about the world z axis.
    pub yaw: f64,
}

impl BoxShape {
    /// The box for distance queries (an error for non-finite values or negative sizes).
    pub fn obb(&self) -> Result<Obb> {
        Obb::with_yaw(
            Vector3::from(self.center),
            Vector3::from(self.half_extents),
            self.yaw,
        )
    }

    /// Height of the top face.
    #[must_use]
    pub fn top(&self) -> f64 {
        self.center[2] + self.half_extents[2]
    }

    fn validate(&self, field: &str) -> Result<()> {
        for (i, v) in self.center.iter().enumerate() {
            if !v.is_finite() {
                return Err(Error::scene(
                    format!("{field}.center[{i}]"),
                    format!("{v} is not finite"),
                ));
            }
        }
        for (i, v) in self.half_extents.iter().enumerate() {
            if !(v.is_finite() && *v > 0.0) {
                return Err(Error::scene(
                    format!("{field}.half_extents[{i}]"),
                    format!("{v} must be positive and finite"),
                ));
            }
        }
        if !self.yaw.is_finite() {
            return Err(Error::scene(format!("{field}.yaw"), "not finite"));
        }
        Ok(())
    }
}

/// The scene file's format tag.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub enum SceneFormat {
    /// Version 1.
    #[default]
    #[serde(rename = "wam-scene/1")]
    V1,
}

/// A tabletop scene. The world frame is DH frame 0: origin at the shoulder (where joint axes
/// 1 and 2 meet), z up; the arm faces +x.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scene {
    /// Format tag, `"wam-scene/1"`.
    pub format: SceneFormat,
    /// A name (free text).
    pub name: String,
    /// The task the scene poses.
    pub task: Task,
    /// The table.
    pub table: BoxShape,
    /// The target object (for the approach tasks the object to approach, for Can-Moving the
    /// destination marker). A collision object like the others.
    pub target: BoxShape,
    /// Obstacle boxes.
    pub obstacles: Vec<BoxShape>,
    /// Start configuration.
    pub start: Config,
    /// Goal configuration.
    pub goal: Config,
}

impl Scene {
    /// Checks every value: finite centres and yaws, positive half extents, start and goal
    /// within `limits`, and for the approach tasks a target away from the base axis (the
    /// side is defined relative to the direction from the base to the target).
    pub fn validate(&self, limits: &JointLimits) -> Result<()> {
        self.validate_shapes()?;
        for (field, q) in [("start", &self.start), ("goal", &self.goal)] {
            if let Some((j, v)) = limits.violation(q) {
                return Err(Error::scene(
                    format!("{field}[{j}]"),
                    format!(
                        "q{} = {v} outside the joint limits [{}, {}]",
                        j + 1,
                        limits.lower()[j],
                        limits.upper()[j]
                    ),
                ));
            }
        }
        if self.task.side_sign().is_some()
            && self.target.center[0].hypot(self.target.center[1]) < 0.05
        {
            return Err(Error::scene(
                "target.center",
                "an approach target must be at least 0.05 m from the base axis",
            ));
        }
        Ok(())
    }

    /// Finite centres and yaws, positive half extents (what the file format can carry).
    fn validate_shapes(&self) -> Result<()> {
        self.table.validate("table")?;
        self.target.validate("target")?;
        for (i, b) in self.obstacles.iter().enumerate() {
            b.validate(&format!("obstacles[{i}]"))?;
        }
        Ok(())
    }

    /// Horizontal unit vector pointing to the arm's left of the target: `z x u` with `u` the
    /// horizontal direction from the base axis to the target centre. A point `p` is on the
    /// target's left when `(p - target) . n > 0`, on its right when `< 0` ("right" as seen by
    /// the arm looking at the target). For a target on the base axis (rejected by
    /// [`Scene::validate`] for approach tasks) it is `+y`.
    #[must_use]
    pub fn side_normal(&self) -> Vector3<f64> {
        let (x, y) = (self.target.center[0], self.target.center[1]);
        let r = x.hypot(y);
        if r > 0.0 {
            Vector3::new(-y / r, x / r, 0.0)
        } else {
            Vector3::new(0.0, 1.0, 0.0)
        }
    }

    /// The scene as pretty JSON.
    #[must_use]
    pub fn to_json(&self) -> String {
        // Only maps with string keys, finite floats and strings: serialization cannot fail.
        serde_json::to_string_pretty(self).unwrap_or_else(|_| unreachable!("scene serializes"))
    }

    /// Parses and validates a scene from JSON text (`path` names the source in errors).
    pub fn from_json(text: &str, path: &Path, limits: &JointLimits) -> Result<Self> {
        let scene: Self = serde_json::from_str(text).map_err(|e| Error::Json {
            path: path.to_path_buf(),
            line: e.line(),
            column: e.column(),
            what: e.to_string(),
        })?;
        scene.validate(limits).map_err(|e| match e {
            Error::InvalidScene { field, what, .. } => Error::InvalidScene {
                path: Some(path.to_path_buf()),
                field,
                what,
            },
            other => other,
        })?;
        Ok(scene)
    }
}

/// Reads and validates a scene file.
pub fn load_scene(path: &Path, limits: &JointLimits) -> Result<Scene> {
    let text = std::fs::read_to_string(path).map_err(|e| Error::io(path, e))?;
    Scene::from_json(&text, path, limits)
}

/// Writes a scene file (pretty JSON; floats in shortest round-trip form, so
/// [`load_scene`] gives back the same scene bit for bit). Refuses boxes the reader would
/// reject (non-finite values, non-positive sizes).
pub fn write_scene(path: &Path, scene: &Scene) -> Result<()> {
    scene.validate_shapes().map_err(|e| match e {
        Error::InvalidScene { field, what, .. } => Error::InvalidScene {
            path: Some(path.to_path_buf()),
            field,
            what,
        },
        other => other,
    })?;
    std::fs::write(path, scene.to_json()).map_err(|e| Error::io(path, e))
}
