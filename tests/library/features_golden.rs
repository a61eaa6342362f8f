//! Bit-exact regression guard for the feature families and the committed model files (skips
//! without ../shared): every value of every family (A–M and the CPH) on every atwork cloud, and
//! every probability the committed models give on them, hashed (SHA-256 over the f32 bits).
//! A refactoring of the feature code or of the model file format must leave these hashes
//! unchanged: the models in `fixtures/` and the ones users trained depend on the exact values.

use crate::common::fixture;
use sha2::{Digest, Sha256};
use xtiond::classify::dataset::Dataset;
use xtiond::classify::Classifier;
use xtiond::features::cph::{self, CphParams};
use xtiond::features::FeatureSet;

fn hex(b: &[u8]) -> String {
    b.iter().map(|x| format!("{x:02x}")).collect()
}

fn splits() -> Option<Vec<Dataset>> {
    let atwork = xtiond::formats::datasets::dataset("atwork")?;
    Some(
        ["training", "dev"]
            .iter()
            .map(|s| Dataset::load(&atwork.join(s)).expect("atwork loads"))
            .collect(),
    )
}

/// The hash of all thirteen families and the CPH on training + dev (recorded 2026-12-18 before
/// the families were renamed and their files merged).
const FEATURES_SHA256: &str = "0d5a2a6aabd4b23ee73db37dec6e2ce5a416dcfc8bfc913684867199d8afb6bd";

#[test]
fn every_feature_value_on_atwork_is_unchanged() {
    let Some(sets) = splits() else { return };
    let all = FeatureSet::parse("A,B,C,D,E,F,G,H,I,J,K,L,M").unwrap();
    let mut h = Sha256::new();
    for ds in &sets {
        for s in &ds.samples {
            for v in all.compute(&s.points, &s.colors) {
                h.update(v.to_bits().to_le_bytes());
            }
            let d = cph::compute(&s.points, s.up, CphParams::default());
            for v in d.values {
                h.update(v.to_bits().to_le_bytes());
            }
            h.update(d.yaw.to_bits().to_le_bytes());
        }
    }
    let got = hex(&h.finalize());
    assert_eq!(got, FEATURES_SHA256, "feature values changed");
}

/// Hash of the committed models' probabilities (and yaw) on training + dev (recorded
/// 2026-12-18, before the feature families were renamed).
const MODELS: [(&str, &str); 4] = [
    (
        "paper.model.json",
        "9eb9d53d5d345b16fd29f77b4c650b0dc4304c929672da048b4f885389316a7e",
    ),
    (
        "svm.model.json",
        "e65bc4021cb5e1d13fdf754acd7270fb24e49ea6f583477e7a5a1756412e5b89",
    ),
    (
        "cph.model.json",
        "ab555a502b65bf9897996fdee6943baf2520a84af271321e777155c91549fd96",
    ),
    (
        "default.model.json",
        "7b59be79bc6c55740adedb73bd9128a0547c809b5112dc90589360164ef9dba1",
    ),
];

#[test]
fn committed_models_predict_exactly_as_before() {
    let Some(sets) = splits() else { return };
    let mut bad = Vec::new();
    for (name, want) in MODELS {
        let clf = Classifier::load(&fixture(name)).expect("committed model loads");
        let mut h = Sha256::new();
        for ds in &sets {
            for s in &ds.samples {
                let p = clf.predict(&s.points, &s.colors, Some(s.up));
                for v in &p.probabilities {
                    h.update(v.to_bits().to_le_bytes());
                }
                h.update(p.yaw.unwrap_or(f32::NAN).to_bits().to_le_bytes());
            }
        }
        let got = hex(&h.finalize());
        if got != want {
            bad.push(format!("{name}: {got}"));
        }
    }
    assert!(bad.is_empty(), "predictions changed: {bad:?}");
}

/// Hash of the classification clouds (points and colours, 2.5 mm lattice on the table normal)
/// of every cluster of every frame of `fixtures/table.xrec` (recorded 2026-12-18, before the
/// lattice arithmetic moved to `geometry::vec3`).
const CLOUDS_SHA256: &str = "66a7c49c27d7a7e2fc9590db26031b21b87e4a4dd32ccfaf43f6a20a5570aa6a";

#[test]
fn classification_clouds_of_the_fixture_are_unchanged() {
    use xtiond::formats::recording::RecordingReader;
    use xtiond_client::frame::RawFrame;
    let mut cfg = xtiond::config::Config::default().segment;
    // the crop box the hash was recorded with (the organized method then shared the paper's;
    // its own, wider box fits the support plane on more of the table)
    (cfg.organized.crop_min, cfg.organized.crop_max) = (cfg.crop_min, cfg.crop_max);
    let mut seg = xtiond::pipeline::Segmenter::new(&cfg).unwrap();
    let mut r = RecordingReader::open(fixture("table.xrec")).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut h = Sha256::new();
    let mut clouds = 0;
    let mut tables = xtiond::pipeline::ViewTables::default();
    while r.read_frame_into(&mut f).unwrap().is_some() {
        let view = tables.view(&f).unwrap();
        let s = seg.segment_view(&view).unwrap();
        let up = s.plane.map(|p| [p[0], p[1], p[2]]);
        for c in &s.clusters {
            let cloud = xtiond::classify::cloud::from_view(&view, &c.indices, 0.0025, up).unwrap();
            for (p, col) in cloud.points.iter().zip(&cloud.colors) {
                for v in p {
                    h.update(v.to_bits().to_le_bytes());
                }
                h.update(col);
            }
            clouds += 1;
        }
    }
    assert!(clouds >= 20, "{clouds} clouds");
    assert_eq!(
        hex(&h.finalize()),
        CLOUDS_SHA256,
        "classification clouds changed"
    );
}

#[test]
fn family_names_and_their_letters_are_one_set() {
    use xtiond::features::Family;
    let letters = FeatureSet::parse("A,B,C,G,H").unwrap();
    let names =
        FeatureSet::parse("extents,packed_colour,count,damped_chromaticity,radial").unwrap();
    assert_eq!(letters, names);
    assert_eq!(FeatureSet::parse("ABCGH").unwrap(), names);
    assert_eq!(FeatureSet::parse("radial+Count, a b g").unwrap(), names);
    assert_eq!(
        names.to_string(),
        "extents,packed_colour,count,damped_chromaticity,radial"
    );
    for (i, f) in Family::ALL.iter().enumerate() {
        assert_eq!(f.letter(), (b'A' + i as u8) as char);
        assert_eq!(Family::from_name(f.name()), Some(*f));
        // Written by name, read by name or by letter (model files before the names).
        let json = serde_json::to_string(f).unwrap();
        assert_eq!(json, format!("\"{}\"", f.name()));
        let back: Family = serde_json::from_str(&format!("\"{}\"", f.letter())).unwrap();
        assert_eq!(back, *f);
    }
    let e = FeatureSet::parse("extents,colour").unwrap_err().to_string();
    assert!(
        e.contains("\"colour\"") && e.contains("packed_colour (B)"),
        "{e}"
    );
    assert!(FeatureSet::parse("A,X").is_err());
}
