//! The hashed voxel grid: the general path for crop boxes of more cells than the fused pass
//! tables densely. Runs of points in one cell are summed in registers, a pixel whose cell is
//! that of the pixel above it reuses its voxel, the rest look their cell up in an
//! open-addressing (Fibonacci-hashed) table.

use super::{add_point, CellIndex, VoxelGrid, EMPTY, EMPTY32, NO_VOXEL};
use crate::pipeline::SegmentError;

#[inline(always)]
fn flush(e: &mut ([f32; 3], [u32; 3], u32), p: &[f32; 3], c: &[u32; 3], n: u32) {
    for a in 0..3 {
        e.0[a] += p[a];
        e.1[a] += c[a];
    }
    e.2 += n;
}

/// Fibonacci hashing: the top `bits` bits of `k * 2^64 / φ`.
#[inline(always)]
fn hash(k: u64, bits: u32) -> usize {
    (k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - bits)) as usize
}

impl VoxelGrid {
    /// Same voxels as [`VoxelGrid::run`] (numbered in order of first appearance instead of by
    /// cell index), found without sorting: consecutive points in the same cell are summed
    /// first, a point whose cell is that of the point above it in the image (`src` pixel
    /// indices of an image `width` wide) reuses its voxel, and only the rest look their cell up
    /// in an open-addressing hash table.
    #[allow(clippy::too_many_arguments)]
    pub fn run_hashed(
        &mut self,
        xyz: &[[f32; 3]],
        rgb: &[[u8; 3]],
        image: Option<(&[u32], u32)>,
        leaf: f32,
        crop_min: [f32; 3],
        crop_max: [f32; 3],
    ) -> Result<(), SegmentError> {
        self.sums.clear();
        self.keys.clear();
        self.slots.clear();
        let (inv, lo, n) = self.begin_frame(leaf, crop_min, crop_max)?;
        let (cell, cells) = CellIndex::new(inv, lo, n, leaf)?;
        if cells >= EMPTY32 as u128 {
            // keys do not fit the compact table: the sorting variant handles any grid
            return self.run(xyz, rgb, leaf, crop_min, crop_max);
        }
        self.point_voxel.resize(xyz.len(), NO_VOXEL);
        // table capacity: a power of two at least 4x the points' share we expect, grown on demand
        let want = (xyz.len() / 4).next_power_of_two().max(1024);
        if self.table.len() < want {
            self.table = vec![(EMPTY32, 0); want];
        }
        let (src, width) = match image {
            Some((s, w)) if s.len() == xyz.len() && w > 0 => (Some(s), w as usize),
            _ => (None, 0),
        };
        if src.is_some() {
            self.column.clear();
            self.column.resize(width, (EMPTY, 0, u32::MAX));
        }
        let mut run_key = EMPTY;
        let mut run_vid = NO_VOXEL;
        // pixel row/column of the current point, tracked incrementally (points come in raster
        // order; an integer division per point would cost more than everything else here)
        let (mut row, mut row_start) = (0u32, 0usize);
        let (mut acc_p, mut acc_c, mut acc_n) = ([0f32; 3], [0u32; 3], 0u32);
        for (i, p) in xyz.iter().enumerate() {
            let mut col = usize::MAX;
            if let Some(src) = src {
                let s = src[i] as usize;
                if s < row_start {
                    // not raster order after all: fall back to a division
                    row = (s / width) as u32;
                    row_start = row as usize * width;
                }
                while s >= row_start + width {
                    row_start += width;
                    row += 1;
                }
                col = s - row_start;
            }
            let Some(key) = cell.key(p) else {
                continue;
            };
            let vid = if key == run_key {
                run_vid
            } else {
                if run_vid != NO_VOXEL {
                    flush(&mut self.sums[run_vid as usize], &acc_p, &acc_c, acc_n);
                }
                acc_p = [0.0; 3];
                acc_c = [0; 3];
                acc_n = 0;
                let mut found = NO_VOXEL;
                if col != usize::MAX {
                    let (k, v, r) = self.column[col];
                    if k == key && r.wrapping_add(1) == row {
                        found = v;
                    }
                }
                if found == NO_VOXEL {
                    found = self.lookup(key);
                }
                run_key = key;
                run_vid = found;
                found
            };
            if col != usize::MAX {
                self.column[col] = (key, vid, row);
            }
            self.point_voxel[i] = vid;
            // sum the run in registers; flushed into the voxel when the run ends
            add_point(&mut acc_p, &mut acc_c, p, &rgb[i]);
            acc_n += 1;
        }
        if run_vid != NO_VOXEL {
            flush(&mut self.sums[run_vid as usize], &acc_p, &acc_c, acc_n);
        }
        // empty the table again through the slots used
        for &h in &self.slots {
            self.table[h as usize].0 = EMPTY32;
        }
        self.keys.clear();
        self.slots.clear();
        for k in 0..self.sums.len() {
            let (s, c, m) = self.sums[k];
            self.push_voxel(s, c, m);
        }
        Ok(())
    }

