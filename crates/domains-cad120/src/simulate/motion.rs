//! The human-motion model: minimum-jerk point-to-point movements (Flash and Hogan 1985) with a
//! via-point lift, a per-subject asymmetric velocity profile, Fitts-law durations, and the
//! task-specific overlays (pouring tilt, jar twisting, scrubbing strokes, door arcs).
//!
//! Deliberately *not* a linear-quadratic controller: the evaluated model must not be the one
//! that generated the data.

use std::f64::consts::PI;

/// 3-vector helpers on arrays (the simulator's geometry is all 3-D points).
pub(crate) fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}
pub(crate) fn sub(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}
pub(crate) fn scale(a: [f64; 3], s: f64) -> [f64; 3] {
    [a[0] * s, a[1] * s, a[2] * s]
}
pub(crate) fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// Minimum-jerk position profile `10 t^3 - 15 t^4 + 6 t^5` (zero velocity and acceleration at
/// both ends).
#[must_use]
pub fn min_jerk(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    t * t * t * (10.0 + t * (-15.0 + 6.0 * t))
}

/// A smooth bump `16 t^2 (1 - t)^2`: 0 with zero velocity at both ends, 1 at `t = 1/2`; the
/// via-point lift of a reach.
#[must_use]
pub fn bump(t: f64) -> f64 {
    let t = t.clamp(0.0, 1.0);
    16.0 * t * t * (1.0 - t) * (1.0 - t)
}

/// Monotone time warp `t - k sin(pi t) / pi` (`|k| < 1`): `k > 0` moves the velocity peak later,
/// as in slower, more careful approaches; ends are fixed.
#[must_use]
pub fn warp(t: f64, k: f64) -> f64 {
    t - k * (PI * t).sin() / PI
}

/// Fitts-law movement time (seconds) for a distance in millimetres: `a + b log2(1 + d / w)`,
/// scaled by the subject's speed factor.
#[must_use]
pub fn fitts_seconds(distance_mm: f64, speed: f64) -> f64 {
    (0.25 + 0.17 * (1.0 + distance_mm / 30.0).log2()).max(0.35) * speed
}

/// A point-to-point reach from `p0` to `p1` over `n` frames (positions for frames `1..=n`, the
/// start excluded so that consecutive movements join), lifted by `lift` mm along `up` at
/// mid-course and time-warped by `skew`.
#[must_use]
pub fn reach(p0: [f64; 3], p1: [f64; 3], n: usize, lift: f64, skew: f64) -> Vec<[f64; 3]> {
    let d = sub(p1, p0);
    (1..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let s = min_jerk(warp(t, skew));
            let mut p = add(p0, scale(d, s));
            p[1] += lift * bump(t);
            p
        })
        .collect()
}

/// Reach to `p1` in the first `move_frac` of `n` frames, then hold there with a slow sway of
/// amplitude `sway` mm (eating, drinking: the hand dwells at the mouth).
#[must_use]
pub fn reach_and_dwell(
    p0: [f64; 3],
    p1: [f64; 3],
    n: usize,
    move_frac: f64,
    lift: f64,
    skew: f64,
    sway: f64,
) -> Vec<[f64; 3]> {
    let m = ((n as f64 * move_frac).round() as usize).clamp(1, n);
    let mut out = reach(p0, p1, m, lift, skew);
    let rest = n - m;
    for i in 1..=rest {
        let t = i as f64 / rest as f64;
        let w = bump(t) * sway;
        out.push(add(
            p1,
            [
                w * (2.0 * PI * t).sin(),
                w * 0.5 * (4.0 * PI * t).sin(),
                0.0,
            ],
        ));
    }
    out
}

/// Pouring: from above the container, tilt out sideways and down (a bump along `side`), with a
/// small shaking oscillation, ending `drift` from the start.
#[must_use]
pub fn pour(p0: [f64; 3], n: usize, side: f64, shake_hz: f64, fps: f64) -> Vec<[f64; 3]> {
    (1..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let b = bump(t);
            let osc = 8.0 * b * (2.0 * PI * shake_hz * i as f64 / fps).sin();
            [
                p0[0] + side * 70.0 * b,
                p0[1] - 50.0 * b + osc,
                p0[2] + 15.0 * min_jerk(t),
            ]
        })
        .collect()
}

/// Twisting a lid: `turns` small circles in the horizontal plane, then a lift of `lift` mm
/// (opening) or a press of `-lift` (closing).
#[must_use]
pub fn twist(p0: [f64; 3], n: usize, turns: f64, lift: f64) -> Vec<[f64; 3]> {
    (1..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let r = 14.0 * bump(t).sqrt();
            let a = 2.0 * PI * turns * min_jerk(t);
            [
                p0[0] + r * a.sin(),
                p0[1] + lift * min_jerk((t - 0.6) / 0.4),
                p0[2] + r * (1.0 - a.cos()),
            ]
        })
        .collect()
}

/// Scrubbing: back-and-forth strokes along x of amplitude `amp` mm with a slight circular
/// component, `strokes` cycles, starting and ending at `p0`.
#[must_use]
pub fn scrub(p0: [f64; 3], n: usize, strokes: f64, amp: f64) -> Vec<[f64; 3]> {
    (1..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let env = bump(t).sqrt();
            let a = 2.0 * PI * strokes * t;
            [
                p0[0] + amp * env * a.sin(),
                p0[1] + 0.25 * amp * env * (2.0 * a).sin(),
                p0[2] + 0.2 * amp * env * a.cos() - 0.2 * amp * env,
            ]
        })
        .collect()
}

/// A door arc: the handle at `p0` rotates about a vertical hinge at `hinge` by `angle` radians
/// with a minimum-jerk angle profile.
#[must_use]
pub fn door_arc(p0: [f64; 3], hinge: [f64; 3], n: usize, angle: f64) -> Vec<[f64; 3]> {
    let r = sub(p0, hinge);
    (1..=n)
        .map(|i| {
            let t = i as f64 / n as f64;
            let th = angle * min_jerk(t);
            let (s, c) = th.sin_cos();
            add(hinge, [c * r[0] - s * r[2], r[1], s * r[0] + c * r[2]])
        })
        .collect()
}

/// Physiological tremor: two sinusoids per axis in the 8–12 Hz band.
#[derive(Debug, Clone)]
pub(crate) struct Tremor {
    freq: [[f64; 2]; 3],
    phase: [[f64; 2]; 3],
    amp: f64,
}

impl Tremor {
    pub(crate) fn new(rng: &mut impl rand::Rng, amp: f64) -> Self {
        let mut freq = [[0.0; 2]; 3];
        let mut phase = [[0.0; 2]; 3];
        for k in 0..3 {
            for j in 0..2 {
                freq[k][j] = rng.random_range(8.0..12.0);
                phase[k][j] = rng.random_range(0.0..2.0 * PI);
            }
        }
        Self { freq, phase, amp }
    }

    pub(crate) fn at(&self, seconds: f64) -> [f64; 3] {
        let mut out = [0.0; 3];
        for (k, o) in out.iter_mut().enumerate() {
            *o = self.amp
                * 0.5
                * (0..2)
                    .map(|j| (2.0 * PI * self.freq[k][j] * seconds + self.phase[k][j]).sin())
                    .sum::<f64>();
        }
        out
    }
}
