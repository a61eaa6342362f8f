//! Stage 2: voxel-grid downsampling.
//!
//! Same semantics as PCL's `VoxelGrid`: a point falls in cell `floor(p / leaf)` (computed as
//! `floor(p * (1 / leaf))`) and each occupied cell becomes one point, the mean of its members
//! (colour averaged too). Output order is by cell index, z slowest and x fastest.
//!
//! Only cells that intersect the crop box can yield a centroid inside it (a centroid lies in
//! its cell), so points whose cell lies entirely outside the crop box are skipped here; the
//! crop stage then tests the centroids exactly. The result equals voxelising everything first.
//!
//! Three ways to the same voxels:
//! - [`fused`]: straight from the depth image or cloud, one pass, a dense cell table over the
//!   crop box (the fast path);
//! - [`hashed`]: from the valid points, an open-addressing hash table of cells (crop boxes of
//!   too many cells for the dense table);
//! - [`sorted`]: an LSD radix sort of `(cell key, point index)`, the reference and the
//!   fallback for grids beyond 32-bit cell keys.

use crate::pipeline::SegmentError;
use fused::{Acc, Chunk};

mod fused;
mod hashed;
mod sorted;

pub use fused::Source;

/// Marks a point that belongs to no voxel (its cell lies outside the crop box).
pub const NO_VOXEL: u32 = u32::MAX;

#[derive(Debug, Default)]
pub struct VoxelGrid {
    /// Centroid of each voxel.
    pub centroids: Vec<[f32; 3]>,
    /// Mean colour of each voxel.
    pub colors: Vec<[u8; 3]>,
    /// Number of input points in each voxel.
    pub counts: Vec<u32>,
    /// After `run` / `run_hashed`: voxel of each input point (index into `centroids`), or
    /// [`NO_VOXEL`]. Empty after `run_fused`: see [`VoxelGrid::for_each_point_voxel`].
    pub point_voxel: Vec<u32>,
    keys: Vec<u64>,
    scratch: Vec<u64>,
    // hashed variant
    table: Vec<(u32, u32)>,
    sums: Vec<([f32; 3], [u32; 3], u32)>,
    column: Vec<(u64, u32, u32)>,
    slots: Vec<u32>,
    // fused variant: voxel of every cell of the crop box (dense, EMPTY32 = none), and per
    // voxel its cell and its running sums
    dense: Vec<u32>,
    /// Voxel sums; all zero outside `run_fused` (entries are reset as they are read), so
    /// that a new voxel needs no initialisation.
    acc: Vec<Acc>,
    vox_cell: Vec<u32>,
    /// Voxels (and cells in `vox_cell`) of the last fused frame.
    nvox: usize,
    chunk: Option<Box<Chunk>>,
    /// Fused pass: cell key of every input point (EMPTY32 = none); with `dense`, which is
    /// kept until the next frame, it gives each input point's voxel.
    pix_key: Vec<u32>,
    /// The last frame went through the fused pass (`pix_key` and `dense` describe it).
    fused: bool,
}

const EMPTY: u64 = u64::MAX;
const EMPTY32: u32 = u32::MAX;

/// `floor(x)` as an integer (saturating; NaN gives 0) without a libm call: `f32::floor` is a
/// function call on baseline x86-64, which made it the most expensive part of this stage.
#[inline(always)]
pub(crate) fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    // saturating: below i64::MIN the cast gives MIN and the correction would overflow
    t.saturating_sub(((t as f32) > x) as i64)
}

/// The integer cell range `[lo, hi]` per axis covering `[min, max]`.
pub(crate) fn cell_range(
    min: [f32; 3],
    max: [f32; 3],
    inv: f32,
) -> Result<([i64; 3], [u64; 3]), SegmentError> {
    let mut lo = [0i64; 3];
    let mut n = [0u64; 3];
    for a in 0..3 {
        let l = (min[a] * inv).floor();
        let h = (max[a] * inv).floor();
        if !(l.is_finite() && h.is_finite()) || l.abs() > 1e15 || h.abs() > 1e15 || h < l {
            return Err(SegmentError::GridTooFine(format!(
                "axis {a}: [{}, {}] m in cells of {} m",
                min[a],
                max[a],
                1.0 / inv
            )));
        }
        lo[a] = l as i64;
        n[a] = (h as i64 - l as i64 + 1) as u64;
    }
    Ok((lo, n))
}

