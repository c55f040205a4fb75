//! Evaluation of one repetition: candidate targets, the seven predictors at every observed
//! fraction, with and without ground-truth segmentation, next targets and the timing pass.

use std::collections::BTreeMap;
use std::time::Instant;

use anyhow::{Result, anyhow};
use domains_cad120::{
    Anchor, Dataset, EndpointFrame, HandSegment, Intention, Joint, SubActivity, TargetModel,
    intentions::object_with_affordance,
};
use ilqr_intent::{
    Candidate, Hypothesis, MarkovDistanceTransition, MarkovPrior, NextTargetCache, Posterior,
    Predictor, ProductPrior, StreamingPosterior, TargetPoints,
};
use nalgebra::{DMatrix, Vector3};
use rayon::prelude::*;

use super::intent::{self, FullPrior};
use super::{MODELS, N_MODELS, Plan, START};

/// Test and training segments (indices into the preprocessed segments).
pub struct Split {
    pub train: Vec<usize>,
    pub test: Vec<usize>,
    pub test_videos: usize,
}

/// Everything trained in one repetition.
pub struct Models {
    pub predictor: Predictor,
    pub targets: TargetModel,
    pub markov: MarkovPrior,
    /// Distance-prior strength (per metre), chosen on the training data.
    pub alpha: f64,
    /// Likelihood temperature of every LQR posterior (see `Posterior::tempered`), chosen on
    /// the training data after `alpha`; 1 = eq. 6.7 as printed.
    pub beta: f64,
    /// Per intention, the diagonal shift that made the fitted model usable at every duration
    /// (0: none needed; `inf`: projected onto the PSD cone).
    pub shifts: Vec<f64>,
}

/// One repetition's numbers.
#[derive(Debug, Clone, Default)]
pub struct RepResult {
    pub test_trajectories: usize,
    pub test_videos: usize,
    pub next_trajectories: usize,
    pub alpha: f64,
    pub beta: f64,
    /// Mean lag-1 autocorrelation of the policy residuals `a_t - mean_t(s_t)` of the test
    /// segments under their true goal, duration and intention model (0 for independent
    /// steps, as eq. 6.7 assumes).
    pub residual_autocorrelation: f64,
    /// Model -> mean log-loss per curve fraction.
    pub current: BTreeMap<String, Vec<f64>>,
    pub next: BTreeMap<String, Vec<f64>>,
    /// Per table fraction, `(true, predicted)` intention indices, LQR + full prior.
    pub with_seg: Vec<Vec<(usize, usize)>>,
    pub without_seg: Vec<Vec<(usize, usize)>>,
    /// Evaluations skipped because the true target had no candidate group.
    pub skipped: usize,
    pub train_seconds: f64,
    /// Per intention, the stabilising shift of the fitted model (see `intent::stabilise`).
    pub shifts: Vec<f64>,
    pub inference_seconds: f64,
    pub inference_targets: usize,
    pub inference_predictions: usize,
    /// The timed pass against the reference computation of the same predictions (the
    /// per-call path of the other evaluations), after the timing: largest absolute
    /// difference of a current-target log-posterior and of a next-target probability.
    pub inference_current_max_difference: f64,
    pub inference_next_max_difference: f64,
}

/// A group of candidate targets: one intention and one anchor (an object, the head, or none).
struct Group {
    intention: Intention,
    object: Option<u32>,
    /// The anchor's id for `TargetPoints` (the origin 0, the head 1, object `id` `id + 2`).
    anchor: usize,
}

/// Candidates flattened, with the group of each. Reusable: [`Evaluator::fill_candidates`]
/// overwrites the candidates in place (no allocation once grown).
#[derive(Default)]
struct Candidates {
    /// The first `len` are current; the rest are kept for reuse.
    slots: Vec<Candidate>,
    len: usize,
    positions: Vec<[f64; 3]>,
    /// Each position's draw of the target Gaussian (its offset from the anchor).
    offsets: Vec<Vector3<f64>>,
    group_of: Vec<usize>,
    groups: Vec<Group>,
    /// The video's objects with their positions (metres) at the frame, if known.
    objects: Vec<(u32, Option<[f64; 3]>)>,
}

impl Candidates {
    /// The candidates for the predictor, after [`Candidates::sync_list`].
    fn list(&self) -> &[Candidate] {
        &self.slots[..self.len]
    }

