//! Stage 3: crop box in the camera frame (bounds inclusive, like PCL's `CropBox`).

use super::columns::Columns;

/// The voxels inside the crop box, as indices into the voxel grid plus a copy of their
/// coordinates in structure-of-arrays form for the plane stage.
#[derive(Debug, Default)]
pub struct Cropped {
    /// Voxel index of each kept point.
    pub voxel: Vec<u32>,
    /// The kept points, in the same order.
    pub points: Columns,
}

impl Cropped {
    pub fn run(&mut self, centroids: &[[f32; 3]], min: [f32; 3], max: [f32; 3]) {
        self.voxel.clear();
        self.points.clear();
        for (i, p) in centroids.iter().enumerate() {
            if inside(p, &min, &max) {
                self.voxel.push(i as u32);
                self.points.push(*p);
            }
        }
    }

    pub fn len(&self) -> usize {
        self.voxel.len()
    }

    pub fn is_empty(&self) -> bool {
        self.voxel.is_empty()
    }
}

#[inline]
pub fn inside(p: &[f32; 3], min: &[f32; 3], max: &[f32; 3]) -> bool {
    p[0] >= min[0]
        && p[0] <= max[0]
        && p[1] >= min[1]
        && p[1] <= max[1]
        && p[2] >= min[2]
        && p[2] <= max[2]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keeps_points_in_the_box_bounds_included() {
        // each point, and whether the box [-0.4, -0.6, 0.2]..[0.4, 0.35, 1.4] keeps it
        let cases = [
            ([0.0, 0.0, 1.0], true),
            ([0.4, 0.35, 1.4], true), // on the far corner: bounds are inside
            ([0.41, 0.0, 1.0], false),
            ([0.0, 0.0, 0.1], false),
            ([f32::NAN, 0.0, 1.0], false), // NaN is inside no box
        ];
        let pts: Vec<[f32; 3]> = cases.iter().map(|&(p, _)| p).collect();
        let mut c = Cropped::default();
        c.run(&pts, [-0.4, -0.6, 0.2], [0.4, 0.35, 1.4]);
        let kept: Vec<u32> = (0..cases.len() as u32)
            .filter(|&i| cases[i as usize].1)
            .collect();
        assert_eq!(c.voxel, kept);
        assert_eq!(c.points.z, vec![1.0, 1.4]);
    }
}
