//! Safe layer over `openni2-sys` (OpenNI2's C API).
//!
//! Every type owns its OpenNI2 handle and releases it on drop, and every type that depends on
//! OpenNI2 being initialised holds an `Arc<Context>`, so `oniShutdown` can never run before
//! the last device, stream, frame or recorder is gone:
//!
//! ```text
//! Context  <- Device <- Stream <- Frame
//!          <- Recorder           (a stream attached to a recorder is detached by OpenNI2
//!          <- DeviceWatch         when either is destroyed)
//! ```
//!
//! Drivers may keep their frame threads running for a while after `oniStreamStop` (OpenNI2's
//! `Dummy` driver never joins them: it only clears a flag, and its thread wakes up to 33 ms
//! later and touches the stream again). Destroying a stream or shutting OpenNI2 down in that
//! window crashes the process. This layer makes that impossible for callers: a stream remembers
//! when it was stopped and its drop waits until [`DRIVER_THREAD_GRACE`] has passed before
//! `oniStreamDestroy`; every stop is also recorded in the process-wide state, and the context
//! waits for the same grace after the last stop before `oniShutdown`.
//!
//! See `docs/openni.md` for what was checked against which driver.

use openni2_sys as sys;
use std::cell::Cell;
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::marker::PhantomData;
use std::path::Path;
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::time::{Duration, Instant};

/// How long a stream must have been stopped before it is destroyed or OpenNI2 is shut down.
/// The `Dummy` driver's threads sleep 33 ms between frames; 50 ms was enough in practice.
pub const DRIVER_THREAD_GRACE: Duration = Duration::from_millis(100);

/// An OpenNI2 call that failed: the call, its status and OpenNI2's extended error text.
#[derive(Debug, Clone, thiserror::Error)]
#[error("{call} failed: {} (status {status}){}", status_name(*status), if message.is_empty() { String::new() } else { format!(": {message}") })]
pub struct OniError {
    /// The OpenNI2 function (or operation of this layer) that failed.
    pub call: &'static str,
    /// The `OniStatus` value (see [`status`]).
    pub status: i32,
    /// `oniGetExtendedError()` right after the call, or this layer's explanation.
    pub message: String,
}

/// `OniStatus` values.
pub mod status {
    use super::sys;
    pub const OK: i32 = sys::OniStatus_ONI_STATUS_OK as i32;
    pub const ERROR: i32 = sys::OniStatus_ONI_STATUS_ERROR as i32;
    pub const NOT_IMPLEMENTED: i32 = sys::OniStatus_ONI_STATUS_NOT_IMPLEMENTED as i32;
    pub const NOT_SUPPORTED: i32 = sys::OniStatus_ONI_STATUS_NOT_SUPPORTED as i32;
    pub const BAD_PARAMETER: i32 = sys::OniStatus_ONI_STATUS_BAD_PARAMETER as i32;
    pub const OUT_OF_FLOW: i32 = sys::OniStatus_ONI_STATUS_OUT_OF_FLOW as i32;
    pub const NO_DEVICE: i32 = sys::OniStatus_ONI_STATUS_NO_DEVICE as i32;
    pub const TIME_OUT: i32 = sys::OniStatus_ONI_STATUS_TIME_OUT as i32;
}

fn status_name(s: i32) -> &'static str {
    match s {
        status::OK => "OK",
        status::ERROR => "error",
        status::NOT_IMPLEMENTED => "not implemented",
        status::NOT_SUPPORTED => "not supported",
        status::BAD_PARAMETER => "bad parameter",
        status::OUT_OF_FLOW => "out of flow",
        status::NO_DEVICE => "no device",
        status::TIME_OUT => "timeout",
        _ => "unknown status",
    }
}

impl OniError {
    /// The error for `call` having returned `status`, with OpenNI2's extended error text.
    fn last(call: &'static str, status: sys::OniStatus) -> Self {
        OniError {
            call,
            status: status as i32,
            message: extended_error(),
        }
    }

    /// An error detected by this layer (not reported by OpenNI2).
    fn own(call: &'static str, status: i32, message: impl Into<String>) -> Self {
        OniError {
            call,
            status,
            message: message.into(),
        }
    }

    /// The call timed out (`ONI_STATUS_TIME_OUT`).
    pub fn is_timeout(&self) -> bool {
        self.status == status::TIME_OUT
    }

    /// The driver does not support the operation (not supported / not implemented).
    pub fn is_unsupported(&self) -> bool {
        self.status == status::NOT_SUPPORTED || self.status == status::NOT_IMPLEMENTED
    }
}

fn extended_error() -> String {
    // SAFETY: oniGetExtendedError returns a pointer to a NUL-terminated string owned by OpenNI2
    // (or null); we copy it out immediately.
    unsafe {
        let p = sys::oniGetExtendedError();
        if p.is_null() {
            String::new()
        } else {
            CStr::from_ptr(p).to_string_lossy().trim().to_string()
        }
    }
}

fn check(call: &'static str, st: sys::OniStatus) -> Result<(), OniError> {
    if st == sys::OniStatus_ONI_STATUS_OK {
        Ok(())
    } else {
        Err(OniError::last(call, st))
    }
}

fn cstr_field(buf: &[c_char]) -> String {
    let bytes: Vec<u8> = buf
        .iter()
        .take_while(|&&c| c != 0)
        .map(|&c| c as u8)
        .collect();
    String::from_utf8_lossy(&bytes).into_owned()
}

// ---------------------------------------------------------------------------------------------
// Context

/// Process-wide OpenNI2 state, guarded by [`GLOBAL`].
struct Global {
    /// The live context, if any.
    current: Weak<Context>,
    /// Contexts created and not yet dropped (a dropping context may overlap a new one).
    live: usize,
    /// Whether `oniInitialize` succeeded and `oniShutdown` has not run since.
    initialized: bool,
    /// When the most recent stream was stopped (drivers' threads may still be running).
    last_stop: Option<Instant>,
}

