//! What to train: the classifier [`Kind`], how cross-validation picks a configuration
//! ([`Selection`]), the whole [`TrainConfig`] and the [`TrainError`]s. Shared by training
//! (`train`), cross-validation (`cv`) and augmentation (`augment`).

use super::svm::SvmTrainError;
use super::trees::TreeTrainError;
use crate::features::cph::CphParams;
use crate::features::FeatureSet;
use serde::{Deserialize, Serialize};

#[cfg(doc)]
use super::calibrate::{self, Calibration};
#[cfg(doc)]
use super::placement::placement_groups;

/// Which classifier to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kind {
    Svm,
    Cph,
    /// SVM + CPH k-NN, probabilities pooled linearly (weights by CV).
    Ensemble,
    /// Extremely randomized trees.
    Trees,
}

/// What cross-validation maximises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Selection {
    /// Accuracy of the top class without rejection (the usual grid search; paper-faithful).
    Accuracy,
    /// TPR − 2 × FPR at the decision threshold (a wrong pick costs more than no pick).
    Decision,
    /// The robot's rule: every configuration is calibrated on its out-of-fold scores
    /// ([`calibrate::fit`]: temperature, then the lowest threshold whose out-of-fold FPR is
    /// within `target_fpr`); the highest TPR at that threshold wins (ties: the higher top-class
    /// accuracy). Configurations that meet the target at no threshold rank below all that do,
    /// by their lowest FPR.
    Robot,
}

/// Training configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrainConfig {
    pub kind: Kind,
    pub features: FeatureSet,
    pub folds: usize,
    pub seed: u64,
    /// SVM grid: C values.
    pub c_grid: Vec<f64>,
    /// SVM grid: kernel widths as multiples of the feature count (eps = m × d, γ = 1/eps).
    pub eps_grid: Vec<f64>,
    /// Probability-normalisation exponents tried (SVM).
    pub power_grid: Vec<f64>,
    /// k values tried (CPH).
    pub k_grid: Vec<usize>,
    /// SVM weights tried (ensemble): p = w · p_svm + (1 − w) · p_cph.
    pub weight_grid: Vec<f64>,
    pub cph: CphParams,
    pub selection: Selection,
    pub threshold: f32,
    /// Simulated colour shift between recording sessions (0 = off): in cross-validation every
    /// held-out cloud's colours are perturbed with this strength (see `augment::perturb_colours`), so
    /// the selection prefers features that survive it.
    pub colour_shift: f32,
    /// Number of colour-perturbed copies of each training cloud added to the training rows
    /// (in every CV fold and in the final model); 0 = none.
    pub augment: usize,
    /// Simulated segmentation/session change of the geometry (0 = off): held-out clouds (and
    /// augmented copies) lose a random fraction up to this of their points and up to half of
    /// it from one side (see `augment::perturb_geometry`).
    pub geometry_shift: f32,
    /// Group-aware folds: clouds of one placement (see [`placement_groups`]) are held out
    /// together, so near-duplicate consecutive frames of one placement cannot sit on both sides
    /// of a fold (plain stratified folds leak them and make CV optimistic).
    pub grouped: bool,
    /// Colour-perturbation strength of the augmented training copies (`augment::perturb_colours`).
    pub augment_colour: f32,
    /// Geometry-perturbation strength of the augmented training copies (`augment::perturb_geometry`).
    pub augment_geometry: f32,
    /// Trees per forest (tree models).
    pub trees: usize,
    /// Features drawn per split tried (0 = √d).
    pub max_features_grid: Vec<usize>,
    /// Least rows per leaf tried.
    pub min_leaf_grid: Vec<usize>,
    /// The false-positive target of the calibrated decision rule (and of [`Selection::Robot`]).
    pub target_fpr: f64,
    /// Fit a [`Calibration`] on placement-grouped out-of-fold scores and store it in the model.
    pub calibrate: bool,
    /// Cross-validation repeats with different fold assignments (seed + r); the out-of-fold
    /// scores of all repeats are pooled (less dependence on one random grouping of placements).
    pub cv_repeats: usize,
    /// Fit the unknown-object hypothesis ([`super::novelty`]) with this rate of known objects
    /// (at new placements) called unknown; None = no novelty part.
    pub novelty_rate: Option<f64>,
}

impl TrainConfig {
    /// The paper-faithful SVM: plain normalisation, grid by CV accuracy.
    pub fn paper(features: FeatureSet) -> TrainConfig {
        TrainConfig {
            kind: Kind::Svm,
            features,
            folds: 5,
            seed: 1,
            c_grid: vec![1.0, 10.0, 100.0, 1000.0],
            eps_grid: vec![0.25, 0.5, 1.0, 2.0, 4.0],
            power_grid: vec![1.0],
            k_grid: vec![1, 3, 5, 7],
            weight_grid: vec![1.0, 0.9, 0.8, 0.7, 0.6, 0.5, 0.4],
            cph: CphParams::default(),
            selection: Selection::Accuracy,
            threshold: 0.5,
            colour_shift: 0.0,
            augment: 0,
            geometry_shift: 0.0,
            grouped: false,
            augment_colour: 0.3,
            augment_geometry: 0.0,
            trees: 200,
            max_features_grid: vec![0],
            min_leaf_grid: vec![1],
            target_fpr: 0.01,
            calibrate: true,
            cv_repeats: 1,
            novelty_rate: Some(super::novelty::DEFAULT_RATE),
        }
    }
}

/// Training failures.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("need at least {need} samples per class for {folds}-fold cross-validation; class {class:?} has {have}")]
    TooFewSamples {
        class: String,
        have: usize,
        need: usize,
        folds: usize,
    },
    #[error("invalid training configuration: {0}")]
    Config(String),
    #[error(transparent)]
    Svm(#[from] SvmTrainError),
    #[error(transparent)]
    Trees(#[from] TreeTrainError),
}
