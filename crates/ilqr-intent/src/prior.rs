//! Priors over (goal, intention, duration) hypotheses for the posterior of eq. 6.7: flat, the
//! target distance prior (eq. 6.8), the second-order Markov intention prior (eq. 6.9) and
//! their product ("Combining for a Full Prior"). All are unnormalised log-densities; the
//! posterior normalises over the candidate set.

use nalgebra::DVector;

use crate::error::{Error, Result};

/// One hypothesis: the trajectory aims at `goal` with `intention` and ends at time
/// `duration` (its total horizon `T`).
#[derive(Debug, Clone, PartialEq)]
pub struct Hypothesis {
    /// The goal state `s_G`.
    pub goal: DVector<f64>,
    /// Index of the intention model.
    pub intention: usize,
    /// Total duration `T` (steps).
    pub duration: usize,
    /// When the duration was inferred (`Candidate::duration == None`) and the inference
    /// `t + round(dist / avgdist)` exceeded the predictor's largest duration, the unclamped
    /// value; `duration` is then the largest duration. `None` otherwise.
    pub clamped_from: Option<usize>,
}

/// What a prior may look at besides the hypothesis.
#[derive(Debug, Clone, Copy)]
pub struct PriorContext<'a> {
    /// The last observed state `s_t`.
    pub current_state: &'a DVector<f64>,
    /// Intentions of the previous sub-activities, oldest first.
    pub previous_intentions: &'a [usize],
}

/// An unnormalised log prior `log P(G, I, T)`; `-inf` rules a hypothesis out.
pub trait Prior: Sync {
    /// Log prior of `h` in context `ctx`.
    fn log_prior(&self, ctx: &PriorContext<'_>, h: &Hypothesis) -> f64;

    /// Checks the prior against the state dimension `n` before use (the predictor calls it
    /// on every posterior). The default accepts everything; [`DistancePrior`] reports a
    /// component `>= n` as [`Error::Index`].
    fn check(&self, state_dim: usize) -> Result<()> {
        let _ = state_dim;
        Ok(())
    }
}

/// The flat prior.
#[derive(Debug, Clone, Copy, Default)]
pub struct FlatPrior;

impl Prior for FlatPrior {
    fn log_prior(&self, _: &PriorContext<'_>, _: &Hypothesis) -> f64 {
        0.0
    }
}

/// Target distance prior, eq. 6.8: `p(s_G | s_t) ∝ exp(-alpha dist(s_t, s_G))`, Euclidean
/// over the state components `dims` (the hand model's positions are `[0, 1, 2]`).
#[derive(Debug, Clone, PartialEq)]
pub struct DistancePrior {
    alpha: f64,
    dims: Vec<usize>,
}

impl DistancePrior {
    /// Strength `alpha >= 0` (finite) over components `dims` (non-empty).
    pub fn new(alpha: f64, dims: Vec<usize>) -> Result<Self> {
        if !(alpha.is_finite() && alpha >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "alpha",
                reason: format!("must be non-negative and finite, got {alpha}"),
            });
        }
        if dims.is_empty() {
            return Err(Error::Empty {
                what: "distance dimensions".into(),
            });
        }
        Ok(Self { alpha, dims })
    }
}

/// Euclidean distance over `dims`; NaN if a component is out of range of either vector
/// (callers check the dimensions first, so this only guards direct misuse).
pub(crate) fn distance(a: &DVector<f64>, b: &DVector<f64>, dims: &[usize]) -> f64 {
    let mut total = 0.0;
    for &i in dims {
        match (a.get(i), b.get(i)) {
            (Some(x), Some(y)) => total += (x - y).powi(2),
            _ => return f64::NAN,
        }
    }
    total.sqrt()
}

