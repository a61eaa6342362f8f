//! Training with model selection by stratified k-fold cross-validation on the training data
//! only. Features are computed once per cloud; the grid then only refits the SVMs.

use super::calibrate::{self, Calibration};
use super::dataset::Dataset;
use super::knn::{argmax, KnnModel};
use super::metrics::Metrics;
use super::model::{EnsembleModel, Model, ModelKind, TrainingInfo};
use super::svm::{normalise, SvmModel, SvmParams, SvmTrainError};
use super::trees::{TreeParams, TreeTrainError, TreesModel};
use super::Prediction;
use crate::features::cph::{self, CphParams};
use crate::features::FeatureSet;
use crate::geometry::vec3;
use rand::seq::SliceRandom;
use rand::SeedableRng;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;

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
    /// held-out cloud's colours are perturbed with this strength (see [`perturb_colours`]), so
    /// the selection prefers features that survive it.
    pub colour_shift: f32,
    /// Number of colour-perturbed copies of each training cloud added to the training rows
    /// (in every CV fold and in the final model); 0 = none.
    pub augment: usize,
    /// Simulated segmentation/session change of the geometry (0 = off): held-out clouds (and
    /// augmented copies) lose a random fraction up to this of their points and up to half of
    /// it from one side (see [`perturb_geometry`]).
    pub geometry_shift: f32,
    /// Group-aware folds: clouds of one placement (see [`placement_groups`]) are held out
    /// together, so near-duplicate consecutive frames of one placement cannot sit on both sides
    /// of a fold (plain stratified folds leak them and make CV optimistic).
    pub grouped: bool,
    /// Colour-perturbation strength of the augmented training copies ([`perturb_colours`]).
    pub augment_colour: f32,
    /// Geometry-perturbation strength of the augmented training copies ([`perturb_geometry`]).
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

