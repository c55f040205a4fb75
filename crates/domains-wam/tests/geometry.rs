//! Exact distances against brute-force sampling of the shapes, and known cases.

mod common;

use domains_wam::geometry::{capsule_capsule_signed, segment_segment_sq};
use domains_wam::kinematics::rotation_from_rpy;
use domains_wam::{Capsule, Obb, Segment};
use nalgebra::Vector3;
use proptest::prelude::*;

fn v(x: f64, y: f64, z: f64) -> Vector3<f64> {
    Vector3::new(x, y, z)
}

fn seg(a: Vector3<f64>, b: Vector3<f64>) -> Segment {
    Segment { a, b }
}

/// `n + 1` evenly spaced points of a segment.
fn segment_points(s: &Segment, n: usize) -> Vec<Vector3<f64>> {
    (0..=n)
        .map(|k| s.a + (s.b - s.a) * (k as f64 / n as f64))
        .collect()
}

/// Points on the six faces of a box on an `n x n` grid per face, in world coordinates, and
/// the grid's half cell diagonal (the sampling resolution).
fn box_surface(o: &Obb, n: usize) -> (Vec<[f64; 3]>, f64) {
    let h = *o.half_extents();
    let r = o.rotation();
    let mut pts = Vec::with_capacity(6 * n * n);
    let g = |k: usize, half: f64| -half + 2.0 * half * k as f64 / (n - 1) as f64;
    for axis in 0..3 {
        let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
        for sign in [-1.0, 1.0] {
            for i in 0..n {
                for j in 0..n {
                    let mut l = Vector3::zeros();
                    l[axis] = sign * h[axis];
                    l[u] = g(i, h[u]);
                    l[w] = g(j, h[w]);
                    pts.push(arr(&(r * l + o.center())));
                }
            }
        }
    }
    let cell = 2.0 * h.max() / (n - 1) as f64;
    (pts, cell * std::f64::consts::FRAC_1_SQRT_2)
}

/// Plain coordinates: the brute-force loops run in debug builds, where nalgebra's generic
/// code is slow.
fn arr(p: &Vector3<f64>) -> [f64; 3] {
    [p.x, p.y, p.z]
}

