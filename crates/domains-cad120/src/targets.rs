//! Target sampling (thesis, "Target Sampling"): per intention, a Gaussian over the training
//! endpoints of the active hand relative to the target's anchor (the target object, or the head
//! for eating and drinking); for placing, which has no target object, a Gaussian over the
//! absolute endpoints (the placeable surface region of the scene). Candidate targets for a test
//! segment are the anchor plus samples of the offset Gaussian.

use nalgebra::{Matrix3, Vector3};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use crate::error::{Error, Result};
use crate::intentions::{Intention, NUM_INTENTIONS};
use crate::preprocess::HandSegment;

/// Whether a Gaussian is over offsets from an anchor or over absolute endpoints.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum EndpointFrame {
    /// `endpoint - anchor`.
    Offset,
    /// The endpoint itself.
    Absolute,
}

/// A 3-D Gaussian with its Cholesky factor.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Gaussian3 {
    /// Mean.
    pub mean: Vector3<f64>,
    /// Covariance (regularised).
    pub cov: Matrix3<f64>,
    /// Lower Cholesky factor of `cov`.
    pub chol: Matrix3<f64>,
    /// Number of endpoints it was fitted to.
    pub count: usize,
}

impl Gaussian3 {
    /// Maximum-likelihood fit plus `ridge` on the diagonal (keeps a few coincident points
    /// positive definite).
    pub fn fit(points: &[Vector3<f64>], ridge: f64) -> Result<Self> {
        if points.is_empty() {
            return Err(Error::Empty {
                what: "endpoints to fit a Gaussian".into(),
            });
        }
        let n = points.len() as f64;
        let mean = points.iter().sum::<Vector3<f64>>() / n;
        let mut cov = points
            .iter()
            .map(|p| (p - mean) * (p - mean).transpose())
            .sum::<Matrix3<f64>>()
            / n;
        cov += Matrix3::identity() * ridge;
        let chol = nalgebra::Cholesky::new(cov)
            .ok_or_else(|| Error::Empty {
                what: "a positive-definite endpoint covariance".into(),
            })?
            .l();
        Ok(Self {
            mean,
            cov,
            chol,
            count: points.len(),
        })
    }

    /// A draw.
    pub fn sample(&self, rng: &mut impl Rng) -> Vector3<f64> {
        let z = Vector3::from_fn(|_, _| {
            let u1: f64 = 1.0 - rng.random::<f64>();
            let u2: f64 = rng.random();
            (-2.0 * u1.ln()).sqrt() * (2.0 * std::f64::consts::PI * u2).cos()
        });
        self.mean + self.chol * z
    }

    /// Log density at `x`.
    #[must_use]
    pub fn log_density(&self, x: &Vector3<f64>) -> f64 {
        let d = x - self.mean;
        let y = self
            .chol
            .solve_lower_triangular(&d)
            .unwrap_or_else(|| Vector3::repeat(f64::INFINITY));
        let log_det: f64 = (0..3).map(|i| self.chol[(i, i)].ln()).sum::<f64>() * 2.0;
        -0.5 * (y.norm_squared() + log_det + 3.0 * (2.0 * std::f64::consts::PI).ln())
    }
}

/// Per-intention endpoint Gaussians.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TargetModel {
    /// Index = [`Intention::index`]; `None` where training had no segment of the intention.
    pub gaussians: Vec<Option<(EndpointFrame, Gaussian3)>>,
}

