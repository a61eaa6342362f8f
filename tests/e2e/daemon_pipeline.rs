//! The whole daemon in-process: fake camera (bundled fixture) → shared-memory frames →
//! pipeline → detections, read by subscribers in other threads over real iceoryx2.

use crate::common;
use common::fixture;
use xtiond_client::client::ControlError;

use std::time::Duration;
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};

fn fixture_object_count() -> usize {
    let text =
        std::fs::read_to_string(fixture("table.truth.json")).expect("fixtures/table.truth.json");
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    v["objects"]
        .as_array()
        .expect("truth has an objects array")
        .len()
}

fn config(tag: &str) -> (Config, tempfile::TempDir) {
    let (ipc, dir) = common::isolated_ipc(tag);
    let mut cfg = common::fixture_config(ipc);
    cfg.camera.realtime = false;
    (cfg, dir)
}

#[test]
fn fixture_objects_arrive_at_a_subscriber_in_another_thread() {
    let (cfg, _dir) = config("e2e");
    let expected = fixture_object_count();
    assert!(expected >= 2, "the fixture should hold several objects");
    let daemon = common::start_for(cfg.clone(), 40);
    let ipc = cfg.ipc.clone();
    let reader = std::thread::spawn(move || {
        let client = common::connected(&ipc, 5);
        let mut frames = Vec::new();
        while let Some(d) = client.wait(Duration::from_secs(5)).unwrap() {
            frames.push(d);
            if frames.len() == 20 {
                break;
            }
        }
        frames
    });
    let frames = reader.join().unwrap();
    assert!(
        frames.len() >= 10,
        "received only {} detection messages",
        frames.len()
    );
    for d in &frames {
        assert_eq!(
            d.num_objects as usize, expected,
            "frame {}: {} objects, fixture has {}",
            d.frame_index, d.num_objects, expected
        );
        for o in d.objects() {
            assert!(
                o.points > 0 && o.position[2] > 0.2 && o.position[2] < 1.4,
                "{o:?}"
            );
        }
    }
    // Track ids are stable across frames for a static scene.
    let mut first: Vec<u32> = frames[2].objects().iter().map(|o| o.track_id).collect();
    let mut last: Vec<u32> = frames
        .last()
        .unwrap()
        .objects()
        .iter()
        .map(|o| o.track_id)
        .collect();
    first.sort_unstable();
    last.sort_unstable();
    assert_eq!(first, last, "tracks should persist on a static scene");
    // Sequence numbers increase.
    assert!(frames.windows(2).all(|w| w[1].sequence > w[0].sequence));
    while !daemon.drained() {
        std::thread::sleep(Duration::from_millis(10));
    }
    let r = daemon.join().unwrap();
    assert_eq!(r.frames_in, 40);
    common::assert_accounted(&r);
    assert_eq!(r.frames_failed, 0);
}

