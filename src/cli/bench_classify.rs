//! `xtiond bench classify --model MODEL --data DIR`: time per cluster of features + prediction
//! (`Classifier::predict`, what the daemon calls), and of the features alone, over every cloud
//! of DIR repeated `--repeat` times. Run it from a release build.

use anyhow::Context;
use std::path::PathBuf;
use std::time::Instant;
use xtiond::classify::dataset::Dataset;
use xtiond::classify::{Classifier, ModelKind};
use xtiond::features::cph;

#[derive(clap::Args)]
pub struct Args {
    /// Model file.
    #[arg(long)]
    pub model: PathBuf,
    /// Clouds: DIR/<Label>/*.pcd.
    #[arg(long)]
    pub data: PathBuf,
    /// Passes over the data.
    #[arg(long, default_value_t = 5)]
    pub repeat: usize,
    /// Print JSON.
    #[arg(long)]
    pub json: bool,
    /// Also time the principal frame and each feature family of the model on its own.
    #[arg(long)]
    pub per_family: bool,
}

fn pct(sorted: &[f64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let i = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[i]
}

pub fn run(a: Args) -> anyhow::Result<()> {
    anyhow::ensure!(a.repeat >= 1, "--repeat must be at least 1");
    let clf = Classifier::load(&a.model)?;
    let ds = Dataset::load(&a.data).with_context(|| format!("loading {}", a.data.display()))?;
    if cfg!(debug_assertions) {
        eprintln!("warning: debug build; speed numbers come from `cargo run --release`");
    }
    // Warm-up pass.
    let mut sink = 0.0f32;
    for s in &ds.samples {
        sink += clf.predict(&s.points, &s.colors, Some(s.up)).probabilities[0];
    }
    let mut total_us = Vec::new();
    let mut feat_us = Vec::new();
    for _ in 0..a.repeat {
        for s in &ds.samples {
            let t = Instant::now();
            let p = clf.predict(&s.points, &s.colors, Some(s.up));
            total_us.push(t.elapsed().as_secs_f64() * 1e6);
            sink += p.probabilities[0];
            let t = Instant::now();
            match &clf.model().kind {
                ModelKind::Svm(m) => sink += m.features.compute(&s.points, &s.colors)[0],
                ModelKind::Trees(m) => sink += m.features.compute(&s.points, &s.colors)[0],
                ModelKind::Cph(k) => sink += cph::compute(&s.points, s.up, k.cph).values[0],
                ModelKind::Ensemble(e) => {
                    sink += e.svm.features.compute(&s.points, &s.colors)[0];
                    sink += cph::compute(&s.points, s.up, e.cph.cph).values[0];
                }
            }
            feat_us.push(t.elapsed().as_secs_f64() * 1e6);
        }
    }
    // The classification cloud (what the worker builds per cluster before the features):
    // timed here by re-voxelising each cloud at the model's leaf.
    let mut cloud_us = Vec::new();
    if let Some(leaf) = clf.leaf() {
        for _ in 0..a.repeat {
            for s in &ds.samples {
                let t = Instant::now();
                let c = xtiond::classify::cloud::voxelise(&s.points, &s.colors, leaf, Some(s.up))?;
                cloud_us.push(t.elapsed().as_secs_f64() * 1e6);
                sink += c.len() as f32;
            }
        }
    }
    cloud_us.sort_by(f64::total_cmp);
    // The forest alone on precomputed feature rows (tree models).
    let mut forest_us = Vec::new();
    if let ModelKind::Trees(m) = &clf.model().kind {
        let fast = xtiond::classify::trees::FastForest::new(m);
        let rows: Vec<Vec<f32>> = ds
            .samples
            .iter()
            .map(|s| m.features.compute(&s.points, &s.colors))
            .collect();
        for _ in 0..a.repeat {
            for r in &rows {
                let t = Instant::now();
                sink += fast.probabilities(r)[0];
                forest_us.push(t.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
    forest_us.sort_by(f64::total_cmp);
    let families = if a.per_family {
        per_family(&clf, &ds, a.repeat, &mut sink)
    } else {
        Vec::new()
    };
    std::hint::black_box(sink);
    total_us.sort_by(f64::total_cmp);
    feat_us.sort_by(f64::total_cmp);
    let mut npts: Vec<usize> = ds.samples.iter().map(|s| s.points.len()).collect();
    npts.sort();
    let kind = match &clf.model().kind {
        ModelKind::Svm(m) => format!("svm {}", m.features),
        ModelKind::Trees(m) => format!(
            "trees {} × (max_features {}, min_leaf {}), {} features {}",
            m.trees.len(),
            m.params.features_per_split(m.n_features),
            m.params.min_leaf,
            m.n_features,
            m.features
        ),
        ModelKind::Cph(k) => format!("cph {}x{} k={}", k.cph.slices, k.cph.bins, k.k),
        ModelKind::Ensemble(e) => format!(
            "ensemble {:.2}·svm {} + {:.2}·cph {}x{} k={}",
            e.svm_weight,
            e.svm.features,
            1.0 - e.svm_weight,
            e.cph.cph.slices,
            e.cph.cph.bins,
            e.cph.k
        ),
    };
    if a.json {
        println!(
            "{}",
            serde_json::json!({
                "model": a.model.display().to_string(), "kind": kind,
                "clusters": ds.samples.len(), "repeat": a.repeat,
                "median_points": npts[npts.len() / 2],
                "total_us": {"median": pct(&total_us, 0.5), "p99": pct(&total_us, 0.99)},
                "features_us": {"median": pct(&feat_us, 0.5), "p99": pct(&feat_us, 0.99)},
                "cloud_us": {"median": pct(&cloud_us, 0.5), "p99": pct(&cloud_us, 0.99)},
                "forest_us": {"median": pct(&forest_us, 0.5), "p99": pct(&forest_us, 0.99)},
                "load_average": load_average(),
                "release": !cfg!(debug_assertions),
                "per_family_us": families.iter().map(|(n, m)| (n.clone(), *m)).collect::<std::collections::BTreeMap<_, _>>(),
            })
        );
    } else {
        println!(
            "bench classify: {kind}, {} clusters × {} (median {} points)",
            ds.samples.len(),
            a.repeat,
            npts[npts.len() / 2]
        );
        println!(
            "  features + prediction: median {:.1} µs, p99 {:.1} µs",
            pct(&total_us, 0.5),
            pct(&total_us, 0.99)
        );
        println!(
            "  features alone:        median {:.1} µs, p99 {:.1} µs",
            pct(&feat_us, 0.5),
            pct(&feat_us, 0.99)
        );
        if !forest_us.is_empty() {
            println!(
                "  forest alone (features precomputed): median {:.1} µs, p99 {:.1} µs",
                pct(&forest_us, 0.5),
                pct(&forest_us, 0.99)
            );
        }
        if !cloud_us.is_empty() {
            println!(
                "  classification cloud (voxelise at the model's leaf, not included above): median {:.1} µs, p99 {:.1} µs",
                pct(&cloud_us, 0.5),
                pct(&cloud_us, 0.99)
            );
        }
        if !families.is_empty() {
            let parts: Vec<String> = families
                .iter()
                .map(|(n, m)| format!("{n} {m:.1}"))
                .collect();
            println!("  per family, median µs: {}", parts.join(", "));
        }
        if let Some(l) = load_average() {
            println!("  load average (1 min) at the end: {l:.2}");
        }
    }
    Ok(())
}

/// Median time (µs) of the principal frame (`frame`) and of each family of the model's feature
/// set on an already prepared cloud.
fn per_family(clf: &Classifier, ds: &Dataset, repeat: usize, sink: &mut f32) -> Vec<(String, f64)> {
    use xtiond::features::{FeatureSet, Prepared};
    let set = match &clf.model().kind {
        ModelKind::Svm(m) => m.features.clone(),
        ModelKind::Trees(m) => m.features.clone(),
        ModelKind::Ensemble(e) => e.svm.features.clone(),
        ModelKind::Cph(_) => return Vec::new(),
    };
    let mut out = Vec::new();
    let mut frame = Vec::new();
    for _ in 0..repeat {
        for s in &ds.samples {
            let t = Instant::now();
            let p = Prepared::new(&s.points, &s.colors);
            frame.push(t.elapsed().as_secs_f64() * 1e6);
            *sink += p.lo[0];
        }
    }
    frame.sort_by(f64::total_cmp);
    out.push(("frame".to_string(), pct(&frame, 0.5)));
    let prepared: Vec<Prepared> = ds
        .samples
        .iter()
        .map(|s| Prepared::new(&s.points, &s.colors))
        .collect();
    for &f in set.families() {
        let one = match FeatureSet::new(vec![f]) {
            Ok(one) => one,
            Err(_) => continue,
        };
        let mut us = Vec::new();
        for _ in 0..repeat {
            for p in &prepared {
                let t = Instant::now();
                let v = one.compute_prepared(p);
                us.push(t.elapsed().as_secs_f64() * 1e6);
                *sink += v[0];
            }
        }
        us.sort_by(f64::total_cmp);
        out.push((format!("{f:?}"), pct(&us, 0.5)));
    }
    out
}

/// The 1-minute load average (Linux), to judge a shared machine's numbers.
fn load_average() -> Option<f64> {
    std::fs::read_to_string("/proc/loadavg")
        .ok()?
        .split_whitespace()
        .next()?
        .parse()
        .ok()
}
