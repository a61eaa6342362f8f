//! Circle fits of a cloud in its principal frame (how round it is across and along its
//! principal axis): the paper's family D in two readings, D `circles` ([`paper`], this crate's
//! first reading of the paper's text) and K `reference_circles` ([`reference`](mod@reference), as the paper's
//! reference code computes it).

/// Family D `circles` (the paper's family D as this crate first read the paper's text): the
/// centre-of-mass offset along the principal axis, a circle fitted to the cloud projected onto
/// the plane perpendicular to the principal axis (local axes 1 and 2; the paper's reference
/// orders the eigenvalues ascending, so its "x-y plane" is this one), and the same fit on 8
/// slices along the principal axis.
///
/// Circle: centre = mean of the projected points, radius r = sqrt(mean squared distance to it).
/// Radial density: the points' angles around the centre in 36 bins, mean(k_j) / max(k_j) (1 for
/// an evenly covered ring, small when only an arc is seen). Error ratio: mean distance from the
/// circumference of the points outside the circle over that of the points inside (0 when no
/// point is inside or the cloud is empty).
pub mod paper {
    use super::super::Prepared;

    /// Number of angular bins of the radial density.
    pub const ANGULAR_BINS: usize = 36;
    /// Number of slices along the principal axis.
    pub const SLICES: usize = 8;

    /// Number of family-D values.
    pub const LEN: usize = 1 + 3 * (SLICES + 1);

    /// The centre-of-mass offset: the distance between the centroid and the centre
    /// of the oriented bounding box along the principal axis. The centroid is the origin of the
    /// principal frame, so the offset is |(min + max) / 2| along axis 0. (Its sign is tied to the
    /// skew-based axis sign, so only the magnitude is pose-invariant.) In metres.
    pub fn com_offset(p: &Prepared) -> f32 {
        if p.local.is_empty() {
            return 0.0;
        }
        ((p.lo[0] + p.hi[0]) * 0.5).abs()
    }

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
            bins[super::super::order::angle_bin(dy, dx, ANGULAR_BINS)] += 1;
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

    /// Family D: the centre-of-mass offset, then radius, radial density, error ratio of the
    /// whole cloud and of each slice.
    pub fn values(p: &Prepared) -> [f32; LEN] {
        let mut out = [0.0f32; LEN];
        out[0] = com_offset(p);
        for (k, f) in fits(p).iter().enumerate() {
            out[1 + 3 * k..4 + 3 * k].copy_from_slice(&[f.radius, f.radial_density, f.error_ratio]);
        }
        out
    }
}

/// Family K `reference_circles`: the paper's family D as its reference implementation computes
/// it (the "mean circle" features of Thoduka et al.'s published code, read as a reference only).
///
/// In the principal frame (axis 0 = largest variance, as scikit-learn's `PCA.components_`
/// orders them; the centroid at the origin):
/// - the centre-of-mass offset `(min + max) / 2` along axis 0, signed (in this crate's frame the
///   axis points towards the positive skew, so the sign is pose-invariant);
/// - a "mean circle" on the **plane of axes 0 and 1** (the cloud's footprint: a nut lying flat is
///   a ring here), **centred at the origin**: radius = mean distance from the origin; radial
///   density = mean / max of a 33-bin histogram of the points' angles, the bin being
///   `round(32 · θ / 2π)` with `θ = atan2(a, b)` in [0, 2π) (so bins 0 and 32 are half-width, as
///   in the reference); error ratio = mean squared distance outside the circle over the mean
///   squared distance inside it (0 when either side is empty);
/// - the same three for 8 equal slices `[lo + k·step, lo + (k+1)·step)` along axis 0, each on
///   the plane of axes 1 and 2 and centred on the principal axis (not on the slice's own mean),
///   so a slice's radius is its mean distance from the axis; an empty slice gives zeros. (The
///   reference skips the edge update after an empty slice, which zeroes every later slice; that
///   is a bug, not a definition, and is not reproduced.)
///
/// Family D ([`paper`]) is this crate's first reading of the same paper text, before the
/// reference was available: circle on the plane perpendicular to the principal axis, centred on
/// the points' mean, RMS radius, mean absolute errors, 36 bins. Both are kept; K is the faithful
/// one. 28 values, in the reference's order: offset, (radius, error ratio, radial density) of
/// the plane fit, then of each slice.
pub mod reference {
    use super::super::order::ATAN2_ERR;
    use super::super::Prepared;

