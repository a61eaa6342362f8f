//! How a change of configuration is accepted: checked whole (ranges, keys fixed at start,
//! the model files it names, a trial on a recent frame), then applied with its models in one
//! step, one change at a time. [`Shared::set_config`] serves `xtiond set` and the page,
//! [`Shared::propose`] a reload.

use super::shared::{lock, Shared};
use crate::config::Config;
use std::sync::atomic::Ordering;

impl Shared {
    /// Apply `key=value` lines all-or-nothing; returns the new version or the reason.
    /// Keys that cannot change at run time are refused by name; the result is then checked
    /// as [`Shared::propose`] checks every change.
    pub fn set_config(&self, assignments: &str) -> Result<(u64, Config), String> {
        let _one = lock(&self.changing);
        let next = self.config().with_assignments(assignments)?;
        let v = self.check_and_apply(next.clone(), &|| self.stopping())?;
        Ok((v, next))
    }

    /// Replace the whole configuration (a reload), checked as every change is
    /// ([`Shared::propose`]). `cancel` ends waits early (the process is stopping).
    pub fn propose(&self, next: Config, cancel: &dyn Fn() -> bool) -> Result<u64, String> {
        let _one = lock(&self.changing);
        self.check_and_apply(next, &|| cancel() || self.stopping())
    }

    /// Every value's range; no key that cannot change at run time changed (named); the model
    /// files it names load (off the pipeline thread, within a deadline); the whole pipeline
    /// runs on a recent frame with it. Only then it replaces the configuration in force, with
    /// its models, from the next frame on. On any error nothing changes.
    fn check_and_apply(&self, next: Config, cancel: &dyn Fn() -> bool) -> Result<u64, String> {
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
        let models = models.load_changed(&next.classify, cancel)?;
        super::dry_run::try_on_last_frame(&self.last_frame, &next, &models, cancel)?;
        *lock(&self.config) = (next, models);
        Ok(self.config_version.fetch_add(1, Ordering::SeqCst) + 1)
    }
}
