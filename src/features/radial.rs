//! Family H `radial` (beyond the papers): where the points lie around the principal axis, and a robust
//! size.
//!
//! - The whole-cloud circle fit of family D (radius, radial density, error ratio) and the
//!   centre-of-mass offset — the parts of D that are stable on clouds of 30-250 points (its 8
//!   slice fits are not).
//! - A 3 × 4 histogram (fractions) of the points over |axial position| / max |axial position|
//!   (3 bins) and distance from the principal axis / max distance (4 bins): hollow rings,
//!   tubes, rods and plates fill it differently.
//! - Robust extents: the 5 %-95 % spread along each principal axis (m), which a few stray
//!   segmentation points cannot inflate the way they inflate the bounding box.
//!
//! Everything is computed in the principal frame, with absolute values where the axis sign is a
//! convention, so the family is invariant to rigid motions.

use super::circles::paper as circle;
use super::Prepared;

/// Axial bins of the histogram.
pub const AXIAL: usize = 3;
/// Radial bins of the histogram.
pub const RADIAL: usize = 4;
/// Number of family-H values.
pub const LEN: usize = 4 + AXIAL * RADIAL + 3;

/// Family H values.
pub fn values(p: &Prepared) -> [f32; LEN] {
    let mut out = [0.0f32; LEN];
    let n = p.local.len();
    if n == 0 {
        return out;
    }
    let c = circle::fit(p.local.iter().map(|q| [q[1], q[2]]));
    out[0] = c.radius;
    out[1] = c.radial_density;
    out[2] = c.error_ratio;
    out[3] = circle::com_offset(p);
    let mut amax = 0.0f32;
    let mut rmax = 0.0f32;
    let mut rad: Vec<f32> = Vec::with_capacity(n);
    for q in &p.local {
        amax = amax.max(q[0].abs());
        let r = (q[1] * q[1] + q[2] * q[2]).sqrt();
        rmax = rmax.max(r);
        rad.push(r);
    }
    let w = 1.0 / n as f32;
    for (q, &r) in p.local.iter().zip(&rad) {
        let a = if amax > 0.0 {
            ((q[0].abs() / amax) * AXIAL as f32) as usize
        } else {
            0
        };
        let b = if rmax > 0.0 {
            ((r / rmax) * RADIAL as f32) as usize
        } else {
            0
        };
        out[4 + a.min(AXIAL - 1) * RADIAL + b.min(RADIAL - 1)] += w;
    }
    let mut axis: Vec<u32> = Vec::with_capacity(n);
    let qi = |q: f32| ((n - 1) as f32 * q).round() as usize;
    let (ia, ib) = (qi(0.05), qi(0.95));
    for k in 0..3 {
        axis.clear();
        axis.extend(p.local.iter().map(|q| super::order::key(q[k])));
        let (lo, hi) = if ia < ib {
            super::order::two(&mut axis, ia, ib)
        } else {
            let v = super::order::nth(&mut axis, ia);
            (v, v)
        };
        out[4 + AXIAL * RADIAL + k] = hi - lo;
    }
    out
}