    /// Angular bins of the radial density (the reference's 33).
    pub const BINS: usize = 33;
    /// Slices along the principal axis.
    pub const SLICES: usize = 8;
    /// Number of family-K values.
    pub const LEN: usize = 1 + 3 * (SLICES + 1);

    /// atan2(a, b) moved to [0, 2π), within [`ATAN2_ERR`], without data-dependent branches (the
    /// same polynomial as [`super::super::order::atan2_approx`]), so that a loop over points vectorises.
    #[inline]
    pub fn angle(a: f32, b: f32) -> f32 {
        use std::f32::consts::{FRAC_PI_2, PI, TAU};
        let (aa, ab) = (a.abs(), b.abs());
        let (num, den) = (aa.min(ab), aa.max(ab));
        let t = if den > 0.0 { num / den } else { 0.0 };
        let s = t * t;
        let p = t
            * (0.999_977_26
                + s * (-0.332_623_47
                    + s * (0.193_543_46
                        + s * (-0.116_432_87 + s * (0.052_653_32 - s * 0.011_721_2)))));
        let r = if aa > ab { FRAC_PI_2 - p } else { p };
        let r = if b < 0.0 { PI - r } else { r };
        if a < 0.0 {
            TAU - r
        } else {
            r
        }
    }

    /// Scale from an angle to the reference's bin units.
    const SCALE: f32 = (BINS - 1) as f32 / std::f32::consts::TAU;

    /// The reference's angle bin from `f = angle(a, b) · SCALE + 0.5`: `round((BINS − 1) · θ / 2π)`,
    /// θ = atan2(a, b) moved to [0, 2π). The approximation decides unless it lies within its error
    /// of a rounding edge (or of the wrap-around), where the exact atan2 is used.
    #[inline]
    fn bin_of(f: f32, a: f32, b: f32) -> usize {
        use std::f32::consts::TAU;
        // f > 0, so truncation is the floor (`floor` is a libm call without SSE4.1).
        let k = f as u32;
        let fr = f - k as f32;
        let margin = ATAN2_ERR * SCALE * 2.0;
        if fr < margin || fr > 1.0 - margin || f > (BINS - 1) as f32 + 0.5 - margin {
            let t = a.atan2(b);
            let t = if t < 0.0 { t + TAU } else { t };
            return ((t * SCALE + 0.5) as usize).min(BINS - 1);
        }
        (k as usize).min(BINS - 1)
    }

    /// The reference's angle bin of a point (a, b) (see [`bin_of`]).
    #[inline]
    pub fn angle_bin(a: f32, b: f32) -> usize {
        bin_of(angle(a, b) * SCALE + 0.5, a, b)
    }

    /// (radius, error ratio, radial density) of 2-D points around the origin.
    pub fn fit(pts: &[[f32; 2]]) -> [f32; 3] {
        fit_with(pts, &mut Vec::new(), &mut Vec::new())
    }

    /// [`fit`] with scratch buffers for the distances and the angles: the per-point arithmetic runs
    /// in loops without branches (vectorised), the histogram and the error sums after them.
    fn fit_with(pts: &[[f32; 2]], dist: &mut Vec<f32>, ang: &mut Vec<f32>) -> [f32; 3] {
        if pts.is_empty() {
            return [0.0; 3];
        }
        dist.clear();
        ang.clear();
        dist.extend(pts.iter().map(|p| (p[0] * p[0] + p[1] * p[1]).sqrt()));
        ang.extend(pts.iter().map(|p| angle(p[0], p[1]) * SCALE + 0.5));
        let mut hist = [0u32; BINS];
        for (p, &f) in pts.iter().zip(ang.iter()) {
            hist[bin_of(f, p[0], p[1])] += 1;
        }
        let sum: f64 = dist.iter().map(|&d| d as f64).sum();
        let r = sum / pts.len() as f64;
        let (mut si, mut ni, mut so) = (0.0f64, 0usize, 0.0f64);
        for &d in dist.iter() {
            let e = d as f64 - r;
            let e2 = e * e;
            let inside = e < 0.0;
            si += if inside { e2 } else { 0.0 };
            so += if inside { 0.0 } else { e2 };
            ni += inside as usize;
        }
        let no = pts.len() - ni;
        let ratio = if ni > 0 && no > 0 && si > 0.0 {
            ((so / no as f64) / (si / ni as f64)) as f32
        } else {
            0.0
        };
        let max = *hist.iter().max().unwrap_or(&0) as f32;
        let density = if max > 0.0 {
            pts.len() as f32 / BINS as f32 / max
        } else {
            0.0
        };
        [r as f32, ratio, density]
    }

