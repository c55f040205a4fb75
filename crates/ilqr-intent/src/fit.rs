//! Fitting `M` and `M_f` to demonstrations (ch. 6, "Estimating the Quadratic Parameters"):
//! maximum likelihood with L1 regularisation by accelerated Adagrad SGD ([`crate::optim`]),
//! masked parameters, a projection that keeps `M_f` positive semi-definite and the action
//! block `M_aa` positive definite, and back-off when an iterate leaves the domain (some
//! `C_aa` not positive definite). Independent intention
//! models fit in parallel ([`ValidFitParams::fit_many`]).

use nalgebra::DMatrix;
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use crate::demo::Demonstration;
use crate::error::{Error, Result};
use crate::gradient::{DemoStats, gradient_with_stats};
use crate::model::{LqrModel, Mask};
use crate::optim::AcceleratedAdagrad;
use crate::recursion::{QuadraticPass, symmetrize};

/// What to fit: the starting model (its dynamics are kept; entries outside the masks keep
/// their starting values) and the masks of trained entries of `M` and `M_f`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitSpec {
    initial: LqrModel,
    mask_m: Mask,
    mask_f: Mask,
}

impl FitSpec {
    /// Validated spec: mask dimensions `m+n` and `n`.
    pub fn new(initial: LqrModel, mask_m: Mask, mask_f: Mask) -> Result<Self> {
        let (n, na) = (initial.state_dim(), initial.action_dim());
        if mask_m.dim() != n + na {
            return Err(Error::InvalidParameter {
                name: "mask_m",
                reason: format!("dimension {} but M is {}x{}", mask_m.dim(), n + na, n + na),
            });
        }
        if mask_f.dim() != n {
            return Err(Error::InvalidParameter {
                name: "mask_f",
                reason: format!("dimension {} but M_f is {n}x{n}", mask_f.dim()),
            });
        }
        Ok(Self {
            initial,
            mask_m,
            mask_f,
        })
    }

    /// The starting model. O(1).
    #[must_use]
    pub fn initial(&self) -> &LqrModel {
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
}

/// Fitting hyper-parameters (unchecked; [`FitParams::validate`] them).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FitParams {
    /// Adagrad base step (in cost units, see `l1`). Default 0.2.
    pub learning_rate: f64,
    /// Nesterov momentum in `[0, 1)` (restarted whenever the full-batch objective rises).
    /// Default 0.9.
    pub momentum: f64,
    /// L1 weight per demonstrated step on the trained entries in cost units (each entry
    /// times the root mean square of its feature over the demonstrations). Default 0.
    pub l1: f64,
    /// Iterations. Default 500.
    pub iterations: usize,
    /// Demonstrations per stochastic gradient; 0 means all (full batch, deterministic
    /// descent, and the best iterate is returned). Default 0.
    pub batch_size: usize,
    /// Smallest eigenvalue kept in the action block `M_aa`. Default 1e-4.
    pub min_action_eigenvalue: f64,
    /// Seed of the minibatch shuffling (`ChaCha8`). Default 0.
    pub seed: u64,
    /// Prediction horizon up to which every iterate's `C_aa` is checked positive definite
    /// (an iterate failing it is backed off like any other that leaves the domain). `None`
    /// (the default) means the longest demonstration; a value below it is raised to it.
    ///
    /// `M` itself is not kept positive semi-definite (only `M_aa >= floor` and `M_f >= 0`
    /// are projected), so `D_k` may become indefinite and `C_aa` fail at a horizon longer than
    /// the one checked: a [`crate::Predictor`] whose `max_horizon` exceeds this may then fail
    /// with [`Error::NotPositiveDefinite`] ("`C_aa` at k steps to go"). Set it to the
    /// predictor's `max_horizon`; each iteration's quadratic pass then runs that far
    /// (`O(check_horizon (m+n)^3)`).
    #[serde(default)]
    pub check_horizon: Option<usize>,
}

