//! The demonstrators' hidden per-sample cost and its analytic gradient in joint space.
//!
//! Per trajectory sample (configuration `q` at step `k` of `n`):
//! - obstacles: the arm as spheres along each moving capsule's axis (spaced at most one radius
//!   apart); per sphere and box the CHOMP hinge `c(d) = eps/2 - d` for `d < 0`,
//!   `(eps - d)^2 / (2 eps)` for `0 <= d < eps`, else 0, on the sphere-box signed distance `d`,
//!   with the user's clearance as `eps` for obstacle boxes and a small one for the table and
//!   the target (the goal itself is close to both);
//! - self pairs: the same hinge on the exact capsule-capsule distance;
//! - joint limits: a quadratic beyond the limits shrunk by a margin;
//! - task: Approach — from the via step on, `w (m - s)_+^2` on the end effector's side
//!   coordinate `s` (positive on the required side) and a pull of the via step towards the via
//!   point; Can-Moving — `w (1 - v_z) + h (cos(tol) - v_z)_+^2` with `v` the can's axis (the
//!   start's vertical carried by the hand), `1 - v_z = 1 - cos(tilt)`;
//! - style: the elbow's height, a rest posture, and an arc of the end effector above the
//!   straight start-goal line (`lift sin(pi tau)`).
//!
//! Gradients: a point `x` fixed to frame `f` moves with joint `i < f` as
//! `dx/dq_i = z_i x (x - o_i)`; a point at fraction `u` between two capsule ends moves as
//! `(1 - u)` times the first end's Jacobian plus `u` times the second's (exact, the point is
//! their affine combination); the can axis turns with the hand, `dv/dq_i = z_i x v`.

use nalgebra::Vector3;

use crate::arm::{Arm, MAX_CAPSULES};
use crate::config::{Config, DOF};
use crate::geometry::segment_segment_sq;
use crate::kinematics::Frames;
use crate::scene::BoxShape;

/// The CHOMP hinge and its derivative: `(c(d), c'(d))`.
#[inline]
fn hinge(d: f64, eps: f64) -> (f64, f64) {
    if d < 0.0 {
        (0.5 * eps - d, -1.0)
    } else if d < eps {
        let e = eps - d;
        (e * e / (2.0 * eps), -e / eps)
    } else {
        (0.0, 0.0)
    }
}

/// An upright box with its signed distance function and gradient, in plain arithmetic (the
/// innermost loop of the optimiser: spheres x boxes x samples x evaluations).
#[derive(Debug, Clone)]
pub(crate) struct BoxTerm {
    center: [f64; 3],
    /// Cosine and sine of the yaw.
    cos: f64,
    sin: f64,
    half: [f64; 3],
    bound: f64,
    /// Hinge width.
    eps: f64,
}

impl BoxTerm {
    pub(crate) fn new(b: &BoxShape, eps: f64) -> Self {
        let (sin, cos) = b.yaw.sin_cos();
        let h = b.half_extents;
        Self {
            center: b.center,
            cos,
            sin,
            half: h,
            bound: (h[0] * h[0] + h[1] * h[1] + h[2] * h[2]).sqrt(),
            eps,
        }
    }

