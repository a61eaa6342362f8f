//! Family F (beyond the paper): extra pose-invariant shape cues, all from the principal frame.
//! The square roots of the three PCA variances (m), the ratios sqrt(λ2/λ1) and sqrt(λ3/λ1),
//! the mean and the standard deviation of the points' distances from the centroid (m), and an
//! 8-bin histogram (fractions) of those distances divided by the largest one.

use super::Prepared;

/// Bins of the distance histogram.
pub const HIST_BINS: usize = 8;
/// Number of family-F values.
pub const LEN: usize = 3 + 2 + 2 + HIST_BINS;

/// Family F values.
pub fn values(p: &Prepared) -> [f32; LEN] {
    let mut out = [0.0f32; LEN];
    let n = p.local.len();
    if n == 0 {
        return out;
    }
    let ev = p.pca.eigenvalues;
    let s = [ev[0].sqrt(), ev[1].sqrt(), ev[2].sqrt()];
    out[0] = s[0] as f32;
    out[1] = s[1] as f32;
    out[2] = s[2] as f32;
    if s[0] > 0.0 {
        out[3] = (s[1] / s[0]) as f32;
        out[4] = (s[2] / s[0]) as f32;
    }
    let mut dmax = 0.0f32;
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    let mut d: Vec<f32> = Vec::with_capacity(n);
    for q in &p.local {
        let r = (q[0] * q[0] + q[1] * q[1] + q[2] * q[2]).sqrt();
        dmax = dmax.max(r);
        s1 += r as f64;
        s2 += (r as f64) * (r as f64);
        d.push(r);
    }
    let mean = s1 / n as f64;
    out[5] = mean as f32;
    out[6] = (s2 / n as f64 - mean * mean).max(0.0).sqrt() as f32;
    if dmax > 0.0 {
        for r in d {
            let b = ((r / dmax) * HIST_BINS as f32) as usize;
            out[7 + b.min(HIST_BINS - 1)] += 1.0 / n as f32;
        }
    }
    out
}

/// Appends family F.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&values(p));
}
