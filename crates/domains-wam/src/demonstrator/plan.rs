//! The geometric planner: RRT-Connect in joint space (Kuffner and `LaValle`, 2000), optionally
//! constrained to a level hand by projection (Berenson et al.'s `CBiRRT`, 2009), and random
//! shortcutting. Edges are checked with the crate's discrete segment check at the
//! demonstrations' collision resolution.

use nalgebra::{Matrix2, SMatrix, Vector2, Vector3};
use rand::Rng;

use crate::config::{Config, DOF};
use crate::world::CollisionWorld;

/// Keep the can level: the can's axis (fixed in the hand) near the world vertical.
#[derive(Debug, Clone, Copy)]
pub(crate) struct TiltConstraint {
    /// The can axis in end-effector coordinates.
    pub(crate) axis: Vector3<f64>,
    /// Projected nodes: `sin` of the largest tilt.
    pub(crate) node_sin: f64,
    /// Edges: the largest tilt along an edge (radians).
    pub(crate) edge_tilt: f64,
}

/// Planner settings.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Planner<'a> {
    pub(crate) world: &'a CollisionWorld,
    /// Segment-check resolution (metres of arm motion).
    pub(crate) resolution: f64,
    /// Extension step (radians, joint-space Euclidean).
    pub(crate) step: f64,
    /// Samples before giving up.
    pub(crate) max_samples: usize,
    /// Sampling box around start and goal, per joint (radians); a fifth of the samples use
    /// the whole limit box.
    pub(crate) pad: f64,
    pub(crate) tilt: Option<TiltConstraint>,
}

struct Tree {
    nodes: Vec<Config>,
    parent: Vec<usize>,
}

impl Tree {
    fn new(root: Config) -> Self {
        Self {
            nodes: vec![root],
            parent: vec![0],
        }
    }

    fn nearest(&self, q: &Config) -> usize {
        let mut best = (f64::INFINITY, 0);
        for (i, n) in self.nodes.iter().enumerate() {
            let d = n.distance(q);
            if d < best.0 {
                best = (d, i);
            }
        }
        best.1
    }

    /// Root-to-node path.
    fn path_to(&self, mut i: usize) -> Vec<Config> {
        let mut out = vec![self.nodes[i]];
        while i != 0 {
            i = self.parent[i];
            out.push(self.nodes[i]);
        }
        out.reverse();
        out
    }
}

enum Extend {
    Trapped,
    Advanced(usize),
    Reached(usize),
}

