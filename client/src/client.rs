//! Client library for robot controllers: subscribe to detections, wait with a timeout, iterate
//! objects, look up label names; read status; get and set parameters.
//!
//! ```no_run
//! let cfg = xtiond_client::IpcConfig::default();
//! let client = xtiond_client::Client::connect(&cfg).unwrap();
//! while let Some(d) = client.wait(std::time::Duration::from_secs(1)).unwrap() {
//!     for o in d.objects() {
//!         println!("{} at {:?}", client.label_name(o.label_id), o.position);
//!     }
//! }
//! ```

use crate::transport::control::{ControlClient, OP_GET, OP_SET};
use crate::transport::detections::{
    Detections, DetectionsSubscriber, LABEL_UNCLASSIFIED, LABEL_UNKNOWN,
};
use crate::transport::labels::LabelsSubscriber;
use crate::transport::status::{Status, StatusSubscriber};
use crate::transport::{node, IpcError};
use crate::IpcConfig;
use iceoryx2::prelude::*;
use std::cell::{Cell, RefCell};
use std::time::{Duration, Instant};

/// How long [`Client::wait`] waits for the label table that a message's ids refer to, once
/// per table version.
pub const LABELS_WAIT: Duration = Duration::from_millis(500);

/// The label table a client holds.
#[derive(Default)]
struct Labels {
    version: u32,
    names: Vec<String>,
    /// False until a table has arrived from the daemon now running (reset when a restarted
    /// daemon is noticed: its version numbers start again).
    fresh: bool,
    /// A version waited for in vain (not waited for again).
    given_up: Option<u32>,
}

pub use crate::transport::detections::Object;

/// A connection to a running daemon.
pub struct Client {
    detections: DetectionsSubscriber,
    labels: LabelsSubscriber,
    label_names: RefCell<Labels>,
    /// The sequence number of the last message (a smaller one: the daemon was restarted).
    last_sequence: Cell<Option<u64>>,
    cfg: IpcConfig,
    node: Node<ipc::Service>,
}

impl Client {
    /// Connect to the daemon's services (fails with `IpcError::NotRunning` if none is up).
    pub fn connect(cfg: &IpcConfig) -> Result<Client, IpcError> {
        let node = node(cfg, &format!("xtiond-client-{}", std::process::id()))?;
        // Labels first: the table (history 1) is then on its way before any detections.
        let labels = LabelsSubscriber::open(&node, cfg)?;
        let detections = DetectionsSubscriber::open(&node, cfg)?;
        Ok(Client {
            detections,
            labels,
            label_names: RefCell::new(Labels::default()),
            last_sequence: Cell::new(None),
            cfg: cfg.clone(),
            node,
        })
    }

