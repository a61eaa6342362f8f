//! The process-wide OpenNI2 state: [`Context`] (`oniInitialize`, once per process) and the
//! record of stream stops that the driver-thread grace is measured from.

use super::{sys, OniError};
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

/// Process-wide OpenNI2 state, guarded by [`GLOBAL`].
struct Global {
    /// The context, once `oniInitialize` has succeeded. It is never dropped: OpenNI2 is
    /// initialised once per process and never shut down (see [`Context`]).
    current: Option<Arc<Context>>,
    /// When the most recent stream was stopped (drivers' threads may still be running).
    last_stop: Option<Instant>,
}

static GLOBAL: Mutex<Global> = Mutex::new(Global {
    current: None,
    last_stop: None,
});

fn global() -> MutexGuard<'static, Global> {
    // A panic while holding the lock leaves the state consistent (plain fields): recover.
    GLOBAL.lock().unwrap_or_else(|e| e.into_inner())
}

pub(super) fn note_stop(at: Instant) {
    let mut g = global();
    if g.last_stop.is_none_or(|t| t < at) {
        g.last_stop = Some(at);
    }
}

pub(super) fn sleep_until(t: Instant) {
    let now = Instant::now();
    if t > now {
        std::thread::sleep(t - now);
    }
}

/// OpenNI2, initialised (`oniInitialize(2002)`) once per process, on first use, and never
/// shut down while the process lives.
///
/// Obtain it with [`Context::get`]; every device, stream, frame and recorder holds a clone of
/// the `Arc`. OpenNI2 cannot be initialised again safely after `oniShutdown`: its drivers keep
/// threads of the previous session (the `Dummy` driver never joins its frame threads), and a
/// second `oniInitialize` in the same process crashed in those threads. A process that loses
/// its camera and reopens it (unplug, replug) therefore reuses the one session; OpenNI2's
/// device-connected events and device list follow the hardware within it. The operating
/// system releases everything at exit.
pub struct Context {
    _private: (),
}

impl std::fmt::Debug for Context {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str("openni::Context")
    }
}

impl Context {
    /// The process's OpenNI2 context, initialising OpenNI2 on first use. A failed
    /// initialisation is balanced and reported; a later call tries again.
    pub fn get() -> Result<Arc<Context>, OniError> {
        let mut g = global();
        if let Some(c) = &g.current {
            return Ok(Arc::clone(c));
        }
        // SAFETY: plain FFI call; serialised by the GLOBAL lock, and OpenNI2 is not
        // initialised in this process yet (`current` is set only on success, never cleared).
        let st = unsafe { sys::oniInitialize(sys::ONI_API_VERSION) };
        if st != sys::OniStatus_ONI_STATUS_OK {
            let e = OniError::last("oniInitialize", st);
            // OpenNI2 counts initialisations, also failed ones: balance it.
            // SAFETY: as above; nothing of this failed session is in use.
            unsafe { sys::oniShutdown() };
            return Err(e);
        }
        tracing::debug!(version = %version_string(), "OpenNI2 initialised");
        let c = Arc::new(Context { _private: () });
        g.current = Some(Arc::clone(&c));
        Ok(c)
    }

    /// The OpenNI2 library version (major, minor, maintenance, build).
    pub fn version(&self) -> (i32, i32, i32, i32) {
        // SAFETY: plain FFI call returning a struct by value; OpenNI2 is initialised.
        let v = unsafe { sys::oniGetVersion() };
        (v.major, v.minor, v.maintenance, v.build)
    }
}

fn version_string() -> String {
    // SAFETY: plain FFI call returning a struct by value.
    let v = unsafe { sys::oniGetVersion() };
    format!("{}.{}.{}.{}", v.major, v.minor, v.maintenance, v.build)
}
