//! A depth, colour or IR stream ([`Stream`]), and waiting for frames on several.

use super::allocator::{alloc_trampoline, free_trampoline, AllocCookie, ALLOC_COOKIES};
use super::context::{note_stop, sleep_until};
use super::device::{Device, DeviceHandle};
use super::mode::{modes_of, SensorType, VideoMode};
use super::property::{self, property_methods, OfStream, Property, Value};
use super::{check, status, sys, FrameAllocator, OniError, DRIVER_THREAD_GRACE};
use std::cell::Cell;
use std::ffi::c_int;
use std::marker::PhantomData;
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Owns an `OniStreamHandle`.
pub(super) struct StreamHandle {
    handle: sys::OniStreamHandle,
    /// When the stream was last stopped (None: never started or running).
    pub(super) stopped_at: Mutex<Option<Instant>>,
    started: std::sync::atomic::AtomicBool,
    /// When the stream was last started, and whether a frame was read since.
    started_at: Mutex<Option<Instant>>,
    pub(super) delivered: std::sync::atomic::AtomicBool,
    _dev: Arc<DeviceHandle>,
}

// SAFETY: as for DeviceHandle: an opaque OpenNI2 pointer; shared references only read it
// (frames keep the stream alive) and all calls go through the !Sync `Stream`.
unsafe impl Send for StreamHandle {}
// SAFETY: see above; the mutable fields are a Mutex and an atomic.
unsafe impl Sync for StreamHandle {}

impl StreamHandle {
    pub(super) fn stop(&self) {
        if self.started.load(std::sync::atomic::Ordering::SeqCst)
            && !self.delivered.load(std::sync::atomic::Ordering::SeqCst)
        {
            // The Dummy driver's frame thread sets its running flag itself when it starts:
            // a stop that comes before the thread ran is undone by it, and the thread then
            // outlives the stream (seen as a crash under load, opening and closing at once).
            // A delivered frame proves the thread runs; otherwise give it time to start.
            let t = *self.started_at.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(t) = t {
                sleep_until(t + DRIVER_THREAD_GRACE);
            }
        }
        if self
            .started
            .swap(false, std::sync::atomic::Ordering::SeqCst)
        {
            // SAFETY: valid stream handle; stopping a started stream.
            unsafe { sys::oniStreamStop(self.handle) };
            let now = Instant::now();
            *self.stopped_at.lock().unwrap_or_else(|e| e.into_inner()) = Some(now);
            note_stop(now);
        }
    }
}

impl Drop for StreamHandle {
    fn drop(&mut self) {
        self.stop();
        if let Some(t) = *self.stopped_at.lock().unwrap_or_else(|e| e.into_inner()) {
            // The driver's frame thread may still be about to deliver a frame to this stream.
            sleep_until(t + DRIVER_THREAD_GRACE);
        }
        // SAFETY: created by oniDeviceCreateStream, destroyed once; no frame of ours refers
        // to it any more (frames hold an Arc<StreamHandle>); the device is still open (we
        // hold an Arc<DeviceHandle>).
        unsafe { sys::oniStreamDestroy(self.handle) };
    }
}

/// A depth, colour or IR stream of a device.
pub struct Stream {
    pub(super) s: Arc<StreamHandle>,
    sensor: SensorType,
    _not_sync: PhantomData<Cell<()>>,
}

impl std::fmt::Debug for Stream {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Stream")
            .field("sensor", &self.sensor)
            .field("started", &self.is_started())
            .finish()
    }
}

/// Making streams: a method of [`Device`] defined beside what it returns.
impl Device {
    /// Create a stream of this sensor (not started).
    pub fn create_stream(&self, sensor: SensorType) -> Result<Stream, OniError> {
        Stream::create(self, sensor)
    }
}

