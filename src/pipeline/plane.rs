//! Stage 4: RANSAC plane removal.
//!
//! Like PCL's `SACSegmentation` (plane model, RANSAC, `setOptimizeCoefficients(true)`):
//! hypotheses from 3 random points, inliers within `distance` of the plane, PCL's adaptive
//! stop (99 % confidence that an all-inlier sample was drawn, capped at `iterations`), then a
//! least-squares refit on the inliers and a final inlier selection with the refitted plane.
//!
//! Modes: [`PlaneMode::Multi`] repeats this until fewer than `remaining_fraction` of the
//! cropped points remain (the paper's rule); [`PlaneMode::Single`] removes only the first
//! (largest) plane: the dominant support surface.
//!
//! Counting runs over structure-of-arrays copies of the active points (vectorised), and a
//! hypothesis is abandoned as soon as it can no longer beat the best one.

use crate::config::PlaneMode;
use crate::geometry::vec3::{cross, dot, norm, sub};
use crate::pipeline::columns::Columns;
use rand::{Rng, SeedableRng};
use rand_xoshiro::Xoshiro256PlusPlus;

/// A removed plane.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plane {
    /// `ax + by + cz + d = 0`, unit normal pointing towards the camera (d ≥ 0).
    pub coeffs: [f32; 4],
    /// Points removed with it.
    pub inliers: u32,
}

/// Parameters of the plane stage.
#[derive(Debug, Clone, Copy)]
pub struct PlaneParams {
    pub mode: PlaneMode,
    pub iterations: u32,
    pub distance: f32,
    pub remaining_fraction: f32,
    /// RNG seed (fixed: the same frame always gives the same result).
    pub seed: u64,
}

#[derive(Debug, Default)]
pub struct PlaneRemoval {
    /// Indices (into the stage input) of the points that are in no removed plane.
    pub remaining: Vec<u32>,
    /// Removed planes, in removal order (the first is the largest).
    pub planes: Vec<Plane>,
    /// Per input point: 0 = no plane, k = inlier of plane k (1-based).
    pub plane_of: Vec<u8>,
    /// The active points, compacted (after the first plane).
    active: Columns,
    next: Vec<u32>,
}

const CHUNK: usize = 512;

/// Inliers of `m` among the points, giving up (returning what it has) once fewer than `need`
/// can still be reached.
#[inline]
fn count_within(x: &[f32], y: &[f32], z: &[f32], m: &[f32; 4], t: f32, need: usize) -> usize {
    let n = x.len();
    let mut cnt = 0usize;
    let mut start = 0;
    while start < n {
        let end = (start + CHUNK).min(n);
        let mut c = 0u32;
        for i in start..end {
            c += (signed_distance(m, [x[i], y[i], z[i]]).abs() <= t) as u32;
        }
        cnt += c as usize;
        start = end;
        if cnt + (n - start) < need {
            return cnt;
        }
    }
    cnt
}

/// Signed distance of `p` from the plane `m` (`ax + by + cz + d`, unit normal).
#[inline(always)]
pub fn signed_distance(m: &[f32; 4], p: [f32; 3]) -> f32 {
    dot([m[0], m[1], m[2]], p) + m[3]
}

/// Least-squares plane through the points (PCA: normal = eigenvector of the smallest
/// eigenvalue of the covariance). `None` when degenerate.
pub fn fit_plane<I: Iterator<Item = [f32; 3]> + Clone>(pts: I) -> Option<[f32; 4]> {
    let mut n = 0f64;
    let mut s = [0f64; 3];
    for p in pts.clone() {
        n += 1.0;
        for a in 0..3 {
            s[a] += p[a] as f64;
        }
    }
    if n < 3.0 {
        return None;
    }
    let c = [s[0] / n, s[1] / n, s[2] / n];
    let mut m = [[0f64; 3]; 3];
    for p in pts {
        let d = [p[0] as f64 - c[0], p[1] as f64 - c[1], p[2] as f64 - c[2]];
        for i in 0..3 {
            for j in 0..3 {
                m[i][j] += d[i] * d[j];
            }
        }
    }
    let (nv, _) = least_axis(nalgebra::Matrix3::from_fn(|i, j| m[i][j] / n))?;
    let d = -(nv[0] * c[0] + nv[1] * c[1] + nv[2] * c[2]);
    Some(orient([nv[0] as f32, nv[1] as f32, nv[2] as f32, d as f32]))
}

