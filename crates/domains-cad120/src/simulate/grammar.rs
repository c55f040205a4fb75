//! Per-activity grammars: each high-level activity expands into a random sequence of
//! sub-activity steps over the video's objects (repetitions, optional idles and order are
//! random; the structure follows the CAD-120 activity descriptions).

use rand::Rng;
use rand::seq::SliceRandom;

use super::scene::{Hand, Scene};
use crate::activity::{Activity, SubActivity};

/// Where a carried object is brought before the next sub-activity.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum MoveTo {
    /// Above a container (before pouring into it).
    AbovePour(usize),
    /// In front of the mouth (before eating or drinking).
    NearMouth,
    /// Above a surface point (before placing there).
    Above([f64; 3]),
    /// In front of the chest (before opening a jar held there).
    Front,
    /// Beside an object's face (before cleaning it).
    NearFace(usize),
}

/// What a step does.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) enum StepKind {
    /// Reach an object (grasping it when `grasp`; a microwave is only touched at its handle).
    Reach { object: usize, grasp: bool },
    /// Carry the held object.
    Move { to: MoveTo },
    /// Pour the held object into a container.
    Pour { into: usize },
    /// Bring the hand to the mouth and dwell (eating or drinking).
    Mouth,
    /// Put the held object down at a surface point (its bottom-centre height).
    Place { at: [f64; 3] },
    /// Open (`true`) or close a microwave door.
    Door { microwave: usize, open: bool },
    /// Twist a jar lid open or closed.
    Twist { open: bool },
    /// Scrub an object with the held cloth.
    Scrub { target: usize },
    /// Return to rest and idle.
    Null,
}

/// One step: the label, the hand, what it does, and the objects it acts on (for affordances).
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Step {
    pub sub: SubActivity,
    pub hand: Hand,
    pub kind: StepKind,
}

fn step(sub: SubActivity, hand: Hand, kind: StepKind) -> Step {
    Step { sub, hand, kind }
}

/// Carrying the held object back to `back` and setting it down, then a pause.
fn put_back(out: &mut Vec<Step>, hand: Hand, back: [f64; 3]) {
    out.push(step(
        SubActivity::Moving,
        hand,
        StepKind::Move {
            to: MoveTo::Above(back),
        },
    ));
    out.push(step(
        SubActivity::Placing,
        hand,
        StepKind::Place { at: back },
    ));
    out.push(step(SubActivity::Null, hand, StepKind::Null));
}

/// A reach for object `o` (grasping it or not).
fn reach(out: &mut Vec<Step>, hand: Hand, o: usize, grasp: bool) {
    out.push(step(
        SubActivity::Reaching,
        hand,
        StepKind::Reach { object: o, grasp },
    ));
}

/// Steps to pick up `o` and put it at `at` (reach, move, place), optionally followed by null.
fn pick_place(out: &mut Vec<Step>, hand: Hand, o: usize, at: [f64; 3], null: bool) {
    use SubActivity as S;
    reach(out, hand, o, true);
    out.push(step(
        S::Moving,
        hand,
        StepKind::Move {
            to: MoveTo::Above(at),
        },
    ));
    out.push(step(S::Placing, hand, StepKind::Place { at }));
    if null {
        out.push(step(S::Null, hand, StepKind::Null));
    }
}

fn door(out: &mut Vec<Step>, hand: Hand, m: usize, open: bool) {
    use SubActivity as S;
    reach(out, hand, m, false);
    let sub = if open { S::Opening } else { S::Closing };
    out.push(step(sub, hand, StepKind::Door { microwave: m, open }));
    out.push(step(S::Null, hand, StepKind::Null));
}

fn drink_or_eat(out: &mut Vec<Step>, hand: Hand, o: usize, sub: SubActivity, scene: &Scene) {
    use SubActivity as S;
    let back = scene.objects[o].base;
    reach(out, hand, o, true);
    out.push(step(
        S::Moving,
        hand,
        StepKind::Move {
            to: MoveTo::NearMouth,
        },
    ));
    out.push(step(sub, hand, StepKind::Mouth));
    put_back(out, hand, back);
}

