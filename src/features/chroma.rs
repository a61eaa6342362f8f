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

/// Family G values: [median r-chromaticity, median g-chromaticity, median chroma,
/// median damped saturation, ln(0.05 + median intensity)].
pub fn values(colors: &[[u8; 3]]) -> [f32; LEN] {
    if colors.is_empty() {
        return [0.0; LEN];
    }
    use super::order::{key, median_counts, nth};
    let n = colors.len();
    // Chroma (max − min) and intensity (r + g + b) are integers: their medians by counting (a
    // monotone map of the median integer is the median of the mapped values, exactly).
    let mut chroma = [0u32; 256];
    let mut intensity = [0u32; 766];
    let mut cols: [Vec<u32>; 3] = std::array::from_fn(|_| Vec::with_capacity(n));
    for c in colors {
        let (r, g, b) = (c[0] as f32, c[1] as f32, c[2] as f32);
        let sum = r + g + b;
        let max = c[0].max(c[1]).max(c[2]);
        let min = c[0].min(c[1]).min(c[2]);
        chroma[(max - min) as usize] += 1;
        intensity[c[0] as usize + c[1] as usize + c[2] as usize] += 1;
        cols[0].push(key((r + 10.0) / (sum + 30.0)));
        cols[1].push(key((g + 10.0) / (sum + 30.0)));
        cols[2].push(key((max - min) as f32 / (max as f32 + 32.0)));
    }
    let mid = n / 2;
    let mut out = [0.0f32; LEN];
    out[0] = nth(&mut cols[0], mid);
    out[1] = nth(&mut cols[1], mid);
    out[2] = median_counts(&chroma, n) as f32 / 255.0;
    out[3] = nth(&mut cols[2], mid);
    out[4] = median_counts(&intensity, n) as f32 / 765.0;
    out[4] = (0.05 + out[4]).ln();
    out
}

/// Appends family G.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&values(p.colors));
}
