//! Trying a configuration on the last frame before it is accepted.
//!
//! A parameter can pass every range check and still make every frame fail (a Euclidean
//! segmentation with a voxel leaf so small that the grid overflows). Before a change is
//! accepted, a fresh set of stages built from it processes a copy of a recent frame, off the
//! pipeline thread and within [`TRY_DEADLINE`]; if that fails, the change is refused with the
//! stage's error and nothing changes.
//!
//! The frame comes from the [`LastFrame`] mailbox the pipeline thread fills on request.
//!
//! The trial runs below the pipeline's priority, so a flood of changes costs the pipeline no
//! frame, and only one trial runs at a time: a trial past its deadline is left to finish on
//! its own (it cannot be stopped), and until it has, further changes are refused instead of
//! piling up more of them on the CPU.

use super::last_frame::LastFrame;
use super::models::Models;
use super::worker::Stages;
use crate::config::Config;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

/// A trial is running (possibly one abandoned past its deadline).
static TRIAL_RUNNING: AtomicBool = AtomicBool::new(false);
/// The trial thread's nice value (the page's connections run at the same).
const TRIAL_NICE: libc::c_int = crate::ui::CONNECTION_NICE;

/// The one trial slot of the process, held by the running trial's thread.
struct TrialSlot;

impl TrialSlot {
    /// The slot, or the reason a change cannot be tried now.
    fn take() -> Result<TrialSlot, String> {
        if TRIAL_RUNNING.swap(true, Ordering::SeqCst) {
            return Err(format!(
                "not tried: the trial of an earlier change is still running (it took over {} s); \
                 try again when it has ended",
                TRY_DEADLINE.as_secs()
            ));
        }
        Ok(TrialSlot)
    }
}

impl Drop for TrialSlot {
    fn drop(&mut self) {
        TRIAL_RUNNING.store(false, Ordering::SeqCst);
    }
}

/// The longest a trial may take on one frame before the change is refused (a frame takes
/// tens of milliseconds with sane parameters).
pub const TRY_DEADLINE: Duration = Duration::from_secs(3);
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
    let slot = TrialSlot::take()?;
    let (tx, rx) = std::sync::mpsc::channel();
    std::thread::Builder::new()
        .name("xtiond-dry-run".into())
        .spawn(move || {
            crate::ui::run_below_pipeline(TRIAL_NICE);
            let span = tracing::debug_span!("dry_run", frame = frame.header.index).entered();
            let result = stages.process(&frame).map(|_| ());
            drop((span, stages, frame));
            // Free before the answer, so the next change (sent on this answer) finds it free.
            drop(slot);
            let _ = tx.send(result);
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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn one_trial_at_a_time_and_the_slot_comes_back_when_it_ends() {
        let first = TrialSlot::take().expect("the slot is free");
        let e = TrialSlot::take().err().expect("a second trial must wait");
        assert!(e.contains("still running"), "{e}");
        // The slot goes with the trial's thread, however that ends.
        std::thread::spawn(move || drop(first)).join().unwrap();
        let again = TrialSlot::take().expect("free once the trial ended");
        drop(again);
    }
}
