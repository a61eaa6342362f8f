//! Training: cross-validation of the configuration's grid on the training data only
//! ([`super::cv`], on placement-grouped folds, [`super::placement`]), then the selected
//! configuration trained on all of it (with its augmented rows, [`super::augment`]) and
//! calibrated on its out-of-fold scores.

use super::augment::stacked_training_rows;
use super::calibrate::Calibration;
use super::dataset::Dataset;
use super::knn::KnnModel;
use super::model::{EnsembleModel, Model, ModelKind, TrainingInfo};
use super::novelty::{self, Novelty};
use super::svm::{SvmModel, SvmParams};
use super::trees::{TreeParams, TreesModel};
use crate::features::Prepared;
use std::collections::BTreeMap;

pub use super::augment::{
    cph_descriptors, perturb_colours, perturb_geometry, svm_features, svm_features_perturbed,
    svm_rows,
};
pub use super::cv::{best, cross_validate, cv_knn, cv_metrics_at, cv_platt, cv_trees, CvResult};
pub use super::placement::{folds, grouped_folds, placement_groups, PLACEMENT_GAP};
pub use super::recipe::{Kind, Selection, TrainConfig, TrainError};

/// Notes in the model's configuration how its training rows were augmented: the number of
/// perturbed copies, and how strongly they were perturbed when there are any.
fn record_augmentation(config: &mut BTreeMap<String, String>, cfg: &TrainConfig) {
    config.insert("colour_augment".into(), cfg.augment.to_string());
    if cfg.augment > 0 {
        config.insert("augment_colour".into(), cfg.augment_colour.to_string());
        config.insert("augment_geometry".into(), cfg.augment_geometry.to_string());
    }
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
        config.insert("geometry_shift_cv".into(), cfg.geometry_shift.to_string());
        record_augmentation(config, cfg);
        let (x, yy) = stacked_training_rows(ds, cfg);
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
        record_augmentation(config, cfg);
        config.insert(
            "tree_grid".into(),
            serde_json::to_string(&serde_json::json!({
                "trees": cfg.trees, "max_features": cfg.max_features_grid,
                "min_leaf": cfg.min_leaf_grid
            }))
            .unwrap_or_default(),
        );
        let (x, yy) = stacked_training_rows(ds, cfg);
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
    let novelty = match cfg.novelty_rate {
        Some(rate) => {
            let t = calibration.as_ref().map_or(cfg.threshold, |c| c.threshold);
            match fit_novelty(ds, rate, t) {
                Ok((nv, _)) => {
                    config.insert("novelty_rate".into(), rate.to_string());
                    Some(nv)
                }
                Err(e) => {
                    tracing::warn!("no unknown-object hypothesis: {e}");
                    config.insert("novelty".into(), format!("none: {e}"));
                    None
                }
            }
        }
        None => None,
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
            sources: ds.sources.clone(),
        },
        leaf,
        calibration,
        novelty,
    };
    Ok((model, results))
}

/// The unknown-object hypothesis of a dataset's clean clouds (see [`Novelty::fit`]), with each
/// cloud's held-out score.
pub fn fit_novelty(
    ds: &Dataset,
    rate: f64,
    threshold: f32,
) -> Result<(Novelty, Vec<Option<f32>>), String> {
    let rows = novelty_rows(ds);
    let labels: Vec<usize> = ds.samples.iter().map(|s| s.label).collect();
    let site = ds.has_site().then(|| ds.site_mask());
    Novelty::fit(
        &rows,
        &labels,
        &placement_groups(ds),
        site.as_deref(),
        ds.classes.len(),
        rate,
        threshold,
    )
}

/// The novelty description of every cloud of a dataset.
pub fn novelty_rows(ds: &Dataset) -> Vec<[f32; novelty::DIMS]> {
    ds.samples
        .iter()
        .map(|s| novelty::describe(&Prepared::new(&s.points, &s.colors)))
        .collect()
}

/// Out-of-fold `(true class, hypotheses)` per score, each one's placement group and the
/// sample it is of.
pub type HeldOut = (Vec<(usize, Vec<f32>)>, Vec<usize>, Vec<usize>);

/// What each training cloud would give a track at a new placement: its out-of-fold
/// probabilities from the selected configuration's cross-validation (all repeats, calibrated
/// like the model) with the unknown hypothesis from its held-out novelty score when the model
/// has one. One `(true class, hypotheses)` per out-of-fold score, `repeat × sample` order (the
/// site's clouds only when the dataset has a site), each one's placement group (unique per
/// repeat) and sample index. None when `results` do not hold the model's selected
/// configuration.
pub fn held_out_hypotheses(ds: &Dataset, model: &Model, results: &[CvResult]) -> Option<HeldOut> {
    let selected = model.training.config.get("selected")?;
    let r = results.iter().find(|r| &r.label == selected)?;
    let n = ds.samples.len();
    if n == 0 || r.oof.len() % n != 0 {
        return None;
    }
    let groups = placement_groups(ds);
    let span = groups.iter().max().map_or(1, |g| g + 1);
    let (rows, held) = match &model.novelty {
        Some(nv) => {
            let t = model.calibration.as_ref().map_or(0.5, |c| c.threshold);
            let (_, held) = fit_novelty(ds, nv.rate, t).ok()?;
            (novelty_rows(ds), held)
        }
        None => (Vec::new(), Vec::new()),
    };
    let mut out = Vec::with_capacity(r.oof.len());
    let mut gs = Vec::with_capacity(r.oof.len());
    let mut of = Vec::with_capacity(r.oof.len());
    let keep = super::cv::judged(ds, r.oof.len());
    for (k, p) in r.oof.iter().enumerate() {
        if !keep[k] {
            continue;
        }
        let i = k % n;
        let y = ds.samples[i].label;
        let p = match &model.calibration {
            Some(c) => c.apply(p),
            None => p.clone(),
        };
        let h = match &model.novelty {
            Some(nv) => nv.held_out_hypotheses(&p, &rows[i], y, held[i]),
            None => p,
        };
        out.push((y, h));
        gs.push(groups[i] + (k / n) * span);
        of.push(i);
    }
    Some((out, gs, of))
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
