//! Statistics of paired comparisons: mean and standard error, bootstrap intervals of a mean, the Wilcoxon
//! signed-rank test, and the verdict of a paired difference.
//!
//! dexco compares two hands on the same (object, seed) pairs (common random numbers): the per-pair differences
//! remove the variation that both hands share (the object, the controller's random stream), which is most of it
//! (measured: the same object under two seeds differs by up to 0.6 rad).
//!
//! The pairs are objects × seeds, and an object's seeds are not independent of each other: a hand that suits an
//! object suits it under every seed (`results/study`, best − baseline in rotation: object variance 0.175 rad²
//! beside 0.630 within objects). The verdicts therefore take the object as the unit that was drawn
//! ([`paired_difference_clustered`]): the interval is a cluster bootstrap (whole objects resampled with their
//! seeds, studentised), the test is the signed-rank test on the objects' mean differences. Both and the rules
//! behind them are in `docs/statistics.md`, with the simulation that checks their coverage.

pub mod pool;

use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Bootstrap resamples of [`bootstrap_ci`].
pub const BOOTSTRAP_RESAMPLES: usize = 10_000;

/// Mean and standard error of the mean (sample standard deviation / √n). The standard error is `NaN` for fewer
/// than two values; the mean is `NaN` for none.
pub fn mean_se(values: &[f64]) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    if n < 2 {
        return (mean, f64::NAN);
    }
    let var = values.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    (mean, (var / n as f64).sqrt())
}

/// 95 % percentile-bootstrap interval of the mean of `values` ([`BOOTSTRAP_RESAMPLES`] resamples, seeded, so
/// the same data give the same interval). `(NaN, NaN)` for no values.
pub fn bootstrap_ci(values: &[f64], seed: u64) -> (f64, f64) {
    bootstrap_ci_with(values, seed, BOOTSTRAP_RESAMPLES)
}

fn bootstrap_ci_with(values: &[f64], seed: u64, resamples: usize) -> (f64, f64) {
    let n = values.len();
    if n == 0 {
        return (f64::NAN, f64::NAN);
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut means: Vec<f64> = (0..resamples)
        .map(|_| (0..n).map(|_| values[rng.random_range(0..n)]).sum::<f64>() / n as f64)
        .collect();
    means.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| means[((q * (means.len() - 1) as f64).round() as usize).min(means.len() - 1)];
    (at(0.025), at(0.975))
}

/// The mean of `values`, its cluster-robust standard error and the clusters' sums and counts. `clusters[i]`
/// names the cluster (the object) of `values[i]`; non-finite values are left out. The standard error is the
/// sandwich (CR1) one, √(G/(G−1)·Σ_g (T_g − n_g·m)²)/N over G clusters with sums T_g and counts n_g: with one value
/// per cluster it is the ordinary s/√n. NaN with fewer than two clusters.
fn cluster_parts(values: &[f64], clusters: &[usize]) -> (f64, f64, Vec<(f64, f64)>) {
    let mut by: std::collections::BTreeMap<usize, (f64, f64)> = std::collections::BTreeMap::new();
    for (v, c) in values.iter().zip(clusters) {
        if v.is_finite() {
            let e = by.entry(*c).or_default();
            e.0 += v;
            e.1 += 1.0;
        }
    }
    let parts: Vec<(f64, f64)> = by.into_values().collect();
    let (mean, se) = cluster_mean_se(parts.iter().copied());
    (mean, se, parts)
}

/// Mean and CR1 standard error from clusters' (sum, count) (see [`cluster_parts`]).
fn cluster_mean_se(parts: impl Iterator<Item = (f64, f64)> + Clone) -> (f64, f64) {
    let (mut t, mut n, mut g) = (0.0, 0.0, 0usize);
    for (s, c) in parts.clone() {
        t += s;
        n += c;
        g += 1;
    }
    if g == 0 || n == 0.0 {
        return (f64::NAN, f64::NAN);
    }
    let mean = t / n;
    if g < 2 {
        return (mean, f64::NAN);
    }
    let ss: f64 = parts.map(|(s, c)| (s - c * mean).powi(2)).sum();
    (mean, (g as f64 / (g - 1) as f64 * ss).sqrt() / n)
}

/// Mean and cluster-robust standard error of `values` whose clusters (objects) are `clusters` (see
/// [`cluster_parts`]): what a race's drop rule and its tables use.
pub fn cluster_mean_se_of(values: &[f64], clusters: &[usize]) -> (f64, f64) {
    let (m, se, _) = cluster_parts(values, clusters);
    (m, se)
}

/// Each cluster's mean, in the clusters' order.
pub fn cluster_means(values: &[f64], clusters: &[usize]) -> Vec<f64> {
    cluster_parts(values, clusters)
        .2
        .iter()
        .map(|(s, c)| s / c)
        .collect()
}

/// A cluster bootstrap of a mean: the 95 % interval and the one-sided 95 % upper bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ClusterInterval {
    pub lo: f64,
    pub hi: f64,
    /// One-sided 95 %: the mean is below this bound with 95 % confidence.
    pub upper95: f64,
}

