//! `activityLabel.txt` and `labeling.txt`, one pair per activity folder.
//!
//! - `activityLabel.txt`: `video_id,activity,subject,id:type,id:type,...`, one line per video,
//!   listing the objects in the order their affordances appear in `labeling.txt`.
//! - `labeling.txt`: `video_id,start_frame,end_frame,sub_activity,affordance_1,...`, one line
//!   per sub-activity segment (frames inclusive), one affordance per object of the video.

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{fields, integer, read_text, write_text};
use crate::activity::{Activity, SubActivity};
use crate::error::{Error, Result};

/// An object of a video: its id (the `k` of `<video>_obj<k>.txt`) and type (`bowl`, `microwave`).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ObjectInfo {
    /// Object id.
    pub id: u32,
    /// Object type as written.
    pub kind: String,
}

/// One line of `activityLabel.txt`.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ActivityLabel {
    /// Video id (the skeleton file is `<video_id>.txt`).
    pub video_id: String,
    /// The high-level activity.
    pub activity: Activity,
    /// The subject as written (`Subject1`).
    pub subject: String,
    /// The video's objects.
    pub objects: Vec<ObjectInfo>,
}

/// One line of `labeling.txt`: a sub-activity segment.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SegmentLabel {
    /// Video id.
    pub video_id: String,
    /// First frame (inclusive).
    pub start: u32,
    /// Last frame (inclusive).
    pub end: u32,
    /// The sub-activity.
    pub sub_activity: SubActivity,
    /// One affordance label per object of the video (`reachable`, `movable`, `stationary`, ...).
    pub affordances: Vec<String>,
}

fn check_id(path: &Path, line: usize, field: &str, s: &str) -> Result<()> {
    if s.is_empty() {
        Err(Error::parse_field(path, line, field, "empty"))
    } else {
        Ok(())
    }
}

/// Parses `activityLabel.txt` text.
pub fn parse_activity_labels(text: &str, path: &Path) -> Result<Vec<ActivityLabel>> {
    let mut out: Vec<ActivityLabel> = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let f = fields(raw);
        if f.len() < 3 {
            return Err(Error::parse(
                path,
                line,
                format!(
                    "expected video_id,activity,subject[,id:type...], got {} fields",
                    f.len()
                ),
            ));
        }
        check_id(path, line, "1 (video id)", f[0])?;
        if out.iter().any(|a| a.video_id == f[0]) {
            return Err(Error::parse_field(
                path,
                line,
                "1 (video id)",
                format!("video {} listed twice", f[0]),
            ));
        }
        let activity = Activity::from_label(f[1]).ok_or_else(|| {
            Error::parse_field(
                path,
                line,
                "2 (activity)",
                format!("unknown activity {:?}", f[1]),
            )
        })?;
        check_id(path, line, "3 (subject)", f[2])?;
        let mut objects = Vec::with_capacity(f.len() - 3);
        for (k, o) in f[3..].iter().enumerate() {
            let name = format!("{} (object)", k + 4);
            let (id, kind) = o.split_once(':').ok_or_else(|| {
                Error::parse_field(
                    path,
                    line,
                    name.clone(),
                    format!("expected id:type, got {o:?}"),
                )
            })?;
            let id = integer(path, line, &name, id.trim())?;
            let kind = kind.trim();
            check_id(path, line, &name, kind)?;
            objects.push(ObjectInfo {
                id,
                kind: kind.to_string(),
            });
        }
        out.push(ActivityLabel {
            video_id: f[0].to_string(),
            activity,
            subject: f[2].to_string(),
            objects,
        });
    }
    Ok(out)
}

/// Parses `labeling.txt` text.
pub fn parse_segment_labels(text: &str, path: &Path) -> Result<Vec<SegmentLabel>> {
    let mut out = Vec::new();
    for (i, raw) in text.lines().enumerate() {
        let line = i + 1;
        if raw.trim().is_empty() {
            continue;
        }
        let f = fields(raw);
        if f.len() < 4 {
            return Err(Error::parse(
                path,
                line,
                format!(
                    "expected video_id,start,end,sub_activity[,affordance...], got {} fields",
                    f.len()
                ),
            ));
        }
        check_id(path, line, "1 (video id)", f[0])?;
        let start = integer(path, line, "2 (start frame)", f[1])?;
        let end = integer(path, line, "3 (end frame)", f[2])?;
        if end < start {
            return Err(Error::parse_field(
                path,
                line,
                "3 (end frame)",
                format!("end frame {end} before start frame {start}"),
            ));
        }
        let sub_activity = SubActivity::from_label(f[3]).ok_or_else(|| {
            Error::parse_field(
                path,
                line,
                "4 (sub-activity)",
                format!("unknown sub-activity {:?}", f[3]),
            )
        })?;
        for (k, a) in f[4..].iter().enumerate() {
            check_id(path, line, &format!("{} (affordance)", k + 5), a)?;
        }
        out.push(SegmentLabel {
            video_id: f[0].to_string(),
            start,
            end,
            sub_activity,
            affordances: f[4..].iter().map(|s| (*s).to_string()).collect(),
        });
    }
    Ok(out)
}

/// Reads `activityLabel.txt`.
pub fn read_activity_labels(path: &Path) -> Result<Vec<ActivityLabel>> {
    parse_activity_labels(&read_text(path)?, path)
}

/// Reads `labeling.txt`.
pub fn read_segment_labels(path: &Path) -> Result<Vec<SegmentLabel>> {
    parse_segment_labels(&read_text(path)?, path)
}

fn check_text(what: &str, s: &str) -> Result<()> {
    if s.is_empty() || s.contains([',', ':', '\n', '\r']) || s.trim() != s {
        Err(Error::InvalidParameter {
            name: "labels",
            reason: format!("{what} {s:?} is empty or contains a separator"),
        })
    } else {
        Ok(())
    }
}

/// Formats `activityLabel.txt`.
pub fn format_activity_labels(labels: &[ActivityLabel]) -> Result<String> {
    let mut out = String::new();
    for a in labels {
        check_text("video id", &a.video_id)?;
        check_text("subject", &a.subject)?;
        let _ = write!(out, "{},{},{}", a.video_id, a.activity.label(), a.subject);
        for o in &a.objects {
            check_text("object type", &o.kind)?;
            let _ = write!(out, ",{}:{}", o.id, o.kind);
        }
        out.push('\n');
    }
    Ok(out)
}

/// Formats `labeling.txt`.
pub fn format_segment_labels(labels: &[SegmentLabel]) -> Result<String> {
    let mut out = String::new();
    for s in labels {
        check_text("video id", &s.video_id)?;
        let _ = write!(
            out,
            "{},{},{},{}",
            s.video_id,
            s.start,
            s.end,
            s.sub_activity.label()
        );
        for a in &s.affordances {
            check_text("affordance", a)?;
            let _ = write!(out, ",{a}");
        }
        out.push('\n');
    }
    Ok(out)
}

/// Writes `activityLabel.txt`.
pub fn write_activity_labels(path: &Path, labels: &[ActivityLabel]) -> Result<()> {
    write_text(path, &format_activity_labels(labels)?)
}

/// Writes `labeling.txt`.
pub fn write_segment_labels(path: &Path, labels: &[SegmentLabel]) -> Result<()> {
    write_text(path, &format_segment_labels(labels)?)
}
