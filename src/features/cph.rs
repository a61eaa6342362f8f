//! The Circular Projection Histogram (glovebox paper): the cloud is cut into `slices` equal
//! slices along the vertical axis and each slice's points are counted in `bins` angular sectors
//! around the centroid's vertical line. The histogram is scaled so that its tallest bin is
//! 100 × the largest extent (m), then the three extents × 100 are appended: 5 × 72 + 3 = 363
//! values by default.
//!
//! Angle 0 is made canonical so that the histogram does not depend on the object's yaw: it is
//! the horizontal principal axis of the points (2-D PCA in the plane perpendicular to `up`),
//! pointing towards its positive skew. [`Cph::yaw`] is that axis's angle in the cloud frame's
//! horizontal basis (the frame's x axis projected onto the horizontal plane, or y if x is nearly
//! vertical), so a matched training view yields the object's yaw.

use super::FeatureError;
use crate::geometry::vec3;
use serde::{Deserialize, Serialize};
use std::f32::consts::{PI, TAU};

/// Histogram shape.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub struct CphParams {
    pub slices: usize,
    pub bins: usize,
}

impl Default for CphParams {
    fn default() -> Self {
        CphParams {
            slices: 5,
            bins: 72,
        }
    }
}

impl CphParams {
    pub fn validate(&self) -> Result<(), FeatureError> {
        if self.slices == 0 || self.slices > 64 || self.bins < 4 || self.bins > 720 {
            return Err(FeatureError::BadCph(format!(
                "slices {} (1..=64) × bins {} (4..=720)",
                self.slices, self.bins
            )));
        }
        Ok(())
    }
    /// Length of the descriptor.
    pub fn len(&self) -> usize {
        self.slices * self.bins + 3
    }
    pub fn is_empty(&self) -> bool {
        false
    }
}

/// A CPH descriptor.
#[derive(Debug, Clone, PartialEq)]
pub struct Cph {
    pub values: Vec<f32>,
    /// Angle (rad, -π..π) of the canonical horizontal axis in the frame's horizontal basis.
    pub yaw: f32,
}

/// `v` divided by its length (not multiplied by the reciprocal: the stored CPH models were
/// trained on these exact values), or None when the length is below 1e-9 or not finite.
fn normalize(v: [f32; 3]) -> Option<[f32; 3]> {
    let n = vec3::norm(v);
    (n > 1e-9 && n.is_finite()).then(|| [v[0] / n, v[1] / n, v[2] / n])
}

/// The horizontal basis (e1, e2) for a vertical `up` (unit): e1 = frame x projected, or frame y
/// when x is nearly vertical; e2 = up × e1.
pub fn horizontal_basis(up: &[f32; 3]) -> ([f32; 3], [f32; 3]) {
    crate::geometry::pose::horizontal_basis(*up)
}

/// The vertical axis to use when the caller does not know it, for clouds like the atwork
/// dataset's: a cloud whose centroid is far from the frame's x-y plane (|z| > 0.4 m) is taken to
/// be in a camera frame looking at the table, with up = towards the camera (−centroid); anything
/// else is taken to be in a robot frame with +z up.
pub fn fallback_up(points: &[[f32; 3]]) -> [f32; 3] {
    if points.is_empty() {
        return [0.0, 0.0, 1.0];
    }
    let mut c = [0.0f64; 3];
    for p in points {
        for k in 0..3 {
            c[k] += p[k] as f64;
        }
    }
    let n = points.len() as f64;
    let c = [(c[0] / n) as f32, (c[1] / n) as f32, (c[2] / n) as f32];
    if c[2].abs() > 0.4 {
        normalize([-c[0], -c[1], -c[2]]).unwrap_or([0.0, 0.0, 1.0])
    } else {
        [0.0, 0.0, 1.0]
    }
}

