//! `[classify]`: the classifier model files and the decision threshold.

use super::{ConfigError, Keys, Section};
use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ClassifyConfig {
    /// Model file; none = every object is "unknown".
    pub model: Option<PathBuf>,
    /// Below this probability the decision is "unclassified" (raised to the model's calibrated
    /// threshold when that is higher).
    pub threshold: f32,
    /// A CPH k-NN model run beside `model` only for the object's yaw (the best-matching
    /// training view's angle), when `model` gives none (an SVM). None = yaw only from a CPH
    /// `model`, else 0.
    pub pose_model: Option<PathBuf>,
}

impl Default for ClassifyConfig {
    fn default() -> Self {
        ClassifyConfig {
            model: None,
            threshold: 0.5,
            pose_model: None,
        }
    }
}

impl Section for ClassifyConfig {
    const NAME: &'static str = "classify";

    fn validate(&self) -> Result<(), ConfigError> {
        let t = self.threshold;
        Keys::of(self).ensure((0.0..=1.0).contains(&t), "threshold", || {
            format!("must be in [0, 1], got {t}")
        })
    }
}
