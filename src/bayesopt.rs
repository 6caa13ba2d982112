//! The search: a noise-aware Bayesian optimisation over design parameters in normalised coordinates, as
//! ask/tell, so that the store decides what is done and what is next.
//!
//! Each design's score is a mean over replicate (object, seed) pairs with a standard error. The surrogate is a
//! Gaussian process (egobox-gp, squared-exponential kernel, constant mean) whose nugget models the observation
//! noise: set from the replicates' variance when standard errors are known, estimated by maximum likelihood
//! otherwise. The acquisition is expected improvement over the best *posterior mean* at the evaluated designs
//! rather than the best observed (noisy) score — the "plug-in" noisy EI of Picheny, Wagner & Ginsbourger, "A
//! benchmark of kriging-based infill criteria for noisy optimization" (Struct. Multidisc. Optim. 48, 2013), the
//! simplest of the family to which Letham et al.'s noisy EI (Bayesian Analysis 14, 2019) belongs: with noisy
//! scores the best observed value is the luckiest draw, and EI over it chases noise.
//!
//! The cost of a proposal is bounded: up to [`EXACT_MAX`] points the GP is exact on all of them; above, on a
//! bounded [`subset`], and a [`Proposer`] keeps the hyper-parameters between proposals while the data grows
//! (docs/scale.md, "Scale, measured").

use crate::design::{Design, DesignError, Param};
use egobox_gp::correlation_models::SquaredExponentialCorr;
use egobox_gp::mean_models::ConstantMean;
use egobox_gp::{GaussianProcess, ThetaTuning};
use linfa::prelude::{Dataset, Fit};
use ndarray::{Array1, Array2};
use rand::{Rng, SeedableRng};

/// One searched parameter and the part of its range searched (stored with its search as
/// `{"param": name, "lo": …, "hi": …}`).
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Dimension {
    pub param: Param,
    pub lo: f64,
    pub hi: f64,
}

impl Dimension {
    /// The parameter's whole range.
    pub fn full(param: Param) -> Dimension {
        let i = param.info();
        Dimension {
            param,
            lo: i.lo,
            hi: i.hi,
        }
    }

    /// The value at normalised coordinate `x` ∈ [0, 1].
    /// A whole-number parameter's value is rounded: the search relaxes it to an interval and rounds, so its
    /// proposals are designs the parameter can take.
    pub fn value(&self, x: f64) -> f64 {
        let v = (self.lo + x.clamp(0.0, 1.0) * (self.hi - self.lo)).clamp(self.lo, self.hi);
        if self.param.is_integer() {
            v.round()
        } else {
            v
        }
    }
}

/// The design at normalised coordinates `x` over `dims`, starting from `base`.
pub fn design_at(base: &Design, dims: &[Dimension], x: &[f64]) -> Result<Design, DesignError> {
    let mut d = base.clone();
    for (dim, xi) in dims.iter().zip(x) {
        d.set(dim.param, dim.value(*xi))?;
    }
    Ok(d)
}

/// The score a failed or diverged design stands in the optimiser's data with: below the worst real score by a
/// quarter of its magnitude (or −10⁴ before any design succeeded), so the model learns to avoid the region without
/// a cliff that wrecks the Gaussian process's length scales.
pub fn penalty(ok_scores: &[f64]) -> f64 {
    let worst = ok_scores
        .iter()
        .copied()
        .filter(|s| s.is_finite())
        .fold(f64::INFINITY, f64::min);
    if worst.is_finite() {
        worst - 0.25 * worst.abs().max(1.0)
    } else {
        -1.0e4
    }
}

fn random_point(dim: usize, seed: u64, step: usize) -> Vec<f64> {
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(
        seed ^ (step as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15),
    );
    (0..dim).map(|_| rng.random_range(0.0..1.0)).collect()
}

/// A fitted surrogate of the score over normalised coordinates.
pub struct Surrogate {
    gp: GaussianProcess<f64, ConstantMean, SquaredExponentialCorr>,
    dim: usize,
    /// The nugget the GP was fitted with (noise variance relative to the process variance).
    pub nugget: f64,
    /// The points the GP was fitted to (all given, or the bounded subset of [`subset`]) and their scores.
    x: Array2<f64>,
    y: Array1<f64>,
    /// Which of the given points those are, when a subset ([`subset`]); `None` when all of them.
    pub fitted_on: Option<Vec<usize>>,
    /// The training coordinates' standard deviation per dimension, as egobox-gp standardises them (ddof 1, 1
    /// where constant): its kernel lengths are in these units.
    x_std: Vec<f64>,
}

/// The standard deviation of each column of `x` (ddof 1; 1 where constant), as egobox-gp standardises inputs.
fn column_std(x: &Array2<f64>) -> Vec<f64> {
    let n = x.nrows();
    (0..x.ncols())
        .map(|j| {
            let m = x.column(j).iter().sum::<f64>() / n as f64;
            let v =
                x.column(j).iter().map(|v| (v - m).powi(2)).sum::<f64>() / (n - 1).max(1) as f64;
            if v > 0.0 { v.sqrt() } else { 1.0 }
        })
        .collect()
}

