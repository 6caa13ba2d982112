//! Paired comparisons: the same episodes (objects and seeds) under two settings, differenced episode by episode.
//!
//! A claim that one setting beats another is the mean of the per-episode differences with a 95 % interval
//! (Student's t, which suits the 9–30 pairs the studies here afford).

use serde::{Deserialize, Serialize};

/// The mean of paired differences `b − a` with its 95 % t interval.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PairedDifference {
    /// Pairs compared.
    pub n: usize,
    /// Mean of `b[i] − a[i]`.
    pub mean: f64,
    /// Sample standard deviation of the differences (n − 1 in the denominator).
    pub std: f64,
    /// 95 % interval of the mean difference.
    pub lo: f64,
    pub hi: f64,
}

impl PairedDifference {
    /// The interval includes zero or lies above it: `b` is not worse than `a` at this sample size.
    pub fn not_worse(&self) -> bool {
        self.hi >= 0.0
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

/// Paired difference `b − a` over pairs; `None` unless both have the same length ≥ 2 and all values are finite.
pub fn paired_difference(a: &[f64], b: &[f64]) -> Option<PairedDifference> {
    if a.len() != b.len() || a.len() < 2 || a.iter().chain(b).any(|x| !x.is_finite()) {
        return None;
    }
    let d: Vec<f64> = a.iter().zip(b).map(|(x, y)| y - x).collect();
    let n = d.len();
    let mean = d.iter().sum::<f64>() / n as f64;
    let std = (d.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64).sqrt();
    let half = t95(n - 1) * std / (n as f64).sqrt();
    Some(PairedDifference {
        n,
        mean,
        std,
        lo: mean - half,
        hi: mean + half,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn paired_difference_by_hand() {
        // Differences 1, 2, 3: mean 2, sd 1, half-width 4.303/√3.
        let p = paired_difference(&[0.0, 0.0, 0.0], &[1.0, 2.0, 3.0]).unwrap();
        assert_eq!((p.n, p.mean, p.std), (3, 2.0, 1.0));
        assert!((p.hi - p.mean - 4.303 / 3f64.sqrt()).abs() < 1e-12);
        assert!(p.not_worse());
        // Pairing removes what the pairs share: a large common offset does not widen the interval.
        let q = paired_difference(&[100.0, -50.0, 7.0], &[101.0, -48.0, 10.0]).unwrap();
        assert!((q.mean - p.mean).abs() < 1e-12 && (q.hi - p.hi).abs() < 1e-12);
        let worse = paired_difference(&[1.0, 1.0, 1.0], &[0.0, 0.1, -0.1]).unwrap();
        assert!(!worse.not_worse());
        assert!(paired_difference(&[1.0], &[2.0]).is_none());
        assert!(paired_difference(&[1.0, 2.0], &[2.0]).is_none());
        assert!(paired_difference(&[1.0, f64::NAN], &[2.0, 3.0]).is_none());
        assert!((t95(100) - 1.984).abs() < 0.005);
    }
}
