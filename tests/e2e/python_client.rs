//! The Python example client (official `iceoryx2` PyPI binding) reads what Rust publishes;
//! and, like the Rust client, reports a killed daemon gone after the silence, resumes with a
//! new one (back, restarted with its pid) and names its objects from the new daemon's label
//! table. Skips, saying so, when python3 or the `iceoryx2` module is missing (`.ci/run`
//! installs it).

use crate::common;

use super::daemon_process::{model_classes, write_config, DaemonProcess, LineReader};

use std::process::{Command, Stdio};
use std::time::{Duration, Instant};
use xtiond_client::client::{detections_json, label_name_in};
use xtiond_client::transport::detections::{Detections, DetectionsPublisher, FRAME_TABLE};
use xtiond_client::transport::labels::{LabelTable, LabelsPublisher};
use xtiond_client::transport::node;

/// Whether python3 has the `iceoryx2` module (saying SKIP when not).
fn python_with_iceoryx2() -> bool {
    let found = Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if !found {
        eprintln!(
            "SKIP: python3 with the `iceoryx2` module is missing (pip install iceoryx2==0.10.0)"
        );
    }
    found
}

#[test]
fn python_client_reads_published_detections() {
    if !python_with_iceoryx2() {
        return;
    }
    let (cfg, dir) = common::isolated_ipc("py");
    let n = node(&cfg, "daemon").unwrap();
    let det = DetectionsPublisher::create(&n, &cfg).unwrap();
    let labels = LabelsPublisher::create(&n, &cfg).unwrap();
    labels
        .publish(&LabelTable::new(1, &["M20".into(), "Axis".into()]))
        .unwrap();
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/python/watch_detections.py"
    );
    let child = Command::new("python3")
        .args([
            script,
            "--prefix",
            &cfg.prefix,
            "--root",
            dir.path().to_str().unwrap(),
            "--count",
            "5",
            "--json",
            "--timeout",
            "20",
        ])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    // Publish at ~30 Hz until the client has read its five messages and exited.
    let mut sent = std::collections::BTreeMap::new();
    let fill = |i: u64, d: &mut Detections| {
        d.frame_index = 1000 + i;
        d.sequence = i;
        d.device_timestamp_us = 5_000_000 + i * 33_333;
        d.grab_time_ns = 1_797_000_000_000_000_000 + i;
        d.latency_us = 4_321;
        d.labels_version = 1;
        d.frame = FRAME_TABLE;
        d.output_from_camera = std::array::from_fn(|k| 0.25 * k as f32 - 1.5);
        d.no_plane = (i % 2) as u32;
        d.plane = [0.0, -0.8, -0.6, 0.7];
        d.truncated = 3;
        d.num_objects = 2;
        d.objects[0].track_id = 7;
        d.objects[0].label_id = 1;
        d.objects[0].probability = 0.75;
        d.objects[0].p_unknown = 0.125;
        d.objects[0].passes = 4;
        d.objects[0].position = [0.1, -0.2, 0.9 + i as f32 * 0.001];
        d.objects[0].yaw = -1.25;
        d.objects[0].extents = [0.05, 0.03, 0.01];
        d.objects[0].box_min = [0.07, -0.22, 0.0];
        d.objects[0].box_max = [0.13, -0.18, 0.02];
        d.objects[0].points = 321;
        d.objects[0].pixels = 1234;
        d.objects[1].track_id = 8;
        d.objects[1].label_id = -1;
        d.objects[1].p_unknown = 0.9;
    };
    let output = crate::daemon_process::publish_until_exit(child, &det, &labels, |i, d| {
        let mut copy = Detections::default();
        fill(i, &mut copy);
        sent.insert(i, copy);
        fill(i, d);
    });
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "python client failed: {}\n{}",
        stdout,
        String::from_utf8_lossy(&output.stderr)
    );
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str::<serde_json::Value>(l).unwrap())
        .filter(|v| v.get("event").is_none())
        .collect();
    assert_eq!(lines.len(), 5);
    let mut prev = None;
    for v in &lines {
        let seq = v["sequence"].as_u64().unwrap();
        assert_eq!(v["frame_index"].as_u64().unwrap(), 1000 + seq);
        if let Some(p) = prev {
            assert!(seq > p, "sequence must increase");
        }
        prev = Some(seq);
        let objs = v["objects"].as_array().unwrap();
        assert_eq!(objs.len(), 2);
        assert_eq!(objs[0]["track_id"], 7);
        assert_eq!(objs[0]["label"], "Axis");
        assert_eq!(objs[1]["label"], "unclassified");
        assert!((objs[0]["probability"].as_f64().unwrap() - 0.75).abs() < 1e-6);
        let z = objs[0]["position"][2].as_f64().unwrap();
        assert!(
            (z - (0.9 + seq as f64 * 0.001)).abs() < 1e-5,
            "z {z} for seq {seq}"
        );
        // Every field the Python client prints is the one `watch --json` prints, exactly.
        let names = ["M20".to_string(), "Axis".to_string()];
        let mut rust = detections_json(&sent[&seq], |id| label_name_in(&names, id));
        // The publisher stamps its own publish time as it sends.
        assert!(v["publish_time_ns"].as_u64().unwrap() > 1_700_000_000_000_000_000);
        rust["publish_time_ns"] = v["publish_time_ns"].clone();
        same_fields(v, &rust, "");
        // And it prints every key `watch --json` does.
        let keys = |j: &serde_json::Value| -> Vec<String> {
            j.as_object().unwrap().keys().cloned().collect()
        };
        assert_eq!(keys(v), keys(&rust));
        assert_eq!(keys(&v["objects"][0]), keys(&rust["objects"][0]));
    }
}

