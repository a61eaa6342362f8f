//! # xtiond-client
//!
//! Read what the xtiond daemon detects, and talk to it, from a robot controller on the same
//! host: detections every frame (position, extents, yaw, label, probability of each object),
//! label names, the daemon's status, its parameters; over iceoryx2 shared memory, with the
//! daemon's comings and goings (killed, restarted, stalled) handled by the client.
//!
//! This crate is all a Rust controller needs: iceoryx2, serde, thiserror, tracing, libc; none
//! of the daemon's (no OpenNI2, no libclang, no classifier). `examples/rust/hello-controller`
//! is a whole controller as its own Cargo project:
//!
//! ```toml
//! [dependencies]
//! xtiond-client = { path = "../xtiond/client" }   # or a git dependency on the repository
//! ```
//!
//! ```no_run
//! use std::time::Duration;
//! use xtiond_client::client::{Client, Event};
//! use xtiond_client::IpcConfig;
//!
//! // The daemon's [ipc] prefix and root (defaults: "xtiond", /tmp/iceoryx2).
//! let cfg = IpcConfig::default();
//! let client = Client::builder(&cfg)
//!     .wait_for_daemon(Duration::from_secs(10)) // it may be starting with us
//!     .silence(Duration::from_millis(500))
//!     .connect()?;
//! loop {
//!     match client.next(Duration::from_millis(100))? {
//!         Some(Event::Detections(d)) => {
//!             for o in d.objects() {
//!                 let name = client.label_name(o.label_id);
//!                 println!("{name} (track {}) at {:?} m, p={:.2}", o.track_id, o.position, o.probability);
//!             }
//!         }
//!         // No detections and no status for the silence, or its process died: stop relying
//!         // on the last detections. The client keeps waiting and resumes by itself.
//!         Some(Event::Gone { reason, .. }) => eprintln!("daemon gone: {reason:?}"),
//!         Some(Event::Back) => eprintln!("daemon back"),
//!         // Another daemon process: new track ids; label names already follow its table.
//!         Some(Event::Restarted { pid }) => eprintln!("new daemon, pid {pid}"),
//!         None => {} // nothing within the timeout
//!     }
//! }
//! # Ok::<(), xtiond_client::IpcError>(())
//! ```
//!
//! - [`client`]: [`Client`]: [`Client::next`] (detections and the daemon's state changes),
//!   [`Client::wait`] (detections only), [`Client::label_name`], [`Client::status`],
//!   [`Client::get`] / [`Client::set`] (parameters, all-or-nothing; a refusal is
//!   [`client::ControlError::Refused`], apart from failures to ask);
//! - [`IpcConfig`]: where the daemon's services are, as in its `[ipc]` configuration section
//!   (deserialise it from the daemon's TOML file, or set `prefix` and `root`);
//! - [`transport`]: every service the daemon offers (frames, detections, labels, status,
//!   control), its message type and both of its ends: the daemon publishes through the same
//!   definitions that a client reads with, so the two cannot drift apart;
//! - [`frame`]: the shared-memory frame pair (`RawFrame`) the daemon publishes once per grab,
//!   for clients that want the depth and colour images themselves;
//! - [`file`](mod@file): reading a file a user names (the daemon's configuration) as the daemon does:
//!   only a regular file, only up to a limit, never blocking on a FIFO.
//!
//! Two rules of iceoryx2 that a controller meets: a [`Client`] is not `Send` (its ports
//! belong to the thread that made it: connect one per thread), and the shared memory is
//! owner-only (run the controller as the daemon's user, `robot` under systemd; otherwise
//! connecting fails with [`IpcError::Permission`]).
//!
//! Layouts are documented field by field in `docs/ipc.md`, with what a client sees when the
//! daemon is killed or restarted ("Restarts"). C and C++ controllers use the same client
//! through `libxtiond_client.so` (crate `xtiond-client-c`, `client/c`).

pub mod client;
pub mod config;
pub mod file;
pub mod frame;
pub mod transport;

pub use client::Client;
pub use config::IpcConfig;
pub use transport::IpcError;
