//! Safe layer over `openni2-sys` (OpenNI2's C API).
//!
//! Every type owns its OpenNI2 handle and releases it on drop, and every type that depends on
//! OpenNI2 being initialised holds an `Arc<Context>`. OpenNI2 is initialised once per process
//! and never shut down (re-initialising it after a shutdown crashed in the previous session's
//! driver threads; see [`Context`]):
//!
//! ```text
//! Context  <- Device <- Stream <- OniFrame
//!          <- Recorder           (a stream attached to a recorder is detached by OpenNI2
//!          <- DeviceWatch         when either is destroyed)
//! ```
//!
//! Drivers may keep their frame threads running for a while after `oniStreamStop` (OpenNI2's
//! `Dummy` driver never joins them: it only clears a flag, and its thread wakes up to 33 ms
//! later and touches the stream again). Destroying a stream or shutting OpenNI2 down in that
//! window crashes the process. This layer makes that impossible for callers: a stream remembers
//! when it was stopped and its drop waits until [`DRIVER_THREAD_GRACE`] has passed before
//! `oniStreamDestroy`; every stop is also recorded in the process-wide state, and a recorder
//! waits for the same grace before it is destroyed.
//!
//! See `docs/openni.md` for what was checked against which driver.

mod allocator;
mod context;
mod device;
mod frame;
mod mode;
pub mod property;
mod recorder;
mod stream;
mod watch;

pub use allocator::FrameAllocator;
pub use context::Context;
pub use device::{Device, DeviceInfo};
pub use frame::OniFrame;
pub use mode::{PixelFormat, SensorType, VideoMode};
pub use property::{Cropping, ImageRegistration, Property};
pub use recorder::Recorder;
pub use stream::{wait_for_any, Stream};
pub use watch::{DeviceEvent, DeviceWatch};

use openni2_sys as sys;
use std::ffi::{c_char, CStr};
use std::time::Duration;

/// How long a stream must have been stopped before it (or a recorder it fed) is destroyed.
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

#[cfg(test)]
mod tests {
    use super::*;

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
}
