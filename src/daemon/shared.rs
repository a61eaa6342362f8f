//! State shared by the daemon's threads: counters (atomics), the live configuration, the
//! latency window.

use super::last_frame::LastFrame;
use super::models::Models;
use super::{Options, Report};
use crate::config::Config;
use crate::ui::Tap;
use std::collections::VecDeque;
use std::sync::atomic::{AtomicBool, AtomicU32, AtomicU64, Ordering};
use std::sync::Mutex;
use std::time::Instant;
use xtiond_client::transport::status::{DeviceState, Status};

#[derive(Default)]
pub struct Counters {
    pub frames_in: AtomicU64,
    pub frames_processed: AtomicU64,
    pub frames_dropped_pipeline: AtomicU64,
    pub frames_failed: AtomicU64,
    pub frames_dropped_device: AtomicU64,
    /// Corrupt frames the camera skipped (never published).
    pub frames_corrupt: AtomicU64,
    pub stalls: AtomicU64,
    pub reconnects: AtomicU64,
}

pub struct Shared {
    pub opts: Options,
    pub stop: AtomicBool,
    pub grab_done: AtomicBool,
    pub worker_done: AtomicBool,
    pub counters: Counters,
    pub device_state: AtomicU32,
    pub copies: AtomicU32,
    /// The last processed frame asked for the table frame and had no support plane.
    pub no_plane: AtomicBool,
    /// The camera streams but the pipeline has processed nothing for a while (the supervisor
    /// judges it; status says it and the watchdog pings stop).
    pub pipeline_stuck: AtomicBool,
    /// Why, while it is (status leads its `last_error` with it).
    stuck_reason: Mutex<String>,
    /// The wait before the next attempt to open a vanished camera (0 while it is open).
    pub reconnect_delay_ms: AtomicU64,
    /// Monotonic ns of the last loop iteration of each thread (watchdog health).
    pub grab_heartbeat: AtomicU64,
    pub worker_heartbeat: AtomicU64,
    /// The configuration in force and the models it names (changed together).
    pub(super) config: Mutex<(Config, Models)>,
    pub config_version: AtomicU64,
    /// Held while a change is checked and applied: one change at a time.
    pub(super) changing: Mutex<()>,
    /// A recent frame for trying a change on (see `last_frame`, `dry_run`).
    pub last_frame: LastFrame,
    /// (monotonic ns at publish, grab→publish latency µs) over the recent past.
    latencies: Mutex<VecDeque<(u64, u32)>>,
    device: Mutex<String>,
    last_error: Mutex<String>,
    /// Why the input ended for good (an unplayable recording), if it did.
    input_error: Mutex<Option<String>>,
    pub started: Instant,
    /// Hands the operator page its pictures (only while a page asks; see `ui::tap`).
    pub ui: Tap,
}

/// The operator page's view of the daemon: the stop flag and the picture tap, nothing else.
impl crate::ui::Host for Shared {
    fn stopping(&self) -> bool {
        Shared::stopping(self)
    }

    fn tap(&self) -> &Tap {
        &self.ui
    }
}

/// Add to `counter` how far `now` is beyond `before` (nothing when it is not): frames a
/// source reports lost or corrupt since last asked, sequence numbers skipped.
pub fn count_excess(counter: &AtomicU64, now: u64, before: u64) {
    if now > before {
        counter.fetch_add(now - before, Ordering::SeqCst);
    }
}

pub(super) fn lock<T>(m: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    m.lock().unwrap_or_else(|p| p.into_inner())
}

impl Shared {
    pub fn new(cfg: Config, models: Models, opts: Options) -> Shared {
        let now = xtiond_client::frame::mono_now_ns();
        Shared {
            opts,
            stop: AtomicBool::new(false),
            grab_done: AtomicBool::new(false),
            worker_done: AtomicBool::new(false),
            counters: Counters::default(),
            device_state: AtomicU32::new(DeviceState::Starting as u32),
            copies: AtomicU32::new(0),
            no_plane: AtomicBool::new(false),
            pipeline_stuck: AtomicBool::new(false),
            stuck_reason: Mutex::new(String::new()),
            reconnect_delay_ms: AtomicU64::new(0),
            grab_heartbeat: AtomicU64::new(now),
            worker_heartbeat: AtomicU64::new(now),
            config: Mutex::new((cfg, models)),
            config_version: AtomicU64::new(0),
            changing: Mutex::new(()),
            last_frame: LastFrame::default(),
            latencies: Mutex::new(VecDeque::new()),
            device: Mutex::new(String::new()),
            last_error: Mutex::new(String::new()),
            input_error: Mutex::new(None),
            started: Instant::now(),
            ui: Default::default(),
        }
    }

    pub fn stopping(&self) -> bool {
        self.stop.load(Ordering::SeqCst)
    }

    /// See [`Shared::pipeline_stuck`] (the field).
    pub fn pipeline_stuck(&self) -> bool {
        self.pipeline_stuck.load(Ordering::SeqCst)
    }

    /// The pipeline is stuck for `reason` (None: it is not).
    pub fn set_stuck(&self, reason: Option<String>) {
        self.pipeline_stuck
            .store(reason.is_some(), Ordering::SeqCst);
        *lock(&self.stuck_reason) = reason.unwrap_or_default();
    }

    pub fn config(&self) -> Config {
        lock(&self.config).0.clone()
    }

