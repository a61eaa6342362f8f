//! The organized method's segment-level cues (`segment.organized.cue_*`):
//! - with every cue off the segmentation is bit for bit the pixel rules' alone, as they were
//!   before the cues existed (FNV-1a hashes of the label images and clusters, recorded with
//!   the code of that time, on the synthetic scenes and, when `../shared` is there, on the
//!   shared mOSD frames);
//! - each failure kind's synthetic scene fails without its cue and passes with it (the cues
//!   that fix nothing here have scenes that pass either way);
//! - a cue that cannot be computed (no colour, no depth, no support) leaves the geometric
//!   rules, counted, and never fails the frame.

use super::segment_organized::{frame_of, match_objects};
use xtiond::config::{Config, SegmentConfig};
use xtiond::formats::datasets::dataset;
use xtiond::pipeline::{Segmentation, Segmenter};
use xtiond::synth::{self, Object, Shape, SynthConfig};

/// Label images and clusters before the cues (`xtiond segment --json --label-image`, commit
/// df43887): the scenes as `gen-fixture --frames 1` renders them, and the shared frames;
/// `foot` and `behind`, added later, recorded with every cue and the shifted normals off.
const GOLDEN: [(&str, u64); 39] = [
    ("big_boxes", 0x76cd449734301954),
    ("book", 0x194e796d96b94082),
    ("clutter", 0x7cfcde09eb21ab8e),
    ("jars", 0x5853a86211d60e2a),
    ("leaning", 0x92216d99d9c6d72f),
    ("learn0", 0xb2a2a0880f531678),
    ("learn16", 0x9c2b49909dfe64fb),
    ("learn17", 0x41b6753745b9fac3),
    ("learn20", 0xd291f5155293f64b),
    ("learn24", 0x7e19be94151873c0),
    ("learn25", 0x3e1eae011a8f1664),
    ("learn29", 0xdacfd4587c41807d),
    ("learn32", 0x66625aa9ea7f38b9),
    ("learn33", 0x8b17233290e99da4),
    ("learn39", 0xf5518cb32803b5b0),
    ("learn44", 0x4de7b4ba0ce577ae),
    ("learn8", 0x992ac5e0d3f39560),
    ("mugs", 0x11a2830712832c20),
    ("occluded", 0xcdda879a7d1f0c44),
    ("side_by_side", 0xf3f6e4ce8634e459),
    ("foot", 0x3687db532b949e37),
    ("behind", 0xfa2bb1c8320d4ffb),
    ("stacked", 0x942dbca0581c0ce1),
    ("table", 0x5cd9baea7e8a481f),
    ("test12", 0x292adaa60f5b2986),
    ("test17", 0xff6c53a84d0a4b52),
    ("test2", 0x88217c54d96e95d9),
    ("test22", 0xd41c6c0a7107358d),
    ("test27", 0x1fe390c7f71a6d23),
    ("test32", 0x5b00edc99c28b364),
    ("test37", 0x545f3a213718489e),
    ("test42", 0x745d4037ba1c4635),
    ("test47", 0x5ae3b52e80b69802),
    ("test52", 0xb9d61d12d53f320d),
    ("test57", 0x2188bd70a2e8c1e9),
    ("test62", 0xa45148c048b39d9a),
    ("test7", 0x3ca4cd35b3c7089f),
    ("touching", 0x307838b2137591b1),
    ("two_tone", 0xeeffba4164fcc079),
];

/// The default configuration with every segment-level cue `on` or off (and the shifted
/// normals with them: off, the pixel rules are those the golden hashes were recorded with).
fn cues(on: bool) -> SegmentConfig {
    let mut c = SegmentConfig::default();
    c.organized = xtiond::config::OrganizedConfig {
        shifted_normals: on,
        cue_convex_folds: on,
        cue_curved_creases: on,
        cue_occluded_pieces: on,
        cue_occluded_faces: on,
        cue_rims: on,
        cue_handles: on,
        cue_colour_split: on,
        cue_enclosed: on,
        ..c.organized
    };
    c
}

