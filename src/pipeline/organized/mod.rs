//! The organized, edge-aware segmentation (`segment.method = "organized"`, the default).
//!
//! Euclidean clusters merge objects that touch; on the organized image the sensor itself says
//! where one surface ends: a depth discontinuity, or a concave crease where two surfaces meet.
//! Stages (each its own `tracing` span):
//!
//! 1. **points** — the working image: every `stride`-th pixel of every `stride`-th row,
//!    back-projected, with validity and the crop box;
//! 2. **plane** — the support surface only ([`support`]); candidates are the valid
//!    pixels in the crop box more than `plane_distance` above it;
//! 3. **normals** — ([`normals`]) from (2r+1)² windows that hold one surface;
//! 4. **edges** — neighbours join when their depths differ by less than
//!    `depth_jump_base + depth_jump_quad·z²` (and, optionally, their colours by less than
//!    `colour_edge`). A candidate lies on a concave crease when the normals n₁, n₂ at r+1
//!    pixels on either side (windows that do not reach it) differ by more than
//!    `crease_angle_deg` and bend towards each other, (n₁ − n₂)·(p₂ − p₁) > 0; crease pixels
//!    and those whose normals are unknown are *band*, the rest *core*;
//! 5. **regions** — ([`regions`]) core pixels joined in one union-find pass, band
//!    pixels shared out to the nearest region, small pieces attached to their neighbour;
//! 6. **cluster** — each region's pixels at full resolution (a pixel between working pixels
//!    takes the label of the neighbouring working pixel nearest to it in depth, if it is
//!    itself valid, in the crop box, above the plane and depth-continuous with it), size
//!    bounds, clusters numbered largest first.

use super::Cluster;
use crate::config::{OrganizedConfig, SegmentConfig};
use normals::{Normals, Rect};
use regions::{Regions, CORE, CREASE, JOIN_DOWN, JOIN_RIGHT, NONE, UNKNOWN};
use support::{Support, SupportFinder};

pub mod normals;
pub mod regions;
pub mod support;
use std::time::Instant;

const VALID: u8 = 1;
const CROP: u8 = 2;
const ABOVE: u8 = 4;
/// Edge-flag bits: depth-continuous with the right / lower neighbour.
const CONT_RIGHT: u8 = 1;
const CONT_DOWN: u8 = 2;

/// Working pixels on each side from which a steep surface's slope is estimated.
const SLOPE_RUN: usize = 3;

/// Support-plane samples: about one full-resolution pixel in this many along each axis.
const SAMPLE_STEP_PX: u32 = 8;

/// The organized input, full resolution.
#[derive(Clone, Copy)]
pub(crate) enum Source<'a> {
    /// Depth in millimetres (0 = none), optional RGB888, ray tables `(u - cx) / fx`,
    /// `(v - cy) / fy`.
    Depth {
        depth: &'a [u16],
        color: Option<&'a [u8]>,
        width: usize,
        height: usize,
        tab_x: &'a [f32],
        tab_y: &'a [f32],
    },
    /// An organized cloud (metres; invalid points have a non-finite coordinate or z = 0;
    /// z may be negative, for clouds stored z-negative).
    Cloud {
        points: &'a [[f32; 3]],
        colors: &'a [[u8; 3]],
        width: usize,
        height: usize,
    },
}

impl Source<'_> {
    pub(crate) fn size(&self) -> (usize, usize) {
        match *self {
            Source::Depth { width, height, .. } | Source::Cloud { width, height, .. } => {
                (width, height)
            }
        }
    }
}

/// Pixel access, one implementation per kind of input so that the per-pixel loops are
/// compiled for each (no dispatch per pixel).
trait Pixels: Copy {
    fn size(&self) -> (usize, usize);
    /// The point at pixel (u, v), if valid.
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]>;
    /// The colour of pixel `i` (row-major).
    fn color(&self, i: usize) -> [u8; 3];
}

#[derive(Clone, Copy)]
struct DepthPixels<'a> {
    depth: &'a [u16],
    color: Option<&'a [u8]>,
    width: usize,
    height: usize,
    tab_x: &'a [f32],
    tab_y: &'a [f32],
}

