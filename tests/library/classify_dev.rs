//! The committed models on the real atwork data (skips without ../shared): accuracy floors on
//! `dev` for the default model and the paper-faithful one, provenance (the models were trained
//! on exactly `../shared/datasets/atwork/training`), and the `xtiond eval --json` shape.

use crate::common;
use common::fixture;
use common::OutputWithin;
use xtiond::classify::dataset::Dataset;
use xtiond::classify::evaluate::predict_dataset;
use xtiond::classify::metrics::Metrics;
use xtiond::classify::Classifier;

/// Metrics on dev at `threshold`, or at the model's calibrated threshold when None.
fn dev_metrics_at(model: &str, threshold: Option<f32>) -> Option<(Classifier, Metrics)> {
    let atwork = xtiond::formats::datasets::dataset("atwork")?;
    let clf = Classifier::load(&fixture(model)).expect("committed model loads");
    let ds = Dataset::load(&atwork.join("dev")).expect("dev loads");
    assert_eq!(ds.samples.len(), 300);
    let res = predict_dataset(&clf, &ds).unwrap();
    let t = threshold.or(clf.threshold()).unwrap_or(0.5);
    let m = Metrics::compute(clf.classes(), &res, t);
    Some((clf, m))
}

fn dev_metrics(model: &str) -> Option<(Classifier, Metrics)> {
    dev_metrics_at(model, Some(0.5))
}

#[test]
fn default_model_accuracy_floor_on_dev() {
    let Some((clf, m)) = dev_metrics_at("default.model.json", None) else {
        return;
    };
    eprintln!(
        "default (trees, calibrated threshold {:.2}) on dev: TPR {:.3} FPR {:.3} uncl {:.3} min-class {:.3}",
        m.threshold,
        m.tpr,
        m.fpr,
        m.unclassified,
        m.min_class_tpr()
    );
    // Floors a little below the measured values (docs/classification.md): a regression fails.
    assert!(m.tpr >= FLOOR_TPR, "TPR {} < {FLOOR_TPR}", m.tpr);
    assert!(m.fpr <= CEIL_FPR, "FPR {} > {CEIL_FPR}", m.fpr);
    assert!(
        m.unclassified <= CEIL_UNCL,
        "unclassified {}",
        m.unclassified
    );
    assert!(
        m.min_class_tpr() >= FLOOR_CLASS,
        "worst class {} < {FLOOR_CLASS}: {:?}",
        m.min_class_tpr(),
        m.per_class
    );
    assert_eq!(clf.classes().len(), 15);
    assert!(matches!(
        clf.model().kind,
        xtiond::classify::ModelKind::Trees(_)
    ));
    assert_eq!(
        clf.leaf(),
        Some(0.0025),
        "atwork clouds are a 2.5 mm lattice"
    );
}

// Measured (docs/classification.md, 2026-12-22): at the calibrated threshold 0.84, TPR 0.857,
// FPR 0.000, unclassified 0.143, worst class 0.35 (Bearing, 13 of 20 unclassified). These are
// regression floors, not the goals (which the default model does not reach on dev; see the
// docs).
const FLOOR_TPR: f64 = 0.84;
const CEIL_FPR: f64 = 0.01;
const CEIL_UNCL: f64 = 0.16;
const FLOOR_CLASS: f64 = 0.3;

#[test]
fn svm_option_floor_on_dev() {
    let Some((_, m)) = dev_metrics_at("svm.model.json", None) else {
        return;
    };
    eprintln!(
        "svm (calibrated threshold {:.2}) on dev: TPR {:.3} FPR {:.3} uncl {:.3}",
        m.threshold, m.tpr, m.fpr, m.unclassified
    );
    // Measured: TPR 0.833, FPR 0.033, unclassified 0.133 at 0.90.
    assert!(m.tpr >= 0.80 && m.fpr <= 0.05, "{m:?}");
}

const SPREAD_MAX: f32 = 0.06;

