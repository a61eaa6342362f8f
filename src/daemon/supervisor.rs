//! The supervisor: serves control requests (get/set parameters, [`super::control`]: it never
//! waits for a change to be checked), publishes status about 5 times a second (rates over the
//! last second), and speaks systemd's notify protocol (READY once the services are up, WATCHDOG
//! only while the grab and pipeline threads are alive and the pipeline is not stuck — it
//! processes frames whenever the camera delivers them — STATUS lines, STOPPING). A slow change
//! costs none of these their schedule.

use super::shared::Shared;
use super::DaemonError;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::{Duration, Instant};
use xtiond_client::transport::control::ControlServer;
use xtiond_client::transport::status::StatusPublisher;

pub fn run(
    shared: Arc<Shared>,
    ready: std::sync::mpsc::Sender<Result<(), DaemonError>>,
) -> Result<(), DaemonError> {
    let _span = tracing::info_span!("supervisor").entered();
    let cfg = shared.config();
    let node = xtiond_client::transport::node(&cfg.ipc, "xtiond-supervisor")?;
    let control = ControlServer::create(&node, &cfg.ipc)?;
    let status = StatusPublisher::create(&node, &cfg.ipc)?;
    let mut control = super::control::Control::new(control, shared.clone())?;
    let _ = ready.send(Ok(()));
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
    let mut progress = Progress::new();
    loop {
        let done = shared.stopping()
            || (shared.grab_done.load(Ordering::SeqCst)
                && shared.worker_done.load(Ordering::SeqCst));
        control.poll(&shared)?;
        progress.update(&shared);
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
            if last_ping.elapsed() >= period
                && healthy(&shared, period * 2)
                && !shared.pipeline_stuck()
            {
                let _ = sd_notify::notify(&[sd_notify::NotifyState::Watchdog]);
                last_ping = Instant::now();
            }
        }
        if done {
            break;
        }
        control.idle(Duration::from_millis(10));
    }
    control.close(&shared);
    if shared.opts.systemd {
        let _ = sd_notify::notify(&[sd_notify::NotifyState::Stopping]);
    }
    Ok(())
}

/// Whether the pipeline processes the frames the camera delivers: stuck when the camera has
/// been streaming for [`STUCK`] without a frame processed (frames not published, not
/// received, or all failing). Said once in the log and in status `last_error` when it starts
/// and when it ends.
struct Progress {
    processed: u64,
    since: Instant,
    stuck: bool,
}

/// See [`Progress`] and `Status::pipeline_stuck`.
const STUCK: Duration = Duration::from_millis(xtiond_client::transport::status::PIPELINE_STUCK_MS);

impl Progress {
    fn new() -> Self {
        Progress {
            processed: 0,
            since: Instant::now(),
            stuck: false,
        }
    }

    fn update(&mut self, shared: &Shared) {
        use xtiond_client::transport::status::DeviceState;
        let r = shared.report();
        let streaming = shared.device_state.load(Ordering::SeqCst) == DeviceState::Streaming as u32;
        if !streaming || r.frames_processed != self.processed {
            self.processed = r.frames_processed;
            self.since = Instant::now();
        }
        let stuck = self.since.elapsed() >= STUCK;
        if stuck && !self.stuck {
            let why = format!(
                "pipeline stuck: no frame processed for {:.0} s while the camera streams ({} \
                 published, {} dropped in the pipeline, {} failed); watchdog pings stopped",
                self.since.elapsed().as_secs_f64(),
                r.frames_in,
                r.frames_dropped_pipeline,
                r.frames_failed
            );
            tracing::error!("{why}");
            shared.set_stuck(Some(why));
        } else if !stuck && self.stuck {
            tracing::info!("pipeline processing frames again");
            shared.set_stuck(None);
        }
        self.stuck = stuck;
    }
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