/// Up to this many points the surrogate is an exact GP on all of them, with its hyper-parameters optimised at
/// every fit (every preset stays below it: the largest search, the paper's stage 2, has 100 steps). Above it,
/// an exact GP on a bounded subset of [`SUBSET_BEST`] + [`SUBSET_RECENT`] + [`SUBSET_SPREAD`] points, so a
/// proposal costs the same with 1,000 or 10,000 stored evaluations. Measured with `cargo run --release --example
/// proposal_cost -- --models 100 200 1000 10000` (shared 2-core machine, CPU seconds per fit): the exact GP
/// 0.26 s at 100 points and 1.59 s at 200 (cubic, ×10 multistart of the likelihood), so on 1,000 points it is
/// out of reach; on the subset 0.72 s at 1,000 and 0.75 s at 10,000; egobox-gp's sparse GP (FITC, 100 inducing
/// points) 1.59 s at 1,000 and 16.2 s at 10,000 — linear in the data, so still unbounded, and with its own
/// noise variance in place of the replicates' nugget. The subset keeps this GP, its noise model and a bound.
pub const EXACT_MAX: usize = 200;
/// The subset's best-scored points: the incumbent's neighbourhood, where EI exploits.
pub const SUBSET_BEST: usize = 50;
/// The subset's most recent points (the last given): where the search is working now.
pub const SUBSET_RECENT: usize = 50;
/// The subset's space-filling rest (greedy max-min distance): keeps the posterior variance, and so EI's
/// exploration, honest away from the other two parts.
pub const SUBSET_SPREAD: usize = 50;

/// The indices (ascending) of the bounded subset a large data set is fitted on: the [`SUBSET_BEST`] best
/// scores, the [`SUBSET_RECENT`] last points of the rest, and [`SUBSET_SPREAD`] more chosen one at a time as the
/// point farthest from all chosen so far. Deterministic (ties go to the lower index). All indices when `xs`
/// has no more than [`EXACT_MAX`] points.
pub fn subset(xs: &[Vec<f64>], scores: &[f64]) -> Vec<usize> {
    let n = xs.len();
    if n <= EXACT_MAX {
        return (0..n).collect();
    }
    let mut chosen = vec![false; n];
    let mut by_score: Vec<usize> = (0..n).collect();
    by_score.sort_by(|&a, &b| scores[b].total_cmp(&scores[a]).then(a.cmp(&b)));
    for &i in by_score.iter().take(SUBSET_BEST) {
        chosen[i] = true;
    }
    let mut recent = 0;
    for i in (0..n).rev() {
        if recent == SUBSET_RECENT {
            break;
        }
        if !chosen[i] {
            chosen[i] = true;
            recent += 1;
        }
    }
    let dist2 = |a: &[f64], b: &[f64]| a.iter().zip(b).map(|(p, q)| (p - q).powi(2)).sum::<f64>();
    let picked: Vec<usize> = (0..n).filter(|&i| chosen[i]).collect();
    let mut nearest: Vec<f64> = (0..n)
        .map(|i| {
            picked
                .iter()
                .map(|&j| dist2(&xs[i], &xs[j]))
                .fold(f64::INFINITY, f64::min)
        })
        .collect();
    for _ in 0..SUBSET_SPREAD {
        let Some(far) = (0..n)
            .filter(|&i| !chosen[i])
            .max_by(|&a, &b| nearest[a].total_cmp(&nearest[b]).then(b.cmp(&a)))
        else {
            break;
        };
        chosen[far] = true;
        for i in 0..n {
            nearest[i] = nearest[i].min(dist2(&xs[i], &xs[far]));
        }
    }
    (0..n).filter(|&i| chosen[i]).collect()
}

/// Nuggets tried when the noise is estimated by maximum likelihood (no replicate standard errors).
const NUGGET_GRID: [f64; 8] = [1e-6, 1e-4, 1e-3, 1e-2, 0.03, 0.1, 0.3, 1.0];

/// The nugget that makes the GP's noise term match the replicates: egobox-gp fits y/std(y) with correlation
/// matrix C + nugget·I and a process variance σ² it estimates, so the noise share of the total variance is
/// nugget/(1+nugget). With s = mean(SE²)/var(y) the share of the scores' spread that is noise, nugget = s/(1−s)
/// (s held to [10⁻⁶, 0.9] so that a design space that looks all noise still gets a usable model).
pub fn nugget_from_replicates(scores: &[f64], ses: &[f64]) -> Option<f64> {
    let se2: Vec<f64> = ses
        .iter()
        .filter(|s| s.is_finite())
        .map(|s| s * s)
        .collect();
    if se2.is_empty() || scores.len() < 2 {
        return None;
    }
    let n = scores.len() as f64;
    let mean = scores.iter().sum::<f64>() / n;
    let var = scores.iter().map(|y| (y - mean).powi(2)).sum::<f64>() / (n - 1.0);
    if var <= 0.0 || !var.is_finite() {
        return None;
    }
    let share = (se2.iter().sum::<f64>() / se2.len() as f64 / var).clamp(1e-6, 0.9);
    Some(share / (1.0 - share))
}

fn mean_square(v: &[f64]) -> f64 {
    let f: Vec<f64> = v.iter().filter(|s| s.is_finite()).map(|s| s * s).collect();
    f.iter().sum::<f64>() / f.len().max(1) as f64
}