/// The step sequence of one video. `scene` holds the activity's objects (see
/// [`Scene::objects_for`]); placements are chosen on the table here.
#[allow(clippy::too_many_lines, reason = "one arm per activity grammar")]
pub(crate) fn plan(
    activity: Activity,
    scene: &Scene,
    dominant: Hand,
    rng: &mut impl Rng,
) -> Vec<Step> {
    use SubActivity as S;
    let mut out = Vec::new();
    // Most chains use the dominant hand; some the other one, as people do.
    let hand = |rng: &mut dyn rand::RngCore| {
        if rng.random_bool(0.8) {
            dominant
        } else {
            dominant.other()
        }
    };
    if rng.random_bool(0.3) {
        out.push(step(S::Null, dominant, StepKind::Null));
    }
    let find = |kind: &str| scene.objects.iter().position(|o| o.kind == kind);
    match activity {
        Activity::MakingCereal => {
            let bowl = find("bowl").unwrap_or(0);
            let mut pourers: Vec<usize> = (0..scene.objects.len()).filter(|&i| i != bowl).collect();
            if rng.random_bool(0.3) {
                pourers.reverse();
            }
            for o in pourers {
                let h = hand(rng);
                let back = scene.objects[o].base;
                reach(&mut out, h, o, true);
                out.push(step(
                    S::Moving,
                    h,
                    StepKind::Move {
                        to: MoveTo::AbovePour(bowl),
                    },
                ));
                out.push(step(S::Pouring, h, StepKind::Pour { into: bowl }));
                put_back(&mut out, h, back);
            }
        }
        Activity::TakingMedicine => {
            let med = find("medicinebox").unwrap_or(0);
            let cup = find("cup").unwrap_or(1);
            let h = hand(rng);
            let back = scene.objects[med].base;
            reach(&mut out, h, med, true);
            out.push(step(S::Moving, h, StepKind::Move { to: MoveTo::Front }));
            out.push(step(S::Opening, h, StepKind::Twist { open: true }));
            out.push(step(
                S::Moving,
                h,
                StepKind::Move {
                    to: MoveTo::NearMouth,
                },
            ));
            out.push(step(S::Eating, h, StepKind::Mouth));
            if rng.random_bool(0.5) {
                out.push(step(S::Moving, h, StepKind::Move { to: MoveTo::Front }));
                out.push(step(S::Closing, h, StepKind::Twist { open: false }));
            }
            put_back(&mut out, h, back);
            drink_or_eat(&mut out, hand(rng), cup, S::Drinking, scene);
        }
        Activity::StackingObjects => {
            let n = scene.objects.len();
            let base = scene.objects[0].base;
            let mut top = base[1] + scene.objects[0].height;
            for o in 1..n {
                let at = [base[0], top, base[2]];
                top += scene.objects[o].height;
                pick_place(&mut out, hand(rng), o, at, rng.random_bool(0.7));
            }
        }
        Activity::UnstackingObjects => {
            // Objects start stacked (the scene puts later objects on top); take them off top first.
            for o in (1..scene.objects.len()).rev() {
                let at = scene.free_spot(rng, o);
                pick_place(&mut out, hand(rng), o, at, rng.random_bool(0.7));
            }
        }
        Activity::MicrowavingFood => {
            let m = find("microwave").unwrap_or(0);
            let food = find("bowl").unwrap_or(1);
            let h = hand(rng);
            door(&mut out, h, m, true);
            pick_place(&mut out, h, food, scene.inside_microwave(m), true);
            door(&mut out, h, m, false);
        }
        Activity::PickingObjects => {
            for o in 0..scene.objects.len() {
                let at = scene.free_spot(rng, o);
                pick_place(&mut out, hand(rng), o, at, true);
            }
        }
        Activity::CleaningObjects => {
            let m = find("microwave").unwrap_or(0);
            let cloth = find("cloth").unwrap_or(1);
            let h = hand(rng);
            door(&mut out, h, m, true);
            let back = scene.objects[cloth].base;
            reach(&mut out, h, cloth, true);
            out.push(step(
                S::Moving,
                h,
                StepKind::Move {
                    to: MoveTo::NearFace(m),
                },
            ));
            out.push(step(S::Cleaning, h, StepKind::Scrub { target: m }));
            put_back(&mut out, h, back);
            door(&mut out, h, m, false);
        }
        Activity::TakingFood => {
            let m = find("microwave").unwrap_or(0);
            let food = find("foodbox").unwrap_or(1);
            let h = hand(rng);
            door(&mut out, h, m, true);
            let at = scene.free_spot(rng, food);
            pick_place(&mut out, h, food, at, true);
            door(&mut out, h, m, false);
        }
        Activity::ArrangingObjects => {
            let mut order: Vec<usize> = (0..scene.objects.len()).collect();
            order.shuffle(rng);
            for o in order {
                let at = scene.free_spot(rng, o);
                pick_place(&mut out, hand(rng), o, at, rng.random_bool(0.6));
            }
        }
        Activity::HavingMeal => {
            let cup = find("cup").unwrap_or(0);
            let food = find("bowl").unwrap_or(1);
            let rounds = rng.random_range(1..=2);
            for _ in 0..rounds {
                let mut pair = [(food, S::Eating), (cup, S::Drinking)];
                pair.shuffle(rng);
                for (o, sub) in pair {
                    drink_or_eat(&mut out, hand(rng), o, sub, scene);
                }
            }
        }
    }
    out
}
