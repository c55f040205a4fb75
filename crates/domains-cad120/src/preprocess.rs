//! Preprocessing as chapter 6: labelled videos -> hand-trajectory segments of the nine
//! intentions.
//!
//! 1. **Segments.** "moving" segments are merged into the sub-activity they precede (the merged
//!    segment spans from the first moving frame to the end of that sub-activity); "null" is
//!    dropped, and so is a "moving" run followed by null or by the end of the video (it has no
//!    intention to join). "opening" is split into microwave and jar by
//!    [`crate::intentions::intention_of`].
//! 2. **Dropouts.** Hand positions whose confidence is 0 are replaced by linear interpolation
//!    between the nearest confident frames (held constant before the first / after the last);
//!    a hand never tracked confidently keeps its raw positions.
//! 3. **Smoothing.** A centred moving average of `smoothing_window` frames over the whole video
//!    (so segment boundaries add no edge effects): second differences amplify sensor noise by
//!    `1/dt^2`, and the Kinect's is several millimetres.
//! 4. **Active hand.** Per segment, the hand with the longer smoothed path.
//! 5. **State.** Positions in metres, sampled every `frame_step` frames (`dt = frame_step /
//!    frame_rate`); `a_t = (p_{t+1} - p_t) / dt`, and the state `[p, v, acc, 1]` follows the
//!    hand model of `ilqr-intent` exactly: `v_{t+1} = a_t`, `acc_{t+1} = (a_t - v_t) / dt`.
//!    The first state's velocity and acceleration are backward differences over the two
//!    samples before the segment (zero at the start of a video).

use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::activity::{Activity, SubActivity};
use crate::error::{Error, Result};
use crate::format::dataset::{Dataset, Video};
use crate::format::skeleton::Joint;
use crate::intentions::{Anchor, Intention, NUM_INTENTIONS, intention_of, object_with_affordance};
use crate::simulate::Hand;

/// Preprocessing parameters; [`PreprocessParams::validate`] checks them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PreprocessParams {
    /// Frames per second of the recordings (CAD-120: 30).
    pub frame_rate: f64,
    /// Width of the centred moving average in frames (odd; 1 = no smoothing).
    pub smoothing_window: usize,
    /// Keep every `frame_step`-th frame.
    pub frame_step: usize,
    /// Segments with fewer sampled positions are skipped (at least 2: one action).
    pub min_positions: usize,
}

impl Default for PreprocessParams {
    fn default() -> Self {
        Self {
            frame_rate: 30.0,
            smoothing_window: 5,
            frame_step: 1,
            min_positions: 3,
        }
    }
}

/// Validated [`PreprocessParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidPreprocessParams(PreprocessParams);

impl ValidPreprocessParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &PreprocessParams {
        &self.0
    }

    /// Seconds per sampled step.
    #[must_use]
    pub fn dt(&self) -> f64 {
        self.0.frame_step as f64 / self.0.frame_rate
    }
}

impl PreprocessParams {
    /// Frame rate finite in [1, 1000], odd window in 1..=61, frame step in 1..=30, at least 2
    /// positions per segment.
    pub fn validate(self) -> Result<ValidPreprocessParams> {
        let bad = |name, reason: String| Error::InvalidParameter { name, reason };
        if !(self.frame_rate.is_finite() && (1.0..=1000.0).contains(&self.frame_rate)) {
            return Err(bad(
                "frame_rate",
                format!("must be in [1, 1000], got {}", self.frame_rate),
            ));
        }
        if self.smoothing_window % 2 == 0 || self.smoothing_window > 61 {
            return Err(bad(
                "smoothing_window",
                format!("must be odd and at most 61, got {}", self.smoothing_window),
            ));
        }
        if !(1..=30).contains(&self.frame_step) {
            return Err(bad(
                "frame_step",
                format!("must be 1-30, got {}", self.frame_step),
            ));
        }
        if self.min_positions < 2 {
            return Err(bad(
                "min_positions",
                format!("must be at least 2, got {}", self.min_positions),
            ));
        }
        Ok(ValidPreprocessParams(self))
    }
}