/// The studentised cluster bootstrap (bootstrap-t) of the mean of `values` with clusters `clusters`:
/// [`BOOTSTRAP_RESAMPLES`] resamples of G whole clusters drawn with replacement (an object with all its seeds),
/// each giving t* = (m* − m)/se* with the cluster-robust standard error; the interval is
/// [m − q*₀.₉₇₅·se, m − q*₀.₀₂₅·se] and the upper bound m − q*₀.₀₅·se. Seeded: the same data give the same
/// interval.
///
/// Why not the percentile bootstrap of the resampled means: with 10 objects it covers 90 % for a nominal 95 %
/// (it ignores that the spread is estimated from 10 objects, and its variance is (G − 1)/G of the sandwich's);
/// the bootstrap-t covers 95 % at 10 objects × 4 seeds (`docs/statistics.md`, test
/// `cluster_intervals_cover_at_the_studys_sizes`). A resample of one cluster repeated has no spread (se* = 0);
/// its t* is ±∞ on the side its mean lies, so too few clusters give an infinite interval rather than a false
/// one (with three objects, 1 resample in 9 is such; with four, 1 in 64).
pub fn cluster_bootstrap(values: &[f64], clusters: &[usize], seed: u64) -> ClusterInterval {
    cluster_bootstrap_with(values, clusters, seed, BOOTSTRAP_RESAMPLES)
}

/// [`cluster_bootstrap`] with `resamples` resamples (the coverage simulation's 1000 keep it fast; more
/// resamples only lessen the quantiles' Monte Carlo noise).
fn cluster_bootstrap_with(
    values: &[f64],
    clusters: &[usize],
    seed: u64,
    resamples: usize,
) -> ClusterInterval {
    let nan = ClusterInterval {
        lo: f64::NAN,
        hi: f64::NAN,
        upper95: f64::NAN,
    };
    let (mean, se, parts) = cluster_parts(values, clusters);
    let g = parts.len();
    if !mean.is_finite() {
        return nan;
    }
    if !(se.is_finite()) {
        return ClusterInterval {
            lo: f64::NEG_INFINITY,
            hi: f64::INFINITY,
            upper95: f64::INFINITY,
        };
    }
    if se == 0.0 {
        return ClusterInterval {
            lo: mean,
            hi: mean,
            upper95: mean,
        };
    }
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let mut draw = vec![(0.0, 0.0); g];
    let mut ts: Vec<f64> = (0..resamples)
        .map(|_| {
            for d in draw.iter_mut() {
                *d = parts[rng.random_range(0..g)];
            }
            let (m, s) = cluster_mean_se(draw.iter().copied());
            let dm = m - mean;
            // A resample of one cluster repeated has no spread but rounding's (≪ the data's se).
            if s > 1e-9 * se {
                dm / s
            } else if dm.abs() <= 1e-9 * se {
                0.0
            } else {
                dm.signum() * f64::INFINITY
            }
        })
        .collect();
    ts.sort_by(|a, b| a.total_cmp(b));
    let at = |q: f64| ts[((q * (ts.len() - 1) as f64).round() as usize).min(ts.len() - 1)];
    ClusterInterval {
        lo: mean - at(0.975) * se,
        hi: mean - at(0.025) * se,
        upper95: mean - at(0.05) * se,
    }
}

/// Two-sided p-value of the Wilcoxon signed-rank test that the differences are symmetric about zero. Zero
/// differences are dropped (Wilcoxon's rule); tied magnitudes get their mean rank. The p-value is exact (the
/// permutation distribution of the signs given the ranks, by dynamic programming over doubled ranks) up to 60
/// non-zero differences, and the normal approximation with tie correction above. 1 when nothing is non-zero.
pub fn wilcoxon_signed_rank_p(diffs: &[f64]) -> f64 {
    let mut d: Vec<f64> = diffs
        .iter()
        .copied()
        .filter(|x| x.is_finite() && *x != 0.0)
        .collect();
    let n = d.len();
    if n == 0 {
        return 1.0;
    }
    d.sort_by(|a, b| a.abs().total_cmp(&b.abs()));
    // Doubled mid-ranks (integers even with ties).
    let mut rank2 = vec![0usize; n];
    let mut ties = Vec::new();
    let mut i = 0;
    while i < n {
        let mut j = i;
        while j + 1 < n && d[j + 1].abs() == d[i].abs() {
            j += 1;
        }
        // Ranks i+1 ..= j+1 share the mean (i+j+2)/2; doubled: i+j+2.
        for r in rank2.iter_mut().take(j + 1).skip(i) {
            *r = i + j + 2;
        }
        ties.push(j + 1 - i);
        i = j + 1;
    }
    let w_plus2: usize = d
        .iter()
        .zip(&rank2)
        .filter(|(x, _)| **x > 0.0)
        .map(|(_, r)| *r)
        .sum();
    let total2: usize = rank2.iter().sum();
    if n <= 60 {
        // counts[s] = number of sign patterns whose positive doubled-rank sum is s.
        let mut counts = vec![0.0f64; total2 + 1];
        counts[0] = 1.0;
        for &r in &rank2 {
            for s in (r..=total2).rev() {
                counts[s] += counts[s - r];
            }
        }
        let all: f64 = counts.iter().sum();
        let lower: f64 = counts[..=w_plus2].iter().sum::<f64>() / all;
        let upper: f64 = counts[w_plus2..].iter().sum::<f64>() / all;
        return (2.0 * lower.min(upper)).min(1.0);
    }
    let nf = n as f64;
    let w = w_plus2 as f64 / 2.0;
    let mean = nf * (nf + 1.0) / 4.0;
    let tie: f64 = ties.iter().map(|&t| (t * t * t - t) as f64).sum::<f64>() / 48.0;
    let sd = (nf * (nf + 1.0) * (2.0 * nf + 1.0) / 24.0 - tie).sqrt();
    // Continuity correction of ½ towards the mean.
    let z = ((w - mean).abs() - 0.5).max(0.0) / sd;
    (2.0 * normal_sf(z)).min(1.0)
}

/// The smallest two-sided p the exact signed-rank test can give on `n` non-zero differences: 2/2ⁿ (all of one
/// sign). A test at level α can pass on `n` differences only when this is below α.
pub fn signed_rank_floor(n: usize) -> f64 {
    if n == 0 {
        return 1.0;
    }
    (2.0 * 0.5f64.powi(n.min(1000) as i32)).min(1.0)
}