impl Surrogate {
    /// Fits the GP to `(xs, scores)`. `ses` are the scores' standard errors (NaN where unknown, e.g. a single
    /// pair or a failed design's penalty): when any is known, the nugget comes from them, otherwise from the
    /// likelihood over `NUGGET_GRID`. `None` when the data cannot be fitted (too few or degenerate points).
    /// Above [`EXACT_MAX`] points, the GP is fitted to the bounded [`subset`] of them.
    pub fn fit(xs: &[Vec<f64>], scores: &[f64], ses: &[f64]) -> Option<Surrogate> {
        if xs.len() > EXACT_MAX && scores.len() == xs.len() && ses.len() == xs.len() {
            let keep = subset(xs, scores);
            let x: Vec<Vec<f64>> = keep.iter().map(|&i| xs[i].clone()).collect();
            let y: Vec<f64> = keep.iter().map(|&i| scores[i]).collect();
            let s: Vec<f64> = keep.iter().map(|&i| ses[i]).collect();
            return Self::fit_all(&x, &y, &s).map(|m| Surrogate {
                fitted_on: Some(keep),
                ..m
            });
        }
        Self::fit_all(xs, scores, ses)
    }

    /// The exact GP on every given point.
    fn fit_all(xs: &[Vec<f64>], scores: &[f64], ses: &[f64]) -> Option<Surrogate> {
        let n = xs.len();
        let dim = xs.first()?.len();
        if n < 2 || dim == 0 || scores.len() != n || scores.iter().any(|s| !s.is_finite()) {
            return None;
        }
        let x = Array2::from_shape_fn((n, dim), |(i, j)| xs[i][j]);
        let y = Array1::from_iter(scores.iter().copied());
        let data = Dataset::new(x.clone(), y.clone());
        let fit_with = |nugget: f64| {
            std::panic::catch_unwind(|| {
                GaussianProcess::<f64, ConstantMean, SquaredExponentialCorr>::params(
                    ConstantMean::default(),
                    SquaredExponentialCorr::default(),
                )
                .nugget(nugget)
                .fit(&data)
                .ok()
            })
            .ok()
            .flatten()
        };
        let (gp, nugget) = match nugget_from_replicates(scores, ses) {
            Some(first) => {
                // The nugget is noise variance over the *process* variance σ², which the fit estimates; the
                // scores' own spread is a poor stand-in once the search has gathered its points on a plateau.
                // So: fit, set nugget = mean(SE²)/σ², refit (three rounds reach a fixed point in practice).
                let se2 = mean_square(ses);
                let mut nu = first;
                let mut gp = fit_with(nu)?;
                for _ in 0..3 {
                    let next = (se2 / gp.variance().max(1e-300)).clamp(1e-6, 10.0);
                    if (next / nu - 1.0).abs() < 0.05 {
                        break;
                    }
                    nu = next;
                    gp = fit_with(nu)?;
                }
                (gp, nu)
            }
            None => NUGGET_GRID
                .iter()
                .filter_map(|&nu| fit_with(nu).map(|gp| (gp, nu)))
                .filter(|(gp, _)| gp.likelihood().is_finite())
                .max_by(|a, b| a.0.likelihood().total_cmp(&b.0.likelihood()))?,
        };
        let x_std = column_std(&x);
        Some(Surrogate {
            gp,
            dim,
            nugget,
            x,
            y,
            fitted_on: None,
            x_std,
        })
    }

    /// The kernel's length-scale per dimension (ARD) in the normalised coordinates the GP was fitted on: the
    /// correlation of two points is exp(−½ Σ (Δx_j / ℓ_j)²). egobox-gp fits θ_j on standardised inputs,
    /// exp(−½ Σ (θ_j Δx_j / s_j)²), so ℓ_j = s_j / θ_j. A long length-scale (≫ 1, the searched range) means the
    /// score hardly changes along that parameter.
    pub fn length_scales(&self) -> Vec<f64> {
        self.gp
            .theta()
            .iter()
            .zip(&self.x_std)
            .map(|(t, s)| s / t.max(1e-300))
            .collect()
    }

    /// This GP with more observations `(xs, ys)` added, its hyper-parameters (length scales, nugget) kept: one
    /// factorisation, no likelihood search. What the kriging believer needs once the fitted data is large: the
    /// believed points change the posterior near them, not what the data says about length scales.
    pub fn condition_on(&self, xs: &[Vec<f64>], ys: &[f64]) -> Option<Surrogate> {
        if xs.len() != ys.len() || xs.iter().any(|x| x.len() != self.dim) {
            return None;
        }
        let n = self.x.nrows() + xs.len();
        let x = Array2::from_shape_fn((n, self.dim), |(i, j)| {
            if i < self.x.nrows() {
                self.x[[i, j]]
            } else {
                xs[i - self.x.nrows()][j]
            }
        });
        let y = Array1::from_iter(self.y.iter().copied().chain(ys.iter().copied()));
        Self::with_hyper(x, y, &self.length_scales(), self.nugget)
    }

    /// The GP on `(x, y)` with the `length_scales` (in normalised coordinates, see
    /// [`Surrogate::length_scales`]) and `nugget` given rather than searched. egobox-gp's θ is per
    /// standardised input, so it is derived from the length scales and this data's spread: the same length
    /// scales on data with another spread are the same kernel.
    fn with_hyper(
        x: Array2<f64>,
        y: Array1<f64>,
        length_scales: &[f64],
        nugget: f64,
    ) -> Option<Surrogate> {
        let x_std = column_std(&x);
        let theta = Array1::from_iter(
            x_std
                .iter()
                .zip(length_scales)
                .map(|(s, l)| s / l.max(1e-300)),
        );
        let data = Dataset::new(x.clone(), y.clone());
        let gp = std::panic::catch_unwind(|| {
            GaussianProcess::<f64, ConstantMean, SquaredExponentialCorr>::params(
                ConstantMean::default(),
                SquaredExponentialCorr::default(),
            )
            .theta_tuning(ThetaTuning::Fixed(theta))
            .nugget(nugget)
            .fit(&data)
            .ok()
        })
        .ok()
        .flatten()?;
        Some(Surrogate {
            gp,
            dim: x.ncols(),
            nugget,
            x,
            y,
            fitted_on: None,
            x_std,
        })
    }