static GLOBAL: Mutex<Global> = Mutex::new(Global {
    current: Weak::new(),
    live: 0,
    initialized: false,
    last_stop: None,
});

fn global() -> MutexGuard<'static, Global> {
    // A panic while holding the lock leaves the state consistent (plain fields): recover.
    GLOBAL.lock().unwrap_or_else(|e| e.into_inner())
}

fn note_stop(at: Instant) {
    let mut g = global();
    if g.last_stop.is_none_or(|t| t < at) {
        g.last_stop = Some(at);
    }
}

fn sleep_until(t: Instant) {
    let now = Instant::now();
    if t > now {
        std::thread::sleep(t - now);
    }
}

/// OpenNI2, initialised (`oniInitialize(2002)`) once per process while any user exists.
///
/// Obtain it with [`Context::get`]; every device, stream, frame and recorder holds a clone of
/// the `Arc`, and `oniShutdown` runs when the last one is dropped (after the driver-thread
/// grace period following the last stream stop). A later `get` initialises OpenNI2 again.
pub struct Context {
    _private: (),
}

impl std::fmt::Debug for Context {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("openni::Context")
    }
}

impl Context {
    /// The process's OpenNI2 context, initialising OpenNI2 if nobody uses it yet.
    pub fn get() -> Result<Arc<Context>, OniError> {
        let mut g = global();
        if let Some(c) = g.current.upgrade() {
            return Ok(c);
        }
        if !g.initialized {
            // SAFETY: plain FFI call; serialised with oniShutdown by the GLOBAL lock.
            let st = unsafe { sys::oniInitialize(sys::ONI_API_VERSION) };
            if st != sys::OniStatus_ONI_STATUS_OK {
                let e = OniError::last("oniInitialize", st);
                // OpenNI2 counts initialisations, also failed ones: balance it.
                // SAFETY: as above.
                unsafe { sys::oniShutdown() };
                return Err(e);
            }
            g.initialized = true;
            tracing::debug!(version = %version_string(), "OpenNI2 initialised");
        }
        let c = Arc::new(Context { _private: () });
        g.current = Arc::downgrade(&c);
        g.live += 1;
        Ok(c)
    }

    /// The OpenNI2 library version (major, minor, maintenance, build).
    pub fn version(&self) -> (i32, i32, i32, i32) {
        // SAFETY: plain FFI call returning a struct by value; OpenNI2 is initialised.
        let v = unsafe { sys::oniGetVersion() };
        (v.major, v.minor, v.maintenance, v.build)
    }

    /// The devices OpenNI2's drivers currently know (`oniGetDeviceList`). Note that the
    /// `Dummy` test device is not listed; it opens by URI.
    pub fn devices(self: &Arc<Self>) -> Result<Vec<DeviceInfo>, OniError> {
        let mut list: *mut sys::OniDeviceInfo = std::ptr::null_mut();
        let mut n: c_int = 0;
        // SAFETY: out-pointers to locals; OpenNI2 allocates the array, released below.
        check("oniGetDeviceList", unsafe {
            sys::oniGetDeviceList(&mut list, &mut n)
        })?;
        let mut out = Vec::with_capacity(n.max(0) as usize);
        if !list.is_null() {
            for i in 0..n.max(0) as usize {
                // SAFETY: OpenNI2 returned an array of `n` device infos at `list`.
                let info = unsafe { &*list.add(i) };
                out.push(DeviceInfo::from_raw(info));
            }
            // SAFETY: `list` came from oniGetDeviceList and is released exactly once.
            unsafe { sys::oniReleaseDeviceList(list) };
        }
        Ok(out)
    }

    /// Open a device: `None` (or `Some("")`) opens the first device, otherwise an OpenNI2 URI
    /// (`Dummy`, a USB URI) or the path of an `.oni` file (played by OpenNI2's file driver).
    pub fn open_device(self: &Arc<Self>, uri: Option<&str>) -> Result<Device, OniError> {
        Device::open(self, uri)
    }

    /// Watch device connect / disconnect / state events (`oniRegisterDeviceCallbacks`).
    pub fn watch_devices(self: &Arc<Self>) -> Result<DeviceWatch, OniError> {
        DeviceWatch::new(self)
    }
}

impl Drop for Context {
    fn drop(&mut self) {
        let mut g = global();
        g.live -= 1;
        if g.live == 0 && g.initialized {
            // Drivers may still run frame threads for a moment after the last stop.
            if let Some(t) = g.last_stop {
                sleep_until(t + DRIVER_THREAD_GRACE);
            }
            // SAFETY: the last context is gone, so no device, stream, frame or recorder of
            // ours remains (they all hold an Arc<Context>); serialised by the GLOBAL lock.
            unsafe { sys::oniShutdown() };
            free_alloc_cookies();
            g.initialized = false;
            g.last_stop = None;
            tracing::debug!("OpenNI2 shut down");
        }
    }
}

fn version_string() -> String {
    // SAFETY: plain FFI call returning a struct by value.
    let v = unsafe { sys::oniGetVersion() };
    format!("{}.{}.{}.{}", v.major, v.minor, v.maintenance, v.build)
}

// ---------------------------------------------------------------------------------------------
// Device list, device events

/// What OpenNI2 says about a device.
#[derive(Debug, Clone, PartialEq, Eq, serde::Serialize)]
pub struct DeviceInfo {
    pub uri: String,
    pub name: String,
    pub vendor: String,
    pub usb_vendor_id: u16,
    pub usb_product_id: u16,
}

impl DeviceInfo {
    fn from_raw(i: &sys::OniDeviceInfo) -> Self {
        DeviceInfo {
            uri: cstr_field(&i.uri),
            name: cstr_field(&i.name),
            vendor: cstr_field(&i.vendor),
            usb_vendor_id: i.usbVendorId,
            usb_product_id: i.usbProductId,
        }
    }
}