impl TargetModel {
    /// Fits on training segments. An intention uses offsets from its anchor when at least half
    /// its segments have an anchor (those without are ignored), absolute endpoints otherwise.
    /// `ridge` (m^2, finite, >= 0; e.g. `1e-4`, a 1 cm floor) regularises the covariances.
    pub fn fit(segments: &[HandSegment], ridge: f64) -> Result<Self> {
        if !(ridge.is_finite() && ridge >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "ridge",
                reason: format!("must be finite and non-negative, got {ridge}"),
            });
        }
        let mut gaussians = Vec::with_capacity(NUM_INTENTIONS);
        for intention in Intention::ALL {
            let segs: Vec<&HandSegment> = segments
                .iter()
                .filter(|s| s.intention == intention)
                .collect();
            if segs.is_empty() {
                gaussians.push(None);
                continue;
            }
            let anchored = segs.iter().filter(|s| s.anchor.is_some()).count();
            let (frame, pts): (EndpointFrame, Vec<Vector3<f64>>) =
                if 2 * anchored >= segs.len() && anchored > 0 {
                    let pts = segs
                        .iter()
                        .filter_map(|s| {
                            s.anchor
                                .map(|a| Vector3::from(s.endpoint()) - Vector3::from(a))
                        })
                        .collect();
                    (EndpointFrame::Offset, pts)
                } else {
                    (
                        EndpointFrame::Absolute,
                        segs.iter().map(|s| Vector3::from(s.endpoint())).collect(),
                    )
                };
            gaussians.push(Some((frame, Gaussian3::fit(&pts, ridge.max(1e-12))?)));
        }
        Ok(Self { gaussians })
    }

    /// The fitted Gaussian of an intention.
    #[must_use]
    pub fn get(&self, intention: Intention) -> Option<&(EndpointFrame, Gaussian3)> {
        self.gaussians
            .get(intention.index())
            .and_then(Option::as_ref)
    }

    /// `n` candidate targets (metres) for an intention: anchor + offset draws, or absolute
    /// draws. An offset model needs the anchor.
    pub fn sample(
        &self,
        intention: Intention,
        anchor: Option<[f64; 3]>,
        n: usize,
        rng: &mut impl Rng,
    ) -> Result<Vec<[f64; 3]>> {
        let (_, g) = self.gaussian(intention)?;
        let base = self.base(intention, anchor)?;
        Ok((0..n).map(|_| Self::place(base, g.sample(rng))).collect())
    }

    /// The fitted Gaussian of an intention, or the error naming it.
    fn gaussian(&self, intention: Intention) -> Result<&(EndpointFrame, Gaussian3)> {
        self.get(intention).ok_or_else(|| Error::Empty {
            what: format!("training endpoints of intention {intention}"),
        })
    }

    /// What the draws of an intention's Gaussian are added to: the anchor for an offset
    /// model (which needs one), the origin for an absolute one.
    pub fn base(&self, intention: Intention, anchor: Option<[f64; 3]>) -> Result<[f64; 3]> {
        match (self.gaussian(intention)?.0, anchor) {
            (EndpointFrame::Absolute, _) => Ok([0.0; 3]),
            (EndpointFrame::Offset, Some(a)) => Ok(a),
            (EndpointFrame::Offset, None) => Err(Error::Empty {
                what: format!("anchor for the targets of {intention}"),
            }),
        }
    }

    /// A target from its base ([`TargetModel::base`]) and a draw of the Gaussian.
    #[must_use]
    pub fn place(base: [f64; 3], draw: Vector3<f64>) -> [f64; 3] {
        let x = Vector3::from(base) + draw;
        [x[0], x[1], x[2]]
    }

    /// The `n` draws of [`TargetModel::sample_seeded`] before they are placed: for every
    /// anchor, `sample_seeded(i, anchor, n, seed)[k] == place(base(i, anchor)?, draws[k])`
    /// bit for bit. Lets a caller draw once and re-anchor as the anchor moves. O(n).
    pub fn draws_seeded(
        &self,
        intention: Intention,
        n: usize,
        seed: u64,
    ) -> Result<Vec<Vector3<f64>>> {
        let (_, g) = self.gaussian(intention)?;
        let mut rng = ChaCha8Rng::seed_from_u64(seed);
        Ok((0..n).map(|_| g.sample(&mut rng)).collect())
    }

    /// [`TargetModel::sample`] with its own `ChaCha8Rng` from `seed`.
    pub fn sample_seeded(
        &self,
        intention: Intention,
        anchor: Option<[f64; 3]>,
        n: usize,
        seed: u64,
    ) -> Result<Vec<[f64; 3]>> {
        self.sample(intention, anchor, n, &mut ChaCha8Rng::seed_from_u64(seed))
    }
}