    /// Posterior mean and variance of the latent score (without the observation noise) at `points`.
    pub fn predict(&self, points: &[Vec<f64>]) -> Option<(Vec<f64>, Vec<f64>)> {
        if points.is_empty() {
            return Some((vec![], vec![]));
        }
        let x = Array2::from_shape_fn((points.len(), self.dim), |(i, j)| points[i][j]);
        let (m, v) = self.gp.predict_valvar(&x).ok()?;
        let (m, v): (Vec<f64>, Vec<f64>) = (m.to_vec(), v.to_vec());
        (m.iter().chain(&v).all(|z| z.is_finite())).then_some((m, v))
    }
}

/// Expected improvement of a maximisation over `incumbent` at posterior mean `mu`, variance `var`.
pub fn expected_improvement(mu: f64, var: f64, incumbent: f64) -> f64 {
    let s = var.max(0.0).sqrt();
    let gain = mu - incumbent;
    if s < 1e-12 {
        return gain.max(0.0);
    }
    let z = gain / s;
    let pdf = (-0.5 * z * z).exp() / (2.0 * std::f64::consts::PI).sqrt();
    let cdf = 1.0 - crate::stats::normal_sf(z);
    gain * cdf + s * pdf
}

/// Indices of the evaluated designs ranked by posterior mean, best first (the recommendation under noise: Ax's
/// "best predicted" arm). Falls back to the raw scores when no model can be fitted.
pub fn rank_by_posterior_mean(xs: &[Vec<f64>], scores: &[f64], ses: &[f64]) -> Vec<usize> {
    let means = Surrogate::fit(xs, scores, ses)
        .and_then(|m| m.predict(xs))
        .map(|(m, _)| m)
        .unwrap_or_else(|| scores.to_vec());
    let mut order: Vec<usize> = (0..xs.len()).collect();
    order.sort_by(|&a, &b| means[b].total_cmp(&means[a]));
    order
}

/// The posterior means at the evaluated designs (the raw scores when no model can be fitted).
pub fn posterior_means(xs: &[Vec<f64>], scores: &[f64], ses: &[f64]) -> Vec<f64> {
    Surrogate::fit(xs, scores, ses)
        .and_then(|m| m.predict(xs))
        .map(|(m, _)| m)
        .unwrap_or_else(|| scores.to_vec())
}

/// How a search draws its points: the space's dimension (coordinates in the unit cube), the number of uniform
/// random starts before the GP takes over, and the seed of both.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Draw {
    pub dim: usize,
    pub random_starts: usize,
    pub seed: u64,
}

impl Draw {
    /// `dim` coordinates, `random_starts` random points first, seeded by `seed`.
    pub const fn new(dim: usize, random_starts: usize, seed: u64) -> Draw {
        Draw {
            dim,
            random_starts,
            seed,
        }
    }
}

/// The next point to evaluate. The first `random_starts` points are uniform random (seeded by `seed` and the
/// step); after that, the maximiser of expected improvement over the best posterior mean at the evaluated
/// points, of the noise-aware GP fitted to `(xs, scores, ses)` (`ses`: standard errors, NaN where unknown). The
/// maximiser is searched over 512·dim seeded random candidates and 64 local moves around each of the 8 best.
/// If the GP cannot be fitted (degenerate data), a random point is taken and the search goes on.
pub fn suggest(xs: &[Vec<f64>], scores: &[f64], ses: &[f64], draw: Draw) -> Vec<f64> {
    let Draw {
        dim,
        random_starts,
        seed,
    } = draw;
    let step = xs.len();
    if step < random_starts.max(2) {
        return random_point(dim, seed, step);
    }
    let Some(model) = Surrogate::fit(xs, scores, ses) else {
        return random_point(dim, seed, step);
    };
    maximise_ei(&model, dim, seed, step)
}

