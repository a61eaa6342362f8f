//! The client a robot controller uses: wait for detections with a timeout, label names,
//! status, get and set parameters; and the daemon's comings and goings (gone, back,
//! restarted), handled by the client itself.
//!
//! ```no_run
//! use std::time::Duration;
//! use xtiond_client::client::{Client, Event};
//!
//! let cfg = xtiond_client::IpcConfig::default();
//! let client = Client::builder(&cfg).wait_for_daemon(Duration::from_secs(5)).connect().unwrap();
//! loop {
//!     match client.next(Duration::from_secs(1)).unwrap() {
//!         Some(Event::Detections(d)) => {
//!             for o in d.objects() {
//!                 println!("{} at {:?}", client.label_name(o.label_id), o.position);
//!             }
//!         }
//!         Some(Event::Gone { reason, .. }) => eprintln!("daemon gone ({reason:?}): stop the arm"),
//!         Some(Event::Back) => eprintln!("daemon back"),
//!         Some(Event::Restarted { pid }) => eprintln!("a new daemon, pid {pid}: tracks start again"),
//!         None => {} // nothing within the timeout
//!     }
//! }
//! ```

mod labels;
mod liveness;
mod params;

pub use liveness::{DaemonState, GoneReason};
pub use params::{get_parameter, set_parameters, Applied, ControlError, Refusal};

use crate::transport::detections::{
    Detections, DetectionsSubscriber, LABEL_UNCLASSIFIED, LABEL_UNKNOWN,
};
use crate::transport::status::{Status, StatusSubscriber};
use crate::transport::{client_node, IpcError};
use crate::IpcConfig;
use iceoryx2::prelude::*;
use labels::LabelCache;
use liveness::{Change, Liveness};
use std::cell::{Cell, RefCell};
use std::time::{Duration, Instant};

/// How long [`Client::wait`] waits for the label table that a message's ids refer to, once
/// per table version (the default of [`ClientBuilder::labels_wait`]).
pub const LABELS_WAIT: Duration = Duration::from_millis(500);

/// The default of [`ClientBuilder::silence`]: 5 status periods.
pub const SILENCE: Duration = Duration::from_millis(1000);

/// A status is the daemon's current one for this long after it arrived (it publishes one
/// every 200 ms).
const STATUS_FRESH: Duration = Duration::from_millis(1000);

/// The longest a waiting client sleeps before it looks at the status again.
const POLL: Duration = Duration::from_millis(100);

/// How often a client whose daemon had no status service yet tries to open it again.
const STATUS_RETRY: Duration = Duration::from_millis(500);

pub use crate::transport::detections::Object;

/// How to connect a [`Client`]: [`Client::builder`], then options, then
/// [`ClientBuilder::connect`].
///
/// ```no_run
/// # use std::time::Duration;
/// # use xtiond_client::{Client, IpcConfig};
/// let client = Client::builder(&IpcConfig::default())
///     .wait_for_daemon(Duration::from_secs(10)) // it may still be starting
///     .silence(Duration::from_millis(500))
///     .connect()?;
/// # Ok::<(), xtiond_client::IpcError>(())
/// ```
#[derive(Debug, Clone, PartialEq)]
#[must_use = "a builder connects nothing until `connect`"]
pub struct ClientBuilder {
    cfg: IpcConfig,
    silence: Duration,
    labels_wait: Duration,
    wait_for_daemon: Duration,
}

impl ClientBuilder {
    /// No detections and no status for this long: the daemon is reported gone
    /// ([`Event::Gone`] with [`GoneReason::Silent`]). The daemon publishes status 5 times a
    /// second, detections once per frame, so anything much above 200 ms works; the default is
    /// [`SILENCE`]. A daemon whose process died, or that stopped, is reported gone sooner
    /// (about 100–200 ms), from iceoryx2's own view of its node.
    pub fn silence(mut self, silence: Duration) -> Self {
        self.silence = silence;
        self
    }

    /// How long a message is held back for the label table its ids refer to (default
    /// [`LABELS_WAIT`]).
    pub fn labels_wait(mut self, wait: Duration) -> Self {
        self.labels_wait = wait;
        self
    }

    /// Retry until `timeout` while no daemon has its services up (for clients that start
    /// together with the daemon). The default, zero, fails at once with
    /// [`IpcError::NotRunning`].
    pub fn wait_for_daemon(mut self, timeout: Duration) -> Self {
        self.wait_for_daemon = timeout;
        self
    }

