//! Training sources: several `--data` folders and a `--site` read as one dataset (classes
//! united, placements never joined across folders), and a model taught in place whose
//! threshold and unknown-object calibration come from the site's placements only.

use std::path::{Path, PathBuf};
use xtiond::classify::dataset::{Dataset, DatasetError, SourceRole};
use xtiond::classify::placement::placement_groups;
use xtiond::classify::train::{self, Kind, Selection, TrainConfig};
use xtiond::classify::Classifier;
use xtiond::features::FeatureSet;
use xtiond::geometry::pointcloud::PointCloud;

/// A box of `size` (m) and colour, its centre at `at`, sampled on a 2.5 mm lattice on its top
/// and two sides, with a little per-file jitter of the colour.
fn cloud(size: [f32; 3], colour: [u8; 3], at: [f32; 3], jitter: u8) -> PointCloud {
    let leaf = 0.0025;
    let n = |v: f32| (v / leaf).round().max(1.0) as i32;
    let (nx, ny, nz) = (n(size[0]), n(size[1]), n(size[2]));
    let mut points = Vec::new();
    for i in 0..nx {
        for j in 0..ny {
            for k in 0..nz {
                let surface = k == nz - 1 || i == 0 || j == 0;
                if surface {
                    points.push([
                        at[0] + i as f32 * leaf - size[0] / 2.0,
                        at[1] + j as f32 * leaf - size[1] / 2.0,
                        at[2] + k as f32 * leaf,
                    ]);
                }
            }
        }
    }
    let c = colour.map(|v| v.saturating_add(jitter));
    PointCloud {
        colors: vec![c; points.len()],
        width: points.len() as u32,
        height: 1,
        labels: None,
        points,
    }
}

/// Writes `DIR/<class>/<n>.pcd` for each class: `placements` runs of `per` consecutive files,
/// each run at its own spot on the table.
fn write_source(dir: &Path, classes: &[(&str, [f32; 3], [u8; 3])], placements: usize, per: usize) {
    for (ci, (name, size, colour)) in classes.iter().enumerate() {
        let d = dir.join(name);
        std::fs::create_dir_all(&d).unwrap();
        for p in 0..placements {
            for f in 0..per {
                let at = [0.6 + 0.1 * p as f32, -0.2 + 0.1 * ci as f32, 0.05];
                let c = cloud(*size, *colour, at, (f * 3 + p) as u8);
                let n = p * per + f;
                xtiond::formats::pcd::write(
                    d.join(format!("{n}.pcd")),
                    &c,
                    xtiond::formats::pcd::DataKind::Ascii,
                )
                .unwrap();
            }
        }
    }
}

const NUT: (&str, [f32; 3], [u8; 3]) = ("Nut", [0.03, 0.03, 0.012], [120, 120, 125]);
const TUBE: (&str, [f32; 3], [u8; 3]) = ("Tube", [0.06, 0.015, 0.015], [200, 200, 200]);
const BOX: (&str, [f32; 3], [u8; 3]) = ("Box", [0.08, 0.05, 0.03], [30, 60, 180]);

#[test]
fn sources_unite_their_classes_and_never_share_a_placement() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b) = (tmp.path().join("library"), tmp.path().join("cell"));
    // The same file names at the same spots in both folders: only the folder tells them apart.
    write_source(&a, &[NUT, TUBE], 2, 4);
    write_source(&b, &[TUBE, BOX], 2, 4);
    let ds = Dataset::load_sources(&[(a.clone(), SourceRole::Data), (b.clone(), SourceRole::Site)])
        .unwrap();
    assert_eq!(ds.classes, vec!["Box", "Nut", "Tube"]);
    assert_eq!(ds.samples.len(), 32);
    assert_eq!(ds.sources.len(), 2);
    assert_eq!(ds.sources[1].role, SourceRole::Site);
    assert!(ds.has_site());
    let groups = placement_groups(&ds);
    let tube = ds.classes.iter().position(|c| c == "Tube").unwrap();
    let of = |src: usize| -> std::collections::BTreeSet<usize> {
        (0..ds.samples.len())
            .filter(|&i| ds.samples[i].source == src && ds.samples[i].label == tube)
            .map(|i| groups[i])
            .collect()
    };
    assert_eq!(of(0).len(), 2, "two placements of the tube in the library");
    assert_eq!(of(1).len(), 2, "two placements of the tube in the cell");
    assert!(
        of(0).is_disjoint(&of(1)),
        "a placement spans two sources: {:?} / {:?}",
        of(0),
        of(1)
    );
    // Labels follow the united class list.
    for s in &ds.samples {
        let folder = s.path.parent().unwrap().file_name().unwrap();
        assert_eq!(ds.classes[s.label], folder.to_string_lossy());
    }
    // The dataset's hash covers both sources and differs from either alone.
    let alone = Dataset::load(&a).unwrap();
    assert_ne!(ds.hash, alone.hash);
    assert_eq!(ds.sources[0].hash, alone.hash);
    // One source is that source's dataset unchanged.
    let one = Dataset::load_sources(&[(a.clone(), SourceRole::Data)]).unwrap();
    assert_eq!(one.hash, alone.hash);
    assert!(!one.has_site());
    // The same folder twice is refused, naming both spellings.
    let again = a.join("..").join("library");
    match Dataset::load_sources(&[(a.clone(), SourceRole::Data), (again, SourceRole::Site)]) {
        Err(DatasetError::Sources(m)) => assert!(m.contains("same folder"), "{m}"),
        other => panic!("expected a sources error, got {other:?}"),
    }
}

