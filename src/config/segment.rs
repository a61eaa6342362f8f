//! `[segment]` and `[segment.organized]`: the segmentation method and its parameters.

use super::{ConfigError, Keys, Section};
use serde::{Deserialize, Serialize};

/// How planes are removed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PlaneMode {
    /// The paper's rule: remove planes until fewer than `remaining_fraction` of the points remain.
    Multi,
    /// Remove only the dominant support plane.
    Single,
}

/// How Euclidean clusters are computed (both give the same clusters).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ClusterMethod {
    /// Breadth-first search with radius queries on a kiddo k-d tree (the reference).
    KdTree,
    /// Union-find over a grid of tolerance/sqrt(3) cells (exact, faster).
    Grid,
}

/// Which segmentation method runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SegmentMethod {
    /// Edge-aware connected components on the organized image above the support plane only
    /// (separates touching and stacked objects). Unorganized clouds fall back to `Euclidean`.
    Organized,
    /// The glovebox paper's pipeline: voxel grid, crop, RANSAC plane removal, Euclidean
    /// clusters (the faithful baseline, same clusters as PCL).
    Euclidean,
}

/// The finest length (m) a segmentation parameter may ask for: the depth sensor's step is
/// about 0.7 mm at 0.5 m (its near range) and grows with the square of the distance, so a
/// voxel, tolerance or plane distance below this separates nothing the sensor measures.
pub const MIN_LENGTH: f32 = 0.0005;

/// The organized method's default crop box: every pixel of the Xtion's field of view (its
/// 58° x 45° at fx = fy = 525 on 640 x 480: |x| <= 0.61 z, |y| <= 0.46 z) from 0.2 m out to
/// the paper's 1.4 m, rounded out. The euclidean method keeps the paper's narrower box (its
/// dense voxel table grows with the box's volume; the organized method's cost does not).
pub const FIELD_OF_VIEW_MIN: [f32; 3] = [-0.9, -0.7, 0.2];
/// See [`FIELD_OF_VIEW_MIN`].
pub const FIELD_OF_VIEW_MAX: [f32; 3] = [0.9, 0.7, 1.4];