/// The fewest non-zero differences on which the exact signed-rank test can reach p < `alpha`.
pub fn signed_rank_min_n(alpha: f64) -> usize {
    (1..=1000)
        .find(|&n| signed_rank_floor(n) < alpha)
        .unwrap_or(usize::MAX)
}

/// P(Z > z) for a standard normal Z (Abramowitz–Stegun 7.1.26 erfc, |error| < 1.5e-7).
pub fn normal_sf(z: f64) -> f64 {
    let x = z.abs() / std::f64::consts::SQRT_2;
    let t = 1.0 / (1.0 + 0.327_591_1 * x);
    let poly = t
        * (0.254_829_592
            + t * (-0.284_496_736
                + t * (1.421_413_741 + t * (-1.453_152_027 + t * 1.061_405_429))));
    let erfc = poly * (-x * x).exp();
    if z >= 0.0 {
        erfc / 2.0
    } else {
        1.0 - erfc / 2.0
    }
}

/// What a paired difference says: from its 95 % interval, confirmed by the Wilcoxon p-value below 0.05.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Verdict {
    /// The interval lies above zero.
    Better,
    /// The interval contains zero.
    NoDifferenceShown,
    /// The interval lies below zero.
    Worse,
}

impl Verdict {
    /// The verdict as a reader sees it.
    pub fn text(self) -> &'static str {
        match self {
            Verdict::Better => "better",
            Verdict::NoDifferenceShown => "no difference shown",
            Verdict::Worse => "worse",
        }
    }
}

/// A paired comparison a − b over the same cases.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PairedDifference {
    pub n: usize,
    #[serde(deserialize_with = "f64_or_nan")]
    pub mean: f64,
    /// Standard error of the mean: cluster-robust (objects) where the cases have clusters.
    #[serde(deserialize_with = "f64_or_nan")]
    pub se: f64,
    /// 95 % interval of the mean difference: the cluster bootstrap-t ([`cluster_bootstrap`]); infinite when
    /// the objects are too few for one (JSON stores a non-finite number as null, which reads back as NaN).
    #[serde(deserialize_with = "f64_or_nan")]
    pub ci_lo: f64,
    #[serde(deserialize_with = "f64_or_nan")]
    pub ci_hi: f64,
    /// Two-sided Wilcoxon signed-rank p-value of the clusters' mean differences (of the cases' when each is its
    /// own cluster).
    pub p: f64,
    /// The clusters (objects) the cases fall in (0 in comparisons stored before clusters were counted).
    #[serde(default)]
    pub clusters: usize,
    /// The standard deviation of the clusters' mean differences: what the test's power rests on.
    #[serde(default = "nan", deserialize_with = "f64_or_nan")]
    pub cluster_sd: f64,
    /// One-sided 95 % upper bound of the mean difference (the same bootstrap): "a is better than b by less than
    /// this", for these two hands.
    #[serde(default = "nan", deserialize_with = "f64_or_nan")]
    pub upper95: f64,
    /// Cases where a beat b.
    pub wins: usize,
    pub verdict: Verdict,
    /// The per-case differences a_i − b_i.
    pub diffs: Vec<f64>,
}

fn nan() -> f64 {
    f64::NAN
}

/// A number, or NaN for the null that JSON writes for a non-finite one.
fn f64_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
    Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
}

/// The paired difference a − b with every case its own cluster (a and b over the same cases in the same order;
/// non-finite pairs left out): for cases drawn independently.
pub fn paired_difference(a: &[f64], b: &[f64], seed: u64) -> PairedDifference {
    let clusters: Vec<usize> = (0..a.len()).collect();
    paired_difference_clustered(a, b, &clusters, seed)
}

/// The paired difference a − b over cases that fall in clusters (`clusters[i]` the object of case i): the mean
/// over the cases, its cluster-robust standard error, the cluster bootstrap-t interval ([`cluster_bootstrap`])
/// and the signed-rank test of the clusters' mean differences — exact under the null that the two hands are
/// exchangeable, whatever the objects' effects, and blind to how many seeds an object has. Non-finite pairs are
/// left out.
pub fn paired_difference_clustered(
    a: &[f64],
    b: &[f64],
    clusters: &[usize],
    seed: u64,
) -> PairedDifference {
    let (diffs, of): (Vec<f64>, Vec<usize>) = a
        .iter()
        .zip(b)
        .zip(clusters)
        .map(|((x, y), c)| (x - y, *c))
        .filter(|(d, _)| d.is_finite())
        .unzip();
    let (mean, se) = cluster_mean_se_of(&diffs, &of);
    let ci = cluster_bootstrap(&diffs, &of, seed);
    let means = cluster_means(&diffs, &of);
    let p = wilcoxon_signed_rank_p(&means);
    let mut d = PairedDifference {
        n: diffs.len(),
        mean,
        se,
        ci_lo: ci.lo,
        ci_hi: ci.hi,
        p,
        clusters: means.len(),
        cluster_sd: sample_sd(&means),
        upper95: ci.upper95,
        wins: diffs.iter().filter(|d| **d > 0.0).count(),
        verdict: Verdict::NoDifferenceShown,
        diffs,
    };
    d.verdict = d.verdict_at(p);
    d
}

impl PairedDifference {
    /// The smallest mean difference this comparison's design detects with `power`: the signed-rank test on
    /// its clusters' means, from their observed sd ([`Power::detectable_effect`]); infinite when the clusters are
    /// too few for any, NaN when their sd is unknown.
    pub fn detectable(&self, power: Power) -> f64 {
        power.detectable_effect(self.cluster_sd, self.clusters)
    }

