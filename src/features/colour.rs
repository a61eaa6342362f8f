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
    let r = c[0] as f32 / 255.0;
    let g = c[1] as f32 / 255.0;
    let b = c[2] as f32 / 255.0;
    let max = r.max(g).max(b);
    let min = r.min(g).min(b);
    let d = max - min;
    let s = if max > 0.0 { d / max } else { 0.0 };
    let h = if d <= 0.0 {
        0.0
    } else if max == r {
        ((g - b) / d).rem_euclid(6.0)
    } else if max == g {
        (b - r) / d + 2.0
    } else {
        (r - g) / d + 4.0
    };
    (h * std::f32::consts::PI / 3.0, s, max)
}

/// Number of family-E values.
pub const EXTRA_LEN: usize = 7;

/// Family E: [median R, median G, median B, mean S, mean V, hue cos × S, hue sin × S].
pub fn extra(colors: &[[u8; 3]]) -> [f32; EXTRA_LEN] {
    if colors.is_empty() {
        return [0.0; EXTRA_LEN];
    }
    let n = colors.len() as f32;
    let mut ch: Vec<f32> = Vec::with_capacity(colors.len());
    let mut med = [0.0f32; 3];
    for (k, m) in med.iter_mut().enumerate() {
        ch.clear();
        ch.extend(colors.iter().map(|c| c[k] as f32 / 255.0));
        *m = median_in_place(&mut ch);
    }
    let (mut ss, mut sv, mut hx, mut hy) = (0.0f32, 0.0f32, 0.0f32, 0.0f32);
    for c in colors {
        let (h, s, v) = hsv(c);
        ss += s;
        sv += v;
        hx += s * h.cos();
        hy += s * h.sin();
    }
    [med[0], med[1], med[2], ss / n, sv / n, hx / n, hy / n]
}

/// Appends family B.
pub fn push_paper(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&paper(p.colors));
}

/// Appends family E.
pub fn push_extra(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&extra(p.colors));
}
