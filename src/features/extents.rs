//! Family A `extents`: the oriented bounding box (length, width, height along the principal axes).

use super::Prepared;

/// Extents (m) of the cloud along its principal axes: length ≥ width ≥ height in the usual case
/// (it is the spread, not the variance, so ties may reorder them slightly).
pub fn values(p: &Prepared) -> [f32; 3] {
    [p.hi[0] - p.lo[0], p.hi[1] - p.lo[1], p.hi[2] - p.lo[2]]
}