    /// Connect to the daemon's services.
    pub fn connect(&self) -> Result<Client, IpcError> {
        let deadline = Instant::now() + self.wait_for_daemon;
        loop {
            match self.connect_once() {
                Err(IpcError::NotRunning { .. }) if Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(50))
                }
                r => return r,
            }
        }
    }

    fn connect_once(&self) -> Result<Client, IpcError> {
        let cfg = &self.cfg;
        let node = client_node(
            cfg,
            &format!("xtiond-client-{}", std::process::id()),
            crate::transport::detections::SERVICE,
        )?;
        // Labels first: the table (history 1) is then on its way before any detections.
        let labels = LabelCache::open(&node, cfg)?;
        let detections = DetectionsSubscriber::open(&node, cfg)?;
        let status = open_status(&node, cfg)?;
        Ok(Client {
            detections,
            status: RefCell::new(status),
            status_retry_at: Cell::new(Instant::now() + STATUS_RETRY),
            labels: RefCell::new(labels),
            liveness: RefCell::new(Liveness::new(self.silence, Instant::now())),
            last_status: Cell::new(None),
            pending: Cell::new(None),
            labels_wait: Cell::new(self.labels_wait),
            cfg: cfg.clone(),
            node,
        })
    }
}

/// What [`Client::next`] returns.
// One message, copied (as `Client::wait` returns it): no allocation per message.
#[allow(clippy::large_enum_variant)]
#[derive(Debug, Clone, Copy)]
pub enum Event {
    /// One processed frame's detections; its label ids resolve with [`Client::label_name`].
    Detections(Detections),
    /// The daemon went away: stop relying on the last detections. Reported once; the client
    /// keeps waiting and resumes by itself ([`Event::Back`]).
    Gone {
        reason: GoneReason,
        /// Time since the last message from the daemon.
        silent_for: Duration,
    },
    /// Messages again after [`Event::Gone`] (the same daemon, or a new one: then
    /// [`Event::Restarted`] follows as soon as its status arrives).
    Back,
    /// Another daemon process (a new pid in status): its track ids and label table are its
    /// own, its sequence numbers start at 0. The client already follows its label table.
    Restarted { pid: u32 },
}

/// A connection to a daemon. Not `Send`: use it on the thread that connected (iceoryx2's
/// ports belong to their thread); every thread that needs one connects its own.
pub struct Client {
    detections: DetectionsSubscriber,
    /// Opened at connect, or later if the daemon had not created its status service yet.
    status: RefCell<Option<StatusSubscriber>>,
    status_retry_at: Cell<Instant>,
    labels: RefCell<LabelCache>,
    liveness: RefCell<Liveness>,
    last_status: Cell<Option<(Status, Instant)>>,
    /// A message received while an event was to be returned first.
    pending: Cell<Option<Detections>>,
    labels_wait: Cell<Duration>,
    cfg: IpcConfig,
    node: Node<ipc::Service>,
}

impl Client {
    /// How to connect to the daemon whose services `cfg` names (see [`ClientBuilder`]).
    pub fn builder(cfg: &IpcConfig) -> ClientBuilder {
        ClientBuilder {
            cfg: cfg.clone(),
            silence: SILENCE,
            labels_wait: LABELS_WAIT,
            wait_for_daemon: Duration::ZERO,
        }
    }