    /// Signed distance from `p` to the box and its gradient (a unit vector; outside, from the
    /// closest point to `p`; inside, the normal of the nearest face).
    fn sdf(&self, p: [f64; 3]) -> (f64, [f64; 3]) {
        let (c, s) = (self.cos, self.sin);
        let (dx, dy, dz) = (
            p[0] - self.center[0],
            p[1] - self.center[1],
            p[2] - self.center[2],
        );
        // Box coordinates: Rz(-yaw) (p - centre).
        let l = [c * dx + s * dy, -s * dx + c * dy, dz];
        let q = [
            l[0].abs() - self.half[0],
            l[1].abs() - self.half[1],
            l[2].abs() - self.half[2],
        ];
        let sign = |v: f64| if v < 0.0 { -1.0 } else { 1.0 };
        let out = [q[0].max(0.0), q[1].max(0.0), q[2].max(0.0)];
        let n = (out[0] * out[0] + out[1] * out[1] + out[2] * out[2]).sqrt();
        let (d, g) = if n > 0.0 {
            (
                n,
                [
                    sign(l[0]) * out[0] / n,
                    sign(l[1]) * out[1] / n,
                    sign(l[2]) * out[2] / n,
                ],
            )
        } else {
            let i = if q[0] >= q[1] && q[0] >= q[2] {
                0
            } else if q[1] >= q[2] {
                1
            } else {
                2
            };
            let mut g = [0.0; 3];
            g[i] = sign(l[i]);
            (q[i], g)
        };
        // Back to world axes: Rz(yaw) g.
        (d, [c * g[0] - s * g[1], s * g[0] + c * g[1], g[2]])
    }
}

/// A moving capsule sampled by spheres.
#[derive(Debug, Clone, Copy)]
struct Body {
    capsule: usize,
    points: usize,
}

/// The task part of the cost.
#[derive(Debug, Clone, Copy)]
pub(crate) enum TaskTerm {
    /// Approach: stay on the required side from step `from` on.
    Side {
        /// -1 right, +1 left.
        sign: f64,
        target: Vector3<f64>,
        normal: Vector3<f64>,
        from: usize,
        margin: f64,
        weight: f64,
    },
    /// Can-Moving: keep the can axis vertical.
    Tilt {
        /// The can axis in end-effector coordinates (the start's world vertical).
        axis: Vector3<f64>,
        weight: f64,
        cos_tolerance: f64,
        hinge: f64,
    },
}

/// A via point for one step.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Via {
    pub(crate) step: usize,
    pub(crate) position: Vector3<f64>,
    pub(crate) weight: f64,
}

/// Style terms of one user.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Style {
    pub(crate) elbow_height: f64,
    pub(crate) elbow_weight: f64,
    pub(crate) posture: [f64; DOF],
    pub(crate) posture_weight: f64,
    /// End-effector heights at the start and goal.
    pub(crate) z_start: f64,
    pub(crate) z_goal: f64,
    pub(crate) lift: f64,
    pub(crate) lift_weight: f64,
}

/// Weights shared by all users.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Shared {
    pub(crate) obstacle_weight: f64,
    pub(crate) self_clearance: f64,
    pub(crate) limit_margin: f64,
    pub(crate) limit_weight: f64,
}

/// The per-sample cost of one demonstration.
#[derive(Debug, Clone)]
pub(crate) struct CostModel {
    arm: Arm,
    boxes: Vec<BoxTerm>,
    bodies: Vec<Body>,
    shared: Shared,
    task: TaskTerm,
    via: Option<Via>,
    style: Style,
    steps: usize,
}

impl CostModel {
    /// A cost over `steps` samples.
    pub(crate) fn new(
        arm: &Arm,
        boxes: Vec<BoxTerm>,
        shared: Shared,
        task: TaskTerm,
        via: Option<Via>,
        style: Style,
        steps: usize,
    ) -> Self {
        let zero = arm.pose(&Config::ZERO);
        let bodies = arm
            .capsules()
            .iter()
            .zip(zero.capsules())
            .enumerate()
            .filter(|(_, (spec, _))| spec.from.frame > 0 || spec.to.frame > 0)
            .map(|(k, (spec, cap))| {
                let len = (cap.segment.b - cap.segment.a).norm();
                let spacing = spec.radius.max(0.02);
                Body {
                    capsule: k,
                    points: (len / spacing).ceil() as usize + 1,
                }
            })
            .collect();
        Self {
            arm: arm.clone(),
            boxes,
            bodies,
            shared,
            task,
            via,
            style,
            steps,
        }
    }

