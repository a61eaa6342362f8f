//! The bridge: an ordinary client of the daemon (`xtiond-client` over iceoryx2) that
//! republishes every detections message on DDS as it arrives, on one thread:
//!
//! - each detections message: `Detection3DArray`, then `MarkerArray` (and `/tf` camera →
//!   table for a message in the table frame);
//! - once a second, and at once when the daemon goes or comes back: `DiagnosticArray`;
//! - `/tf_static` base → camera at start (from the configuration file) and again whenever the
//!   daemon's `output.base_from_camera` or `output.frame` changes (read from the daemon
//!   itself, `xtiond get`, on every new daemon and every parameter change it reports);
//! - the daemon gone (stopped, killed, hung): its markers are deleted, the status says so;
//!   the client keeps its subscriptions, so the first message of a new daemon is published
//!   like any other, without restarting the bridge.

use crate::dds::{Dds, DdsError};
use crate::diagnostics::{self, Counts, View};
use crate::markers::Markers;
use crate::msgs::builtin_interfaces::Time;
use crate::msgs::geometry_msgs::Transform;
use crate::transforms;
use std::time::{Duration, Instant};
use xtiond::config::{Config, ConfigError};
use xtiond_client::client::{Client, Event};
use xtiond_client::IpcError;

/// How often the status goes out.
pub const STATUS_PERIOD: Duration = Duration::from_secs(1);

/// The longest the loop sleeps before it looks at the clock and the stop flag.
const POLL: Duration = Duration::from_millis(100);

/// How long a parameter read from the daemon may take (it answers a GET at once).
const GET_TIMEOUT: Duration = Duration::from_millis(200);