/// Check a crop box (`lo` below `hi` on every axis, all finite), naming key `name`.
fn check_box(k: &Keys, name: &'static str, lo: [f32; 3], hi: [f32; 3]) -> Result<(), ConfigError> {
    for i in 0..3 {
        k.ensure(
            lo[i].is_finite() && hi[i].is_finite() && lo[i] < hi[i],
            name,
            || {
                format!(
                    "crop_min[{i}] = {} must be finite and below crop_max[{i}] = {}",
                    lo[i], hi[i]
                )
            },
        )?;
    }
    Ok(())
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SegmentConfig {
    /// `organized` (default) or `euclidean` (the paper's pipeline).
    pub method: SegmentMethod,
    /// Voxel-grid leaf size, metres.
    pub voxel_leaf: f32,
    /// The euclidean method's crop box, minimum corner (x, y, z) in the camera frame, metres
    /// (the paper's; the organized method has its own, `organized.crop_min`).
    pub crop_min: [f32; 3],
    /// The euclidean method's crop box, maximum corner, metres.
    pub crop_max: [f32; 3],
    pub plane_mode: PlaneMode,
    /// RANSAC iterations per plane.
    pub plane_iterations: u32,
    /// RANSAC inlier distance, metres.
    pub plane_distance: f32,
    /// Multi mode: stop removing planes once fewer than this fraction of the cropped points remain.
    pub plane_remaining_fraction: f32,
    /// Euclidean clustering tolerance, metres.
    pub cluster_tolerance: f32,
    /// Smallest cluster kept, in voxel-grid points. Default 50: the paper's 300 counted raw
    /// points, and object clusters on the shared mOSD frames average 6.6 pixels per 5 mm voxel
    /// (300 / 6.6 ≈ 45); see docs/segmentation.md.
    pub cluster_min_points: u32,
    /// Largest cluster kept, in voxel-grid points.
    pub cluster_max_points: u32,
    /// Algorithm for the Euclidean clusters.
    pub cluster_method: ClusterMethod,
    /// Parameters of the organized method (`plane_distance` and `plane_iterations` above are
    /// shared with it).
    pub organized: OrganizedConfig,
}

/// The organized, edge-aware method (`segment.method = "organized"`). Values come from the
/// sensor's physics, not from fitting frames: see docs/segmentation.md.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OrganizedConfig {
    /// Crop box minimum corner (x, y, z) in the camera frame, metres. The default is the
    /// sensor's whole field of view (58° x 45°) out to the paper's 1.4 m: an object at the
    /// image's side is kept whole. A cell with walls or other furniture in view narrows it.
    pub crop_min: [f32; 3],
    /// Crop box maximum corner, metres.
    pub crop_max: [f32; 3],
    /// Work on every `stride`-th pixel of every `stride`-th row (1 = full resolution); the
    /// objects' pixels are then assigned at full resolution. 1..=4.
    pub stride: u32,
    /// Two neighbouring pixels are on one surface only if their depths differ by less than
    /// `depth_jump_base + depth_jump_quad * z^2` (metres; the Kinect-class depth noise and
    /// quantisation grow with z^2).
    pub depth_jump_base: f32,
    /// See `depth_jump_base` (1/m).
    pub depth_jump_quad: f32,
    /// Surface normals average the tangents over a (2r+1)^2 window of working pixels.
    pub normal_radius: u32,
    /// Where a pixel's window holds a depth discontinuity, take the normal of the nearest
    /// window (shifted by up to `normal_radius`) that holds the pixel and one surface; a
    /// candidate judged with such a normal is core only where it joins the core of a region
    /// through such candidates. Off: unknown there (band).
    pub shifted_normals: bool,
    /// A pixel lies on a concave crease when the normals on its two sides (each from a window
    /// that does not reach it) bend towards each other by more than this angle, degrees.
    pub crease_angle_deg: f32,
    /// Two regions that meet (depth-continuously) merge unless at least this fraction of
    /// their boundary lies on crease pixels: pieces of one surface that unknown normals cut
    /// apart merge, surfaces that a crease divides stay apart. In [0, 1].
    pub crease_boundary_fraction: f32,
    /// Neighbours whose colours differ by more than this (Euclidean RGB distance, 0..=442) are
    /// not joined; 0 = colour is not used (colour edges help on some scenes and hurt on others).
    pub colour_edge: f32,
    /// Objects smaller than this (full-resolution pixels) are attached to the neighbour they
    /// touch most, or dropped.
    pub min_pixels: u32,
    /// Objects larger than this (full-resolution pixels) are dropped.
    pub max_pixels: u32,
    /// The support plane must face the camera: the angle between its normal and the view ray
    /// to its points is at most this, degrees.
    pub support_max_tilt_deg: f32,
    /// Segment-level cue: regions that meet depth-continuously at a convex fold are one
    /// object (a box's faces, a cup's rim between its outside and its inside).
    pub cue_convex_folds: bool,
    /// Segment-level cue: a concave boundary whose two sides are each concave at the rate of
    /// one curved surface (the inside of a bowl or a cup) joins the regions it divides.
    pub cue_curved_creases: bool,
    /// Segment-level cue: flat regions in one plane, of alike colour, with only nearer
    /// surfaces between them, are the pieces of one occluded surface.
    pub cue_occluded_pieces: bool,
    /// Segment-level cue: two regions each seen at the same two faces (two flat parts,
    /// apart by more than the crease angle), each face in one plane with its counterpart,
    /// with only nearer surfaces between them, are the pieces of one occluded box.
    pub cue_occluded_faces: bool,
    /// Segment-level cue: a region behind its neighbour along their boundary and inside its
    /// neighbour's outline in the image is the inside of an open object (a cup, a bowl).
    pub cue_rims: bool,
    /// Segment-level cue: a thin region that meets only one region, at two or more separate
    /// places, is a part of it (a handle).
    pub cue_handles: bool,
    /// Segment-level cue: a region that a strong colour boundary cuts into two parts, each
    /// more convex in the image than the region, is two objects side by side. Needs colour;
    /// without it the geometric rules stand.
    pub cue_colour_split: bool,
    /// Segment-level cue: regions seen within one region's outline in the image (bounded by
    /// it, not by the table) and not in front of it are part of it (a cup's floor).
    pub cue_enclosed: bool,
}

impl Default for OrganizedConfig {
    fn default() -> Self {
        OrganizedConfig {
            crop_min: FIELD_OF_VIEW_MIN,
            crop_max: FIELD_OF_VIEW_MAX,
            stride: 2,
            depth_jump_base: 0.003,
            depth_jump_quad: 0.01,
            normal_radius: 2,
            shifted_normals: true,
            crease_angle_deg: 25.0,
            crease_boundary_fraction: 0.5,
            colour_edge: 0.0,
            min_pixels: 150,
            max_pixels: 200_000,
            support_max_tilt_deg: 85.0,
            cue_convex_folds: false,
            cue_curved_creases: false,
            cue_occluded_pieces: true,
            cue_occluded_faces: true,
            cue_rims: true,
            cue_handles: false,
            cue_colour_split: true,
            cue_enclosed: true,
        }
    }
}

