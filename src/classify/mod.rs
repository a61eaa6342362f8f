//! Object classification of segmented clusters: extremely randomized trees ([`trees`], the
//! default), the RBF SVM on Thoduka et al.'s features ([`svm`]) and the CPH k-nearest-neighbour
//! matcher ([`knn`]), all stored in one versioned model file format ([`model`]) with their
//! calibration ([`calibrate`]); the classification cloud of a cluster ([`cloud`]); datasets in
//! the `DIR/<Label>/*.pcd` layout ([`dataset`]); training with placement-grouped
//! cross-validation ([`train`]); evaluation ([`evaluate`], [`metrics`]).
//!
//! The daemon uses [`Classifier`]: `load` a model, `predict` a cluster, [`decide`] (or
//! [`decide_open`], with the unknown-object hypothesis of [`novelty`]) with the configured
//! threshold.

pub mod augment;
pub mod calibrate;
pub mod cloud;
pub mod cv;
pub mod dataset;
pub mod evaluate;
pub mod knn;
pub mod metrics;
pub mod model;
pub mod novelty;
pub mod placement;
#[cfg(feature = "plot")]
pub mod plot;
pub mod recipe;
pub mod svm;
pub mod train;
pub mod trees;

pub use model::{Model, ModelError, ModelKind};

use crate::features::{cph, Prepared};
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
    /// The unknown-object hypothesis (models with a novelty part).
    pub novelty: Option<novelty::Assessment>,
    /// False when the cluster's features were not finite: the probabilities are then uniform
    /// and carry no evidence (the daemon does not fuse such a pass).
    pub finite: bool,
}

impl Prediction {
    /// A prediction of the probabilities `p` (finite, no novelty, no yaw).
    pub fn of(p: Vec<f32>) -> Prediction {
        let best = knn::argmax(&p);
        Prediction {
            probabilities: p,
            best,
            yaw: None,
            novelty: None,
            finite: true,
        }
    }

    /// The probability of the best class.
    pub fn confidence(&self) -> f32 {
        self.probabilities.get(self.best).copied().unwrap_or(0.0)
    }

    /// What one pass contributes to a track: the classes' probabilities with the unknown
    /// hypothesis appended when the model has one (K + 1 values), else the K probabilities.
    pub fn hypotheses(&self) -> Vec<f32> {
        match &self.novelty {
            Some(n) => n.hypotheses.clone(),
            None => self.probabilities.clone(),
        }
    }
}

/// What is published for a cluster or a track.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Decision {
    /// One of the model's classes.
    Class(usize),
    /// Not sure yet: no hypothesis reaches the threshold.
    Unclassified,
    /// None of the objects the model knows (its unknown hypothesis reaches the threshold).
    Unknown,
}

/// The top class if its probability reaches `threshold`, else `None` ("unclassified": a wrong
/// pick costs more than no pick).
pub fn decide(p: &Prediction, threshold: f32) -> Option<usize> {
    (p.confidence() >= threshold && !p.probabilities.is_empty()).then_some(p.best)
}

/// The decision over the classes and, when the model has one, the unknown hypothesis: the
/// most probable hypothesis if it reaches `threshold`, else unclassified.
pub fn decide_open(p: &Prediction, threshold: f32) -> Decision {
    let h = p.hypotheses();
    if h.is_empty() || !p.finite {
        return Decision::Unclassified;
    }
    let b = knn::argmax(&h);
    if h[b] < threshold {
        Decision::Unclassified
    } else if b < p.probabilities.len() {
        Decision::Class(b)
    } else {
        Decision::Unknown
    }
}

