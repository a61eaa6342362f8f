//! Colour features.
//!
//! Family B (the paper): the median and the mean of the packed colour value 0x00RRGGBB (as PCL
//! packs it into its `rgb` float). Scaled to [0, 1) by 2^24; the packed float is this integer
//! times 2^-149, so up to a constant factor this is exactly what the paper's reference computes,
//! and like it the mean is dominated by the red channel.
//!
//! Family E (beyond the paper; meant to survive the colour shift between recording sessions):
//! per-channel medians (/255), mean saturation, mean value (brightness) and the
//! saturation-weighted mean hue as a unit-circle vector (cos, sin) × mean saturation.

use super::Prepared;

/// Packed 0x00RRGGBB as a float in [0, 1).
#[inline]
pub fn packed(c: &[u8; 3]) -> f32 {
    (((c[0] as u32) << 16) | ((c[1] as u32) << 8) | c[2] as u32) as f32 / 16_777_216.0
}

fn median_in_place(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mut k: Vec<u32> = v.iter().map(|&x| super::order::key(x)).collect();
    super::order::nth(&mut k, v.len() / 2)
}

/// Family B: [median packed colour, mean packed colour].
pub fn paper(colors: &[[u8; 3]]) -> [f32; 2] {
    if colors.is_empty() {
        return [0.0; 2];
    }
    let mut v: Vec<f32> = colors.iter().map(packed).collect();
    let mean = (v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64) as f32;
    [median_in_place(&mut v), mean]
}

/// Hue (radians), saturation, value of an RGB colour (HSV, all in [0, 1] but hue).
#[inline]
pub fn hsv(c: &[u8; 3]) -> (f32, f32, f32) {
    let (h6, s, v) = hsv6(c);
    (h6 * std::f32::consts::FRAC_PI_3, s, v)
}

/// Hue in sextants [0, 6), saturation and value of an RGB colour, from the integer channels:
/// three divisions and selects.
#[inline]
pub fn hsv6(c: &[u8; 3]) -> (f32, f32, f32) {
    let (r, g, b) = (c[0] as i32, c[1] as i32, c[2] as i32);
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let v = max as f32 / 255.0;
    let s = if max > 0 { d as f32 / max as f32 } else { 0.0 };
    // Sextant offset and numerator: red largest (g − b)/d, green 2 + (b − r)/d, blue 4 + (r − g)/d.
    let (num, off) = if max == r {
        (g - b, 0.0)
    } else if max == g {
        (b - r, 2.0)
    } else {
        (r - g, 4.0)
    };
    let h = if d > 0 {
        num as f32 / d as f32 + off
    } else {
        0.0
    };
    (if h < 0.0 { h + 6.0 } else { h }, s, v)
}

/// Number of family-E values.
pub const EXTRA_LEN: usize = 7;

/// Family E: [median R, median G, median B, mean S, mean V, hue cos × S, hue sin × S].
pub fn extra(colors: &[[u8; 3]]) -> [f32; EXTRA_LEN] {
    if colors.is_empty() {
        return [0.0; EXTRA_LEN];
    }
    let n = colors.len() as f32;
    // Channel medians by counting (element n / 2 of the sorted values, exactly).
    let mut hist = [[0u32; 256]; 3];
    let (mut ss, mut sv, mut hx, mut hy) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for c in colors {
        for k in 0..3 {
            hist[k][c[k] as usize] += 1;
        }
        let (h6, s, v) = hsv6(c);
        ss += s;
        sv += v;
        let (sin, cos) = sin_cos_sextants(h6);
        hx += s * cos;
        hy += s * sin;
    }
    let med = |k: usize| super::order::median_counts(&hist[k], colors.len()) as f32 / 255.0;
    [med(0), med(1), med(2), ss / n, sv / n, hx / n, hy / n]
}

/// (sin, cos) of an angle given in sextants (h6 · π/3, h6 in [0, 6]) within 1e-6: reduced by
/// quarter turns (q = round(h6 · 2/3)) to [−π/4, π/4], Taylor polynomials there (the hue vector
/// does not need libm's last bit, and this is several times cheaper per point).
#[inline]
pub fn sin_cos_sextants(h6: f32) -> (f32, f32) {
    use std::f32::consts::FRAC_PI_3;
    // h6 ≥ 0: round half up by truncation (`round` is a libm call without SSE4.1).
    let q = (h6 * (2.0 / 3.0) + 0.5) as u32;
    let r = (h6 - q as f32 * 1.5) * FRAC_PI_3;
    let r2 = r * r;
    let s =
        r * (1.0 + r2 * (-1.0 / 6.0 + r2 * (1.0 / 120.0 + r2 * (-1.0 / 5040.0 + r2 / 362_880.0))));
    let c = 1.0 + r2 * (-0.5 + r2 * (1.0 / 24.0 + r2 * (-1.0 / 720.0 + r2 * (1.0 / 40_320.0))));
    // Quarter turns q: (sin, cos) = (s, c), (c, −s), (−s, −c), (−c, s), chosen without a
    // branch (the hue of neighbouring pixels changes quarter often).
    let (s0, c0) = if q & 1 == 1 { (c, s) } else { (s, c) };
    let sin = if q & 2 != 0 { -s0 } else { s0 };
    let cos = if (q + 1) & 2 != 0 { -c0 } else { c0 };
    (sin, cos)
}

/// Appends family B.
pub fn push_paper(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&paper(p.colors));
}

/// Appends family E.
pub fn push_extra(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&extra(p.colors));
}

#[cfg(test)]
mod tests {
    #[test]
    fn fast_sin_cos_is_within_its_bound() {
        let mut worst = 0f32;
        for i in 0..=120_000 {
            let h6 = i as f32 / 20_000.0;
            let x = h6 as f64 * std::f64::consts::FRAC_PI_3;
            let (s, c) = super::sin_cos_sextants(h6);
            worst = worst
                .max((s as f64 - x.sin()).abs() as f32)
                .max((c as f64 - x.cos()).abs() as f32);
        }
        assert!(worst < 1e-6, "max error {worst}");
    }

    #[test]
    fn hsv_of_primaries_and_greys() {
        use super::hsv6;
        assert_eq!(hsv6(&[255, 0, 0]), (0.0, 1.0, 1.0));
        assert_eq!(hsv6(&[0, 255, 0]), (2.0, 1.0, 1.0));
        assert_eq!(hsv6(&[0, 0, 255]), (4.0, 1.0, 1.0));
        assert_eq!(hsv6(&[255, 0, 255]), (5.0, 1.0, 1.0));
        assert_eq!(hsv6(&[51, 51, 51]), (0.0, 0.0, 0.2));
        assert_eq!(hsv6(&[0, 0, 0]), (0.0, 0.0, 0.0));
        let (h, s, v) = hsv6(&[200, 100, 0]);
        assert!((h - 0.5).abs() < 1e-6 && s == 1.0 && (v - 200.0 / 255.0).abs() < 1e-6);
    }
}
