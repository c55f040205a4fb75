//! Joint configurations and the WAM's joint limits.

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};

/// Degrees of freedom of the arm.
pub const DOF: usize = 7;

/// Largest joint angle magnitude a [`Config`] accepts (radians). Real angles are within a few
/// pi; the bound keeps every interpolation and motion bound finite.
pub const MAX_ABS_ANGLE: f64 = 1.0e3;

/// A joint configuration `q1..q7` in radians: finite, each `|q_i| <= MAX_ABS_ANGLE`.
///
/// The check happens once, in [`Config::new`] (or deserialization); every kinematic and
/// collision query then takes a `&Config` and cannot see a non-finite angle, so none of them
/// can return NaN. Joint limits are a separate, explicit check ([`JointLimits::contains`]).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "[f64; DOF]", into = "[f64; DOF]")]
pub struct Config([f64; DOF]);

impl Config {
    /// The zero configuration (the arm straight up, see the crate docs).
    pub const ZERO: Self = Self([0.0; DOF]);

    /// Checks and wraps joint angles. O(1).
    pub fn new(q: [f64; DOF]) -> Result<Self> {
        for (i, v) in q.iter().enumerate() {
            if !v.is_finite() || v.abs() > MAX_ABS_ANGLE {
                return Err(Error::InvalidConfig {
                    what: format!(
                        "q{} = {v} (must be finite with |q| <= {MAX_ABS_ANGLE})",
                        i + 1
                    ),
                });
            }
        }
        Ok(Self(q))
    }

    /// The angles.
    #[must_use]
    pub fn as_array(&self) -> &[f64; DOF] {
        &self.0
    }

    /// Angle of joint `i` (0-based).
    #[must_use]
    pub fn get(&self, i: usize) -> f64 {
        self.0[i]
    }

    /// The straight joint-space interpolation `(1 - s) self + s other`; `s` is clamped to
    /// `[0, 1]` (NaN counts as 0), so the result is always a valid configuration. O(1).
    #[must_use]
    pub fn lerp(&self, other: &Self, s: f64) -> Self {
        let s = if s.is_nan() { 0.0 } else { s.clamp(0.0, 1.0) };
        let mut q = [0.0; DOF];
        for (i, v) in q.iter_mut().enumerate() {
            *v = (1.0 - s) * self.0[i] + s * other.0[i];
        }
        Self(q)
    }

    /// Euclidean joint-space distance. O(1).
    #[must_use]
    pub fn distance(&self, other: &Self) -> f64 {
        self.0
            .iter()
            .zip(&other.0)
            .map(|(a, b)| (a - b) * (a - b))
            .sum::<f64>()
            .sqrt()
    }

    /// Largest single-joint difference (the infinity norm). O(1).
    #[must_use]
    pub fn max_abs_diff(&self, other: &Self) -> f64 {
        self.0
            .iter()
            .zip(&other.0)
            .map(|(a, b)| (a - b).abs())
            .fold(0.0, f64::max)
    }
}

impl TryFrom<[f64; DOF]> for Config {
    type Error = Error;
    fn try_from(q: [f64; DOF]) -> Result<Self> {
        Self::new(q)
    }
}

impl From<Config> for [f64; DOF] {
    fn from(c: Config) -> Self {
        c.0
    }
}

/// Joint limits, lower and upper per joint (radians).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    lower: [f64; DOF],
    upper: [f64; DOF],
}

/// The Barrett WAM 7-DOF mechanical joint limits: Barrett Technology, *WAM Arm User's Manual*,
/// document D1001 version AH.00 (2008), Table 6 "Joint Limits".
pub const WAM_LOWER: [f64; DOF] = [-2.6, -2.0, -2.8, -0.9, -4.76, -1.6, -3.0];
/// Upper limits; see [`WAM_LOWER`].
pub const WAM_UPPER: [f64; DOF] = [2.6, 2.0, 2.8, 3.1, 1.24, 1.6, 3.0];

impl JointLimits {
    /// The WAM's limits ([`WAM_LOWER`], [`WAM_UPPER`]).
    #[must_use]
    pub fn wam() -> Self {
        Self {
            lower: WAM_LOWER,
            upper: WAM_UPPER,
        }
    }

    /// Custom limits: finite, `lower[i] < upper[i]`, within `MAX_ABS_ANGLE`.
    pub fn new(lower: [f64; DOF], upper: [f64; DOF]) -> Result<Self> {
        for i in 0..DOF {
            let (l, u) = (lower[i], upper[i]);
            if !(l.is_finite()
                && u.is_finite()
                && l < u
                && l.abs() <= MAX_ABS_ANGLE
                && u.abs() <= MAX_ABS_ANGLE)
            {
                return Err(Error::param(
                    "limits",
                    format!("joint {}: need finite lower < upper, got [{l}, {u}]", i + 1),
                ));
            }
        }
        Ok(Self { lower, upper })
    }

    /// Lower limits.
    #[must_use]
    pub fn lower(&self) -> &[f64; DOF] {
        &self.lower
    }

    /// Upper limits.
    #[must_use]
    pub fn upper(&self) -> &[f64; DOF] {
        &self.upper
    }

    /// Whether every joint is within its limits (inclusive). O(1).
    #[must_use]
    pub fn contains(&self, q: &Config) -> bool {
        q.0.iter()
            .enumerate()
            .all(|(i, v)| *v >= self.lower[i] && *v <= self.upper[i])
    }

    /// The first joint outside its limits, as `(0-based joint, angle)`.
    #[must_use]
    pub fn violation(&self, q: &Config) -> Option<(usize, f64)> {
        q.0.iter()
            .enumerate()
            .find(|(i, v)| **v < self.lower[*i] || **v > self.upper[*i])
            .map(|(i, v)| (i, *v))
    }

    /// The configuration clamped joint by joint into the limits. O(1).
    #[must_use]
    pub fn clamp(&self, q: &Config) -> Config {
        let mut out = q.0;
        for (i, v) in out.iter_mut().enumerate() {
            *v = v.clamp(self.lower[i], self.upper[i]);
        }
        Config(out)
    }

    /// A configuration drawn uniformly from the limit box. O(1).
    pub fn sample<R: Rng + ?Sized>(&self, rng: &mut R) -> Config {
        let mut q = [0.0; DOF];
        for (i, v) in q.iter_mut().enumerate() {
            *v = rng.random_range(self.lower[i]..=self.upper[i]);
        }
        Config(q)
    }
}

impl Default for JointLimits {
    fn default() -> Self {
        Self::wam()
    }
}

/// Builds a configuration from angles already known to be valid (crate-internal arithmetic on
/// valid configurations, e.g. IK steps clamped into the limits).
pub(crate) fn from_clamped(q: [f64; DOF], limits: &JointLimits) -> Config {
    let mut out = q;
    for (i, v) in out.iter_mut().enumerate() {
        *v = if v.is_nan() {
            0.5 * (limits.lower[i] + limits.upper[i])
        } else {
            v.clamp(limits.lower[i], limits.upper[i])
        };
    }
    Config(out)
}
