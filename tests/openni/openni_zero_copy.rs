//! Zero copy from the driver: OpenNI2's `oniStreamSetFrameBuffersAllocator` on the real
//! `Dummy` driver. Proves that the frames the driver delivers live in buffers we allocated
//! (the pointer of every frame is one we handed out, and the driver's pixels are in it), and
//! that every buffer is given back.

use crate::common;
use std::alloc::Layout;
use std::collections::{HashMap, HashSet};
use std::sync::{Arc, Mutex};
use std::time::Duration;
use xtiond::camera::openni::{Context, FrameAllocator, PixelFormat, SensorType};
use xtiond::camera::openni_camera::OpenNiCamera;
use xtiond::camera::Camera;
use xtiond::config::CameraConfig;
use xtiond_client::frame::RawFrame;

/// Dummy's frame threads are not joined: under load one may still be handing back its last
/// buffer just after everything was dropped, so give it up to 2 s (a buffer never freed still
/// fails the count that follows).
fn settle(a: &Tracking) {
    let deadline = std::time::Instant::now() + Duration::from_secs(2);
    while {
        let s = a.state.lock().unwrap();
        s.frees != s.allocs
    } && std::time::Instant::now() < deadline
    {
        std::thread::sleep(Duration::from_millis(10));
    }
}

/// Hands out 16-byte aligned heap buffers and remembers them.
#[derive(Default)]
struct Tracking {
    state: Mutex<State>,
}

#[derive(Default)]
struct State {
    live: HashMap<usize, Layout>,
    ever: HashSet<usize>,
    allocs: usize,
    frees: usize,
    sizes: HashSet<usize>,
}

impl FrameAllocator for Tracking {
    fn allocate(&self, size: usize) -> *mut u8 {
        let layout = Layout::from_size_align(size.max(1), 16).unwrap();
        // SAFETY: non-zero size.
        let p = unsafe { std::alloc::alloc(layout) };
        if !p.is_null() {
            let mut s = self.state.lock().unwrap();
            s.live.insert(p as usize, layout);
            s.ever.insert(p as usize);
            s.allocs += 1;
            s.sizes.insert(size);
        }
        p
    }
    fn free(&self, ptr: *mut u8) {
        let mut s = self.state.lock().unwrap();
        let layout = s
            .live
            .remove(&(ptr as usize))
            .expect("OpenNI2 frees only our buffers, once");
        s.frees += 1;
        // SAFETY: allocated above with this layout, freed once (removed from `live`).
        unsafe { std::alloc::dealloc(ptr, layout) };
    }
}

impl Tracking {
    fn owns_live(&self, p: *const u8) -> bool {
        self.state.lock().unwrap().live.contains_key(&(p as usize))
    }
}

#[test]
fn dummy_driver_writes_frames_into_our_buffers() {
    let _g = common::openni_lock();
    let depth_alloc = Arc::new(Tracking::default());
    let color_alloc = Arc::new(Tracking::default());
    {
        let ctx = Context::get().unwrap();
        let dev = ctx.open_device(Some("Dummy")).unwrap();
        let mut d = dev.create_stream(SensorType::Depth).unwrap();
        let mut c = dev.create_stream(SensorType::Color).unwrap();
        d.set_frame_buffers_allocator(depth_alloc.clone()).unwrap();
        c.set_frame_buffers_allocator(color_alloc.clone()).unwrap();
        d.start().unwrap();
        c.start().unwrap();
        for _ in 0..8 {
            let f = d.read_frame(Duration::from_secs(3)).unwrap();
            assert!(
                depth_alloc.owns_live(f.data_ptr()),
                "depth frame at {:p} is not ours",
                f.data_ptr()
            );
            // The driver drew into our buffer: its top row is 2000 mm.
            assert!(f.data_u16().unwrap()[..320].iter().all(|&v| v == 2000));
            let g = c.read_frame(Duration::from_secs(3)).unwrap();
            assert_eq!(g.pixel_format(), PixelFormat::Rgb888);
            assert!(
                color_alloc.owns_live(g.data_ptr()),
                "colour frame is not ours"
            );
            assert_eq!(g.data()[2], 255, "Dummy's blue pixel 0 is in our buffer");
        }
        d.stop();
        c.stop();
    }
    // Everything dropped (streams destroyed): every buffer came back exactly once.
    for (name, a) in [("depth", &depth_alloc), ("colour", &color_alloc)] {
        settle(a);
        let s = a.state.lock().unwrap();
        assert!(s.allocs >= 8, "{name}: {} allocations", s.allocs);
        assert_eq!(s.frees, s.allocs, "{name}: every buffer freed");
        assert!(s.live.is_empty());
        // OpenNI2 asks for exactly one frame's worth (the stream's required frame size).
        let want = if name == "depth" {
            320 * 240 * 2
        } else {
            320 * 240 * 3
        };
        assert_eq!(s.sizes, HashSet::from([want]), "{name}");
    }
}

