//! The feature vector of Thoduka et al. with feature-family selection.
//!
//! Order (the paper's 34 = 3 + 2 + 1 + 28): A = length, width, height; B = median, mean packed
//! colour; C = point count; D = centre-of-mass offset, then (radius, radial density, error ratio)
//! of the whole cloud and of 8 slices along the principal axis. This project adds E (7
//! session-robust colour values), F (15 shape values), G (5 damped-chromaticity values), H
//! (19 radial-histogram / robust-size values), I (13 colour statistics) and J (42 slice-profile /
//! occupancy-grid values), and for the issue-9 tree recipe K (28: family D as the paper's
//! reference code computes it), L (3 mean chromaticities) and M (7 spread values). Families
//! always appear in the order A, B, … M whatever order they were asked in.

use super::{
    bbox, chroma, chromaticity, circle, colour, colourstats, com, count, grid, mean_circle, radial,
    shape, spread, FeatureError, Prepared,
};
use serde::{Deserialize, Serialize};
use std::fmt;

/// A feature family.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash, Serialize, Deserialize)]
pub enum Family {
    /// Oriented bounding box: 3.
    A,
    /// Paper colour (median, mean packed rgb): 2.
    B,
    /// Number of points: 1.
    C,
    /// Centre-of-mass offset + circle fits on the whole cloud and 8 slices: 28.
    D,
    /// Session-robust colour: per-channel medians, saturation, value, hue vector: 7.
    E,
    /// Extra shape: PCA spreads and ratios, centroid-distance statistics and histogram: 15.
    F,
    /// Damped chromaticity, chroma and log intensity: 5.
    G,
    /// Whole-cloud circle + COM offset, axial × radial histogram, robust extents: 19.
    H,
    /// Colour statistics: mean RGB, spread of S and V, 8-bin V histogram: 13.
    I,
    /// Slice profile (8 × 2 extents), 6 × 4 occupancy grid, density, mean |z|: 42.
    J,
    /// The paper's D as its reference computes it (mean circles on the footprint plane and on
    /// 8 slices around the principal axis, signed COM offset): 28.
    K,
    /// Mean chromaticity r, g, b: 3.
    L,
    /// PCA spreads, their three ratios, spread of the distance to the centroid: 7.
    M,
}

impl Family {
    pub const ALL: [Family; 13] = [
        Family::A,
        Family::B,
        Family::C,
        Family::D,
        Family::E,
        Family::F,
        Family::G,
        Family::H,
        Family::I,
        Family::J,
        Family::K,
        Family::L,
        Family::M,
    ];

    /// Number of values the family contributes.
    #[allow(clippy::len_without_is_empty)]
    pub fn len(self) -> usize {
        match self {
            Family::A => 3,
            Family::B => 2,
            Family::C => 1,
            Family::D => 1 + 3 * (circle::SLICES + 1),
            Family::E => colour::EXTRA_LEN,
            Family::F => shape::LEN,
            Family::G => chroma::LEN,
            Family::H => radial::LEN,
            Family::I => colourstats::LEN,
            Family::J => grid::LEN,
            Family::K => mean_circle::LEN,
            Family::L => chromaticity::LEN,
            Family::M => spread::LEN,
        }
    }

    /// Names of the family's values.
    pub fn names(self) -> Vec<String> {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        match self {
            Family::A => s(&["length", "width", "height"]),
            Family::B => s(&["median_packed_rgb", "mean_packed_rgb"]),
            Family::C => s(&["n_points"]),
            Family::D => {
                let mut v = s(&["com_offset"]);
                for k in 0..=circle::SLICES {
                    let p = if k == 0 {
                        "circle".to_string()
                    } else {
                        format!("slice{}", k - 1)
                    };
                    v.push(format!("{p}_radius"));
                    v.push(format!("{p}_radial_density"));
                    v.push(format!("{p}_error_ratio"));
                }
                v
            }
            Family::E => s(&[
                "median_r",
                "median_g",
                "median_b",
                "mean_saturation",
                "mean_value",
                "hue_cos_sat",
                "hue_sin_sat",
            ]),
            Family::F => {
                let mut v = s(&[
                    "sigma0",
                    "sigma1",
                    "sigma2",
                    "sigma1_over_sigma0",
                    "sigma2_over_sigma0",
                    "mean_centroid_dist",
                    "std_centroid_dist",
                ]);
                for k in 0..shape::HIST_BINS {
                    v.push(format!("dist_hist{k}"));
                }
                v
            }
            Family::G => s(&[
                "median_r_chromaticity",
                "median_g_chromaticity",
                "median_chroma",
                "median_damped_saturation",
                "log_median_intensity",
            ]),
            Family::H => {
                let mut v = s(&[
                    "circle_radius",
                    "circle_radial_density",
                    "circle_error_ratio",
                    "com_offset",
                ]);
                for a in 0..radial::AXIAL {
                    for r in 0..radial::RADIAL {
                        v.push(format!("axial{a}_radial{r}"));
                    }
                }
                v.extend(s(&["robust_length", "robust_width", "robust_height"]));
                v
            }
            Family::I => {
                let mut v = s(&["mean_r", "mean_g", "mean_b", "std_saturation", "std_value"]);
                for k in 0..colourstats::V_BINS {
                    v.push(format!("value_hist{k}"));
                }
                v
            }
            Family::J => {
                let mut v = Vec::new();
                for k in 0..grid::SLICES {
                    v.push(format!("slice{k}_extent1"));
                    v.push(format!("slice{k}_extent2"));
                }
                for a in 0..grid::GRID[0] {
                    for b in 0..grid::GRID[1] {
                        v.push(format!("grid{a}_{b}"));
                    }
                }
                v.extend(s(&["density", "mean_abs_z"]));
                v
            }
            Family::K => {
                let mut v = s(&["ref_com_offset"]);
                for k in 0..=mean_circle::SLICES {
                    let p = if k == 0 {
                        "ref_plane".to_string()
                    } else {
                        format!("ref_slice{}", k - 1)
                    };
                    v.push(format!("{p}_radius"));
                    v.push(format!("{p}_error_ratio"));
                    v.push(format!("{p}_radial_density"));
                }
                v
            }
            Family::L => s(&["chromaticity_r", "chromaticity_g", "chromaticity_b"]),
            Family::M => s(&[
                "spread0",
                "spread1",
                "spread2",
                "spread1_over_spread0",
                "spread2_over_spread0",
                "spread2_over_spread1",
                "std_centroid_dist",
            ]),
        }
    }
}

