//! The classifier models a configuration names (`classify.model`, `classify.pose_model`),
//! loaded before the configuration is accepted and never on the pipeline thread.
//!
//! A path in a `set`, a page's `POST /api/set` or a reloaded file can name anything. Each named
//! file is first opened without blocking and checked to be a regular file within the size
//! limit ([`crate::formats::file`]: `/dev/zero`, a FIFO, a directory are refused at once),
//! then read, hashed (SHA-256 of its bytes, what `sha256sum` prints), parsed and validated on a
//! thread of its own while the caller waits at most [`LOAD_DEADLINE`] (and no longer than
//! until the daemon stops or the change is withdrawn). Only a model that loaded completely is
//! handed to the pipeline, which swaps it in between two frames.
//!
//! A change that names the model file again (`set classify.model=` the same path, a reload)
//! reads the file again: what it holds now is what runs (the same bytes keep the loaded model;
//! other bytes are loaded and checked like a new file, or refused). Status carries the SHA-256
//! of the file in force.

use super::DaemonError;
use crate::classify::{Classifier, ModelError, ModelKind};
use crate::config::{ClassifyConfig, ConfigError};
use sha2::{Digest, Sha256};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

/// The longest a model file may take to load before it is refused.
pub const LOAD_DEADLINE: Duration = Duration::from_secs(4);

/// A loaded model, the path it came from and the SHA-256 of the bytes it was read from.
#[derive(Clone)]
pub struct Loaded {
    pub path: PathBuf,
    pub sha256: [u8; 32],
    pub classifier: Arc<Classifier>,
}

/// A model named by the configuration, if any.
pub type Named = Option<Loaded>;

/// The models in force (or about to be): what `classify.model` and `classify.pose_model` name.
#[derive(Clone, Default)]
pub struct Models {
    pub model: Named,
    pub pose: Named,
}

/// Which model files a change reads again although their path is the one in force.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reread {
    /// None: a change that does not name them keeps the loaded models (a `set` of other keys).
    No,
    /// Those the change names (`set classify.model=...`), or all of them (a reload).
    Named { model: bool, pose: bool },
}

impl Reread {
    /// A reload: every model file is read again.
    pub const ALL: Reread = Reread::Named {
        model: true,
        pose: true,
    };

    /// For a `set`: the model keys its `key=value` lines name.
    pub fn named_in(assignments: &str) -> Reread {
        let keys: Vec<&str> = assignments
            .lines()
            .filter_map(|l| l.split_once('=').map(|(k, _)| k.trim()))
            .collect();
        // `classify` itself: a whole section given at once.
        let section = keys.contains(&"classify");
        let model = section || keys.contains(&"classify.model");
        let pose = section || keys.contains(&"classify.pose_model");
        if model || pose {
            Reread::Named { model, pose }
        } else {
            Reread::No
        }
    }

    fn model(self) -> bool {
        matches!(self, Reread::Named { model: true, .. })
    }

    fn pose(self) -> bool {
        matches!(self, Reread::Named { pose: true, .. })
    }
}

impl Models {
    /// The classifier of `classify.model`, if any.
    pub fn classifier(&self) -> Option<Arc<Classifier>> {
        self.model.as_ref().map(|l| l.classifier.clone())
    }

    /// The classifier of `classify.pose_model`, if any.
    pub fn pose(&self) -> Option<Arc<Classifier>> {
        self.pose.as_ref().map(|l| l.classifier.clone())
    }

    /// The SHA-256 of the `classify.model` file in force (zeros: none).
    pub fn model_sha256(&self) -> [u8; 32] {
        self.model.as_ref().map_or([0; 32], |l| l.sha256)
    }

    /// The SHA-256 of the `classify.pose_model` file in force (zeros: none).
    pub fn pose_sha256(&self) -> [u8; 32] {
        self.pose.as_ref().map_or([0; 32], |l| l.sha256)
    }

    /// Load what `cfg` names, on this thread (the daemon's start, one-shot commands).
    pub fn load_now(cfg: &ClassifyConfig) -> Result<Models, DaemonError> {
        let model = match &cfg.model {
            Some(p) => Some(load_file(p, false)?),
            None => None,
        };
        let pose = match &cfg.pose_model {
            Some(p) => Some(load_file(p, true)?),
            None => None,
        };
        Ok(Models { model, pose })
    }

    /// The models `cfg` names: those already loaded (same path, and for the files `reread`
    /// names the same bytes as when they were loaded) are kept, the others loaded off this
    /// thread within [`LOAD_DEADLINE`]. `cancel` ends the wait early (the daemon is stopping,
    /// the change was withdrawn). The error names the key and the file.
    pub fn load_changed(
        &self,
        cfg: &ClassifyConfig,
        reread: Reread,
        cancel: &dyn Fn() -> bool,
    ) -> Result<Models, String> {
        Ok(Models {
            model: reuse_or_load(
                &self.model,
                &cfg.model,
                "classify.model",
                false,
                reread.model(),
                cancel,
            )?,
            pose: reuse_or_load(
                &self.pose,
                &cfg.pose_model,
                "classify.pose_model",
                true,
                reread.pose(),
                cancel,
            )?,
        })
    }
}