/// One intention segment of one video: the active hand's trajectory and its targets.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct HandSegment {
    /// Index of the video in the dataset.
    pub video: usize,
    /// Video id.
    pub video_id: String,
    /// Subject as written in `activityLabel.txt`.
    pub subject: String,
    /// High-level activity.
    pub activity: Activity,
    /// Position of this segment among the video's intention segments (0-based).
    pub order: usize,
    /// The intention.
    pub intention: Intention,
    /// The labelled sub-activities merged into it (`[moving, ..., final]`).
    pub merged: Vec<SubActivity>,
    /// First frame (inclusive), the first merged label's start.
    pub start_frame: u32,
    /// Last frame (inclusive), the final label's end.
    pub end_frame: u32,
    /// The active hand.
    pub hand: Hand,
    /// Hand positions (metres), one per sampled frame (smoothed, dropouts filled).
    pub positions: Vec<[f64; 3]>,
    /// States `[p, v, acc, 1]` as columns (`10 x positions.len()`).
    pub states: DMatrix<f64>,
    /// Actions (velocities, m/s) as columns (`3 x (positions.len() - 1)`).
    pub actions: DMatrix<f64>,
    /// The anchor of the target at the segment's end (metres): the target object's centre, the
    /// head for eating and drinking, `None` for placing or when the object was not tracked.
    pub anchor: Option<[f64; 3]>,
    /// Whether the intention needs an object in the hand (the thesis's split).
    pub object_in_hand: bool,
    /// Frames of the active hand inside the segment that were tracking dropouts (filled).
    pub dropout_frames: usize,
}

impl HandSegment {
    /// The hand's endpoint (metres).
    #[must_use]
    pub fn endpoint(&self) -> [f64; 3] {
        self.positions[self.positions.len() - 1]
    }

    /// The `ilqr-intent` demonstration of this segment, aimed at `goal` (a position in metres;
    /// typically [`HandSegment::endpoint`], the thesis's "true endpoint").
    pub fn demonstration(&self, goal: [f64; 3]) -> Result<ilqr_intent::Demonstration> {
        Ok(ilqr_intent::Demonstration::new(
            self.states.clone(),
            self.actions.clone(),
            ilqr_intent::hand::goal(goal),
        )?)
    }
}

/// Why segments were skipped.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Skipped {
    /// Null segments.
    pub null: usize,
    /// Moving runs with nothing to merge into.
    pub dangling_moving: usize,
    /// Segments shorter than `min_positions`.
    pub too_short: usize,
}

/// The preprocessed dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Preprocessed {
    /// Segments, by video then order.
    pub segments: Vec<HandSegment>,
    /// Seconds per step of the states.
    pub dt: f64,
    /// Skipped segment counts.
    pub skipped: Skipped,
}

impl Preprocessed {
    /// Segments per intention index.
    #[must_use]
    pub fn counts(&self) -> [usize; NUM_INTENTIONS] {
        let mut c = [0; NUM_INTENTIONS];
        for s in &self.segments {
            c[s.intention.index()] += 1;
        }
        c
    }
}

/// A merged segment before trajectory extraction: label range and the final label.
struct Merged<'a> {
    start: u32,
    end: u32,
    subs: Vec<SubActivity>,
    last: &'a crate::format::labels::SegmentLabel,
    intention: Intention,
}

fn merge_segments<'a>(video: &'a Video, skipped: &mut Skipped) -> Vec<Merged<'a>> {
    let mut out = Vec::new();
    let mut pending: Option<(u32, usize)> = None; // (start, how many moving)
    for s in &video.segments {
        match s.sub_activity {
            SubActivity::Moving => {
                let (start, k) = pending.unwrap_or((s.start, 0));
                pending = Some((start, k + 1));
            }
            SubActivity::Null => {
                skipped.null += 1;
                if pending.take().is_some() {
                    skipped.dangling_moving += 1;
                }
            }
            _ => {
                let Some(intention) = intention_of(video, s) else {
                    continue;
                };
                let (start, k) = pending.take().unwrap_or((s.start, 0));
                let mut merged = vec![SubActivity::Moving; k];
                merged.push(s.sub_activity);
                out.push(Merged {
                    start: start.min(s.start),
                    end: s.end,
                    subs: merged,
                    last: s,
                    intention,
                });
            }
        }
    }
    if pending.is_some() {
        skipped.dangling_moving += 1;
    }
    out
}

