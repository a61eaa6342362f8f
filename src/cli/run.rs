//! `xtiond run`: the daemon, until SIGINT/SIGTERM (or the end of a non-looping recording).

use anyhow::Context;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};

#[derive(clap::Args)]
pub struct Args {
    /// Configuration file (TOML); defaults apply to keys it leaves out.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Device URI: an OpenNI2 URI (`Dummy`, a USB URI, a serial), an `.oni` file, or an `.xrec`
    /// recording for the fake device. Overrides `camera.uri`.
    #[arg(long)]
    pub device: Option<String>,
    /// Classifier model file. Overrides `classify.model`.
    #[arg(long)]
    pub model: Option<PathBuf>,
    /// Stop after this many frames.
    #[arg(long)]
    pub frames: Option<u64>,
    /// Serve the operator page on HOST:PORT (or a bare PORT on loopback). Overrides `ui.listen`.
    #[arg(long, value_name = "ADDR")]
    pub ui: Option<String>,
    /// Speak systemd's notify protocol (default: when NOTIFY_SOCKET is set).
    #[arg(long)]
    pub systemd: bool,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Route SIGINT and SIGTERM to a flag the caller polls.
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

pub fn load_config(args: &Args) -> anyhow::Result<Config> {
    let mut cfg = match &args.config {
        Some(p) => Config::load(p)?,
        None => Config::default(),
    };
    if let Some(d) = &args.device {
        cfg.camera.uri = d.clone();
    }
    if let Some(m) = &args.model {
        cfg.classify.model = Some(m.clone());
    }
    if let Some(u) = &args.ui {
        cfg.ui.listen = Some(u.clone());
    }
    cfg.validate()?;
    Ok(cfg)
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = load_config(&args)?;
    install_signal_handlers();
    let systemd = args.systemd || std::env::var_os("NOTIFY_SOCKET").is_some();
    let daemon = Daemon::start(
        cfg,
        Options {
            max_frames: args.frames,
            systemd,
        },
    )
    .context("starting the daemon")?;
    while !stop_requested() && !daemon.drained() {
        std::thread::sleep(std::time::Duration::from_millis(50));
    }
    daemon.stop();
    let report = daemon.join()?;
    tracing::info!(
        "stopped: {} frames in, {} processed, {} dropped in the pipeline, {} failed, {} lost by the device, {} stalls, {} reconnects",
        report.frames_in,
        report.frames_processed,
        report.frames_dropped_pipeline,
        report.frames_failed,
        report.frames_dropped_device,
        report.stalls,
        report.reconnects
    );
    Ok(())
}