    /// Writes the positions into the reused candidates of [`Candidates::list`].
    fn sync_list(&mut self) {
        for (idx, (p, &g)) in self.positions.iter().zip(&self.group_of).enumerate() {
            let intention = self.groups[g].intention.index();
            match self.slots.get_mut(idx) {
                Some(c) => intent::move_candidate(c, *p, intention),
                None => self.slots.push(intent::candidate(*p, intention)),
            }
        }
        self.len = self.positions.len();
    }

    fn group_index(&self, key: (Intention, Option<u32>)) -> Option<usize> {
        self.groups
            .iter()
            .position(|g| (g.intention, g.object) == key)
    }

    /// `log P(group)` from a posterior over the flattened candidates.
    fn group_log_prob(&self, post: &Posterior, group: usize) -> f64 {
        let lp: Vec<f64> = post
            .log_posterior
            .iter()
            .zip(&self.group_of)
            .filter(|(_, g)| **g == group)
            .map(|(l, _)| *l)
            .collect();
        ioc_core::numerics::log_sum_exp(&lp)
    }

    fn next_hypotheses(&self) -> Vec<Hypothesis> {
        self.positions
            .iter()
            .zip(&self.group_of)
            .map(|(p, &g)| intent::next_hypothesis(*p, self.groups[g].intention.index()))
            .collect()
    }

    /// The candidates' positions, anchors, offsets and intentions into `out`.
    fn points(&self, out: &mut TargetPoints) -> Result<()> {
        out.clear();
        for ((p, o), &g) in self.positions.iter().zip(&self.offsets).zip(&self.group_of) {
            let group = &self.groups[g];
            out.push_anchored(p, group.anchor, o.as_slice(), group.intention.index())?;
        }
        Ok(())
    }
}

/// Seeded target draws of one segment per (intention, anchor key, salt), drawn on first use:
/// the seed depends on those and the segment only, so the draws stay the same across
/// observed fractions while the anchors move with the frame.
#[derive(Default)]
struct Draws {
    entries: Vec<(DrawKey, Vec<Vector3<f64>>)>,
}

/// (intention, anchor key: 0 or object id + 1, salt).
type DrawKey = (Intention, u32, u64);

impl Draws {
    fn get(
        &mut self,
        targets: &TargetModel,
        key: DrawKey,
        k: usize,
        seed: u64,
    ) -> Result<&[Vector3<f64>]> {
        let at = if let Some(at) = self.entries.iter().position(|(e, _)| *e == key) {
            at
        } else {
            self.entries
                .push((key, targets.draws_seeded(key.0, k, seed)?));
            self.entries.len() - 1
        };
        Ok(&self.entries[at].1)
    }
}

/// Buffers of the timed pass, reused across predictions: draws and prior of the current
/// segment, the candidate sets, the streaming posterior, the next-target transition per
/// previous intention (built on first use) and the shared-anchor kernel cache.
struct TimedBuffers<'p> {
    segment: Option<usize>,
    /// The full prior for the current segment's history.
    prior: Option<intent::HistoryPrior>,
    draws: Draws,
    current: Candidates,
    next: Candidates,
    stream: StreamingPosterior<'p>,
    current_points: TargetPoints,
    next_points: TargetPoints,
    transitions: Vec<Option<MarkovDistanceTransition>>,
    kernels: NextTargetCache,
    probabilities: Vec<f64>,
}

/// Log-loss of a probability, floored at 1e-300.
fn loss(p: f64) -> f64 {
    -p.max(1e-300).ln()
}

pub struct Evaluator<'a> {
    pub dataset: &'a Dataset,
    pub segments: &'a [HandSegment],
    pub models: &'a Models,
    pub plan: &'a Plan,
    /// Seconds per sampled step.
    pub dt: f64,
    pub seed: u64,
}

/// One test segment's points per curve fraction and its predictions without segmentation per
/// table fraction.
type SegmentPoints = (Vec<Option<Point>>, Vec<Option<usize>>);

/// What one (segment, fraction) evaluation produced.
struct Point {
    current: [f64; N_MODELS],
    next: Option<[f64; N_MODELS]>,
    predicted: usize,
}