/// A hand's positions over the whole video (metres), dropouts filled, then smoothed; and
/// the dropout mask.
fn hand_track(video: &Video, joint: Joint, window: usize) -> (Vec<[f64; 3]>, Vec<bool>) {
    let raw: Vec<[f64; 3]> = video
        .skeleton
        .iter()
        .map(|f| f.position(joint).xyz.map(|v| v / 1000.0))
        .collect();
    let lost: Vec<bool> = video
        .skeleton
        .iter()
        .map(|f| f.position(joint).confidence <= 0.0)
        .collect();
    let good: Vec<usize> = (0..raw.len()).filter(|&i| !lost[i]).collect();
    let mut filled = raw.clone();
    if !good.is_empty() {
        let mut g = 0; // index into good of the last confident frame at or before i
        for i in 0..raw.len() {
            if !lost[i] {
                continue;
            }
            while g + 1 < good.len() && good[g + 1] < i {
                g += 1;
            }
            let (a, b) = (good[g], good.get(g + 1).copied());
            filled[i] = if a > i {
                raw[a] // before the first confident frame
            } else if let Some(b) = b.filter(|&b| b > i) {
                let w = (i - a) as f64 / (b - a) as f64;
                std::array::from_fn(|k| raw[a][k] + w * (raw[b][k] - raw[a][k]))
            } else {
                raw[a] // after the last confident frame
            };
        }
    }
    let h = window / 2;
    let n = filled.len();
    let smooth = (0..n)
        .map(|i| {
            let (lo, hi) = (i.saturating_sub(h), (i + h).min(n - 1));
            // Symmetric shrinking at the ends keeps the average centred (no lag).
            let r = (i - lo).min(hi - i);
            let (lo, hi) = (i - r, i + r);
            let m = (hi - lo + 1) as f64;
            std::array::from_fn(|k| filled[lo..=hi].iter().map(|p| p[k]).sum::<f64>() / m)
        })
        .collect();
    (smooth, lost)
}

fn path_length(p: &[[f64; 3]]) -> f64 {
    p.windows(2)
        .map(|w| {
            (0..3)
                .map(|k| (w[1][k] - w[0][k]).powi(2))
                .sum::<f64>()
                .sqrt()
        })
        .sum()
}

/// States and actions from positions with up to two positions of context before them.
fn states_actions(context: &[[f64; 3]], p: &[[f64; 3]], dt: f64) -> (DMatrix<f64>, DMatrix<f64>) {
    let n = p.len();
    let mut v = [0.0; 3];
    let mut acc = [0.0; 3];
    match context {
        [.., a, b] if context.len() >= 2 => {
            let v_prev: [f64; 3] = std::array::from_fn(|k| (b[k] - a[k]) / dt);
            v = std::array::from_fn(|k| (p[0][k] - b[k]) / dt);
            acc = std::array::from_fn(|k| (v[k] - v_prev[k]) / dt);
        }
        [b] => v = std::array::from_fn(|k| (p[0][k] - b[k]) / dt),
        _ => {}
    }
    let mut states = DMatrix::zeros(10, n);
    let mut actions = DMatrix::zeros(3, n - 1);
    for t in 0..n {
        for k in 0..3 {
            states[(k, t)] = p[t][k];
            states[(3 + k, t)] = v[k];
            states[(6 + k, t)] = acc[k];
        }
        states[(9, t)] = 1.0;
        if t + 1 < n {
            let a: [f64; 3] = std::array::from_fn(|k| (p[t + 1][k] - p[t][k]) / dt);
            for k in 0..3 {
                actions[(k, t)] = a[k];
                acc[k] = (a[k] - v[k]) / dt;
            }
            v = a;
        }
    }
    (states, actions)
}

