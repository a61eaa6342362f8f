//! Teaching objects with the sensor, end to end through the real binary: `gen-fixture` makes
//! single-object recordings of two synthetic objects turning on the table, `xtiond capture`
//! takes their views, `xtiond train` and `xtiond eval` work on that folder unchanged, and the
//! model classifies the matching objects of the demo scene (`fixtures/table.xrec`) from the
//! cloud the daemon classifies (`classify::cloud` of each cluster's pixels).

use crate::common;
use common::fixture;

use common::OutputWithin;
use std::path::Path;
use std::process::{Command, Output};
use xtiond::classify::{cloud, Classifier};
use xtiond::config::Config;
use xtiond::formats::recording::RecordingReader;
use xtiond::pipeline::{Segmenter, ViewTables};
use xtiond::RawFrame;

const OBJECTS: [(&str, f32); 2] = [("red_box", 0.12), ("blue_can", 0.11)];
const POSES: usize = 12;

fn xtiond(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(args)
        .output_within(300)
        .unwrap()
}

fn ok(o: &Output, what: &str) -> String {
    assert!(
        o.status.success(),
        "{what} failed:\n{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn s(p: &Path) -> &str {
    p.to_str().unwrap()
}

#[test]
fn capture_train_and_classify_the_demo_scene() {
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    let data = tmp.path().join("data");
    let poses = POSES.to_string();

    // Single-object recordings, one pose per frame.
    let mut args = vec!["gen-fixture", "-o", s(&rec), "--poses", &poses];
    for (name, _) in OBJECTS {
        args.extend(["--single", name]);
    }
    ok(&xtiond(&args), "gen-fixture --single");

    // Capture every frame of each.
    for (name, height) in OBJECTS {
        let r = rec.join(format!("{name}.xrec"));
        let out = ok(
            &xtiond(&[
                "capture",
                "--label",
                name,
                "--out",
                s(&data),
                "--views",
                &poses,
                "--every",
                "1",
                "--device",
                s(&r),
            ]),
            "capture",
        );
        assert_eq!(out.lines().count(), POSES, "{out}");
        for v in 0..POSES {
            let path = data.join(name).join(format!("{v}.pcd"));
            let text = std::fs::read(&path).unwrap();
            let head = String::from_utf8_lossy(&text[..600.min(text.len())]).into_owned();
            let angle = format!("view_angle_deg {:.1}", v as f32 * 360.0 / POSES as f32);
            for want in [
                format!("label {name} view {} of {POSES}", v + 1),
                angle,
                format!("# frame {v} time 20"),
                "unix_ns ".to_string(),
                "leaf 0.0025 m".to_string(),
            ] {
                assert!(
                    head.contains(&want),
                    "{}: no `{want}` in\n{head}",
                    path.display()
                );
            }
            // A valid PCD: the object standing on the table in the table frame (z up from
            // the table top), points on the 2.5 mm lattice.
            let c = xtiond::formats::pcd::read(&path).unwrap();
            assert!(
                c.points.len() > 300,
                "{}: {} points",
                path.display(),
                c.points.len()
            );
            let (zmin, zmax) = c
                .points
                .iter()
                .fold((f32::MAX, f32::MIN), |(a, b), p| (a.min(p[2]), b.max(p[2])));
            assert!(
                zmin > -0.01 && zmin < 0.02 && zmax < height + 0.01 && zmax > height - 0.02,
                "{}: z from {zmin} to {zmax}, object {height} m high",
                path.display()
            );
        }
    }

    // A scene with several objects: the count named, nothing written.
    let o = xtiond(&[
        "capture",
        "--label",
        "scene",
        "--out",
        s(&data),
        "--views",
        "2",
        "--every",
        "1",
        "--device",
        s(&fixture("table.xrec")),
    ]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("5 objects on the surface; capture needs exactly one"),
        "{err}"
    );
    assert!(!data.join("scene").exists(), "nothing may be written");

    // train and eval on the captured folder, unchanged.
    let model = tmp.path().join("model.json");
    ok(
        &xtiond(&[
            "train",
            "--data",
            s(&data),
            "--classifier",
            "svm",
            "-o",
            s(&model),
        ]),
        "train",
    );
    let ev = ok(
        &xtiond(&["eval", "--model", s(&model), "--data", s(&data), "--json"]),
        "eval",
    );
    assert!(!ev.trim().is_empty());

    // The demo scene: its red box and blue can, from the cloud the daemon classifies.
    let truth: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(fixture("table.truth.json")).unwrap())
            .unwrap();
    let classifier = Classifier::load(&model).unwrap();
    let mut reader = RecordingReader::open(fixture("table.xrec")).unwrap();
    let mut frame = RawFrame::boxed_zeroed();
    let mut seg = Segmenter::new(&Config::default().segment).unwrap();
    let mut checked = 0;
    let mut tables = ViewTables::default();
    while reader.read_frame_into(&mut frame).unwrap().is_some() {
        let view = tables.view(&frame).unwrap();
        let sg = seg.segment_view(&view).unwrap();
        let up = sg.plane.map(|p| [p[0], p[1], p[2]]);
        for (name, _) in OBJECTS {
            let t = truth["objects"]
                .as_array()
                .unwrap()
                .iter()
                .find(|o| o["name"] == name)
                .unwrap();
            let tc: Vec<f32> = t["visible_centroid"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap() as f32)
                .collect();
            let c = sg
                .clusters
                .iter()
                .find(|c| {
                    (0..3).map(|k| (c.centroid[k] - tc[k]).powi(2)).sum::<f32>() < 0.03f32.powi(2)
                })
                .unwrap_or_else(|| panic!("no cluster at {name}"));
            let cl = cloud::from_view(&view, &c.indices, 0.0025, up).unwrap();
            let p = classifier.predict(&cl.points, &cl.colors, up);
            let got = &classifier.classes()[p.best];
            assert_eq!(
                got, name,
                "frame {}: {name} taken for {got} ({:?})",
                frame.header.index, p.probabilities
            );
            assert!(p.confidence() >= 0.5, "{name}: p {}", p.confidence());
            checked += 1;
        }
    }
    assert_eq!(checked, 2 * 5);
}

