//! Family I (beyond the papers; the colour statistics of the issue-9 tree model): per-channel
//! means (/255), the spread (standard deviation) of HSV saturation and value over the cloud,
//! and an 8-bin histogram (fractions) of HSV value. Trees split on any of them; which ones
//! survive a change of session is for the placement-grouped CV to say.

use super::colour::hsv;
use super::Prepared;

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

/// Appends family I.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&values(p.colors));
}
