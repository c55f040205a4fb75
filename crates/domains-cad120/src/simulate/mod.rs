//! A seeded simulator of CAD-120 recordings that writes the real format.
//!
//! Each simulated subject has a style (speed, arc height of reaches, velocity-profile skew,
//! body size, dominant hand, tremor strength). Each video draws a scene (subject behind a
//! table, the activity's objects, a microwave where the activity needs one), expands the
//! activity's grammar into sub-activity steps ([`grammar`]) and generates hand motion between
//! the steps' targets with the minimum-jerk model of [`motion`] — objects on the table, the
//! mouth for eating and drinking, surface points for placing, door arcs, twisting, pouring and
//! scrubbing overlays. Held objects follow the hand. The skeleton adds the rest of the body
//! (elbows from a two-link arm), physiological tremor, Gaussian sensor noise and occasional
//! tracking dropouts (a hand's confidence drops to 0 and its position freezes, as the tracker
//! does). Positions are rounded to 0.01 mm, so what is written re-loads exactly.

pub mod grammar;
pub mod motion;
pub mod scene;

use std::f64::consts::PI;
use std::path::Path;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::activity::{Activity, SubActivity};
use crate::error::{Error, Result};
use crate::format::dataset::{Dataset, Video, write_dataset};
use crate::format::labels::{ActivityLabel, ObjectInfo, SegmentLabel};
use crate::format::objects::ObjectPosition;
use crate::format::skeleton::{
    JOINTS, Joint, ORIENTED_JOINTS, Orientation, Position, SkeletonFrame,
};
use grammar::{MoveTo, Step, StepKind};
use motion::{Tremor, add, fitts_seconds, norm, scale, sub};
pub use scene::Hand;
use scene::Scene;

/// Simulator parameters; [`SimulatorParams::validate`] checks them.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SimulatorParams {
    /// Number of subjects (CAD-120: 4).
    pub subjects: usize,
    /// Videos per subject and activity (CAD-120: about 3, 120 videos in all).
    pub repetitions: usize,
    /// The activities to record (default: all ten).
    pub activities: Vec<Activity>,
    /// Frames per second (the Kinect's 30).
    pub frame_rate: f64,
    /// Standard deviation of the per-joint, per-axis sensor noise (mm).
    pub sensor_noise_mm: f64,
    /// Amplitude of the hands' physiological tremor (mm).
    pub tremor_mm: f64,
    /// Standard deviation of the noise on object positions (mm).
    pub object_noise_mm: f64,
    /// Per-frame probability that a hand's tracking drops out.
    pub dropout_rate: f64,
    /// Mean dropout length in frames (geometric).
    pub dropout_mean_frames: f64,
}

impl Default for SimulatorParams {
    fn default() -> Self {
        Self {
            subjects: 4,
            repetitions: 3,
            activities: Activity::ALL.to_vec(),
            frame_rate: 30.0,
            sensor_noise_mm: 4.0,
            tremor_mm: 1.5,
            object_noise_mm: 3.0,
            dropout_rate: 0.003,
            dropout_mean_frames: 5.0,
        }
    }
}

/// Validated [`SimulatorParams`].
#[derive(Debug, Clone, PartialEq)]
pub struct ValidSimulatorParams(SimulatorParams);

impl ValidSimulatorParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &SimulatorParams {
        &self.0
    }
}

fn bad(name: &'static str, reason: String) -> Error {
    Error::InvalidParameter { name, reason }
}

