//! Principal axes of a cloud: the frame every pose-invariant feature is computed in.
//!
//! The cloud is centred on its centroid and rotated so that axis 0 is the direction of largest
//! variance ("the principal axis"), axis 1 the second and axis 2 the smallest. nalgebra's
//! `SymmetricEigen` returns eigenvalues unsorted, so they are sorted here. Each axis's sign is
//! fixed deterministically: axes 0 and 1 point towards the positive third moment (skew) of the
//! points along them, and axis 2 completes a right-handed frame. The result is independent of
//! the frame the cloud was recorded in (camera or robot), up to symmetric ties.

use nalgebra::{Matrix3, SymmetricEigen, Vector3};

/// The principal frame of a cloud.
#[derive(Debug, Clone, PartialEq)]
pub struct Pca {
    /// Mean of the points.
    pub centroid: [f64; 3],
    /// Unit axes (rows), sorted by decreasing variance, right-handed.
    pub axes: [[f64; 3]; 3],
    /// Variances along `axes` (decreasing).
    pub eigenvalues: [f64; 3],
}

impl Pca {
    /// The principal frame of `points`. An empty cloud gives the identity frame at the origin.
    pub fn fit(points: &[[f32; 3]]) -> Pca {
        Pca::fit_local(points).0
    }

    /// The principal frame of `points` and the points in it (exactly [`Pca::transform`] of the
    /// result), in one pass over the points after the covariance: the local coordinates are
    /// computed on the unsigned eigenvectors together with the third moments that fix the signs,
    /// then negated where an axis flips (negation is exact, so the values are bit for bit those
    /// of transforming with the final axes).
    pub fn fit_local(points: &[[f32; 3]]) -> (Pca, Vec<[f32; 3]>) {
        let n = points.len();
        if n == 0 {
            let pca = Pca {
                centroid: [0.0; 3],
                axes: [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
                eigenvalues: [0.0; 3],
            };
            return (pca, Vec::new());
        }
        let mut c = [0.0f64; 3];
        for p in points {
            for k in 0..3 {
                c[k] += p[k] as f64;
            }
        }
        for v in &mut c {
            *v /= n as f64;
        }
        let mut m = [0.0f64; 6]; // xx xy xz yy yz zz
        for p in points {
            let d = [p[0] as f64 - c[0], p[1] as f64 - c[1], p[2] as f64 - c[2]];
            m[0] += d[0] * d[0];
            m[1] += d[0] * d[1];
            m[2] += d[0] * d[2];
            m[3] += d[1] * d[1];
            m[4] += d[1] * d[2];
            m[5] += d[2] * d[2];
        }
        for v in &mut m {
            *v /= n as f64;
        }
        let cov = Matrix3::new(m[0], m[1], m[2], m[1], m[3], m[4], m[2], m[4], m[5]);
        let eig = SymmetricEigen::new(cov);
        let mut order = [0usize, 1, 2];
        order.sort_by(|&a, &b| {
            eig.eigenvalues[b]
                .partial_cmp(&eig.eigenvalues[a])
                .unwrap_or(std::cmp::Ordering::Equal)
        });
        let mut axes = [[0.0f64; 3]; 3];
        let mut eigenvalues = [0.0f64; 3];
        for (i, &o) in order.iter().enumerate() {
            let v = eig.eigenvectors.column(o);
            axes[i] = [v[0], v[1], v[2]];
            eigenvalues[i] = eig.eigenvalues[o].max(0.0);
        }
        // Provisional right-handed third axis; after the sign flips of axes 0 and 1 (s0, s1)
        // the final third axis is s0·s1 times this one, exactly.
        let a2 = Vector3::from(axes[0]).cross(&Vector3::from(axes[1]));
        axes[2] = a2.into();
        let unit: [Vector3<f64>; 3] = axes.map(Vector3::from);
        let mut local = Vec::with_capacity(n);
        let (mut s30, mut s31) = (0.0f64, 0.0f64);
        for p in points {
            let d = offset(p, &c);
            let (t0, t1, t2) = (d.dot(&unit[0]), d.dot(&unit[1]), d.dot(&unit[2]));
            s30 += t0 * t0 * t0;
            s31 += t1 * t1 * t1;
            local.push([t0 as f32, t1 as f32, t2 as f32]);
        }
        // Deterministic signs: positive skew along axes 0 and 1 (ties: largest component > 0).
        let flip = |axis: &[f64; 3], s3: f64| {
            if s3.abs() > 1e-15 {
                s3 < 0.0
            } else {
                let big = (0..3)
                    .max_by(|&a, &b| axis[a].abs().total_cmp(&axis[b].abs()))
                    .unwrap();
                axis[big] < 0.0
            }
        };
        let f = [flip(&axes[0], s30), flip(&axes[1], s31)];
        let f2 = f[0] != f[1];
        for (k, fl) in [f[0], f[1], f2].into_iter().enumerate() {
            if fl {
                for v in axes[k].iter_mut() {
                    *v = -*v;
                }
                for q in local.iter_mut() {
                    q[k] = -q[k];
                }
            }
        }
        let pca = Pca {
            centroid: c,
            axes,
            eigenvalues,
        };
        (pca, local)
    }

    /// `p` in the principal frame (centred, rotated).
    #[inline]
    pub fn to_local(&self, p: &[f32; 3]) -> [f32; 3] {
        let d = offset(p, &self.centroid);
        self.axes.map(|a| d.dot(&Vector3::from(a)) as f32)
    }

    /// All points in the principal frame.
    pub fn transform(&self, points: &[[f32; 3]]) -> Vec<[f32; 3]> {
        points.iter().map(|p| self.to_local(p)).collect()
    }
}

/// `p − c` in f64 (nalgebra's 3-vector dot product is `a₀b₀ + a₁b₁ + a₂b₂` in that order, the
/// arithmetic this frame has always used).
#[inline]
fn offset(p: &[f32; 3], c: &[f64; 3]) -> Vector3<f64> {
    Vector3::new(p[0] as f64 - c[0], p[1] as f64 - c[1], p[2] as f64 - c[2])
}

/// Per-axis minimum and maximum of local points (zeros when empty).
pub fn bounds(local: &[[f32; 3]]) -> ([f32; 3], [f32; 3]) {
    if local.is_empty() {
        return ([0.0; 3], [0.0; 3]);
    }
    crate::geometry::vec3::bounds(local)
}