    /// The next detections message (a copy of it: 5.3 KB), waiting up to `timeout`; `None` when
    /// none came. The daemon's comings and goings are handled (see [`Client::next`]) but not
    /// reported: a controller that must know when the daemon is gone uses [`Client::next`]
    /// (or [`Client::daemon_state`]).
    ///
    /// Labels before detections: a message is returned only once the label table its ids
    /// refer to (`labels_version`) has arrived from the daemon that sent it, waiting for it up
    /// to [`ClientBuilder::labels_wait`] (the daemon hands a new subscriber the table with its
    /// next message), so [`Client::label_name`] never has to answer `label#N` for it.
    pub fn wait(&self, timeout: Duration) -> Result<Option<Detections>, IpcError> {
        let deadline = Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(Instant::now());
            match self.next(left)? {
                Some(Event::Detections(d)) => return Ok(Some(d)),
                Some(_) if !left.is_zero() => continue,
                _ => return Ok(None),
            }
        }
    }

    /// The next event, waiting up to `timeout`: detections, or a change of the daemon's
    /// state, each change reported once:
    ///
    /// - [`Event::Gone`]: nothing from the daemon for [`ClientBuilder::silence`], or sooner
    ///   when iceoryx2 shows that its process died (SIGKILL, a crash) or that it withdrew
    ///   its services (stopped);
    /// - [`Event::Back`]: messages again after that;
    /// - [`Event::Restarted`]: a status with a new pid (also when a daemon was replaced
    ///   faster than the silence).
    ///
    /// On every restart noticed (a new pid, sequence numbers starting again, or messages
    /// after a silence) the client opens the label table's service again and holds the next
    /// message back until the new daemon's table has arrived: label names always come from
    /// the daemon that sent the message. Across a restart the client needs nothing else: it
    /// receives from the new daemon as soon as that one publishes.
    pub fn next(&self, timeout: Duration) -> Result<Option<Event>, IpcError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(e) = self.take_event()? {
                return Ok(Some(e));
            }
            if let Some(sample) = self.detections.try_receive()? {
                let d = *sample.payload();
                drop(sample);
                let reopen = self
                    .liveness
                    .borrow_mut()
                    .on_detections(d.sequence, Instant::now());
                if reopen {
                    self.reopen_labels()?;
                }
                // A change that came with it is reported first.
                self.pending.set(Some(d));
                continue;
            }
            let now = Instant::now();
            self.liveness
                .borrow_mut()
                .check(now, || self.detections.publisher());
            if let Some(e) = self.take_event()? {
                return Ok(Some(e));
            }
            if now >= deadline {
                return Ok(None);
            }
            let mut wake = deadline.min(now + POLL);
            if let Some(t) = self.liveness.borrow().next_check_at(now) {
                wake = wake.min(t);
            }
            self.detections
                .wait_notified(wake.saturating_duration_since(now))?;
        }
    }

    /// A change, else the message held back (its label table awaited), after the status.
    fn take_event(&self) -> Result<Option<Event>, IpcError> {
        self.poll_status()?;
        if let Some(c) = self.liveness.borrow_mut().pop() {
            return Ok(Some(match c {
                Change::Gone { reason, silent_for } => Event::Gone { reason, silent_for },
                Change::Back => Event::Back,
                Change::Restarted { pid } => Event::Restarted { pid },
            }));
        }
        if let Some(d) = self.pending.take() {
            self.labels
                .borrow_mut()
                .ensure(d.labels_version, self.labels_wait.get())?;
            return Ok(Some(Event::Detections(d)));
        }
        Ok(None)
    }

    /// Take the newest status, if one arrived, and what it says about the daemon.
    fn poll_status(&self) -> Result<(), IpcError> {
        let mut sub = self.status.borrow_mut();
        if sub.is_none() && Instant::now() >= self.status_retry_at.get() {
            self.status_retry_at.set(Instant::now() + STATUS_RETRY);
            *sub = open_status(&self.node, &self.cfg)?;
        }
        let Some(sub) = sub.as_ref() else {
            return Ok(());
        };
        if let Some(s) = sub.latest()? {
            let now = Instant::now();
            self.last_status.set(Some((s, now)));
            let reopen = self.liveness.borrow_mut().on_status(s.pid, now);
            if reopen {
                self.reopen_labels()?;
            }
        }
        Ok(())
    }

    fn reopen_labels(&self) -> Result<(), IpcError> {
        tracing::info!("the daemon may have been restarted: taking its label table anew");
        self.labels.borrow_mut().reopen(&self.node, &self.cfg)
    }

    /// The daemon as this client last saw it (updated by [`Client::next`], [`Client::wait`]
    /// and [`Client::status`]).
    pub fn daemon_state(&self) -> DaemonState {
        self.liveness.borrow().state()
    }

    /// The daemon's pid, from its last status (None before the first).
    pub fn daemon_pid(&self) -> Option<u32> {
        self.liveness.borrow().pid()
    }

    /// Change [`ClientBuilder::silence`].
    pub fn set_silence(&self, silence: Duration) {
        self.liveness.borrow_mut().set_silence(silence);
    }

    /// Label name for an object's `label_id`.
    pub fn label_name(&self, id: i32) -> String {
        if id < 0 {
            return label_name_in(&[], id);
        }
        let mut l = self.labels.borrow_mut();
        let _ = l.refresh();
        label_name_in(l.names(), id)
    }

    /// All label names known so far.
    pub fn labels(&self) -> Vec<String> {
        let mut l = self.labels.borrow_mut();
        let _ = l.refresh();
        l.names().to_vec()
    }

    /// The version of the label table held (0 before the first; versions start at 1 with
    /// every daemon).
    pub fn labels_version(&self) -> u32 {
        let mut l = self.labels.borrow_mut();
        let _ = l.refresh();
        l.version()
    }

    /// The daemon's current status: the last one received if it is recent (the daemon sends
    /// 5 a second), else the next, waiting up to `timeout` (`IpcError::Timeout` when none
    /// comes: the daemon is not running).
    pub fn status(&self, timeout: Duration) -> Result<Status, IpcError> {
        let deadline = Instant::now() + timeout;
        loop {
            // Waiting for a status: open its service as soon as the daemon has made it (a
            // client connected to a daemon that was still starting has none yet).
            if self.status.borrow().is_none() {
                self.status_retry_at.set(Instant::now());
            }
            self.poll_status()?;
            if let Some((s, at)) = self.last_status.get() {
                if at.elapsed() < STATUS_FRESH {
                    return Ok(s);
                }
            }
            if Instant::now() >= deadline {
                return Err(IpcError::Timeout(timeout));
            }
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}

/// The status service, if the daemon has created it yet (it does so in another thread than
/// the detections).
fn open_status(
    node: &Node<ipc::Service>,
    cfg: &IpcConfig,
) -> Result<Option<StatusSubscriber>, IpcError> {
    match StatusSubscriber::open(node, cfg) {
        Ok(s) => Ok(Some(s)),
        Err(IpcError::NotRunning { .. }) => Ok(None),
        Err(e) => Err(e),
    }
}

/// The name of `label_id` in a label table's names: "unclassified", "unknown", the name, or
/// `label#N` for an id the table does not have (yet).
pub fn label_name_in(names: &[String], id: i32) -> String {
    match id {
        LABEL_UNCLASSIFIED => "unclassified".into(),
        LABEL_UNKNOWN => "unknown".into(),
        _ => names
            .get(id as usize)
            .cloned()
            .unwrap_or_else(|| format!("label#{id}")),
    }
}

/// One detections message as JSON, label names resolved by `label_name`: the object that
/// `xtiond watch --json` prints per frame (and the operator page's `/api/detections`). Its
/// keys are the message's field names (`docs/ipc.md`, "`watch --json`"): `frame` is the
/// output frame by name ("camera", "table", "base"), `no_plane` a boolean, and each object
/// has its `label` (the name) beside its `label_id`.
pub fn detections_json(d: &Detections, label_name: impl Fn(i32) -> String) -> serde_json::Value {
    let objects: Vec<serde_json::Value> = d
        .objects()
        .iter()
        .map(|o| {
            serde_json::json!({
                "track_id": o.track_id,
                "label_id": o.label_id,
                "label": label_name(o.label_id),
                "probability": o.probability,
                "p_unknown": o.p_unknown,
                "passes": o.passes,
                "position": o.position,
                "yaw": o.yaw,
                "extents": o.extents,
                "box_min": o.box_min,
                "box_max": o.box_max,
                "points": o.points,
                "pixels": o.pixels,
            })
        })
        .collect();
    serde_json::json!({
        "layout": d.layout,
        "frame": crate::transport::detections::frame_name(d.frame),
        "frame_index": d.frame_index,
        "sequence": d.sequence,
        "device_timestamp_us": d.device_timestamp_us,
        "grab_time_ns": d.grab_time_ns,
        "publish_time_ns": d.publish_time_ns,
        "latency_us": d.latency_us,
        "num_objects": d.num_objects,
        "truncated": d.truncated,
        "labels_version": d.labels_version,
        "plane": d.plane,
        "output_from_camera": d.output_from_camera,
        "no_plane": d.no_plane != 0,
        "objects": objects,
    })
}

/// The latest status of a daemon, without a full client. A daemon makes its status service
/// a moment after its detections: while the detections are up and the status is not, this
/// waits for it (up to `timeout`); with neither up, no daemon runs, and that is
/// [`IpcError::NotRunning`] at once.
pub fn read_status(
    node: &Node<ipc::Service>,
    cfg: &IpcConfig,
    timeout: Duration,
) -> Result<Status, IpcError> {
    let deadline = Instant::now() + timeout;
    let sub = loop {
        match StatusSubscriber::open(node, cfg) {
            Err(IpcError::NotRunning { .. })
                if Instant::now() < deadline && daemon_starting(node, cfg) =>
            {
                std::thread::sleep(Duration::from_millis(10))
            }
            r => break r?,
        }
    };
    loop {
        if let Some(s) = sub.latest()? {
            return Ok(s);
        }
        if Instant::now() >= deadline {
            return Err(IpcError::Timeout(timeout));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// True while a daemon's detections service is up (its status service comes a moment later).
fn daemon_starting(node: &Node<ipc::Service>, cfg: &IpcConfig) -> bool {
    crate::transport::channel::MessageSubscriber::<Detections>::open(node, cfg).is_ok()
}