    /// The cost of sample `k` at `q`; its gradient is added to `grad`. O(spheres x boxes +
    /// self pairs).
    pub(crate) fn sample(&self, k: usize, q: &Config, grad: &mut [f64; DOF]) -> f64 {
        let pose = self.arm.pose(q);
        let frames = pose.frames();
        let caps = pose.capsules();
        let specs = self.arm.capsules();
        let mut cost = 0.0;
        // Gradients with respect to the capsule ends, mapped to joints at the end.
        let mut g_from = [Vector3::zeros(); MAX_CAPSULES];
        let mut g_to = [Vector3::zeros(); MAX_CAPSULES];

        let w = self.shared.obstacle_weight;
        for body in &self.bodies {
            let cap = &caps[body.capsule];
            let (c, rc) = cap.bounding_sphere();
            let a: [f64; 3] = cap.segment.a.into();
            let ab: [f64; 3] = (cap.segment.b - cap.segment.a).into();
            let last = (body.points - 1) as f64;
            let (mut gf, mut gt) = ([0.0f64; 3], [0.0f64; 3]);
            for bx in &self.boxes {
                let bc = Vector3::from(bx.center);
                if (c - bc).norm() - rc - bx.bound >= bx.eps {
                    continue;
                }
                for j in 0..body.points {
                    let u = j as f64 / last;
                    let x = [a[0] + u * ab[0], a[1] + u * ab[1], a[2] + u * ab[2]];
                    let (d, n) = bx.sdf(x);
                    let (h, dh) = hinge(d - cap.radius, bx.eps);
                    if dh != 0.0 {
                        cost += w * h;
                        let k = w * dh;
                        for i in 0..3 {
                            gf[i] += k * n[i] * (1.0 - u);
                            gt[i] += k * n[i] * u;
                        }
                    }
                }
            }
            g_from[body.capsule] += Vector3::from(gf);
            g_to[body.capsule] += Vector3::from(gt);
        }

        let eps = self.shared.self_clearance;
        for &(i, j) in self.arm.self_pairs() {
            let (p, r) = (&caps[i], &caps[j]);
            let (sq, s, t) = segment_segment_sq(&p.segment, &r.segment);
            let dist = sq.sqrt();
            let (h, dh) = hinge(dist - p.radius - r.radius, eps);
            if dh == 0.0 || dist < 1e-12 {
                continue;
            }
            cost += w * h;
            let pi = p.segment.a + (p.segment.b - p.segment.a) * s;
            let pj = r.segment.a + (r.segment.b - r.segment.a) * t;
            let g = (pi - pj) * (w * dh / dist);
            g_from[i] += g * (1.0 - s);
            g_to[i] += g * s;
            g_from[j] -= g * (1.0 - t);
            g_to[j] -= g * t;
        }

        for (k_cap, spec) in specs.iter().enumerate() {
            let seg = &caps[k_cap].segment;
            add_point_gradient(frames, spec.from.frame, &seg.a, &g_from[k_cap], grad);
            add_point_gradient(frames, spec.to.frame, &seg.b, &g_to[k_cap], grad);
        }

        cost += self.limits(q, grad);
        cost += self.task_and_style(k, q, frames, grad);
        cost
    }

    fn limits(&self, q: &Config, grad: &mut [f64; DOF]) -> f64 {
        let (lo, hi) = (self.arm.limits().lower(), self.arm.limits().upper());
        let (m, w) = (self.shared.limit_margin, self.shared.limit_weight);
        let mut cost = 0.0;
        for i in 0..DOF {
            let v = q.get(i);
            let over = v - (hi[i] - m);
            let under = (lo[i] + m) - v;
            if over > 0.0 {
                cost += w * over * over;
                grad[i] += 2.0 * w * over;
            } else if under > 0.0 {
                cost += w * under * under;
                grad[i] -= 2.0 * w * under;
            }
        }
        cost
    }

