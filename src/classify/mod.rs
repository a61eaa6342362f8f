//! Object classification of segmented clusters: extremely randomized trees ([`trees`], the
//! default), the RBF SVM on Thoduka et al.'s features ([`svm`]) and the CPH k-nearest-neighbour
//! matcher ([`knn`]), all stored in one versioned model file format ([`model`]) with their
//! calibration ([`calibrate`]); the classification cloud of a cluster ([`cloud`]); datasets in
//! the `DIR/<Label>/*.pcd` layout ([`dataset`]); training with placement-grouped
//! cross-validation ([`train`]); evaluation ([`evaluate`], [`metrics`]).
//!
//! The daemon uses [`Classifier`]: `load` a model, `predict` a cluster, [`decide`] with the
//! configured threshold.

pub mod augment;
pub mod calibrate;
pub mod cloud;
pub mod cv;
pub mod dataset;
pub mod evaluate;
pub mod knn;
pub mod metrics;
pub mod model;
pub mod placement;
#[cfg(feature = "plot")]
pub mod plot;
pub mod svm;
pub mod train;
pub mod trees;

pub use model::{Model, ModelError, ModelKind};

use crate::features::cph;
use std::path::Path;

/// Class probabilities of one cluster.
#[derive(Debug, Clone, PartialEq)]
pub struct Prediction {
    /// One per class (in [`Classifier::classes`] order), summing to 1.
    pub probabilities: Vec<f32>,
    /// Index of the most probable class.
    pub best: usize,
    /// Yaw (rad) of the object about `up`, from the best CPH view (CPH models only, and only
    /// meaningful up to the object's symmetry).
    pub yaw: Option<f32>,
}

impl Prediction {
    /// The probability of the best class.
    pub fn confidence(&self) -> f32 {
        self.probabilities.get(self.best).copied().unwrap_or(0.0)
    }
}

/// The top class if its probability reaches `threshold`, else `None` ("unclassified": a wrong
/// pick costs more than no pick).
pub fn decide(p: &Prediction, threshold: f32) -> Option<usize> {
    (p.confidence() >= threshold && !p.probabilities.is_empty()).then_some(p.best)
}

/// A loaded classifier model (either kind).
#[derive(Debug, Clone)]
pub struct Classifier {
    model: Model,
    /// Unpacked SVMs for fast prediction (SVM and ensemble models).
    fast: Option<svm::FastSvm>,
    /// Unpacked forest (tree models).
    forest: Option<trees::FastForest>,
}

impl Classifier {
    /// Loads and checks a model file.
    pub fn load(path: &Path) -> Result<Self, ModelError> {
        Ok(Self::build(Model::load(path)?))
    }

    /// Wraps an in-memory model (validated).
    pub fn from_model(model: Model) -> Result<Self, String> {
        model.validate()?;
        Ok(Self::build(model))
    }

    fn build(model: Model) -> Classifier {
        let fast = match &model.kind {
            ModelKind::Svm(s) => svm::FastSvm::new(s),
            ModelKind::Ensemble(e) => svm::FastSvm::new(&e.svm),
            ModelKind::Cph(_) | ModelKind::Trees(_) => None,
        };
        let forest = match &model.kind {
            ModelKind::Trees(t) => Some(trees::FastForest::new(t)),
            _ => None,
        };
        Classifier {
            model,
            fast,
            forest,
        }
    }

    /// The decision threshold chosen with the model's calibration (out-of-fold FPR within its
    /// target), if the model has one.
    pub fn threshold(&self) -> Option<f32> {
        self.model.calibration.as_ref().map(|c| c.threshold)
    }