#[test]
fn parameters_change_at_run_time_and_bad_values_are_refused() {
    let (cfg, _dir) = config("ctl");
    let daemon = Daemon::start(cfg.clone(), Options::default()).unwrap();
    let client = common::connected(&cfg.ipc, 5);
    let text = client
        .get(Some("segment.voxel_leaf"), Duration::from_secs(5))
        .unwrap();
    assert_eq!(text.trim(), "0.005");
    // SET these assignments, within 5 s.
    let set = |assignments: &[&str]| {
        let owned: Vec<String> = assignments.iter().map(|a| a.to_string()).collect();
        client.set(&owned, Duration::from_secs(5))
    };
    let applied = set(&["segment.voxel_leaf=0.004", "classify.threshold=0.6"]).unwrap();
    assert!(
        applied.reply.contains("segment.voxel_leaf = 0.004"),
        "{applied:?}"
    );
    assert!(applied.config_version >= 1, "{applied:?}");
    // A refusal is an answer, typed apart from a failure to ask: it names the key, and the
    // version in force is the applied change's.
    let refused = set(&["segment.plane_iterations=40", "segment.voxel_leaf=-1"]).unwrap_err();
    let r = refused.refusal().unwrap_or_else(|| panic!("{refused}"));
    assert!(
        r.reason.contains("segment.voxel_leaf"),
        "reason names the key: {r}"
    );
    assert_eq!(r.config_version, applied.config_version, "{r:?}");
    let e = client
        .set(&["segment.no_such_key=1".into()], Duration::from_secs(5))
        .unwrap_err();
    assert!(
        matches!(&e, ControlError::Refused(r) if r.reason.contains("no_such_key")),
        "{e:?}"
    );
    let e = client
        .get(Some("segment.no_such_key"), Duration::from_secs(5))
        .unwrap_err();
    assert!(matches!(&e, ControlError::Refused(_)), "{e:?}");
    let live = daemon.config();
    assert_eq!(live.segment.voxel_leaf, 0.004);
    assert_eq!(live.classify.threshold, 0.6);
    assert_eq!(
        live.segment.plane_iterations, 50,
        "a refused set changes nothing"
    );
    // The pipeline keeps going with the new parameters.
    let before = daemon.report().frames_processed;
    let deadline = std::time::Instant::now() + Duration::from_secs(10);
    while daemon.report().frames_processed < before + 5 {
        assert!(
            std::time::Instant::now() < deadline,
            "pipeline stopped after a parameter change"
        );
        std::thread::sleep(Duration::from_millis(10));
    }
    // Status is published 5 times a second: the newest one soon counts the frames.
    let deadline = std::time::Instant::now() + Duration::from_secs(5);
    loop {
        let s = client.status(Duration::from_secs(5)).unwrap();
        if s.frames_in > 0 && s.config_version == 1 {
            break;
        }
        assert!(
            std::time::Instant::now() < deadline,
            "status never showed the frames and the one applied change: {s:?}"
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    daemon.stop();
    let r = daemon.join().unwrap();
    assert_eq!(r.frames_failed, 0);
}

#[test]
fn a_camera_that_appears_late_is_picked_up() {
    let (mut cfg, dir) = config("late");
    let late = dir.path().join("late.xrec");
    cfg.camera.uri = late.display().to_string();
    cfg.camera.reconnect_interval_ms = 50;
    let daemon = common::start_for(cfg.clone(), 10);
    std::thread::sleep(Duration::from_millis(300));
    assert_eq!(daemon.report().frames_in, 0);
    assert!(
        daemon.report().reconnects >= 2,
        "it should keep retrying: {:?}",
        daemon.report()
    );
    std::fs::copy(fixture("table.xrec"), &late).unwrap();
    common::drained_report(daemon, 20, "never streamed", 10);
}

#[test]
fn demo_model_names_every_fixture_object() {
    let (mut cfg, _dir) = config("labels");
    cfg.classify.model = Some(fixture("demo.model.json"));
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("table.truth.json")).unwrap())
            .unwrap();
    let mut expected: Vec<String> = truth["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["name"].as_str().unwrap().to_string())
        .collect();
    expected.sort();
    let daemon = common::start_for(cfg.clone(), 15);
    let client = common::connected(&cfg.ipc, 5);
    let mut last = None;
    while let Some(d) = client.wait(Duration::from_secs(5)).unwrap() {
        last = Some(d);
        if daemon.drained() && client.wait(Duration::from_millis(200)).unwrap().is_none() {
            break;
        }
    }
    let d = last.expect("detections");
    let mut got: Vec<String> = d
        .objects()
        .iter()
        .map(|o| client.label_name(o.label_id))
        .collect();
    got.sort();
    assert_eq!(
        got,
        expected,
        "labels after {} passes",
        d.objects()[0].passes
    );
    for o in d.objects() {
        assert!(o.probability >= 0.5 && o.passes >= 3, "{o:?}");
        // Each label sits where the truth says that object is.
        let name = client.label_name(o.label_id);
        let t = truth["objects"]
            .as_array()
            .unwrap()
            .iter()
            .find(|t| t["name"] == name.as_str())
            .unwrap();
        let c: Vec<f64> = t["visible_centroid"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_f64().unwrap())
            .collect();
        let dist = ((o.position[0] as f64 - c[0]).powi(2)
            + (o.position[1] as f64 - c[1]).powi(2)
            + (o.position[2] as f64 - c[2]).powi(2))
        .sqrt();
        assert!(dist < 0.03, "{name} at {:?}, truth {c:?}", o.position);
    }
    drop(client);
    daemon.join().unwrap();
}

#[test]
fn a_second_daemon_on_the_same_prefix_is_refused_by_name() {
    let (cfg, _dir) = config("twice");
    let first = Daemon::start(cfg.clone(), Options::default()).unwrap();
    let err = match Daemon::start(cfg.clone(), Options::default()) {
        Ok(second) => {
            second.stop();
            let _ = second.join();
            first.stop();
            let _ = first.join();
            panic!("a second daemon on the same prefix started");
        }
        Err(e) => e.to_string(),
    };
    assert!(
        err.contains("another xtiond is running") && err.contains(&cfg.ipc.prefix),
        "{err}"
    );
    // The first one is unharmed: it still serves detections.
    let client = common::connected(&cfg.ipc, 5);
    assert!(client.wait(Duration::from_secs(10)).unwrap().is_some());
    drop(client);
    first.stop();
    let r = first.join().unwrap();
    assert_eq!(r.frames_failed, 0);
    // Once it has stopped, the prefix is free again.
    let again = common::start_for(cfg, 5);
    let r = again.join().unwrap();
    assert_eq!(r.frames_in, 5);
}
