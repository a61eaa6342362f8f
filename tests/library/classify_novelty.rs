//! The open world on real data (skips without ../shared): placements as the atwork files record
//! them, the unknown-object hypothesis's calibrated rate on held-out placements, unknown
//! objects held still through the daemon's own stages, known objects still named, and model
//! files with and without the hypothesis.

use crate::common;
use crate::common::fixture;
use std::path::PathBuf;
use xtiond::classify::dataset::Dataset;
use xtiond::classify::evaluate::predict_dataset;
use xtiond::classify::novelty::Novelty;
use xtiond::classify::placement::{grouped_folds, placement_groups, PLACEMENT_GAP};
use xtiond::classify::train::novelty_rows;
use xtiond::classify::{Classifier, Model};
use xtiond::config::Config;
use xtiond::daemon::worker::Stages;
use xtiond::formats::import::{import, ImportOptions};
use xtiond::formats::recording::RecordingReader;
use xtiond::track::multipass::view_keys;
use xtiond::track::Tracker;
use xtiond::RawFrame;

fn centroid(p: &[[f32; 3]]) -> [f32; 3] {
    let n = p.len().max(1) as f32;
    let mut c = [0.0f32; 3];
    for q in p {
        for k in 0..3 {
            c[k] += q[k] / n;
        }
    }
    c
}

fn number(p: &std::path::Path) -> u64 {
    p.file_stem().unwrap().to_str().unwrap().parse().unwrap()
}

#[test]
fn placements_of_the_real_atwork_files_are_runs_of_still_frames() {
    let Some(atwork) = xtiond::formats::datasets::dataset("atwork") else {
        return;
    };
    for split in ["training", "dev"] {
        let ds = Dataset::load(&atwork.join(split)).unwrap();
        let g = placement_groups(&ds);
        let mut per_class = vec![std::collections::BTreeSet::new(); ds.classes.len()];
        for i in 0..ds.samples.len() {
            per_class[ds.samples[i].label].insert(g[i]);
            if i == 0 {
                continue;
            }
            let (a, b) = (&ds.samples[i - 1], &ds.samples[i]);
            let step = {
                let (p, q) = (centroid(&a.points), centroid(&b.points));
                ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
            };
            let same_run = a.label == b.label && number(&b.path) == number(&a.path) + 1;
            // The definition: one placement = consecutive numbers of one class, steps < 15 mm.
            assert_eq!(
                g[i] == g[i - 1],
                same_run && step <= PLACEMENT_GAP,
                "{split}: {} -> {} step {step}",
                a.path.display(),
                b.path.display()
            );
        }
        let counts: Vec<usize> = per_class.iter().map(|s| s.len()).collect();
        eprintln!("{split}: placements per class {counts:?}");
        // A few placements per class (atwork records each as a short run of files): most
        // classes more than one, none of the objects that are not profiles more than six.
        let several = counts.iter().filter(|&&c| c >= 2).count();
        assert!(several * 10 >= counts.len() * 9, "{split}: {counts:?}");
        for (c, n) in ds.classes.iter().zip(&counts) {
            if !c.contains("Profile") {
                assert!((1..=6).contains(n), "{split}: {c} has {n} placements");
            }
        }
    }
}

