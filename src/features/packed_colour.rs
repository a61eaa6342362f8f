//! Family B `packed_colour` (the paper): the median and the mean of the packed colour value
//! 0x00RRGGBB (as PCL packs it into its `rgb` float). Scaled to [0, 1) by 2^24; the packed float
//! is this integer times 2^-149, so up to a constant factor this is exactly what the paper's
//! reference computes, and like it the mean is dominated by the red channel.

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
pub fn values(colors: &[[u8; 3]]) -> [f32; 2] {
    if colors.is_empty() {
        return [0.0; 2];
    }
    let mut v: Vec<f32> = colors.iter().map(packed).collect();
    let mean = (v.iter().map(|&x| x as f64).sum::<f64>() / v.len() as f64) as f32;
    [median_in_place(&mut v), mean]
}
