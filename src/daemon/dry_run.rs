//! Trying a configuration on the last frame before it is accepted.
//!
//! A parameter can pass every range check and still make every frame fail (a Euclidean
//! segmentation with a voxel leaf so small that the grid overflows). Before a change is
//! accepted, a fresh set of stages built from it processes a copy of a recent frame, off the
//! pipeline thread and within [`TRY_DEADLINE`]; if that fails, the change is refused with the
//! stage's error and nothing changes.
//!
//! The copy: [`LastFrame`] is a one-slot mailbox. Only while a change is being checked does
//! the pipeline thread copy a frame it has just processed successfully into it (one copy of
//! the valid depth and colour, well under a millisecond; `try_lock`, it never waits); at
//! other times it costs one atomic load per frame. The copy is kept, so a change made while the
//! camera is stalled is tried on the last frame there was.

use super::models::Models;
use super::worker::Stages;
use crate::config::Config;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use xtiond_client::frame::RawFrame;

/// The longest a trial may take on one frame before the change is refused (a frame takes
/// tens of milliseconds with sane parameters).
pub const TRY_DEADLINE: Duration = Duration::from_secs(3);
/// How long a change waits for the pipeline to hand over a fresh frame before it uses the
/// last copy there is.
const FRESH_WAIT: Duration = Duration::from_millis(300);

/// The mailbox for a copy of a recently processed frame.
#[derive(Default)]
pub struct LastFrame {
    want: AtomicBool,
    slot: Mutex<Option<Arc<RawFrame>>>,
    /// Copies delivered so far.
    count: AtomicU64,
}

impl LastFrame {
    /// Pipeline thread, after a frame was processed: copy it if a copy is wanted.
    pub fn offer(&self, frame: &RawFrame) {
        if !self.want.load(Ordering::Relaxed) {
            return;
        }
        let Ok(mut slot) = self.slot.try_lock() else {
            return;
        };
        self.want.store(false, Ordering::Relaxed);
        let mut copy = RawFrame::boxed_zeroed();
        copy.header = frame.header;
        let (d, c) = (frame.depth(), frame.color());
        copy.depth[..d.len()].copy_from_slice(d);
        copy.color[..c.len()].copy_from_slice(c);
        *slot = Some(Arc::from(copy));
        self.count.fetch_add(1, Ordering::SeqCst);
    }

    /// A fresh copy if the pipeline delivers one within [`FRESH_WAIT`], else the last copy
    /// (None if no frame was ever processed).
    fn recent(&self, cancel: &dyn Fn() -> bool) -> Option<Arc<RawFrame>> {
        let before = self.count.load(Ordering::SeqCst);
        self.want.store(true, Ordering::Relaxed);
        let t0 = Instant::now();
        while self.count.load(Ordering::SeqCst) == before && t0.elapsed() < FRESH_WAIT {
            if cancel() {
                break;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
        self.want.store(false, Ordering::Relaxed);
        self.slot.lock().unwrap_or_else(|p| p.into_inner()).clone()
    }
}

/// Process a recent frame with stages built from `next` and `models`; the stage's error if
/// that fails or takes longer than [`TRY_DEADLINE`]. Ok when there is no frame to try yet.
pub fn try_on_last_frame(
    last: &LastFrame,
    next: &Config,
    models: &Models,
    cancel: &dyn Fn() -> bool,
) -> Result<(), String> {
    let mut stages = Stages::with_models(next, models).map_err(|e| e.to_string())?;
    let Some(frame) = last.recent(cancel) else {
        tracing::debug!("dry run skipped: no frame processed yet");
        return Ok(());
    };
    let index = frame.header.index;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("xtiond-dry-run".into())
        .spawn(move || {
            let _s = tracing::debug_span!("dry_run", frame = frame.header.index).entered();
            let _ = tx.send(stages.process(&frame).map(|_| ()));
        })
        .map_err(|e| format!("cannot start the dry run: {e}"))?;
    let t0 = Instant::now();
    loop {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(Ok(())) => return Ok(()),
            Ok(Err(e)) => return Err(format!("tried on frame {index}, it fails: {e}")),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(format!(
                    "tried on frame {index}, the pipeline's stages panicked"
                ))
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if cancel() {
            return Err("not tried: the daemon is stopping".into());
        }
        if t0.elapsed() > TRY_DEADLINE {
            return Err(format!(
                "tried on frame {index}, it took over {} s (a frame must take well under a second)",
                TRY_DEADLINE.as_secs()
            ));
        }
    }
}
