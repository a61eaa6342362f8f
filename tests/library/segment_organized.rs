//! The organized, edge-aware segmentation (the default method): the synthetic scenes of
//! touching objects that `xtiond gen-fixture --scene` makes (each object must come out as one
//! cluster, where Euclidean clustering merges them), properties on random scenes, and bad
//! input.

use proptest::prelude::*;
use std::collections::HashSet;
use xtiond::config::{Config, SegmentConfig, SegmentMethod};
use xtiond::pipeline::{Segmentation, Segmenter};
use xtiond::synth::{self, SynthConfig};
use xtiond::PointCloud;
use xtiond_client::frame::{flags, Intrinsics, RawFrame};

/// A frame pair from a rendered synthetic frame.
pub(crate) fn frame_of(r: &synth::Rendered, f: usize) -> Box<RawFrame> {
    let t = &r.truth;
    let mut fr = RawFrame::boxed_zeroed();
    fr.header.depth_width = t.width;
    fr.header.depth_height = t.height;
    fr.header.color_width = t.width;
    fr.header.color_height = t.height;
    fr.header.intrinsics = t.intrinsics;
    fr.header.flags = flags::HAS_COLOR | flags::REGISTERED;
    fr.header.index = f as u64;
    fr.depth_mut().copy_from_slice(&r.depth[f]);
    fr.color_mut().copy_from_slice(&r.color[f]);
    fr
}

/// Per object of the truth: (best IoU with a cluster, clusters holding >= 20 % of it), and
/// the clusters that hold >= 20 % of two objects.
pub(crate) fn match_objects(r: &synth::Rendered, s: &Segmentation) -> (Vec<(f64, usize)>, usize) {
    let (_, _, ids) = s.label_image.as_ref().expect("label image");
    let objs: Vec<u16> = r.truth.objects.iter().map(|o| o.label).collect();
    let nc = s.clusters.len();
    let mut inter = vec![vec![0u64; nc + 1]; objs.len()];
    let mut osize = vec![0u64; objs.len()];
    let mut csize = vec![0u64; nc + 1];
    for (i, &l) in r.labels.iter().enumerate() {
        let c = ids[i] as usize;
        csize[c] += 1;
        if let Some(o) = objs.iter().position(|&x| x == l) {
            osize[o] += 1;
            inter[o][c] += 1;
        }
    }
    let per_object = (0..objs.len())
        .map(|o| {
            let best = (1..=nc)
                .map(|c| inter[o][c] as f64 / (osize[o] + csize[c] - inter[o][c]) as f64)
                .fold(0.0, f64::max);
            let covering = (1..=nc)
                .filter(|&c| inter[o][c] as f64 >= 0.2 * osize[o] as f64)
                .count();
            (best, covering)
        })
        .collect();
    let under = (1..=nc)
        .filter(|&c| {
            (0..objs.len())
                .filter(|&o| inter[o][c] as f64 >= 0.2 * osize[o] as f64)
                .count()
                >= 2
        })
        .count();
    (per_object, under)
}

/// Per frame: the objects' (best IoU, covering clusters), under-segmented clusters, clusters.
type SceneResult = (Vec<(f64, usize)>, usize, usize);

fn segment_scene(name: &str, method: SegmentMethod) -> Vec<SceneResult> {
    let mut cfg = SynthConfig::scene(name).unwrap();
    cfg.frames = 2;
    let r = synth::render(&cfg).unwrap();
    let sc = SegmentConfig {
        method,
        ..SegmentConfig::default()
    };
    let mut seg = Segmenter::new(&sc).unwrap();
    seg.set_label_image(true);
    (0..cfg.frames)
        .map(|f| {
            let s = seg.segment_frame(&frame_of(&r, f)).unwrap();
            assert_eq!(s.method, Some(method));
            let (objs, under) = match_objects(&r, &s);
            (objs, under, s.clusters.len())
        })
        .collect()
}

#[test]
fn touching_stacked_flat_and_leaning_objects_each_come_out_as_one_cluster() {
    for name in ["touching", "stacked", "book", "leaning"] {
        for (f, (objs, under, n)) in segment_scene(name, SegmentMethod::Organized)
            .into_iter()
            .enumerate()
        {
            assert_eq!(n, objs.len(), "{name} frame {f}: {n} clusters for {objs:?}");
            assert_eq!(under, 0, "{name} frame {f}");
            for (o, &(iou, covering)) in objs.iter().enumerate() {
                assert!(iou >= 0.8, "{name} frame {f}: object {o} best IoU {iou:.3}");
                assert_eq!(covering, 1, "{name} frame {f}: object {o} split");
            }
        }
    }
}

