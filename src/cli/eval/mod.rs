//! `xtiond eval`: a model on labelled clouds (`--data DIR`, single pass and fused tracks over
//! placement or random views, `--predictions`, `--plot`), on recorded scenes through the
//! daemon's own stages (`--scenes REC.xrec --repeat K [--truth T.json]`, [`scenes`]), and the
//! paper's ablation (`--train DIR --test DIR --ablation`).

mod scenes;

use anyhow::{bail, Context};
use std::io::Write;
use std::path::PathBuf;
use xtiond::classify::dataset::Dataset;
use xtiond::classify::evaluate::predict_dataset;
use xtiond::classify::metrics::Metrics;
use xtiond::classify::placement::placement_groups;
use xtiond::classify::train::{self, TrainConfig};
use xtiond::classify::{decide_open, top_classes, Classifier, Decision, Prediction};
use xtiond::config::Config;
use xtiond::features::FeatureSet;
use xtiond::track::bayes::ViewKey;
use xtiond::track::multipass::view_keys;
use xtiond::track::multipass::{self, Reliability, Views};
use xtiond::track::BayesParams;

#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum ViewsArg {
    /// Each track cycles through one placement's clouds in file order (a still object).
    Placement,
    /// Each track draws other clouds of its class (the object moved between looks).
    Random,
}