    fn task_and_style(&self, k: usize, q: &Config, frames: &Frames, grad: &mut [f64; DOF]) -> f64 {
        let ee = frames.end_effector();
        let p = ee.origin;
        let mut cost = 0.0;
        let mut g_ee = Vector3::zeros();
        match self.task {
            TaskTerm::Side {
                sign,
                target,
                normal,
                from,
                margin,
                weight,
            } => {
                if k >= from {
                    let gap = margin - sign * (p - target).dot(&normal);
                    if gap > 0.0 {
                        cost += weight * gap * gap;
                        g_ee -= normal * (2.0 * weight * gap * sign);
                    }
                }
            }
            TaskTerm::Tilt {
                axis,
                weight,
                cos_tolerance,
                hinge,
            } => {
                let v = ee.rotation * axis;
                let excess = (cos_tolerance - v.z).max(0.0);
                cost += weight * (1.0 - v.z) + hinge * excess * excess;
                let dvz = -weight - 2.0 * hinge * excess;
                // dv_z/dq_i = z_i . (v x e_z) for every joint (all move the hand).
                let lever = v.cross(&Vector3::z());
                for (i, g) in grad.iter_mut().enumerate() {
                    *g += dvz * frames.frame(i).z_axis().dot(&lever);
                }
            }
        }
        if let Some(via) = self.via.filter(|v| v.step == k) {
            let e = p - via.position;
            cost += via.weight * e.norm_squared();
            g_ee += e * (2.0 * via.weight);
        }
        let st = &self.style;
        let tau = k as f64 / (self.steps.max(2) - 1) as f64;
        let z_ref = (1.0 - tau) * st.z_start
            + tau * st.z_goal
            + st.lift * (std::f64::consts::PI * tau).sin();
        let below = z_ref - p.z;
        if below > 0.0 {
            cost += st.lift_weight * below * below;
            g_ee.z -= 2.0 * st.lift_weight * below;
        }
        add_point_gradient(frames, DOF, &p, &g_ee, grad);

        let elbow = frames.frame(3).origin;
        let dz = elbow.z - st.elbow_height;
        cost += st.elbow_weight * dz * dz;
        let g_elbow = Vector3::new(0.0, 0.0, 2.0 * st.elbow_weight * dz);
        add_point_gradient(frames, 3, &elbow, &g_elbow, grad);

        for (i, g) in grad.iter_mut().enumerate() {
            let d = q.get(i) - st.posture[i];
            cost += st.posture_weight * d * d;
            *g += 2.0 * st.posture_weight * d;
        }
        cost
    }
}

