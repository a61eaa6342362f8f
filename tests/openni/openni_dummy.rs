//! Integration tests against OpenNI2's own `Dummy` driver through the real libOpenNI2
//! (Debian's `libopenni2-0` ships it as `libDummyDevice.so`: 320x240 depth + RGB888 at 30 fps,
//! timestamps = frame index x 33000 us).
//!
//! All tests in this binary share one process and therefore OpenNI2's process-wide state;
//! they are serialised with a static mutex (the Dummy driver hands the same device object to
//! concurrent opens of the same URI).

use crate::common;
use common::OutputWithin;

use std::time::Duration;
use xtiond::camera::openni::{self, Context, DeviceEvent, PixelFormat, SensorType, VideoMode};
use xtiond::camera::{openni_camera::OpenNiCamera, Camera, CameraError};
use xtiond::config::CameraConfig;
use xtiond_client::frame::{flags, RawFrame};

fn lock() -> std::sync::MutexGuard<'static, ()> {
    common::openni_lock()
}

fn dummy_config() -> CameraConfig {
    CameraConfig {
        uri: "Dummy".into(),
        ..CameraConfig::default()
    }
}

const TIMEOUT: Duration = Duration::from_secs(3);

#[test]
fn safe_layer_streams_dummy_depth() {
    let _g = lock();
    let ctx = Context::get().expect("OpenNI2 initialises");
    let (maj, min, _, _) = ctx.version();
    assert_eq!((maj, min), (2, 2));
    let dev = ctx.open_device(Some("Dummy")).expect("Dummy opens");
    assert_eq!(dev.info().uri, "Dummy");
    assert!(dev.has_sensor(SensorType::Depth));
    assert!(dev.has_sensor(SensorType::Color));
    assert!(!dev.has_sensor(SensorType::Ir));
    assert!(!dev.is_file());
    let modes = dev.video_modes(SensorType::Depth);
    assert_eq!(
        modes,
        vec![VideoMode {
            format: PixelFormat::Depth1Mm,
            width: 320,
            height: 240,
            fps: 30
        }]
    );
    let err = dev.create_stream(SensorType::Ir).unwrap_err();
    assert!(err.to_string().contains("no Ir sensor"), "{err}");

    let mut depth = dev.create_stream(SensorType::Depth).unwrap();
    // Reading before start is a clear error, not a hang.
    let err = depth.read_frame(Duration::from_millis(10)).unwrap_err();
    assert!(err.to_string().contains("not started"), "{err}");
    let want = VideoMode {
        format: PixelFormat::Depth1Mm,
        width: 640,
        height: 480,
        fps: 30,
    };
    let m = depth.configure(&want).unwrap();
    assert_eq!(
        (m.width, m.height, m.format),
        (320, 240, PixelFormat::Depth1Mm)
    );
    depth.start().unwrap();
    let mut last_ts = 0;
    let mut last_idx = 0;
    for _ in 0..5 {
        let f = depth.read_frame(TIMEOUT).expect("depth frame");
        assert_eq!((f.width(), f.height()), (320, 240));
        assert_eq!(f.sensor(), Some(SensorType::Depth));
        let px = f.data_u16().expect("16-bit depth");
        assert_eq!(px.len(), 320 * 240);
        // The Dummy driver paints its first row at 2000 mm.
        assert!(px[..320].iter().all(|&d| d == 2000));
        assert_eq!(f.timestamp_us(), f.index() as u64 * 33_000);
        assert!(f.timestamp_us() > last_ts);
        assert!(f.index() > last_idx);
        last_ts = f.timestamp_us();
        last_idx = f.index();
    }
    // Setting the allocator while started is refused.
    let err = depth
        .set_frame_buffers_allocator(std::sync::Arc::new(NullAlloc))
        .unwrap_err();
    assert!(err.to_string().contains("stopped"), "{err}");
    depth.stop();
}

struct NullAlloc;
impl openni::FrameAllocator for NullAlloc {
    fn allocate(&self, _size: usize) -> *mut u8 {
        std::ptr::null_mut()
    }
    fn free(&self, _ptr: *mut u8) {}
}

