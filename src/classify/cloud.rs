//! The classification cloud of a cluster: the cloud the classifier sees, built the way its
//! training clouds were made.
//!
//! The atwork training clouds are *occupied-voxel points*: every point is the centre of one
//! occupied cell of a 2.5 mm lattice (checked on the files: each coordinate is `offset + k·leaf`
//! to 10⁻⁵ of a leaf, one point per cell), in a robot frame whose z axis is the table normal.
//! The segmentation's own voxel points (5 mm centroids) differ from that by ~4× in point count
//! alone, so the daemon rebuilds each cluster from its own input pixels
//! ([`crate::pipeline::Cluster::indices`]):
//!
//! 1. take the pixels' points from the frame's view (back-projected once a frame,
//!    [`crate::pipeline::FrameView`]), or the cloud's points;
//! 2. express them in the lattice basis: with a table normal `up`, (e₁, e₂, up) with e₁ the
//!    input frame's x axis made perpendicular to `up` (so horizontal faces are lattice faces, as
//!    in the robot-frame training clouds); without one, the input frame's own axes;
//! 3. one point per occupied cell `floor(q / leaf)`: the cell centre `(k + ½)·leaf`, mapped back
//!    to the input frame, with the mean colour (rounded) of the cell's pixels;
//! 4. cells in ascending (k₂, k₁, k₀) order, so the result is deterministic.
//!
//! Cost (the worker builds one per cluster per frame): each point's cell goes into a dense grid
//! over the cells' bounding box (`u32` slot per cell, reset after use, with one occupancy bit
//! per cell whose in-order reading gives the output order without a sort); the grid and the
//! other buffers are kept per thread between calls.
//! Boxes beyond [`GRID_MAX`] cells fall back to sorting packed cell keys. Both paths give
//! exactly the first (sort-only) implementation's cloud (tests below).
//!
//! Points are returned in the input (camera) frame, like the cluster's other fields; the
//! features are invariant to rigid motions, and the lattice centres are exactly `leaf` apart.

use crate::geometry::pointcloud::PointCloud;
use crate::geometry::vec3;
use crate::pipeline::FrameView;

/// Failures of the classification-cloud builder.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum CloudError {
    #[error("voxel leaf {0} m is not a positive finite size")]
    BadLeaf(f32),
    #[error("up vector {0:?} is not a finite non-zero vector")]
    BadUp([f32; 3]),
    #[error("point index {index} outside the input's {len} points")]
    IndexOutOfRange { index: u32, len: usize },
    #[error("cloud has {points} points but {colors} colours")]
    ColourCount { points: usize, colors: usize },
}

/// Lattice coordinates are kept within ±2²⁰ cells (2.6 km at 2.5 mm); points beyond are dropped.
const CELL_RANGE: f32 = (1 << 20) as f32;

/// The orthonormal lattice basis (rows e₁, e₂, e₃) for an optional table normal: e₃ = `up`
/// normalised, e₁ the input frame's x axis made perpendicular to it (its z axis when x is
/// within ~6° of `up`), e₂ = e₃ × e₁; the identity without `up`. `q = B·p` expresses a point in
/// this robot-like frame (z up), which is the frame of an exported training cloud.
pub fn lattice_basis(up: Option<[f32; 3]>) -> Result<[[f32; 3]; 3], CloudError> {
    basis(up)
}

/// `Bᵀ q`: lattice coordinates `q` back in the input frame (the rows of `b` are the lattice axes).
#[inline]
fn to_input(b: &[[f32; 3]; 3], q: [f32; 3]) -> [f32; 3] {
    vec3::add(
        vec3::add(vec3::scale(b[0], q[0]), vec3::scale(b[1], q[1])),
        vec3::scale(b[2], q[2]),
    )
}

