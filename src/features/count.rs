//! Family C `count`: the number of points. The clouds are voxelised on a 2.5 mm grid, so this is the
//! number of occupied voxels, i.e. a measure of the visible surface area.

use super::Prepared;

/// The point count.
pub fn values(p: &Prepared) -> [f32; 1] {
    [p.local.len() as f32]
}
