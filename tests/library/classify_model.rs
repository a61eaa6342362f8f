//! Model files: round trip, corruption, wrong version; training on small hand-made datasets.

use std::path::PathBuf;
use xtiond::classify::dataset::{Dataset, Sample};
use xtiond::classify::train::{self, Kind, Selection, TrainConfig};
use xtiond::classify::{decide, Classifier, Model, ModelError};
use xtiond::features::FeatureSet;

/// Tiny deterministic generator (no dependency on rand's stream stability).
struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> f32 {
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        ((self.0 >> 40) as f32) / (1u64 << 24) as f32
    }
}

/// Class 0: cylinders (r 1.5 cm, 8 cm); 1: flat boxes 6 x 4 x 1 cm; 2: red cubes 3 cm.
fn object(class: usize, rng: &mut Lcg) -> (Vec<[f32; 3]>, Vec<[u8; 3]>) {
    let s = 1.0 + 0.05 * (rng.next() - 0.5);
    let mut p = Vec::new();
    match class {
        0 => {
            for i in 0..20 {
                for j in 0..24 {
                    let a = std::f32::consts::TAU * j as f32 / 24.0;
                    p.push([
                        0.004 * i as f32 * s,
                        0.015 * s * a.cos(),
                        0.015 * s * a.sin(),
                    ]);
                }
            }
        }
        1 => {
            for i in 0..24 {
                for j in 0..16 {
                    p.push([0.0025 * i as f32 * s, 0.0025 * j as f32 * s, 0.0]);
                    if j % 4 == 0 {
                        p.push([0.0025 * i as f32 * s, 0.0025 * j as f32 * s, 0.01 * s]);
                    }
                }
            }
        }
        _ => {
            for i in 0..12 {
                for j in 0..12 {
                    for k in [0, 11] {
                        p.push([
                            0.0025 * i as f32 * s,
                            0.0025 * j as f32 * s,
                            0.0025 * k as f32 * s,
                        ]);
                    }
                }
            }
        }
    }
    // Jitter and a random yaw; placed on a table in a robot frame.
    let yaw = rng.next() * std::f32::consts::TAU;
    let (sy, cy) = yaw.sin_cos();
    let pts = p
        .into_iter()
        .map(|q| {
            let q = [q[0] + 0.0005 * rng.next(), q[1] + 0.0005 * rng.next(), q[2]];
            [
                0.7 + cy * q[0] - sy * q[1],
                0.1 + sy * q[0] + cy * q[1],
                0.06 + q[2],
            ]
        })
        .collect::<Vec<_>>();
    let col = match class {
        0 => [150, 150, 150],
        1 => [40, 40, 40],
        _ => [200, 20, 20],
    };
    let n = pts.len();
    (pts, vec![col; n])
}

fn synthetic(per_class: usize, seed: u64) -> Dataset {
    let mut rng = Lcg(seed);
    let mut samples = Vec::new();
    for c in 0..3 {
        for i in 0..per_class {
            let (points, colors) = object(c, &mut rng);
            samples.push(Sample {
                label: c,
                path: PathBuf::from(format!("{c}/{i}.pcd")),
                points,
                colors,
                up: [0.0, 0.0, 1.0],
                source: 0,
            });
        }
    }
    Dataset {
        root: PathBuf::from("synthetic"),
        classes: vec!["Cylinder".into(), "Plate".into(), "RedCube".into()],
        samples,
        hash: format!("synthetic-{seed}"),
        sources: Vec::new(),
    }
}

fn small_cfg(kind: Kind) -> TrainConfig {
    let mut c = TrainConfig::paper(FeatureSet::parse("A,C,D,E").unwrap());
    c.kind = kind;
    c.folds = 3;
    c.c_grid = vec![1.0, 10.0];
    c.eps_grid = vec![1.0];
    c.power_grid = vec![1.0, 2.0];
    c.k_grid = vec![1, 3];
    c.selection = Selection::Decision;
    c
}

fn tmp(name: &str) -> (tempfile::TempDir, PathBuf) {
    let d = tempfile::tempdir().unwrap();
    let p = d.path().join(name);
    (d, p)
}

