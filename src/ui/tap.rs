//! The pipeline's side of the operator page: a one-slot mailbox for the latest [`Scene`].
//!
//! The pipeline thread calls [`Tap::offer`] after each frame with a way to build the scene.
//! It does nothing (one atomic load) unless a page asked for a picture since the last one was
//! delivered; then it builds the scene (the daemon copies the colour image, the clusters'
//! pixel indices and the detections: a few hundred µs) into the slot, if the slot is free at
//! that moment (`try_lock`: it never waits for the page). The tap knows only scenes, not the
//! pipeline that makes them. Drawing and PNG encoding happen on the page's threads, never here, so a
//! slow or vanished browser costs the pipeline nothing, and with no page open nothing is
//! copied or encoded at all.

use crate::draw::Scene;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex};
use std::time::{Duration, Instant};

#[derive(Default)]
struct Slot {
    scene: Option<Arc<Scene>>,
    /// Scenes delivered so far (the current one's number).
    count: u64,
}

/// The mailbox between the pipeline thread and the page.
#[derive(Default)]
pub struct Tap {
    want: AtomicBool,
    slot: Mutex<Slot>,
    filled: Condvar,
    /// Scenes built by the pipeline thread (for tests and the status of the page).
    built: AtomicU64,
    /// Time the pipeline thread spent building them: total and longest, ns.
    build_ns: AtomicU64,
    build_max_ns: AtomicU64,
}

impl Tap {
    /// Pipeline thread, after a frame: deliver a scene of it (`build` makes it, only when a
    /// page is waiting for one and the slot is free).
    pub fn offer(&self, build: impl FnOnce() -> Scene) {
        if !self.want.load(Ordering::Relaxed) {
            return;
        }
        let Ok(mut slot) = self.slot.try_lock() else {
            return;
        };
        self.want.store(false, Ordering::Relaxed);
        let t = Instant::now();
        slot.scene = Some(Arc::new(build()));
        slot.count += 1;
        self.built.fetch_add(1, Ordering::Relaxed);
        let ns = t.elapsed().as_nanos() as u64;
        self.build_ns.fetch_add(ns, Ordering::Relaxed);
        self.build_max_ns.fetch_max(ns, Ordering::Relaxed);
        drop(slot);
        self.filled.notify_all();
    }

    /// Page thread: a scene newer than number `after`, waiting up to `timeout` for the
    /// pipeline to deliver one; else the latest there is (a stalled or ended input still shows
    /// its last frame). Returns the scene and its number.
    pub fn next_after(&self, after: u64, timeout: Duration) -> Option<(Arc<Scene>, u64)> {
        let deadline = Instant::now() + timeout;
        let mut slot = self.slot.lock().unwrap_or_else(|p| p.into_inner());
        while slot.count <= after {
            self.want.store(true, Ordering::Relaxed);
            match super::wait_until(&self.filled, slot, deadline) {
                Ok(s) => slot = s,
                Err(s) => {
                    slot = s;
                    break;
                }
            }
        }
        slot.scene.clone().map(|s| (s, slot.count))
    }

    /// The number of the latest scene delivered (0 = none yet).
    pub fn count(&self) -> u64 {
        self.slot.lock().unwrap_or_else(|p| p.into_inner()).count
    }

    /// Scenes the pipeline thread has built so far.
    pub fn scenes_built(&self) -> u64 {
        self.built.load(Ordering::Relaxed)
    }

    /// The pipeline thread's time per scene built: (mean, max), µs.
    pub fn build_time_us(&self) -> (f64, f64) {
        let n = self.scenes_built().max(1) as f64;
        (
            self.build_ns.load(Ordering::Relaxed) as f64 / n / 1e3,
            self.build_max_ns.load(Ordering::Relaxed) as f64 / 1e3,
        )
    }
}
