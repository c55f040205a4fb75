//! Fitting `M`, `M_f` and `M_w` to demonstrations with their waypoints: masked maximum
//! likelihood with L1 by ilqr-intent's accelerated Adagrad loop
//! ([`ilqr_intent::ValidFitParams::descend`]), projections that keep `M_f` and `M_w` positive
//! semi-definite and the action block `M_aa` positive definite, and back-off when an iterate
//! leaves the domain (some `C_aa` not positive definite).

use ilqr_intent::fit::clip_psd;
use ilqr_intent::model::min_eigenvalue;
use ilqr_intent::{Evaluation, LqrModel, Mask, QuadraticPass, ValidFitParams};
use nalgebra::DMatrix;
use serde::{Deserialize, Serialize};

use crate::error::Result;
use crate::gradient::{Gradient, Stats, gradient_with_stats};
use crate::model::{WaypointDemo, WaypointModel};

/// What to fit: the starting model (its dynamics are kept; entries outside the masks keep
/// their starting values) and the masks of trained entries of `M`, `M_f` and `M_w`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(try_from = "SpecData", into = "SpecData")]
pub struct WaypointFitSpec {
    initial: WaypointModel,
    mask_m: Mask,
    mask_f: Mask,
    mask_w: Mask,
}

/// The serialised form of [`WaypointFitSpec`], validated on deserialisation.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
struct SpecData {
    initial: WaypointModel,
    mask_m: Mask,
    mask_f: Mask,
    mask_w: Mask,
}

impl TryFrom<SpecData> for WaypointFitSpec {
    type Error = crate::error::Error;

    fn try_from(d: SpecData) -> Result<Self> {
        Self::new(d.initial, d.mask_m, d.mask_f, d.mask_w)
    }
}

impl From<WaypointFitSpec> for SpecData {
    fn from(s: WaypointFitSpec) -> Self {
        Self {
            initial: s.initial,
            mask_m: s.mask_m,
            mask_f: s.mask_f,
            mask_w: s.mask_w,
        }
    }
}

/// A fitted waypoint model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct WaypointFit {
    /// The fitted model.
    pub model: WaypointModel,
    /// Total training log-likelihood of the returned model.
    pub log_likelihood: f64,
    /// Number of demonstrated steps (actions) trained on.
    pub steps: usize,
    /// The regularised objective (negative log-likelihood per step + L1) at each iteration's
    /// look-ahead point (on the minibatch when batching).
    pub trace: Vec<f64>,
    /// Iterations whose look-ahead point left the domain and was backed off.
    pub backoffs: usize,
}

impl WaypointFitSpec {
    /// Validated spec: mask dimensions `m+n`, `n` and `n`
    /// ([`ilqr_intent::Error::InvalidParameter`] otherwise). O(1).
    pub fn new(initial: WaypointModel, mask_m: Mask, mask_f: Mask, mask_w: Mask) -> Result<Self> {
        let (n, na) = (initial.state_dim(), initial.action_dim());
        for (name, mask, dim) in [
            ("mask_m", &mask_m, n + na),
            ("mask_f", &mask_f, n),
            ("mask_w", &mask_w, n),
        ] {
            if mask.dim() != dim {
                return Err(ilqr_intent::Error::InvalidParameter {
                    name,
                    reason: format!("dimension {} but the matrix is {dim}x{dim}", mask.dim()),
                }
                .into());
            }
        }
        Ok(Self {
            initial,
            mask_m,
            mask_f,
            mask_w,
        })
    }

    /// The starting model. O(1).
    #[must_use]
    pub fn initial(&self) -> &WaypointModel {
        &self.initial
    }

    /// The mask of trained entries of `M`. O(1).
    #[must_use]
    pub fn mask_m(&self) -> &Mask {
        &self.mask_m
    }

    /// The mask of trained entries of `M_f`. O(1).
    #[must_use]
    pub fn mask_f(&self) -> &Mask {
        &self.mask_f
    }

    /// The mask of trained entries of `M_w`. O(1).
    #[must_use]
    pub fn mask_w(&self) -> &Mask {
        &self.mask_w
    }

