//! Variance-based sensitivity: Sobol' indices of a function over the unit box, and the importance of each
//! stage-2 parameter read from the search's surrogate.
//!
//! The first-order index S_i is the share of the output's variance that x_i explains alone, Var(E[f | x_i]) /
//! Var(f); the total index S_Ti adds every interaction x_i takes part in, E[Var(f | x_{~i})] / Var(f). Both are
//! estimated from one Saltelli design: two independent uniform samples A and B of N points, and for each i the
//! matrix AB_i (A with column i taken from B), N·(d + 2) evaluations in all. First order by Saltelli et al.'s
//! estimator (2010, "Variance based sensitivity analysis of model output", Comput. Phys. Commun. 181, Table 2,
//! (b)): V_i ≈ mean((f(B) − f̄) · (f(AB_i) − f(A))); total by Jansen's (1999): V_Ti ≈ mean((f(A) − f(AB_i))²) / 2.

use crate::bayesopt::Surrogate;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};

/// Sobol' indices of one function: per input, first order and total, and the output variance they divide.
#[derive(Debug, Clone, PartialEq)]
pub struct SobolIndices {
    pub first: Vec<f64>,
    pub total: Vec<f64>,
    /// Var(f) over the box, from A and B together.
    pub variance: f64,
}

/// A Saltelli design over the unit box `[0, 1]^dim`: the base samples A and B (seeded, uniform).
#[derive(Debug, Clone)]
pub struct SaltelliDesign {
    dim: usize,
    a: Vec<Vec<f64>>,
    b: Vec<Vec<f64>>,
}

impl SaltelliDesign {
    /// `n` base points of each of A and B, drawn from a ChaCha8 stream seeded by `seed`.
    pub fn new(dim: usize, n: usize, seed: u64) -> SaltelliDesign {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut draw = || -> Vec<Vec<f64>> {
            (0..n)
                .map(|_| (0..dim).map(|_| rng.random_range(0.0..1.0)).collect())
                .collect()
        };
        let a = draw();
        let b = draw();
        SaltelliDesign { dim, a, b }
    }

    /// Every point the estimators need, in the order [`SaltelliDesign::indices`] reads their values: A, B,
    /// then AB_0 … AB_{dim−1}.
    pub fn points(&self) -> Vec<Vec<f64>> {
        let mut out = Vec::with_capacity(self.a.len() * (self.dim + 2));
        out.extend(self.a.iter().cloned());
        out.extend(self.b.iter().cloned());
        for i in 0..self.dim {
            out.extend(self.a.iter().zip(&self.b).map(|(a, b)| {
                let mut p = a.clone();
                p[i] = b[i];
                p
            }));
        }
        out
    }

    /// The indices from the function's values at [`SaltelliDesign::points`]. A function that does not vary
    /// (zero variance) has no indices: NaN.
    pub fn indices(&self, values: &[f64]) -> SobolIndices {
        let n = self.a.len();
        assert_eq!(
            values.len(),
            n * (self.dim + 2),
            "one value per design point"
        );
        let (fa, rest) = values.split_at(n);
        let (fb, fab) = rest.split_at(n);
        let all = || fa.iter().chain(fb);
        let mean = all().sum::<f64>() / (2 * n) as f64;
        let variance = all().map(|y| (y - mean).powi(2)).sum::<f64>() / (2 * n - 1).max(1) as f64;
        let flat = variance.is_nan() || variance <= 1e-300 * mean.abs().max(1.0);
        let (mut first, mut total) = (Vec::new(), Vec::new());
        for i in 0..self.dim {
            let fi = &fab[i * n..(i + 1) * n];
            // f(B) centred: the estimator is unbiased either way, but its variance grows with mean², and a
            // score's mean (a return of 1000) is large beside its spread over the box.
            let vi = (0..n)
                .map(|j| (fb[j] - mean) * (fi[j] - fa[j]))
                .sum::<f64>()
                / n as f64;
            let vti = (0..n).map(|j| (fa[j] - fi[j]).powi(2)).sum::<f64>() / (2 * n) as f64;
            first.push(if flat { f64::NAN } else { vi / variance });
            total.push(if flat { f64::NAN } else { vti / variance });
        }
        SobolIndices {
            first,
            total,
            variance,
        }
    }
}

