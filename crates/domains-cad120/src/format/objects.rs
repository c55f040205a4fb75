//! Per-frame object positions, `<video_id>_objpos.txt` (a file this crate defines; see the
//! crate README for how to derive it from the dataset's `<video_id>_obj<k>.txt` annotations).
//!
//! One line per object and frame: `frame,object_id,x,y,z`, positions in millimetres in the
//! skeleton's camera frame. Lines are sorted by frame, then object id; an object missing from a
//! frame was not detected there.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{check_finite_out, fields, integer, number, read_text, write_text};
use crate::error::{Error, Result};

/// One object position.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ObjectPosition {
    /// Frame number.
    pub frame: u32,
    /// Object id (as in `activityLabel.txt`).
    pub object: u32,
    /// Centre in millimetres, camera frame.
    pub xyz: [f64; 3],
}

/// Parses object-position text.
pub fn parse_object_positions(text: &str, path: &Path) -> Result<Vec<ObjectPosition>> {
    let mut out: Vec<ObjectPosition> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let f = fields(raw);
        if f.len() != 5 {
            return Err(Error::parse(
                path,
                line,
                format!("expected frame,object_id,x,y,z (5 fields), got {}", f.len()),
            ));
        }
        let frame = integer(path, line, "1 (frame)", f[0])?;
        let object = integer(path, line, "2 (object id)", f[1])?;
        let mut xyz = [0.0; 3];
        for k in 0..3 {
            xyz[k] = number(
                path,
                line,
                &|| format!("{} ({})", k + 3, ["x", "y", "z"][k]),
                f[k + 2],
            )?;
        }
        if let Some(p) = out.last()
            && (frame, object) <= (p.frame, p.object)
        {
            return Err(Error::parse(
                path,
                line,
                format!(
                    "(frame {frame}, object {object}) does not follow (frame {}, object {}): lines must be sorted by frame, then object",
                    p.frame, p.object
                ),
            ));
        }
        out.push(ObjectPosition { frame, object, xyz });
    }
    Ok(out)
}

/// Reads an object-position file.
pub fn read_object_positions(path: &Path) -> Result<Vec<ObjectPosition>> {
    parse_object_positions(&read_text(path)?, path)
}

/// Formats object positions (must be sorted by frame, then object).
pub fn format_object_positions(positions: &[ObjectPosition], path: &Path) -> Result<String> {
    let mut out = String::with_capacity(positions.len() * 40);
    let mut prev: Option<(u32, u32)> = None;
    for p in positions {
        if prev.is_some_and(|q| (p.frame, p.object) <= q) {
            return Err(Error::InvalidParameter {
                name: "object positions",
                reason: format!("{}: not sorted by frame, then object", path.display()),
            });
        }
        prev = Some((p.frame, p.object));
        for &v in &p.xyz {
            check_finite_out(
                path,
                &|| format!("object {} at frame {}", p.object, p.frame),
                v,
            )?;
        }
        let _ = writeln!(
            out,
            "{},{},{},{},{}",
            p.frame, p.object, p.xyz[0], p.xyz[1], p.xyz[2]
        );
    }
    Ok(out)
}

/// Writes an object-position file.
pub fn write_object_positions(path: &Path, positions: &[ObjectPosition]) -> Result<()> {
    write_text(path, &format_object_positions(positions, path)?)
}