    /// Fits the model to `demos` with ilqr-intent's fitting parameters and loop
    /// ([`ValidFitParams::descend`]): learning rate, momentum, L1 per step on the trained
    /// entries in cost units (each entry times the RMS of its feature), iterations, minibatch
    /// size and seed, the eigenvalue floor of `M_aa`.
    ///
    /// `C_aa > 0` is always checked for the training demonstrations' waypoint timings. With
    /// `check_horizon = Some(h)`, each iterate must also pass the waypoint-free backward pass
    /// of its `(M, M_f)` to `max(h, longest demonstration)`; since `M_w >= 0` only increases
    /// every `D_k` and so every `C_aa`, that guarantees a positive definite `C_aa` for *any*
    /// waypoint timing up to that horizon.
    ///
    /// The statistics are gathered once (O(total steps (m+n)^2); per minibatch when
    /// batching); each iteration costs one backward pass and one aggregated moment recursion
    /// per distinct waypoint timing, O(T (m+n)^3), plus O(T n (n + m)) per demonstration.
    pub fn fit(&self, params: &ValidFitParams, demos: &[WaypointDemo]) -> Result<WaypointFit> {
        let p = params.params();
        let all = Stats::new(&self.initial, demos.iter().collect())?;
        let layout = Layout::new(self, demos, p.min_action_eigenvalue);
        let check_horizon = p.check_horizon.map(|h| h.max(all.horizon()));
        let theta = layout.pack([self.initial.m(), self.initial.m_f(), self.initial.m_w()]);
        let run = params.descend(
            theta,
            demos.len(),
            &all,
            |indices| Stats::new(&self.initial, indices.iter().map(|&i| &demos[i]).collect()),
            |x| layout.project(x),
            |set, theta| evaluate(&layout, theta, set, p.l1, check_horizon),
        )?;
        Ok(WaypointFit {
            model: layout.model(&run.theta)?,
            log_likelihood: run.log_likelihood,
            steps: all.steps(),
            trace: run.trace,
            backoffs: run.backoffs,
        })
    }
}

/// The three parameter matrices, in the order `M`, `M_f`, `M_w`.
type Blocks = [DMatrix<f64>; 3];

/// Parameter vector <-> matrices.
struct Layout<'a> {
    spec: &'a WaypointFitSpec,
    /// Free upper-triangle entries of `M`, `M_f`, `M_w`.
    entries: [Vec<(usize, usize)>; 3],
    /// Per-parameter scale: the root mean square of its feature over the demonstrations, so
    /// that parameters are optimised in units of cost per step (as in ilqr-intent).
    scale: Vec<f64>,
    floor: f64,
}

impl<'a> Layout<'a> {
    fn new(spec: &'a WaypointFitSpec, demos: &[WaypointDemo], floor: f64) -> Self {
        let entries = [
            spec.mask_m.upper_entries(),
            spec.mask_f.upper_entries(),
            spec.mask_w.upper_entries(),
        ];
        let scale = feature_scales(&entries, demos);
        Self {
            spec,
            entries,
            scale,
            floor,
        }
    }

    fn pack(&self, mats: [&DMatrix<f64>; 3]) -> Vec<f64> {
        self.entries
            .iter()
            .zip(mats)
            .flat_map(|(entries, m)| entries.iter().map(move |&(i, j)| m[(i, j)]))
            .zip(&self.scale)
            .map(|(v, s)| v * s)
            .collect()
    }

    fn unpack(&self, theta: &[f64]) -> Blocks {
        let init = &self.spec.initial;
        let mut mats = [init.m().clone(), init.m_f().clone(), init.m_w().clone()];
        let mut at = 0;
        for (entries, m) in self.entries.iter().zip(&mut mats) {
            for &(i, j) in entries {
                let v = theta[at] / self.scale[at];
                m[(i, j)] = v;
                m[(j, i)] = v;
                at += 1;
            }
        }
        mats
    }

    /// `M_f` and `M_w` projected onto the PSD cone (eigenvalue clipping; fixed entries
    /// restored, exact for principal masks) and `M_aa` lifted to the eigenvalue floor on its
    /// free diagonal; `M` itself is not forced PSD (ilqr-intent's reasons).
    fn project(&self, theta: &mut [f64]) {
        let [m, mut mf, mut mw] = self.unpack(theta);
        clip_psd(&mut mf);
        clip_psd(&mut mw);
        let packed = self.pack([&m, &mf, &mw]);
        let [mut m, mf, mw] = self.unpack(&packed);
        let na = self.spec.initial.action_dim();
        let lo = min_eigenvalue(&m.view((0, 0), (na, na)).into_owned());
        if lo < self.floor {
            for i in 0..na {
                if self.spec.mask_m.is_free(i, i) {
                    m[(i, i)] += self.floor - lo;
                }
            }
        }
        theta.copy_from_slice(&self.pack([&m, &mf, &mw]));
    }

    fn model(&self, theta: &[f64]) -> Result<WaypointModel> {
        let [m, mf, mw] = self.unpack(theta);
        let base = LqrModel::new(self.spec.initial.dynamics().clone(), m, mf)?;
        WaypointModel::new(base, mw)
    }