/// Each sample of `test` through the model trained (`direct`) and the one read back from its
/// file (`loaded`), which must predict identically; `judge` checks the prediction and says
/// whether it is right. How many were.
fn agree_and_count(
    direct: &Classifier,
    loaded: &Classifier,
    test: &Dataset,
    mut judge: impl FnMut(&Sample, &xtiond::classify::Prediction) -> bool,
) -> usize {
    let mut right = 0;
    for s in &test.samples {
        let a = direct.predict(&s.points, &s.colors, Some(s.up));
        let b = loaded.predict(&s.points, &s.colors, Some(s.up));
        assert_eq!(a, b, "saved and loaded models must predict identically");
        if judge(s, &a) {
            right += 1;
        }
    }
    right
}

#[test]
fn svm_trains_separates_and_round_trips() {
    let ds = synthetic(8, 7);
    let (model, cv) = train::train(&ds, &small_cfg(Kind::Svm), &mut |_, _| {}).unwrap();
    assert_eq!(cv.len(), 4, "2 C × 1 width × 2 powers");
    let (_d, path) = tmp("svm.model.json");
    model.save(&path).unwrap();
    let loaded = Classifier::load(&path).unwrap();
    assert_eq!(loaded.model(), &model);
    assert_eq!(loaded.classes(), &ds.classes[..]);
    let direct = Classifier::from_model(model).unwrap();
    let right = agree_and_count(&direct, &loaded, &synthetic(4, 99), |s, a| {
        let sum: f32 = a.probabilities.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4);
        decide(a, 0.5) == Some(s.label)
    });
    assert!(right >= 11, "only {right}/12 synthetic objects classified");
    // Provenance is recorded.
    let m = loaded.model();
    assert_eq!(m.training.data_hash, "synthetic-7");
    assert_eq!(m.training.n_samples, 24);
    assert!(m.training.config.contains_key("selected"));
}

#[test]
fn cph_knn_round_trips_and_gives_yaw() {
    let ds = synthetic(6, 3);
    let (model, _) = train::train(&ds, &small_cfg(Kind::Cph), &mut |_, _| {}).unwrap();
    let (_d, path) = tmp("cph.model.json");
    model.save(&path).unwrap();
    let loaded = Classifier::load(&path).unwrap();
    let direct = Classifier::from_model(model).unwrap();
    let right = agree_and_count(&direct, &loaded, &synthetic(3, 1234), |s, a| {
        assert!(a
            .yaw
            .is_some_and(|y| y.is_finite() && y.abs() <= std::f32::consts::PI + 1e-4));
        a.best == s.label
    });
    assert!(right >= 8, "only {right}/9 right");
}

fn saved_model() -> (tempfile::TempDir, PathBuf, String) {
    let ds = synthetic(4, 5);
    let mut cfg = small_cfg(Kind::Svm);
    cfg.folds = 2;
    cfg.c_grid = vec![10.0];
    cfg.power_grid = vec![1.0];
    let (model, _) = train::train(&ds, &cfg, &mut |_, _| {}).unwrap();
    let (d, path) = tmp("m.model.json");
    model.save(&path).unwrap();
    let text = std::fs::read_to_string(&path).unwrap();
    (d, path, text)
}

#[test]
fn corrupt_files_are_clear_errors() {
    let (_d, path, text) = saved_model();
    // Truncated.
    std::fs::write(&path, &text[..text.len() / 2]).unwrap();
    let e = Classifier::load(&path).unwrap_err();
    assert!(matches!(e, ModelError::NotJson { .. }), "{e}");
    assert!(e.to_string().contains("not valid JSON"));
    // A changed number that still parses: the checksum catches it.
    let i = text.find("\"rho\":").expect("rho in the model") + 6;
    let mut edited = text.clone();
    let digit = edited[i..].find(|c: char| c.is_ascii_digit()).unwrap() + i;
    let old = edited.as_bytes()[digit];
    let new = if old == b'9' { '1' } else { (old + 1) as char };
    edited.replace_range(digit..digit + 1, &new.to_string());
    std::fs::write(&path, &edited).unwrap();
    let e = Classifier::load(&path).unwrap_err();
    assert!(matches!(e, ModelError::Checksum { .. }), "{e}");
    // Missing file.
    let e = Classifier::load(&path.with_extension("nope")).unwrap_err();
    assert!(matches!(e, ModelError::Io { .. }), "{e}");
    // Not a model at all.
    std::fs::write(&path, "{\"hello\": 1}").unwrap();
    assert!(matches!(
        Classifier::load(&path).unwrap_err(),
        ModelError::WrongFormat { .. }
    ));
    // Structurally wrong body.
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let mut v2 = v.clone();
    v2["model"]["classes"] = serde_json::json!(5);
    std::fs::write(&path, v2.to_string()).unwrap();
    assert!(matches!(
        Classifier::load(&path).unwrap_err(),
        ModelError::Corrupt { .. }
    ));
}

