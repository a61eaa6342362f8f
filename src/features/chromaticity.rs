//! Family L (the chromaticity of the issue-9 tree recipe): the mean chromaticity of the cloud,
//! `c / (r + g + b)` for each channel (a black pixel counts as grey, 1/3 each). Chromaticity
//! does not change when the light gets brighter or dimmer, only when its colour changes. (Family
//! G, [`super::chroma`], is the damped, median variant.)

use super::Prepared;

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

/// Appends family L.
pub fn push(p: &Prepared, out: &mut Vec<f32>) {
    out.extend_from_slice(&values(p.colors));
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
