//! Cross-validation of a training configuration's grid: out-of-fold probabilities of every
//! grid point on (placement-grouped) folds, repeated with different fold assignments, scored
//! by the configuration's selection rule.

use super::augment::{cph_descriptors, svm_rows};
use super::calibrate::{self, Calibration};
use super::dataset::Dataset;
use super::knn::KnnModel;
use super::metrics::Metrics;
use super::placement::{folds, grouped_folds, placement_groups};
use super::recipe::{Kind, Selection, TrainConfig, TrainError};
use super::svm::{normalise, SvmModel, SvmParams};
use super::trees::{TreeParams, TreesModel};
use super::Prediction;
use crate::features::cph::CphParams;
use crate::features::FeatureSet;
use serde::Serialize;
use std::collections::BTreeMap;

/// Cross-validation result of one configuration.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct CvResult {
    pub label: String,
    pub params: BTreeMap<String, f64>,
    /// At the configuration's own calibrated threshold under [`Selection::Robot`], else at the
    /// configured threshold.
    pub metrics: Metrics,
    pub score: f64,
    /// The calibration fitted on these out-of-fold scores ([`Selection::Robot`] only).
    pub calibration: Option<Calibration>,
    /// Out-of-fold raw probabilities, one per sample.
    #[serde(skip)]
    pub oof: Vec<Vec<f32>>,
}

/// Which out-of-fold scores judge a configuration and fit its calibration: those of the site's
/// clouds when the dataset has a site (that is where the daemon runs), else all. `n_scores` is
/// a multiple of the sample count (one block per CV repeat).
pub fn judged(ds: &Dataset, n_scores: usize) -> Vec<bool> {
    let n = ds.samples.len().max(1);
    if !ds.has_site() {
        return vec![true; n_scores];
    }
    let site = ds.site_mask();
    (0..n_scores).map(|k| site[k % n]).collect()
}

/// The CV result of out-of-fold probabilities `oof` (raw) under `cfg`'s selection, judged on
/// the scores [`judged`] picks.
fn cv_result(
    ds: &Dataset,
    y: &[usize],
    cfg: &TrainConfig,
    label: String,
    params: BTreeMap<String, f64>,
    oof: Vec<Vec<f32>>,
) -> CvResult {
    let keep = judged(ds, oof.len());
    let picked = || {
        y.iter()
            .zip(&oof)
            .zip(&keep)
            .filter(|(_, &k)| k)
            .map(|((&t, p), _)| (t, p.clone()))
    };
    if cfg.selection == Selection::Robot {
        let scores: Vec<(usize, Vec<f32>)> = picked().collect();
        let cal = calibrate::fit(&scores, cfg.target_fpr);
        let res: Vec<(usize, Prediction)> = scores
            .iter()
            .map(|(t, p)| (*t, pred(cal.apply(p))))
            .collect();
        let metrics = Metrics::compute(&ds.classes, &res, cal.threshold);
        // Ties (e.g. several configurations that decide nothing within the target) go to the
        // higher top-class accuracy: the 1e-6 weight cannot outweigh one sample of TPR.
        let score =
            if cal.target_met { cal.tpr } else { -cal.fpr } + 1e-6 * metrics.accuracy_no_reject;
        return CvResult {
            label,
            params,
            metrics,
            score,
            calibration: Some(cal),
            oof,
        };
    }
    let res: Vec<(usize, Prediction)> = picked().map(|(t, p)| (t, pred(p))).collect();
    let metrics = Metrics::compute(&ds.classes, &res, cfg.threshold);
    CvResult {
        label,
        params,
        score: score(&metrics, cfg.selection),
        metrics,
        calibration: None,
        oof,
    }
}

/// Metrics of a CV result's out-of-fold scores at `threshold`, after its calibration when it has
/// one (so that CV can be read at 0.5 as well as at the calibrated threshold).
pub fn cv_metrics_at(ds: &Dataset, r: &CvResult, threshold: f32) -> Metrics {
    let n = ds.samples.len().max(1);
    let keep = judged(ds, r.oof.len());
    let res: Vec<(usize, Prediction)> = r
        .oof
        .iter()
        .enumerate()
        .filter(|(i, _)| keep[*i])
        .map(|(i, p)| {
            let p = match &r.calibration {
                Some(c) => c.apply(p),
                None => p.clone(),
            };
            (ds.samples[i % n].label, pred(p))
        })
        .collect();
    Metrics::compute(&ds.classes, &res, threshold)
}

fn score(m: &Metrics, sel: Selection) -> f64 {
    match sel {
        Selection::Accuracy => m.accuracy_no_reject,
        Selection::Decision | Selection::Robot => m.tpr - 2.0 * m.fpr,
    }
}

