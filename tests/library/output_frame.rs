//! `[output] frame` through the daemon's own stages on the demo recording
//! (`fixtures/table.xrec`, objects resting on a table 0.6 m below the camera):
//! - base: each published position is the camera-frame one moved by `base_from_camera`
//!   (≤ 1 mm), boxes contain the moved positions, yaw turns with the base;
//! - table: box bottoms of the objects on the table are within 1 cm of z = 0, positions above;
//! - switching frames at run time keeps every track id (the tracker stays in the camera frame);
//! - a frame without a plane, in the table frame: flagged, and camera-frame numbers.

use crate::common::fixture;
use xtiond::config::{Config, OutputFrame};
use xtiond::daemon::models::Models;
use xtiond::daemon::worker::Stages;
use xtiond::formats::recording::RecordingReader;
use xtiond::geometry::pose::Pose;
use xtiond::RawFrame;
use xtiond_client::transport::detections::{Detections, FRAME_BASE, FRAME_CAMERA, FRAME_TABLE};

const BASE: [f64; 7] = [0.4, -0.25, 0.9, 0.3, -0.6, 0.2, 0.7];

fn config(frame: OutputFrame) -> Config {
    let mut cfg = Config::default();
    cfg.classify.model = Some(fixture("demo.model.json"));
    cfg.output.frame = frame;
    cfg.output.base_from_camera = BASE;
    cfg.normalized()
}

/// Every frame of the demo recording through `stages`, `before(i, stages)` first.
fn run(stages: &mut Stages, mut before: impl FnMut(usize, &mut Stages)) -> Vec<Box<Detections>> {
    let mut r = RecordingReader::open(fixture("table.xrec")).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut out = Vec::new();
    while r.read_frame_into(&mut f).unwrap().is_some() {
        before(out.len(), stages);
        let (seg, tracks) = stages.process(&f).unwrap();
        let mut d = Box::<Detections>::default();
        stages.fill(&f, &seg, &tracks, &mut d);
        out.push(d);
    }
    assert_eq!(out.len(), 5);
    out
}

fn dist(a: [f32; 3], b: [f32; 3]) -> f32 {
    xtiond::geometry::vec3::dist2(a, b).sqrt()
}

#[test]
fn base_positions_are_the_camera_ones_moved_by_the_transform() {
    let cam = run(
        &mut Stages::new(&config(OutputFrame::Camera)).unwrap(),
        |_, _| {},
    );
    let base = run(
        &mut Stages::new(&config(OutputFrame::Base)).unwrap(),
        |_, _| {},
    );
    let cfg = config(OutputFrame::Base);
    let pose = cfg.output.base_pose().unwrap();
    let (mut worst, mut n) = (0.0f32, 0);
    for (c, b) in cam.iter().zip(&base) {
        assert_eq!((c.frame, b.frame), (FRAME_CAMERA, FRAME_BASE));
        assert_eq!(Pose::from_rows(&b.output_from_camera), pose);
        assert_eq!(c.num_objects, b.num_objects);
        for (oc, ob) in c.objects().iter().zip(b.objects()) {
            assert_eq!(oc.track_id, ob.track_id);
            // Moved independently: nalgebra's unit quaternion, in f64, from the config's values.
            let q = nalgebra::UnitQuaternion::from_quaternion(nalgebra::Quaternion::new(
                BASE[6], BASE[3], BASE[4], BASE[5],
            ));
            let p = oc.position.map(|v| v as f64);
            let m = q * nalgebra::Vector3::new(p[0], p[1], p[2])
                + nalgebra::Vector3::new(BASE[0], BASE[1], BASE[2]);
            let moved = [m.x as f32, m.y as f32, m.z as f32];
            worst = worst.max(dist(moved, ob.position));
            // The base box holds the moved centroid; a client gets camera coordinates back.
            for k in 0..3 {
                assert!(ob.box_min[k] <= ob.position[k] && ob.position[k] <= ob.box_max[k]);
            }
            let back = Pose::from_rows(&b.output_from_camera)
                .inverse()
                .apply(ob.position);
            assert!(dist(back, oc.position) < 1e-5);
            n += 1;
        }
    }
    eprintln!("frame=base: {n} objects, worst |published − R·p_camera − t| = {worst:e} m");
    assert!(n >= 20, "{n}");
    assert!(worst <= 1e-3, "{worst} m");
}

