//! Skeleton files (`<video_id>.txt`): one line per frame, then `END`.
//!
//! A frame line is `frame,` followed by joints 1–11, each `O11,...,O33,ORI_CONF,X,Y,Z,POS_CONF`
//! (a row-major 3x3 orientation, its confidence, the position in millimetres, its confidence),
//! then joints 12–15, each `X,Y,Z,POS_CONF`: 1 + 11 x 14 + 4 x 4 = 171 fields.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{check_finite_out, fields, integer, number, read_text, write_text};
use crate::error::{Error, Result};

/// Joints with an orientation (the first 11).
pub const ORIENTED_JOINTS: usize = 11;
/// All joints.
pub const JOINTS: usize = 15;
/// Fields of a frame line, the frame number included.
pub const FIELDS_PER_LINE: usize = 1 + ORIENTED_JOINTS * 14 + (JOINTS - ORIENTED_JOINTS) * 4;

/// The 15 joints in file order (1-based numbers in the dataset's README are `index() + 1`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub enum Joint {
    /// 1
    Head,
    /// 2
    Neck,
    /// 3
    Torso,
    /// 4
    LeftShoulder,
    /// 5
    LeftElbow,
    /// 6
    RightShoulder,
    /// 7
    RightElbow,
    /// 8
    LeftHip,
    /// 9
    LeftKnee,
    /// 10
    RightHip,
    /// 11
    RightKnee,
    /// 12 (position only)
    LeftHand,
    /// 13 (position only)
    RightHand,
    /// 14 (position only)
    LeftFoot,
    /// 15 (position only)
    RightFoot,
}

impl Joint {
    /// All joints in file order.
    pub const ALL: [Self; JOINTS] = [
        Self::Head,
        Self::Neck,
        Self::Torso,
        Self::LeftShoulder,
        Self::LeftElbow,
        Self::RightShoulder,
        Self::RightElbow,
        Self::LeftHip,
        Self::LeftKnee,
        Self::RightHip,
        Self::RightKnee,
        Self::LeftHand,
        Self::RightHand,
        Self::LeftFoot,
        Self::RightFoot,
    ];

    /// 0-based position in the file.
    #[must_use]
    pub fn index(self) -> usize {
        self as usize
    }

    /// A readable name (`left hand`).
    #[must_use]
    pub fn name(self) -> &'static str {
        [
            "head",
            "neck",
            "torso",
            "left shoulder",
            "left elbow",
            "right shoulder",
            "right elbow",
            "left hip",
            "left knee",
            "right hip",
            "right knee",
            "left hand",
            "right hand",
            "left foot",
            "right foot",
        ][self.index()]
    }
}

/// A joint orientation: a row-major 3x3 matrix and the tracker's confidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Orientation {
    /// Row-major 3x3 rotation.
    pub matrix: [f64; 9],
    /// Confidence as written by the tracker (0 or 1 in the released data).
    pub confidence: f64,
}

/// A joint position (millimetres, camera frame) and the tracker's confidence.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Position {
    /// `x, y, z` in millimetres.
    pub xyz: [f64; 3],
    /// Confidence (0 means the tracker lost the joint; the position is then unreliable).
    pub confidence: f64,
}

/// One skeleton frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SkeletonFrame {
    /// Frame number as written (1-based in the released data).
    pub frame: u32,
    /// Orientations of joints 1–11.
    pub orientations: [Orientation; ORIENTED_JOINTS],
    /// Positions of joints 1–15.
    pub positions: [Position; JOINTS],
}

impl SkeletonFrame {
    /// The position of a joint.
    #[must_use]
    pub fn position(&self, joint: Joint) -> &Position {
        &self.positions[joint.index()]
    }
}

fn field_name(col: usize) -> String {
    // col is 0-based over the whole line; 0 is the frame number.
    if col == 0 {
        return "1 (frame)".into();
    }
    let k = col - 1;
    let (joint, within, oriented) = if k < ORIENTED_JOINTS * 14 {
        (k / 14, k % 14, true)
    } else {
        let r = k - ORIENTED_JOINTS * 14;
        (ORIENTED_JOINTS + r / 4, r % 4, false)
    };
    let j = Joint::ALL[joint];
    let what = if oriented {
        match within {
            0..=8 => format!("orientation[{}][{}]", within / 3, within % 3),
            9 => "orientation confidence".into(),
            10..=12 => ["x", "y", "z"][within - 10].into(),
            _ => "position confidence".into(),
        }
    } else {
        match within {
            0..=2 => ["x", "y", "z"][within].into(),
            _ => "position confidence".into(),
        }
    };
    format!("{} (joint {} {}: {what})", col + 1, joint + 1, j.name())
}