#[test]
fn wrong_version_is_reported_as_such() {
    let (_d, path, text) = saved_model();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["version"] = serde_json::json!(99);
    std::fs::write(&path, v.to_string()).unwrap();
    let e = Classifier::load(&path).unwrap_err();
    assert!(
        matches!(e, ModelError::WrongVersion { found: 99, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("version 99"));
    // And the untouched text loads.
    std::fs::write(&path, &text).unwrap();
    assert!(Model::load(&path).is_ok());
}

#[test]
fn empty_and_nan_clusters_do_not_panic() {
    let (_d, path, _) = saved_model();
    let c = Classifier::load(&path).unwrap();
    let p = c.predict(&[], &[], None);
    assert_eq!(p.probabilities.len(), 3);
    assert_eq!(decide(&p, 0.5), None, "uniform over 3 classes is below 0.5");
    let pts = vec![[f32::NAN, 0.0, 0.0], [0.7, 0.1, 0.06], [0.71, 0.1, 0.06]];
    let p = c.predict(&pts, &[[1, 2, 3]], Some([0.0, 0.0, 1.0]));
    assert!(p.probabilities.iter().all(|v| v.is_finite()));
}

#[test]
fn training_rejects_bad_configurations() {
    let ds = synthetic(2, 1);
    let mut cfg = small_cfg(Kind::Svm);
    assert!(matches!(
        train::train(&ds, &cfg, &mut |_, _| {}),
        Err(train::TrainError::TooFewSamples { .. })
    ));
    cfg.folds = 2;
    cfg.c_grid = vec![];
    assert!(matches!(
        train::train(&ds, &cfg, &mut |_, _| {}),
        Err(train::TrainError::Config(_))
    ));
    cfg.c_grid = vec![-1.0];
    assert!(train::train(&ds, &cfg, &mut |_, _| {}).is_err());
}

#[test]
fn fast_svm_path_matches_linfa() {
    let ds = synthetic(6, 11);
    let (model, _) = train::train(&ds, &small_cfg(Kind::Svm), &mut |_, _| {}).unwrap();
    let xtiond::classify::ModelKind::Svm(svm) = &model.kind else {
        panic!("svm expected")
    };
    let fast = xtiond::classify::svm::FastSvm::new(svm).expect("RBF model unpacks");
    for s in synthetic(3, 77).samples {
        let f = svm.features.compute(&s.points, &s.colors);
        let a = svm.platt(&f);
        let b = fast.platt(&svm.standardise(&f));
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-5, "linfa {x} vs fast {y}");
        }
    }
}

/// Moves sample `i` of the synthetic set to one of `k` placements (centroid offsets 10 cm apart)
/// in runs of consecutive files, as the atwork training split is recorded.
fn placed(per_class: usize, runs: usize) -> Dataset {
    let mut ds = synthetic(per_class, 11);
    for s in ds.samples.iter_mut() {
        let i: usize = s
            .path
            .file_stem()
            .unwrap()
            .to_string_lossy()
            .parse()
            .unwrap();
        let run = i * runs / per_class;
        // Centroid of every cloud of a run at the same spot (within a few mm).
        let n = s.points.len() as f32;
        let mut c = [0.0f32; 3];
        for p in &s.points {
            for k in 0..3 {
                c[k] += p[k] / n;
            }
        }
        let to = [0.7 + 0.002 * (i % 2) as f32, 0.1 + 0.1 * run as f32, 0.06];
        for p in s.points.iter_mut() {
            for k in 0..3 {
                p[k] += to[k] - c[k];
            }
        }
    }
    ds
}

