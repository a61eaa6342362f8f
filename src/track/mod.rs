//! Temporal filtering: the glovebox paper's (Allevato et al.) per-track filters.
//!
//! Every frame the segmentation gives clusters and the classifier gives each cluster a class
//! probability vector (and, through the best-matching CPH training view, a yaw). The
//! [`Tracker`] ties them together over frames:
//!
//! - [`associate`]: cluster → track association by centroid distance with a gate (greedy
//!   global-nearest-neighbour, see that module for the rule and why it is not Hungarian);
//! - [`bayes`]: a Bayes filter over class probability vectors (log space, floored) that fuses
//!   views rather than frames: passes of one still view are averaged, distinct views multiply,
//!   so looking longer at a still object never makes a label surer than one look;
//! - [`kalman`]: a constant-position Kalman filter on position (3-D) and yaw, the yaw wrapped to
//!   (-π, π] with an angle-aware innovation (and optional rotational symmetry per class);
//! - [`tracker`]: [`Tracker`], the API the daemon calls once per frame; tracks expire when
//!   unseen for `track.expire_frames` frames;
//! - [`multipass`]: the offline multi-pass metric of `xtiond eval --passes N --views
//!   placement|random`, fusing test clouds through the same [`BayesFilter`] the daemon uses.
//!
//! `docs/tracking.md` describes the method and its parameters.

pub mod associate;
pub mod bayes;
pub mod kalman;
pub mod multipass;
pub mod tracker;

pub use bayes::{BayesFilter, BayesParams};
pub use kalman::{wrap_angle, KalmanParams, PoseFilter};
pub use tracker::{default_yaw_symmetry, Observation, TrackState, Tracker};

/// Errors of the tracking stage; each names the offending input.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum TrackError {
    /// A probability vector has the wrong number of classes.
    #[error("probability vector has {got} entries, expected {expected} (one per class)")]
    ProbabilityLength { expected: usize, got: usize },
    /// A probability vector holds a negative, NaN or infinite entry, or sums to zero.
    #[error("invalid probability vector: {0}")]
    InvalidProbability(String),
    /// An observation of a frame is unusable (non-finite position, yaw, ...).
    #[error("observation {index}: {reason}")]
    InvalidObservation { index: usize, reason: String },
    /// Bad input to the multi-pass evaluation.
    #[error("multi-pass evaluation: {0}")]
    Multipass(String),
}
