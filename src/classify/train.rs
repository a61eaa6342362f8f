//! Training with model selection by stratified k-fold cross-validation on the training data
//! only. Features are computed once per cloud; the grid then only refits the SVMs.

use super::dataset::Dataset;
use super::knn::{argmax, KnnModel};
use super::metrics::Metrics;
use super::model::{Model, ModelKind, TrainingInfo};
use super::svm::{normalise, SvmModel, SvmParams, SvmTrainError};
use super::Prediction;
use crate::features::cph::{self, CphParams};
use crate::features::FeatureSet;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

/// Which classifier to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Kind {
    Svm,
    Cph,
}

/// What cross-validation maximises.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum Selection {
    /// Accuracy of the top class without rejection (the usual grid search; paper-faithful).
    Accuracy,
    /// TPR − 2 × FPR at the decision threshold (a wrong pick costs more than no pick).
    Decision,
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
    pub cph: CphParams,
    pub selection: Selection,
    pub threshold: f32,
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
            cph: CphParams::default(),
            selection: Selection::Accuracy,
            threshold: 0.5,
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
}

/// Cross-validation result of one configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvResult {
    pub label: String,
    pub params: BTreeMap<String, f64>,
    pub metrics: Metrics,
    pub score: f64,
}

/// Stratified fold assignment (deterministic in `seed`).
pub fn folds(labels: &[usize], n_classes: usize, k: usize, seed: u64) -> Vec<usize> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut f = vec![0usize; labels.len()];
    for (offset, c) in (0..n_classes).enumerate() {
        let mut idx: Vec<usize> = (0..labels.len()).filter(|&i| labels[i] == c).collect();
        idx.shuffle(&mut rng);
        for (r, i) in idx.into_iter().enumerate() {
            f[i] = (r + offset) % k;
        }
    }
    f
}

/// Feature rows of every sample.
pub fn svm_features(ds: &Dataset, set: &FeatureSet) -> Vec<Vec<f32>> {
    ds.samples
        .iter()
        .map(|s| set.compute(&s.points, &s.colors))
        .collect()
}

/// CPH descriptors (canonical) of every sample.
pub fn cph_descriptors(ds: &Dataset, p: CphParams) -> Vec<Vec<f32>> {
    ds.samples
        .iter()
        .map(|s| cph::compute(&s.points, s.up, p).values)
        .collect()
}

fn score(m: &Metrics, sel: Selection) -> f64 {
    match sel {
        Selection::Accuracy => m.accuracy_no_reject,
        Selection::Decision => m.tpr - 2.0 * m.fpr,
    }
}

fn pred(p: Vec<f32>) -> Prediction {
    let best = argmax(&p);
    Prediction {
        probabilities: p,
        best,
        yaw: None,
    }
}

/// Out-of-fold raw Platt vectors of an SVM configuration.
pub fn cv_platt(
    set: &FeatureSet,
    x: &[Vec<f32>],
    y: &[usize],
    nc: usize,
    params: SvmParams,
    fold: &[usize],
    k: usize,
) -> Result<Vec<Vec<f32>>, TrainError> {
    let mut out = vec![Vec::new(); x.len()];
    for f in 0..k {
        let tr: Vec<usize> = (0..x.len()).filter(|&i| fold[i] != f).collect();
        let xt: Vec<Vec<f32>> = tr.iter().map(|&i| x[i].clone()).collect();
        let yt: Vec<usize> = tr.iter().map(|&i| y[i]).collect();
        let m = SvmModel::train(set.clone(), &xt, &yt, nc, params)?;
        for i in (0..x.len()).filter(|&i| fold[i] == f) {
            out[i] = m.platt(&x[i]);
        }
    }
    Ok(out)
}