#[test]
fn paper_faithful_model_floor_on_dev() {
    let Some((_, m)) = dev_metrics("paper.model.json") else {
        return;
    };
    eprintln!(
        "paper-faithful on dev: TPR {:.3} FPR {:.3} uncl {:.3}",
        m.tpr, m.fpr, m.unclassified
    );
    // Measured (calibrated, at 0.5): TPR 0.900, FPR 0.090, unclassified 0.010, accuracy 0.907.
    assert!(m.tpr >= 0.86, "paper-faithful TPR {}", m.tpr);
    assert!(m.accuracy_no_reject >= 0.87);
}

#[test]
fn committed_models_were_trained_on_the_shared_training_split() {
    let Some(atwork) = xtiond::formats::datasets::dataset("atwork") else {
        return;
    };
    let tr = Dataset::load(&atwork.join("training")).unwrap();
    assert_eq!(tr.classes.len(), 15);
    assert!(tr.counts().iter().all(|&n| n == 20));
    // Profiles' training clouds are in the camera frame: they share the table normal fitted
    // through their centroids (the camera looks down at the table at an angle: -y is up in the
    // camera frame, tilted towards the camera), everything else is +z.
    let cam_up = tr
        .samples
        .iter()
        .find(|s| tr.classes[s.label].ends_with("Profile"))
        .unwrap()
        .up;
    assert!(cam_up[1] < -0.8 && cam_up[2] < -0.2, "{cam_up:?}");
    let mut heights = Vec::new();
    for s in &tr.samples {
        let name = &tr.classes[s.label];
        if name.ends_with("Profile") {
            assert_eq!(s.up, cam_up, "{name}");
            let n = s.points.len() as f32;
            let c = s.points.iter().fold([0.0f32; 3], |a, p| {
                [a[0] + p[0] / n, a[1] + p[1] / n, a[2] + p[2] / n]
            });
            heights.push(c[0] * cam_up[0] + c[1] * cam_up[1] + c[2] * cam_up[2]);
        } else {
            assert_eq!(s.up, [0.0, 0.0, 1.0], "{name}");
        }
    }
    // The fitted normal is the table's: all 80 profile centroids (spread over ~40 cm of table)
    // lie within 6 cm of one plane perpendicular to it (measured 5.2 cm: profiles 2 and 4 cm
    // tall, depth noise), while their depths (camera z) spread over 25 cm.
    let lo = heights.iter().cloned().fold(f32::MAX, f32::min);
    let hi = heights.iter().cloned().fold(f32::MIN, f32::max);
    eprintln!("profile centroid heights along the fitted normal: {lo:.3} .. {hi:.3}");
    assert_eq!(heights.len(), 80);
    assert!(hi - lo < SPREAD_MAX, "centroid heights spread {}", hi - lo);
    // The CV folds hold out whole placements: the training split is a few runs of near-identical
    // consecutive frames per class (the profiles: one frame per placement).
    let g = xtiond::classify::train::placement_groups(&tr);
    let groups = |name: &str| {
        let c = tr.classes.iter().position(|x| x == name).unwrap();
        let mut ids: Vec<usize> = (0..g.len())
            .filter(|&i| tr.samples[i].label == c)
            .map(|i| g[i])
            .collect();
        ids.dedup();
        ids.len()
    };
    assert_eq!(groups("Small_Nut"), 2);
    assert_eq!(groups("Distance_Tube"), 2);
    assert_eq!(groups("Bearing"), 3);
    assert!((4..=5).contains(&groups("Axis")));
    assert!(groups("Large_Grey_Profile") >= 18);
    assert_eq!(xtiond::classify::dataset::lattice_leaf(&tr), Some(0.0025));
    for m in [
        "default.model.json",
        "svm.model.json",
        "paper.model.json",
        "cph.model.json",
    ] {
        let clf = Classifier::load(&fixture(m)).unwrap();
        assert_eq!(clf.model().training.data_hash, tr.hash, "{m}");
        assert_eq!(clf.classes(), &tr.classes[..]);
        assert_eq!(clf.leaf(), Some(0.0025), "{m}");
        let cal = clf.model().calibration.as_ref().expect("calibrated");
        assert_eq!(cal.folds, "placement", "{m}");
    }
}

