//! Recording streams to an `.oni` file ([`Recorder`]).

use super::context::{sleep_until, Context};
use super::stream::{Stream, StreamHandle};
use super::{check, status, sys, OniError, DRIVER_THREAD_GRACE};
use std::ffi::CString;
use std::path::Path;
use std::sync::Arc;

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
