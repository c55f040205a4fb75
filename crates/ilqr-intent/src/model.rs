//! Model types: linear-Gaussian dynamics, quadratic costs on `x = [a; s]` and on the final
//! state's deviation from a goal, and sparsity masks (thesis eqs. 6.1–6.2, in cost form with a
//! factor 1/2; see `docs/inverse-lqr.md`).

use nalgebra::{DMatrix, DVector};
use serde::{Deserialize, Serialize};

use crate::error::{Definiteness, Error, Result};

/// Relative tolerance for symmetry and semi-definiteness checks.
pub(crate) const SYMMETRY_TOLERANCE: f64 = 1e-9;

/// [`Error::Shape`] naming `what` unless `m` is `rows x cols`. O(1).
pub fn check_shape(what: &str, m: &DMatrix<f64>, rows: usize, cols: usize) -> Result<()> {
    if m.nrows() == rows && m.ncols() == cols {
        Ok(())
    } else {
        Err(Error::Shape {
            what: what.to_owned(),
            got_rows: m.nrows(),
            got_cols: m.ncols(),
            expected_rows: rows,
            expected_cols: cols,
        })
    }
}

/// [`Error::Shape`] naming `what` unless `v` has length `len`. O(1).
pub fn check_len(what: &str, v: &DVector<f64>, len: usize) -> Result<()> {
    if v.len() == len {
        Ok(())
    } else {
        Err(Error::Shape {
            what: what.to_owned(),
            got_rows: v.len(),
            got_cols: 1,
            expected_rows: len,
            expected_cols: 1,
        })
    }
}

/// [`Error::NonFinite`] naming `what` and the first offending entry unless every entry of `m`
/// is finite. O(rows cols).
pub fn check_finite<R: nalgebra::Dim, C: nalgebra::Dim, S>(
    what: &str,
    m: &nalgebra::Matrix<f64, R, C, S>,
) -> Result<()>
where
    S: nalgebra::RawStorage<f64, R, C>,
{
    for j in 0..m.ncols() {
        for i in 0..m.nrows() {
            if !m[(i, j)].is_finite() {
                return Err(Error::NonFinite {
                    what: what.to_owned(),
                    row: i,
                    col: j,
                });
            }
        }
    }
    Ok(())
}

/// [`Error::NotSymmetric`] naming `what` and the worst entry unless `m` is symmetric up to a
/// relative tolerance of 1e-9 (of `1 + max |m_ij|`); [`Error::Shape`] if `m` is not square.
/// O(dim^2).
pub fn check_symmetric(what: &str, m: &DMatrix<f64>) -> Result<()> {
    check_shape(what, m, m.nrows(), m.nrows())?;
    let scale = 1.0 + m.amax();
    let mut worst = (0, 0, 0.0);
    for i in 0..m.nrows() {
        for j in (i + 1)..m.ncols() {
            let gap = (m[(i, j)] - m[(j, i)]).abs();
            if gap > worst.2 {
                worst = (i, j, gap);
            }
        }
    }
    if worst.2 > SYMMETRY_TOLERANCE * scale {
        return Err(Error::NotSymmetric {
            what: what.to_owned(),
            row: worst.0,
            col: worst.1,
            gap: worst.2,
        });
    }
    Ok(())
}

/// Smallest eigenvalue of a symmetric matrix (`+inf` for an empty one, NaN for a non-square
/// one). O(dim^3).
#[must_use]
pub fn min_eigenvalue(m: &DMatrix<f64>) -> f64 {
    if m.is_empty() {
        return f64::INFINITY;
    }
    if !m.is_square() {
        return f64::NAN;
    }
    m.clone().symmetric_eigenvalues().min()
}

/// [`Error::NotPositiveDefinite`] (semi-definite kind) naming `what` unless the symmetric `m`
/// has no eigenvalue below `-1e-9 (1 + max |m_ij|)`; [`Error::Shape`] if `m` is not square.
/// O(dim^3).
pub fn check_psd(what: &str, m: &DMatrix<f64>) -> Result<()> {
    check_shape(what, m, m.nrows(), m.nrows())?;
    let lo = min_eigenvalue(m);
    if lo < -SYMMETRY_TOLERANCE * (1.0 + m.amax()) {
        return Err(Error::NotPositiveDefinite {
            what: what.to_owned(),
            kind: Definiteness::SemiDefinite,
            min_eigenvalue: lo,
        });
    }
    Ok(())
}

