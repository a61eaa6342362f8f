//! The daemon sees what training saw: a synthetic object's classification cloud at run time
//! (`classify::cloud::from_view` on the cluster's own pixels, as the worker builds it) has the
//! same features as the same object exported as a training cloud (its pixels in a robot frame,
//! z up, voxelised on that frame's 2.5 mm lattice, written as an ASCII PCD like the atwork
//! files and read back through `Dataset::load`). The segmentation's own 5 mm voxel points, which
//! the daemon passed before, are shown to be far off.

use xtiond::classify::cloud;
use xtiond::classify::dataset::{lattice_leaf, Dataset};
use xtiond::features::FeatureSet;
use xtiond::geometry::pointcloud::PointCloud;
use xtiond::pipeline::{Segmenter, ViewTables};
use xtiond::synth::{self, SynthConfig};
use xtiond_client::frame::{flags, RawFrame};

const LEAF: f32 = 0.0025;

struct Scene {
    frame: Box<RawFrame>,
    seg: xtiond::pipeline::Segmentation,
}

/// [`scene`], the table's normal (up) and the lattice basis it gives.
fn scene_on_its_table() -> (Scene, [f32; 3], [[f32; 3]; 3]) {
    let sc = scene();
    let plane = sc.seg.plane.expect("table plane");
    let up = [plane[0], plane[1], plane[2]];
    let b = cloud::lattice_basis(Some(up)).unwrap();
    (sc, up, b)
}

fn scene() -> Scene {
    let cfg = SynthConfig {
        frames: 1,
        ..SynthConfig::default()
    };
    let r = synth::render(&cfg).unwrap();
    let mut frame = RawFrame::boxed_zeroed();
    let h = &mut frame.header;
    (h.depth_width, h.depth_height, h.color_width, h.color_height) =
        (cfg.width, cfg.height, cfg.width, cfg.height);
    h.intrinsics = cfg.intrinsics;
    h.flags = flags::REGISTERED | flags::HAS_COLOR;
    frame.depth_mut().copy_from_slice(&r.depth[0]);
    frame.color_mut().copy_from_slice(&r.color[0]);
    let mut s = Segmenter::new(&xtiond::config::SegmentConfig::default()).unwrap();
    let seg = s.segment_frame(&frame).unwrap();
    assert!(seg.clusters.len() >= 3, "{} clusters", seg.clusters.len());
    Scene { frame, seg }
}

/// The cluster's pixels back-projected (as the segmentation does), with their colours.
fn pixels(f: &RawFrame, idx: &[u32]) -> (Vec<[f32; 3]>, Vec<[u8; 3]>) {
    let k = f.header.intrinsics;
    let w = f.header.depth_width as usize;
    let (mut p, mut c) = (Vec::new(), Vec::new());
    for &i in idx {
        let i = i as usize;
        let d = f.depth()[i];
        if d == 0 {
            continue;
        }
        let z = d as f32 * 0.001;
        let (u, v) = ((i % w) as f32, (i / w) as f32);
        p.push([z * ((u - k.cx) / k.fx), z * ((v - k.cy) / k.fy), z]);
        let col = f.color();
        c.push([col[3 * i], col[3 * i + 1], col[3 * i + 2]]);
    }
    (p, c)
}

fn rotate(b: &[[f32; 3]; 3], p: &[[f32; 3]], t: [f32; 3]) -> Vec<[f32; 3]> {
    p.iter()
        .map(|q| {
            let mut o = [0f32; 3];
            for r in 0..3 {
                o[r] = b[r][0] * q[0] + b[r][1] * q[1] + b[r][2] * q[2] + t[r];
            }
            o
        })
        .collect()
}

/// Writes `clouds` as `dir/<class>/<n>.pcd` (ASCII, like atwork) and loads them back.
fn export(dir: &std::path::Path, clouds: &[(String, PointCloud)]) -> Dataset {
    for (n, (class, c)) in clouds.iter().enumerate() {
        let d = dir.join(class);
        std::fs::create_dir_all(&d).unwrap();
        xtiond::formats::pcd::write(
            d.join(format!("{n}.pcd")),
            c,
            xtiond::formats::pcd::DataKind::Ascii,
        )
        .unwrap();
    }
    Dataset::load(dir).unwrap()
}

