//! The process-wide OpenNI2 state: [`Context`] (`oniInitialize` / `oniShutdown`) and the
//! record of stream stops that the driver-thread grace is measured from.

use super::{allocator, sys, OniError, DRIVER_THREAD_GRACE};
use std::sync::{Arc, Mutex, MutexGuard, Weak};
use std::time::Instant;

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
            allocator::free_alloc_cookies();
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