/// What the SVM and the forest cross-validations share: the rows to train on and to score, their
/// labels, the number of classes and the folds.
pub struct FoldRows<'a> {
    pub set: &'a FeatureSet,
    /// `train_rows[v][i]`: variant v (0 = clean, then colour-augmented copies) of sample i.
    pub train_rows: &'a [Vec<Vec<f32>>],
    /// `test_rows[i]`: what sample i looks like when held out.
    pub test_rows: &'a [Vec<f32>],
    pub y: &'a [usize],
    pub nc: usize,
    /// `fold[i]`: the fold sample i is held out in, below `k`.
    pub fold: &'a [usize],
    pub k: usize,
}

/// Out-of-fold forest probabilities.
pub fn cv_trees(rows: &FoldRows, params: TreeParams) -> Result<Vec<Vec<f32>>, TrainError> {
    out_of_fold(rows, |xt, yt| {
        let m = TreesModel::train(rows.set.clone(), xt, yt, rows.nc, params)?;
        let fast = super::trees::FastForest::new(&m);
        Ok(move |x: &[f32]| fast.probabilities(x))
    })
}

/// Out-of-fold scores: for each of the `k` folds, `fit` trains on every variant of the other
/// folds' samples and returns the scorer applied to the fold's held-out rows.
fn out_of_fold<S: Fn(&[f32]) -> Vec<f32>>(
    rows: &FoldRows,
    mut fit: impl FnMut(&[Vec<f32>], &[usize]) -> Result<S, TrainError>,
) -> Result<Vec<Vec<f32>>, TrainError> {
    let FoldRows {
        train_rows,
        test_rows,
        y,
        fold,
        k,
        ..
    } = *rows;
    let n = test_rows.len();
    let mut out = vec![Vec::new(); n];
    for f in 0..k {
        let tr: Vec<usize> = (0..n).filter(|&i| fold[i] != f).collect();
        let mut xt: Vec<Vec<f32>> = Vec::new();
        let mut yt: Vec<usize> = Vec::new();
        for v in train_rows {
            for &i in &tr {
                xt.push(v[i].clone());
                yt.push(y[i]);
            }
        }
        let score = fit(&xt, &yt)?;
        for i in (0..n).filter(|&i| fold[i] == f) {
            out[i] = score(&test_rows[i]);
        }
    }
    Ok(out)
}

fn pred(p: Vec<f32>) -> Prediction {
    Prediction::of(p)
}

/// Out-of-fold raw Platt vectors of an SVM configuration.
pub fn cv_platt(rows: &FoldRows, params: SvmParams) -> Result<Vec<Vec<f32>>, TrainError> {
    out_of_fold(rows, |xt, yt| {
        let m = SvmModel::train(rows.set.clone(), xt, yt, rows.nc, params)?;
        Ok(move |x: &[f32]| m.platt(x))
    })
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
        Kind::Trees => {
            cfg.max_features_grid.is_empty() || cfg.min_leaf_grid.is_empty() || cfg.trees == 0
        }
        Kind::Ensemble => {
            cfg.c_grid.is_empty()
                || cfg.eps_grid.is_empty()
                || cfg.power_grid.is_empty()
                || cfg.k_grid.is_empty()
                || cfg.weight_grid.is_empty()
        }
    };
    if cfg.weight_grid.iter().any(|w| !(0.0..=1.0).contains(w)) {
        return Err(TrainError::Config(format!(
            "ensemble weights {:?} outside [0, 1]",
            cfg.weight_grid
        )));
    }
    if empty {
        return Err(TrainError::Config("empty hyper-parameter grid".into()));
    }
    if !(cfg.target_fpr >= 0.0 && cfg.target_fpr < 1.0) {
        return Err(TrainError::Config(format!(
            "target FPR {} outside [0, 1)",
            cfg.target_fpr
        )));
    }
    if cfg.min_leaf_grid.contains(&0) {
        return Err(TrainError::Config("min leaf 0 (must be at least 1)".into()));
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
    let repeats = cfg.cv_repeats.max(1);
    let mut merged: Vec<RawCv> = Vec::new();
    let mut yy: Vec<usize> = Vec::new();
    for r in 0..repeats {
        let seed = cfg.seed.wrapping_add(r as u64 * 1_000_003);
        let fold = if cfg.grouped {
            grouped_folds(&y, &placement_groups(ds), nc, cfg.folds, seed)
        } else {
            folds(&y, nc, cfg.folds, seed)
        };
        let mut one = cfg.clone();
        one.seed = seed;
        let raw = cv_once(ds, &one, &fold, progress)?;
        if merged.is_empty() {
            merged = raw;
        } else {
            for (m, (_, _, oof)) in merged.iter_mut().zip(raw) {
                m.2.extend(oof);
            }
        }
        yy.extend_from_slice(&y);
    }
    Ok(merged
        .into_iter()
        .map(|(label, params, oof)| cv_result(ds, &yy, cfg, label, params, oof))
        .collect())
}

