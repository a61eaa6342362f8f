//! The classifier models a configuration names (`classify.model`, `classify.pose_model`),
//! loaded before the configuration is accepted and never on the pipeline thread.
//!
//! A path in a `set`, a page's `POST /api/set` or a reloaded file can name anything. Each named
//! file is first opened without blocking and checked to be a regular file within the size
//! limit ([`crate::formats::file`]: `/dev/zero`, a FIFO, a directory are refused at once),
//! then parsed and validated on a thread of its own while the caller waits at most
//! [`LOAD_DEADLINE`] (and no longer than until the daemon stops). Only a model that loaded
//! completely is handed to the pipeline, which swaps it in between two frames.

use super::DaemonError;
use crate::classify::{Classifier, ModelError, ModelKind};
use crate::config::{ClassifyConfig, ConfigError};
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The longest a model file may take to load before it is refused.
pub const LOAD_DEADLINE: Duration = Duration::from_secs(4);

/// A loaded model and the path it came from.
pub type Named = Option<(PathBuf, Arc<Classifier>)>;

/// The models in force (or about to be): what `classify.model` and `classify.pose_model` name.
#[derive(Clone, Default)]
pub struct Models {
    pub model: Named,
    pub pose: Named,
}

impl Models {
    /// The classifier of `classify.model`, if any.
    pub fn classifier(&self) -> Option<Arc<Classifier>> {
        self.model.as_ref().map(|(_, c)| c.clone())
    }

    /// The classifier of `classify.pose_model`, if any.
    pub fn pose(&self) -> Option<Arc<Classifier>> {
        self.pose.as_ref().map(|(_, c)| c.clone())
    }

    /// Load what `cfg` names, on this thread (the daemon's start, one-shot commands).
    pub fn load_now(cfg: &ClassifyConfig) -> Result<Models, DaemonError> {
        let model = match &cfg.model {
            Some(p) => Some((p.clone(), Arc::new(Classifier::load(p)?))),
            None => None,
        };
        let pose = match &cfg.pose_model {
            Some(p) => Some((p.clone(), Arc::new(load_pose(p)?))),
            None => None,
        };
        Ok(Models { model, pose })
    }

    /// The models `cfg` names: those already loaded (same path) are kept, the others loaded
    /// off this thread within [`LOAD_DEADLINE`]. `cancel` ends the wait early (the daemon is
    /// stopping). The error names the key and the file.
    pub fn load_changed(
        &self,
        cfg: &ClassifyConfig,
        cancel: &dyn Fn() -> bool,
    ) -> Result<Models, String> {
        Ok(Models {
            model: reuse_or_load(&self.model, &cfg.model, "classify.model", false, cancel)?,
            pose: reuse_or_load(
                &self.pose,
                &cfg.pose_model,
                "classify.pose_model",
                true,
                cancel,
            )?,
        })
    }
}

/// Loads `classify.pose_model`: it must be a CPH model (only those give yaw).
pub fn load_pose(p: &Path) -> Result<Classifier, DaemonError> {
    let c = Classifier::load(p)?;
    if !matches!(c.model().kind, ModelKind::Cph(_)) {
        return Err(DaemonError::Config(ConfigError::Invalid {
            key: "classify.pose_model".into(),
            reason: format!(
                "'{}' is not a CPH k-NN model (only CPH views give a yaw)",
                p.display()
            ),
        }));
    }
    Ok(c)
}

fn reuse_or_load(
    current: &Named,
    wanted: &Option<PathBuf>,
    key: &str,
    pose: bool,
    cancel: &dyn Fn() -> bool,
) -> Result<Named, String> {
    let Some(path) = wanted else { return Ok(None) };
    if let Some((p, c)) = current {
        if p == path {
            return Ok(Some((p.clone(), c.clone())));
        }
    }
    let refuse = |why: String| format!("`{key}`: {why}");
    // The quick checks here: a FIFO or a device is refused before any thread is started.
    crate::formats::file::open_regular(path, crate::formats::file::MAX_MODEL_BYTES).map_err(
        |e| {
            refuse(
                ModelError::Io {
                    path: path.clone(),
                    source: e,
                }
                .to_string(),
            )
        },
    )?;
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.clone();
    std::thread::Builder::new()
        .name("xtiond-load".into())
        .spawn(move || {
            let r = if pose {
                load_pose(&p).map_err(|e| e.to_string())
            } else {
                Classifier::load(&p).map_err(|e| DaemonError::from(e).to_string())
            };
            let _ = tx.send(r);
        })
        .map_err(|e| refuse(format!("cannot start a thread to load it: {e}")))?;
    let t0 = Instant::now();
    loop {
        match rx.recv_timeout(Duration::from_millis(50)) {
            Ok(Ok(c)) => return Ok(Some((path.clone(), Arc::new(c)))),
            Ok(Err(e)) => return Err(refuse(e)),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(refuse("the loading thread failed".into()))
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if cancel() {
            return Err(refuse("not loaded: the daemon is stopping".into()));
        }
        if t0.elapsed() > LOAD_DEADLINE {
            // The thread is left to finish on its own; its result is dropped.
            return Err(refuse(format!(
                "'{}' did not load within {} s",
                path.display(),
                LOAD_DEADLINE.as_secs()
            )));
        }
    }
}