/// A device event reported by OpenNI2's drivers.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum DeviceEvent {
    Connected(DeviceInfo),
    Disconnected(DeviceInfo),
    /// The device's state changed (`ONI_DEVICE_STATE_*`: 0 ok, 1 error, 2 not ready, 3 EOF).
    StateChanged(DeviceInfo, u32),
}

type EventSender = Mutex<std::sync::mpsc::Sender<DeviceEvent>>;

unsafe extern "C" fn on_connected(info: *const sys::OniDeviceInfo, cookie: *mut c_void) {
    // SAFETY: `cookie` is the EventSender boxed by DeviceWatch, alive until it unregisters;
    // `info` is valid for the duration of the callback.
    unsafe { send_event(cookie, info, DeviceEvent::Connected) }
}

unsafe extern "C" fn on_disconnected(info: *const sys::OniDeviceInfo, cookie: *mut c_void) {
    // SAFETY: as in on_connected.
    unsafe { send_event(cookie, info, DeviceEvent::Disconnected) }
}

unsafe extern "C" fn on_state(
    info: *const sys::OniDeviceInfo,
    state: sys::OniDeviceState,
    cookie: *mut c_void,
) {
    // SAFETY: as in on_connected.
    unsafe { send_event(cookie, info, |i| DeviceEvent::StateChanged(i, state)) }
}

/// # Safety
/// `cookie` must point to a live `EventSender`, `info` to a valid `OniDeviceInfo` or be null.
unsafe fn send_event(
    cookie: *mut c_void,
    info: *const sys::OniDeviceInfo,
    make: impl FnOnce(DeviceInfo) -> DeviceEvent,
) {
    if cookie.is_null() || info.is_null() {
        return;
    }
    // SAFETY: guaranteed by the caller.
    let (tx, info) = unsafe { (&*(cookie as *const EventSender), &*info) };
    let ev = make(DeviceInfo::from_raw(info));
    if let Ok(tx) = tx.lock() {
        let _ = tx.send(ev);
    }
}

/// Receives device connect / disconnect / state-change events until dropped.
pub struct DeviceWatch {
    handle: sys::OniCallbackHandle,
    rx: std::sync::mpsc::Receiver<DeviceEvent>,
    cookie: *mut EventSender,
    _ctx: Arc<Context>,
}

// SAFETY: the callback handle is only passed back to oniUnregisterDeviceCallbacks (in drop),
// the cookie is a heap EventSender (Mutex<Sender>, Send + Sync) freed after unregistering.
unsafe impl Send for DeviceWatch {}

impl DeviceWatch {
    fn new(ctx: &Arc<Context>) -> Result<Self, OniError> {
        let (tx, rx) = std::sync::mpsc::channel();
        let cookie: *mut EventSender = Box::into_raw(Box::new(Mutex::new(tx)));
        let mut cbs = sys::OniDeviceCallbacks {
            deviceConnected: Some(on_connected),
            deviceDisconnected: Some(on_disconnected),
            deviceStateChanged: Some(on_state),
        };
        let mut handle: sys::OniCallbackHandle = std::ptr::null_mut();
        // SAFETY: callbacks are `extern "C"` functions matching OpenNI2's types; the cookie
        // stays valid until oniUnregisterDeviceCallbacks in drop.
        let st = unsafe { sys::oniRegisterDeviceCallbacks(&mut cbs, cookie.cast(), &mut handle) };
        if st != sys::OniStatus_ONI_STATUS_OK {
            // SAFETY: registration failed, OpenNI2 holds no reference to the cookie.
            drop(unsafe { Box::from_raw(cookie) });
            return Err(OniError::last("oniRegisterDeviceCallbacks", st));
        }
        Ok(DeviceWatch {
            handle,
            rx,
            cookie,
            _ctx: ctx.clone(),
        })
    }

    /// The next event, if one is queued.
    pub fn try_next(&self) -> Option<DeviceEvent> {
        self.rx.try_recv().ok()
    }

    /// Wait up to `timeout` for the next event.
    pub fn next_timeout(&self, timeout: Duration) -> Option<DeviceEvent> {
        self.rx.recv_timeout(timeout).ok()
    }
}

impl Drop for DeviceWatch {
    fn drop(&mut self) {
        // SAFETY: the handle came from oniRegisterDeviceCallbacks; after unregistering,
        // OpenNI2 no longer calls back with the cookie, so it can be freed.
        unsafe {
            sys::oniUnregisterDeviceCallbacks(self.handle);
            drop(Box::from_raw(self.cookie));
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Device

/// Sensor kinds.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum SensorType {
    Depth,
    Color,
    Ir,
}

impl SensorType {
    fn raw(self) -> sys::OniSensorType {
        match self {
            SensorType::Depth => sys::OniSensorType_ONI_SENSOR_DEPTH,
            SensorType::Color => sys::OniSensorType_ONI_SENSOR_COLOR,
            SensorType::Ir => sys::OniSensorType_ONI_SENSOR_IR,
        }
    }

    fn from_raw(t: sys::OniSensorType) -> Option<Self> {
        match t {
            sys::OniSensorType_ONI_SENSOR_DEPTH => Some(SensorType::Depth),
            sys::OniSensorType_ONI_SENSOR_COLOR => Some(SensorType::Color),
            sys::OniSensorType_ONI_SENSOR_IR => Some(SensorType::Ir),
            _ => None,
        }
    }
}

/// Pixel formats this layer knows by name (others are kept as `Other(raw)`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum PixelFormat {
    Depth1Mm,
    Depth100Um,
    Shift9_2,
    Shift9_3,
    Rgb888,
    Yuv422,
    Gray8,
    Gray16,
    Jpeg,
    Yuyv,
    Other(u32),
}

impl PixelFormat {
    fn from_raw(f: sys::OniPixelFormat) -> Self {
        match f {
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_1_MM => PixelFormat::Depth1Mm,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_100_UM => PixelFormat::Depth100Um,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_2 => PixelFormat::Shift9_2,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_3 => PixelFormat::Shift9_3,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_RGB888 => PixelFormat::Rgb888,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUV422 => PixelFormat::Yuv422,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY8 => PixelFormat::Gray8,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY16 => PixelFormat::Gray16,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_JPEG => PixelFormat::Jpeg,
            sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUYV => PixelFormat::Yuyv,
            other => PixelFormat::Other(other),
        }
    }

