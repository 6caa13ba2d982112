//! Pooling independent replications of one comparison: inverse-variance estimates under a common effect and
//! under random effects, and the heterogeneity of the replications (Cochran's Q, I²), with the t and F
//! distributions they are read from.
//!
//! A replication is the same comparison (the same two hands, evaluator and settings) on pairs drawn afresh:
//! other objects and other seeds. Each gives its mean difference and its cluster-robust standard error over G
//! objects. The rules and why the common-effect estimate is the verdict's are in `docs/statistics.md`.

use serde::Serialize;

/// One replication's estimate of a comparison.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Replicate {
    /// Mean difference over its pairs.
    pub mean: f64,
    /// Its cluster-robust standard error (objects).
    pub se: f64,
    /// The objects it rests on: the objects' means vary by s² = clusters·se², estimated on clusters − 1
    /// degrees of freedom.
    pub clusters: usize,
}

/// A pooled mean with its 95 % interval and two-sided p (of the null "no difference").
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct PooledMean {
    pub mean: f64,
    pub se: f64,
    /// Degrees of freedom of the t distribution the interval and p are read from.
    pub df: f64,
    pub lo: f64,
    pub hi: f64,
    pub p: f64,
}

impl PooledMean {
    fn new(mean: f64, se: f64, df: f64) -> PooledMean {
        let half = t_quantile(0.975, df) * se;
        PooledMean {
            mean,
            se,
            df,
            lo: mean - half,
            hi: mean + half,
            p: (2.0 * t_sf((mean / se).abs(), df)).min(1.0),
        }
    }
}

/// What k replications of one comparison say together.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Pooled {
    /// Replications pooled.
    pub k: usize,
    /// The objects' variance pooled over the replications, s²_p = Σ(Gᵢ − 1)s²ᵢ / Σ(Gᵢ − 1).
    pub object_variance: f64,
    /// The common (fixed) effect: inverse-variance weights wᵢ = Gᵢ/s²_p, standard error 1/√Σw, t with Σ(Gᵢ − 1)
    /// degrees of freedom.
    pub common: PooledMean,
    /// Random effects: weights 1/(1/wᵢ + τ²) with DerSimonian–Laird's τ², and the Hartung–Knapp interval (t with
    /// k − 1 degrees of freedom, its variance factor at least 1).
    pub random: PooledMean,
    /// DerSimonian–Laird's between-replication variance.
    pub tau2: f64,
    /// Cochran's Q = Σ wᵢ (mᵢ − m_common)², with k − 1 degrees of freedom.
    pub q: f64,
    /// P(F_{k−1, Σ(Gᵢ−1)} ≥ Q/(k − 1)) (Q's distribution when s²_p is estimated): small when the replications
    /// disagree more than their objects' spread allows.
    pub q_p: f64,
    /// I² = max(0, (Q − (k − 1))/Q): the share of the spread between replications beyond chance (0 when Q is 0).
    pub i2: f64,
}

/// Pools `replicates` (at least two, each with a finite standard error and two or more objects, not all
/// without spread); `None` otherwise.
///
/// Why the weights use the pooled variance rather than each replication's own se²: with 10 objects a
/// replication's se is itself uncertain, and weights 1/se²ᵢ give most weight to the replications whose spread
/// came out low by chance; the interval then covers 92 % for a nominal 95 % with two replications and 90 %
/// with five (test `pooled_intervals_cover_at_the_studys_sizes`). Replications of one design share the objects'
/// variance, so it is pooled, and the weights are then the objects' counts.
pub fn pool(replicates: &[Replicate]) -> Option<Pooled> {
    let k = replicates.len();
    if k < 2
        || replicates
            .iter()
            .any(|r| !(r.mean.is_finite() && r.se.is_finite() && r.se >= 0.0 && r.clusters >= 2))
    {
        return None;
    }
    let g = |r: &Replicate| r.clusters as f64;
    let df: f64 = replicates.iter().map(|r| g(r) - 1.0).sum();
    let s2 = replicates
        .iter()
        .map(|r| (g(r) - 1.0) * g(r) * r.se * r.se)
        .sum::<f64>()
        / df;
    if s2.is_nan() || s2 <= 0.0 {
        return None;
    }
    let w: Vec<f64> = replicates.iter().map(|r| g(r) / s2).collect();
    let sw: f64 = w.iter().sum();
    let m_common = replicates
        .iter()
        .zip(&w)
        .map(|(r, w)| w * r.mean)
        .sum::<f64>()
        / sw;
    let q: f64 = replicates
        .iter()
        .zip(&w)
        .map(|(r, w)| w * (r.mean - m_common).powi(2))
        .sum();
    let q_df = (k - 1) as f64;
    let c = sw - w.iter().map(|w| w * w).sum::<f64>() / sw;
    let tau2 = ((q - q_df) / c).max(0.0);
    let ws: Vec<f64> = w.iter().map(|w| 1.0 / (1.0 / w + tau2)).collect();
    let sws: f64 = ws.iter().sum();
    let m_random = replicates
        .iter()
        .zip(&ws)
        .map(|(r, w)| w * r.mean)
        .sum::<f64>()
        / sws;
    let hk = replicates
        .iter()
        .zip(&ws)
        .map(|(r, w)| w * (r.mean - m_random).powi(2))
        .sum::<f64>()
        / q_df;
    Some(Pooled {
        k,
        object_variance: s2,
        common: PooledMean::new(m_common, (1.0 / sw).sqrt(), df),
        random: PooledMean::new(m_random, (hk.max(1.0) / sws).sqrt(), q_df),
        tau2,
        q,
        q_p: f_sf(q / q_df, q_df, df),
        i2: if q > 0.0 {
            ((q - q_df) / q).max(0.0)
        } else {
            0.0
        },
    })
}

