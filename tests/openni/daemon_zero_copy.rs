//! Zero copy from the driver, through the real daemon on OpenNI2's `Dummy` device: the
//! driver draws each frame straight into an iceoryx2 sample (OpenNI2 takes its frame buffers
//! from the daemon's pool of loaned samples), the daemon sends that very sample, and a
//! subscriber in this test reads it in place. The frame headers and the status service say
//! `copies = 0`, the pixels are the Dummy driver's pattern for that frame (depth and colour
//! of one device frame in one sample), and every frame is processed or counted dropped.

use crate::common;

use std::time::{Duration, Instant};
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};
use xtiond_client::frame::RawFrame;
use xtiond_client::transport::frames::FrameSubscriber;
use xtiond_client::transport::status::StatusSubscriber;

const FRAMES: u64 = 45;

/// One daemon on the Dummy device at a time: OpenNI2 keeps one frame-buffer allocator per
/// sensor, so two cameras on one device in one process cannot both be zero copy.
fn serial() -> std::sync::MutexGuard<'static, ()> {
    common::openni_lock()
}

/// Check a frame is the Dummy driver's frame `header.index` in both images: depth's top row
/// is 2000 mm and its ball (from (0, 0), moving (+1, +1) a frame) is where frame k has it;
/// colour pixel 0 is blue and its ball (from (160, 120), moving (-3, +1)) likewise. Valid for
/// frames 10..=50 (the balls are whole, and neither has bounced yet).
fn check_dummy_pattern(f: &RawFrame) -> Result<(), String> {
    let h = &f.header;
    let k = h.index as f64;
    if f.depth()[..320].iter().any(|&v| v != 2000) {
        return Err(format!("frame {k}: depth top row is not 2000 mm"));
    }
    if f.color()[..3] != [0, 0, 255] {
        return Err(format!(
            "frame {k}: colour pixel 0 is {:?}",
            &f.color()[..3]
        ));
    }
    let (dx, dy) = common::pixel_centroid(
        f.depth()
            .iter()
            .enumerate()
            .map(|(i, &d)| (i, i >= 320 && d != 0)),
        320,
    )
    .ok_or(format!("frame {k}: no depth ball"))?;
    if (dx - (k - 1.0)).abs() >= 1.0 || (dy - (k - 1.0)).abs() >= 1.0 {
        return Err(format!("depth ball of frame {k} at ({dx}, {dy})"));
    }
    let (cx, cy) = common::pixel_centroid(
        f.color()
            .chunks_exact(3)
            .enumerate()
            .map(|(i, p)| (i, i > 0 && p != [0, 0, 0])),
        320,
    )
    .ok_or(format!("frame {k}: no colour ball"))?;
    let ck = (160.0 - cx) / 3.0 + 1.0;
    if (ck - k).abs() >= 0.5 || (cy - (120.0 + k - 1.0)).abs() >= 1.0 {
        return Err(format!("colour of frame {k} shows frame {ck} ({cx}, {cy})"));
    }
    Ok(())
}