#[test]
fn runtime_classification_cloud_has_the_features_of_the_exported_training_cloud() {
    let (sc, up, b) = scene_on_its_table();
    let all = FeatureSet::parse("A,B,C,D,E,F,G,H,I,J").unwrap();
    let names = all.names();
    let dir = tempfile::tempdir().unwrap();
    let mut exported = Vec::new();
    let mut runtime = Vec::new();
    let mut tables = ViewTables::default();
    let view = tables.view(&sc.frame).unwrap();
    for (k, c) in sc.seg.clusters.iter().enumerate() {
        // Run time: what the worker classifies.
        let rt = cloud::from_view(&view, &c.indices, LEAF, Some(up)).unwrap();
        // Training export: the same pixels in the robot frame, voxelised on its own axes.
        let (p, col) = pixels(&sc.frame, &c.indices);
        let robot = rotate(&b, &p, [0.0; 3]);
        let tr = cloud::voxelise(&robot, &col, LEAF, None).unwrap();
        exported.push((format!("obj{k}"), tr));
        runtime.push(rt);
    }
    let ds = export(dir.path(), &exported);
    assert_eq!(
        lattice_leaf(&ds),
        Some(LEAF),
        "the export is a 2.5 mm lattice"
    );
    for (k, rt) in runtime.iter().enumerate() {
        let s = ds
            .samples
            .iter()
            .find(|s| ds.classes[s.label] == format!("obj{k}"))
            .unwrap();
        assert_eq!(rt.len(), s.points.len(), "object {k}: occupied voxels");
        assert!(rt.len() > 50);
        let fr = all.compute(&rt.points, &rt.colors);
        let ft = all.compute(&s.points, &s.colors);
        for (i, (a, t)) in fr.iter().zip(&ft).enumerate() {
            assert!(
                (a - t).abs() <= 1e-3 * t.abs().max(1.0),
                "object {k} feature {} ({}): run time {a}, training {t}",
                i,
                names[i]
            );
        }
        // The segmentation's voxel points (what the daemon classified before) count 2-4 times
        // fewer points: the count feature alone was off by that much.
        let old = sc.seg.clusters[k].points.len() as f32;
        assert!(
            (rt.len() as f32) > 2.0 * old,
            "object {k}: {} classification points vs {old} segmentation voxels",
            rt.len()
        );
    }
}

#[test]
fn any_robot_frame_gives_nearly_the_same_cloud() {
    // An exported training cloud's robot frame need not match the lattice basis: another yaw
    // and origin move the lattice against the object. The count stays within a few per cent.
    let (sc, up, b) = scene_on_its_table();
    let (cy, sy) = (0.866f32, 0.5f32); // 30° yaw about z
    let yaw = [[cy, -sy, 0.0], [sy, cy, 0.0], [0.0, 0.0, 1.0]];
    let mut by = [[0f32; 3]; 3];
    for r in 0..3 {
        for c in 0..3 {
            by[r][c] = (0..3).map(|k| yaw[r][k] * b[k][c]).sum();
        }
    }
    let mut tables = ViewTables::default();
    let view = tables.view(&sc.frame).unwrap();
    for c in &sc.seg.clusters {
        let rt = cloud::from_view(&view, &c.indices, LEAF, Some(up)).unwrap();
        let (p, col) = pixels(&sc.frame, &c.indices);
        let robot = rotate(&by, &p, [0.31, -0.0007, 0.0011]);
        let tr = cloud::voxelise(&robot, &col, LEAF, None).unwrap();
        let ratio = rt.len() as f32 / tr.len() as f32;
        assert!((0.9..1.1).contains(&ratio), "count ratio {ratio}");
        // A camera-axis lattice (no `up`) counts a tilted top face on several layers.
        let cam = cloud::from_view(&view, &c.indices, LEAF, None).unwrap();
        eprintln!(
            "cluster {}: up-aligned {} / robot frame at 30° {} / camera axes {}",
            c.id,
            rt.len(),
            tr.len(),
            cam.len()
        );
    }
}