    /// The voxel leaf (m) of the model's training clouds: classify a cluster's
    /// [`cloud::from_frame`] cloud at this leaf. None for models of version 1.
    pub fn leaf(&self) -> Option<f32> {
        self.model.leaf
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    pub fn classes(&self) -> &[String] {
        &self.model.classes
    }

    /// Classifies one cluster: `points` in metres (camera or robot frame), `colors` RGB (one per
    /// point; missing colours count as black), `up` the support-plane normal in the cloud's
    /// frame when known (CPH models need a vertical axis; without one they use
    /// [`cph::fallback_up`]). An empty cluster gives uniform probabilities. The points should be
    /// the cluster's classification cloud at [`Classifier::leaf`] ([`cloud::from_frame`]): what
    /// the model was trained on. Probabilities are calibrated when the model has a calibration.
    pub fn predict(
        &self,
        points: &[[f32; 3]],
        colors: &[[u8; 3]],
        up: Option<[f32; 3]>,
    ) -> Prediction {
        let n = self.model.classes.len();
        let pts: Vec<[f32; 3]>;
        let cols: Vec<[u8; 3]>;
        // Keep only finite points; pad colours.
        let (points, colors) = if points
            .iter()
            .all(crate::geometry::pointcloud::PointCloud::is_valid)
            && colors.len() == points.len()
        {
            (points, colors)
        } else {
            let mut p = Vec::with_capacity(points.len());
            let mut c = Vec::with_capacity(points.len());
            for (i, q) in points.iter().enumerate() {
                if crate::geometry::pointcloud::PointCloud::is_valid(q) {
                    p.push(*q);
                    c.push(colors.get(i).copied().unwrap_or([0, 0, 0]));
                }
            }
            pts = p;
            cols = c;
            (&pts[..], &cols[..])
        };
        if points.is_empty() {
            return Prediction {
                probabilities: vec![1.0 / n as f32; n],
                best: 0,
                yaw: None,
            };
        }
        let (probabilities, yaw) = match &self.model.kind {
            ModelKind::Svm(s) => (self.svm_probabilities(s, points, colors), None),
            ModelKind::Trees(t) => {
                let f = t.features.compute(points, colors);
                let p = match &self.forest {
                    Some(fast) => fast.probabilities(&f),
                    None => t.probabilities(&f),
                };
                (p, None)
            }
            ModelKind::Cph(k) => {
                let (p, yaw) = cph_probabilities(k, points, up);
                (p, Some(yaw))
            }
            ModelKind::Ensemble(e) => {
                let ps = self.svm_probabilities(&e.svm, points, colors);
                let (pc, yaw) = cph_probabilities(&e.cph, points, up);
                let w = e.svm_weight as f32;
                let p = ps
                    .iter()
                    .zip(&pc)
                    .map(|(a, b)| w * a + (1.0 - w) * b)
                    .collect();
                (p, Some(yaw))
            }
        };
        let probabilities = match &self.model.calibration {
            Some(c) => c.apply(&probabilities),
            None => probabilities,
        };
        let best = knn::argmax(&probabilities);
        Prediction {
            probabilities,
            best,
            yaw,
        }
    }

    fn svm_probabilities(
        &self,
        s: &svm::SvmModel,
        points: &[[f32; 3]],
        colors: &[[u8; 3]],
    ) -> Vec<f32> {
        let f = s.features.compute(points, colors);
        match &self.fast {
            Some(fast) => svm::normalise(&fast.platt(&s.standardise(&f)), s.params.power),
            None => s.probabilities(&f),
        }
    }
}

/// k-NN probabilities and yaw of a CPH model (`up` falls back to [`cph::fallback_up`]).
fn cph_probabilities(
    k: &knn::KnnModel,
    points: &[[f32; 3]],
    up: Option<[f32; 3]>,
) -> (Vec<f32>, f32) {
    let up = up
        .filter(|u| u.iter().all(|v| v.is_finite()) && u.iter().any(|v| *v != 0.0))
        .unwrap_or_else(|| cph::fallback_up(points));
    let d = cph::compute(points, up, k.cph);
    let r = k.query(&d.values);
    let mut yaw = d.yaw + r.view_angle;
    while yaw > std::f32::consts::PI {
        yaw -= std::f32::consts::TAU;
    }
    (r.probabilities, yaw)
}