/// The maximiser of `model`'s expected improvement over its best posterior mean at the points it was fitted to
/// (all the data, or the bounded subset), as [`suggest`] describes; a random point when EI is zero everywhere
/// or the model cannot predict. `step` (the number of data points) seeds the candidates.
fn maximise_ei(model: &Surrogate, dim: usize, seed: u64, step: usize) -> Vec<f64> {
    let fitted: Vec<Vec<f64>> = model.x.rows().into_iter().map(|r| r.to_vec()).collect();
    let Some((at_data, _)) = model.predict(&fitted) else {
        return random_point(dim, seed, step);
    };
    let incumbent = at_data.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0x5EED ^ (step as u64) << 20);
    let mut cands: Vec<Vec<f64>> = (0..512 * dim)
        .map(|_| (0..dim).map(|_| rng.random_range(0.0..1.0)).collect())
        .collect();
    let score = |cands: &[Vec<f64>]| -> Option<Vec<f64>> {
        let (m, v) = model.predict(cands)?;
        Some(
            m.iter()
                .zip(&v)
                .map(|(m, v)| expected_improvement(*m, *v, incumbent))
                .collect(),
        )
    };
    let Some(mut ei) = score(&cands) else {
        return random_point(dim, seed, step);
    };
    let mut order: Vec<usize> = (0..cands.len()).collect();
    order.sort_by(|&a, &b| ei[b].total_cmp(&ei[a]));
    let mut local = Vec::new();
    for &i in order.iter().take(8) {
        for k in 0..64 {
            let r = 0.1 * 0.5f64.powi(k % 4);
            local.push(
                cands[i]
                    .iter()
                    .map(|c| (c + r * (rng.random_range(-1.0..1.0))).clamp(0.0, 1.0))
                    .collect::<Vec<f64>>(),
            );
        }
    }
    if let Some(more) = score(&local) {
        cands.extend(local);
        ei.extend(more);
    }
    let best = (0..cands.len())
        .max_by(|&a, &b| ei[a].total_cmp(&ei[b]))
        .unwrap_or(0);
    if ei[best] > 0.0 {
        cands.swap_remove(best)
    } else {
        random_point(dim, seed, step)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bo_finds_the_peak_of_a_smooth_function() {
        let f = |x: &[f64]| -(x[0] - 0.3).powi(2) * 100.0;
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for _ in 0..12 {
            let nan = vec![f64::NAN; ys.len()];
            let x = suggest(&xs, &ys, &nan, Draw::new(1, 3, 7));
            ys.push(f(&x));
            xs.push(x);
        }
        let best = ys.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        assert!(best > -0.5, "best {best} at {xs:?}");
        // Deterministic: the same data and seed suggest the same point.
        let nan = vec![f64::NAN; ys.len()];
        assert_eq!(
            suggest(&xs, &ys, &nan, Draw::new(1, 3, 7)),
            suggest(&xs, &ys, &nan, Draw::new(1, 3, 7))
        );
    }

    /// A 2-D function with its global peak (height 1) at (0.7, 0.3) and a lesser one (0.5) at (0.2, 0.8).
    fn two_peaks(x: &[f64]) -> f64 {
        let g = |cx: f64, cy: f64, w: f64| (-((x[0] - cx).powi(2) + (x[1] - cy).powi(2)) / w).exp();
        g(0.7, 0.3, 0.06) + 0.5 * g(0.2, 0.8, 0.04)
    }

    const OPTIMUM: [f64; 2] = [0.7, 0.3];
    /// Noise of one replicate: σ 0.35 (a third of the peak's height), 3 replicates per design (SE ≈ 0.2).
    const NOISE: f64 = 0.35;
    const REPLICATES: usize = 3;
    const BUDGET: usize = 30;

    /// One design's replicated score: mean and standard error of noisy draws, as the pipeline stores them.
    fn observe(x: &[f64], rng: &mut rand_chacha::ChaCha8Rng) -> (f64, f64) {
        let draws: Vec<f64> = (0..REPLICATES)
            .map(|_| {
                let z: f64 = rand_distr::Distribution::sample(&rand_distr::StandardNormal, rng);
                two_peaks(x) + NOISE * z
            })
            .collect();
        crate::stats::mean_se(&draws)
    }

    fn distance(x: &[f64]) -> f64 {
        ((x[0] - OPTIMUM[0]).powi(2) + (x[1] - OPTIMUM[1]).powi(2)).sqrt()
    }

    /// Random search's pick over `BUDGET` uniform designs: the best observed mean.
    fn random_search_pick(rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
        let (mut rx, mut ry) = (Vec::new(), Vec::new());
        for _ in 0..BUDGET {
            let x: Vec<f64> = (0..2).map(|_| rng.random_range(0.0..1.0)).collect();
            ry.push(observe(&x, rng).0);
            rx.push(x);
        }
        let best = (0..BUDGET)
            .max_by(|&a, &b| ry[a].total_cmp(&ry[b]))
            .unwrap();
        rx.swap_remove(best)
    }

    /// The noise-aware search's pick: the evaluated design with the best posterior mean.
    fn noise_aware_pick(run: u64, rng: &mut rand_chacha::ChaCha8Rng) -> Vec<f64> {
        let (mut xs, mut ys, mut ses) = (Vec::new(), Vec::new(), Vec::new());
        for _ in 0..BUDGET {
            let x = suggest(&xs, &ys, &ses, Draw::new(2, 8, run));
            let (m, se) = observe(&x, rng);
            xs.push(x);
            ys.push(m);
            ses.push(se);
        }
        let best = rank_by_posterior_mean(&xs, &ys, &ses)[0];
        xs.swap_remove(best)
    }

    /// Over 20 seeded runs, how often `contender`'s pick is nearer the optimum than random search's at the same
    /// budget, and both median distances.
    fn duel(
        contender: &dyn Fn(u64, &mut rand_chacha::ChaCha8Rng) -> Vec<f64>,
    ) -> (usize, f64, f64) {
        let (mut wins, mut dc, mut dr) = (0, Vec::new(), Vec::new());
        for run in 0..20u64 {
            let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(1000 + run);
            let c = distance(&contender(run, &mut rng));
            let r = distance(&random_search_pick(&mut rng));
            wins += usize::from(c < r);
            dc.push(c);
            dr.push(r);
        }
        let median = |v: &mut Vec<f64>| {
            v.sort_by(|a, b| a.total_cmp(b));
            (v[9] + v[10]) / 2.0
        };
        (wins, median(&mut dc), median(&mut dr))
    }

    /// The noise-aware search against random search at the same budget (30 designs × 3 replicates), over 20
    /// seeded runs: its pick (the best posterior mean) must be nearer the optimum than random search's pick (the
    /// best observed mean) in at least 14 runs. Random search against itself wins half the runs on average, so
    /// the bound fails for random search with probability ~6 % (binomial(20, ½) ≥ 14) — and the same harness with
    /// random search in the contender's place is checked to fail it.
    #[test]
    fn noise_aware_search_picks_nearer_the_optimum_than_random_search() {
        let (wins, mb, mr) = duel(&noise_aware_pick);
        eprintln!(
            "noise-aware search nearer in {wins}/20 runs; median distance {mb:.3} vs random {mr:.3}"
        );
        assert!(
            wins >= 14,
            "nearer in only {wins}/20 runs (median {mb:.3} vs {mr:.3})"
        );
        let (rwins, rm, _) = duel(&|_, rng| random_search_pick(rng));
        eprintln!("random search in its place: nearer in {rwins}/20 runs; median distance {rm:.3}");
        assert!(
            rwins < 14,
            "the test does not tell random search apart: {rwins}/20"
        );
    }

    #[test]
    fn the_nugget_follows_the_replicates() {
        // Scores spread 1 (variance 1); SE² 0.25 → a quarter of the spread is noise → nugget 1/3.
        let scores = [-1.0, 1.0, -1.0, 1.0];
        let var = 4.0 / 3.0;
        let se = (0.25f64 * var).sqrt();
        let nu = nugget_from_replicates(&scores, &[se; 4]).unwrap();
        assert!((nu - 1.0 / 3.0).abs() < 1e-12, "{nu}");
        assert!(nugget_from_replicates(&scores, &[f64::NAN; 4]).is_none());
        // A smooth noiseless function gets a small estimated nugget and a posterior mean that interpolates it.
        let xs: Vec<Vec<f64>> = (0..8).map(|i| vec![i as f64 / 7.0]).collect();
        let ys: Vec<f64> = xs.iter().map(|x| (3.0 * x[0]).sin()).collect();
        let m = Surrogate::fit(&xs, &ys, &[f64::NAN; 8]).unwrap();
        assert!(m.nugget <= 1e-3, "{}", m.nugget);
        let (mu, _) = m.predict(&[vec![0.5]]).unwrap();
        assert!((mu[0] - 1.5f64.sin()).abs() < 0.02, "{mu:?}");
    }

    #[test]
    fn penalty_sits_below_the_worst() {
        assert_eq!(penalty(&[-100.0, -50.0]), -125.0);
        assert_eq!(penalty(&[]), -1.0e4);
    }
}

