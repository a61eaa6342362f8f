//! Fusion of class probability vectors over passes, respecting that passes of a still object
//! are not independent.
//!
//! Each pass's vector `p_t` (the classifier's calibrated class probabilities, and with a
//! novelty model the unknown hypothesis as the last entry) is floored and taken in log space,
//! `l_t(h) = ln max(p_t(h) / Σ p_t, likelihood_floor)`. The filter keeps the exponentially
//! weighted mean of these over the last `memory` passes and the total weight `W`:
//!
//! ```text
//! W_t = λ W_{t−1} + 1,    m_t = m_{t−1} + (l_t − m_{t−1}) / W_t,    λ = 1 − 1/memory
//! posterior_t(h) ∝ exp(W_t^κ · m_t(h))          (then every h raised to posterior_floor)
//! ```
//!
//! `W^κ` is the effective number of independent passes. κ = 1 with an unbounded memory is the
//! naive Bayes product (every pass new evidence); κ = 0 is the geometric mean of the passes:
//! any number of identical passes gives exactly the posterior of one. The model file's fusion
//! calibration fits κ on placement tracks of out-of-fold training clouds (several passes over
//! the near-identical clouds of one placement, as a robot looking at a still object gets them;
//! see `docs/tracking.md`); a model without one fuses with κ = 1. The memory also bounds how long
//! an old object holds a track whose object was swapped (about `memory / 2` passes).
//!
//! The posterior floor keeps every hypothesis alive and caps the reported confidence at
//! `1 − (H−1)·posterior_floor`.

use super::TrackError;
use crate::config::TrackConfig;

/// κ for a model without a fusion calibration: every pass counts as independent.
pub const UNCALIBRATED_EXPONENT: f32 = 1.0;

/// The parameters of [`BayesFilter`]: floors and memory from `[track]`, κ from the model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BayesParams {
    pub likelihood_floor: f32,
    pub posterior_floor: f32,
    /// Passes the filter remembers (λ = 1 − 1/memory; ≥ 1, `f32::INFINITY` = all).
    pub memory: f32,
    /// κ: the effective number of independent passes is W^κ (0 ≤ κ ≤ 1).
    pub evidence_exponent: f32,
}

impl Default for BayesParams {
    fn default() -> Self {
        BayesParams::from(&TrackConfig::default())
    }
}

impl From<&TrackConfig> for BayesParams {
    fn from(c: &TrackConfig) -> Self {
        BayesParams {
            likelihood_floor: c.likelihood_floor,
            posterior_floor: c.posterior_floor,
            memory: c.memory,
            evidence_exponent: UNCALIBRATED_EXPONENT,
        }
    }
}

impl BayesParams {
    /// The same parameters with the model's κ.
    pub fn with_exponent(self, evidence_exponent: f32) -> Self {
        BayesParams {
            evidence_exponent,
            ..self
        }
    }
}

/// Check a probability vector: `expected` entries, each finite and ≥ 0, not all zero.
pub fn validate_probabilities(p: &[f32], expected: usize) -> Result<(), TrackError> {
    if p.len() != expected {
        return Err(TrackError::ProbabilityLength {
            expected,
            got: p.len(),
        });
    }
    if let Some((i, v)) = p
        .iter()
        .enumerate()
        .find(|(_, v)| !v.is_finite() || **v < 0.0)
    {
        return Err(TrackError::InvalidProbability(format!(
            "entry {i} is {v} (must be finite and >= 0)"
        )));
    }
    if expected > 0 && p.iter().map(|&v| v as f64).sum::<f64>() <= 0.0 {
        return Err(TrackError::InvalidProbability("all entries are 0".into()));
    }
    Ok(())
}

/// Per-track posterior over the hypotheses (classes, and "unknown" last when the model has a
/// novelty part), fused over passes. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct BayesFilter {
    /// Weighted mean of the passes' floored log-likelihoods, one per hypothesis.
    mean: Vec<f64>,
    /// Total weight W of the remembered passes.
    weight: f64,
    /// The normalised, floored log posterior (kept up to date by `update`).
    log_post: Vec<f64>,
    passes: u32,
    params: BayesParams,
}

impl BayesFilter {
    /// A uniform prior over `num_classes` hypotheses.
    pub fn new(num_classes: usize, params: BayesParams) -> Self {
        let mut f = BayesFilter {
            mean: Vec::new(),
            weight: 0.0,
            log_post: Vec::new(),
            passes: 0,
            params,
        };
        f.reset(num_classes);
        f
    }

    /// Back to the uniform prior (and possibly a new number of hypotheses), 0 passes.
    pub fn reset(&mut self, num_classes: usize) {
        let u = if num_classes > 0 {
            -(num_classes as f64).ln()
        } else {
            0.0
        };
        self.mean = vec![0.0; num_classes];
        self.log_post = vec![u; num_classes];
        self.weight = 0.0;
        self.passes = 0;
    }

    /// New parameters; they apply from the next pass (the posterior is recomputed now).
    pub fn set_params(&mut self, params: BayesParams) {
        self.params = params;
        if self.passes > 0 {
            self.refresh();
        }
    }

    pub fn params(&self) -> BayesParams {
        self.params
    }

    pub fn num_classes(&self) -> usize {
        self.log_post.len()
    }

    /// Number of passes fused so far.
    pub fn passes(&self) -> u32 {
        self.passes
    }

    /// The effective number of independent passes, W^κ (0 before the first pass).
    pub fn effective_passes(&self) -> f64 {
        if self.passes == 0 {
            0.0
        } else {
            self.weight
                .powf(self.params.evidence_exponent.clamp(0.0, 1.0) as f64)
        }
    }