impl Default for FitParams {
    fn default() -> Self {
        Self {
            learning_rate: 0.2,
            momentum: 0.9,
            l1: 0.0,
            iterations: 500,
            batch_size: 0,
            min_action_eigenvalue: 1e-4,
            seed: 0,
            check_horizon: None,
        }
    }
}

/// Checked fitting parameters.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidFitParams(FitParams);

impl FitParams {
    /// Checks ranges: positive finite rate and eigenvalue floor, momentum in `[0, 1)`,
    /// `l1 >= 0`, at least one iteration, a check horizon (if given) of at least 1.
    pub fn validate(self) -> Result<ValidFitParams> {
        let bad = |name, reason: &str| {
            Err(Error::InvalidParameter {
                name,
                reason: reason.into(),
            })
        };
        if !(self.learning_rate.is_finite() && self.learning_rate > 0.0) {
            return bad("learning_rate", "must be positive and finite");
        }
        if !(0.0..1.0).contains(&self.momentum) {
            return bad("momentum", "must be in [0, 1)");
        }
        if !(self.l1.is_finite() && self.l1 >= 0.0) {
            return bad("l1", "must be non-negative and finite");
        }
        if self.iterations == 0 {
            return bad("iterations", "must be at least 1");
        }
        if !(self.min_action_eigenvalue.is_finite() && self.min_action_eigenvalue > 0.0) {
            return bad("min_action_eigenvalue", "must be positive and finite");
        }
        if self.check_horizon == Some(0) {
            return bad("check_horizon", "must be at least 1");
        }
        Ok(ValidFitParams(self))
    }
}

/// A fitted intention model.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FittedModel {
    /// The fitted model.
    pub model: LqrModel,
    /// Total training log-likelihood of the returned model.
    pub log_likelihood: f64,
    /// Number of demonstrated steps (actions) trained on.
    pub steps: usize,
    /// The regularised objective (negative log-likelihood per step + L1) at each iteration's
    /// look-ahead point (on the minibatch when batching).
    pub trace: Vec<f64>,
    /// Iterations whose look-ahead point left the domain (some `C_aa` up to the check
    /// horizon not positive definite) and was backed off towards the last good point.
    pub backoffs: usize,
}

/// One evaluation of a fit objective at a packed parameter vector (see
/// [`ValidFitParams::descend`]).
#[derive(Debug, Clone, PartialEq)]
pub struct Evaluation {
    /// The regularised objective to minimise (e.g. negative log-likelihood per step + L1).
    pub objective: f64,
    /// The total log-likelihood at the point (reported, not optimised directly).
    pub log_likelihood: f64,
    /// The gradient of the smooth part of the objective (without the L1 term), one entry
    /// per parameter.
    pub gradient: Vec<f64>,
}

/// The outcome of [`ValidFitParams::descend`].
#[derive(Debug, Clone, PartialEq)]
pub struct Descent {
    /// The returned packed parameters.
    pub theta: Vec<f64>,
    /// The total log-likelihood at `theta` on all demonstrations.
    pub log_likelihood: f64,
    /// The objective at each iteration's look-ahead point (on the minibatch when batching).
    pub trace: Vec<f64>,
    /// Iterations whose look-ahead point failed to evaluate and was backed off.
    pub backoffs: usize,
}

/// Parameter vector <-> matrices.
struct Layout<'a> {
    spec: &'a FitSpec,
    entries_m: Vec<(usize, usize)>,
    entries_f: Vec<(usize, usize)>,
    /// Per-parameter scale: the root mean square of its feature over the demonstrations.
    /// Parameters are optimised as `theta = M_ij * scale`, i.e. in units of cost per step, so
    /// that Adagrad's per-coordinate steps are comparable across features of very different
    /// magnitudes (the hand model's accelerations are `1/dt` times its velocities).
    scale: Vec<f64>,
    floor: f64,
}

