//! Stage 2: voxel-grid downsampling.
//!
//! Same semantics as PCL's `VoxelGrid`: a point falls in cell `floor(p / leaf)` (computed as
//! `floor(p * (1 / leaf))`) and each occupied cell becomes one point, the mean of its members
//! (colour averaged too). Output order is by cell index, z slowest and x fastest.
//!
//! Only cells that intersect the crop box can yield a centroid inside it (a centroid lies in
//! its cell), so points whose cell lies entirely outside the crop box are skipped here; the
//! crop stage then tests the centroids exactly. The result equals voxelising everything first.
//!
//! Cells are found by an LSD radix sort of `(cell key, point index)` packed into one `u64`, so
//! the cost is linear in the number of points and independent of the scene.

use crate::geometry::Rays;
use crate::pipeline::SegmentError;

/// Marks a point that belongs to no voxel (its cell lies outside the crop box).
pub const NO_VOXEL: u32 = u32::MAX;

#[derive(Debug, Default)]
pub struct VoxelGrid {
    /// Centroid of each voxel.
    pub centroids: Vec<[f32; 3]>,
    /// Mean colour of each voxel.
    pub colors: Vec<[u8; 3]>,
    /// Number of input points in each voxel.
    pub counts: Vec<u32>,
    /// After `run` / `run_hashed`: voxel of each input point (index into `centroids`), or
    /// [`NO_VOXEL`]. Empty after `run_fused`: see [`VoxelGrid::for_each_point_voxel`].
    pub point_voxel: Vec<u32>,
    keys: Vec<u64>,
    scratch: Vec<u64>,
    // hashed variant
    table: Vec<(u32, u32)>,
    sums: Vec<([f32; 3], [u32; 3], u32)>,
    column: Vec<(u64, u32, u32)>,
    slots: Vec<u32>,
    // fused variant: voxel of every cell of the crop box (dense, EMPTY32 = none), and per
    // voxel its cell and its running sums
    dense: Vec<u32>,
    /// Voxel sums; all zero outside `run_fused` (entries are reset as they are read), so
    /// that a new voxel needs no initialisation.
    acc: Vec<Acc>,
    vox_cell: Vec<u32>,
    /// Voxels (and cells in `vox_cell`) of the last fused frame.
    nvox: usize,
    chunk: Option<Box<Chunk>>,
    /// Fused pass: cell key of every input point (EMPTY32 = none); with `dense`, which is
    /// kept until the next frame, it gives each input point's voxel.
    pix_key: Vec<u32>,
    /// The last frame went through the fused pass (`pix_key` and `dense` describe it).
    fused: bool,
}

/// Points per chunk of the fused pass: coordinates and cell keys of one chunk stay in L1.
const CH: usize = 256;

/// One chunk of input points in structure-of-arrays form with their cell keys (EMPTY32: the
/// point is invalid or its cell misses the crop box).
#[derive(Debug)]
struct Chunk {
    x: [f32; CH],
    y: [f32; CH],
    z: [f32; CH],
    key: [u32; CH],
}

impl Default for Chunk {
    fn default() -> Self {
        Chunk {
            x: [0.0; CH],
            y: [0.0; CH],
            z: [0.0; CH],
            key: [EMPTY32; CH],
        }
    }
}

fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    {
        std::arch::is_x86_feature_detected!("avx2")
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        false
    }
}

/// The dense-table key of the cell of `(x, y, z)`, or EMPTY32 when that cell misses the crop
/// box (NaN included). Written to vectorise: clamped into the box first, so the float to int
/// conversions need no saturation fix-ups; floor without libm (`f32::floor` is a call on
/// baseline x86-64); cell indices and key are integers below 2^24, exact in f32.
#[inline(always)]
fn key_of(g: &Geom, x: f32, y: f32, z: f32) -> u32 {
    let v = [x * g.inv, y * g.inv, z * g.inv];
    // floor(v) in [lo, lo + n)  <=>  v in [lo, lo + n) for integer bounds; NaN fails
    let inside = (v[0] >= g.lo_f[0])
        & (v[0] < g.hi_f[0])
        & (v[1] >= g.lo_f[1])
        & (v[1] < g.hi_f[1])
        & (v[2] >= g.lo_f[2])
        & (v[2] < g.hi_f[2]);
    let mut f = [0f32; 3];
    for a in 0..3 {
        // max/min return the non-NaN operand: c is finite, |c| <= 2^24
        let c = v[a].max(g.lo_f[a]).min(g.hi_f[a]);
        // SAFETY: c is finite and within i32
        let t = unsafe { c.to_int_unchecked::<i32>() } as f32;
        f[a] = t - ((t > c) as i32 as f32) - g.lo_f[a];
    }
    let k = f[2] * g.nxy_f + f[1] * g.nx_f + f[0];
    // SAFETY: k is a finite integer in [0, 2^25)
    let k = unsafe { k.to_int_unchecked::<i32>() } as u32;
    if inside {
        k
    } else {
        EMPTY32
    }
}

