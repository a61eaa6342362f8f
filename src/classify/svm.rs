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

/// One binary SVM unpacked into contiguous arrays for fast prediction.
#[derive(Debug, Clone, PartialEq)]
struct FastBinary {
    /// Support vectors, row-major (n × d).
    sv: Vec<f64>,
    /// Signed dual coefficients, one per support vector.
    coef: Vec<f64>,
    rho: f64,
    eps: f64,
    platt: (f64, f64),
}

/// The per-class SVMs of an [`SvmModel`] unpacked for prediction: the same arithmetic as
/// linfa-svm's `predict` (RBF sum − ρ, then Platt), over contiguous arrays instead of ndarray
/// iterators. Built once when a classifier is loaded.
#[derive(Debug, Clone, PartialEq)]
pub struct FastSvm {
    d: usize,
    models: Vec<FastBinary>,
}

impl FastSvm {
    /// Unpacks the model (through linfa-svm's serde representation, the only public view of the
    /// support vectors). `None` if a model is not an RBF SVM with Platt coefficients.
    pub fn new(m: &SvmModel) -> Option<FastSvm> {
        let d = m.standardiser.mean.len();
        let mut models = Vec::with_capacity(m.per_class.len());
        for s in &m.per_class {
            let v = serde_json::to_value(s).ok()?;
            let eps = v.get("kernel_method")?.get("Gaussian")?.as_f64()?;
            let pc = v.get("probability_coeffs")?.as_array()?;
            let platt = (pc.first()?.as_f64()?, pc.get(1)?.as_f64()?);
            let rho = v.get("rho")?.as_f64()?;
            let wc = v.get("sep_hyperplane")?.get("WeightedCombination")?;
            let dim = wc.get("dim")?.as_array()?;
            let (n, dd) = (
                dim.first()?.as_u64()? as usize,
                dim.get(1)?.as_u64()? as usize,
            );
            if dd != d {
                return None;
            }
            let sv: Vec<f64> = wc
                .get("data")?
                .as_array()?
                .iter()
                .map(|x| x.as_f64())
                .collect::<Option<_>>()?;
            let coef: Vec<f64> = s
                .alpha
                .iter()
                .copied()
                .filter(|a| a.abs() > 100.0 * f64::EPSILON)
                .collect();
            if sv.len() != n * d || coef.len() != n {
                return None;
            }
            models.push(FastBinary {
                sv,
                coef,
                rho,
                eps,
                platt,
            });
        }
        Some(FastSvm { d, models })
    }

    /// Raw per-class Platt probabilities of a standardised row.
    pub fn platt(&self, x: &[f64]) -> Vec<f32> {
        debug_assert_eq!(x.len(), self.d);
        self.models
            .iter()
            .map(|m| {
                let mut sum = 0.0f64;
                for (row, c) in m.sv.chunks_exact(self.d).zip(&m.coef) {
                    let mut d2 = 0.0f64;
                    for (a, b) in row.iter().zip(x) {
                        let t = a - b;
                        d2 += t * t;
                    }
                    sum += (-d2 / m.eps).exp() * c;
                }
                let f = (m.platt.0 * (sum - m.rho) + m.platt.1) as f32;
                if f >= 0.0 {
                    (-f).exp() / (1.0 + (-f).exp())
                } else {
                    1.0 / (1.0 + f.exp())
                }
            })
            .collect()
    }
}

impl SvmModel {
    /// Standardised row as a plain vector.
    pub fn standardise(&self, f: &[f32]) -> Vec<f64> {
        f.iter()
            .zip(self.standardiser.mean.iter().zip(&self.standardiser.std))
            .map(|(&v, (m, s))| (v as f64 - m) / s)
            .collect()
    }
}
