//! Calibration of class probabilities on honest scores, and the decision rule.
//!
//! Training computes every sample's *out-of-fold* probabilities on placement-grouped folds (the
//! sample's own placement never in the fold's training rows), then:
//! 1. **one temperature** `T`: `q_i ∝ (p_i + ε)^(1/T)`, fitted by minimising the mean negative
//!    log-likelihood of the true class over those scores (golden-section search on ln T);
//!    `T < 1` sharpens under-confident probabilities (tree averages), `T > 1` softens
//!    over-confident ones (Platt fitted on training decision values);
//! 2. **the threshold**: the lowest `t` on a 0.01 grid in [0.5, 0.99] whose out-of-fold false
//!    positive rate (wrong and confident / all) at `q_top ≥ t` is at most the target (0.01),
//!    i.e. the highest TPR the target allows. Below 0.5 the model itself says a pick is more
//!    likely wrong than right, so the grid never goes there.
//!
//! Both are stored in the model file ([`Calibration`]) and applied by `Classifier::predict`
//! (temperature) and the daemon / `xtiond eval` (threshold).

use serde::{Deserialize, Serialize};

/// Probability floor ε added before the temperature (a class no tree voted for stays possible).
pub const FLOOR: f64 = 1e-4;
/// The threshold grid: 0.50, 0.51, ..., 0.99.
pub fn threshold_grid() -> impl Iterator<Item = f32> {
    (50..=99).map(|k| k as f32 / 100.0)
}

/// A fitted calibration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Calibration {
    pub temperature: f64,
    /// ε of `(p + ε)^(1/T)`.
    pub floor: f64,
    /// Decision threshold on the calibrated top probability.
    pub threshold: f32,
    /// The false-positive target the threshold was chosen for.
    pub target_fpr: f64,
    /// Out-of-fold scores it was fitted on.
    pub n: usize,
    /// Mean NLL of the true class before and after the temperature.
    pub nll_raw: f64,
    pub nll: f64,
    /// Out-of-fold rates at the threshold (calibrated scores).
    pub tpr: f64,
    pub fpr: f64,
    pub unclassified: f64,
    /// True when some threshold in the grid met the target.
    pub target_met: bool,
    /// The folds of the out-of-fold scores: "placement" (grouped), or "random" when some class
    /// has fewer than two placements to hold out.
    #[serde(default)]
    pub folds: String,
}

impl Calibration {
    /// Calibrated probabilities (sum 1).
    pub fn apply(&self, p: &[f32]) -> Vec<f32> {
        apply_temperature(p, self.temperature, self.floor)
    }

    /// Structural checks for a loaded model.
    pub fn validate(&self) -> Result<(), String> {
        if !(self.temperature.is_finite() && self.temperature > 0.0) {
            return Err(format!("calibration temperature {}", self.temperature));
        }
        // A floor near 1 swamps every probability (all classes equal: nothing classified).
        if !(self.floor.is_finite() && (0.0..0.1).contains(&self.floor)) {
            return Err(format!(
                "calibration floor {} outside [0, 0.1) (training writes {FLOOR})",
                self.floor
            ));
        }
        if !(self.threshold > 0.0 && self.threshold <= 1.0) {
            return Err(format!("calibration threshold {}", self.threshold));
        }
        Ok(())
    }
}

/// `q_i ∝ (p_i + ε)^(1/T)`, computed in log space (uniform for an empty or degenerate input).
pub fn apply_temperature(p: &[f32], t: f64, floor: f64) -> Vec<f32> {
    if p.is_empty() {
        return Vec::new();
    }
    let l: Vec<f64> = p
        .iter()
        .map(|&v| ((v.max(0.0) as f64) + floor).max(1e-300).ln() / t)
        .collect();
    let m = l.iter().cloned().fold(f64::NEG_INFINITY, f64::max);
    if !m.is_finite() {
        return vec![1.0 / p.len() as f32; p.len()];
    }
    let e: Vec<f64> = l.iter().map(|v| (v - m).exp()).collect();
    let s: f64 = e.iter().sum();
    e.iter().map(|v| (v / s) as f32).collect()
}