#[test]
fn novelty_calls_known_objects_at_new_placements_unknown_at_about_its_rate() {
    let Some(atwork) = xtiond::formats::datasets::dataset("atwork") else {
        return;
    };
    let ds = Dataset::load(&atwork.join("training")).unwrap();
    let rows = novelty_rows(&ds);
    let labels: Vec<usize> = ds.samples.iter().map(|s| s.label).collect();
    let groups = placement_groups(&ds);
    let k = ds.classes.len();
    for rate in [0.02, 0.1] {
        let (mut flagged, mut total) = (0usize, 0usize);
        for seed in 0..3 {
            let folds = grouped_folds(&labels, &groups, k, 5, seed);
            for f in 0..5 {
                let tr: Vec<usize> = (0..rows.len()).filter(|&i| folds[i] != f).collect();
                let nv = Novelty::fit(
                    &tr.iter().map(|&i| rows[i]).collect::<Vec<_>>(),
                    &tr.iter().map(|&i| labels[i]).collect::<Vec<_>>(),
                    &tr.iter().map(|&i| groups[i]).collect::<Vec<_>>(),
                    None,
                    k,
                    rate,
                    0.81,
                )
                .unwrap()
                .0;
                for i in (0..rows.len()).filter(|&i| folds[i] == f) {
                    let s = nv.scores(&rows[i])[labels[i]];
                    flagged += (nv.p_value(s) < rate) as usize;
                    total += 1;
                }
            }
        }
        let measured = flagged as f64 / total as f64;
        eprintln!(
            "novelty rate {rate}: held-out placements flagged {measured:.3} ({flagged}/{total})"
        );
        // Placements are few and their clouds near-identical, so the rate is measured in whole
        // placements: within a factor of 2.5 of the rate asked for.
        assert!(
            measured <= 2.5 * rate && measured >= rate / 2.5,
            "rate {rate}: measured {measured}"
        );
    }
}

/// Per track: label after 1 pass, after the last, and the last probability.
type HeldStill = Vec<(Option<usize>, Option<usize>, f32)>;

/// Plays every frame of `frames` (PCD scenes) `repeat` times through the daemon's stages
/// with the default model, tracks reset between frames; returns per track its label after 1
/// pass and after `repeat`, with the probability, and the model's class count.
fn held_still(frames: &[PathBuf], repeat: usize) -> (HeldStill, usize) {
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("scenes.xrec");
    let opts = ImportOptions {
        write_labels: false,
        ..ImportOptions::default()
    };
    import(frames, &rec, &opts).unwrap();
    let mut cfg = Config::default();
    cfg.classify.model = Some(fixture("default.model.json"));
    let mut stages = Stages::new(&cfg).unwrap();
    let k = stages.label_names().len();
    let mut reader = RecordingReader::open(&rec).unwrap();
    let mut frame = RawFrame::boxed_zeroed();
    let mut out = Vec::new();
    while reader.read_frame_into(&mut frame).unwrap().is_some() {
        stages.tracker.clear();
        let (_, first) = stages.process(&frame).unwrap();
        let mut last = first.clone();
        for _ in 1..repeat {
            last = stages.process(&frame).unwrap().1;
        }
        for t in &last {
            let at1 = first.iter().find(|f| f.id == t.id).and_then(|f| f.label);
            out.push((at1, t.label, t.probability));
        }
    }
    (out, k)
}

