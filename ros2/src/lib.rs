//! # xtiond-ros2
//!
//! xtiond's detections on ROS 2, without a ROS installation: a client of the daemon over
//! iceoryx2 (crate `xtiond-client`, like any robot controller on the host) that publishes
//! on DDS (pure Rust: `ros2-client` over RustDDS) what ROS 2 nodes on this or another
//! computer read with no extra code:
//!
//! - `/xtiond/detections`: `vision_msgs/msg/Detection3DArray`, every frame ([`detections`]);
//! - `/xtiond/markers`: `visualization_msgs/msg/MarkerArray`, for rviz2 ([`markers`]);
//! - `/tf_static` base → camera and `/tf` camera → table ([`transforms`]);
//! - `/xtiond/status`: `diagnostic_msgs/msg/DiagnosticArray`, once a second ([`diagnostics`]).
//!
//! It is its own program, not a subcommand of `xtiond`: the daemon does not link DDS (and its
//! network stack), and a bridge that fails cannot touch the pipeline. It reads the daemon's
//! configuration file (its `[ipc]`, `[output]` and `[ros2]` sections) with the daemon's own
//! configuration code. The messages are written from their `.msg` definitions ([`msgs`]);
//! [`dds`] sets up the participant, node and writers, [`bridge`] runs the loop, [`bench`](mod@bench)
//! measures it.

pub mod bench;
pub mod bridge;
pub mod dds;
pub mod detections;
pub mod diagnostics;
pub mod markers;
pub mod msgs;
pub mod transforms;
