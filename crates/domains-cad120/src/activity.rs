//! The CAD-120 vocabulary: ten high-level activities and ten sub-activities, with the label
//! spellings of the dataset's files.

use serde::{Deserialize, Serialize};

/// Lower-case ASCII alphanumerics only, so `having_meal`, `havingMeal` and `Having meal` match.
fn normalise(label: &str) -> String {
    label
        .chars()
        .filter(char::is_ascii_alphanumeric)
        .map(|c| c.to_ascii_lowercase())
        .collect()
}

/// The ten high-level activities of CAD-120.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum Activity {
    /// `making_cereal`
    MakingCereal,
    /// `taking_medicine`
    TakingMedicine,
    /// `stacking_objects`
    StackingObjects,
    /// `unstacking_objects`
    UnstackingObjects,
    /// `microwaving_food`
    MicrowavingFood,
    /// `picking_objects`
    PickingObjects,
    /// `cleaning_objects`
    CleaningObjects,
    /// `taking_food`
    TakingFood,
    /// `arranging_objects`
    ArrangingObjects,
    /// `having_meal`
    HavingMeal,
}

impl Activity {
    /// All ten, in the thesis's order.
    pub const ALL: [Self; 10] = [
        Self::MakingCereal,
        Self::TakingMedicine,
        Self::StackingObjects,
        Self::UnstackingObjects,
        Self::MicrowavingFood,
        Self::PickingObjects,
        Self::CleaningObjects,
        Self::TakingFood,
        Self::ArrangingObjects,
        Self::HavingMeal,
    ];

    /// The dataset's label, also its activity folder name (`making_cereal`, ...).
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::MakingCereal => "making_cereal",
            Self::TakingMedicine => "taking_medicine",
            Self::StackingObjects => "stacking_objects",
            Self::UnstackingObjects => "unstacking_objects",
            Self::MicrowavingFood => "microwaving_food",
            Self::PickingObjects => "picking_objects",
            Self::CleaningObjects => "cleaning_objects",
            Self::TakingFood => "taking_food",
            Self::ArrangingObjects => "arranging_objects",
            Self::HavingMeal => "having_meal",
        }
    }

    /// Parses a label, ignoring case and punctuation (`having_a_meal` is accepted too).
    #[must_use]
    pub fn from_label(label: &str) -> Option<Self> {
        let n = normalise(label);
        if n == "havingameal" {
            return Some(Self::HavingMeal);
        }
        Self::ALL.into_iter().find(|a| normalise(a.label()) == n)
    }
}

/// The ten sub-activities of CAD-120's `labeling.txt`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
pub enum SubActivity {
    /// `reaching`
    Reaching,
    /// `moving`
    Moving,
    /// `pouring`
    Pouring,
    /// `eating`
    Eating,
    /// `drinking`
    Drinking,
    /// `opening`
    Opening,
    /// `placing`
    Placing,
    /// `closing`
    Closing,
    /// `cleaning` (the thesis's and some readers' "scrubbing")
    Cleaning,
    /// `null`
    Null,
}

impl SubActivity {
    /// All ten.
    pub const ALL: [Self; 10] = [
        Self::Reaching,
        Self::Moving,
        Self::Pouring,
        Self::Eating,
        Self::Drinking,
        Self::Opening,
        Self::Placing,
        Self::Closing,
        Self::Cleaning,
        Self::Null,
    ];

    /// The label written to `labeling.txt`.
    #[must_use]
    pub fn label(self) -> &'static str {
        match self {
            Self::Reaching => "reaching",
            Self::Moving => "moving",
            Self::Pouring => "pouring",
            Self::Eating => "eating",
            Self::Drinking => "drinking",
            Self::Opening => "opening",
            Self::Placing => "placing",
            Self::Closing => "closing",
            Self::Cleaning => "cleaning",
            Self::Null => "null",
        }
    }

    /// Parses a label, ignoring case and punctuation; `scrubbing` is read as cleaning.
    #[must_use]
    pub fn from_label(label: &str) -> Option<Self> {
        let n = normalise(label);
        if n == "scrubbing" {
            return Some(Self::Cleaning);
        }
        Self::ALL.into_iter().find(|a| a.label() == n)
    }
}

impl std::fmt::Display for Activity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}

impl std::fmt::Display for SubActivity {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(self.label())
    }
}
