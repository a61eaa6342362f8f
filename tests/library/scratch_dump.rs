//! SCRATCH (not committed): dump per-cloud features for analysis.
use std::io::Write;
use xtiond::classify::dataset::Dataset;
use xtiond::classify::train::placement_groups;
use xtiond::classify::Classifier;
use xtiond::features::FeatureSet;

fn row(w: &mut impl Write, set: &str, class: &str, group: &str, path: &str, f: &[f32], p: &[f32]) {
    let fs: Vec<String> = f.iter().map(|v| format!("{v}")).collect();
    let ps: Vec<String> = p.iter().map(|v| format!("{v:.5}")).collect();
    writeln!(
        w,
        "{set}\t{class}\t{group}\t{path}\t{}\t{}",
        fs.join(","),
        ps.join(",")
    )
    .unwrap();
}

#[test]
#[ignore]
fn scratch_dump() {
    let all = FeatureSet::parse("A,B,C,D,E,F,G,H,I,J,K,L,M").unwrap();
    let clf = Classifier::load(&crate::common::fixture("default.model.json")).unwrap();
    let mut w = std::io::BufWriter::new(std::fs::File::create("/tmp/ana/feat.tsv").unwrap());
    writeln!(w, "# names {}", all.names().join(",")).unwrap();
    let atwork = std::path::PathBuf::from("/work/shared/datasets/atwork");
    for split in ["training", "dev"] {
        let ds = Dataset::load(&atwork.join(split)).unwrap();
        let g = placement_groups(&ds);
        for (i, s) in ds.samples.iter().enumerate() {
            let f = all.compute(&s.points, &s.colors);
            let p = clf.predict(&s.points, &s.colors, Some(s.up));
            row(
                &mut w,
                split,
                &ds.classes[s.label],
                &g[i].to_string(),
                &s.path.display().to_string(),
                &f,
                &p.probabilities,
            );
        }
    }
    let cfg = xtiond::config::SegmentConfig::default();
    let mut seg = xtiond::pipeline::Segmenter::new(&cfg).unwrap();
    for set in ["mosd", "mosd-test", "pcl-scenes"] {
        let dir = std::path::PathBuf::from("/work/shared/datasets").join(set);
        let mut files: Vec<_> = std::fs::read_dir(&dir)
            .unwrap()
            .map(|e| e.unwrap().path())
            .filter(|p| p.extension().is_some_and(|e| e == "pcd"))
            .collect();
        files.sort();
        for f in files {
            let cloud = xtiond::formats::pcd::read(&f).unwrap();
            let r = match seg.segment_cloud(&cloud) {
                Ok(r) => r,
                Err(e) => {
                    eprintln!("{}: {e}", f.display());
                    continue;
                }
            };
            let up = r.plane.map(|p| [p[0], p[1], p[2]]);
            for c in &r.clusters {
                let cc =
                    xtiond::classify::cloud::from_cloud(&cloud, &c.indices, 0.0025, up).unwrap();
                let fe = all.compute(&cc.points, &cc.colors);
                let p = clf.predict(&cc.points, &cc.colors, up);
                row(
                    &mut w,
                    set,
                    "unknown",
                    &format!("{}#{}", f.file_stem().unwrap().to_string_lossy(), c.id),
                    &f.display().to_string(),
                    &fe,
                    &p.probabilities,
                );
            }
        }
    }
}