impl SimulatorParams {
    /// Checks ranges: 1–9 subjects, 1–50 repetitions, distinct activities (at least one),
    /// frame rate in [5, 120], noises finite and in [0, 100] mm, dropout rate in [0, 0.2],
    /// mean dropout length in [1, 100] frames.
    pub fn validate(self) -> Result<ValidSimulatorParams> {
        if !(1..=9).contains(&self.subjects) {
            return Err(bad(
                "subjects",
                format!("must be 1-9, got {}", self.subjects),
            ));
        }
        if !(1..=50).contains(&self.repetitions) {
            return Err(bad(
                "repetitions",
                format!("must be 1-50, got {}", self.repetitions),
            ));
        }
        if self.activities.is_empty() {
            return Err(bad("activities", "empty".into()));
        }
        for (i, a) in self.activities.iter().enumerate() {
            if self.activities[..i].contains(a) {
                return Err(bad("activities", format!("{a} listed twice")));
            }
        }
        if !(self.frame_rate.is_finite() && (5.0..=120.0).contains(&self.frame_rate)) {
            return Err(bad(
                "frame_rate",
                format!("must be in [5, 120], got {}", self.frame_rate),
            ));
        }
        for (name, v) in [
            ("sensor_noise_mm", self.sensor_noise_mm),
            ("tremor_mm", self.tremor_mm),
            ("object_noise_mm", self.object_noise_mm),
        ] {
            if !(v.is_finite() && (0.0..=100.0).contains(&v)) {
                return Err(bad(name, format!("must be in [0, 100] mm, got {v}")));
            }
        }
        if !(self.dropout_rate.is_finite() && (0.0..=0.2).contains(&self.dropout_rate)) {
            return Err(bad(
                "dropout_rate",
                format!("must be in [0, 0.2], got {}", self.dropout_rate),
            ));
        }
        if !(self.dropout_mean_frames.is_finite()
            && (1.0..=100.0).contains(&self.dropout_mean_frames))
        {
            return Err(bad(
                "dropout_mean_frames",
                format!("must be in [1, 100], got {}", self.dropout_mean_frames),
            ));
        }
        Ok(ValidSimulatorParams(self))
    }
}

/// A subject's motion style.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SubjectStyle {
    /// Movement-time factor (1 = average; larger is slower).
    pub speed: f64,
    /// Mid-course lift of a long reach (mm).
    pub arc_mm: f64,
    /// Velocity-profile skew (see [`motion::warp`]).
    pub skew: f64,
    /// Body-size factor.
    pub height_scale: f64,
    /// The dominant hand.
    pub dominant: Hand,
    /// Tremor amplitude factor.
    pub tremor: f64,
}

impl SubjectStyle {
    fn draw(rng: &mut impl Rng) -> Self {
        Self {
            speed: rng.random_range(0.8..1.25),
            arc_mm: rng.random_range(30.0..110.0),
            skew: rng.random_range(-0.2..0.25),
            height_scale: rng.random_range(0.92..1.08),
            dominant: if rng.random_bool(0.75) {
                Hand::Right
            } else {
                Hand::Left
            },
            tremor: rng.random_range(0.6..1.4),
        }
    }
}

/// A standard normal draw (Box–Muller).
fn normal(rng: &mut impl Rng) -> f64 {
    let u1: f64 = 1.0 - rng.random::<f64>();
    let u2: f64 = rng.random();
    (-2.0 * u1.ln()).sqrt() * (2.0 * PI * u2).cos()
}

fn round2(v: f64) -> f64 {
    (v * 100.0).round() / 100.0
}

fn hand_index(h: Hand) -> usize {
    match h {
        Hand::Left => 0,
        Hand::Right => 1,
    }
}

/// Both hands and every object's bottom centre at one frame.
type FrameState = ([[f64; 3]; 2], Vec<[f64; 3]>);

/// A state change applied after a step's motion (grasp, release, door state).
type After<'a, 'b> = Option<Box<dyn FnOnce(&mut World<'a>) + 'b>>;

/// The noise-free motion of one video, before the sensor model.
struct World<'a> {
    scene: &'a Scene,
    style: SubjectStyle,
    fps: f64,
    hands: [[f64; 3]; 2],
    held: [Option<(usize, [f64; 3])>; 2],
    objects: Vec<[f64; 3]>,
    door_angle: Vec<f64>,
    /// Per frame: both hands and every object's bottom centre.
    frames: Vec<FrameState>,
}

