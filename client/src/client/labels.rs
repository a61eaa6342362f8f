//! The label table a client holds, and how it follows a daemon that was restarted.
//!
//! The table is published with history 1: a new subscriber gets the current one once the
//! daemon notices it (within one frame period). Across a restart the old subscriber may
//! already have consumed the new daemon's table before the client noticed the restart (the
//! table can arrive before the status with the new pid), and history is not sent to the same
//! subscriber twice. So on every restart the client opens a new subscriber, and until its
//! first table arrives it keeps the names it had (it is never without labels) but treats them
//! as stale: a message is then held back, up to the labels wait, for the new table.

use crate::transport::labels::LabelsSubscriber;
use crate::transport::IpcError;
use crate::IpcConfig;
use iceoryx2::prelude::*;
use std::time::{Duration, Instant};

pub struct LabelCache {
    subscriber: LabelsSubscriber,
    version: u32,
    names: Vec<String>,
    /// A table has arrived on the current subscriber (false after [`LabelCache::reopen`]).
    fresh: bool,
    /// A version waited for in vain (not waited for again).
    given_up: Option<u32>,
}

impl LabelCache {
    pub fn open(node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<Self, IpcError> {
        Ok(LabelCache {
            subscriber: LabelsSubscriber::open(node, cfg)?,
            version: 0,
            names: Vec::new(),
            fresh: false,
            given_up: None,
        })
    }

    /// A (possibly) new daemon: take its table from a new subscriber; keep the names meanwhile.
    pub fn reopen(&mut self, node: &Node<ipc::Service>, cfg: &IpcConfig) -> Result<(), IpcError> {
        // The new subscriber first, then drop the old one: the client always holds one.
        let subscriber = LabelsSubscriber::open(node, cfg)?;
        self.subscriber = subscriber;
        self.fresh = false;
        self.given_up = None;
        Ok(())
    }

    /// Take the newest table received, if any.
    pub fn refresh(&mut self) -> Result<(), IpcError> {
        if let Some(t) = self.subscriber.latest()? {
            self.version = t.version;
            self.names = t.names();
            self.fresh = true;
        }
        Ok(())
    }

    /// Wait (up to `wait`, once per version) for the table that `version` refers to, from the
    /// daemon now running.
    pub fn ensure(&mut self, version: u32, wait: Duration) -> Result<(), IpcError> {
        let deadline = Instant::now() + wait;
        loop {
            self.refresh()?;
            // A newer table than the message's: the message's is gone for good.
            if self.fresh && self.version >= version || self.given_up == Some(version) {
                return Ok(());
            }
            if Instant::now() >= deadline {
                tracing::warn!(
                    version,
                    "label table version {version} did not arrive within {wait:?}"
                );
                self.given_up = Some(version);
                return Ok(());
            }
            std::thread::sleep(Duration::from_millis(1));
        }
    }

    pub fn names(&self) -> &[String] {
        &self.names
    }

    /// The version of the names held (0: none yet).
    pub fn version(&self) -> u32 {
        self.version
    }
}
