//! The multi-object tracker the daemon calls once per frame (src/track/tracker.rs).

use rand::{seq::SliceRandom, Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;
use xtiond::config::TrackConfig;
use xtiond::track::{Observation, TrackError, Tracker};

fn obs(p: [f32; 3]) -> Observation {
    Observation {
        position: p,
        extents: [0.05, 0.04, 0.03],
        points: 300,
        probabilities: None,
        yaw: None,
    }
}

fn jitter(rng: &mut impl Rng, p: [f32; 3], mm: f32) -> [f32; 3] {
    p.map(|v| v + rng.gen_range(-mm..mm) * 1e-3)
}

#[test]
fn two_objects_keep_their_ids_with_jitter_and_a_new_one_gets_a_new_id() {
    let cfg = TrackConfig::default(); // gate 5 cm
    let mut tr = Tracker::new(&cfg, 0);
    let mut rng = Xoshiro256PlusPlus::seed_from_u64(1);
    let a = [0.0, 0.0, 1.0];
    let b = [0.12, 0.02, 1.05];
    let c = [-0.2, 0.05, 0.8];
    let mut ids: Option<(u32, u32)> = None;
    for frame in 0..60 {
        let mut scene = vec![(0, jitter(&mut rng, a, 8.0)), (1, jitter(&mut rng, b, 8.0))];
        if frame >= 30 {
            scene.push((2, jitter(&mut rng, c, 8.0)));
        }
        scene.shuffle(&mut rng); // the segmentation's cluster order is arbitrary
        let input: Vec<Observation> = scene.iter().map(|(_, p)| obs(*p)).collect();
        let out = tr.update(&input, 0.5);
        assert_eq!(out.len(), input.len());
        let mut id_of = [0u32; 3];
        for (i, s) in out.iter().enumerate() {
            assert_eq!(s.observation, Some(i), "states come in observation order");
            assert_eq!(s.unseen, 0);
            assert_eq!(s.label, None, "no classifier: unclassified");
            assert_eq!(s.passes, 0);
            id_of[scene[i].0] = s.id;
        }
        match ids {
            None => {
                assert_ne!(id_of[0], id_of[1]);
                assert!(id_of[0] >= 1 && id_of[1] >= 1);
                ids = Some((id_of[0], id_of[1]));
            }
            Some((ia, ib)) => {
                assert_eq!((id_of[0], id_of[1]), (ia, ib), "frame {frame}: ids changed");
            }
        }
        if frame >= 30 {
            let (ia, ib) = ids.unwrap();
            assert!(
                id_of[2] != ia && id_of[2] != ib,
                "the new object needs a new id"
            );
        }
    }
    // The filtered positions sit close to the true ones (jitter ±8 mm averaged out).
    let states = tr.tracks(0.5);
    assert_eq!(states.len(), 3);
    let a_state = states.iter().find(|s| s.id == ids.unwrap().0).unwrap();
    let err: f32 = (0..3)
        .map(|i| (a_state.position[i] - a[i]).powi(2))
        .sum::<f32>()
        .sqrt();
    assert!(err < 0.004, "filtered position off by {err} m");
}

#[test]
fn an_unseen_track_expires_after_expire_frames() {
    let cfg = TrackConfig {
        expire_frames: 5,
        ..TrackConfig::default()
    };
    let mut tr = Tracker::new(&cfg, 0);
    let p = [0.0, 0.0, 1.0];
    let id = tr.update(&[obs(p)], 0.5)[0].id;
    for unseen in 1..5 {
        assert!(
            tr.update(&[], 0.5).is_empty(),
            "unseen tracks are not returned"
        );
        let live = tr.tracks(0.5);
        assert_eq!(live.len(), 1, "still alive after {unseen} unseen frames");
        assert_eq!(live[0].unseen, unseen);
        assert_eq!(live[0].observation, None);
    }
    // Seen again before expiring: same id, counter reset.
    assert_eq!(tr.update(&[obs(p)], 0.5)[0].id, id);
    for _ in 0..4 {
        tr.update(&[], 0.5);
    }
    assert_eq!(tr.tracks(0.5).len(), 1);
    tr.update(&[], 0.5); // the 5th unseen frame
    assert!(tr.tracks(0.5).is_empty(), "expired after 5 unseen frames");
    let again = tr.update(&[obs(p)], 0.5)[0].id;
    assert_ne!(
        again, id,
        "an expired track's object comes back as a new track"
    );
}

#[test]
fn gating_rejects_far_jumps() {
    let mut cfg = TrackConfig::default();
    let mut tr = Tracker::new(&cfg, 0);
    let id = tr.update(&[obs([0.0, 0.0, 1.0])], 0.5)[0].id;
    // 3 cm: inside the 5 cm gate.
    assert_eq!(tr.update(&[obs([0.03, 0.0, 1.0])], 0.5)[0].id, id);
    // 20 cm: outside; a new track, the old one unseen.
    let s = tr.update(&[obs([0.25, 0.0, 1.0])], 0.5);
    assert_ne!(s[0].id, id);
    let live = tr.tracks(0.5);
    assert_eq!(live.len(), 2);
    assert_eq!(live.iter().find(|t| t.id == id).unwrap().unseen, 1);
    // A wider gate at run time accepts the jump.
    cfg.gate = 0.5;
    tr.set_config(&cfg);
    let far = tr.update(&[obs([0.9, 0.0, 1.0]), obs([0.0, 0.0, 1.4])], 0.5);
    assert!(far.iter().any(|t| t.id == id), "{far:?}");
}

#[test]
fn labels_become_confident_over_passes() {
    let cfg = TrackConfig::default();
    let mut tr = Tracker::new(&cfg, 3);
    let mut o = obs([0.0, 0.0, 1.0]);
    // Weak single-pass evidence for class 2: below the threshold on its own.
    o.probabilities = Some(vec![0.3, 0.25, 0.45]);
    o.yaw = Some(0.5);
    let s = tr.update(std::slice::from_ref(&o), 0.6)[0].clone();
    assert_eq!((s.label, s.passes), (None, 1), "{s:?}");
    // The same still view again and again is one view: no more confident than one pass.
    for _ in 0..10 {
        let still = tr.update(std::slice::from_ref(&o), 0.6)[0].clone();
        assert_eq!((still.label, still.views), (None, 1), "{still:?}");
        assert!(
            (still.probability - s.probability).abs() < 1e-5,
            "{still:?}"
        );
    }
    // Seen differently (turned: its visible length 2 cm longer each time), each view is new
    // evidence.
    let mut last = s;
    for n in 1..=3 {
        o.extents[0] += 0.02;
        last = tr.update(std::slice::from_ref(&o), 0.6)[0].clone();
        assert_eq!(last.passes, 11 + n);
        assert_eq!(last.views, 1 + n);
    }
    assert_eq!(last.label, Some(2), "{last:?}");
    assert!(last.probability > 0.6);
    assert!((last.yaw - 0.5).abs() < 1e-4);
    // A frame without a classifier result does not count as a pass.
    let mut bare = o.clone();
    bare.probabilities = None;
    assert_eq!(tr.update(&[bare], 0.6)[0].passes, 14);
}

/// A tracker of two classes with these yaw symmetries.
fn two_class_tracker(symmetry: [u32; 2]) -> Tracker {
    let mut tr = Tracker::new(&TrackConfig::default(), 2);
    tr.set_yaw_symmetry(&symmetry);
    tr
}

#[test]
fn rotationally_symmetric_classes_report_no_yaw() {
    let mut tr = two_class_tracker([1, 0]);
    let mut o = obs([0.0, 0.0, 1.0]);
    o.probabilities = Some(vec![0.05, 0.95]);
    o.yaw = Some(1.2);
    assert_eq!(tr.update(std::slice::from_ref(&o), 0.5)[0].yaw, 0.0);
    o.position = [0.3, 0.0, 1.0];
    o.probabilities = Some(vec![0.95, 0.05]);
    let s = tr.update(std::slice::from_ref(&o), 0.5);
    assert!((s[0].yaw - 1.2).abs() < 1e-6);
}

#[test]
fn bad_observations_are_typed_errors_or_skipped() {
    let mut tr = Tracker::new(&TrackConfig::default(), 3);
    let good = obs([0.0, 0.0, 1.0]);
    let mut wrong_len = good.clone();
    wrong_len.probabilities = Some(vec![0.5, 0.5]);
    let e = tr
        .try_update(&[good.clone(), wrong_len.clone()], 0.5)
        .unwrap_err();
    assert!(
        matches!(e, TrackError::InvalidObservation { index: 1, .. }),
        "{e}"
    );
    assert!(e.to_string().contains("expected 3"), "{e}");
    assert!(tr.tracks(0.5).is_empty(), "strict update changed nothing");
    assert_eq!(tr.frame(), 0);
    let mut nan = good.clone();
    nan.position[1] = f32::NAN;
    assert!(tr.try_update(&[nan.clone()], 0.5).is_err());
    // Lenient: NaN position skipped, bad probabilities ignored, the rest tracked.
    let out = tr.update(&[nan, wrong_len], 0.5);
    assert_eq!(out.len(), 1);
    assert_eq!(out[0].observation, Some(1));
    assert_eq!(out[0].passes, 0);
}

#[test]
fn default_symmetry_table_for_the_atwork_names() {
    let names = [
        "Small_Nut",
        "Bearing",
        "Bearing_Box",
        "Red_Container",
        "Axis",
        "Motor",
    ];
    assert_eq!(
        xtiond::track::default_yaw_symmetry(&names),
        vec![6, 0, 1, 2, 2, 1]
    );
}

#[test]
fn a_half_turn_symmetric_class_keeps_a_stable_yaw() {
    let mut tr = two_class_tracker([2, 1]);
    let mut o = obs([0.0, 0.0, 1.0]);
    o.probabilities = Some(vec![0.9, 0.1]);
    let mut last = 0.0;
    for i in 0..40 {
        // The best-matching view of a box flips by π every third frame.
        o.yaw = Some(if i % 3 == 2 {
            0.3 - std::f32::consts::PI
        } else {
            0.3
        });
        last = tr.update(std::slice::from_ref(&o), 0.5)[0].yaw;
    }
    assert!((last - 0.3).abs() < 0.01, "yaw {last}");
}
