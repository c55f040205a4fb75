//! The simulated users: each one's style parameters, and the four default users.

use serde::{Deserialize, Serialize};

use crate::config::DOF;
use crate::error::{Error, Result};

/// How one simulated user demonstrates: the style terms of the demonstrator's cost and its
/// timing. The task terms (clearance hinge, required side, tilt, smoothness) are shared; these
/// parameters make users differ the way people do (preferred distance from obstacles, speed,
/// elbow height, a comfortable posture, where they line up for the approach, how high they
/// arc, how carefully they hold the can, a small tremor). All lengths in metres, angles in
/// radians, times in seconds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct UserStyle {
    /// A short name (free text).
    pub name: String,
    /// Whether the user had used the robot before (the thesis: half the users had).
    pub experienced: bool,
    /// Preferred clearance from obstacle boxes: the width of the obstacle cost's hinge
    /// (`[0.02, 0.2]`).
    pub clearance: f64,
    /// Peak joint-space speed of the transit (Euclidean norm of the joint velocity, rad/s,
    /// `[0.1, 3]`): sets the duration.
    pub speed: f64,
    /// Preferred height of the elbow (frame 3 origin) above the shoulder (`[-0.3, 0.6]`).
    pub elbow_height: f64,
    /// Weight of the elbow-height preference (`>= 0`).
    pub elbow_weight: f64,
    /// A comfortable posture the user drifts towards in the redundant directions.
    pub posture: [f64; DOF],
    /// Weight of the posture preference (`>= 0`).
    pub posture_weight: f64,
    /// Approach tasks: how far beyond the goal, along the required side, the user lines the
    /// hand up before moving in (the via point, `[0.03, 0.25]`).
    pub via_standoff: f64,
    /// Approach tasks: the via point's height above the goal (`[0, 0.15]`).
    pub via_height: f64,
    /// Approach tasks: the share of the duration spent moving in from the via point
    /// (`[0.1, 0.4]`).
    pub approach_phase: f64,
    /// Height of the end effector's arc above the straight start-goal line mid-motion
    /// (`[0, 0.2]`).
    pub lift: f64,
    /// Can-Moving: the tilt the user tolerates before taking extra care (`[0.01, 0.15]`).
    pub tilt_tolerance: f64,
    /// Tremor amplitude per joint (`[0, 0.01]`).
    pub tremor: f64,
    /// Tremor centre frequency (Hz, `[0.5, 4]`, below the sampling rate's Nyquist limit).
    pub tremor_hz: f64,
}

