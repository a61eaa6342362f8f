//! Small vector math on `[f32; 3]`, the point type of every stage (points, normals, plane
//! normals, box corners). Plain functions, inlined: the hot loops of the segmentation call them
//! per pixel. For decompositions (PCA, eigenvectors) convert with [`to_na`] / [`from_na`] and
//! use nalgebra.

/// Shorthand for the point type.
pub type V3 = [f32; 3];

#[inline(always)]
pub fn dot(a: V3, b: V3) -> f32 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

#[inline(always)]
pub fn add(a: V3, b: V3) -> V3 {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

#[inline(always)]
pub fn sub(a: V3, b: V3) -> V3 {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

#[inline(always)]
pub fn scale(a: V3, s: f32) -> V3 {
    [a[0] * s, a[1] * s, a[2] * s]
}

#[inline(always)]
pub fn cross(a: V3, b: V3) -> V3 {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// Squared length.
#[inline(always)]
pub fn norm2(a: V3) -> f32 {
    dot(a, a)
}

#[inline(always)]
pub fn norm(a: V3) -> f32 {
    norm2(a).sqrt()
}

/// Squared distance.
#[inline(always)]
pub fn dist2(a: V3, b: V3) -> f32 {
    norm2(sub(a, b))
}

/// `a` scaled to unit length, or `None` when its length is zero or not finite.
#[inline]
pub fn normalize(a: V3) -> Option<V3> {
    let n = norm(a);
    (n > 0.0 && n.is_finite()).then(|| scale(a, 1.0 / n))
}

/// Per-axis minimum and maximum of the points (`lo` infinite and above `hi` for none).
pub fn bounds<'a>(points: impl IntoIterator<Item = &'a V3>) -> (V3, V3) {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    (lo, hi)
}

/// True if all three coordinates are finite.
#[inline(always)]
pub fn is_finite(a: V3) -> bool {
    a[0].is_finite() && a[1].is_finite() && a[2].is_finite()
}

pub fn to_na(a: V3) -> nalgebra::Vector3<f32> {
    nalgebra::Vector3::new(a[0], a[1], a[2])
}

pub fn from_na(a: &nalgebra::Vector3<f32>) -> V3 {
    [a.x, a.y, a.z]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn products_and_lengths() {
        let (x, y) = ([1.0, 0.0, 0.0], [0.0, 1.0, 0.0]);
        assert_eq!(cross(x, y), [0.0, 0.0, 1.0]);
        assert_eq!(dot(x, y), 0.0);
        assert_eq!(norm([3.0, 4.0, 0.0]), 5.0);
        assert_eq!(dist2([1.0, 1.0, 1.0], [1.0, 1.0, 3.0]), 4.0);
        assert_eq!(normalize([0.0, 0.0, 2.0]), Some([0.0, 0.0, 1.0]));
        assert_eq!(normalize([0.0; 3]), None);
        assert_eq!(normalize([f32::NAN, 0.0, 1.0]), None);
        let c = cross([0.3, -1.2, 2.0], [4.0, 0.5, -0.7]);
        let n = to_na([0.3, -1.2, 2.0]).cross(&to_na([4.0, 0.5, -0.7]));
        assert_eq!(c, from_na(&n));
    }
}
