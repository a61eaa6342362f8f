//! The fake device plays a recording behind the `Camera` trait: as fast as the consumer takes
//! frames or at the recorded rate, looping with monotonic indices/timestamps, or ending with
//! `EndOfStream`.
use std::time::{Duration, Instant};
use xtiond::camera::{self, Camera, CameraError};
use xtiond::config::CameraConfig;
use xtiond::frame::{flags, Intrinsics, RawFrame};
use xtiond::recording::{RecordingHeader, RecordingWriter};

const W: u32 = 64;
const H: u32 = 48;

/// `n` frames at `fps`, frame k has depth 1000 + k everywhere and colour k; recorded indices
/// start at 7 and timestamps at 1 s.
fn make(dir: &std::path::Path, n: u64, fps: f32) -> std::path::PathBuf {
    let p = dir.join("cam.xrec");
    let mut hd = RecordingHeader::vga("synthetic", Intrinsics::nominal(W, H));
    hd.depth_width = W;
    hd.depth_height = H;
    hd.color_width = W;
    hd.color_height = H;
    hd.fps = fps;
    let mut wr = RecordingWriter::create(&p, &hd).unwrap();
    let period = (1e6 / fps as f64) as u64;
    for k in 0..n {
        let depth = vec![1000 + k as u16; (W * H) as usize];
        let color = vec![k as u8; (W * H * 3) as usize];
        wr.write_parts(
            7 + k,
            1_000_000 + k * period,
            flags::REGISTERED,
            &depth,
            Some(&color),
        )
        .unwrap();
    }
    wr.finish().unwrap();
    p
}

fn cfg(realtime: bool, looping: bool) -> CameraConfig {
    CameraConfig {
        realtime,
        looping,
        ..CameraConfig::default()
    }
}

const T: Duration = Duration::from_secs(2);

#[test]
fn as_fast_as_possible_then_end_of_stream() {
    let dir = tempfile::tempdir().unwrap();
    // 2 fps: played in real time these 5 frames would take 2 s.
    let p = make(dir.path(), 5, 2.0);
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(false, false)).unwrap();
    let info = cam.info().clone();
    assert_eq!((info.depth_width, info.depth_height), (W, H));
    assert_eq!(info.fps, 2.0);
    assert!(info.registered);
    assert!(info.name.contains("cam.xrec") && info.name.contains("synthetic"));
    assert_eq!(info.intrinsics, Intrinsics::nominal(W, H));
    let mut f = RawFrame::boxed_zeroed();
    let t0 = Instant::now();
    for k in 0..5u64 {
        cam.grab(&mut f, T).unwrap();
        assert_eq!(f.header.index, 7 + k);
        assert_eq!(f.header.device_timestamp_us, 1_000_000 + k * 500_000);
        assert_eq!(f.header.copies, 1);
        assert_eq!(f.header.flags & flags::HAS_COLOR, flags::HAS_COLOR);
        assert!(f.depth().iter().all(|&d| d == 1000 + k as u16));
        assert!(f.color().iter().all(|&c| c == k as u8));
        assert!(f.header.grab_mono_ns > 0);
    }
    assert!(
        t0.elapsed() < Duration::from_millis(350),
        "{:?}",
        t0.elapsed()
    );
    assert!(matches!(cam.grab(&mut f, T), Err(CameraError::EndOfStream)));
    assert!(matches!(cam.grab(&mut f, T), Err(CameraError::EndOfStream)));
}

#[test]
fn realtime_paces_by_timestamps() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 6, 50.0); // 20 ms apart
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(true, false)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut monos = Vec::new();
    let t0 = Instant::now();
    for _ in 0..6 {
        cam.grab(&mut f, T).unwrap();
        monos.push(f.header.grab_mono_ns);
    }
    let el = t0.elapsed();
    // Sleeping never ends early: 5 gaps of 20 ms take at least ~100 ms.
    assert!(el >= Duration::from_millis(95), "{el:?}");
    assert!(el < Duration::from_secs(2), "{el:?}");
    // Frame k is due k x 20 ms after frame 0 (a late frame may be followed by a shorter gap,
    // keeping the recorded rate, so only the schedule is checked, with 5 ms of slack).
    for (k, m) in monos.iter().enumerate() {
        let since = m - monos[0];
        assert!(
            since + 5_000_000 >= k as u64 * 20_000_000,
            "frame {k} delivered {since} ns after frame 0"
        );
    }
    assert!(matches!(cam.grab(&mut f, T), Err(CameraError::EndOfStream)));
}

#[test]
fn looping_keeps_indices_and_timestamps_increasing() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 3, 30.0);
    let mut cam = xtiond::camera::fake::FakeCamera::open(&p, &cfg(false, true)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut seen = Vec::new();
    for k in 0..10u64 {
        cam.grab(&mut f, T).unwrap();
        // Content cycles through the recording.
        assert_eq!(f.depth()[0], 1000 + (k % 3) as u16);
        seen.push((f.header.index, f.header.device_timestamp_us));
    }
    assert_eq!(cam.loops(), 3);
    assert_eq!(cam.delivered(), 10);
    let idx: Vec<u64> = seen.iter().map(|s| s.0).collect();
    assert_eq!(idx, (7..17).collect::<Vec<_>>());
    for w in seen.windows(2) {
        let dt = w[1].1 - w[0].1;
        // One frame period (33333 µs) everywhere, including across the loop seam.
        assert!((33_000..=33_400).contains(&dt), "dt {dt}");
    }
}

#[test]
fn corrupt_recording_is_a_camera_error() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 3, 30.0);
    let mut b = std::fs::read(&p).unwrap();
    let n = b.len();
    b[n - 5] ^= 0xFF; // inside the last frame
    std::fs::write(&p, &b).unwrap();
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(false, true)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    cam.grab(&mut f, T).unwrap();
    cam.grab(&mut f, T).unwrap();
    let e = cam.grab(&mut f, T).unwrap_err();
    assert!(matches!(e, CameraError::Recording(_)), "{e}");
    assert!(e.to_string().contains("frame 2"), "{e}");
    // Opening something that is not a recording fails at open.
    let bogus = dir.path().join("bogus.xrec");
    std::fs::write(&bogus, b"hello").unwrap();
    assert!(camera::open(bogus.to_str().unwrap(), &cfg(false, false)).is_err());
}

/// What `{:#}` (the binary's error line) prints: the error, then each source.
fn chain(e: &dyn std::error::Error) -> String {
    let mut s = e.to_string();
    let mut src = e.source();
    while let Some(x) = src {
        s.push_str(": ");
        s.push_str(&x.to_string());
        src = x.source();
    }
    s
}

#[test]
fn a_truncated_recording_names_the_problem_once() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 3, 30.0);
    let b = std::fs::read(&p).unwrap();
    std::fs::write(&p, &b[..40]).unwrap();
    let e = match camera::open(p.to_str().unwrap(), &cfg(false, false)) {
        Ok(_) => panic!("a truncated recording opened"),
        Err(e) => e,
    };
    assert!(matches!(e, CameraError::Recording(_)), "{e}");
    let line = chain(&e);
    assert!(line.contains("file ends in the header"), "{line}");
    assert_eq!(line.matches("bad header").count(), 1, "said twice: {line}");
}