/// How evaluations still in flight entered a proposal.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PendingStrategy {
    /// Nothing was in flight.
    None,
    /// Each pending point stands in the data at the GP's posterior mean there (the kriging believer of
    /// Ginsbourger, Le Riche & Carraro, "Kriging is well-suited to parallelize optimization", 2010): EI near it
    /// drops to what one more sample there would add, so the next proposal goes elsewhere.
    KrigingBeliever,
    /// No GP could be fitted yet: each pending point stands at the lowest score seen (constant liar, minimum).
    ConstantLiarMinimum,
}

/// The data `(xs, scores, ses)` with the `pending` points (evaluations in flight) appended as believed
/// observations, so that [`suggest`] proposes a point other than those being evaluated. The appended standard
/// errors are NaN (a belief carries no replicate spread).
pub fn with_pending(
    xs: &[Vec<f64>],
    scores: &[f64],
    ses: &[f64],
    pending: &[Vec<f64>],
) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>, PendingStrategy) {
    let (mut x, mut y, mut s) = (xs.to_vec(), scores.to_vec(), ses.to_vec());
    if pending.is_empty() {
        return (x, y, s, PendingStrategy::None);
    }
    let (beliefs, strategy) = match Surrogate::fit(xs, scores, ses).and_then(|m| m.predict(pending))
    {
        Some((mu, _)) => (mu, PendingStrategy::KrigingBeliever),
        None => {
            let lie = scores
                .iter()
                .copied()
                .filter(|v| v.is_finite())
                .fold(f64::INFINITY, f64::min);
            let lie = if lie.is_finite() { lie } else { penalty(&[]) };
            (
                vec![lie; pending.len()],
                PendingStrategy::ConstantLiarMinimum,
            )
        }
    };
    x.extend(pending.iter().cloned());
    y.extend(beliefs);
    s.extend(std::iter::repeat_n(f64::NAN, pending.len()));
    (x, y, s, strategy)
}