    /// The configuration in force and the models it names.
    pub fn config_and_models(&self) -> (Config, Models) {
        lock(&self.config).clone()
    }

    /// What the model in force says of objects it was not taught (`Status::open_world`).
    pub fn open_world(&self) -> u32 {
        use xtiond_client::transport::status::open_world::{CLOSED, NO_MODEL, OPEN};
        match lock(&self.config).1.classifier() {
            None => NO_MODEL,
            Some(c) if c.has_novelty() => OPEN,
            Some(_) => CLOSED,
        }
    }

    pub fn set_state(&self, s: DeviceState) {
        self.device_state.store(s as u32, Ordering::SeqCst);
    }

    pub fn set_device(&self, s: &str) {
        *lock(&self.device) = s.to_string();
    }

    /// The input ended for good because of `s` (the run ends with this error).
    pub fn set_input_error(&self, s: &str) {
        *lock(&self.input_error) = Some(s.to_string());
    }

    /// Why the input ended for good, if it did.
    pub fn input_error(&self) -> Option<String> {
        lock(&self.input_error).clone()
    }

    pub fn set_error(&self, s: &str) {
        *lock(&self.last_error) = s.to_string();
    }

    pub fn record_latency(&self, now_ns: u64, us: u32) {
        let mut l = lock(&self.latencies);
        l.push_back((now_ns, us));
        while l
            .front()
            .is_some_and(|(t, _)| now_ns.saturating_sub(*t) > 1_000_000_000)
            || l.len() > 10_000
        {
            l.pop_front();
        }
    }

    /// The counters now. The pipeline's (processed, dropped, failed) are read before
    /// `frames_in`: a frame is counted in before it is sent, so what the pipeline has done
    /// with never exceeds what came in, even while frames move.
    pub fn report(&self) -> Report {
        let c = &self.counters;
        let frames_processed = c.frames_processed.load(Ordering::SeqCst);
        let frames_dropped_pipeline = c.frames_dropped_pipeline.load(Ordering::SeqCst);
        let frames_failed = c.frames_failed.load(Ordering::SeqCst);
        Report {
            frames_in: c.frames_in.load(Ordering::SeqCst),
            frames_processed,
            frames_dropped_pipeline,
            frames_failed,
            frames_dropped_device: c.frames_dropped_device.load(Ordering::SeqCst),
            frames_corrupt: c.frames_corrupt.load(Ordering::SeqCst),
            stalls: c.stalls.load(Ordering::SeqCst),
            reconnects: c.reconnects.load(Ordering::SeqCst),
        }
    }

    /// A status snapshot. `history` holds earlier (frames in, frames out, instant) samples;
    /// rates are taken over the last second of it.
    pub fn status(&self, history: &mut VecDeque<(u64, u64, Instant)>) -> Status {
        let r = self.report();
        let now = Instant::now();
        history.push_back((r.frames_in, r.frames_processed, now));
        while history.len() > 2 && now.duration_since(history[1].2).as_secs_f32() >= 1.0 {
            history.pop_front();
        }
        let prev = history[0];
        let dt = now.duration_since(prev.2).as_secs_f32().max(1e-3);
        let mut s = Status {
            pid: std::process::id(),
            device_state: self.device_state.load(Ordering::SeqCst),
            uptime_ms: self.started.elapsed().as_millis() as u64,
            frames_in: r.frames_in,
            frames_processed: r.frames_processed,
            frames_dropped_pipeline: r.frames_dropped_pipeline,
            frames_failed: r.frames_failed,
            frames_dropped_device: r.frames_dropped_device,
            stalls: r.stalls,
            reconnects: r.reconnects,
            fps_in: (r.frames_in - prev.0) as f32 / dt,
            fps_out: (r.frames_processed - prev.1) as f32 / dt,
            copies_per_frame: self.copies.load(Ordering::SeqCst),
            no_plane: self.no_plane.load(Ordering::SeqCst) as u32,
            open_world: self.open_world(),
            frames_corrupt: r.frames_corrupt,
            frames_produced: r.frames_produced(),
            reconnect_delay_ms: self.reconnect_delay_ms.load(Ordering::SeqCst) as u32,
            config_version: self.config_version.load(Ordering::SeqCst),
            pipeline_stuck: self.pipeline_stuck() as u32,
            ..Status::default()
        };
        {
            let models = &lock(&self.config).1;
            s.model_sha256 = models.model_sha256();
            s.pose_model_sha256 = models.pose_sha256();
        }
        let mono = xtiond_client::frame::mono_now_ns();
        let mut lat: Vec<u32> = lock(&self.latencies)
            .iter()
            .filter(|(t, _)| mono.saturating_sub(*t) <= 1_000_000_000)
            .map(|(_, us)| *us)
            .collect();
        lat.sort_unstable();
        if !lat.is_empty() {
            s.latency_p50_us = lat[lat.len() / 2];
            s.latency_p99_us =
                lat[((lat.len() as f64 * 0.99).ceil() as usize).clamp(1, lat.len()) - 1];
        }
        s.set_device_name(&lock(&self.device));
        let last = lock(&self.last_error).clone();
        let stuck = lock(&self.stuck_reason).clone();
        s.set_last_error(&match (stuck.is_empty(), last.is_empty()) {
            (true, _) => last,
            (false, true) => stuck,
            (false, false) => format!("{stuck}; last error: {last}"),
        });
        s
    }
}