#[test]
fn camera_pairs_from_our_buffers_with_zero_copies() {
    let _g = common::openni_lock();
    let depth_alloc = Arc::new(Tracking::default());
    let color_alloc = Arc::new(Tracking::default());
    let cfg = CameraConfig {
        uri: "Dummy".into(),
        ..CameraConfig::default()
    };
    let mut cam = OpenNiCamera::open_with_allocators(
        "Dummy",
        &cfg,
        Some(depth_alloc.clone()),
        Some(color_alloc.clone()),
    )
    .unwrap();
    let mut last = 0;
    for _ in 0..6 {
        let pair = cam.grab_pair(Duration::from_secs(3)).unwrap();
        assert!(depth_alloc.owns_live(pair.depth.data_ptr()));
        let color = pair.color.as_ref().expect("colour");
        assert!(color_alloc.owns_live(color.data_ptr()));
        let h = cam.header_for(&pair);
        assert_eq!(h.copies, 0);
        assert_eq!((h.depth_width, h.color_width), (320, 320));
        assert_eq!(pair.depth.timestamp_us(), color.timestamp_us());
        assert!(h.index > last);
        last = h.index;
    }
    // The copying path still works on top of it.
    let mut frame = RawFrame::boxed_zeroed();
    cam.grab(&mut frame, Duration::from_secs(3)).unwrap();
    assert_eq!(frame.header.copies, 1);
    assert!(frame.depth()[..320].iter().all(|&v| v == 2000));
    drop(cam);
    settle(&depth_alloc);
    let s = depth_alloc.state.lock().unwrap();
    assert!(s.ever.len() >= 2);
    assert_eq!(s.frees, s.allocs);
}

/// A heap frame standing in for a loaned shared-memory sample.
struct HeapFrame(*mut RawFrame);

impl HeapFrame {
    fn new() -> HeapFrame {
        HeapFrame(Box::into_raw(RawFrame::boxed_zeroed()))
    }
}

impl Drop for HeapFrame {
    fn drop(&mut self) {
        // SAFETY: from Box::into_raw, dropped once.
        drop(unsafe { Box::from_raw(self.0) });
    }
}

impl xtiond::camera::zero_copy::FrameBuffer for HeapFrame {
    fn frame_ptr(&self) -> *mut RawFrame {
        self.0
    }
}

/// The Dummy driver's ball in frame `k` (valid for 10 ≤ k ≤ 50): depth from (0, 0) moving
/// (+1, +1), colour from (160, 120) moving (-3, +1); both images of one sample must show
/// the same device frame, wherever they were written.
fn shows_dummy_frame(f: &RawFrame) -> bool {
    let k = f.header.index as f64;
    let centre = |on: &mut dyn Iterator<Item = usize>| {
        let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
        for i in on {
            sx += (i % 320) as f64;
            sy += (i / 320) as f64;
            n += 1.0;
        }
        (sx / n, sy / n)
    };
    let (dx, dy) = centre(
        &mut f
            .depth()
            .iter()
            .enumerate()
            .filter(|&(i, &d)| i >= 320 && d != 0)
            .map(|(i, _)| i),
    );
    let (cx, cy) = centre(
        &mut f
            .color()
            .chunks_exact(3)
            .enumerate()
            .filter(|(i, p)| *i > 0 && *p != [0, 0, 0])
            .map(|(i, _)| i),
    );
    f.depth()[..320].iter().all(|&v| v == 2000)
        && (dx - (k - 1.0)).abs() < 1.0
        && (dy - (k - 1.0)).abs() < 1.0
        && ((160.0 - cx) / 3.0 + 1.0 - k).abs() < 0.5
        && (cy - (120.0 + k - 1.0)).abs() < 1.0
}

