//! HSV colour of a cloud: the conversion (exact, from the integer channels) and the two
//! families built on it, E `hsv` ([`summary`]: channel medians, mean saturation and value,
//! hue vector) and I `hsv_histogram` ([`histogram`]: channel means, spread of saturation and
//! value, value histogram).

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

/// Family E `hsv` (beyond the paper; meant to survive the colour shift between recording
/// sessions): per-channel medians (/255), mean saturation, mean value (brightness) and the
/// saturation-weighted mean hue as a unit-circle vector (cos, sin) × mean saturation.
pub mod summary {
    use super::{hsv6, sin_cos_sextants};

    /// Number of family-E values.
    pub const LEN: usize = 7;

    /// Family E: [median R, median G, median B, mean S, mean V, hue cos × S, hue sin × S].
    pub fn values(colors: &[[u8; 3]]) -> [f32; LEN] {
        if colors.is_empty() {
            return [0.0; LEN];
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
        let med =
            |k: usize| super::super::order::median_counts(&hist[k], colors.len()) as f32 / 255.0;
        [med(0), med(1), med(2), ss / n, sv / n, hx / n, hy / n]
    }
}

/// Family I `hsv_histogram` (beyond the papers; the colour statistics of the tree recipe):
/// per-channel means (/255), the spread (standard deviation) of HSV saturation and value over
/// the cloud, and an 8-bin histogram (fractions) of HSV value. Trees split on any of them;
/// which ones survive a change of session is for the placement-grouped CV to say.
pub mod histogram {
    use super::hsv;

    /// Bins of the value histogram.
    pub const V_BINS: usize = 8;
    /// Number of family-I values.
    pub const LEN: usize = 3 + 2 + V_BINS;

    /// Family I values: [mean R, mean G, mean B, std S, std V, V histogram (8)].
    pub fn values(colors: &[[u8; 3]]) -> [f32; LEN] {
        let mut out = [0.0f32; LEN];
        if colors.is_empty() {
            return out;
        }
        let n = colors.len() as f64;
        let mut sum = [0.0f64; 3];
        let (mut s1, mut s2, mut v1, mut v2) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        let w = 1.0 / colors.len() as f32;
        for c in colors {
            for k in 0..3 {
                sum[k] += c[k] as f64;
            }
            let (_, s, v) = hsv(c);
            s1 += s as f64;
            s2 += (s as f64) * (s as f64);
            v1 += v as f64;
            v2 += (v as f64) * (v as f64);
            let b = ((v * V_BINS as f32) as usize).min(V_BINS - 1);
            out[5 + b] += w;
        }
        for k in 0..3 {
            out[k] = (sum[k] / n / 255.0) as f32;
        }
        let sd = |a: f64, b: f64| ((b / n) - (a / n) * (a / n)).max(0.0).sqrt() as f32;
        out[3] = sd(s1, s2);
        out[4] = sd(v1, v2);
        out
    }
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
