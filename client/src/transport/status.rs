//! The status service: the daemon's health, published 5 times a second, rates over the last second (history 1).

use super::channel::{Message, MessagePublisher, MessageSubscriber};
use super::{get_str, put_str, PubSubSpec};
use iceoryx2::prelude::*;

pub const SERVICE: &str = "status";

/// Device state in [`Status::device_state`].
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceState {
    Starting = 0,
    Streaming = 1,
    Stalled = 2,
    Disconnected = 3,
    Ended = 4,
}

impl DeviceState {
    pub fn from_u32(v: u32) -> DeviceState {
        match v {
            1 => DeviceState::Streaming,
            2 => DeviceState::Stalled,
            3 => DeviceState::Disconnected,
            4 => DeviceState::Ended,
            _ => DeviceState::Starting,
        }
    }
}

/// Health counters. Frame accounting: `frames_in` = `frames_processed` +
/// `frames_dropped_pipeline` + `frames_failed` + frames in flight, and `frames_produced` =
/// `frames_in` + `frames_dropped_device` + `frames_corrupt`: every frame is processed or
/// counted.
#[repr(C)]
#[derive(Debug, Clone, Copy, ZeroCopySend, serde::Serialize)]
#[type_name("xtiond::Status.v2")]
pub struct Status {
    pub pid: u32,
    /// See [`DeviceState`].
    pub device_state: u32,
    pub uptime_ms: u64,
    /// Frame pairs grabbed and published on `<p>/frames`.
    pub frames_in: u64,
    /// Frames the pipeline turned into detections.
    pub frames_processed: u64,
    /// Frames the pipeline never saw (overwritten in its queue while it was busy).
    pub frames_dropped_pipeline: u64,
    /// Frames the pipeline received but could not process (error; see the log).
    pub frames_failed: u64,
    /// Device frames lost before the grab (driver kept only the newest).
    pub frames_dropped_device: u64,
    /// Grabs that timed out (camera stalled).
    pub stalls: u64,
    /// Times the camera was reopened after vanishing.
    pub reconnects: u64,
    /// Frames per second over the last second: grabbed, processed.
    pub fps_in: f32,
    pub fps_out: f32,
    /// Grab → detections-published latency over the last second, µs.
    pub latency_p50_us: u32,
    pub latency_p99_us: u32,
    /// Copies of the pixels between driver and shared memory, last frame.
    pub copies_per_frame: u32,
    /// 1 when `output.frame` is "table" and the last processed frame had no support plane
    /// (its detections are in the camera frame, flagged `no_plane`).
    pub no_plane: u32,
    /// Parameter changes applied so far.
    pub config_version: u64,
    /// NUL-padded device name and URI.
    #[serde(skip)]
    pub device: [u8; 96],
    #[serde(skip)]
    pub last_error: [u8; 160],
    /// Corrupt frames the camera skipped (bad CRC, undecodable, wrong format).
    pub frames_corrupt: u64,
    /// Frames the camera produced: `frames_in + frames_dropped_device + frames_corrupt`.
    pub frames_produced: u64,
    /// While the camera is away: the wait before the next attempt to open it (backoff).
    pub reconnect_delay_ms: u32,
    /// What the loaded model can say about objects it was not taught: one of [`open_world`]'s values.
    /// (Daemons before this field wrote 0 here.)
    pub open_world: u32,
    /// SHA-256 of the `classify.model` file in force, as it was read (what `sha256sum` prints
    /// for that file); all zero without a model. A file changed on disk since is not the
    /// running model until a reload or a `set` naming it loads it.
    #[serde(skip)]
    pub model_sha256: [u8; 32],
    /// SHA-256 of the `classify.pose_model` file in force (all zero: none).
    #[serde(skip)]
    pub pose_model_sha256: [u8; 32],
    /// 1 while the pipeline processes nothing although the camera delivers: no frame
    /// processed for [`PIPELINE_STUCK_MS`] while the camera streams (`last_error` says why;
    /// the daemon stops its systemd watchdog pings meanwhile). 0 otherwise.
    pub pipeline_stuck: u32,
    /// Padding (0).
    #[serde(skip)]
    pub _pad: u32,
}

