//! `Camera` for an OpenNI2 device: a real Xtion / PrimeSense sensor, OpenNI2's `Dummy` test
//! driver, or an `.oni` file played by OpenNI2's file driver.
//!
//! `grab` waits for a depth and a colour frame whose device timestamps match (within half a
//! frame period), copies both straight into the destination frame (in the daemon: a loaned
//! shared-memory sample) and fills its header. OpenNI2 keeps only the newest unread frame per
//! stream, so frames are lost when the consumer is slow: [`FrameCounts::skipped`] counts the
//! device's depth frames that never reached a `grab` (frames without a partner are dropped
//! while pairing, too).
//!
//! [`FrameCounts::skipped`]: super::FrameCounts::skipped

use super::openni::{
    self, Context, Device, DeviceEvent, DeviceWatch, FrameAllocator, OniFrame, PixelFormat, Stream,
    VideoMode,
};
use super::{Camera, CameraError, CameraInfo, CameraState};
use crate::config::CameraConfig;
use std::collections::VecDeque;
use std::sync::Arc;
use xtiond_client::frame::{
    flags, FrameHeader, Intrinsics, RawFrame, MAX_HEIGHT, MAX_PIXELS, MAX_WIDTH,
};

/// Unpaired frames kept per stream while pairing (the streams of the `Dummy` driver run on
/// independent threads and drift apart by a few frames).
const QUEUE: usize = 8;
use std::time::{Duration, Instant};

/// OpenNI2 cameras open in this process: (URI as opened, with custom frame buffers). Two
/// different URIs naming one device (`""` and the device's own URI) are not recognised.
static OPEN: std::sync::Mutex<Vec<(String, bool)>> = std::sync::Mutex::new(Vec::new());

/// This camera's entry in [`OPEN`], removed on drop (after the streams are destroyed).
struct Registration(String, bool);

impl Registration {
    /// Register an open of `uri`; refused when another open of it exists and either wants
    /// custom frame buffers (OpenNI2 keeps one allocator per sensor of a device).
    fn new(uri: &str, pooled: bool) -> Result<Registration, CameraError> {
        let mut open = OPEN.lock().unwrap_or_else(|e| e.into_inner());
        if open.iter().any(|(u, p)| u == uri && (*p || pooled)) {
            return Err(CameraError::InUse(uri.to_string()));
        }
        open.push((uri.to_string(), pooled));
        Ok(Registration(uri.to_string(), pooled))
    }
}

impl Drop for Registration {
    fn drop(&mut self) {
        let mut open = OPEN.lock().unwrap_or_else(|e| e.into_inner());
        if let Some(i) = open.iter().position(|(u, p)| *u == self.0 && *p == self.1) {
            open.swap_remove(i);
        }
    }
}

/// An OpenNI2 device behind the [`Camera`] trait.
pub struct OpenNiCamera {
    /// What the camera is (opened mode) and what it has counted.
    state: CameraState,
    // Field order is drop order: frames, then streams, then the device, then the watch.
    /// Recent unpaired frames per stream, oldest first (at most [`QUEUE`] each).
    depth_queue: VecDeque<OniFrame>,
    color_queue: VecDeque<OniFrame>,
    depth: Stream,
    color: Option<Stream>,
    device: Device,
    watch: Option<DeviceWatch>,
    _ctx: Arc<Context>,
    _registration: Registration,
    flags: u32,
    /// Pairing tolerance between depth and colour timestamps, µs.
    tolerance_us: u64,
    is_file: bool,
    looping: bool,
    last_depth_index: Option<i64>,
    disconnected: bool,
}

impl OpenNiCamera {
    /// Open a device by URI (`""` = first device, `Dummy`, a USB URI, an `.oni` path) and
    /// configure depth (1 mm) and colour (RGB888) streams per `opts`.
    pub fn open(uri: &str, opts: &CameraConfig) -> Result<Self, CameraError> {
        Self::open_with_allocators(uri, opts, None, None)
    }