#[test]
fn eval_json_has_the_documented_fields() {
    let Some(atwork) = xtiond::formats::datasets::dataset("atwork") else {
        return;
    };
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["eval", "--json", "--model"])
        .arg(fixture("default.model.json"))
        .arg("--data")
        .arg(atwork.join("dev"))
        .output_within(180)
        .unwrap();
    let v = common::ok_json(&out, "xtiond eval");
    for k in ["tpr", "fpr", "unclassified", "accuracy_no_reject"] {
        assert!(v[k].as_f64().is_some(), "{k}");
    }
    let pc = v["per_class"]["Small_Nut"].clone();
    for k in ["tpr", "fpr", "unclassified"] {
        assert!(pc[k].as_f64().is_some(), "per_class.{k}");
    }
    assert_eq!(pc["n"], 20);
    let total: u64 = v["confusion"]["Small_Nut"]
        .as_object()
        .unwrap()
        .values()
        .map(|x| x.as_u64().unwrap())
        .sum();
    assert_eq!(total, 20);
    let tpr = v["tpr"].as_f64().unwrap();
    let fpr = v["fpr"].as_f64().unwrap();
    let un = v["unclassified"].as_f64().unwrap();
    assert!((tpr + fpr + un - 1.0).abs() < 1e-9);
}

#[test]
fn eval_predictions_say_what_an_unclassified_cloud_was_torn_between() {
    let Some(atwork) = xtiond::formats::datasets::dataset("atwork") else {
        return;
    };
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("p.jsonl");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["eval", "--json", "--model"])
        .arg(fixture("default.model.json"))
        .arg("--data")
        .arg(atwork.join("dev"))
        .arg("--predictions")
        .arg(&file)
        .output_within(180)
        .unwrap();
    let v = common::ok_json(&out, "xtiond eval");
    let threshold = v["threshold"].as_f64().unwrap();
    let lines: Vec<serde_json::Value> = std::fs::read_to_string(&file)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 300);
    let mut unclassified = 0usize;
    for l in &lines {
        let top = l["top_two"].as_array().unwrap();
        assert_eq!(top.len(), 2, "{l}");
        let (a, b) = (
            top[0]["probability"].as_f64().unwrap(),
            top[1]["probability"].as_f64().unwrap(),
        );
        assert!(a >= b && a <= 1.0 && b >= 0.0, "{l}");
        match l["decision"].as_str().unwrap() {
            "unclassified" => {
                unclassified += 1;
                // Neither reached the threshold: these are the two it could not choose from.
                assert!(a < threshold, "{l}");
            }
            "unknown" => assert_eq!(top[0]["label"], "unknown", "{l}"),
            d => {
                assert_eq!(top[0]["label"], d, "{l}");
                assert!(a >= threshold, "{l}");
            }
        }
    }
    // The same decisions as the metrics' one pass (whose filter floor may move a cloud that
    // sits right at the threshold).
    let un = (v["unclassified"].as_f64().unwrap() * 300.0).round() as usize;
    assert!(unclassified.abs_diff(un) <= 3, "{unclassified} vs {un}");
}

#[test]
fn cph_model_gives_yaw_on_dev() {
    let Some((clf, m)) = dev_metrics("cph.model.json") else {
        return;
    };
    eprintln!(
        "cph on dev: TPR {:.3} acc {:.3}",
        m.tpr, m.accuracy_no_reject
    );
    // Measured: accuracy 0.590 at 0.5 (geometry only: black and grey profiles look alike).
    // With a per-cloud "towards the camera" up every profile class would score 0; with the
    // fitted table normal the large grey profile's camera-frame training views match its
    // robot-frame dev clouds (0.95 with k = 7, 0.75 with the k the robot rule selects).
    assert!(
        m.accuracy_no_reject >= 0.52,
        "CPH k-NN accuracy {}",
        m.accuracy_no_reject
    );
    let grey = m.per_class["Large_Grey_Profile"].tpr;
    assert!(grey >= 0.7, "Large_Grey_Profile {grey}");
    let atwork = xtiond::formats::datasets::dataset("atwork").unwrap();
    let ds = Dataset::load_filtered(&atwork.join("dev"), |_, i| i < 2).unwrap();
    for s in &ds.samples {
        let p = clf.predict(&s.points, &s.colors, Some(s.up));
        assert!(p.yaw.is_some_and(f32::is_finite));
    }
}