/// Parses skeleton text; `path` names the file in errors.
pub fn parse_skeleton(text: &str, path: &Path) -> Result<Vec<SkeletonFrame>> {
    let mut frames: Vec<SkeletonFrame> = Vec::new();
    let mut ended = false;
    let mut last_line = 0;
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        last_line = line;
        if raw.trim().is_empty() {
            continue;
        }
        if ended {
            return Err(Error::parse(path, line, "data after the END line"));
        }
        let f = fields(raw);
        if f.len() == 1 && f[0] == "END" {
            ended = true;
            continue;
        }
        if f.len() != FIELDS_PER_LINE {
            let joints_hint = if f.len() > 1 {
                format!(
                    " (a frame line has the frame number, 11 joints with orientation x 14 and 4 joints x 4 = {FIELDS_PER_LINE} fields)"
                )
            } else {
                String::new()
            };
            return Err(Error::parse(
                path,
                line,
                format!(
                    "expected {FIELDS_PER_LINE} fields, got {}{joints_hint}",
                    f.len()
                ),
            ));
        }
        let frame = integer(path, line, &field_name(0), f[0])?;
        if let Some(prev) = frames.last()
            && frame <= prev.frame
        {
            return Err(Error::parse_field(
                path,
                line,
                field_name(0),
                format!("frame {frame} does not follow frame {}", prev.frame),
            ));
        }
        let num = |col: usize| number(path, line, &|| field_name(col), f[col]);
        let mut orientations = [Orientation {
            matrix: [0.0; 9],
            confidence: 0.0,
        }; ORIENTED_JOINTS];
        let mut positions = [Position {
            xyz: [0.0; 3],
            confidence: 0.0,
        }; JOINTS];
        for j in 0..JOINTS {
            let base = if j < ORIENTED_JOINTS {
                let base = 1 + j * 14;
                for k in 0..9 {
                    orientations[j].matrix[k] = num(base + k)?;
                }
                orientations[j].confidence = num(base + 9)?;
                base + 10
            } else {
                1 + ORIENTED_JOINTS * 14 + (j - ORIENTED_JOINTS) * 4
            };
            for k in 0..3 {
                positions[j].xyz[k] = num(base + k)?;
            }
            positions[j].confidence = num(base + 3)?;
        }
        frames.push(SkeletonFrame {
            frame,
            orientations,
            positions,
        });
    }
    if !ended {
        return Err(Error::parse(
            path,
            last_line + 1,
            "missing END line (truncated file?)",
        ));
    }
    Ok(frames)
}

/// Reads a skeleton file.
pub fn read_skeleton(path: &Path) -> Result<Vec<SkeletonFrame>> {
    parse_skeleton(&read_text(path)?, path)
}

/// Formats skeleton frames as the file's text (frame lines, then `END`).
pub fn format_skeleton(frames: &[SkeletonFrame], path: &Path) -> Result<String> {
    let mut out = String::with_capacity(frames.len() * FIELDS_PER_LINE * 10);
    let mut prev: Option<u32> = None;
    for fr in frames {
        if prev.is_some_and(|p| fr.frame <= p) {
            return Err(Error::InvalidParameter {
                name: "frames",
                reason: format!(
                    "{}: frame numbers must increase ({})",
                    path.display(),
                    fr.frame
                ),
            });
        }
        prev = Some(fr.frame);
        let _ = write!(out, "{}", fr.frame);
        let mut push = |v: f64, what: &dyn Fn() -> String| -> Result<()> {
            check_finite_out(path, what, v)?;
            let _ = write!(out, ",{v}");
            Ok(())
        };
        for (j, p) in fr.positions.iter().enumerate() {
            let what = || format!("frame {} joint {}", fr.frame, Joint::ALL[j].name());
            if j < ORIENTED_JOINTS {
                let o = &fr.orientations[j];
                for &m in &o.matrix {
                    push(m, &what)?;
                }
                push(o.confidence, &what)?;
            }
            for &x in &p.xyz {
                push(x, &what)?;
            }
            push(p.confidence, &what)?;
        }
        out.push('\n');
    }
    out.push_str("END\n");
    Ok(out)
}

/// Writes a skeleton file.
pub fn write_skeleton(path: &Path, frames: &[SkeletonFrame]) -> Result<()> {
    write_text(path, &format_skeleton(frames, path)?)
}