    /// [`OpenNiCamera::open`], with OpenNI2 taking the depth and/or colour frame buffers
    /// from the given allocators (set before the streams start). Whether the driver fills
    /// them in place is driver-specific (see `docs/openni.md`); [`OniFrame::data_ptr`] of the
    /// frames from [`OpenNiCamera::grab_pair`] tells.
    pub fn open_with_allocators(
        uri: &str,
        opts: &CameraConfig,
        depth_alloc: Option<Arc<dyn FrameAllocator>>,
        color_alloc: Option<Arc<dyn FrameAllocator>>,
    ) -> Result<Self, CameraError> {
        let span = tracing::info_span!("camera_open", uri = %uri);
        let _g = span.enter();
        let ctx = Context::get()?;
        // A camera chosen by serial: wherever it is now (after a replug it has another URI).
        let found;
        let uri = if opts.serial.is_empty() || crate::config::is_file_uri(uri) {
            uri
        } else {
            found = find_by_serial(&ctx, &opts.serial)?;
            tracing::info!(serial = %opts.serial, uri = %found, "camera found by serial");
            found.as_str()
        };
        let open_err = |reason: String| CameraError::Open {
            uri: uri.to_string(),
            reason,
        };
        // Register before opening, so a disconnect right after the open is not missed.
        let watch = match ctx.watch_devices() {
            Ok(w) => Some(w),
            Err(e) => {
                tracing::warn!(error = %e, "no device events: unplug detection by timeout only");
                None
            }
        };
        // Before opening: closing a refused second handle would close the device under the
        // first (the Dummy driver then crashes its streams).
        let registration = Registration::new(uri, depth_alloc.is_some() || color_alloc.is_some())?;
        let device = ctx.open_device(Some(uri))?;
        let serial = device.serial_number().unwrap_or_default();
        if !opts.serial.is_empty() && serial != opts.serial {
            return Err(open_err(format!(
                "has serial '{serial}', not the configured camera.serial '{}' (another camera \
                 was plugged in at its place?)",
                opts.serial
            )));
        }
        let is_file = device.is_file();
        if is_file {
            let speed = if opts.realtime { 1.0 } else { 0.0 };
            if let Err(e) = device.set_playback_speed(speed) {
                tracing::warn!(error = %e, "cannot set playback speed");
            }
            if let Err(e) = device.set_playback_repeat(opts.looping) {
                tracing::warn!(error = %e, "cannot set playback repeat");
            }
        }
        if !device.has_sensor(openni::SensorType::Depth) {
            return Err(open_err("the device has no depth sensor".into()));
        }
        // A stream of `sensor` in `format` at the configured size and rate (or the closest
        // the device offers), refused when it has no such format or does not fit.
        let stream = |sensor, format, what: &str, named: &str| -> Result<_, CameraError> {
            let mut s = device.create_stream(sensor)?;
            let mode = s.configure(&VideoMode {
                format,
                width: opts.width,
                height: opts.height,
                fps: opts.fps,
            })?;
            if mode.format != format {
                return Err(open_err(format!(
                    "{what} stream offers no {named} format (got {mode})"
                )));
            }
            check_size(mode.width, mode.height)?;
            Ok::<(Stream, VideoMode), CameraError>((s, mode))
        };
        let (mut depth, dmode) = stream(
            openni::SensorType::Depth,
            PixelFormat::Depth1Mm,
            "depth",
            "1 mm depth",
        )?;
        let mut color = if device.has_sensor(openni::SensorType::Color) {
            let (s, _) = stream(
                openni::SensorType::Color,
                PixelFormat::Rgb888,
                "colour",
                "RGB888",
            )?;
            Some(s)
        } else {
            tracing::warn!("the device has no colour sensor: depth only");
            None
        };

        let mut fl = 0;
        if let Some(c) = &color {
            fl |= flags::HAS_COLOR;
            if opts.registration {
                let cm = c.video_mode()?;
                if device.supports_registration()
                    && cm.width == dmode.width
                    && cm.height == dmode.height
                {
                    match device.set_registration(true) {
                        Ok(()) => fl |= flags::REGISTERED,
                        Err(e) => tracing::warn!(error = %e, "depth-to-colour registration failed"),
                    }
                } else {
                    tracing::info!("depth-to-colour registration not supported by this device");
                }
            }
            if opts.sync {
                match device.enable_depth_color_sync() {
                    Ok(()) => tracing::debug!("depth/colour sync enabled"),
                    Err(e) => {
                        tracing::info!(error = %e, "depth/colour sync not supported by this device")
                    }
                }
            }
        }
        // A file recording tells us whether it was registered.
        if is_file && device.registration() == Some(true) {
            fl |= flags::REGISTERED;
        }

        // Intrinsics of the depth image: after registration its geometry is the colour
        // camera's.
        let geom = if fl & flags::REGISTERED != 0 {
            color.as_ref().unwrap_or(&depth)
        } else {
            &depth
        };
        let intrinsics = intrinsics_from_fov(geom, dmode.width, dmode.height);

        if let Some(a) = depth_alloc {
            depth.set_frame_buffers_allocator(a)?;
        }
        if let (Some(a), Some(c)) = (color_alloc, &mut color) {
            c.set_frame_buffers_allocator(a)?;
        }
        depth.start()?;
        if let Some(c) = &mut color {
            c.start()?;
        }
        let cmode = match &color {
            Some(c) => c.video_mode()?,
            None => openni::VideoMode {
                format: PixelFormat::Rgb888,
                width: 0,
                height: 0,
                fps: 0,
            },
        };
        let fps = dmode.fps.max(1);
        let name = if device.info().name.is_empty() {
            device.info().uri.clone()
        } else {
            device.info().name.clone()
        };
        let info = CameraInfo {
            name,
            uri: uri.to_string(),
            serial,
            depth_width: dmode.width,
            depth_height: dmode.height,
            color_width: cmode.width,
            color_height: cmode.height,
            fps: fps as f32,
            intrinsics,
            registered: fl & flags::REGISTERED != 0,
        };
        tracing::info!(depth = %dmode, color = %cmode, registered = info.registered,
            fx = intrinsics.fx, fy = intrinsics.fy, "camera open");
        Ok(OpenNiCamera {
            state: CameraState::new(info),
            depth_queue: VecDeque::new(),
            color_queue: VecDeque::new(),
            depth,
            color,
            device,
            watch,
            _ctx: ctx,
            _registration: registration,
            flags: fl,
            tolerance_us: 500_000 / fps as u64,
            is_file,
            looping: opts.looping,
            last_depth_index: None,
            disconnected: false,
        })
    }

