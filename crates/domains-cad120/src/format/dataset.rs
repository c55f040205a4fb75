//! The dataset folder: `Subject<N>_annotations/<activity>/` folders, each with
//! `activityLabel.txt`, `labeling.txt`, one `<video_id>.txt` skeleton file per video and
//! (optionally) `<video_id>_objpos.txt` object positions.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::labels::{
    ActivityLabel, SegmentLabel, read_activity_labels, read_segment_labels, write_activity_labels,
    write_segment_labels,
};
use super::objects::{ObjectPosition, read_object_positions, write_object_positions};
use super::skeleton::{SkeletonFrame, read_skeleton, write_skeleton};
use crate::error::{Error, Result};

/// Name of the per-activity video list.
pub const ACTIVITY_LABEL_FILE: &str = "activityLabel.txt";
/// Name of the per-activity segment labels.
pub const LABELING_FILE: &str = "labeling.txt";
/// Suffix of the object-position file, `<video_id>_objpos.txt`.
pub const OBJECT_POSITIONS_SUFFIX: &str = "_objpos.txt";

/// One video: labels, skeleton and object positions.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Video {
    /// The subject folder (`Subject1_annotations`).
    pub subject_dir: String,
    /// The activity folder (`making_cereal`).
    pub activity_dir: String,
    /// Its line of `activityLabel.txt`.
    pub label: ActivityLabel,
    /// Its lines of `labeling.txt`, in file order.
    pub segments: Vec<SegmentLabel>,
    /// Skeleton frames.
    pub skeleton: Vec<SkeletonFrame>,
    /// Object positions, if `<video_id>_objpos.txt` exists.
    pub objects: Option<Vec<ObjectPosition>>,
}

impl Video {
    /// The video id.
    #[must_use]
    pub fn id(&self) -> &str {
        &self.label.video_id
    }

    /// The index of a frame number in `skeleton` (frames are increasing, so a binary search).
    #[must_use]
    pub fn frame_index(&self, frame: u32) -> Option<usize> {
        self.skeleton.binary_search_by_key(&frame, |f| f.frame).ok()
    }

    /// The position of object `id` at `frame`, if recorded.
    #[must_use]
    pub fn object_at(&self, id: u32, frame: u32) -> Option<[f64; 3]> {
        let objs = self.objects.as_ref()?;
        objs.binary_search_by_key(&(frame, id), |p| (p.frame, p.object))
            .ok()
            .map(|i| objs[i].xyz)
    }
}

/// A loaded (or simulated) dataset, videos in canonical order: subject folder, activity
/// folder, then their order in `activityLabel.txt`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dataset {
    /// The videos.
    pub videos: Vec<Video>,
}

impl Dataset {
    /// A dataset in canonical order (a stable sort by subject and activity folder).
    #[must_use]
    pub fn new(mut videos: Vec<Video>) -> Self {
        videos.sort_by(|a, b| {
            (a.subject_dir.as_str(), a.activity_dir.as_str())
                .cmp(&(b.subject_dir.as_str(), b.activity_dir.as_str()))
        });
        Self { videos }
    }
}

fn sorted_dirs(dir: &Path) -> Result<Vec<(String, PathBuf)>> {
    let mut out = Vec::new();
    for entry in std::fs::read_dir(dir).map_err(|e| Error::io(dir, e))? {
        let entry = entry.map_err(|e| Error::io(dir, e))?;
        let path = entry.path();
        if path.is_dir()
            && let Some(name) = path.file_name().and_then(|n| n.to_str())
        {
            out.push((name.to_string(), path));
        }
    }
    out.sort();
    Ok(out)
}

fn check_video(path: &Path, video: &Video) -> Result<()> {
    let n_obj = video.label.objects.len();
    let (Some(first), Some(last)) = (video.skeleton.first(), video.skeleton.last()) else {
        return Err(Error::Layout {
            path: path.to_path_buf(),
            what: format!("video {}: skeleton file has no frames", video.id()),
        });
    };
    for (k, s) in video.segments.iter().enumerate() {
        let seg = || {
            format!(
                "video {} segment {} (frames {}-{}, {})",
                video.id(),
                k + 1,
                s.start,
                s.end,
                s.sub_activity
            )
        };
        if s.affordances.len() != n_obj {
            return Err(Error::Layout {
                path: path.join(LABELING_FILE),
                what: format!(
                    "{}: {} affordances for {n_obj} objects in {ACTIVITY_LABEL_FILE}",
                    seg(),
                    s.affordances.len()
                ),
            });
        }
        if s.start < first.frame || s.end > last.frame {
            return Err(Error::Layout {
                path: path.join(LABELING_FILE),
                what: format!(
                    "{}: outside the skeleton's frames {}-{}",
                    seg(),
                    first.frame,
                    last.frame
                ),
            });
        }
    }
    if let Some(objs) = &video.objects {
        for p in objs {
            if !video.label.objects.iter().any(|o| o.id == p.object) {
                return Err(Error::Layout {
                    path: path.join(format!("{}{OBJECT_POSITIONS_SUFFIX}", video.id())),
                    what: format!(
                        "object id {} (frame {}) is not listed in {ACTIVITY_LABEL_FILE}",
                        p.object, p.frame
                    ),
                });
            }
        }
    }
    Ok(())
}

