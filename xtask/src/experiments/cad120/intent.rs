//! Every call into `ilqr-intent` the CAD-120 experiment makes, in one place (so API changes
//! there touch only this file): fitting the nine intention models, building the predictor and
//! the priors, the posterior over current targets and the next-target mixture.

use anyhow::{Context as _, Result, anyhow};
use ilqr_intent::{
    Candidate, Demonstration, DistancePrior, FitParams, FitSpec, FlatPrior, Hypothesis,
    IntentionModel, LqrModel, MarkovDistanceTransition, MarkovPrior, Observation, Policy,
    Posterior, Predictor, Prior, PriorContext, ProductPrior, average_step_distance, hand,
    log_likelihood_many,
};
use nalgebra::{DMatrix, DVector};

/// The hand model's position components (distances, the distance prior).
pub const POSITION_DIMS: [usize; 3] = [0, 1, 2];

/// Fits one model per intention (in parallel across intentions, inside `fit_many`) on the
/// demonstrations `demos[i]`; returns the models with their mean step distances.
pub fn fit_all(
    demos: &[Vec<Demonstration>],
    dt: f64,
    iterations: usize,
    l1: f64,
    seed: u64,
    horizon: usize,
) -> Result<Vec<(IntentionModel, f64)>> {
    let (mask_m, mask_f) = hand::masks();
    let initial = hand::initial_model(dt, 0.0).context("hand model")?;
    let jobs: Vec<(FitSpec, Vec<Demonstration>)> = demos
        .iter()
        .map(|d| {
            FitSpec::new(initial.clone(), mask_m.clone(), mask_f.clone())
                .map(|spec| (spec, d.clone()))
        })
        .collect::<std::result::Result<_, _>>()?;
    let params = FitParams {
        iterations,
        l1,
        seed,
        ..FitParams::default()
    }
    .validate()?;
    let fitted = params
        .fit_many(&jobs)
        .context("fitting the intention models")?;
    fitted
        .into_iter()
        .zip(demos)
        .map(|(f, d)| {
            let (model, shift) = stabilise(&f.model, horizon, d)?;
            let avg = average_step_distance(d, &POSITION_DIMS)?;
            Ok((
                IntentionModel {
                    model,
                    avg_step_distance: if avg.is_finite() && avg > 0.0 {
                        avg
                    } else {
                        1e-3
                    },
                },
                shift,
            ))
        })
        .collect()
}

/// A fitted model usable at every duration up to `horizon`: the fit keeps `C_aa` positive
/// definite only up to the demonstrations' horizons, and an indefinite `M` can make the
/// backward recursion break down a little beyond them, while the predictor needs every
/// intention at every duration it may infer. If the fitted model fails, the smallest shift
/// `c * s * I` (on the trained block, everything but the position rows and columns; `s` the
/// largest diagonal entry of `M`, `c` in 1e-6, 1e-5.5, ...) that makes it work is added, and
/// as a last resort `M` is projected onto the PSD cone on that block (then `C_aa >= M_aa > 0`
/// at every horizon). Of the shifted and the projected model the one with the higher training
/// log-likelihood is kept. Returns the model and the shift used (0 = unchanged, `inf` =
/// projected).
fn stabilise(model: &LqrModel, horizon: usize, demos: &[Demonstration]) -> Result<(LqrModel, f64)> {
    let works = |m: &LqrModel| {
        Predictor::new(
            vec![IntentionModel {
                model: m.clone(),
                avg_step_distance: 1.0,
            }],
            horizon,
            POSITION_DIMS.to_vec(),
        )
        .is_ok()
    };
    if works(model) {
        return Ok((model.clone(), 0.0));
    }
    let m = model.m();
    let na = model.action_dim();
    let keep: Vec<usize> = (0..m.nrows())
        .filter(|&i| !(na..na + 3).contains(&i))
        .collect();
    let scale = keep.iter().map(|&i| m[(i, i)].abs()).fold(1e-12, f64::max);
    let mut shifted = None;
    for e in 0..=22 {
        let c = 10f64.powf(-6.0 + 0.5 * f64::from(e)) * scale;
        let mut out = m.clone();
        for &i in &keep {
            out[(i, i)] += c;
        }
        let cand = LqrModel::new(model.dynamics().clone(), out, model.m_f().clone())?;
        if works(&cand) {
            shifted = Some((cand, c));
            break;
        }
    }
    let sub = DMatrix::from_fn(keep.len(), keep.len(), |i, j| m[(keep[i], keep[j])]);
    let sub = 0.5 * (&sub + sub.transpose());
    let eig = nalgebra::SymmetricEigen::new(sub);
    let clipped = eig.eigenvalues.map(|v| v.max(0.0));
    let sub = &eig.eigenvectors * DMatrix::from_diagonal(&clipped) * eig.eigenvectors.transpose();
    let mut out = m.clone();
    for (i, &ki) in keep.iter().enumerate() {
        for (j, &kj) in keep.iter().enumerate() {
            out[(ki, kj)] = 0.5 * (sub[(i, j)] + sub[(j, i)]);
        }
    }
    for i in 0..na {
        out[(i, i)] += 1e-6;
    }
    let projected = (
        LqrModel::new(model.dynamics().clone(), out, model.m_f().clone())?,
        f64::INFINITY,
    );
    let ll = |m: &LqrModel| log_likelihood_many(m, demos).unwrap_or(f64::NEG_INFINITY);
    Ok(match shifted {
        Some(sh) if ll(&sh.0) >= ll(&projected.0) => sh,
        _ => projected,
    })
}