/// Sobol' indices of `f` (evaluated on a batch of points) over `[0, 1]^dim`, from `n` base points.
pub fn sobol_indices(
    f: &dyn Fn(&[Vec<f64>]) -> Vec<f64>,
    dim: usize,
    n: usize,
    seed: u64,
) -> SobolIndices {
    let design = SaltelliDesign::new(dim, n, seed);
    design.indices(&f(&design.points()))
}

/// A quantity and its 95 % interval (NaN bounds when too few refits succeeded).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    pub value: f64,
    pub lo: f64,
    pub hi: f64,
}

/// Each searched parameter's importance from the stage-2 surrogate: the Sobol' indices of the GP's posterior
/// mean over the searched box and the GP's ARD length-scales, each with a 95 % interval from refitting the GP
/// to random halves of the evaluations (the delete-half jackknife).
#[derive(Debug, Clone)]
pub struct SurrogateImportance {
    /// The evaluations the GP was fitted to.
    pub n: usize,
    pub first: Vec<Estimate>,
    pub total: Vec<Estimate>,
    /// The squared-exponential kernel's length-scale per parameter in the searched box's unit coordinates
    /// (1 = the parameter's whole searched range).
    pub length_scale: Vec<Estimate>,
    /// The GP's nugget (noise variance / process variance) of the fit to all evaluations.
    pub nugget: f64,
    /// Half-sample refits that gave a model, of those tried.
    pub refits: (usize, usize),
    /// Base points of the Saltelli design (N·(d + 2) posterior-mean evaluations per fit).
    pub sobol_points: usize,
}

/// Base points of the Saltelli design over the posterior mean; the estimator's own Monte-Carlo error at this
/// size (≈ 0.01 on the Ishigami function, see the tests) is small beside the half-samples' spread.
pub const SOBOL_BASE_POINTS: usize = 4096;
/// Random halves of the evaluations the GP is refitted to, for the intervals.
pub const HALF_SAMPLE_REFITS: usize = 100;

fn percentile(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let k = (q * (sorted.len() - 1) as f64).round() as usize;
    sorted[k.min(sorted.len() - 1)]
}

