//! Inverse kinematics by damped least squares on the geometric Jacobian, within the joint
//! limits. Used to place start and goal configurations of generated scenes; a building block
//! for simulated demonstrators.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use crate::arm::Arm;
use crate::config::{Config, DOF, from_clamped};
use crate::error::{Error, Result};

/// What the end-effector orientation must satisfy.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum IkOrientation {
    /// Position only.
    Free,
    /// A unit axis of the end-effector frame (`local`, e.g. `z` = the approach direction)
    /// must point along a unit world direction (`world`); rotation about it is free.
    Axis {
        /// Axis in end-effector coordinates.
        local: Vector3<f64>,
        /// Required direction in world coordinates.
        world: Vector3<f64>,
    },
    /// The full end-effector rotation.
    Full(Matrix3<f64>),
}

/// An end-effector goal: the frame-7 origin and an orientation requirement.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkGoal {
    /// Position (metres, world frame).
    pub position: Vector3<f64>,
    /// Orientation requirement.
    pub orientation: IkOrientation,
}

/// IK parameters.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct IkParams {
    /// Iterations before giving up.
    pub max_iterations: usize,
    /// Position tolerance (metres).
    pub position_tolerance: f64,
    /// Orientation tolerance (radians, of the rotation error vector).
    pub orientation_tolerance: f64,
    /// Damping `lambda` of `dq = J^T (J J^T + lambda^2 I)^-1 e`.
    pub damping: f64,
    /// Largest joint step per iteration (radians, Euclidean norm).
    pub max_step: f64,
}

impl Default for IkParams {
    fn default() -> Self {
        Self {
            max_iterations: 200,
            position_tolerance: 1e-4,
            orientation_tolerance: 1e-3,
            damping: 0.05,
            max_step: 0.3,
        }
    }
}

/// [`IkParams`] that passed [`IkParams::validate`].
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct ValidIkParams(IkParams);

impl ValidIkParams {
    /// The parameters.
    #[must_use]
    pub fn get(&self) -> &IkParams {
        &self.0
    }
}

impl IkParams {
    /// Checks the ranges: at least one iteration, positive finite tolerances, damping and step.
    pub fn validate(self) -> Result<ValidIkParams> {
        if self.max_iterations == 0 {
            return Err(Error::param("max_iterations", "must be >= 1"));
        }
        for (name, v) in [
            ("position_tolerance", self.position_tolerance),
            ("orientation_tolerance", self.orientation_tolerance),
            ("damping", self.damping),
            ("max_step", self.max_step),
        ] {
            if !(v.is_finite() && v > 0.0) {
                return Err(Error::param(
                    name,
                    format!("{v} must be positive and finite"),
                ));
            }
        }
        Ok(ValidIkParams(self))
    }
}

/// Orientation error as a rotation vector (world frame; direction = axis, length = angle),
/// 0 for [`IkOrientation::Free`]. Angle-scaled rather than sine-scaled so that goals far
/// from the current orientation (up to pi) still pull at full strength.
fn orientation_error(r: &Matrix3<f64>, want: &IkOrientation) -> Vector3<f64> {
    match want {
        IkOrientation::Free => Vector3::zeros(),
        IkOrientation::Axis { local, world } => {
            let a = r * local;
            rotation_between(&a, world)
        }
        IkOrientation::Full(rd) => rotation_log(&(rd * r.transpose())),
    }
}

/// The rotation vector turning unit vector `a` onto unit vector `b` about `a x b`.
fn rotation_between(a: &Vector3<f64>, b: &Vector3<f64>) -> Vector3<f64> {
    let c = a.cross(b);
    let sin = c.norm();
    let angle = sin.atan2(a.dot(b));
    if sin > 1e-12 {
        c * (angle / sin)
    } else if a.dot(b) > 0.0 {
        Vector3::zeros()
    } else {
        // Opposite: any axis perpendicular to a.
        let helper = if a.x.abs() < 0.9 {
            Vector3::x()
        } else {
            Vector3::y()
        };
        a.cross(&helper).normalize() * std::f64::consts::PI
    }
}

