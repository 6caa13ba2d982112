//! Control parameterizations: a plan of knots (nodes) over the horizon, expanded to one control per step.
//!
//! Per-step plans have one knot per control step. Knot plans place `n` knots evenly over the horizon and
//! interpolate linearly, by a uniform Catmull-Rom cubic, or (DIAL-MPC) by a quadratic spline through the knots.

use serde::{Deserialize, Serialize};

/// How knots are interpolated between.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Interpolation {
    /// Zero-order hold between knots (each knot holds until the next one).
    Zero,
    /// Straight lines between knots.
    Linear,
    /// Uniform Catmull-Rom: a C¹ cubic through every knot.
    Cubic,
    /// Piecewise quadratic through every knot (C¹), as DIAL-MPC's reference uses.
    Quadratic,
}

impl Interpolation {
    /// The name `--set` and configs give it.
    pub fn name(self) -> &'static str {
        match self {
            Interpolation::Zero => "zero",
            Interpolation::Linear => "linear",
            Interpolation::Cubic => "cubic",
            Interpolation::Quadratic => "quadratic",
        }
    }
}

/// A name that is no interpolation's.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("'{0}' is not an interpolation (zero, linear, cubic, quadratic)")]
pub struct UnknownInterpolation(pub String);

impl std::str::FromStr for Interpolation {
    type Err = UnknownInterpolation;
    fn from_str(s: &str) -> Result<Self, UnknownInterpolation> {
        [
            Interpolation::Zero,
            Interpolation::Linear,
            Interpolation::Cubic,
            Interpolation::Quadratic,
        ]
        .into_iter()
        .find(|i| i.name() == s)
        .ok_or_else(|| UnknownInterpolation(s.to_string()))
    }
}

/// Maps `knots` values per dimension to `steps` values by interpolation.
#[derive(Debug, Clone)]
pub struct Spline {
    pub knots: usize,
    pub steps: usize,
    pub kind: Interpolation,
    /// For each step: knot weights (dense, `knots` wide) — the expansion is linear in the knots.
    weights: Vec<f64>,
}

impl Spline {
    /// A spline with `knots` knots at evenly spaced times over `steps` steps (knot 0 at step 0, the last knot at
    /// step `steps − 1`). With `knots == steps` every kind is the identity.
    pub fn new(knots: usize, steps: usize, kind: Interpolation) -> Spline {
        let knots = knots.clamp(1, steps.max(1));
        let mut weights = vec![0.0; steps * knots];
        for t in 0..steps {
            let w = Self::basis(knots, steps, kind, t as f64);
            weights[t * knots..(t + 1) * knots].copy_from_slice(&w);
        }
        Spline {
            knots,
            steps,
            kind,
            weights,
        }
    }

    /// Knot index coordinate of step time `t` (knot i sits at step i·(steps−1)/(knots−1)).
    fn coordinate(knots: usize, steps: usize, t: f64) -> f64 {
        if knots == 1 || steps == 1 {
            0.0
        } else {
            t * (knots - 1) as f64 / (steps - 1) as f64
        }
    }

    /// Interpolation weights of every knot at step time `t` (clamped to the horizon).
    pub fn basis(knots: usize, steps: usize, kind: Interpolation, t: f64) -> Vec<f64> {
        let mut w = vec![0.0; knots];
        if knots == 1 {
            w[0] = 1.0;
            return w;
        }
        let s = Self::coordinate(knots, steps, t.clamp(0.0, (steps - 1) as f64));
        let i = (s.floor() as usize).min(knots - 2);
        let u = s - i as f64;
        match kind {
            Interpolation::Zero => {
                let j = if u >= 1.0 - 1e-12 { i + 1 } else { i };
                w[j] = 1.0;
            }
            Interpolation::Linear => {
                w[i] += 1.0 - u;
                w[i + 1] += u;
            }
            Interpolation::Cubic => {
                let idx = |k: isize| k.clamp(0, knots as isize - 1) as usize;
                let (u2, u3) = (u * u, u * u * u);
                let c = [
                    -0.5 * u3 + u2 - 0.5 * u,
                    1.5 * u3 - 2.5 * u2 + 1.0,
                    -1.5 * u3 + 2.0 * u2 + 0.5 * u,
                    0.5 * u3 - 0.5 * u2,
                ];
                for (k, ck) in c.iter().enumerate() {
                    w[idx(i as isize - 1 + k as isize)] += ck;
                }
            }
            Interpolation::Quadratic => {
                // Quadratic through three consecutive knots (i, i+1, i+2), or the last three at the end.
                let j = i.min(knots.saturating_sub(3));
                if knots < 3 {
                    w[i] += 1.0 - u;
                    w[i + 1] += u;
                } else {
                    let x = s - j as f64;
                    w[j] += 0.5 * (x - 1.0) * (x - 2.0);
                    w[j + 1] += -x * (x - 2.0);
                    w[j + 2] += 0.5 * x * (x - 1.0);
                }
            }
        }
        w
    }

