//! Fast exact order statistics for the feature families: `f32` values are mapped to `u32` keys
//! whose unsigned order is `f32::total_cmp`'s, so `select_nth_unstable` runs on integers without
//! a comparison closure. The selected value is exactly the one `select_nth_unstable_by(total_cmp)`
//! selects (the k-th smallest is unique as a value).

/// The order-preserving key of a float (total order: −NaN < −∞ < … < −0 < +0 < … < +∞ < NaN).
#[inline]
pub fn key(x: f32) -> u32 {
    let b = x.to_bits();
    if b >> 31 == 1 {
        !b
    } else {
        b | 0x8000_0000
    }
}

/// The float of a key.
#[inline]
pub fn unkey(k: u32) -> f32 {
    if k >> 31 == 1 {
        f32::from_bits(k & 0x7FFF_FFFF)
    } else {
        f32::from_bits(!k)
    }
}

/// The element at sorted position `k` of `keys` (reordered in place).
#[inline]
pub fn nth(keys: &mut [u32], k: usize) -> f32 {
    let (_, m, _) = keys.select_nth_unstable(k);
    unkey(*m)
}

/// Elements at sorted positions `a < b` of `keys`: the second selection only scans the part
/// right of the first.
pub fn two(keys: &mut [u32], a: usize, b: usize) -> (f32, f32) {
    debug_assert!(a < b && b < keys.len());
    let (_, m, right) = keys.select_nth_unstable(a);
    let lo = unkey(*m);
    let (_, h, _) = right.select_nth_unstable(b - a - 1);
    (lo, unkey(*h))
}

/// The median (element `n / 2`) of small non-negative integers below `N` by counting.
pub fn median_counts<const N: usize>(hist: &[u32; N], n: usize) -> usize {
    let mid = n / 2;
    let mut seen = 0usize;
    for (v, &c) in hist.iter().enumerate() {
        seen += c as usize;
        if seen > mid {
            return v;
        }
    }
    N - 1
}

/// `atan2(y, x)` within [`ATAN2_ERR`] rad (a degree-11 odd polynomial on [0, 1] plus octant
/// folding by selects, not branches: the octant of consecutive points is unpredictable); used
/// to find an angular bin, with the exact `atan2` near bin edges. (At the origin it gives 0,
/// where `atan2(±0, −0)` is ±π; a bin there is found by the exact path, being on an edge.)
#[inline]
pub fn atan2_approx(y: f32, x: f32) -> f32 {
    use std::f32::consts::{FRAC_PI_2, PI};
    let ax = x.abs();
    let ay = y.abs();
    let (num, den) = (ax.min(ay), ax.max(ay));
    let t = if den > 0.0 { num / den } else { 0.0 };
    let s = t * t;
    let p = t
        * (0.999_977_26
            + s * (-0.332_623_47
                + s * (0.193_543_46 + s * (-0.116_432_87 + s * (0.052_653_32 - s * 0.011_721_2)))));
    let a = if ay > ax { FRAC_PI_2 - p } else { p };
    let a = if x < 0.0 { PI - a } else { a };
    if y < 0.0 {
        -a
    } else {
        a
    }
}

/// Error bound of [`atan2_approx`] used to decide when the exact `atan2` is needed (the
/// polynomial's error is ~1e-5 rad; tested in this module).
pub const ATAN2_ERR: f32 = 1e-4;

/// The angular bin `floor((atan2(y, x) + π) / 2π · bins)` (clamped to `bins − 1`), exactly as
/// with `atan2`: the approximation decides unless it lies within [`ATAN2_ERR`] of a bin edge.
#[inline]
pub fn angle_bin(y: f32, x: f32, bins: usize) -> usize {
    use std::f32::consts::{PI, TAU};
    let scale = bins as f32 / TAU;
    let f = (atan2_approx(y, x) + PI) * scale;
    // f ≥ 0, so truncation is the floor (`floor` is a libm call without SSE4.1).
    let b = (f as u32) as f32;
    let margin = ATAN2_ERR * scale * 2.0;
    let bin = if f - b < margin || b + 1.0 - f < margin {
        (((y.atan2(x) + PI) / TAU) * bins as f32) as usize
    } else {
        b as usize
    };
    bin.min(bins - 1)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_order_like_total_cmp_and_round_trip() {
        let v = [
            -f32::INFINITY,
            -3.5,
            -1e-30,
            -0.0,
            0.0,
            1e-30,
            0.25,
            7.0,
            f32::INFINITY,
        ];
        for w in v.windows(2) {
            assert!(key(w[0]) < key(w[1]), "{w:?}");
        }
        for x in v {
            assert_eq!(unkey(key(x)).to_bits(), x.to_bits());
        }
    }

    #[test]
    fn selections_match_sorting() {
        let x: Vec<f32> = (0..1001)
            .map(|i| ((i * 7919) % 1000) as f32 * 0.37 - 100.0)
            .collect();
        let mut sorted = x.clone();
        sorted.sort_by(f32::total_cmp);
        let mut k: Vec<u32> = x.iter().map(|&v| key(v)).collect();
        assert_eq!(nth(&mut k.clone(), 500), sorted[500]);
        assert_eq!(two(&mut k, 50, 950), (sorted[50], sorted[950]));
        let mut h = [0u32; 8];
        for v in [3usize, 1, 7, 3, 3, 0] {
            h[v] += 1;
        }
        assert_eq!(median_counts(&h, 6), 3);
    }

    #[test]
    fn approximate_atan2_is_within_its_bound_and_bins_are_exact() {
        let mut worst = 0f32;
        for i in 0..20_000 {
            let a = i as f32 * 0.000_314_159_27 * 2.0 - std::f32::consts::PI;
            for r in [1e-3f32, 0.02, 1.0] {
                let (y, x) = (r * a.sin(), r * a.cos());
                worst = worst.max((atan2_approx(y, x) - y.atan2(x)).abs());
                let exact =
                    (((y.atan2(x) + std::f32::consts::PI) / std::f32::consts::TAU) * 36.0) as usize;
                assert_eq!(angle_bin(y, x, 36), exact.min(35), "angle {a}");
            }
        }
        assert!(worst < ATAN2_ERR / 4.0, "max error {worst}");
        assert_eq!(
            angle_bin(0.0, 0.0, 36),
            ((0f32.atan2(0.0) + std::f32::consts::PI) / std::f32::consts::TAU * 36.0) as usize
        );
    }
}