impl World<'_> {
    fn frames_for(&self, seconds: f64, rng: &mut impl Rng) -> usize {
        ((seconds * self.fps * rng.random_range(0.85..1.15)).round() as usize).max(3)
    }

    fn grasp_point(&self, o: usize) -> [f64; 3] {
        let ob = &self.scene.objects[o];
        add(self.objects[o], [0.0, ob.height / 2.0, 25.0])
    }

    fn handle(&self, m: usize) -> ([f64; 3], [f64; 3]) {
        let (h, hinge) = self.scene.door(m);
        let th = self.door_angle[m];
        let r = sub(h, hinge);
        let (s, c) = th.sin_cos();
        (
            add(hinge, [c * r[0] - s * r[2], r[1], s * r[0] + c * r[2]]),
            hinge,
        )
    }

    /// Hand target of a carry step.
    fn move_target(&self, h: Hand, to: MoveTo) -> [f64; 3] {
        let offset = self.held[hand_index(h)].map_or([0.0; 3], |(_, off)| off);
        match to {
            MoveTo::AbovePour(c) => {
                let top = self.scene.objects[c].height;
                add(self.objects[c], [h.side() * 40.0, top + 160.0, 40.0])
            }
            MoveTo::NearMouth => add(self.scene.mouth(), [0.0, -120.0, -180.0]),
            MoveTo::Above(at) => add(sub(at, offset), [0.0, 100.0, 0.0]),
            MoveTo::Front => add(self.scene.torso, [h.side() * 60.0, 60.0, -330.0]),
            MoveTo::NearFace(m) => add(self.objects[m], [0.0, 110.0, 120.0]),
        }
    }

    #[allow(clippy::too_many_lines, reason = "one arm per step kind")]
    fn run(&mut self, step: &Step, rng: &mut impl Rng) -> usize {
        let h = step.hand;
        let hi = hand_index(h);
        let p0 = self.hands[hi];
        let lift_for = |d: f64, arc: f64| arc * (d / 300.0).min(1.0);
        let (path, after): (Vec<[f64; 3]>, After<'_, '_>) = match step.kind {
            StepKind::Reach { object, grasp } => {
                let p1 = if grasp {
                    self.grasp_point(object)
                } else {
                    self.handle(object).0
                };
                let d = norm(sub(p1, p0));
                let n = self.frames_for(fitts_seconds(d, self.style.speed), rng);
                let path =
                    motion::reach(p0, p1, n, lift_for(d, self.style.arc_mm), self.style.skew);
                let after: After<'_, '_> = if grasp {
                    Some(Box::new(move |w: &mut Self| {
                        w.held[hi] = Some((object, sub(w.objects[object], p1)));
                    }))
                } else {
                    None
                };
                (path, after)
            }
            StepKind::Move { to } => {
                let p1 = self.move_target(h, to);
                let d = norm(sub(p1, p0));
                let n = self.frames_for(fitts_seconds(d, self.style.speed), rng);
                let lift = 0.7 * lift_for(d, self.style.arc_mm);
                (motion::reach(p0, p1, n, lift, self.style.skew), None)
            }
            StepKind::Pour { .. } => {
                let n = self.frames_for(rng.random_range(2.0..3.5) * self.style.speed, rng);
                let shake = rng.random_range(2.0..4.0);
                (motion::pour(p0, n, -h.side(), shake, self.fps), None)
            }
            StepKind::Mouth => {
                let p1 = self.scene.mouth();
                let d = norm(sub(p1, p0));
                let go = fitts_seconds(d, self.style.speed);
                let dwell = rng.random_range(0.6..1.4);
                let n = self.frames_for(go + dwell, rng);
                let frac = go / (go + dwell);
                let path = motion::reach_and_dwell(
                    p0,
                    p1,
                    n,
                    frac,
                    0.3 * lift_for(d, self.style.arc_mm),
                    self.style.skew,
                    6.0,
                );
                (path, None)
            }
            StepKind::Place { at } => {
                let offset = self.held[hi].map_or([0.0; 3], |(_, off)| off);
                let p1 = sub(at, offset);
                let d = norm(sub(p1, p0));
                let n = self.frames_for(1.2 * fitts_seconds(d, self.style.speed), rng);
                let path = motion::reach(p0, p1, n, 15.0, self.style.skew);
                let after: After<'_, '_> = Some(Box::new(move |w: &mut Self| {
                    if let Some((o, _)) = w.held[hi].take() {
                        w.objects[o] = at;
                    }
                }));
                (path, after)
            }
            StepKind::Door { microwave, open } => {
                let (_, hinge) = self.handle(microwave);
                let (closed, _) = self.scene.door(microwave);
                // Open towards the subject (+z): the sign depends on the hinge side.
                let out = if hinge[0] > closed[0] { 1.0 } else { -1.0 };
                let full = -out * 100f64.to_radians();
                let target = if open { full } else { 0.0 };
                let delta = target - self.door_angle[microwave];
                let n = self.frames_for(rng.random_range(1.2..2.0) * self.style.speed, rng);
                let path = motion::door_arc(p0, hinge, n, delta);
                let after: After<'_, '_> = Some(Box::new(move |w: &mut Self| {
                    w.door_angle[microwave] = target;
                }));
                (path, after)
            }
            StepKind::Twist { open } => {
                let n = self.frames_for(rng.random_range(1.5..2.8) * self.style.speed, rng);
                let turns = rng.random_range(2.0..3.0);
                (
                    motion::twist(p0, n, turns, if open { 35.0 } else { -20.0 }),
                    None,
                )
            }
            StepKind::Scrub { .. } => {
                let n = self.frames_for(rng.random_range(2.5..4.5) * self.style.speed, rng);
                let strokes = rng.random_range(3.0..6.0);
                let amp = rng.random_range(60.0..90.0);
                (motion::scrub(p0, n, strokes, amp), None)
            }
            StepKind::Null => {
                let p1 = self.scene.rest(h);
                let d = norm(sub(p1, p0));
                let go = fitts_seconds(d, self.style.speed);
                let idle = rng.random_range(0.3..0.9);
                let n = self.frames_for(go + idle, rng);
                let path =
                    motion::reach_and_dwell(p0, p1, n, go / (go + idle), 0.0, self.style.skew, 3.0);
                (path, None)
            }
        };
        for p in &path {
            self.hands[hi] = *p;
            for k in 0..2 {
                if let Some((o, off)) = self.held[k] {
                    self.objects[o] = add(self.hands[k], off);
                }
            }
            self.frames.push((self.hands, self.objects.clone()));
        }
        if let Some(f) = after {
            f(self);
        }
        path.len()
    }
}