#[test]
fn euclidean_clusters_merge_the_touching_and_stacked_scenes() {
    // what the organized method is for: the paper's pipeline joins objects that touch
    for name in ["touching", "stacked"] {
        for (objs, under, n) in segment_scene(name, SegmentMethod::Euclidean) {
            assert!(
                under >= 1 && n < objs.len(),
                "{name}: {n} clusters, {under} under-segmented"
            );
        }
    }
}

#[test]
fn the_book_is_an_object_and_the_table_the_support() {
    let cfg = SynthConfig::scene("book").unwrap();
    let r = synth::render(&SynthConfig { frames: 1, ..cfg }).unwrap();
    let mut seg = Segmenter::new(&SegmentConfig::default()).unwrap();
    let s = seg.segment_frame(&frame_of(&r, 0)).unwrap();
    let p = s.plane.expect("a support plane");
    let t = r.truth.table_plane;
    let dot = p[0] as f64 * t[0] + p[1] as f64 * t[1] + p[2] as f64 * t[2];
    assert!(dot > 0.999, "support {p:?} vs table {t:?}");
    assert!(
        (p[3] as f64 - t[3]).abs() < 0.01,
        "support {p:?} vs table {t:?}"
    );
    // only the support is removed: the book (2.5 cm thick) is a cluster near its centroid
    let book = &r.truth.objects[0];
    assert!(s.clusters.iter().any(|c| {
        let d: f64 = (0..3)
            .map(|a| (c.centroid[a] as f64 - book.visible_centroid[a]).powi(2))
            .sum();
        d.sqrt() < 0.01
    }));
}

#[test]
fn the_default_table_fixture_gives_its_five_objects() {
    let r = synth::render(&SynthConfig {
        frames: 1,
        ..SynthConfig::default()
    })
    .unwrap();
    let mut seg = Segmenter::new(&SegmentConfig::default()).unwrap();
    seg.set_label_image(true);
    let s = seg.segment_frame(&frame_of(&r, 0)).unwrap();
    let (objs, under) = match_objects(&r, &s);
    assert_eq!(s.clusters.len(), 5, "{objs:?}");
    assert_eq!(under, 0);
    assert!(
        objs.iter().all(|&(iou, cov)| iou > 0.8 && cov == 1),
        "{objs:?}"
    );
}

#[test]
fn an_object_at_the_side_of_the_view_is_kept_whole_by_the_field_of_view_crop() {
    // a box at the table's left, near the image's left edge: wholly beyond the paper's
    // x >= -0.4 m, inside the sensor's field of view (|x| <= 0.61 z)
    let cfg = SynthConfig {
        frames: 1,
        table_x: [-1.0, 1.0],
        objects: vec![synth::Object::new(
            "side_box",
            synth::Shape::Box {
                size: [0.08, 0.08, 0.10],
            },
            [-0.50, 0.75],
            [1.0, 0.0],
            [200, 40, 35],
        )],
        ..SynthConfig::default()
    };
    let r = synth::render(&cfg).unwrap();
    let o = &r.truth.objects[0];
    assert!(o.visible_centroid[0] < -0.45, "{:?}", o.visible_centroid);
    let mut seg = Segmenter::new(&SegmentConfig::default()).unwrap();
    seg.set_label_image(true);
    let s = seg.segment_frame(&frame_of(&r, 0)).unwrap();
    let (objs, under) = match_objects(&r, &s);
    assert_eq!((s.clusters.len(), under), (1, 0), "{objs:?}");
    assert!(objs[0].0 >= 0.8 && objs[0].1 == 1, "{objs:?}");
    // the paper's box (the euclidean method's) would have lost it
    let mut paper = SegmentConfig::default();
    paper.organized.crop_min = paper.crop_min;
    paper.organized.crop_max = paper.crop_max;
    seg.set_config(&paper).unwrap();
    let s = seg.segment_frame(&frame_of(&r, 0)).unwrap();
    assert!(s.clusters.is_empty(), "{:?}", match_objects(&r, &s));
}