/// Reads a model file once: its bytes' SHA-256, then the model they hold (a pose model must
/// be a CPH model).
fn load_file(p: &Path, pose: bool) -> Result<Loaded, DaemonError> {
    let bytes = crate::formats::file::read_regular(p, crate::formats::file::MAX_MODEL_BYTES)
        .map_err(|source| ModelError::Io {
            path: p.to_path_buf(),
            source,
        })?;
    let sha256: [u8; 32] = Sha256::digest(&bytes).into();
    let text = String::from_utf8(bytes).map_err(|e| ModelError::NotJson {
        path: p.to_path_buf(),
        msg: format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
    })?;
    let model = crate::classify::Model::from_json(&text, p)?;
    drop(text);
    let c = Classifier::from_model(model).map_err(|msg| ModelError::Corrupt {
        path: p.to_path_buf(),
        msg,
    })?;
    if pose && !matches!(c.model().kind, ModelKind::Cph(_)) {
        return Err(DaemonError::Config(ConfigError::Invalid {
            key: "classify.pose_model".into(),
            reason: format!(
                "'{}' is not a CPH k-NN model (only CPH views give a yaw)",
                p.display()
            ),
        }));
    }
    Ok(Loaded {
        path: p.to_path_buf(),
        sha256,
        classifier: Arc::new(c),
    })
}

/// The SHA-256 of the file's bytes now (a file that cannot be read: the reason).
fn file_sha256(path: &Path) -> std::io::Result<[u8; 32]> {
    let bytes = crate::formats::file::read_regular(path, crate::formats::file::MAX_MODEL_BYTES)?;
    Ok(Sha256::digest(&bytes).into())
}

/// A model file is being loaded (possibly one abandoned past its deadline, still parsing).
static LOAD_RUNNING: AtomicBool = AtomicBool::new(false);

/// The one loading slot of the process, held by the loading thread: a file that took too
/// long is left to finish on its own, and until it has, no other starts (so refused files
/// cannot pile up their memory).
struct LoadSlot;

impl LoadSlot {
    fn take() -> Result<LoadSlot, String> {
        if LOAD_RUNNING.swap(true, Ordering::SeqCst) {
            return Err(format!(
                "not loaded: an earlier model file is still loading (it took over {} s); try \
                 again when it has ended",
                LOAD_DEADLINE.as_secs()
            ));
        }
        Ok(LoadSlot)
    }
}

impl Drop for LoadSlot {
    fn drop(&mut self) {
        LOAD_RUNNING.store(false, Ordering::SeqCst);
    }
}

fn reuse_or_load(
    current: &Named,
    wanted: &Option<PathBuf>,
    key: &str,
    pose: bool,
    reread: bool,
    cancel: &dyn Fn() -> bool,
) -> Result<Named, String> {
    let Some(path) = wanted else { return Ok(None) };
    let refuse = |why: String| format!("`{key}`: {why}");
    let io = |e: std::io::Error| {
        refuse(
            ModelError::Io {
                path: path.clone(),
                source: e,
            }
            .to_string(),
        )
    };
    if let Some(l) = current {
        if &l.path == path {
            if !reread {
                return Ok(Some(l.clone()));
            }
            // Named again: what the file holds now. The same bytes: the same model.
            if file_sha256(path).map_err(io)? == l.sha256 {
                return Ok(Some(l.clone()));
            }
        }
    }
    // The quick checks here: a FIFO or a device is refused before any thread is started.
    crate::formats::file::open_regular(path, crate::formats::file::MAX_MODEL_BYTES).map_err(io)?;
    let slot = LoadSlot::take().map_err(refuse)?;
    let (tx, rx) = std::sync::mpsc::channel();
    let p = path.clone();
    std::thread::Builder::new()
        .name("xtiond-load".into())
        .spawn(move || {
            let r = load_file(&p, pose).map_err(|e| e.to_string());
            drop(slot);
            let _ = tx.send(r);
        })
        .map_err(|e| refuse(format!("cannot start a thread to load it: {e}")))?;
    let t0 = Instant::now();
    loop {
        match rx.recv_timeout(Duration::from_millis(20)) {
            Ok(Ok(l)) => return Ok(Some(l)),
            Ok(Err(e)) => return Err(refuse(e)),
            Err(std::sync::mpsc::RecvTimeoutError::Disconnected) => {
                return Err(refuse("the loading thread failed".into()))
            }
            Err(std::sync::mpsc::RecvTimeoutError::Timeout) => {}
        }
        if cancel() {
            return Err(refuse("not loaded: the check was called off".into()));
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