/// Mean negative log-likelihood of the true classes.
pub fn nll(scores: &[(usize, Vec<f32>)], t: f64, floor: f64) -> f64 {
    let mut s = 0.0;
    for (y, p) in scores {
        let q = apply_temperature(p, t, floor);
        s -= (q[*y] as f64).max(1e-12).ln();
    }
    s / scores.len().max(1) as f64
}

/// The temperature minimising [`nll`] (T in [e⁻³, e³]).
pub fn fit_temperature(scores: &[(usize, Vec<f32>)], floor: f64) -> f64 {
    let f = |lt: f64| nll(scores, lt.exp(), floor);
    let (mut a, mut b) = (-3.0f64, 3.0f64);
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let mut c = b - g * (b - a);
    let mut d = a + g * (b - a);
    let (mut fc, mut fd) = (f(c), f(d));
    for _ in 0..60 {
        if fc <= fd {
            b = d;
            d = c;
            fd = fc;
            c = b - g * (b - a);
            fc = f(c);
        } else {
            a = c;
            c = d;
            fc = fd;
            d = a + g * (b - a);
            fd = f(d);
        }
    }
    ((a + b) / 2.0).exp()
}

/// TPR, FPR, unclassified of calibrated scores at threshold `t`.
pub fn rates(scores: &[(usize, Vec<f32>)], t: f32) -> (f64, f64, f64) {
    let (mut ok, mut bad, mut rej) = (0usize, 0usize, 0usize);
    for (y, q) in scores {
        let best = super::knn::argmax(q);
        if q[best] >= t {
            if best == *y {
                ok += 1;
            } else {
                bad += 1;
            }
        } else {
            rej += 1;
        }
    }
    let n = scores.len().max(1) as f64;
    (ok as f64 / n, bad as f64 / n, rej as f64 / n)
}

/// Fits the temperature on out-of-fold `(true class, raw probabilities)` and chooses the
/// threshold for `target_fpr` (see the module docs). When no threshold meets the target, the
/// one with the lowest FPR (then the lowest threshold) is kept and `target_met` is false.
pub fn fit(scores: &[(usize, Vec<f32>)], target_fpr: f64) -> Calibration {
    let t = fit_temperature(scores, FLOOR);
    let cal: Vec<(usize, Vec<f32>)> = scores
        .iter()
        .map(|(y, p)| (*y, apply_temperature(p, t, FLOOR)))
        .collect();
    let mut chosen: Option<(f32, (f64, f64, f64))> = None;
    let mut fallback: Option<(f32, (f64, f64, f64))> = None;
    for th in threshold_grid() {
        let r = rates(&cal, th);
        if r.1 <= target_fpr + 1e-12 {
            chosen = Some((th, r));
            break;
        }
        if fallback.is_none_or(|(_, f)| r.1 < f.1 - 1e-12) {
            fallback = Some((th, r));
        }
    }
    let met = chosen.is_some();
    let (threshold, (tpr, fpr, unclassified)) =
        chosen.or(fallback).unwrap_or((0.5, rates(&cal, 0.5)));
    Calibration {
        temperature: t,
        floor: FLOOR,
        threshold,
        target_fpr,
        n: scores.len(),
        nll_raw: nll(scores, 1.0, FLOOR),
        nll: nll(scores, t, FLOOR),
        tpr,
        fpr,
        unclassified,
        target_met: met,
        folds: String::new(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn temperature_keeps_order_and_sums_to_one() {
        let p = [0.7f32, 0.2, 0.1, 0.0];
        for t in [0.3, 1.0, 3.0] {
            let q = apply_temperature(&p, t, FLOOR);
            assert!((q.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            assert!(q[0] > q[1] && q[1] > q[2] && q[2] > q[3]);
        }
        let sharp = apply_temperature(&p, 0.5, FLOOR);
        let soft = apply_temperature(&p, 2.0, FLOOR);
        assert!(sharp[0] > 0.7 && soft[0] < 0.7);
        assert!(apply_temperature(&[], 1.0, FLOOR).is_empty());
    }
}