#[test]
fn stride_one_and_two_agree_on_the_touching_scene() {
    let cfg = SynthConfig {
        frames: 1,
        ..SynthConfig::scene("touching").unwrap()
    };
    let r = synth::render(&cfg).unwrap();
    let frame = frame_of(&r, 0);
    let mut counts = vec![];
    for stride in [1, 2] {
        let mut c = SegmentConfig::default();
        c.organized.stride = stride;
        let mut seg = Segmenter::new(&c).unwrap();
        seg.set_label_image(true);
        let s = seg.segment_frame(&frame).unwrap();
        let (objs, under) = match_objects(&r, &s);
        assert_eq!(
            (s.clusters.len(), under),
            (2, 0),
            "stride {stride}: {objs:?}"
        );
        assert!(
            objs.iter().all(|&(iou, _)| iou > 0.85),
            "stride {stride}: {objs:?}"
        );
        counts.push(s.clusters.iter().map(|c| c.pixels).collect::<Vec<_>>());
    }
    // the full-resolution pixels of the two strides agree within 3 %
    for (a, b) in counts[0].iter().zip(&counts[1]) {
        let (a, b) = (*a as f64, *b as f64);
        assert!((a - b).abs() / a < 0.03, "{counts:?}");
    }
}

/// A random organized scene: a tilted table plane, random boxes standing on it or floating,
/// holes and invalid pixels.
#[derive(Debug, Clone)]
struct RandomScene {
    w: u32,
    h: u32,
    tilt: f32,
    dist: f32,
    boxes: Vec<([f32; 3], [f32; 3])>,
    holes: u64,
    table: bool,
}

fn scene() -> impl Strategy<Value = RandomScene> {
    let bx = (
        (-0.25f32..0.25, -0.2f32..0.2, 0.4f32..1.3),
        (0.005f32..0.15, 0.005f32..0.15, 0.005f32..0.15),
    );
    (
        (16u32..200, 12u32..160),
        0.2f32..1.2,
        0.3f32..0.9,
        prop::collection::vec(bx, 0..6),
        any::<u64>(),
        any::<bool>(),
    )
        .prop_map(|((w, h), tilt, dist, b, holes, table)| RandomScene {
            w,
            h,
            tilt,
            dist,
            boxes: b
                .into_iter()
                .map(|(c, s)| ([c.0, c.1, c.2], [s.0, s.1, s.2]))
                .collect(),
            holes,
            table,
        })
}

impl RandomScene {
    fn render(&self) -> Box<RawFrame> {
        let mut f = RawFrame::boxed_zeroed();
        let (w, h) = (self.w, self.h);
        f.header.depth_width = w;
        f.header.depth_height = h;
        f.header.color_width = w;
        f.header.color_height = h;
        f.header.flags = flags::HAS_COLOR;
        let k = Intrinsics::nominal(w, h);
        f.header.intrinsics = k;
        let n = [0.0, -self.tilt.sin(), -self.tilt.cos()];
        let mut s = self.holes | 1;
        for v in 0..h {
            for u in 0..w {
                let r = [(u as f32 - k.cx) / k.fx, (v as f32 - k.cy) / k.fy, 1.0];
                let mut best = f32::INFINITY;
                let nr = n[0] * r[0] + n[1] * r[1] + n[2] * r[2];
                if self.table && nr < 0.0 {
                    best = -self.dist / nr;
                }
                let mut col = [120u8, 110, 100];
                for (bi, (c, e)) in self.boxes.iter().enumerate() {
                    // axis-aligned box: slab test
                    let (mut t0, mut t1) = (0f32, f32::INFINITY);
                    for a in 0..3 {
                        let (lo, hi) = ((c[a] - e[a]) / r[a], (c[a] + e[a]) / r[a]);
                        t0 = t0.max(lo.min(hi));
                        t1 = t1.min(lo.max(hi));
                    }
                    if t0 <= t1 && t0 > 0.0 && t0 < best {
                        best = t0;
                        col = [40 * bi as u8, 200, 90];
                    }
                }
                s ^= s << 13;
                s ^= s >> 7;
                s ^= s << 17;
                let i = (v * w + u) as usize;
                if best.is_finite() && !s.is_multiple_of(11) {
                    f.depth_mut()[i] = (best * 1000.0).clamp(0.0, 65535.0) as u16;
                    f.color_mut()[3 * i..3 * i + 3].copy_from_slice(&col);
                }
            }
        }
        f
    }
}

