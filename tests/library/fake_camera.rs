//! The fake device plays a recording behind the `Camera` trait: as fast as the consumer takes
//! frames or at the recorded rate, looping with monotonic indices/timestamps, or ending with
//! `EndOfStream`.
use crate::common;
use std::time::{Duration, Instant};
use xtiond::camera::{self, Camera, CameraError};
use xtiond::config::CameraConfig;
use xtiond::formats::recording::{RecordingHeader, RecordingWriter};
use xtiond_client::frame::{flags, Intrinsics, RawFrame};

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

/// `timestamps_us.len()` frames at a nominal `fps` with the given recorded timestamps.
fn make_timed(dir: &std::path::Path, fps: f32, timestamps_us: &[u64]) -> std::path::PathBuf {
    let p = dir.join("timed.xrec");
    let mut hd = RecordingHeader::vga("synthetic", Intrinsics::nominal(W, H));
    (
        hd.depth_width,
        hd.depth_height,
        hd.color_width,
        hd.color_height,
    ) = (W, H, W, H);
    hd.fps = fps;
    let mut wr = RecordingWriter::create(&p, &hd).unwrap();
    for (k, ts) in timestamps_us.iter().enumerate() {
        let depth = vec![1000 + k as u16; (W * H) as usize];
        wr.write_parts(k as u64, *ts, flags::REGISTERED, &depth, None)
            .unwrap();
    }
    wr.finish().unwrap();
    p
}

/// A recording whose timestamps stand still or go back is played at its nominal rate (it
/// was played as fast as it decoded, 912 fps, or in bursts), its delivered timestamps still
/// increase, and every such frame is counted.
#[test]
fn equal_or_decreasing_timestamps_are_paced_at_the_nominal_rate_and_counted() {
    let dir = tempfile::tempdir().unwrap();
    // 50 fps nominal: 20 ms. Frames 1-5 repeat frame 0's time, 6-9 go backwards.
    let mut ts = vec![5_000_000u64; 6];
    ts.extend([4_000_000, 3_000_000, 2_000_000, 1_000_000]);
    let p = make_timed(dir.path(), 50.0, &ts);
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(true, false)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut delivered = Vec::new();
    let t0 = Instant::now();
    for _ in 0..ts.len() {
        cam.grab(&mut f, T).unwrap();
        delivered.push(f.header.device_timestamp_us);
    }
    let el = t0.elapsed();
    // 9 gaps of 20 ms: at least 180 ms less the two periods a late consumer may catch up.
    assert!(
        el >= Duration::from_millis(140),
        "{el:?} for {} frames",
        ts.len()
    );
    assert!(el < Duration::from_secs(3), "{el:?}");
    let want: Vec<u64> = (0..ts.len() as u64)
        .map(|k| 5_000_000 + k * 20_000)
        .collect();
    assert_eq!(delivered, want);
    assert_eq!(cam.counts().retimed, 9);
    // Without real time the same: timestamps increase and are counted, nothing waits.
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(false, false)).unwrap();
    let t0 = Instant::now();
    for k in 0..ts.len() as u64 {
        cam.grab(&mut f, T).unwrap();
        assert_eq!(f.header.device_timestamp_us, 5_000_000 + k * 20_000);
    }
    assert!(
        t0.elapsed() < Duration::from_millis(150),
        "{:?}",
        t0.elapsed()
    );
    assert_eq!(cam.counts().retimed, 9);
    // An increasing recording is delivered as recorded, nothing counted.
    let p = make(dir.path(), 4, 50.0);
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(false, false)).unwrap();
    for _ in 0..4 {
        cam.grab(&mut f, T).unwrap();
    }
    assert_eq!(cam.counts().retimed, 0);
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

/// A 30 fps recording of `n` frames in a folder of its own: the folder, the file, its bytes
/// and where each frame record starts in them.
fn made_bytes(n: u64) -> (tempfile::TempDir, std::path::PathBuf, Vec<u8>, Vec<usize>) {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), n, 30.0);
    let b = std::fs::read(&p).unwrap();
    let starts = common::frame_starts(&b);
    (dir, p, b, starts)
}

/// The case: a 6-frame recording whose 4th frame fails its CRC. The bad frame is
/// counted and skipped, the stream goes on with the 5th, and indices only increase (it used
/// to be taken for an unplug: frames 0, 1, 2, 0, 1, 2, ... with indices going backwards).
#[test]
fn a_corrupt_frame_is_counted_and_skipped_not_an_unplug() {
    let (_dir, p, mut b, starts) = made_bytes(6);
    assert_eq!(starts.len(), 6);
    b[starts[3] + 40] ^= 0xFF; // inside the 4th frame's depth payload
    std::fs::write(&p, &b).unwrap();
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(false, true)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut depth = Vec::new();
    let mut idx = Vec::new();
    for _ in 0..10 {
        cam.grab(&mut f, T).unwrap();
        depth.push(f.depth()[0] - 1000);
        idx.push(f.header.index);
    }
    assert_eq!(depth, vec![0, 1, 2, 4, 5, 0, 1, 2, 4, 5]);
    assert!(idx.windows(2).all(|w| w[1] > w[0]), "indices {idx:?}");
    // Recorded indices 7..=12, frame 10 missing; the second loop is shifted by 6.
    assert_eq!(idx, vec![7, 8, 9, 11, 12, 13, 14, 15, 17, 18]);
    assert_eq!(cam.counts().corrupt, 2);
    assert_eq!(cam.counts().skipped, 0);
}