impl Pixels for DepthPixels<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    #[inline(always)]
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]> {
        let d = self.depth[v * self.width + u];
        if d == 0 {
            return None;
        }
        let z = d as f32 * 0.001;
        Some([z * self.tab_x[u], z * self.tab_y[v], z])
    }

    #[inline(always)]
    fn color(&self, i: usize) -> [u8; 3] {
        match self.color {
            Some(c) => [c[3 * i], c[3 * i + 1], c[3 * i + 2]],
            None => [0, 0, 0],
        }
    }
}

#[derive(Clone, Copy)]
struct CloudPixels<'a> {
    points: &'a [[f32; 3]],
    colors: &'a [[u8; 3]],
    width: usize,
    height: usize,
}

impl Pixels for CloudPixels<'_> {
    fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }

    #[inline(always)]
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]> {
        let p = self.points[v * self.width + u];
        (p[0].is_finite() && p[1].is_finite() && p[2].is_finite() && p[2] != 0.0).then_some(p)
    }

    #[inline(always)]
    fn color(&self, i: usize) -> [u8; 3] {
        self.colors.get(i).copied().unwrap_or([0, 0, 0])
    }
}

/// Milliseconds per stage of one frame.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Times {
    pub points: f64,
    pub plane: f64,
    pub normals: f64,
    pub edges: f64,
    pub regions: f64,
    pub cluster: f64,
}

/// What one frame gives.
#[derive(Debug, Default)]
pub(crate) struct Output {
    pub clusters: Vec<Cluster>,
    pub support: Option<Support>,
    pub times: Times,
    /// Valid pixels (full resolution).
    pub valid: u32,
    /// Working pixels, cropped ones, and candidates above the plane.
    pub working: u32,
    pub cropped: u32,
    pub candidates: u32,
}

/// The organized segmenter's buffers (kept between frames).
#[derive(Debug, Default)]
pub(crate) struct Organized {
    gw: usize,
    gh: usize,
    x: Vec<f32>,
    y: Vec<f32>,
    z: Vec<f32>,
    rgb: Vec<[u8; 3]>,
    flag: Vec<u8>,
    /// CONT_* and JOIN_* bits per working pixel (valid inside the work rectangle).
    edges: Vec<u8>,
    /// Not depth-continuous with the right or lower neighbour, for the normals' windows.
    bad: Vec<u8>,
    class: Vec<u8>,
    /// Pixels whose normal the crease test reads.
    need: Vec<u8>,
    /// For crease pixels: the pixel on the side of the crease whose surface they lie on.
    side: Vec<u32>,
    /// The candidates' bounding box and the work rectangle around it, of the last frame.
    bbox: Rect,
    work: Rect,
    support: SupportFinder,
    normals: Normals,
    regions: Regions,
    /// Cluster id of every full-resolution pixel of the last frame (0 = none).
    pub full: Vec<u32>,
    written: Vec<u32>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

/// Largest depth difference of two neighbouring pixels on one surface at depth `z`.
#[inline]
fn jump(o: &OrganizedConfig, z: f32) -> f32 {
    o.depth_jump_base + o.depth_jump_quad * z * z
}

#[inline]
fn inside(p: &[f32; 3], lo: &[f32; 3], hi: &[f32; 3]) -> bool {
    p[0] >= lo[0]
        && p[0] <= hi[0]
        && p[1] >= lo[1]
        && p[1] <= hi[1]
        && p[2] >= lo[2]
        && p[2] <= hi[2]
}

impl Organized {
    /// Segment one organized frame.
    pub fn run(&mut self, src: Source<'_>, cfg: &SegmentConfig, seed: u64) -> Output {
        match src {
            Source::Depth {
                depth,
                color,
                width,
                height,
                tab_x,
                tab_y,
            } => self.run_on(
                DepthPixels {
                    depth,
                    color,
                    width,
                    height,
                    tab_x,
                    tab_y,
                },
                cfg,
                seed,
            ),
            Source::Cloud {
                points,
                colors,
                width,
                height,
            } => self.run_on(
                CloudPixels {
                    points,
                    colors,
                    width,
                    height,
                },
                cfg,
                seed,
            ),
        }
    }

