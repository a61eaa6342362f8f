//! Naive Bayes filter over class probability vectors (one per pass).
//!
//! Each pass's classifier output `p(c | z_t)` is taken as the likelihood of that pass (with a
//! uniform class prior the two are proportional), and the passes are assumed independent given
//! the class — the "naive" part:
//!
//! ```text
//! posterior_t(c) ∝ posterior_{t-1}(c) · max(p_t(c), likelihood_floor)
//! ```
//!
//! starting from a uniform prior. The arithmetic is in log space (`f64`) and renormalised after
//! every pass, so hundreds of passes neither underflow nor drift.
//!
//! Two floors keep the filter recoverable:
//! - `likelihood_floor` (default 0.01): a pass can lower a class relative to another by at most
//!   a factor `1 / likelihood_floor`, so a single confident wrong pass (the true class at 0)
//!   costs a bounded amount that a couple of good passes win back;
//! - `posterior_floor` (default 1e-4): after normalisation no class falls below it (then the
//!   vector is renormalised), so a track that has been confident for minutes can still change
//!   its mind within a few passes if the object under it really changed. It caps the reported
//!   confidence at `1 - (K-1)·posterior_floor` (0.9986 for 15 classes).
//!
//! The floor makes even a single pass slightly less confident than the raw classifier output
//! (the floored mass of the other classes is added before renormalising): with 15 classes and
//! the default floor, a raw 0.60 becomes at least 0.60/(1+14·0.01) ≈ 0.53.

use super::TrackError;
use crate::config::TrackConfig;

/// The floors of [`BayesFilter`] (from `track.likelihood_floor`, `track.posterior_floor`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BayesParams {
    pub likelihood_floor: f32,
    pub posterior_floor: f32,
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

/// Per-track class posterior accumulated over passes. See the module docs.
#[derive(Debug, Clone, PartialEq)]
pub struct BayesFilter {
    /// Normalised log posterior, one per class.
    log_post: Vec<f64>,
    passes: u32,
    params: BayesParams,
}

impl BayesFilter {
    /// A uniform prior over `num_classes` classes.
    pub fn new(num_classes: usize, params: BayesParams) -> Self {
        let mut f = BayesFilter {
            log_post: Vec::new(),
            passes: 0,
            params,
        };
        f.reset(num_classes);
        f
    }

    /// Back to the uniform prior (and possibly a new number of classes), 0 passes.
    pub fn reset(&mut self, num_classes: usize) {
        let u = if num_classes > 0 {
            -(num_classes as f64).ln()
        } else {
            0.0
        };
        self.log_post = vec![u; num_classes];
        self.passes = 0;
    }

    /// New floors; they apply from the next pass.
    pub fn set_params(&mut self, params: BayesParams) {
        self.params = params;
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

    /// Fuse one pass's class probabilities (need not be normalised; must have one entry per
    /// class, finite, ≥ 0, not all 0). On error the filter is unchanged.
    pub fn update(&mut self, probabilities: &[f32]) -> Result<(), TrackError> {
        let k = self.log_post.len();
        validate_probabilities(probabilities, k)?;
        if k == 0 {
            self.passes += 1;
            return Ok(());
        }
        let sum: f64 = probabilities.iter().map(|&v| v as f64).sum();
        let lf = (self.params.likelihood_floor as f64).clamp(1e-12, 1.0);
        for (lp, &p) in self.log_post.iter_mut().zip(probabilities) {
            *lp += ((p as f64) / sum).max(lf).ln();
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
        self.passes += 1;
        Ok(())
    }

    /// The posterior, one probability per class, summing to 1.
    pub fn posterior(&self) -> Vec<f32> {
        self.log_post.iter().map(|&v| v.exp() as f32).collect()
    }

    /// The most probable class and its posterior (first one on ties); None without classes.
    pub fn best(&self) -> Option<(usize, f32)> {
        let mut best: Option<(usize, f64)> = None;
        for (i, &v) in self.log_post.iter().enumerate() {
            if best.is_none_or(|(_, b)| v > b) {
                best = Some((i, v));
            }
        }
        best.map(|(i, v)| (i, v.exp() as f32))
    }

    /// The decided class: the most probable one if at least one pass was fused and its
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

    #[test]
    fn uniform_prior_and_single_pass() {
        let mut f = BayesFilter::new(3, BayesParams::default());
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
    fn hundreds_of_passes_stay_finite_and_floored() {
        let mut f = BayesFilter::new(4, BayesParams::default());
        for _ in 0..1000 {
            f.update(&[1.0, 0.0, 0.0, 0.0]).unwrap();
        }
        let p = f.posterior();
        assert!(p.iter().all(|v| v.is_finite()));
        assert!(p[1] >= 0.9e-4, "posterior floor holds: {p:?}");
        // ...and a changed object takes over within a few confident passes.
        for _ in 0..4 {
            f.update(&[0.0, 1.0, 0.0, 0.0]).unwrap();
        }
        assert_eq!(f.decide(0.5), Some(1), "{:?}", f.posterior());
    }
}
