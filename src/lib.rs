//! # xtiond
//!
//! Finds the objects on a work surface in an Asus Xtion (PrimeSense) depth camera's frames and
//! publishes what and where they are over iceoryx2 shared memory.
//!
//! Data flow, one module per concept:
//! - sensor: [`camera`] (the `Camera` trait; [`camera::openni`] safe OpenNI2 layer over
//!   `openni2-sys`, [`camera::openni_camera`] OpenNI2 camera, [`camera::fake`] file-backed fake device),
//!   [`formats`] (this project's recording format, PCD files, PCD frames → recording),
//!   [`synth`] (synthetic fixture scenes);
//! - frames and messages: the `xtiond-client` crate (the shared-memory frame pair, every
//!   message type and the iceoryx2 services at both ends);
//! - [`geometry`]: point clouds, intrinsics and small vector math used by every stage;
//! - pipeline: [`pipeline`] (points → voxel → crop → plane → cluster), [`features`] (Thoduka
//!   et al.'s 34 features, the CPH), [`classify`] (RBF SVM, CPH k-NN, model files), [`track`]
//!   (association, naive Bayes filter, Kalman filter);
//! - results: `xtiond_client::client` (library for robot controllers), [`daemon`] (grab +
//!   pipeline threads, control, status), [`ui`] (the operator page), [`draw`] (annotated images).

// Module docs name their private parts (a stage's files, a constant) for whoever reads the code
// (`cargo doc --document-private-items`).
#![allow(rustdoc::private_intra_doc_links)]

pub mod camera;
pub mod classify;
pub mod config;
pub mod daemon;
pub mod draw;
pub mod features;
pub mod formats;
pub mod geometry;
pub mod logging;
pub mod pipeline;
pub mod synth;
pub mod track;
pub mod ui;

pub use config::Config;
pub use geometry::PointCloud;
pub use xtiond_client::frame::{FrameHeader, Intrinsics, RawFrame};