/// Lag-1 autocorrelation of the policy residuals `e_t = a_t - mean_t(s_t)` of a whole
/// segment (`states` n x (T+1), `actions` m x T) under `model` with the goal at its endpoint
/// and duration `T`: `sum_t e_t . e_{t+1} / sum_t |e_t|^2`. `None` for segments under 3 steps.
pub fn residual_autocorrelation(
    model: &LqrModel,
    states: &DMatrix<f64>,
    actions: &DMatrix<f64>,
) -> Result<Option<f64>> {
    let t = actions.ncols();
    if t < 3 || states.ncols() != t + 1 {
        return Ok(None);
    }
    let end = states.column(t);
    let policy = Policy::new(model, t, &hand::goal([end[0], end[1], end[2]]))?;
    let mut residuals = Vec::with_capacity(t);
    for tau in 0..t {
        let mean = policy.mean(tau, &states.column(tau).into_owned())?;
        residuals.push(actions.column(tau) - mean);
    }
    let den: f64 = residuals.iter().map(DVector::norm_squared).sum();
    let num: f64 = residuals.windows(2).map(|w| w[0].dot(&w[1])).sum();
    Ok((den > 0.0).then(|| num / den))
}

/// The predictor over the fitted models, precomputed to `max_horizon` steps.
pub fn predictor(models: Vec<IntentionModel>, max_horizon: usize) -> Result<Predictor> {
    Ok(Predictor::new(models, max_horizon, POSITION_DIMS.to_vec())?)
}

/// The distance prior of eq. 6.8 with strength `alpha` (per metre).
pub fn distance_prior(alpha: f64) -> Result<DistancePrior> {
    Ok(DistancePrior::new(alpha, POSITION_DIMS.to_vec())?)
}

/// The second-order Markov prior of eq. 6.9 over `intentions` symbols (the nine intentions
/// and a start symbol) from training sequences, with additive `smoothing`.
pub fn markov_prior(
    intentions: usize,
    sequences: &[Vec<usize>],
    smoothing: f64,
) -> Result<MarkovPrior> {
    Ok(MarkovPrior::from_sequences(
        intentions, sequences, smoothing,
    )?)
}

/// The full prior: distance times Markov.
pub type FullPrior = ProductPrior<DistancePrior, MarkovPrior>;

/// The full prior for one intention history, the Markov factor tabulated: the same values as
/// [`FullPrior`] bit for bit (the distance prior's value plus `log p(I | history)`, in that
/// order), with a table lookup instead of a row sum and a logarithm per hypothesis.
#[derive(Debug, Clone)]
pub struct HistoryPrior {
    distance: DistancePrior,
    /// `MarkovPrior::log_prior` per intention symbol, and `-inf` for one beyond.
    markov: Vec<f64>,
}

impl HistoryPrior {
    /// For `previous` (oldest first) under `markov` and distance strength `alpha`.
    pub fn new(markov: &MarkovPrior, alpha: f64, previous: &[usize]) -> Result<Self> {
        let state = DVector::zeros(0);
        let ctx = PriorContext {
            current_state: &state,
            previous_intentions: previous,
        };
        let markov = (0..=SYMBOLS)
            .map(|i| markov.log_prior(&ctx, &next_hypothesis([0.0; 3], i)))
            .collect();
        Ok(Self {
            distance: distance_prior(alpha)?,
            markov,
        })
    }
}

impl Prior for HistoryPrior {
    fn log_prior(&self, ctx: &PriorContext<'_>, h: &Hypothesis) -> f64 {
        let markov = self
            .markov
            .get(h.intention)
            .copied()
            .unwrap_or(f64::NEG_INFINITY);
        self.distance.log_prior(ctx, h) + markov
    }

    fn check(&self, state_dim: usize) -> ilqr_intent::Result<()> {
        self.distance.check(state_dim)
    }
}

