//! Features of a segmented object cloud.
//!
//! - [`thoduka`]: the 34 features of Thoduka et al. (RoboCup@Work), computed in the cloud's
//!   principal frame ([`pca`]), grouped in families A (oriented box, [`bbox`]), B (colour,
//!   [`colour`]), C (point count, [`count`]), D (centre-of-mass offset [`com`] + circle fits
//!   [`circle`]); plus this project's extra families E (session-robust colour, [`colour`]) and
//!   F (shape, [`shape`]), G (damped chromaticity, [`chroma`]), H (radial histogram,
//!   whole-cloud circle, robust extents, [`radial`]), I (colour statistics, [`colourstats`])
//!   and J (slice profile, occupancy grid, density, [`grid`]); for the issue-9 tree recipe K
//!   (the paper's D as its reference code computes it, [`mean_circle`]), L (mean chromaticity,
//!   [`chromaticity`]) and M (PCA spreads and ratios, spread of the centroid distance,
//!   [`spread`]).
//! - [`cph`]: the glovebox paper's Circular Projection Histogram (needs a vertical axis).
//!
//! All families except the CPH are invariant to rigid motions of the cloud, so camera-frame and
//! robot-frame clouds give the same values.

pub mod bbox;
pub mod chroma;
pub mod chromaticity;
pub mod circle;
pub mod colour;
pub mod colourstats;
pub mod com;
pub mod count;
pub mod cph;
pub mod grid;
pub mod mean_circle;
pub mod order;
pub mod pca;
pub mod radial;
pub mod shape;
pub mod spread;
pub mod thoduka;

pub use cph::{Cph, CphParams};
pub use pca::Pca;
pub use thoduka::{Family, FeatureSet};

/// Errors of feature-set descriptions.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FeatureError {
    #[error("unknown feature family {0:?} (known: A to M)")]
    UnknownFamily(String),
    #[error("empty feature set")]
    Empty,
    #[error("invalid CPH parameters: {0}")]
    BadCph(String),
}

/// A cloud prepared for feature extraction: its principal frame, the points in that frame and
/// their bounds. Computed once per cloud and shared by all families.
#[derive(Debug, Clone)]
pub struct Prepared<'a> {
    pub pca: Pca,
    pub local: Vec<[f32; 3]>,
    pub lo: [f32; 3],
    pub hi: [f32; 3],
    pub colors: &'a [[u8; 3]],
}

impl<'a> Prepared<'a> {
    /// Fits the principal frame and transforms the points into it.
    pub fn new(points: &[[f32; 3]], colors: &'a [[u8; 3]]) -> Prepared<'a> {
        let (pca, local) = Pca::fit_local(points);
        let (lo, hi) = pca::bounds(&local);
        Prepared {
            pca,
            local,
            lo,
            hi,
            colors,
        }
    }
}