#[inline(always)]
fn keys_cloud_generic(g: &Geom, pts: &[[f32; 3]], c: &mut Chunk) -> u32 {
    let n = pts.len().min(CH);
    let mut valid = 0u32;
    // indexed on purpose: j < n <= CH is then known and the loop vectorises (an iterator
    // form kept the bounds checks and ran at half the speed)
    #[allow(clippy::needless_range_loop)]
    for j in 0..n {
        let p = pts[j];
        c.x[j] = p[0];
        c.y[j] = p[1];
        c.z[j] = p[2];
        c.key[j] = key_of(g, p[0], p[1], p[2]);
        valid += (p[0].is_finite() & p[1].is_finite() & p[2].is_finite()) as u32;
    }
    valid
}

#[inline(always)]
fn keys_depth_generic(g: &Geom, d: &[u16], tx: &[f32], ty: f32, c: &mut Chunk) -> u32 {
    let n = d.len().min(tx.len()).min(CH);
    let mut valid = 0u32;
    for j in 0..n {
        let z = d[j] as f32 * 0.001;
        let (x, y) = (z * tx[j], z * ty);
        c.x[j] = x;
        c.y[j] = y;
        c.z[j] = z;
        c.key[j] = if d[j] == 0 {
            EMPTY32
        } else {
            key_of(g, x, y, z)
        };
        valid += (d[j] != 0) as u32;
    }
    valid
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn keys_cloud_avx2(g: &Geom, pts: &[[f32; 3]], c: &mut Chunk) -> u32 {
    keys_cloud_generic(g, pts, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn keys_depth_avx2(g: &Geom, d: &[u16], tx: &[f32], ty: f32, c: &mut Chunk) -> u32 {
    keys_depth_generic(g, d, tx, ty, c)
}

/// Keys of a chunk of cloud points (AVX2 when the CPU has it: same arithmetic, same result);
/// returns how many are valid (all coordinates finite).
fn keys_cloud(avx2: bool, g: &Geom, pts: &[[f32; 3]], c: &mut Chunk) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the CPU supports AVX2 (checked at run time)
        return unsafe { keys_cloud_avx2(g, pts, c) };
    }
    let _ = avx2;
    keys_cloud_generic(g, pts, c)
}

/// Back-projection and keys of a chunk of one depth row; returns how many are valid (d > 0).
fn keys_depth(avx2: bool, g: &Geom, d: &[u16], tx: &[f32], ty: f32, c: &mut Chunk) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the CPU supports AVX2 (checked at run time)
        return unsafe { keys_depth_avx2(g, d, tx, ty, c) };
    }
    let _ = avx2;
    keys_depth_generic(g, d, tx, ty, c)
}

/// Most cells of the crop box the fused pass tables densely, 4 bytes each (the defaults need
/// 161 x 191 x 241 = 7.4 M cells, 30 MB, touched only where there are points).
const FUSED_CELLS: u64 = 1 << 24;

/// Input of [`VoxelGrid::run_fused`].
#[derive(Debug, Clone, Copy)]
pub enum Source<'a> {
    /// Points in metres (valid = all coordinates finite), colours empty or one per point.
    Cloud {
        points: &'a [[f32; 3]],
        colors: &'a [[u8; 3]],
    },
    /// Depth in mm (0 = none), rows `width` long, optional RGB888 of the same size, and the
    /// image's back-projection.
    Depth {
        depth: &'a [u16],
        color: Option<&'a [u8]>,
        width: usize,
        rays: &'a Rays,
    },
}

impl Source<'_> {
    fn len(&self) -> usize {
        match self {
            Source::Cloud { points, .. } => points.len(),
            Source::Depth { depth, .. } => depth.len(),
        }
    }
}

/// Running sums of one voxel: x, y, z (4th lane unused), r, g, b, count.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(32))]
struct Acc {
    p: [f32; 4],
    c: [u32; 4],
}

#[derive(Clone, Copy)]
struct Geom {
    inv: f32,
    lo_f: [f32; 3],
    hi_f: [f32; 3],
    nx_f: f32,
    nxy_f: f32,
}

struct Fused<'a> {
    dense: &'a mut [u32],
    acc: &'a mut Vec<Acc>,
    cell: &'a mut Vec<u32>,
    nv: usize,
}