#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    #[error(transparent)]
    Config(#[from] ConfigError),
    #[error(transparent)]
    Dds(#[from] DdsError),
    #[error("the daemon's services: {0}")]
    Ipc(#[from] IpcError),
}

/// The bridge's state between messages.
struct Bridge<'a> {
    cfg: &'a Config,
    dds: Dds,
    markers: Markers,
    counts: Counts,
    /// Daemon publish → DDS write done of each message since the last status, µs.
    latencies: Vec<u64>,
    /// The base → camera transform last published on `/tf_static`.
    tf_static: Option<Transform>,
    /// (pid, config_version) of the daemon whose parameters were last read.
    params_of: Option<(u32, u64)>,
    /// No reading of them before this (after one failed).
    params_retry_at: Instant,
    /// The daemon's last status and when it came.
    last_status: Option<(xtiond_client::transport::status::Status, Instant)>,
    next_status: Instant,
    silent_since: Option<Instant>,
}

/// Run until `stop()` says so. Errors: the configuration (a `ROS_DOMAIN_ID` out of range),
/// DDS set-up, or a daemon this process may not read (another user's, another layout).
pub fn run(cfg: &Config, stop: &dyn Fn() -> bool) -> Result<(), BridgeError> {
    let domain = cfg.ros2.domain()?;
    let dds = Dds::new(&cfg.ros2, domain)?;
    tracing::info!(
        domain,
        detections = %dds.topics[0],
        markers = %dds.topics[1],
        status = %dds.topics[2],
        networks = ?cfg.ros2.networks,
        "DDS writers ready (ROS 2 {})",
        ros2_client::distributions::COMPILED_ROS_DISTRO
    );
    let mut b = Bridge {
        cfg,
        dds,
        markers: Markers::new(),
        counts: Counts::default(),
        latencies: Vec::with_capacity(64),
        tf_static: None,
        params_of: None,
        params_retry_at: Instant::now(),
        last_status: None,
        next_status: Instant::now(),
        silent_since: None,
    };
    b.publish_tf_static(transforms::base_camera(
        &cfg.output.base_from_camera,
        cfg.output.frame == xtiond::config::OutputFrame::Base,
    ));
    let Some(client) = b.connect(stop)? else {
        return Ok(());
    };
    tracing::info!(prefix = %cfg.ipc.prefix, "connected to the daemon");
    while !stop() {
        let now = Instant::now();
        if now >= b.next_status {
            b.publish_status(Some(&client));
        }
        let wait = b.next_status.saturating_duration_since(now).min(POLL);
        match client.next(wait)? {
            Some(Event::Detections(d)) => {
                b.on_detections(&client, &d);
                // After the frame's messages are out: what a new daemon, or a change of its
                // parameters, means for /tf_static.
                b.follow_parameters(&client);
            }
            Some(Event::Gone { reason, silent_for }) => {
                tracing::warn!(
                    ?reason,
                    ?silent_for,
                    "the daemon is gone: deleting its markers"
                );
                b.counts.gone += 1;
                b.silent_since = Instant::now()
                    .checked_sub(silent_for)
                    .or(Some(Instant::now()));
                if let Some(m) = b.markers.clear(&cfg.ros2.frame_id.camera) {
                    b.publish(|d| d.markers.publish(m).map_err(|e| e.to_string()));
                }
                b.publish_status(Some(&client));
            }
            Some(Event::Back) => {
                tracing::info!("the daemon is back");
                b.silent_since = None;
                b.publish_status(Some(&client));
            }
            Some(Event::Restarted { pid }) => {
                tracing::info!(pid, "a new daemon process");
                b.counts.restarts += 1;
            }
            None => {}
        }
    }
    if let Some(m) = b.markers.clear(&cfg.ros2.frame_id.camera) {
        b.publish(|d| d.markers.publish(m).map_err(|e| e.to_string()));
    }
    Ok(())
}

impl Bridge<'_> {
    /// Connect to the daemon, publishing the status (no daemon) meanwhile. None: stopped first.
    fn connect(&mut self, stop: &dyn Fn() -> bool) -> Result<Option<Client>, BridgeError> {
        let mut said = false;
        loop {
            match Client::builder(&self.cfg.ipc).connect() {
                Ok(c) => return Ok(Some(c)),
                Err(IpcError::NotRunning { service }) => {
                    if !said {
                        tracing::warn!(%service, "no daemon yet; waiting for it");
                        said = true;
                    }
                }
                Err(e) => return Err(e.into()),
            }
            if Instant::now() >= self.next_status {
                self.publish_status(None);
            }
            if stop() {
                return Ok(None);
            }
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    fn on_detections(
        &mut self,
        client: &Client,
        d: &xtiond_client::transport::detections::Detections,
    ) {
        self.counts.received += 1;
        self.silent_since = None;
        let frames = &self.cfg.ros2.frame_id;
        let names = |id: i32| client.label_name(id);
        let array = crate::detections::detection_array(d, frames, &names);
        if self.publish(|x| x.detections.publish(array).map_err(|e| e.to_string())) {
            self.counts.published += 1;
            let now = xtiond_client::frame::wall_now_ns();
            self.latencies
                .push(now.saturating_sub(d.publish_time_ns) / 1000);
        }
        let markers = self.markers.frame(d, frames, &names);
        self.publish(|x| x.markers.publish(markers).map_err(|e| e.to_string()));
        if let Some(tf) = transforms::camera_table(d, frames) {
            self.publish(|x| x.tf.publish(tf).map_err(|e| e.to_string()));
        }
    }

    /// Publish through `f`; a refusal is counted and logged (the first, then every 100th).
    fn publish(&mut self, f: impl FnOnce(&Dds) -> Result<(), String>) -> bool {
        match f(&self.dds) {
            Ok(()) => true,
            Err(e) => {
                self.counts.publish_errors += 1;
                if self.counts.publish_errors % 100 == 1 {
                    tracing::warn!(
                        errors = self.counts.publish_errors,
                        "DDS publish failed: {e}"
                    );
                }
                false
            }
        }
    }

    fn publish_status(&mut self, client: Option<&Client>) {
        self.next_status = Instant::now() + STATUS_PERIOD;
        if let Some(s) = client.and_then(|c| c.status(Duration::ZERO).ok()) {
            self.last_status = Some((s, Instant::now()));
        }
        let view = View {
            prefix: &self.cfg.ipc.prefix,
            daemon: client.map(Client::daemon_state),
            // Once the daemon is gone: its last status (marked stale).
            status: self.last_status.map(|(s, at)| (s, at.elapsed())),
            silent_for: self.silent_since.map(|t| t.elapsed()),
            counts: self.counts,
            latency_us: percentiles(&mut self.latencies),
            domain: self.dds.domain,
            detections_topic: &self.dds.topics[0],
        };
        let a = diagnostics::array(&view);
        self.publish(|x| x.status.publish(a).map_err(|e| e.to_string()));
    }

    /// `/tf_static` with `t`, when it differs from what was published.
    fn publish_tf_static(&mut self, t: Option<Transform>) {
        let Some(t) = t else { return };
        // The daemon reports its parameters at f32 precision: a pose within that of the one
        // published is the same pose.
        if self.tf_static.is_some_and(|p| same_transform(&p, &t)) {
            return;
        }
        let m = transforms::tf_static(t, &self.cfg.ros2.frame_id, Time::now());
        if self.publish(|x| x.tf_static.publish(m).map_err(|e| e.to_string())) {
            tracing::info!(?t, "published /tf_static base → camera");
            self.tf_static = Some(t);
        }
    }

    /// On a new daemon or a parameter change it reports, read its camera pose and output
    /// frame, and publish `/tf_static` again if they changed.
    fn follow_parameters(&mut self, client: &Client) {
        let Ok(s) = client.status(Duration::ZERO) else {
            return;
        };
        let of = Some((s.pid, s.config_version));
        if self.params_of == of || Instant::now() < self.params_retry_at {
            return;
        }
        let get = |key: &str| client.get(Some(key), GET_TIMEOUT).ok();
        let base =
            get("output.base_from_camera").and_then(|t| transforms::parse_base_from_camera(&t));
        let frame = get("output.frame");
        let (Some(base), Some(frame)) = (base, frame) else {
            tracing::warn!("could not read output.base_from_camera and output.frame from the daemon; trying again in 1 s");
            self.params_retry_at = Instant::now() + Duration::from_secs(1);
            return;
        };
        self.params_of = of;
        let is_base = frame.trim().trim_matches('"') == "base";
        self.publish_tf_static(transforms::base_camera(&base, is_base));
    }
}

/// Equal to within 1e-6 in every component.
fn same_transform(a: &Transform, b: &Transform) -> bool {
    let (p, q) = (a.translation, b.translation);
    let (r, s) = (a.rotation, b.rotation);
    [
        p.x - q.x,
        p.y - q.y,
        p.z - q.z,
        r.x - s.x,
        r.y - s.y,
        r.z - s.z,
        r.w - s.w,
    ]
    .iter()
    .all(|d| d.abs() <= 1e-6)
}

/// p50 and p99 of `v`, which is emptied; None when empty.
fn percentiles(v: &mut Vec<u64>) -> Option<(u64, u64)> {
    if v.is_empty() {
        return None;
    }
    v.sort_unstable();
    let at = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
    let p = (at(0.5), at(0.99));
    v.clear();
    Some(p)
}
