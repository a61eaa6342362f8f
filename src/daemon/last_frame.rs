//! A copy of a recently processed frame, for trying a change on (the dry run).
//!
//! [`LastFrame`] is a one-slot mailbox. Only while a change is being checked does the pipeline
//! thread copy a frame it has just processed successfully into it (one copy of the valid depth
//! and colour, well under a millisecond; `try_lock`, it never waits); at other times it costs
//! one atomic load per frame. The copy is kept, so a change made while the camera is stalled is
//! tried on the last frame there was.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};
use xtiond_client::frame::RawFrame;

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
    pub(super) fn recent(&self, cancel: &dyn Fn() -> bool) -> Option<Arc<RawFrame>> {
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