    /// Fuse one pass's probabilities (need not be normalised; one entry per hypothesis, finite,
    /// ≥ 0, not all 0). On error the filter is unchanged.
    pub fn update(&mut self, probabilities: &[f32]) -> Result<(), TrackError> {
        let k = self.log_post.len();
        validate_probabilities(probabilities, k)?;
        self.passes += 1;
        if k == 0 {
            return Ok(());
        }
        let sum: f64 = probabilities.iter().map(|&v| v as f64).sum();
        let lf = (self.params.likelihood_floor as f64).clamp(1e-12, 1.0);
        let memory = (self.params.memory as f64).max(1.0);
        let lambda = if memory.is_finite() {
            1.0 - 1.0 / memory
        } else {
            1.0
        };
        self.weight = lambda * self.weight + 1.0;
        let w = self.weight;
        for (m, &p) in self.mean.iter_mut().zip(probabilities) {
            let l = ((p as f64) / sum).max(lf).ln();
            *m += (l - *m) / w;
        }
        self.refresh();
        Ok(())
    }

    fn refresh(&mut self) {
        let k = self.log_post.len();
        if k == 0 {
            return;
        }
        let n = self.effective_passes();
        for (lp, m) in self.log_post.iter_mut().zip(&self.mean) {
            *lp = n * m;
        }
        normalise(&mut self.log_post);
        // The posterior floor, kept below 1/(2K) so that it can never flatten the posterior.
        let pf = (self.params.posterior_floor as f64).clamp(1e-300, 0.5 / k as f64);
        let lpf = pf.ln();
        if self.log_post.iter().any(|&v| v < lpf) {
            for v in &mut self.log_post {
                *v = v.max(lpf);
            }
            normalise(&mut self.log_post);
        }
    }

    /// The posterior, one probability per hypothesis, summing to 1.
    pub fn posterior(&self) -> Vec<f32> {
        self.log_post.iter().map(|&v| v.exp() as f32).collect()
    }

    /// The most probable hypothesis and its posterior (first one on ties); None without any.
    pub fn best(&self) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f64)> = None;
        for (i, &v) in self.log_post.iter().enumerate() {
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((i, v));
            }
        }
        best.map(|(i, v)| (i, v.exp() as f32))
    }

    /// The decided hypothesis: the most probable one if at least one pass was fused and its
    /// posterior is ≥ `threshold`, else None ("unclassified").
    pub fn decide(&self, threshold: f32) -> Option<usize> {
        if self.passes == 0 {
            return None;
        }
        self.best().and_then(|(c, p)| (p >= threshold).then_some(c))
    }
}

/// Subtract log-sum-exp so that the exponentials sum to 1.
fn normalise(lp: &mut [f64]) {
    let m = lp.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    let lse = m + lp.iter().map(|&v| (v - m).exp()).sum::<f64>().ln();
    for v in lp {
        *v -= lse;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn naive() -> BayesParams {
        BayesParams {
            memory: f32::INFINITY,
            evidence_exponent: 1.0,
            ..BayesParams::default()
        }
    }

    #[test]
    fn uniform_prior_and_single_pass() {
        for params in [naive(), naive().with_exponent(0.0), BayesParams::default()] {
            let mut f = BayesFilter::new(3, params);
            assert_eq!(f.decide(0.0), None, "no pass yet: unclassified");
            let p = f.posterior();
            assert!(p.iter().all(|&v| (v - 1.0 / 3.0).abs() < 1e-6));
            f.update(&[0.7, 0.2, 0.1]).unwrap();
            let p = f.posterior();
            assert!((p[0] - 0.7).abs() < 1e-5, "{p:?}");
            assert!((p.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert_eq!(f.decide(0.5), Some(0));
            assert_eq!(f.decide(0.8), None);
        }
    }

    #[test]
    fn bad_vectors_are_refused_and_leave_the_filter_unchanged() {
        let mut f = BayesFilter::new(3, BayesParams::default());
        f.update(&[0.5, 0.3, 0.2]).unwrap();
        let before = f.clone();
        assert_eq!(
            f.update(&[0.5, 0.5]),
            Err(TrackError::ProbabilityLength {
                expected: 3,
                got: 2
            })
        );
        assert!(f.update(&[0.5, f32::NAN, 0.2]).is_err());
        assert!(f.update(&[0.5, -0.1, 0.2]).is_err());
        assert!(f.update(&[0.0, 0.0, 0.0]).is_err());
        assert_eq!(f, before);
    }

    #[test]
    fn naive_product_with_kappa_one_and_no_forgetting() {
        let mut f = BayesFilter::new(2, naive());
        f.update(&[0.6, 0.4]).unwrap();
        f.update(&[0.6, 0.4]).unwrap();
        // 0.36 / (0.36 + 0.16)
        assert!(
            (f.posterior()[0] - 0.36 / 0.52).abs() < 1e-6,
            "{:?}",
            f.posterior()
        );
    }

    #[test]
    fn hundreds_of_passes_stay_finite_and_floored_and_a_swap_wins_within_the_memory() {
        let mut f = BayesFilter::new(4, BayesParams::default());
        for _ in 0..1000 {
            f.update(&[1.0, 0.0, 0.0, 0.0]).unwrap();
        }
        let p = f.posterior();
        assert!(p.iter().all(|v| v.is_finite()));
        assert!(p[1] >= 0.9e-4, "posterior floor holds: {p:?}");
        let memory = f.params().memory as usize;
        let mut took = None;
        for k in 1..=memory {
            f.update(&[0.0, 1.0, 0.0, 0.0]).unwrap();
            if f.decide(0.5) == Some(1) {
                took = Some(k);
                break;
            }
        }
        let k = took.expect("the new object wins within the memory");
        assert!(k <= memory / 2 + 1, "{k} passes");
    }
}
