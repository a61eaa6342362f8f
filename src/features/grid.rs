//! Family J `grid` (beyond the papers; shape cues of the tree recipe), all in the principal
//! frame:
//! - the extents along axes 1 and 2 (m) of 8 equal slices of the box along the principal axis
//!   (0 for an empty slice): the profile of the object along its length;
//! - a 6 × 4 occupancy grid over the principal-axis × second-axis box (fraction of the points in
//!   each cell): where the visible surface lies in the object's footprint;
//! - the density: points per m² of that box (points are occupied voxels, so this is how much of
//!   the box the visible surface fills);
//! - the mean |coordinate| along the third axis (m): how far the surface bulges off its plane.
//!
//! The slice and grid order follow the PCA axis signs (positive skew), which is deterministic.

use super::Prepared;

/// Slices along the principal axis.
pub const SLICES: usize = 8;
/// Grid cells along axis 0 and axis 1.
pub const GRID: [usize; 2] = [6, 4];
/// Number of family-J values.
pub const LEN: usize = 2 * SLICES + GRID[0] * GRID[1] + 2;

/// Family J values.
pub fn values(p: &Prepared) -> [f32; LEN] {
    let mut out = [0.0f32; LEN];
    let n = p.local.len();
    if n == 0 {
        return out;
    }
    let (lo, hi) = (p.lo, p.hi);
    let span = [hi[0] - lo[0], hi[1] - lo[1]];
    // Cell of x in k equal cells of [l, l + s] (multiplying by k / s: one division per cloud).
    let scale = |s: f32, k: usize| if s > 0.0 { k as f32 / s } else { 0.0 };
    let (sl, g0s, g1s) = (
        scale(span[0], SLICES),
        scale(span[0], GRID[0]),
        scale(span[1], GRID[1]),
    );
    let cell = |x: f32, l: f32, m: f32, k: usize| -> usize { (((x - l) * m) as usize).min(k - 1) };
    let mut smin = [[f32::INFINITY; 2]; SLICES];
    let mut smax = [[f32::NEG_INFINITY; 2]; SLICES];
    let w = 1.0 / n as f32;
    let mut absz = 0.0f64;
    for q in &p.local {
        let s = cell(q[0], lo[0], sl, SLICES);
        for a in 0..2 {
            smin[s][a] = smin[s][a].min(q[1 + a]);
            smax[s][a] = smax[s][a].max(q[1 + a]);
        }
        let g0 = cell(q[0], lo[0], g0s, GRID[0]);
        let g1 = cell(q[1], lo[1], g1s, GRID[1]);
        out[2 * SLICES + g0 * GRID[1] + g1] += w;
        absz += q[2].abs() as f64;
    }
    for s in 0..SLICES {
        for a in 0..2 {
            if smax[s][a] >= smin[s][a] {
                out[2 * s + a] = smax[s][a] - smin[s][a];
            }
        }
    }
    let area = (span[0] * span[1]).max(1e-6);
    out[LEN - 2] = n as f32 / area;
    out[LEN - 1] = (absz / n as f64) as f32;
    out
}