/// Damage to a record's framing (its magic) costs that frame only: the reader finds the
/// next record. A recording without one intact frame is an error, not an endless loop.
#[test]
fn damaged_framing_is_skipped_and_an_all_corrupt_recording_is_an_error() {
    let (dir, p, mut b, starts) = made_bytes(4);
    b[starts[1]] = b'Y';
    b[starts[1] + 30] ^= 0x55; // and its length field
    std::fs::write(&p, &b).unwrap();
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(false, false)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut got = Vec::new();
    loop {
        match cam.grab(&mut f, T) {
            Ok(()) => got.push(f.depth()[0] - 1000),
            Err(CameraError::EndOfStream) => break,
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(got, vec![0, 2, 3]);
    assert_eq!(cam.counts().corrupt, 1);
    // Every frame damaged: an error that says so.
    for s in &starts {
        b[*s + 40] ^= 0xFF;
    }
    std::fs::write(&p, &b).unwrap();
    let mut cam = camera::open(p.to_str().unwrap(), &cfg(false, true)).unwrap();
    let e = cam.grab(&mut f, T).unwrap_err();
    assert!(e.to_string().contains("no intact frame"), "{e}");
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

fn uri(p: &std::path::Path, faults: &str) -> String {
    format!("{}?{faults}", p.display())
}

#[test]
fn injected_corrupt_and_dropped_frames_are_counted() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 5, 30.0);
    let mut cam =
        camera::open(&uri(&p, "corrupt_every=4&drop_every=3"), &cfg(false, true)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let mut idx = Vec::new();
    for _ in 0..12 {
        cam.grab(&mut f, T).unwrap();
        idx.push(f.header.index);
    }
    // Produced frames 1..: 3, 6, 9, ... dropped (unless corrupt), 4, 8, 12, ... corrupt.
    let produced = 12 + cam.counts().corrupt + cam.counts().skipped;
    let corrupt = produced / 4;
    let dropped = (1..=produced).filter(|k| k % 3 == 0 && k % 4 != 0).count() as u64;
    assert_eq!(cam.counts().corrupt, corrupt, "produced {produced}");
    assert_eq!(cam.counts().skipped, dropped, "produced {produced}");
    assert!(corrupt >= 3 && dropped >= 3);
    assert!(idx.windows(2).all(|w| w[1] > w[0]), "indices {idx:?}");
    // A lost frame is a gap in the indices: 7, 8, (9 dropped), (10 corrupt), 11, ...
    assert_eq!(&idx[..3], &[7, 8, 11]);
}

#[test]
fn an_injected_stall_times_out_then_delivers() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 5, 30.0);
    let mut cam = camera::open(&uri(&p, "stall_every=3&stall_ms=350"), &cfg(false, true)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    let t = Duration::from_millis(100);
    cam.grab(&mut f, t).unwrap();
    cam.grab(&mut f, t).unwrap();
    let t0 = Instant::now();
    let mut timeouts = 0;
    loop {
        match cam.grab(&mut f, t) {
            Ok(()) => break,
            Err(CameraError::Timeout(d)) => {
                assert_eq!(d, t);
                timeouts += 1;
            }
            Err(e) => panic!("{e}"),
        }
    }
    assert_eq!(timeouts, 3, "350 ms of stall in 100 ms grabs");
    assert!(
        t0.elapsed() >= Duration::from_millis(340),
        "{:?}",
        t0.elapsed()
    );
    assert_eq!(f.depth()[0], 1002, "the third frame, late");
    // The next one is not stalled.
    let t1 = Instant::now();
    cam.grab(&mut f, t).unwrap();
    assert!(t1.elapsed() < Duration::from_millis(100));
}

#[test]
fn an_injected_unplug_disconnects_until_reopened_and_can_keep_the_device_away() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 5, 30.0);
    let u = uri(&p, "disconnect_every=2&unplugged_ms=300");
    let mut cam = camera::open(&u, &cfg(false, true)).unwrap();
    let mut f = RawFrame::boxed_zeroed();
    cam.grab(&mut f, T).unwrap();
    cam.grab(&mut f, T).unwrap();
    for _ in 0..2 {
        let e = cam.grab(&mut f, T).unwrap_err();
        assert!(matches!(e, CameraError::Disconnected(_)), "{e}");
        assert!(e.to_string().contains("unplugged"), "{e}");
    }
    drop(cam);
    // Away for 300 ms: opening fails, saying so.
    let e = camera::open(&u, &cfg(false, true))
        .err()
        .expect("opened while unplugged");
    assert!(e.to_string().contains("unplugged"), "{e}");
    std::thread::sleep(Duration::from_millis(350));
    let mut cam = camera::open(&u, &cfg(false, true)).unwrap();
    cam.grab(&mut f, T).unwrap();
    assert_eq!(
        f.depth()[0],
        1000,
        "a reopened fake device starts its recording again"
    );
}

#[test]
fn unknown_faults_are_refused_by_name() {
    let dir = tempfile::tempdir().unwrap();
    let p = make(dir.path(), 2, 30.0);
    let e = camera::open(&uri(&p, "disconect_every=2"), &cfg(false, true))
        .err()
        .expect("opened");
    assert!(e.to_string().contains("disconect_every"), "{e}");
}
