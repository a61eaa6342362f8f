//! Where a daemon's services are: the `[ipc]` section of the daemon's configuration, which a
//! client needs too (the same prefix and root as the daemon it talks to).

use serde::{Deserialize, Serialize};
use std::path::PathBuf;

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct IpcConfig {
    /// Service-name prefix: services are `<prefix>/frames`, `<prefix>/detections`, ...
    pub prefix: String,
    /// iceoryx2 root directory for this deployment (None = iceoryx2's default `/tmp/iceoryx2`).
    /// Tests set their own so that they run in parallel.
    pub root: Option<PathBuf>,
    /// Shared-memory frame samples in flight per subscriber. 4 (133 ms at 30 fps) rides out
    /// the scheduling stalls of a loaded 2-core machine that 2 did not (bench soak: 29 drops
    /// in 10 min at load 11 with 2).
    pub frame_buffer: usize,
    /// Clients connected at once (controllers, `xtiond watch`, the operator page): the
    /// subscribers each data service admits (the label table and status services twice as
    /// many and eight more: a client holds two label subscribers across a daemon's restart,
    /// and tools read status beside the clients). Each costs the frames service
    /// `2 × frame_buffer + 1` frames of shared memory.
    pub max_subscribers: usize,
    /// Control clients (`xtiond get`/`set`, the operator page, controllers that change
    /// parameters) connected at once. Each `xtiond get` or `set` holds one only while it
    /// runs; a controller holds one while it is connected. Read by the daemon at start.
    pub max_control_clients: usize,
}

impl Default for IpcConfig {
    fn default() -> Self {
        IpcConfig {
            prefix: "xtiond".into(),
            root: None,
            frame_buffer: 4,
            max_subscribers: 16,
            max_control_clients: 64,
        }
    }
}