/// Pools with each replication's own variance, weights 1/se²ᵢ (the textbook rule), its interval read from t with
/// Satterthwaite's degrees of freedom: the rule [`pool`] does not use, kept to show why (its coverage).
#[cfg(test)]
fn own_variance_interval(replicates: &[Replicate]) -> (f64, f64) {
    let w: Vec<f64> = replicates.iter().map(|r| 1.0 / (r.se * r.se)).collect();
    let sw: f64 = w.iter().sum();
    let m = replicates
        .iter()
        .zip(&w)
        .map(|(r, w)| w * r.mean)
        .sum::<f64>()
        / sw;
    let df = sw * sw
        / replicates
            .iter()
            .zip(&w)
            .map(|(r, w)| w * w / (r.clusters - 1) as f64)
            .sum::<f64>();
    let half = t_quantile(0.975, df) / sw.sqrt();
    (m - half, m + half)
}

/// ln Γ(x) for x > 0 (Lanczos, g = 7, 9 terms; relative error below 1e-13).
fn ln_gamma(x: f64) -> f64 {
    const C: [f64; 9] = [
        0.999_999_999_999_809_9,
        676.520_368_121_885_1,
        -1_259.139_216_722_402_8,
        771.323_428_777_653_1,
        -176.615_029_162_140_6,
        12.507_343_278_686_905,
        -0.138_571_095_265_720_12,
        9.984_369_578_019_572e-6,
        1.505_632_735_149_311_6e-7,
    ];
    if x < 0.5 {
        let pi = std::f64::consts::PI;
        return (pi / (pi * x).sin()).ln() - ln_gamma(1.0 - x);
    }
    let x = x - 1.0;
    let t = x + 7.5;
    let s = C[1..]
        .iter()
        .enumerate()
        .fold(C[0], |s, (i, c)| s + c / (x + 1.0 + i as f64));
    0.5 * (2.0 * std::f64::consts::PI).ln() + (x + 0.5) * t.ln() - t + s.ln()
}

/// The regularised incomplete beta function I_x(a, b) (Lentz's continued fraction).
fn inc_beta(a: f64, b: f64, x: f64) -> f64 {
    if x <= 0.0 {
        return 0.0;
    }
    if x >= 1.0 {
        return 1.0;
    }
    if x > (a + 1.0) / (a + b + 2.0) {
        return 1.0 - inc_beta(b, a, 1.0 - x);
    }
    let front =
        (ln_gamma(a + b) - ln_gamma(a) - ln_gamma(b) + a * x.ln() + b * (1.0 - x).ln()).exp() / a;
    let tiny = 1e-300;
    let (mut c, mut d) = (1.0, 1.0 - (a + b) * x / (a + 1.0));
    d = 1.0 / if d.abs() < tiny { tiny } else { d };
    let mut f = d;
    for m in 1..300 {
        let m = m as f64;
        for num in [
            m * (b - m) * x / ((a + 2.0 * m - 1.0) * (a + 2.0 * m)),
            -(a + m) * (a + b + m) * x / ((a + 2.0 * m) * (a + 2.0 * m + 1.0)),
        ] {
            d = 1.0 + num * d;
            d = 1.0 / if d.abs() < tiny { tiny } else { d };
            c = 1.0 + num / c;
            if c.abs() < tiny {
                c = tiny;
            }
            f *= c * d;
        }
        if (c * d - 1.0).abs() < 1e-15 {
            break;
        }
    }
    front * f
}

