//! `[camera]`: which device, its modes, and how stalls and disconnects are handled.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CameraConfig {
    /// Device URI: "" = first device, "Dummy", a USB URI, an `.oni` path, or an `.xrec` path
    /// (fake device; faults can be injected: `REC.xrec?disconnect_every=N&...`, see
    /// `camera::fake`).
    pub uri: String,
    /// The camera's serial number: when set, the OpenNI2 device with this serial is opened
    /// (found again by it after an unplug, whatever its new USB URI), and `uri` is ignored.
    pub serial: String,
    pub width: u32,
    pub height: u32,
    pub fps: u32,
    /// Register depth to colour where the device supports it.
    pub registration: bool,
    /// Hardware depth/colour frame sync where the device supports it.
    pub sync: bool,
    /// A grab that takes longer than this counts as a stall.
    pub grab_timeout_ms: u64,
    /// After a disconnect, the first retry to open the device comes after this long; each
    /// failed retry doubles the wait, up to `reconnect_max_ms`.
    pub reconnect_interval_ms: u64,
    /// The longest wait between two retries to open a vanished device.
    pub reconnect_max_ms: u64,
    /// Recordings: play at the recorded rate (true) or as fast as the consumer takes frames.
    pub realtime: bool,
    /// Recordings: start again at the end.
    pub looping: bool,
    /// OpenNI2 devices: let the driver write frames straight into shared memory (OpenNI2
    /// takes its frame buffers from loaned iceoryx2 samples); false copies each frame once.
    /// Read when the camera is opened.
    pub zero_copy: bool,
}

impl Default for CameraConfig {
    fn default() -> Self {
        CameraConfig {
            uri: String::new(),
            serial: String::new(),
            width: 640,
            height: 480,
            fps: 30,
            registration: true,
            sync: true,
            grab_timeout_ms: 2000,
            reconnect_interval_ms: 100,
            reconnect_max_ms: 5000,
            realtime: true,
            looping: true,
            zero_copy: true,
        }
    }
}