#[test]
fn camera_grabs_paired_320x240_depth_and_color() {
    let _g = lock();
    let mut cam = OpenNiCamera::open("Dummy", &dummy_config()).expect("camera opens");
    let info = cam.info().clone();
    assert_eq!((info.depth_width, info.depth_height), (320, 240));
    assert_eq!((info.color_width, info.color_height), (320, 240));
    assert_eq!(info.fps, 30.0);
    assert!(!info.registered, "Dummy has no registration");
    assert!(info.intrinsics.fx > 0.0 && info.intrinsics.fy > 0.0);

    let mut frame = RawFrame::boxed_zeroed();
    let mut last_ts = 0u64;
    let mut last_index = 0u64;
    let n = 15;
    let t0 = std::time::Instant::now();
    for i in 0..n {
        cam.grab(&mut frame, TIMEOUT)
            .unwrap_or_else(|e| panic!("grab {i}: {e}"));
        let h = frame.header;
        assert_eq!((h.depth_width, h.depth_height), (320, 240));
        assert_eq!((h.color_width, h.color_height), (320, 240));
        assert_eq!(h.flags & flags::HAS_COLOR, flags::HAS_COLOR);
        assert_eq!(h.flags & flags::REGISTERED, 0);
        assert_eq!(h.copies, 1);
        assert_eq!(h.intrinsics, info.intrinsics);
        assert_eq!(
            h.device_timestamp_us,
            h.index * 33_000,
            "Dummy timestamp = index x 33 ms"
        );
        assert!(h.device_timestamp_us > last_ts, "timestamps increase");
        assert!(h.index > last_index, "indices increase");
        assert!(h.grab_mono_ns > 0 && h.grab_time_ns > 0);
        // The pixels really came from the driver: its depth frames have a 2000 mm top row and
        // a ball at ~1000 mm; its colour frames have pixel 0's blue at 255.
        assert!(frame.depth()[..320].iter().all(|&d| d == 2000));
        assert!(frame.depth()[320..]
            .iter()
            .any(|&d| (900..1100).contains(&d)));
        assert_eq!(frame.color()[2], 255);
        last_ts = h.device_timestamp_us;
        last_index = h.index;
    }
    // 15 pairs at 30 fps take about 0.5 s; skipped frames are counted, not hidden.
    let elapsed = t0.elapsed();
    let produced = last_index;
    assert!(
        cam.counts().skipped < produced,
        "skipped {} of {produced}",
        cam.counts().skipped
    );
    eprintln!("15 pairs in {elapsed:?}, skipped {}", cam.counts().skipped);
}

#[test]
fn slow_consumer_skips_are_counted() {
    let _g = lock();
    let mut cam = OpenNiCamera::open("Dummy", &dummy_config()).unwrap();
    let mut frame = RawFrame::boxed_zeroed();
    cam.grab(&mut frame, TIMEOUT).unwrap();
    let first = frame.header.index;
    // OpenNI2 keeps only the newest unread frame: sleeping ~5 frame periods loses frames.
    std::thread::sleep(Duration::from_millis(200));
    cam.grab(&mut frame, TIMEOUT).unwrap();
    let second = frame.header.index;
    assert!(second > first + 1, "{first} -> {second}");
    assert_eq!(cam.counts().skipped, second - first - 1);
}

#[test]
fn open_stream_close_three_times_without_crash() {
    let _g = lock();
    for round in 0..3 {
        // The camera and its streams are torn down at the end of each round, right after
        // streaming: the safe layer must wait out the Dummy driver's unjoined frame threads.
        let mut cam = OpenNiCamera::open("Dummy", &dummy_config())
            .unwrap_or_else(|e| panic!("round {round}: {e}"));
        let mut frame = RawFrame::boxed_zeroed();
        for _ in 0..3 {
            cam.grab(&mut frame, TIMEOUT).unwrap();
        }
        assert_eq!(frame.header.depth_width, 320);
        drop(cam);
    }
    // And the raw layer: stop and drop immediately.
    for _ in 0..3 {
        let ctx = Context::get().unwrap();
        let dev = ctx.open_device(Some("Dummy")).unwrap();
        let mut d = dev.create_stream(SensorType::Depth).unwrap();
        let mut c = dev.create_stream(SensorType::Color).unwrap();
        d.start().unwrap();
        c.start().unwrap();
        let f = d.read_frame(TIMEOUT).unwrap();
        let g = c.read_frame(TIMEOUT).unwrap();
        assert_eq!(g.pixel_format(), PixelFormat::Rgb888);
        assert_eq!(g.data().len(), 320 * 240 * 3);
        drop((f, g));
        d.stop();
        c.stop();
        drop((d, c, dev, ctx));
    }
}