    /// The voxel of cell `key`, created if new.
    #[inline]
    fn lookup(&mut self, key: u64) -> u32 {
        if (self.sums.len() + 1) * 2 > self.table.len() {
            self.grow();
        }
        let mask = self.table.len() - 1;
        let mut h = hash(key, self.table.len().trailing_zeros());
        let key32 = key as u32;
        loop {
            let (k, v) = self.table[h];
            if k == key32 {
                return v;
            }
            if k == EMPTY32 {
                let v = self.sums.len() as u32;
                self.table[h] = (key32, v);
                self.keys.push(key);
                self.slots.push(h as u32);
                self.sums.push(([0.0; 3], [0; 3], 0));
                return v;
            }
            h = (h + 1) & mask;
        }
    }

    fn grow(&mut self) {
        let cap = self.table.len() * 2;
        self.table = vec![(EMPTY32, 0); cap];
        let mask = cap - 1;
        for (v, &k) in self.keys.iter().enumerate() {
            let mut h = hash(k, cap.trailing_zeros());
            while self.table[h].0 != EMPTY32 {
                h = (h + 1) & mask;
            }
            self.table[h] = (k as u32, v as u32);
            self.slots[v] = h as u32;
        }
    }
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::voxel::testing::{same_voxel, BIG, BIG_MAX};

    #[test]
    fn the_hashed_grid_forms_the_same_voxels() {
        // an organized 40x30 "image" of a slanted surface plus a far point
        let (w, h) = (40u32, 30u32);
        let mut xyz = vec![];
        let mut src = vec![];
        for v in 0..h {
            for u in 0..w {
                if (u * 7 + v * 3) % 11 == 0 {
                    continue; // holes
                }
                let z = 0.8 + 0.001 * v as f32 + 0.0003 * u as f32;
                xyz.push([(u as f32 - 20.0) * 0.0019, (v as f32 - 15.0) * 0.0019, z]);
                src.push(v * w + u);
            }
        }
        let rgb: Vec<[u8; 3]> = (0..xyz.len()).map(|i| [(i % 256) as u8, 1, 2]).collect();
        let mut a = VoxelGrid::default();
        let mut b = VoxelGrid::default();
        a.run(&xyz, &rgb, 0.005, BIG, BIG_MAX).unwrap();
        for image in [Some((&src[..], w)), None] {
            b.run_hashed(&xyz, &rgb, image, 0.005, BIG, BIG_MAX)
                .unwrap();
            assert_eq!(a.len(), b.len());
            // same partition of the points: map b's voxel ids to a's
            let mut map = vec![u32::MAX; b.len()];
            for (i, (&va, &vb)) in a.point_voxel.iter().zip(&b.point_voxel).enumerate() {
                same_voxel(&a, va, &b, vb, &mut map, i);
            }
        }
        // the table is reusable and grows when needed
        let many: Vec<[f32; 3]> = (0..5000)
            .map(|i| [0.0, 0.0, 0.2 + i as f32 * 0.0002])
            .collect();
        let rgb = vec![[0u8; 3]; many.len()];
        let (lo, hi) = ([-0.01, -0.01, 0.1], [0.01, 0.01, 1.3]);
        b.run_hashed(&many, &rgb, None, 0.0001, lo, hi).unwrap();
        assert_eq!(b.len(), 5000);
        // a grid too large for 32-bit keys takes the sorting path, same voxels
        b.run_hashed(&many, &rgb, None, 0.0001, BIG, BIG_MAX)
            .unwrap_err();
        b.run_hashed(&many[..100], &rgb[..100], None, 0.0001, BIG, BIG_MAX)
            .unwrap();
        assert_eq!(b.len(), 100);
        b.run_hashed(&xyz, &vec![[0; 3]; xyz.len()], None, 0.005, BIG, BIG_MAX)
            .unwrap();
        assert_eq!(b.len(), a.len());
    }
}
