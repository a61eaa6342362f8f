//! The daemon: a grab thread (camera → shared-memory frames), a pipeline thread (frames →
//! segmentation → classification → tracking → detections) and a supervisor (control requests,
//! status, systemd notifications and watchdog).
//!
//! - [`grab`]: the grab thread, including stall detection and reopening a vanished camera;
//! - [`worker`]: the pipeline thread and its frame accounting ([`warmup`]: warm before the
//!   camera's first frame);
//! - [`supervisor`]: control, status and the systemd protocol;
//! - [`shared`]: the counters and the live configuration the three share;
//! - [`models`]: the model files a configuration names, checked and loaded before it is
//!   accepted; [`dry_run`]: a change tried on a recent frame ([`last_frame`]) before it is
//!   accepted; [`change`]: how a change is checked and applied; [`control`]: control requests,
//!   each change checked off the supervisor and applied only while its caller waits;
//! - [`output`]: positions, boxes and yaws moved into the configured output frame;
//! - [`resources`]: what the daemon needs of the machine (/dev/shm, address space, file
//!   descriptors), checked at start; [`iceoryx_log`]: iceoryx2's messages in our log.

pub mod change;
pub mod control;
pub mod dry_run;
pub mod grab;
pub mod iceoryx_log;
pub mod last_frame;
pub mod models;
pub mod output;
pub mod resources;
pub mod shared;
pub mod supervisor;
pub mod warmup;
pub mod worker;

use crate::config::Config;
use shared::Shared;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::thread::JoinHandle;

