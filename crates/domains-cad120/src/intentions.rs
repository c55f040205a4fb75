//! The nine intentions of chapter 6 and how labelled sub-activities map onto them.
//!
//! "moving" is merged into the sub-activity it precedes and "null" is dropped
//! ([`crate::preprocess`]); "opening" is split by what is opened: a microwave, or a jar (any
//! other openable object — the medicine box of *taking medicine*).

use serde::{Deserialize, Serialize};

use crate::activity::{Activity, SubActivity};
use crate::format::dataset::Video;
use crate::format::labels::SegmentLabel;

/// One of the nine intentions (trajectory types with a target), in a fixed order used as the
/// intention index of `ilqr-intent`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Intention {
    /// Reaching for an object.
    Reaching,
    /// Pouring from the held object into a container.
    Pouring,
    /// Bringing food or medicine to the mouth.
    Eating,
    /// Bringing a drink to the mouth.
    Drinking,
    /// Opening a microwave door.
    OpeningMicrowave,
    /// Opening a jar or box held in the hand.
    OpeningJar,
    /// Putting the held object down.
    Placing,
    /// Closing a door or lid.
    Closing,
    /// Cleaning (scrubbing) with the held cloth.
    Cleaning,
}

/// Number of intentions.
pub const NUM_INTENTIONS: usize = 9;

impl Intention {
    /// All nine, in index order.
    pub const ALL: [Self; NUM_INTENTIONS] = [
        Self::Reaching,
        Self::Pouring,
        Self::Eating,
        Self::Drinking,
        Self::OpeningMicrowave,
        Self::OpeningJar,
        Self::Placing,
        Self::Closing,
        Self::Cleaning,
    ];

    /// The intention index (`ilqr-intent`'s `Candidate::intention`).
    #[must_use]
    pub fn index(self) -> usize {
        self as usize
    }

    /// The intention with an index.
    #[must_use]
    pub fn from_index(i: usize) -> Option<Self> {
        Self::ALL.get(i).copied()
    }

    /// A short name (`opening_microwave`).
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Self::Reaching => "reaching",
            Self::Pouring => "pouring",
            Self::Eating => "eating",
            Self::Drinking => "drinking",
            Self::OpeningMicrowave => "opening_microwave",
            Self::OpeningJar => "opening_jar",
            Self::Placing => "placing",
            Self::Closing => "closing",
            Self::Cleaning => "cleaning",
        }
    }

    /// The thesis's object-in-hand split ("Intention Sampling"): whether the intention needs an
    /// object in the active hand. Pouring, eating, drinking, placing, cleaning (with a cloth)
    /// and opening a jar (held while its lid is turned) do; reaching, opening a microwave and
    /// closing (pushing a door) are done with an empty hand.
    #[must_use]
    pub fn requires_object_in_hand(self) -> bool {
        matches!(
            self,
            Self::Pouring
                | Self::Eating
                | Self::Drinking
                | Self::OpeningJar
                | Self::Placing
                | Self::Cleaning
        )
    }

    /// The intentions compatible with whether an object is in the hand.
    #[must_use]
    pub fn candidates(object_in_hand: bool) -> Vec<Self> {
        Self::ALL
            .into_iter()
            .filter(|i| i.requires_object_in_hand() == object_in_hand)
            .collect()
    }

    /// What the target is: the affordance label marking the target object in `labeling.txt`,
    /// the head, or nothing (placing: the hand's own endpoint on a surface).
    #[must_use]
    pub fn anchor(self) -> Anchor {
        match self {
            Self::Reaching => Anchor::Object("reachable"),
            Self::Pouring => Anchor::Object("pourto"),
            Self::Eating | Self::Drinking => Anchor::Head,
            Self::OpeningMicrowave | Self::OpeningJar => Anchor::Object("openable"),
            Self::Closing => Anchor::Object("closeable"),
            Self::Cleaning => Anchor::Object("cleanable"),
            Self::Placing => Anchor::Surface,
        }
    }
}

impl std::fmt::Display for Intention {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.name())
    }
}

/// What an intention's target is anchored to (thesis, "Target Sampling").
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Anchor {
    /// The object carrying this affordance label in the segment.
    Object(&'static str),
    /// The head joint (eating, drinking).
    Head,
    /// No object: a point on a placeable surface.
    Surface,
}

/// The object of a segment carrying an affordance label (its index in the video's object list).
#[must_use]
pub fn object_with_affordance(segment: &SegmentLabel, affordance: &str) -> Option<usize> {
    segment
        .affordances
        .iter()
        .position(|a| a.eq_ignore_ascii_case(affordance))
}

/// The intention of a (non-moving, non-null) labelled segment. Opening is a microwave when the
/// object labelled `openable` has a type containing "microwave"; without an `openable` object,
/// when the activity is one that opens the microwave (microwaving food, cleaning objects,
/// taking food); otherwise a jar.
#[must_use]
pub fn intention_of(video: &Video, segment: &SegmentLabel) -> Option<Intention> {
    Some(match segment.sub_activity {
        SubActivity::Moving | SubActivity::Null => return None,
        SubActivity::Reaching => Intention::Reaching,
        SubActivity::Pouring => Intention::Pouring,
        SubActivity::Eating => Intention::Eating,
        SubActivity::Drinking => Intention::Drinking,
        SubActivity::Placing => Intention::Placing,
        SubActivity::Closing => Intention::Closing,
        SubActivity::Cleaning => Intention::Cleaning,
        SubActivity::Opening => {
            let microwave = match object_with_affordance(segment, "openable") {
                Some(k) => video
                    .label
                    .objects
                    .get(k)
                    .is_some_and(|o| o.kind.to_ascii_lowercase().contains("microwave")),
                None => matches!(
                    video.label.activity,
                    Activity::MicrowavingFood | Activity::CleaningObjects | Activity::TakingFood
                ),
            };
            if microwave {
                Intention::OpeningMicrowave
            } else {
                Intention::OpeningJar
            }
        }
    })
}