impl<'a> Layout<'a> {
    fn new(spec: &'a FitSpec, demos: &[Demonstration], floor: f64) -> Self {
        let entries_m = spec.mask_m.upper_entries();
        let entries_f = spec.mask_f.upper_entries();
        let scale = feature_scales(&entries_m, &entries_f, demos);
        Self {
            spec,
            entries_m,
            entries_f,
            scale,
            floor,
        }
    }

    fn pack(&self, m: &DMatrix<f64>, mf: &DMatrix<f64>) -> Vec<f64> {
        self.entries_m
            .iter()
            .map(|&(i, j)| m[(i, j)])
            .chain(self.entries_f.iter().map(|&(i, j)| mf[(i, j)]))
            .zip(&self.scale)
            .map(|(v, s)| v * s)
            .collect()
    }

    fn unpack(&self, theta: &[f64]) -> (DMatrix<f64>, DMatrix<f64>) {
        let mut m = self.spec.initial.m().clone();
        let mut mf = self.spec.initial.m_f().clone();
        let k = self.entries_m.len();
        let (pm, pf) = theta.split_at(k);
        let (sm, sf) = self.scale.split_at(k);
        for ((&(i, j), &v), &sc) in self.entries_m.iter().zip(pm).zip(sm) {
            m[(i, j)] = v / sc;
            m[(j, i)] = v / sc;
        }
        for ((&(i, j), &v), &sc) in self.entries_f.iter().zip(pf).zip(sf) {
            let v = v / sc;
            mf[(i, j)] = v;
            mf[(j, i)] = v;
        }
        (m, mf)
    }

    /// `M_f` projected onto the PSD cone (eigenvalue clipping; fixed entries restored, exact
    /// for principal masks) and the action block `M_aa` lifted to the eigenvalue floor on its
    /// free diagonal. `M` itself is not forced PSD: only `C_aa > 0` is needed, the recursion
    /// checks it, and a clipping projection in the wrong metric stalls the descent when the
    /// optimum lies on the cone's boundary (the hand model's constant row).
    fn project(&self, theta: &mut [f64]) {
        let (m, mut mf) = self.unpack(theta);
        clip_psd(&mut mf);
        let na = self.spec.initial.action_dim();
        let packed = self.pack(&m, &mf);
        let (mut m, mf) = self.unpack(&packed);
        let lo = crate::model::min_eigenvalue(&m.view((0, 0), (na, na)).into_owned());
        if lo < self.floor {
            for i in 0..na {
                if self.spec.mask_m.is_free(i, i) {
                    m[(i, i)] += self.floor - lo;
                }
            }
        }
        theta.copy_from_slice(&self.pack(&m, &mf));
    }

    fn model(&self, theta: &[f64]) -> Result<LqrModel> {
        let (m, mf) = self.unpack(theta);
        LqrModel::new(self.spec.initial.dynamics().clone(), m, mf)
    }

    /// Gradient of the smooth part of the objective (negative log-likelihood per step, no
    /// L1) with respect to the packed parameters `theta`, from the log-likelihood gradient
    /// times `scale`: an off-diagonal entry counts twice (`M_ij = M_ji`), and
    /// `theta = M_ij * rms` divides by the feature's RMS.
    fn objective_gradient(&self, gm: &DMatrix<f64>, gf: &DMatrix<f64>, scale: f64) -> Vec<f64> {
        let sym = |g: &DMatrix<f64>, i: usize, j: usize| {
            if i == j { g[(i, i)] } else { 2.0 * g[(i, j)] }
        };
        self.entries_m
            .iter()
            .map(|&(i, j)| -sym(gm, i, j) * scale)
            .chain(self.entries_f.iter().map(|&(i, j)| -sym(gf, i, j) * scale))
            .zip(&self.scale)
            .map(|(g, s)| g / s)
            .collect()
    }
}

