//! Shapes and exact distances: capsules (the arm's links) and oriented boxes (table, target,
//! obstacles).
//!
//! Signed distances are positive when the shapes are apart (then exact: the Euclidean
//! distance between the closest points) and negative when they overlap:
//! - capsule-capsule: `|closest points of the segments| - r1 - r2`, exact also when negative
//!   (the penetration depth) unless the segments themselves cross;
//! - capsule-box: when the segment stays outside the box, `dist(segment, box) - r` (exact);
//!   when the segment enters the box, `min_t sdf_box(p(t)) - r`, where `sdf_box` is the box's
//!   signed distance function (negative inside: minus the depth of the segment's deepest point,
//!   so the value is a penetration measure, not the translational penetration depth).
//!
//! Both are exact closed forms (no iteration, no sampling) built for the hot loop of collision
//! checking: no allocation, a few dozen flops each. Boxes are checked at construction; for
//! segments and capsules with finite coordinates every result is finite.

use nalgebra::{Matrix3, Vector3};

use crate::error::{Error, Result};

/// A line segment from `a` to `b`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Segment {
    /// First end.
    pub a: Vector3<f64>,
    /// Second end.
    pub b: Vector3<f64>,
}

/// A capsule: the points within `radius` of a segment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Capsule {
    /// The axis segment.
    pub segment: Segment,
    /// Radius (metres, >= 0).
    pub radius: f64,
}

impl Capsule {
    /// Centre and radius of a sphere enclosing the capsule (the broad phase). O(1).
    #[must_use]
    #[inline]
    pub fn bounding_sphere(&self) -> (Vector3<f64>, f64) {
        let c = 0.5 * (self.segment.a + self.segment.b);
        (
            c,
            0.5 * (self.segment.b - self.segment.a).norm() + self.radius,
        )
    }
}

/// An oriented box: `center`, positive `half_extents` along its own axes, and `rotation`
/// (columns: the box axes in world coordinates).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Obb {
    center: Vector3<f64>,
    half: Vector3<f64>,
    /// Transposed rotation: world -> box coordinates.
    to_local: Matrix3<f64>,
    bound: f64,
}

impl Obb {
    /// A box: finite centre, finite non-negative half extents, and a rotation matrix
    /// (orthonormal with determinant 1, within 1e-9). O(1).
    pub fn new(
        center: Vector3<f64>,
        half_extents: Vector3<f64>,
        rotation: Matrix3<f64>,
    ) -> Result<Self> {
        if !center.iter().chain(rotation.iter()).all(|v| v.is_finite()) {
            return Err(Error::param("box", "centre and rotation must be finite"));
        }
        if !half_extents.iter().all(|v| v.is_finite() && *v >= 0.0) {
            return Err(Error::param(
                "box",
                format!("half extents {half_extents:?} must be finite and >= 0"),
            ));
        }
        let off = (rotation.transpose() * rotation - Matrix3::identity())
            .abs()
            .max();
        if off > 1e-9 || (rotation.determinant() - 1.0).abs() > 1e-9 {
            return Err(Error::param("box", "rotation must be a rotation matrix"));
        }
        Ok(Self {
            center,
            half: half_extents,
            to_local: rotation.transpose(),
            bound: half_extents.norm(),
        })
    }

    /// A box rotated by `yaw` about the vertical (see [`Obb::new`]).
    pub fn with_yaw(center: Vector3<f64>, half_extents: Vector3<f64>, yaw: f64) -> Result<Self> {
        if !yaw.is_finite() {
            return Err(Error::param("box", "yaw must be finite"));
        }
        let (s, c) = yaw.sin_cos();
        Self::new(
            center,
            half_extents,
            Matrix3::new(c, -s, 0.0, s, c, 0.0, 0.0, 0.0, 1.0),
        )
    }

    /// Centre.
    #[must_use]
    pub fn center(&self) -> &Vector3<f64> {
        &self.center
    }

    /// Half extents along the box axes.
    #[must_use]
    pub fn half_extents(&self) -> &Vector3<f64> {
        &self.half
    }

    /// Rotation (columns: box axes in world coordinates).
    #[must_use]
    pub fn rotation(&self) -> Matrix3<f64> {
        self.to_local.transpose()
    }