fn affordances(step: &Step, held: Option<usize>, n_objects: usize) -> Vec<String> {
    let mut a = vec!["stationary"; n_objects];
    if let Some(o) = held {
        a[o] = "movable";
    }
    match step.kind {
        StepKind::Reach { object, .. } => a[object] = "reachable",
        StepKind::Move { .. } | StepKind::Null => {}
        StepKind::Pour { into } => {
            if let Some(o) = held {
                a[o] = "pourable";
            }
            a[into] = "pourto";
        }
        StepKind::Mouth => {
            if let Some(o) = held
                && step.sub == SubActivity::Drinking
            {
                a[o] = "drinkable";
            }
        }
        StepKind::Place { .. } => {
            if let Some(o) = held {
                a[o] = "placeable";
            }
        }
        StepKind::Door { microwave, open } => {
            a[microwave] = if open { "openable" } else { "closeable" };
        }
        StepKind::Twist { open } => {
            if let Some(o) = held {
                a[o] = if open { "openable" } else { "closeable" };
            }
        }
        StepKind::Scrub { target } => {
            if let Some(o) = held {
                a[o] = "cleaner";
            }
            a[target] = "cleanable";
        }
    }
    if matches!(step.kind, StepKind::Null) {
        a.fill("stationary");
    }
    a.into_iter().map(String::from).collect()
}

