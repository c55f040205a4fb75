//! Forward kinematics at hand-derived poses, the Jacobian against finite differences, the
//! roll/pitch/yaw and tilt measures, and the arm-motion bound.

mod common;

use std::f64::consts::FRAC_PI_2;

use common::{config_in_limits, q};
use domains_wam::kinematics::{forward, roll_pitch_yaw, rotation_from_rpy, tilt_deviation};
use domains_wam::{Arm, Config};
use nalgebra::{Matrix3, Vector3};
use proptest::prelude::*;

fn close(a: &Vector3<f64>, b: &Vector3<f64>, tol: f64) -> bool {
    (a - b).norm() < tol
}

/// Zero configuration. Each DH step is `Rz(q) Tz(d) Tx(a) Rx(alpha)`; with q = 0 only the
/// twists rotate:
/// - frame 1: `Rx(-pi/2)`, origin 0; frame 2: `Rx(-pi/2) Rx(pi/2) = I`, origin 0 (z2 = up).
/// - frame 3: move `d3 = 0.55` along z2 (up), then `a3 = 0.045` along x3 = x2 = +x:
///   origin (0.045, 0, 0.55); rotation `Rx(-pi/2)`.
/// - frame 4: `a4 = -0.045` along x4 = +x: origin (0, 0, 0.55); rotation
///   `Rx(-pi/2) Rx(pi/2) = I`.
/// - frame 5: `d5 = 0.3` along z4 = up: origin (0, 0, 0.85); frame 6: origin (0, 0, 0.85),
///   rotation I.
/// - frame 7: `d7 = 0.06` along z6 = up: origin (0, 0, 0.91), rotation I.
///
/// So the arm stands straight up and the end effector is at (0, 0, 0.55 + 0.3 + 0.06).
#[test]
fn zero_configuration_stands_straight_up() {
    let f = forward(&Config::ZERO);
    let expected = [
        (0, Vector3::new(0.0, 0.0, 0.0)),
        (2, Vector3::new(0.0, 0.0, 0.0)),
        (3, Vector3::new(0.045, 0.0, 0.55)),
        (4, Vector3::new(0.0, 0.0, 0.55)),
        (5, Vector3::new(0.0, 0.0, 0.85)),
        (6, Vector3::new(0.0, 0.0, 0.85)),
        (7, Vector3::new(0.0, 0.0, 0.91)),
    ];
    for (i, o) in expected {
        assert!(
            close(&f.frame(i).origin, &o, 1e-12),
            "frame {i}: {}",
            f.frame(i).origin
        );
    }
    assert!((f.end_effector().rotation - Matrix3::identity()).norm() < 1e-12);
}

