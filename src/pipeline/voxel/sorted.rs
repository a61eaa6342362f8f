//! The sorted voxel grid, the reference: cells found by an LSD radix sort of
//! `(cell key, point index)` packed into one `u64`, so the cost is linear in the number of
//! points and independent of the scene; voxels come out in cell order (z slowest, x fastest).

use super::{add_point, CellIndex, VoxelGrid, NO_VOXEL};
use crate::pipeline::radix::radix_sort;
use crate::pipeline::SegmentError;

impl VoxelGrid {
    /// Downsample `xyz`/`rgb` with cubic cells of `leaf` metres, keeping only cells that
    /// intersect the box `[crop_min, crop_max]`.
    pub fn run(
        &mut self,
        xyz: &[[f32; 3]],
        rgb: &[[u8; 3]],
        leaf: f32,
        crop_min: [f32; 3],
        crop_max: [f32; 3],
    ) -> Result<(), SegmentError> {
        self.keys.clear();
        let (inv, lo, n) = self.begin_frame(leaf, crop_min, crop_max)?;
        let (cell, cells) = CellIndex::new(inv, lo, n, leaf)?;
        let key_bits = 128 - (cells.max(1) - 1).leading_zeros().min(128);
        let idx_bits = 64 - ((xyz.len().max(1) - 1) as u64).leading_zeros();
        if key_bits as u64 + idx_bits as u64 > 64 {
            return Err(SegmentError::GridTooFine(format!(
                "{cells} cells of {leaf} m in the crop box with {} points do not fit 64-bit keys",
                xyz.len()
            )));
        }
        self.point_voxel.resize(xyz.len(), NO_VOXEL);
        self.keys.reserve(xyz.len());
        for (i, p) in xyz.iter().enumerate() {
            if let Some(key) = cell.key(p) {
                self.keys.push((key << idx_bits) | i as u64);
            }
        }
        radix_sort(&mut self.keys, &mut self.scratch, idx_bits, key_bits);

        let mask = (1u64 << idx_bits) - 1;
        let mut j = 0;
        // taken while the voxels are appended (given back below: the buffer is reused)
        let keys = std::mem::take(&mut self.keys);
        while j < keys.len() {
            let k = keys[j] >> idx_bits;
            let mut s = [0f32; 3];
            let mut c = [0u32; 3];
            let start = j;
            let vid = self.centroids.len() as u32;
            while j < keys.len() && keys[j] >> idx_bits == k {
                let i = (keys[j] & mask) as usize;
                add_point(&mut s, &mut c, &xyz[i], &rgb[i]);
                self.point_voxel[i] = vid;
                j += 1;
            }
            self.push_voxel(s, c, (j - start) as u32);
        }
        self.keys = keys;
        Ok(())
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::voxel::testing::{BIG, BIG_MAX};

    #[test]
    fn points_in_one_cell_average_into_one_voxel() {
        let xyz = [
            [0.0011, 0.0012, 0.0013],
            [0.0031, 0.0042, 0.0043],
            [0.0061, 0.0, 0.0],
            [-0.0001, 0.0, 0.0],
        ];
        let rgb = [[10, 0, 0], [20, 0, 255], [0, 0, 0], [0, 0, 0]];
        let mut g = VoxelGrid::default();
        g.run(&xyz, &rgb, 0.005, BIG, BIG_MAX).unwrap();
        assert_eq!(g.len(), 3);
        // order: x fastest -> cell -1 first, then 0, then 1
        assert_eq!(g.point_voxel, vec![1, 1, 2, 0]);
        assert_eq!(g.counts, vec![1, 2, 1]);
        let c = g.centroids[1];
        assert!((c[0] - 0.0021).abs() < 1e-6 && (c[2] - 0.0028).abs() < 1e-6);
        assert_eq!(g.colors[1], [15, 0, 128]);
    }
}