#[test]
fn device_list_works() {
    let _g = lock();
    let ctx = Context::get().unwrap();
    let list = ctx.devices().expect("oniGetDeviceList works");
    // No real sensor here (CI): Dummy is not listed. With an Xtion plugged in, it would be.
    for d in &list {
        assert!(!d.uri.is_empty());
    }
    let _dev = ctx.open_device(Some("Dummy")).unwrap();
    let after = ctx.devices().unwrap();
    assert!(after.len() >= list.len());
}

#[test]
fn bogus_uri_gives_openni_error_text() {
    let _g = lock();
    let err = OpenNiCamera::open("no-such-device-xyz", &dummy_config())
        .err()
        .expect("fails");
    let msg = err.to_string();
    assert!(matches!(err, CameraError::OpenNi(_)), "{msg}");
    // OpenNI2's own extended error text names the URI.
    assert!(
        msg.contains("Couldn't open device 'no-such-device-xyz'"),
        "{msg}"
    );
    assert!(msg.contains("oniDeviceOpen"), "{msg}");

    let err = OpenNiCamera::open("/nonexistent/dir/rec.oni", &dummy_config())
        .err()
        .unwrap();
    assert!(err.to_string().contains("does not exist"), "{err}");
}

/// The Dummy driver announces its device once per OpenNI2 session, when it is first opened,
/// and OpenNI2 is one session per process: the check runs in a child process of this test
/// binary (this same test, with `XTIOND_FRESH_OPENNI` set), where the session is fresh.
#[test]
fn device_callbacks_report_dummy_connect() {
    if std::env::var_os("XTIOND_FRESH_OPENNI").is_none() {
        let _g = lock();
        let out = std::process::Command::new(std::env::current_exe().unwrap())
            .args([
                "--exact",
                "openni_dummy::device_callbacks_report_dummy_connect",
                "--test-threads",
                "1",
                "--nocapture",
            ])
            .env("XTIOND_FRESH_OPENNI", "1")
            .output_within(180)
            .expect("runs the test binary");
        let stdout = String::from_utf8_lossy(&out.stdout);
        assert!(
            out.status.success() && stdout.contains("1 passed"),
            "child: {stdout}\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        return;
    }
    let ctx = Context::get().unwrap();
    let watch = ctx.watch_devices().unwrap();
    // Opened only after the watch exists, in a session where nothing opened it before.
    let _dev = ctx.open_device(Some("Dummy")).unwrap();
    let mut events = Vec::new();
    while let Some(ev) = watch.next_timeout(Duration::from_millis(300)) {
        events.push(ev);
    }
    assert_eq!(events.len(), 1, "{events:?}");
    match &events[0] {
        DeviceEvent::Connected(i) => assert_eq!(i.uri, "Dummy"),
        other => panic!("unexpected event {other:?}"),
    }
}

#[test]
fn probe_binary_prints_the_expected_json() {
    let _g = lock();
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["probe", "--device", "Dummy", "--frames", "5", "--json"])
        .output_within(180)
        .expect("runs xtiond");
    common::assert_ok(&out, "xtiond probe");
    let stdout = String::from_utf8(out.stdout).unwrap();
    let lines: Vec<&str> = stdout.lines().collect();
    assert_eq!(lines.len(), 1, "exactly one JSON object: {stdout}");
    let v: serde_json::Value = serde_json::from_str(lines[0]).unwrap();
    assert_eq!(v["frames"], 5);
    assert_eq!(v["depth"]["width"], 320);
    assert_eq!(v["depth"]["height"], 240);
    assert_eq!(v["color"]["width"], 320);
    assert_eq!(v["color"]["height"], 240);
    assert_eq!(v["monotonic"], true);
    let t0 = v["first_timestamp_us"].as_u64().unwrap();
    let t1 = v["last_timestamp_us"].as_u64().unwrap();
    assert!(t0 > 0 && t0.is_multiple_of(33_000), "{t0}");
    assert!(t1 >= t0 + 4 * 33_000, "{t0} .. {t1}");
    let keys: Vec<&String> = v.as_object().unwrap().keys().collect();
    assert_eq!(keys.len(), 6, "{keys:?}");

    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args([
            "probe",
            "--device",
            "bogus-device",
            "--frames",
            "2",
            "--json",
        ])
        .output_within(180)
        .unwrap();
    assert!(!out.status.success());
    assert!(out.stdout.is_empty());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("Couldn't open device 'bogus-device'"), "{err}");

    // The device list, as JSON: an array of what oniGetDeviceList reports (Dummy never is).
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_xtiond"))
        .args(["probe", "--list", "--json"])
        .output_within(180)
        .unwrap();
    let v = common::ok_json(&out, "xtiond probe");
    let list = v.as_array().expect("a JSON array");
    assert!(list
        .iter()
        .all(|d| d["uri"].is_string() && d["uri"] != "Dummy"));
}