    fn raw(self) -> sys::OniPixelFormat {
        match self {
            PixelFormat::Depth1Mm => sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_1_MM,
            PixelFormat::Depth100Um => sys::OniPixelFormat_ONI_PIXEL_FORMAT_DEPTH_100_UM,
            PixelFormat::Shift9_2 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_2,
            PixelFormat::Shift9_3 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_SHIFT_9_3,
            PixelFormat::Rgb888 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_RGB888,
            PixelFormat::Yuv422 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUV422,
            PixelFormat::Gray8 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY8,
            PixelFormat::Gray16 => sys::OniPixelFormat_ONI_PIXEL_FORMAT_GRAY16,
            PixelFormat::Jpeg => sys::OniPixelFormat_ONI_PIXEL_FORMAT_JPEG,
            PixelFormat::Yuyv => sys::OniPixelFormat_ONI_PIXEL_FORMAT_YUYV,
            PixelFormat::Other(r) => r,
        }
    }

    /// Bytes per pixel for fixed-size formats.
    pub fn bytes_per_pixel(self) -> Option<usize> {
        match self {
            PixelFormat::Depth1Mm
            | PixelFormat::Depth100Um
            | PixelFormat::Shift9_2
            | PixelFormat::Shift9_3
            | PixelFormat::Gray16 => Some(2),
            PixelFormat::Rgb888 => Some(3),
            PixelFormat::Gray8 => Some(1),
            PixelFormat::Yuv422 | PixelFormat::Yuyv => Some(2),
            PixelFormat::Jpeg | PixelFormat::Other(_) => None,
        }
    }
}

/// A video mode: pixel format, resolution, frame rate.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub struct VideoMode {
    pub format: PixelFormat,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
}

impl VideoMode {
    fn from_raw(m: &sys::OniVideoMode) -> Self {
        VideoMode {
            format: PixelFormat::from_raw(m.pixelFormat),
            width: m.resolutionX.max(0) as u32,
            height: m.resolutionY.max(0) as u32,
            fps: m.fps.max(0) as u32,
        }
    }

    fn raw(&self) -> sys::OniVideoMode {
        sys::OniVideoMode {
            pixelFormat: self.format.raw(),
            resolutionX: self.width as c_int,
            resolutionY: self.height as c_int,
            fps: self.fps as c_int,
        }
    }

    /// The mode among `modes` closest to `want`: the same pixel format first (required when
    /// any mode has it), then the smallest resolution difference, then the closest frame rate.
    pub fn closest(modes: &[VideoMode], want: &VideoMode) -> Option<VideoMode> {
        let same_format: Vec<&VideoMode> =
            modes.iter().filter(|m| m.format == want.format).collect();
        let pool: Vec<&VideoMode> = if same_format.is_empty() {
            modes.iter().collect()
        } else {
            same_format
        };
        pool.into_iter()
            .min_by_key(|m| {
                let dres = (m.width as i64 - want.width as i64).abs()
                    + (m.height as i64 - want.height as i64).abs();
                let dfps = (m.fps as i64 - want.fps as i64).abs();
                (dres, dfps)
            })
            .copied()
    }
}

impl std::fmt::Display for VideoMode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{}x{}@{} {:?}",
            self.width, self.height, self.fps, self.format
        )
    }
}

/// Owns an open `OniDeviceHandle`; closes it when the last device/stream user is gone.
struct DeviceHandle {
    handle: sys::OniDeviceHandle,
    _ctx: Arc<Context>,
}

// SAFETY: the handle is an opaque pointer to an object inside OpenNI2, whose C API may be
// called from any thread. `DeviceHandle` itself offers nothing but the pointer; all calls go
// through `Device`/`Stream`, which are `Send` but not `Sync` (one thread at a time).
unsafe impl Send for DeviceHandle {}
// SAFETY: shared references to a DeviceHandle only read the pointer value (see above).
unsafe impl Sync for DeviceHandle {}

impl Drop for DeviceHandle {
    fn drop(&mut self) {
        // SAFETY: opened by oniDeviceOpen and closed exactly once; all streams of this device
        // hold an Arc<DeviceHandle> and are destroyed before this runs.
        let st = unsafe { sys::oniDeviceClose(self.handle) };
        if st != sys::OniStatus_ONI_STATUS_OK {
            tracing::warn!(error = %OniError::last("oniDeviceClose", st), "closing device");
        }
    }
}

/// An open OpenNI2 device.
pub struct Device {
    dev: Arc<DeviceHandle>,
    info: DeviceInfo,
    _not_sync: PhantomData<Cell<()>>,
}

impl std::fmt::Debug for Device {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Device").field("info", &self.info).finish()
    }
}

