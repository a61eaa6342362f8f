//! `xtiond train --data DIR [--classifier trees|svm|cph|ensemble] [--features A,B,C,D] -o MODEL`

use anyhow::Context;
use indicatif::{ProgressBar, ProgressStyle};
use std::path::PathBuf;
use xtiond::classify::dataset::{Dataset, SourceRole};
use xtiond::classify::train::{self, Kind, Selection, TrainConfig};
use xtiond::features::{CphParams, FeatureSet};

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum ClassifierArg {
    /// Extremely randomized trees (the default).
    Trees,
    Svm,
    Cph,
    /// SVM + CPH k-NN, probabilities pooled with a CV-chosen weight.
    Ensemble,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum SelectionArg {
    /// Top-class accuracy without rejection.
    Accuracy,
    /// TPR − 2·FPR at the threshold.
    Decision,
    /// Highest TPR with FPR ≤ --target-fpr at the calibrated threshold (the default).
    Robot,
}

#[derive(clap::ValueEnum, Clone, Copy, Debug)]
pub enum FoldsArg {
    Placement,
    Random,
}

#[derive(clap::Args)]
pub struct Args {
    /// Training data: DIR/<Label>/*.pcd. Several `--data` are trained on together (a part
    /// library recorded elsewhere, clouds captured in the cell with `xtiond capture`).
    #[arg(long, required = true)]
    pub data: Vec<PathBuf>,
    /// Clouds recorded in the cell where the daemon runs (DIR/<Label>/*.pcd): trained on like
    /// the `--data` folders, and the decision threshold and the unknown-object calibration are
    /// fitted on its placements.
    #[arg(long, value_name = "DIR")]
    pub site: Option<PathBuf>,
    /// Classifier (default: trees; svm with --paper).
    #[arg(long, value_enum)]
    pub classifier: Option<ClassifierArg>,
    /// Feature families (A box, B paper colour, C count, D circle/COM, E robust colour, F shape,
    /// G damped chromaticity, H radial histogram / robust extents).
    /// Default: the project's default set (see docs/classification.md); with --paper: A,B,C.
    #[arg(long)]
    pub features: Option<String>,
    /// Paper-faithful SVM: plain Platt normalisation, C/width by CV accuracy.
    #[arg(long)]
    pub paper: bool,
    /// Output model file.
    #[arg(short = 'o', long)]
    pub output: PathBuf,
    #[arg(long, default_value_t = 5)]
    pub folds: usize,
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// CV criterion (default: accuracy with --paper, decision otherwise).
    #[arg(long, value_enum)]
    pub selection: Option<SelectionArg>,
    /// C grid (comma-separated).
    #[arg(long, value_delimiter = ',')]
    pub c: Option<Vec<f64>>,
    /// Kernel-width grid, in multiples of the feature count (eps = m·d = 1/γ).
    #[arg(long, value_delimiter = ',')]
    pub eps_per_feature: Option<Vec<f64>>,
    /// Probability-normalisation exponent grid.
    #[arg(long, value_delimiter = ',')]
    pub power: Option<Vec<f64>>,
    /// k grid (CPH, ensemble).
    #[arg(long, value_delimiter = ',')]
    pub k: Option<Vec<usize>>,
    /// SVM-weight grid of the ensemble (p = w·p_svm + (1 − w)·p_cph), each in [0, 1].
    #[arg(long, value_delimiter = ',')]
    pub svm_weight: Option<Vec<f64>>,
    #[arg(long, default_value_t = 5)]
    pub cph_slices: usize,
    #[arg(long, default_value_t = 72)]
    pub cph_bins: usize,
    /// Decision threshold used by the CV criterion.
    #[arg(long, default_value_t = 0.5)]
    pub threshold: f32,
    /// Simulated session colour shift applied to held-out clouds in CV (0 = off).
    #[arg(long)]
    pub colour_shift: Option<f32>,
    /// Simulated segmentation change (max fraction of points lost) in CV and augmentation.
    #[arg(long)]
    pub geometry_shift: Option<f32>,
    /// Colour-perturbed copies of each training cloud added to training (default: 2 for the
    /// SVMs, none for the trees).
    #[arg(long)]
    pub augment: Option<usize>,
    /// CV folds: `placement` holds out whole placements (runs of near-identical consecutive
    /// frames), `random` is plain stratified k-fold. Default: placement, random with --paper.
    #[arg(long, value_enum)]
    pub cv_folds: Option<FoldsArg>,
    /// Colour-perturbation strength of the augmented copies (default 0.3).
    #[arg(long)]
    pub augment_colour: Option<f32>,
    /// Geometry-perturbation strength of the augmented copies (default 0.2; 0 with --paper).
    #[arg(long)]
    pub augment_geometry: Option<f32>,
    /// Trees per forest (trees).
    #[arg(long, default_value_t = DEFAULT_TREES)]
    pub trees: usize,
    /// Features drawn per split, grid (0 = √d) (trees).
    #[arg(long, value_delimiter = ',')]
    pub max_features: Option<Vec<usize>>,
    /// Least training rows per leaf, grid (trees).
    #[arg(long, value_delimiter = ',')]
    pub min_leaf: Option<Vec<usize>>,
    /// False-positive target of the calibrated decision rule and of `--selection robot`.
    #[arg(long, default_value_t = 0.01)]
    pub target_fpr: f64,
    /// Cross-validation repeats (different fold assignments, out-of-fold scores pooled);
    /// default 3, 1 with --paper.
    #[arg(long)]
    pub cv_repeats: Option<usize>,
    /// Store no calibration (temperature + threshold) in the model.
    #[arg(long)]
    pub no_calibration: bool,
    /// Print every CV configuration.
    #[arg(long)]
    pub verbose_cv: bool,
    /// Rate of known objects (at new placements) the unknown-object hypothesis may call
    /// unknown, calibrated on training clouds held out by placement.
    #[arg(long, default_value_t = xtiond::classify::novelty::DEFAULT_RATE)]
    pub novelty_rate: f64,
    /// Store no unknown-object hypothesis (the model then never says "unknown").
    #[arg(long)]
    pub no_novelty: bool,
}

/// Trees per forest by default.
pub const DEFAULT_TREES: usize = 100;
/// The project's default feature set for the trees (since 2026-12-22; chosen by the cross-session
/// and in-place validation in docs/classification.md): extents, packed colour, count, spread
/// histogram, damped chromaticity, HSV histogram, grid, mean chromaticity, spread ratios.
pub const DEFAULT_TREE_FEATURES: &str = "A,B,C,F,G,I,J,L,M";
/// Tree grid by default: features per split (0 = √d) and least rows per leaf.
pub const DEFAULT_MAX_FEATURES: [usize; 2] = [0, 10];
pub const DEFAULT_MIN_LEAF: [usize; 2] = [1, 3];
/// Cross-validation repeats by default (non-paper training).
pub const DEFAULT_CV_REPEATS: usize = 3;

/// The project's default feature set for the SVM.
pub const DEFAULT_FEATURES: &str = "A,B,C";
/// Default simulated shifts of the held-out clouds in CV: none — the placement-grouped folds
/// already hold out real, unseen placements (see docs/classification.md).
pub const DEFAULT_COLOUR_SHIFT: f32 = 0.0;
pub const DEFAULT_GEOMETRY_SHIFT: f32 = 0.0;
/// Default augmentation of the SVMs: 2 perturbed copies of every training cloud, colour strength
/// 0.3, geometry strength 0.2 (chosen by placement-grouped CV among 0.1-0.5 and 2 or 4 copies).
pub const DEFAULT_AUGMENT: usize = 2;
/// Default augmentation of the trees: none. Perturbed copies raised the forest's CV within the
/// training session but blurred the evidence across sessions: on the other session's clouds
/// the forest ranked its right answers above its wrong ones less well (docs/classification.md).
pub const DEFAULT_TREE_AUGMENT: usize = 0;
pub const DEFAULT_AUGMENT_COLOUR: f32 = 0.3;
pub const DEFAULT_AUGMENT_GEOMETRY: f32 = 0.2;

pub fn config_from(a: &Args) -> anyhow::Result<TrainConfig> {
    let classifier = a.classifier.unwrap_or(if a.paper {
        ClassifierArg::Svm
    } else {
        ClassifierArg::Trees
    });
    let kind = match classifier {
        ClassifierArg::Trees => Kind::Trees,
        ClassifierArg::Svm => Kind::Svm,
        ClassifierArg::Cph => Kind::Cph,
        ClassifierArg::Ensemble => Kind::Ensemble,
    };
    anyhow::ensure!(
        !(a.paper && kind == Kind::Trees),
        "--paper is the paper's SVM; it does not apply to --classifier trees"
    );
    let feats = match (&a.features, a.paper, kind) {
        (Some(f), _, _) => f.clone(),
        (None, true, _) => "A,B,C".to_string(),
        (None, false, Kind::Trees) => DEFAULT_TREE_FEATURES.to_string(),
        (None, false, _) => DEFAULT_FEATURES.to_string(),
    };
    let features = FeatureSet::parse(&feats).context("--features")?;
    let mut cfg = TrainConfig::paper(features);
    cfg.kind = kind;
    if !a.paper {
        // The calibration's temperature is the sharpening power's job done honestly
        // (p^power normalised = temperature 1/power on log p), so the power stays 1.
        cfg.selection = Selection::Robot;
        cfg.power_grid = vec![1.0];
    }
    if let Some(s) = a.selection {
        cfg.selection = match s {
            SelectionArg::Accuracy => Selection::Accuracy,
            SelectionArg::Decision => Selection::Decision,
            SelectionArg::Robot => Selection::Robot,
        };
    }
    anyhow::ensure!(
        (0.0..1.0).contains(&a.target_fpr),
        "--target-fpr {} outside [0, 1)",
        a.target_fpr
    );
    anyhow::ensure!(
        (1..=5000).contains(&a.trees),
        "--trees {} outside 1..=5000",
        a.trees
    );
    cfg.target_fpr = a.target_fpr;
    let repeats = a
        .cv_repeats
        .unwrap_or(if a.paper { 1 } else { DEFAULT_CV_REPEATS });
    anyhow::ensure!(
        (1..=20).contains(&repeats),
        "--cv-repeats {repeats} outside 1..=20"
    );
    cfg.cv_repeats = repeats;
    if kind == Kind::Trees {
        cfg.max_features_grid = DEFAULT_MAX_FEATURES.to_vec();
        cfg.min_leaf_grid = DEFAULT_MIN_LEAF.to_vec();
    }
    cfg.calibrate = !a.no_calibration;
    anyhow::ensure!(
        a.novelty_rate > 0.0 && a.novelty_rate < 0.5,
        "--novelty-rate {} outside (0, 0.5)",
        a.novelty_rate
    );
    cfg.novelty_rate = (!a.no_novelty).then_some(a.novelty_rate);
    cfg.trees = a.trees;
    if let Some(v) = &a.max_features {
        cfg.max_features_grid = v.clone();
    }
    if let Some(v) = &a.min_leaf {
        anyhow::ensure!(!v.contains(&0), "--min-leaf values must be at least 1");
        cfg.min_leaf_grid = v.clone();
    }
    if let Some(v) = &a.c {
        cfg.c_grid = v.clone();
    }
    if let Some(v) = &a.eps_per_feature {
        cfg.eps_grid = v.clone();
    }
    if let Some(v) = &a.power {
        cfg.power_grid = v.clone();
    }
    if let Some(v) = &a.k {
        cfg.k_grid = v.clone();
    }
    if let Some(v) = &a.svm_weight {
        cfg.weight_grid = v.clone();
    }
    if !a.paper {
        cfg.colour_shift = DEFAULT_COLOUR_SHIFT;
        cfg.augment = if kind == Kind::Trees {
            DEFAULT_TREE_AUGMENT
        } else {
            DEFAULT_AUGMENT
        };
        cfg.geometry_shift = DEFAULT_GEOMETRY_SHIFT;
    }
    set_within(
        &mut cfg.colour_shift,
        a.colour_shift,
        0.0..1.0,
        "--colour-shift",
    )?;
    set_within(
        &mut cfg.geometry_shift,
        a.geometry_shift,
        0.0..0.9,
        "--geometry-shift",
    )?;
    if let Some(n) = a.augment {
        anyhow::ensure!(n <= 10, "--augment {n} > 10");
        cfg.augment = n;
    }
    if !a.paper {
        cfg.augment_colour = DEFAULT_AUGMENT_COLOUR;
        cfg.augment_geometry = DEFAULT_AUGMENT_GEOMETRY;
    }
    set_within(
        &mut cfg.augment_colour,
        a.augment_colour,
        0.0..1.0,
        "--augment-colour",
    )?;
    set_within(
        &mut cfg.augment_geometry,
        a.augment_geometry,
        0.0..0.9,
        "--augment-geometry",
    )?;
    cfg.grouped = match a.cv_folds {
        Some(FoldsArg::Placement) => true,
        Some(FoldsArg::Random) => false,
        None => !a.paper,
    };
    cfg.folds = a.folds;
    cfg.seed = a.seed;
    cfg.threshold = a.threshold;
    cfg.cph = CphParams {
        slices: a.cph_slices,
        bins: a.cph_bins,
    };
    Ok(cfg)
}

/// Sets `*target` to the flag's value when it was given, refusing one outside `range`
/// (`{flag} {v} outside [start, end)`).
fn set_within(
    target: &mut f32,
    value: Option<f32>,
    range: std::ops::Range<f32>,
    flag: &str,
) -> anyhow::Result<()> {
    if let Some(v) = value {
        anyhow::ensure!(
            range.contains(&v),
            "{flag} {v} outside [{}, {})",
            range.start,
            range.end
        );
        *target = v;
    }
    Ok(())
}

pub fn bar(total: u64, msg: &str) -> ProgressBar {
    let pb = ProgressBar::new(total);
    pb.set_style(
        ProgressStyle::with_template("{msg} [{bar:30}] {pos}/{len} ({elapsed}, eta {eta})")
            .unwrap_or_else(|_| ProgressStyle::default_bar())
            .progress_chars("=> "),
    );
    pb.set_message(msg.to_string());
    pb
}

pub fn run(a: Args) -> anyhow::Result<()> {
    let cfg = config_from(&a)?;
    let mut sources: Vec<(PathBuf, SourceRole)> = a
        .data
        .iter()
        .map(|d| (d.clone(), SourceRole::Data))
        .collect();
    if let Some(s) = &a.site {
        sources.push((s.clone(), SourceRole::Site));
    }
    let ds = Dataset::load_sources(&sources).context("loading the training data")?;
    // Before any training: names the label table could not publish as they are.
    xtiond_client::transport::labels::check_names(&ds.classes)
        .map_err(|e| anyhow::anyhow!("the training data's classes: {e}"))?;
    for s in &ds.sources {
        eprintln!(
            "source {} ({:?}): {} clouds of {} classes",
            s.path,
            s.role,
            s.per_class.values().sum::<usize>(),
            s.per_class.len()
        );
    }
    eprintln!(
        "training {:?} on {} clouds, {} classes ({}), {}-fold CV",
        cfg.kind,
        ds.samples.len(),
        ds.classes.len(),
        if cfg.kind != Kind::Cph {
            format!("features {}", cfg.features)
        } else {
            format!("CPH {}x{}", cfg.cph.slices, cfg.cph.bins)
        },
        cfg.folds
    );
    if cfg.grouped {
        let g = train::placement_groups(&ds);
        let per_class: Vec<String> = ds
            .classes
            .iter()
            .enumerate()
            .map(|(c, name)| {
                let mut ids: Vec<usize> = (0..g.len())
                    .filter(|&i| ds.samples[i].label == c)
                    .map(|i| g[i])
                    .collect();
                ids.dedup();
                format!("{name} {}", ids.len())
            })
            .collect();
        eprintln!("placement groups per class: {}", per_class.join(", "));
    }
    let pb = bar(0, "cross-validation");
    let mut progress = |done: usize, total: usize| {
        pb.set_length(total as u64);
        pb.set_position(done as u64);
    };
    let (model, results) = train::train(&ds, &cfg, &mut progress)?;
    pb.finish();
    if a.verbose_cv {
        for r in &results {
            eprintln!(
                "  {:<40} score {:.3}  acc {:.3}  tpr {:.3} fpr {:.3} uncl {:.3} min-class {:.3}",
                r.label,
                r.score,
                r.metrics.accuracy_no_reject,
                r.metrics.tpr,
                r.metrics.fpr,
                r.metrics.unclassified,
                r.metrics.min_class_tpr()
            );
        }
    }
    let b = train::best(&results).context("no CV result")?;
    let judged = if ds.has_site() {
        "judged on the site's held-out placements"
    } else {
        "judged on every held-out placement"
    };
    eprintln!(
        "selected {} by {}-fold CV over all sources ({judged}): CV TPR {:.3} FPR {:.3} unclassified {:.3}, accuracy {:.3}, worst class {:.3}",
        b.label,
        cfg.folds,
        b.metrics.tpr,
        b.metrics.fpr,
        b.metrics.unclassified,
        b.metrics.accuracy_no_reject,
        b.metrics.min_class_tpr()
    );
    let mut worst: Vec<(&String, f64)> = b
        .metrics
        .per_class
        .iter()
        .map(|(k, v)| (k, v.tpr))
        .collect();
    worst.sort_by(|x, y| x.1.total_cmp(&y.1));
    eprintln!(
        "  CV per-class TPR, lowest first: {}",
        worst
            .iter()
            .take(5)
            .map(|(k, v)| format!("{k} {v:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    match &model.calibration {
        Some(c) => eprintln!(
            "calibration ({} out-of-fold scores, n = {}): temperature {:.3} (NLL {:.3} -> {:.3}), threshold {:.2}: CV TPR {:.3} FPR {:.3} unclassified {:.3}{}",
            if ds.has_site() { "the site's" } else { "placement-grouped" },
            c.n,
            c.temperature,
            c.nll_raw,
            c.nll,
            c.threshold,
            c.tpr,
            c.fpr,
            c.unclassified,
            if c.target_met { "" } else { " (FPR target NOT met at any threshold <= 0.99)" }
        ),
        None => eprintln!("no calibration stored"),
    }
    let half = train::cv_metrics_at(&ds, b, 0.5);
    let mut low: Vec<(&String, f64)> = half.per_class.iter().map(|(k, v)| (k, v.tpr)).collect();
    low.sort_by(|x, y| x.1.total_cmp(&y.1));
    eprintln!(
        "  CV at threshold 0.5{}: TPR {:.3} FPR {:.3} unclassified {:.3}; lowest classes {}",
        if b.calibration.is_some() {
            " (calibrated)"
        } else {
            ""
        },
        half.tpr,
        half.fpr,
        half.unclassified,
        low.iter()
            .take(5)
            .map(|(k, v)| format!("{k} {v:.2}"))
            .collect::<Vec<_>>()
            .join(", ")
    );
    match model.leaf {
        Some(l) => eprintln!("training clouds: occupied-voxel points of a {:.2} mm lattice", l * 1e3),
        None => eprintln!("training clouds are not on a voxel lattice: no leaf recorded (the daemon passes its segmentation voxels)"),
    }
    open_world(&ds, &model, &results)?;
    model
        .save(&a.output)
        .with_context(|| format!("saving {}", a.output.display()))?;
    eprintln!("wrote {}", a.output.display());
    Ok(())
}

/// The open-world part of a trained model, on its out-of-fold training clouds: the novelty
/// rule's calibration, and placement tracks of 1, 5 and 40 passes fused by the tracker's
/// filter (the clouds' views as the daemon forms them).
fn open_world(
    ds: &Dataset,
    model: &xtiond::classify::Model,
    results: &[train::CvResult],
) -> anyhow::Result<()> {
    use xtiond::track::multipass::{self, Reliability, Views};
    use xtiond::track::BayesParams;
    match &model.novelty {
        Some(n) => eprintln!(
            "unknown-object hypothesis: {} held-out placement scores, rate {:.3} (score threshold {:.2}, rho {:.4})",
            n.calibration.len(),
            n.rate,
            n.threshold,
            n.rho
        ),
        None => eprintln!("no unknown-object hypothesis stored"),
    }
    let Some((preds, groups, of)) = train::held_out_hypotheses(ds, model, results) else {
        eprintln!("no out-of-fold scores of the selected configuration: no track estimate");
        return Ok(());
    };
    let k = model.classes.len();
    let h = k + model.novelty.is_some() as usize;
    let threshold = model.calibration.as_ref().map_or(0.5, |c| c.threshold);
    let keys = xtiond::track::multipass::view_keys(ds);
    let keys: Vec<_> = of.iter().map(|&i| keys[i]).collect();
    for n in [1usize, 5, 40] {
        let fused = multipass::fuse_views(
            BayesParams::default(),
            &preds,
            &keys,
            &groups,
            h,
            n,
            Views::Placement,
            0,
        )?;
        let (mut ok, mut bad, mut unk) = (0usize, 0usize, 0usize);
        for (t, f) in &fused {
            match f.decide(threshold) {
                Some(c) if c == *t => ok += 1,
                Some(c) if c < k => bad += 1,
                Some(_) => unk += 1,
                None => {}
            }
        }
        let m = fused.len().max(1) as f64;
        let r = Reliability::of(&fused, 10);
        eprintln!(
            "  CV placement tracks, {n:>2} passes: TPR {:.3} FPR {:.3} unclassified {:.3} unknown {:.3}; ECE {:.3}, p >= 0.9 right {}/{}",
            ok as f64 / m,
            bad as f64 / m,
            (fused.len() - ok - bad - unk) as f64 / m,
            unk as f64 / m,
            r.ece,
            r.right_at_09,
            r.at_09
        );
    }
    Ok(())
}
