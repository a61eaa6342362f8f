//! The Python example client (official `iceoryx2` PyPI binding) reads what Rust publishes.
//! Skips, saying so, when python3 or the `iceoryx2` module is missing (`.ci/run` installs it).

use crate::common;

use std::process::{Command, Stdio};
use std::time::Duration;
use xtiond_client::transport::detections::DetectionsPublisher;
use xtiond_client::transport::labels::{LabelTable, LabelsPublisher};
use xtiond_client::transport::node;

fn python_with_iceoryx2() -> bool {
    Command::new("python3")
        .args(["-c", "import iceoryx2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false)
}

#[test]
fn python_client_reads_published_detections() {
    if !python_with_iceoryx2() {
        eprintln!(
            "SKIP: python3 with the `iceoryx2` module is missing (pip install iceoryx2==0.10.0)"
        );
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
    let done = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(false));
    let d2 = done.clone();
    let waiter = std::thread::spawn(move || {
        let o = child.wait_with_output();
        d2.store(true, std::sync::atomic::Ordering::SeqCst);
        o
    });
    let deadline = std::time::Instant::now() + Duration::from_secs(30);
    let mut i = 0u64;
    while !done.load(std::sync::atomic::Ordering::SeqCst) {
        assert!(
            std::time::Instant::now() < deadline,
            "python client did not finish in 30 s"
        );
        labels.update_connections();
        det.publish(|d| {
            d.frame_index = 1000 + i;
            d.sequence = i;
            d.num_objects = 2;
            d.objects[0].track_id = 7;
            d.objects[0].label_id = 1;
            d.objects[0].probability = 0.75;
            d.objects[0].position = [0.1, -0.2, 0.9 + i as f32 * 0.001];
            d.objects[1].track_id = 8;
            d.objects[1].label_id = -1;
        })
        .unwrap();
        i += 1;
        std::thread::sleep(Duration::from_millis(30));
    }
    let output = waiter.join().unwrap().unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "python client failed: {}\n{}",
        stdout,
        String::from_utf8_lossy(&output.stderr)
    );
    let lines: Vec<serde_json::Value> = stdout
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect();
    assert_eq!(lines.len(), 5);
    let mut prev = None;
    for v in &lines {
        let seq = v["sequence"].as_u64().unwrap();
        assert_eq!(v["frame"].as_u64().unwrap(), 1000 + seq);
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
    }
}