/// Linear-Gaussian dynamics `s' = A s + B a + w`, `w ~ N(0, Sigma)`.
///
/// `Sigma` may be singular (e.g. the hand model's constant state component has no noise).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Dynamics {
    a: DMatrix<f64>,
    b: DMatrix<f64>,
    sigma: DMatrix<f64>,
    /// A square root `R` with `R R^T = Sigma`, for sampling.
    sigma_sqrt: DMatrix<f64>,
}

impl Dynamics {
    /// Validated dynamics: `a` is `n x n`, `b` is `n x m` (`m >= 1`), `sigma` is `n x n`
    /// symmetric positive semi-definite; all finite. O(n^3) (one eigendecomposition).
    pub fn new(a: DMatrix<f64>, b: DMatrix<f64>, sigma: DMatrix<f64>) -> Result<Self> {
        let n = a.nrows();
        if n == 0 {
            return Err(Error::InvalidParameter {
                name: "A",
                reason: "state dimension must be at least 1".into(),
            });
        }
        check_shape("A", &a, n, n)?;
        if b.ncols() == 0 {
            return Err(Error::InvalidParameter {
                name: "B",
                reason: "action dimension must be at least 1".into(),
            });
        }
        check_shape("B", &b, n, b.ncols())?;
        check_shape("Sigma", &sigma, n, n)?;
        check_finite("A", &a)?;
        check_finite("B", &b)?;
        check_finite("Sigma", &sigma)?;
        check_symmetric("Sigma", &sigma)?;
        check_psd("Sigma", &sigma)?;
        let eig = sigma.clone().symmetric_eigen();
        let roots = eig.eigenvalues.map(|l| l.max(0.0).sqrt());
        let sigma_sqrt = &eig.eigenvectors * DMatrix::from_diagonal(&roots);
        Ok(Self {
            a,
            b,
            sigma,
            sigma_sqrt,
        })
    }

    /// State dimension `n`.
    #[must_use]
    pub fn state_dim(&self) -> usize {
        self.a.nrows()
    }

    /// Action dimension `m`.
    #[must_use]
    pub fn action_dim(&self) -> usize {
        self.b.ncols()
    }

    /// The state matrix `A` (`n x n`).
    #[must_use]
    pub fn a(&self) -> &DMatrix<f64> {
        &self.a
    }

    /// The action matrix `B` (`n x m`).
    #[must_use]
    pub fn b(&self) -> &DMatrix<f64> {
        &self.b
    }

    /// The process noise covariance `Sigma` (`n x n`).
    #[must_use]
    pub fn sigma(&self) -> &DMatrix<f64> {
        &self.sigma
    }

    /// A square root `R` of `Sigma` (`R R^T = Sigma`).
    #[must_use]
    pub fn sigma_sqrt(&self) -> &DMatrix<f64> {
        &self.sigma_sqrt
    }

    /// `[B A]` (`n x (m+n)`): `s' = [B A] x + w` for `x = [a; s]`.
    pub(crate) fn stacked(&self) -> DMatrix<f64> {
        let (n, na) = (self.state_dim(), self.action_dim());
        let mut w = DMatrix::zeros(n, n + na);
        w.view_mut((0, 0), (n, na)).copy_from(&self.b);
        w.view_mut((0, na), (n, n)).copy_from(&self.a);
        w
    }
}

/// Which entries of a symmetric parameter matrix are trained. Entries outside the mask keep
/// their initial values during fitting (the thesis fixes them at zero).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Mask {
    dim: usize,
    free: Vec<bool>,
}

impl Mask {
    /// Every entry of a `dim x dim` matrix is free.
    #[must_use]
    pub fn full(dim: usize) -> Self {
        Self {
            dim,
            free: vec![true; dim * dim],
        }
    }

    /// Only entries `(i, j)` with both `i` and `j` in `indices` are free (a principal
    /// submatrix). Positive semi-definite projection is exact for such masks.
    pub fn principal(dim: usize, indices: &[usize]) -> Result<Self> {
        let mut on = vec![false; dim];
        for &i in indices {
            if i >= dim {
                return Err(Error::Index {
                    what: "mask".into(),
                    index: i,
                    len: dim,
                });
            }
            on[i] = true;
        }
        Ok(Self::from_fn(dim, |i, j| on[i] && on[j]))
    }

    /// A mask from a predicate, symmetrised (an entry is free if `f(i, j)` or `f(j, i)`).
    #[must_use]
    pub fn from_fn(dim: usize, f: impl Fn(usize, usize) -> bool) -> Self {
        let mut free = vec![false; dim * dim];
        for i in 0..dim {
            for j in 0..dim {
                free[i * dim + j] = f(i, j) || f(j, i);
            }
        }
        Self { dim, free }
    }