fn dist(a: &[f64; 3], b: &[f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

fn inside(o: &Obb, p: &Vector3<f64>) -> bool {
    let l = o.rotation().transpose() * (p - o.center());
    (0..3).all(|i| l[i].abs() <= o.half_extents()[i])
}

/// Brute-force box signed distance of a point: distance to the nearest surface sample,
/// negated inside.
fn brute_sdf(o: &Obb, surface: &[[f64; 3]], p: &Vector3<f64>) -> f64 {
    let pa = arr(p);
    let d = surface
        .iter()
        .map(|b| dist(&pa, b))
        .fold(f64::INFINITY, f64::min);
    if inside(o, p) { -d } else { d }
}

fn arb_point(r: f64) -> impl Strategy<Value = Vector3<f64>> {
    (-r..r, -r..r, -r..r).prop_map(|(x, y, z)| v(x, y, z))
}

fn arb_box() -> impl Strategy<Value = Obb> {
    (
        arb_point(0.3),
        (0.02f64..0.3, 0.02f64..0.3, 0.02f64..0.3),
        (-3.1f64..3.1, -1.5f64..1.5, -3.1f64..3.1),
    )
        .prop_map(|(c, (hx, hy, hz), (r, p, y))| {
            Obb::new(c, v(hx, hy, hz), rotation_from_rpy(r, p, y)).expect("box")
        })
}

/// Segments: general, or through the box region (to exercise penetration).
fn arb_segment() -> impl Strategy<Value = Segment> {
    prop_oneof![
        (arb_point(0.8), arb_point(0.8)).prop_map(|(a, b)| seg(a, b)),
        (arb_point(0.15), arb_point(0.6)).prop_map(|(a, d)| seg(a - d, a + d)),
        arb_point(0.6).prop_map(|a| seg(a, a)),
    ]
}

proptest! {
    #![proptest_config(common::cases(48))]

    /// Capsule-box signed distance vs full sampling of both shapes: the segment at 60
    /// points, the box surface on a 16 x 16 grid per face (signed: negated inside). The
    /// sampled value is within (half the segment step + half the grid diagonal) of the exact
    /// one, and the sign (penetration or not) agrees outside that band.
    #[test]
    fn capsule_box_matches_sampling(o in arb_box(), s in arb_segment(), radius in 0.0f64..0.1) {
        let (surface, grid_res) = box_surface(&o, 16);
        let n = 60;
        let seg_res = 0.5 * (s.b - s.a).norm() / n as f64;
        let tol = grid_res + seg_res + 1e-9;
        let brute = segment_points(&s, n)
            .iter()
            .map(|p| brute_sdf(&o, &surface, p))
            .fold(f64::INFINITY, f64::min);
        let exact = o.segment_signed_distance(&s);
        prop_assert!((exact - brute).abs() <= tol, "exact {exact} brute {brute} tol {tol}");
        let cap = Capsule { segment: s, radius };
        let signed = o.capsule_signed_distance(&cap);
        prop_assert!((signed - (exact - radius)).abs() < 1e-12);
        if brute - radius < -tol {
            prop_assert!(signed < 0.0);
        }
        if brute - radius > tol {
            prop_assert!(signed > 0.0);
        }
        // The squared query agrees with the signed one when apart.
        let sq = o.segment_distance_sq(&s);
        if exact > 0.0 {
            prop_assert!((sq.sqrt() - exact).abs() < 1e-9);
        } else {
            prop_assert!(sq < 1e-18);
        }
    }

    /// The same at a tight tolerance: the segment at 4000 points, each against the point
    /// signed distance (itself checked against surface sampling below); the box signed
    /// distance is 1-Lipschitz, so the sampled minimum is within half a step of the exact
    /// closed form.
    #[test]
    fn segment_box_matches_dense_segment_sampling(o in arb_box(), s in arb_segment()) {
        let n = 4000;
        let tol = 0.5 * (s.b - s.a).norm() / n as f64 + 1e-12;
        let brute = segment_points(&s, n)
            .iter()
            .map(|p| o.point_signed_distance(p))
            .fold(f64::INFINITY, f64::min);
        let exact = o.segment_signed_distance(&s);
        prop_assert!(exact <= brute + 1e-12, "exact {exact} above a sampled value {brute}");
        prop_assert!(brute - exact <= tol, "exact {exact} brute {brute} tol {tol}");
    }

    /// Point signed distance vs the surface sampling.
    #[test]
    fn point_box_matches_sampling(o in arb_box(), p in arb_point(0.7)) {
        let (surface, grid_res) = box_surface(&o, 40);
        let exact = o.point_signed_distance(&p);
        let brute = brute_sdf(&o, &surface, &p);
        prop_assert!((exact - brute).abs() <= grid_res + 1e-9);
        prop_assert_eq!(exact < 0.0, inside(&o, &p) && exact != 0.0);
    }

    /// Capsule-capsule vs 300 x 300 sampled point pairs (the 1-Lipschitz distance is within half
    /// of each step of the sampled minimum); includes parallel, collinear and
    /// point segments.
    #[test]
    fn capsule_capsule_matches_sampling(
        p in arb_segment(),
        kind in 0usize..4,
        other in arb_segment(),
        shift in arb_point(0.2),
        scale in -1.5f64..1.5,
        r1 in 0.0f64..0.1,
        r2 in 0.0f64..0.1,
    ) {
        let q = match kind {
            // Parallel to p.
            0 => seg(p.a + shift, p.a + shift + (p.b - p.a) * scale),
            // Collinear with p.
            1 => seg(p.a + (p.b - p.a) * scale, p.b + (p.b - p.a) * (0.5 * scale)),
            _ => other,
        };
        let n = 300;
        let tol = 0.5 * ((p.b - p.a).norm() + (q.b - q.a).norm()) / n as f64 + 1e-9;
        let qs: Vec<[f64; 3]> = segment_points(&q, n).iter().map(arr).collect();
        let brute = segment_points(&p, n)
            .iter()
            .map(arr)
            .flat_map(|x| qs.iter().map(move |y| dist(&x, y)))
            .fold(f64::INFINITY, f64::min);
        let (sq, s, t) = segment_segment_sq(&p, &q);
        prop_assert!((sq.sqrt() - brute).abs() <= tol, "exact {} brute {brute}", sq.sqrt());
        prop_assert!((0.0..=1.0).contains(&s) && (0.0..=1.0).contains(&t));
        // The reported parameters realise the distance.
        let (x, y) = (p.a + (p.b - p.a) * s, q.a + (q.b - q.a) * t);
        prop_assert!(((x - y).norm_squared() - sq).abs() < 1e-12);
        let signed = capsule_capsule_signed(
            &Capsule { segment: p, radius: r1 },
            &Capsule { segment: q, radius: r2 },
        );
        prop_assert!((signed - (sq.sqrt() - r1 - r2)).abs() < 1e-12);
        if brute - r1 - r2 < -tol {
            prop_assert!(signed < 0.0);
        }
        if brute - r1 - r2 > tol {
            prop_assert!(signed > 0.0);
        }
    }
}

#[test]
fn known_capsule_box_cases() {
    let o = Obb::new(
        Vector3::zeros(),
        v(1.0, 2.0, 3.0),
        nalgebra::Matrix3::identity(),
    )
    .expect("box");
    // Straight through the centre along x: the deepest point is the centre, 1 from the
    // nearest (x) faces.
    assert!(
        (o.segment_signed_distance(&seg(v(-5.0, 0.0, 0.0), v(5.0, 0.0, 0.0))) + 1.0).abs() < 1e-12
    );
    // Above the top face.
    assert!(
        (o.segment_signed_distance(&seg(v(0.0, 0.0, 4.0), v(0.0, 0.0, 10.0))) - 1.0).abs() < 1e-12
    );
    // Off an edge: 1 beyond x and 1 beyond y.
    let d = o.segment_signed_distance(&seg(v(2.0, 3.0, -1.0), v(2.0, 3.0, 1.0)));
    assert!((d - 2f64.sqrt()).abs() < 1e-12);
    // Passing diagonally over a corner: the closest point is interior to the segment.
    let d = o.segment_signed_distance(&seg(v(3.0, 2.0, 3.5), v(1.0, 4.0, 3.5)));
    let expected = (v(2.0, 3.0, 3.5) - v(1.0, 2.0, 3.0)).norm();
    assert!((d - expected).abs() < 1e-12, "{d} vs {expected}");
    // A yawed box: rotated 90 degrees, its x extent lies along world y.
    let r = Obb::with_yaw(
        Vector3::zeros(),
        v(1.0, 2.0, 3.0),
        std::f64::consts::FRAC_PI_2,
    )
    .expect("box");
    assert!((r.point_signed_distance(&v(0.0, 1.5, 0.0)) - 0.5).abs() < 1e-12);
    assert!((r.point_signed_distance(&v(1.5, 0.0, 0.0)) + 0.5).abs() < 1e-12);
}

#[test]
fn invalid_boxes_are_rejected() {
    let id = nalgebra::Matrix3::identity();
    assert!(Obb::new(v(f64::NAN, 0.0, 0.0), v(1.0, 1.0, 1.0), id).is_err());
    assert!(Obb::new(Vector3::zeros(), v(-1.0, 1.0, 1.0), id).is_err());
    assert!(Obb::new(Vector3::zeros(), v(1.0, 1.0, 1.0), id * 2.0).is_err());
    assert!(Obb::new(Vector3::zeros(), v(1.0, 1.0, 1.0), -id).is_err());
    assert!(Obb::with_yaw(Vector3::zeros(), v(1.0, 1.0, 1.0), f64::INFINITY).is_err());
}

#[test]
fn known_segment_segment_cases() {
    // Skew perpendicular segments 1 apart.
    let (sq, s, t) = segment_segment_sq(
        &seg(v(-1.0, 0.0, 0.0), v(1.0, 0.0, 0.0)),
        &seg(v(0.0, -1.0, 1.0), v(0.0, 1.0, 1.0)),
    );
    assert!((sq - 1.0).abs() < 1e-15 && (s - 0.5).abs() < 1e-15 && (t - 0.5).abs() < 1e-15);
    // Parallel, overlapping in x, 0.5 apart.
    let (sq, ..) = segment_segment_sq(
        &seg(v(0.0, 0.0, 0.0), v(2.0, 0.0, 0.0)),
        &seg(v(1.0, 0.5, 0.0), v(3.0, 0.5, 0.0)),
    );
    assert!((sq - 0.25).abs() < 1e-15);
    // Collinear with a gap of 1.
    let (sq, ..) = segment_segment_sq(
        &seg(v(0.0, 0.0, 0.0), v(1.0, 0.0, 0.0)),
        &seg(v(2.0, 0.0, 0.0), v(3.0, 0.0, 0.0)),
    );
    assert!((sq - 1.0).abs() < 1e-15);
    // Two points.
    let (sq, ..) = segment_segment_sq(
        &seg(v(0.0, 0.0, 0.0), v(0.0, 0.0, 0.0)),
        &seg(v(0.0, 3.0, 4.0), v(0.0, 3.0, 4.0)),
    );
    assert!((sq - 25.0).abs() < 1e-12);
}