    /// The OpenNI2 device (properties, info).
    pub fn device(&self) -> &Device {
        &self.device
    }

    /// Start recording this camera's streams (as configured: modes, registration) to an
    /// OpenNI2 `.oni` file. Every frame the driver delivers from now on is recorded, whether
    /// or not it is grabbed; recording stops when the returned recorder is stopped or dropped.
    pub fn start_recording(
        &mut self,
        path: &std::path::Path,
    ) -> Result<openni::Recorder, CameraError> {
        let mut rec = openni::Recorder::create(&self._ctx, path)?;
        rec.attach(&self.depth, false)?;
        if let Some(c) = &self.color {
            rec.attach(c, false)?;
        }
        rec.start()?;
        Ok(rec)
    }

    fn check_disconnect(&mut self) -> bool {
        if self.disconnected {
            return true;
        }
        if let Some(w) = &self.watch {
            while let Some(ev) = w.try_next() {
                match ev {
                    DeviceEvent::Disconnected(i) if i.uri == self.device.info().uri => {
                        tracing::warn!(uri = %i.uri, "device disconnected");
                        self.disconnected = true;
                    }
                    DeviceEvent::StateChanged(i, st)
                        if i.uri == self.device.info().uri
                            && st == openni2_sys::OniDeviceState_ONI_DEVICE_STATE_ERROR =>
                    {
                        tracing::warn!(uri = %i.uri, "device reports an error state");
                        self.disconnected = true;
                    }
                    _ => {}
                }
            }
        }
        self.disconnected
    }