impl Default for SegmentConfig {
    fn default() -> Self {
        SegmentConfig {
            method: SegmentMethod::Organized,
            voxel_leaf: 0.005,
            crop_min: [-0.4, -0.6, 0.2],
            crop_max: [0.4, 0.35, 1.4],
            plane_mode: PlaneMode::Multi,
            plane_iterations: 50,
            plane_distance: 0.01,
            plane_remaining_fraction: 0.3,
            cluster_tolerance: 0.02,
            cluster_min_points: 50,
            cluster_max_points: 25000,
            cluster_method: ClusterMethod::Grid,
            organized: OrganizedConfig::default(),
        }
    }
}

impl SegmentConfig {
    /// The crop box of the method that runs, `(min, max)`.
    pub fn crop_box(&self) -> ([f32; 3], [f32; 3]) {
        match self.method {
            SegmentMethod::Organized => (self.organized.crop_min, self.organized.crop_max),
            SegmentMethod::Euclidean => (self.crop_min, self.crop_max),
        }
    }

    /// Set both methods' crop boxes (a cloud stored in another frame, a cell's own box).
    pub fn set_crop_box(&mut self, lo: [f32; 3], hi: [f32; 3]) {
        (self.crop_min, self.crop_max) = (lo, hi);
        (self.organized.crop_min, self.organized.crop_max) = (lo, hi);
    }
}

impl Section for SegmentConfig {
    const NAME: &'static str = "segment";

    fn validate(&self) -> Result<(), ConfigError> {
        let k = Keys::of(self);
        k.positive("voxel_leaf", self.voxel_leaf)?;
        k.resolvable("voxel_leaf", self.voxel_leaf)?;
        k.ensure(self.voxel_leaf <= 0.5, "voxel_leaf", || {
            format!("{} m is absurdly large (max 0.5)", self.voxel_leaf)
        })?;
        check_box(&k, "crop_min", self.crop_min, self.crop_max)?;
        k.in_range("plane_iterations", self.plane_iterations, 1..=100_000)?;
        k.positive("plane_distance", self.plane_distance)?;
        k.resolvable("plane_distance", self.plane_distance)?;
        let f = self.plane_remaining_fraction;
        k.ensure(f > 0.0 && f <= 1.0, "plane_remaining_fraction", || {
            format!("must be in (0, 1], got {f}")
        })?;
        k.positive("cluster_tolerance", self.cluster_tolerance)?;
        k.resolvable("cluster_tolerance", self.cluster_tolerance)?;
        k.ensure(self.cluster_min_points > 0, "cluster_min_points", || {
            "must be at least 1"
        })?;
        k.ensure(
            self.cluster_min_points <= self.cluster_max_points,
            "cluster_min_points",
            || {
                format!(
                    "min {} is above cluster_max_points {}",
                    self.cluster_min_points, self.cluster_max_points
                )
            },
        )?;
        self.organized.validate()
    }
}

impl Section for OrganizedConfig {
    const NAME: &'static str = "segment.organized";

    fn validate(&self) -> Result<(), ConfigError> {
        let k = Keys::of(self);
        check_box(&k, "crop_min", self.crop_min, self.crop_max)?;
        k.in_range("stride", self.stride, 1..=4)?;
        k.within("depth_jump_base", self.depth_jump_base, 1.0)?;
        k.within("depth_jump_quad", self.depth_jump_quad, 1.0)?;
        k.ensure(
            self.depth_jump_base + self.depth_jump_quad > 0.0,
            "depth_jump_base",
            || "depth_jump_base and depth_jump_quad cannot both be 0 (no pixel would join)",
        )?;
        k.in_range("normal_radius", self.normal_radius, 1..=8)?;
        let a = self.crease_angle_deg;
        k.ensure(
            a.is_finite() && a > 0.0 && a < 180.0,
            "crease_angle_deg",
            || format!("must be in (0, 180) degrees, got {a}"),
        )?;
        k.within("colour_edge", self.colour_edge, 442.0)?;
        k.within(
            "crease_boundary_fraction",
            self.crease_boundary_fraction,
            1.0,
        )?;
        k.ensure(
            self.min_pixels > 0 && self.min_pixels <= self.max_pixels,
            "min_pixels",
            || {
                format!(
                    "must be in 1..=max_pixels ({}), got {}",
                    self.max_pixels, self.min_pixels
                )
            },
        )?;
        let t = self.support_max_tilt_deg;
        k.ensure(
            t.is_finite() && t > 0.0 && t <= 90.0,
            "support_max_tilt_deg",
            || format!("must be in (0, 90] degrees, got {t}"),
        )
    }
}