impl Fused<'_> {
    /// Add the `n` points of a chunk that starts at input index `base`; `color(i)` is the
    /// colour of input point `i`.
    #[inline(always)]
    fn add_chunk(&mut self, c: &Chunk, n: usize, base: usize, color: impl Fn(usize) -> [u8; 3]) {
        if self.acc.len() < self.nv + CH {
            let len = self.nv + CH + 4096;
            self.acc.resize(len, Acc::default());
            self.cell.resize(len, 0);
        }
        for j in 0..n.min(CH) {
            let k = c.key[j];
            if k == EMPTY32 {
                continue;
            }
            let k = k as usize;
            // a new voxel without a branch (which one is new is irregular: every ~5th point,
            // mispredicted): its sums are already zero, its cell is recorded at slot nv
            // either way and nv only advances when it is new
            let d = self.dense[k];
            let new = d == EMPTY32;
            let vid = if new { self.nv as u32 } else { d };
            self.dense[k] = vid;
            self.cell[self.nv] = k as u32;
            self.nv += new as usize;
            let i = base + j;
            let col = color(i);
            let a = &mut self.acc[vid as usize];
            a.p[0] += c.x[j];
            a.p[1] += c.y[j];
            a.p[2] += c.z[j];
            a.c[0] += col[0] as u32;
            a.c[1] += col[1] as u32;
            a.c[2] += col[2] as u32;
            a.c[3] += 1;
        }
    }
}

const EMPTY: u64 = u64::MAX;
const EMPTY32: u32 = u32::MAX;

/// `floor(x)` as an integer (saturating; NaN gives 0) without a libm call: `f32::floor` is a
/// function call on baseline x86-64, which made it the most expensive part of this stage.
#[inline(always)]
pub(crate) fn floor_i64(x: f32) -> i64 {
    let t = x as i64;
    // saturating: below i64::MIN the cast gives MIN and the correction would overflow
    t.saturating_sub(((t as f32) > x) as i64)
}

#[inline(always)]
fn flush(e: &mut ([f32; 3], [u32; 3], u32), p: &[f32; 3], c: &[u32; 3], n: u32) {
    for a in 0..3 {
        e.0[a] += p[a];
        e.1[a] += c[a];
    }
    e.2 += n;
}

/// `(c + m / 2) / m` (rounded mean colour) by a multiplication with `inv = 1 / m` instead of
/// an integer division (three per voxel were a tenth of the fused pass). Exact for
/// `c <= 255 m` and `m < 2^24`: a non-integer quotient is at least 1/m > 2^-24 away from
/// the next integer, the product's error is below 2^-44 and the bias 2^-30 sits between.
#[inline(always)]
fn div_round(c: u32, m: u32, inv: f64) -> u32 {
    let a = (c + m / 2) as f64;
    (a * inv + 1.0 / (1u64 << 30) as f64) as u32
}

/// Fibonacci hashing: the top `bits` bits of `k * 2^64 / φ`.
#[inline(always)]
fn hash(k: u64, bits: u32) -> usize {
    (k.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - bits)) as usize
}

/// The integer cell range `[lo, hi]` per axis covering `[min, max]`.
pub(crate) fn cell_range(
    min: [f32; 3],
    max: [f32; 3],
    inv: f32,
) -> Result<([i64; 3], [u64; 3]), SegmentError> {
    let mut lo = [0i64; 3];
    let mut n = [0u64; 3];
    for a in 0..3 {
        let l = (min[a] * inv).floor();
        let h = (max[a] * inv).floor();
        if !(l.is_finite() && h.is_finite()) || l.abs() > 1e15 || h.abs() > 1e15 || h < l {
            return Err(SegmentError::GridTooFine(format!(
                "axis {a}: [{}, {}] m in cells of {} m",
                min[a],
                max[a],
                1.0 / inv
            )));
        }
        lo[a] = l as i64;
        n[a] = (h as i64 - l as i64 + 1) as u64;
    }
    Ok((lo, n))
}