    fn disconnected_error(&self) -> CameraError {
        CameraError::Disconnected(format!("device '{}' is gone", self.device.info().uri))
    }

    /// Wait up to `remaining` for the next frame of either stream and queue it.
    fn pull(&mut self, remaining: Duration) -> Result<(), CameraError> {
        let which = {
            let streams: Vec<&Stream> = std::iter::once(&self.depth)
                .chain(self.color.as_ref())
                .collect();
            openni::wait_for_any(&streams, remaining)
        };
        let which = match which {
            Ok(i) => i,
            Err(e) if e.is_timeout() => return Err(CameraError::Timeout(remaining)),
            Err(e) => {
                if self.check_disconnect() {
                    return Err(self.disconnected_error());
                }
                return Err(e.into());
            }
        };
        let (q, f) = if which == 0 {
            (&mut self.depth_queue, self.depth.read_ready_frame()?)
        } else if let Some(c) = &mut self.color {
            (&mut self.color_queue, c.read_ready_frame()?)
        } else {
            return Ok(());
        };
        // A file that loops starts again at lower timestamps: what is queued is stale.
        if q.back()
            .is_some_and(|b| f.timestamp_us() < b.timestamp_us())
        {
            q.clear();
        }
        q.push_back(f);
        while q.len() > QUEUE {
            q.pop_front();
        }
        Ok(())
    }

    /// The newest depth/colour pair in the queues (indices into them), if any.
    fn newest_pair(&self) -> Option<(usize, Option<usize>)> {
        if self.color.is_none() {
            return self.depth_queue.len().checked_sub(1).map(|i| (i, None));
        }
        for (di, d) in self.depth_queue.iter().enumerate().rev() {
            let td = d.timestamp_us();
            if let Some(ci) = self
                .color_queue
                .iter()
                .rposition(|c| c.timestamp_us().abs_diff(td) <= self.tolerance_us)
            {
                return Some((di, Some(ci)));
            }
        }
        None
    }

    /// Take the pair at (di, ci), dropping everything older in both queues.
    fn take_pair(&mut self, di: usize, ci: Option<usize>) -> (OniFrame, Option<OniFrame>) {
        self.depth_queue.drain(..di);
        let d = self.depth_queue.pop_front().expect("queued depth frame");
        let c = ci.map(|ci| {
            self.color_queue.drain(..ci);
            self.color_queue.pop_front().expect("queued colour frame")
        });
        (d, c)
    }

    /// The frame header for a pair (index, timestamps, sizes, intrinsics, flags), with
    /// `copies` = 0: for callers that use the driver's buffers in place (see
    /// [`OpenNiCamera::grab_pair`]); `grab` sets `copies` = 1.
    pub fn header_for(&self, pair: &FramePair) -> FrameHeader {
        let d = &pair.depth;
        let mut h = FrameHeader {
            index: d.index().max(0) as u64,
            device_timestamp_us: d.timestamp_us(),
            grab_time_ns: xtiond_client::frame::wall_now_ns(),
            grab_mono_ns: xtiond_client::frame::mono_now_ns(),
            depth_width: d.width(),
            depth_height: d.height(),
            intrinsics: self.state.info.intrinsics,
            ..FrameHeader::default()
        };
        match &pair.color {
            Some(c) => {
                h.color_width = c.width();
                h.color_height = c.height();
                h.flags = self.flags | flags::HAS_COLOR;
            }
            None => h.flags = self.flags & !flags::HAS_COLOR,
        }
        if h.intrinsics.fx == 0.0 {
            h.intrinsics = Intrinsics::nominal(h.depth_width, h.depth_height);
        }
        h
    }