/// A view that cannot be written whole (the disk full, here a file size limit that fails the
/// write the same way) fails the capture naming the file, and leaves no file behind: neither
/// an empty or cut `.pcd` that training would read as a view, nor a temporary one.
#[test]
fn a_view_that_cannot_be_written_leaves_no_file() {
    use std::os::unix::process::CommandExt;
    let tmp = tempfile::tempdir().unwrap();
    let rec = tmp.path().join("rec");
    let data = tmp.path().join("data");
    ok(
        &xtiond(&[
            "gen-fixture",
            "-o",
            s(&rec),
            "--poses",
            "2",
            "--single",
            "red_box",
        ]),
        "gen-fixture --single",
    );
    let mut cmd = Command::new(env!("CARGO_BIN_EXE_xtiond"));
    cmd.args(["capture", "--label", "red_box", "--out", s(&data)])
        .args(["--views", "2", "--every", "1", "--device"])
        .arg(rec.join("red_box.xrec"));
    // SAFETY: between fork and exec only async-signal-safe calls (setrlimit, signal).
    unsafe {
        cmd.pre_exec(|| {
            // Files of at most 2 KB (a view is several): a write past it fails with EFBIG
            // instead of the process being killed by SIGXFSZ.
            let limit = libc::rlimit {
                rlim_cur: 2048,
                rlim_max: 2048,
            };
            if libc::setrlimit(libc::RLIMIT_FSIZE, &limit) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            libc::signal(libc::SIGXFSZ, libc::SIG_IGN);
            Ok(())
        });
    }
    let o = cmd.output_within(120).unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("writing") && err.contains("0.pcd") && err.contains("too large"),
        "{err}"
    );
    let left: Vec<_> = std::fs::read_dir(data.join("red_box"))
        .unwrap()
        .map(|e| e.unwrap().file_name())
        .collect();
    assert!(left.is_empty(), "left behind: {left:?}");
}