/// The CV result of out-of-fold probabilities `oof` (raw) under `cfg`'s selection.
fn cv_result(
    ds: &Dataset,
    y: &[usize],
    cfg: &TrainConfig,
    label: String,
    params: BTreeMap<String, f64>,
    oof: Vec<Vec<f32>>,
) -> CvResult {
    if cfg.selection == Selection::Robot {
        let scores: Vec<(usize, Vec<f32>)> = y.iter().copied().zip(oof.iter().cloned()).collect();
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
    let res: Vec<(usize, Prediction)> = y
        .iter()
        .zip(&oof)
        .map(|(&t, p)| (t, pred(p.clone())))
        .collect();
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

/// Centroid distance (m) between consecutive files of a class above which a new placement
/// starts.
pub const PLACEMENT_GAP: f32 = 0.015;

/// Placement groups: within each class, in file order, consecutive clouds whose centroids lie
/// within [`PLACEMENT_GAP`] of each other are frames of one placement of the object (the atwork
/// training split is 2-4 such runs of near-identical frames per class, except the profiles).
/// Returns a group id per sample (ids unique across classes).
pub fn placement_groups(ds: &Dataset) -> Vec<usize> {
    let mut out = vec![0usize; ds.samples.len()];
    let mut next = 0usize;
    let mut prev: Option<(usize, [f32; 3])> = None;
    for (i, s) in ds.samples.iter().enumerate() {
        let n = s.points.len().max(1) as f32;
        let mut c = [0.0f32; 3];
        for p in &s.points {
            c = vec3::add(c, [p[0] / n, p[1] / n, p[2] / n]);
        }
        let same =
            prev.is_some_and(|(l, q)| l == s.label && vec3::dist2(c, q).sqrt() <= PLACEMENT_GAP);
        if !same && prev.is_some() {
            next += 1;
        }
        out[i] = next;
        prev = Some((s.label, c));
    }
    out
}

/// Group-aware stratified folds: within each class the groups are shuffled (deterministic in
/// `seed`) and dealt to folds, the next group always to the fold holding the fewest samples of
/// that class; a class's rotation starts at a class-dependent fold so folds stay balanced.
pub fn grouped_folds(
    labels: &[usize],
    groups: &[usize],
    n_classes: usize,
    k: usize,
    seed: u64,
) -> Vec<usize> {
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut f = vec![0usize; labels.len()];
    for c in 0..n_classes {
        let mut ids: Vec<usize> = (0..labels.len())
            .filter(|&i| labels[i] == c)
            .map(|i| groups[i])
            .collect();
        ids.dedup();
        ids.sort_unstable();
        ids.dedup();
        ids.shuffle(&mut rng);
        let mut load = vec![0usize; k];
        for (r, g) in ids.into_iter().enumerate() {
            let members: Vec<usize> = (0..labels.len())
                .filter(|&i| labels[i] == c && groups[i] == g)
                .collect();
            // Fewest samples first; ties broken by a class-dependent rotation.
            let target = (0..k)
                .min_by_key(|&j| (load[j], (j + k - (r + c) % k) % k))
                .unwrap_or(0);
            load[target] += members.len();
            for i in members {
                f[i] = target;
            }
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

/// A session-like colour change: per cloud a brightness gain in [1 - s, 1 + s], a saturation
/// gain in [1 - s, 1 + s] (each pixel's distance from its own grey level scaled) and per-channel
/// gains in [1 - s/4, 1 + s/4]; deterministic in `seed`.
pub fn perturb_colours(colors: &[[u8; 3]], seed: u64, s: f32) -> Vec<[u8; 3]> {
    use rand::Rng;
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed);
    let mut u = |w: f32| 1.0 + w * (2.0 * rng.gen::<f32>() - 1.0);
    let gain = u(s);
    let sat = u(s);
    let ch = [u(s / 4.0), u(s / 4.0), u(s / 4.0)];
    colors
        .iter()
        .map(|c| {
            let f = [c[0] as f32, c[1] as f32, c[2] as f32];
            let grey = (f[0] + f[1] + f[2]) / 3.0;
            let mut o = [0u8; 3];
            for k in 0..3 {
                let v = (grey + (f[k] - grey) * sat) * gain * ch[k];
                o[k] = v.round().clamp(0.0, 255.0) as u8;
            }
            o
        })
        .collect()
}

/// A segmentation-like change of a cloud: a cut of up to `g / 2` of the points from one side
/// (along a random direction), then a random subset losing up to `g` of the rest; at least 8
/// points are kept. Deterministic in `seed`.
pub fn perturb_geometry(
    points: &[[f32; 3]],
    colors: &[[u8; 3]],
    seed: u64,
    g: f32,
) -> (Vec<[f32; 3]>, Vec<[u8; 3]>) {
    use rand::Rng;
    let n = points.len();
    if g <= 0.0 || n <= 8 {
        return (points.to_vec(), colors.to_vec());
    }
    let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(seed ^ 0x0005_EED0_F6E0);
    // Random direction.
    let d = loop {
        let v = [
            2.0 * rng.gen::<f32>() - 1.0,
            2.0 * rng.gen::<f32>() - 1.0,
            2.0 * rng.gen::<f32>() - 1.0,
        ];
        let l = vec3::norm(v);
        if l > 0.1 && l <= 1.0 {
            break [v[0] / l, v[1] / l, v[2] / l];
        }
    };
    let cut = rng.gen::<f32>() * g * 0.5;
    let keep_frac = 1.0 - rng.gen::<f32>() * g;
    let mut proj: Vec<(f32, usize)> = points
        .iter()
        .enumerate()
        .map(|(i, p)| (vec3::dot(*p, d), i))
        .collect();
    proj.sort_by(|a, b| a.0.total_cmp(&b.0));
    let start = ((n as f32 * cut) as usize).min(n - 8);
    let mut pts = Vec::with_capacity(n);
    let mut cols = Vec::with_capacity(n);
    for &(_, i) in &proj[start..] {
        if rng.gen::<f32>() < keep_frac {
            pts.push(points[i]);
            cols.push(colors.get(i).copied().unwrap_or([0, 0, 0]));
        }
    }
    if pts.len() < 8 {
        pts = proj[start..start + 8]
            .iter()
            .map(|&(_, i)| points[i])
            .collect();
        cols = proj[start..start + 8]
            .iter()
            .map(|&(_, i)| colors.get(i).copied().unwrap_or([0, 0, 0]))
            .collect();
    }
    (pts, cols)
}

/// Feature rows of every sample with perturbed colours (strength `s`) and geometry (`g`);
/// `variant` selects the perturbation.
pub fn svm_features_perturbed(
    ds: &Dataset,
    set: &FeatureSet,
    s: f32,
    g: f32,
    seed: u64,
    variant: u64,
) -> Vec<Vec<f32>> {
    ds.samples
        .iter()
        .enumerate()
        .map(|(i, smp)| {
            let seed = seed
                .wrapping_mul(0x9E37_79B9_7F4A_7C15)
                .wrapping_add(variant.wrapping_mul(1_000_003))
                .wrapping_add(i as u64);
            let (p, c) = perturb_geometry(&smp.points, &smp.colors, seed, g);
            set.compute(&p, &perturb_colours(&c, seed, s))
        })
        .collect()
}

/// CPH descriptors (canonical) of every sample.
pub fn cph_descriptors(ds: &Dataset, p: CphParams) -> Vec<Vec<f32>> {
    ds.samples
        .iter()
        .map(|s| cph::compute(&s.points, s.up, p).values)
        .collect()
}

/// Metrics of a CV result's out-of-fold scores at `threshold`, after its calibration when it has
/// one (so that CV can be read at 0.5 as well as at the calibrated threshold).
pub fn cv_metrics_at(ds: &Dataset, r: &CvResult, threshold: f32) -> Metrics {
    let n = ds.samples.len().max(1);
    let res: Vec<(usize, Prediction)> = r
        .oof
        .iter()
        .enumerate()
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

/// Out-of-fold forest probabilities (rows as in [`cv_platt`]).
#[allow(clippy::too_many_arguments)]
pub fn cv_trees(
    set: &FeatureSet,
    train_rows: &[Vec<Vec<f32>>],
    test_rows: &[Vec<f32>],
    y: &[usize],
    nc: usize,
    params: TreeParams,
    fold: &[usize],
    k: usize,
) -> Result<Vec<Vec<f32>>, TrainError> {
    out_of_fold(train_rows, test_rows, y, fold, k, |xt, yt| {
        let m = TreesModel::train(set.clone(), xt, yt, nc, params)?;
        let fast = super::trees::FastForest::new(&m);
        Ok(move |x: &[f32]| fast.probabilities(x))
    })
}

/// Out-of-fold scores: for each of the `k` folds, `fit` trains on every variant of the other
/// folds' samples and returns the scorer applied to the fold's held-out rows.
fn out_of_fold<S: Fn(&[f32]) -> Vec<f32>>(
    train_rows: &[Vec<Vec<f32>>],
    test_rows: &[Vec<f32>],
    y: &[usize],
    fold: &[usize],
    k: usize,
    mut fit: impl FnMut(&[Vec<f32>], &[usize]) -> Result<S, TrainError>,
) -> Result<Vec<Vec<f32>>, TrainError> {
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
    let best = argmax(&p);
    Prediction {
        probabilities: p,
        best,
        yaw: None,
    }
}

/// Out-of-fold raw Platt vectors of an SVM configuration.
/// `train_rows[v][i]`: variant v (0 = clean, then colour-augmented copies) of sample i;
/// `test_rows[i]`: what sample i looks like when held out.
#[allow(clippy::too_many_arguments)]
pub fn cv_platt(
    set: &FeatureSet,
    train_rows: &[Vec<Vec<f32>>],
    test_rows: &[Vec<f32>],
    y: &[usize],
    nc: usize,
    params: SvmParams,
    fold: &[usize],
    k: usize,
) -> Result<Vec<Vec<f32>>, TrainError> {
    out_of_fold(train_rows, test_rows, y, fold, k, |xt, yt| {
        let m = SvmModel::train(set.clone(), xt, yt, nc, params)?;
        Ok(move |x: &[f32]| m.platt(x))
    })
}

/// Training variants (clean + `augment` colour-perturbed copies) and held-out rows.
pub fn svm_rows(ds: &Dataset, cfg: &TrainConfig) -> (Vec<Vec<Vec<f32>>>, Vec<Vec<f32>>) {
    let clean = svm_features(ds, &cfg.features);
    let mut variants = vec![clean.clone()];
    for v in 0..cfg.augment {
        variants.push(svm_features_perturbed(
            ds,
            &cfg.features,
            cfg.augment_colour,
            cfg.augment_geometry,
            cfg.seed,
            v as u64 + 1,
        ));
    }
    let test = if cfg.colour_shift > 0.0 || cfg.geometry_shift > 0.0 {
        svm_features_perturbed(
            ds,
            &cfg.features,
            cfg.colour_shift,
            cfg.geometry_shift,
            cfg.seed,
            1_000,
        )
    } else {
        clean
    };
    (variants, test)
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
    match cfg.kind {
        Kind::Svm | Kind::Ensemble => {
            let (variants, test) = svm_rows(ds, cfg);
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
                    let platt = cv_platt(
                        &cfg.features,
                        &variants,
                        &test,
                        &y,
                        nc,
                        params,
                        &fold,
                        cfg.folds,
                    )?;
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
            let (variants, test) = svm_rows(ds, cfg);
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
                    let oof = cv_trees(
                        &cfg.features,
                        &variants,
                        &test,
                        &y,
                        nc,
                        tp,
                        &fold,
                        cfg.folds,
                    )?;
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
    if cfg.grouped {
        config.insert("grouped_cv".into(), "placement".into());
    }
    config.insert("selected".into(), chosen.label.clone());
    config.insert(
        "grid".into(),
        serde_json::to_string(&serde_json::json!({
            "c": cfg.c_grid, "eps_per_feature": cfg.eps_grid,
            "power": cfg.power_grid, "k": cfg.k_grid
        }))
        .unwrap_or_default(),
    );
    if cfg.kind == Kind::Ensemble {
        config.insert(
            "svm_weight_grid".into(),
            serde_json::to_string(&cfg.weight_grid).unwrap_or_default(),
        );
    }
    let train_svm = |config: &mut BTreeMap<String, String>| -> Result<SvmModel, TrainError> {
        config.insert("features".into(), cfg.features.to_string());
        config.insert("colour_shift_cv".into(), cfg.colour_shift.to_string());
        config.insert("colour_augment".into(), cfg.augment.to_string());
        config.insert("geometry_shift_cv".into(), cfg.geometry_shift.to_string());
        if cfg.augment > 0 {
            config.insert("augment_colour".into(), cfg.augment_colour.to_string());
            config.insert("augment_geometry".into(), cfg.augment_geometry.to_string());
        }
        let (variants, _) = svm_rows(ds, cfg);
        let mut x = Vec::new();
        let mut yy = Vec::new();
        for v in variants {
            x.extend(v);
            yy.extend_from_slice(&y);
        }
        let params = SvmParams {
            c: chosen.params["c"],
            eps: chosen.params["eps"],
            power: chosen.params["power"],
        };
        Ok(SvmModel::train(cfg.features.clone(), &x, &yy, nc, params)?)
    };
    let train_cph = |config: &mut BTreeMap<String, String>| -> KnnModel {
        config.insert("cph".into(), format!("{}x{}", cfg.cph.slices, cfg.cph.bins));
        let d = cph_descriptors(ds, cfg.cph);
        KnnModel::train(cfg.cph, chosen.params["k"] as usize, &d, &y, nc)
    };
    let train_trees = |config: &mut BTreeMap<String, String>| -> Result<TreesModel, TrainError> {
        config.insert("features".into(), cfg.features.to_string());
        config.insert("colour_augment".into(), cfg.augment.to_string());
        if cfg.augment > 0 {
            config.insert("augment_colour".into(), cfg.augment_colour.to_string());
            config.insert("augment_geometry".into(), cfg.augment_geometry.to_string());
        }
        config.insert(
            "tree_grid".into(),
            serde_json::to_string(&serde_json::json!({
                "trees": cfg.trees, "max_features": cfg.max_features_grid,
                "min_leaf": cfg.min_leaf_grid
            }))
            .unwrap_or_default(),
        );
        let (variants, _) = svm_rows(ds, cfg);
        let mut x = Vec::new();
        let mut yy = Vec::new();
        for v in variants {
            x.extend(v);
            yy.extend_from_slice(&y);
        }
        let tp = TreeParams {
            trees: cfg.trees,
            max_features: chosen.params["max_features"] as usize,
            min_leaf: chosen.params["min_leaf"] as usize,
            seed: cfg.seed,
        };
        Ok(TreesModel::train(cfg.features.clone(), &x, &yy, nc, tp)?)
    };
    let kind = match cfg.kind {
        Kind::Trees => ModelKind::Trees(train_trees(&mut config)?),
        Kind::Ensemble => {
            let svm = train_svm(&mut config)?;
            let cph = train_cph(&mut config);
            ModelKind::Ensemble(EnsembleModel {
                svm,
                cph,
                svm_weight: chosen.params["svm_weight"],
            })
        }
        Kind::Svm => ModelKind::Svm(train_svm(&mut config)?),
        Kind::Cph => ModelKind::Cph(train_cph(&mut config)),
    };
    let calibration = if cfg.calibrate {
        let cal = calibration_for(ds, cfg, &chosen, progress)?;
        config.insert("target_fpr".into(), cfg.target_fpr.to_string());
        Some(cal)
    } else {
        None
    };
    let leaf = super::dataset::lattice_leaf(ds);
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
        leaf,
        calibration,
    };
    Ok((model, results))
}

/// The calibration of the selected configuration: from its own out-of-fold scores when the
/// selection already used placement-grouped folds and the robot rule, else from a
/// placement-grouped cross-validation of that one configuration (e.g. the paper-faithful
/// model, selected on random folds).
fn calibration_for(
    ds: &Dataset,
    cfg: &TrainConfig,
    chosen: &CvResult,
    progress: &mut dyn FnMut(usize, usize),
) -> Result<Calibration, TrainError> {
    // Placement-grouped folds need two placements of every class (one to hold out).
    let groups = placement_groups(ds);
    let grouped = (0..ds.classes.len()).all(|c| {
        let mut g: Vec<usize> = (0..ds.samples.len())
            .filter(|&i| ds.samples[i].label == c)
            .map(|i| groups[i])
            .collect();
        g.sort_unstable();
        g.dedup();
        g.len() >= 2
    });
    let folds = if grouped { "placement" } else { "random" };
    if cfg.grouped == grouped {
        if let Some(c) = &chosen.calibration {
            return Ok(Calibration {
                folds: folds.into(),
                ..c.clone()
            });
        }
    }
    let p = &chosen.params;
    let mut one = cfg.clone();
    one.grouped = grouped;
    one.selection = Selection::Robot;
    match cfg.kind {
        Kind::Svm | Kind::Ensemble => {
            one.c_grid = vec![p["c"]];
            one.eps_grid = vec![p["eps_per_feature"]];
            one.power_grid = vec![p["power"]];
            if cfg.kind == Kind::Ensemble {
                one.k_grid = vec![p["k"] as usize];
                one.weight_grid = vec![p["svm_weight"]];
            }
        }
        Kind::Cph => one.k_grid = vec![p["k"] as usize],
        Kind::Trees => {
            one.max_features_grid = vec![p["max_features"] as usize];
            one.min_leaf_grid = vec![p["min_leaf"] as usize];
        }
    }
    let r = cross_validate(ds, &one, progress)?;
    r.into_iter()
        .next()
        .and_then(|r| r.calibration)
        .map(|c| Calibration {
            folds: folds.into(),
            ..c
        })
        .ok_or_else(|| TrainError::Config("no calibration result".into()))
}