/// The default configuration with every segment-level cue off, and the shifted normals.
fn cues_off() -> SegmentConfig {
    cues(false)
}

/// Every cue on.
fn cues_on() -> SegmentConfig {
    cues(true)
}

fn fnv(h: &mut u64, bytes: &[u8]) {
    for &b in bytes {
        *h ^= b as u64;
        *h = h.wrapping_mul(0x100000001b3);
    }
}

/// FNV-1a over the label image (u16 LE) and, per cluster, its id, pixels and points (u32
/// LE), centroid and box (f32 LE).
fn hash(s: &Segmentation) -> u64 {
    let mut h = 0xcbf29ce484222325u64;
    let (_, _, ids) = s.label_image.as_ref().expect("label image");
    for id in ids {
        fnv(&mut h, &id.to_le_bytes());
    }
    for c in &s.clusters {
        for v in [c.id, c.pixels, c.points.len() as u32] {
            fnv(&mut h, &v.to_le_bytes());
        }
        for v in c.centroid.iter().chain(&c.min).chain(&c.max) {
            fnv(&mut h, &v.to_le_bytes());
        }
    }
    h
}

fn golden(name: &str) -> u64 {
    GOLDEN
        .iter()
        .find(|g| g.0 == name)
        .expect("a golden hash")
        .1
}

/// One frame of a named scene, rendered.
fn scene(name: &str) -> synth::Rendered {
    let cfg = SynthConfig {
        frames: 1,
        ..SynthConfig::scene(name).unwrap()
    };
    synth::render(&cfg).unwrap()
}

fn segment(r: &synth::Rendered, cfg: &SegmentConfig) -> Segmentation {
    let mut seg = Segmenter::new(cfg).unwrap();
    seg.set_label_image(true);
    seg.segment_frame(&frame_of(r, 0)).unwrap()
}

#[test]
fn with_every_cue_off_the_segmentation_is_bit_for_bit_the_pixel_rules_alone() {
    // in df43887's crop box: the organized method then shared the paper's
    let mut off = cues_off();
    (off.organized.crop_min, off.organized.crop_max) = (off.crop_min, off.crop_max);
    for name in synth::SCENES {
        let s = segment(&scene(name), &off);
        assert_eq!(s.cues, Default::default());
        assert_eq!(hash(&s), golden(name), "scene {name}");
    }
    let mut seg = Segmenter::new(&off).unwrap();
    seg.set_label_image(true);
    for set in ["mosd", "mosd-test"] {
        let Some(dir) = dataset(set) else {
            return;
        };
        for g in GOLDEN
            .iter()
            .filter(|g| g.0.starts_with("learn") || g.0.starts_with("test"))
        {
            let path = dir.join(format!("{}.pcd", g.0));
            if !path.exists() {
                continue;
            }
            let cloud = xtiond::formats::pcd::read(&path).unwrap();
            let s = seg.segment_cloud(&cloud).unwrap();
            assert_eq!(hash(&s), g.1, "{}", path.display());
        }
    }
}

/// Per object of one frame of scene `name`: (best IoU, clusters holding ≥ 20 % of it), and
/// the under-segmented clusters.
fn judge(name: &str, cfg: &SegmentConfig) -> (Vec<(f64, usize)>, usize, Segmentation) {
    let r = scene(name);
    let s = segment(&r, cfg);
    let (objs, under) = match_objects(&r, &s);
    (objs, under, s)
}

/// Every object one cluster of IoU ≥ `iou`, no cluster holding two.
fn each_one_cluster(objs: &[(f64, usize)], under: usize, iou: f64) -> bool {
    under == 0 && objs.iter().all(|&(i, c)| i >= iou && c == 1)
}

#[test]
fn a_book_cut_in_two_by_a_box_standing_on_it_is_one_cluster_with_the_occlusion_cue() {
    let mut cfg = cues_off();
    let (objs, under, _) = judge("occluded", &cfg);
    assert!(
        objs[0].1 == 2 && objs[0].0 < 0.5,
        "without the cue the book is two pieces: {objs:?}"
    );
    cfg.organized.cue_occluded_pieces = true;
    let (objs, under2, s) = judge("occluded", &cfg);
    assert!(
        each_one_cluster(&objs, under2, 0.85),
        "{objs:?} under {under} -> {under2}"
    );
    assert_eq!(s.cues.occluded_pieces, 1, "{:?}", s.cues);
}

