//! Client library for robot controllers: subscribe to detections, wait with a timeout, iterate
//! objects, look up label names; read status; get and set parameters.
//!
//! ```no_run
//! let cfg = xtiond::config::IpcConfig::default();
//! let client = xtiond::client::Client::connect(&cfg).unwrap();
//! while let Some(d) = client.wait(std::time::Duration::from_secs(1)).unwrap() {
//!     for o in d.objects() {
//!         println!("{} at {:?}", client.label_name(o.label_id), o.position);
//!     }
//! }
//! ```

use crate::config::IpcConfig;
use crate::transport::control::{ControlClient, OP_GET, OP_SET};
use crate::transport::detections::{
    Detections, DetectionsSubscriber, LABEL_UNCLASSIFIED, LABEL_UNKNOWN,
};
use crate::transport::labels::LabelsSubscriber;
use crate::transport::status::{Status, StatusSubscriber};
use crate::transport::{node, IpcError};
use iceoryx2::prelude::*;
use std::cell::RefCell;
use std::time::Duration;

pub use crate::transport::detections::Object;

/// A connection to a running daemon.
pub struct Client {
    detections: DetectionsSubscriber,
    labels: LabelsSubscriber,
    label_names: RefCell<(u32, Vec<String>)>,
    cfg: IpcConfig,
    node: Node<ipc::Service>,
}

impl Client {
    /// Connect to the daemon's services (fails with `IpcError::NotRunning` if none is up).
    pub fn connect(cfg: &IpcConfig) -> Result<Client, IpcError> {
        let node = node(cfg, &format!("xtiond-client-{}", std::process::id()))?;
        let detections = DetectionsSubscriber::open(&node, cfg)?;
        let labels = LabelsSubscriber::open(&node, cfg)?;
        Ok(Client {
            detections,
            labels,
            label_names: RefCell::new((0, Vec::new())),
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
    pub fn wait(&self, timeout: Duration) -> Result<Option<Detections>, IpcError> {
        Ok(self
            .detections
            .receive_timeout(timeout)?
            .map(|s| *s.payload()))
    }

    /// Label name for an object's `label_id`.
    pub fn label_name(&self, id: i32) -> String {
        if id < 0 {
            return label_name_in(&[], id);
        }
        if let Ok(Some(t)) = self.labels.latest() {
            *self.label_names.borrow_mut() = (t.version, t.names());
        }
        label_name_in(&self.label_names.borrow().1, id)
    }

    /// All label names known so far.
    pub fn labels(&self) -> Vec<String> {
        self.label_name(0);
        self.label_names.borrow().1.clone()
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