fn quick(kind: Kind) -> TrainConfig {
    let mut c = TrainConfig::paper(FeatureSet::parse("A,C,G").unwrap());
    c.kind = kind;
    c.trees = 20;
    c.folds = 2;
    c.cv_repeats = 2;
    c.grouped = true;
    c.selection = Selection::Robot;
    c.max_features_grid = vec![0];
    c.min_leaf_grid = vec![1];
    c
}

#[test]
fn a_model_taught_in_place_is_calibrated_on_the_site_and_records_its_sources() {
    let tmp = tempfile::tempdir().unwrap();
    let (lib, cell) = (tmp.path().join("library"), tmp.path().join("cell"));
    write_source(&lib, &[NUT, TUBE, BOX], 3, 4);
    write_source(&cell, &[NUT, TUBE, BOX], 2, 3);
    let ds = Dataset::load_sources(&[
        (lib.clone(), SourceRole::Data),
        (cell.clone(), SourceRole::Site),
    ])
    .unwrap();
    let cfg = quick(Kind::Trees);
    let (model, results) = train::train(&ds, &cfg, &mut |_, _| {}).unwrap();
    let site_clouds = ds.site_mask().iter().filter(|&&s| s).count();
    assert_eq!(site_clouds, 18);
    // The threshold was fitted on the site's out-of-fold scores only (one per repeat).
    let cal = model.calibration.as_ref().unwrap();
    assert_eq!(cal.n, site_clouds * cfg.cv_repeats);
    // So was the unknown-object calibration: the site's clouds, each held out by placement.
    let nv = model.novelty.as_ref().unwrap();
    assert_eq!(nv.calibration.len(), site_clouds);
    // The held-out tracks the training report prints are the site's.
    let (h, _, of) = train::held_out_hypotheses(&ds, &model, &results).unwrap();
    assert_eq!(h.len(), site_clouds * cfg.cv_repeats);
    assert!(of.iter().all(|&i| ds.samples[i].source == 1));
    // Without a site the same data calibrates on every cloud.
    let mut all = ds.clone();
    all.sources[1].role = SourceRole::Data;
    let (m2, _) = train::train(&all, &cfg, &mut |_, _| {}).unwrap();
    assert_eq!(m2.calibration.unwrap().n, ds.samples.len() * cfg.cv_repeats);
    assert_eq!(m2.novelty.unwrap().calibration.len(), ds.samples.len());
    // The model names its sources, with their roles and hashes, through a save and a load.
    let path: PathBuf = tmp.path().join("m.json");
    model.save(&path).unwrap();
    let back = Classifier::load(&path).unwrap();
    let srcs = &back.model().training.sources;
    assert_eq!(srcs.len(), 2);
    assert_eq!(srcs[0].role, SourceRole::Data);
    assert_eq!(srcs[1].role, SourceRole::Site);
    assert_eq!(srcs[1].path, cell.display().to_string());
    assert_eq!(srcs[0].hash, Dataset::load(&lib).unwrap().hash);
    assert_eq!(srcs[1].per_class.values().sum::<usize>(), site_clouds);
}