#[test]
fn mugs_seen_over_their_rims_are_one_cluster_each_with_the_rim_cue() {
    let mut cfg = cues_off();
    let (objs, _, _) = judge("mugs", &cfg);
    assert!(
        objs.iter().all(|o| o.1 >= 2),
        "without the cue each mug's inside is apart: {objs:?}"
    );
    cfg.organized.cue_rims = true;
    let (objs, under, s) = judge("mugs", &cfg);
    assert!(
        each_one_cluster(&objs, under, 0.9),
        "{objs:?} under {under}"
    );
    assert!(s.cues.rims >= 2, "{:?}", s.cues);
}

#[test]
fn side_by_side_boxes_of_two_paints_come_apart_with_the_colour_cue_and_a_two_tone_box_does_not() {
    let mut cfg = cues_off();
    let (objs, under, _) = judge("side_by_side", &cfg);
    assert_eq!(
        under, 1,
        "without the cue the boxes are one cluster: {objs:?}"
    );
    cfg.organized.cue_colour_split = true;
    let (objs, under, s) = judge("side_by_side", &cfg);
    assert!(
        each_one_cluster(&objs, under, 0.85),
        "{objs:?} under {under}"
    );
    assert_eq!(s.cues.colour_splits, 1);
    // a box painted in two colours is one object: its union is as convex as its halves
    let (objs, under, s) = judge("two_tone", &cfg);
    assert!(
        each_one_cluster(&objs, under, 0.85),
        "{objs:?} under {under}"
    );
    assert_eq!(s.cues.colour_splits, 0);
}

#[test]
fn big_boxes_near_the_camera_and_jars_with_lids_stay_one_cluster_each_with_and_without_cues() {
    // the pixel rules already keep a box's convex creases and a lid on its jar (these
    // scenes do not fail without a cue); no cue may break them
    for cfg in [cues_off(), SegmentConfig::default(), cues_on()] {
        for name in [
            "big_boxes",
            "jars",
            "stacked",
            "touching",
            "leaning",
            "book",
        ] {
            let (objs, under, _) = judge(name, &cfg);
            assert!(
                each_one_cluster(&objs, under, 0.8),
                "{name} {:?}: {objs:?} under {under}",
                cfg.organized
            );
        }
    }
}

/// One frame's objects (best IoU, covering clusters), under-segmented clusters and
/// segmentation.
type Judged = (Vec<(f64, usize)>, usize, Segmentation);

/// Each of `frames` rendered frames of scene `name`, judged.
fn judge_frames(name: &str, frames: usize, cfg: &SegmentConfig) -> Vec<Judged> {
    judge_scene(
        &SynthConfig {
            frames,
            ..SynthConfig::scene(name).unwrap()
        },
        cfg,
    )
}

/// Each rendered frame of scene `scene`, judged.
fn judge_scene(scene: &SynthConfig, cfg: &SegmentConfig) -> Vec<Judged> {
    let r = synth::render(scene).unwrap();
    let mut seg = Segmenter::new(cfg).unwrap();
    seg.set_label_image(true);
    (0..scene.frames)
        .map(|f| {
            let s = seg.segment_frame(&frame_of(&r, f)).unwrap();
            let (objs, under) = match_objects(&r, &s);
            (objs, under, s)
        })
        .collect()
}

#[test]
fn a_tall_box_behind_a_carton_stays_apart_from_the_flat_box_at_its_foot_with_shifted_normals() {
    // the carton's outline puts a depth step in every normal window near the concave corner
    // between the two boxes: without shifted normals the corner is band, and the tall box's
    // region grows over the flat box's visible piece (in most frames)
    let mut before = SegmentConfig::default();
    before.organized.shifted_normals = false;
    before.organized.cue_enclosed = false;
    let merged = judge_frames("foot", 4, &before)
        .iter()
        .filter(|(_, under, _)| *under > 0)
        .count();
    assert!(
        merged >= 2,
        "without shifted normals {merged} of 4 frames merge"
    );
    for (f, (objs, under, _)) in judge_frames("foot", 4, &SegmentConfig::default())
        .into_iter()
        .enumerate()
    {
        assert!(
            each_one_cluster(&objs, under, 0.85),
            "frame {f}: {objs:?} under {under}"
        );
    }
}

