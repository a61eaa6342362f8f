//! Trying a configuration on the last frame before it is accepted.
//!
//! A parameter can pass every range check and still make every frame fail (a Euclidean
//! segmentation with a voxel leaf so small that the grid overflows). Before a change is
//! accepted, a fresh set of stages built from it processes a copy of a recent frame, off the
//! pipeline thread and within [`TRY_DEADLINE`]; if that fails, the change is refused with the
//! stage's error and nothing changes.
//!
//! The frame comes from the [`LastFrame`] mailbox the pipeline thread fills on request.

use super::last_frame::LastFrame;
use super::models::Models;
use super::worker::Stages;
use crate::config::Config;
use std::time::{Duration, Instant};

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
