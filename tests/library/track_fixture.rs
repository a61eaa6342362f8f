//! The tracker behind the real segmentation, on the committed synthetic fixture
//! (fixtures/table.xrec: a tabletop with independent Kinect-like noise per frame).

use std::collections::BTreeSet;
use std::path::PathBuf;
use xtiond::config::Config;
use xtiond::formats::recording::RecordingReader;
use xtiond::synth;
use xtiond::track::{Observation, Tracker};
use xtiond_client::frame::RawFrame;

#[test]
fn each_fixture_object_keeps_one_track_over_the_recording() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    let truth = synth::read_truth(&dir.join("table.truth.json")).unwrap();
    let cfg = Config::default();
    let mut seg = xtiond::pipeline::Segmenter::new(&cfg.segment).unwrap();
    let mut tracker = Tracker::new(&cfg.track, 0);
    let mut f = RawFrame::boxed_zeroed();
    // object index -> the track ids it was reported under
    let mut ids_of: Vec<BTreeSet<u32>> = vec![BTreeSet::new(); truth.objects.len()];
    let mut frames = 0;
    for _loop in 0..2 {
        let mut r = RecordingReader::open(dir.join("table.xrec")).unwrap();
        while r.read_frame_into(&mut f).unwrap().is_some() {
            let s = seg.segment_frame(&f).unwrap();
            let obs: Vec<Observation> = s
                .clusters
                .iter()
                .map(|c| Observation {
                    position: c.centroid,
                    extents: [0, 1, 2].map(|a| c.max[a] - c.min[a]),
                    points: c.points.len() as u32,
                    probabilities: None,
                    yaw: None,
                })
                .collect();
            let states = tracker.update(&obs, cfg.classify.threshold);
            assert_eq!(states.len(), obs.len());
            for st in &states {
                // The object this track is on: the nearest visible centroid.
                let (oi, d) = truth
                    .objects
                    .iter()
                    .enumerate()
                    .map(|(i, o)| {
                        let d = (0..3)
                            .map(|a| (st.position[a] as f64 - o.visible_centroid[a]).powi(2))
                            .sum::<f64>()
                            .sqrt();
                        (i, d)
                    })
                    .min_by(|a, b| a.1.total_cmp(&b.1))
                    .unwrap();
                assert!(d < 0.03, "track {} is {d:.3} m from any object", st.id);
                ids_of[oi].insert(st.id);
                assert_eq!(st.points, obs[st.observation.unwrap()].points);
            }
            frames += 1;
        }
    }
    assert!(frames >= 10);
    for (o, ids) in truth.objects.iter().zip(&ids_of) {
        assert_eq!(ids.len(), 1, "{} was tracked under ids {ids:?}", o.name);
    }
    let all: BTreeSet<u32> = ids_of.iter().flatten().copied().collect();
    assert_eq!(all.len(), truth.objects.len(), "one distinct id per object");
    // The camera looks away: every track expires after expire_frames empty frames.
    for _ in 0..cfg.track.expire_frames {
        assert!(!tracker.tracks(0.5).is_empty());
        tracker.update(&[], 0.5);
    }
    assert!(tracker.tracks(0.5).is_empty());
}

/// `classify.pose_model`: with an SVM label model (no yaw of its own) the daemon's stages take
/// each object's yaw from a CPH model's best view, and the Kalman-filtered track yaw follows
/// the true yaw of the red box (0.10 x 0.12 footprint, 20°) on every frame. The green box
/// (0.14 x 0.09, -35°) is right on its first frame, but its visible faces' principal axis
/// flips by 90° on later frames, so its filtered yaw is not asserted (see docs/tracking.md).
#[test]
fn pose_model_gives_svm_tracks_a_yaw() {
    let dir = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("fixtures");
    let truth = synth::read_truth(&dir.join("table.truth.json")).unwrap();
    let yaw_of = |with_pose: bool| -> Vec<Vec<(String, f32)>> {
        let mut cfg = Config::default();
        cfg.classify.model = Some(dir.join("demo.model.json"));
        if with_pose {
            cfg.classify.pose_model = Some(dir.join("cph.model.json"));
        }
        let mut stages = xtiond::daemon::worker::Stages::new(&cfg).unwrap();
        let mut f = RawFrame::boxed_zeroed();
        let mut r = RecordingReader::open(dir.join("table.xrec")).unwrap();
        let mut out = Vec::new();
        while r.read_frame_into(&mut f).unwrap().is_some() {
            let (seg, tracks) = stages.process(&f).unwrap();
            let mut frame = Vec::new();
            for t in &tracks {
                let c = &seg.clusters[t.observation.unwrap()];
                let o = truth
                    .objects
                    .iter()
                    .min_by(|a, b| {
                        let d = |o: &synth::ObjectTruth| -> f64 {
                            (0..3)
                                .map(|k| (c.centroid[k] as f64 - o.visible_centroid[k]).powi(2))
                                .sum()
                        };
                        d(a).total_cmp(&d(b))
                    })
                    .unwrap();
                assert!(t.yaw.is_finite());
                frame.push((o.name.clone(), t.yaw));
            }
            out.push(frame);
        }
        out
    };
    // Angle distance modulo a half turn (a box looks the same turned by 180°).
    let off = |a: f32, deg: f32| {
        let d = (a - deg.to_radians()).rem_euclid(std::f32::consts::PI);
        d.min(std::f32::consts::PI - d).to_degrees()
    };
    let with = yaw_of(true);
    assert_eq!(with.len(), 5);
    for frame in &with {
        let red = frame
            .iter()
            .find(|(n, _)| n == "red_box")
            .expect("red box tracked")
            .1;
        assert!(off(red, 20.0) < 5.0, "red box yaw {:.1}°", red.to_degrees());
    }
    let green = with[0].iter().find(|(n, _)| n == "green_box").unwrap().1;
    assert!(
        off(green, -35.0) < 5.0,
        "green box yaw {:.1}°",
        green.to_degrees()
    );
    // Without a pose model an SVM gives no yaw at all.
    let without = yaw_of(false);
    assert!(without.iter().flatten().all(|(_, y)| *y == 0.0));

    // A pose model that is not a CPH model is refused, naming the key.
    let mut cfg = Config::default();
    cfg.classify.pose_model = Some(dir.join("demo.model.json"));
    let err = xtiond::daemon::worker::Stages::new(&cfg)
        .err()
        .expect("an SVM pose model is refused")
        .to_string();
    assert!(
        err.contains("classify.pose_model") && err.contains("not a CPH"),
        "{err}"
    );
}