impl Stream {
    pub(super) fn create(dev: &Device, sensor: SensorType) -> Result<Stream, OniError> {
        if !dev.has_sensor(sensor) {
            return Err(OniError::own(
                "oniDeviceCreateStream",
                status::NOT_SUPPORTED,
                format!("device '{}' has no {sensor:?} sensor", dev.info().uri),
            ));
        }
        let mut handle: sys::OniStreamHandle = std::ptr::null_mut();
        // SAFETY: valid open device handle; `handle` is an out-pointer to a local.
        check("oniDeviceCreateStream", unsafe {
            sys::oniDeviceCreateStream(dev.h(), sensor.raw(), &mut handle)
        })?;
        Ok(Stream {
            s: Arc::new(StreamHandle {
                handle,
                stopped_at: Mutex::new(None),
                started: std::sync::atomic::AtomicBool::new(false),
                started_at: Mutex::new(None),
                delivered: std::sync::atomic::AtomicBool::new(false),
                _dev: dev.dev.clone(),
            }),
            sensor,
            _not_sync: PhantomData,
        })
    }

    pub(super) fn h(&self) -> sys::OniStreamHandle {
        self.s.handle
    }

    /// The sensor this stream comes from.
    pub fn sensor(&self) -> SensorType {
        self.sensor
    }

    /// The modes this stream offers (`oniStreamGetSensorInfo`).
    pub fn video_modes(&self) -> Vec<VideoMode> {
        // SAFETY: valid stream handle; the sensor info belongs to the stream; copied out.
        unsafe { modes_of(sys::oniStreamGetSensorInfo(self.h())) }
    }

    /// The current video mode.
    pub fn video_mode(&self) -> Result<VideoMode, OniError> {
        self.get_property(property::stream::VIDEO_MODE)
    }

    /// Set the video mode (while stopped, for most drivers).
    pub fn set_video_mode(&mut self, mode: &VideoMode) -> Result<(), OniError> {
        self.set_property(property::stream::VIDEO_MODE, mode)
    }

    /// Choose the offered mode closest to `want` (see [`VideoMode::closest`]), set it unless it
    /// is already current, and return the mode now in effect. A driver that refuses to set
    /// its only mode (the `Dummy` driver refuses all sets) is not an error when the current
    /// mode is the chosen one.
    pub fn configure(&mut self, want: &VideoMode) -> Result<VideoMode, OniError> {
        let modes = self.video_modes();
        let current = self.video_mode().ok();
        let Some(chosen) = VideoMode::closest(&modes, want).or(current) else {
            return Err(OniError::own(
                "configure stream",
                status::NOT_SUPPORTED,
                format!("{:?} stream offers no video mode", self.sensor),
            ));
        };
        if chosen != *want {
            tracing::info!(sensor = ?self.sensor, wanted = %want, chosen = %chosen,
                offered = ?modes.iter().map(|m| m.to_string()).collect::<Vec<_>>(),
                "requested video mode not offered, using the closest");
        }
        if current != Some(chosen) {
            self.set_video_mode(&chosen)?;
        }
        let now = self.video_mode().unwrap_or(chosen);
        Ok(now)
    }

    /// Start streaming.
    pub fn start(&mut self) -> Result<(), OniError> {
        if self.is_started() {
            return Ok(());
        }
        // SAFETY: valid stream handle.
        check("oniStreamStart", unsafe { sys::oniStreamStart(self.h()) })?;
        *self.s.started_at.lock().unwrap_or_else(|e| e.into_inner()) = Some(Instant::now());
        self.s
            .delivered
            .store(false, std::sync::atomic::Ordering::SeqCst);
        self.s
            .started
            .store(true, std::sync::atomic::Ordering::SeqCst);
        Ok(())
    }

    /// Stop streaming. Destroying the stream afterwards waits for the driver-thread grace.
    pub fn stop(&mut self) {
        self.s.stop();
    }

    /// Whether the stream is started.
    pub fn is_started(&self) -> bool {
        self.s.started.load(std::sync::atomic::Ordering::SeqCst)
    }

    /// Horizontal field of view, radians.
    pub fn horizontal_fov(&self) -> Result<f32, OniError> {
        self.get_property(property::stream::HORIZONTAL_FOV)
    }

    /// Vertical field of view, radians.
    pub fn vertical_fov(&self) -> Result<f32, OniError> {
        self.get_property(property::stream::VERTICAL_FOV)
    }

