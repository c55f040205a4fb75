//! Forward kinematics of the Barrett WAM 7-DOF (standard Denavit-Hartenberg), the geometric
//! Jacobian and the roll/pitch/yaw extraction used by the Can-Moving metric.
//!
//! Standard DH: the transform from frame `i-1` to frame `i` is
//! `Rz(theta_i) Tz(d_i) Tx(a_i) Rx(alpha_i)` with `theta_i = q_i`. Frame 0 is the world frame
//! (at the shoulder, z up); frame 7 is the end effector (the tool flange).

use nalgebra::{Matrix3, SMatrix, Vector3};

use crate::config::{Config, DOF};

/// One row of a standard DH table. `alpha` is stored by its cosine and sine so the WAM's
/// `±pi/2` twists are exact (`cos(pi/2)` is not zero in floating point).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhRow {
    /// Link length `a_i` (metres).
    pub a: f64,
    /// Link offset `d_i` (metres).
    pub d: f64,
    /// `cos(alpha_i)`.
    pub cos_alpha: f64,
    /// `sin(alpha_i)`.
    pub sin_alpha: f64,
}

const fn row(a: f64, d: f64, cos_alpha: f64, sin_alpha: f64) -> DhRow {
    DhRow {
        a,
        d,
        cos_alpha,
        sin_alpha,
    }
}

/// The WAM 7-DOF DH table (Barrett *WAM Arm User's Manual* D1001 AH.00, Table 5, "7-DOF WAM
/// frame parameters"; tool frame identity):
///
/// | i | a_i    | alpha_i | d_i  | theta_i |
/// |---|--------|---------|------|---------|
/// | 1 | 0      | -pi/2   | 0    | q1      |
/// | 2 | 0      | pi/2    | 0    | q2      |
/// | 3 | 0.045  | -pi/2   | 0.55 | q3      |
/// | 4 | -0.045 | pi/2    | 0    | q4      |
/// | 5 | 0      | -pi/2   | 0.3  | q5      |
/// | 6 | 0      | pi/2    | 0    | q6      |
/// | 7 | 0      | 0       | 0.06 | q7      |
pub const WAM_DH: [DhRow; DOF] = [
    row(0.0, 0.0, 0.0, -1.0),
    row(0.0, 0.0, 0.0, 1.0),
    row(0.045, 0.55, 0.0, -1.0),
    row(-0.045, 0.0, 0.0, 1.0),
    row(0.0, 0.3, 0.0, -1.0),
    row(0.0, 0.0, 0.0, 1.0),
    row(0.0, 0.06, 1.0, 0.0),
];

/// Number of frames: frame 0 (world/base) and one after each joint.
pub const NUM_FRAMES: usize = DOF + 1;

/// A rigid frame in world coordinates: `p_world = rotation * p_local + origin`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frame {
    /// Orientation; its columns are the frame's x, y, z axes in world coordinates.
    pub rotation: Matrix3<f64>,
    /// Origin in world coordinates (metres).
    pub origin: Vector3<f64>,
}

impl Frame {
    /// The world frame.
    pub const IDENTITY: Self = Self {
        rotation: Matrix3::new(1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0),
        origin: Vector3::new(0.0, 0.0, 0.0),
    };

    /// A point given in this frame, in world coordinates.
    #[must_use]
    #[inline]
    pub fn transform_point(&self, local: &Vector3<f64>) -> Vector3<f64> {
        self.rotation * local + self.origin
    }

    /// The frame's z axis (a joint's rotation axis for the next joint) in world coordinates.
    #[must_use]
    #[inline]
    pub fn z_axis(&self) -> Vector3<f64> {
        self.rotation.column(2).into_owned()
    }
}

/// All frames of one configuration: `frames[0]` is the world frame, `frames[i]` the frame after
/// joint `i`, `frames[7]` the end effector. 8 x 12 floats on the stack.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Frames(pub [Frame; NUM_FRAMES]);

impl Frames {
    /// Frame `i` (0 = world, 7 = end effector).
    #[must_use]
    #[inline]
    pub fn frame(&self, i: usize) -> &Frame {
        &self.0[i]
    }

    /// The end-effector frame (frame 7).
    #[must_use]
    #[inline]
    pub fn end_effector(&self) -> &Frame {
        &self.0[DOF]
    }

    /// Geometric Jacobian of the end effector (rows: linear velocity xyz, angular velocity
    /// xyz; columns: joints). Column `i` is `[z_{i} x (p_ee - o_{i}); z_{i}]` with `z_i`, `o_i`
    /// the axis and origin of frame `i` (joint `i+1` rotates about `z_i`). O(DOF), no
    /// allocation.
    #[must_use]
    pub fn jacobian(&self) -> SMatrix<f64, 6, DOF> {
        let p = self.end_effector().origin;
        let mut j = SMatrix::<f64, 6, DOF>::zeros();
        for i in 0..DOF {
            let f = &self.0[i];
            let z = f.z_axis();
            let v = z.cross(&(p - f.origin));
            for r in 0..3 {
                j[(r, i)] = v[r];
                j[(r + 3, i)] = z[r];
            }
        }
        j
    }