/// Out-of-fold k-NN probabilities.
pub fn cv_knn(
    p: CphParams,
    kn: usize,
    d: &[Vec<f32>],
    y: &[usize],
    nc: usize,
    fold: &[usize],
    k: usize,
) -> Vec<Vec<f32>> {
    let mut out = vec![Vec::new(); d.len()];
    for f in 0..k {
        let tr: Vec<usize> = (0..d.len()).filter(|&i| fold[i] != f).collect();
        let dt: Vec<Vec<f32>> = tr.iter().map(|&i| d[i].clone()).collect();
        let yt: Vec<usize> = tr.iter().map(|&i| y[i]).collect();
        let m = KnnModel::train(p, kn, &dt, &yt, nc);
        for i in (0..d.len()).filter(|&i| fold[i] == f) {
            out[i] = m.query(&d[i]).probabilities;
        }
    }
    out
}

fn check(ds: &Dataset, cfg: &TrainConfig) -> Result<(), TrainError> {
    if cfg.folds < 2 {
        return Err(TrainError::Config(format!("folds {} < 2", cfg.folds)));
    }
    if !(cfg.threshold > 0.0 && cfg.threshold <= 1.0) {
        return Err(TrainError::Config(format!(
            "threshold {} outside (0, 1]",
            cfg.threshold
        )));
    }
    cfg.cph
        .validate()
        .map_err(|e| TrainError::Config(e.to_string()))?;
    let empty = match cfg.kind {
        Kind::Svm => cfg.c_grid.is_empty() || cfg.eps_grid.is_empty() || cfg.power_grid.is_empty(),
        Kind::Cph => cfg.k_grid.is_empty(),
    };
    if empty {
        return Err(TrainError::Config("empty hyper-parameter grid".into()));
    }
    for (c, &n) in ds.classes.iter().zip(&ds.counts()) {
        if n < cfg.folds {
            return Err(TrainError::TooFewSamples {
                class: c.clone(),
                have: n,
                need: cfg.folds,
                folds: cfg.folds,
            });
        }
    }
    Ok(())
}