/// The importance of each coordinate of `xs` (unit-box coordinates of the searched parameters) for `scores`
/// (with standard errors `ses`, NaN where unknown), read from the noise-aware GP the search fits
/// ([`Surrogate::fit`]). `None` when no GP can be fitted to the data. Deterministic in `seed`.
pub fn surrogate_importance(
    xs: &[Vec<f64>],
    scores: &[f64],
    ses: &[f64],
    refits: usize,
    seed: u64,
) -> Option<SurrogateImportance> {
    let dim = xs.first()?.len();
    let design = SaltelliDesign::new(dim, SOBOL_BASE_POINTS, seed);
    let points = design.points();
    // One fit's reading: first-order, total and length-scale per dimension.
    let read = |m: &Surrogate| -> Option<[Vec<f64>; 3]> {
        let (mean, _) = m.predict(&points)?;
        let s = design.indices(&mean);
        Some([s.first, s.total, m.length_scales()])
    };
    let full = Surrogate::fit(xs, scores, ses)?;
    let whole = read(&full)?;
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed ^ 0xB007);
    let n = xs.len();
    let mut boots: Vec<[Vec<f64>; 3]> = Vec::new();
    for _ in 0..refits {
        // A random half of the evaluations, without replacement: the delete-d jackknife with d = n/2 (Shao & Wu
        // 1989), whose half-sample estimates spread as the full fit's estimate does (for a smooth statistic,
        // Var over halves = σ²(2/n − 1/n) = σ²/n), so their percentiles are the interval (Wu's jackknife
        // histogram, 1990) without rescaling. Not the resampling bootstrap: a GP handed exact repeats fits them
        // as a noiseless cluster and shortens its length-scales (on the test below its intervals left out the
        // full fit's value).
        let mut pick: Vec<usize> = (0..n).collect();
        pick.shuffle(&mut rng);
        pick.truncate(n.div_ceil(2).max(2));
        let bx: Vec<Vec<f64>> = pick.iter().map(|&i| xs[i].clone()).collect();
        let by: Vec<f64> = pick.iter().map(|&i| scores[i]).collect();
        let bs: Vec<f64> = pick.iter().map(|&i| ses[i]).collect();
        if let Some(r) = Surrogate::fit(&bx, &by, &bs).and_then(|m| read(&m))
            && r.iter().flatten().all(|v| v.is_finite())
        {
            boots.push(r);
        }
    }
    // Intervals only from enough refits to place a 95 % interval's ends (at least 20).
    let estimates = |k: usize| -> Vec<Estimate> {
        (0..dim)
            .map(|i| {
                let mut v: Vec<f64> = boots.iter().map(|b| b[k][i]).collect();
                v.sort_by(f64::total_cmp);
                let (lo, hi) = if v.len() >= 20 {
                    (percentile(&v, 0.025), percentile(&v, 0.975))
                } else {
                    (f64::NAN, f64::NAN)
                };
                Estimate {
                    value: whole[k][i],
                    lo,
                    hi,
                }
            })
            .collect()
    };
    Some(SurrogateImportance {
        n,
        first: estimates(0),
        total: estimates(1),
        length_scale: estimates(2),
        nugget: full.nugget,
        refits: (boots.len(), refits),
        sobol_points: SOBOL_BASE_POINTS,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// The Ishigami function, sin x₁ + a sin² x₂ + b x₃⁴ sin x₁ on [−π, π]³ (a = 7, b = 0.1), the unit box
    /// mapped onto it. Its indices are known in closed form (Ishigami & Homma 1990; Saltelli et al. 2008,
    /// "Global Sensitivity Analysis: The Primer", §4.8): V = a²/8 + bπ⁴/5 + b²π⁸/18 + ½,
    /// V₁ = ½(1 + bπ⁴/5)², V₂ = a²/8, V₃ = 0, V₁₃ = b²π⁸(1/18 − 1/50).
    fn ishigami(u: &[f64]) -> f64 {
        let (a, b) = (7.0, 0.1);
        let x: Vec<f64> = u.iter().map(|v| -PI + 2.0 * PI * v).collect();
        x[0].sin() + a * x[1].sin().powi(2) + b * x[2].powi(4) * x[0].sin()
    }

    fn ishigami_exact() -> ([f64; 3], [f64; 3]) {
        let (a, b) = (7.0f64, 0.1f64);
        let p4 = PI.powi(4);
        let p8 = PI.powi(8);
        let v = a * a / 8.0 + b * p4 / 5.0 + b * b * p8 / 18.0 + 0.5;
        let v1 = 0.5 * (1.0 + b * p4 / 5.0).powi(2);
        let v2 = a * a / 8.0;
        let v13 = b * b * p8 * (1.0 / 18.0 - 1.0 / 50.0);
        ([v1 / v, v2 / v, 0.0], [(v1 + v13) / v, v2 / v, v13 / v])
    }

    #[test]
    fn sobol_indices_of_the_ishigami_function_match_the_closed_form() {
        let (s, st) = ishigami_exact();
        // The textbook values, to check the closed form itself.
        assert!(
            (s[0] - 0.3139).abs() < 1e-3 && (s[1] - 0.4424).abs() < 1e-3,
            "{s:?}"
        );
        assert!(
            (st[0] - 0.5576).abs() < 1e-3 && (st[2] - 0.2437).abs() < 1e-3,
            "{st:?}"
        );
        let f = |p: &[Vec<f64>]| p.iter().map(|x| ishigami(x)).collect::<Vec<f64>>();
        let got = sobol_indices(&f, 3, SOBOL_BASE_POINTS * 4, 11);
        eprintln!("Ishigami: {got:?}; exact S {s:?}, ST {st:?}");
        for i in 0..3 {
            assert!(
                (got.first[i] - s[i]).abs() < 0.03,
                "S{i}: {} vs {}",
                got.first[i],
                s[i]
            );
            assert!(
                (got.total[i] - st[i]).abs() < 0.03,
                "ST{i}: {} vs {}",
                got.total[i],
                st[i]
            );
        }
        // x₃ acts only through its interaction with x₁: no first-order share, a quarter of the variance in total.
        assert!(got.total[2] - got.first[2] > 0.2, "{got:?}");
    }

    #[test]
    fn a_linear_function_splits_its_variance_by_squared_coefficients() {
        // f = 1·x₀ + 2·x₁ + 0·x₂ with uniform inputs: Var = (1 + 4)/12, S = ST = (0.2, 0.8, 0).
        let f = |p: &[Vec<f64>]| p.iter().map(|x| x[0] + 2.0 * x[1]).collect::<Vec<f64>>();
        let got = sobol_indices(&f, 3, SOBOL_BASE_POINTS, 5);
        eprintln!("linear: {got:?}");
        for (i, want) in [0.2, 0.8, 0.0].into_iter().enumerate() {
            assert!((got.first[i] - want).abs() < 0.03, "S{i} {got:?}");
            assert!((got.total[i] - want).abs() < 0.03, "ST{i} {got:?}");
        }
        assert!((got.variance - 5.0 / 12.0).abs() < 0.02, "{}", got.variance);
        // A constant has no variance to share out.
        let flat = sobol_indices(&|p: &[Vec<f64>]| vec![3.0; p.len()], 2, 64, 1);
        assert!(flat.first.iter().chain(&flat.total).all(|v| v.is_nan()));
    }

    #[test]
    fn the_surrogate_ranks_a_steep_parameter_above_a_flat_one() {
        // Thirty noisy evaluations of a function that depends strongly on x₀, weakly on x₁ and not on x₂, as a
        // stage-2 search would store them (mean of replicates with a standard error).
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let (mut xs, mut ys) = (Vec::new(), Vec::new());
        for _ in 0..30 {
            let x: Vec<f64> = (0..3).map(|_| rng.random_range(0.0..1.0)).collect();
            let noise: f64 = rng.random_range(-0.05..0.05);
            ys.push(3.0 * (2.0 * x[0]).sin() + 0.5 * x[1] + noise);
            xs.push(x);
        }
        let ses = vec![0.03; xs.len()];
        let imp = surrogate_importance(&xs, &ys, &ses, 40, 9).expect("a GP fits");
        eprintln!("surrogate: {imp:?}");
        assert_eq!(imp.n, 30);
        assert!(imp.refits.0 >= 20, "{:?}", imp.refits);
        let (s0, s1, s2) = (imp.total[0], imp.total[1], imp.total[2]);
        // The exact shares of 3 sin 2x₀ + 0.5 x₁ (additive, so S = S_T): 0.976 and 0.024 (variances
        // 9·(½ − sin 4/8 − ((1 − cos 2)/2)²) = 0.839 and 0.25/12 = 0.021), and 0 for x₂.
        assert!(
            (s0.value - 0.976).abs() < 0.03 && (s1.value - 0.024).abs() < 0.02 && s2.value < 0.01,
            "{:?}",
            imp.total
        );
        assert!((imp.first[0].value - 0.976).abs() < 0.03, "{:?}", imp.first);
        assert!(s0.lo <= s0.value && s0.value <= s0.hi, "{s0:?}");
        // The steep parameter varies over a shorter length than the flat one.
        assert!(
            imp.length_scale[0].value < imp.length_scale[2].value,
            "{:?}",
            imp.length_scale
        );
    }
}