/// Loads one activity folder (`.../Subject1_annotations/making_cereal`).
pub fn load_activity_dir(dir: &Path, subject_dir: &str, activity_dir: &str) -> Result<Vec<Video>> {
    let labels = read_activity_labels(&dir.join(ACTIVITY_LABEL_FILE))?;
    let segments = read_segment_labels(&dir.join(LABELING_FILE))?;
    for s in &segments {
        if !labels.iter().any(|l| l.video_id == s.video_id) {
            return Err(Error::Layout {
                path: dir.join(LABELING_FILE),
                what: format!(
                    "video {} is not listed in {ACTIVITY_LABEL_FILE}",
                    s.video_id
                ),
            });
        }
    }
    let mut videos = Vec::with_capacity(labels.len());
    for label in labels {
        let skel_path = dir.join(format!("{}.txt", label.video_id));
        if !skel_path.is_file() {
            return Err(Error::Layout {
                path: skel_path,
                what: format!("skeleton file of video {} is missing", label.video_id),
            });
        }
        let skeleton = read_skeleton(&skel_path)?;
        let obj_path = dir.join(format!("{}{OBJECT_POSITIONS_SUFFIX}", label.video_id));
        let objects = if obj_path.is_file() {
            Some(read_object_positions(&obj_path)?)
        } else {
            None
        };
        let video = Video {
            subject_dir: subject_dir.to_string(),
            activity_dir: activity_dir.to_string(),
            segments: segments
                .iter()
                .filter(|s| s.video_id == label.video_id)
                .cloned()
                .collect(),
            label,
            skeleton,
            objects,
        };
        check_video(dir, &video)?;
        videos.push(video);
    }
    Ok(videos)
}

/// Loads a CAD-120 folder: every `*_annotations` sub-folder, every activity folder in it that
/// holds an `activityLabel.txt`.
pub fn load_dataset(root: &Path) -> Result<Dataset> {
    let mut videos = Vec::new();
    for (subject, sdir) in sorted_dirs(root)? {
        if !subject.ends_with("_annotations") {
            continue;
        }
        for (activity, adir) in sorted_dirs(&sdir)? {
            if adir.join(ACTIVITY_LABEL_FILE).is_file() {
                videos.extend(load_activity_dir(&adir, &subject, &activity)?);
            }
        }
    }
    if videos.is_empty() {
        return Err(Error::Layout {
            path: root.to_path_buf(),
            what: format!(
                "no videos: expected Subject<N>_annotations/<activity>/{ACTIVITY_LABEL_FILE} (see the domains-cad120 README)"
            ),
        });
    }
    Ok(Dataset::new(videos))
}

fn check_dir_name(name: &str) -> Result<()> {
    if name.is_empty() || name.contains(['/', '\\']) || name == "." || name == ".." {
        Err(Error::InvalidParameter {
            name: "folder",
            reason: format!("{name:?} is not a plain folder name"),
        })
    } else {
        Ok(())
    }
}

/// Writes a dataset in the layout [`load_dataset`] reads (folders are created as needed).
pub fn write_dataset(dataset: &Dataset, root: &Path) -> Result<()> {
    let mut groups: Vec<((&str, &str), Vec<&Video>)> = Vec::new();
    for v in &dataset.videos {
        check_dir_name(&v.subject_dir)?;
        check_dir_name(&v.activity_dir)?;
        check_dir_name(v.id())?;
        let key = (v.subject_dir.as_str(), v.activity_dir.as_str());
        match groups.iter_mut().find(|(k, _)| *k == key) {
            Some((_, g)) => g.push(v),
            None => groups.push((key, vec![v])),
        }
    }
    for ((subject, activity), vids) in groups {
        let dir = root.join(subject).join(activity);
        std::fs::create_dir_all(&dir).map_err(|e| Error::io(&dir, e))?;
        let labels: Vec<ActivityLabel> = vids.iter().map(|v| v.label.clone()).collect();
        write_activity_labels(&dir.join(ACTIVITY_LABEL_FILE), &labels)?;
        let segs: Vec<SegmentLabel> = vids.iter().flat_map(|v| v.segments.clone()).collect();
        write_segment_labels(&dir.join(LABELING_FILE), &segs)?;
        for v in vids {
            write_skeleton(&dir.join(format!("{}.txt", v.id())), &v.skeleton)?;
            if let Some(objs) = &v.objects {
                write_object_positions(
                    &dir.join(format!("{}{OBJECT_POSITIONS_SUFFIX}", v.id())),
                    objs,
                )?;
            }
        }
    }
    Ok(())
}