#[derive(clap::Args)]
pub struct Args {
    /// Model file to evaluate.
    #[arg(long, required_unless_present = "ablation")]
    pub model: Option<PathBuf>,
    /// Test data: DIR/<Label>/*.pcd.
    #[arg(long, required_unless_present_any = ["ablation", "scenes"])]
    pub data: Option<PathBuf>,
    /// Decision threshold on the top probability (default: the model's calibrated threshold,
    /// 0.5 for a model without one).
    #[arg(long)]
    pub threshold: Option<f32>,
    /// Write confusion.png, risk_coverage.png and reliability.png into this folder.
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
    /// Passes per fused track, one or several (e.g. `1,5,40`).
    #[arg(long, value_delimiter = ',', default_value = "1")]
    pub passes: Vec<usize>,
    /// How a fused track's passes are chosen.
    #[arg(long, value_enum, default_value = "placement")]
    pub views: ViewsArg,
    /// Seed of the random views.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Write one JSON line per cloud: path, true class, probabilities, novelty.
    #[arg(long, value_name = "FILE")]
    pub predictions: Option<PathBuf>,
    /// A recording of scenes to play through the daemon's stages (segment, classify, track).
    #[arg(long, value_name = "REC.xrec", conflicts_with_all = ["data", "ablation"])]
    pub scenes: Option<PathBuf>,
    /// With --scenes: times each frame is played in a row (tracks reset between frames).
    #[arg(long, default_value_t = 40)]
    pub repeat: usize,
    /// With --scenes: ground truth (`*.truth.json`); without it every known label is wrong.
    #[arg(long, value_name = "T.json", requires = "scenes")]
    pub truth: Option<PathBuf>,
    /// Daemon configuration (default: built-in defaults): the tracker's filter parameters, and
    /// with --scenes every stage's.
    #[arg(long)]
    pub config: Option<PathBuf>,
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

/// The rows of a run: passes per track, their metrics and reliability.
#[cfg(feature = "plot")]
type Rows = [(usize, Metrics, Reliability)];

/// confusion.png, risk_coverage.png (single passes) and reliability.png (every track length).
#[cfg(feature = "plot")]
fn plots(
    dir: &std::path::Path,
    model_path: &std::path::Path,
    clf: &Classifier,
    res: &[(usize, Prediction)],
    single: &Metrics,
    rows: &Rows,
    views: ViewsArg,
) -> anyhow::Result<()> {
    let title = model_path
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let files = xtiond::classify::plot::write_plots(dir, clf.classes(), res, single, &title)?;
    let series: Vec<xtiond::classify::plot::ReliabilitySeries> = rows
        .iter()
        .map(|(n, _, r)| {
            (
                format!(
                    "{n} pass{} ({views:?} views), ECE {:.3}",
                    if *n == 1 { "" } else { "es" },
                    r.ece
                ),
                r.bins.clone(),
            )
        })
        .collect();
    let rel = dir.join("reliability.png");
    xtiond::classify::plot::write_reliability(&rel, &series, &title)?;
    eprintln!(
        "wrote {}, {}, {} and {}",
        files.confusion.display(),
        files.risk_coverage.display(),
        files.per_class.display(),
        rel.display()
    );
    Ok(())
}

pub fn run(a: Args) -> anyhow::Result<()> {
    plot_available(a.plot.is_some(), cfg!(feature = "plot"))?;
    if let Some(t) = a.threshold {
        if !(t > 0.0 && t <= 1.0) {
            bail!("--threshold {t} outside (0, 1]");
        }
    }
    if a.passes.is_empty() || a.passes.contains(&0) {
        bail!("--passes must be at least 1");
    }
    if a.passes.iter().any(|&p| p > 100_000) {
        bail!("--passes above 100000");
    }
    if a.ablation {
        return ablation(&a);
    }
    let model_path = a.model.as_ref().context("--model")?;
    let clf = Classifier::load(model_path)?;
    for line in clf.describe_open_world() {
        tracing::info!("{}: {line}", model_path.display());
    }
    if let Some(rec) = &a.scenes {
        return scenes::run(&a, &clf, rec);
    }
    let data = a.data.as_ref().context("--data")?;
    let ds = Dataset::load(data).with_context(|| format!("loading {}", data.display()))?;
    let res = predict_dataset(&clf, &ds)?;
    let (threshold, rule) = match (a.threshold, clf.threshold()) {
        (Some(t), _) => (t, "--threshold"),
        (None, Some(t)) => (t, "the model's calibrated threshold"),
        (None, None) => (0.5, "default, the model has no calibration"),
    };
    if let Some(p) = &a.predictions {
        write_predictions(p, &clf, &ds, &res, threshold)?;
    }
    let views = match a.views {
        ViewsArg::Placement => Views::Placement,
        ViewsArg::Random => Views::Random,
    };
    let groups = placement_groups(&ds);
    let keys = view_keys(&ds);
    let params = match &a.config {
        Some(p) => BayesParams::from(&Config::load(p)?.track),
        None => BayesParams::default(),
    };
    let mut rows = Vec::new();
    for &n in &a.passes {
        let (m, rel) = track_metrics(
            &clf, params, &res, &keys, &groups, n, views, a.seed, threshold,
        )?;
        rows.push((n, m, rel));
    }
    // (Without the feature `plot_available` has refused --plot already.)
    #[cfg(feature = "plot")]
    if let Some(dir) = &a.plot {
        let single = Metrics::compute(clf.classes(), &res, threshold);
        plots(dir, model_path, &clf, &res, &single, &rows, a.views)?;
    }
    if a.json {
        let one = |m: &Metrics, r: &Reliability| {
            let mut v = serde_json::to_value(m).unwrap_or_default();
            v["reliability"] = serde_json::to_value(r).unwrap_or_default();
            v
        };
        if a.passes == [1] {
            println!(
                "{}",
                serde_json::to_string_pretty(&one(&rows[0].1, &rows[0].2))?
            );
        } else {
            let mut by = serde_json::Map::new();
            for (n, m, r) in &rows {
                by.insert(n.to_string(), one(m, r));
            }
            let v = serde_json::json!({
                "views": format!("{:?}", a.views).to_lowercase(),
                "threshold": threshold,
                "passes": by,
            });
            println!("{}", serde_json::to_string_pretty(&v)?);
        }
        return Ok(());
    }
    println!("model {} on {}", model_path.display(), data.display());
    println!("threshold {threshold:.2} ({rule})");
    for (n, m, r) in &rows {
        if *n > 1 || a.passes.len() > 1 {
            println!(
                "\n{n} pass{} per track, {:?} views (fused by the tracker's filter): ECE {:.3}, published at p >= 0.9: {} of {} right",
                if *n == 1 { "" } else { "es" },
                a.views,
                r.ece,
                r.right_at_09,
                r.at_09
            );
        }
        print!("{}", m.render(clf.classes()));
    }
    Ok(())
}

/// Metrics and reliability of tracks of `passes` passes over `views` (one track per cloud;
/// the hypotheses include "unknown" when the model has a novelty part), fused by the
/// tracker's filter with `params`.
#[allow(clippy::too_many_arguments)]
pub fn track_metrics(
    clf: &Classifier,
    params: BayesParams,
    res: &[(usize, Prediction)],
    keys: &[ViewKey],
    groups: &[usize],
    passes: usize,
    views: Views,
    seed: u64,
    threshold: f32,
) -> anyhow::Result<(Metrics, Reliability)> {
    let h = clf.num_hypotheses();
    let k = clf.classes().len();
    let preds: Vec<(usize, Vec<f32>)> = res.iter().map(|(t, p)| (*t, p.hypotheses())).collect();
    let fused = multipass::fuse_views(params, &preds, keys, groups, h, passes, views, seed)?;
    let items: Vec<(usize, Decision, usize)> = fused
        .iter()
        .map(|(t, f)| {
            let decision = match f.decide(threshold) {
                Some(c) if c < k => Decision::Class(c),
                Some(_) => Decision::Unknown,
                None => Decision::Unclassified,
            };
            // Top class without rejection (the unknown hypothesis left out).
            let post = f.posterior();
            let top = xtiond::classify::knn::argmax(&post[..k]);
            (*t, decision, top)
        })
        .collect();
    let m = Metrics::from_decisions(clf.classes(), &items, threshold);
    Ok((m, Reliability::of(&fused, 10)))
}

/// One JSON line per cloud: its decision at `threshold` from this one pass (the metrics' one
/// pass goes through the tracker's filter, whose floor can move a cloud right at the threshold)
/// and its two most probable hypotheses.
fn write_predictions(
    path: &std::path::Path,
    clf: &Classifier,
    ds: &Dataset,
    res: &[(usize, Prediction)],
    threshold: f32,
) -> anyhow::Result<()> {
    let f = std::fs::File::create(path).with_context(|| format!("creating {}", path.display()))?;
    let mut w = std::io::BufWriter::new(f);
    for (s, (t, p)) in ds.samples.iter().zip(res) {
        let decision = match decide_open(p, threshold) {
            Decision::Class(c) => clf.classes()[c].clone(),
            Decision::Unknown => "unknown".to_string(),
            Decision::Unclassified => "unclassified".to_string(),
        };
        let mut v = serde_json::json!({
            "path": s.path.display().to_string(),
            "class": clf.classes()[*t],
            "probabilities": p.probabilities,
            "top": clf.classes().get(p.best),
            "decision": decision,
            "top_two": top_classes(clf.classes(), &p.hypotheses(), 2)
                .into_iter()
                .map(|(label, probability)| serde_json::json!({"label": label, "probability": probability}))
                .collect::<Vec<_>>(),
        });
        if let Some(n) = &p.novelty {
            v["novelty"] = serde_json::json!({
                "score": n.score,
                "p_value": n.p_value,
                "p_unknown": n.p_unknown,
            });
        }
        writeln!(w, "{v}")?;
    }
    w.flush()
        .with_context(|| format!("writing {}", path.display()))?;
    eprintln!("wrote {} predictions to {}", res.len(), path.display());
    Ok(())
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
        cfg.novelty_rate = None;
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