    fn run_on<S: Pixels>(&mut self, src: S, cfg: &SegmentConfig, seed: u64) -> Output {
        let o = &cfg.organized;
        let s = o.stride.max(1) as usize;
        let r = o.normal_radius as usize;
        let (w, h) = src.size();
        let mut out = Output::default();
        for &i in &self.written {
            self.full[i as usize] = 0;
        }
        self.written.clear();
        self.full.resize(w * h, 0);

        // 1. the support plane from a sparse sample, then the working image with its
        // candidates in one pass
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("plane").entered();
            self.sample_support(src, cfg);
            out.support = self.support.find(
                cfg.plane_distance,
                cfg.plane_iterations,
                o.support_max_tilt_deg,
                seed,
            );
        }
        out.times.plane = ms(t);
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("points").entered();
            self.build(src, s, cfg, out.support, &mut out);
        }
        out.times.points = ms(t);
        if out.candidates == 0 {
            self.regions.clear();
            return out;
        }

        // 2. edges and normals, around the candidates only
        let (gw, gh) = (self.gw, self.gh);
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("normals").entered();
            // normals are read r + 1 pixels beyond the candidates, and their windows reach
            // r further
            self.work = self.bbox.grow(2 * r + 2, gw, gh);
            self.mark_edges(o);
            // the normals the crease test reads: r + 1 pixels left, right, above and below
            // each candidate
            let want = self.bbox.grow(r + 1, gw, gh);
            for v in want.r0..want.r1 {
                self.need[v * gw + want.c0..v * gw + want.c1].fill(0);
            }
            let k = r + 1;
            let bb = self.bbox;
            for gv in bb.r0..bb.r1 {
                for gu in bb.c0..bb.c1 {
                    let i = gv * gw + gu;
                    if self.flag[i] & ABOVE == 0 {
                        continue;
                    }
                    if gu >= k && gu + k < gw {
                        self.need[i - k] = 1;
                        self.need[i + k] = 1;
                    }
                    if gv >= k && gv + k < gh {
                        self.need[i - k * gw] = 1;
                        self.need[i + k * gw] = 1;
                    }
                }
            }
            self.normals.compute(
                gw, gh, &self.x, &self.y, &self.z, &self.bad, r, want, &self.need,
            );
        }
        out.times.normals = ms(t);

        // 3. core and band
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("edges").entered();
            self.classify(o);
        }
        out.times.edges = ms(t);

        // 4. regions
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("regions").entered();
            let min_grid = (o.min_pixels as usize).div_ceil(s * s) as u32;
            self.regions.run(
                gw,
                gh,
                self.bbox,
                &self.class,
                &self.edges,
                min_grid.max(1),
                o.crease_boundary_fraction,
            );
            // the growth splits a crease band down its middle; each crease pixel goes to the
            // region of the surface it lies on instead
            let bb = self.bbox;
            for gv in bb.r0..bb.r1 {
                for i in gv * gw + bb.c0..gv * gw + bb.c1 {
                    if self.class[i] == CREASE && self.regions.label[i] != 0 {
                        let l = self.regions.label[self.side[i] as usize];
                        if l != 0 {
                            self.regions.relabel(i, l);
                        }
                    }
                }
            }
        }
        out.times.regions = ms(t);

        // 5. clusters at full resolution
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("cluster").entered();
            out.clusters = self.assemble(src, s, cfg, out.support);
        }
        out.times.cluster = ms(t);
        out
    }

    /// Support-plane samples: the cropped valid pixels on a sparse grid.
    fn sample_support<S: Pixels>(&mut self, src: S, cfg: &SegmentConfig) {
        let (w, h) = src.size();
        let step = SAMPLE_STEP_PX as usize;
        self.support.clear();
        for v in (0..h).step_by(step) {
            for u in (0..w).step_by(step) {
                if let Some(p) = src.point(u, v) {
                    if inside(&p, &cfg.crop_min, &cfg.crop_max) {
                        self.support.push(p);
                    }
                }
            }
        }
    }

    /// Fill the working image: points, validity, crop box, candidates (above the support,
    /// or every cropped pixel without one) and their colours and bounding box.
    fn build<S: Pixels>(
        &mut self,
        src: S,
        s: usize,
        cfg: &SegmentConfig,
        support: Option<Support>,
        out: &mut Output,
    ) {
        let (w, h) = src.size();
        let (gw, gh) = (w.div_ceil(s), h.div_ceil(s));
        let n = gw * gh;
        if (self.gw, self.gh) != (gw, gh) || self.x.len() != n {
            self.gw = gw;
            self.gh = gh;
            for v in [&mut self.x, &mut self.y, &mut self.z] {
                v.clear();
                v.resize(n, 0.0);
            }
            self.rgb.clear();
            self.rgb.resize(n, [0, 0, 0]);
            self.flag.clear();
            self.flag.resize(n, 0);
            self.edges.clear();
            self.edges.resize(n, 0);
            self.bad.clear();
            self.bad.resize(n, 0);
            self.class.clear();
            self.class.resize(n, NONE);
            self.side.clear();
            self.side.resize(n, 0);
            self.need.clear();
            self.need.resize(n, 0);
        }
        let (lo, hi) = (cfg.crop_min, cfg.crop_max);
        let m = support.map(|s| s.coeffs);
        let dist = cfg.plane_distance;
        let (mut valid, mut cropped, mut cand) = (0u32, 0u32, 0u32);
        let mut bb = Rect {
            c0: usize::MAX,
            c1: 0,
            r0: usize::MAX,
            r1: 0,
        };
        // without a support every cropped pixel is a candidate: a plane nothing is above
        let m = m.unwrap_or([0.0, 0.0, 0.0, f32::INFINITY]);
        for gv in 0..gh {
            let v = gv * s;
            let row = gv * gw..(gv + 1) * gw;
            // (a) gather the row's points (strided reads of the input); an invalid pixel
            // gets z = NaN, which fails every comparison below
            {
                let (xs, ys, zs) = (
                    &mut self.x[row.clone()],
                    &mut self.y[row.clone()],
                    &mut self.z[row.clone()],
                );
                for gu in 0..gw {
                    let p = src.point(gu * s, v).unwrap_or([0.0, 0.0, f32::NAN]);
                    xs[gu] = p[0];
                    ys[gu] = p[1];
                    zs[gu] = p[2];
                }
            }
            // (b) validity, crop box and support test on contiguous arrays: no branches, so
            // the compiler runs it several pixels at a time
            let (xs, ys) = (&self.x[row.clone()], &self.y[row.clone()]);
            let zs = &mut self.z[row.clone()];
            let flags = &mut self.flag[row.clone()];
            let (mut nv, mut nc, mut na) = (0u32, 0u32, 0u32);
            for gu in 0..gw {
                let (x, y, z) = (xs[gu], ys[gu], zs[gu]);
                let ok = !z.is_nan();
                let crop = (x >= lo[0])
                    & (x <= hi[0])
                    & (y >= lo[1])
                    & (y <= hi[1])
                    & (z >= lo[2])
                    & (z <= hi[2]);
                let above = crop & (m[0] * x + m[1] * y + m[2] * z + m[3] > dist);
                flags[gu] = (ok as u8 * VALID) | (crop as u8 * CROP) | (above as u8 * ABOVE);
                // later stages read an invalid pixel's coordinates as zeros
                zs[gu] = if ok { z } else { 0.0 };
                nv += ok as u32;
                nc += crop as u32;
                na += above as u32;
            }
            valid += nv;
            cropped += nc;
            cand += na;
            if na == 0 {
                continue;
            }
            // (c) the candidates' colours and the row's extent
            let (mut c0, mut c1) = (usize::MAX, 0usize);
            for (gu, &f) in flags.iter().enumerate() {
                if f & ABOVE != 0 {
                    self.rgb[gv * gw + gu] = src.color(v * w + gu * s);
                    c0 = c0.min(gu);
                    c1 = gu + 1;
                }
            }
            bb.c0 = bb.c0.min(c0);
            bb.c1 = bb.c1.max(c1);
            bb.r0 = bb.r0.min(gv);
            bb.r1 = gv + 1;
        }
        self.bbox = if cand > 0 { bb } else { Rect::default() };
        out.working = n as u32;
        out.valid = valid;
        out.cropped = cropped;
        out.candidates = cand;
    }

    /// Depth continuity and joinability of every pixel of the work rectangle with its right
    /// and lower neighbours, and the normals' bad mask.
    fn mark_edges(&mut self, o: &OrganizedConfig) {
        let (gw, gh) = (self.gw, self.gh);
        let colour = o.colour_edge > 0.0;
        let c2 = o.colour_edge * o.colour_edge;
        let similar = |a: [u8; 3], b: [u8; 3]| {
            let d: f32 = (0..3)
                .map(|k| {
                    let e = a[k] as f32 - b[k] as f32;
                    e * e
                })
                .sum();
            d <= c2
        };
        let wk = self.work;
        for gv in wk.r0..wk.r1 {
            for gu in wk.c0..wk.c1 {
                let i = gv * gw + gu;
                self.edges[i] = 0;
                self.bad[i] = 0;
                if self.flag[i] & VALID == 0 {
                    continue;
                }
                let zi = self.z[i];
                let mut e = 0u8;
                let mut bad = 0u8;
                for (j, step, cont, join, ok, before, after) in [
                    (
                        i + 1,
                        1,
                        CONT_RIGHT,
                        JOIN_RIGHT,
                        gu + 1 < gw,
                        gu >= SLOPE_RUN,
                        gu + 1 + SLOPE_RUN < gw,
                    ),
                    (
                        i + gw,
                        gw,
                        CONT_DOWN,
                        JOIN_DOWN,
                        gv + 1 < gh,
                        gv >= SLOPE_RUN,
                        gv + 1 + SLOPE_RUN < gh,
                    ),
                ] {
                    if !ok || self.flag[j] & VALID == 0 {
                        continue;
                    }
                    let zj = self.z[j];
                    let t = jump(o, zi.abs().max(zj.abs()));
                    let dz = zj - zi;
                    // one surface: a small step, or a steep surface (seen at a grazing
                    // angle) whose slope on each side predicts the step, within the noise
                    // plus one working pixel of the sensor's lateral uncertainty
                    let continuous = dz.abs() < t
                        || (before && after && {
                            let (a, b) = (i - SLOPE_RUN * step, j + SLOPE_RUN * step);
                            self.flag[a] & self.flag[b] & VALID != 0 && {
                                let ga = (zi - self.z[a]) / SLOPE_RUN as f32;
                                let gb = (self.z[b] - zj) / SLOPE_RUN as f32;
                                (dz - ga).abs() < t + ga.abs() && (dz - gb).abs() < t + gb.abs()
                            }
                        });
                    if continuous {
                        e |= cont;
                        if self.flag[i] & self.flag[j] & ABOVE != 0
                            && (!colour || similar(self.rgb[i], self.rgb[j]))
                        {
                            e |= join;
                        }
                    } else {
                        bad = 1;
                    }
                }
                self.edges[i] = e;
                self.bad[i] = bad;
            }
        }
    }

    /// Core, crease or unknown for every candidate.
    fn classify(&mut self, o: &OrganizedConfig) {
        let (gw, gh) = (self.gw, self.gh);
        let k = o.normal_radius as usize + 1;
        let cos_t = o.crease_angle_deg.to_radians().cos();
        let nm = &self.normals;
        let (x, y, z) = (&self.x, &self.y, &self.z);
        // Some(true): a concave crease between a and b; Some(false): none; None: unknown.
        let crease = |a: usize, b: usize| -> Option<bool> {
            if !(nm.known(a) && nm.known(b)) {
                return None;
            }
            let (na, nb) = (nm.get(a), nm.get(b));
            let dot = na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2];
            if dot >= cos_t {
                return Some(false);
            }
            let d = [x[b] - x[a], y[b] - y[a], z[b] - z[a]];
            let conc = (na[0] - nb[0]) * d[0] + (na[1] - nb[1]) * d[1] + (na[2] - nb[2]) * d[2];
            Some(conc > 0.0)
        };
        let wk = self.work;
        for gv in wk.r0..wk.r1 {
            self.class[gv * gw + wk.c0..gv * gw + wk.c1].fill(NONE);
        }
        let bb = self.bbox;
        for gv in bb.r0..bb.r1 {
            for gu in bb.c0..bb.c1 {
                let i = gv * gw + gu;
                if self.flag[i] & ABOVE == 0 {
                    continue;
                }
                let e = self.edges[i];
                let horiz = if gu >= k
                    && gu + k < gw
                    && e & CONT_RIGHT != 0
                    && self.edges[i - 1] & CONT_RIGHT != 0
                {
                    crease(i - k, i + k)
                } else {
                    None
                };
                let vert = if gv >= k
                    && gv + k < gh
                    && e & CONT_DOWN != 0
                    && self.edges[i - gw] & CONT_DOWN != 0
                {
                    crease(i - k * gw, i + k * gw)
                } else {
                    None
                };
                self.class[i] = match (horiz, vert) {
                    (Some(true), _) | (_, Some(true)) => {
                        // which of the two surfaces the pixel lies on: the one whose tangent
                        // plane (at the sample r + 1 pixels away) it is nearer to
                        let (a, b) = if horiz == Some(true) {
                            (i - k, i + k)
                        } else {
                            (i - k * gw, i + k * gw)
                        };
                        let dist = |j: usize| {
                            let n = nm.get(j);
                            (n[0] * (x[i] - x[j]) + n[1] * (y[i] - y[j]) + n[2] * (z[i] - z[j]))
                                .abs()
                        };
                        self.side[i] = if dist(a) <= dist(b) { a } else { b } as u32;
                        CREASE
                    }
                    (Some(false), Some(false)) => CORE,
                    _ => UNKNOWN,
                };
            }
        }
    }

    /// Clusters from the regions, with their full-resolution pixels.
    fn assemble<S: Pixels>(
        &mut self,
        src: S,
        s: usize,
        cfg: &SegmentConfig,
        support: Option<Support>,
    ) -> Vec<Cluster> {
        let o = &cfg.organized;
        let (w, h) = src.size();
        let (gw, gh) = (self.gw, self.gh);
        let nreg = self.regions.sizes.len();
        let mut clusters: Vec<Cluster> = self
            .regions
            .sizes
            .iter()
            .map(|&sz| Cluster {
                id: 0,
                points: Vec::with_capacity(sz as usize),
                colors: Vec::with_capacity(sz as usize),
                pixels: 0,
                indices: Vec::with_capacity(sz as usize * s * s),
                centroid: [0.0; 3],
                min: [f32::INFINITY; 3],
                max: [f32::NEG_INFINITY; 3],
            })
            .collect();
        let label = &self.regions.label;
        let bb = self.bbox;
        for gv in bb.r0..bb.r1 {
            for gu in bb.c0..bb.c1 {
                let i = gv * gw + gu;
                let l = label[i];
                if l == 0 {
                    continue;
                }
                let c = &mut clusters[l as usize - 1];
                let p = [self.x[i], self.y[i], self.z[i]];
                c.points.push(p);
                c.colors.push(self.rgb[i]);
                for (a, &pa) in p.iter().enumerate() {
                    c.min[a] = c.min[a].min(pa);
                    c.max[a] = c.max[a].max(pa);
                }
            }
        }
        // full-resolution pixels: a pixel between working pixels takes the label of the
        // neighbouring working pixel nearest in depth (it must be valid, cropped, above the
        // plane and depth-continuous with it)
        let m = support.map(|s| s.coeffs);
        let (lo, hi) = (cfg.crop_min, cfg.crop_max);
        // per cell (the pixels between four working pixels) of a row of cells: none of its
        // corners labelled, all with one label, or mixed
        const EMPTY: u32 = 0;
        const MIXED: u32 = u32::MAX;
        let mut cells = vec![EMPTY; bb.c1 - bb.c0];
        for gv in bb.r0..bb.r1 {
            let gv1 = (gv + 1).min(gh - 1);
            for gu in bb.c0..bb.c1 {
                let gu1 = (gu + 1).min(gw - 1);
                let l0 = label[gv * gw + gu];
                let same = [gv * gw + gu1, gv1 * gw + gu, gv1 * gw + gu1]
                    .iter()
                    .all(|&c| label[c] == l0);
                cells[gu - bb.c0] = if same { l0 } else { MIXED };
            }
            for v in gv * s..(gv * s + s).min(h) {
                for gu in bb.c0..bb.c1 {
                    let cell = cells[gu - bb.c0];
                    if cell == EMPTY {
                        continue;
                    }
                    let us = gu * s..((gu + 1) * s).min(w);
                    if cell != MIXED {
                        // inside one region: its pixels join it if valid, on its surface and,
                        // like every candidate, in the crop box and above the plane (the box's
                        // or the plane's boundary may cross the cell)
                        let z0 = self.z[gv * gw + gu];
                        let t = jump(o, z0);
                        let idx = &mut clusters[cell as usize - 1].indices;
                        for u in us {
                            if let Some(p) = src.point(u, v) {
                                if (p[2] - z0).abs() < t
                                    && inside(&p, &lo, &hi)
                                    && m.is_none_or(|m| {
                                        m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3]
                                            > cfg.plane_distance
                                    })
                                {
                                    idx.push((v * w + u) as u32);
                                }
                            }
                        }
                        continue;
                    }
                    let gu1 = (gu + 1).min(gw - 1);
                    let gv1 = (gv + 1).min(gh - 1);
                    let corners = [gv * gw + gu, gv * gw + gu1, gv1 * gw + gu, gv1 * gw + gu1];
                    for u in us {
                        let Some(p) = src.point(u, v) else { continue };
                        if u % s == 0 && v % s == 0 {
                            // a working pixel itself
                            let l = label[corners[0]];
                            if l != 0 {
                                clusters[l as usize - 1].indices.push((v * w + u) as u32);
                            }
                            continue;
                        }
                        if !inside(&p, &lo, &hi) {
                            continue;
                        }
                        if let Some(m) = m {
                            if m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3] <= cfg.plane_distance
                            {
                                continue;
                            }
                        }
                        let mut best = (0u32, jump(o, p[2]));
                        for &c in &corners {
                            let l = label[c];
                            let d = (self.z[c] - p[2]).abs();
                            if l != 0 && d < best.1 {
                                best = (l, d);
                            }
                        }
                        if best.0 != 0 {
                            clusters[best.0 as usize - 1]
                                .indices
                                .push((v * w + u) as u32);
                        }
                    }
                }
            }
        }
        // size bounds, largest first
        let mut order: Vec<usize> = (0..nreg)
            .filter(|&k| {
                let n = clusters[k].indices.len() as u32;
                n >= o.min_pixels && n <= o.max_pixels
            })
            .collect();
        order.sort_by_key(|&k| (std::cmp::Reverse(clusters[k].indices.len()), k));
        let mut slots: Vec<Option<Cluster>> = clusters.into_iter().map(Some).collect();
        let mut kept = Vec::with_capacity(order.len());
        for (rank, &k) in order.iter().enumerate() {
            let Some(mut c) = slots[k].take() else {
                continue;
            };
            c.id = rank as u32 + 1;
            c.pixels = c.indices.len() as u32;
            let mut sum = [0f64; 3];
            for p in &c.points {
                for a in 0..3 {
                    sum[a] += p[a] as f64;
                }
            }
            let n = c.points.len().max(1) as f64;
            c.centroid = [
                (sum[0] / n) as f32,
                (sum[1] / n) as f32,
                (sum[2] / n) as f32,
            ];
            for &i in &c.indices {
                self.full[i as usize] = c.id;
            }
            self.written.extend_from_slice(&c.indices);
            kept.push(c);
        }
        kept
    }
}