/// The rotation vector of a rotation matrix (its logarithm), angle in `[0, pi]`.
fn rotation_log(m: &Matrix3<f64>) -> Vector3<f64> {
    let v = 0.5
        * Vector3::new(
            m[(2, 1)] - m[(1, 2)],
            m[(0, 2)] - m[(2, 0)],
            m[(1, 0)] - m[(0, 1)],
        );
    let sin = v.norm();
    let cos = 0.5 * (m.trace() - 1.0);
    let angle = sin.atan2(cos);
    if sin > 1e-9 {
        v * (angle / sin)
    } else if cos > 0.0 {
        v
    } else {
        // Near pi: the axis is the column of (m + I) / 2 with the largest norm.
        let b = (m + Matrix3::identity()) * 0.5;
        let k = (0..3)
            .max_by(|&i, &j| b.column(i).norm().total_cmp(&b.column(j).norm()))
            .unwrap_or(0);
        b.column(k).normalize() * angle
    }
}

/// Solves for a configuration reaching `goal`, starting from `seed`, staying within the
/// arm's joint limits (steps are clamped into them). Returns `None` when the tolerances are
/// not met within `max_iterations` (unreachable goal, a joint limit in the way, or a poor
/// seed: retry from another seed). Does not check collisions. A goal with non-finite values
/// gives `None`. O(iterations), no allocation.
#[must_use]
pub fn solve(arm: &Arm, seed: &Config, goal: &IkGoal, params: &ValidIkParams) -> Option<Config> {
    let params = params.get();
    let limits = arm.limits();
    let mut q = limits.clamp(seed);
    let lambda2 = params.damping * params.damping;
    let with_orientation = !matches!(goal.orientation, IkOrientation::Free);
    for _ in 0..params.max_iterations {
        let frames = arm.frames(&q);
        let ee = frames.end_effector();
        let ep = goal.position - ee.origin;
        let eo = orientation_error(&ee.rotation, &goal.orientation);
        if !(ep.iter().chain(eo.iter()).all(|v| v.is_finite())) {
            return None;
        }
        if ep.norm() < params.position_tolerance && eo.norm() < params.orientation_tolerance {
            return Some(q);
        }
        let j = frames.jacobian();
        let dq: SVector<f64, DOF> = if with_orientation {
            let e = SVector::<f64, 6>::from_iterator(ep.iter().chain(eo.iter()).copied());
            let a = j * j.transpose() + SMatrix::<f64, 6, 6>::identity() * lambda2;
            let x = a.cholesky()?.solve(&e);
            j.transpose() * x
        } else {
            let jp = j.fixed_rows::<3>(0).into_owned();
            let a = jp * jp.transpose() + Matrix3::identity() * lambda2;
            let x = a.cholesky()?.solve(&ep);
            jp.transpose() * x
        };
        let norm = dq.norm();
        let scale = if norm > params.max_step {
            params.max_step / norm
        } else {
            1.0
        };
        let mut next = *q.as_array();
        for (i, v) in next.iter_mut().enumerate() {
            *v += scale * dq[i];
        }
        q = from_clamped(next, limits);
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Rotation3;
    use proptest::prelude::*;

    proptest! {
        #![proptest_config(ProptestConfig {
            rng_seed: proptest::test_runner::RngSeed::Fixed(0x494b_3031),
            ..ProptestConfig::default()
        })]

        /// `rotation_log` inverts the exponential map for every angle up to pi, including
        /// within 1e-7 of pi (the symmetric-part branch).
        #[test]
        fn log_inverts_exp(
            axis in proptest::array::uniform3(-1.0f64..1.0),
            angle in prop_oneof![0.0f64..3.1, (std::f64::consts::PI - 1e-7)..std::f64::consts::PI],
        ) {
            let a = Vector3::from(axis);
            prop_assume!(a.norm() > 0.1);
            let v = a.normalize() * angle;
            let m = *Rotation3::new(v).matrix();
            let back = *Rotation3::new(rotation_log(&m)).matrix();
            prop_assert!((back - m).norm() < 1e-6, "angle {}", angle);
            prop_assert!((rotation_log(&m).norm() - angle).abs() < 1e-6);
        }

        /// `rotation_between` turns `a` onto `b`, for opposite vectors too.
        #[test]
        fn rotation_between_aligns(a in proptest::array::uniform3(-1.0f64..1.0), b in proptest::array::uniform3(-1.0f64..1.0), flip in proptest::bool::ANY) {
            let a = Vector3::from(a);
            let b = if flip { -a } else { Vector3::from(b) };
            prop_assume!(a.norm() > 0.1 && b.norm() > 0.1);
            let (a, b) = (a.normalize(), b.normalize());
            let turned = Rotation3::new(rotation_between(&a, &b)) * a;
            prop_assert!((turned - b).norm() < 1e-9);
        }
    }
}