/// (label, parameters, out-of-fold probabilities) of each grid point.
type RawCv = (String, BTreeMap<String, f64>, Vec<Vec<f32>>);

/// One cross-validation over `fold` (seeded by `cfg.seed`).
fn cv_once(
    ds: &Dataset,
    cfg: &TrainConfig,
    fold: &[usize],
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Vec<RawCv>, TrainError> {
    let nc = ds.classes.len();
    let y: Vec<usize> = ds.samples.iter().map(|s| s.label).collect();
    let fold = fold.to_vec();
    let mut results: Vec<RawCv> = Vec::new();
    // The feature rows of the SVM and the forest (k-NN alone reads CPH descriptors instead).
    let (variants, test) = match cfg.kind {
        Kind::Cph => (Vec::new(), Vec::new()),
        Kind::Svm | Kind::Ensemble | Kind::Trees => svm_rows(ds, cfg),
    };
    let rows = FoldRows {
        set: &cfg.features,
        train_rows: &variants,
        test_rows: &test,
        y: &y,
        nc,
        fold: &fold,
        k: cfg.folds,
    };
    match cfg.kind {
        Kind::Svm | Kind::Ensemble => {
            // Out-of-fold k-NN probabilities per k (ensemble only), on the same folds.
            let knn: Vec<(usize, Vec<Vec<f32>>)> = if cfg.kind == Kind::Ensemble {
                let dsc = cph_descriptors(ds, cfg.cph);
                cfg.k_grid
                    .iter()
                    .map(|&k| (k, cv_knn(cfg.cph, k, &dsc, &y, nc, &fold, cfg.folds)))
                    .collect()
            } else {
                Vec::new()
            };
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
                    let platt = cv_platt(&rows, params)?;
                    for &power in &cfg.power_grid {
                        let svm_p: Vec<Vec<f32>> =
                            platt.iter().map(|p| normalise(p, power)).collect();
                        let mut params = BTreeMap::new();
                        params.insert("c".into(), c);
                        params.insert("eps".into(), m * d);
                        params.insert("eps_per_feature".into(), m);
                        params.insert("power".into(), power);
                        let label = format!("C={c} eps={:.1} (={m}×d) power={power}", m * d);
                        if cfg.kind == Kind::Svm {
                            results.push((label, params, svm_p));
                            continue;
                        }
                        for (k, kp) in &knn {
                            for &w in &cfg.weight_grid {
                                let wf = w as f32;
                                let oof: Vec<Vec<f32>> = svm_p
                                    .iter()
                                    .zip(kp)
                                    .map(|(a, b)| {
                                        a.iter()
                                            .zip(b)
                                            .map(|(x, z)| wf * x + (1.0 - wf) * z)
                                            .collect()
                                    })
                                    .collect();
                                let mut params = params.clone();
                                params.insert("k".into(), *k as f64);
                                params.insert("svm_weight".into(), w);
                                let label = format!("{label} k={k} svm_weight={w}");
                                results.push((label, params, oof));
                            }
                        }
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
                let mut params = BTreeMap::new();
                params.insert("k".into(), k as f64);
                results.push((format!("k={k}"), params, probs));
                progress(i + 1, total);
            }
        }
        Kind::Trees => {
            let total = cfg.max_features_grid.len() * cfg.min_leaf_grid.len();
            let mut done = 0;
            for &mf in &cfg.max_features_grid {
                for &ml in &cfg.min_leaf_grid {
                    let tp = TreeParams {
                        trees: cfg.trees,
                        max_features: mf,
                        min_leaf: ml,
                        seed: cfg.seed,
                    };
                    let oof = cv_trees(&rows, tp)?;
                    let mut params = BTreeMap::new();
                    params.insert("max_features".into(), mf as f64);
                    params.insert("min_leaf".into(), ml as f64);
                    params.insert("trees".into(), cfg.trees as f64);
                    let mfs = tp.features_per_split(cfg.features.len());
                    let label = format!("trees={} max_features={mfs} min_leaf={ml}", cfg.trees);
                    results.push((label, params, oof));
                    done += 1;
                    progress(done, total);
                }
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