/// The next point to evaluate while the `pending` points are in flight, and how they entered: what
/// [`with_pending`] followed by [`suggest`] gives, as long as data and pending points together are no more than
/// [`EXACT_MAX`]. Above that, the hyper-parameters are fitted once, to the done data (its bounded [`subset`]),
/// and the pending points' beliefs condition that GP ([`Surrogate::condition_on`]) instead of a second
/// likelihood search: the cost of a proposal is then bounded whatever the number of stored evaluations.
pub fn propose(
    xs: &[Vec<f64>],
    scores: &[f64],
    ses: &[f64],
    pending: &[Vec<f64>],
    draw: Draw,
) -> (Vec<f64>, PendingStrategy) {
    let step = xs.len() + pending.len();
    let small = || {
        let (x, y, s, how) = with_pending(xs, scores, ses, pending);
        (suggest(&x, &y, &s, draw), how)
    };
    if pending.is_empty() || step <= EXACT_MAX || step < draw.random_starts.max(2) {
        return small();
    }
    let believed = Surrogate::fit(xs, scores, ses).and_then(|m| {
        let (beliefs, _) = m.predict(pending)?;
        m.condition_on(pending, &beliefs)
    });
    match believed {
        Some(model) => (
            maximise_ei(&model, draw.dim, draw.seed, step),
            PendingStrategy::KrigingBeliever,
        ),
        None => small(),
    }
}

/// Once the done data has grown by this share since the hyper-parameters were last searched, a [`Proposer`]
/// searches them again. Between searches a proposal conditions a GP with the kept ones: its cost is then the
/// factorisation and EI, not the likelihood search (0.9 of the 1.0 CPU s of a cold proposal, measured).
pub const REFIT_GROWTH: f64 = 0.1;

/// Proposes the steps of one search, as [`propose`] does, but above [`EXACT_MAX`] points keeps the GP's
/// hyper-parameters (length scales and nugget) from one proposal to the next and searches them again only once
/// the done data has grown by [`REFIT_GROWTH`]. What the data says about length scales and noise changes little
/// when a tenth more points arrive; re-deriving it at every proposal is what would make one coordinator the
/// bottleneck of a large array. Up to [`EXACT_MAX`] points it is [`propose`] exactly.
#[derive(Default)]
pub struct Proposer {
    kept: std::sync::Mutex<Option<Kept>>,
}

/// Hyper-parameters a [`Proposer`] keeps, and the number of done points they were searched on.
struct Kept {
    searched_at: usize,
    length_scales: Vec<f64>,
    nugget: f64,
}

impl Proposer {
    /// The next point while `pending` points are in flight, and how they entered (see [`propose`]).
    pub fn propose(
        &self,
        xs: &[Vec<f64>],
        scores: &[f64],
        ses: &[f64],
        pending: &[Vec<f64>],
        draw: Draw,
    ) -> (Vec<f64>, PendingStrategy) {
        let n = xs.len();
        if n + pending.len() <= EXACT_MAX || n <= EXACT_MAX || scores.len() != n || ses.len() != n {
            return propose(xs, scores, ses, pending, draw);
        }
        let dim = draw.dim;
        let mut kept = self.kept.lock().unwrap_or_else(|e| e.into_inner());
        let fresh = kept
            .as_ref()
            .is_some_and(|k| (n as f64) < k.searched_at as f64 * (1.0 + REFIT_GROWTH));
        let model = if fresh {
            let k = kept.as_ref().expect("checked above");
            let keep = subset(xs, scores);
            let x = Array2::from_shape_fn((keep.len(), dim), |(i, j)| xs[keep[i]][j]);
            let y = Array1::from_iter(keep.iter().map(|&i| scores[i]));
            Surrogate::with_hyper(x, y, &k.length_scales, k.nugget)
        } else {
            let m = Surrogate::fit(xs, scores, ses);
            *kept = m.as_ref().map(|m| Kept {
                searched_at: n,
                length_scales: m.length_scales(),
                nugget: m.nugget,
            });
            m
        };
        drop(kept);
        let step = n + pending.len();
        let believed = model.and_then(|m| {
            if pending.is_empty() {
                return Some((m, PendingStrategy::None));
            }
            let (beliefs, _) = m.predict(pending)?;
            Some((
                m.condition_on(pending, &beliefs)?,
                PendingStrategy::KrigingBeliever,
            ))
        });
        match believed {
            Some((model, how)) => (maximise_ei(&model, dim, draw.seed, step), how),
            None => propose(xs, scores, ses, pending, draw),
        }
    }
}

#[cfg(test)]
mod pending_tests {
    use super::*;

    #[test]
    fn a_point_in_flight_steers_the_next_proposal_away() {
        // A 1-D bump at 0.7, sampled at six points; the point EI proposes first is then put in flight.
        let xs: Vec<Vec<f64>> = [0.05, 0.25, 0.45, 0.6, 0.85, 0.95]
            .iter()
            .map(|&x| vec![x])
            .collect();
        let ys: Vec<f64> = xs.iter().map(|x| -(x[0] - 0.7f64).powi(2) * 10.0).collect();
        let ses = vec![0.01; xs.len()];
        let first = suggest(&xs, &ys, &ses, Draw::new(1, 2, 7));
        let (x2, y2, s2, how) = with_pending(&xs, &ys, &ses, std::slice::from_ref(&first));
        assert_eq!(
            (how, x2.len(), y2.len(), s2.len()),
            (PendingStrategy::KrigingBeliever, 7, 7, 7)
        );
        assert!(s2[6].is_nan());
        let second = suggest(&x2, &y2, &s2, Draw::new(1, 2, 7));
        assert!(
            (second[0] - first[0]).abs() > 1e-3,
            "the same point proposed twice: {first:?} then {second:?}"
        );
        // Without data to fit, the pending point stands at the lowest score.
        let (_, y, _, how) = with_pending(&xs[..1], &ys[..1], &ses[..1], &[vec![0.5]]);
        assert_eq!((how, y[1]), (PendingStrategy::ConstantLiarMinimum, ys[0]));
    }
}

