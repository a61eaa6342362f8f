//! `xtiond snapshot` through the real binary: from a recording frame, and from a running
//! daemon (in this process, real iceoryx2). The picture must show every object of the bundled
//! scene tinted where its pixels are, leave the background alone, and name the classes the
//! demo model gives them.

use crate::common;
use common::{fixture, truth_names};

use common::OutputWithin;
use std::collections::BTreeSet;
use std::path::Path;
use std::process::Command;
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};
use xtiond::formats::recording::RecordingReader;
use xtiond::pipeline::Segmenter;
use xtiond::RawFrame;

fn frame(i: usize) -> Box<RawFrame> {
    let mut rec = RecordingReader::open(fixture("table.xrec")).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    for _ in 0..=i {
        rec.read_frame_into(&mut f).unwrap().unwrap();
    }
    f
}

fn decode_png(path: &Path) -> (u32, u32, Vec<u8>) {
    let dec = png::Decoder::new(std::io::BufReader::new(std::fs::File::open(path).unwrap()));
    let mut r = dec.read_info().unwrap();
    let mut buf = vec![0; r.output_buffer_size()];
    let info = r.next_frame(&mut buf).unwrap();
    assert_eq!(info.color_type, png::ColorType::Rgb);
    buf.truncate(info.buffer_size());
    (info.width, info.height, buf)
}

/// The picture against the frame it was drawn from: each object's pixels mostly changed
/// (tinted; labels may cover a few), and a background corner untouched.
fn check_picture(png: &Path, f: &RawFrame) {
    let (w, h, img) = decode_png(png);
    assert_eq!((w, h), (f.header.color_width, f.header.color_height));
    let raw = f.color();
    let mut seg = Segmenter::new(&Config::default().segment).unwrap();
    let s = seg.segment_frame(f).unwrap();
    assert_eq!(s.clusters.len(), truth_names().len());
    for c in &s.clusters {
        let changed = c
            .indices
            .iter()
            .filter(|&&i| {
                let i = i as usize * 3;
                img[i..i + 3] != raw[i..i + 3]
            })
            .count();
        assert!(
            changed * 10 >= c.indices.len() * 9,
            "cluster {}: only {changed} of {} pixels tinted",
            c.id,
            c.indices.len()
        );
    }
    // The bottom-left corner is table, away from every object and label.
    for (x, y) in [(5usize, 470usize), (20, 450), (630, 470)] {
        let i = (y * w as usize + x) * 3;
        assert_eq!(
            img[i..i + 3],
            raw[i..i + 3],
            "background pixel ({x}, {y}) changed"
        );
    }
}

fn labels_of(json: &serde_json::Value) -> BTreeSet<String> {
    json["objects"]
        .as_array()
        .unwrap()
        .iter()
        .map(|o| o["label"].as_str().unwrap().to_string())
        .collect()
}

/// `xtiond snapshot --json --recording REC ARGS --model demo -o OUT` (within `secs`): what it
/// printed.
fn snapshot_json(
    recording: &std::path::Path,
    args: &[&str],
    out: &std::path::Path,
    secs: u64,
) -> serde_json::Value {
    let o = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["snapshot", "--json", "--recording"])
        .arg(recording)
        .args(args)
        .arg("--model")
        .arg(fixture("demo.model.json"))
        .arg("-o")
        .arg(out)
        .output_within(secs)
        .unwrap();
    common::ok_json(&o, "xtiond snapshot")
}

#[test]
fn snapshot_of_a_recording_frame_tints_and_names_every_object() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("snap.png");
    let json = snapshot_json(
        &fixture("table.xrec"),
        &["--frame", "3", "--passes", "3"],
        &out,
        120,
    );
    assert_eq!(json["frame_index"], 3);
    assert_eq!(labels_of(&json), truth_names());
    for obj in json["objects"].as_array().unwrap() {
        assert_eq!(obj["passes"], 3, "{obj}");
    }
    top_classes_are_this_frames(&json);
    check_picture(&out, &frame(3));

    // Past the end: says how many frames there are, writes nothing.
    let out2 = dir.path().join("none.png");
    let o = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["snapshot", "--recording"])
        .arg(fixture("table.xrec"))
        .args(["--frame", "99", "-o"])
        .arg(&out2)
        .output_within(60)
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("has 5 frames; --frame 99 is past its end"),
        "{err}"
    );
    assert!(!out2.exists());
}