#[test]
fn a_box_seen_at_two_faces_behind_a_carton_is_one_cluster_with_the_occluded_faces_cue() {
    // the carton hides the flat box's middle: two pieces, each of its front face and its top
    // (not flat: the occluded-pieces rule alone does not take them)
    let mut before = SegmentConfig::default();
    before.organized.cue_occluded_faces = false;
    for (f, (objs, _, _)) in judge_frames("behind", 3, &before).into_iter().enumerate() {
        assert_eq!(
            objs[0].1, 2,
            "frame {f}: without the cue two pieces: {objs:?}"
        );
    }
    for (f, (objs, under, s)) in judge_frames("behind", 3, &SegmentConfig::default())
        .into_iter()
        .enumerate()
    {
        assert!(
            each_one_cluster(&objs, under, 0.85),
            "frame {f}: {objs:?} under {under}"
        );
        assert!(s.cues.occluded_pieces >= 1, "{:?}", s.cues);
    }
    // two boxes of two paints where the one box was, the carton in front of the gap between
    // them: each face of one in a plane with the other's, but they stay two
    let mut two = SynthConfig::scene("behind").unwrap();
    two.frames = 2;
    let carton = two.objects.pop().unwrap();
    let (size, at) = ([0.11, 0.14, 0.07], two.objects[0].at);
    two.objects = vec![
        Object::new(
            "left_box",
            Shape::Box { size },
            [at[0] - 0.065, at[1]],
            [1.0, 0.0],
            [220, 190, 40],
        ),
        Object::new(
            "right_box",
            Shape::Box { size },
            [at[0] + 0.065, at[1]],
            [1.0, 0.0],
            [40, 70, 190],
        ),
        carton,
    ];
    for (f, (objs, under, _)) in judge_scene(&two, &SegmentConfig::default())
        .into_iter()
        .enumerate()
    {
        assert!(
            each_one_cluster(&objs, under, 0.8),
            "two boxes, frame {f}: {objs:?} under {under}"
        );
    }
}

#[test]
fn a_mugs_floor_seen_within_its_outline_joins_it_with_the_enclosed_cue() {
    // with shifted normals, the pixels behind a mug's rim get normals: its inside's floor and
    // lower wall become regions of their own, cut off by the concave crease where they meet,
    // which the rim cue (pieces behind the rim) does not take
    let mut cfg = SegmentConfig::default();
    cfg.organized.cue_enclosed = false;
    let without: usize = judge_frames("mugs", 2, &cfg)
        .iter()
        .map(|(objs, _, s)| s.clusters.len() - objs.len())
        .sum();
    assert!(without > 0, "no extra cluster without the cue");
    for (f, (objs, under, s)) in judge_frames("mugs", 2, &SegmentConfig::default())
        .into_iter()
        .enumerate()
    {
        assert!(
            each_one_cluster(&objs, under, 0.9) && s.clusters.len() == objs.len(),
            "frame {f}: {objs:?} under {under}, {} clusters",
            s.clusters.len()
        );
        assert!(s.cues.enclosed >= 1, "{:?}", s.cues);
    }
}

#[test]
fn an_object_standing_on_a_box_or_lying_on_a_book_is_not_enclosed_by_it() {
    // the top box of `stacked` lies within the bottom box's outline but in front of it, and
    // the box standing across the book reaches past the book's outline: each stays itself
    for name in ["stacked", "occluded", "leaning"] {
        for (f, (objs, under, s)) in judge_frames(name, 2, &SegmentConfig::default())
            .into_iter()
            .enumerate()
        {
            assert!(
                each_one_cluster(&objs, under, 0.8),
                "{name} frame {f}: {objs:?} under {under}"
            );
            assert_eq!(s.cues.enclosed, 0, "{name}: {:?}", s.cues);
        }
    }
}