/// The `n` most probable hypotheses of one pass (`hypotheses()`: the classes, then "unknown"
/// when the model has the unknown-object hypothesis), best first, named by `classes` (and
/// "unknown"): what an unclassified object was torn between.
pub fn top_classes(classes: &[String], hypotheses: &[f32], n: usize) -> Vec<(String, f32)> {
    let mut v: Vec<(usize, f32)> = hypotheses.iter().copied().enumerate().collect();
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    v.into_iter()
        .take(n)
        .map(|(k, p)| {
            let name = classes
                .get(k)
                .cloned()
                .unwrap_or_else(|| "unknown".to_string());
            (name, p)
        })
        .collect()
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
    /// [`cloud::from_view`] cloud at this leaf. None for models of version 1.
    pub fn leaf(&self) -> Option<f32> {
        self.model.leaf
    }

    pub fn model(&self) -> &Model {
        &self.model
    }

    /// True when the model has the unknown-object hypothesis ([`novelty`]).
    pub fn has_novelty(&self) -> bool {
        self.model.novelty.is_some()
    }

    /// Hypotheses a track fuses: the classes, and "unknown" (last) with a novelty part.
    pub fn num_hypotheses(&self) -> usize {
        self.model.classes.len() + self.has_novelty() as usize
    }

    /// What the model does in an open world, one line each (for the log and `status`).
    pub fn describe_open_world(&self) -> Vec<String> {
        let mut v = Vec::new();
        match &self.model.novelty {
            Some(n) => v.push(format!(
                "unknown-object hypothesis: known objects at new placements called unknown at about {:.1} % (calibrated on {} held-out training clouds)",
                100.0 * n.rate,
                n.calibration.len()
            )),
            None => v.push(
                "no unknown-object hypothesis (model without a novelty part): every object is named or unclassified, never \"unknown\"".into(),
            ),
        }
        v
    }

    pub fn classes(&self) -> &[String] {
        &self.model.classes
    }

    /// Classifies one cluster: `points` in metres (camera or robot frame), `colors` RGB (one per
    /// point; missing colours count as black), `up` the support-plane normal in the cloud's
    /// frame when known (CPH models need a vertical axis; without one they use
    /// [`cph::fallback_up`]). An empty cluster gives uniform probabilities. The points should be
    /// the cluster's classification cloud at [`Classifier::leaf`] ([`cloud::from_view`]): what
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
                finite: true,
                ..Prediction::of(vec![1.0 / n as f32; n])
            };
        }
        // One principal frame for the classifier's features and the novelty description.
        let prep = match &self.model.kind {
            ModelKind::Cph(_) => None,
            _ => Some(Prepared::new(points, colors)),
        };
        // The feature vector and its set, when the model computed one (the novelty
        // description reuses its families).
        let mut feats: Option<(&crate::features::FeatureSet, Vec<f32>)> = None;
        let (probabilities, yaw, finite) = match &self.model.kind {
            ModelKind::Svm(s) => {
                let f = s.features.compute_prepared(prep.as_ref().unwrap());
                let r = (self.svm_probabilities(s, &f), None, all_finite(&f));
                feats = Some((&s.features, f));
                r
            }
            ModelKind::Trees(t) => {
                let f = t.features.compute_prepared(prep.as_ref().unwrap());
                let p = match &self.forest {
                    Some(fast) => fast.probabilities(&f),
                    None => t.probabilities(&f),
                };
                let ok = all_finite(&f);
                feats = Some((&t.features, f));
                (p, None, ok)
            }
            ModelKind::Cph(k) => {
                let (p, yaw) = cph_probabilities(k, points, up);
                (p, Some(yaw), true)
            }
            ModelKind::Ensemble(e) => {
                let f = e.svm.features.compute_prepared(prep.as_ref().unwrap());
                let ps = self.svm_probabilities(&e.svm, &f);
                let (pc, yaw) = cph_probabilities(&e.cph, points, up);
                let w = e.svm_weight as f32;
                let p = ps
                    .iter()
                    .zip(&pc)
                    .map(|(a, b)| w * a + (1.0 - w) * b)
                    .collect();
                let ok = all_finite(&f);
                feats = Some((&e.svm.features, f));
                (p, Some(yaw), ok)
            }
        };
        if !finite || !all_finite(&probabilities) {
            // A non-finite feature carries no evidence: uniform, and marked so.
            return Prediction {
                finite: false,
                ..Prediction::of(vec![1.0 / n as f32; n])
            };
        }
        let probabilities = match &self.model.calibration {
            Some(c) => c.apply(&probabilities),
            None => probabilities,
        };
        let best = knn::argmax(&probabilities);
        let mut finite = true;
        let novelty = match (&self.model.novelty, &prep) {
            (Some(nv), Some(prep)) => {
                let z = novelty::describe_with(prep, feats.as_ref().map(|(s, f)| (*s, &f[..])));
                let a = nv.assess(&probabilities, &z);
                finite = a.is_some();
                a
            }
            _ => None,
        };
        Prediction {
            probabilities,
            best,
            yaw,
            novelty,
            finite,
        }
    }

    fn svm_probabilities(&self, s: &svm::SvmModel, f: &[f32]) -> Vec<f32> {
        match &self.fast {
            Some(fast) => svm::normalise(&fast.platt(&s.standardise(f)), s.params.power),
            None => s.probabilities(f),
        }
    }
}

fn all_finite(v: &[f32]) -> bool {
    v.iter().all(|x| x.is_finite())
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