impl Evaluator<'_> {
    /// Frame number of sampled position `k` of a segment.
    fn frame_at(&self, seg: &HandSegment, k: usize) -> Option<u32> {
        let v = self.dataset.videos.get(seg.video)?;
        let i0 = v.frame_index(seg.start_frame)?;
        let i = (i0 + k * self.plan.frame_step).min(v.skeleton.len().checked_sub(1)?);
        Some(v.skeleton[i].frame)
    }

    /// The true (intention, object) key of a segment's target.
    fn true_key(&self, seg: &HandSegment) -> (Intention, Option<u32>) {
        let object = match (
            self.models.targets.get(seg.intention),
            seg.intention.anchor(),
        ) {
            (Some((EndpointFrame::Offset, _)), Anchor::Object(aff)) => {
                self.dataset.videos.get(seg.video).and_then(|v| {
                    v.segments
                        .iter()
                        .find(|l| {
                            l.end == seg.end_frame
                                && !matches!(
                                    l.sub_activity,
                                    SubActivity::Moving | SubActivity::Null
                                )
                        })
                        .and_then(|l| object_with_affordance(l, aff))
                        .and_then(|k| v.label.objects.get(k))
                        .map(|o| o.id)
                })
            }
            _ => None,
        };
        (seg.intention, object)
    }

    /// Candidate groups for `intentions` with anchors at `frame` of `seg`'s video; the target
    /// offsets are seeded per (segment, intention, object, `salt`), so they stay the same
    /// across observed fractions.
    fn candidates(
        &self,
        seg: &HandSegment,
        frame: u32,
        intentions: &[Intention],
        salt: u64,
    ) -> Result<Candidates> {
        let mut out = Candidates::default();
        self.fill_candidates(
            seg,
            frame,
            intentions,
            salt,
            &mut Draws::default(),
            &mut out,
        )?;
        out.sync_list();
        Ok(out)
    }

    /// [`Evaluator::candidates`] into reused buffers, with the draws of `draws` (which must
    /// be `seg`'s): the same candidates in the same order.
    fn fill_candidates(
        &self,
        seg: &HandSegment,
        frame: u32,
        intentions: &[Intention],
        salt: u64,
        draws: &mut Draws,
        out: &mut Candidates,
    ) -> Result<()> {
        let video = self
            .dataset
            .videos
            .get(seg.video)
            .ok_or_else(|| anyhow!("segment of unknown video {}", seg.video))?;
        let k = self.plan.samples_per_group;
        let targets = &self.models.targets;
        out.groups.clear();
        out.positions.clear();
        out.offsets.clear();
        out.group_of.clear();
        // Anchors once per frame, not once per (intention, anchor).
        out.objects.clear();
        out.objects.extend(video.label.objects.iter().map(|o| {
            (
                o.id,
                video.object_at(o.id, frame).map(|x| x.map(|v| v / 1000.0)),
            )
        }));
        let head = video.frame_index(frame).map(|fi| {
            video.skeleton[fi]
                .position(Joint::Head)
                .xyz
                .map(|v| v / 1000.0)
        });
        let objects = std::mem::take(&mut out.objects);
        let seed_of = |i: Intention, obj: u32| {
            self.seed
                .wrapping_mul(1_000_003)
                .wrapping_add(seg.video as u64 * 7919 + seg.order as u64 * 131)
                .wrapping_add(i.index() as u64 * 17 + u64::from(obj) * 1_000_033 + salt)
        };
        let mut push = |out: &mut Candidates,
                        i: Intention,
                        object: Option<u32>,
                        anchor: Option<[f64; 3]>,
                        obj_key: u32|
         -> Result<()> {
            let base = targets.base(i, anchor)?;
            let gi = out.groups.len();
            out.groups.push(Group {
                intention: i,
                object,
                anchor: match (anchor, object) {
                    (None, _) => 0,
                    (Some(_), None) => 1,
                    (Some(_), Some(id)) => id as usize + 2,
                },
            });
            for d in draws.get(targets, (i, obj_key, salt), k, seed_of(i, obj_key))? {
                out.positions.push(TargetModel::place(base, *d));
                out.offsets.push(*d);
                out.group_of.push(gi);
            }
            Ok(())
        };
        for &i in intentions {
            let Some((frame_kind, _)) = targets.get(i) else {
                continue;
            };
            match (frame_kind, i.anchor()) {
                (EndpointFrame::Absolute, _) => push(out, i, None, None, 0)?,
                (EndpointFrame::Offset, Anchor::Surface) => {}
                (EndpointFrame::Offset, Anchor::Head) => {
                    if let Some(h) = head {
                        push(out, i, None, Some(h), 0)?;
                    }
                }
                (EndpointFrame::Offset, Anchor::Object(_)) => {
                    for &(id, x) in &objects {
                        if let Some(x) = x {
                            push(out, i, Some(id), Some(x), id + 1)?;
                        }
                    }
                }
            }
        }
        out.objects = objects;
        if out.positions.is_empty() {
            return Err(anyhow!("no candidate targets for video {}", video.id()));
        }
        out.len = 0;
        Ok(())
    }

    /// The intention history of a segment (true intentions of the earlier segments of its
    /// video, after two start symbols).
    fn history(&self, seg: &HandSegment) -> Vec<usize> {
        let mut h = vec![START, START];
        h.extend(
            self.segments
                .iter()
                .filter(|s| s.video == seg.video && s.order < seg.order)
                .map(|s| s.intention.index()),
        );
        h
    }

    fn neighbour(&self, seg: &HandSegment, order: usize) -> Option<&HandSegment> {
        self.segments
            .iter()
            .find(|s| s.video == seg.video && s.order == order)
    }

    fn full_prior(&self) -> Result<FullPrior> {
        Ok(ProductPrior(
            intent::distance_prior(self.models.alpha)?,
            self.models.markov.clone(),
        ))
    }

    /// Observed steps at `fraction` of a segment's actions.
    fn steps_at(seg: &HandSegment, fraction: f64) -> usize {
        let len = seg.actions.ncols();
        ((fraction * len as f64).round() as usize).clamp(1, len)
    }

    /// The distance prior's strength: the grid value with the lowest mean log-loss of the
    /// true target group under the distance prior alone, on (up to 60) training segments
    /// at 20-80% observed.
    pub fn choose_alpha(&self, train: &[usize], grid: &[f64]) -> Result<f64> {
        let picked: Vec<&HandSegment> = train
            .iter()
            .step_by((train.len() / 60).max(1))
            .map(|&i| &self.segments[i])
            .collect();
        let mut cases = Vec::new();
        for seg in picked {
            for f in [0.2, 0.4, 0.6, 0.8] {
                let k = Self::steps_at(seg, f);
                let Some(frame) = self.frame_at(seg, k) else {
                    continue;
                };
                let cands =
                    self.candidates(seg, frame, &Intention::candidates(seg.object_in_hand), 0)?;
                let Some(g) = cands.group_index(self.true_key(seg)) else {
                    continue;
                };
                cases.push((seg.states.column(k).into_owned(), cands, g));
            }
        }
        let mut best = (f64::INFINITY, grid.first().copied().unwrap_or(1.0));
        for &alpha in grid {
            let prior = intent::distance_prior(alpha)?;
            let mut total = 0.0;
            for (state, cands, g) in &cases {
                let hyps = cands.next_hypotheses();
                let post = intent::prior_posterior(&hyps, state, &prior, &[])?;
                total -= cands.group_log_prob(&post, *g);
            }
            let mean = total / cases.len().max(1) as f64;
            if mean < best.0 {
                best = (mean, alpha);
            }
        }
        Ok(best.1)
    }

    /// The likelihood temperature: the grid value with the lowest mean log-loss of the true
    /// target group under LQR + full prior on (up to 60) training segments at 20-80%
    /// observed. The models were fitted on these segments, so the choice is, if anything,
    /// too close to 1.
    pub fn choose_beta(&self, train: &[usize], grid: &[f64]) -> Result<f64> {
        let full = self.full_prior()?;
        let mut cases = Vec::new();
        for &i in train.iter().step_by((train.len() / 60).max(1)) {
            let seg = &self.segments[i];
            for f in [0.2, 0.4, 0.6, 0.8] {
                let k = Self::steps_at(seg, f);
                let Some(frame) = self.frame_at(seg, k) else {
                    continue;
                };
                let cands =
                    self.candidates(seg, frame, &Intention::candidates(seg.object_in_hand), 0)?;
                let Some(g) = cands.group_index(self.true_key(seg)) else {
                    continue;
                };
                let obs = intent::observation(
                    seg.states.columns(0, k + 1).into_owned(),
                    seg.actions.columns(0, k).into_owned(),
                )?;
                let post = intent::lqr_posterior(
                    &self.models.predictor,
                    &obs,
                    cands.list(),
                    &full,
                    &self.history(seg),
                )?;
                cases.push((post, cands, g));
            }
        }
        let mut best = (f64::INFINITY, 1.0);
        for &beta in grid {
            let mut total = 0.0;
            for (post, cands, g) in &cases {
                total -= cands.group_log_prob(&post.tempered(beta)?, *g);
            }
            let mean = total / cases.len().max(1) as f64;
            if mean < best.0 {
                best = (mean, beta);
            }
        }
        Ok(best.1)
    }

    /// Evaluates one segment at one fraction with ground-truth segmentation.
    fn point(&self, seg: &HandSegment, fraction: f64) -> Result<Option<Point>> {
        let k = Self::steps_at(seg, fraction);
        let Some(frame) = self.frame_at(seg, k) else {
            return Ok(None);
        };
        let cands = self.candidates(seg, frame, &Intention::candidates(seg.object_in_hand), 0)?;
        let Some(g) = cands.group_index(self.true_key(seg)) else {
            return Ok(None);
        };
        let obs = intent::observation(
            seg.states.columns(0, k + 1).into_owned(),
            seg.actions.columns(0, k).into_owned(),
        )?;
        let state = seg.states.column(k).into_owned();
        let prev = self.history(seg);
        let dist = intent::distance_prior(self.models.alpha)?;
        let full = self.full_prior()?;
        let p = &self.models.predictor;
        let beta = self.models.beta;
        let lqr_flat = intent::lqr_posterior(p, &obs, cands.list(), &intent::flat(), &prev)?;
        let hyps = &lqr_flat.hypotheses;
        let lqr_full = intent::lqr_posterior(p, &obs, cands.list(), &full, &prev)?;
        // In `MODELS` order.
        let posts: [_; N_MODELS] = [
            intent::prior_posterior(hyps, &state, &dist, &prev)?,
            intent::prior_posterior(hyps, &state, &self.models.markov, &prev)?,
            intent::prior_posterior(hyps, &state, &full, &prev)?,
            lqr_flat.tempered(beta)?,
            intent::lqr_posterior(p, &obs, cands.list(), &dist, &prev)?.tempered(beta)?,
            intent::lqr_posterior(p, &obs, cands.list(), &self.models.markov, &prev)?
                .tempered(beta)?,
            lqr_full.tempered(beta)?,
            lqr_full,
        ];
        let current = std::array::from_fn(|m| -cands.group_log_prob(&posts[m], g));
        let predicted = cands.groups[cands.group_of[posts[6].argmax()]]
            .intention
            .index();
        let next = match self.neighbour(seg, seg.order + 1) {
            Some(nseg) => {
                let ncands = self.candidates(seg, frame, &Intention::ALL, 1)?;
                match ncands.group_index(self.true_key(nseg)) {
                    Some(ng) => {
                        let nh = ncands.next_hypotheses();
                        let last = prev.last().copied().unwrap_or(START);
                        let mut out = [0.0; N_MODELS];
                        for (m, post) in posts.iter().enumerate() {
                            let probs = intent::next_target(
                                post,
                                &nh,
                                &self.models.markov,
                                self.models.alpha,
                                last,
                            )?;
                            let pg: f64 = probs
                                .iter()
                                .zip(&ncands.group_of)
                                .filter(|(_, gi)| **gi == ng)
                                .map(|(p, _)| *p)
                                .sum();
                            out[m] = loss(pg);
                        }
                        Some(out)
                    }
                    None => None,
                }
            }
            None => None,
        };
        Ok(Some(Point {
            current,
            next,
            predicted,
        }))
    }

    /// LQR + full prior's most probable hypothesis for a whole segment (ground-truth start):
    /// its duration (steps) and intention.
    fn map_of_whole(&self, seg: &HandSegment) -> Result<Option<(usize, usize)>> {
        let k = seg.actions.ncols();
        let Some(frame) = self.frame_at(seg, k) else {
            return Ok(None);
        };
        let cands = self.candidates(seg, frame, &Intention::candidates(seg.object_in_hand), 0)?;
        let obs = intent::observation(seg.states.clone(), seg.actions.clone())?;
        let post = intent::lqr_posterior(
            &self.models.predictor,
            &obs,
            cands.list(),
            &self.full_prior()?,
            &self.history(seg),
        )?
        .tempered(self.models.beta)?;
        let best = post.argmax();
        Ok(Some((
            post.hypotheses[best].duration,
            cands.groups[cands.group_of[best]].intention.index(),
        )))
    }

    /// Without ground-truth segmentation: the segment's start is where the model put the end
    /// of the previous segment (its most probable duration after seeing it), and the
    /// previous intention in the Markov history is the model's prediction, not the label.
    fn predict_without_segmentation(
        &self,
        seg: &HandSegment,
        fraction: f64,
        boundary: Option<(isize, usize, Option<&HandSegment>)>,
    ) -> Result<Option<usize>> {
        let k = Self::steps_at(seg, fraction);
        let Some(frame) = self.frame_at(seg, k) else {
            return Ok(None);
        };
        let cands = self.candidates(seg, frame, &Intention::candidates(seg.object_in_hand), 0)?;
        let mut prev = self.history(seg);
        let (states, actions) = match boundary {
            None => (
                seg.states.columns(0, k + 1).into_owned(),
                seg.actions.columns(0, k).into_owned(),
            ),
            Some((d, predicted_prev, prev_seg)) => {
                if let Some(last) = prev.last_mut() {
                    *last = predicted_prev;
                }
                if d >= 0 {
                    let off = (d as usize).min(k);
                    (
                        seg.states.columns(off, k + 1 - off).into_owned(),
                        seg.actions.columns(off, k - off).into_owned(),
                    )
                } else if let Some(p) = prev_seg {
                    // The model ended the previous segment early: the window starts inside it.
                    let lp = p.actions.ncols();
                    let m = (d.unsigned_abs()).min(lp);
                    let n = seg.states.nrows();
                    let mut s = DMatrix::zeros(n, m + k + 1);
                    let mut a = DMatrix::zeros(seg.actions.nrows(), m + k);
                    s.columns_mut(0, m)
                        .copy_from(&p.states.columns(lp + 1 - m, m));
                    s.columns_mut(m, k + 1)
                        .copy_from(&seg.states.columns(0, k + 1));
                    if m > 1 {
                        a.columns_mut(0, m - 1)
                            .copy_from(&p.actions.columns(lp + 1 - m, m - 1));
                    }
                    let dt = self.dt;
                    let (from, to) = (p.endpoint(), seg.positions[0]);
                    for i in 0..3 {
                        a[(i, m - 1)] = (to[i] - from[i]) / dt;
                    }
                    a.columns_mut(m, k).copy_from(&seg.actions.columns(0, k));
                    (s, a)
                } else {
                    (
                        seg.states.columns(0, k + 1).into_owned(),
                        seg.actions.columns(0, k).into_owned(),
                    )
                }
            }
        };
        let obs = intent::observation(states, actions)?;
        let post = intent::lqr_posterior(
            &self.models.predictor,
            &obs,
            cands.list(),
            &self.full_prior()?,
            &prev,
        )?
        .tempered(self.models.beta)?;
        Ok(Some(
            cands.groups[cands.group_of[post.argmax()]]
                .intention
                .index(),
        ))
    }

    /// The boundary estimate for a segment: `(predicted end of the previous segment minus its
    /// true length, the predicted previous intention, the previous segment when the two are
    /// contiguous with the same hand)`; `None` for a video's first segment.
    fn boundary(&self, seg: &HandSegment) -> Result<Option<(isize, usize, Option<&HandSegment>)>> {
        let Some(order) = seg.order.checked_sub(1) else {
            return Ok(None);
        };
        let Some(p) = self.neighbour(seg, order) else {
            return Ok(None);
        };
        let Some((duration, intention)) = self.map_of_whole(p)? else {
            return Ok(None);
        };
        let signed = |x: usize| isize::try_from(x).unwrap_or(isize::MAX);
        let d = signed(duration) - signed(p.actions.ncols());
        let contiguous = p.end_frame + 1 == seg.start_frame && p.hand == seg.hand;
        Ok(Some((d, intention, contiguous.then_some(p))))
    }

    /// Mean over `test` segments of the lag-1 autocorrelation of the policy residuals under
    /// each segment's true goal (its endpoint), duration and intention model.
    fn residual_autocorrelation(&self, test: &[usize]) -> Result<f64> {
        let mut values = Vec::new();
        for &i in test {
            let seg = &self.segments[i];
            let model = &self.models.predictor.intentions()[seg.intention.index()].model;
            if let Some(r) = intent::residual_autocorrelation(model, &seg.states, &seg.actions)? {
                values.push(r);
            }
        }
        Ok(values.iter().sum::<f64>() / values.len().max(1) as f64)
    }

    /// Runs the repetition: curves over `curve` fractions, the table at `table` fractions, and
    /// (when `timing`) the sequential timing pass.
    pub fn run(
        &self,
        split: &Split,
        curve: &[f64],
        table: &[f64],
        timing: bool,
    ) -> Result<RepResult> {
        let per_seg: Vec<SegmentPoints> = split
            .test
            .par_iter()
            .map(|&i| -> Result<_> {
                let seg = &self.segments[i];
                let points = curve
                    .iter()
                    .map(|&f| self.point(seg, f))
                    .collect::<Result<Vec<_>>>()?;
                let boundary = self.boundary(seg)?;
                let without = table
                    .iter()
                    .map(|&f| self.predict_without_segmentation(seg, f, boundary))
                    .collect::<Result<Vec<_>>>()?;
                Ok((points, without))
            })
            .collect::<Result<Vec<_>>>()?;
        let mut res = RepResult {
            test_trajectories: split.test.len(),
            test_videos: split.test_videos,
            alpha: self.models.alpha,
            beta: self.models.beta,
            residual_autocorrelation: self.residual_autocorrelation(&split.test)?,
            ..RepResult::default()
        };
        let nf = curve.len();
        let mut cur = vec![[0.0; N_MODELS]; nf];
        let mut cur_n = vec![0usize; nf];
        let mut nxt = vec![[0.0; N_MODELS]; nf];
        let mut nxt_n = vec![0usize; nf];
        res.with_seg = vec![Vec::new(); table.len()];
        res.without_seg = vec![Vec::new(); table.len()];
        let mut has_next = 0;
        for (&i, (points, without)) in split.test.iter().zip(&per_seg) {
            let truth = self.segments[i].intention.index();
            if points.iter().flatten().any(|p| p.next.is_some()) {
                has_next += 1;
            }
            for (fi, p) in points.iter().enumerate() {
                let Some(p) = p else {
                    res.skipped += 1;
                    continue;
                };
                for (acc, x) in cur[fi].iter_mut().zip(&p.current) {
                    *acc += x;
                }
                cur_n[fi] += 1;
                if let Some(n) = p.next {
                    for (acc, x) in nxt[fi].iter_mut().zip(&n) {
                        *acc += x;
                    }
                    nxt_n[fi] += 1;
                }
                if let Some(ti) = table.iter().position(|t| (t - curve[fi]).abs() < 1e-9) {
                    res.with_seg[ti].push((truth, p.predicted));
                }
            }
            for (ti, w) in without.iter().enumerate() {
                if let Some(w) = w {
                    res.without_seg[ti].push((truth, *w));
                }
            }
        }
        res.next_trajectories = has_next;
        for (m, (key, _)) in MODELS.iter().enumerate() {
            let mean = |s: &[[f64; N_MODELS]], n: &[usize]| -> Vec<f64> {
                s.iter()
                    .zip(n)
                    .map(|(v, &c)| if c > 0 { v[m] / c as f64 } else { f64::NAN })
                    .collect()
            };
            res.current.insert((*key).to_owned(), mean(&cur, &cur_n));
            res.next.insert((*key).to_owned(), mean(&nxt, &nxt_n));
        }
        if timing {
            self.time_inference(split, table, &mut res)?;
        }
        Ok(res)
    }

    /// The execution-time measurement: sequentially, for every test trajectory and table
    /// fraction, what a real-time predictor does at that frame: candidate targets (current
    /// and next) at the frame's anchors, LQR + full prior (tempered) over the current targets
    /// and the next-target distribution. Work is kept across predictions, all of it done
    /// inside the timed region when first needed: a segment's seeded target draws are made at
    /// its first prediction and re-anchored at the later ones, the likelihood sweeps continue
    /// over the newly observed steps ([`StreamingPosterior`]), the Markov prior is tabulated
    /// per history ([`intent::HistoryPrior`]), the next-target transition table of each
    /// previous intention is built once, and the kernel of (current, next) pairs sharing an
    /// anchor is reused while the segment's draws stay ([`NextTargetCache`]). Outside: the full
    /// prior and the buffers, once per test set. After the timing the same predictions are
    /// recomputed by the per-call reference path and compared.
    fn time_inference(&self, split: &Split, table: &[f64], res: &mut RepResult) -> Result<()> {
        let full = self.full_prior()?;
        let mut buf = self.timed_buffers();
        let started = Instant::now();
        let (mut targets, mut predictions) = (0, 0);
        for &i in &split.test {
            let seg = &self.segments[i];
            let prev = self.history(seg);
            for &f in table {
                if let Some(probs) = self.timed_prediction(&mut buf, i, &prev, f)? {
                    std::hint::black_box(probs);
                    targets += buf.current.positions.len() + buf.next.positions.len();
                    predictions += 1;
                }
            }
        }
        res.inference_seconds = started.elapsed().as_secs_f64();
        res.inference_targets = targets;
        res.inference_predictions = predictions;
        let (cur, next) = self.check_timed_predictions(split, table, &full)?;
        res.inference_current_max_difference = cur;
        res.inference_next_max_difference = next;
        Ok(())
    }

    fn timed_buffers(&self) -> TimedBuffers<'_> {
        TimedBuffers {
            segment: None,
            prior: None,
            draws: Draws::default(),
            current: Candidates::default(),
            next: Candidates::default(),
            stream: StreamingPosterior::new(&self.models.predictor),
            current_points: TargetPoints::new(intent::POSITION_DIMS.len()),
            next_points: TargetPoints::new(intent::POSITION_DIMS.len()),
            transitions: vec![None; intent::SYMBOLS],
            kernels: NextTargetCache::new(),
            probabilities: Vec::new(),
        }
    }

    /// One prediction of the timed pass for segment `index` at `fraction` (`prev` its
    /// history): the next-target distribution, the current posterior left in `buf.stream`.
    /// `None` when the frame is unknown.
    fn timed_prediction<'b>(
        &self,
        buf: &'b mut TimedBuffers<'_>,
        index: usize,
        prev: &[usize],
        fraction: f64,
    ) -> Result<Option<&'b [f64]>> {
        let seg = &self.segments[index];
        if buf.segment != Some(index) {
            buf.segment = Some(index);
            buf.draws.entries.clear();
            buf.prior = Some(intent::HistoryPrior::new(
                &self.models.markov,
                self.models.alpha,
                prev,
            )?);
        }
        let prior = buf
            .prior
            .as_ref()
            .ok_or_else(|| anyhow!("no prior for segment {index}"))?;
        let k = Self::steps_at(seg, fraction);
        let Some(frame) = self.frame_at(seg, k) else {
            return Ok(None);
        };
        let current = Intention::candidates(seg.object_in_hand);
        self.fill_candidates(seg, frame, &current, 0, &mut buf.draws, &mut buf.current)?;
        buf.current.sync_list();
        let obs = intent::observation(
            seg.states.columns(0, k + 1).into_owned(),
            seg.actions.columns(0, k).into_owned(),
        )?;
        buf.stream
            .update(&obs, buf.current.list(), prior, prev, self.models.beta)?;
        self.fill_candidates(
            seg,
            frame,
            &Intention::ALL,
            1,
            &mut buf.draws,
            &mut buf.next,
        )?;
        buf.current.points(&mut buf.current_points)?;
        buf.next.points(&mut buf.next_points)?;
        let last = prev.last().copied().unwrap_or(START);
        let slot = buf
            .transitions
            .get_mut(last)
            .ok_or_else(|| anyhow!("previous intention {last} outside the Markov symbols"))?;
        if slot.is_none() {
            *slot = Some(intent::transition(
                &self.models.markov,
                self.models.alpha,
                last,
            )?);
        }
        if let Some(tr) = slot {
            tr.next_target_cached(
                buf.stream.log_posterior(),
                &buf.current_points,
                &buf.next_points,
                &mut buf.kernels,
                &mut buf.probabilities,
            )?;
        }
        Ok(Some(&buf.probabilities))
    }

    /// The timed pass's predictions against the reference path (fresh candidates, the
    /// per-call posterior then `tempered`, the log-sum-exp next-target mixture): the largest
    /// absolute differences of the current log-posteriors and the next-target probabilities.
    fn check_timed_predictions(
        &self,
        split: &Split,
        table: &[f64],
        full: &FullPrior,
    ) -> Result<(f64, f64)> {
        let mut buf = self.timed_buffers();
        let (mut cur, mut next) = (0.0f64, 0.0f64);
        for &i in &split.test {
            let seg = &self.segments[i];
            let prev = self.history(seg);
            for &f in table {
                let Some(probs) = self.timed_prediction(&mut buf, i, &prev, f)? else {
                    continue;
                };
                let probs = probs.to_vec();
                let k = Self::steps_at(seg, f);
                let Some(frame) = self.frame_at(seg, k) else {
                    continue;
                };
                let cands =
                    self.candidates(seg, frame, &Intention::candidates(seg.object_in_hand), 0)?;
                let obs = intent::observation(
                    seg.states.columns(0, k + 1).into_owned(),
                    seg.actions.columns(0, k).into_owned(),
                )?;
                let post =
                    intent::lqr_posterior(&self.models.predictor, &obs, cands.list(), full, &prev)?
                        .tempered(self.models.beta)?;
                let ncands = self.candidates(seg, frame, &Intention::ALL, 1)?;
                let reference = intent::next_target(
                    &post,
                    &ncands.next_hypotheses(),
                    &self.models.markov,
                    self.models.alpha,
                    prev.last().copied().unwrap_or(START),
                )?;
                if post.log_posterior.len() != buf.stream.log_posterior().len()
                    || reference.len() != probs.len()
                {
                    return Err(anyhow!(
                        "timed pass and reference differ in their candidates"
                    ));
                }
                for (a, b) in post.log_posterior.iter().zip(buf.stream.log_posterior()) {
                    cur = cur.max((a - b).abs());
                }
                for (a, b) in reference.iter().zip(&probs) {
                    next = next.max((a - b).abs());
                }
            }
        }
        Ok((cur, next))
    }
}