/// Root mean square of each trained feature (`x_i x_j`, or `e_i e_j` with `e = s_T - s_G`)
/// over the demonstrations; 1 for features that are identically zero.
fn feature_scales(
    entries_m: &[(usize, usize)],
    entries_f: &[(usize, usize)],
    demos: &[Demonstration],
) -> Vec<f64> {
    let mut sm = vec![0.0; entries_m.len()];
    let mut sf = vec![0.0; entries_f.len()];
    let (mut steps, mut finals) = (0.0, 0.0);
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
            for (acc, &(i, j)) in sm.iter_mut().zip(entries_m) {
                *acc += (x(t, i) * x(t, j)).powi(2);
            }
            steps += 1.0;
        }
        let e = d.states().column(d.horizon()) - d.goal();
        for (acc, &(i, j)) in sf.iter_mut().zip(entries_f) {
            *acc += (e[i] * e[j]).powi(2);
        }
        finals += 1.0;
    }
    let finish = |acc: f64, count: f64| {
        let r = (acc / count).sqrt();
        if r > 1e-12 && r.is_finite() { r } else { 1.0 }
    };
    sm.into_iter()
        .map(|a| finish(a, steps))
        .chain(sf.into_iter().map(|a| finish(a, finals)))
        .collect()
}

/// Projects a symmetric matrix onto the positive semi-definite cone in the Frobenius norm
/// (eigenvalues clipped at 0; left unchanged when already PSD). O(dim^3).
pub fn clip_psd(m: &mut DMatrix<f64>) {
    let eig = m.clone().symmetric_eigen();
    if eig.eigenvalues.min() >= 0.0 {
        return;
    }
    let clipped = eig.eigenvalues.map(|l| l.max(0.0));
    *m = &eig.eigenvectors * DMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose();
    symmetrize(m);
}

/// Objective (negative log-likelihood per step plus `l1 ||theta||_1`), total log-likelihood
/// and the gradient of the smooth part at `theta` on the demonstrations summarised by `stats`;
/// the quadratic pass runs to `max(pass_horizon, stats.horizon())`, so that `C_aa` is checked
/// that far.
fn evaluate(
    layout: &Layout<'_>,
    theta: &[f64],
    stats: &DemoStats,
    l1: f64,
    pass_horizon: usize,
) -> Result<(f64, f64, Vec<f64>)> {
    let model = layout.model(theta)?;
    let quad = QuadraticPass::new(&model, pass_horizon.max(stats.horizon()))?;
    let g = gradient_with_stats(&model, &quad, stats)?;
    let scale = 1.0 / g.steps as f64;
    let penalty: f64 = theta.iter().map(|x| x.abs()).sum::<f64>() * l1;
    let objective = -g.log_likelihood * scale + penalty;
    Ok((
        objective,
        g.log_likelihood,
        layout.objective_gradient(&g.m, &g.m_f, scale),
    ))
}

impl ValidFitParams {
    /// The parameters.
    #[must_use]
    pub fn params(&self) -> &FitParams {
        &self.0
    }

    /// Fits one intention model to `demos`. The demonstrations' parameter-free statistics
    /// are gathered once (O(total steps (2n+m)^2); per minibatch when batching); each
    /// iteration then costs one quadratic pass and one aggregated moment recursion,
    /// O(T (m+n)^3), independent of the number of demonstrations.
    pub fn fit(&self, spec: &FitSpec, demos: &[Demonstration]) -> Result<FittedModel> {
        let p = &self.0;
        let all = DemoStats::new(spec.initial(), demos)?;
        let layout = Layout::new(spec, demos, p.min_action_eigenvalue);
        let pass_horizon = p.check_horizon.unwrap_or(0).max(all.horizon());
        let theta = layout.pack(spec.initial.m(), spec.initial.m_f());
        let run = self.descend(
            theta,
            demos.len(),
            &all,
            |indices| {
                let batch: Vec<&Demonstration> = indices.iter().map(|&i| &demos[i]).collect();
                DemoStats::from_refs(spec.initial(), &batch)
            },
            |x| layout.project(x),
            |set, theta| {
                evaluate(&layout, theta, set, p.l1, pass_horizon).map(
                    |(objective, log_likelihood, gradient)| Evaluation {
                        objective,
                        log_likelihood,
                        gradient,
                    },
                )
            },
        )?;
        Ok(FittedModel {
            model: layout.model(&run.theta)?,
            log_likelihood: run.log_likelihood,
            steps: all.steps(),
            trace: run.trace,
            backoffs: run.backoffs,
        })
    }