#[test]
fn table_box_bottoms_rest_on_z_0_and_positions_are_above() {
    let table = run(
        &mut Stages::new(&config(OutputFrame::Table)).unwrap(),
        |_, _| {},
    );
    let (mut worst, mut n) = (0.0f32, 0);
    for d in &table {
        assert_eq!((d.frame, d.no_plane), (FRAME_TABLE, 0));
        // The camera centre, moved into the table frame: straight above the origin.
        let cam = Pose::from_rows(&d.output_from_camera).apply([0.0; 3]);
        assert!(cam[0].abs() < 1e-6 && cam[1].abs() < 1e-6 && (cam[2] - 0.6).abs() < 0.01);
        for o in d.objects() {
            worst = worst.max(o.box_min[2].abs());
            assert!(o.position[2] > 0.003, "{:?}", o.position);
            assert!(o.box_max[2] > o.position[2]);
            n += 1;
        }
    }
    eprintln!("frame=table: {n} objects, worst |box bottom z| = {worst:.4} m");
    assert!(n >= 20, "{n}");
    assert!(worst <= 0.01, "{worst} m");
    // The lowest visible point of each cluster: just above the plane's inlier band
    // (segment.plane_distance = 1 cm, those points were taken as table), so every object
    // counts as resting and its box bottom is the plane.
    let mut stages = Stages::new(&config(OutputFrame::Table)).unwrap();
    let mut r = RecordingReader::open(fixture("table.xrec")).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let (mut lo, mut hi) = (f32::INFINITY, 0.0f32);
    while r.read_frame_into(&mut f).unwrap().is_some() {
        let (seg, _) = stages.process(&f).unwrap();
        let t = xtiond::geometry::pose::table_from_camera(seg.plane.unwrap()).unwrap();
        for c in &seg.clusters {
            let z = t.bounds(&c.points).unwrap().0[2];
            (lo, hi) = (lo.min(z), hi.max(z));
        }
    }
    eprintln!(
        "frame=table: lowest visible point of each cluster {lo:.4}..{hi:.4} m above the plane"
    );
    assert!(lo >= 0.0 && hi <= 0.015, "{lo}..{hi}");
}

#[test]
fn switching_the_frame_at_run_time_keeps_the_tracks() {
    let cam = run(
        &mut Stages::new(&config(OutputFrame::Camera)).unwrap(),
        |_, _| {},
    );
    let frames = [
        OutputFrame::Camera,
        OutputFrame::Table,
        OutputFrame::Base,
        OutputFrame::Table,
        OutputFrame::Camera,
    ];
    let models = Models::load_now(&config(OutputFrame::Camera).classify).unwrap();
    let mixed = run(
        &mut Stages::new(&config(OutputFrame::Camera)).unwrap(),
        |i, s| {
            s.reconfigure(&config(frames[i]), &models).unwrap();
        },
    );
    for (i, (c, m)) in cam.iter().zip(&mixed).enumerate() {
        assert_eq!(m.frame, frames[i].id(), "frame {i}");
        let back = Pose::from_rows(&m.output_from_camera).inverse();
        let ids = |d: &Detections| d.objects().iter().map(|o| o.track_id).collect::<Vec<_>>();
        assert_eq!(ids(c), ids(m), "frame {i}");
        for (oc, om) in c.objects().iter().zip(m.objects()) {
            // The same Kalman state, moved: back in the camera frame it is the camera run's.
            assert!(
                dist(back.apply(om.position), oc.position) < 1e-5,
                "frame {i}"
            );
            assert_eq!(oc.passes, om.passes);
        }
    }
}

#[test]
fn a_frame_without_a_plane_in_the_table_frame_is_flagged_and_in_camera_coordinates() {
    let mut stages = Stages::new(&config(OutputFrame::Table)).unwrap();
    // No depth at all: no plane, no objects.
    let mut f = RawFrame::boxed_zeroed();
    let h = &mut f.header;
    (h.depth_width, h.depth_height) = (640, 480);
    let (seg, tracks) = stages.process(&f).unwrap();
    assert!(seg.plane.is_none());
    let mut d = Box::<Detections>::default();
    stages.fill(&f, &seg, &tracks, &mut d);
    assert_eq!((d.no_plane, d.frame), (1, FRAME_CAMERA));
    assert!(Pose::from_rows(&d.output_from_camera).is_identity());
    assert_eq!(d.plane, [0.0; 4]);
}