impl Device {
    /// Open a device (see [`Context::open_device`]).
    pub fn open(ctx: &Arc<Context>, uri: Option<&str>) -> Result<Device, OniError> {
        let uri = uri.filter(|u| !u.is_empty());
        let c_uri = match uri {
            Some(u) => Some(CString::new(u).map_err(|_| {
                OniError::own(
                    "oniDeviceOpen",
                    status::BAD_PARAMETER,
                    "URI contains a NUL byte",
                )
            })?),
            None => None,
        };
        if let Some(u) = uri {
            let p = Path::new(u);
            if u.ends_with(".oni") && !p.is_file() {
                return Err(OniError::own(
                    "oniDeviceOpen",
                    status::NO_DEVICE,
                    format!("recording file '{u}' does not exist"),
                ));
            }
        }
        let mut handle: sys::OniDeviceHandle = std::ptr::null_mut();
        let uri_ptr = c_uri.as_ref().map_or(std::ptr::null(), |c| c.as_ptr());
        // SAFETY: `uri_ptr` is null (ANY_DEVICE) or a NUL-terminated string alive for the call;
        // `handle` is an out-pointer to a local.
        let st = unsafe { sys::oniDeviceOpen(uri_ptr, &mut handle) };
        if st != sys::OniStatus_ONI_STATUS_OK {
            let mut e = OniError::last("oniDeviceOpen", st);
            if e.message.is_empty() {
                let what = uri.map_or("the first device".to_string(), |u| format!("'{u}'"));
                e.message = format!("cannot open {what}");
            }
            if !handle.is_null() {
                // OpenNI2 allocates the handle before the driver's open can fail.
                // SAFETY: the handle came from oniDeviceOpen; close it once.
                unsafe { sys::oniDeviceClose(handle) };
            }
            return Err(e);
        }
        let dev = Arc::new(DeviceHandle {
            handle,
            _ctx: ctx.clone(),
        });
        let mut raw = sys::OniDeviceInfo::default();
        // SAFETY: valid open handle; `raw` is an out-pointer to a local.
        check("oniDeviceGetInfo", unsafe {
            sys::oniDeviceGetInfo(handle, &mut raw)
        })?;
        let info = DeviceInfo::from_raw(&raw);
        tracing::debug!(uri = %info.uri, name = %info.name, vendor = %info.vendor, "device opened");
        Ok(Device {
            dev,
            info,
            _not_sync: PhantomData,
        })
    }

    fn h(&self) -> sys::OniDeviceHandle {
        self.dev.handle
    }

    /// What OpenNI2 says about this device.
    pub fn info(&self) -> &DeviceInfo {
        &self.info
    }

    /// Whether the device has this sensor.
    pub fn has_sensor(&self, sensor: SensorType) -> bool {
        // SAFETY: valid open handle; the returned pointer is only compared with null.
        !unsafe { sys::oniDeviceGetSensorInfo(self.h(), sensor.raw()) }.is_null()
    }

    /// The video modes the device offers for a sensor (empty if it has no such sensor).
    pub fn video_modes(&self, sensor: SensorType) -> Vec<VideoMode> {
        // SAFETY: valid open handle; the sensor info belongs to the device and stays valid
        // while it is open; we copy the modes out.
        unsafe { modes_of(sys::oniDeviceGetSensorInfo(self.h(), sensor.raw())) }
    }

    /// Create a stream of this sensor (not started).
    pub fn create_stream(&self, sensor: SensorType) -> Result<Stream, OniError> {
        Stream::create(self, sensor)
    }

    /// Whether the device supports depth-to-colour registration.
    pub fn supports_registration(&self) -> bool {
        // SAFETY: valid open handle.
        unsafe {
            sys::oniDeviceIsImageRegistrationModeSupported(
                self.h(),
                sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR,
            ) != 0
        }
    }

    /// Turn depth-to-colour registration on or off (`ONI_DEVICE_PROPERTY_IMAGE_REGISTRATION`).
    pub fn set_registration(&self, on: bool) -> Result<(), OniError> {
        let mode: sys::OniImageRegistrationMode = if on {
            sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR
        } else {
            sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_OFF
        };
        self.set_property(sys::ONI_DEVICE_PROPERTY_IMAGE_REGISTRATION as i32, &mode)
    }

    /// The current registration mode, if the driver reports it.
    pub fn registration(&self) -> Option<bool> {
        self.get_property::<sys::OniImageRegistrationMode>(
            sys::ONI_DEVICE_PROPERTY_IMAGE_REGISTRATION as i32,
        )
        .ok()
        .map(|m| m == sys::OniImageRegistrationMode_ONI_IMAGE_REGISTRATION_DEPTH_TO_COLOR)
    }

    /// Hardware/driver depth-colour frame sync (`oniDeviceEnableDepthColorSync`).
    pub fn enable_depth_color_sync(&self) -> Result<(), OniError> {
        // SAFETY: valid open handle.
        check("oniDeviceEnableDepthColorSync", unsafe {
            sys::oniDeviceEnableDepthColorSync(self.h())
        })
    }

    /// Whether depth-colour sync is on.
    pub fn depth_color_sync(&self) -> bool {
        // SAFETY: valid open handle.
        unsafe { sys::oniDeviceGetDepthColorSyncEnabled(self.h()) != 0 }
    }

    /// Whether this device is a file played by OpenNI2's file driver (it has the playback
    /// speed property).
    pub fn is_file(&self) -> bool {
        self.is_property_supported(sys::ONI_DEVICE_PROPERTY_PLAYBACK_SPEED as i32)
    }

    /// File playback speed: 1.0 real time, 0.0 as fast as possible (the reader's pace),
    /// -1.0 manual.
    pub fn set_playback_speed(&self, speed: f32) -> Result<(), OniError> {
        self.set_property(sys::ONI_DEVICE_PROPERTY_PLAYBACK_SPEED as i32, &speed)
    }

    /// File playback: start again at the end.
    pub fn set_playback_repeat(&self, on: bool) -> Result<(), OniError> {
        let v: sys::OniBool = on as sys::OniBool;
        self.set_property(sys::ONI_DEVICE_PROPERTY_PLAYBACK_REPEAT_ENABLED as i32, &v)
    }

    /// The device's serial number, if it reports one.
    pub fn serial_number(&self) -> Option<String> {
        let mut buf = [0 as c_char; 256];
        let mut size = buf.len() as c_int;
        // SAFETY: valid handle; `buf` has `size` bytes.
        let st = unsafe {
            sys::oniDeviceGetProperty(
                self.h(),
                sys::ONI_DEVICE_PROPERTY_SERIAL_NUMBER as i32,
                buf.as_mut_ptr().cast(),
                &mut size,
            )
        };
        (st == sys::OniStatus_ONI_STATUS_OK).then(|| cstr_field(&buf))
    }

