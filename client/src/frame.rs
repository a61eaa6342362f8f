//! The raw frame pair as it lives in shared memory.
//!
//! One `RawFrame` is written once per grabbed frame pair, straight into a loaned iceoryx2
//! sample (see `transport::frames`), and read in place by the pipeline and by any other local
//! subscriber. The layout is `#[repr(C)]` and documented in `docs/ipc.md` so that C, C++ and
//! Python programs can read it too.
//!
//! Depth is registered to colour where the device supports it, one `u16` per pixel in
//! millimetres (0 = no measurement); colour is packed RGB888. Both images are row-major with the
//! actual size given in the header; unused capacity at the end of the arrays is garbage.

use iceoryx2::prelude::ZeroCopySend;

/// Largest depth/colour image carried (VGA, the Xtion's native mode).
pub const MAX_WIDTH: usize = 640;
/// Largest image height carried.
pub const MAX_HEIGHT: usize = 480;
/// Pixels in the largest image.
pub const MAX_PIXELS: usize = MAX_WIDTH * MAX_HEIGHT;

/// Pinhole intrinsics of the depth image (after registration: of the colour camera).
#[repr(C)]
#[derive(
    Debug, Clone, Copy, PartialEq, Default, ZeroCopySend, serde::Serialize, serde::Deserialize,
)]
pub struct Intrinsics {
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Intrinsics {
    /// The nominal intrinsics of a PrimeSense/Kinect-class VGA sensor scaled to `width`.
    pub fn nominal(width: u32, height: u32) -> Self {
        let s = width as f32 / 640.0;
        Intrinsics {
            fx: 525.0 * s,
            fy: 525.0 * s,
            cx: (width as f32 - 1.0) / 2.0,
            cy: (height as f32 - 1.0) / 2.0,
        }
    }
}

/// Bit flags in [`FrameHeader::flags`].
pub mod flags {
    /// Depth has been registered to the colour image.
    pub const REGISTERED: u32 = 1 << 0;
    /// The colour image is present (otherwise only depth is valid).
    pub const HAS_COLOR: u32 = 1 << 1;
}

/// Everything about a frame pair except the pixels.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Default, ZeroCopySend)]
pub struct FrameHeader {
    /// Frame index as counted by the source (device frame index or recording frame number).
    pub index: u64,
    /// The daemon's own count of frame pairs published (set by the grab thread, not the camera):
    /// a gap seen by a subscriber is a frame it lost.
    pub sequence: u64,
    /// Device timestamp of the depth frame, microseconds.
    pub device_timestamp_us: u64,
    /// Host wall clock (CLOCK_REALTIME) when the pair was complete, nanoseconds since the epoch.
    pub grab_time_ns: u64,
    /// Host monotonic clock (CLOCK_MONOTONIC) when the pair was complete, nanoseconds.
    pub grab_mono_ns: u64,
    pub depth_width: u32,
    pub depth_height: u32,
    pub color_width: u32,
    pub color_height: u32,
    /// Intrinsics of the depth image.
    pub intrinsics: Intrinsics,
    /// See [`flags`].
    pub flags: u32,
    /// Copies of the pixel data made between the driver and this shared-memory sample
    /// (0 when the driver wrote straight into it).
    pub copies: u32,
}

/// One registered depth + colour frame pair (about 1.5 MB).
#[repr(C)]
#[derive(ZeroCopySend)]
#[type_name("xtiond::RawFrame")]
pub struct RawFrame {
    pub header: FrameHeader,
    /// Depth in millimetres, `depth_width * depth_height` valid entries.
    pub depth: [u16; MAX_PIXELS],
    /// RGB888, `color_width * color_height * 3` valid bytes.
    pub color: [u8; MAX_PIXELS * 3],
}

impl std::fmt::Debug for RawFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("RawFrame")
            .field("header", &self.header)
            .finish_non_exhaustive()
    }
}

impl RawFrame {
    /// A zeroed frame on the heap (never on the stack: it is 1.5 MB).
    pub fn boxed_zeroed() -> Box<RawFrame> {
        // SAFETY: RawFrame is plain old data (integers and floats); all-zero is a valid value.
        unsafe {
            let layout = std::alloc::Layout::new::<RawFrame>();
            let p = std::alloc::alloc_zeroed(layout) as *mut RawFrame;
            if p.is_null() {
                std::alloc::handle_alloc_error(layout);
            }
            Box::from_raw(p)
        }
    }

    /// The valid depth pixels.
    pub fn depth(&self) -> &[u16] {
        let n =
            (self.header.depth_width as usize * self.header.depth_height as usize).min(MAX_PIXELS);
        &self.depth[..n]
    }

    /// The valid depth pixels, mutable.
    pub fn depth_mut(&mut self) -> &mut [u16] {
        let n =
            (self.header.depth_width as usize * self.header.depth_height as usize).min(MAX_PIXELS);
        &mut self.depth[..n]
    }

    /// The valid colour bytes (RGB888).
    pub fn color(&self) -> &[u8] {
        let n = (self.header.color_width as usize * self.header.color_height as usize * 3)
            .min(MAX_PIXELS * 3);
        &self.color[..n]
    }

    /// The valid colour bytes, mutable.
    pub fn color_mut(&mut self) -> &mut [u8] {
        let n = (self.header.color_width as usize * self.header.color_height as usize * 3)
            .min(MAX_PIXELS * 3);
        &mut self.color[..n]
    }
}

/// Nanoseconds on CLOCK_MONOTONIC.
pub fn mono_now_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// Nanoseconds since the Unix epoch.
pub fn wall_now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}