impl Prior for DistancePrior {
    /// `-alpha dist(s_t, s_G)`; NaN if a component is out of range (the predictor rejects
    /// that beforehand through [`Prior::check`]).
    fn log_prior(&self, ctx: &PriorContext<'_>, h: &Hypothesis) -> f64 {
        -self.alpha * distance(ctx.current_state, &h.goal, &self.dims)
    }

    fn check(&self, state_dim: usize) -> Result<()> {
        match self.dims.iter().find(|&&i| i >= state_dim) {
            Some(&bad) => Err(Error::Index {
                what: "distance prior component".into(),
                index: bad,
                len: state_dim,
            }),
            None => Ok(()),
        }
    }
}

/// Second-order Markov prior over intentions, eq. 6.9:
/// `p(a_i | a_{i-1}, a_{i-2}) = N(a_{i-2}, a_{i-1}, a_i) / N(a_{i-2}, a_{i-1})` from counts in
/// training sequences, plus optional additive smoothing. With fewer than two previous
/// intentions, or a history never seen, it is uniform.
#[derive(Debug, Clone, PartialEq)]
pub struct MarkovPrior {
    intentions: usize,
    counts: Vec<f64>,
    smoothing: f64,
}

impl MarkovPrior {
    /// Counts triples in `sequences` of intention indices `< intentions`. `smoothing >= 0` is
    /// added to every count (0 reproduces eq. 6.9 exactly). O(total length).
    pub fn from_sequences(
        intentions: usize,
        sequences: &[Vec<usize>],
        smoothing: f64,
    ) -> Result<Self> {
        if intentions == 0 {
            return Err(Error::Empty {
                what: "intention set".into(),
            });
        }
        if !(smoothing.is_finite() && smoothing >= 0.0) {
            return Err(Error::InvalidParameter {
                name: "smoothing",
                reason: format!("must be non-negative and finite, got {smoothing}"),
            });
        }
        let mut counts = vec![0.0; intentions * intentions * intentions];
        for seq in sequences {
            for &i in seq {
                if i >= intentions {
                    return Err(Error::Index {
                        what: "intention in Markov sequence".into(),
                        index: i,
                        len: intentions,
                    });
                }
            }
            for w in seq.windows(3) {
                counts[(w[0] * intentions + w[1]) * intentions + w[2]] += 1.0;
            }
        }
        Ok(Self {
            intentions,
            counts,
            smoothing,
        })
    }

    /// `log p(next | before_last, last)`.
    #[must_use]
    pub fn log_prob(&self, before_last: usize, last: usize, next: usize) -> f64 {
        let n = self.intentions;
        if before_last >= n || last >= n || next >= n {
            return f64::NEG_INFINITY;
        }
        let row = &self.counts[(before_last * n + last) * n..(before_last * n + last + 1) * n];
        let total: f64 = row.iter().sum::<f64>() + self.smoothing * n as f64;
        if total <= 0.0 {
            return -(n as f64).ln();
        }
        ((row[next] + self.smoothing) / total).ln()
    }
}

impl Prior for MarkovPrior {
    fn log_prior(&self, ctx: &PriorContext<'_>, h: &Hypothesis) -> f64 {
        match ctx.previous_intentions {
            [.., before_last, last] => self.log_prob(*before_last, *last, h.intention),
            _ => {
                if h.intention < self.intentions {
                    -(self.intentions as f64).ln()
                } else {
                    f64::NEG_INFINITY
                }
            }
        }
    }
}

/// The product of two priors (sum of log priors).
#[derive(Debug, Clone, PartialEq)]
pub struct ProductPrior<A, B>(pub A, pub B);

impl<A: Prior, B: Prior> Prior for ProductPrior<A, B> {
    fn log_prior(&self, ctx: &PriorContext<'_>, h: &Hypothesis) -> f64 {
        self.0.log_prior(ctx, h) + self.1.log_prior(ctx, h)
    }

    fn check(&self, state_dim: usize) -> Result<()> {
        self.0.check(state_dim)?;
        self.1.check(state_dim)
    }
}