fn rotation_y(angle: f64) -> [f64; 9] {
    let (s, c) = angle.sin_cos();
    let r = |v: f64| (v * 1e6).round() / 1e6;
    [r(c), 0.0, r(s), 0.0, 1.0, 0.0, r(-s), 0.0, r(c)]
}

/// The elbow of a two-link arm (upper arm `l` mm) reaching from `shoulder` to `hand`, bent
/// downwards.
fn elbow(shoulder: [f64; 3], hand: [f64; 3], l: f64) -> [f64; 3] {
    let d = sub(hand, shoulder);
    let dn = norm(d).max(1e-9);
    let mid = add(shoulder, scale(d, 0.5));
    let bend = (l * l - dn * dn / 4.0).max(0.0).sqrt();
    // Down, orthogonalised against the arm direction.
    let u = scale(d, 1.0 / dn);
    let down = sub([0.0, -1.0, 0.0], scale(u, -u[1]));
    let nd = norm(down);
    if nd < 1e-9 {
        return mid;
    }
    add(mid, scale(down, bend / nd))
}

struct VideoSpec<'a> {
    id: String,
    subject: usize,
    activity: Activity,
    style: SubjectStyle,
    params: &'a SimulatorParams,
}

#[allow(
    clippy::too_many_lines,
    reason = "motion, then the sensor model, in frame order"
)]
fn simulate_video(spec: &VideoSpec<'_>, rng: &mut ChaCha8Rng) -> Video {
    let p = spec.params;
    let scene = Scene::new(spec.activity, spec.style.height_scale, rng);
    let steps = grammar::plan(spec.activity, &scene, spec.style.dominant, rng);
    let mut world = World {
        scene: &scene,
        style: spec.style,
        fps: p.frame_rate,
        hands: [scene.rest(Hand::Left), scene.rest(Hand::Right)],
        held: [None, None],
        objects: scene.objects.iter().map(|o| o.base).collect(),
        door_angle: vec![0.0; scene.objects.len()],
        frames: Vec::new(),
    };
    let mut segments = Vec::with_capacity(steps.len());
    let mut start = 1u32;
    for st in &steps {
        let held = world.held[hand_index(st.hand)].map(|(o, _)| o);
        let aff = affordances(st, held, scene.objects.len());
        let n = world.run(st, rng) as u32;
        segments.push(SegmentLabel {
            video_id: spec.id.clone(),
            start,
            end: start + n - 1,
            sub_activity: st.sub,
            affordances: aff,
        });
        start += n;
    }

    // Sensor model.
    let hs = scene.height_scale;
    let tremor = [
        Tremor::new(rng, p.tremor_mm * spec.style.tremor),
        Tremor::new(rng, p.tremor_mm * spec.style.tremor),
    ];
    let yaw = rng.random_range(-0.15..0.15);
    let sway_phase = rng.random_range(0.0..2.0 * PI);
    let mut dropout = [0usize; 2];
    let mut last_hand = [[0.0; 3]; 2];
    let mut last_elbow = [[0.0; 3]; 2];
    let mut skeleton = Vec::with_capacity(world.frames.len());
    let mut objects = Vec::with_capacity(world.frames.len() * scene.objects.len());
    for (i, (hands, objs)) in world.frames.iter().enumerate() {
        let frame = i as u32 + 1;
        let t = i as f64 / p.frame_rate;
        let sway = [
            8.0 * (2.0 * PI * 0.25 * t + sway_phase).sin(),
            2.0 * (2.0 * PI * 0.4 * t).sin(),
            6.0 * (2.0 * PI * 0.2 * t + sway_phase).cos(),
        ];
        let torso = add(scene.torso, sway);
        let off = |v: [f64; 3]| add(torso, scale(v, hs));
        let mut truth = [[0.0; 3]; JOINTS];
        truth[Joint::Head.index()] = off([0.0, 430.0, 0.0]);
        truth[Joint::Neck.index()] = off([0.0, 280.0, 0.0]);
        truth[Joint::Torso.index()] = torso;
        for (hand, sh, el, hip, knee, hj, foot) in [
            (
                Hand::Left,
                Joint::LeftShoulder,
                Joint::LeftElbow,
                Joint::LeftHip,
                Joint::LeftKnee,
                Joint::LeftHand,
                Joint::LeftFoot,
            ),
            (
                Hand::Right,
                Joint::RightShoulder,
                Joint::RightElbow,
                Joint::RightHip,
                Joint::RightKnee,
                Joint::RightHand,
                Joint::RightFoot,
            ),
        ] {
            let s = hand.side();
            let shoulder = off([s * 170.0, 240.0, 0.0]);
            let hpos = add(hands[hand_index(hand)], tremor[hand_index(hand)].at(t));
            truth[sh.index()] = shoulder;
            truth[hj.index()] = hpos;
            truth[el.index()] = elbow(shoulder, hpos, 290.0 * hs);
            truth[hip.index()] = off([s * 100.0, -200.0, 0.0]);
            truth[knee.index()] = off([s * 105.0, -640.0, -20.0]);
            truth[foot.index()] = off([s * 110.0, -1060.0, 0.0]);
        }
        let mut positions = [Position {
            xyz: [0.0; 3],
            confidence: 1.0,
        }; JOINTS];
        for (j, pos) in positions.iter_mut().enumerate() {
            let noise = [normal(rng), normal(rng), normal(rng)];
            pos.xyz = add(truth[j], scale(noise, p.sensor_noise_mm)).map(round2);
        }
        let mut orientations = [Orientation {
            matrix: [0.0; 9],
            confidence: 1.0,
        }; ORIENTED_JOINTS];
        for o in &mut orientations {
            o.matrix = rotation_y(yaw + 0.02 * normal(rng));
        }
        for (k, (hj, ej)) in [
            (Joint::LeftHand, Joint::LeftElbow),
            (Joint::RightHand, Joint::RightElbow),
        ]
        .into_iter()
        .enumerate()
        {
            if dropout[k] == 0 && frame > 1 && rng.random_bool(p.dropout_rate) {
                // Geometric length with the requested mean.
                let q = 1.0 / p.dropout_mean_frames;
                let mut len = 1;
                while len < 1000 && !rng.random_bool(q) {
                    len += 1;
                }
                dropout[k] = len;
            }
            if dropout[k] > 0 {
                dropout[k] -= 1;
                // The tracker keeps reporting the last estimate with zero confidence.
                positions[hj.index()] = Position {
                    xyz: last_hand[k],
                    confidence: 0.0,
                };
                positions[ej.index()] = Position {
                    xyz: last_elbow[k],
                    confidence: 0.0,
                };
                orientations[ej.index()].confidence = 0.0;
            }
            last_hand[k] = positions[hj.index()].xyz;
            last_elbow[k] = positions[ej.index()].xyz;
        }
        skeleton.push(SkeletonFrame {
            frame,
            orientations,
            positions,
        });
        for (k, o) in objs.iter().enumerate() {
            let centre = add(*o, [0.0, scene.objects[k].height / 2.0, 0.0]);
            let noise = [normal(rng), normal(rng), normal(rng)];
            objects.push(ObjectPosition {
                frame,
                object: k as u32 + 1,
                xyz: add(centre, scale(noise, p.object_noise_mm)).map(round2),
            });
        }
    }
    let subject = format!("Subject{}", spec.subject + 1);
    Video {
        subject_dir: format!("{subject}_annotations"),
        activity_dir: spec.activity.label().to_string(),
        label: ActivityLabel {
            video_id: spec.id.clone(),
            activity: spec.activity,
            subject,
            objects: scene
                .objects
                .iter()
                .enumerate()
                .map(|(k, o)| ObjectInfo {
                    id: k as u32 + 1,
                    kind: o.kind.to_string(),
                })
                .collect(),
        },
        segments,
        skeleton,
        objects: Some(objects),
    }
}

