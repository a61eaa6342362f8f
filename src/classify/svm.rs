//! RBF SVM classifier: one Platt-calibrated `linfa_svm::Svm<f64, Pr>` per class (one-vs-rest),
//! features standardised with the training set's mean and standard deviation, class
//! probabilities = the per-class Platt probabilities normalised to sum to 1.
//!
//! `power` sharpens the normalisation (p_i^power / Σ p_j^power); 1 is the paper's plain
//! normalisation. It is a calibration choice selected by cross-validation on training data.

use crate::features::FeatureSet;
use linfa::prelude::*;
use linfa::Dataset;
use linfa_svm::Svm;
use ndarray::{Array1, Array2};
use serde::{Deserialize, Serialize};

/// Hyper-parameters of the SVM.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SvmParams {
    /// Soft-margin penalty C.
    pub c: f64,
    /// RBF width as linfa's eps: k(x, x') = exp(-|x - x'|² / eps), i.e. eps = 1/γ.
    pub eps: f64,
    /// Exponent of the probability normalisation (1 = the paper's).
    pub power: f64,
}

impl Default for SvmParams {
    fn default() -> Self {
        SvmParams {
            c: 10.0,
            eps: 34.0,
            power: 1.0,
        }
    }
}

/// Per-feature affine standardisation (x - mean) / std, from the training set.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Standardiser {
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
}

impl Standardiser {
    /// Fitted on rows `x` (a feature with zero spread gets std 1).
    pub fn fit(x: &[Vec<f32>]) -> Standardiser {
        let d = x.first().map_or(0, |r| r.len());
        let n = x.len().max(1) as f64;
        let mut mean = vec![0.0f64; d];
        for r in x {
            for (m, &v) in mean.iter_mut().zip(r) {
                *m += v as f64;
            }
        }
        mean.iter_mut().for_each(|m| *m /= n);
        let mut std = vec![0.0f64; d];
        for r in x {
            for ((s, &v), m) in std.iter_mut().zip(r).zip(&mean) {
                *s += (v as f64 - m).powi(2);
            }
        }
        for s in &mut std {
            *s = (*s / n).sqrt();
            if s.is_nan() || *s <= 1e-12 {
                *s = 1.0;
            }
        }
        Standardiser { mean, std }
    }
    /// Standardises one row.
    pub fn apply(&self, x: &[f32]) -> Array1<f64> {
        Array1::from_iter(
            x.iter()
                .zip(self.mean.iter().zip(&self.std))
                .map(|(&v, (m, s))| (v as f64 - m) / s),
        )
    }
}

/// A trained SVM classifier.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SvmModel {
    pub features: FeatureSet,
    pub params: SvmParams,
    pub standardiser: Standardiser,
    /// One binary model per class, in class order.
    pub per_class: Vec<Svm<f64, Pr>>,
}

/// Training failures.
#[derive(Debug, thiserror::Error)]
pub enum SvmTrainError {
    #[error("need at least two classes with samples, got {0}")]
    TooFewClasses(usize),
    #[error("class {0} has no training sample")]
    EmptyClass(usize),
    #[error("invalid SVM parameters: {0}")]
    BadParams(String),
    #[error("linfa-svm failed on class {class}: {msg}")]
    Linfa { class: usize, msg: String },
}

impl SvmModel {
    /// Trains on feature rows `x` with labels `y` in 0..n_classes.
    pub fn train(
        features: FeatureSet,
        x: &[Vec<f32>],
        y: &[usize],
        n_classes: usize,
        params: SvmParams,
    ) -> Result<SvmModel, SvmTrainError> {
        let ok = |v: f64| v > 0.0 && v.is_finite();
        if !(ok(params.c) && ok(params.eps) && ok(params.power)) {
            return Err(SvmTrainError::BadParams(format!("{params:?}")));
        }
        if n_classes < 2 {
            return Err(SvmTrainError::TooFewClasses(n_classes));
        }
        for c in 0..n_classes {
            if !y.contains(&c) {
                return Err(SvmTrainError::EmptyClass(c));
            }
        }
        let standardiser = Standardiser::fit(x);
        let d = standardiser.mean.len();
        let mut rec = Array2::<f64>::zeros((x.len(), d));
        for (i, r) in x.iter().enumerate() {
            rec.row_mut(i).assign(&standardiser.apply(r));
        }
        let mut per_class = Vec::with_capacity(n_classes);
        for c in 0..n_classes {
            let t = Array1::from_iter(y.iter().map(|&l| l == c));
            let ds = Dataset::new(rec.clone(), t);
            let m = Svm::<f64, Pr>::params()
                .gaussian_kernel(params.eps)
                .pos_neg_weights(params.c, params.c)
                .fit(&ds)
                .map_err(|e| SvmTrainError::Linfa {
                    class: c,
                    msg: e.to_string(),
                })?;
            per_class.push(m);
        }
        Ok(SvmModel {
            features,
            params,
            standardiser,
            per_class,
        })
    }

    /// Raw per-class Platt probabilities of a feature row.
    pub fn platt(&self, f: &[f32]) -> Vec<f32> {
        let x = self.standardiser.apply(f);
        self.per_class
            .iter()
            .map(|m| *Predict::<_, Pr>::predict(m, x.view()))
            .collect()
    }

    /// Normalised class probabilities of a feature row.
    pub fn probabilities(&self, f: &[f32]) -> Vec<f32> {
        normalise(&self.platt(f), self.params.power)
    }
}

/// p_i^power / Σ p_j^power (uniform when all are zero).
pub fn normalise(p: &[f32], power: f64) -> Vec<f32> {
    let q: Vec<f64> = p.iter().map(|&v| (v.max(0.0) as f64).powf(power)).collect();
    let s: f64 = q.iter().sum();
    if s.is_nan() || s <= 0.0 || !s.is_finite() {
        return vec![1.0 / p.len().max(1) as f32; p.len()];
    }
    q.iter().map(|v| (v / s) as f32).collect()
}