    /// Matrix dimension.
    #[must_use]
    pub fn dim(&self) -> usize {
        self.dim
    }

    /// Whether entry `(i, j)` is trained (`false` outside the mask's `dim x dim`).
    #[must_use]
    pub fn is_free(&self, i: usize, j: usize) -> bool {
        i < self.dim && j < self.dim && self.free[i * self.dim + j]
    }

    /// Free entries of the upper triangle `(i, j)`, `i <= j`, row by row: the fitted
    /// parameters.
    #[must_use]
    pub fn upper_entries(&self) -> Vec<(usize, usize)> {
        let mut out = Vec::new();
        for i in 0..self.dim {
            for j in i..self.dim {
                if self.is_free(i, j) {
                    out.push((i, j));
                }
            }
        }
        out
    }
}

/// A MaxEnt LQR model: dynamics plus the cost matrices.
///
/// Stage cost `(1/2) x^T M x` with `x = [a; s]` (actions first, as in eq. 6.1), final cost
/// `(1/2) (s_T - s_G)^T M_f (s_T - s_G)` (eq. 6.2). The thesis writes both without the 1/2:
/// its `M` is our `M / 2`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LqrModel {
    dynamics: Dynamics,
    m: DMatrix<f64>,
    m_f: DMatrix<f64>,
}

impl LqrModel {
    /// Validated model: `m` is `(m+n) x (m+n)` symmetric with a positive definite action block
    /// `M_aa` (so the soft policy exists at every step), `m_f` is `n x n` symmetric positive
    /// semi-definite; all finite. O((m+n)^3).
    pub fn new(dynamics: Dynamics, m: DMatrix<f64>, m_f: DMatrix<f64>) -> Result<Self> {
        let (n, na) = (dynamics.state_dim(), dynamics.action_dim());
        check_shape("M", &m, n + na, n + na)?;
        check_shape("M_f", &m_f, n, n)?;
        check_finite("M", &m)?;
        check_finite("M_f", &m_f)?;
        check_symmetric("M", &m)?;
        check_symmetric("M_f", &m_f)?;
        check_psd("M_f", &m_f)?;
        let maa = m.view((0, 0), (na, na)).into_owned();
        if maa.clone().cholesky().is_none() {
            return Err(Error::NotPositiveDefinite {
                what: "M action block M_aa".into(),
                kind: Definiteness::Definite,
                min_eigenvalue: min_eigenvalue(&maa),
            });
        }
        Ok(Self { dynamics, m, m_f })
    }

    /// The dynamics.
    #[must_use]
    pub fn dynamics(&self) -> &Dynamics {
        &self.dynamics
    }

    /// The stage cost matrix `M` on `x = [a; s]`.
    #[must_use]
    pub fn m(&self) -> &DMatrix<f64> {
        &self.m
    }

    /// The final cost matrix `M_f`.
    #[must_use]
    pub fn m_f(&self) -> &DMatrix<f64> {
        &self.m_f
    }

    /// State dimension `n`.
    #[must_use]
    pub fn state_dim(&self) -> usize {
        self.dynamics.state_dim()
    }

    /// Action dimension `m`.
    #[must_use]
    pub fn action_dim(&self) -> usize {
        self.dynamics.action_dim()
    }

    /// Stage cost `(1/2) x^T M x` at state `s` (length `n`) and action `a` (length `m`)
    /// (eq. 6.1 in cost form). [`Error::Shape`] on a wrong length. O((m+n)^2).
    pub fn stage_cost(&self, s: &DVector<f64>, a: &DVector<f64>) -> Result<f64> {
        check_len("state", s, self.state_dim())?;
        check_len("action", a, self.action_dim())?;
        let x = stack(a, s);
        Ok(0.5 * x.dot(&(&self.m * &x)))
    }

    /// Final cost `(1/2) (s - g)^T M_f (s - g)` (eq. 6.2 in cost form); both of length `n`.
    /// [`Error::Shape`] on a wrong length. O(n^2).
    pub fn final_cost(&self, s: &DVector<f64>, goal: &DVector<f64>) -> Result<f64> {
        check_len("state", s, self.state_dim())?;
        check_len("goal", goal, self.state_dim())?;
        let e = s - goal;
        Ok(0.5 * e.dot(&(&self.m_f * &e)))
    }
}

/// `[a; s]`.
pub(crate) fn stack(a: &DVector<f64>, s: &DVector<f64>) -> DVector<f64> {
    let mut x = DVector::zeros(a.len() + s.len());
    x.rows_mut(0, a.len()).copy_from(a);
    x.rows_mut(a.len(), s.len()).copy_from(s);
    x
}