impl VoxelGrid {
    /// Every pass's start: forget the previous frame's voxels, check the leaf and compute the
    /// crop box's cell range. Returns (1 / leaf, lowest cell, cells per axis).
    fn begin_frame(
        &mut self,
        leaf: f32,
        crop_min: [f32; 3],
        crop_max: [f32; 3],
    ) -> Result<(f32, [i64; 3], [u64; 3]), SegmentError> {
        self.fused = false;
        self.centroids.clear();
        self.colors.clear();
        self.counts.clear();
        self.point_voxel.clear();
        if !(leaf.is_finite() && leaf > 0.0) {
            return Err(SegmentError::Config(format!(
                "voxel leaf must be positive, got {leaf}"
            )));
        }
        let inv = 1.0 / leaf;
        let (lo, n) = cell_range(crop_min, crop_max, inv)?;
        Ok((inv, lo, n))
    }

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
        let cells = (n[0] as u128)
            .checked_mul(n[1] as u128)
            .and_then(|c| c.checked_mul(n[2] as u128))
            .ok_or_else(|| {
                SegmentError::GridTooFine(format!("{n:?} cells of {leaf} m per axis"))
            })?;
        let key_bits = 128 - (cells.max(1) - 1).leading_zeros().min(128);
        let idx_bits = 64 - ((xyz.len().max(1) - 1) as u64).leading_zeros();
        if key_bits as u64 + idx_bits as u64 > 64 {
            return Err(SegmentError::GridTooFine(format!(
                "{cells} cells of {leaf} m in the crop box with {} points do not fit 64-bit keys",
                xyz.len()
            )));
        }
        let (nx, nxy) = (n[0], n[0] * n[1]);
        self.point_voxel.resize(xyz.len(), NO_VOXEL);
        self.keys.reserve(xyz.len());
        for (i, p) in xyz.iter().enumerate() {
            // saturating float -> int casts: far-away points land outside the range
            let cx = floor_i64(p[0] * inv).saturating_sub(lo[0]);
            let cy = floor_i64(p[1] * inv).saturating_sub(lo[1]);
            let cz = floor_i64(p[2] * inv).saturating_sub(lo[2]);
            if cx < 0
                || cy < 0
                || cz < 0
                || cx as u64 >= n[0]
                || cy as u64 >= n[1]
                || cz as u64 >= n[2]
            {
                continue;
            }
            let key = cz as u64 * nxy + cy as u64 * nx + cx as u64;
            self.keys.push((key << idx_bits) | i as u64);
        }
        radix_sort(&mut self.keys, &mut self.scratch, idx_bits, key_bits);

