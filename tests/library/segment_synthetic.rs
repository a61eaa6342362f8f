//! The `euclidean` method (the paper's pipeline) on synthetic depth frames (ray-cast table +
//! balls) and bad input. The organized method has its own file, `segment_organized.rs`.

use xtiond::config::{ClusterMethod, PlaneMode, SegmentConfig, SegmentMethod};
use xtiond::pipeline::{SegmentError, Segmenter, ViewError};
use xtiond::PointCloud;
use xtiond_client::frame::{flags, Intrinsics, RawFrame};

const W: u32 = 640;
const H: u32 = 480;

/// A table plane (normal towards the camera, tilted 40° from the optical axis, 0.55 m from the
/// camera) and balls resting on it.
struct Scene {
    n: [f32; 3],
    d: f32,
    balls: Vec<([f32; 3], f32)>,
    table_half: f32,
}

fn dot(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

impl Scene {
    fn new() -> Scene {
        let a = 40f32.to_radians();
        // normal pointing up (-y) and towards the camera (-z)
        let n = [0.0, -a.sin(), -a.cos()];
        Scene {
            n,
            d: 0.55,
            balls: vec![],
            table_half: 0.5,
        }
    }
    /// A point on the table `s` metres along the table's "forward" axis and `x` sideways.
    fn on_table(&self, x: f32, s: f32) -> [f32; 3] {
        // where the optical axis meets the table
        let f = [0.0, 0.0, -self.d / self.n[2]];
        // forward direction in the plane, perpendicular to x: n x (1,0,0)
        let fw = [0.0, self.n[2], -self.n[1]];
        [f[0] + x, f[1] + s * fw[1], f[2] + s * fw[2]]
    }
    fn add_ball(&mut self, x: f32, s: f32, r: f32) {
        let p = self.on_table(x, s);
        let c = [
            p[0] + r * self.n[0],
            p[1] + r * self.n[1],
            p[2] + r * self.n[2],
        ];
        self.balls.push((c, r));
    }
    /// Depth in mm along each pixel's ray.
    fn render(&self, k: &Intrinsics) -> Box<RawFrame> {
        let mut f = RawFrame::boxed_zeroed();
        f.header.depth_width = W;
        f.header.depth_height = H;
        f.header.color_width = W;
        f.header.color_height = H;
        f.header.intrinsics = *k;
        f.header.flags = flags::HAS_COLOR;
        let centre = self.on_table(0.0, 0.0);
        for v in 0..H {
            for u in 0..W {
                let r = [(u as f32 - k.cx) / k.fx, (v as f32 - k.cy) / k.fy, 1.0];
                let mut best = f32::INFINITY;
                let mut col = [200u8, 180, 150];
                // table: n.(t r) + d = 0
                let nr = dot(self.n, r);
                if nr < 0.0 {
                    let t = -self.d / nr;
                    let p = [r[0] * t, r[1] * t, r[2] * t];
                    let q = [p[0] - centre[0], p[1] - centre[1], p[2] - centre[2]];
                    if q[0].abs() < self.table_half && dot(q, q).sqrt() < 2.0 * self.table_half {
                        best = t;
                    }
                }
                for (bi, (c, rad)) in self.balls.iter().enumerate() {
                    // |t r - c|^2 = rad^2
                    let a = dot(r, r);
                    let b = -2.0 * dot(r, *c);
                    let cc = dot(*c, *c) - rad * rad;
                    let disc = b * b - 4.0 * a * cc;
                    if disc >= 0.0 {
                        let t = (-b - disc.sqrt()) / (2.0 * a);
                        if t > 0.0 && t < best {
                            best = t;
                            col = [(50 * bi as u8).wrapping_add(30), 60, 200];
                        }
                    }
                }
                if best.is_finite() {
                    let z = best; // r has z = 1
                    let i = (v * W + u) as usize;
                    f.depth[i] = (z * 1000.0).round() as u16;
                    f.color[3 * i..3 * i + 3].copy_from_slice(&col);
                }
            }
        }
        f
    }
}

fn intrinsics() -> Intrinsics {
    Intrinsics::nominal(W, H)
}

fn cfg() -> SegmentConfig {
    SegmentConfig {
        method: SegmentMethod::Euclidean,
        ..SegmentConfig::default()
    }
}

#[test]
fn balls_on_a_table_become_one_cluster_each_and_the_table_is_the_plane() {
    let mut s = Scene::new();
    s.add_ball(-0.15, 0.0, 0.04);
    s.add_ball(0.1, 0.05, 0.05);
    s.add_ball(0.0, -0.15, 0.03);
    let frame = s.render(&intrinsics());
    for method in [ClusterMethod::Grid, ClusterMethod::KdTree] {
        for mode in [PlaneMode::Multi, PlaneMode::Single] {
            let c = SegmentConfig {
                cluster_method: method,
                plane_mode: mode,
                ..cfg()
            };
            let mut seg = Segmenter::new(&c).unwrap();
            seg.set_label_image(true);
            let r = seg.segment_frame(&frame).unwrap();
            assert_eq!(
                r.clusters.len(),
                3,
                "{method:?} {mode:?}: {:?} {:?}",
                r.counts,
                r.planes
            );
            let plane = r.plane.unwrap();
            assert!(
                dot([plane[0], plane[1], plane[2]], s.n) > 0.999,
                "{plane:?}"
            );
            assert!((plane[3] - s.d).abs() < 0.01, "{plane:?}");
            // each ball's visible cap: centroid within a radius of the ball centre, sizes sorted
            for (c, rad) in &s.balls {
                let hit = r.clusters.iter().find(|k| {
                    let e = [
                        k.centroid[0] - c[0],
                        k.centroid[1] - c[1],
                        k.centroid[2] - c[2],
                    ];
                    dot(e, e).sqrt() < *rad
                });
                assert!(hit.is_some(), "no cluster near ball at {c:?}");
            }
            for w in r.clusters.windows(2) {
                assert!(w[0].points.len() >= w[1].points.len());
            }
            // the label image agrees with the clusters' pixel counts
            let (w, h, ids) = r.label_image.as_ref().unwrap();
            assert_eq!((*w, *h), (W, H));
            for k in &r.clusters {
                let n = ids.iter().filter(|&&l| l as u32 == k.id).count() as u32;
                assert_eq!(n, k.pixels);
                // and with the clusters' pixel indices
                assert_eq!(k.indices.len() as u32, k.pixels);
                assert!(
                    k.indices.windows(2).all(|p| p[0] < p[1]),
                    "indices ascending"
                );
                assert!(k.indices.iter().all(|&i| ids[i as usize] as u32 == k.id));
                assert!(k.colors.iter().all(|c| c[2] == 200), "ball colour");
            }
        }
    }
}

#[test]
fn a_cloud_and_a_depth_frame_of_the_same_scene_agree() {
    let mut s = Scene::new();
    s.add_ball(0.0, 0.0, 0.05);
    let k = intrinsics();
    let frame = s.render(&k);
    let mut cloud = PointCloud {
        width: W,
        height: H,
        ..Default::default()
    };
    for v in 0..H {
        for u in 0..W {
            let d = frame.depth[(v * W + u) as usize];
            cloud.points.push(if d == 0 {
                [f32::NAN; 3]
            } else {
                let z = d as f32 * 0.001;
                [
                    z * ((u as f32 - k.cx) / k.fx),
                    z * ((v as f32 - k.cy) / k.fy),
                    z,
                ]
            });
            cloud.colors.push([0, 0, 0]);
        }
    }
    let mut seg = Segmenter::new(&cfg()).unwrap();
    let a = seg.segment_frame(&frame).unwrap();
    let b = seg.segment_cloud(&cloud).unwrap();
    assert_eq!(a.counts, b.counts);
    assert_eq!(a.clusters.len(), 1);
    assert_eq!(a.clusters[0].points, b.clusters[0].points);
}

#[test]
fn degenerate_scenes_give_empty_results() {
    let k = intrinsics();
    let mut seg = Segmenter::new(&cfg()).unwrap();
    // all depth zero
    let mut f = RawFrame::boxed_zeroed();
    f.header.depth_width = W;
    f.header.depth_height = H;
    f.header.intrinsics = k;
    let r = seg.segment_frame(&f).unwrap();
    assert!(r.clusters.is_empty() && r.plane.is_none());
    assert_eq!(r.counts.points, 0);
    // all plane
    let s = Scene::new();
    let r = seg.segment_frame(&s.render(&k)).unwrap();
    assert!(r.clusters.is_empty(), "{:?}", r.counts);
    assert!(r.plane.is_some());
    // cropped away: everything behind the crop box
    let mut far = RawFrame::boxed_zeroed();
    far.header.depth_width = W;
    far.header.depth_height = H;
    far.header.intrinsics = k;
    far.depth_mut().fill(3000);
    let r = seg.segment_frame(&far).unwrap();
    assert_eq!(r.counts.cropped, 0);
    assert!(r.clusters.is_empty() && r.plane.is_none());
    // empty and NaN clouds
    let r = seg.segment_cloud(&PointCloud::default()).unwrap();
    assert!(r.clusters.is_empty());
    let nan = PointCloud {
        points: vec![[0.0, 0.0, f32::NAN]; 100],
        width: 10,
        height: 10,
        ..Default::default()
    };
    let r = seg.segment_cloud(&nan).unwrap();
    assert!(r.clusters.is_empty() && r.counts.points == 0);
}

#[test]
fn a_scene_without_a_plane_still_clusters() {
    // two separate blobs floating at 1 m: RANSAC finds some "plane" through them or not; the
    // blobs that survive are clusters and nothing panics
    let mut cloud = PointCloud::default();
    for b in 0..2 {
        for i in 0..40 {
            for j in 0..40 {
                for l in 0..3 {
                    cloud.points.push([
                        -0.2 + 0.3 * b as f32 + i as f32 * 0.003,
                        j as f32 * 0.003,
                        1.0 + l as f32 * 0.02 + (i * j % 7) as f32 * 0.001,
                    ]);
                }
            }
        }
    }
    let c = SegmentConfig {
        plane_mode: PlaneMode::Single,
        plane_distance: 0.001,
        ..cfg()
    };
    let mut seg = Segmenter::new(&c).unwrap();
    let r = seg.segment_cloud(&cloud).unwrap();
    assert!(r.label_image.is_none());
    assert_eq!(r.clusters.len(), 2, "{:?}", r.counts);
}

#[test]
fn absurd_parameters_are_rejected_with_the_key_named() {
    let bad = [
        SegmentConfig {
            voxel_leaf: -0.005,
            ..cfg()
        },
        SegmentConfig {
            cluster_tolerance: 0.0,
            ..cfg()
        },
        SegmentConfig {
            cluster_min_points: 500,
            cluster_max_points: 100,
            ..cfg()
        },
        SegmentConfig {
            crop_min: [0.5, -0.6, 0.2],
            ..cfg()
        },
        SegmentConfig {
            plane_distance: f32::NAN,
            ..cfg()
        },
    ];
    let keys = [
        "voxel_leaf",
        "cluster_tolerance",
        "cluster_min_points",
        "crop_min",
        "plane_distance",
    ];
    for (c, k) in bad.iter().zip(keys) {
        let e = Segmenter::new(c).unwrap_err();
        assert!(matches!(e, SegmentError::Config(_)));
        assert!(e.to_string().contains(k), "{e}");
    }
    // set_config keeps the old config on error
    let mut seg = Segmenter::new(&cfg()).unwrap();
    assert!(seg.set_config(&bad[0]).is_err());
    assert_eq!(seg.config(), &cfg());
    let finer = SegmentConfig {
        voxel_leaf: 0.01,
        ..cfg()
    };
    seg.set_config(&finer).unwrap();
    assert_eq!(seg.config().voxel_leaf, 0.01);
    // a leaf finer than the sensor resolves is refused by name
    let e = Segmenter::new(&SegmentConfig {
        voxel_leaf: 1e-7,
        ..cfg()
    })
    .err()
    .unwrap();
    assert!(e.to_string().contains("segment.voxel_leaf"), "{e}");
    // a leaf that is valid but far too fine for the crop box is a clear error, not a panic
    let fine = SegmentConfig {
        voxel_leaf: 0.0005,
        crop_min: [-1e13, -1e13, -1e13],
        crop_max: [1e13, 1e13, 1e13],
        ..cfg()
    };
    let mut seg = Segmenter::new(&fine).unwrap();
    let e = seg
        .segment_cloud(&PointCloud {
            points: vec![[0.0, 0.0, 1.0]],
            width: 1,
            height: 1,
            ..Default::default()
        })
        .unwrap_err();
    assert!(matches!(e, SegmentError::GridTooFine(_)), "{e}");
}

#[test]
fn bad_frames_are_errors() {
    let mut seg = Segmenter::new(&cfg()).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    f.header.depth_width = 0;
    f.header.depth_height = 480;
    // The error says what does not fit, as values a caller can branch on.
    assert!(matches!(
        seg.segment_frame(&f),
        Err(SegmentError::BadFrame(ViewError::Size {
            width: 0,
            height: 480
        }))
    ));
    f.header.depth_width = 641;
    assert!(seg.segment_frame(&f).is_err());
    f.header.depth_width = 640;
    f.header.intrinsics = Intrinsics {
        fx: -1.0,
        fy: 525.0,
        cx: 0.0,
        cy: 0.0,
    };
    assert!(matches!(
        seg.segment_frame(&f),
        Err(SegmentError::BadFrame(ViewError::Intrinsics(_)))
    ));
    // colours that do not match the points
    let c = PointCloud {
        points: vec![[0.0, 0.0, 1.0]; 4],
        colors: vec![[0; 3]; 3],
        width: 4,
        height: 1,
        labels: None,
    };
    assert!(matches!(
        seg.segment_cloud(&c),
        Err(SegmentError::ColourCount {
            points: 4,
            colors: 3
        })
    ));
}

#[test]
fn the_general_voxel_path_agrees_with_the_fused_one() {
    // crop boxes beyond 2^24 cells skip the fused pass (dense table) and take the hashed
    // grid on copied points; on a scene that lies inside both boxes they must agree
    let mut s = Scene::new();
    s.add_ball(-0.1, 0.0, 0.05);
    s.add_ball(0.12, 0.05, 0.04);
    let k = intrinsics();
    let mut frame = s.render(&k);
    for v in 0..H {
        for u in 0..W {
            let i = (v * W + u) as usize;
            let z = frame.depth[i] as f32 * 0.001;
            let (x, y) = (z * (u as f32 - k.cx) / k.fx, z * (v as f32 - k.cy) / k.fy);
            if z > 1.1 || x.abs() > 0.6 || y.abs() > 0.6 {
                frame.depth[i] = 0;
            }
        }
    }
    let fused_box = SegmentConfig {
        crop_min: [-0.7, -0.7, 0.2],
        crop_max: [0.7, 0.7, 1.2], // 281 x 281 x 201 cells < 2^24
        ..cfg()
    };
    let general_box = SegmentConfig {
        crop_min: [-1.0, -1.0, 0.2],
        crop_max: [1.0, 1.0, 1.4], // 401 x 401 x 241 cells > 2^24
        ..cfg()
    };
    let mut seg = Segmenter::new(&fused_box).unwrap();
    seg.set_label_image(true);
    let a = seg.segment_frame(&frame).unwrap();
    let la = seg.point_labels();
    seg.set_config(&general_box).unwrap();
    let b = seg.segment_frame(&frame).unwrap();
    let lb = seg.point_labels();
    assert!(a.counts.points > 10_000, "{:?}", a.counts);
    assert_eq!(a.counts, b.counts);
    assert_eq!(a.clusters.len(), 2);
    assert_eq!(a.clusters.len(), b.clusters.len());
    for (ca, cb) in a.clusters.iter().zip(&b.clusters) {
        // same voxels; sums in another order may move a plane inlier or two
        assert!(ca.points.len().abs_diff(cb.points.len()) <= 3);
        assert!(ca.pixels.abs_diff(cb.pixels) <= 30);
    }
    let same = la.iter().zip(&lb).filter(|(x, y)| x == y).count();
    assert!(same as f64 >= 0.999 * la.len() as f64);
    // the label image and the per-point labels agree on the general path too
    let (_, _, img) = b.label_image.as_ref().unwrap();
    assert!(img.iter().zip(&lb).all(|(&i, &l)| i as u32 == l));
}
