//! `[camera]`: which device, its modes, and how stalls and disconnects are handled.

use super::{ConfigError, Keys, Section};
use serde::{Deserialize, Serialize};
use xtiond_client::frame::{MAX_HEIGHT, MAX_WIDTH};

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

impl Section for CameraConfig {
    const NAME: &'static str = "camera";

    fn validate(&self) -> Result<(), ConfigError> {
        let k = Keys::of(self);
        let (w, h) = (self.width as usize, self.height as usize);
        k.ensure((1..=MAX_WIDTH).contains(&w), "width", || {
            format!("{}x{} outside 1x1..=640x480", self.width, self.height)
        })?;
        k.ensure((1..=MAX_HEIGHT).contains(&h), "height", || {
            format!("{}x{} outside 1x1..=640x480", self.width, self.height)
        })?;
        k.in_range("fps", self.fps, 1..=120)?;
        k.ensure(self.grab_timeout_ms > 0, "grab_timeout_ms", || {
            "must be at least 1"
        })?;
        let (first, max) = (self.reconnect_interval_ms, self.reconnect_max_ms);
        k.in_range("reconnect_interval_ms", first, 1..=600_000)?;
        k.ensure((first..=600_000).contains(&max), "reconnect_max_ms", || {
            format!("must be in reconnect_interval_ms ({first})..=600000, got {max}")
        })?;
        k.ensure(
            self.serial.is_empty() || !is_file_uri(&self.uri),
            "serial",
            || {
                format!(
                    "selects an OpenNI2 device, but camera.uri is the file '{}' (set one of them)",
                    self.uri
                )
            },
        )
    }
}

/// The recording path of a fake-device URI (`REC.xrec` or `REC.xrec?faults`) and its query
/// (`""` without one); `None` for any other URI.
pub fn fake_uri(uri: &str) -> Option<(&str, &str)> {
    if uri.ends_with(".xrec") {
        return Some((uri, ""));
    }
    uri.find(".xrec?").map(|i| (&uri[..i + 5], &uri[i + 6..]))
}

/// Whether `uri` names a recording file (`.xrec`, with or without faults, or `.oni`) rather
/// than a device.
pub fn is_file_uri(uri: &str) -> bool {
    fake_uri(uri).is_some() || uri.ends_with(".oni")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fake_uris_split_path_and_faults() {
        assert_eq!(fake_uri("a/b.xrec"), Some(("a/b.xrec", "")));
        assert_eq!(
            fake_uri("a/b.xrec?drop_every=3"),
            Some(("a/b.xrec", "drop_every=3"))
        );
        assert_eq!(fake_uri("Dummy"), None);
        assert!(is_file_uri("x.oni") && is_file_uri("x.xrec?stall_every=2"));
        assert!(!is_file_uri("1d27/0601@2/5"));
    }
}
