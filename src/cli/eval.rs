//! `xtiond eval --model MODEL --data DIR [--threshold T] [--json] [--plot DIR]` and
//! `xtiond eval --train DIR --test DIR --ablation`.

use anyhow::{bail, Context};
use std::path::PathBuf;
use xtiond::classify::dataset::Dataset;
use xtiond::classify::evaluate::predict_dataset;
use xtiond::classify::metrics::Metrics;
use xtiond::classify::train::{self, TrainConfig};
use xtiond::classify::{Classifier, Model};
use xtiond::features::FeatureSet;

#[derive(clap::Args)]
pub struct Args {
    /// Model file to evaluate.
    #[arg(long, required_unless_present = "ablation")]
    pub model: Option<PathBuf>,
    /// Test data: DIR/<Label>/*.pcd.
    #[arg(long, required_unless_present = "ablation")]
    pub data: Option<PathBuf>,
    /// Decision threshold on the top class probability (default: the model's calibrated
    /// threshold, 0.5 for a model without one).
    #[arg(long)]
    pub threshold: Option<f32>,
    /// Write confusion.png and risk_coverage.png into this folder.
    #[arg(long, value_name = "DIR")]
    pub plot: Option<PathBuf>,
    /// Print the metrics as JSON.
    #[arg(long)]
    pub json: bool,
    /// Train the paper's six feature combinations on --train and test them on --test.
    #[arg(long, requires_all = ["train", "test"])]
    pub ablation: bool,
    #[arg(long)]
    pub train: Option<PathBuf>,
    #[arg(long)]
    pub test: Option<PathBuf>,
    /// Multi-pass evaluation (several views per object fused by the tracker's filter).
    #[arg(long, default_value_t = 1)]
    pub passes: usize,
    /// Seed of the multi-pass view sampling.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
}

/// `--plot` needs the `plot` feature: without it, say so before any work is done.
fn plot_available(asked: bool, built_with_plot: bool) -> anyhow::Result<()> {
    if asked && !built_with_plot {
        bail!(
            "--plot: this xtiond is built without plotting (cargo feature `plot`, on by \
             default, left out of the .deb); build it with `--features plot`, or drop --plot"
        );
    }
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    plot_available(a.plot.is_some(), cfg!(feature = "plot"))?;
    if let Some(t) = a.threshold {
        if !(t > 0.0 && t <= 1.0) {
            bail!("--threshold {t} outside (0, 1]");
        }
    }
    if a.passes == 0 {
        bail!("--passes must be at least 1");
    }
    if a.ablation {
        return ablation(&a);
    }
    let model_path = a.model.as_ref().context("--model")?;
    let data = a.data.as_ref().context("--data")?;
    let clf = Classifier::load(model_path)?;
    let ds = Dataset::load(data).with_context(|| format!("loading {}", data.display()))?;
    let res = predict_dataset(&clf, &ds)?;
    let (threshold, rule) = match (a.threshold, clf.threshold()) {
        (Some(t), _) => (t, "--threshold"),
        (None, Some(t)) => (t, "the model's calibrated threshold"),
        (None, None) => (0.5, "default, the model has no calibration"),
    };
    let m = if a.passes > 1 {
        multipass_metrics(clf.classes(), &res, a.passes, a.seed, threshold)?
    } else {
        Metrics::compute(clf.classes(), &res, threshold)
    };
    if let Some(dir) = &a.plot {
        anyhow::ensure!(
            a.passes == 1,
            "--plot draws single-pass results; drop --passes"
        );
        let title = model_path
            .file_name()
            .map(|f| f.to_string_lossy().into_owned())
            .unwrap_or_default();
        #[cfg(feature = "plot")]
        {
            let files = xtiond::classify::plot::write_plots(dir, clf.classes(), &res, &m, &title)?;
            eprintln!(
                "wrote {} and {}",
                files.confusion.display(),
                files.risk_coverage.display()
            );
        }
        #[cfg(not(feature = "plot"))]
        let _ = (dir, title);
    }
    if a.json {
        println!("{}", serde_json::to_string_pretty(&m)?);
    } else {
        println!("model {} on {}", model_path.display(), data.display());
        println!("threshold {threshold:.2} ({rule})");
        if a.passes > 1 {
            println!(
                "multi-pass: {} views per object fused by the tracker's Bayes filter (seed {})",
                a.passes, a.seed
            );
        }
        print!("{}", m.render(clf.classes()));
    }
    Ok(())
}

