//! The committed models on the real atwork data (skips without ../shared): accuracy floors on
//! `dev` for the default model and the paper-faithful one, provenance (the models were trained
//! on exactly `../shared/datasets/atwork/training`), and the `xtiond eval --json` shape.

mod common;
use common::OutputWithin;
use std::path::PathBuf;
use xtiond::classify::dataset::Dataset;
use xtiond::classify::evaluate::predict_dataset;
use xtiond::classify::metrics::Metrics;
use xtiond::classify::Classifier;

fn fixture(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("fixtures")
        .join(name)
}

fn dev_metrics(model: &str) -> Option<(Classifier, Metrics)> {
    let atwork = xtiond::datasets::dataset("atwork")?;
    let clf = Classifier::load(&fixture(model)).expect("committed model loads");
    let ds = Dataset::load(&atwork.join("dev")).expect("dev loads");
    assert_eq!(ds.samples.len(), 300);
    let res = predict_dataset(&clf, &ds).unwrap();
    let m = Metrics::compute(clf.classes(), &res, 0.5);
    Some((clf, m))
}

#[test]
fn default_model_accuracy_floor_on_dev() {
    let Some((clf, m)) = dev_metrics("default.model.json") else {
        return;
    };
    eprintln!(
        "default on dev: TPR {:.3} FPR {:.3} uncl {:.3} min-class {:.3}",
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
}

// Measured (docs/classification.md): TPR 0.833, FPR 0.147, unclassified 0.020, worst class
// 0.40 (Small_Black_Profile, Small_Nut). These are regression floors, not the goals (which the
// default model does not reach on dev; see the docs).
const FLOOR_TPR: f64 = 0.80;
const CEIL_FPR: f64 = 0.18;
const CEIL_UNCL: f64 = 0.05;
const FLOOR_CLASS: f64 = 0.30;

#[test]
fn paper_faithful_model_floor_on_dev() {
    let Some((_, m)) = dev_metrics("paper.model.json") else {
        return;
    };
    eprintln!(
        "paper-faithful on dev: TPR {:.3} FPR {:.3} uncl {:.3}",
        m.tpr, m.fpr, m.unclassified
    );
    // Measured: TPR 0.897, FPR 0.090, unclassified 0.013, accuracy 0.907.
    assert!(m.tpr >= 0.86, "paper-faithful TPR {}", m.tpr);
    assert!(m.accuracy_no_reject >= 0.87);
}

#[test]
fn committed_models_were_trained_on_the_shared_training_split() {
    let Some(atwork) = xtiond::datasets::dataset("atwork") else {
        return;
    };
    let tr = Dataset::load(&atwork.join("training")).unwrap();
    assert_eq!(tr.classes.len(), 15);
    assert!(tr.counts().iter().all(|&n| n == 20));
    // Profiles' training clouds are in the camera frame: their fallback "up" points towards the
    // camera, everything else is +z.
    for s in &tr.samples {
        let name = &tr.classes[s.label];
        if name.ends_with("Profile") {
            assert!(s.up[2] < -0.8, "{name}: {:?}", s.up);
        } else {
            assert_eq!(s.up, [0.0, 0.0, 1.0], "{name}");
        }
    }
    for m in ["default.model.json", "paper.model.json", "cph.model.json"] {
        let clf = Classifier::load(&fixture(m)).unwrap();
        assert_eq!(clf.model().training.data_hash, tr.hash, "{m}");
        assert_eq!(clf.classes(), &tr.classes[..]);
    }
}

#[test]
fn eval_json_has_the_documented_fields() {
    let Some(atwork) = xtiond::datasets::dataset("atwork") else {
        return;
    };
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["eval", "--json", "--model"])
        .arg(fixture("default.model.json"))
        .arg("--data")
        .arg(atwork.join("dev"))
        .output_within(180)
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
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
fn cph_model_gives_yaw_on_dev() {
    let Some((clf, m)) = dev_metrics("cph.model.json") else {
        return;
    };
    eprintln!(
        "cph on dev: TPR {:.3} acc {:.3}",
        m.tpr, m.accuracy_no_reject
    );
    // Measured: accuracy 0.533 (geometry only: black and grey profiles look alike).
    assert!(
        m.accuracy_no_reject >= 0.45,
        "CPH k-NN accuracy {}",
        m.accuracy_no_reject
    );
    let atwork = xtiond::datasets::dataset("atwork").unwrap();
    let ds = Dataset::load_filtered(&atwork.join("dev"), |_, i| i < 2).unwrap();
    for s in &ds.samples {
        let p = clf.predict(&s.points, &s.colors, Some(s.up));
        assert!(p.yaw.is_some_and(f32::is_finite));
    }
}
