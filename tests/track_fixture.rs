//! The tracker behind the real segmentation, on the committed synthetic fixture
//! (fixtures/table.xrec: a tabletop with independent Kinect-like noise per frame).

use std::collections::BTreeSet;
use std::path::PathBuf;
use xtiond::config::Config;
use xtiond::frame::RawFrame;
use xtiond::recording::RecordingReader;
use xtiond::synth;
use xtiond::track::{Observation, Tracker};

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