#[test]
fn every_cue_on_keeps_every_scene_one_cluster_per_object() {
    for name in [
        "occluded",
        "mugs",
        "side_by_side",
        "two_tone",
        "clutter",
        "table",
        "foot",
        "behind",
    ] {
        let (objs, under, _) = judge(name, &cues_on());
        assert!(
            each_one_cluster(&objs, under, 0.75),
            "{name}: {objs:?} under {under}"
        );
    }
}

#[test]
fn a_cue_that_cannot_be_computed_leaves_the_geometric_rules_and_is_counted() {
    let r = scene("side_by_side");
    // no colour image: the colour cue is not computed, the boxes stay as the geometry says
    let mut f = frame_of(&r, 0);
    f.header.flags &= !xtiond_client::frame::flags::HAS_COLOR;
    let mut cfg = cues_off();
    cfg.organized.cue_colour_split = true;
    let mut seg = Segmenter::new(&cfg).unwrap();
    seg.set_label_image(true);
    let s = seg.segment_frame(&f).unwrap();
    assert_eq!(s.cues.no_colour, 1);
    assert_eq!(s.cues.colour_splits, 0);
    let mut plain = Segmenter::new(&cues_off()).unwrap();
    plain.set_label_image(true);
    assert_eq!(hash(&s), hash(&plain.segment_frame(&f).unwrap()));
    // all black: the same
    let mut black = frame_of(&r, 0);
    black.color_mut().fill(0);
    assert_eq!(seg.segment_frame(&black).unwrap().cues.no_colour, 1);
    // no depth at all: nothing to judge, nothing fails
    let mut holes = frame_of(&r, 0);
    holes.depth_mut().fill(0);
    let mut all = Segmenter::new(&cues_on()).unwrap();
    let s = all.segment_frame(&holes).unwrap();
    assert!(s.clusters.is_empty());
    // depth full of holes (every other pixel of every other row gone): the normals are
    // mostly unknown; the normal cues count what they could not judge, the frame segments
    let mut sparse = frame_of(&r, 0);
    let w = r.truth.width as usize;
    for (i, d) in sparse.depth_mut().iter_mut().enumerate() {
        if (i % w).is_multiple_of(3) || (i / w).is_multiple_of(3) {
            *d = 0;
        }
    }
    let s = all.segment_frame(&sparse).unwrap();
    assert!(s.clusters.len() <= 20, "{}", s.clusters.len());
    // a frame with no table: the colour cue has no support to stand the parts on
    let mut cfg = cues_off();
    cfg.organized.cue_colour_split = true;
    cfg.organized.support_max_tilt_deg = 0.001;
    let s = Segmenter::new(&cfg)
        .unwrap()
        .segment_frame(&frame_of(&r, 0))
        .unwrap();
    assert!(s.plane.is_none());
    assert_eq!((s.cues.no_colour, s.cues.colour_splits), (1, 0));
}

#[test]
fn the_cue_keys_are_read_and_set_by_name_and_only_take_booleans() {
    let c = Config::default();
    for (key, on) in [
        ("segment.organized.cue_convex_folds", false),
        ("segment.organized.cue_curved_creases", false),
        ("segment.organized.cue_occluded_pieces", true),
        ("segment.organized.cue_occluded_faces", true),
        ("segment.organized.cue_rims", true),
        ("segment.organized.cue_handles", false),
        ("segment.organized.cue_colour_split", true),
        ("segment.organized.cue_enclosed", true),
        ("segment.organized.shifted_normals", true),
    ] {
        assert_eq!(c.get(Some(key)).unwrap(), on.to_string(), "{key}");
        let flipped = c.with_set(key, &(!on).to_string()).unwrap();
        assert_eq!(flipped.get(Some(key)).unwrap(), (!on).to_string());
        assert!(Config::keys().iter().any(|k| k == key));
        let e = c.with_set(key, "3").unwrap_err().to_string();
        assert!(e.contains(key), "{e}");
    }
}
