//! Family G (beyond the papers): colour that survives a change of illumination or white
//! balance between recording sessions.
//!
//! Per point, the damped chromaticity (c + 10) / (r + g + b + 30) of the red and green channels
//! (dark pixels tend to grey, 1/3, instead of amplifying sensor noise the way HSV hue and
//! saturation do), the absolute chroma (max − min) / 255 and the damped saturation
//! (max − min) / (max + 32). The family is the median of each over the cloud, plus the log of
//! the median intensity ln(0.05 + (r + g + b) / 765), which still tells black from grey but
//! turns a brightness gain into a shift of that one value.

use super::Prepared;

/// Number of family-G values.
pub const LEN: usize = 5;

fn median(v: &mut [f32]) -> f32 {
    if v.is_empty() {
        return 0.0;
    }
    let mid = v.len() / 2;
    let (_, m, _) = v.select_nth_unstable_by(mid, |a, b| a.total_cmp(b));
    *m
}

/// Family G values: [median r-chromaticity, median g-chromaticity, median chroma,
/// median damped saturation, ln(0.05 + median intensity)].
pub fn values(colors: &[[u8; 3]]) -> [f32; LEN] {
    if colors.is_empty() {
        return [0.0; LEN];
    }
    let n = colors.len();
    let mut cols: [Vec<f32>; LEN] = std::array::from_fn(|_| Vec::with_capacity(n));
    for c in colors {
        let r = c[0] as f32;
        let g = c[1] as f32;
        let b = c[2] as f32;
        let sum = r + g + b;
        let max = r.max(g).max(b);
        let min = r.min(g).min(b);
        cols[0].push((r + 10.0) / (sum + 30.0));
        cols[1].push((g + 10.0) / (sum + 30.0));
        cols[2].push((max - min) / 255.0);
        cols[3].push((max - min) / (max + 32.0));
        cols[4].push(sum / 765.0);
    }
    let mut out = [0.0f32; LEN];
    for (o, v) in out.iter_mut().zip(cols.iter_mut()) {
        *o = median(v);
    }
    out[4] = (0.05 + out[4]).ln();
    out
}

/// Appends family G.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&values(p.colors));
}
