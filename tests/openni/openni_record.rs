//! `xtiond record` through real libOpenNI2 (Dummy device): `.oni` via OpenNI2's recorder and
//! `.xrec` via xtiond's recording writer, and what playing them back does.

use crate::common;
use common::OutputWithin;
use std::process::Command;

use std::time::{Duration, Instant};
use xtiond::camera::{openni_camera::OpenNiCamera, Camera, CameraError};
use xtiond::config::CameraConfig;
use xtiond::formats::recording::RecordingReader;
use xtiond_client::frame::RawFrame;

fn xtiond(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["--log", "warn"])
        .args(args)
        .output_within(180)
        .expect("runs xtiond")
}

/// `xtiond record --device Dummy --frames N -o OUT`.
fn record_dummy(frames: u32, out: &std::path::Path) -> std::process::Output {
    xtiond(&[
        "record",
        "--device",
        "Dummy",
        "--frames",
        &frames.to_string(),
        "-o",
        out.to_str().unwrap(),
    ])
}

#[test]
fn record_dummy_to_oni_creates_a_file_whose_playback_fails_cleanly() {
    let _g = common::openni_lock();
    let dir = tempfile::tempdir().unwrap();
    let oni = dir.path().join("dummy.oni");
    let out = record_dummy(8, &oni);
    common::assert_ok(&out, "xtiond record");
    let len = std::fs::metadata(&oni).expect("file created").len();
    // 8+ pairs of 320x240 depth (150 KB) + colour (225 KB), stored losslessly-compressed;
    // the Dummy frames are mostly zeros, yet every frame record is there.
    assert!(len > 100_000, "{len} bytes");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("recorded 8 frame pairs"), "{err}");

    // OpenNI2's file player opens it but yields no frames from a Dummy recording (no
    // cropping record; see docs/openni.md): a clear error within the timeout, no hang.
    let cfg = CameraConfig {
        uri: oni.display().to_string(),
        looping: true,
        ..CameraConfig::default()
    };
    let mut cam = OpenNiCamera::open(oni.to_str().unwrap(), &cfg).expect("the .oni file opens");
    assert!(cam.device().is_file());
    assert_eq!(cam.info().depth_width, 320);
    let mut frame = RawFrame::boxed_zeroed();
    let t0 = Instant::now();
    let r = cam.grab(&mut frame, Duration::from_millis(400));
    assert!(t0.elapsed() < Duration::from_secs(3));
    assert!(matches!(r, Err(CameraError::Timeout(_))), "{r:?}");
    drop(cam);

    // Without looping, the same is reported as the end of the recording.
    let cfg = CameraConfig {
        looping: false,
        ..cfg
    };
    let mut cam = OpenNiCamera::open(oni.to_str().unwrap(), &cfg).unwrap();
    let r = cam.grab(&mut frame, Duration::from_millis(400));
    assert!(matches!(r, Err(CameraError::EndOfStream)), "{r:?}");
    drop(cam);

    // And probe says so instead of hanging.
    let t0 = Instant::now();
    let out = xtiond(&[
        "probe",
        "--device",
        oni.to_str().unwrap(),
        "--frames",
        "3",
        "--timeout-ms",
        "500",
    ]);
    assert!(t0.elapsed() < Duration::from_secs(10));
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("delivered no frames"), "{err}");
}

#[test]
fn record_dummy_to_xrec_and_probe_it() {
    let _g = common::openni_lock();
    let dir = tempfile::tempdir().unwrap();
    let rec = dir.path().join("dummy.xrec");
    common::assert_ok(&record_dummy(12, &rec), "xtiond record");

    let mut r = RecordingReader::open(&rec).expect("valid recording");
    let h = r.header().clone();
    assert_eq!(
        (h.depth_width, h.depth_height, h.color_width, h.color_height),
        (320, 240, 320, 240)
    );
    assert!(h.has_color());
    assert!(h.created.source.contains("Dummy"));
    let mut frame = RawFrame::boxed_zeroed();
    let mut n = 0;
    let mut last = 0;
    while let Some(fi) = r.read_frame_into(&mut frame).expect("frame reads") {
        assert_eq!(fi.timestamp_us, fi.index * 33_000);
        assert!(fi.timestamp_us > last);
        last = fi.timestamp_us;
        assert!(
            frame.depth()[..320].iter().all(|&d| d == 2000),
            "Dummy's depth survives"
        );
        n += 1;
    }
    assert_eq!(n, 12);

    // The fake device plays it behind the same Camera trait: probe reads it.
    let out = xtiond(&[
        "probe",
        "--json",
        "--device",
        rec.to_str().unwrap(),
        "--frames",
        "12",
    ]);
    let v = common::ok_json(&out, "xtiond probe");
    assert_eq!(v["frames"], 12);
    assert_eq!(v["depth"]["width"], 320);
    assert_eq!(v["monotonic"], true);
}

#[test]
fn record_rejects_unknown_output_types() {
    let out = xtiond(&[
        "record",
        "--device",
        "Dummy",
        "--frames",
        "2",
        "-o",
        "/tmp/x.avi",
    ]);
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains(".oni or .xrec"));
}

#[test]
fn recording_into_a_missing_folder_says_which_folder_once() {
    let _g = common::openni_lock();
    let dir = tempfile::tempdir().unwrap();
    let missing = dir.path().join("no/such/folder");
    let out = record_dummy(2, &missing.join("x.oni"));
    let line = common::error_line(&out, "xtiond record");
    assert!(
        line.contains(&format!("folder '{}' does not exist", missing.display())),
        "{line}"
    );
    assert_eq!(line.matches("cannot record to").count(), 1, "{line}");
}