    /// Connect, retrying until `timeout` (for clients that start together with the daemon).
    pub fn connect_timeout(cfg: &IpcConfig, timeout: Duration) -> Result<Client, IpcError> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            match Client::connect(cfg) {
                Ok(c) => return Ok(c),
                Err(IpcError::NotRunning { .. }) if std::time::Instant::now() < deadline => {
                    std::thread::sleep(Duration::from_millis(50))
                }
                Err(e) => return Err(e),
            }
        }
    }

    /// The next detections message (a copy of it: 5 KB), waiting up to `timeout`.
    ///
    /// Labels before detections: a message is returned only once the label table its ids
    /// refer to (`labels_version`) has arrived, waiting for it up to [`LABELS_WAIT`] (the
    /// daemon hands a new subscriber the table with its next message), so
    /// [`Client::label_name`] never has to answer `label#N` for it. A daemon that was
    /// restarted (sequence numbers start again) is noticed, and its own table awaited.
    /// Across a restart the client needs nothing: it receives from the new daemon as soon as
    /// that one publishes.
    pub fn wait(&self, timeout: Duration) -> Result<Option<Detections>, IpcError> {
        let Some(sample) = self.detections.receive_timeout(timeout)? else {
            return Ok(None);
        };
        let d = *sample.payload();
        drop(sample);
        if self
            .last_sequence
            .get()
            .is_some_and(|last| d.sequence <= last)
        {
            tracing::info!("the daemon was restarted: waiting for its label table");
            let mut l = self.label_names.borrow_mut();
            l.fresh = false;
            l.given_up = None;
        }
        self.last_sequence.set(Some(d.sequence));
        self.ensure_labels(d.labels_version)?;
        Ok(Some(d))
    }

    /// Take the newest label table received, if any.
    fn refresh_labels(&self) -> Result<(), IpcError> {
        if let Some(t) = self.labels.latest()? {
            let mut l = self.label_names.borrow_mut();
            l.version = t.version;
            l.names = t.names();
            l.fresh = true;
        }
        Ok(())
    }

    /// Wait (up to [`LABELS_WAIT`], once per version) for the table of `version`.
    fn ensure_labels(&self, version: u32) -> Result<(), IpcError> {
        let deadline = Instant::now() + LABELS_WAIT;
        loop {
            self.refresh_labels()?;
            {
                let l = self.label_names.borrow();
                if l.fresh && l.version == version || l.given_up == Some(version) {
                    return Ok(());
                }
            }
            if Instant::now() >= deadline {
                tracing::warn!(version, "label table version {version} did not arrive");
                self.label_names.borrow_mut().given_up = Some(version);
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    /// Label name for an object's `label_id`.
    pub fn label_name(&self, id: i32) -> String {
        if id < 0 {
            return label_name_in(&[], id);
        }
        let _ = self.refresh_labels();
        label_name_in(&self.label_names.borrow().names, id)
    }

    /// All label names known so far.
    pub fn labels(&self) -> Vec<String> {
        let _ = self.refresh_labels();
        self.label_names.borrow().names.clone()
    }

    /// The daemon's latest status, waiting up to `timeout` for one.
    pub fn status(&self, timeout: Duration) -> Result<Status, IpcError> {
        read_status(&self.node, &self.cfg, timeout)
    }

    /// Read a parameter (or all of them, as TOML).
    pub fn get(&self, key: Option<&str>, timeout: Duration) -> Result<(bool, String), IpcError> {
        let c = ControlClient::open(&self.node, &self.cfg)?;
        let (ok, _, text) = c.call(OP_GET, key.unwrap_or(""), timeout)?;
        Ok((ok, text))
    }

    /// Set parameters (`key=value` each); all-or-nothing.
    pub fn set(
        &self,
        assignments: &[String],
        timeout: Duration,
    ) -> Result<(bool, String), IpcError> {
        let c = ControlClient::open(&self.node, &self.cfg)?;
        let (ok, _, text) = c.call(OP_SET, &assignments.join("\n"), timeout)?;
        Ok((ok, text))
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
/// `xtiond watch --json` prints per frame (and the operator page's `/api/detections`).
pub fn detections_json(d: &Detections, label_name: impl Fn(i32) -> String) -> serde_json::Value {
    let objects: Vec<serde_json::Value> = d
        .objects()
        .iter()
        .map(|o| {
            serde_json::json!({
                "track_id": o.track_id,
                "label": label_name(o.label_id),
                "label_id": o.label_id,
                "probability": o.probability,
                "passes": o.passes,
                "position": o.position,
                "yaw": o.yaw,
                "extents": o.extents,
                "box": {"min": o.box_min, "max": o.box_max},
                "points": o.points,
                "pixels": o.pixels,
            })
        })
        .collect();
    serde_json::json!({
        "frame": d.frame_index,
        "sequence": d.sequence,
        "device_timestamp_us": d.device_timestamp_us,
        "publish_time_ns": d.publish_time_ns,
        "latency_us": d.latency_us,
        "objects": objects,
        "truncated": d.truncated,
    })
}

/// The latest status of a daemon, without a full client.
pub fn read_status(
    node: &Node<ipc::Service>,
    cfg: &IpcConfig,
    timeout: Duration,
) -> Result<Status, IpcError> {
    let sub = StatusSubscriber::open(node, cfg)?;
    let deadline = std::time::Instant::now() + timeout;
    loop {
        if let Some(s) = sub.latest()? {
            return Ok(s);
        }
        if std::time::Instant::now() >= deadline {
            return Err(IpcError::Timeout(timeout));
        }
        std::thread::sleep(Duration::from_millis(20));
    }
}