    /// The fit's optimisation loop, for any objective over `count` demonstrations in packed
    /// parameters (what [`Self::fit`] runs; public so that extended models, e.g. with
    /// waypoint costs, fit the same way).
    ///
    /// `theta` is projected, then each of the `iterations` takes the Nesterov look-ahead,
    /// evaluates it on all demonstrations (`all`) or on a minibatch (`subset` of shuffled
    /// indices, seeded by `seed`, when `0 < batch_size < count`), backs off towards the last
    /// point that evaluated when an evaluation fails (the point left the domain, e.g. some
    /// `C_aa` not positive definite; up to 40 halvings, then the error is returned), and takes
    /// one proximal Adagrad step ([`AcceleratedAdagrad`]), dropping the momentum whenever the
    /// full-batch objective rises. Returns the best full-batch look-ahead point (or, when
    /// batching, the last iterate evaluated on `all`). Work: `iterations` evaluations plus
    /// back-offs, one `subset` call per minibatch.
    pub fn descend<S, E: From<Error>>(
        &self,
        mut theta: Vec<f64>,
        count: usize,
        all: &S,
        mut subset: impl FnMut(&[usize]) -> std::result::Result<S, E>,
        project: impl Fn(&mut [f64]),
        evaluate: impl Fn(&S, &[f64]) -> std::result::Result<Evaluation, E>,
    ) -> std::result::Result<Descent, E> {
        let p = &self.0;
        let mut backoffs = 0;
        let mut project = |x: &mut [f64]| project(x);
        project(&mut theta);
        let mut opt = AcceleratedAdagrad::new(&theta, p.learning_rate, p.momentum, p.l1)?;
        let mut good = theta.clone();
        let full = p.batch_size == 0 || p.batch_size >= count;
        let mut order: Vec<usize> = (0..count).collect();
        let mut rng = ChaCha8Rng::seed_from_u64(p.seed);
        let mut cursor = count;
        let mut batch: Option<S> = None;
        let mut best: Option<(f64, f64, Vec<f64>)> = None;
        let mut trace = Vec::with_capacity(p.iterations);
        for _ in 0..p.iterations {
            let set: &S = if full {
                all
            } else {
                if cursor + p.batch_size > count {
                    order.shuffle(&mut rng);
                    cursor = 0;
                }
                let chosen = &order[cursor..cursor + p.batch_size];
                cursor += p.batch_size;
                batch.insert(subset(chosen)?)
            };
            let mut y = opt.look_ahead(&theta, &mut project)?;
            let mut evaluated = evaluate(set, &y);
            if evaluated.is_err() {
                backoffs += 1;
                // The point left the domain (some C_aa not positive definite): drop the
                // momentum and back off towards the last point that evaluated.
                opt.reset_momentum(&theta)?;
                y.clone_from(&theta);
                for _ in 0..40 {
                    evaluated = evaluate(set, &y);
                    if evaluated.is_ok() {
                        break;
                    }
                    for (yi, gi) in y.iter_mut().zip(&good) {
                        *yi = 0.5 * (*yi + gi);
                    }
                }
                // Halving only approaches the last good point; near the domain's boundary
                // the last halved point can still fail where that point itself holds.
                if evaluated.is_err() {
                    y.clone_from(&good);
                    evaluated = evaluate(set, &y);
                }
                theta.clone_from(&y);
                opt.reset_momentum(&theta)?;
            }
            let Evaluation {
                objective,
                log_likelihood: ll,
                gradient: dir,
            } = evaluated?;
            good.clone_from(&y);
            // Adaptive restart (O'Donoghue & Candes 2015): when the full-batch objective
            // rises, the momentum is carrying the iterate uphill; drop it.
            let rose = full && trace.last().is_some_and(|&prev| objective > prev);
            trace.push(objective);
            if full && best.as_ref().is_none_or(|b| objective < b.0) {
                best = Some((objective, ll, y.clone()));
            }
            opt.step(&mut theta, &y, &dir, &mut project)?;
            if rose {
                opt.reset_momentum(&theta)?;
            }
        }
        let (log_likelihood, theta) = if let Some((_, ll, y)) = best {
            (ll, y)
        } else {
            (evaluate(all, &theta)?.log_likelihood, theta)
        };
        Ok(Descent {
            theta,
            log_likelihood,
            trace,
            backoffs,
        })
    }

