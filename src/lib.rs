//! # xtiond
//!
//! Finds the objects on a work surface in an Asus Xtion (PrimeSense) depth camera's frames and
//! publishes what and where they are over iceoryx2 shared memory.
//!
//! Data flow, one module per concept:
//! - sensor: [`camera`] (the `Camera` trait; [`camera::openni`] safe OpenNI2 layer over
//!   `openni2-sys`, [`camera::device`] OpenNI2 camera, [`camera::fake`] file-backed fake device),
//!   [`recording`] (this project's recording format), [`pcd`] + [`lzf`] (PCD files),
//!   [`import`] (PCD frames → recording), [`synth`] (synthetic fixture scenes);
//! - frames: [`frame`] (the shared-memory frame pair), [`transport`] (iceoryx2 services);
//! - pipeline: [`pipeline`] (points → voxel → crop → plane → cluster), [`features`] (Thoduka
//!   et al.'s 34 features, the CPH), [`classify`] (RBF SVM, CPH k-NN, model files), [`track`]
//!   (association, naive Bayes filter, Kalman filter);
//! - results: [`client`] (library for robot controllers), [`daemon`] (grab + pipeline
//!   threads, control, status).

pub mod bitpack;
pub mod camera;
pub mod classify;
pub mod client;
pub mod config;
pub mod daemon;
pub mod datasets;
pub mod draw;
pub mod features;
pub mod frame;
pub mod import;
pub mod lzf;
pub mod pcd;
pub mod pipeline;
pub mod pointcloud;
pub mod recording;
pub mod synth;
pub mod track;
pub mod transport;
pub mod ui;

pub use config::Config;
pub use frame::{FrameHeader, Intrinsics, RawFrame};
pub use pointcloud::PointCloud;
