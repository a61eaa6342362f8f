//! Synthetic tabletop scenes for the fixtures (`xtiond gen-fixture`).
//!
//! A deterministic ray caster: a pinhole camera (VGA, fx = fy = 525) about 0.6 m above a table,
//! looking down at 50° (objects 0.7-0.95 m away), a table top with a wood-like texture ending
//! at its far edge, the floor beyond it, and a few objects standing apart on the table: boxes,
//! cylinders and a nut-like ring, each with its own colour. Depth is made Kinect-like:
//! - axial noise σ(z) = 1.2 mm + 1.9 mm·(z − 0.4 m)² (Nguyen et al. 2012), then disparity
//!   quantisation (1/8 pixel of a 7.5 cm baseline at f = 580 px: steps of z²/348 m) and
//!   rounding to millimetres;
//! - projector shadows: points the projector (7.5 cm to the camera's right) cannot see have
//!   no depth, which leaves the typical hole beside each object;
//! - holes at depth discontinuities (object edges, p = 0.4 per frame), at grazing incidence,
//!   beyond 3.5 m, random dropouts (0.3 %) and a few small dropout blobs per frame.
//!
//! Each frame has independent noise. Everything uses only `+ − × ÷ √` and a seeded
//! xoshiro256++ generator (Gaussian noise as a scaled sum of four uniforms), so a given seed
//! renders the same pixels on every IEEE-754 machine.
//!
//! The ground truth ([`Truth`], `table.truth.json`) gives every object's shape, size, colour,
//! centroid and bounding box in the camera frame (x right, y down, z forward, metres), its
//! visible pixel count and pixel box, and the table plane. A label sidecar (mOSD convention:
//! 0 = none, 1 = table, 20, 30, ... = objects) is written beside the recording.

mod fixture;
mod raycast;
mod render;
mod scene;
mod v3;

pub use fixture::{
    header, read_truth, write_fixture, write_single_object, write_training_set, FixtureFiles,
    SINGLE_PLACEMENTS, TRAINING_LEAF,
};
pub use render::{render, ObjectTruth, Rendered, Truth};
pub use scene::{Object, Shape, SynthConfig, SCENES};

use crate::formats::recording::RecordingError;

#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    Recording(#[from] RecordingError),
    #[error(transparent)]
    Import(#[from] crate::formats::import::ImportError),
    #[error("{file}: {source}")]
    Io {
        file: String,
        #[source]
        source: std::io::Error,
    },
    #[error("{file}: {source}")]
    Json {
        file: String,
        #[source]
        source: serde_json::Error,
    },
    #[error("bad scene parameter: {0}")]
    Param(String),
}