/// Preprocesses every video (see the module documentation).
pub fn preprocess(dataset: &Dataset, params: &ValidPreprocessParams) -> Result<Preprocessed> {
    let p = params.get();
    let dt = params.dt();
    let step = p.frame_step;
    let mut skipped = Skipped::default();
    let mut segments = Vec::new();
    for (vi, video) in dataset.videos.iter().enumerate() {
        let merged = merge_segments(video, &mut skipped);
        if merged.is_empty() {
            continue;
        }
        let tracks = [
            hand_track(video, Joint::LeftHand, p.smoothing_window),
            hand_track(video, Joint::RightHand, p.smoothing_window),
        ];
        let mut order = 0;
        for m in merged {
            let (Some(i0), Some(i1)) = (video.frame_index(m.start), video.frame_index(m.end))
            else {
                return Err(Error::Layout {
                    path: video.id().into(),
                    what: format!(
                        "segment frames {}-{} are not frames of the skeleton",
                        m.start, m.end
                    ),
                });
            };
            let idx: Vec<usize> = (i0..=i1).step_by(step).collect();
            if idx.len() < p.min_positions {
                skipped.too_short += 1;
                continue;
            }
            let pick =
                |h: usize| -> Vec<[f64; 3]> { idx.iter().map(|&i| tracks[h].0[i]).collect() };
            let (l, r) = (pick(0), pick(1));
            let (hi, hand, positions) = if path_length(&l) > path_length(&r) {
                (0, Hand::Left, l)
            } else {
                (1, Hand::Right, r)
            };
            let context: Vec<[f64; 3]> = (1..=2)
                .rev()
                .filter_map(|k| i0.checked_sub(k * step))
                .map(|i| tracks[hi].0[i])
                .collect();
            let (states, actions) = states_actions(&context, &positions, dt);
            if states.iter().chain(actions.iter()).any(|v| !v.is_finite()) {
                return Err(Error::Layout {
                    path: video.id().into(),
                    what: format!("non-finite hand state in frames {}-{}", m.start, m.end),
                });
            }
            let dropout_frames = tracks[hi].1[i0..=i1].iter().filter(|&&x| x).count();
            let end_frame = &video.skeleton[i1];
            let anchor = match m.intention.anchor() {
                Anchor::Head => Some(end_frame.position(Joint::Head).xyz.map(|v| v / 1000.0)),
                Anchor::Surface => None,
                Anchor::Object(aff) => object_with_affordance(m.last, aff)
                    .and_then(|k| video.label.objects.get(k))
                    .and_then(|o| video.object_at(o.id, end_frame.frame))
                    .map(|x| x.map(|v| v / 1000.0)),
            };
            segments.push(HandSegment {
                video: vi,
                video_id: video.id().to_string(),
                subject: video.label.subject.clone(),
                activity: video.label.activity,
                order,
                intention: m.intention,
                merged: m.subs,
                start_frame: m.start,
                end_frame: m.end,
                hand,
                positions,
                states,
                actions,
                anchor,
                object_in_hand: m.intention.requires_object_in_hand(),
                dropout_frames,
            });
            order += 1;
        }
    }
    Ok(Preprocessed {
        segments,
        dt,
        skipped,
    })
}

/// Per-intention training demonstrations for `ilqr-intent` (index = [`Intention::index`]),
/// each aimed at its segment's true endpoint.
pub fn training_demonstrations(
    segments: &[HandSegment],
) -> Result<Vec<Vec<ilqr_intent::Demonstration>>> {
    let mut out = vec![Vec::new(); NUM_INTENTIONS];
    for s in segments {
        out[s.intention.index()].push(s.demonstration(s.endpoint())?);
    }
    Ok(out)
}

/// The whole chain from a loaded (or simulated) dataset to per-intention demonstrations:
/// [`preprocess`], then [`training_demonstrations`]; returns the segments too.
pub fn pipeline(
    dataset: &Dataset,
    params: &ValidPreprocessParams,
) -> Result<(Preprocessed, Vec<Vec<ilqr_intent::Demonstration>>)> {
    let pre = preprocess(dataset, params)?;
    let demos = training_demonstrations(&pre.segments)?;
    Ok((pre, demos))
}