#[test]
fn placement_groups_and_grouped_folds_keep_placements_together() {
    let ds = placed(9, 3);
    let g = train::placement_groups(&ds);
    let y: Vec<usize> = ds.samples.iter().map(|s| s.label).collect();
    // 3 classes × 3 runs of 3 consecutive files.
    let mut ids = g.clone();
    ids.dedup();
    assert_eq!(ids.len(), 9, "groups {g:?}");
    for w in ds.samples.windows(2).zip(g.windows(2)) {
        let ((a, b), (ga, gb)) = ((&w.0[0], &w.0[1]), (w.1[0], w.1[1]));
        if a.label != b.label {
            assert_ne!(ga, gb, "a group never spans two classes");
        }
    }
    let f = train::grouped_folds(&y, &g, 3, 3, 5);
    for i in 0..g.len() {
        for j in 0..g.len() {
            if g[i] == g[j] {
                assert_eq!(f[i], f[j], "group {} split across folds", g[i]);
            }
        }
    }
    // Every fold holds out one placement of every class.
    for fold in 0..3 {
        for c in 0..3 {
            let n = (0..y.len()).filter(|&i| y[i] == c && f[i] == fold).count();
            assert_eq!(n, 3, "fold {fold} class {c}: {f:?}");
        }
    }
    // Grouped CV trains and the model records it.
    let mut cfg = small_cfg(Kind::Svm);
    cfg.grouped = true;
    let (model, _) = train::train(&ds, &cfg, &mut |_, _| {}).unwrap();
    assert_eq!(
        model.training.config.get("grouped_cv").map(String::as_str),
        Some("placement")
    );
}

#[test]
fn ensemble_pools_svm_and_cph_round_trips_and_gives_yaw() {
    let ds = synthetic(6, 5);
    let mut cfg = small_cfg(Kind::Ensemble);
    cfg.weight_grid = vec![1.0, 0.6, 0.0];
    let (model, cv) = train::train(&ds, &cfg, &mut |_, _| {}).unwrap();
    assert_eq!(cv.len(), 2 * 2 * 2 * 3, "2 C × 2 powers × 2 k × 3 weights");
    let xtiond::classify::ModelKind::Ensemble(e) = &model.kind else {
        panic!("not an ensemble: {:?}", model.kind);
    };
    let w = e.svm_weight as f32;
    let svm = Classifier::from_model(Model {
        kind: xtiond::classify::ModelKind::Svm(e.svm.clone()),
        ..model.clone()
    })
    .unwrap();
    let cph = Classifier::from_model(Model {
        kind: xtiond::classify::ModelKind::Cph(e.cph.clone()),
        ..model.clone()
    })
    .unwrap();
    let (_d, path) = tmp("ensemble.model.json");
    model.save(&path).unwrap();
    let loaded = Classifier::load(&path).unwrap();
    assert_eq!(loaded.model(), &model);
    let test = synthetic(3, 77);
    let mut right = 0;
    for s in &test.samples {
        let p = loaded.predict(&s.points, &s.colors, Some(s.up));
        let a = svm.predict(&s.points, &s.colors, Some(s.up));
        let b = cph.predict(&s.points, &s.colors, Some(s.up));
        // The pooled probabilities are exactly w·SVM + (1 − w)·CPH; the yaw is the CPH's.
        for ((x, y), z) in p
            .probabilities
            .iter()
            .zip(&a.probabilities)
            .zip(&b.probabilities)
        {
            assert!((x - (w * y + (1.0 - w) * z)).abs() < 1e-6);
        }
        assert_eq!(p.yaw, b.yaw);
        assert!(p.yaw.is_some());
        right += usize::from(p.best == s.label);
    }
    assert!(right >= 8, "only {right}/9");
    // Out-of-range weights are a configuration error; a tampered weight fails validation.
    cfg.weight_grid = vec![1.5];
    assert!(matches!(
        train::train(&ds, &cfg, &mut |_, _| {}),
        Err(train::TrainError::Config(_))
    ));
    let mut bad = model.clone();
    if let xtiond::classify::ModelKind::Ensemble(e) = &mut bad.kind {
        e.svm_weight = -0.5;
    }
    assert!(Classifier::from_model(bad).is_err());
}