    /// Jacobian of the world position of a point rigidly attached to frame `frame` (given in
    /// world coordinates, `point`): column `i` is `z_i x (point - o_i)` for joints moving that
    /// frame (`i < frame`), zero for the others. For gradient-based trajectory optimizers.
    /// O(DOF).
    #[must_use]
    pub fn point_jacobian(&self, frame: usize, point: &Vector3<f64>) -> SMatrix<f64, 3, DOF> {
        let mut j = SMatrix::<f64, 3, DOF>::zeros();
        for i in 0..frame.min(DOF) {
            let f = &self.0[i];
            let v = f.z_axis().cross(&(point - f.origin));
            for r in 0..3 {
                j[(r, i)] = v[r];
            }
        }
        j
    }
}

/// Forward kinematics of all frames for `q` with the WAM table. O(DOF): 7 sine/cosine pairs
/// and 7 small matrix products; no allocation.
#[must_use]
pub fn forward(q: &Config) -> Frames {
    forward_with(&WAM_DH, q)
}

/// Forward kinematics with any 7-row standard DH table.
#[must_use]
pub fn forward_with(dh: &[DhRow; DOF], q: &Config) -> Frames {
    let mut frames = [Frame::IDENTITY; NUM_FRAMES];
    for i in 0..DOF {
        let r = &dh[i];
        let (st, ct) = q.get(i).sin_cos();
        let prev = &frames[i];
        let (x, y, z) = (
            prev.rotation.column(0).into_owned(),
            prev.rotation.column(1).into_owned(),
            prev.rotation.column(2).into_owned(),
        );
        // R_i = R_{i-1} Rz(theta) Rx(alpha), column by column: Rz mixes x and y, Rx then
        // mixes the new y with z. Cheaper than a general 3x3 product (the hot loop of
        // collision checking).
        let xr = x * ct + y * st;
        let yr = y * ct - x * st;
        let (ca, sa) = (r.cos_alpha, r.sin_alpha);
        let yn = yr * ca + z * sa;
        let zn = z * ca - yr * sa;
        // o_i = o_{i-1} + R_{i-1} (Rz(theta) (a, 0, 0) + (0, 0, d)) = o + a x_rotated + d z.
        let origin = prev.origin + xr * r.a + z * r.d;
        frames[i + 1] = Frame {
            rotation: Matrix3::from_columns(&[xr, yn, zn]),
            origin,
        };
    }
    Frames(frames)
}

/// Roll, pitch, yaw `[roll, pitch, yaw]` of a rotation in the Z-Y-X convention,
/// `R = Rz(yaw) Ry(pitch) Rx(roll)`: roll about world x, pitch about world y, yaw about world
/// z. Pitch is in `[-pi/2, pi/2]`; at `|pitch| = pi/2` (gimbal lock) roll is taken as 0 when
/// undetermined. Always finite for a finite matrix. O(1).
#[must_use]
pub fn roll_pitch_yaw(r: &Matrix3<f64>) -> [f64; 3] {
    let pitch = (-r[(2, 0)]).atan2(r[(2, 1)].hypot(r[(2, 2)]));
    let roll = r[(2, 1)].atan2(r[(2, 2)]);
    let yaw = r[(1, 0)].atan2(r[(0, 0)]);
    [roll, pitch, yaw]
}

/// The rotation `Rz(yaw) Ry(pitch) Rx(roll)` (inverse of [`roll_pitch_yaw`] away from gimbal
/// lock).
#[must_use]
pub fn rotation_from_rpy(roll: f64, pitch: f64, yaw: f64) -> Matrix3<f64> {
    let (sr, cr) = roll.sin_cos();
    let (sp, cp) = pitch.sin_cos();
    let (sy, cy) = yaw.sin_cos();
    let rz = Matrix3::new(cy, -sy, 0.0, sy, cy, 0.0, 0.0, 0.0, 1.0);
    let ry = Matrix3::new(cp, 0.0, sp, 0.0, 1.0, 0.0, -sp, 0.0, cp);
    let rx = Matrix3::new(1.0, 0.0, 0.0, 0.0, cr, -sr, 0.0, sr, cr);
    rz * ry * rx
}

/// Roll and pitch deviation `[roll, pitch]` (radians, absolute values) of orientation `r`
/// from orientation `start`, measured in the world frame: the roll and pitch of
/// `r * start^T` (the rotation carrying the start orientation to the current one). A pure
/// rotation about the world vertical — which cannot spill a carried can — gives zero for
/// both; any tilt of the carried object shows in roll or pitch. Measuring the relative
/// rotation (not differences of absolute Euler angles) keeps the measure away from gimbal
/// lock whatever the hand's orientation (the Can-Moving metric, thesis ch. 7). O(1).
#[must_use]
pub fn tilt_deviation(start: &Matrix3<f64>, r: &Matrix3<f64>) -> [f64; 2] {
    let rel = r * start.transpose();
    let [roll, pitch, _] = roll_pitch_yaw(&rel);
    [roll.abs(), pitch.abs()]
}
