//! `xtiond calibrate table` on the bundled recording: the plane it prints and writes is the
//! mean of the planes the segmentation finds frame by frame, and its transforms put the
//! table's origin on that plane below the camera.

use crate::common;
use std::process::Command;
use xtiond::config::Config;
use xtiond::formats::recording::RecordingReader;
use xtiond::geometry::pose::Pose;
use xtiond::pipeline::Segmenter;
use xtiond::RawFrame;

const FIXTURE: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/fixtures/table.xrec");

fn pose7(v: &serde_json::Value) -> Pose {
    let a: Vec<f64> = v
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap())
        .collect();
    Pose::from_quaternion([a[0], a[1], a[2]], [a[3], a[4], a[5], a[6]]).unwrap()
}

#[test]
fn calibrate_table_averages_the_planes_and_writes_the_transforms() {
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("table.json");
    let o = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["calibrate", "table", "--frames", "4", "-d", FIXTURE, "-o"])
        .arg(&out)
        .output()
        .unwrap();
    let stdout = common::ok_text(&o, "xtiond calibrate table");
    assert!(
        stdout.contains("support plane over 4 of 4 frames"),
        "{stdout}"
    );
    assert!(
        stdout.contains("camera_from_table [tx, ty, tz, qx, qy, qz, qw]"),
        "{stdout}"
    );
    let j: serde_json::Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    assert_eq!(j["frames"], 4);
    let plane: Vec<f32> = j["plane"]
        .as_array()
        .unwrap()
        .iter()
        .map(|x| x.as_f64().unwrap() as f32)
        .collect();

    // The same four frames through the segmentation here: the mean of their planes.
    let mut seg = Segmenter::new(&Config::default().segment).unwrap();
    let mut rec = RecordingReader::open(std::path::Path::new(FIXTURE)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut sum = [0.0f64; 4];
    for _ in 0..4 {
        rec.read_frame_into(&mut f).unwrap().unwrap();
        let p = seg.segment_frame(&f).unwrap().plane.unwrap();
        for k in 0..4 {
            sum[k] += p[k] as f64 / 4.0;
        }
    }
    for k in 0..4 {
        assert!(
            (plane[k] as f64 - sum[k]).abs() < 1e-4,
            "{plane:?} vs {sum:?}"
        );
    }
    // Unit normal towards the camera; the camera 0.6 m above the table (the fixture's).
    let n = [plane[0], plane[1], plane[2]];
    assert!((xtiond::geometry::vec3::norm(n) - 1.0).abs() < 1e-5);
    assert!((plane[3] - 0.6).abs() < 0.01, "{plane:?}");
    // camera_from_table: the table origin lies on the plane, right below the camera.
    let c = pose7(&j["camera_from_table"]);
    let o = c.apply([0.0; 3]);
    let on = xtiond::geometry::vec3::dot(n, o) + plane[3];
    assert!(on.abs() < 1e-4, "origin {o:?} off the plane by {on}");
    let below = xtiond::geometry::vec3::scale(n, -plane[3]);
    assert!(xtiond::geometry::vec3::dist2(o, below).sqrt() < 1e-4);
    // table_from_camera is its inverse: the camera at (0, 0, height).
    let t = pose7(&j["table_from_camera"]);
    let cam = t.apply([0.0; 3]);
    assert!(cam[0].abs() < 1e-4 && cam[1].abs() < 1e-4 && (cam[2] - plane[3]).abs() < 1e-4);
}

#[test]
fn calibrate_table_refuses_zero_frames() {
    let o = Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["calibrate", "table", "--frames", "0", "-d", FIXTURE])
        .output()
        .unwrap();
    assert!(!o.status.success());
    let e = String::from_utf8_lossy(&o.stderr);
    assert!(e.contains("--frames must be at least 1"), "{e}");
}