    /// The verdict with p-value `p` (its own, or one adjusted for the other tests of a table): better or
    /// worse only when the 95 % interval excludes zero on that side *and* `p` < 0.05. The signed-rank test
    /// cannot reach p < 0.05 below 6 clusters ([`signed_rank_floor`]). A verdict needs both.
    pub fn verdict_at(&self, p: f64) -> Verdict {
        if self.ci_lo > 0.0 && p < 0.05 {
            Verdict::Better
        } else if self.ci_hi < 0.0 && p < 0.05 {
            Verdict::Worse
        } else {
            Verdict::NoDifferenceShown
        }
    }
}

/// Holm's step-down adjustment of p-values (family-wise error across the tests): sorted ascending, the k-th
/// smallest (from 0) is multiplied by m − k, made non-decreasing and capped at 1. Rejecting where the adjusted p is
/// below α controls the family-wise error at α. Returned in the order given; NaN p-values count as 1.
pub fn holm(p: &[f64]) -> Vec<f64> {
    let m = p.len();
    let clean = |x: f64| if x.is_nan() { 1.0 } else { x.clamp(0.0, 1.0) };
    let mut order: Vec<usize> = (0..m).collect();
    order.sort_by(|&a, &b| clean(p[a]).total_cmp(&clean(p[b])));
    let mut out = vec![1.0; m];
    let mut running = 0.0f64;
    for (k, &i) in order.iter().enumerate() {
        running = running.max(((m - k) as f64 * clean(p[i])).min(1.0));
        out[i] = running;
    }
    out
}

/// The standard normal quantile: z with P(Z ≤ z) = `p` (bisection on [`normal_sf`], |error| < 1e-6).
pub fn normal_quantile(p: f64) -> f64 {
    if !(0.0..=1.0).contains(&p) {
        return f64::NAN;
    }
    let (mut lo, mut hi) = (-10.0f64, 10.0f64);
    for _ in 0..80 {
        let mid = 0.5 * (lo + hi);
        if 1.0 - normal_sf(mid) < p {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    0.5 * (lo + hi)
}

/// Asymptotic relative efficiency of the Wilcoxon signed-rank test against the t-test on normal differences,
/// 3/π: the signed-rank test needs about 1/0.955 as many pairs for the same power.
pub const WILCOXON_ARE: f64 = 3.0 / std::f64::consts::PI;

/// The power computation of a paired comparison judged by the signed-rank test at two-sided level `alpha`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Power {
    pub alpha: f64,
    /// The power sought (0.8: a real effect of that size is detected four times in five).
    pub power: f64,
}

impl Power {
    /// Two-sided 5 %, 80 % power.
    pub const STANDARD: Power = Power {
        alpha: 0.05,
        power: 0.8,
    };

    fn z_sum(self) -> (f64, f64) {
        let za = normal_quantile(1.0 - self.alpha / 2.0);
        (za, za + normal_quantile(self.power))
    }

    /// Pairs needed to detect a mean difference `effect` when the paired differences have standard deviation
    /// `sd`: the paired t-test's n, ((z_{1−α/2} + z_power)·sd/effect)² + z_{1−α/2}²/2 (Guenther's correction for
    /// estimating sd), divided by [`WILCOXON_ARE`], rounded up. `None` when the effect or sd is not positive
    /// and finite.
    pub fn pairs_needed(self, sd: f64, effect: f64) -> Option<usize> {
        if !(sd.is_finite() && effect.is_finite() && sd > 0.0 && effect > 0.0) {
            return None;
        }
        let (za, z) = self.z_sum();
        let n_t = (z * sd / effect).powi(2) + za * za / 2.0;
        Some((n_t / WILCOXON_ARE).ceil() as usize)
    }

    /// The smallest mean difference detectable with `n` pairs of standard deviation `sd` (the inverse of
    /// [`Power::pairs_needed`]; infinite when `n` is too small for any).
    pub fn detectable_effect(self, sd: f64, n: usize) -> f64 {
        let (za, z) = self.z_sum();
        let room = n as f64 * WILCOXON_ARE - za * za / 2.0;
        if !(sd.is_finite() && sd >= 0.0) {
            return f64::NAN;
        }
        if room <= 0.0 {
            return f64::INFINITY;
        }
        z * sd / room.sqrt()
    }
}

/// The mean of paired differences `a − b` with its 95 % Student-t interval (which suits the 9–30 pairs the
/// controller studies afford).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PairedT {
    /// Pairs compared.
    pub n: usize,
    /// Mean of `a[i] − b[i]`.
    pub mean: f64,
    /// Sample standard deviation of the differences (n − 1 in the denominator).
    pub std: f64,
    /// 95 % interval of the mean difference.
    pub lo: f64,
    pub hi: f64,
}

impl PairedT {
    /// Non-inferiority at `margin`: the interval's lower end lies above −`margin`, so `a` is shown to be worse
    /// than `b` by less than `margin`. (An interval that merely includes zero shows nothing: the noisier the
    /// cases, the more easily it would pass.)
    pub fn non_inferior(&self, margin: f64) -> bool {
        self.lo > -margin
    }
}

/// Two-sided 95 % quantile of Student's t with `df` degrees of freedom (tabulated to 30, then the normal quantile
/// with the first term of the Cornish–Fisher expansion, within 0.1 % of the exact value).
pub fn t95(df: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match df {
        0 => f64::INFINITY,
        1..=30 => TABLE[df - 1],
        _ => {
            let z: f64 = 1.959_964;
            z + (z.powi(3) + z) / (4.0 * df as f64)
        }
    }
}