/// A sorted, duplicate-free set of families.
#[derive(Debug, Clone, PartialEq, Eq, Hash, Serialize, Deserialize)]
pub struct FeatureSet(Vec<Family>);

impl FeatureSet {
    /// Builds a set (sorted, deduplicated); empty is an error.
    pub fn new(mut f: Vec<Family>) -> Result<FeatureSet, FeatureError> {
        f.sort();
        f.dedup();
        if f.is_empty() {
            return Err(FeatureError::Empty);
        }
        Ok(FeatureSet(f))
    }
    /// The paper's set A,B,C,D (34 values).
    pub fn paper_full() -> FeatureSet {
        FeatureSet(vec![Family::A, Family::B, Family::C, Family::D])
    }
    /// Parses "A,B,C" (case-insensitive; commas, '+' or nothing between letters).
    pub fn parse(s: &str) -> Result<FeatureSet, FeatureError> {
        let mut f = Vec::new();
        for tok in s.split([',', '+', ' ']).filter(|t| !t.is_empty()) {
            for ch in tok.chars() {
                f.push(match ch.to_ascii_uppercase() {
                    'A' => Family::A,
                    'B' => Family::B,
                    'C' => Family::C,
                    'D' => Family::D,
                    'E' => Family::E,
                    'F' => Family::F,
                    'G' => Family::G,
                    'H' => Family::H,
                    'I' => Family::I,
                    'J' => Family::J,
                    'K' => Family::K,
                    'L' => Family::L,
                    'M' => Family::M,
                    _ => return Err(FeatureError::UnknownFamily(tok.to_string())),
                });
            }
        }
        FeatureSet::new(f)
    }
    pub fn families(&self) -> &[Family] {
        &self.0
    }
    pub fn contains(&self, f: Family) -> bool {
        self.0.contains(&f)
    }
    /// Total number of values.
    pub fn len(&self) -> usize {
        self.0.iter().map(|f| f.len()).sum()
    }
    pub fn is_empty(&self) -> bool {
        self.0.is_empty()
    }
    /// Names of all values, in vector order.
    pub fn names(&self) -> Vec<String> {
        self.0.iter().flat_map(|f| f.names()).collect()
    }

    /// The feature vector of a cloud.
    pub fn compute(&self, points: &[[f32; 3]], colors: &[[u8; 3]]) -> Vec<f32> {
        let p = Prepared::new(points, colors);
        self.compute_prepared(&p)
    }

    /// The feature vector of an already prepared cloud.
    pub fn compute_prepared(&self, p: &Prepared) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.len());
        for f in &self.0 {
            match f {
                Family::A => bbox::push(p, &mut out),
                Family::B => colour::push_paper(p, &mut out),
                Family::C => count::push(p, &mut out),
                Family::D => {
                    com::push(p, &mut out);
                    circle::push(p, &mut out);
                }
                Family::E => colour::push_extra(p, &mut out),
                Family::F => shape::push(p, &mut out),
                Family::G => chroma::push(p, &mut out),
                Family::H => radial::push(p, &mut out),
                Family::I => colourstats::push(p, &mut out),
                Family::J => grid::push(p, &mut out),
                Family::K => mean_circle::push(p, &mut out),
                Family::L => chromaticity::push(p, &mut out),
                Family::M => spread::push(p, &mut out),
            }
        }
        debug_assert_eq!(out.len(), self.len());
        out
    }
}

impl fmt::Display for FeatureSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s: Vec<String> = self.0.iter().map(|x| format!("{x:?}")).collect();
        write!(f, "{}", s.join(","))
    }
}

/// The paper's 34 features (A, B, C, D) of a cloud.
pub fn features34(points: &[[f32; 3]], colors: &[[u8; 3]]) -> Vec<f32> {
    FeatureSet::paper_full().compute(points, colors)
}