/// q2 = pi/2 (shoulder pitch). Frame 1 is `Rx(-pi/2)`, so joint 2 turns about z1 = +y.
/// Frame 2 = `Rx(-pi/2) Rz(pi/2) Rx(pi/2)`; its z axis is `Rx(-pi/2) Rz(pi/2) (0, -1, 0)
/// = Rx(-pi/2) (1, 0, 0) = (1, 0, 0)`. Joints 3-7 are zero, so, as in the zero configuration,
/// the rest of the chain ends 0.91 along z2 from the shoulder: the end effector is at
/// (0.91, 0, 0), pointing along +x.
#[test]
fn shoulder_pitch_quarter_turn_points_forward() {
    let f = forward(&q([0.0, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(close(
        &f.end_effector().origin,
        &Vector3::new(0.91, 0.0, 0.0),
        1e-12
    ));
    assert!(close(&f.end_effector().z_axis(), &Vector3::x(), 1e-12));
    // Adding q1 = pi/2 (about the vertical) swings it to +y.
    let f = forward(&q([FRAC_PI_2, FRAC_PI_2, 0.0, 0.0, 0.0, 0.0, 0.0]));
    assert!(close(
        &f.end_effector().origin,
        &Vector3::new(0.0, 0.91, 0.0),
        1e-12
    ));
}

/// q4 = pi/2 (elbow). Frame 3 as in the zero configuration: origin (0.045, 0, 0.55),
/// rotation `Rx(-pi/2)` (x3 = +x, y3 = -z, z3 = +y). Joint 4 turns about z3 = +y.
/// Frame 4 origin = o3 + R3 Rz(pi/2) (a4, 0, 0) = o3 + R3 (0, -0.045, 0) = o3 + 0.045 `z_world`
/// = (0.045, 0, 0.595). Frame 4 z axis = R3 Rz(pi/2) Rx(pi/2) `e_z` = R3 Rz(pi/2) (0, -1, 0)
/// = R3 (1, 0, 0) = (1, 0, 0). With q5 = q6 = q7 = 0 the wrist and flange continue straight
/// along z4 (0.3 + 0.06): the end effector is at (0.045 + 0.36, 0, 0.595) = (0.405, 0, 0.595).
#[test]
fn elbow_quarter_turn_points_the_forearm_forward() {
    let f = forward(&q([0.0, 0.0, 0.0, FRAC_PI_2, 0.0, 0.0, 0.0]));
    assert!(close(
        &f.frame(4).origin,
        &Vector3::new(0.045, 0.0, 0.595),
        1e-12
    ));
    assert!(close(
        &f.end_effector().origin,
        &Vector3::new(0.405, 0.0, 0.595),
        1e-12
    ));
    assert!(close(&f.end_effector().z_axis(), &Vector3::x(), 1e-12));
}

/// q6 = pi/2 (wrist pitch). Frame 5 at zero is `Rx(-pi/2)` (z5 = +y) at (0, 0, 0.85).
/// Frame 6 z = R5 Rz(pi/2) Rx(pi/2) `e_z` = R5 (1, 0, 0) = (1, 0, 0): the flange sits 0.06
/// along +x from the wrist, at (0.06, 0, 0.85). The rotation about +y by pi/2 is a pitch of
/// pi/2 in roll/pitch/yaw terms.
#[test]
fn wrist_pitch_quarter_turn() {
    let f = forward(&q([0.0, 0.0, 0.0, 0.0, 0.0, FRAC_PI_2, 0.0]));
    assert!(close(
        &f.end_effector().origin,
        &Vector3::new(0.06, 0.0, 0.85),
        1e-12
    ));
    let [_, pitch, _] = roll_pitch_yaw(&f.end_effector().rotation);
    assert!((pitch - FRAC_PI_2).abs() < 1e-6);
}

fn fk_position(c: &Config) -> Vector3<f64> {
    forward(c).end_effector().origin
}

fn shifted(c: &Config, i: usize, h: f64) -> Config {
    let mut a = *c.as_array();
    a[i] += h;
    q(a)
}

proptest! {
    #![proptest_config(common::cases(64))]

    /// Linear rows against central differences of the end-effector position; angular rows
    /// against the rotation's finite-difference derivative (`dR R^T` is `skew(omega)`).
    #[test]
    fn jacobian_matches_finite_differences(c in config_in_limits()) {
        let f = forward(&c);
        let j = f.jacobian();
        let h = 1e-6;
        let r = f.end_effector().rotation;
        for i in 0..7 {
            let (plus, minus) = (shifted(&c, i, h), shifted(&c, i, -h));
            let dp = (fk_position(&plus) - fk_position(&minus)) / (2.0 * h);
            let dr = (forward(&plus).end_effector().rotation
                - forward(&minus).end_effector().rotation)
                / (2.0 * h);
            let s = dr * r.transpose();
            let w = Vector3::new(s[(2, 1)], s[(0, 2)], s[(1, 0)]);
            for k in 0..3 {
                prop_assert!((j[(k, i)] - dp[k]).abs() < 1e-6, "v joint {i} row {k}");
                prop_assert!((j[(k + 3, i)] - w[k]).abs() < 1e-6, "w joint {i} row {k}");
            }
        }
    }

    /// The Jacobian of the hand capsule's tip (a point fixed in frame 7).
    #[test]
    fn point_jacobian_matches_finite_differences(c in config_in_limits()) {
        let local = Vector3::new(0.01, -0.02, 0.16);
        let tip = |c: &Config| forward(c).end_effector().transform_point(&local);
        let f = forward(&c);
        let j = f.point_jacobian(7, &tip(&c));
        let h = 1e-6;
        for i in 0..7 {
            let d = (tip(&shifted(&c, i, h)) - tip(&shifted(&c, i, -h))) / (2.0 * h);
            for k in 0..3 {
                prop_assert!((j[(k, i)] - d[k]).abs() < 1e-6);
            }
        }
        // A point of frame 3 does not move with joints 4-7.
        let jp = f.point_jacobian(3, &f.frame(3).origin);
        for i in 3..7 {
            prop_assert!(jp.column(i).norm() == 0.0);
        }
    }

    /// roll_pitch_yaw inverts rotation_from_rpy away from gimbal lock.
    #[test]
    fn rpy_round_trip(r in -3.1f64..3.1, p in -1.5f64..1.5, y in -3.1f64..3.1) {
        let m = rotation_from_rpy(r, p, y);
        let [r2, p2, y2] = roll_pitch_yaw(&m);
        prop_assert!((r - r2).abs() < 1e-9 && (p - p2).abs() < 1e-9 && (y - y2).abs() < 1e-9);
    }

    /// Turning about the world vertical is no tilt; tilting about world x by `a` is a roll
    /// deviation of |a|, about world y a pitch deviation of |a|.
    #[test]
    fn tilt_deviation_separates_yaw_from_tilt(
        c in config_in_limits(), yaw in -3.0f64..3.0, a in -1.2f64..1.2,
    ) {
        let start = forward(&c).end_effector().rotation;
        let [r0, p0] = tilt_deviation(&start, &(rotation_from_rpy(0.0, 0.0, yaw) * start));
        prop_assert!(r0 < 1e-9 && p0 < 1e-9);
        let [r1, p1] = tilt_deviation(&start, &(rotation_from_rpy(a, 0.0, 0.0) * start));
        prop_assert!((r1 - a.abs()).abs() < 1e-9 && p1 < 1e-9);
        let [r2, p2] = tilt_deviation(&start, &(rotation_from_rpy(0.0, a, 0.0) * start));
        prop_assert!(r2 < 1e-9 && (p2 - a.abs()).abs() < 1e-9);
    }

    /// No capsule end moves farther than `motion_bound` along the joint-space segment.
    #[test]
    fn motion_bound_bounds_capsule_motion(a in config_in_limits(), b in config_in_limits()) {
        let arm = Arm::wam();
        let bound = arm.motion_bound(&a, &b);
        let p0 = arm.pose(&a);
        for k in 1..=20 {
            let p = arm.pose(&a.lerp(&b, f64::from(k) / 20.0));
            for (c0, c) in p0.capsules().iter().zip(p.capsules()) {
                prop_assert!((c.segment.a - c0.segment.a).norm() <= bound + 1e-12);
                prop_assert!((c.segment.b - c0.segment.b).norm() <= bound + 1e-12);
            }
        }
    }
}

/// The bound's constants are chain lengths: joint 1's axis passes through the shoulder, from
/// which the hand tip is at most |(0.045, 0.55)| + 0.045 + 0.3 + 0.06 + 0.16 away; joints 6
/// and 7 pass through the wrist centre (frames 5 and 6 share their origin), 0.06 + 0.16 from
/// the tip; joint 5's through frame 4's origin, 0.3 + 0.06 + 0.16 away. (The bound does not
/// use that joint 7's axis runs along the hand.)
#[test]
fn lipschitz_constants() {
    let arm = Arm::wam();
    let l = arm.lipschitz();
    let upper = 0.55f64.hypot(0.045);
    assert!((l[0] - (upper + 0.045 + 0.3 + 0.06 + 0.16)).abs() < 1e-12);
    assert!((l[1] - l[0]).abs() < 1e-12 && (l[2] - l[0]).abs() < 1e-12);
    assert!((l[3] - 0.565).abs() < 1e-12);
    assert!((l[4] - 0.52).abs() < 1e-12);
    assert!((l[5] - 0.22).abs() < 1e-12);
    assert!((l[6] - 0.22).abs() < 1e-12);
}

#[test]
fn configs_reject_non_finite_angles() {
    assert!(Config::new([0.0, f64::NAN, 0.0, 0.0, 0.0, 0.0, 0.0]).is_err());
    assert!(Config::new([0.0, 0.0, f64::INFINITY, 0.0, 0.0, 0.0, 0.0]).is_err());
    assert!(Config::new([0.0, 0.0, 0.0, 2e3, 0.0, 0.0, 0.0]).is_err());
    let a = q([1.0; 7]);
    assert_eq!(a.lerp(&Config::ZERO, f64::NAN), a);
    assert_eq!(a.lerp(&Config::ZERO, 7.0), Config::ZERO);
}