/// An observed prefix: states `n x (t+1)`, actions `m x t`.
pub fn observation(states: DMatrix<f64>, actions: DMatrix<f64>) -> Result<Observation> {
    Ok(Observation::new(states, actions)?)
}

/// A candidate target at `position` for `intention`, duration inferred.
pub fn candidate(position: [f64; 3], intention: usize) -> Candidate {
    Candidate {
        goal: hand::goal(position),
        intention,
        duration: None,
    }
}

/// Moves a candidate made by [`candidate`] to `position` and `intention` in place (its goal's
/// other components are those of every hand goal), without allocating.
pub fn move_candidate(c: &mut Candidate, position: [f64; 3], intention: usize) {
    for (&d, &x) in POSITION_DIMS.iter().zip(&position) {
        c.goal[d] = x;
    }
    c.intention = intention;
}

/// The LQR posterior over `candidates` under `prior`.
pub fn lqr_posterior(
    predictor: &Predictor,
    obs: &Observation,
    candidates: &[Candidate],
    prior: &dyn Prior,
    previous: &[usize],
) -> Result<Posterior> {
    Ok(predictor.posterior(obs, candidates, prior, previous)?)
}

/// The posterior of a prior alone over the hypotheses an LQR posterior resolved (the
/// likelihood dropped): normalised `log prior`.
pub fn prior_posterior(
    hypotheses: &[Hypothesis],
    current_state: &DVector<f64>,
    prior: &dyn Prior,
    previous: &[usize],
) -> Result<Posterior> {
    let ctx = PriorContext {
        current_state,
        previous_intentions: previous,
    };
    let log_prior: Vec<f64> = hypotheses
        .iter()
        .map(|h| prior.log_prior(&ctx, h))
        .collect();
    let hi = log_prior.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    if !hi.is_finite() {
        return Err(anyhow!("prior rules out every candidate"));
    }
    let z = ioc_core::numerics::log_sum_exp(&log_prior);
    let log_posterior: Vec<f64> = log_prior.iter().map(|x| x - z).collect();
    Ok(Posterior {
        hypotheses: hypotheses.to_vec(),
        log_likelihood: vec![0.0; hypotheses.len()],
        probabilities: log_posterior.iter().map(|x| x.exp()).collect(),
        log_prior,
        log_posterior,
    })
}

/// A next-target hypothesis (its duration is irrelevant to the transition prior).
pub fn next_hypothesis(position: [f64; 3], intention: usize) -> Hypothesis {
    Hypothesis {
        goal: hand::goal(position),
        intention,
        duration: 1,
        clamped_from: None,
    }
}

/// The next-target distribution from a current posterior: the transition is the full prior
/// applied to the next hypothesis from the current one (Markov on intentions with history
/// `[.., previous_last, current]`, distance from the current goal).
pub fn next_target(
    current: &Posterior,
    next: &[Hypothesis],
    markov: &MarkovPrior,
    alpha: f64,
    previous_last: usize,
) -> Result<Vec<f64>> {
    let dist = |a: &DVector<f64>, b: &DVector<f64>| {
        POSITION_DIMS
            .iter()
            .map(|&i| (a[i] - b[i]).powi(2))
            .sum::<f64>()
            .sqrt()
    };
    // The Markov term depends on the two intentions only: tabulate it once per call.
    let n = SYMBOLS;
    let table: Vec<f64> = (0..n * n)
        .map(|k| markov.log_prob(previous_last, k / n, k % n))
        .collect();
    let markov_term = |a: usize, b: usize| {
        if a < n && b < n {
            table[a * n + b]
        } else {
            markov.log_prob(previous_last, a, b)
        }
    };
    Ok(current.next_target(next, |h, nh| {
        markov_term(h.intention, nh.intention) - alpha * dist(&h.goal, &nh.goal)
    })?)
}

/// The transition of [`next_target`] as a table (`Markov` by the two intentions, history
/// `[.., previous_last, current]`) plus `-alpha` times the distance, for
/// `MarkovDistanceTransition::next_target`, which gives [`next_target`]'s distribution up to
/// rounding from flat target positions.
pub fn transition(
    markov: &MarkovPrior,
    alpha: f64,
    previous_last: usize,
) -> Result<MarkovDistanceTransition> {
    let n = SYMBOLS;
    let table = (0..n * n)
        .map(|k| markov.log_prob(previous_last, k / n, k % n))
        .collect();
    Ok(MarkovDistanceTransition::new(table, n, alpha)?)
}

/// Intention symbols tabulated by [`next_target`] and [`transition`] (nine intentions and the
/// start symbol).
pub const SYMBOLS: usize = 10;

/// The flat prior.
pub fn flat() -> FlatPrior {
    FlatPrior
}
