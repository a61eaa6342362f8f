//! The fused voxel pass: straight from the depth image's points (as its
//! [`crate::pipeline::FrameView`] back-projected them) or the cloud, in chunks of [`CH`] points
//! whose cell keys are computed branch-free (vectorised; an AVX2 build of the same code when the
//! CPU has it), then summed into a dense table of the crop box's cells.

use super::{VoxelGrid, EMPTY32};
use crate::pipeline::SegmentError;

/// Points per chunk of the fused pass: coordinates and cell keys of one chunk stay in L1.
const CH: usize = 256;

/// One chunk of input points in structure-of-arrays form with their cell keys (EMPTY32: the
/// point is invalid or its cell misses the crop box).
#[derive(Debug)]
pub(super) struct Chunk {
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
fn keys_columns_generic(g: &Geom, p: [&[f32]; 3], c: &mut Chunk) -> u32 {
    let n = p[0].len().min(p[1].len()).min(p[2].len()).min(CH);
    let (xs, ys, zs) = (&p[0][..n], &p[1][..n], &p[2][..n]);
    let mut valid = 0u32;
    for j in 0..n {
        let (x, y, z) = (xs[j], ys[j], zs[j]);
        c.x[j] = x;
        c.y[j] = y;
        c.z[j] = z;
        c.key[j] = key_of(g, x, y, z);
        valid += (x.is_finite() & y.is_finite() & z.is_finite()) as u32;
    }
    valid
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn keys_columns_avx2(g: &Geom, p: [&[f32]; 3], c: &mut Chunk) -> u32 {
    keys_columns_generic(g, p, c)
}

/// Keys of a chunk of points given as coordinate columns (AVX2 when the CPU has it); returns
/// how many are valid (all coordinates finite).
fn keys_columns(avx2: bool, g: &Geom, p: [&[f32]; 3], c: &mut Chunk) -> u32 {
    #[cfg(target_arch = "x86_64")]
    if avx2 {
        // SAFETY: the CPU supports AVX2 (checked at run time)
        return unsafe { keys_columns_avx2(g, p, c) };
    }
    let _ = avx2;
    keys_columns_generic(g, p, c)
}

#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
fn keys_cloud_avx2(g: &Geom, pts: &[[f32; 3]], c: &mut Chunk) -> u32 {
    keys_cloud_generic(g, pts, c)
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
    /// A depth image's points as its [`crate::pipeline::FrameView`] back-projected them
    /// (coordinate columns, NaN without depth), optional RGB888 of the same size.
    Image {
        x: &'a [f32],
        y: &'a [f32],
        z: &'a [f32],
        color: Option<&'a [u8]>,
    },
}

impl Source<'_> {
    fn len(&self) -> usize {
        match self {
            Source::Cloud { points, .. } => points.len(),
            Source::Image { z, .. } => z.len(),
        }
    }
}

/// Running sums of one voxel: x, y, z (4th lane unused), r, g, b, count.
#[derive(Debug, Clone, Copy, Default)]
#[repr(C, align(32))]
pub(super) struct Acc {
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
    /// colour of input point `i`. Kept out of line (one call per chunk): inlined, how well
    /// its loop was compiled depended on the code around it (about 14 instructions a point
    /// more after a pure move of this module).
    #[inline(never)]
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

/// `(c + m / 2) / m` (rounded mean colour) by a multiplication with `inv = 1 / m` instead of
/// an integer division (three per voxel were a tenth of the fused pass). Exact for
/// `c <= 255 m` and `m < 2^24`: a non-integer quotient is at least 1/m > 2^-24 away from
/// the next integer, the product's error is below 2^-44 and the bias 2^-30 sits between.
#[inline(always)]
fn div_round(c: u32, m: u32, inv: f64) -> u32 {
    let a = (c + m / 2) as f64;
    (a * inv + 1.0 / (1u64 << 30) as f64) as u32
}

impl VoxelGrid {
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
            Source::Image { x, y, z, color } => {
                for (k, ((x, y), z)) in x.chunks(CH).zip(y.chunks(CH)).zip(z.chunks(CH)).enumerate()
                {
                    let n = z.len();
                    valid += keys_columns(avx2, &g, [x, y, z], ch);
                    let base = k * CH;
                    pix_key[base..base + n].copy_from_slice(&ch.key[..n]);
                    match color {
                        Some(c) => {
                            f.add_chunk(ch, n, base, |i| [c[3 * i], c[3 * i + 1], c[3 * i + 2]])
                        }
                        None => f.add_chunk(ch, n, base, |_| [0; 3]),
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
}
#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::voxel::testing::same_voxel;
    use crate::pipeline::voxel::{cell_range, floor_i64, NO_VOXEL};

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
            same_voxel(a, va, b, vb, &mut map, i as usize);
        }
        for (i, &v) in bv.iter().enumerate() {
            assert!(valid[i] || v == NO_VOXEL, "invalid input {i} in a voxel");
        }
    }

    #[test]
    fn the_fused_pass_forms_the_same_voxels_from_clouds_and_depth() {
        use xtiond_client::frame::{flags, RawFrame};
        // a slanted surface seen by a 64x48 camera, holes, a far wall outside the crop box
        let (w, h) = (64u32, 48u32);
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
        let mut f = RawFrame::boxed_zeroed();
        f.header.depth_width = w;
        f.header.depth_height = h;
        f.header.color_width = w;
        f.header.color_height = h;
        f.header.flags = flags::HAS_COLOR;
        f.depth_mut().copy_from_slice(&depth);
        f.color_mut().copy_from_slice(&color);
        let mut tables = crate::pipeline::ViewTables::default();
        let view = tables.view(&f).unwrap();
        let mut pts = crate::pipeline::points::Points::default();
        pts.from_view(&view);
        let mut a = VoxelGrid::default();
        a.run(&pts.xyz, &pts.rgb, 0.005, lo, hi).unwrap();
        assert!(a.point_voxel.contains(&NO_VOXEL));
        let mut b = VoxelGrid::default();
        for _ in 0..2 {
            // twice: the dense table is emptied after each frame
            let [x, y, z] = view.columns();
            let src = Source::Image {
                x,
                y,
                z,
                color: view.color(),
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
        // the same points as coordinate columns, with and without AVX2
        let cols: [Vec<f32>; 3] = [0, 1, 2].map(|k| pts.iter().map(|p| p[k]).collect());
        for avx2 in [false, has_avx2()] {
            let mut c = Chunk::default();
            let vc = keys_columns(avx2, &g, [&cols[0], &cols[1], &cols[2]], &mut c);
            assert_eq!((vc, c.key), (va, a.key));
        }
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
}