    /// Whether the driver supports a device property.
    pub fn is_property_supported(&self, id: i32) -> bool {
        // SAFETY: valid open handle.
        unsafe { sys::oniDeviceIsPropertySupported(self.h(), id) != 0 }
    }

    /// Set a plain-data device property.
    pub fn set_property<T: Copy>(&self, id: i32, value: &T) -> Result<(), OniError> {
        // SAFETY: `value` points to size_of::<T>() readable bytes for the call.
        check("oniDeviceSetProperty", unsafe {
            sys::oniDeviceSetProperty(
                self.h(),
                id,
                (value as *const T).cast(),
                std::mem::size_of::<T>() as c_int,
            )
        })
    }

    /// Get a plain-data device property. `T` must be valid for any bit pattern the driver
    /// writes (integers, floats, `#[repr(C)]` structs of them).
    pub fn get_property<T: Copy + Default>(&self, id: i32) -> Result<T, OniError> {
        let mut v = T::default();
        let mut size = std::mem::size_of::<T>() as c_int;
        // SAFETY: `v` has `size` writable bytes; OpenNI2 writes at most `size` bytes.
        check("oniDeviceGetProperty", unsafe {
            sys::oniDeviceGetProperty(self.h(), id, (&mut v as *mut T).cast(), &mut size)
        })?;
        Ok(v)
    }
}

/// # Safety
/// `info` must be null or point to a valid `OniSensorInfo`.
unsafe fn modes_of(info: *const sys::OniSensorInfo) -> Vec<VideoMode> {
    if info.is_null() {
        return Vec::new();
    }
    // SAFETY: guaranteed by the caller.
    let info = unsafe { &*info };
    if info.pSupportedVideoModes.is_null() || info.numSupportedVideoModes <= 0 {
        return Vec::new();
    }
    // SAFETY: OpenNI2 gives `numSupportedVideoModes` modes at `pSupportedVideoModes`.
    let modes = unsafe {
        std::slice::from_raw_parts(
            info.pSupportedVideoModes,
            info.numSupportedVideoModes as usize,
        )
    };
    modes.iter().map(VideoMode::from_raw).collect()
}

// ---------------------------------------------------------------------------------------------
// Stream

/// A frame-buffer allocator for [`Stream::set_frame_buffers_allocator`]: OpenNI2 asks it for
/// the buffer of each new frame and gives the buffer back when the frame is released.
///
/// Both methods run on OpenNI2/driver threads.
pub trait FrameAllocator: Send + Sync + 'static {
    /// A buffer of at least `size` bytes, 16-byte aligned, or null if none is available (the
    /// driver then drops that frame).
    fn allocate(&self, size: usize) -> *mut u8;
    /// OpenNI2 no longer uses `ptr`, a pointer this allocator returned.
    fn free(&self, ptr: *mut u8);
}

type AllocCookie = Arc<dyn FrameAllocator>;

unsafe extern "C" fn alloc_trampoline(size: c_int, cookie: *mut c_void) -> *mut c_void {
    if cookie.is_null() || size < 0 {
        return std::ptr::null_mut();
    }
    // SAFETY: `cookie` is a Box<AllocCookie> kept alive by the context until shutdown.
    let a = unsafe { &*(cookie as *const AllocCookie) };
    // A panic must not unwind into C.
    std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| a.allocate(size as usize)))
        .unwrap_or(std::ptr::null_mut())
        .cast()
}

unsafe extern "C" fn free_trampoline(data: *mut c_void, cookie: *mut c_void) {
    if cookie.is_null() || data.is_null() {
        return;
    }
    // SAFETY: as in alloc_trampoline.
    let a = unsafe { &*(cookie as *const AllocCookie) };
    let _ = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| a.free(data.cast())));
}

/// Allocator cookies handed to OpenNI2. OpenNI2 may free frame buffers after the stream is
/// destroyed (frames still referenced, frame pools), so cookies live until `oniShutdown`.
static ALLOC_COOKIES: Mutex<Vec<usize>> = Mutex::new(Vec::new());

/// Owns an `OniStreamHandle`.
struct StreamHandle {
    handle: sys::OniStreamHandle,
    /// When the stream was last stopped (None: never started or running).
    stopped_at: Mutex<Option<Instant>>,
    started: std::sync::atomic::AtomicBool,
    /// When the stream was last started, and whether a frame was read since.
    started_at: Mutex<Option<Instant>>,
    delivered: std::sync::atomic::AtomicBool,
    _dev: Arc<DeviceHandle>,
}

// SAFETY: as for DeviceHandle: an opaque OpenNI2 pointer; shared references only read it
// (frames keep the stream alive) and all calls go through the !Sync `Stream`.
unsafe impl Send for StreamHandle {}
// SAFETY: see above; the mutable fields are a Mutex and an atomic.
unsafe impl Sync for StreamHandle {}