        let mask = (1u64 << idx_bits) - 1;
        let mut j = 0;
        let keys = &self.keys;
        while j < keys.len() {
            let k = keys[j] >> idx_bits;
            let mut s = [0f32; 3];
            let mut c = [0u32; 3];
            let start = j;
            let vid = self.centroids.len() as u32;
            while j < keys.len() && keys[j] >> idx_bits == k {
                let i = (keys[j] & mask) as usize;
                let p = xyz[i];
                s[0] += p[0];
                s[1] += p[1];
                s[2] += p[2];
                let col = rgb[i];
                c[0] += col[0] as u32;
                c[1] += col[1] as u32;
                c[2] += col[2] as u32;
                self.point_voxel[i] = vid;
                j += 1;
            }
            let m = (j - start) as u32;
            let inv_m = 1.0 / m as f32;
            self.centroids
                .push([s[0] * inv_m, s[1] * inv_m, s[2] * inv_m]);
            self.colors.push([
                ((c[0] + m / 2) / m) as u8,
                ((c[1] + m / 2) / m) as u8,
                ((c[2] + m / 2) / m) as u8,
            ]);
            self.counts.push(m);
        }
        Ok(())
    }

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
        let cells = (n[0] as u128)
            .checked_mul(n[1] as u128)
            .and_then(|c| c.checked_mul(n[2] as u128))
            .ok_or_else(|| {
                SegmentError::GridTooFine(format!("{n:?} cells of {leaf} m per axis"))
            })?;
        if cells >= EMPTY32 as u128 {
            // keys do not fit the compact table: the sorting variant handles any grid
            return self.run(xyz, rgb, leaf, crop_min, crop_max);
        }
        let (nx, nxy) = (n[0], n[0] * n[1]);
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
            let cx = floor_i64(p[0] * inv).saturating_sub(lo[0]);
            let cy = floor_i64(p[1] * inv).saturating_sub(lo[1]);
            let cz = floor_i64(p[2] * inv).saturating_sub(lo[2]);
            if cx < 0
                || cy < 0
                || cz < 0
                || cx as u64 >= n[0]
                || cy as u64 >= n[1]
                || cz as u64 >= n[2]
            {
                continue;
            }
            let key = cz as u64 * nxy + cy as u64 * nx + cx as u64;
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
            acc_p[0] += p[0];
            acc_p[1] += p[1];
            acc_p[2] += p[2];
            let c = rgb[i];
            acc_c[0] += c[0] as u32;
            acc_c[1] += c[1] as u32;
            acc_c[2] += c[2] as u32;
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
        for (s, c, m) in &self.sums {
            let inv_m = 1.0 / *m as f32;
            self.centroids
                .push([s[0] * inv_m, s[1] * inv_m, s[2] * inv_m]);
            self.colors.push([
                ((c[0] + m / 2) / m) as u8,
                ((c[1] + m / 2) / m) as u8,
                ((c[2] + m / 2) / m) as u8,
            ]);
            self.counts.push(*m);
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

    /// The fused pass: voxelise straight from the input (a depth image or a cloud), one read
    /// of each pixel, no per-point copy. Same voxels as [`VoxelGrid::run`], numbered in order
    /// of first appearance like [`VoxelGrid::run_hashed`]. Each input point's voxel is kept as
    /// its cell key plus the cell table (no per-point voxel store in the hot loop): read it
    /// with [`VoxelGrid::for_each_point_voxel`] (indexed by *input* point, i.e. pixel;
    /// invalid points and points whose cell misses the crop box are in no voxel).
    ///
    /// Each cell's voxel is found in a dense table over the cells of the crop box, x fastest:
    /// neighbouring pixels look at neighbouring entries, so the lookups stay in cache (a hash
    /// table scatters them: every new voxel was a cache miss). Returns the number of valid
    /// input points, or `None` (nothing done) when the crop box has more than 2^24 cells or
    /// cell indices beyond 2^24: the caller then takes the general path.
    pub fn run_fused(
        &mut self,
        src: Source<'_>,
        leaf: f32,
        crop_min: [f32; 3],
        crop_max: [f32; 3],
    ) -> Result<Option<u32>, SegmentError> {
        // empty the dense table of the previous frame's cells
        for &c in &self.vox_cell[..self.nvox] {
            self.dense[c as usize] = EMPTY32;
        }
        self.nvox = 0;
        let (inv, lo, n) = self.begin_frame(leaf, crop_min, crop_max)?;
        const LIM: i64 = 1 << 24;
        if (0..3).any(|a| lo[a] <= -LIM || lo[a] + n[a] as i64 >= LIM)
            || n[0] as u128 * n[1] as u128 * n[2] as u128 > FUSED_CELLS as u128
        {
            return Ok(None);
        }
        let cells = (n[0] * n[1] * n[2]) as usize;
        if self.dense.len() < cells {
            self.dense = vec![EMPTY32; cells];
        }
        let g = Geom {
            inv,
            lo_f: [lo[0] as f32, lo[1] as f32, lo[2] as f32],
            hi_f: [
                (lo[0] + n[0] as i64) as f32,
                (lo[1] + n[1] as i64) as f32,
                (lo[2] + n[2] as i64) as f32,
            ],
            nx_f: n[0] as f32,
            nxy_f: (n[0] * n[1]) as f32,
        };
        let npts = src.len();
        // fully overwritten below: resizing writes only when it grows
        self.pix_key.resize(npts, EMPTY32);
        let mut f = Fused {
            dense: &mut self.dense[..cells],
            acc: &mut self.acc,
            cell: &mut self.vox_cell,
            nv: 0,
        };
        let pix_key = &mut self.pix_key[..];
        let ch = self.chunk.get_or_insert_with(Default::default);
        let avx2 = has_avx2();
        let mut valid = 0u32;
        match src {
            Source::Cloud { points, colors } => {
                let colors = (colors.len() == points.len()).then_some(colors);
                for (k, pts) in points.chunks(CH).enumerate() {
                    valid += keys_cloud(avx2, &g, pts, ch);
                    let base = k * CH;
                    pix_key[base..base + pts.len()].copy_from_slice(&ch.key[..pts.len()]);
                    match colors {
                        Some(c) => f.add_chunk(ch, pts.len(), base, |i| c[i]),
                        None => f.add_chunk(ch, pts.len(), base, |_| [0; 3]),
                    }
                }
            }
            Source::Depth {
                depth,
                color,
                width,
                rays,
            } => {
                for (v, row) in depth.chunks_exact(width).enumerate() {
                    let ty = rays.y[v];
                    for (k, (d, tx)) in row.chunks(CH).zip(rays.x[..width].chunks(CH)).enumerate() {
                        valid += keys_depth(avx2, &g, d, tx, ty, ch);
                        let base = v * width + k * CH;
                        pix_key[base..base + d.len()].copy_from_slice(&ch.key[..d.len()]);
                        match color {
                            Some(c) => f.add_chunk(ch, d.len(), base, |i| {
                                [c[3 * i], c[3 * i + 1], c[3 * i + 2]]
                            }),
                            None => f.add_chunk(ch, d.len(), base, |_| [0; 3]),
                        }
                    }
                }
            }
        }
        self.nvox = f.nv;
        self.fused = true;
        self.centroids.reserve(self.nvox);
        for a in &mut self.acc[..self.nvox] {
            let a = std::mem::take(a);
            let m = a.c[3];
            let inv_m = 1.0 / m as f32;
            self.centroids
                .push([a.p[0] * inv_m, a.p[1] * inv_m, a.p[2] * inv_m]);
            let inv = 1.0 / m as f64;
            self.colors.push([
                div_round(a.c[0], m, inv) as u8,
                div_round(a.c[1], m, inv) as u8,
                div_round(a.c[2], m, inv) as u8,
            ]);
            self.counts.push(m);
        }
        Ok(Some(valid))
    }

    /// After [`VoxelGrid::run_fused`]: `f(input index, voxel)` for every input point in a
    /// voxel (after the other variants: for every valid point by its index in their input,
    /// from [`VoxelGrid::point_voxel`]).
    pub fn for_each_point_voxel(&self, mut f: impl FnMut(usize, u32)) {
        if self.fused {
            for (i, &k) in self.pix_key.iter().enumerate() {
                if k != EMPTY32 {
                    f(i, self.dense[k as usize]);
                }
            }
        } else {
            for (i, &v) in self.point_voxel.iter().enumerate() {
                if v != NO_VOXEL {
                    f(i, v);
                }
            }
        }
    }

    /// The voxel (or [`NO_VOXEL`]) of each input point of the last frame, as
    /// [`VoxelGrid::for_each_point_voxel`] sees them; `n` inputs.
    pub fn input_voxels(&self, n: usize) -> Vec<u32> {
        let mut out = vec![NO_VOXEL; n];
        self.for_each_point_voxel(|i, v| out[i] = v);
        out
    }

    pub fn len(&self) -> usize {
        self.centroids.len()
    }

    pub fn is_empty(&self) -> bool {
        self.centroids.is_empty()
    }
}

