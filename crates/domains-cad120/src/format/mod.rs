//! The CAD-120 file formats: skeleton files, the two label files and the per-frame object
//! positions the crate reads (see the crate README for the layout), plus the folder loader and
//! writer.
//!
//! All files are comma-separated text, one record a line. Readers tolerate a trailing comma, a
//! Windows line ending and spaces around fields (the released files are not uniform); writers
//! print numbers with Rust's shortest round-trip formatting, so written data re-loads exactly.

pub mod dataset;
pub mod labels;
pub mod objects;
pub mod skeleton;

use std::path::Path;

use crate::error::{Error, Result};

/// Splits a record into trimmed fields, dropping one empty field left by a trailing comma.
pub(crate) fn fields(line: &str) -> Vec<&str> {
    let mut f: Vec<&str> = line
        .trim_end_matches(['\r', '\n'])
        .split(',')
        .map(str::trim)
        .collect();
    if f.len() > 1 && f.last().is_some_and(|s| s.is_empty()) {
        f.pop();
    }
    f
}

/// A finite number, or a parse error naming the field.
pub(crate) fn number(path: &Path, line: usize, field: &dyn Fn() -> String, s: &str) -> Result<f64> {
    match s.parse::<f64>() {
        Ok(v) if v.is_finite() => Ok(v),
        Ok(v) => Err(Error::parse_field(
            path,
            line,
            field(),
            format!("non-finite value {v}"),
        )),
        Err(_) => Err(Error::parse_field(
            path,
            line,
            field(),
            format!("expected a number, got {s:?}"),
        )),
    }
}

/// A non-negative integer (frame numbers, object ids), or a parse error naming the field.
pub(crate) fn integer(path: &Path, line: usize, field: &str, s: &str) -> Result<u32> {
    s.parse::<u32>().map_err(|_| {
        Error::parse_field(
            path,
            line,
            field,
            format!("expected a non-negative integer, got {s:?}"),
        )
    })
}

/// Reads a whole text file.
pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).map_err(|e| Error::io(path, e))
}

/// Writes a whole text file.
pub(crate) fn write_text(path: &Path, text: &str) -> Result<()> {
    std::fs::write(path, text).map_err(|e| Error::io(path, e))
}

/// Rejects non-finite numbers before writing, so the writer never emits what the reader refuses.
pub(crate) fn check_finite_out(path: &Path, what: &dyn Fn() -> String, v: f64) -> Result<()> {
    if v.is_finite() {
        Ok(())
    } else {
        Err(Error::InvalidParameter {
            name: "data",
            reason: format!(
                "{}: cannot write non-finite {} ({v})",
                path.display(),
                what()
            ),
        })
    }
}
