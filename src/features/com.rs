//! Family D, part 1: centre-of-mass offset, the distance between the centroid and the centre
//! of the oriented bounding box along the principal axis. The centroid is the origin of the
//! principal frame, so the offset is |(min + max) / 2| along axis 0. (Its sign is tied to the
//! skew-based axis sign, so only the magnitude is pose-invariant.)

use super::Prepared;

/// The centre-of-mass offset (m).
pub fn offset(p: &Prepared) -> f32 {
    if p.local.is_empty() {
        return 0.0;
    }
    ((p.lo[0] + p.hi[0]) * 0.5).abs()
}

/// Appends the centre-of-mass offset.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    out.push(offset(p));
}