    /// Fits independent intention models in parallel (rayon), one per `(spec, demos)` job;
    /// the results are in job order and equal to sequential [`Self::fit`] calls (each fit is
    /// deterministic). Total work is the sum of the fits' (see [`Self::fit`]), spread over
    /// the rayon pool's threads; memory is one fit's working set per running job.
    pub fn fit_many(&self, jobs: &[(FitSpec, Vec<Demonstration>)]) -> Result<Vec<FittedModel>> {
        jobs.par_iter()
            .map(|(spec, demos)| self.fit(spec, demos))
            .collect()
    }
}

#[cfg(test)]
mod tests {
    //! The fit objective's gradient in packed coordinates, the L1 penalty and the projection.
    #![allow(clippy::unwrap_used, reason = "tests")]

    use nalgebra::{DMatrix, DVector};
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    use super::{DemoStats, FitParams, FitSpec, Layout, evaluate};
    use crate::demo::Demonstration;
    use crate::model::{Dynamics, LqrModel, Mask, min_eigenvalue};

    fn matrix(rng: &mut ChaCha8Rng, r: usize, c: usize, scale: f64) -> DMatrix<f64> {
        DMatrix::from_fn(r, c, |_, _| scale * (rng.random::<f64>() * 2.0 - 1.0))
    }

    /// n = 3, m = 2; `M` with non-zero fixed entries outside a non-principal mask, `M_f`
    /// positive definite on the free principal block {0, 2} and fixed elsewhere.
    fn setup() -> (FitSpec, Vec<Demonstration>) {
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
        let mut mf = DMatrix::zeros(n, n);
        mf[(0, 0)] = 1.5;
        mf[(2, 2)] = 0.9;
        mf[(0, 2)] = 0.3;
        mf[(2, 0)] = 0.3;
        mf[(1, 1)] = 0.7;
        let model = LqrModel::new(dynm, m, mf).unwrap();
        // Free: every (i, j) with (i + j) % 3 != 1, so diagonal and some off-diagonal
        // entries are trained, others fixed at non-zero values.
        let mask_m = Mask::from_fn(n + na, |i, j| (i + j) % 3 != 1);
        let mask_f = Mask::principal(n, &[0, 2]).unwrap();
        let demos = (0..4)
            .map(|i| {
                let horizon = 3 + 2 * i;
                Demonstration::new(
                    matrix(&mut rng, n, horizon + 1, 1.5),
                    matrix(&mut rng, na, horizon, 1.0),
                    DVector::from_fn(n, |_, _| rng.random::<f64>() - 0.5),
                )
                .unwrap()
            })
            .collect();
        (FitSpec::new(model, mask_m, mask_f).unwrap(), demos)
    }

