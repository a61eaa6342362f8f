//! Family C `count`: the number of points. The clouds are voxelised on a 2.5 mm grid, so this is the
//! number of occupied voxels, i.e. a measure of the visible surface area.

use super::Prepared;

/// Appends the point count.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    out.push(p.local.len() as f32);
}
