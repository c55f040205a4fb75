//! Scene geometry (millimetres, camera frame: x right, y up, z away from the camera): a
//! subject standing behind a table, the activity's objects on it, a microwave at one end.

use rand::Rng;

use super::motion::add;
use crate::activity::Activity;

/// Left or right hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
pub enum Hand {
    /// The subject's left hand (skeleton joint 12).
    Left,
    /// The subject's right hand (skeleton joint 13).
    Right,
}

impl Hand {
    /// The other hand.
    #[must_use]
    pub fn other(self) -> Self {
        match self {
            Self::Left => Self::Right,
            Self::Right => Self::Left,
        }
    }

    /// `+1` for left (the subject faces the camera, so their left is the camera's +x), `-1` for
    /// right.
    pub(crate) fn side(self) -> f64 {
        match self {
            Self::Left => 1.0,
            Self::Right => -1.0,
        }
    }
}

/// An object in the scene.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct SceneObject {
    /// Type label (`bowl`).
    pub kind: &'static str,
    /// Bottom-centre position at the start.
    pub base: [f64; 3],
    /// Height (mm): the grasp point is at mid-height, stacked objects sit on top.
    pub height: f64,
}

/// A video's scene.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct Scene {
    pub torso: [f64; 3],
    pub height_scale: f64,
    pub table_y: f64,
    /// Table extent in x and z (min, max).
    pub table_x: (f64, f64),
    pub table_z: (f64, f64),
    pub objects: Vec<SceneObject>,
}

fn object_height(kind: &str) -> f64 {
    match kind {
        "cereal" => 280.0,
        "milk" => 220.0,
        "microwave" => 300.0,
        "cup" => 110.0,
        "bowl" | "foodbox" => 80.0,
        "medicinebox" => 70.0,
        "box" => 90.0,
        "remote" | "book" => 30.0,
        _ => 20.0, // plate, cloth
    }
}

impl Scene {
    /// Object types of an activity, in the order they are listed in `activityLabel.txt`.
    pub(crate) fn objects_for(activity: Activity, rng: &mut impl Rng) -> Vec<&'static str> {
        match activity {
            Activity::MakingCereal => vec!["bowl", "cereal", "milk"],
            Activity::TakingMedicine => vec!["medicinebox", "cup"],
            Activity::StackingObjects | Activity::UnstackingObjects => {
                let n = rng.random_range(3..=4);
                ["plate", "bowl", "box", "plate"][..n].to_vec()
            }
            Activity::MicrowavingFood => vec!["microwave", "bowl"],
            Activity::PickingObjects => {
                let n = rng.random_range(1..=2);
                ["cup", "remote"][..n].to_vec()
            }
            Activity::CleaningObjects => vec!["microwave", "cloth"],
            Activity::TakingFood => vec!["microwave", "foodbox"],
            Activity::ArrangingObjects => {
                let n = rng.random_range(2..=3);
                ["cup", "book", "remote"][..n].to_vec()
            }
            Activity::HavingMeal => vec!["cup", "bowl"],
        }
    }

    /// A random scene for an activity and a subject of the given height scale.
    pub(crate) fn new(activity: Activity, height_scale: f64, rng: &mut impl Rng) -> Self {
        let torso = [
            rng.random_range(-150.0..150.0),
            rng.random_range(-100.0..100.0),
            rng.random_range(2400.0..2800.0),
        ];
        let table_y = torso[1] - 180.0 * height_scale;
        let mut scene = Self {
            torso,
            height_scale,
            table_y,
            table_x: (torso[0] - 520.0, torso[0] + 520.0),
            table_z: (torso[2] - 680.0, torso[2] - 280.0),
            objects: Vec::new(),
        };
        let kinds = Self::objects_for(activity, rng);
        let stacked = matches!(activity, Activity::UnstackingObjects);
        let microwave_side = if rng.random_bool(0.5) { 1.0 } else { -1.0 };
        for kind in kinds {
            let height = object_height(kind);
            let base = if kind == "microwave" {
                [torso[0] + microwave_side * 430.0, table_y, torso[2] - 640.0]
            } else if stacked && !scene.objects.is_empty() {
                let b = scene.objects[0].base;
                let top: f64 = scene.objects.iter().map(|o| o.height).sum();
                [b[0], b[1] + top, b[2]]
            } else if kind == "foodbox" {
                // Taking food: the food starts inside the microwave.
                let m = scene.objects.iter().position(|o| o.kind == "microwave");
                m.map_or_else(
                    || scene.free_spot(rng, usize::MAX),
                    |m| scene.inside_microwave(m),
                )
            } else {
                scene.free_spot(rng, usize::MAX)
            };
            scene.objects.push(SceneObject { kind, base, height });
        }
        scene
    }

    /// A random free point on the table (at least 130 mm from the other objects' starting
    /// points, away from the microwave); `skip` is the object being moved.
    pub(crate) fn free_spot(&self, rng: &mut impl Rng, skip: usize) -> [f64; 3] {
        let mut best = [0.0; 3];
        let mut best_d = f64::NEG_INFINITY;
        for _ in 0..30 {
            let p = [
                rng.random_range(self.table_x.0 + 120.0..self.table_x.1 - 120.0),
                self.table_y,
                rng.random_range(self.table_z.0 + 60.0..self.table_z.1),
            ];
            let d = self
                .objects
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != skip)
                .map(|(_, o)| {
                    let r = if o.kind == "microwave" { 260.0 } else { 0.0 };
                    ((o.base[0] - p[0]).powi(2) + (o.base[2] - p[2]).powi(2)).sqrt() - r
                })
                .fold(f64::INFINITY, f64::min);
            if d >= 130.0 {
                return p;
            }
            if d > best_d {
                best_d = d;
                best = p;
            }
        }
        best
    }

    /// Where food goes inside microwave `m` (bottom centre).
    pub(crate) fn inside_microwave(&self, m: usize) -> [f64; 3] {
        add(self.objects[m].base, [0.0, 20.0, 20.0])
    }

    /// The microwave's door handle when closed and its hinge (the door spans the front face,
    /// facing the subject; it opens towards the subject).
    pub(crate) fn door(&self, m: usize) -> ([f64; 3], [f64; 3]) {
        let b = self.objects[m].base;
        // Hinge on the side away from the subject's midline.
        let out = if b[0] > self.torso[0] { 1.0 } else { -1.0 };
        let handle = [b[0] - out * 150.0, b[1] + 150.0, b[2] + 180.0];
        let hinge = [b[0] + out * 150.0, b[1] + 150.0, b[2] + 180.0];
        (handle, hinge)
    }

    /// Head, neck and the shoulders.
    pub(crate) fn head(&self) -> [f64; 3] {
        add(self.torso, [0.0, 430.0 * self.height_scale, 0.0])
    }
    pub(crate) fn mouth(&self) -> [f64; 3] {
        add(self.head(), [0.0, -70.0 * self.height_scale, -90.0])
    }
    pub(crate) fn shoulder(&self, hand: Hand) -> [f64; 3] {
        add(
            self.torso,
            [
                hand.side() * 170.0 * self.height_scale,
                240.0 * self.height_scale,
                0.0,
            ],
        )
    }
    /// The hand hanging at rest.
    pub(crate) fn rest(&self, hand: Hand) -> [f64; 3] {
        add(
            self.shoulder(hand),
            [hand.side() * 30.0, -540.0 * self.height_scale, -70.0],
        )
    }
}
