//! A frame read from a stream ([`OniFrame`]).

use super::mode::{PixelFormat, SensorType, VideoMode};
use super::stream::{wait_for_any, Stream, StreamHandle};
use super::{check, status, sys, OniError};
use std::sync::Arc;
use std::time::Duration;

/// A frame read from a stream; released (`oniFrameRelease`) on drop.
pub struct OniFrame {
    pub(super) f: *mut sys::OniFrame,
    pub(super) _stream: Arc<StreamHandle>,
}

// SAFETY: a frame is immutable after the driver delivered it; OpenNI2's frame reference
// counting is thread safe, so it may be read and released from any thread.
unsafe impl Send for OniFrame {}
// SAFETY: the accessors only read the frame.
unsafe impl Sync for OniFrame {}

impl std::fmt::Debug for OniFrame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("OniFrame")
            .field("index", &self.index())
            .field("timestamp_us", &self.timestamp_us())
            .field("width", &self.width())
            .field("height", &self.height())
            .field("format", &self.pixel_format())
            .finish()
    }
}

/// Reading frames: methods of [`Stream`] defined beside what they return.
impl Stream {
    /// Wait up to `timeout` for a new frame and read it. A timeout is an error with
    /// `is_timeout()`.
    pub fn read_frame(&mut self, timeout: Duration) -> Result<OniFrame, OniError> {
        wait_for_any(&[&*self], timeout)?;
        self.read_ready_frame()
    }

    /// Read the frame [`wait_for_any`] said is ready (blocks if none is).
    pub fn read_ready_frame(&mut self) -> Result<OniFrame, OniError> {
        if !self.is_started() {
            return Err(OniError::own(
                "oniStreamReadFrame",
                status::OUT_OF_FLOW,
                format!("{:?} stream is not started", self.sensor()),
            ));
        }
        let mut f: *mut sys::OniFrame = std::ptr::null_mut();
        // SAFETY: valid started stream; `f` is an out-pointer; on success OpenNI2 gives us a
        // reference to the frame that OniFrame releases on drop.
        check("oniStreamReadFrame", unsafe {
            sys::oniStreamReadFrame(self.h(), &mut f)
        })?;
        if f.is_null() {
            return Err(OniError::own(
                "oniStreamReadFrame",
                status::ERROR,
                "returned no frame",
            ));
        }
        self.s
            .delivered
            .store(true, std::sync::atomic::Ordering::SeqCst);
        Ok(OniFrame {
            f,
            _stream: self.s.clone(),
        })
    }
}

impl OniFrame {
    fn raw(&self) -> &sys::OniFrame {
        // SAFETY: `f` is a frame we hold a reference to until drop.
        unsafe { &*self.f }
    }

    /// The driver's frame index.
    pub fn index(&self) -> i64 {
        self.raw().frameIndex as i64
    }

    /// The device timestamp, microseconds.
    pub fn timestamp_us(&self) -> u64 {
        self.raw().timestamp
    }

    pub fn width(&self) -> u32 {
        self.raw().width.max(0) as u32
    }

    pub fn height(&self) -> u32 {
        self.raw().height.max(0) as u32
    }

    /// Bytes per row.
    pub fn stride(&self) -> usize {
        self.raw().stride.max(0) as usize
    }

    pub fn sensor(&self) -> Option<SensorType> {
        SensorType::from_raw(self.raw().sensorType)
    }

    pub fn video_mode(&self) -> VideoMode {
        VideoMode::from_raw(&self.raw().videoMode)
    }

    pub fn pixel_format(&self) -> PixelFormat {
        PixelFormat::from_raw(self.raw().videoMode.pixelFormat)
    }

    /// Whether the frame is cropped, and its crop origin.
    pub fn cropping(&self) -> Option<(u32, u32)> {
        let r = self.raw();
        (r.croppingEnabled != 0).then(|| (r.cropOriginX.max(0) as u32, r.cropOriginY.max(0) as u32))
    }

    /// Where the pixel data lives (to check which buffer a driver wrote into).
    pub fn data_ptr(&self) -> *const u8 {
        self.raw().data as *const u8
    }

    /// The frame's bytes.
    pub fn data(&self) -> &[u8] {
        let r = self.raw();
        if r.data.is_null() || r.dataSize <= 0 {
            return &[];
        }
        // SAFETY: the driver's buffer holds `dataSize` bytes and lives until release.
        unsafe { std::slice::from_raw_parts(r.data as *const u8, r.dataSize as usize) }
    }

    /// The frame as 16-bit pixels (depth in the stream's unit, IR, gray16), or None when the
    /// format is not 16-bit or the buffer is misaligned.
    pub fn data_u16(&self) -> Option<&[u16]> {
        if self.pixel_format().bytes_per_pixel() != Some(2)
            || matches!(self.pixel_format(), PixelFormat::Yuv422 | PixelFormat::Yuyv)
        {
            return None;
        }
        let bytes = self.data();
        if !(bytes.as_ptr() as usize).is_multiple_of(std::mem::align_of::<u16>()) {
            return None;
        }
        // SAFETY: aligned, within the buffer, u16 has no invalid bit patterns.
        Some(unsafe { std::slice::from_raw_parts(bytes.as_ptr().cast(), bytes.len() / 2) })
    }

    /// Row `y` of the image as bytes (width × bytes per pixel), honouring the stride.
    pub fn row_bytes(&self, y: u32) -> Option<&[u8]> {
        let bpp = self.pixel_format().bytes_per_pixel()?;
        let w = self.width() as usize * bpp;
        let stride = if self.stride() == 0 { w } else { self.stride() };
        let start = y as usize * stride;
        self.data().get(start..start + w)
    }
}

impl Drop for OniFrame {
    fn drop(&mut self) {
        // SAFETY: releases the reference oniStreamReadFrame gave us, exactly once; the stream
        // is still alive (we hold an Arc to it).
        unsafe { sys::oniFrameRelease(self.f) };
    }
}