    /// Radius of the sphere about the centre enclosing the box (half the diagonal).
    #[must_use]
    pub fn bounding_radius(&self) -> f64 {
        self.bound
    }

    /// A world point in box coordinates.
    #[must_use]
    #[inline]
    pub fn to_local(&self, p: &Vector3<f64>) -> Vector3<f64> {
        self.to_local * (p - self.center)
    }

    /// Signed distance from a world point to the box (negative inside: minus the distance to
    /// the nearest face). O(1).
    #[must_use]
    pub fn point_signed_distance(&self, p: &Vector3<f64>) -> f64 {
        let l = self.to_local(p);
        let q = [
            l.x.abs() - self.half.x,
            l.y.abs() - self.half.y,
            l.z.abs() - self.half.z,
        ];
        let outside = q.iter().map(|v| v.max(0.0).powi(2)).sum::<f64>().sqrt();
        outside + q[0].max(q[1]).max(q[2]).min(0.0)
    }

    /// Squared distance from a segment to the box (0 when they touch or intersect). Exact.
    /// O(1).
    #[must_use]
    #[inline]
    pub fn segment_distance_sq(&self, s: &Segment) -> f64 {
        let a = self.to_local(&s.a);
        let d = self.to_local * (s.b - s.a);
        segment_aabb_sq(&a.into(), &d.into(), &self.half.into()).0
    }

    /// Signed distance from a segment to the box: the exact distance when apart, else the
    /// minimum of the box's signed distance function along the segment (minus the depth of
    /// the deepest segment point). O(1).
    #[must_use]
    pub fn segment_signed_distance(&self, s: &Segment) -> f64 {
        let a: [f64; 3] = self.to_local(&s.a).into();
        let d: [f64; 3] = (self.to_local * (s.b - s.a)).into();
        let h: [f64; 3] = self.half.into();
        let (sq, _) = segment_aabb_sq(&a, &d, &h);
        // Below this the segment touches the box up to rounding of the closest parameter;
        // the inside measure is then continuous with the outside one (both ~0).
        if sq > 1e-24 {
            sq.sqrt()
        } else {
            segment_aabb_depth(&a, &d, &h)
        }
    }

    /// Signed distance from a capsule to the box (see the module docs). O(1).
    #[must_use]
    #[inline]
    pub fn capsule_signed_distance(&self, c: &Capsule) -> f64 {
        self.segment_signed_distance(&c.segment) - c.radius
    }
}

/// `(min over t in [0,1] of dist^2(a + t d, [-h, h]), argmin t)`, box in its own frame.
///
/// `f(t) = sum_i max(|a_i + t d_i| - h_i, 0)^2` is convex and continuously differentiable;
/// its derivative is piecewise affine with at most six kinks (where `|a_i + t d_i| = h_i`).
/// The root of `f'` lies between the last kink with `f' < 0` and the first with `f' > 0`,
/// where `f'` is affine, so one linear interpolation finds it exactly.
#[inline]
fn segment_aabb_sq(a: &[f64; 3], d: &[f64; 3], h: &[f64; 3]) -> (f64, f64) {
    let excess = |t: f64, i: usize| -> f64 {
        let p = a[i] + t * d[i];
        if p > h[i] {
            p - h[i]
        } else if p < -h[i] {
            p + h[i]
        } else {
            0.0
        }
    };
    let slope = |t: f64| -> f64 { (0..3).map(|i| excess(t, i) * d[i]).sum() };
    let value = |t: f64| -> f64 { (0..3).map(|i| excess(t, i).powi(2)).sum() };

    let g0 = slope(0.0);
    if g0 >= 0.0 {
        return (value(0.0), 0.0);
    }
    let g1 = slope(1.0);
    if g1 <= 0.0 {
        return (value(1.0), 1.0);
    }
    let (mut lo, mut glo, mut hi, mut ghi) = (0.0, g0, 1.0, g1);
    for i in 0..3 {
        if d[i] == 0.0 {
            continue;
        }
        for bound in [h[i], -h[i]] {
            let t = (bound - a[i]) / d[i];
            if t > lo && t < hi {
                let g = slope(t);
                if g < 0.0 {
                    lo = t;
                    glo = g;
                } else if g > 0.0 {
                    hi = t;
                    ghi = g;
                } else {
                    return (value(t), t);
                }
            }
        }
    }
    let t = lo + (hi - lo) * (-glo) / (ghi - glo);
    (value(t), t)
}