/// P(T > t) for Student's t with `df` (real, positive) degrees of freedom.
pub fn t_sf(t: f64, df: f64) -> f64 {
    if t.is_nan() || df.is_nan() {
        return f64::NAN;
    }
    if df.is_infinite() {
        return crate::stats::normal_sf(t);
    }
    let tail = 0.5 * inc_beta(df / 2.0, 0.5, df / (df + t * t));
    if t >= 0.0 { tail } else { 1.0 - tail }
}

/// The quantile of Student's t with `df` degrees of freedom: t with P(T ≤ t) = `p` (bisection, |error| < 1e-9).
pub fn t_quantile(p: f64, df: f64) -> f64 {
    if !(0.0 < p && p < 1.0) || df.is_nan() || df <= 0.0 {
        return f64::NAN;
    }
    let (mut lo, mut hi) = (-1e7f64, 1e7f64);
    for _ in 0..200 {
        let mid = 0.5 * (lo + hi);
        if 1.0 - t_sf(mid, df) < p {
            lo = mid;
        } else {
            hi = mid;
        }
        if hi - lo < 1e-10 * hi.abs().max(1.0) {
            break;
        }
    }
    0.5 * (lo + hi)
}

/// P(F_{d1, d2} ≥ f) for Fisher's F.
pub fn f_sf(f: f64, d1: f64, d2: f64) -> f64 {
    if f <= 0.0 {
        return 1.0;
    }
    inc_beta(d2 / 2.0, d1 / 2.0, d2 / (d2 + d1 * f))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn distributions_match_the_tables() {
        // Two-sided 95 % points of t: 12.706 (1), 2.262 (9), 2.042 (30).
        for (df, t) in [(1.0, 12.706), (9.0, 2.262), (30.0, 2.042)] {
            assert!((t_quantile(0.975, df) - t).abs() < 1e-3, "{df}");
            assert!((t_sf(t, df) - 0.025).abs() < 1e-4, "{df}");
        }
        assert!((t_quantile(0.975, 1e6) - 1.959_964).abs() < 1e-4);
        assert!((t_sf(-2.262, 9.0) - 0.975).abs() < 1e-4);
        // F's 95 % points: 4.414 (1, 18), 3.354 (2, 27); F(1, d) is t² with d degrees of freedom.
        assert!((f_sf(4.414, 1.0, 18.0) - 0.05).abs() < 1e-4);
        assert!((f_sf(3.354, 2.0, 27.0) - 0.05).abs() < 1e-4);
        assert!((f_sf(2.0f64.powi(2), 1.0, 9.0) - 2.0 * t_sf(2.0, 9.0)).abs() < 1e-12);
        assert_eq!(f_sf(0.0, 1.0, 9.0), 1.0);
    }

    const TEN: usize = 10;

    #[test]
    fn identical_replications_have_no_heterogeneity_and_halve_the_variance() {
        let r = Replicate {
            mean: 0.3,
            se: 0.1,
            clusters: TEN,
        };
        let p = pool(&[r, r]).unwrap();
        assert_eq!((p.q, p.i2, p.tau2, p.q_p), (0.0, 0.0, 0.0, 1.0));
        assert!((p.common.mean - 0.3).abs() < 1e-12);
        assert!((p.object_variance - 10.0 * 0.01).abs() < 1e-12);
        assert!((p.common.se - 0.1 / 2f64.sqrt()).abs() < 1e-12);
        // Two replications of 10 objects: 18 degrees of freedom.
        assert!((p.common.df - 18.0).abs() < 1e-9);
        let half = t_quantile(0.975, 18.0) * 0.1 / 2f64.sqrt();
        assert!((p.common.lo - (0.3 - half)).abs() < 1e-9);
        // Random effects with τ² = 0 has the common estimate, and Hartung–Knapp's t with one degree of freedom.
        assert!((p.random.mean - 0.3).abs() < 1e-12);
        assert!((p.random.hi - (0.3 + 12.706 * 0.1 / 2f64.sqrt())).abs() < 1e-3);
        assert!(p.random.hi - p.random.lo > p.common.hi - p.common.lo);
    }

    #[test]
    fn replications_that_disagree_have_a_large_q_by_hand() {
        // Means 0 and 1 with se 0.1 on 10 objects (s² = 0.1): weights 100 each, common mean 0.5, Q = 100·0.25·2
        // = 50 on 1 df, I² = 49/50, τ² = (50 − 1)/(200 − 100) = 0.49; Q's p from F(1, 18) at 50.
        let a = Replicate {
            mean: 0.0,
            se: 0.1,
            clusters: TEN,
        };
        let b = Replicate { mean: 1.0, ..a };
        let p = pool(&[a, b]).unwrap();
        assert!((p.q - 50.0).abs() < 1e-9, "{}", p.q);
        assert!((p.i2 - 0.98).abs() < 1e-12);
        assert!((p.tau2 - 0.49).abs() < 1e-12);
        assert!(
            p.q_p < 1e-5 && (p.q_p - f_sf(50.0, 1.0, 18.0)).abs() < 1e-15,
            "{}",
            p.q_p
        );
        // The random-effects interval holds both replications' spread; the common one is narrow about 0.5.
        assert!((p.random.mean - 0.5).abs() < 1e-12);
        assert!(p.random.lo < 0.0 && p.random.hi > 1.0, "{:?}", p.random);
        assert!(p.common.hi < 0.7 && p.common.lo > 0.3, "{:?}", p.common);
        // More objects weigh more (10 and 30: (0 + 30)/40 = 0.75), whatever each replication's own spread.
        let c = Replicate {
            se: 0.2,
            clusters: 30,
            ..b
        };
        assert!((pool(&[a, c]).unwrap().common.mean - 0.75).abs() < 1e-12);
        // Not poolable: one replication, an unknown se, one object, no spread at all.
        assert!(pool(&[a]).is_none());
        assert!(pool(&[a, Replicate { se: f64::NAN, ..b }]).is_none());
        assert!(pool(&[a, Replicate { clusters: 1, ..b }]).is_none());
        let flat = Replicate { se: 0.0, ..a };
        assert!(pool(&[flat, flat]).is_none());
    }

    /// k replications of the study's stage-3 design (10 objects × 4 seeds, the study's object and pair
    /// components: `stats::tests::simulated`), each summarised by its mean and cluster-robust se, pooled.
    fn pooled_coverage(k: usize, sets: usize) -> [f64; 4] {
        use rand_distr::{Distribution, Normal};
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(4300 + k as u64);
        let (u, e) = (
            Normal::new(0.0, 0.42).unwrap(),
            Normal::new(0.0, 0.79).unwrap(),
        );
        let mu = 0.3;
        let (mut common, mut random, mut q_rejects, mut own) = (0, 0, 0, 0);
        for _ in 0..sets {
            let reps: Vec<Replicate> = (0..k)
                .map(|_| {
                    let effect: Vec<f64> = (0..TEN).map(|_| u.sample(&mut rng)).collect();
                    let (d, c): (Vec<f64>, Vec<usize>) = (0..40)
                        .map(|i| (mu + effect[i % TEN] + e.sample(&mut rng), i % TEN))
                        .unzip();
                    let (mean, se) = crate::stats::cluster_mean_se_of(&d, &c);
                    Replicate {
                        mean,
                        se,
                        clusters: TEN,
                    }
                })
                .collect();
            let p = pool(&reps).unwrap();
            common += usize::from(p.common.lo <= mu && mu <= p.common.hi);
            random += usize::from(p.random.lo <= mu && mu <= p.random.hi);
            q_rejects += usize::from(p.q_p < 0.05);
            let (lo, hi) = own_variance_interval(&reps);
            own += usize::from(lo <= mu && mu <= hi);
        }
        let f = |x: usize| x as f64 / sets as f64;
        [f(common), f(random), f(q_rejects), f(own)]
    }

    #[test]
    fn pooled_intervals_cover_at_the_studys_sizes() {
        // 4000 pooled data sets per k: Monte Carlo se of a coverage 0.0034.
        for k in [2, 3, 5] {
            let [common, random, q, own] = pooled_coverage(k, 4000);
            eprintln!(
                "{k} replications of 10 objects × 4 seeds: common-effect interval covers {common:.3}, random-effects (Hartung–Knapp) {random:.3}; Q rejects homogeneity at 5 % in {q:.3}; weights 1/se² of each replication's own se would cover {own:.3}"
            );
            assert!((common - 0.95).abs() <= 0.02, "{k}: {common}");
            assert!(random >= 0.93, "{k}: {random}");
            assert!((q - 0.05).abs() <= 0.02, "{k}: {q}");
            assert!(own < 0.935, "{k}: {own}");
        }
    }
}