fn basis(up: Option<[f32; 3]>) -> Result<[[f32; 3]; 3], CloudError> {
    let Some(u) = up else {
        return Ok([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
    };
    let n = vec3::norm(u);
    if !n.is_finite() || n < 1e-6 {
        return Err(CloudError::BadUp(u));
    }
    let z = [u[0] / n, u[1] / n, u[2] / n];
    // e1 = the input's x axis without its `up` part (its z axis if x is nearly vertical).
    let mut x = [1.0 - z[0] * z[0], -z[0] * z[1], -z[0] * z[2]];
    let mut l = vec3::norm(x);
    if l < 0.1 {
        x = [-z[2] * z[0], -z[2] * z[1], 1.0 - z[2] * z[2]];
        l = vec3::norm(x);
    }
    let x = [x[0] / l, x[1] / l, x[2] / l];
    let y = vec3::cross(z, x);
    Ok([x, y, z])
}

fn check_leaf(leaf: f32) -> Result<(), CloudError> {
    if leaf.is_finite() && leaf > 0.0 {
        Ok(())
    } else {
        Err(CloudError::BadLeaf(leaf))
    }
}

/// A usable leaf, and one colour per point or none.
fn check_points(leaf: f32, points: &[[f32; 3]], colors: &[[u8; 3]]) -> Result<(), CloudError> {
    check_leaf(leaf)?;
    if !colors.is_empty() && colors.len() != points.len() {
        return Err(CloudError::ColourCount {
            points: points.len(),
            colors: colors.len(),
        });
    }
    Ok(())
}

/// Occupied-voxel points of `points` (with one colour each, or none: black) on a `leaf` lattice
/// aligned with `up` (see the module docs); what a training-cloud export applies. Non-finite
/// points are skipped.
pub fn voxelise(
    points: &[[f32; 3]],
    colors: &[[u8; 3]],
    leaf: f32,
    up: Option<[f32; 3]>,
) -> Result<PointCloud, CloudError> {
    check_points(leaf, points, colors)?;
    lattice_cloud(leaf, up, |cells| {
        for (i, p) in points.iter().enumerate() {
            cells.push(*p, colors.get(i).copied().unwrap_or([0, 0, 0]));
        }
        Ok(())
    })
}

/// The classification cloud of the pixels `indices` (row-major `v·width + u`, as in
/// [`crate::pipeline::Cluster::indices`]) of a frame's checked view, at voxel `leaf` (m) on a
/// lattice aligned with the table normal `up` (camera frame; `None`: camera axes). The pixels'
/// points are the view's (nothing is back-projected here); pixels without depth are skipped;
/// colour is black when the frame has none.
pub fn from_view(
    view: &FrameView<'_>,
    indices: &[u32],
    leaf: f32,
    up: Option<[f32; 3]>,
) -> Result<PointCloud, CloudError> {
    check_leaf(leaf)?;
    lattice_cloud(leaf, up, |cells| {
        for &i in indices {
            let iu = i as usize;
            if iu >= view.len() {
                return Err(CloudError::IndexOutOfRange {
                    index: i,
                    len: view.len(),
                });
            }
            if view.valid(iu) {
                cells.push(view.point(iu), view.color_at(iu));
            }
        }
        Ok(())
    })
}

/// The classification cloud of the points `indices` of a cloud (organized or not: point
/// index), at voxel `leaf` (m) on a lattice aligned with `up` (the cloud's frame; `None`: its
/// axes). Invalid (non-finite) points are skipped; missing colours are black.
pub fn from_cloud(
    cloud: &PointCloud,
    indices: &[u32],
    leaf: f32,
    up: Option<[f32; 3]>,
) -> Result<PointCloud, CloudError> {
    check_points(leaf, &cloud.points, &cloud.colors)?;
    lattice_cloud(leaf, up, |cells| {
        for &i in indices {
            let Some(p) = cloud.points.get(i as usize) else {
                return Err(CloudError::IndexOutOfRange {
                    index: i,
                    len: cloud.points.len(),
                });
            };
            let c = cloud.colors.get(i as usize).copied().unwrap_or([0, 0, 0]);
            cells.push(*p, c);
        }
        Ok(())
    })
}

/// The cloud of the points `fill` pushes, on a `leaf` lattice (checked by the caller) aligned
/// with `up`, built in this thread's buffers: what [`voxelise`], [`from_view`] and
/// [`from_cloud`] share. On an error of `fill` nothing needs resetting (the grid is only
/// written by `finish`).
fn lattice_cloud(
    leaf: f32,
    up: Option<[f32; 3]>,
    fill: impl FnOnce(&mut Cells<'_>) -> Result<(), CloudError>,
) -> Result<PointCloud, CloudError> {
    let b = basis(up)?;
    with_scratch(|sc| {
        let mut cells = Cells::new(sc, leaf, b);
        fill(&mut cells)?;
        Ok(cells.finish())
    })
}

/// Buffers kept between calls (per thread): the daemon builds a cloud per cluster per frame, and
/// allocating and clearing them each time cost more than filling them.
#[derive(Default)]
struct Scratch {
    /// Per input point: its cell and colour.
    pts: Vec<([i32; 3], [u8; 3])>,
    /// Dense grid over the cells' bounding box: 0 = empty, else 1 + the cell's slot. Only the
    /// occupied entries are ever non-zero, and they are reset before returning.
    grid: Vec<u32>,
    /// Per occupied cell (slot): its cell, colour sums, count.
    occ: Vec<([i32; 3], [u32; 3], u32)>,
    /// One bit per grid entry, set when occupied: read in order, it gives the occupied cells in
    /// ascending grid index without sorting; cleared while read.
    bits: Vec<u64>,
    /// The large-box path: (packed key, colour) per point.
    keys: Vec<(u64, [u8; 3])>,
}

thread_local! {
    static SCRATCH: std::cell::RefCell<Scratch> = std::cell::RefCell::new(Scratch::default());
}

fn with_scratch<T>(f: impl FnOnce(&mut Scratch) -> T) -> T {
    SCRATCH.with(|s| match s.try_borrow_mut() {
        Ok(mut sc) => f(&mut sc),
        // Not reachable (no builder calls another), but never panic over a buffer.
        Err(_) => f(&mut Scratch::default()),
    })
}

/// Largest cell bounding box (cells) filled through the dense grid (4 MB of `u32`: at 2.5 mm,
/// e.g. a 30 cm profile lying diagonally, 120 × 120 × 16 cells, is a quarter of it); larger boxes
/// (a cluster over a metre of table) sort packed keys instead.
pub const GRID_MAX: u64 = 1 << 20;

/// Smallest cell coordinate kept (`floor(q) > −2²⁰` ⟺ `q ≥ 1 − 2²⁰`).
const Q_MIN: f32 = 1.0 - CELL_RANGE;

const BITS: u32 = 21;
const MASK: u64 = (1 << BITS) - 1;
const BIAS: i64 = 1 << 20;

/// Cell accumulation for one cloud: cells of the points, then one point per occupied cell in
/// ascending (k₂, k₁, k₀) order, at the cell centre, with the rounded mean colour.
struct Cells<'a> {
    sc: &'a mut Scratch,
    leaf: f32,
    inv: f32,
    b: [[f32; 3]; 3],
}

/// `floor(q)` for |q| < 2³¹ without a libm call (`floor` is one without SSE4.1).
#[inline]
fn floor_i32(q: f32) -> i32 {
    let t = q as i32;
    t - (q < t as f32) as i32
}

impl<'a> Cells<'a> {
    fn new(sc: &'a mut Scratch, leaf: f32, b: [[f32; 3]; 3]) -> Cells<'a> {
        sc.pts.clear();
        Cells {
            sc,
            leaf,
            inv: 1.0 / leaf,
            b,
        }
    }

    #[inline]
    fn push(&mut self, p: [f32; 3], c: [u8; 3]) {
        let ([b0, b1, b2], inv) = (self.b, self.inv);
        let q = [
            vec3::dot(b0, p) * inv,
            vec3::dot(b1, p) * inv,
            vec3::dot(b2, p) * inv,
        ];
        // Cells with |floor(q)| < 2²⁰ only. A non-finite point gives a NaN or infinite q (so
        // does an overflowing product), which fails these comparisons: it is dropped too.
        let ok = (q[0] >= Q_MIN)
            & (q[0] < CELL_RANGE)
            & (q[1] >= Q_MIN)
            & (q[1] < CELL_RANGE)
            & (q[2] >= Q_MIN)
            & (q[2] < CELL_RANGE);
        if !ok {
            return;
        }
        let k = [floor_i32(q[0]), floor_i32(q[1]), floor_i32(q[2])];
        self.sc.pts.push((k, c));
    }

    fn finish(self) -> PointCloud {
        let Cells { sc, leaf, b, .. } = self;
        let mut out = PointCloud::default();
        if sc.pts.is_empty() {
            out.height = 1;
            return out;
        }
        // The cells' bounding box (a separate pass: it vectorises, the pushes do not).
        let (mut lo, mut hi) = ([i32::MAX; 3], [i32::MIN; 3]);
        for (k, _) in &sc.pts {
            for a in 0..3 {
                lo[a] = lo[a].min(k[a]);
                hi[a] = hi[a].max(k[a]);
            }
        }
        let n = [0, 1, 2].map(|a| (hi[a] as i64 - lo[a] as i64 + 1) as u64);
        let centre = |k: [i64; 3]| {
            let q = [
                (k[0] as f32 + 0.5) * leaf,
                (k[1] as f32 + 0.5) * leaf,
                (k[2] as f32 + 0.5) * leaf,
            ];
            // Back to the input frame: p = Bᵀ q.
            to_input(&b, q)
        };
        let mean = |s: [u32; 3], m: u32| {
            [
                ((s[0] + m / 2) / m) as u8,
                ((s[1] + m / 2) / m) as u8,
                ((s[2] + m / 2) / m) as u8,
            ]
        };
        if n[0] * n[1] * n[2] <= GRID_MAX {
            let (n0, n01) = (n[0] as u32, (n[0] * n[1]) as u32);
            let vol = (n[0] * n[1] * n[2]) as usize;
            if sc.grid.len() < vol {
                sc.grid.resize(vol, 0);
            }
            let words = vol.div_ceil(64);
            if sc.bits.len() < words {
                sc.bits.resize(words, 0);
            }
            sc.occ.clear();
            for &(k, c) in &sc.pts {
                // Row-major in (k₂, k₁, k₀): ascending grid index = the output order.
                let g = (k[2] - lo[2]) as u32 * n01
                    + (k[1] - lo[1]) as u32 * n0
                    + (k[0] - lo[0]) as u32;
                let slot = &mut sc.grid[g as usize];
                if *slot == 0 {
                    sc.occ.push((k, [0; 3], 0));
                    *slot = sc.occ.len() as u32;
                    sc.bits[g as usize / 64] |= 1 << (g % 64);
                }
                let e = &mut sc.occ[*slot as usize - 1];
                for (sum, &v) in e.1.iter_mut().zip(&c) {
                    *sum += v as u32;
                }
                e.2 += 1;
            }
            out.points.reserve(sc.occ.len());
            out.colors.reserve(sc.occ.len());
            for w in 0..words {
                let mut word = std::mem::take(&mut sc.bits[w]);
                while word != 0 {
                    let g = w * 64 + word.trailing_zeros() as usize;
                    word &= word - 1;
                    let slot = std::mem::take(&mut sc.grid[g]);
                    let (k, s, m) = sc.occ[slot as usize - 1];
                    out.points
                        .push(centre([k[0] as i64, k[1] as i64, k[2] as i64]));
                    out.colors.push(mean(s, m));
                }
            }
        } else {
            sc.keys.clear();
            sc.keys.extend(sc.pts.iter().map(|&(k, c)| {
                let mut key = 0u64;
                for r in (0..3).rev() {
                    key = (key << BITS) | ((k[r] as i64 + BIAS) as u64 & MASK);
                }
                (key, c)
            }));
            sc.keys.sort_unstable_by_key(|e| e.0);
            let mut i = 0;
            while i < sc.keys.len() {
                let key = sc.keys[i].0;
                let mut j = i;
                let mut s = [0u32; 3];
                while j < sc.keys.len() && sc.keys[j].0 == key {
                    for (sum, &v) in s.iter_mut().zip(&sc.keys[j].1) {
                        *sum += v as u32;
                    }
                    j += 1;
                }
                let k = [0, 1, 2].map(|a| ((key >> (BITS * a as u32)) & MASK) as i64 - BIAS);
                out.points.push(centre(k));
                out.colors.push(mean(s, (j - i) as u32));
                i = j;
            }
        }
        out.width = out.points.len() as u32;
        out.height = 1;
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::ViewTables;
    use xtiond_client::frame::{flags, Intrinsics, RawFrame};

    fn frame(w: u32, h: u32) -> Box<RawFrame> {
        let mut f = RawFrame::boxed_zeroed();
        f.header.depth_width = w;
        f.header.depth_height = h;
        f.header.color_width = w;
        f.header.color_height = h;
        f.header.flags = flags::HAS_COLOR | flags::REGISTERED;
        f.header.intrinsics = Intrinsics {
            fx: 500.0,
            fy: 500.0,
            cx: (w as f32 - 1.0) / 2.0,
            cy: (h as f32 - 1.0) / 2.0,
        };
        f
    }

    #[test]
    fn one_point_per_occupied_cell_at_its_centre_with_the_mean_colour() {
        let pts = [
            [0.0011, 0.0001, 0.0002],
            [0.0024, 0.0020, 0.0010],
            [0.0026, 0.0001, 0.0001],
            [-0.0001, 0.0, 0.0],
        ];
        let cols = [[10, 20, 30], [20, 40, 61], [1, 1, 1], [9, 9, 9]];
        let c = voxelise(&pts, &cols, 0.0025, None).unwrap();
        assert_eq!(c.len(), 3);
        // Order (k2, k1, k0): cells (-1,0,0), (0,0,0), (1,0,0).
        let want = [
            [-0.00125, 0.00125, 0.00125],
            [0.00125; 3],
            [0.00375, 0.00125, 0.00125],
        ];
        for (p, w) in c.points.iter().zip(&want) {
            for a in 0..3 {
                assert!((p[a] - w[a]).abs() < 1e-7, "{p:?} vs {w:?}");
            }
        }
        assert_eq!(c.colors, vec![[9, 9, 9], [15, 30, 46], [1, 1, 1]]);
        assert_eq!((c.width, c.height), (3, 1));
    }

    /// The first implementation (sort of packed keys, `floor`), kept as the definition.
    fn reference(
        points: &[[f32; 3]],
        colors: &[[u8; 3]],
        leaf: f32,
        up: Option<[f32; 3]>,
    ) -> PointCloud {
        let b = basis(up).unwrap();
        let mut keys: Vec<(u64, [u8; 3])> = Vec::new();
        'points: for (i, p) in points.iter().enumerate() {
            if !(p[0].is_finite() && p[1].is_finite() && p[2].is_finite()) {
                continue;
            }
            let mut key = 0u64;
            for r in (0..3).rev() {
                let q = vec3::dot(b[r], *p) * (1.0 / leaf);
                let k = q.floor();
                if k.abs() >= CELL_RANGE {
                    continue 'points;
                }
                key = (key << BITS) | ((k as i64 + BIAS) as u64 & MASK);
            }
            keys.push((key, colors.get(i).copied().unwrap_or([0; 3])));
        }
        keys.sort_unstable();
        let mut out = PointCloud::default();
        let mut i = 0;
        while i < keys.len() {
            let key = keys[i].0;
            let mut j = i;
            let mut s = [0u32; 3];
            while j < keys.len() && keys[j].0 == key {
                for (sum, &v) in s.iter_mut().zip(&keys[j].1) {
                    *sum += v as u32;
                }
                j += 1;
            }
            let n = (j - i) as u32;
            let q = [0, 1, 2].map(|a| {
                let k = ((key >> (BITS * a as u32)) & MASK) as i64 - BIAS;
                (k as f32 + 0.5) * leaf
            });
            out.points.push(to_input(&b, q));
            out.colors
                .push([0, 1, 2].map(|a| ((s[a] + n / 2) / n) as u8));
            i = j;
        }
        out.width = out.points.len() as u32;
        out.height = 1;
        out
    }

    #[test]
    fn dense_grid_gives_exactly_the_sorted_keys_cloud_and_reuses_its_buffers() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(11);
        let up = Some([0.0f32, -0.93, -0.37]);
        let mut cases: Vec<(Vec<[f32; 3]>, f32)> = Vec::new();
        // Object-sized clouds around the camera axis (negative and positive cells), a dense
        // one (many points per cell), one over 4 m × 4 m × 1 m (~10⁹ cells, beyond GRID_MAX:
        // the sorted path), one with non-finite and far-away points.
        for (n, span, leaf) in [
            (3000, 0.1f32, 0.0025f32),
            (5000, 0.02, 0.0025),
            (2000, 4.0, 0.0025),
            (500, 0.3, 0.005),
        ] {
            let pts: Vec<[f32; 3]> = (0..n)
                .map(|_| {
                    [
                        (rng.gen::<f32>() - 0.5) * span,
                        (rng.gen::<f32>() - 0.5) * span,
                        0.8 + rng.gen::<f32>() * span.min(1.0),
                    ]
                })
                .collect();
            cases.push((pts, leaf));
        }
        let mut odd = cases[0].0.clone();
        odd[3] = [f32::NAN, 0.0, 1.0];
        odd[7] = [1e8, 0.0, 1.0];
        odd[9] = [f32::INFINITY, 0.0, 1.0];
        cases.push((odd, 0.0025));
        // Twice over, so that every case also runs on buffers left by the others.
        for _ in 0..2 {
            for (pts, leaf) in &cases {
                let cols: Vec<[u8; 3]> = (0..pts.len())
                    .map(|i| [(i * 7) as u8, (i * 13) as u8, (i * 29) as u8])
                    .collect();
                for u in [up, None] {
                    let got = voxelise(pts, &cols, *leaf, u).unwrap();
                    let want = reference(pts, &cols, *leaf, u);
                    assert!(got.len() > 10);
                    assert_eq!(got, want, "{} points, leaf {leaf}", pts.len());
                }
            }
        }
        SCRATCH.with(|s| {
            let s = s.borrow();
            assert!(s.grid.iter().all(|&g| g == 0), "grid left dirty");
            assert!(s.bits.iter().all(|&w| w == 0), "occupancy bits left set");
            assert!(!s.grid.is_empty() && !s.keys.is_empty(), "both paths taken");
        });
    }

    #[test]
    fn frame_clouds_equal_the_reference_on_the_back_projected_pixels_in_any_index_order() {
        use rand::{Rng, SeedableRng};
        let mut rng = rand_xoshiro::Xoshiro256PlusPlus::seed_from_u64(5);
        let mut f = frame(64, 48);
        for d in f.depth_mut().iter_mut() {
            *d = if rng.gen::<f32>() < 0.1 {
                0
            } else {
                700 + rng.gen_range(0..60)
            };
        }
        for c in f.color_mut().iter_mut() {
            *c = rng.gen();
        }
        // A block of pixels in row order, the same reversed, and a scattered subset.
        let block: Vec<u32> = (10..40u32)
            .flat_map(|v| (5..50u32).map(move |u| v * 64 + u))
            .collect();
        let reversed: Vec<u32> = block.iter().rev().copied().collect();
        let scattered: Vec<u32> = (0..600).map(|_| rng.gen_range(0..64 * 48)).collect();
        let k = f.header.intrinsics;
        let mut tables = ViewTables::default();
        let view = tables.view(&f).unwrap();
        for idx in [&block, &reversed, &scattered] {
            let (mut pts, mut cols) = (Vec::new(), Vec::new());
            for &i in idx.iter() {
                let d = f.depth()[i as usize];
                if d == 0 {
                    continue;
                }
                let (u, v) = ((i % 64) as f32, (i / 64) as f32);
                let z = d as f32 * 0.001;
                pts.push([z * ((u - k.cx) / k.fx), z * ((v - k.cy) / k.fy), z]);
                let c = &f.color()[3 * i as usize..3 * i as usize + 3];
                cols.push([c[0], c[1], c[2]]);
            }
            for up in [Some([0.0f32, -0.93, -0.37]), None] {
                let got = from_view(&view, idx, 0.0025, up).unwrap();
                assert!(got.len() > 50);
                assert_eq!(got, reference(&pts, &cols, 0.0025, up));
            }
        }
    }

    #[test]
    fn the_lattice_follows_up_so_a_tilted_plane_fills_one_layer() {
        // A plane perpendicular to a tilted `up`, sampled densely: on the up-aligned lattice it
        // is one layer of cells (count ≈ area / leaf²); on the camera axes it spans several.
        let up = [0.0f32, -0.93, -0.37];
        let n = (up[1] * up[1] + up[2] * up[2]).sqrt();
        let z = [0.0, up[1] / n, up[2] / n];
        let e1 = [1.0f32, 0.0, 0.0];
        let e2 = [0.0, -z[2], z[1]];
        let mut pts = Vec::new();
        for i in 0..100 {
            for j in 0..100 {
                let (a, b) = (0.0001 + i as f32 * 0.0005, 0.0001 + j as f32 * 0.0005);
                // 0.3 mm above a lattice plane, so float noise cannot split the layer.
                let h = 0.0003;
                pts.push([
                    a * e1[0] + b * e2[0] + h * z[0],
                    a * e1[1] + b * e2[1] + h * z[1],
                    a * e1[2] + b * e2[2] + h * z[2],
                ]);
            }
        }
        let aligned = voxelise(&pts, &[], 0.0025, Some(up)).unwrap();
        let camera = voxelise(&pts, &[], 0.0025, None).unwrap();
        assert_eq!(aligned.len(), 20 * 20);
        assert!(camera.len() > 480, "camera-axis lattice: {}", camera.len());
        // Neighbouring centres are exactly one leaf apart in any frame.
        let d = vec3::dist2(aligned.points[0], aligned.points[1]).sqrt();
        assert!((d - 0.0025).abs() < 1e-6);
    }

    #[test]
    fn frame_pixels_back_project_like_the_segmentation() {
        let mut f = frame(4, 3);
        f.depth_mut()
            .copy_from_slice(&[0, 1000, 0, 0, 0, 0, 0, 2000, 0, 0, 0, 500]);
        for (i, c) in f.color_mut().iter_mut().enumerate() {
            *c = i as u8;
        }
        // Leaf 10 µm: every pixel its own cell, centres within 5 µm of the pixel's point.
        let mut tables = ViewTables::default();
        let view = tables.view(&f).unwrap();
        let c = from_view(&view, &[1, 7, 11, 2], 1e-5, None).unwrap();
        assert_eq!(c.len(), 3, "pixel 2 has no depth");
        let mut pts = crate::pipeline::points::Points::default();
        pts.from_view(&view);
        for (i, want) in pts.xyz.iter().enumerate() {
            let got = c
                .points
                .iter()
                .position(|p| (0..3).all(|a| (p[a] - want[a]).abs() < 1e-5))
                .unwrap_or_else(|| panic!("point {want:?} missing in {:?}", c.points));
            assert_eq!(c.colors[got], pts.rgb[i]);
        }
    }

    #[test]
    fn clouds_use_point_indices_and_skip_invalid_points() {
        let cloud = PointCloud {
            points: vec![
                [0.0, 0.0, 1.0],
                [f32::NAN; 3],
                [0.01, 0.0, 1.0],
                [0.5, 0.5, 0.5],
            ],
            colors: vec![[1, 2, 3], [4, 5, 6], [7, 8, 9], [0, 0, 0]],
            labels: None,
            width: 4,
            height: 1,
        };
        let c = from_cloud(&cloud, &[0, 1, 2], 0.0025, None).unwrap();
        assert_eq!(c.len(), 2);
        assert_eq!(c.colors, vec![[1, 2, 3], [7, 8, 9]]);
        assert_eq!(
            from_cloud(&cloud, &[0, 4], 0.0025, None),
            Err(CloudError::IndexOutOfRange { index: 4, len: 4 })
        );
    }

    #[test]
    fn bad_arguments_are_errors_not_panics() {
        let f = frame(4, 3);
        let mut tables = ViewTables::default();
        let view = tables.view(&f).unwrap();
        assert_eq!(
            from_view(&view, &[12], 0.0025, None),
            Err(CloudError::IndexOutOfRange { index: 12, len: 12 })
        );
        assert_eq!(
            from_view(&view, &[0], 0.0, None),
            Err(CloudError::BadLeaf(0.0))
        );
        assert!(matches!(
            from_view(&view, &[0], 0.0025, Some([0.0; 3])),
            Err(CloudError::BadUp(_))
        ));
        assert!(matches!(
            voxelise(&[[0.0; 3]], &[[0; 3], [0; 3]], 0.0025, None),
            Err(CloudError::ColourCount { .. })
        ));
        // Far-away and non-finite points are dropped, not wrapped around.
        let c = voxelise(
            &[[1e9, 0.0, 0.0], [f32::INFINITY, 0.0, 0.0]],
            &[],
            0.0025,
            None,
        )
        .unwrap();
        assert!(c.is_empty());
        // Empty input: empty cloud.
        assert!(from_view(&view, &[], 0.0025, None).unwrap().is_empty());
    }
}