impl UserStyle {
    /// Checks every range documented on the fields.
    pub fn validate(&self) -> Result<()> {
        let ranges: [(&'static str, f64, f64, f64); 13] = [
            ("clearance", self.clearance, 0.02, 0.2),
            ("speed", self.speed, 0.1, 3.0),
            ("elbow_height", self.elbow_height, -0.3, 0.6),
            ("elbow_weight", self.elbow_weight, 0.0, 1e3),
            ("posture_weight", self.posture_weight, 0.0, 1e3),
            ("via_standoff", self.via_standoff, 0.03, 0.25),
            ("via_height", self.via_height, 0.0, 0.15),
            ("approach_phase", self.approach_phase, 0.1, 0.4),
            ("lift", self.lift, 0.0, 0.2),
            ("tilt_tolerance", self.tilt_tolerance, 0.01, 0.15),
            ("tremor", self.tremor, 0.0, 0.01),
            ("tremor_hz", self.tremor_hz, 0.5, 4.0),
            (
                "posture",
                self.posture.iter().fold(0.0, |m, v| v.abs().max(m)),
                0.0,
                4.0,
            ),
        ];
        for (name, v, lo, hi) in ranges {
            if !(v.is_finite() && (lo..=hi).contains(&v)) {
                return Err(Error::param(
                    name,
                    format!("user {:?}: {v} outside [{lo}, {hi}]", self.name),
                ));
            }
        }
        Ok(())
    }
}

/// The four default users (two novices, two experienced, as in the thesis; lengths in metres,
/// speeds in rad/s, angles in radians):
///
/// | # | name | experienced | clearance | speed | elbow height (weight) | posture `q3` (weight) | via standoff / height | approach phase | lift | tilt tolerance | tremor (Hz) |
/// |---|------|-------------|-----------|-------|-----------------------|-----------------------|-----------------------|----------------|------|----------------|-------------|
/// | 0 | `cautious-novice`   | no  | 0.09 | 1.0 | 0.30 (2) | 0 (0.05)     | 0.15 / 0.06 | 0.25 | 0.10 | 0.03 | 0.004 (2.0) |
/// | 1 | `direct-expert`     | yes | 0.05 | 1.6 | 0.20 (1) | none (0.02)  | 0.07 / 0.02 | 0.15 | 0.03 | 0.08 | 0.001 (3.0) |
/// | 2 | `low-elbow-novice`  | no  | 0.07 | 1.2 | 0.05 (4) | 0 (0.05)     | 0.11 / 0.00 | 0.20 | 0.06 | 0.05 | 0.006 (1.5) |
/// | 3 | `high-elbow-expert` | yes | 0.06 | 1.4 | 0.40 (4) | 0.5 (0.1)    | 0.10 / 0.04 | 0.18 | 0.05 | 0.04 | 0.002 (2.5) |
///
/// The rest posture is `[0, 0.6, q3, 1.5, 0, 0.4, 0]` (arm forward over the table, elbow
/// bent, wrist slightly flexed) with the `q3` (upper-arm roll) of the table; user 1's is the
/// zero configuration with a weak weight, i.e. practically no preference.
#[must_use]
pub fn default_users() -> Vec<UserStyle> {
    let rest = |q3: f64| [0.0, 0.6, q3, 1.5, 0.0, 0.4, 0.0];
    vec![
        UserStyle {
            name: "cautious-novice".into(),
            experienced: false,
            clearance: 0.09,
            speed: 1.0,
            elbow_height: 0.30,
            elbow_weight: 2.0,
            posture: rest(0.0),
            posture_weight: 0.05,
            via_standoff: 0.15,
            via_height: 0.06,
            approach_phase: 0.25,
            lift: 0.10,
            tilt_tolerance: 0.03,
            tremor: 0.004,
            tremor_hz: 2.0,
        },
        UserStyle {
            name: "direct-expert".into(),
            experienced: true,
            clearance: 0.05,
            speed: 1.6,
            elbow_height: 0.20,
            elbow_weight: 1.0,
            posture: [0.0; DOF],
            posture_weight: 0.02,
            via_standoff: 0.07,
            via_height: 0.02,
            approach_phase: 0.15,
            lift: 0.03,
            tilt_tolerance: 0.08,
            tremor: 0.001,
            tremor_hz: 3.0,
        },
        UserStyle {
            name: "low-elbow-novice".into(),
            experienced: false,
            clearance: 0.07,
            speed: 1.2,
            elbow_height: 0.05,
            elbow_weight: 4.0,
            posture: rest(0.0),
            posture_weight: 0.05,
            via_standoff: 0.11,
            via_height: 0.0,
            approach_phase: 0.2,
            lift: 0.06,
            tilt_tolerance: 0.05,
            tremor: 0.006,
            tremor_hz: 1.5,
        },
        UserStyle {
            name: "high-elbow-expert".into(),
            experienced: true,
            clearance: 0.06,
            speed: 1.4,
            elbow_height: 0.40,
            elbow_weight: 4.0,
            posture: rest(0.5),
            posture_weight: 0.1,
            via_standoff: 0.10,
            via_height: 0.04,
            approach_phase: 0.18,
            lift: 0.05,
            tilt_tolerance: 0.04,
            tremor: 0.002,
            tremor_hz: 2.5,
        },
    ]
}