    /// Gradient of the smooth objective (negative log-likelihood times `scale`) in packed
    /// coordinates: an off-diagonal entry counts twice (`M_ij = M_ji`), and
    /// `theta = M_ij * rms` divides by the feature's RMS.
    fn objective_gradient(&self, g: &Gradient, scale: f64) -> Vec<f64> {
        let sym = |g: &DMatrix<f64>, i: usize, j: usize| {
            if i == j { g[(i, i)] } else { 2.0 * g[(i, j)] }
        };
        self.entries
            .iter()
            .zip([&g.m, &g.m_f, &g.m_w])
            .flat_map(|(entries, gm)| entries.iter().map(move |&(i, j)| -sym(gm, i, j) * scale))
            .zip(&self.scale)
            .map(|(v, s)| v / s)
            .collect()
    }
}

/// Root mean square of each trained feature over the demonstrations: `x_i x_j` over the steps
/// for `M`, `e_i e_j` with `e = s_T - s_G` for `M_f`, `e_i e_j` with `e = s_t - s_w` over the
/// waypoints for `M_w`; 1 for features that are identically zero (or have no occurrences).
fn feature_scales(entries: &[Vec<(usize, usize)>; 3], demos: &[WaypointDemo]) -> Vec<f64> {
    let mut acc = entries.clone().map(|e| vec![0.0; e.len()]);
    let mut counts = [0.0; 3];
    for d in demos {
        let na = d.actions().nrows();
        let x = |t: usize, i: usize| {
            if i < na {
                d.actions()[(i, t)]
            } else {
                d.states()[(i - na, t)]
            }
        };
        for t in 0..d.horizon() {
            for (a, &(i, j)) in acc[0].iter_mut().zip(&entries[0]) {
                *a += (x(t, i) * x(t, j)).powi(2);
            }
            counts[0] += 1.0;
        }
        let e = d.states().column(d.horizon()) - d.goal();
        for (a, &(i, j)) in acc[1].iter_mut().zip(&entries[1]) {
            *a += (e[i] * e[j]).powi(2);
        }
        counts[1] += 1.0;
        for (t, w) in d.waypoints().iter() {
            let e = d.states().column(t) - w;
            for (a, &(i, j)) in acc[2].iter_mut().zip(&entries[2]) {
                *a += (e[i] * e[j]).powi(2);
            }
            counts[2] += 1.0;
        }
    }
    acc.into_iter()
        .zip(counts)
        .flat_map(|(block, count)| {
            block.into_iter().map(move |a| {
                let r = (a / count).sqrt();
                if r > 1e-12 && r.is_finite() { r } else { 1.0 }
            })
        })
        .collect()
}

/// The objective (negative log-likelihood per step plus `l1 ||theta||_1`), the total
/// log-likelihood and the gradient of the smooth part at `theta`; with `check_horizon`, the
/// model's waypoint-free backward pass must also succeed that far.
fn evaluate(
    layout: &Layout<'_>,
    theta: &[f64],
    stats: &Stats<'_>,
    l1: f64,
    check_horizon: Option<usize>,
) -> Result<Evaluation> {
    let model = layout.model(theta)?;
    if let Some(h) = check_horizon {
        QuadraticPass::new(model.base(), h)?;
    }
    let g = gradient_with_stats(&model, stats)?;
    let scale = 1.0 / g.steps as f64;
    let penalty: f64 = theta.iter().map(|x| x.abs()).sum::<f64>() * l1;
    Ok(Evaluation {
        objective: -g.log_likelihood * scale + penalty,
        log_likelihood: g.log_likelihood,
        gradient: layout.objective_gradient(&g, scale),
    })
}

#[cfg(test)]
mod tests {
    //! The fit objective's gradient in packed coordinates and the projection.
    #![allow(clippy::unwrap_used, reason = "tests")]

    use ilqr_intent::model::min_eigenvalue;
    use ilqr_intent::{Demonstration, Dynamics, LqrModel, Mask};
    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::{Layout, WaypointFitSpec, evaluate};
    use crate::gradient::Stats;
    use crate::model::{WaypointDemo, WaypointModel};
    use crate::waypoints::Waypoints;