/// The unit eigenvector of a covariance's smallest eigenvalue (a fitted plane's normal, either
/// way round) and that eigenvalue; `None` when it is not a finite non-zero vector.
pub(crate) fn least_axis(cov: nalgebra::Matrix3<f64>) -> Option<([f64; 3], f64)> {
    let eig = nalgebra::SymmetricEigen::new(cov);
    let mut k = 0;
    for i in 1..3 {
        if eig.eigenvalues[i] < eig.eigenvalues[k] {
            k = i;
        }
    }
    let v = eig.eigenvectors.column(k);
    let norm = v.norm();
    if !(norm.is_finite() && norm > 0.0) {
        return None;
    }
    Some(([v[0] / norm, v[1] / norm, v[2] / norm], eig.eigenvalues[k]))
}

/// Flip the plane so that its normal points towards the camera at the origin (d ≥ 0).
pub fn orient(m: [f32; 4]) -> [f32; 4] {
    if m[3] < 0.0 {
        [-m[0], -m[1], -m[2], -m[3]]
    } else {
        m
    }
}

impl PlaneRemoval {
    /// Remove planes from the points `(x[i], y[i], z[i])`.
    pub fn run(&mut self, x: &[f32], y: &[f32], z: &[f32], p: &PlaneParams) {
        let n = x.len();
        self.planes.clear();
        self.remaining.clear();
        self.remaining.extend(0..n as u32);
        self.plane_of.clear();
        self.plane_of.resize(n, 0);
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(p.seed);
        let stop_below = p.remaining_fraction as f64 * n as f64;
        while self.remaining.len() >= 3 && self.planes.len() < 255 {
            if p.mode == PlaneMode::Multi && (self.remaining.len() as f64) <= stop_below {
                break;
            }
            // compact the active points (all of them at first: no copy needed)
            let first = self.planes.is_empty();
            if !first {
                self.active.clear();
                for &i in &self.remaining {
                    let i = i as usize;
                    self.active.push([x[i], y[i], z[i]]);
                }
            }
            let (ax, ay, az) = if first {
                (x, y, z)
            } else {
                (&self.active.x[..], &self.active.y[..], &self.active.z[..])
            };
            let Some(model) = ransac(ax, ay, az, &mut rng, p) else {
                break;
            };
            // select inliers of the refined model
            let k = self.planes.len() as u8 + 1;
            self.next.clear();
            let mut inl = 0u32;
            for (j, &i) in self.remaining.iter().enumerate() {
                if signed_distance(&model, [ax[j], ay[j], az[j]]).abs() <= p.distance {
                    self.plane_of[i as usize] = k;
                    inl += 1;
                } else {
                    self.next.push(i);
                }
            }
            if inl == 0 {
                break;
            }
            std::mem::swap(&mut self.remaining, &mut self.next);
            self.planes.push(Plane {
                coeffs: model,
                inliers: inl,
            });
            if p.mode == PlaneMode::Single {
                break;
            }
        }
    }
}