/// Paired difference `a − b` over pairs with a Student-t interval (the same order as [`paired_difference`]);
/// `None` unless both have the same length ≥ 2 and all values are finite.
pub fn paired_t(a: &[f64], b: &[f64]) -> Option<PairedT> {
    if a.len() != b.len() || a.len() < 2 || a.iter().chain(b).any(|x| !x.is_finite()) {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| x - y).collect();
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let std = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let half = t95(n - 1) * std / (n as f64).sqrt();
    Some(PairedT {
        n,
        mean,
        std,
        lo: mean - half,
        hi: mean + half,
    })
}

/// Two samples' spreads over the same cases: each sample's standard deviation with its 95 % interval, and their
/// ratio a/b with its 95 % interval, all from one percentile bootstrap that resamples the cases (so that the ratio's
/// interval keeps the pairing).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SpreadComparison {
    pub n: usize,
    pub sd_a: f64,
    pub sd_a_ci: (f64, f64),
    pub sd_b: f64,
    pub sd_b_ci: (f64, f64),
    /// sd_a / sd_b: below 1, a is steadier.
    pub ratio: f64,
    pub ratio_ci: (f64, f64),
}

/// Sample standard deviation (n − 1); NaN below two values.
pub fn sample_sd(values: &[f64]) -> f64 {
    let n = values.len();
    if n < 2 {
        return f64::NAN;
    }
    let mean = values.iter().sum::<f64>() / n as f64;
    (values.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt()
}

/// The spreads of `a` and `b` over the same cases (cases where either is non-finite left out).
pub fn spread_comparison(a: &[f64], b: &[f64], seed: u64) -> SpreadComparison {
    let (xa, xb): (Vec<f64>, Vec<f64>) = a
        .iter()
        .zip(b)
        .filter(|(x, y)| x.is_finite() && y.is_finite())
        .map(|(x, y)| (*x, *y))
        .unzip();
    let n = xa.len();
    let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
    let (mut sa, mut sb, mut ratio) = (Vec::new(), Vec::new(), Vec::new());
    if n >= 2 {
        for _ in 0..BOOTSTRAP_RESAMPLES {
            let idx: Vec<usize> = (0..n).map(|_| rng.random_range(0..n)).collect();
            let (ra, rb): (Vec<f64>, Vec<f64>) = idx.iter().map(|&i| (xa[i], xb[i])).unzip();
            let (da, db) = (sample_sd(&ra), sample_sd(&rb));
            sa.push(da);
            sb.push(db);
            if db > 0.0 {
                ratio.push(da / db);
            }
        }
    }
    let interval = |mut v: Vec<f64>| {
        if v.is_empty() {
            return (f64::NAN, f64::NAN);
        }
        v.sort_by(|x, y| x.total_cmp(y));
        let at = |q: f64| v[((q * (v.len() - 1) as f64).round() as usize).min(v.len() - 1)];
        (at(0.025), at(0.975))
    };
    let (sd_a, sd_b) = (sample_sd(&xa), sample_sd(&xb));
    SpreadComparison {
        n,
        sd_a,
        sd_a_ci: interval(sa),
        sd_b,
        sd_b_ci: interval(sb),
        ratio: sd_a / sd_b,
        ratio_ci: interval(ratio),
    }
}

/// A statistic as a reader sees it: `show(x)`, or `—` and `why` when it could not be computed (NaN, or infinite
/// as an interval over too few objects is). The tables, `codesign`'s lines, `dexco compare` and `dexco evaluate`
/// print through it, so that no NaN or ∞ reaches a reader.
pub fn shown(x: f64, why: &str, show: impl Fn(f64) -> String) -> String {
    if x.is_finite() {
        show(x)
    } else {
        format!("— ({why})")
    }
}

/// An interval as [`shown`] prints a statistic: `show(lo) … show(hi)`, or `—` and `why`.
pub fn interval_shown(lo: f64, hi: f64, why: &str, show: impl Fn(f64) -> String) -> String {
    if lo.is_finite() && hi.is_finite() {
        format!("{} … {}", show(lo), show(hi))
    } else {
        format!("— ({why})")
    }
}

/// Why a paired difference's interval, upper bound or detectable effect could not be computed.
pub fn why_uncomputable(d: &PairedDifference) -> &'static str {
    match (d.n, d.clusters) {
        (0, _) => "no pairs",
        (1, _) => "one pair",
        (_, 1) => "one object",
        _ => "too few objects",
    }
}

/// Why a spread comparison's standard deviations or ratio could not be computed.
pub fn why_no_spread(s: &SpreadComparison) -> &'static str {
    match s.n {
        0 => "no pairs",
        1 => "one pair",
        _ => "no spread to divide by",
    }
}

