//! `xtiond run`: the daemon, until SIGINT/SIGTERM (or the end of a non-looping recording).
//!
//! - SIGTERM / SIGINT: the daemon finishes the frame in hand, releases the camera, withdraws
//!   its services and exits (measured well within 2 s: `tests/e2e/daemon_signals.rs`).
//! - SIGHUP: reload `--config` (with the command line's `--set` and overrides applied again). A file
//!   that does not load or validate, that is empty or leaves out a key the running file sets,
//!   that changes a key fixed at start (`camera.uri`, `ipc.*`, `ui.*`), whose model does not
//!   load, or with which the pipeline fails on a recent frame, changes nothing: the old
//!   configuration stays and the log (and status `last_error`) says why. Under systemd
//!   (`ExecReload=kill -HUP $MAINPID`) it notifies RELOADING=1, then READY=1.

use anyhow::Context;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use xtiond::config::Config;
use xtiond::daemon::{Daemon, Options};

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    pub cfg: super::args::ConfigArgs,
    #[command(flatten)]
    pub device: super::args::DeviceArgs,
    /// Camera serial number: open the OpenNI2 device with this serial (found again after a
    /// replug). Overrides `camera.serial` (the template unit `xtiond@SERIAL` passes it).
    #[arg(long)]
    pub serial: Option<String>,
    #[command(flatten)]
    pub ipc: super::args::IpcArgs,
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
static RELOAD: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

extern "C" fn on_hangup(_: libc::c_int) {
    RELOAD.store(true, Ordering::SeqCst);
}

/// Route SIGINT and SIGTERM to a flag the caller polls.
pub fn install_signal_handlers() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
}

/// Route SIGHUP to the reload flag (`xtiond run` only: elsewhere SIGHUP keeps its default).
fn install_reload_handler() {
    // SAFETY: the handler only stores to an atomic, which is async-signal-safe.
    unsafe {
        libc::signal(libc::SIGHUP, on_hangup as *const () as libc::sighandler_t);
    }
}

/// A client of `daemon`, started in this process (`demo`, `bench pipeline`, `bench soak`). A
/// daemon that ended before the client could connect (an unplayable recording, on a busy
/// machine) is joined and its own error returned, which says why better than the client's.
pub fn client_beside(daemon: Daemon) -> anyhow::Result<(Daemon, xtiond_client::client::Client)> {
    match daemon.client(std::time::Duration::from_secs(5)) {
        Ok(c) => Ok((daemon, c)),
        Err(e) => {
            daemon.stop();
            daemon.join()?;
            Err(e.into())
        }
    }
}

pub fn stop_requested() -> bool {
    STOP.load(Ordering::SeqCst)
}

/// `--config`, then `--set`, then this command's own flags (they win), validated.
pub fn load_config(args: &Args) -> anyhow::Result<Config> {
    let mut cfg = args.cfg.load()?;
    if let Some(d) = &args.device.device {
        cfg.camera.uri = d.clone();
    }
    if let Some(m) = &args.model {
        cfg.classify.model = Some(m.clone());
    }
    if let Some(u) = &args.ui {
        cfg.ui.listen = Some(u.clone());
    }
    if let Some(s) = &args.serial {
        cfg.camera.serial = s.clone();
    }
    args.ipc.apply(&mut cfg.ipc);
    cfg.validate()?;
    Ok(cfg)
}

/// The dotted keys the `--config` file sets (none without one).
fn file_keys(args: &Args) -> anyhow::Result<Vec<String>> {
    let Some(p) = &args.cfg.config else {
        return Ok(Vec::new());
    };
    let text = xtiond::formats::file::read_regular_text(p, xtiond::formats::file::MAX_CONFIG_BYTES)
        .with_context(|| format!("cannot read config file {}", p.display()))?;
    Ok(Config::keys_in(&text))
}

/// The configuration a reload would apply, and the keys its file sets. Refused: a file that
/// does not load or validate, an empty file, and a file that leaves out a key the running
/// file sets (a file caught half-written would otherwise put keys back to their defaults).
fn reload_config(args: &Args, running_keys: &[String]) -> anyhow::Result<(Config, Vec<String>)> {
    let cfg = load_config(args)?;
    let keys = file_keys(args)?;
    if let Some(p) = &args.cfg.config {
        if keys.is_empty() {
            anyhow::bail!(
                "config file {} sets no key (empty?); a reload needs the whole configuration",
                p.display()
            );
        }
        let missing: Vec<String> = running_keys
            .iter()
            .filter(|k| !keys.contains(k))
            .map(|k| format!("`{k}`"))
            .collect();
        if !missing.is_empty() {
            anyhow::bail!(
                "config file {} leaves out {} that the running configuration's file sets ({}): a \
                 reload never puts a key back to its default by omission (write the value, or \
                 restart the daemon)",
                p.display(),
                if missing.len() == 1 { "a key" } else { "keys" },
                missing.join(", ")
            );
        }
    }
    Ok((cfg, keys))
}

/// SIGHUP: load the file again and apply it, or keep the old configuration and say why.
/// A SIGTERM meanwhile ends the checks (refused) so that the daemon stops at once.
fn reload(args: &Args, daemon: &Daemon, systemd: bool, running_keys: &mut Vec<String>) {
    if systemd {
        let mut states = vec![sd_notify::NotifyState::Reloading];
        states.extend(sd_notify::NotifyState::monotonic_usec_now().ok());
        let _ = sd_notify::notify(&states);
    }
    let result = reload_config(args, running_keys).and_then(|(cfg, keys)| {
        let out = daemon.reload_until(cfg, &stop_requested)?;
        Ok((out, keys))
    });
    match result {
        Ok((out, keys)) => {
            *running_keys = keys;
            let file = args
                .cfg
                .config
                .as_ref()
                .map(|p| p.display().to_string())
                .unwrap_or_else(|| "(no --config: defaults)".into());
            tracing::info!(
                version = out.version,
                "SIGHUP: configuration reloaded from {file}"
            );
        }
        Err(e) => {
            let line = format!("reload refused, the old configuration stays: {e:#}");
            tracing::error!("SIGHUP: {line}");
            daemon.set_error(&line);
        }
    }
    if systemd {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
    }
}

pub fn run(args: Args) -> anyhow::Result<()> {
    let cfg = load_config(&args)?;
    let mut running_keys = file_keys(&args)?;
    install_signal_handlers();
    install_reload_handler();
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
        if RELOAD.swap(false, Ordering::SeqCst) {
            reload(&args, &daemon, systemd, &mut running_keys);
        }
        std::thread::sleep(std::time::Duration::from_millis(20));
    }
    let stopping = std::time::Instant::now();
    daemon.stop();
    let report = daemon.join()?;
    tracing::info!(
        stop_ms = stopping.elapsed().as_millis() as u64,
        "stopped: {} frames produced, {} in, {} processed, {} dropped in the pipeline, {} failed, {} lost by the device, {} corrupt, {} stalls, {} reconnects",
        report.frames_produced(),
        report.frames_in,
        report.frames_processed,
        report.frames_dropped_pipeline,
        report.frames_failed,
        report.frames_dropped_device,
        report.frames_corrupt,
        report.stalls,
        report.reconnects
    );
    Ok(())
}