    /// Expands knots (`knots × dim`, row-major) into controls (`steps × dim`).
    pub fn expand(&self, knots: &[f64], dim: usize, out: &mut [f64]) {
        debug_assert_eq!(knots.len(), self.knots * dim);
        for t in 0..self.steps {
            let w = &self.weights[t * self.knots..(t + 1) * self.knots];
            let row = &mut out[t * dim..(t + 1) * dim];
            row.fill(0.0);
            for (k, &wk) in w.iter().enumerate() {
                if wk != 0.0 {
                    for (o, v) in row.iter_mut().zip(&knots[k * dim..(k + 1) * dim]) {
                        *o += wk * v;
                    }
                }
            }
        }
    }

    /// The knots' values after time moves on by `shift` steps: each knot takes the spline's value at its own time
    /// plus `shift`; past the end the last value holds.
    pub fn shifted(&self, knots: &[f64], dim: usize, shift: f64) -> Vec<f64> {
        let mut out = vec![0.0; knots.len()];
        for k in 0..self.knots {
            let t = if self.knots == 1 {
                0.0
            } else {
                k as f64 * (self.steps - 1) as f64 / (self.knots - 1) as f64
            };
            let w = Self::basis(self.knots, self.steps, self.kind, t + shift);
            for (j, &wj) in w.iter().enumerate() {
                for d in 0..dim {
                    out[k * dim + d] += wj * knots[j * dim + d];
                }
            }
        }
        out
    }

    /// The knots that reproduce `controls` (`steps × dim`) at the knot times (sampling; exact when the controls
    /// came from this spline).
    pub fn knots_from_controls(&self, controls: &[f64], dim: usize) -> Vec<f64> {
        (0..self.knots)
            .flat_map(|k| {
                let t = if self.knots == 1 {
                    0
                } else {
                    (k * (self.steps - 1) + (self.knots - 1) / 2) / (self.knots - 1)
                };
                controls[t * dim..(t + 1) * dim].to_vec()
            })
            .collect()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_passes_through_its_knots() {
        for kind in [
            Interpolation::Zero,
            Interpolation::Linear,
            Interpolation::Cubic,
            Interpolation::Quadratic,
        ] {
            let s = Spline::new(5, 21, kind);
            let knots: Vec<f64> = vec![0.0, 1.0, -2.0, 0.5, 3.0];
            let mut out = vec![0.0; 21];
            s.expand(&knots, 1, &mut out);
            for (k, v) in knots.iter().enumerate() {
                assert!(
                    (out[k * 5] - v).abs() < 1e-12,
                    "{kind:?} knot {k}: {} vs {v}",
                    out[k * 5]
                );
            }
            assert_eq!(s.knots_from_controls(&out, 1), knots);
        }
    }

    #[test]
    fn per_step_plans_are_the_identity_and_shift_by_one() {
        let s = Spline::new(4, 4, Interpolation::Cubic);
        let knots = vec![1.0, 2.0, 3.0, 4.0];
        let mut out = vec![0.0; 4];
        s.expand(&knots, 1, &mut out);
        assert_eq!(out, knots);
        assert_eq!(s.shifted(&knots, 1, 1.0), vec![2.0, 3.0, 4.0, 4.0]);
    }

    #[test]
    fn linear_interpolates_between_knots() {
        let s = Spline::new(2, 5, Interpolation::Linear);
        let mut out = vec![0.0; 5];
        s.expand(&[0.0, 4.0], 1, &mut out);
        assert_eq!(out, vec![0.0, 1.0, 2.0, 3.0, 4.0]);
    }
}