fn organized_config() -> impl Strategy<Value = SegmentConfig> {
    (
        1u32..=4,
        1u32..=4,
        5f32..60.0,
        0.0f32..1.0,
        1u32..400,
        0u32..20000,
        0.003f32..0.03,
        (-0.4f32..0.0, -0.4f32..0.0, 0.2f32..0.8),
        0u16..512,
    )
        .prop_map(
            |(stride, radius, angle, frac, min, extra, dist, lo, cues)| {
                let mut c = SegmentConfig {
                    plane_distance: dist,
                    ..SegmentConfig::default()
                };
                c.organized.crop_min = [lo.0, lo.1, lo.2];
                c.organized.crop_max = [lo.0 + 0.6, lo.1 + 0.6, lo.2 + 1.0];
                c.organized.stride = stride;
                c.organized.normal_radius = radius;
                c.organized.crease_angle_deg = angle;
                c.organized.crease_boundary_fraction = frac;
                c.organized.min_pixels = min;
                c.organized.max_pixels = min + extra;
                // any set of segment-level cues
                let o = &mut c.organized;
                o.cue_convex_folds = cues & 1 != 0;
                o.cue_curved_creases = cues & 2 != 0;
                o.cue_occluded_pieces = cues & 4 != 0;
                o.cue_rims = cues & 8 != 0;
                o.cue_handles = cues & 16 != 0;
                o.cue_colour_split = cues & 32 != 0;
                o.cue_enclosed = cues & 64 != 0;
                o.shifted_normals = cues & 128 != 0;
                o.cue_occluded_faces = cues & 256 != 0;
                c
            },
        )
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(48))]

    #[test]
    fn clusters_are_disjoint_above_the_plane_in_the_box_and_within_bounds(
        sc in scene(),
        cfg in organized_config(),
    ) {
        let frame = sc.render();
        let mut seg = Segmenter::new(&cfg).unwrap();
        seg.set_label_image(true);
        let s = seg.segment_frame(&frame).unwrap();
        let (w, h) = (sc.w as usize, sc.h as usize);
        let k = frame.header.intrinsics;
        let mut seen = HashSet::new();
        let labels = seg.point_labels();
        prop_assert_eq!(labels.len(), w * h);
        let o = &cfg.organized;
        for (rank, c) in s.clusters.iter().enumerate() {
            prop_assert_eq!(c.id as usize, rank + 1);
            prop_assert!(c.pixels >= o.min_pixels && c.pixels <= o.max_pixels);
            prop_assert_eq!(c.indices.len() as u32, c.pixels);
            if rank > 0 {
                prop_assert!(c.pixels <= s.clusters[rank - 1].pixels, "largest first");
            }
            prop_assert!(c.indices.windows(2).all(|p| p[0] < p[1]));
            for &i in &c.indices {
                prop_assert!(seen.insert(i), "pixel {} in two clusters", i);
                prop_assert_eq!(labels[i as usize], c.id);
                let (u, v) = (i as usize % w, i as usize / w);
                let d = frame.depth()[i as usize];
                prop_assert!(d > 0, "invalid pixel in a cluster");
                let z = d as f32 * 0.001;
                let p = [(u as f32 - k.cx) / k.fx * z, (v as f32 - k.cy) / k.fy * z, z];
                for (a, &pa) in p.iter().enumerate() {
                    let (lo, hi) = cfg.crop_box();
                    prop_assert!(pa >= lo[a] - 1e-6 && pa <= hi[a] + 1e-6);
                }
                if let Some(m) = s.plane {
                    let sd = m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3];
                    prop_assert!(sd > cfg.plane_distance - 1e-5, "pixel {} only {} above the plane", i, sd);
                }
            }
            for p in &c.points {
                for (a, &pa) in p.iter().enumerate() {
                    prop_assert!(pa >= c.min[a] && pa <= c.max[a]);
                }
            }
        }
        // nothing else is labelled
        prop_assert_eq!(labels.iter().filter(|&&l| l != 0).count(), seen.len());
        let (_, _, img) = s.label_image.as_ref().unwrap();
        prop_assert!(img.iter().zip(&labels).all(|(&a, &b)| a as u32 == b));
    }
}

fn empty_frame(w: u32, h: u32) -> Box<RawFrame> {
    let mut f = RawFrame::boxed_zeroed();
    f.header.depth_width = w;
    f.header.depth_height = h;
    f.header.intrinsics = Intrinsics::nominal(w, h);
    f
}

