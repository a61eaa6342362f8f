//! Feature families and feature sets.
//!
//! Each family is named by what it computes; the letters A–M it had first stay as aliases
//! (command line, and model files written before the names, which store the letters), so
//! `A,B,C,G,H` and `extents,packed_colour,count,damped_chromaticity,radial` are the same set.
//!
//! The paper's 34 (Thoduka et al.) = `extents` (A, 3: length, width, height), `packed_colour`
//! (B, 2: median, mean packed colour), `count` (C, 1), `circles` (D, 28: centre-of-mass offset,
//! then radius, radial density, error ratio of the whole cloud and of 8 slices along the
//! principal axis). This project adds `hsv` (E, 7), `spread_histogram` (F, 15),
//! `damped_chromaticity` (G, 5), `radial` (H, 19), `hsv_histogram` (I, 13), `grid` (J, 42), and
//! for the tree recipe `reference_circles` (K, 28: family D as the paper's reference code
//! computes it), `mean_chromaticity` (L, 3) and `spread_ratios` (M, 7). Families always appear
//! in the order A, B, … M whatever order they were asked in.

use super::{
    chromaticity, circles, count, extents, grid, hsv, packed_colour, radial, spread, FeatureError,
    Prepared,
};
use serde::{Deserialize, Serialize};
use std::fmt;