#[test]
fn unknown_objects_held_still_for_40_frames_are_not_named_and_known_ones_are() {
    let (Some(mosd), Some(pcl), Some(atwork)) = (
        xtiond::formats::datasets::dataset("mosd-test"),
        xtiond::formats::datasets::dataset("pcl-scenes"),
        xtiond::formats::datasets::dataset("atwork"),
    ) else {
        return;
    };
    let mut frames = common::pcd_files(&mosd);
    frames.push(pcl.join("milk_cartoon_all_small_clorox.pcd"));
    let (tracks, k) = held_still(&frames, 40);
    let known = |l: &Option<usize>| l.is_some_and(|l| l < k);
    let named_1 = tracks.iter().filter(|t| known(&t.0)).count();
    let named_40 = tracks.iter().filter(|t| known(&t.1)).count();
    let sure_40 = tracks.iter().filter(|t| known(&t.1) && t.2 >= 0.9).count();
    let unknown_40 = tracks
        .iter()
        .filter(|t| t.1.is_some_and(|l| l >= k))
        .count();
    eprintln!(
        "{} unknown objects held still: named after 1 pass {named_1}, after 40 {named_40} ({sure_40} at p >= 0.9), unknown after 40 {unknown_40}",
        tracks.len()
    );
    assert!(tracks.len() >= 50, "{} tracks", tracks.len());
    assert!(
        named_40 <= named_1,
        "looking longer named more: {named_1} -> {named_40}"
    );
    assert!(
        named_40 * 20 <= tracks.len(),
        "{named_40} of {} named",
        tracks.len()
    );
    assert!(sure_40 * 50 <= tracks.len(), "{sure_40} named at p >= 0.9");
    // The rest stay unclassified (no hypothesis sure enough), or are called unknown: an object
    // is called unknown only when every class it might be fits it far worse than the known
    // placements did (their expected p-value well below the rate), which some of these do.
    assert!(unknown_40 >= 1, "none called unknown");

    // Known objects (atwork clouds of placements the model never saw) held still for 40
    // passes are still named, as often as after one pass.
    let clf = Classifier::load(&fixture("default.model.json")).unwrap();
    let ds = Dataset::load(&atwork.join("dev")).unwrap();
    let res = predict_dataset(&clf, &ds).unwrap();
    let keys = view_keys(&ds);
    let t = clf.threshold().unwrap();
    let (mut right_1, mut right_40) = (0usize, 0usize);
    for ((truth, p), key) in res.iter().zip(&keys) {
        let mut tr = Tracker::new(&Config::default().track, clf.num_hypotheses());
        tr.set_unknown_hypothesis(Some(clf.classes().len()));
        let o = xtiond::track::Observation {
            position: key.centroid,
            extents: key.extents,
            points: 100,
            probabilities: Some(p.hypotheses()),
            yaw: None,
        };
        for n in 1..=40 {
            let s = tr.update(std::slice::from_ref(&o), t)[0].clone();
            if s.label == Some(*truth) {
                if n == 1 {
                    right_1 += 1;
                }
                if n == 40 {
                    right_40 += 1;
                }
            }
        }
    }
    eprintln!(
        "{} known clouds held still: right after 1 pass {right_1}, after 40 {right_40}",
        res.len()
    );
    assert!(right_40 >= right_1, "{right_1} -> {right_40}");
    assert!(
        right_40 * 10 >= res.len() * 8,
        "{right_40} of {}",
        res.len()
    );
}

#[test]
fn model_files_without_novelty_still_load_and_say_so() {
    for kind in ["svm", "cph", "paper", "demo"] {
        let name = format!("{kind}.model.json");
        let c = Classifier::load(&fixture(&name)).unwrap();
        assert!(!c.has_novelty(), "{name}");
        assert_eq!(c.num_hypotheses(), c.classes().len(), "{name}");
        let lines = c.describe_open_world().join(" ");
        assert!(
            lines.contains("no unknown-object hypothesis"),
            "{name}: {lines}"
        );
    }
    let c = Classifier::load(&fixture("default.model.json")).unwrap();
    assert!(c.has_novelty());
    assert_eq!(c.num_hypotheses(), c.classes().len() + 1);
}

#[test]
fn a_corrupt_novelty_calibration_is_refused_naming_the_file_and_the_reason() {
    let mut m = Model::load(&fixture("default.model.json")).unwrap();
    let nv = m.novelty.as_mut().unwrap();
    nv.calibration.reverse();
    let dir = tempfile::tempdir().unwrap();
    let p = dir.path().join("bad-novelty.model.json");
    m.save(&p).unwrap();
    let e = Model::load(&p).unwrap_err().to_string();
    assert!(e.contains("bad-novelty.model.json"), "{e}");
    assert!(
        e.contains("novelty calibration") && e.contains("sorted"),
        "{e}"
    );
    let mut m = Model::load(&fixture("default.model.json")).unwrap();
    m.novelty.as_mut().unwrap().rho = 2.0;
    m.save(&p).unwrap();
    let e = Model::load(&p).unwrap_err().to_string();
    assert!(e.contains("rho"), "{e}");
}