#[test]
fn pairs_are_the_same_device_frame_even_with_a_slow_consumer() {
    let _g = lock();
    let mut cam = OpenNiCamera::open("Dummy", &dummy_config()).unwrap();
    let mut frame = RawFrame::boxed_zeroed();
    let mut checked = 0;
    loop {
        cam.grab(&mut frame, TIMEOUT).expect("pairs keep coming");
        let k = frame.header.index as f64;
        if k > 50.0 {
            break;
        }
        if k < 10.0 {
            continue;
        }
        // Depth: the ball, excluding the driver's constant top row.
        let (dx, dy) = common::pixel_centroid(
            frame
                .depth()
                .iter()
                .enumerate()
                .map(|(i, &d)| (i, i >= 320 && d != 0)),
            320,
        )
        .expect("depth ball");
        // Colour: the ball, excluding pixel 0 (always blue).
        let (cx, cy) = common::pixel_centroid(
            frame
                .color()
                .chunks_exact(3)
                .enumerate()
                .map(|(i, p)| (i, i > 0 && p != [0, 0, 0])),
            320,
        )
        .expect("colour ball");
        assert!(
            (dx - (k - 1.0)).abs() < 1.0 && (dy - (k - 1.0)).abs() < 1.0,
            "depth ball of frame {k} at ({dx}, {dy})"
        );
        let ck = (160.0 - cx) / 3.0 + 1.0;
        assert!(
            (ck - k).abs() < 0.5 && (cy - (120.0 + k - 1.0)).abs() < 1.0,
            "colour of frame {k} shows frame {ck} ({cx}, {cy})"
        );
        checked += 1;
        // Consume slower than the device: frames are skipped, pairs must still match.
        std::thread::sleep(Duration::from_millis(45));
    }
    assert!(checked >= 10, "{checked} pairs checked");
    assert!(cam.counts().skipped > 0);
}

/// Properties are read into buffers of their own C type. The Dummy driver checks the size of
/// the one it answers (VIDEO_MODE): through the typed constant it succeeds; the same id read
/// as a 4-byte integer (possible only through the `unsafe` escape hatch) is refused. What it
/// does not support is a typed error naming the property.
#[test]
fn typed_properties_on_the_dummy_device() {
    use xtiond::camera::openni::property::{device, stream, Property};
    let _g = lock();
    let ctx = Context::get().unwrap();
    let dev = ctx.open_device(Some("Dummy")).unwrap();
    let depth = dev.create_stream(SensorType::Depth).unwrap();
    let mode = depth.get_property(stream::VIDEO_MODE).unwrap();
    assert_eq!(
        mode,
        VideoMode {
            format: PixelFormat::Depth1Mm,
            width: 320,
            height: 240,
            fps: 30
        }
    );
    assert_eq!(depth.video_mode().unwrap(), mode);
    // SAFETY: deliberately the wrong type, to show the driver refuses a wrongly sized buffer
    // (it writes nothing then).
    let wrong: Property<_, i32> =
        unsafe { Property::custom(stream::VIDEO_MODE.id(), "VIDEO_MODE") };
    let e = depth.get_property(wrong).unwrap_err();
    assert_eq!(e.call, "oniStreamGetProperty");
    let e = depth.get_property(stream::MIRRORING).unwrap_err();
    assert!(e.is_unsupported(), "{e}");
    assert!(e.to_string().contains("MIRRORING"), "{e}");
    let e = dev.get_property(device::SERIAL_NUMBER).unwrap_err();
    assert!(e.to_string().contains("SERIAL_NUMBER"), "{e}");
    assert_eq!(dev.serial_number(), None);
    assert!(!dev.is_property_supported(device::PLAYBACK_SPEED));
    assert_eq!(dev.registration(), None);
}
