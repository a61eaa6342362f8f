//! The supervisor: answers control requests (get/set parameters), publishes status about once
//! 5 times a second (rates over the last second), and speaks systemd's notify protocol (READY once the services are up, WATCHDOG
//! only while the grab and pipeline threads are alive, STATUS lines, STOPPING).

use super::shared::Shared;
use super::DaemonError;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use xtiond_client::transport::control::{ControlServer, OP_GET, OP_SET};
use xtiond_client::transport::status::StatusPublisher;

pub fn run(shared: Arc<Shared>, ready: std::sync::mpsc::Sender<()>) -> Result<(), DaemonError> {
    let _span = tracing::info_span!("supervisor").entered();
    let cfg = shared.config();
    let node = xtiond_client::transport::node(&cfg.ipc, "xtiond-supervisor")?;
    let control = ControlServer::create(&node, &cfg.ipc)?;
    let status = StatusPublisher::create(&node, &cfg.ipc)?;
    let _ = ready.send(());
    let watchdog = if shared.opts.systemd {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Ready]);
        sd_notify::watchdog_enabled().map(|d| d / 2)
    } else {
        None
    };
    let mut history = std::collections::VecDeque::new();
    let mut last_status = Instant::now() - Duration::from_secs(2);
    let mut last_ping = Instant::now();
    let mut last_sd_status = Instant::now() - Duration::from_secs(2);
    loop {
        let done = shared.stopping()
            || (shared.grab_done.load(Ordering::SeqCst)
                && shared.worker_done.load(Ordering::SeqCst));
        control.serve(|op, text| handle(&shared, op, text))?;
        status.update_connections();
        if last_status.elapsed() >= Duration::from_millis(200) || done {
            let s = shared.status(&mut history);
            status.publish(&s)?;
            last_status = Instant::now();
            if shared.opts.systemd && (last_sd_status.elapsed() >= Duration::from_secs(1) || done) {
                last_sd_status = Instant::now();
                let line = format!(
                    "{:?}: {:.1} fps in, {:.1} out, {} dropped, p99 {} us",
                    s.state(),
                    s.fps_in,
                    s.fps_out,
                    s.frames_dropped_pipeline + s.frames_failed,
                    s.latency_p99_us
                );
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Status(&line)]);
            }
        }
        if let Some(period) = watchdog {
            if last_ping.elapsed() >= period && healthy(&shared, period * 2) {
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                last_ping = Instant::now();
            }
        }
        if done {
            break;
        }
        std::thread::sleep(Duration::from_millis(10));
    }
    if shared.opts.systemd {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    }
    Ok(())
}

/// Both worker threads went round their loops recently (a stalled camera still loops: the grab
/// has a timeout; a wedged thread does not, and then systemd restarts us).
fn healthy(shared: &Shared, within: Duration) -> bool {
    let now = xtiond_client::frame::mono_now_ns();
    let w = within.as_nanos() as u64 + 3_000_000_000;
    let g = now.saturating_sub(shared.grab_heartbeat.load(Ordering::Relaxed)) < w
        || shared.grab_done.load(Ordering::SeqCst);
    let p = now.saturating_sub(shared.worker_heartbeat.load(Ordering::Relaxed)) < w;
    g && p
}

fn handle(shared: &Shared, op: u32, text: &str) -> (bool, u64, String) {
    let version = shared.config_version.load(Ordering::SeqCst);
    match op {
        OP_GET => {
            let key = text.trim();
            match shared
                .config()
                .get(if key.is_empty() { None } else { Some(key) })
            {
                Ok(v) => (true, version, v),
                Err(e) => (false, version, e.to_string()),
            }
        }
        OP_SET => match shared.set_config(text) {
            Ok((v, cfg)) => {
                let mut out = String::new();
                for line in text.lines().filter(|l| l.contains('=')) {
                    let k = line.split('=').next().unwrap_or("").trim();
                    out.push_str(&format!("{k} = {}\n", cfg.get(Some(k)).unwrap_or_default()));
                }
                tracing::info!(
                    version = v,
                    "parameters changed: {}",
                    text.replace('\n', ", ")
                );
                (true, v, out)
            }
            Err(reason) => (false, version, reason),
        },
        other => (false, version, format!("unknown control op {other}")),
    }
}