/// Cell indexing of the crop box for the sorted and hashed grids: the cell of a point
/// (saturating float -> int casts: far-away points land outside the range) and its key, z
/// slowest and x fastest.
#[derive(Clone, Copy)]
pub(super) struct CellIndex {
    inv: f32,
    lo: [i64; 3],
    n: [u64; 3],
    nx: u64,
    nxy: u64,
}

impl CellIndex {
    /// `n` cells per axis from cell `lo`, cells of `1 / inv` metres; also the number of cells,
    /// or an error when it does not fit 128 bits.
    pub(super) fn new(
        inv: f32,
        lo: [i64; 3],
        n: [u64; 3],
        leaf: f32,
    ) -> Result<(CellIndex, u128), SegmentError> {
        let cells = (n[0] as u128)
            .checked_mul(n[1] as u128)
            .and_then(|c| c.checked_mul(n[2] as u128))
            .ok_or_else(|| {
                SegmentError::GridTooFine(format!("{n:?} cells of {leaf} m per axis"))
            })?;
        let (nx, nxy) = (n[0], n[0] * n[1]);
        Ok((
            CellIndex {
                inv,
                lo,
                n,
                nx,
                nxy,
            },
            cells,
        ))
    }

    /// The key of the cell of `p`, or None when it lies outside the box's cells.
    #[inline(always)]
    pub(super) fn key(&self, p: &[f32; 3]) -> Option<u64> {
        let (inv, lo, n) = (self.inv, self.lo, self.n);
        let cx = floor_i64(p[0] * inv).saturating_sub(lo[0]);
        let cy = floor_i64(p[1] * inv).saturating_sub(lo[1]);
        let cz = floor_i64(p[2] * inv).saturating_sub(lo[2]);
        if cx < 0 || cy < 0 || cz < 0 || cx as u64 >= n[0] || cy as u64 >= n[1] || cz as u64 >= n[2]
        {
            return None;
        }
        Some(cz as u64 * self.nxy + cy as u64 * self.nx + cx as u64)
    }
}

/// Add a point and its colour to a cell's running sums (the hashed and sorted passes).
#[inline(always)]
fn add_point(sum: &mut [f32; 3], color_sum: &mut [u32; 3], p: &[f32; 3], c: &[u8; 3]) {
    for a in 0..3 {
        sum[a] += p[a];
        color_sum[a] += c[a] as u32;
    }
}

impl VoxelGrid {
    /// Append a voxel: the mean of `m` points summing to `s`, colours summing to `c`.
    #[inline]
    pub(super) fn push_voxel(&mut self, s: [f32; 3], c: [u32; 3], m: u32) {
        let inv_m = 1.0 / m as f32;
        self.centroids
            .push([s[0] * inv_m, s[1] * inv_m, s[2] * inv_m]);
        self.colors.push([
            ((c[0] + m / 2) / m) as u8,
            ((c[1] + m / 2) / m) as u8,
            ((c[2] + m / 2) / m) as u8,
        ]);
        self.counts.push(m);
    }

    /// Every pass's start: forget the previous frame's voxels, check the leaf and compute the
    /// crop box's cell range. Returns (1 / leaf, lowest cell, cells per axis).
    fn begin_frame(
        &mut self,
        leaf: f32,
        crop_min: [f32; 3],
        crop_max: [f32; 3],
    ) -> Result<(f32, [i64; 3], [u64; 3]), SegmentError> {
        self.fused = false;
        self.centroids.clear();
        self.colors.clear();
        self.counts.clear();
        self.point_voxel.clear();
        if !(leaf.is_finite() && leaf > 0.0) {
            return Err(SegmentError::Config(format!(
                "voxel leaf must be positive, got {leaf}"
            )));
        }
        let inv = 1.0 / leaf;
        let (lo, n) = cell_range(crop_min, crop_max, inv)?;
        Ok((inv, lo, n))
    }