/// Simulates a dataset (in memory). Deterministic in `seed`: subject styles, then per video a
/// 10-digit id, a scene, a plan and the sensor noise, all from one `ChaCha8Rng`.
#[must_use]
pub fn simulate(params: &ValidSimulatorParams, seed: u64) -> Dataset {
    let p = params.get();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let styles: Vec<SubjectStyle> = (0..p.subjects)
        .map(|_| SubjectStyle::draw(&mut rng))
        .collect();
    let mut ids = std::collections::BTreeSet::new();
    let mut videos = Vec::new();
    for (s, style) in styles.iter().enumerate() {
        for &activity in &p.activities {
            for _ in 0..p.repetitions {
                let id = loop {
                    let id = format!("{:010}", rng.random_range(0..10_000_000_000u64));
                    if ids.insert(id.clone()) {
                        break id;
                    }
                };
                let spec = VideoSpec {
                    id,
                    subject: s,
                    activity,
                    style: *style,
                    params: p,
                };
                videos.push(simulate_video(&spec, &mut rng));
            }
        }
    }
    Dataset::new(videos)
}

/// Simulates a dataset and writes it to `dir` in the CAD-120 layout; returns it too.
pub fn simulate_to_dir(params: &ValidSimulatorParams, seed: u64, dir: &Path) -> Result<Dataset> {
    let d = simulate(params, seed);
    write_dataset(&d, dir)?;
    Ok(d)
}