    fn copy_into(&self, pair: FramePair, dst: &mut RawFrame) -> Result<(), CameraError> {
        let header = self.header_for(&pair);
        let (dw, dh) = (header.depth_width, header.depth_height);
        copy_rows_u16(&pair.depth, &mut dst.depth[..dw as usize * dh as usize])?;
        if let Some(c) = &pair.color {
            let n = header.color_width as usize * header.color_height as usize * 3;
            copy_rows(c, 3, &mut dst.color[..n]);
        }
        // Field by field: fields the camera does not own (the daemon's sequence) stay.
        let h = &mut dst.header;
        h.index = header.index;
        h.device_timestamp_us = header.device_timestamp_us;
        h.grab_time_ns = header.grab_time_ns;
        h.grab_mono_ns = header.grab_mono_ns;
        h.depth_width = header.depth_width;
        h.depth_height = header.depth_height;
        h.color_width = header.color_width;
        h.color_height = header.color_height;
        h.intrinsics = header.intrinsics;
        h.flags = header.flags;
        h.copies = 1;
        Ok(())
    }

    /// Check a pair fits a [`RawFrame`] and is in our formats, and count the device frames
    /// lost since the previous pair.
    fn accept(&mut self, pair: &FramePair) -> Result<(), CameraError> {
        let d = &pair.depth;
        check_size(d.width(), d.height())?;
        if d.pixel_format() != PixelFormat::Depth1Mm {
            return Err(self.bad_frame(format!(
                "depth frame in {:?}, expected 1 mm depth",
                d.pixel_format()
            )));
        }
        if let Some(c) = &pair.color {
            check_size(c.width(), c.height())?;
            if c.pixel_format() != PixelFormat::Rgb888 {
                return Err(self.bad_frame(format!(
                    "colour frame in {:?}, expected RGB888",
                    c.pixel_format()
                )));
            }
        }
        // Frame accounting: every depth index between two delivered frames is a lost frame.
        let idx = d.index();
        if let Some(last) = self.last_depth_index {
            if idx > last + 1 {
                self.state.counts.skipped += (idx - last - 1) as u64;
            }
        }
        self.last_depth_index = Some(idx);
        Ok(())
    }

    fn bad_frame(&self, reason: String) -> CameraError {
        CameraError::Open {
            uri: self.state.info.uri.clone(),
            reason,
        }
    }

    /// Wait up to `timeout` for the next synchronised pair and return OpenNI2's frames
    /// themselves, without copying: with custom frame-buffer allocators
    /// ([`OpenNiCamera::open_with_allocators`]) their pixels are in the caller's buffers.
    /// [`Camera::grab`] is this plus one copy into a [`RawFrame`].
    pub fn grab_pair(&mut self, timeout: Duration) -> Result<FramePair, CameraError> {
        let deadline = Instant::now() + timeout;
        if self.check_disconnect() {
            return Err(self.disconnected_error());
        }
        loop {
            // Take everything that is already there, so the pair delivered is the newest.
            loop {
                match self.pull(Duration::ZERO) {
                    Ok(()) => {}
                    Err(CameraError::Timeout(_)) => break,
                    Err(e) => return Err(e),
                }
            }
            if let Some((di, ci)) = self.newest_pair() {
                let (depth, color) = self.take_pair(di, ci);
                let pair = FramePair { depth, color };
                match self.accept(&pair) {
                    Ok(()) => return Ok(pair),
                    // A frame in the wrong format or size is the driver's fault, not the
                    // device's absence: count it, skip it, wait for the next one.
                    Err(e) => {
                        self.state.counts.corrupt += 1;
                        tracing::warn!(
                            corrupt = self.state.counts.corrupt,
                            "corrupt frame skipped: {e}"
                        );
                        continue;
                    }
                }
            }
            let now = Instant::now();
            if now >= deadline {
                return Err(self.timeout_error(timeout));
            }
            match self.pull(deadline - now) {
                Ok(()) => {}
                Err(CameraError::Timeout(_)) => return Err(self.timeout_error(timeout)),
                Err(e) => return Err(e),
            }
        }
    }
}