    /// After [`VoxelGrid::run_fused`]: `f(input index, voxel)` for every input point in a
    /// voxel (after the other variants: for every valid point by its index in their input,
    /// from [`VoxelGrid::point_voxel`]).
    pub fn for_each_point_voxel(&self, mut f: impl FnMut(usize, u32)) {
        if self.fused {
            for (i, &k) in self.pix_key.iter().enumerate() {
                if k != EMPTY32 {
                    f(i, self.dense[k as usize]);
                }
            }
        } else {
            for (i, &v) in self.point_voxel.iter().enumerate() {
                if v != NO_VOXEL {
                    f(i, v);
                }
            }
        }
    }

    /// The voxel (or [`NO_VOXEL`]) of each input point of the last frame, as
    /// [`VoxelGrid::for_each_point_voxel`] sees them; `n` inputs.
    pub fn input_voxels(&self, n: usize) -> Vec<u32> {
        let mut out = vec![NO_VOXEL; n];
        self.for_each_point_voxel(|i, v| out[i] = v);
        out
    }

    pub fn len(&self) -> usize {
        self.centroids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.centroids.is_empty()
    }
}

/// Test helpers shared by the variants' tests.
#[cfg(test)]
pub(super) mod testing {
    use super::VoxelGrid;

    /// A crop box that holds everything the tests make.
    pub const BIG: [f32; 3] = [-10.0, -10.0, -10.0];
    pub const BIG_MAX: [f32; 3] = [10.0, 10.0, 10.0];

    /// Voxel `vb` of `b` is voxel `va` of `a` (count, colour, centroid), and `map` (b's ids to
    /// a's, `u32::MAX` = not seen yet) stays one-to-one: the same partition of the points.
    pub fn same_voxel(a: &VoxelGrid, va: u32, b: &VoxelGrid, vb: u32, map: &mut [u32], i: usize) {
        let m = &mut map[vb as usize];
        if *m == u32::MAX {
            *m = va;
        }
        assert_eq!(*m, va, "point {i}");
        assert_eq!(a.counts[va as usize], b.counts[vb as usize]);
        assert_eq!(a.colors[va as usize], b.colors[vb as usize]);
        for k in 0..3 {
            let d = a.centroids[va as usize][k] - b.centroids[vb as usize][k];
            assert!(d.abs() < 1e-6);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::testing::{BIG, BIG_MAX};
    use super::*;

    #[test]
    fn floor_without_libm_matches_floor() {
        for x in [
            0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 2.9999, -2.0001, 123456.7, -80.00001, 1e-30,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
        assert_eq!(floor_i64(f32::NAN), 0);
        assert_eq!(floor_i64(1e30), i64::MAX);
        assert_eq!(floor_i64(-1e30), i64::MIN);
    }

    #[test]
    fn cells_outside_the_crop_box_are_skipped() {
        let xyz = [[0.0, 0.0, 1.0], [0.0, 0.0, 3.0], [1e30, 0.0, 1.0]];
        let rgb = [[0; 3]; 3];
        let mut g = VoxelGrid::default();
        g.run(&xyz, &rgb, 0.005, [-1.0, -1.0, 0.2], [1.0, 1.0, 1.4])
            .unwrap();
        assert_eq!(g.len(), 1);
        assert_eq!(g.point_voxel, vec![0, NO_VOXEL, NO_VOXEL]);
    }

    #[test]
    fn absurd_leaf_sizes_are_errors_not_panics() {
        let xyz = [[0.0, 0.0, 1.0]];
        let rgb = [[0; 3]];
        let mut g = VoxelGrid::default();
        assert!(g.run(&xyz, &rgb, -0.01, BIG, BIG_MAX).is_err());
        assert!(g.run(&xyz, &rgb, 0.0, BIG, BIG_MAX).is_err());
        assert!(g.run(&xyz, &rgb, 1e-12, BIG, BIG_MAX).is_err());
        assert!(g.run(&xyz, &rgb, f32::NAN, BIG, BIG_MAX).is_err());
        g.run(&[], &[], 0.005, BIG, BIG_MAX).unwrap();
        assert!(g.is_empty());
    }
}
