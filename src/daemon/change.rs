//! How a change of configuration is accepted: checked whole (ranges, keys fixed at start,
//! the model files it names, a trial on a recent frame), then applied with its models in one
//! step, one change at a time. [`Shared::check_set`] checks a `set` (from `xtiond set` and the
//! page, through [`super::control`], which applies it only while its caller still waits),
//! [`Shared::propose`] checks and applies a reload.

use super::models::{Models, Reread};
use super::shared::{lock, Shared};
use crate::config::Config;
use std::sync::atomic::Ordering;
use std::sync::MutexGuard;

/// A change checked whole, ready to replace the configuration in force.
pub struct Checked {
    pub next: Config,
    pub models: Models,
}

impl Shared {
    /// Held while a change is checked and applied: one change at a time.
    pub fn change_lock(&self) -> MutexGuard<'_, ()> {
        lock(&self.changing)
    }

    /// Check `key=value` lines as one change (the caller holds [`Shared::change_lock`]):
    /// the configuration in force with them applied, checked as [`Shared::propose`] checks
    /// every change. Keys that cannot change at run time are refused by name; the model files
    /// the lines name are read again. Nothing changes until [`Shared::apply`].
    pub fn check_set(
        &self,
        assignments: &str,
        cancel: &dyn Fn() -> bool,
    ) -> Result<Checked, String> {
        let next = self.config().with_assignments(assignments)?;
        self.check(next, Reread::named_in(assignments), &|| {
            cancel() || self.stopping()
        })
    }

    /// Replace the whole configuration (a reload), checked as every change is, its model
    /// files read again, then applied. `cancel` ends waits early (the process is stopping).
    pub fn propose(&self, next: Config, cancel: &dyn Fn() -> bool) -> Result<u64, String> {
        let _one = self.change_lock();
        let checked = self.check(next, Reread::ALL, &|| cancel() || self.stopping())?;
        Ok(self.apply(checked))
    }

    /// Every value's range; no key that cannot change at run time changed (named); the model
    /// files it names load (off this thread, within a deadline); the whole pipeline runs on a
    /// recent frame with it. On any error, the reason.
    fn check(
        &self,
        next: Config,
        reread: Reread,
        cancel: &dyn Fn() -> bool,
    ) -> Result<Checked, String> {
        next.validate().map_err(|e| e.to_string())?;
        let (current, models) = self.config_and_models();
        let fixed: Vec<String> = current
            .changed_keys(&next)
            .into_iter()
            .filter(|k| Config::is_fixed_key(k))
            .map(|k| format!("`{k}`"))
            .collect();
        if !fixed.is_empty() {
            return Err(format!(
                "{} cannot be changed at run time (restart the daemon)",
                fixed.join(", ")
            ));
        }
        let models = models.load_changed(&next.classify, reread, cancel)?;
        super::dry_run::try_on_last_frame(&self.last_frame, &next, &models, cancel)?;
        Ok(Checked { next, models })
    }

    /// Put a checked change in force, with its models, from the next frame on: the new
    /// configuration version.
    pub fn apply(&self, c: Checked) -> u64 {
        *lock(&self.config) = (c.next, c.models);
        self.config_version.fetch_add(1, Ordering::SeqCst) + 1
    }
}