#[test]
fn starved_pool_splits_pairs_and_copies_them_correctly() {
    use xtiond::camera::zero_copy::PairPool;
    let _g = common::openni_lock();
    // Two frames at most, one ready ahead: the streams often find no pooled frame at their
    // cursor (heap buffer), so pairs come in place, split (one image copied) and fresh.
    let mut pool = PairPool::<HeapFrame>::new(2, 1);
    pool.refill(|| Some(HeapFrame::new()));
    let (d, c) = pool.allocators();
    let cfg = CameraConfig {
        uri: "Dummy".into(),
        ..CameraConfig::default()
    };
    let mut cam = OpenNiCamera::open_with_allocators("Dummy", &cfg, Some(d), Some(c)).unwrap();
    let (mut zero, mut copied, mut checked) = (0u64, 0u64, 0);
    loop {
        pool.refill(|| Some(HeapFrame::new()));
        let pair = cam.grab_pair(Duration::from_secs(3)).unwrap();
        let header = cam.header_for(&pair);
        let (frame, copies) = pool.place(pair, header, || Some(HeapFrame::new())).unwrap();
        pool.reclaim();
        // SAFETY: `place` released OpenNI2's frames; the frame is ours alone now.
        let f = unsafe { &*frame.0 };
        assert_eq!(f.header.copies, copies);
        match copies {
            0 => zero += 1,
            1 => copied += 1,
            n => panic!("{n} copies"),
        }
        if f.header.index > 50 {
            break;
        }
        if f.header.index >= 10 {
            assert!(
                shows_dummy_frame(f),
                "frame {} (copies {copies})",
                f.header.index
            );
            checked += 1;
        }
        // Sometimes hold on, so the pool runs dry.
        if f.header.index % 3 == 0 {
            std::thread::sleep(Duration::from_millis(40));
        }
    }
    let s = pool.stats();
    eprintln!("starved pool: {s:?}");
    assert!(checked >= 10, "{checked} frames checked");
    assert_eq!(zero, s.in_place, "{s:?}");
    assert_eq!(copied, s.split + s.fresh, "{s:?}");
    assert!(
        s.heap > 0 && s.pooled > 0,
        "both kinds of buffer handed out: {s:?}"
    );
    assert!(s.split + s.fresh > 0 && s.in_place > 0, "{s:?}");
    pool.close();
    drop(cam);
    // The camera and its streams are destroyed: every heap buffer came back.
    assert_eq!(pool.heap_outstanding(), 0, "{s:?}");
}

/// OpenNI2 keeps one frame-buffer allocator per sensor of a device: a second open of a device
/// that uses custom buffers (or a custom-buffer open of a device already open) would get the
/// other camera's buffers, so it is refused with a clear error, before a second device handle
/// exists (closing a second handle of Dummy while the first streams crashed the process).
#[test]
fn a_device_with_custom_buffers_is_not_opened_twice() {
    use xtiond::camera::CameraError;
    let _g = common::openni_lock();
    let cfg = CameraConfig {
        uri: "Dummy".into(),
        ..CameraConfig::default()
    };
    let a: Arc<dyn FrameAllocator> = Arc::new(Tracking::default());
    let b: Arc<dyn FrameAllocator> = Arc::new(Tracking::default());
    let mut pooled =
        OpenNiCamera::open_with_allocators("Dummy", &cfg, Some(a.clone()), Some(b.clone()))
            .unwrap();
    // Streaming (Dummy's frame threads running) before anything is closed.
    pooled.grab_pair(Duration::from_secs(3)).unwrap();
    let err = OpenNiCamera::open("Dummy", &cfg).err().expect("refused");
    assert!(
        matches!(err, CameraError::InUse(ref u) if u == "Dummy"),
        "{err}"
    );
    assert!(err.to_string().contains("already open"), "{err}");
    drop(pooled);
    let mut plain = OpenNiCamera::open("Dummy", &cfg).unwrap();
    plain.grab_pair(Duration::from_secs(3)).unwrap();
    let err = OpenNiCamera::open_with_allocators("Dummy", &cfg, Some(a), Some(b))
        .err()
        .expect("refused");
    assert!(matches!(err, CameraError::InUse(_)), "{err}");
    drop(plain);
}