    /// Family K values.
    pub fn values(p: &Prepared) -> [f32; LEN] {
        let mut out = [0.0f32; LEN];
        let n = p.local.len();
        if n == 0 {
            return out;
        }
        out[0] = (p.lo[0] + p.hi[0]) * 0.5;
        let mut dist = Vec::with_capacity(n);
        let mut ang = Vec::with_capacity(n);
        let mut buf: Vec<[f32; 2]> = p.local.iter().map(|q| [q[0], q[1]]).collect();
        out[1..4].copy_from_slice(&fit_with(&buf, &mut dist, &mut ang));
        let len = p.hi[0] - p.lo[0];
        if len <= 0.0 {
            return out;
        }
        let step = len / SLICES as f32;
        // Slice of each point (the point(s) at the maximum fall outside the last half-open slice,
        // as in the reference); points are bucketed by slice with a counting sort.
        let mut start = [0usize; SLICES + 1];
        let mut slice_of: Vec<u8> = Vec::with_capacity(n);
        for q in &p.local {
            // q[0] ≥ lo, so truncation is the floor.
            let s = (q[0] - p.lo[0]) / step;
            let s = if (0.0..SLICES as f32).contains(&s) {
                s as usize
            } else {
                SLICES
            };
            slice_of.push(s as u8);
            if s < SLICES {
                start[s + 1] += 1;
            }
        }
        for k in 0..SLICES {
            start[k + 1] += start[k];
        }
        let mut fill = start;
        buf.truncate(start[SLICES]);
        for (q, &s) in p.local.iter().zip(&slice_of) {
            let s = s as usize;
            if s < SLICES {
                buf[fill[s]] = [q[1], q[2]];
                fill[s] += 1;
            }
        }
        for k in 0..SLICES {
            let f = fit_with(&buf[start[k]..start[k + 1]], &mut dist, &mut ang);
            out[4 + 3 * k..7 + 3 * k].copy_from_slice(&f);
        }
        out
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn angle_bins_match_the_reference_rounding() {
            use std::f32::consts::TAU;
            for i in 0..40_000 {
                let t = i as f32 / 40_000.0 * TAU - std::f32::consts::PI;
                for r in [1e-3f32, 0.05] {
                    let (a, b) = (r * t.sin(), r * t.cos());
                    let mut th = a.atan2(b);
                    if th < 0.0 {
                        th += TAU;
                    }
                    let want = ((th * 32.0 / TAU).round() as usize).min(32);
                    // f32 rounding of the product can put an exact tie either way; both bins are
                    // what the definition allows there.
                    let got = angle_bin(a, b);
                    let tie = ((th * 32.0 / TAU).fract() - 0.5).abs() < 1e-5;
                    assert!(got == want || tie, "angle {t}: {got} vs {want}");
                }
            }
            // θ = 0 (a = 0, b > 0) is bin 0; just below 2π rounds to bin 32.
            assert_eq!(angle_bin(0.0, 1.0), 0);
            assert_eq!(angle_bin(-1e-3, 1.0), 32);
        }

        /// A cylinder surface of radius r along x from 0 to l: `rings` rings of `per` points, with
        /// `extra` more rings' worth of points on each of the first `dense` rings.
        fn cylinder(r: f32, l: f32, rings: usize, per: usize, dense: usize) -> Vec<[f32; 3]> {
            let mut v = Vec::new();
            for i in 0..rings {
                let x = l * i as f32 / (rings - 1) as f32;
                let copies = if i < dense { 3 } else { 1 };
                for c in 0..copies {
                    for j in 0..per {
                        let a =
                            std::f32::consts::TAU * (j as f32 + 0.5 + c as f32 / 3.0) / per as f32;
                        v.push([x, r * a.cos(), r * a.sin()]);
                    }
                }
            }
            v
        }

        #[test]
        fn cylinder_slices_are_circles_around_the_axis_and_the_offset_is_signed() {
            // 41 rings over 10 cm, the first 5 three times as dense: the centroid moves towards
            // x = 0, the long side (positive skew) is x = 10 cm, so the box centre lies on the
            // positive side of the centroid by 5 cm − mean x.
            let pts = cylinder(0.02, 0.10, 41, 48, 5);
            let colors = vec![[128u8; 3]; pts.len()];
            let p = Prepared::new(&pts, &colors);
            let f = values(&p);
            let mean_x = pts.iter().map(|q| q[0] as f64).sum::<f64>() / pts.len() as f64;
            assert!(mean_x < 0.049);
            assert!(
                (f[0] as f64 - (0.05 - mean_x)).abs() < 1e-5,
                "offset {}",
                f[0]
            );
            // Each slice (on the plane of axes 1 and 2, centred on the principal axis) is a ring
            // of radius 2 cm with its angles spread evenly over the bins (its error ratio compares
            // rounding noise on both sides and is not checked here; `rings_around_the_origin` is).
            for k in 0..SLICES {
                let [r, dens] = [f[4 + 3 * k], f[6 + 3 * k]];
                assert!((r - 0.02).abs() < 1e-5, "slice {k} radius {r}");
                assert!(dens > 0.6, "slice {k} density {dens}");
            }
            // The footprint plane (axes 0 and 1): a 10 cm × 4 cm rectangle of points, mean distance
            // from the centroid well above the radius and below the half length.
            assert!(f[1] > 0.02 && f[1] < 0.05, "plane radius {}", f[1]);
            assert!(f[2] > 0.0 && f[3] > 0.0 && f[3] <= 1.0);
        }

        #[test]
        fn an_empty_slice_gives_zeros_and_later_slices_still_count() {
            // Two rings 10 cm apart: every slice between them is empty, the first holds the near
            // ring (the far one lies at the maximum, at the edge of the last half-open slice).
            let mut pts = cylinder(0.02, 0.0, 2, 64, 0);
            pts.extend(
                cylinder(0.02, 0.0, 2, 64, 0)
                    .iter()
                    .map(|q| [0.10, q[1], q[2]]),
            );
            let colors = vec![[128u8; 3]; pts.len()];
            let f = values(&Prepared::new(&pts, &colors));
            assert!((f[4] - 0.02).abs() < 1e-5, "first slice radius {}", f[4]);
            for k in 1..SLICES - 1 {
                assert_eq!(&f[4 + 3 * k..7 + 3 * k], &[0.0; 3], "slice {k}");
            }
            // A cloud with no length along its axis (all points equal) has only the offset and the
            // plane fit, all finite.
            let one = vec![[0.1f32, 0.2, 0.3]; 5];
            let f = values(&Prepared::new(&one, &colors[..5]));
            assert!(f.iter().all(|v| v.is_finite()));
            assert!(f[4..].iter().all(|&v| v == 0.0));
            assert_eq!(values(&Prepared::new(&[], &[])), [0.0; LEN]);
        }

        #[test]
        fn rings_around_the_origin() {
            // Three rings of radius 1, 2 and 6 (equal counts): mean radius 3, inside errors 2² and
            // 1² (mean 2.5), outside 3² = 9: ratio 3.6; every angle bin holds the same count.
            let mut pts: Vec<[f32; 2]> = Vec::new();
            for r in [1.0f32, 2.0, 6.0] {
                for i in 0..64 {
                    let t = (i as f32 + 0.5) / 64.0 * std::f32::consts::TAU;
                    pts.push([r * t.sin(), r * t.cos()]);
                }
            }
            let [r, ratio, dens] = fit(&pts);
            assert!((r - 3.0).abs() < 1e-5, "{r}");
            assert!((ratio - 3.6).abs() < 1e-4, "{ratio}");
            // 192 points over 33 bins, bins 0 and 32 half-width: max 6, mean 192/33.
            assert!((dens - 192.0 / 33.0 / 6.0).abs() < 1e-5, "{dens}");
            // A half ring has half the density.
            let half: Vec<[f32; 2]> = pts.iter().copied().filter(|p| p[0] > 0.0).collect();
            let [_, _, d2] = fit(&half);
            assert!((d2 - dens / 2.0).abs() < 0.05, "{d2}");
        }
    }
}
