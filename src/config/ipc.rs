//! `[ipc]`: where the daemon's services are. Its type, [`IpcConfig`], lives in the
//! `xtiond-client` crate (a client needs the same section); its ranges are checked here.

use super::{ConfigError, Keys, Section};
use xtiond_client::IpcConfig;

impl Section for IpcConfig {
    const NAME: &'static str = "ipc";

    fn validate(&self) -> Result<(), ConfigError> {
        let k = Keys::of(self);
        k.ensure((1..=64).contains(&self.prefix.len()), "prefix", || {
            "must be 1..=64 characters"
        })?;
        // iceoryx2 takes an empty root for `/` (and makes `/nodes`).
        k.ensure(
            self.root
                .as_ref()
                .is_none_or(|r| !r.as_os_str().to_string_lossy().trim().is_empty()),
            "root",
            || "is empty (leave it out for iceoryx2's default, /tmp/iceoryx2)",
        )?;
        k.in_range("frame_buffer", self.frame_buffer, 1..=16)?;
        k.in_range("max_subscribers", self.max_subscribers, 1..=256)?;
        k.ensure(
            (4..=1024).contains(&self.max_control_clients),
            "max_control_clients",
            || {
                format!(
                    "must be in 4..=1024 (the page and the command line need slots too), got {}",
                    self.max_control_clients
                )
            },
        )
    }
}
