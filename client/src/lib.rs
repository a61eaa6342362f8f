//! # xtiond-client
//!
//! The IPC contract of the xtiond daemon, and a client for robot controllers.
//!
//! - [`frame`]: the shared-memory frame pair (`RawFrame`) the daemon publishes once per grab;
//! - [`transport`]: every service the daemon offers (frames, detections, labels, status,
//!   control), its message type and both of its ends: the daemon publishes through the same
//!   definitions that a client reads with, so the two cannot drift apart;
//! - [`client`]: [`Client`], what a controller uses: wait for detections, label names, status,
//!   get and set parameters;
//! - [`IpcConfig`]: where the services are (prefix and iceoryx2 root), as in the daemon's
//!   `[ipc]` configuration section.
//!
//! It depends on iceoryx2, serde and nothing of the daemon's (no OpenNI2, no classifier).
//! Layouts are documented field by field in `docs/ipc.md`.

pub mod client;
pub mod config;
pub mod frame;
pub mod transport;

pub use client::Client;
pub use config::IpcConfig;
pub use transport::IpcError;