/// `min over t in [0,1] of max_i (|a_i + t d_i| - h_i)`: the box's inside signed distance
/// along a segment that touches the box. A convex piecewise-affine function (the maximum of
/// six affine functions `±(a_i + t d_i) - h_i`) takes its minimum at an end or where two of
/// them cross; all 2 + 15 candidates are evaluated.
fn segment_aabb_depth(a: &[f64; 3], d: &[f64; 3], h: &[f64; 3]) -> f64 {
    // Affine pieces c0 + c1 t.
    let mut pieces = [(0.0, 0.0); 6];
    for i in 0..3 {
        pieces[2 * i] = (a[i] - h[i], d[i]);
        pieces[2 * i + 1] = (-a[i] - h[i], -d[i]);
    }
    let g = |t: f64| -> f64 {
        pieces
            .iter()
            .map(|(c0, c1)| c0 + c1 * t)
            .fold(f64::NEG_INFINITY, f64::max)
    };
    let mut best = g(0.0).min(g(1.0));
    for i in 0..6 {
        for j in (i + 1)..6 {
            let den = pieces[i].1 - pieces[j].1;
            if den != 0.0 {
                let t = (pieces[j].0 - pieces[i].0) / den;
                if t > 0.0 && t < 1.0 {
                    best = best.min(g(t));
                }
            }
        }
    }
    best
}

/// Squared distance between two segments and the closest parameters `(s, t)` on each.
///
/// Minimizes `|a1 + s d1 - a2 - t d2|^2` over the unit square: the unconstrained optimum in
/// `s` (clamped), the best `t` for it, and when that `t` is clamped, the best `s` for the
/// clamped `t`; degenerate (point) segments and parallel segments handled. Exact. O(1).
#[must_use]
pub fn segment_segment_sq(p: &Segment, q: &Segment) -> (f64, f64, f64) {
    // Squared length below which a segment is treated as a point.
    const EPS: f64 = 1e-18;
    let d1 = p.b - p.a;
    let d2 = q.b - q.a;
    let r = p.a - q.a;
    let a = d1.dot(&d1);
    let e = d2.dot(&d2);
    let f = d2.dot(&r);
    let (s, t);
    if a <= EPS && e <= EPS {
        s = 0.0;
        t = 0.0;
    } else if a <= EPS {
        s = 0.0;
        t = (f / e).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(&r);
        if e <= EPS {
            t = 0.0;
            s = (-c / a).clamp(0.0, 1.0);
        } else {
            let b = d1.dot(&d2);
            let denom = a * e - b * b;
            // (Nearly) parallel segments: every s whose best t lies in [0, 1] is optimal (up
            // to the 1e-12 relative angle); s = 0 and the clamping below give a closest pair.
            let s0 = if denom > 1e-12 * a * e {
                ((b * f - c * e) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let t0 = (b * s0 + f) / e;
            if t0 < 0.0 {
                t = 0.0;
                s = (-c / a).clamp(0.0, 1.0);
            } else if t0 > 1.0 {
                t = 1.0;
                s = ((b - c) / a).clamp(0.0, 1.0);
            } else {
                t = t0;
                s = s0;
            }
        }
    }
    let diff = r + d1 * s - d2 * t;
    (diff.dot(&diff), s, t)
}

/// Signed distance between two capsules (see the module docs). O(1).
#[must_use]
#[inline]
pub fn capsule_capsule_signed(p: &Capsule, q: &Capsule) -> f64 {
    segment_segment_sq(&p.segment, &q.segment).0.sqrt() - p.radius - q.radius
}

/// Squared distance from a point to a segment. O(1).
#[must_use]
#[inline]
pub fn point_segment_sq(p: &Vector3<f64>, s: &Segment) -> f64 {
    let d = s.b - s.a;
    let len2 = d.dot(&d);
    let t = if len2 > 0.0 {
        ((p - s.a).dot(&d) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    (s.a + d * t - p).norm_squared()
}