#[test]
fn trees_train_calibrate_round_trip_and_refuse_broken_forests() {
    use xtiond::classify::ModelKind;
    let ds = placed(6, 3);
    let mut cfg = small_cfg(Kind::Trees);
    cfg.trees = 30;
    cfg.min_leaf_grid = vec![1, 2];
    cfg.grouped = true;
    cfg.selection = Selection::Robot;
    let (model, cv) = train::train(&ds, &cfg, &mut |_, _| {}).unwrap();
    assert_eq!(cv.len(), 2, "1 max_features × 2 min_leaf");
    assert!(cv.iter().all(|r| r.calibration.is_some()));
    let cal = model.calibration.clone().expect("calibrated");
    assert_eq!(cal.folds, "placement");
    assert_eq!(cal.n, ds.samples.len());
    assert!(cal.threshold >= 0.5 && cal.temperature > 0.0);
    assert!(matches!(model.kind, ModelKind::Trees(_)));
    // Same seed, same model.
    let (again, _) = train::train(&ds, &cfg, &mut |_, _| {}).unwrap();
    assert_eq!(again, model);
    let (_d, path) = tmp("trees.model.json");
    model.save(&path).unwrap();
    let loaded = Classifier::load(&path).unwrap();
    assert_eq!(loaded.model(), &model);
    assert_eq!(loaded.threshold(), Some(cal.threshold));
    let direct = Classifier::from_model(model.clone()).unwrap();
    let test = synthetic(4, 77);
    let mut right = 0;
    for s in &test.samples {
        let a = direct.predict(&s.points, &s.colors, Some(s.up));
        assert_eq!(a, loaded.predict(&s.points, &s.colors, Some(s.up)));
        assert!((a.probabilities.iter().sum::<f32>() - 1.0).abs() < 1e-4);
        right += (a.best == s.label) as usize;
    }
    assert!(right >= 11, "only {right}/12 right");
    // A forest whose child index points outside the tree is refused, naming file and reason.
    let text = std::fs::read_to_string(&path).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["model"]["kind"]["Trees"]["trees"][0]["right"][0] = serde_json::json!(100000);
    let body = serde_json::to_string(&v["model"]).unwrap();
    let model2: Model = serde_json::from_str(&body).unwrap();
    // Re-seal with a valid checksum so only the consistency check can catch it.
    let sealed = seal(&model2);
    std::fs::write(&path, sealed).unwrap();
    let e = Classifier::load(&path).unwrap_err();
    let msg = e.to_string();
    assert!(matches!(e, ModelError::Corrupt { .. }), "{e}");
    assert!(
        msg.contains("trees.model.json") && msg.contains("tree 0"),
        "{msg}"
    );
    // A calibration with a threshold outside (0, 1] is refused too.
    let mut bad = model.clone();
    bad.calibration.as_mut().unwrap().threshold = 1.5;
    std::fs::write(&path, seal(&bad)).unwrap();
    let e = Classifier::load(&path).unwrap_err().to_string();
    assert!(e.contains("threshold"), "{e}");
}

/// A model file with a valid checksum for `m` (bypassing `Model::save`'s checks).
fn seal(m: &Model) -> String {
    use sha2::Digest;
    let body = serde_json::to_string(m).unwrap();
    let hash: String = sha2::Sha256::digest(body.as_bytes())
        .iter()
        .map(|b| format!("{b:02x}"))
        .collect();
    format!(
        "{{\"format\":\"xtiond-classifier\",\"version\":2,\"sha256\":\"{hash}\",\"model\":{body}}}"
    )
}

#[test]
fn version_1_files_still_load_without_leaf_or_calibration() {
    let ds = synthetic(4, 5);
    let mut cfg = small_cfg(Kind::Svm);
    cfg.folds = 2;
    cfg.c_grid = vec![10.0];
    cfg.power_grid = vec![1.0];
    cfg.calibrate = false;
    let (model, _) = train::train(&ds, &cfg, &mut |_, _| {}).unwrap();
    assert!(model.calibration.is_none());
    let (_d, path) = tmp("v1.model.json");
    let v1 = seal(&model).replace("\"version\":2", "\"version\":1");
    std::fs::write(&path, v1).unwrap();
    let c = Classifier::load(&path).unwrap();
    assert_eq!(c.leaf(), None);
    assert_eq!(c.threshold(), None);
}