    /// Mirroring on or off, where supported.
    pub fn set_mirroring(&mut self, on: bool) -> Result<(), OniError> {
        self.set_property(property::stream::MIRRORING, &on)
    }

    property_methods!(
        OfStream,
        "stream",
        (&mut self),
        oniStreamIsPropertySupported,
        oniStreamSetProperty,
        oniStreamGetProperty
    );

    /// Let OpenNI2 take frame buffers from `allocator` instead of its own heap
    /// (`oniStreamSetFrameBuffersAllocator`). Only while the stream is stopped. Whether the
    /// driver then writes into those buffers depends on the driver: see `docs/openni.md`
    /// and [`OniFrame::data_ptr`](super::frame::OniFrame::data_ptr) to check.
    pub fn set_frame_buffers_allocator(
        &mut self,
        allocator: Arc<dyn FrameAllocator>,
    ) -> Result<(), OniError> {
        if self.is_started() {
            return Err(OniError::own(
                "oniStreamSetFrameBuffersAllocator",
                status::OUT_OF_FLOW,
                "the stream must be stopped",
            ));
        }
        let cookie: *mut AllocCookie = Box::into_raw(Box::new(allocator));
        // SAFETY: the trampolines match OpenNI2's callback types; the cookie is kept alive
        // (ALLOC_COOKIES) for the process's lifetime, so OpenNI2 may free buffers at any time.
        let st = unsafe {
            sys::oniStreamSetFrameBuffersAllocator(
                self.h(),
                Some(alloc_trampoline),
                Some(free_trampoline),
                cookie.cast(),
            )
        };
        if st != sys::OniStatus_ONI_STATUS_OK {
            // SAFETY: OpenNI2 refused it and holds no reference to the cookie.
            drop(unsafe { Box::from_raw(cookie) });
            return Err(OniError::last("oniStreamSetFrameBuffersAllocator", st));
        }
        ALLOC_COOKIES
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .push(cookie as usize);
        Ok(())
    }

    /// Go back to OpenNI2's own frame buffers (while stopped).
    pub fn reset_frame_buffers_allocator(&mut self) -> Result<(), OniError> {
        // SAFETY: null callbacks restore OpenNI2's default allocator.
        check("oniStreamSetFrameBuffersAllocator", unsafe {
            sys::oniStreamSetFrameBuffersAllocator(self.h(), None, None, std::ptr::null_mut())
        })
    }

    /// The raw handle, for the recorder.
    pub(super) fn raw(&self) -> sys::OniStreamHandle {
        self.h()
    }
}

/// Wait up to `timeout` until one of `streams` has a new frame; returns its index.
pub fn wait_for_any(streams: &[&Stream], timeout: Duration) -> Result<usize, OniError> {
    if streams.is_empty() {
        return Err(OniError::own(
            "oniWaitForAnyStream",
            status::BAD_PARAMETER,
            "no streams",
        ));
    }
    if let Some(s) = streams.iter().find(|s| !s.is_started()) {
        return Err(OniError::own(
            "oniWaitForAnyStream",
            status::OUT_OF_FLOW,
            format!("{:?} stream is not started", s.sensor),
        ));
    }
    let mut handles: Vec<sys::OniStreamHandle> = streams.iter().map(|s| s.h()).collect();
    let mut idx: c_int = -1;
    let ms = timeout.as_millis().min(i32::MAX as u128) as c_int;
    // SAFETY: `handles` holds valid stream handles for the call; `idx` is an out-pointer.
    let st = unsafe {
        sys::oniWaitForAnyStream(handles.as_mut_ptr(), handles.len() as c_int, &mut idx, ms)
    };
    if st != sys::OniStatus_ONI_STATUS_OK {
        let mut e = OniError::last("oniWaitForAnyStream", st);
        if e.is_timeout() && e.message.is_empty() {
            e.message = format!("no frame within {timeout:?}");
        }
        return Err(e);
    }
    if idx < 0 || idx as usize >= streams.len() {
        return Err(OniError::own(
            "oniWaitForAnyStream",
            status::ERROR,
            format!("returned stream index {idx}"),
        ));
    }
    Ok(idx as usize)
}