/// Run the daemon on Dummy for [`FRAMES`] frames with `camera.zero_copy` as given; check
/// every frame a subscriber receives has `copies` = `want_copies` and the driver's pattern,
/// the status service reports the same, and the accounting is exact.
fn run_dummy(zero_copy: bool, want_copies: u32) {
    let _g = serial();
    let (ipc, _dir) = common::isolated_ipc(if zero_copy { "zerocopy" } else { "copying" });
    let mut cfg = Config {
        ipc: ipc.clone(),
        ..Config::default()
    };
    cfg.camera.uri = "Dummy".into();
    cfg.camera.zero_copy = zero_copy;
    let daemon = common::start_for(cfg, FRAMES);
    let sub = FrameSubscriber::open(&ipc, "zero-copy-reader").unwrap();
    let node = xtiond_client::transport::node(&ipc, "zero-copy-status").unwrap();
    let status = StatusSubscriber::open(&node, &ipc).unwrap();

    let mut checked = 0;
    let mut last_seq = None;
    let deadline = Instant::now() + Duration::from_secs(30);
    while !daemon.input_finished() || checked == 0 {
        assert!(
            Instant::now() < deadline,
            "frames stopped: {:?}",
            daemon.report()
        );
        let Some(s) = sub.receive_timeout(Duration::from_millis(200)).unwrap() else {
            continue;
        };
        let f: &RawFrame = s.payload();
        // The frames service aligns payloads to 64 bytes, so the depth (offset 80) and colour
        // (offset 614 480) arrays OpenNI2 got were 16-byte aligned, like its own buffers.
        assert_eq!((f as *const RawFrame as usize) % 64, 0, "payload alignment");
        let h = f.header;
        assert_eq!((h.depth_width, h.depth_height), (320, 240));
        assert_eq!((h.color_width, h.color_height), (320, 240));
        assert_eq!(h.copies, want_copies, "frame {}: {h:?}", h.index);
        assert!(
            last_seq.is_none_or(|l| h.sequence > l),
            "sequence increases"
        );
        last_seq = Some(h.sequence);
        if (10..=50).contains(&h.index) {
            check_dummy_pattern(f).unwrap();
            checked += 1;
        }
    }
    assert!(checked >= 10, "only {checked} frames checked");

    // The status service reports the copies too, once the frames went through.
    let deadline = Instant::now() + Duration::from_secs(10);
    let st = loop {
        if let Some(st) = status.latest().unwrap() {
            if st.frames_in >= FRAMES {
                break st;
            }
        }
        assert!(Instant::now() < deadline, "status never showed the frames");
        std::thread::sleep(Duration::from_millis(20));
    };
    assert_eq!(st.copies_per_frame, want_copies, "{:?}", st.to_json());

    let r = common::drained_report(daemon, 20, "daemon did not finish", FRAMES);
    assert!(r.frames_processed > 0, "{r:?}");
}

#[test]
fn dummy_frames_reach_subscribers_with_zero_copies() {
    run_dummy(true, 0);
}

#[test]
fn without_zero_copy_each_frame_is_copied_once() {
    run_dummy(false, 1);
}

/// Stopping the daemon while frames flow and a subscriber still holds a sample the driver
/// wrote: no crash (the pool is closed before the streams stop, the samples outlive the
/// driver threads), three times in one process (one OpenNI2 session, devices reopened).
#[test]
fn stopping_mid_stream_with_a_held_sample_is_clean() {
    let _g = serial();
    for round in 0..3 {
        let (ipc, _dir) = common::isolated_ipc(&format!("zcstop{round}"));
        let mut cfg = Config {
            ipc: ipc.clone(),
            ..Config::default()
        };
        cfg.camera.uri = "Dummy".into();
        let daemon = Daemon::start(cfg, Options::default()).unwrap();
        let sub = FrameSubscriber::open(&ipc, "holder").unwrap();
        let deadline = Instant::now() + Duration::from_secs(20);
        let held = loop {
            assert!(Instant::now() < deadline, "no frame: {:?}", daemon.report());
            if let Some(s) = sub.receive_timeout(Duration::from_millis(200)).unwrap() {
                if s.payload().header.index >= 10 {
                    break s;
                }
            }
        };
        assert_eq!(held.payload().header.copies, 0);
        while daemon.report().frames_in < 15 {
            assert!(
                Instant::now() < deadline,
                "frames stopped: {:?}",
                daemon.report()
            );
            std::thread::sleep(Duration::from_millis(10));
        }
        daemon.stop();
        let r = daemon.join().unwrap();
        // The sample is still readable and still the driver's frame.
        check_dummy_pattern(held.payload()).unwrap();
        drop(held);
        let accounted = r.frames_processed + r.frames_dropped_pipeline + r.frames_failed;
        // Exact even on a stop mid-stream: the pipeline waits for the grab thread's last frame.
        assert_eq!(accounted, r.frames_in, "round {round}: {r:?}");
    }
}
