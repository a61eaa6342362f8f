//! How the points spread about the centroid, in the principal frame: the square roots of the
//! PCA variances and their ratios, and the distances of the points from the centroid. Two
//! families: F `spread_histogram` ([`histogram`]: with the mean distance and a distance
//! histogram) and M `spread_ratios` ([`ratios`]: with all three ratios).

use super::Prepared;

/// σ₀ ≥ σ₁ ≥ σ₂: the square roots of the PCA variances (m), and the first three values of both
/// families (as f32).
fn sigmas(p: &Prepared, out: &mut [f32]) -> [f64; 3] {
    let s = p.pca.eigenvalues.map(f64::sqrt);
    out[..3].copy_from_slice(&s.map(|v| v as f32));
    s
}

/// The five values both families start with, σ₀, σ₁, σ₂, σ₁/σ₀ and σ₂/σ₀, in `out[..5]`, and
/// the sigmas; `None` (and `out` untouched) for a cloud without points.
fn leading(p: &Prepared, out: &mut [f32]) -> Option<[f64; 3]> {
    if p.local.is_empty() {
        return None;
    }
    let s = sigmas(p, out);
    out[3] = ratio(s[1], s[0]);
    out[4] = ratio(s[2], s[0]);
    Some(s)
}

/// The mean and the (population) standard deviation of the distances, from their sum and the
/// sum of their squares; (0, 0) for none.
fn mean_sd(distances: impl Iterator<Item = f64>) -> (f64, f64) {
    let (mut n, mut s1, mut s2) = (0usize, 0.0f64, 0.0f64);
    for r in distances {
        n += 1;
        s1 += r;
        s2 += r * r;
    }
    if n == 0 {
        return (0.0, 0.0);
    }
    let mean = s1 / n as f64;
    (mean, (s2 / n as f64 - mean * mean).max(0.0).sqrt())
}

/// `a / b`, or 0 when `b` is 0.
fn ratio(a: f64, b: f64) -> f32 {
    if b > 0.0 {
        (a / b) as f32
    } else {
        0.0
    }
}

/// Family F `spread_histogram` (beyond the paper): extra pose-invariant shape cues, all from the
/// principal frame. The square roots of the three PCA variances (m), the ratios sqrt(λ2/λ1) and sqrt(λ3/λ1),
/// the mean and the standard deviation of the points' distances from the centroid (m), and an
/// 8-bin histogram (fractions) of those distances divided by the largest one.
pub mod histogram {
    use super::super::Prepared;
    use crate::geometry::vec3;

    /// Bins of the distance histogram.
    pub const HIST_BINS: usize = 8;
    /// Number of family-F values.
    pub const LEN: usize = 3 + 2 + 2 + HIST_BINS;

    /// Family F values.
    pub fn values(p: &Prepared) -> [f32; LEN] {
        let mut out = [0.0f32; LEN];
        if super::leading(p, &mut out).is_none() {
            return out;
        }
        let n = p.local.len();
        let d: Vec<f32> = p.local.iter().map(|q| vec3::norm(*q)).collect();
        let dmax = d.iter().fold(0.0f32, |m, &r| m.max(r));
        let (mean, sd) = super::mean_sd(d.iter().map(|&r| r as f64));
        out[5] = mean as f32;
        out[6] = sd as f32;
        if dmax > 0.0 {
            for r in d {
                let b = ((r / dmax) * HIST_BINS as f32) as usize;
                out[7 + b.min(HIST_BINS - 1)] += 1.0 / n as f32;
            }
        }
        out
    }
}

/// Family M `spread_ratios` (the spread cues of the tree recipe), from the principal frame: the
/// square roots of the three PCA variances σ₀ ≥ σ₁ ≥ σ₂ (m), their ratios σ₁/σ₀, σ₂/σ₀, σ₂/σ₁ (rods,
/// plates and blobs), and the standard deviation of the points' distances from the centroid (m):
/// how far the surface is from a sphere around its centre. (Family F, [`histogram`], has the
/// first five, the mean distance and a distance histogram.)
pub mod ratios {
    use super::super::Prepared;
    use crate::geometry::vec3;

    /// Number of family-M values.
    pub const LEN: usize = 7;

    /// Family M values.
    pub fn values(p: &Prepared) -> [f32; LEN] {
        let mut out = [0.0f32; LEN];
        let Some(s) = super::leading(p, &mut out) else {
            return out;
        };
        out[5] = super::ratio(s[2], s[1]);
        let distances = p.local.iter().map(|q| (vec3::norm2(*q) as f64).sqrt());
        out[6] = super::mean_sd(distances).1 as f32;
        out
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn spreads_ratios_and_distance_spread_of_known_clouds() {
            // Points ±3 along x, ±2 along y, ±1 along z (two each): variances 9·2/6, 4·2/6, 1·2/6.
            let pts: Vec<[f32; 3]> = vec![
                [3.0, 0.0, 0.0],
                [-3.0, 0.0, 0.0],
                [0.0, 2.0, 0.0],
                [0.0, -2.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, -1.0],
            ];
            let c = vec![[0u8; 3]; pts.len()];
            let v = values(&Prepared::new(&pts, &c));
            let s = [3.0f32, 2.0, 1.0].map(|a| (a * a / 3.0f32).sqrt());
            for k in 0..3 {
                assert!((v[k] - s[k]).abs() < 1e-5, "{v:?}");
            }
            assert!((v[3] - 2.0 / 3.0).abs() < 1e-5);
            assert!((v[4] - 1.0 / 3.0).abs() < 1e-5);
            assert!((v[5] - 0.5).abs() < 1e-5);
            // Distances from the centroid 3, 3, 2, 2, 1, 1: mean 2, standard deviation √(2/3).
            assert!((v[6] - (2.0f32 / 3.0).sqrt()).abs() < 1e-5, "{}", v[6]);
        }

        #[test]
        fn a_sphere_has_no_distance_spread_and_a_line_no_ratios() {
            // 200 points on a sphere of radius 5 cm (Fibonacci lattice).
            let n = 200;
            let golden = std::f32::consts::PI * (3.0 - 5f32.sqrt());
            let pts: Vec<[f32; 3]> = (0..n)
                .map(|i| {
                    let z = 1.0 - 2.0 * (i as f32 + 0.5) / n as f32;
                    let r = (1.0 - z * z).sqrt();
                    let t = golden * i as f32;
                    [0.05 * r * t.cos(), 0.05 * r * t.sin(), 0.05 * z]
                })
                .collect();
            let c = vec![[0u8; 3]; n];
            let v = values(&Prepared::new(&pts, &c));
            // (f32 points: the distances agree to ~1e-6 of 5 cm, far below the 2.5 mm lattice cells.)
            assert!(v[6] < 2e-5, "{}", v[6]);
            assert!(v[3] > 0.95 && v[4] > 0.95, "{v:?}");
            // On a line the second and third spreads are zero and so are the ratios (no division
            // by zero).
            let line: Vec<[f32; 3]> = (0..10).map(|i| [i as f32 * 0.01, 0.0, 0.0]).collect();
            let v = values(&Prepared::new(&line, &c[..10]));
            assert!(v.iter().all(|x| x.is_finite()), "{v:?}");
            assert!(v[0] > 0.02 && v[1] < 1e-6 && v[2] < 1e-6, "{v:?}");
            assert!(
                v[3] < 1e-4 && v[4] < 1e-4 && (0.0..=1.0).contains(&v[5]),
                "{v:?}"
            );
            assert_eq!(values(&Prepared::new(&[], &[])), [0.0; LEN]);
        }
    }
}