/// The CPH of a cloud with vertical axis `up` (need not be unit; a zero/NaN `up` falls back to
/// +z). An empty cloud gives all zeros.
pub fn compute(points: &[[f32; 3]], up: [f32; 3], params: CphParams) -> Cph {
    let mut values = vec![0.0f32; params.len()];
    if points.is_empty() {
        return Cph { values, yaw: 0.0 };
    }
    let up = normalize(up).unwrap_or([0.0, 0.0, 1.0]);
    let (e1, e2) = horizontal_basis(&up);
    let n = points.len();
    let mut c = [0.0f64; 3];
    for p in points {
        for k in 0..3 {
            c[k] += p[k] as f64;
        }
    }
    let c = [
        (c[0] / n as f64) as f32,
        (c[1] / n as f64) as f32,
        (c[2] / n as f64) as f32,
    ];
    let mut hv: Vec<[f32; 3]> = Vec::with_capacity(n);
    let (mut sxx, mut sxy, mut syy) = (0.0f64, 0.0f64, 0.0f64);
    for p in points {
        let d = vec3::sub(*p, c);
        let h = [vec3::dot(d, e1), vec3::dot(d, e2), vec3::dot(d, up)];
        sxx += (h[0] * h[0]) as f64;
        sxy += (h[0] * h[1]) as f64;
        syy += (h[1] * h[1]) as f64;
        hv.push(h);
    }
    let mut theta = (0.5 * (2.0 * sxy).atan2(sxx - syy)) as f32;
    let (ct, st) = (theta.cos(), theta.sin());
    let mut s3 = 0.0f64;
    for h in &hv {
        let t = (h[0] * ct + h[1] * st) as f64;
        s3 += t * t * t;
    }
    if s3 < 0.0 {
        theta += PI;
    }
    if theta > PI {
        theta -= TAU;
    }
    let (ct, st) = (theta.cos(), theta.sin());
    // Canonical coordinates: u along the axis, w across it, v vertical.
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for h in hv.iter_mut() {
        let u = h[0] * ct + h[1] * st;
        let w = -h[0] * st + h[1] * ct;
        *h = [u, w, h[2]];
        for k in 0..3 {
            lo[k] = lo[k].min(h[k]);
            hi[k] = hi[k].max(h[k]);
        }
    }
    let ext = [hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]];
    let height = ext[2];
    let (ns, nb) = (params.slices, params.bins);
    let mut counts = vec![0u32; ns * nb];
    for h in &hv {
        let s = if height > 0.0 {
            (((h[2] - lo[2]) / height) * ns as f32) as usize
        } else {
            0
        };
        let a = h[1].atan2(h[0]); // -π..π, 0 = canonical axis
        let b = (((a + PI) / TAU) * nb as f32) as usize;
        counts[s.min(ns - 1) * nb + b.min(nb - 1)] += 1;
    }
    let max_count = *counts.iter().max().unwrap() as f32;
    let max_ext = ext[0].max(ext[1]).max(ext[2]);
    let scale = if max_count > 0.0 {
        100.0 * max_ext / max_count
    } else {
        0.0
    };
    for (v, &k) in values.iter_mut().zip(&counts) {
        *v = k as f32 * scale;
    }
    let m = ns * nb;
    values[m] = ext[0] * 100.0;
    values[m + 1] = ext[1] * 100.0;
    values[m + 2] = ext[2] * 100.0;
    Cph { values, yaw: theta }
}

/// The descriptor of the same cloud rotated by half a turn about the vertical axis: each slice's
/// angular bins shifted by `bins / 2` (extents unchanged). Requires an even bin count.
pub fn rotated_half_turn(values: &[f32], params: CphParams) -> Vec<f32> {
    let (ns, nb) = (params.slices, params.bins);
    let mut out = values.to_vec();
    let half = nb / 2;
    for s in 0..ns {
        for b in 0..nb {
            out[s * nb + (b + half) % nb] = values[s * nb + b];
        }
    }
    out
}