/// One RANSAC plane fit on the points, refitted by least squares (also the organized
/// method's support-plane candidates).
pub(crate) fn ransac(
    x: &[f32],
    y: &[f32],
    z: &[f32],
    rng: &mut Xoshiro256PlusPlus,
    p: &PlaneParams,
) -> Option<[f32; 4]> {
    {
        let n = x.len();
        if n < 3 {
            return None;
        }
        let mut best: Option<[f32; 4]> = None;
        let mut best_count = 0usize;
        let mut k = f64::MAX;
        let max_iter = p.iterations as usize;
        let max_skip = max_iter * 10;
        let (mut it, mut skipped) = (0usize, 0usize);
        let log_fail = (1.0f64 - 0.99).ln();
        while (it as f64) < k && it < max_iter && skipped < max_skip {
            let i0 = rng.gen_range(0..n);
            let i1 = rng.gen_range(0..n);
            let i2 = rng.gen_range(0..n);
            if i0 == i1 || i0 == i2 || i1 == i2 {
                skipped += 1;
                continue;
            }
            let a = [x[i0], y[i0], z[i0]];
            let b = [x[i1], y[i1], z[i1]];
            let c = [x[i2], y[i2], z[i2]];
            let nr = cross(sub(b, a), sub(c, a));
            let len = norm(nr);
            if !(len.is_finite() && len > 1e-12) {
                skipped += 1;
                continue;
            }
            let nr = nr.map(|e| e / len);
            let m = [nr[0], nr[1], nr[2], -dot(nr, a)];
            let cnt = count_within(x, y, z, &m, p.distance, best_count + 1);
            if cnt > best_count {
                best_count = cnt;
                best = Some(m);
                let w = cnt as f64 / n as f64;
                let p_no_outliers = (1.0 - w * w * w).clamp(f64::EPSILON, 1.0 - f64::EPSILON);
                k = log_fail / p_no_outliers.ln();
            }
            it += 1;
        }
        let m = best?;
        // least-squares refit on the inliers (PCL: optimizeModelCoefficients)
        let t = p.distance;
        let inl = (0..n).filter(move |&i| signed_distance(&m, [x[i], y[i], z[i]]).abs() <= t);
        let refit = fit_plane(inl.map(|i| [x[i], y[i], z[i]]));
        Some(refit.unwrap_or_else(|| orient(m)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn params(mode: PlaneMode) -> PlaneParams {
        PlaneParams {
            mode,
            iterations: 50,
            distance: 0.01,
            remaining_fraction: 0.3,
            seed: 1,
        }
    }

    /// A table at y = 0.3 (camera looking along z) plus a box standing on it.
    fn scene() -> (Vec<f32>, Vec<f32>, Vec<f32>) {
        let (mut x, mut y, mut z) = (vec![], vec![], vec![]);
        for i in 0..60 {
            for j in 0..60 {
                x.push(-0.3 + i as f32 * 0.01);
                y.push(0.3 + 0.002 * ((i * 7 + j * 3) % 5) as f32 * 0.5);
                z.push(0.6 + j as f32 * 0.01);
            }
        }
        for i in 0..10 {
            for j in 0..10 {
                x.push(-0.05 + i as f32 * 0.01);
                y.push(0.29 - j as f32 * 0.01);
                z.push(0.8);
            }
        }
        (x, y, z)
    }

    #[test]
    fn the_table_is_found_and_removed_and_points_towards_the_camera() {
        let (x, y, z) = scene();
        let mut pr = PlaneRemoval::default();
        pr.run(&x, &y, &z, &params(PlaneMode::Single));
        assert_eq!(pr.planes.len(), 1);
        let m = pr.planes[0].coeffs;
        // normal along -y (towards the camera, which is above the table at y < 0.3)
        assert!(m[1] < -0.99, "{m:?}");
        assert!((m[3] - 0.3).abs() < 0.005, "{m:?}");
        assert!(pr.planes[0].inliers >= 3600);
        // the box face (z = 0.8, y from 0.2 to 0.29) mostly survives
        assert!(pr.remaining.len() >= 80, "{}", pr.remaining.len());
        for &i in &pr.remaining {
            assert!(i as usize >= 3600 || pr.plane_of[i as usize] == 0);
        }
    }

    #[test]
    fn multi_mode_keeps_removing_until_the_fraction_is_reached() {
        let (x, y, z) = scene();
        let mut pr = PlaneRemoval::default();
        let mut p = params(PlaneMode::Multi);
        p.remaining_fraction = 0.01;
        pr.run(&x, &y, &z, &p);
        assert!(pr.planes.len() >= 2, "{:?}", pr.planes);
        assert!(pr.remaining.len() as f32 <= 0.01 * x.len() as f32);
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        let mut pr = PlaneRemoval::default();
        pr.run(&[], &[], &[], &params(PlaneMode::Multi));
        assert!(pr.planes.is_empty());
        pr.run(
            &[1.0, 1.0],
            &[0.0, 0.0],
            &[1.0, 1.0],
            &params(PlaneMode::Multi),
        );
        assert_eq!(pr.remaining.len(), 2);
        // all points identical: no plane can be formed
        let v = vec![0.5f32; 100];
        pr.run(&v, &v, &v, &params(PlaneMode::Multi));
        assert!(pr.planes.is_empty());
        assert_eq!(pr.remaining.len(), 100);
        // collinear points
        let xs: Vec<f32> = (0..100).map(|i| i as f32 * 0.01).collect();
        pr.run(
            &xs,
            &vec![0.0; 100],
            &vec![1.0; 100],
            &params(PlaneMode::Single),
        );
        assert!(pr.planes.is_empty());
    }
}
