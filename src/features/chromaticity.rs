//! Chromaticity of a cloud: colour with the brightness divided out, so that a dimmer or
//! brighter light changes it little. Two families:
//! - G `damped_chromaticity` ([`damped`]): medians of the damped chromaticities, chroma and
//!   damped saturation, and the log of the median intensity;
//! - L `mean_chromaticity` ([`mean`]): the mean chromaticity per channel.

/// Family G `damped_chromaticity` (beyond the papers): colour that survives a change of
/// illumination or white balance between recording sessions.
///
/// Per point, the damped chromaticity (c + 10) / (r + g + b + 30) of the red and green channels
/// (dark pixels tend to grey, 1/3, instead of amplifying sensor noise the way HSV hue and
/// saturation do), the absolute chroma (max − min) / 255 and the damped saturation
/// (max − min) / (max + 32). The family is the median of each over the cloud, plus the log of
/// the median intensity ln(0.05 + (r + g + b) / 765), which still tells black from grey but
/// turns a brightness gain into a shift of that one value.
pub mod damped {

    /// Number of family-G values.
    pub const LEN: usize = 5;

    /// Family G values: [median r-chromaticity, median g-chromaticity, median chroma,
    /// median damped saturation, ln(0.05 + median intensity)].
    pub fn values(colors: &[[u8; 3]]) -> [f32; LEN] {
        if colors.is_empty() {
            return [0.0; LEN];
        }
        use super::super::order::{key, median_counts, nth};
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
}

/// Family L `mean_chromaticity` (the chromaticity of the tree recipe): the mean chromaticity of
/// the cloud, `c / (r + g + b)` for each channel (a black pixel counts as grey, 1/3 each). Chromaticity
/// does not change when the light gets brighter or dimmer, only when its colour changes. (Family
/// G, [`damped`], is the damped, median variant.)
pub mod mean {

    /// Number of family-L values.
    pub const LEN: usize = 3;

    /// Family L values: mean r, g, b chromaticity.
    pub fn values(colors: &[[u8; 3]]) -> [f32; LEN] {
        if colors.is_empty() {
            return [0.0; LEN];
        }
        let mut s = [0.0f64; 3];
        for c in colors {
            let t = c[0] as u32 + c[1] as u32 + c[2] as u32;
            if t == 0 {
                s.iter_mut().for_each(|v| *v += 1.0 / 3.0);
            } else {
                let inv = 1.0 / t as f64;
                for k in 0..3 {
                    s[k] += c[k] as f64 * inv;
                }
            }
        }
        let n = colors.len() as f64;
        [(s[0] / n) as f32, (s[1] / n) as f32, (s[2] / n) as f32]
    }

    #[cfg(test)]
    mod tests {
        use super::values;

        #[test]
        fn mean_chromaticity_of_known_colours() {
            // Pure red (1, 0, 0), black (1/3 each) and (10, 20, 70) = (0.1, 0.2, 0.7).
            let v = values(&[[255, 0, 0], [0, 0, 0], [10, 20, 70]]);
            let want = [
                (1.0 + 1.0 / 3.0 + 0.1) / 3.0,
                (1.0 / 3.0 + 0.2) / 3.0,
                (1.0 / 3.0 + 0.7) / 3.0,
            ];
            for k in 0..3 {
                assert!((v[k] as f64 - want[k]).abs() < 1e-6, "{v:?}");
            }
            assert!((v.iter().sum::<f32>() - 1.0).abs() < 1e-6);
            assert_eq!(values(&[]), [0.0; 3]);
        }

        #[test]
        fn brighter_light_of_the_same_colour_changes_nothing() {
            let dim: Vec<[u8; 3]> = (0..50u8).map(|i| [i, 2 * i, 60]).collect();
            let bright: Vec<[u8; 3]> = dim.iter().map(|c| [c[0] * 2, c[1] * 2, c[2] * 2]).collect();
            // Black (i = 0, 0, 60) is not black here; every pixel scales exactly.
            let (a, b) = (values(&dim), values(&bright));
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() < 1e-6, "{a:?} vs {b:?}");
            }
            // A colour change does change it.
            let bluer: Vec<[u8; 3]> = dim.iter().map(|c| [c[0], c[1], c[2] + 40]).collect();
            assert!(values(&bluer)[2] > a[2] + 0.05);
        }
    }
}
