//! Features of a segmented object cloud, one file per concept:
//!
//! - [`family`]: the families by name (letters A–M as aliases) and [`FeatureSet`], which
//!   computes a feature vector; all families but the CPH are computed in the cloud's principal
//!   frame ([`pca`]);
//! - shape: [`extents`] (A), [`count`] (C), [`circles`] (D `circles`, K `reference_circles`),
//!   [`spread`] (F `spread_histogram`, M `spread_ratios`), [`radial`] (H), [`grid`] (J);
//! - colour: [`packed_colour`] (B, the paper's), [`hsv`] (E `hsv`, I `hsv_histogram`),
//!   [`chromaticity`] (G `damped_chromaticity`, L `mean_chromaticity`);
//! - [`cph`]: the glovebox paper's Circular Projection Histogram (needs a vertical axis);
//! - [`order`]: exact fast order statistics and angle bins the families share.
//!
//! All families except the CPH are invariant to rigid motions of the cloud, so camera-frame and
//! robot-frame clouds give the same values.

pub mod chromaticity;
pub mod circles;
pub mod count;
pub mod cph;
pub mod extents;
pub mod family;
pub mod grid;
pub mod hsv;
pub mod order;
pub mod packed_colour;
pub mod pca;
pub mod radial;
pub mod spread;

pub use cph::{Cph, CphParams};
pub use family::{Family, FeatureSet};
pub use pca::Pca;

/// Errors of feature-set descriptions.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum FeatureError {
    #[error("unknown feature family {name:?} (known: {known})", name = .0, known = Family::catalogue())]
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
