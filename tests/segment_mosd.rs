//! Quality floor on the shared mOSD frames (skips when ../shared is absent) with the scoring
//! rule of the PCL baseline, plus the pcl-scenes milk frame (stored y-up, z-negative).

use xtiond::config::SegmentConfig;
use xtiond::datasets::dataset;
use xtiond::pipeline::quality::{score, Quality};
use xtiond::pipeline::Segmenter;

/// Recall floor with the default configuration (measured: see docs/segmentation.md).
const RECALL_FLOOR: f64 = 0.8;
/// Upper bounds on over- and under-segmentations over the 12 shared frames.
const MAX_OVER: u32 = 3;
const MAX_UNDER: u32 = 4;

#[test]
fn mosd_quality_is_at_least_the_floor() {
    let Some(dir) = dataset("mosd") else { return };
    let mut files: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "pcd"))
        .collect();
    files.sort();
    assert!(!files.is_empty(), "no PCD frames in {}", dir.display());
    let mut seg = Segmenter::new(&SegmentConfig::default()).unwrap();
    seg.set_label_image(true);
    let mut total = Quality::default();
    for f in &files {
        let cloud = xtiond::pcd::read(f).unwrap();
        let gt = cloud.labels.as_ref().expect("mOSD frames carry labels");
        let r = seg.segment_cloud(&cloud).unwrap();
        // the support plane faces the camera and lies below it (y down: normal has -y)
        let p = r.plane.expect("a table in every frame");
        assert!(p[3] > 0.3 && p[1] < -0.3, "{}: plane {p:?}", f.display());
        let (_, _, ids) = r.label_image.as_ref().unwrap();
        let q = score(&cloud.points, gt, ids);
        // the per-point labels and the label image say the same
        let pl = seg.point_labels();
        assert!(pl.iter().zip(ids).all(|(&a, &b)| a == b as u32));
        eprintln!(
            "{}: objects {} matched {} over {} under {} clusters {}",
            f.file_name().unwrap().to_string_lossy(),
            q.objects,
            q.matched,
            q.over_seg,
            q.under_seg,
            q.clusters
        );
        total.add(&q);
    }
    eprintln!("total: {total:?} recall {:.3}", total.recall());
    assert!(total.objects >= 30, "{total:?}");
    assert!(total.recall() >= RECALL_FLOOR, "{total:?}");
    assert!(total.over_seg <= MAX_OVER, "{total:?}");
    assert!(total.under_seg <= MAX_UNDER, "{total:?}");
}

#[test]
fn the_milk_scene_segments_with_a_mirrored_crop_box() {
    let Some(dir) = dataset("pcl-scenes") else {
        return;
    };
    let cloud = xtiond::pcd::read(dir.join("milk_cartoon_all_small_clorox.pcd")).unwrap();
    let mut seg = Segmenter::new(&SegmentConfig::default()).unwrap();
    let r = seg.segment_cloud(&cloud).unwrap();
    assert_eq!(
        r.counts.cropped, 0,
        "the paper's crop keeps nothing of a z-negative cloud"
    );
    assert!(r.clusters.is_empty());
    let mirrored = SegmentConfig {
        crop_min: [-0.4, -0.35, -1.4],
        crop_max: [0.4, 0.6, -0.2],
        ..SegmentConfig::default()
    };
    seg.set_config(&mirrored).unwrap();
    let r = seg.segment_cloud(&cloud).unwrap();
    assert!(r.counts.cropped > 10_000, "{:?}", r.counts);
    assert!(
        (2..=6).contains(&r.clusters.len()),
        "{} clusters",
        r.clusters.len()
    );
    for c in &r.clusters {
        assert!(c.centroid[2] < -0.2 && c.centroid[2] > -1.4);
    }
}