/// Daemon errors.
#[derive(Debug, thiserror::Error)]
pub enum DaemonError {
    #[error(transparent)]
    Ipc(#[from] xtiond_client::transport::IpcError),
    #[error(transparent)]
    Camera(#[from] crate::camera::CameraError),
    // Not `#[from]` (which would make them sources too): `{:#}` would print them twice.
    #[error("segmentation: {0}")]
    Segment(crate::pipeline::SegmentError),
    #[error("classifier model: {0}")]
    Model(crate::classify::ModelError),
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    #[error("{0} thread panicked")]
    Panicked(&'static str),
    #[error("cannot start {0} thread: {1}")]
    Spawn(&'static str, std::io::Error),
    /// A thread's setup failed; its error was the start's (`Daemon::start` returned it).
    #[error("the {thread} thread's setup failed (its error ended the start)")]
    SetupFailed { thread: &'static str },
    #[error(transparent)]
    Ui(#[from] crate::ui::UiError),
    /// The input ended for good (a recording with no intact frame): the reason.
    #[error("camera: {0}")]
    Input(String),
    /// A configuration change that was checked and refused (the reason).
    #[error("{0}")]
    Refused(String),
    /// The machine cannot give the daemon what its configuration needs (the sizes, the keys).
    #[error("{0}")]
    Resources(resources::Shortage),
}

impl From<crate::pipeline::SegmentError> for DaemonError {
    fn from(e: crate::pipeline::SegmentError) -> Self {
        DaemonError::Segment(e)
    }
}

impl From<crate::classify::ModelError> for DaemonError {
    fn from(e: crate::classify::ModelError) -> Self {
        DaemonError::Model(e)
    }
}

/// CPU time the calling thread has used, ns (the grab thread's cost per frame, and the
/// benchmarks' per-stage costs, which wall time on a shared machine would not tell).
pub fn thread_cpu_ns() -> u64 {
    let mut ts = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the timespec we own.
    unsafe { libc::clock_gettime(libc::CLOCK_THREAD_CPUTIME_ID, &mut ts) };
    ts.tv_sec as u64 * 1_000_000_000 + ts.tv_nsec as u64
}

/// How to run.
#[derive(Debug, Clone, Default)]
pub struct Options {
    /// Stop after this many frames have been grabbed (the demo, tests, benchmarks).
    pub max_frames: Option<u64>,
    /// Speak the systemd notify protocol (READY, WATCHDOG, STATUS, STOPPING).
    pub systemd: bool,
}

/// What a finished run did.
///
/// Frame accounting: every frame the camera produced was published (`frames_in`), lost by
/// the device before the grab (`frames_dropped_device`) or corrupt and skipped
/// (`frames_corrupt`); every published frame was processed, dropped in the pipeline's queue
/// or failed. Once the pipeline has drained:
/// processed + dropped (pipeline + device) + failed + corrupt = produced.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Report {
    pub frames_in: u64,
    pub frames_processed: u64,
    pub frames_dropped_pipeline: u64,
    pub frames_failed: u64,
    pub frames_dropped_device: u64,
    /// Corrupt frames the camera skipped.
    pub frames_corrupt: u64,
    pub stalls: u64,
    /// Attempts to open the camera again after it vanished, could not be opened, or was
    /// reopened (successful or not).
    pub reconnects: u64,
}

impl Report {
    /// Frames the camera produced: published, lost by the device, or corrupt.
    pub fn frames_produced(&self) -> u64 {
        self.frames_in + self.frames_dropped_device + self.frames_corrupt
    }
}

/// What a reload applied.
#[derive(Debug, Clone)]
pub struct ReloadOutcome {
    /// The configuration version now in force.
    pub version: u64,
}

/// Start one of the daemon's threads (`xtiond-NAME`).
fn spawn(
    name: &'static str,
    f: impl FnOnce() -> Result<(), DaemonError> + Send + 'static,
) -> Result<JoinHandle<Result<(), DaemonError>>, DaemonError> {
    std::thread::Builder::new()
        .name(format!("xtiond-{name}"))
        .spawn(f)
        .map_err(|e| DaemonError::Spawn(name, e))
}

/// Wait until the thread in `handle` says its services exist; if it cannot make them, its
/// error (the thread is joined: it has ended).
fn started<M: Into<Result<(), DaemonError>>>(
    ready: std::sync::mpsc::Receiver<M>,
    handle: &mut Option<JoinHandle<Result<(), DaemonError>>>,
    name: &'static str,
) -> Result<(), DaemonError> {
    match ready.recv() {
        Ok(m) => m.into(),
        Err(_) => Err(match handle.take().map(|h| h.join()) {
            Some(Ok(Err(e))) => e,
            _ => DaemonError::Panicked(name),
        }),
    }
}

/// A running daemon.
pub struct Daemon {
    shared: Arc<Shared>,
    grab: Option<JoinHandle<Result<(), DaemonError>>>,
    worker: Option<JoinHandle<Result<(), DaemonError>>>,
    supervisor: Option<JoinHandle<Result<(), DaemonError>>>,
    ui: Option<crate::ui::Server>,
}

impl Daemon {
    /// Validate the configuration, create the services and start the threads. Returns once the
    /// services exist (clients may connect), not waiting for the camera.
    pub fn start(cfg: Config, opts: Options) -> Result<Daemon, DaemonError> {
        cfg.validate()
            .map_err(|e| crate::camera::CameraError::Open {
                uri: cfg.camera.uri.clone(),
                reason: e.to_string(),
            })?;
        iceoryx_log::install();
        // The operator page's port first: a taken port fails the start before any thread runs.
        let ui_listener = cfg.ui.address()?.map(crate::ui::bind).transpose()?;
        xtiond_client::transport::cleanup_dead_nodes(&cfg.ipc);
        // Services a crash left unreadable: removed (no living process uses them) or named.
        xtiond_client::transport::state::repair_services(&cfg.ipc)?;
        // After the cleanup (a crashed daemon's segments are gone), before anything is made.
        resources::check(&cfg)?;
        // The models here, before any thread: the pipeline never reads a file.
        let models = models::Models::load_now(&cfg.classify)?;
        let shared = Arc::new(Shared::new(cfg, models, opts.clone()));
        // From here on a failed start drops `d`, which stops and joins the threads started so
        // far: their ports and services are removed before the error is returned.
        let mut d = Daemon {
            shared: shared.clone(),
            grab: None,
            worker: None,
            supervisor: None,
            ui: None,
        };
        // The worker creates the detection services; wait until it has, so clients can open them.
        let (tx, rx) = std::sync::mpsc::channel();
        let s = shared.clone();
        d.worker = Some(spawn("pipeline", move || worker::run(s, tx))?);
        started(rx, &mut d.worker, "pipeline")?;
        // Likewise the supervisor's control and status services: a request sent before the
        // server exists would be lost.
        let (tx, rx) = std::sync::mpsc::channel();
        let s = shared.clone();
        d.supervisor = Some(spawn("supervisor", move || supervisor::run(s, tx))?);
        started(rx, &mut d.supervisor, "supervisor")?;
        // And the grab thread's frames publisher: a daemon that cannot publish frames has not
        // started (it exits non-zero, so that systemd restarts it).
        let (tx, rx) = std::sync::mpsc::channel();
        let s = shared.clone();
        d.grab = Some(spawn("grab", move || grab::run(s, tx))?);
        started(rx, &mut d.grab, "grab")?;
        let ui_host: Arc<dyn crate::ui::Host> = shared.clone();
        let (ipc, names) = (shared.config().ipc, shared.config().ui.hosts);
        if let Some(l) = ui_listener {
            d.ui = Some(crate::ui::Server::start(l, ipc, ui_host, names)?);
        }
        Ok(d)
    }

    /// A client of this daemon's services, for commands that run a daemon and read it in the
    /// same process (`demo`, the benchmarks), retrying until `timeout` while the services come
    /// up. A daemon that has already ended (a recording with no intact frame) gives its own
    /// error, not the client's "no daemon is publishing it".
    pub fn client(
        &self,
        timeout: std::time::Duration,
    ) -> Result<xtiond_client::client::Client, DaemonError> {
        let ipc = self.shared.config().ipc;
        let deadline = std::time::Instant::now() + timeout;
        loop {
            match xtiond_client::client::Client::builder(&ipc).connect() {
                Ok(c) => return Ok(c),
                Err(e) => {
                    let ended = self.drained() || self.shared.worker_done.load(Ordering::SeqCst);
                    if ended || std::time::Instant::now() >= deadline {
                        return Err(match self.shared.input_error() {
                            Some(why) => DaemonError::Input(why),
                            None => e.into(),
                        });
                    }
                    if !matches!(e, xtiond_client::transport::IpcError::NotRunning { .. }) {
                        return Err(e.into());
                    }
                }
            }
            std::thread::sleep(std::time::Duration::from_millis(20));
        }
    }

    /// Where the operator page listens, if it is on (`ui.listen`).
    pub fn ui_addr(&self) -> Option<std::net::SocketAddr> {
        self.ui.as_ref().map(|u| u.addr())
    }

    /// PNG pictures the operator page encoded so far (at most one per frame).
    pub fn ui_pictures_encoded(&self) -> u64 {
        self.ui.as_ref().map_or(0, |u| u.pictures_encoded())
    }

    /// Pictures handed to the operator page so far (0 while no page is open).
    pub fn ui_scenes(&self) -> u64 {
        self.shared.ui.scenes_built()
    }

    /// The pipeline thread's time per picture for the page: (mean, max), µs.
    pub fn ui_scene_time_us(&self) -> (f64, f64) {
        self.shared.ui.build_time_us()
    }

    /// Ask every thread to stop (returns at once; `join` waits).
    pub fn stop(&self) {
        self.shared.stop.store(true, Ordering::SeqCst);
    }

    /// True once the grab thread has ended (end of a non-looping recording, or `max_frames`).
    pub fn input_finished(&self) -> bool {
        self.shared.grab_done.load(Ordering::SeqCst)
    }

    /// True once every frame grabbed has been processed or counted as dropped.
    pub fn drained(&self) -> bool {
        self.input_finished() && self.shared.worker_done.load(Ordering::SeqCst)
    }

    /// The counters so far.
    pub fn report(&self) -> Report {
        self.shared.report()
    }

    /// The live configuration.
    pub fn config(&self) -> Config {
        self.shared.config()
    }

    /// Reload: check `next` completely first (ranges; keys that cannot change at run time,
    /// named; the model files it names, loaded off the pipeline thread within a deadline; the
    /// whole pipeline on a recent frame), then apply it from the next frame; on any error the
    /// old configuration stays and the error says why.
    pub fn reload(&self, next: Config) -> Result<ReloadOutcome, DaemonError> {
        self.reload_until(next, &|| false)
    }

    /// As [`Daemon::reload`]; `cancel` returning true ends the checks early (refused).
    pub fn reload_until(
        &self,
        next: Config,
        cancel: &dyn Fn() -> bool,
    ) -> Result<ReloadOutcome, DaemonError> {
        let version = self
            .shared
            .propose(next, cancel)
            .map_err(DaemonError::Refused)?;
        tracing::info!(version, "configuration reloaded");
        Ok(ReloadOutcome { version })
    }

    /// Record an error in the status (`last_error`), e.g. a refused reload.
    pub fn set_error(&self, e: &str) {
        self.shared.set_error(e);
    }

    /// Wait for the threads and return what they did: the grab thread ends by itself at the
    /// end of its input; the others end when asked to (`stop`) or when input ended and the
    /// pipeline has drained. An input that ended for good (a recording with no intact frame)
    /// is an error.
    pub fn join(mut self) -> Result<Report, DaemonError> {
        let g = self.grab.take().map(|h| h.join());
        if !matches!(g, Some(Ok(Ok(())))) {
            self.stop();
        }
        let w = self.worker.take().map(|h| h.join());
        self.stop();
        let s = self.supervisor.take().map(|h| h.join());
        if let Some(ui) = self.ui.take() {
            ui.join();
        }
        match g {
            Some(Err(_)) => return Err(DaemonError::Panicked("grab")),
            Some(Ok(Err(e))) => return Err(e),
            _ => {}
        }
        match w {
            Some(Err(_)) => return Err(DaemonError::Panicked("pipeline")),
            Some(Ok(Err(e))) => return Err(e),
            _ => {}
        }
        match s {
            Some(Err(_)) => return Err(DaemonError::Panicked("supervisor")),
            Some(Ok(Err(e))) => return Err(e),
            _ => {}
        }
        if let Some(e) = self.shared.input_error() {
            return Err(DaemonError::Input(e));
        }
        Ok(self.shared.report())
    }
}

impl Drop for Daemon {
    fn drop(&mut self) {
        self.stop();
        if self.grab.is_none() {
            // A start that failed before the grab thread ran: nothing more will come for
            // the pipeline to wait for.
            self.shared.grab_done.store(true, Ordering::SeqCst);
        }
        for h in [self.grab.take()].into_iter().flatten() {
            let _ = h.join();
        }
        for h in [self.worker.take(), self.supervisor.take()]
            .into_iter()
            .flatten()
        {
            let _ = h.join();
        }
        if let Some(ui) = self.ui.take() {
            ui.join();
        }
    }
}
