//! The classification cloud of a cluster: the cloud the classifier sees, built the way its
//! training clouds were made.
//!
//! The atwork training clouds are *occupied-voxel points*: every point is the centre of one
//! occupied cell of a 2.5 mm lattice (checked on the files: each coordinate is `offset + k·leaf`
//! to 10⁻⁵ of a leaf, one point per cell), in a robot frame whose z axis is the table normal.
//! The segmentation's own voxel points (5 mm centroids) differ from that by ~4× in point count
//! alone, so the daemon rebuilds each cluster from its own input pixels
//! ([`crate::pipeline::Cluster::indices`]):
//!
//! 1. back-project the pixels (`x = (u − cx)/fx · z`, as `pipeline::points`), or take the
//!    cloud's points;
//! 2. express them in the lattice basis: with a table normal `up`, (e₁, e₂, up) with e₁ the
//!    input frame's x axis made perpendicular to `up` (so horizontal faces are lattice faces, as
//!    in the robot-frame training clouds); without one, the input frame's own axes;
//! 3. one point per occupied cell `floor(q / leaf)`: the cell centre `(k + ½)·leaf`, mapped back
//!    to the input frame, with the mean colour (rounded) of the cell's pixels;
//! 4. cells in ascending (k₂, k₁, k₀) order, so the result is deterministic.
//!
//! Points are returned in the input (camera) frame, like the cluster's other fields; the
//! features are invariant to rigid motions, and the lattice centres are exactly `leaf` apart.

use crate::frame::{flags, Intrinsics, RawFrame};
use crate::pointcloud::PointCloud;

/// Failures of the classification-cloud builder.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    #[error("voxel leaf {0} m is not a positive finite size")]
    BadLeaf(f32),
    #[error("up vector {0:?} is not a finite non-zero vector")]
    BadUp([f32; 3]),
    #[error("point index {index} outside the input's {len} points")]
    IndexOutOfRange { index: u32, len: usize },
    #[error("bad frame: {0}")]
    BadFrame(String),
    #[error("cloud has {points} points but {colors} colours")]
    ColourCount { points: usize, colors: usize },
}

/// Lattice coordinates are kept within ±2²⁰ cells (2.6 km at 2.5 mm); points beyond are dropped.
const CELL_RANGE: f32 = (1 << 20) as f32;

/// The orthonormal lattice basis (rows e₁, e₂, e₃) for an optional table normal: e₃ = `up`
/// normalised, e₁ the input frame's x axis made perpendicular to it (its z axis when x is
/// within ~6° of `up`), e₂ = e₃ × e₁; the identity without `up`. `q = B·p` expresses a point in
/// this robot-like frame (z up), which is the frame of an exported training cloud.
pub fn lattice_basis(up: Option<[f32; 3]>) -> Result<[[f32; 3]; 3], CloudError> {
    basis(up)
}