/// The subjects' styles that [`simulate`] draws for `seed` (for documentation and figures).
#[must_use]
pub fn subject_styles(params: &ValidSimulatorParams, seed: u64) -> Vec<SubjectStyle> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..params.get().subjects)
        .map(|_| SubjectStyle::draw(&mut rng))
        .collect()
}

/// A hand track for a figure: one video's hand positions (mm) with the sub-activity at each
/// frame.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FigureTrack {
    /// Video id.
    pub video_id: String,
    /// Its activity.
    pub activity: Activity,
    /// Which hand.
    pub hand: Hand,
    /// Positions per frame (mm).
    pub positions: Vec<[f64; 3]>,
    /// The sub-activity at each frame.
    pub labels: Vec<SubActivity>,
}

/// The data for "a figure of a few simulated trajectories": for the first `videos` videos,
/// the track of the hand that moves most. The figure itself is drawn by the experiment
/// (xtask), which owns the plotting dependencies.
#[must_use]
pub fn figure_tracks(dataset: &Dataset, videos: usize) -> Vec<FigureTrack> {
    dataset
        .videos
        .iter()
        .take(videos)
        .map(|v| {
            let track = |j: Joint| -> Vec<[f64; 3]> {
                v.skeleton.iter().map(|f| f.position(j).xyz).collect()
            };
            let path = |t: &[[f64; 3]]| t.windows(2).map(|w| norm(sub(w[1], w[0]))).sum::<f64>();
            let (l, r) = (track(Joint::LeftHand), track(Joint::RightHand));
            let (hand, positions) = if path(&l) > path(&r) {
                (Hand::Left, l)
            } else {
                (Hand::Right, r)
            };
            let labels = v
                .skeleton
                .iter()
                .map(|f| {
                    v.segments
                        .iter()
                        .find(|s| s.start <= f.frame && f.frame <= s.end)
                        .map_or(SubActivity::Null, |s| s.sub_activity)
                })
                .collect();
            FigureTrack {
                video_id: v.id().to_string(),
                activity: v.label.activity,
                hand,
                positions,
                labels,
            }
        })
        .collect()
}
