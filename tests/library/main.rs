//! Library tests: formats, features, classifiers, segmentation and tracking on synthetic and real data, in one test binary.

#[path = "../common/mod.rs"]
mod common;

mod classify_calibration;
mod classify_cloud;
mod classify_dev;
mod classify_model;
mod classify_novelty;
mod classify_sources;
mod docs_paths;
mod fake_camera;
mod fake_fixture;
mod features_geometry;
mod features_golden;
mod fuzz_seeds;
mod import_real;
mod import_synthetic;
mod label_names;
mod layout;
mod model_hostile;
mod output_frame;
mod pcd_hostile;
mod pcd_real;
mod pcd_roundtrip;
mod recording_codec;
mod recording_roundtrip;
mod segment_cues;
mod segment_mosd;
mod segment_organized;
mod segment_proptest;
mod segment_synthetic;
mod track_filters;
mod track_fixture;
mod track_multipass;
mod track_tracker;