/// The URI of the connected OpenNI2 device whose serial number is `serial`: every listed
/// device is opened (without streams) to read its serial. A device this process already has
/// open is skipped (it is not the one that vanished).
pub fn find_by_serial(ctx: &Arc<Context>, serial: &str) -> Result<String, CameraError> {
    let listed = ctx.devices()?;
    let mut seen = Vec::new();
    for info in &listed {
        let busy = OPEN
            .lock()
            .unwrap_or_else(|e| e.into_inner())
            .iter()
            .any(|(u, _)| *u == info.uri);
        let s = if busy {
            None
        } else {
            match ctx.open_device(Some(&info.uri)) {
                Ok(d) => d.serial_number(),
                Err(e) => {
                    tracing::debug!(uri = %info.uri, error = %e, "cannot open to read its serial");
                    None
                }
            }
        };
        seen.push((info.uri.clone(), s));
    }
    pick_by_serial(serial, &seen).map_err(|reason| CameraError::Open {
        uri: format!("serial {serial}"),
        reason,
    })
}

/// The URI whose serial is `serial` among `(uri, serial)` pairs, or why there is none.
pub fn pick_by_serial(
    serial: &str,
    devices: &[(String, Option<String>)],
) -> Result<String, String> {
    if let Some((uri, _)) = devices.iter().find(|(_, s)| s.as_deref() == Some(serial)) {
        return Ok(uri.clone());
    }
    let list: Vec<String> = devices
        .iter()
        .map(|(u, s)| format!("{u} = {}", s.as_deref().unwrap_or("?")))
        .collect();
    Err(if devices.is_empty() {
        format!("no camera with serial '{serial}': no OpenNI2 device is connected")
    } else {
        format!(
            "no camera with serial '{serial}' among the {} connected ({})",
            devices.len(),
            list.join(", ")
        )
    })
}

/// A synchronised depth + colour pair of OpenNI2 frames (released when dropped).
#[derive(Debug)]
pub struct FramePair {
    pub depth: OniFrame,
    /// None when the device has no colour sensor.
    pub color: Option<OniFrame>,
}

fn check_size(w: u32, h: u32) -> Result<(), CameraError> {
    if w as usize > MAX_WIDTH || h as usize > MAX_HEIGHT || (w as usize * h as usize) > MAX_PIXELS {
        return Err(CameraError::TooLarge {
            w,
            h,
            max_w: MAX_WIDTH,
            max_h: MAX_HEIGHT,
        });
    }
    Ok(())
}

/// Pinhole intrinsics from the stream's field of view: fx = w / (2 tan(hfov / 2)), likewise
/// fy, principal point at the image centre (OpenNI2's own depth-to-world convention). Drivers
/// without FOV properties (`Dummy`) get the nominal PrimeSense values.
fn intrinsics_from_fov(s: &Stream, w: u32, h: u32) -> Intrinsics {
    match (s.horizontal_fov(), s.vertical_fov()) {
        (Ok(hf), Ok(vf)) if hf > 0.01 && hf < 3.1 && vf > 0.01 && vf < 3.1 => Intrinsics {
            fx: w as f32 / (2.0 * (hf / 2.0).tan()),
            fy: h as f32 / (2.0 * (vf / 2.0).tan()),
            cx: w as f32 / 2.0,
            cy: h as f32 / 2.0,
        },
        (hf, vf) => {
            tracing::info!(hfov = ?hf.ok(), vfov = ?vf.ok(),
                "no usable field of view from the driver: nominal PrimeSense intrinsics");
            Intrinsics::nominal(w, h)
        }
    }
}

fn copy_rows_u16(f: &OniFrame, dst: &mut [u16]) -> Result<(), CameraError> {
    let (w, h) = (f.width() as usize, f.height() as usize);
    if f.stride() == w * 2 || f.stride() == 0 {
        if let Some(src) = f.data_u16().filter(|s| s.len() >= w * h) {
            dst.copy_from_slice(&src[..w * h]);
            return Ok(());
        }
    }
    for y in 0..h {
        let row = f.row_bytes(y as u32).ok_or_else(|| CameraError::Open {
            uri: String::new(),
            reason: format!("depth frame {} is shorter than {w}x{h}", f.index()),
        })?;
        let out = &mut dst[y * w..(y + 1) * w];
        for (o, px) in out.iter_mut().zip(row.chunks_exact(2)) {
            *o = u16::from_ne_bytes([px[0], px[1]]);
        }
    }
    Ok(())
}