/// Adds `J_x^T g` for a world point `x` fixed to frame `frame`: joint `i < frame` moves it by
/// `z_i x (x - o_i)` per radian, so its share is `z_i . ((x - o_i) x g)`.
#[inline]
fn add_point_gradient(
    frames: &Frames,
    frame: usize,
    x: &Vector3<f64>,
    g: &Vector3<f64>,
    grad: &mut [f64; DOF],
) {
    if g.x == 0.0 && g.y == 0.0 && g.z == 0.0 {
        return;
    }
    for (i, out) in grad.iter_mut().enumerate().take(frame.min(DOF)) {
        let f = frames.frame(i);
        *out += f.z_axis().dot(&(x - f.origin).cross(g));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::JointLimits;
    use crate::generate::{SceneParams, generate_scene};
    use crate::scene::Task;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn model(task: Task, seed: u64) -> (CostModel, JointLimits) {
        let arm = Arm::wam();
        let params = SceneParams::default().validate().expect("params");
        let scene = generate_scene(&arm, task, &params, seed).expect("scene");
        // Wide hinges so that most samples see several active terms.
        let mut boxes = vec![
            BoxTerm::new(&scene.table, 0.3),
            BoxTerm::new(&scene.target, 0.3),
        ];
        boxes.extend(scene.obstacles.iter().map(|b| BoxTerm::new(b, 0.3)));
        let shared = Shared {
            obstacle_weight: 3.0,
            self_clearance: 0.3,
            limit_margin: 0.5,
            limit_weight: 2.0,
        };
        let r0 = arm.frames(&scene.start).end_effector().rotation;
        let task_term = match task.side_sign() {
            Some(sign) => TaskTerm::Side {
                sign,
                target: Vector3::from(scene.target.center),
                normal: scene.side_normal(),
                from: 0,
                margin: 2.0,
                weight: 5.0,
            },
            None => TaskTerm::Tilt {
                axis: r0.transpose() * Vector3::z(),
                weight: 4.0,
                cos_tolerance: 0.999,
                hinge: 50.0,
            },
        };
        let style = Style {
            elbow_height: 0.3,
            elbow_weight: 2.0,
            posture: [0.1, 0.5, -0.2, 1.4, 0.3, 0.2, -0.1],
            posture_weight: 0.3,
            z_start: 0.0,
            z_goal: 0.1,
            lift: 0.5,
            lift_weight: 7.0,
        };
        let via = Some(Via {
            step: 3,
            position: Vector3::new(0.5, 0.1, -0.1),
            weight: 6.0,
        });
        (
            CostModel::new(&arm, boxes, shared, task_term, via, style, 10),
            *arm.limits(),
        )
    }

    /// The analytic gradient matches central finite differences on random configurations,
    /// for both task terms, with every cost term active somewhere.
    #[test]
    fn gradient_matches_finite_differences() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        for task in [Task::ApproachLeft, Task::CanMoving] {
            let (m, limits) = model(task, 5);
            let mut checked = 0;
            for _ in 0..40 {
                let q = limits.sample(&mut rng);
                let mut g = [0.0; DOF];
                let c = m.sample(3, &q, &mut g);
                assert!(c.is_finite());
                let h = 1e-6;
                for i in 0..DOF {
                    let mut a = *q.as_array();
                    let mut b = a;
                    a[i] += h;
                    b[i] -= h;
                    let mut scratch = [0.0; DOF];
                    let fa = m.sample(3, &Config::new(a).expect("q"), &mut scratch);
                    let fb = m.sample(3, &Config::new(b).expect("q"), &mut scratch);
                    let fd = (fa - fb) / (2.0 * h);
                    // Kinks (hinge switches, box face changes) are measure-zero; a loose
                    // relative tolerance absorbs the O(h^2) error elsewhere.
                    assert!(
                        (fd - g[i]).abs() <= 1e-4 * (1.0 + fd.abs()),
                        "{task:?} joint {i}: analytic {} vs fd {fd}",
                        g[i]
                    );
                }
                checked += 1;
            }
            assert_eq!(checked, 40);
        }
    }

    #[test]
    fn box_distance_is_exact_and_its_gradient_is_unit() {
        let b = BoxShape {
            center: [0.5, 0.2, 0.1],
            half_extents: [0.1, 0.2, 0.05],
            yaw: 0.7,
        };
        let term = BoxTerm::new(&b, 0.1);
        let obb = b.obb().expect("box");
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        for _ in 0..200 {
            let p = Vector3::new(
                rand::Rng::random_range(&mut rng, 0.0..1.0),
                rand::Rng::random_range(&mut rng, -0.3..0.7),
                rand::Rng::random_range(&mut rng, -0.2..0.4),
            );
            let (d, g) = term.sdf(p.into());
            assert!((d - obb.point_signed_distance(&p)).abs() < 1e-12);
            let g = Vector3::from(g);
            assert!((g.norm() - 1.0).abs() < 1e-12);
            // Moving along the gradient changes the distance at unit rate.
            let h = 1e-7;
            let (d2, _) = term.sdf((p + g * h).into());
            assert!(((d2 - d) / h - 1.0).abs() < 1e-4);
        }
    }
}