    #[test]
    fn objective_gradient_matches_finite_differences_in_packed_coordinates() {
        let (spec, demos) = setup();
        let layout = Layout::new(&spec, &demos, 1e-4);
        // The scales are not all 1, so the test exercises the RMS scaling.
        assert!(layout.scale.iter().any(|s| (s - 1.0).abs() > 0.1));
        assert!(layout.entries_m.iter().any(|&(i, j)| i != j));
        let stats = DemoStats::new(spec.initial(), &demos).unwrap();
        let theta = layout.pack(spec.initial().m(), spec.initial().m_f());
        let (objective, _, grad) = evaluate(&layout, &theta, &stats, 0.0, 0).unwrap();
        let f = |i: usize, h: f64| {
            let mut x = theta.clone();
            x[i] += h;
            evaluate(&layout, &x, &stats, 0.0, 0).unwrap().0
        };
        assert_eq!(grad.len(), theta.len());
        for i in 0..theta.len() {
            let h = 1e-4 * (1.0 + theta[i].abs());
            let d1 = (f(i, h) - f(i, -h)) / (2.0 * h);
            let d2 = (f(i, h / 2.0) - f(i, -h / 2.0)) / h;
            let fd = (4.0 * d2 - d1) / 3.0;
            let err = (fd - grad[i]).abs() / fd.abs().max(grad[i].abs()).max(1e-6);
            assert!(err < 1e-6, "theta[{i}]: analytic {} vs fd {fd}", grad[i]);
        }
        assert!(objective.is_finite());
    }

    #[test]
    fn objective_includes_the_l1_penalty_and_the_first_trace_entry_is_it() {
        let (spec, demos) = setup();
        let layout = Layout::new(&spec, &demos, 1e-4);
        let stats = DemoStats::new(spec.initial(), &demos).unwrap();
        let mut theta = layout.pack(spec.initial().m(), spec.initial().m_f());
        layout.project(&mut theta);
        let (plain, ll0, g0) = evaluate(&layout, &theta, &stats, 0.0, 0).unwrap();
        let l1 = 0.3;
        let (pen, ll1, g1) = evaluate(&layout, &theta, &stats, l1, 0).unwrap();
        let norm: f64 = theta.iter().map(|x| x.abs()).sum();
        assert!((pen - plain - l1 * norm).abs() < 1e-12 * (1.0 + pen.abs()));
        assert_eq!((ll0, &g0), (ll1, &g1));
        let fitted = FitParams {
            l1,
            iterations: 3,
            ..FitParams::default()
        }
        .validate()
        .unwrap()
        .fit(&spec, &demos)
        .unwrap();
        assert!((fitted.trace[0] - pen).abs() < 1e-12 * (1.0 + pen.abs()));
    }

    #[test]
    fn projection_lifts_the_action_block_to_the_floor_and_keeps_m_f_psd() {
        let (spec, demos) = setup();
        let floor = 0.05;
        let layout = Layout::new(&spec, &demos, floor);
        let mut m = spec.initial().m().clone();
        m[(0, 0)] = -1.0; // M_aa indefinite
        let mut mf = spec.initial().m_f().clone();
        mf[(0, 2)] = 3.0; // the free block {0, 2} indefinite
        mf[(2, 0)] = 3.0;
        let mut theta = layout.pack(&m, &mf);
        layout.project(&mut theta);
        let (pm, pf) = layout.unpack(&theta);
        let maa = pm.view((0, 0), (2, 2)).into_owned();
        let lo = min_eigenvalue(&maa);
        assert!((lo - floor).abs() < 1e-9, "min eigenvalue of M_aa {lo}");
        assert!(min_eigenvalue(&pf) > -1e-12);
        // Fixed entries are untouched; the off-diagonal of M_aa only moves if free.
        for i in 0..5 {
            for j in 0..5 {
                if !spec.mask_m().is_free(i, j) {
                    assert!((pm[(i, j)] - spec.initial().m()[(i, j)]).abs() < 1e-15);
                } else if i != j {
                    assert!((pm[(i, j)] - m[(i, j)]).abs() < 1e-12);
                }
            }
        }
        for i in 0..3 {
            for j in 0..3 {
                if !spec.mask_f().is_free(i, j) {
                    assert!((pf[(i, j)] - spec.initial().m_f()[(i, j)]).abs() < 1e-15);
                }
            }
        }
        // A feasible point is left alone.
        let mut ok = layout.pack(spec.initial().m(), spec.initial().m_f());
        let before = ok.clone();
        layout.project(&mut ok);
        assert_eq!(ok, before);
    }
}