#[cfg(test)]
mod large_tests {
    use super::*;

    /// `n` seeded uniform points in 2-D with a noisy bump at (0.7, 0.3) (noise σ 0.05).
    fn data(n: usize, seed: u64) -> (Vec<Vec<f64>>, Vec<f64>, Vec<f64>) {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let xs: Vec<Vec<f64>> = (0..n)
            .map(|_| vec![rng.random_range(0.0..1.0), rng.random_range(0.0..1.0)])
            .collect();
        let ys = xs
            .iter()
            .map(|x| {
                (-((x[0] - 0.7).powi(2) + (x[1] - 0.3).powi(2)) / 0.05).exp()
                    + 0.05 * rng.random_range(-1.0..1.0)
            })
            .collect();
        (xs, ys, vec![0.05; n])
    }

    #[test]
    fn the_subset_keeps_the_best_the_latest_and_spreads_the_rest() {
        let (xs, ys, _) = data(1000, 1);
        assert_eq!(subset(&xs[..EXACT_MAX], &ys[..EXACT_MAX]).len(), EXACT_MAX);
        let keep = subset(&xs, &ys);
        assert_eq!(keep.len(), SUBSET_BEST + SUBSET_RECENT + SUBSET_SPREAD);
        assert_eq!(keep, subset(&xs, &ys), "deterministic");
        let mut best: Vec<usize> = (0..1000).collect();
        best.sort_by(|&a, &b| ys[b].total_cmp(&ys[a]));
        assert!(best[..SUBSET_BEST].iter().all(|i| keep.contains(i)));
        assert!((1000 - SUBSET_RECENT..1000).all(|i| keep.contains(&i)));
        // The spread part covers the square: every cell of a 3 × 3 grid holds a kept point.
        for cell in 0..9 {
            let (cx, cy) = ((cell % 3) as f64 / 3.0, (cell / 3) as f64 / 3.0);
            assert!(
                keep.iter().any(|&i| (xs[i][0] - cx) * 3.0 >= 0.0
                    && (xs[i][0] - cx) * 3.0 < 1.0
                    && (xs[i][1] - cy) * 3.0 >= 0.0
                    && (xs[i][1] - cy) * 3.0 < 1.0),
                "cell {cell} empty"
            );
        }
    }

    #[test]
    fn a_large_search_recommends_and_proposes_near_the_peak_and_away_from_flight() {
        let (xs, ys, ses) = data(1000, 2);
        let m = Surrogate::fit(&xs, &ys, &ses).unwrap();
        assert_eq!(m.fitted_on.as_ref().map(Vec::len), Some(150));
        // Conditioning on nothing reproduces the fitted posterior.
        let probe = vec![vec![0.5, 0.5], vec![0.7, 0.3]];
        let same = m.condition_on(&[], &[]).unwrap();
        let (a, b) = (m.predict(&probe).unwrap(), same.predict(&probe).unwrap());
        assert!(a.0.iter().zip(&b.0).all(|(p, q)| (p - q).abs() < 1e-9));
        // The recommendation (best posterior mean over all 1,000) is near the peak.
        let top = &xs[rank_by_posterior_mean(&xs, &ys, &ses)[0]];
        assert!(
            ((top[0] - 0.7).powi(2) + (top[1] - 0.3).powi(2)).sqrt() < 0.1,
            "{top:?}"
        );
        // With nothing in flight the proposal goes where EI is highest; in flight there, the next goes elsewhere.
        let (first, how) = propose(&xs, &ys, &ses, &[], Draw::new(2, 8, 3));
        assert_eq!(how, PendingStrategy::None);
        let flying = vec![first.clone(); 1];
        let (second, how) = propose(&xs, &ys, &ses, &flying, Draw::new(2, 8, 3));
        assert_eq!(how, PendingStrategy::KrigingBeliever);
        let moved = ((second[0] - first[0]).powi(2) + (second[1] - first[1]).powi(2)).sqrt();
        assert!(moved > 1e-3, "{first:?} proposed again: {second:?}");
    }

    #[test]
    fn a_proposer_keeps_its_hyper_parameters_until_the_data_grows_a_tenth() {
        let (xs, ys, ses) = data(1100, 4);
        let p = Proposer::default();
        let searched = |p: &Proposer| p.kept.lock().unwrap().as_ref().map(|k| k.searched_at);
        let pending = vec![vec![0.7, 0.3]];
        // The proposer's proposal on the first `n` evaluations.
        let on_first =
            |n: usize| p.propose(&xs[..n], &ys[..n], &ses[..n], &pending, Draw::new(2, 8, 5));
        let cold = on_first(1000);
        assert_eq!(searched(&p), Some(1000));
        // The same data with the kept hyper-parameters is the same GP: the same proposal.
        let warm = on_first(1000);
        assert_eq!(cold, warm);
        assert_eq!(cold.1, PendingStrategy::KrigingBeliever);
        on_first(1099);
        assert_eq!(searched(&p), Some(1000));
        on_first(1100);
        assert_eq!(searched(&p), Some(1100));
        // Small data: exactly `propose`.
        assert_eq!(
            on_first(50),
            propose(
                &xs[..50],
                &ys[..50],
                &ses[..50],
                &pending,
                Draw::new(2, 8, 5)
            )
        );
    }
}