#[test]
fn degenerate_frames_give_empty_results_not_panics() {
    let mut seg = Segmenter::new(&SegmentConfig::default()).unwrap();
    // no depth at all
    let s = seg.segment_frame(&empty_frame(640, 480)).unwrap();
    assert!(s.clusters.is_empty() && s.plane.is_none());
    // tiny images, smaller than a normal's window
    for (w, h) in [(1, 1), (2, 3), (7, 5)] {
        let mut f = empty_frame(w, h);
        f.depth_mut().fill(800);
        let s = seg.segment_frame(&f).unwrap();
        assert!(s.clusters.len() <= 1);
    }
    // a frame that is all plane: the plane, no objects
    let flat = RandomScene {
        w: 320,
        h: 240,
        tilt: 0.7,
        dist: 0.6,
        boxes: vec![],
        holes: 7,
        table: true,
    };
    let s = seg.segment_frame(&flat.render()).unwrap();
    assert!(s.plane.is_some() && s.clusters.is_empty(), "{:?}", s.counts);
    // no table at all: two boxes floating in front of nothing. Their front faces are the
    // only planes; the nearer box stands in front of the farther one's, which becomes the
    // "support": a partial result, but no panic and nothing behind the plane
    let floating = RandomScene {
        boxes: vec![
            ([-0.1, 0.0, 0.7], [0.04, 0.04, 0.04]),
            ([0.1, 0.0, 0.9], [0.06, 0.06, 0.04]),
        ],
        table: false,
        ..flat
    };
    let s = seg.segment_frame(&floating.render()).unwrap();
    assert!(s.clusters.len() <= 2, "{:?}", s.counts);
    for c in &s.clusters {
        assert!(
            c.centroid[2] < 0.8,
            "only the nearer box is above a plane: {c:?}"
        );
    }
    // with every support refused (none faces the camera that squarely), all cropped pixels
    // are candidates: both boxes come out
    let mut c = SegmentConfig::default();
    c.organized.support_max_tilt_deg = 0.001;
    let mut picky = Segmenter::new(&c).unwrap();
    let s = picky.segment_frame(&floating.render()).unwrap();
    assert!(s.plane.is_none());
    assert_eq!(s.clusters.len(), 2, "{:?}", s.counts);
    // NaN and zero-depth clouds, organized and not
    let nan = PointCloud {
        points: vec![[f32::NAN, 0.0, f32::NAN]; 640 * 480],
        width: 640,
        height: 480,
        ..Default::default()
    };
    let s = seg.segment_cloud(&nan).unwrap();
    assert!(s.clusters.is_empty() && s.counts.points == 0);
    let zero = PointCloud {
        points: vec![[0.0, 0.0, 0.0]; 100],
        width: 10,
        height: 10,
        ..Default::default()
    };
    assert!(seg.segment_cloud(&zero).unwrap().clusters.is_empty());
    let unorganized = PointCloud {
        points: vec![[0.0, 0.0, 1.0]; 10],
        width: 10,
        height: 1,
        ..Default::default()
    };
    // the organized method falls back to the paper's pipeline for unorganized clouds
    let s = seg.segment_cloud(&unorganized).unwrap();
    assert_eq!(s.method, Some(SegmentMethod::Euclidean));
    assert!(seg
        .segment_cloud(&PointCloud::default())
        .unwrap()
        .clusters
        .is_empty());
}

#[test]
fn absurd_organized_parameters_are_refused_by_name() {
    for (key, value) in [
        ("segment.organized.stride", "0"),
        ("segment.organized.stride", "9"),
        ("segment.organized.normal_radius", "0"),
        ("segment.organized.crease_angle_deg", "180"),
        ("segment.organized.crease_angle_deg", "-5"),
        ("segment.organized.crease_boundary_fraction", "1.5"),
        ("segment.organized.depth_jump_base", "-0.01"),
        ("segment.organized.colour_edge", "500"),
        ("segment.organized.min_pixels", "0"),
        ("segment.organized.support_max_tilt_deg", "91"),
        ("segment.organized.crop_min", "[0.0, 0.0, 2.0]"),
        ("segment.organized.crop_min", "[-1.0, -1.0, nan]"),
        ("segment.organized.crop_max", "[0.5, 0.5]"),
        ("segment.method", "\"voronoi\""),
    ] {
        let e = Config::default()
            .with_set(key, value)
            .unwrap_err()
            .to_string();
        assert!(e.contains(key), "{key}={value}: {e}");
    }
    let mut c = SegmentConfig::default();
    c.organized.min_pixels = 10;
    c.organized.max_pixels = 5;
    let e = Segmenter::new(&c).unwrap_err().to_string();
    assert!(e.contains("min_pixels"), "{e}");
    // and a run-time change to a bad value keeps the old configuration
    let mut seg = Segmenter::new(&SegmentConfig::default()).unwrap();
    assert!(seg.set_config(&c).is_err());
    assert_eq!(seg.config(), &SegmentConfig::default());
}