impl Planner<'_> {
    /// The can's tilt (radians) at `q`.
    fn tilt_at(&self, c: &TiltConstraint, q: &Config) -> f64 {
        let v = self.world.arm().frames(q).end_effector().rotation * c.axis;
        v.z.clamp(-1.0, 1.0).acos()
    }

    /// Projects `q` onto the level-hand set by damped Gauss-Newton on the can axis's
    /// horizontal components (`dv/dq_i = z_i x v`), within the joint limits.
    fn project(&self, c: &TiltConstraint, q: &Config) -> Option<Config> {
        let arm = self.world.arm();
        let mut x = *q.as_array();
        for _ in 0..30 {
            let cfg = arm.limits().clamp(&Config::new(x).ok()?);
            x = *cfg.as_array();
            let frames = arm.frames(&cfg);
            let v = frames.end_effector().rotation * c.axis;
            if v.z > 0.0 && v.x.hypot(v.y) <= c.node_sin {
                return Some(cfg);
            }
            let mut j = SMatrix::<f64, 2, DOF>::zeros();
            for i in 0..DOF {
                let dv = frames.frame(i).z_axis().cross(&v);
                j[(0, i)] = dv.x;
                j[(1, i)] = dv.y;
            }
            let e = Vector2::new(v.x, v.y);
            let a = j * j.transpose() + Matrix2::identity() * 1e-4;
            let y = a.cholesky()?.solve(&e);
            let dq = j.transpose() * y;
            for i in 0..DOF {
                x[i] -= dq[i];
            }
        }
        None
    }

    /// Whether the segment is collision-free (interior at the resolution; the endpoints are
    /// checked by the caller) and, under the constraint, level enough along its length.
    pub(crate) fn edge_ok(&self, a: &Config, b: &Config) -> bool {
        // The tilt first: one forward kinematics per 0.05 rad, against about five collision
        // checks in the same stretch at 1 cm.
        if let Some(c) = &self.tilt {
            let n = (a.distance(b) / 0.05).ceil().max(1.0) as usize;
            if !(1..n).all(|k| self.tilt_at(c, &a.lerp(b, k as f64 / n as f64)) <= c.edge_tilt) {
                return false;
            }
        }
        self.world.motion_free(a, b, self.resolution)
    }

    fn sample<R: Rng>(&self, lo: &[f64; DOF], hi: &[f64; DOF], rng: &mut R) -> Config {
        let limits = self.world.arm().limits();
        if rng.random_bool(0.2) {
            return limits.sample(rng);
        }
        let mut q = [0.0; DOF];
        for i in 0..DOF {
            q[i] = rng.random_range(lo[i]..=hi[i]);
        }
        limits.clamp(&Config::new(q).unwrap_or(Config::ZERO))
    }

    fn extend(&self, tree: &mut Tree, target: &Config) -> Extend {
        let near = tree.nearest(target);
        let from = tree.nodes[near];
        let dist = from.distance(target);
        let mut q = if dist <= self.step {
            *target
        } else {
            from.lerp(target, self.step / dist)
        };
        if let Some(c) = &self.tilt {
            match self.project(c, &q) {
                Some(p) => q = p,
                None => return Extend::Trapped,
            }
        }
        if q.distance(&from) < 1e-6 || !self.world.is_valid(&q) || !self.edge_ok(&from, &q) {
            return Extend::Trapped;
        }
        tree.nodes.push(q);
        tree.parent.push(near);
        let id = tree.nodes.len() - 1;
        if q.distance(target) < 1e-9 {
            Extend::Reached(id)
        } else {
            Extend::Advanced(id)
        }
    }

    /// A collision-free path from `a` to `b` (both valid), or `None` within the sample budget.
    pub(crate) fn rrt_connect<R: Rng>(
        &self,
        a: &Config,
        b: &Config,
        rng: &mut R,
    ) -> Option<Vec<Config>> {
        if self.edge_ok(a, b) {
            return Some(vec![*a, *b]);
        }
        let limits = self.world.arm().limits();
        let (mut lo, mut hi) = ([0.0; DOF], [0.0; DOF]);
        for i in 0..DOF {
            lo[i] = (a.get(i).min(b.get(i)) - self.pad).max(limits.lower()[i]);
            hi[i] = (a.get(i).max(b.get(i)) + self.pad).min(limits.upper()[i]);
        }
        let mut trees = [Tree::new(*a), Tree::new(*b)];
        for i in 0..self.max_samples {
            let target = self.sample(&lo, &hi, rng);
            let (ta, tb) = if i % 2 == 0 { (0, 1) } else { (1, 0) };
            let new = match self.extend(&mut trees[ta], &target) {
                Extend::Trapped => continue,
                Extend::Advanced(id) | Extend::Reached(id) => id,
            };
            let q_new = trees[ta].nodes[new];
            // Connect: grow the other tree towards the new node until blocked or joined.
            let mut joined = None;
            for _ in 0..200 {
                match self.extend(&mut trees[tb], &q_new) {
                    Extend::Trapped => break,
                    Extend::Advanced(_) => {}
                    Extend::Reached(id) => {
                        joined = Some(id);
                        break;
                    }
                }
            }
            if let Some(other) = joined {
                let mut first = trees[ta].path_to(new);
                let mut second = trees[tb].path_to(other);
                second.reverse();
                second.remove(0); // the shared node
                first.extend(second);
                if ta == 1 {
                    first.reverse();
                }
                return Some(first);
            }
        }
        None
    }

    /// Random shortcutting: `rounds` times, two random points along the path (by joint-space
    /// arc length) are joined by a straight segment when it is free (and level enough).
    pub(crate) fn shortcut<R: Rng>(
        &self,
        mut path: Vec<Config>,
        rounds: usize,
        rng: &mut R,
    ) -> Vec<Config> {
        for _ in 0..rounds {
            if path.len() < 3 {
                break;
            }
            let lengths: Vec<f64> = path.windows(2).map(|w| w[0].distance(&w[1])).collect();
            let total: f64 = lengths.iter().sum();
            if total <= 0.0 {
                break;
            }
            let (mut s1, mut s2) = (rng.random_range(0.0..total), rng.random_range(0.0..total));
            if s1 > s2 {
                std::mem::swap(&mut s1, &mut s2);
            }
            let locate = |s: f64| -> (usize, Config) {
                let mut left = s;
                for (i, len) in lengths.iter().enumerate() {
                    if left <= *len {
                        let f = if *len > 0.0 { left / len } else { 0.0 };
                        return (i, path[i].lerp(&path[i + 1], f));
                    }
                    left -= len;
                }
                (lengths.len() - 1, path[path.len() - 1])
            };
            let (i1, p1) = locate(s1);
            let (i2, p2) = locate(s2);
            if i1 == i2 {
                continue;
            }
            let level = |q: &Config| {
                self.tilt
                    .as_ref()
                    .is_none_or(|c| self.tilt_at(c, q) <= c.edge_tilt)
            };
            if !(self.world.is_valid(&p1)
                && self.world.is_valid(&p2)
                && level(&p1)
                && level(&p2)
                && self.edge_ok(&p1, &p2))
            {
                continue;
            }
            let mut next = path[..=i1].to_vec();
            next.push(p1);
            next.push(p2);
            next.extend_from_slice(&path[i2 + 1..]);
            next.dedup_by(|a, b| a.distance(b) < 1e-12);
            path = next;
        }
        path
    }
}