/// Each key of `py` has the same value in `rust` (numbers compared as f32: Python prints the
/// f32 widened to a double, serde_json the shortest f32 text).
fn same_fields(py: &serde_json::Value, rust: &serde_json::Value, at: &str) {
    use serde_json::Value as V;
    match (py, rust) {
        (V::Object(p), V::Object(r)) => {
            for (k, pv) in p {
                let rv = r
                    .get(k)
                    .unwrap_or_else(|| panic!("{at}.{k}: not in watch --json"));
                same_fields(pv, rv, &format!("{at}.{k}"));
            }
        }
        (V::Array(p), V::Array(r)) => {
            assert_eq!(p.len(), r.len(), "{at}");
            for (k, (pv, rv)) in p.iter().zip(r).enumerate() {
                same_fields(pv, rv, &format!("{at}[{k}]"));
            }
        }
        (V::Number(p), V::Number(r)) => assert_eq!(
            p.as_f64().unwrap() as f32,
            r.as_f64().unwrap() as f32,
            "{at}"
        ),
        (p, r) => assert_eq!(p, r, "{at}"),
    }
}

#[test]
fn python_client_follows_a_killed_and_restarted_daemon() {
    if !python_with_iceoryx2() {
        return;
    }
    let (ipc, dir) = common::isolated_ipc("py-restart");
    let demo = write_config(dir.path(), &ipc, "demo.model.json");
    let atwork = write_config(dir.path(), &ipc, "default.model.json");
    let first = DaemonProcess::spawn(&demo);
    let script = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/examples/python/watch_detections.py"
    );
    let silence = Duration::from_millis(1500);
    let mut py = LineReader::spawn(
        Command::new("python3")
            .arg(script)
            .args(["--prefix", &ipc.prefix, "--root"])
            .arg(ipc.root.as_ref().unwrap())
            .args([
                "--count",
                "1000000",
                "--json",
                "--timeout",
                "30",
                "--silence-ms",
            ])
            .arg(silence.as_millis().to_string()),
    );
    let json = |l: &str| serde_json::from_str::<serde_json::Value>(l).unwrap();
    let demo_names = model_classes("demo.model.json");
    let atwork_names = model_classes("default.model.json");
    // Every object named from `names` (or unclassified): never label#N, never the other
    // daemon's names.
    let named_from = |v: &serde_json::Value, names: &[String]| {
        v["objects"].as_array().unwrap().iter().all(|o| {
            let l = o["label"].as_str().unwrap();
            // "unknown": none of the objects the model knows.
            l == "unclassified" || l == "unknown" || names.iter().any(|n| n == l)
        })
    };
    let classified = |v: &serde_json::Value| {
        v["objects"]
            .as_array()
            .is_some_and(|o| o.iter().any(|o| o["label_id"].as_i64().unwrap() >= 0))
    };
    py.expect("a classified object", Duration::from_secs(40), |l| {
        let v = json(l);
        classified(&v) && {
            assert!(named_from(&v, &demo_names), "{l}");
            true
        }
    });
    first.kill9();
    let killed = Instant::now();
    let (t, line) = py.expect("gone", silence + Duration::from_secs(3), |l| {
        json(l).get("event").is_some()
    });
    let after = t.duration_since(killed);
    eprintln!("Python client: `{line}` {after:?} after the SIGKILL");
    assert_eq!(json(&line)["event"], "gone", "{line}");
    assert!(after <= silence + Duration::from_secs(1), "{after:?}");
    let second = DaemonProcess::spawn(&atwork);
    let (_, line) = py.expect("back", Duration::from_secs(30), |l| {
        json(l).get("event").is_some()
    });
    assert_eq!(json(&line)["event"], "back", "{line}");
    py.expect("restarted", Duration::from_secs(30), |l| {
        let v = json(l);
        if v.get("event").is_none() {
            // Detections of the new daemon before its status: already its names.
            assert!(named_from(&v, &atwork_names), "{l}");
            return false;
        }
        assert_eq!(v["event"], "restarted", "{l}");
        assert_eq!(v["pid"], second.pid(), "{l}");
        true
    });
    for _ in 0..10 {
        let (_, l) = py.expect("detections", Duration::from_secs(30), |_| true);
        assert!(named_from(&json(&l), &atwork_names), "{l}");
    }
    second.kill9();
}
