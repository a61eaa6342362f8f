//! Family D, part 2: a circle fitted to the cloud projected onto the plane perpendicular to the
//! principal axis (local axes 1 and 2; the paper's reference orders the eigenvalues ascending,
//! so its "x-y plane" is this one), and the same fit on 8 slices along the principal axis.
//!
//! Circle: centre = mean of the projected points, radius r = sqrt(mean squared distance to it).
//! Radial density: the points' angles around the centre in 36 bins, mean(k_j) / max(k_j) (1 for
//! an evenly covered ring, small when only an arc is seen). Error ratio: mean distance from the
//! circumference of the points outside the circle over that of the points inside (0 when no
//! point is inside or the cloud is empty).

use super::Prepared;

/// Number of angular bins of the radial density.
pub const ANGULAR_BINS: usize = 36;
/// Number of slices along the principal axis.
pub const SLICES: usize = 8;

/// Radius, radial density and outlier/inlier error ratio of a 2-D point set.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CircleFit {
    pub radius: f32,
    pub radial_density: f32,
    pub error_ratio: f32,
}

impl CircleFit {
    const EMPTY: CircleFit = CircleFit {
        radius: 0.0,
        radial_density: 0.0,
        error_ratio: 0.0,
    };
}

/// Fits the circle to the (y, z) = local axes 1, 2 of the points selected by `pick`.
pub fn fit<I: Iterator<Item = [f32; 2]> + Clone>(pts: I) -> CircleFit {
    let mut n = 0usize;
    let (mut sx, mut sy) = (0.0f64, 0.0f64);
    for p in pts.clone() {
        sx += p[0] as f64;
        sy += p[1] as f64;
        n += 1;
    }
    if n == 0 {
        return CircleFit::EMPTY;
    }
    let cx = (sx / n as f64) as f32;
    let cy = (sy / n as f64) as f32;
    let mut s2 = 0.0f64;
    for p in pts.clone() {
        let dx = p[0] - cx;
        let dy = p[1] - cy;
        s2 += (dx * dx + dy * dy) as f64;
    }
    let r = (s2 / n as f64).sqrt() as f32;
    let mut bins = [0u32; ANGULAR_BINS];
    let (mut out_sum, mut out_n, mut in_sum, mut in_n) = (0.0f64, 0u32, 0.0f64, 0u32);
    for p in pts {
        let dx = p[0] - cx;
        let dy = p[1] - cy;
        let d = (dx * dx + dy * dy).sqrt();
        // floor((atan2(dy, dx) + π) / 2π · 36), exactly, without atan2 away from bin edges.
        bins[super::order::angle_bin(dy, dx, ANGULAR_BINS)] += 1;
        // Selects, not branches (adding +0.0 to these non-negative sums changes nothing).
        let out = d > r;
        out_sum += if out { (d - r) as f64 } else { 0.0 };
        in_sum += if out { 0.0 } else { (r - d) as f64 };
        out_n += out as u32;
        in_n += (!out) as u32;
    }
    let max = *bins.iter().max().unwrap() as f32;
    let mean = n as f32 / ANGULAR_BINS as f32;
    let radial_density = if max > 0.0 { mean / max } else { 0.0 };
    let error_ratio = if in_n > 0 && out_n > 0 && in_sum > 0.0 {
        ((out_sum / out_n as f64) / (in_sum / in_n as f64)) as f32
    } else {
        0.0
    };
    CircleFit {
        radius: r,
        radial_density,
        error_ratio,
    }
}

/// The whole-cloud fit followed by the fits of the [`SLICES`] slices along the principal axis
/// (empty slices give zeros).
pub fn fits(p: &Prepared) -> [CircleFit; SLICES + 1] {
    let mut out = [CircleFit::EMPTY; SLICES + 1];
    out[0] = fit(p.local.iter().map(|q| [q[1], q[2]]));
    let len = p.hi[0] - p.lo[0];
    if p.local.is_empty() || len <= 0.0 {
        return out;
    }
    // Bucket the points by slice once, then fit each slice.
    let mut slice_of: Vec<u8> = Vec::with_capacity(p.local.len());
    for q in &p.local {
        let s = (((q[0] - p.lo[0]) / len) * SLICES as f32) as usize;
        slice_of.push(s.min(SLICES - 1) as u8);
    }
    for (s, o) in out.iter_mut().skip(1).enumerate() {
        let it = p
            .local
            .iter()
            .zip(&slice_of)
            .filter(move |(_, &k)| k as usize == s)
            .map(|(q, _)| [q[1], q[2]]);
        *o = fit(it);
    }
    out
}

/// Appends radius, radial density, error ratio of the whole cloud, then of each slice.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    for f in fits(p) {
        out.extend_from_slice(&[f.radius, f.radial_density, f.error_ratio]);
    }
}