/// Runs the cross-validation grid. `progress(done, total)` is called after each configuration.
pub fn cross_validate(
    ds: &Dataset,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<CvResult>, TrainError> {
    check(ds, cfg)?;
    let nc = ds.classes.len();
    let y: Vec<usize> = ds.samples.iter().map(|s| s.label).collect();
    let fold = folds(&y, nc, cfg.folds, cfg.seed);
    let mut results = Vec::new();
    match cfg.kind {
        Kind::Svm => {
            let x = svm_features(ds, &cfg.features);
            let d = cfg.features.len() as f64;
            let total = cfg.c_grid.len() * cfg.eps_grid.len();
            let mut done = 0;
            for &c in &cfg.c_grid {
                for &m in &cfg.eps_grid {
                    let params = SvmParams {
                        c,
                        eps: m * d,
                        power: 1.0,
                    };
                    let platt = cv_platt(&cfg.features, &x, &y, nc, params, &fold, cfg.folds)?;
                    for &power in &cfg.power_grid {
                        let res: Vec<(usize, Prediction)> = platt
                            .iter()
                            .zip(&y)
                            .map(|(p, &t)| (t, pred(normalise(p, power))))
                            .collect();
                        let metrics = Metrics::compute(&ds.classes, &res, cfg.threshold);
                        let mut params = BTreeMap::new();
                        params.insert("c".into(), c);
                        params.insert("eps".into(), m * d);
                        params.insert("eps_per_feature".into(), m);
                        params.insert("power".into(), power);
                        results.push(CvResult {
                            label: format!("C={c} eps={:.1} (={m}×d) power={power}", m * d),
                            params,
                            score: score(&metrics, cfg.selection),
                            metrics,
                        });
                    }
                    done += 1;
                    progress(done, total);
                }
            }
        }
        Kind::Cph => {
            let dsc = cph_descriptors(ds, cfg.cph);
            let total = cfg.k_grid.len();
            for (i, &k) in cfg.k_grid.iter().enumerate() {
                let probs = cv_knn(cfg.cph, k, &dsc, &y, nc, &fold, cfg.folds);
                let res: Vec<(usize, Prediction)> = probs
                    .into_iter()
                    .zip(&y)
                    .map(|(p, &t)| (t, pred(p)))
                    .collect();
                let metrics = Metrics::compute(&ds.classes, &res, cfg.threshold);
                let mut params = BTreeMap::new();
                params.insert("k".into(), k as f64);
                results.push(CvResult {
                    label: format!("k={k}"),
                    params,
                    score: score(&metrics, cfg.selection),
                    metrics,
                });
                progress(i + 1, total);
            }
        }
    }
    Ok(results)
}

/// The best CV result (highest score; ties: first in grid order).
pub fn best(results: &[CvResult]) -> Option<&CvResult> {
    let mut b: Option<&CvResult> = None;
    for r in results {
        if b.is_none_or(|x| r.score > x.score + 1e-12) {
            b = Some(r);
        }
    }
    b
}

/// Cross-validates, then trains the selected configuration on all of `ds`.
pub fn train(
    ds: &Dataset,
    cfg: &TrainConfig,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<(Model, Vec<CvResult>), TrainError> {
    let results = cross_validate(ds, cfg, progress)?;
    let chosen = best(&results)
        .ok_or_else(|| TrainError::Config("no CV result".into()))?
        .clone();
    let nc = ds.classes.len();
    let y: Vec<usize> = ds.samples.iter().map(|s| s.label).collect();
    let mut config = BTreeMap::new();
    config.insert(
        "classifier".into(),
        format!("{:?}", cfg.kind).to_lowercase(),
    );
    config.insert("folds".into(), cfg.folds.to_string());
    config.insert("seed".into(), cfg.seed.to_string());
    config.insert("selection".into(), format!("{:?}", cfg.selection));
    config.insert("threshold".into(), cfg.threshold.to_string());
    config.insert("selected".into(), chosen.label.clone());
    config.insert(
        "grid".into(),
        serde_json::to_string(&serde_json::json!({
            "c": cfg.c_grid, "eps_per_feature": cfg.eps_grid,
            "power": cfg.power_grid, "k": cfg.k_grid
        }))
        .unwrap_or_default(),
    );
    let kind = match cfg.kind {
        Kind::Svm => {
            config.insert("features".into(), cfg.features.to_string());
            let x = svm_features(ds, &cfg.features);
            let params = SvmParams {
                c: chosen.params["c"],
                eps: chosen.params["eps"],
                power: chosen.params["power"],
            };
            ModelKind::Svm(SvmModel::train(cfg.features.clone(), &x, &y, nc, params)?)
        }
        Kind::Cph => {
            config.insert("cph".into(), format!("{}x{}", cfg.cph.slices, cfg.cph.bins));
            let d = cph_descriptors(ds, cfg.cph);
            ModelKind::Cph(KnnModel::train(
                cfg.cph,
                chosen.params["k"] as usize,
                &d,
                &y,
                nc,
            ))
        }
    };
    let mut cv = BTreeMap::new();
    cv.insert("tpr".into(), chosen.metrics.tpr);
    cv.insert("fpr".into(), chosen.metrics.fpr);
    cv.insert("unclassified".into(), chosen.metrics.unclassified);
    cv.insert(
        "accuracy_no_reject".into(),
        chosen.metrics.accuracy_no_reject,
    );
    cv.insert("min_class_tpr".into(), chosen.metrics.min_class_tpr());
    let per_class = ds
        .classes
        .iter()
        .cloned()
        .zip(ds.counts())
        .collect::<BTreeMap<_, _>>();
    let model = Model {
        classes: ds.classes.clone(),
        kind,
        training: TrainingInfo {
            config,
            data_hash: ds.hash.clone(),
            n_samples: ds.samples.len(),
            per_class,
            cv: Some(cv),
            xtiond_version: env!("CARGO_PKG_VERSION").to_string(),
        },
    };
    Ok((model, results))
}