/// Declares [`Family`] and [`TABLE`] from one list: each family's doc, name and number of
/// values stand together, once, in vector order; its letter is its place in the list.
macro_rules! families {
    ($($(#[doc = $doc:literal])* $variant:ident = $name:literal, $len:expr;)*) => {
        /// A feature family (declared in the order of its letter, which is the order of the
        /// values in a feature vector).
        #[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
        pub enum Family {
            $($(#[doc = $doc])* $variant,)*
        }

        /// Every family in vector order with its name and its number of values.
        const TABLE: &[(Family, &str, usize)] = &[$((Family::$variant, $name, $len),)*];
    };
}

// The order is a feature vector's and the letters run A, B, … along it, so a family added
// later goes at the end with the next letter; one inserted in the middle would re-letter every
// model file written with letters, and the tests refuse it.
families! {
    /// A: oriented bounding box extents (length, width, height): 3.
    Extents = "extents", 3;
    /// B: the paper's colour (median, mean packed rgb): 2.
    PackedColour = "packed_colour", 2;
    /// C: number of points (occupied voxels): 1.
    Count = "count", 1;
    /// D: centre-of-mass offset + circle fits on the whole cloud and 8 slices: 28.
    Circles = "circles", circles::paper::LEN;
    /// E: session-robust colour: per-channel medians, saturation, value, hue vector: 7.
    Hsv = "hsv", hsv::summary::LEN;
    /// F: PCA spreads and ratios, centroid-distance statistics and histogram: 15.
    SpreadHistogram = "spread_histogram", spread::histogram::LEN;
    /// G: damped chromaticity, chroma and log intensity: 5.
    DampedChromaticity = "damped_chromaticity", chromaticity::damped::LEN;
    /// H: whole-cloud circle + COM offset, axial × radial histogram, robust extents: 19.
    Radial = "radial", radial::LEN;
    /// I: colour statistics: mean RGB, spread of S and V, 8-bin V histogram: 13.
    HsvHistogram = "hsv_histogram", hsv::histogram::LEN;
    /// J: slice profile (8 × 2 extents), 6 × 4 occupancy grid, density, mean |z|: 42.
    Grid = "grid", grid::LEN;
    /// K: the paper's D as its reference computes it (mean circles on the footprint plane and
    /// on 8 slices around the principal axis, signed COM offset): 28.
    ReferenceCircles = "reference_circles", circles::reference::LEN;
    /// L: mean chromaticity r, g, b: 3.
    MeanChromaticity = "mean_chromaticity", chromaticity::mean::LEN;
    /// M: PCA spreads, their three ratios, spread of the distance to the centroid: 7.
    SpreadRatios = "spread_ratios", spread::ratios::LEN;
}

impl Family {
    /// Every family, in vector order (A, B, … M).
    pub const ALL: [Family; TABLE.len()] = {
        let mut all = [Family::Extents; TABLE.len()];
        let mut i = 0;
        while i < TABLE.len() {
            all[i] = TABLE[i].0;
            i += 1;
        }
        all
    };

    fn row(self) -> &'static (Family, &'static str, usize) {
        &TABLE[self as usize]
    }

    /// The family's name (command line, config, model files).
    pub fn name(self) -> &'static str {
        self.row().1
    }

    /// The family's first name, a letter A–M (still accepted everywhere).
    pub fn letter(self) -> char {
        (b'A' + self as u8) as char
    }

    /// The family of a name or letter (case-insensitive, `-` for `_`).
    pub fn from_name(s: &str) -> Option<Family> {
        let s = s.trim().to_ascii_lowercase().replace('-', "_");
        Family::ALL.into_iter().find(|f| {
            f.name() == s || (s.len() == 1 && f.letter().to_ascii_lowercase().to_string() == s)
        })
    }

    /// Where the value `name` sits in the family's values ([`Family::names`]).
    pub fn value_index(self, name: &str) -> Option<usize> {
        self.names().iter().position(|n| n == name)
    }

    /// Every name with its letter, for messages: "extents (A), packed_colour (B), ...".
    pub fn catalogue() -> String {
        Family::ALL
            .iter()
            .map(|f| format!("{} ({})", f.name(), f.letter()))
            .collect::<Vec<_>>()
            .join(", ")
    }

    /// Number of values the family contributes.
    #[allow(clippy::len_without_is_empty)]
    pub fn len(self) -> usize {
        self.row().2
    }

    /// Names of the family's values.
    pub fn names(self) -> Vec<String> {
        let s = |v: &[&str]| v.iter().map(|x| x.to_string()).collect::<Vec<_>>();
        match self {
            Family::Extents => s(&["length", "width", "height"]),
            Family::PackedColour => s(&["median_packed_rgb", "mean_packed_rgb"]),
            Family::Count => s(&["n_points"]),
            Family::Circles => circle_names(
                ["com_offset", "circle", "slice"],
                circles::paper::SLICES,
                ["radius", "radial_density", "error_ratio"],
            ),
            Family::Hsv => s(&[
                "median_r",
                "median_g",
                "median_b",
                "mean_saturation",
                "mean_value",
                "hue_cos_sat",
                "hue_sin_sat",
            ]),
            Family::SpreadHistogram => {
                let mut v = s(&[
                    "sigma0",
                    "sigma1",
                    "sigma2",
                    "sigma1_over_sigma0",
                    "sigma2_over_sigma0",
                    "mean_centroid_dist",
                    "std_centroid_dist",
                ]);
                v.extend(numbered("dist_hist", spread::histogram::HIST_BINS));
                v
            }
            Family::DampedChromaticity => s(&[
                "median_r_chromaticity",
                "median_g_chromaticity",
                "median_chroma",
                "median_damped_saturation",
                "log_median_intensity",
            ]),
            Family::Radial => {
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
            Family::HsvHistogram => {
                let mut v = s(&["mean_r", "mean_g", "mean_b", "std_saturation", "std_value"]);
                v.extend(numbered("value_hist", hsv::histogram::V_BINS));
                v
            }
            Family::Grid => {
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
            Family::ReferenceCircles => circle_names(
                ["ref_com_offset", "ref_plane", "ref_slice"],
                circles::reference::SLICES,
                ["radius", "error_ratio", "radial_density"],
            ),
            Family::MeanChromaticity => s(&["chromaticity_r", "chromaticity_g", "chromaticity_b"]),
            Family::SpreadRatios => s(&[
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

/// Model files name a family by its name; files written before the names by its letter.
impl Serialize for Family {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        s.serialize_str(self.name())
    }
}

impl<'de> Deserialize<'de> for Family {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Family, D::Error> {
        let s = String::deserialize(d)?;
        Family::ALL
            .into_iter()
            .find(|f| f.name() == s || (s.len() == 1 && s.starts_with(f.letter())))
            .ok_or_else(|| {
                serde::de::Error::custom(format!(
                    "unknown feature family {s:?} (known: {})",
                    Family::catalogue()
                ))
            })
    }
}

/// `prefix0`, `prefix1`, ... (`n` names).
fn numbered(prefix: &str, n: usize) -> impl Iterator<Item = String> + '_ {
    (0..n).map(move |k| format!("{prefix}{k}"))
}

/// The names of a circle family: its centre-of-mass offset, then each of `measures` for the
/// whole cluster and for each of the `slices` slices (`[offset, whole, slice]` name them:
/// `{whole}_{measure}`, `{slice}{k}_{measure}`).
fn circle_names(
    [offset, whole, slice]: [&str; 3],
    slices: usize,
    measures: [&str; 3],
) -> Vec<String> {
    let mut v = vec![offset.to_string()];
    for k in 0..=slices {
        let p = if k == 0 {
            whole.to_string()
        } else {
            format!("{slice}{}", k - 1)
        };
        v.extend(measures.iter().map(|m| format!("{p}_{m}")));
    }
    v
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
        FeatureSet(vec![
            Family::Extents,
            Family::PackedColour,
            Family::Count,
            Family::Circles,
        ])
    }
    /// Parses a list of family names or letters: "extents,count", "A,B,C", "ABC", "A+C"
    /// (case-insensitive; commas, '+' or spaces between names; letters may run together).
    pub fn parse(s: &str) -> Result<FeatureSet, FeatureError> {
        let mut f = Vec::new();
        for tok in s.split([',', '+', ' ']).filter(|t| !t.is_empty()) {
            if let Some(x) = Family::from_name(tok) {
                f.push(x);
                continue;
            }
            for ch in tok.chars() {
                match Family::from_name(&ch.to_string()) {
                    Some(x) if ch.is_ascii_alphabetic() => f.push(x),
                    _ => return Err(FeatureError::UnknownFamily(tok.to_string())),
                }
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
                Family::Extents => out.extend_from_slice(&extents::values(p)),
                Family::PackedColour => out.extend_from_slice(&packed_colour::values(p.colors)),
                Family::Count => out.extend_from_slice(&count::values(p)),
                Family::Circles => out.extend_from_slice(&circles::paper::values(p)),
                Family::Hsv => out.extend_from_slice(&hsv::summary::values(p.colors)),
                Family::SpreadHistogram => out.extend_from_slice(&spread::histogram::values(p)),
                Family::DampedChromaticity => {
                    out.extend_from_slice(&chromaticity::damped::values(p.colors))
                }
                Family::Radial => out.extend_from_slice(&radial::values(p)),
                Family::HsvHistogram => out.extend_from_slice(&hsv::histogram::values(p.colors)),
                Family::Grid => out.extend_from_slice(&grid::values(p)),
                Family::ReferenceCircles => out.extend_from_slice(&circles::reference::values(p)),
                Family::MeanChromaticity => {
                    out.extend_from_slice(&chromaticity::mean::values(p.colors))
                }
                Family::SpreadRatios => out.extend_from_slice(&spread::ratios::values(p)),
            }
        }
        debug_assert_eq!(out.len(), self.len());
        out
    }
}

impl fmt::Display for FeatureSet {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s: Vec<&str> = self.0.iter().map(|x| x.name()).collect();
        write!(f, "{}", s.join(","))
    }
}

/// The paper's 34 features (extents, packed_colour, count, circles = A, B, C, D) of a cloud.
pub fn features34(points: &[[f32; 3]], colors: &[[u8; 3]]) -> Vec<f32> {
    FeatureSet::paper_full().compute(points, colors)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_table_is_in_vector_order_and_lettered_a_to_m() {
        assert_eq!(Family::ALL.len(), 13);
        for (i, (f, name, len)) in TABLE.iter().enumerate() {
            assert_eq!(Family::ALL[i], *f);
            assert_eq!(*f as usize, i, "{name} is out of the enum's order");
            assert_eq!(f.letter(), (b'A' + i as u8) as char, "{name}");
            assert_eq!(Family::from_name(name), Some(*f));
            assert_eq!(Family::from_name(&f.letter().to_string()), Some(*f));
            assert_eq!(f.names().len(), *len, "{name}");
            assert_eq!(f.len(), *len, "{name}");
        }
        // Letters model files were written with stay what they were: a family inserted in the
        // middle of the list would re-letter the ones after it.
        assert_eq!(
            Family::catalogue(),
            "extents (A), packed_colour (B), count (C), circles (D), hsv (E), \
             spread_histogram (F), damped_chromaticity (G), radial (H), hsv_histogram (I), \
             grid (J), reference_circles (K), mean_chromaticity (L), spread_ratios (M)"
        );
    }

    #[test]
    fn model_files_name_families_and_still_read_letters() {
        let set = FeatureSet::parse("A,C,H,M").unwrap();
        let json = serde_json::to_string(&set).unwrap();
        assert_eq!(json, r#"["extents","count","radial","spread_ratios"]"#);
        let back: FeatureSet = serde_json::from_str(&json).unwrap();
        assert_eq!(back, set);
        let old: FeatureSet = serde_json::from_str(r#"["A","C","H","M"]"#).unwrap();
        assert_eq!(old, set);
        let e = serde_json::from_str::<Family>(r#""Z""#)
            .unwrap_err()
            .to_string();
        assert!(e.contains("unknown feature family \"Z\""), "{e}");
        // Case and dashes are for the command line; files hold the exact spelling.
        assert!(serde_json::from_str::<Family>(r#""Extents""#).is_err());
    }
}