    fn matrix(rng: &mut ChaCha8Rng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| scale * (rng.random::<f64>() * 2.0 - 1.0))
    }

    /// n = 3, m = 2; `M` with fixed non-zero entries outside a non-principal mask, `M_f` and
    /// `M_w` positive definite on free principal blocks and fixed elsewhere; demonstrations
    /// off the dynamics with waypoints at varied times.
    fn setup() -> (WaypointFitSpec, Vec<WaypointDemo>) {
        let mut rng = ChaCha8Rng::seed_from_u64(21);
        let (n, na) = (3, 2);
        let a = DMatrix::identity(n, n) + matrix(&mut rng, n, n, 0.2);
        let b = matrix(&mut rng, n, na, 0.7);
        let q = matrix(&mut rng, n, n, 0.2);
        let dynm = Dynamics::new(a, b, &q * q.transpose()).unwrap();
        let r = matrix(&mut rng, n + na, n + na, 1.0);
        let mut m = &r * r.transpose() * 0.3;
        for i in 0..na {
            m[(i, i)] += 0.8;
        }
        let mut mf = DMatrix::from_diagonal(&DVector::from_vec(vec![1.5, 0.7, 0.9]));
        mf[(0, 2)] = 0.3;
        mf[(2, 0)] = 0.3;
        let mut mw = DMatrix::from_diagonal(&DVector::from_vec(vec![0.8, 0.4, 1.1]));
        mw[(0, 1)] = 0.2;
        mw[(1, 0)] = 0.2;
        let model = WaypointModel::new(LqrModel::new(dynm, m, mf).unwrap(), mw).unwrap();
        let mask_m = Mask::from_fn(n + na, |i, j| (i + j) % 3 != 1);
        let mask_f = Mask::principal(n, &[0, 2]).unwrap();
        let mask_w = Mask::principal(n, &[0, 1]).unwrap();
        let demos = (0..4)
            .map(|i| {
                let horizon = 4 + 2 * i;
                let demo = Demonstration::new(
                    matrix(&mut rng, n, horizon + 1, 1.5),
                    matrix(&mut rng, na, horizon, 1.0),
                    DVector::from_fn(n, |_, _| rng.random::<f64>() - 0.5),
                )
                .unwrap();
                let times = [1 + i % 2, horizon - i % 2];
                let wps = Waypoints::new(
                    horizon,
                    times
                        .iter()
                        .map(|&t| (t, DVector::from_fn(n, |_, _| rng.random::<f64>() - 0.5)))
                        .collect(),
                )
                .unwrap();
                WaypointDemo::new(demo, wps).unwrap()
            })
            .collect();
        (
            WaypointFitSpec::new(model, mask_m, mask_f, mask_w).unwrap(),
            demos,
        )
    }

    #[test]
    fn objective_gradient_matches_finite_differences_in_packed_coordinates() {
        let (spec, demos) = setup();
        let layout = Layout::new(&spec, &demos, 1e-4);
        assert!(layout.scale.iter().any(|s| (s - 1.0).abs() > 0.1));
        assert!(!layout.entries[2].is_empty());
        let stats = Stats::new(spec.initial(), demos.iter().collect()).unwrap();
        let init = spec.initial();
        let theta = layout.pack([init.m(), init.m_f(), init.m_w()]);
        let ev = evaluate(&layout, &theta, &stats, 0.0, None).unwrap();
        let f = |i: usize, h: f64| {
            let mut x = theta.clone();
            x[i] += h;
            evaluate(&layout, &x, &stats, 0.0, None).unwrap().objective
        };
        assert_eq!(ev.gradient.len(), theta.len());
        for (i, &x) in theta.iter().enumerate() {
            let h = 1e-4 * (1.0 + x.abs());
            let d1 = (f(i, h) - f(i, -h)) / (2.0 * h);
            let d2 = (f(i, h / 2.0) - f(i, -h / 2.0)) / h;
            let fd = (4.0 * d2 - d1) / 3.0;
            let g = ev.gradient[i];
            let err = (fd - g).abs() / fd.abs().max(g.abs()).max(1e-6);
            assert!(err < 1e-6, "theta[{i}]: analytic {g} vs fd {fd}");
        }
    }

    #[test]
    fn projection_keeps_m_f_and_m_w_psd_and_lifts_the_action_block() {
        let (spec, demos) = setup();
        let floor = 0.05;
        let layout = Layout::new(&spec, &demos, floor);
        let init = spec.initial();
        let mut m = init.m().clone();
        m[(0, 0)] = -1.0;
        let mut mw = init.m_w().clone();
        mw[(0, 1)] = 3.0; // the free block {0, 1} indefinite
        mw[(1, 0)] = 3.0;
        let mut theta = layout.pack([&m, init.m_f(), &mw]);
        layout.project(&mut theta);
        let [pm, pf, pw] = layout.unpack(&theta);
        let lo = min_eigenvalue(&pm.view((0, 0), (2, 2)).into_owned());
        assert!((lo - floor).abs() < 1e-9, "min eigenvalue of M_aa {lo}");
        assert!(min_eigenvalue(&pf) > -1e-12);
        assert!(min_eigenvalue(&pw) > -1e-12);
        for i in 0..3 {
            for j in 0..3 {
                if !spec.mask_w().is_free(i, j) {
                    assert!((pw[(i, j)] - init.m_w()[(i, j)]).abs() < 1e-15);
                }
            }
        }
        // A feasible point is left alone.
        let mut ok = layout.pack([init.m(), init.m_f(), init.m_w()]);
        let before = ok.clone();
        layout.project(&mut ok);
        assert_eq!(ok, before);
    }
}