impl StreamHandle {
    fn stop(&self) {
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
    s: Arc<StreamHandle>,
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

impl Stream {
    fn create(dev: &Device, sensor: SensorType) -> Result<Stream, OniError> {
        if !dev.has_sensor(sensor) {
            return Err(OniError::own(
                "oniDeviceCreateStream",
                status::NOT_SUPPORTED,
                format!("device '{}' has no {sensor:?} sensor", dev.info.uri),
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

    fn h(&self) -> sys::OniStreamHandle {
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
        let m: sys::OniVideoMode = self.get_property(sys::ONI_STREAM_PROPERTY_VIDEO_MODE as i32)?;
        Ok(VideoMode::from_raw(&m))
    }

    /// Set the video mode (while stopped, for most drivers).
    pub fn set_video_mode(&mut self, mode: &VideoMode) -> Result<(), OniError> {
        let raw = mode.raw();
        self.set_property(sys::ONI_STREAM_PROPERTY_VIDEO_MODE as i32, &raw)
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

    /// Wait up to `timeout` for a new frame and read it. A timeout is an error with
    /// `is_timeout()`.
    pub fn read_frame(&mut self, timeout: Duration) -> Result<Frame, OniError> {
        wait_for_any(&[&*self], timeout)?;
        self.read_ready_frame()
    }

    /// Read the frame [`wait_for_any`] said is ready (blocks if none is).
    pub fn read_ready_frame(&mut self) -> Result<Frame, OniError> {
        if !self.is_started() {
            return Err(OniError::own(
                "oniStreamReadFrame",
                status::OUT_OF_FLOW,
                format!("{:?} stream is not started", self.sensor),
            ));
        }
        let mut f: *mut sys::OniFrame = std::ptr::null_mut();
        // SAFETY: valid started stream; `f` is an out-pointer; on success OpenNI2 gives us a
        // reference to the frame that Frame releases on drop.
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
        Ok(Frame {
            f,
            _stream: self.s.clone(),
        })
    }

    /// Horizontal field of view, radians.
    pub fn horizontal_fov(&self) -> Result<f32, OniError> {
        self.get_property(sys::ONI_STREAM_PROPERTY_HORIZONTAL_FOV as i32)
    }

    /// Vertical field of view, radians.
    pub fn vertical_fov(&self) -> Result<f32, OniError> {
        self.get_property(sys::ONI_STREAM_PROPERTY_VERTICAL_FOV as i32)
    }

    /// Mirroring on or off, where supported.
    pub fn set_mirroring(&mut self, on: bool) -> Result<(), OniError> {
        let v: sys::OniBool = on as sys::OniBool;
        self.set_property(sys::ONI_STREAM_PROPERTY_MIRRORING as i32, &v)
    }

    /// Whether the driver supports a stream property.
    pub fn is_property_supported(&self, id: i32) -> bool {
        // SAFETY: valid stream handle.
        unsafe { sys::oniStreamIsPropertySupported(self.h(), id) != 0 }
    }

    /// Set a plain-data stream property.
    pub fn set_property<T: Copy>(&mut self, id: i32, value: &T) -> Result<(), OniError> {
        // SAFETY: `value` points to size_of::<T>() readable bytes for the call.
        check("oniStreamSetProperty", unsafe {
            sys::oniStreamSetProperty(
                self.h(),
                id,
                (value as *const T).cast(),
                std::mem::size_of::<T>() as c_int,
            )
        })
    }

    /// Get a plain-data stream property (`T`: integers, floats or `#[repr(C)]` structs of
    /// them, valid for any bit pattern).
    pub fn get_property<T: Copy + Default>(&self, id: i32) -> Result<T, OniError> {
        let mut v = T::default();
        let mut size = std::mem::size_of::<T>() as c_int;
        // SAFETY: `v` has `size` writable bytes.
        check("oniStreamGetProperty", unsafe {
            sys::oniStreamGetProperty(self.h(), id, (&mut v as *mut T).cast(), &mut size)
        })?;
        Ok(v)
    }

    /// Let OpenNI2 take frame buffers from `allocator` instead of its own heap
    /// (`oniStreamSetFrameBuffersAllocator`). Only while the stream is stopped. Whether the
    /// driver then writes into those buffers depends on the driver: see `docs/openni.md`
    /// and [`Frame::data_ptr`] to check.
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
        // (ALLOC_COOKIES) until oniShutdown, after which OpenNI2 frees no more buffers.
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
    fn raw(&self) -> sys::OniStreamHandle {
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

// ---------------------------------------------------------------------------------------------
// Frame

/// A frame read from a stream; released (`oniFrameRelease`) on drop.
pub struct Frame {
    f: *mut sys::OniFrame,
    _stream: Arc<StreamHandle>,
}

// SAFETY: a frame is immutable after the driver delivered it; OpenNI2's frame reference
// counting is thread safe, so it may be read and released from any thread.
unsafe impl Send for Frame {}
// SAFETY: the accessors only read the frame.
unsafe impl Sync for Frame {}

impl std::fmt::Debug for Frame {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Frame")
            .field("index", &self.index())
            .field("timestamp_us", &self.timestamp_us())
            .field("width", &self.width())
            .field("height", &self.height())
            .field("format", &self.pixel_format())
            .finish()
    }
}

impl Frame {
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

impl Drop for Frame {
    fn drop(&mut self) {
        // SAFETY: releases the reference oniStreamReadFrame gave us, exactly once; the stream
        // is still alive (we hold an Arc to it).
        unsafe { sys::oniFrameRelease(self.f) };
    }
}

// ---------------------------------------------------------------------------------------------
// Recorder

/// Records streams to an `.oni` file (`oniCreateRecorder`); destroyed on drop.
pub struct Recorder {
    h: sys::OniRecorderHandle,
    started: bool,
    _streams: Vec<Arc<StreamHandle>>,
    _ctx: Arc<Context>,
}

// SAFETY: an opaque OpenNI2 handle used from one thread at a time (&mut self methods).
unsafe impl Send for Recorder {}

impl Recorder {
    /// Create a recorder writing to `path`.
    pub fn create(ctx: &Arc<Context>, path: &Path) -> Result<Recorder, OniError> {
        let c = CString::new(path.as_os_str().as_encoded_bytes()).map_err(|_| {
            OniError::own(
                "oniCreateRecorder",
                status::BAD_PARAMETER,
                "path contains NUL",
            )
        })?;
        let mut h: sys::OniRecorderHandle = std::ptr::null_mut();
        // SAFETY: NUL-terminated path alive for the call; `h` is an out-pointer.
        let st = unsafe { sys::oniCreateRecorder(c.as_ptr(), &mut h) };
        if st != sys::OniStatus_ONI_STATUS_OK || h.is_null() {
            let mut e = OniError::last("oniCreateRecorder", st);
            let why = if !e.message.is_empty() {
                std::mem::take(&mut e.message)
            } else {
                match path.parent().filter(|d| !d.as_os_str().is_empty()) {
                    Some(d) if !d.is_dir() => format!("folder '{}' does not exist", d.display()),
                    _ => "OpenNI2 gives no reason (is the folder writable?)".into(),
                }
            };
            e.message = format!("cannot record to '{}': {why}", path.display());
            return Err(e);
        }
        Ok(Recorder {
            h,
            started: false,
            _streams: Vec::new(),
            _ctx: ctx.clone(),
        })
    }

    /// Attach a stream (before `start`). `lossy` allows lossy compression (colour).
    pub fn attach(&mut self, stream: &Stream, lossy: bool) -> Result<(), OniError> {
        // SAFETY: valid recorder and stream handles.
        check("oniRecorderAttachStream", unsafe {
            sys::oniRecorderAttachStream(self.h, stream.raw(), lossy as sys::OniBool)
        })?;
        self._streams.push(stream.s.clone());
        Ok(())
    }

    pub fn start(&mut self) -> Result<(), OniError> {
        // SAFETY: valid recorder handle.
        check("oniRecorderStart", unsafe { sys::oniRecorderStart(self.h) })?;
        self.started = true;
        Ok(())
    }

    pub fn stop(&mut self) {
        if self.started {
            // SAFETY: valid recorder handle.
            unsafe { sys::oniRecorderStop(self.h) };
            self.started = false;
        }
    }
}

impl Drop for Recorder {
    /// Destroying a recorder stops the streams attached to it first. OpenNI2's
    /// `oniRecorderDestroy` detaches each stream while holding the recorder's lock and then
    /// takes the stream's, while the driver's frame thread delivering a frame holds them in
    /// the opposite order: with frames still flowing it deadlocked 2 times in 15 here (Dummy).
    /// With the streams stopped and their driver threads given [`DRIVER_THREAD_GRACE`], no
    /// frame can arrive during the detach. A caller that wants to keep streaming after a
    /// recording restarts the stream.
    fn drop(&mut self) {
        self.stop();
        let mut last_stop = None;
        for s in &self._streams {
            s.stop();
            let t = *s.stopped_at.lock().unwrap_or_else(|e| e.into_inner());
            last_stop = last_stop.max(t);
        }
        if let Some(t) = last_stop {
            sleep_until(t + DRIVER_THREAD_GRACE);
        }
        // SAFETY: created by oniCreateRecorder and destroyed once; the attached streams are
        // still alive (we hold them) and stopped; OpenNI2 detaches them here.
        unsafe { sys::oniRecorderDestroy(&mut self.h) };
    }
}

/// Free the allocator cookies after shutdown. Called with the GLOBAL lock held, right after
/// `oniShutdown` in `Context::drop`.
fn free_alloc_cookies() {
    let mut v = ALLOC_COOKIES.lock().unwrap_or_else(|e| e.into_inner());
    for p in v.drain(..) {
        // SAFETY: each pointer is a Box<AllocCookie> handed to OpenNI2, which was shut down.
        drop(unsafe { Box::from_raw(p as *mut AllocCookie) });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn m(format: PixelFormat, width: u32, height: u32, fps: u32) -> VideoMode {
        VideoMode {
            format,
            width,
            height,
            fps,
        }
    }

    #[test]
    fn closest_mode_prefers_format_then_resolution_then_fps() {
        use PixelFormat::*;
        let modes = [
            m(Depth100Um, 640, 480, 30),
            m(Depth1Mm, 320, 240, 30),
            m(Depth1Mm, 640, 480, 60),
            m(Depth1Mm, 640, 480, 25),
            m(Depth1Mm, 1280, 1024, 30),
        ];
        let want = m(Depth1Mm, 640, 480, 30);
        assert_eq!(
            VideoMode::closest(&modes, &want),
            Some(m(Depth1Mm, 640, 480, 25))
        );
        // The Dummy driver's single mode.
        let dummy = [m(Depth1Mm, 320, 240, 30)];
        assert_eq!(VideoMode::closest(&dummy, &want), Some(dummy[0]));
        // No mode in the wanted format: the closest of the others (the caller checks format).
        let yuv = [m(Yuv422, 320, 240, 30), m(Yuv422, 640, 480, 30)];
        assert_eq!(
            VideoMode::closest(&yuv, &m(Rgb888, 640, 480, 30)),
            Some(yuv[1])
        );
        assert_eq!(VideoMode::closest(&[], &want), None);
    }

    #[test]
    fn errors_name_call_status_and_text() {
        let e = OniError::own(
            "oniDeviceOpen",
            status::NO_DEVICE,
            "DeviceOpen: Couldn't open",
        );
        assert_eq!(
            e.to_string(),
            "oniDeviceOpen failed: no device (status 6): DeviceOpen: Couldn't open"
        );
        assert!(!e.is_timeout());
        assert!(OniError::own("x", status::TIME_OUT, "").is_timeout());
        assert!(OniError::own("x", status::NOT_IMPLEMENTED, "").is_unsupported());
    }

    #[test]
    fn pixel_format_round_trips_through_raw() {
        for f in [
            PixelFormat::Depth1Mm,
            PixelFormat::Depth100Um,
            PixelFormat::Rgb888,
            PixelFormat::Yuv422,
            PixelFormat::Gray16,
            PixelFormat::Other(999),
        ] {
            assert_eq!(PixelFormat::from_raw(f.raw()), f);
        }
        assert_eq!(PixelFormat::Depth1Mm.bytes_per_pixel(), Some(2));
        assert_eq!(PixelFormat::Rgb888.bytes_per_pixel(), Some(3));
        assert_eq!(PixelFormat::Jpeg.bytes_per_pixel(), None);
    }
}
