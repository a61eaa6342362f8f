//! Quality floors on the shared mOSD frames (skips when ../shared is absent) with the scoring
//! rule of the PCL baseline (plus `over1` and the overlap P/R/F), for both segmentation
//! methods, plus the pcl-scenes milk frame (stored y-up, z-negative).

use crate::common;
use xtiond::config::{SegmentConfig, SegmentMethod};
use xtiond::formats::datasets::dataset;
use xtiond::pipeline::quality::{score, Quality};
use xtiond::pipeline::Segmenter;

/// Floors per method and frame set (measured values in docs/segmentation.md): recall at
/// least, over-segmentations (`over`, or `over1` for the organized method) and
/// under-segmentations at most.
struct Floor {
    recall: f64,
    max_over: u32,
    max_under: u32,
}

/// The paper's pipeline on the 12 mOSD frames (it equals the PCL baseline: 27/32).
const EUCLIDEAN_MOSD: Floor = Floor {
    recall: 0.8,
    max_over: 3,
    max_under: 4,
};
/// The organized method with its default segment-level cues (measured 32/32, over1 0, under
/// 0; the pixel rules alone 31/32): every object.
const ORGANIZED_MOSD: Floor = Floor {
    recall: 1.0,
    max_over: 0,
    max_under: 0,
};
/// The organized method on the 13 cluttered frames (measured 69/69, over1 1, under 2 with
/// the default cues, 67/69, 2, 2 without; the PCL baseline finds 30/69).
const ORGANIZED_MOSD_TEST: Floor = Floor {
    recall: 0.97,
    max_over: 2,
    max_under: 2,
};

/// Segment every frame of `set` and score it; None (and a SKIP line) without ../shared.
fn score_set(set: &str, cfg: &SegmentConfig) -> Option<Quality> {
    let dir = dataset(set)?;
    let files = common::pcd_files(&dir);
    assert!(!files.is_empty(), "no PCD frames in {}", dir.display());
    let mut seg = Segmenter::new(cfg).unwrap();
    seg.set_label_image(true);
    let mut total = Quality::default();
    for f in &files {
        let cloud = xtiond::formats::pcd::read(f).unwrap();
        let gt = cloud.labels.as_ref().expect("mOSD frames carry labels");
        let r = seg.segment_cloud(&cloud).unwrap();
        assert_eq!(r.method, Some(cfg.method));
        // the support plane faces the camera and lies below it (y down: normal has -y)
        let p = r.plane.expect("a table in every frame");
        assert!(p[3] > 0.3 && p[1] < -0.3, "{}: plane {p:?}", f.display());
        let (_, _, ids) = r.label_image.as_ref().unwrap();
        let q = score(&cloud.points, gt, ids);
        // the per-point labels, the label image and the clusters' pixels say the same
        let pl = seg.point_labels();
        assert!(pl.iter().zip(ids).all(|(&a, &b)| a == b as u32));
        for c in &r.clusters {
            assert_eq!(c.indices.len() as u32, c.pixels);
            assert!(c.indices.iter().all(|&i| pl[i as usize] == c.id));
        }
        eprintln!(
            "{}: objects {} matched {} over {} (one-part {}) under {} clusters {}",
            f.file_name().unwrap().to_string_lossy(),
            q.objects,
            q.matched,
            q.over_seg,
            q.over_seg_one_part,
            q.under_seg,
            q.clusters
        );
        total.add(&q);
    }
    eprintln!(
        "{set} {:?}: {total:?} recall {:.3} overlap {:?}",
        cfg.method,
        total.recall(),
        total.overlap()
    );
    Some(total)
}

fn check(q: &Quality, f: &Floor, over: u32) {
    assert!(q.recall() >= f.recall, "recall {:.3}: {q:?}", q.recall());
    assert!(over <= f.max_over, "over {over}: {q:?}");
    assert!(q.under_seg <= f.max_under, "under: {q:?}");
}

#[test]
fn the_euclidean_method_keeps_its_floor_on_mosd() {
    let cfg = SegmentConfig {
        method: SegmentMethod::Euclidean,
        ..SegmentConfig::default()
    };
    let Some(q) = score_set("mosd", &cfg) else {
        return;
    };
    assert!(q.objects >= 30, "{q:?}");
    check(&q, &EUCLIDEAN_MOSD, q.over_seg);
}

/// The default (organized) method on `set`: at least `objects` objects, `floor` held with
/// one-part over-segmentations counted, and pixel overlap (precision, recall, F) above
/// `overlap`. None when the set is missing.
fn organized_floor(
    set: &str,
    objects: u32,
    floor: &Floor,
    overlap: (f64, f64, f64),
) -> Option<Quality> {
    let q = score_set(set, &SegmentConfig::default())?;
    assert!(q.objects >= objects, "{q:?}");
    check(&q, floor, q.over_seg_one_part);
    let (p, r, f) = q.overlap();
    assert!(
        p > overlap.0 && r > overlap.1 && f > overlap.2,
        "overlap {p} {r} {f}"
    );
    Some(q)
}

#[test]
fn the_organized_method_keeps_its_floor_on_mosd() {
    organized_floor("mosd", 30, &ORGANIZED_MOSD, (0.93, 0.92, 0.94));
}

#[test]
fn the_organized_method_keeps_its_floor_on_the_cluttered_frames() {
    let Some(q) = organized_floor("mosd-test", 60, &ORGANIZED_MOSD_TEST, (0.95, 0.95, 0.96)) else {
        return;
    };
    // the paper's pipeline on the same frames is far below (the baseline finds 30/69)
    let euclidean = SegmentConfig {
        method: SegmentMethod::Euclidean,
        ..SegmentConfig::default()
    };
    let e = score_set("mosd-test", &euclidean).unwrap();
    assert!(e.recall() < 0.6 && q.matched > e.matched + 25, "{e:?}");
}

#[test]
fn the_milk_scene_segments_with_a_mirrored_crop_box() {
    for method in [SegmentMethod::Organized, SegmentMethod::Euclidean] {
        milk_scene(method);
    }
}

fn milk_scene(method: SegmentMethod) {
    let Some(dir) = dataset("pcl-scenes") else {
        return;
    };
    let cloud = xtiond::formats::pcd::read(dir.join("milk_cartoon_all_small_clorox.pcd")).unwrap();
    let base = SegmentConfig {
        method,
        ..SegmentConfig::default()
    };
    let mut seg = Segmenter::new(&base).unwrap();
    let r = seg.segment_cloud(&cloud).unwrap();
    assert_eq!(
        r.counts.cropped, 0,
        "the paper's crop keeps nothing of a z-negative cloud"
    );
    assert!(r.clusters.is_empty());
    let mut mirrored = base;
    mirrored.set_crop_box([-0.4, -0.35, -1.4], [0.4, 0.6, -0.2]);
    seg.set_config(&mirrored).unwrap();
    let r = seg.segment_cloud(&cloud).unwrap();
    assert!(r.counts.cropped > 10_000, "{:?}", r.counts);
    assert!(
        (2..=6).contains(&r.clusters.len()),
        "{method:?}: {} clusters",
        r.clusters.len()
    );
    for c in &r.clusters {
        assert!(c.centroid[2] < -0.2 && c.centroid[2] > -1.4);
    }
}
