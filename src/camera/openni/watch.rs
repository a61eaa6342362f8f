//! Device connect / disconnect / state events (`oniRegisterDeviceCallbacks`).

use super::{context::Context, device::DeviceInfo, sys, OniError};
use std::ffi::c_void;
use std::sync::{Arc, Mutex};
use std::time::Duration;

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

/// Watching devices: a method of [`Context`] defined beside what it returns.
impl Context {
    /// Watch device connect / disconnect / state events (`oniRegisterDeviceCallbacks`).
    pub fn watch_devices(self: &Arc<Self>) -> Result<DeviceWatch, OniError> {
        DeviceWatch::new(self)
    }
}

impl DeviceWatch {
    pub(super) fn new(ctx: &Arc<Context>) -> Result<Self, OniError> {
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