/// Metrics of `passes`-view tracks simulated by `track::multipass` (the same fields as the
/// single-pass evaluation; "accuracy_no_reject" is the fused top class at threshold 0).
pub fn multipass_metrics(
    classes: &[String],
    res: &[(usize, xtiond::classify::Prediction)],
    passes: usize,
    seed: u64,
    threshold: f32,
) -> anyhow::Result<Metrics> {
    let preds: Vec<(usize, Vec<f32>)> = res
        .iter()
        .map(|(t, p)| (*t, p.probabilities.clone()))
        .collect();
    let n = classes.len();
    let decided = xtiond::track::multipass::evaluate(&preds, n, passes, seed, threshold)?;
    let top = xtiond::track::multipass::evaluate(&preds, n, passes, seed, 0.0)?;
    let items: Vec<(usize, Option<usize>, usize)> = decided
        .iter()
        .zip(&top)
        .map(|(&(t, d), &(_, b))| (t, d, b.unwrap_or(usize::MAX)))
        .collect();
    Ok(Metrics::from_decisions(classes, &items, threshold))
}

/// The paper's six combinations, each trained with its grid chosen by CV on --train.
pub const ABLATION: [&str; 6] = ["A,B", "A,B,C", "A,B,C,D", "A,B,D", "B,C,D", "B,D"];

fn ablation(a: &Args) -> anyhow::Result<()> {
    let tr = Dataset::load(a.train.as_ref().unwrap())?;
    let te = Dataset::load(a.test.as_ref().unwrap())?;
    let mut rows = Vec::new();
    let pb = super::train::bar(ABLATION.len() as u64, "ablation");
    for (i, f) in ABLATION.iter().enumerate() {
        let mut cfg = TrainConfig::paper(FeatureSet::parse(f)?);
        cfg.threshold = a.threshold.unwrap_or(0.5);
        cfg.calibrate = false;
        let (model, _) = train::train(&tr, &cfg, &mut |_, _| {})?;
        let clf = Classifier::from_model(model.clone()).map_err(anyhow::Error::msg)?;
        let res = predict_dataset(&clf, &te)?;
        let m = Metrics::compute(clf.classes(), &res, cfg.threshold);
        rows.push((f.to_string(), model, m));
        pb.set_position(i as u64 + 1);
    }
    pb.finish();
    if a.json {
        let v: Vec<_> = rows
            .iter()
            .map(|(f, _, m)| serde_json::json!({"features": f, "metrics": m}))
            .collect();
        println!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(());
    }
    println!(
        "Ablation (paper-faithful SVM, C/width by 5-fold CV on training, threshold {:.2})",
        a.threshold.unwrap_or(0.5)
    );
    print!("  {:<24}", "");
    for (f, _, _) in &rows {
        print!(" {:>9}", f);
    }
    println!();
    let line = |name: &str, get: &dyn Fn(&Metrics) -> f64| {
        print!("  {:<24}", name);
        for (_, _, m) in &rows {
            print!(" {:>9.3}", get(m));
        }
        println!();
    };
    line("TPR", &|m| m.tpr);
    line("FPR", &|m| m.fpr);
    line("unclassified", &|m| m.unclassified);
    line("accuracy (no reject)", &|m| m.accuracy_no_reject);
    for c in &te.classes {
        line(c, &|m| m.per_class.get(c).map_or(f64::NAN, |x| x.tpr));
    }
    print!("  {:<24}", "selected");
    for (_, model, _) in &rows {
        let s = model
            .training
            .config
            .get("selected")
            .cloned()
            .unwrap_or_default();
        print!(" {:>9}", s.split(' ').take(2).collect::<Vec<_>>().join(" "));
    }
    println!();
    let _: Option<&Model> = None;
    Ok(())
}

#[cfg(test)]
mod plot_tests {
    #[test]
    fn plot_without_the_feature_is_a_clear_error() {
        let e = super::plot_available(true, false).unwrap_err().to_string();
        assert!(e.contains("--plot") && e.contains("feature `plot`"), "{e}");
        super::plot_available(true, true).unwrap();
        super::plot_available(false, false).unwrap();
    }
}