/// How long the pipeline may process nothing while the camera streams before status reports
/// it stuck ([`Status::pipeline_stuck`]).
pub const PIPELINE_STUCK_MS: u64 = 5000;

/// Values of [`Status::open_world`].
pub mod open_world {
    /// No classifier is loaded (or the daemon predates the field): nothing is named.
    pub const NO_MODEL: u32 = 0;
    /// The model has no unknown-object hypothesis (no novelty part): every object is named
    /// or unclassified, never "unknown", so an object it was not taught may be named.
    pub const CLOSED: u32 = 1;
    /// The model has the unknown-object hypothesis: objects unlike its training data are
    /// published as unknown.
    pub const OPEN: u32 = 2;
    /// The value as a word, for JSON and logs.
    pub fn name(v: u32) -> &'static str {
        match v {
            NO_MODEL => "no_model",
            CLOSED => "closed",
            OPEN => "open",
            _ => "invalid",
        }
    }
}

impl Default for Status {
    fn default() -> Self {
        // SAFETY: Status is plain old data (integers, floats, byte arrays): all-zero is valid.
        unsafe { std::mem::zeroed() }
    }
}

impl Status {
    pub fn device_name(&self) -> String {
        get_str(&self.device)
    }
    pub fn set_device_name(&mut self, s: &str) {
        put_str(&mut self.device, s)
    }
    pub fn last_error(&self) -> String {
        get_str(&self.last_error)
    }
    pub fn set_last_error(&mut self, s: &str) {
        put_str(&mut self.last_error, s)
    }
    pub fn state(&self) -> DeviceState {
        DeviceState::from_u32(self.device_state)
    }
    /// [`Status::model_sha256`] in lower-case hex, or "" without a model.
    pub fn model_sha256_hex(&self) -> String {
        sha_hex(&self.model_sha256)
    }
    /// [`Status::pose_model_sha256`] in lower-case hex, or "" without a pose model.
    pub fn pose_model_sha256_hex(&self) -> String {
        sha_hex(&self.pose_model_sha256)
    }
    /// As JSON, with the names and the state spelled out.
    pub fn to_json(&self) -> serde_json::Value {
        let mut v = serde_json::to_value(self).unwrap_or_default();
        if let Some(o) = v.as_object_mut() {
            o.insert(
                "open_world".into(),
                open_world::name(self.open_world).into(),
            );
            o.insert(
                "device_state".into(),
                serde_json::to_value(self.state()).unwrap_or_default(),
            );
            o.insert("device".into(), self.device_name().into());
            o.insert("last_error".into(), self.last_error().into());
            o.insert("model_sha256".into(), self.model_sha256_hex().into());
            o.insert(
                "pose_model_sha256".into(),
                self.pose_model_sha256_hex().into(),
            );
            o.insert("pipeline_stuck".into(), (self.pipeline_stuck != 0).into());
        }
        v
    }
}

/// A SHA-256 as lower-case hex; "" for all zeros (none).
fn sha_hex(b: &[u8; 32]) -> String {
    if b.iter().all(|&x| x == 0) {
        return String::new();
    }
    b.iter().map(|x| format!("{x:02x}")).collect()
}

impl Message for Status {
    const SPEC: PubSubSpec = PubSubSpec {
        what: SERVICE,
        buffer: 4,
        history: 1,
        borrowed: None,
        loaned: None,
        receive_buffer: None,
        per_client: 2,
    };
}

/// The daemon's supervisor's end (5 a second).
pub type StatusPublisher = MessagePublisher<Status>;
/// A client's end: [`MessageSubscriber::latest`] is the daemon's newest status.
pub type StatusSubscriber = MessageSubscriber<Status>;