#[test]
fn snapshot_of_a_running_daemon_shows_its_latest_frame() {
    let (ipc, _dir) = common::isolated_ipc("snap");
    let cfg = common::demo_config(ipc);
    let daemon = Daemon::start(cfg.clone(), Options::default()).unwrap();
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("live.png");
    let o = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["snapshot", "--json", "--timeout", "20", "--prefix"])
        .arg(&cfg.ipc.prefix)
        .arg("--ipc-root")
        .arg(cfg.ipc.root.as_ref().unwrap())
        .arg("-o")
        .arg(&out)
        .output_within(60)
        .unwrap();
    daemon.stop();
    daemon.join().unwrap();
    let json = common::ok_json(&o, "xtiond snapshot");
    assert_eq!(labels_of(&json), truth_names());
    top_classes_are_this_frames(&json);
    // The recording loops: frame index i is recorded frame i mod 5.
    let i = json["frame_index"].as_u64().unwrap() as usize % 5;
    check_picture(&out, &frame(i));
}

/// Every object of a `snapshot --json` carries this frame's most probable classes, best first,
/// probabilities in [0, 1], and a classified object's label is among them (what an
/// unclassified one was torn between is read the same way).
fn top_classes_are_this_frames(json: &serde_json::Value) {
    for obj in json["objects"].as_array().unwrap() {
        let top = obj["top_classes"].as_array().expect("top_classes");
        assert!(top.len() >= 2, "{obj}");
        let p: Vec<f64> = top
            .iter()
            .map(|t| t["probability"].as_f64().unwrap())
            .collect();
        assert!(p.windows(2).all(|w| w[0] >= w[1]), "{obj}");
        assert!(p.iter().all(|v| (0.0..=1.0).contains(v)), "{obj}");
        let label = obj["label"].as_str().unwrap();
        if label != "unclassified" && label != "unknown" {
            assert!(top.iter().any(|t| t["label"] == label), "{obj}");
        }
    }
}

#[test]
fn snapshot_without_a_daemon_says_so() {
    let (ipc, _dir) = common::isolated_ipc("snapnone");
    let out_dir = tempfile::tempdir().unwrap();
    let out = out_dir.path().join("none.png");
    let o = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["snapshot", "--timeout", "0.5", "--prefix"])
        .arg(&ipc.prefix)
        .arg("--ipc-root")
        .arg(ipc.root.as_ref().unwrap())
        .arg("-o")
        .arg(&out)
        .output_within(60)
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no daemon is publishing"), "{err}");
    assert!(!out.exists());
}

/// A busy frame (the synthetic `clutter` scene: seventeen objects in rows a few centimetres
/// apart): `snapshot --json` gives every object a label box, inside 640×480, none overlapping
/// another.
#[test]
fn seventeen_labels_neither_overlap_nor_leave_the_image() {
    let dir = tempfile::tempdir().unwrap();
    let gen = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["gen-fixture", "--scene", "clutter", "--frames", "1", "-o"])
        .arg(dir.path())
        .output_within(60)
        .unwrap();
    common::assert_ok(&gen, "xtiond gen-fixture");
    let png = dir.path().join("clutter.png");
    let j = snapshot_json(
        &dir.path().join("clutter.xrec"),
        &["--frame", "0"],
        &png,
        60,
    );
    let objects = j["objects"].as_array().unwrap();
    assert_eq!(objects.len(), 17, "{j}");
    let boxes: Vec<[i64; 4]> = objects
        .iter()
        .map(|o| {
            let b = o["label_box"]
                .as_array()
                .unwrap_or_else(|| panic!("no label box: {o}"));
            [0, 1, 2, 3].map(|k| b[k].as_i64().unwrap())
        })
        .collect();
    let (w, h, _) = decode_png(&png);
    assert_eq!((w, h), (640, 480));
    for (i, a) in boxes.iter().enumerate() {
        assert!(
            a[0] >= 0 && a[1] >= 0 && a[2] < 640 && a[3] < 480 && a[0] <= a[2] && a[1] <= a[3],
            "label {i} {a:?} outside the image"
        );
        for (k, b) in boxes.iter().enumerate().skip(i + 1) {
            let apart = a[2] < b[0] || b[2] < a[0] || a[3] < b[1] || b[3] < a[1];
            assert!(apart, "labels {i} {a:?} and {k} {b:?} overlap");
        }
    }
}
