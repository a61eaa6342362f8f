//! `xtiond eval --model M --scenes REC.xrec --repeat K [--truth T.json]`: every frame of a
//! recording played K times in a row through the daemon's own stages (segment → classify →
//! track, `daemon::worker::Stages`, with the daemon's configuration and decision threshold),
//! the tracks reset between frames: what a robot gets from a still scene it watches for K
//! frames, with every frame identical (the worst case of correlated passes).
//!
//! Counted after p passes (p in 1, 2, 3, 5, 10, 20, 40, … up to K, and K): the tracks published
//! with a known label, with a wrong one, as "unknown object" and as "unclassified". Without
//! `--truth` every known label is wrong (a recording of objects the model does not know).
//! With it, a track is matched to the nearest truth object (visible centroid) within the
//! tracker's gate: a known label is right when it names that object; tracks matching no truth
//! object, or one whose name is not a class of the model, are unknown objects.

use super::Args;
use anyhow::Context;
use std::collections::BTreeMap;
use std::path::Path;
use xtiond::classify::Classifier;
use xtiond::config::Config;
use xtiond::daemon::worker::Stages;
use xtiond::formats::recording::RecordingReader;
use xtiond::RawFrame;

/// The passes at which counts are reported, up to `k`.
pub fn report_points(k: usize) -> Vec<usize> {
    let mut v: Vec<usize> = [1, 2, 3, 5, 10, 20, 40, 100, 200, 500, 1000]
        .into_iter()
        .filter(|&p| p <= k)
        .collect();
    if v.last() != Some(&k) {
        v.push(k);
    }
    v
}

/// Counts of a scenes run (serialised as `xtiond eval --scenes --json` prints it).
#[derive(Debug, Default, serde::Serialize)]
pub struct ScenesReport {
    pub recording: String,
    pub frames: usize,
    pub repeat: usize,
    /// Tracks (objects) over all frames, counted once per frame.
    pub tracks: usize,
    pub truth: bool,
    pub labelled_after: BTreeMap<usize, usize>,
    pub wrong_after: BTreeMap<usize, usize>,
    pub unknown_after: BTreeMap<usize, usize>,
    pub unclassified_after: BTreeMap<usize, usize>,
    /// Known labels published after the last pass, per class name.
    pub labels_at_end: BTreeMap<String, usize>,
}

pub fn run(a: &Args, _clf: &Classifier, rec: &Path) -> anyhow::Result<()> {
    anyhow::ensure!(
        (1..=100_000).contains(&a.repeat),
        "--repeat {} outside 1..=100000",
        a.repeat
    );
    let mut cfg = match &a.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    cfg.classify.model = a.model.clone();
    if let Some(t) = a.threshold {
        cfg.classify.threshold = t;
    }
    let truth = match &a.truth {
        Some(p) => Some(xtiond::synth::read_truth(p)?),
        None => None,
    };
    let r = evaluate(&cfg, rec, a.repeat, truth.as_ref())?;
    if a.json {
        println!("{}", serde_json::to_string_pretty(&r)?);
        return Ok(());
    }
    println!(
        "{}: {} frames x {} passes, {} tracks{}",
        r.recording,
        r.frames,
        r.repeat,
        r.tracks,
        if r.truth {
            " (with truth)"
        } else {
            " (no truth: every known label is wrong)"
        }
    );
    println!(
        "  {:>6} {:>9} {:>7} {:>8} {:>13}",
        "passes", "labelled", "wrong", "unknown", "unclassified"
    );
    for p in r.labelled_after.keys() {
        let pct = |v: usize| 100.0 * v as f64 / r.tracks.max(1) as f64;
        println!(
            "  {:>6} {:>5} ({:>4.1} %) {:>3} ({:>4.1} %) {:>4} {:>6}",
            p,
            r.labelled_after[p],
            pct(r.labelled_after[p]),
            r.wrong_after[p],
            pct(r.wrong_after[p]),
            r.unknown_after[p],
            r.unclassified_after[p]
        );
    }
    Ok(())
}

/// Plays `rec` through the stages of `cfg` (see the module docs).
pub fn evaluate(
    cfg: &Config,
    rec: &Path,
    repeat: usize,
    truth: Option<&xtiond::synth::Truth>,
) -> anyhow::Result<ScenesReport> {
    let mut stages = Stages::new(cfg)?;
    let classes = stages.label_names();
    let k = classes.len();
    let mut reader =
        RecordingReader::open(rec).with_context(|| format!("opening {}", rec.display()))?;
    let points = report_points(repeat);
    let mut r = ScenesReport {
        recording: rec.display().to_string(),
        repeat,
        truth: truth.is_some(),
        ..ScenesReport::default()
    };
    for &p in &points {
        for m in [
            &mut r.labelled_after,
            &mut r.wrong_after,
            &mut r.unknown_after,
            &mut r.unclassified_after,
        ] {
            m.insert(p, 0);
        }
    }
    let mut frame = RawFrame::boxed_zeroed();
    while reader
        .read_frame_into(&mut frame)
        .with_context(|| format!("reading {}", rec.display()))?
        .is_some()
    {
        r.frames += 1;
        stages.tracker.clear();
        let mut seen = std::collections::BTreeSet::new();
        for pass in 1..=repeat {
            let (_, tracks) = stages
                .process(&frame)
                .with_context(|| format!("frame {} of {}", r.frames, rec.display()))?;
            for t in &tracks {
                seen.insert(t.id);
            }
            if !points.contains(&pass) {
                continue;
            }
            for t in &tracks {
                match t.label {
                    Some(l) if l < k => {
                        *r.labelled_after.get_mut(&pass).unwrap() += 1;
                        let right = truth
                            .and_then(|tr| matched(tr, t.position, cfg.track.gate))
                            .is_some_and(|name| name == classes[l]);
                        if !right {
                            *r.wrong_after.get_mut(&pass).unwrap() += 1;
                        }
                        if pass == repeat {
                            *r.labels_at_end.entry(classes[l].clone()).or_default() += 1;
                        }
                    }
                    Some(_) => *r.unknown_after.get_mut(&pass).unwrap() += 1,
                    None => *r.unclassified_after.get_mut(&pass).unwrap() += 1,
                }
            }
        }
        r.tracks += seen.len();
    }
    Ok(r)
}

/// The name of the truth object whose visible centroid is nearest `p`, within `gate` (m).
fn matched(t: &xtiond::synth::Truth, p: [f32; 3], gate: f32) -> Option<&str> {
    t.objects
        .iter()
        .map(|o| {
            let d: f64 = (0..3)
                .map(|i| (o.visible_centroid[i] - p[i] as f64).powi(2))
                .sum::<f64>()
                .sqrt();
            (d, o.name.as_str())
        })
        .filter(|(d, _)| *d <= gate as f64)
        .min_by(|a, b| a.0.total_cmp(&b.0))
        .map(|(_, n)| n)
}