/// Copy a 1 mm depth frame's pixels (honouring its stride) into `dst` (width × height).
pub(crate) fn copy_frame_depth(f: &OniFrame, dst: &mut [u16]) -> Result<(), CameraError> {
    copy_rows_u16(f, dst)
}

/// Copy an RGB888 frame's pixels (honouring its stride) into `dst` (width × height × 3).
pub(crate) fn copy_frame_color(f: &OniFrame, dst: &mut [u8]) {
    copy_rows(f, 3, dst)
}

fn copy_rows(f: &OniFrame, bpp: usize, dst: &mut [u8]) {
    let (w, h) = (f.width() as usize, f.height() as usize);
    let row_len = w * bpp;
    if f.stride() == row_len || f.stride() == 0 {
        let src = f.data();
        let n = dst.len().min(src.len());
        dst[..n].copy_from_slice(&src[..n]);
        return;
    }
    for y in 0..h {
        if let Some(row) = f.row_bytes(y as u32) {
            dst[y * row_len..(y + 1) * row_len].copy_from_slice(row);
        }
    }
}

impl Camera for OpenNiCamera {
    fn state(&self) -> &CameraState {
        &self.state
    }

    fn grab(&mut self, dst: &mut RawFrame, timeout: Duration) -> Result<(), CameraError> {
        let deadline = Instant::now() + timeout;
        loop {
            let pair = self.grab_pair(deadline.saturating_duration_since(Instant::now()))?;
            match self.copy_into(pair, dst) {
                Ok(()) => return Ok(()),
                Err(e) => {
                    self.state.counts.corrupt += 1;
                    tracing::warn!(
                        corrupt = self.state.counts.corrupt,
                        "corrupt frame skipped: {e}"
                    );
                }
            }
        }
    }
}

impl OpenNiCamera {
    fn timeout_error(&mut self, timeout: Duration) -> CameraError {
        if self.check_disconnect() {
            self.disconnected_error()
        } else if self.is_file && !self.looping {
            CameraError::EndOfStream
        } else {
            CameraError::Timeout(timeout)
        }
    }
}

impl Drop for OpenNiCamera {
    fn drop(&mut self) {
        // Stop both streams at once so their driver-thread grace periods overlap.
        self.depth_queue.clear();
        self.color_queue.clear();
        self.depth.stop();
        if let Some(c) = &mut self.color {
            c.stop();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn devs(list: &[(&str, Option<&str>)]) -> Vec<(String, Option<String>)> {
        list.iter()
            .map(|(u, s)| (u.to_string(), s.map(str::to_string)))
            .collect()
    }

    /// After a replug the camera has another USB URI: the serial finds it there.
    #[test]
    fn the_serial_finds_the_camera_at_its_new_uri() {
        // (connected devices, where the serial is): before the replug and after it
        let replug = [
            (
                [
                    ("1d27/0601@2/5", Some("1207240044")),
                    ("1d27/0601@2/6", Some("99")),
                ],
                "1d27/0601@2/5",
            ),
            (
                [
                    ("1d27/0601@2/6", Some("99")),
                    ("1d27/0601@3/9", Some("1207240044")),
                ],
                "1d27/0601@3/9",
            ),
        ];
        for (connected, at) in replug {
            assert_eq!(pick_by_serial("1207240044", &devs(&connected)).unwrap(), at);
        }
        let e = pick_by_serial(
            "1207240044",
            &devs(&[("1d27/0601@2/6", Some("99")), ("x", None)]),
        )
        .unwrap_err();
        assert!(
            e.contains("1207240044") && e.contains("1d27/0601@2/6 = 99") && e.contains("x = ?"),
            "{e}"
        );
        let e = pick_by_serial("1", &[]).unwrap_err();
        assert!(e.contains("no OpenNI2 device is connected"), "{e}");
    }
}