/// Why the standard deviation (or standard error) of `n` values could not be computed, `unit` naming what a
/// value is (`pair`, `episode`): `None` when it can be.
pub fn why_no_sd(n: usize, unit: &str) -> Option<String> {
    match n {
        0 => Some(format!("no {unit}s")),
        1 => Some(format!("one {unit}")),
        _ => None,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spreads_by_hand_and_a_steadier_sample_has_a_ratio_below_one() {
        assert!((sample_sd(&[1.0, 2.0, 3.0, 4.0]) - (5.0f64 / 3.0).sqrt()).abs() < 1e-12);
        assert!(sample_sd(&[1.0]).is_nan());
        // a varies a tenth as much as b over 30 cases: the ratio's whole interval lies below 1.
        let b: Vec<f64> = (0..30).map(|i| ((i * 7919) % 13) as f64).collect();
        let a: Vec<f64> = b.iter().map(|x| 5.0 + 0.1 * x).collect();
        let c = spread_comparison(&a, &b, 3);
        assert_eq!(c.n, 30);
        assert!((c.ratio - 0.1).abs() < 1e-12, "{}", c.ratio);
        assert!(c.ratio_ci.0 <= c.ratio && c.ratio <= c.ratio_ci.1);
        assert!(c.ratio_ci.1 < 1.0);
        assert!(c.sd_a_ci.0 <= c.sd_a && c.sd_a <= c.sd_a_ci.1);
        // Equal spreads: the interval holds 1.
        let same = spread_comparison(&b, &b.iter().rev().copied().collect::<Vec<_>>(), 3);
        assert!(
            same.ratio_ci.0 < 1.0 && 1.0 < same.ratio_ci.1,
            "{:?}",
            same.ratio_ci
        );
    }

    #[test]
    fn mean_and_standard_error_by_hand() {
        let (m, se) = mean_se(&[1.0, 2.0, 3.0, 6.0]);
        assert_eq!(m, 3.0);
        // Sample variance (4 + 1 + 0 + 9) / 3 = 14/3; SE = sqrt(14/3 / 4).
        assert!((se - (14.0f64 / 12.0).sqrt()).abs() < 1e-12);
        assert!(mean_se(&[2.0]).1.is_nan());
    }

    #[test]
    fn wilcoxon_matches_the_exact_tables() {
        // n = 5, all positive: W+ = 15, P = 2 / 32.
        assert!((wilcoxon_signed_rank_p(&[1.0, 2.0, 3.0, 4.0, 5.0]) - 0.0625).abs() < 1e-12);
        // n = 6, all positive: 2 / 64.
        assert!(
            (wilcoxon_signed_rank_p(&[-1.0, -2.0, -3.0, -4.0, -5.0, -6.0]) - 0.03125).abs() < 1e-12
        );
        // Ranks 1..8 with 2 and 5 negative: W− = 7; 19 of the 256 sign patterns have W− ≤ 7 (counted by hand:
        // sums 0..7 have 1, 1, 1, 2, 2, 3, 4, 5 subsets), so p = 2·19/256.
        let p = wilcoxon_signed_rank_p(&[1.0, -2.0, 3.0, 4.0, -5.0, 6.0, 7.0, 8.0]);
        assert!((p - 38.0 / 256.0).abs() < 1e-12, "{p}");
        // Ties: |1| twice share rank 1.5 (doubled ranks 3, 3, 6): W+ = 4.5 of 6, patterns {0, 3, 3, 6, 6, 9, 9,
        // 12} in doubled units: P(W+ ≥ 9) = 3/8, p = 0.75.
        assert!((wilcoxon_signed_rank_p(&[1.0, -1.0, 3.0]) - 0.75).abs() < 1e-12);
        assert_eq!(wilcoxon_signed_rank_p(&[0.0, 0.0]), 1.0);
        // The normal approximation (n > 60) agrees with the exact value near n = 60.
        // n = 70 (normal approximation): ranks 1..70, the multiples of 3 negative: W+ = 2485 − 828 = 1657,
        // mean 1242.5, sd √(70·71·141/24) = 170.88, z = (414.5 − 0.5)/170.88 = 2.4228, p = 2·0.00770 = 0.0154.
        let d: Vec<f64> = (1..=70)
            .map(|i| if i % 3 == 0 { -(i as f64) } else { i as f64 })
            .collect();
        let p = wilcoxon_signed_rank_p(&d);
        assert!((p - 0.0154).abs() < 2e-4, "{p}");
    }

    #[test]
    fn bootstrap_interval_covers_the_mean_and_gives_the_verdict() {
        let d: Vec<f64> = (0..30)
            .map(|i| 0.5 + ((i * 7) % 11) as f64 / 10.0 - 0.5)
            .collect();
        let r = paired_difference(&d, &vec![0.0; 30], 3);
        assert!(r.ci_lo < r.mean && r.mean < r.ci_hi);
        assert!(r.ci_lo > 0.0);
        assert_eq!(r.verdict, Verdict::Better);
        assert_eq!(bootstrap_ci(&d, 3), bootstrap_ci(&d, 3));
        let mixed = [1.0, -1.0, 0.5, -0.5, 0.2, -0.3];
        assert_eq!(
            paired_difference(&mixed, &[0.0; 6], 1).verdict,
            Verdict::NoDifferenceShown
        );
        let worse = paired_difference(&[0.0; 8], &[1.0, 1.2, 0.9, 1.1, 1.0, 1.3, 0.8, 1.0], 1);
        assert_eq!(worse.verdict, Verdict::Worse);
        assert_eq!(worse.wins, 0);
        // Two pairs of one sign: half the resamples repeat one pair and have no spread, so the interval is
        // infinite, and the signed-rank test cannot pass on two; no verdict on two pairs.
        let two = paired_difference(&[1.0, 1.1], &[0.0, 0.0], 1);
        assert!(two.ci_lo == f64::NEG_INFINITY && two.ci_hi == f64::INFINITY && two.p >= 0.05);
        assert_eq!(two.verdict, Verdict::NoDifferenceShown);
        // Every case its own cluster: the ordinary standard error and the signed-rank p of the cases.
        assert_eq!((r.clusters, r.n), (30, 30));
        assert!((r.se - mean_se(&r.diffs).1).abs() < 1e-12);
        assert_eq!(r.p, wilcoxon_signed_rank_p(&r.diffs));
        assert!(r.mean < r.upper95 && r.upper95 < r.ci_hi);
    }

    #[test]
    fn clustered_differences_test_the_objects_means_and_resample_whole_objects() {
        // Three objects × two seeds; object 2's seeds agree with each other: the test sees three means.
        let d = [0.4, 0.6, -0.1, 0.3, 1.0, 1.0];
        let c = [0, 0, 1, 1, 2, 2];
        let r = paired_difference_clustered(&d, &[0.0; 6], &c, 5);
        assert_eq!((r.n, r.clusters), (6, 3));
        assert!((r.mean - 3.2 / 6.0).abs() < 1e-12);
        assert_eq!(r.p, wilcoxon_signed_rank_p(&[0.5, 0.1, 1.0]));
        assert!((r.cluster_sd - sample_sd(&[0.5, 0.1, 1.0])).abs() < 1e-12);
        // CR1 by hand: sums 1.0, 0.2, 2.0 over counts 2: Σ(T − 2m)² · 3/2, √ / 6.
        let m = 3.2 / 6.0;
        let ss: f64 = [1.0f64, 0.2, 2.0]
            .iter()
            .map(|t| (t - 2.0 * m).powi(2))
            .sum();
        assert!((r.se - (1.5 * ss).sqrt() / 6.0).abs() < 1e-12);
        // Three objects cannot give a finite 95 % bootstrap-t interval (1 resample in 9 repeats one object).
        assert!(r.ci_lo.is_infinite() && r.ci_hi.is_infinite());
        // Ten objects: finite, about the mean, wider than the pair bootstrap of the same 40 values when the
        // objects differ.
        let d: Vec<f64> = (0..40)
            .map(|i| 0.3 + 0.5 * ((i % 10) as f64 - 4.5) / 4.5 + 0.01 * (i / 10) as f64)
            .collect();
        let c: Vec<usize> = (0..40).map(|i| i % 10).collect();
        let r = paired_difference_clustered(&d, &vec![0.0; 40], &c, 5);
        let flat = paired_difference(&d, &vec![0.0; 40], 5);
        assert!(r.ci_lo < r.mean && r.mean < r.ci_hi);
        assert!(
            r.ci_hi - r.ci_lo > 1.5 * (flat.ci_hi - flat.ci_lo),
            "{r:?} {flat:?}"
        );
        assert_eq!(r.clusters, 10);
        // Detectable at 80 % power from the objects' means: ten of them.
        let e = r.detectable(Power::STANDARD);
        assert!((e - Power::STANDARD.detectable_effect(r.cluster_sd, 10)).abs() < 1e-12);
    }

    #[test]
    fn a_stored_difference_with_an_infinite_interval_reads_back() {
        let two = paired_difference(&[1.0, 1.1], &[0.0, 0.0], 1);
        let json = serde_json::to_value(&two).unwrap();
        assert!(json["ci_lo"].is_null());
        let back: PairedDifference = serde_json::from_value(json).unwrap();
        assert!(back.ci_lo.is_nan() && back.mean == two.mean);
        assert_eq!(back.verdict_at(0.0), Verdict::NoDifferenceShown);
    }

    #[test]
    fn the_signed_rank_floor() {
        assert_eq!(signed_rank_floor(4), 0.125);
        assert_eq!(signed_rank_floor(6), 2.0 / 64.0);
        assert_eq!(
            wilcoxon_signed_rank_p(&[1.0, 2.0, 3.0, 4.0]),
            signed_rank_floor(4)
        );
        assert_eq!(signed_rank_min_n(0.05), 6);
        assert_eq!(signed_rank_min_n(0.05 / 3.0), 7);
        assert_eq!(signed_rank_min_n(0.0125), 8);
    }

    /// Simulated paired differences with known object and seed effects, at the sizes of the study's stage 3
    /// and races: d = μ + u_object + e_(object, seed), u ~ N(0, 0.42²), e ~ N(0, 0.79²) — the variance
    /// components of `results/study`'s stage-3 best − baseline in rotation (object 0.175, within 0.630 rad²).
    /// Pairs in race order (every object with the first seed, then the next), the first `n` of them.
    fn simulated(
        rng: &mut rand_chacha::ChaCha8Rng,
        objects: usize,
        n: usize,
        mu: f64,
    ) -> (Vec<f64>, Vec<usize>) {
        use rand_distr::{Distribution, Normal};
        let (u, e) = (
            Normal::new(0.0, 0.42).unwrap(),
            Normal::new(0.0, 0.79).unwrap(),
        );
        let effect: Vec<f64> = (0..objects).map(|_| u.sample(rng)).collect();
        (0..n)
            .map(|k| (mu + effect[k % objects] + e.sample(rng), k % objects))
            .unzip()
    }

    /// Bootstrap resamples per simulated data set.
    const RESAMPLES: usize = 1000;

    /// Coverage of the 95 % interval and rejection rate at 5 % of the clustered comparison, against the pair
    /// bootstrap and pair test it replaced, over `sets` simulated data sets.
    fn coverage(objects: usize, n: usize, sets: usize) -> [f64; 5] {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(43 + n as u64);
        let mu = 0.3;
        let (mut covered, mut flat, mut upper, mut rejected, mut rejected_flat) = (0, 0, 0, 0, 0);
        for k in 0..sets {
            let (d, c) = simulated(&mut rng, objects, n, mu);
            let r = cluster_bootstrap_with(&d, &c, k as u64, RESAMPLES);
            covered += usize::from(r.lo <= mu && mu <= r.hi);
            upper += usize::from(mu <= r.upper95);
            let (lo, hi) = bootstrap_ci_with(&d, k as u64, RESAMPLES);
            flat += usize::from(lo <= mu && mu <= hi);
            // Under the null (μ = 0): the same data shifted.
            let null: Vec<f64> = d.iter().map(|x| x - mu).collect();
            rejected += usize::from(wilcoxon_signed_rank_p(&cluster_means(&null, &c)) < 0.05);
            rejected_flat += usize::from(wilcoxon_signed_rank_p(&null) < 0.05);
        }
        let f = |x: usize| x as f64 / sets as f64;
        [f(covered), f(upper), f(rejected), f(flat), f(rejected_flat)]
    }

    #[test]
    fn cluster_intervals_cover_at_the_studys_sizes() {
        // 2000 data sets per size: the coverage's Monte Carlo standard error is √(0.95·0.05/2000) = 0.005, so
        // the 2 % margin is four of them, and an interval that covers 90 % (the percentile bootstrap's at ten
        // objects) fails by six.
        let sets = 2000;
        // Stage 3: 10 objects × 4 seeds; the races: 10, 20 and 40 pairs on 10 objects, and 16 (six objects
        // twice, four once).
        for (objects, n) in [(10, 40), (10, 10), (10, 20), (10, 16)] {
            let [two_sided, one_sided, size, flat, size_flat] = coverage(objects, n, sets);
            eprintln!(
                "{objects} objects, {n} pairs: cluster bootstrap-t covers {two_sided:.3} (one-sided upper bound {one_sided:.3}), object-level signed-rank test rejects a true null {size:.3}; the pair bootstrap covered {flat:.3} and the pair test rejected {size_flat:.3}"
            );
            assert!(
                (two_sided - 0.95).abs() <= 0.02,
                "{objects} × {n}: {two_sided}"
            );
            assert!(
                (one_sided - 0.95).abs() <= 0.02,
                "{objects} × {n}: {one_sided}"
            );
            assert!(size <= 0.05 + 0.02, "{objects} × {n}: {size}");
        }
    }

    #[test]
    fn holm_by_hand() {
        // Sorted 0.005, 0.01, 0.03, 0.04 times 4, 3, 2, 1: 0.02, 0.03, 0.06, 0.04 → non-decreasing 0.02, 0.03,
        // 0.06, 0.06.
        let adj = holm(&[0.01, 0.04, 0.03, 0.005]);
        let want = [0.03, 0.06, 0.06, 0.02];
        for (a, w) in adj.iter().zip(want) {
            assert!((a - w).abs() < 1e-12, "{adj:?}");
        }
        // Capped at 1; one test is its own adjustment; NaN counts as 1.
        assert_eq!(holm(&[0.6, 0.7]), vec![1.0, 1.0]);
        assert_eq!(holm(&[0.03]), vec![0.03]);
        assert_eq!(holm(&[f64::NAN, 0.01]), vec![1.0, 0.02]);
        assert!(holm(&[]).is_empty());
    }

    #[test]
    fn power_by_hand() {
        assert!((normal_quantile(0.975) - 1.959_964).abs() < 1e-5);
        assert!((normal_quantile(0.8) - 0.841_621).abs() < 1e-5);
        assert!(normal_quantile(0.5).abs() < 1e-6);
        // sd 0.4, effect 0.1: (2.801585 · 4)² = 125.58, + 1.96²/2 = 127.50, / (3/π) = 133.5 → 134 pairs.
        let p = Power::STANDARD;
        assert_eq!(p.pairs_needed(0.4, 0.1), Some(134));
        // The paired sd of one pair's rotation ≈ 0.35–0.4 rad: an effect of 0.3 needs ((2.8016·0.4/0.3)² +
        // 1.92) / 0.9549 = (13.954 + 1.921) / 0.9549 = 16.6 → 17 pairs.
        assert_eq!(p.pairs_needed(0.4, 0.3), Some(17));
        // At 134 pairs the detectable effect is just under 0.1: 2.8016·0.4/√(134·0.95493 − 1.9207) = 0.0998.
        let e = p.detectable_effect(0.4, 134);
        assert!((e - 0.0998).abs() < 1e-4 && e <= 0.1, "{e}");
        // Four pairs: 2.8016·0.4/√(3.8197 − 1.9207) = 0.813 rad.
        assert!((p.detectable_effect(0.4, 4) - 0.8132).abs() < 1e-3);
        assert_eq!(p.detectable_effect(0.4, 2), f64::INFINITY);
        assert_eq!(p.pairs_needed(0.0, 0.1), None);
        assert_eq!(p.pairs_needed(0.4, -0.1), None);
        // A stricter level needs more pairs.
        let strict = Power {
            alpha: 0.0125,
            power: 0.8,
        };
        assert!(strict.pairs_needed(0.4, 0.1).unwrap() > 134);
    }

    #[test]
    fn paired_t_by_hand() {
        // Differences 1, 2, 3: mean 2, sd 1, half-width 4.303/√3.
        let p = paired_t(&[1.0, 2.0, 3.0], &[0.0, 0.0, 0.0]).unwrap();
        assert_eq!((p.n, p.mean, p.std), (3, 2.0, 1.0));
        assert!((p.hi - p.mean - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        // Lower end 2 − 2.484 = −0.484: non-inferior at a margin of 0.5, not at 0.4.
        assert!(p.non_inferior(0.5) && !p.non_inferior(0.4));
        // Pairing removes what the pairs share: a large common offset does not widen the interval.
        let q = paired_t(&[101.0, -48.0, 10.0], &[100.0, -50.0, 7.0]).unwrap();
        assert!((q.mean - p.mean).abs() < 1e-12 && (q.hi - p.hi).abs() < 1e-12);
        let worse = paired_t(&[0.0, 0.1, -0.1], &[1.0, 1.0, 1.0]).unwrap();
        assert!(!worse.non_inferior(0.5));
        // Noise alone does not pass: a mean difference of 0 with a wide interval is not non-inferior.
        let noisy = paired_t(&[3.0, -3.0, 2.0, -2.0], &[0.0; 4]).unwrap();
        assert!(noisy.hi > 0.0 && !noisy.non_inferior(0.5));
        assert!(paired_t(&[1.0], &[2.0]).is_none());
        assert!(paired_t(&[1.0, 2.0], &[2.0]).is_none());
        assert!(paired_t(&[1.0, f64::NAN], &[2.0, 3.0]).is_none());
        assert!((t95(100) - 1.984).abs() < 0.005);
    }
}