fn basis(up: Option<[f32; 3]>) -> Result<[[f32; 3]; 3], CloudError> {
    let Some(u) = up else {
        return Ok([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    };
    let n = (u[0] * u[0] + u[1] * u[1] + u[2] * u[2]).sqrt();
    if !n.is_finite() || n < 1e-6 {
        return Err(CloudError::BadUp(u));
    }
    let z = [u[0] / n, u[1] / n, u[2] / n];
    // e1 = the input's x axis without its `up` part (its z axis if x is nearly vertical).
    let mut x = [1.0 - z[0] * z[0], -z[0] * z[1], -z[0] * z[2]];
    let mut l = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
    if l < 0.1 {
        x = [-z[2] * z[0], -z[2] * z[1], 1.0 - z[2] * z[2]];
        l = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
    }
    let x = [x[0] / l, x[1] / l, x[2] / l];
    let y = [
        z[1] * x[2] - z[2] * x[1],
        z[2] * x[0] - z[0] * x[2],
        z[0] * x[1] - z[1] * x[0],
    ];
    Ok([x, y, z])
}

fn check_leaf(leaf: f32) -> Result<(), CloudError> {
    if leaf.is_finite() && leaf > 0.0 {
        Ok(())
    } else {
        Err(CloudError::BadLeaf(leaf))
    }
}

/// Occupied-voxel points of `points` (with one colour each, or none: black) on a `leaf` lattice
/// aligned with `up` (see the module docs). The core of [`from_frame`] and [`from_cloud`]; also
/// what a training-cloud export applies. Non-finite points are skipped.
pub fn voxelise(
    points: &[[f32; 3]],
    colors: &[[u8; 3]],
    leaf: f32,
    up: Option<[f32; 3]>,
) -> Result<PointCloud, CloudError> {
    check_leaf(leaf)?;
    if !colors.is_empty() && colors.len() != points.len() {
        return Err(CloudError::ColourCount {
            points: points.len(),
            colors: colors.len(),
        });
    }
    let b = basis(up)?;
    let mut cells = Builder::new(leaf, b, points.len());
    for (i, p) in points.iter().enumerate() {
        cells.push(*p, colors.get(i).copied().unwrap_or([0, 0, 0]));
    }
    Ok(cells.finish())
}

/// The classification cloud of the pixels `indices` (row-major `v·width + u`, as in
/// [`crate::pipeline::Cluster::indices`]) of a depth + colour frame, at voxel `leaf` (m) on a
/// lattice aligned with the table normal `up` (camera frame; `None`: camera axes). Pixels
/// without depth are skipped; colour is black when the frame has none. The frame's intrinsics
/// are used as the segmentation uses them (all zero: the nominal VGA values).
pub fn from_frame(
    frame: &RawFrame,
    indices: &[u32],
    leaf: f32,
    up: Option<[f32; 3]>,
) -> Result<PointCloud, CloudError> {
    check_leaf(leaf)?;
    let h = &frame.header;
    let (w, ht) = (h.depth_width, h.depth_height);
    if w == 0
        || ht == 0
        || w as usize > crate::frame::MAX_WIDTH
        || ht as usize > crate::frame::MAX_HEIGHT
    {
        return Err(CloudError::BadFrame(format!(
            "depth size {w}x{ht} outside 1x1..={}x{}",
            crate::frame::MAX_WIDTH,
            crate::frame::MAX_HEIGHT
        )));
    }
    let k = if h.intrinsics == Intrinsics::default() {
        Intrinsics::nominal(w, ht)
    } else {
        h.intrinsics
    };
    if !(k.fx.is_finite() && k.fy.is_finite() && k.cx.is_finite() && k.cy.is_finite())
        || k.fx <= 0.0
        || k.fy <= 0.0
    {
        return Err(CloudError::BadFrame(format!(
            "invalid intrinsics fx={} fy={} cx={} cy={}",
            k.fx, k.fy, k.cx, k.cy
        )));
    }
    let color = (h.flags & flags::HAS_COLOR != 0 && h.color_width == w && h.color_height == ht)
        .then(|| frame.color())
        .filter(|c| c.len() == w as usize * ht as usize * 3);
    let depth = frame.depth();
    let b = basis(up)?;
    let mut cells = Builder::new(leaf, b, indices.len());
    let wu = w as usize;
    for &i in indices {
        let iu = i as usize;
        let Some(&d) = depth.get(iu) else {
            return Err(CloudError::IndexOutOfRange {
                index: i,
                len: depth.len(),
            });
        };
        if d == 0 {
            continue;
        }
        let (u, v) = (iu % wu, iu / wu);
        let z = d as f32 * 0.001;
        // The same expression as pipeline::points (ray tables), so the points are identical.
        let p = [
            z * ((u as f32 - k.cx) / k.fx),
            z * ((v as f32 - k.cy) / k.fy),
            z,
        ];
        let c = match color {
            Some(c) => [c[3 * iu], c[3 * iu + 1], c[3 * iu + 2]],
            None => [0, 0, 0],
        };
        cells.push(p, c);
    }
    Ok(cells.finish())
}

/// The classification cloud of the points `indices` of a cloud (organized or not: point
/// index), at voxel `leaf` (m) on a lattice aligned with `up` (the cloud's frame; `None`: its
/// axes). Invalid (non-finite) points are skipped; missing colours are black.
pub fn from_cloud(
    cloud: &PointCloud,
    indices: &[u32],
    leaf: f32,
    up: Option<[f32; 3]>,
) -> Result<PointCloud, CloudError> {
    check_leaf(leaf)?;
    if !cloud.colors.is_empty() && cloud.colors.len() != cloud.points.len() {
        return Err(CloudError::ColourCount {
            points: cloud.points.len(),
            colors: cloud.colors.len(),
        });
    }
    let b = basis(up)?;
    let mut cells = Builder::new(leaf, b, indices.len());
    for &i in indices {
        let Some(p) = cloud.points.get(i as usize) else {
            return Err(CloudError::IndexOutOfRange {
                index: i,
                len: cloud.points.len(),
            });
        };
        let c = cloud.colors.get(i as usize).copied().unwrap_or([0, 0, 0]);
        cells.push(*p, c);
    }
    Ok(cells.finish())
}

/// Cell accumulation: (packed cell key, colour) per point, sorted, then one point per run.
struct Builder {
    leaf: f32,
    inv: f32,
    b: [[f32; 3]; 3],
    keys: Vec<(u64, [u8; 3])>,
}

const BITS: u32 = 21;
const MASK: u64 = (1 << BITS) - 1;
const BIAS: i64 = 1 << 20;

impl Builder {
    fn new(leaf: f32, b: [[f32; 3]; 3], n: usize) -> Builder {
        Builder {
            leaf,
            inv: 1.0 / leaf,
            b,
            keys: Vec::with_capacity(n),
        }
    }

    fn push(&mut self, p: [f32; 3], c: [u8; 3]) {
        if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
            return;
        }
        let mut key = 0u64;
        for r in (0..3).rev() {
            let q = (self.b[r][0] * p[0] + self.b[r][1] * p[1] + self.b[r][2] * p[2]) * self.inv;
            let k = q.floor();
            if k.abs() >= CELL_RANGE {
                return;
            }
            key = (key << BITS) | ((k as i64 + BIAS) as u64 & MASK);
        }
        self.keys.push((key, c));
    }

    fn finish(mut self) -> PointCloud {
        // Key order = (k2, k1, k0) ascending; colours sorted too, so the result is unique.
        self.keys.sort_unstable();
        let mut out = PointCloud::default();
        let mut i = 0;
        while i < self.keys.len() {
            let key = self.keys[i].0;
            let mut j = i;
            let mut s = [0u32; 3];
            while j < self.keys.len() && self.keys[j].0 == key {
                let c = self.keys[j].1;
                for a in 0..3 {
                    s[a] += c[a] as u32;
                }
                j += 1;
            }
            let n = (j - i) as u32;
            let mut q = [0f32; 3];
            for (a, qa) in q.iter_mut().enumerate() {
                let k = ((key >> (BITS * a as u32)) & MASK) as i64 - BIAS;
                *qa = (k as f32 + 0.5) * self.leaf;
            }
            // Back to the input frame: p = Bᵀ q.
            let b = &self.b;
            let p = [
                b[0][0] * q[0] + b[1][0] * q[1] + b[2][0] * q[2],
                b[0][1] * q[0] + b[1][1] * q[1] + b[2][1] * q[2],
                b[0][2] * q[0] + b[1][2] * q[1] + b[2][2] * q[2],
            ];
            out.points.push(p);
            out.colors.push([
                ((s[0] + n / 2) / n) as u8,
                ((s[1] + n / 2) / n) as u8,
                ((s[2] + n / 2) / n) as u8,
            ]);
            i = j;
        }
        out.width = out.points.len() as u32;
        out.height = 1;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn frame(w: u32, h: u32) -> Box<RawFrame> {
        let mut f = RawFrame::boxed_zeroed();
        f.header.depth_width = w;
        f.header.depth_height = h;
        f.header.color_width = w;
        f.header.color_height = h;
        f.header.flags = flags::HAS_COLOR | flags::REGISTERED;
        f.header.intrinsics = Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: (w as f32 - 1.0) / 2.0,
            cy: (h as f32 - 1.0) / 2.0,
        };
        f
    }

    #[test]
    fn one_point_per_occupied_cell_at_its_centre_with_the_mean_colour() {
        let pts = [
            [0.0011, 0.0001, 0.0002],
            [0.0024, 0.0020, 0.0010],
            [0.0026, 0.0001, 0.0001],
            [-0.0001, 0.0, 0.0],
        ];
        let cols = [[10, 20, 30], [20, 40, 61], [1, 1, 1], [9, 9, 9]];
        let c = voxelise(&pts, &cols, 0.0025, None).unwrap();
        assert_eq!(c.len(), 3);
        // Order (k2, k1, k0): cells (-1,0,0), (0,0,0), (1,0,0).
        let want = [
            [-0.00125, 0.00125, 0.00125],
            [0.00125; 3],
            [0.00375, 0.00125, 0.00125],
        ];
        for (p, w) in c.points.iter().zip(&want) {
            for a in 0..3 {
                assert!((p[a] - w[a]).abs() < 1e-7, "{p:?} vs {w:?}");
            }
        }
        assert_eq!(c.colors, vec![[9, 9, 9], [15, 30, 46], [1, 1, 1]]);
        assert_eq!((c.width, c.height), (3, 1));
    }

    #[test]
    fn the_lattice_follows_up_so_a_tilted_plane_fills_one_layer() {
        // A plane perpendicular to a tilted `up`, sampled densely: on the up-aligned lattice it
        // is one layer of cells (count ≈ area / leaf²); on the camera axes it spans several.
        let up = [0.0f32, -0.93, -0.37];
        let n = (up[1] * up[1] + up[2] * up[2]).sqrt();
        let z = [0.0, up[1] / n, up[2] / n];
        let e1 = [1.0f32, 0.0, 0.0];
        let e2 = [0.0, -z[2], z[1]];
        let mut pts = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let (a, b) = (0.0001 + i as f32 * 0.0005, 0.0001 + j as f32 * 0.0005);
                // 0.3 mm above a lattice plane, so float noise cannot split the layer.
                let h = 0.0003;
                pts.push([
                    a * e1[0] + b * e2[0] + h * z[0],
                    a * e1[1] + b * e2[1] + h * z[1],
                    a * e1[2] + b * e2[2] + h * z[2],
                ]);
            }
        }
        let aligned = voxelise(&pts, &[], 0.0025, Some(up)).unwrap();
        let camera = voxelise(&pts, &[], 0.0025, None).unwrap();
        assert_eq!(aligned.len(), 20 * 20);
        assert!(camera.len() > 480, "camera-axis lattice: {}", camera.len());
        // Neighbouring centres are exactly one leaf apart in any frame.
        let d = |p: [f32; 3], q: [f32; 3]| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        };
        assert!((d(aligned.points[0], aligned.points[1]) - 0.0025).abs() < 1e-6);
    }

    #[test]
    fn frame_pixels_back_project_like_the_segmentation() {
        let mut f = frame(4, 3);
        f.depth_mut()
            .copy_from_slice(&[0, 1000, 0, 0, 0, 0, 0, 2000, 0, 0, 0, 500]);
        for (i, c) in f.color_mut().iter_mut().enumerate() {
            *c = i as u8;
        }
        // Leaf 10 µm: every pixel its own cell, centres within 5 µm of the pixel's point.
        let c = from_frame(&f, &[1, 7, 11, 2], 1e-5, None).unwrap();
        assert_eq!(c.len(), 3, "pixel 2 has no depth");
        let mut pts = crate::pipeline::points::Points::default();
        let k = f.header.intrinsics;
        pts.from_depth(f.depth(), Some(f.color()), 4, 3, &k)
            .unwrap();
        for (i, want) in pts.xyz.iter().enumerate() {
            let got = c
                .points
                .iter()
                .position(|p| (0..3).all(|a| (p[a] - want[a]).abs() < 1e-5))
                .unwrap_or_else(|| panic!("point {want:?} missing in {:?}", c.points));
            assert_eq!(c.colors[got], pts.rgb[i]);
        }
    }

    #[test]
    fn clouds_use_point_indices_and_skip_invalid_points() {
        let cloud = PointCloud {
            points: vec![
                [0.0, 0.0, 1.0],
                [f32::NAN; 3],
                [0.01, 0.0, 1.0],
                [0.5, 0.5, 0.5],
            ],
            colors: vec![[1, 2, 3], [4, 5, 6], [7, 8, 9], [0, 0, 0]],
            labels: None,
            width: 4,
            height: 1,
        };
        let c = from_cloud(&cloud, &[0, 1, 2], 0.0025, None).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c.colors, vec![[1, 2, 3], [7, 8, 9]]);
        assert_eq!(
            from_cloud(&cloud, &[0, 4], 0.0025, None),
            Err(CloudError::IndexOutOfRange { index: 4, len: 4 })
        );
    }

    #[test]
    fn bad_arguments_are_errors_not_panics() {
        let f = frame(4, 3);
        assert_eq!(
            from_frame(&f, &[12], 0.0025, None),
            Err(CloudError::IndexOutOfRange { index: 12, len: 12 })
        );
        assert_eq!(
            from_frame(&f, &[0], 0.0, None),
            Err(CloudError::BadLeaf(0.0))
        );
        assert!(matches!(
            from_frame(&f, &[0], 0.0025, Some([0.0; 3])),
            Err(CloudError::BadUp(_))
        ));
        let mut g = frame(4, 3);
        g.header.intrinsics.fx = -1.0;
        assert!(matches!(
            from_frame(&g, &[0], 0.0025, None),
            Err(CloudError::BadFrame(_))
        ));
        g.header.depth_width = 0;
        assert!(matches!(
            from_frame(&g, &[0], 0.0025, None),
            Err(CloudError::BadFrame(_))
        ));
        assert!(matches!(
            voxelise(&[[0.0; 3]], &[[0; 3], [0; 3]], 0.0025, None),
            Err(CloudError::ColourCount { .. })
        ));
        // Far-away and non-finite points are dropped, not wrapped around.
        let c = voxelise(
            &[[1e9, 0.0, 0.0], [f32::INFINITY, 0.0, 0.0]],
            &[],
            0.0025,
            None,
        )
        .unwrap();
        assert!(c.is_empty());
        // Empty input: empty cloud.
        assert!(from_frame(&f, &[], 0.0025, None).unwrap().is_empty());
    }
}