/// LSD radix sort of `v` by bits `[shift, shift + bits)`; lower bits ride along.
pub(crate) fn radix_sort(v: &mut Vec<u64>, scratch: &mut Vec<u64>, shift: u32, bits: u32) {
    if v.len() < 2 || bits == 0 {
        return;
    }
    if v.len() < 256 {
        v.sort_unstable_by_key(|x| x >> shift);
        return;
    }
    let passes = bits.div_ceil(12);
    let digit = bits.div_ceil(passes);
    let buckets = 1usize << digit;
    let dmask = (buckets - 1) as u64;
    scratch.clear();
    scratch.resize(v.len(), 0);
    let mut count = vec![0usize; buckets];
    for p in 0..passes {
        let sh = shift + p * digit;
        count.iter_mut().for_each(|c| *c = 0);
        for &x in v.iter() {
            count[((x >> sh) & dmask) as usize] += 1;
        }
        if count.contains(&v.len()) {
            continue; // every element has the same digit: nothing to do
        }
        let mut sum = 0;
        for c in count.iter_mut() {
            let t = *c;
            *c = sum;
            sum += t;
        }
        for &x in v.iter() {
            let d = ((x >> sh) & dmask) as usize;
            scratch[count[d]] = x;
            count[d] += 1;
        }
        std::mem::swap(v, scratch);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const BIG: [f32; 3] = [-10.0, -10.0, -10.0];
    const BIG_MAX: [f32; 3] = [10.0, 10.0, 10.0];

    #[test]
    fn floor_without_libm_matches_floor() {
        for x in [
            0.0f32, -0.0, 0.5, -0.5, 1.0, -1.0, 2.9999, -2.0001, 123456.7, -80.00001, 1e-30,
        ] {
            assert_eq!(floor_i64(x), x.floor() as i64, "{x}");
        }
        assert_eq!(floor_i64(f32::NAN), 0);
        assert_eq!(floor_i64(1e30), i64::MAX);
        assert_eq!(floor_i64(-1e30), i64::MIN);
    }

    #[test]
    fn radix_sort_matches_std_sort() {
        let mut v: Vec<u64> = (0..5000u64)
            .map(|i| ((i * 7919 % 3001) << 13) | i)
            .collect();
        let mut want = v.clone();
        want.sort_by_key(|x| x >> 13);
        let mut s = Vec::new();
        radix_sort(&mut v, &mut s, 13, 12);
        assert_eq!(
            v.iter().map(|x| x >> 13).collect::<Vec<_>>(),
            want.iter().map(|x| x >> 13).collect::<Vec<_>>()
        );
        // stable: ties keep the original (index) order
        for w in v.windows(2) {
            if w[0] >> 13 == w[1] >> 13 {
                assert!(w[0] < w[1]);
            }
        }
    }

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
                let m = &mut map[vb as usize];
                if *m == u32::MAX {
                    *m = va;
                }
                assert_eq!(*m, va, "point {i}");
                assert_eq!(a.counts[va as usize], b.counts[vb as usize]);
                assert_eq!(a.colors[va as usize], b.colors[vb as usize]);
                for k in 0..3 {
                    let d = a.centroids[va as usize][k] - b.centroids[vb as usize][k];
                    assert!(d.abs() < 1e-6);
                }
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

    /// `b` (input-indexed, from the fused pass over `n` inputs of which `src` are the valid
    /// ones, in order) forms the same voxels as `a` (from `run` on the valid points).
    fn same_voxels(a: &VoxelGrid, b: &VoxelGrid, src: &[u32], n: usize) {
        assert_eq!(a.len(), b.len());
        let bv = b.input_voxels(n);
        let mut map = vec![u32::MAX; b.len()];
        let mut valid = vec![false; n];
        for (j, &i) in src.iter().enumerate() {
            valid[i as usize] = true;
            let (va, vb) = (a.point_voxel[j], bv[i as usize]);
            assert_eq!(va == NO_VOXEL, vb == NO_VOXEL, "point {i}");
            if va == NO_VOXEL {
                continue;
            }
            let m = &mut map[vb as usize];
            if *m == u32::MAX {
                *m = va;
            }
            assert_eq!(*m, va, "point {i}");
            assert_eq!(a.counts[va as usize], b.counts[vb as usize]);
            assert_eq!(a.colors[va as usize], b.colors[vb as usize]);
            for k in 0..3 {
                let d = a.centroids[va as usize][k] - b.centroids[vb as usize][k];
                assert!(d.abs() < 1e-6);
            }
        }
        for (i, &v) in bv.iter().enumerate() {
            assert!(valid[i] || v == NO_VOXEL, "invalid input {i} in a voxel");
        }
    }

    #[test]
    fn the_fused_pass_forms_the_same_voxels_from_clouds_and_depth() {
        use xtiond_client::frame::Intrinsics;
        // a slanted surface seen by a 64x48 camera, holes, a far wall outside the crop box
        let (w, h) = (64u32, 48u32);
        let k = Intrinsics::nominal(w, h);
        let mut depth = vec![0u16; (w * h) as usize];
        for v in 0..h {
            for u in 0..w {
                if (u * 7 + v * 3) % 11 != 0 {
                    depth[(v * w + u) as usize] = if u < 5 {
                        2500
                    } else {
                        700 + 3 * v as u16 + u as u16
                    };
                }
            }
        }
        let color: Vec<u8> = (0..w * h * 3).map(|i| (i * 37 % 251) as u8).collect();
        let (lo, hi) = ([-0.4, -0.6, 0.2], [0.4, 0.35, 1.4]);
        let mut pts = crate::pipeline::points::Points::default();
        pts.from_depth(&depth, Some(&color), w, h, &k).unwrap();
        let mut a = VoxelGrid::default();
        a.run(&pts.xyz, &pts.rgb, 0.005, lo, hi).unwrap();
        assert!(a.point_voxel.contains(&NO_VOXEL));
        let mut b = VoxelGrid::default();
        for _ in 0..2 {
            // twice: the dense table is emptied after each frame
            let src = Source::Depth {
                depth: &depth,
                color: Some(&color),
                width: w as usize,
                rays: pts.rays(),
            };
            let valid = b.run_fused(src, 0.005, lo, hi).unwrap().unwrap();
            assert_eq!(valid as usize, pts.len());
            same_voxels(&a, &b, &pts.src, depth.len());
        }
        // the same points as a cloud with NaN holes (one with only z NaN, like mOSD)
        let mut cloud = vec![[f32::NAN; 3]; depth.len()];
        let mut rgb = vec![[0u8; 3]; depth.len()];
        for (j, &i) in pts.src.iter().enumerate() {
            cloud[i as usize] = pts.xyz[j];
            rgb[i as usize] = pts.rgb[j];
        }
        cloud[0] = [0.0, 0.0, f32::NAN]; // a hole pixel
        let src = Source::Cloud {
            points: &cloud,
            colors: &rgb,
        };
        let valid = b.run_fused(src, 0.005, lo, hi).unwrap().unwrap();
        assert_eq!(valid as usize, pts.len());
        same_voxels(&a, &b, &pts.src, depth.len());
        // no colours: black voxels
        let src = Source::Cloud {
            points: &cloud,
            colors: &[],
        };
        b.run_fused(src, 0.005, lo, hi).unwrap().unwrap();
        assert!(b.colors.iter().all(|&c| c == [0, 0, 0]));
        // too many cells for the dense table: declined, the caller takes the general path
        let src = Source::Cloud {
            points: &cloud,
            colors: &[],
        };
        assert!(b.run_fused(src, 0.0005, lo, hi).unwrap().is_none());
        assert!(b.run_fused(src, -1.0, lo, hi).is_err());
    }

    #[test]
    fn chunk_keys_match_the_scalar_cell_rule_with_and_without_avx2() {
        let (lo, hi) = ([-0.4f32, -0.6, 0.2], [0.4f32, 0.35, 1.4]);
        let inv = 1.0 / 0.005f32;
        let (l, n) = cell_range(lo, hi, inv).unwrap();
        let g = Geom {
            inv,
            lo_f: [l[0] as f32, l[1] as f32, l[2] as f32],
            hi_f: [0, 1, 2].map(|a| (l[a] + n[a] as i64) as f32),
            nx_f: n[0] as f32,
            nxy_f: (n[0] * n[1]) as f32,
        };
        // points on and around cell borders and the box, plus NaN / inf / huge
        let mut pts = vec![];
        for i in 0..CH {
            let t = i as f32;
            pts.push([-0.41 + t * 0.0033, 0.36 - t * 0.0039, 0.195 + t * 0.0049]);
        }
        pts[3] = [f32::NAN, 0.0, 1.0];
        pts[4] = [0.0, 0.0, f32::NAN];
        pts[5] = [f32::INFINITY, 0.0, 1.0];
        pts[6] = [1e30, -1e30, 1.0];
        pts[7] = [0.4, 0.35, 1.4];
        pts[8] = [-0.4, -0.6, 0.2];
        pts[9] = [0.015, -0.005, 1.0]; // exactly on cell borders
        let mut a = Chunk::default();
        let mut b = Chunk::default();
        let va = keys_cloud(false, &g, &pts, &mut a);
        let vb = keys_cloud(has_avx2(), &g, &pts, &mut b);
        assert_eq!(va, vb);
        assert_eq!(va as usize, CH - 3); // 1e30 is finite, only outside
        assert_eq!(a.key, b.key);
        for (j, p) in pts.iter().enumerate() {
            let c: Vec<i64> = (0..3)
                .map(|k| floor_i64(p[k] * inv).saturating_sub(l[k]))
                .collect();
            let finite = p.iter().all(|x| x.is_finite());
            let want = if finite && (0..3).all(|k| c[k] >= 0 && (c[k] as u64) < n[k]) {
                (c[2] as u64 * n[0] * n[1] + c[1] as u64 * n[0] + c[0] as u64) as u32
            } else {
                EMPTY32
            };
            assert_eq!(a.key[j], want, "point {j}: {p:?}");
        }
        assert!(a.key.iter().filter(|&&k| k != EMPTY32).count() > CH / 2);
        // depth rows: the same in both paths too
        let d: Vec<u16> = (0..CH as u16)
            .map(|i| if i % 9 == 0 { 0 } else { 150 + i * 6 })
            .collect();
        let tx: Vec<f32> = (0..CH).map(|u| (u as f32 - 120.0) / 525.0).collect();
        let va = keys_depth(false, &g, &d, &tx, -0.2, &mut a);
        let vb = keys_depth(has_avx2(), &g, &d, &tx, -0.2, &mut b);
        assert_eq!((va, a.key), (vb, b.key));
        assert_eq!(va as usize, d.iter().filter(|&&x| x > 0).count());
    }

    #[test]
    fn rounded_colour_means_without_division_are_exact() {
        let mut ms: Vec<u32> = (1..3000).collect();
        ms.extend([65535, 65536, 1 << 20, (1 << 24) - 1]);
        for m in ms {
            let inv = 1.0 / m as f64;
            let mut cs: Vec<u32> = (0..600u64)
                .map(|i| i * m as u64 / 2)
                .filter(|&c| c <= 255 * m as u64)
                .map(|c| c as u32)
                .collect();
            cs.extend([
                255 * m,
                255 * m - 1,
                m - 1,
                m,
                m + 1,
                128 * m - m / 2,
                7 * m + m / 2,
            ]);
            for c in cs.into_iter().filter(|&c| c <= 255 * m) {
                assert_eq!(div_round(c, m, inv), (c + m / 2) / m, "c {c} m {m}");
            }
        }
    }

    #[test]
    fn cells_outside_the_crop_box_are_skipped() {
        let xyz = [[0.0, 0.0, 1.0], [0.0, 0.0, 3.0], [1e30, 0.0, 1.0]];
        let rgb = [[0; 3]; 3];
        let mut g = VoxelGrid::default();
        g.run(&xyz, &rgb, 0.005, [-1.0, -1.0, 0.2], [1.0, 1.0, 1.4])
            .unwrap();
        assert_eq!(g.len(), 1);
        assert_eq!(g.point_voxel, vec![0, NO_VOXEL, NO_VOXEL]);
    }

    #[test]
    fn absurd_leaf_sizes_are_errors_not_panics() {
        let xyz = [[0.0, 0.0, 1.0]];
        let rgb = [[0; 3]];
        let mut g = VoxelGrid::default();
        assert!(g.run(&xyz, &rgb, -0.01, BIG, BIG_MAX).is_err());
        assert!(g.run(&xyz, &rgb, 0.0, BIG, BIG_MAX).is_err());
        assert!(g.run(&xyz, &rgb, 1e-12, BIG, BIG_MAX).is_err());
        assert!(g.run(&xyz, &rgb, f32::NAN, BIG, BIG_MAX).is_err());
        g.run(&[], &[], 0.005, BIG, BIG_MAX).unwrap();
        assert!(g.is_empty());
    }
}
