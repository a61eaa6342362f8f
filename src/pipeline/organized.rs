//! The organized, edge-aware segmentation (`segment.method = "organized"`, the default).
//!
//! Euclidean clusters merge objects that touch; on the organized image the sensor itself says
//! where one surface ends: a depth discontinuity, or a concave crease where two surfaces meet.
//! Stages (each its own `tracing` span):
//!
//! 1. **points** — the working image: every `stride`-th pixel of every `stride`-th row,
//!    back-projected, with validity and the crop box;
//! 2. **plane** — the support surface only ([`super::support`]); candidates are the valid
//!    pixels in the crop box more than `plane_distance` above it;
//! 3. **normals** — ([`super::normals`]) from (2r+1)² windows that hold one surface;
//! 4. **edges** — neighbours join when their depths differ by less than
//!    `depth_jump_base + depth_jump_quad·z²` (and, optionally, their colours by less than
//!    `colour_edge`). A candidate lies on a concave crease when the normals n₁, n₂ at r+1
//!    pixels on either side (windows that do not reach it) differ by more than
//!    `crease_angle_deg` and bend towards each other, (n₁ − n₂)·(p₂ − p₁) > 0; crease pixels
//!    and those whose normals are unknown are *band*, the rest *core*;
//! 5. **regions** — ([`super::regions`]) core pixels joined in one union-find pass, band
//!    pixels shared out to the nearest region, small pieces attached to their neighbour;
//! 6. **cluster** — each region's pixels at full resolution (a pixel between working pixels
//!    takes the label of the neighbouring working pixel nearest to it in depth, if it is
//!    itself valid, in the crop box, above the plane and depth-continuous with it), size
//!    bounds, clusters numbered largest first.

use super::normals::Normals;
use super::regions::{Regions, CORE, CREASE, JOIN_DOWN, JOIN_RIGHT, NONE, UNKNOWN};
use super::support::{Support, SupportFinder};
use super::Cluster;
use crate::config::{OrganizedConfig, SegmentConfig};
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
const SAMPLE_STEP_PX: u32 = 4;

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
    /// An organized cloud (metres; invalid points have a non-finite coordinate).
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

    /// The point at pixel (u, v), if valid.
    #[inline]
    fn point(&self, u: usize, v: usize) -> Option<[f32; 3]> {
        match *self {
            Source::Depth {
                depth,
                width,
                tab_x,
                tab_y,
                ..
            } => {
                let d = depth[v * width + u];
                if d == 0 {
                    return None;
                }
                let z = d as f32 * 0.001;
                Some([z * tab_x[u], z * tab_y[v], z])
            }
            Source::Cloud { points, width, .. } => {
                let p = points[v * width + u];
                (p[0].is_finite() && p[1].is_finite() && p[2].is_finite() && p[2] > 0.0)
                    .then_some(p)
            }
        }
    }

    #[inline]
    fn color(&self, i: usize) -> [u8; 3] {
        match *self {
            Source::Depth { color, .. } => match color {
                Some(c) => [c[3 * i], c[3 * i + 1], c[3 * i + 2]],
                None => [0, 0, 0],
            },
            Source::Cloud { colors, .. } => colors.get(i).copied().unwrap_or([0, 0, 0]),
        }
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
    /// CONT_* and JOIN_* bits per working pixel.
    edges: Vec<u8>,
    /// Invalid or discontinuous, for the normals' windows.
    bad: Vec<u8>,
    class: Vec<u8>,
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

impl Organized {
    /// Segment one organized frame.
    pub fn run(&mut self, src: Source<'_>, cfg: &SegmentConfig, seed: u64) -> Output {
        let o = &cfg.organized;
        let s = o.stride.max(1) as usize;
        let (w, h) = src.size();
        let mut out = Output::default();
        for &i in &self.written {
            self.full[i as usize] = 0;
        }
        self.written.clear();
        self.full.resize(w * h, 0);

        // 1. working image, crop box, support samples
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("points").entered();
            self.build(src, s, cfg, &mut out);
        }
        out.times.points = ms(t);

        // 2. support plane and candidates
        let t = Instant::now();
        let (rows_lo, rows_hi) = {
            let _s = tracing::debug_span!("plane").entered();
            out.support = self.support.find(
                cfg.plane_distance,
                cfg.plane_iterations,
                o.support_max_tilt_deg,
                seed,
            );
            self.mark_candidates(out.support, cfg.plane_distance, &mut out)
        };
        out.times.plane = ms(t);
        if out.candidates == 0 {
            return out;
        }

        // 3. edges and normals
        let r = o.normal_radius as usize;
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("normals").entered();
            self.mark_edges(o);
            // normals are read up to r + 1 rows beyond the candidates
            let lo = rows_lo.saturating_sub(r + 1);
            let hi = (rows_hi + r + 2).min(self.gh);
            self.normals.compute(
                self.gw,
                self.gh,
                &self.x,
                &self.y,
                &self.z,
                &self.bad,
                r,
                lo..hi,
            );
        }
        out.times.normals = ms(t);

        // 4. core and band
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("edges").entered();
            self.classify(o, rows_lo..rows_hi + 1);
        }
        out.times.edges = ms(t);

        // 5. regions
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("regions").entered();
            let min_grid = (o.min_pixels as usize).div_ceil(s * s) as u32;
            self.regions.run(
                self.gw,
                self.gh,
                &self.class,
                &self.edges,
                min_grid.max(1),
                o.crease_boundary_fraction,
            );
        }
        out.times.regions = ms(t);

        if let Ok(d) = std::env::var("XTIOND_DEBUG_DUMP") {
            let mut b: Vec<u8> = Vec::new();
            b.extend_from_slice(&(self.gw as u32).to_le_bytes());
            b.extend_from_slice(&(self.gh as u32).to_le_bytes());
            b.extend_from_slice(&self.class);
            b.extend_from_slice(&self.edges);
            for l in &self.regions.label {
                b.extend_from_slice(&l.to_le_bytes());
            }
            let _ = std::fs::write(d, b);
        }
        // 6. clusters at full resolution
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("cluster").entered();
            out.clusters = self.assemble(src, s, cfg, out.support);
        }
        out.times.cluster = ms(t);
        out
    }

    /// Fill the working image and the support samples.
    fn build(&mut self, src: Source<'_>, s: usize, cfg: &SegmentConfig, out: &mut Output) {
        let (w, h) = src.size();
        let (gw, gh) = (w.div_ceil(s), h.div_ceil(s));
        let n = gw * gh;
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
        self.support.clear();
        let step = (SAMPLE_STEP_PX as usize / s).max(1);
        let (lo, hi) = (cfg.crop_min, cfg.crop_max);
        let (mut valid, mut cropped) = (0u32, 0u32);
        for gv in 0..gh {
            let v = gv * s;
            for gu in 0..gw {
                let u = gu * s;
                let Some(p) = src.point(u, v) else { continue };
                let i = gv * gw + gu;
                self.x[i] = p[0];
                self.y[i] = p[1];
                self.z[i] = p[2];
                self.rgb[i] = src.color(v * w + u);
                valid += 1;
                let inside = (0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a]);
                self.flag[i] = if inside { VALID | CROP } else { VALID };
                if inside {
                    cropped += 1;
                    if gu % step == 0 && gv % step == 0 {
                        self.support.push(p);
                    }
                }
            }
        }
        out.working = n as u32;
        out.valid = valid;
        out.cropped = cropped;
    }

    /// Mark the candidates (cropped, above the plane); returns their first and last row.
    fn mark_candidates(
        &mut self,
        support: Option<Support>,
        distance: f32,
        out: &mut Output,
    ) -> (usize, usize) {
        let (mut lo, mut hi) = (usize::MAX, 0usize);
        let mut count = 0u32;
        let m = support.map(|s| s.coeffs);
        for gv in 0..self.gh {
            for gu in 0..self.gw {
                let i = gv * self.gw + gu;
                if self.flag[i] & CROP == 0 {
                    continue;
                }
                let above = match m {
                    Some(m) => {
                        m[0] * self.x[i] + m[1] * self.y[i] + m[2] * self.z[i] + m[3] > distance
                    }
                    None => true,
                };
                if above {
                    self.flag[i] |= ABOVE;
                    count += 1;
                    lo = lo.min(gv);
                    hi = hi.max(gv);
                }
            }
        }
        out.candidates = count;
        (lo, hi)
    }

    /// Depth continuity and joinability of every pixel with its right and lower neighbours,
    /// and the normals' bad mask.
    fn mark_edges(&mut self, o: &OrganizedConfig) {
        let (gw, gh) = (self.gw, self.gh);
        let n = gw * gh;
        self.edges.clear();
        self.edges.resize(n, 0);
        self.bad.clear();
        self.bad.resize(n, 0);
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
        for gv in 0..gh {
            for gu in 0..gw {
                let i = gv * gw + gu;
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
                    let t = jump(o, zi.max(zj));
                    let dz = zj - zi;
                    // one surface: a small step, or a steep surface (seen at a grazing
                    // angle) whose slope on each side predicts the step, within the noise
                    // plus one working pixel of the sensor's lateral uncertainty
                    let continuous = dz.abs() < t || {
                        let (a, b) = (i - SLOPE_RUN * step, j + SLOPE_RUN * step);
                        before && after && self.flag[a] & self.flag[b] & VALID != 0 && {
                            let ga = (zi - self.z[a]) / SLOPE_RUN as f32;
                            let gb = (self.z[b] - zj) / SLOPE_RUN as f32;
                            (dz - ga).abs() < t + ga.abs() && (dz - gb).abs() < t + gb.abs()
                        }
                    };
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

    /// Core or band for every candidate in `rows`.
    fn classify(&mut self, o: &OrganizedConfig, rows: std::ops::Range<usize>) {
        let (gw, gh) = (self.gw, self.gh);
        self.class.clear();
        self.class.resize(gw * gh, NONE);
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
        for gv in rows.start..rows.end.min(gh) {
            for gu in 0..gw {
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
                    (Some(true), _) | (_, Some(true)) => CREASE,
                    (Some(false), Some(false)) => CORE,
                    _ => UNKNOWN,
                };
            }
        }
    }

    /// Clusters from the regions, with their full-resolution pixels.
    fn assemble(
        &mut self,
        src: Source<'_>,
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
        for (i, &l) in label.iter().enumerate() {
            if l == 0 {
                continue;
            }
            let c = &mut clusters[l as usize - 1];
            let p = [self.x[i], self.y[i], self.z[i]];
            c.points.push(p);
            c.colors.push(self.rgb[i]);
            for a in 0..3 {
                c.min[a] = c.min[a].min(p[a]);
                c.max[a] = c.max[a].max(p[a]);
            }
        }
        // full-resolution pixels
        if s == 1 {
            for (i, &l) in label.iter().enumerate() {
                if l != 0 {
                    clusters[l as usize - 1].indices.push(i as u32);
                }
            }
        } else {
            let m = support.map(|s| s.coeffs);
            let (lo, hi) = (cfg.crop_min, cfg.crop_max);
            for v in 0..h {
                let gv = v / s;
                let gv1 = (gv + 1).min(gh - 1);
                for gu in 0..gw {
                    let gu1 = (gu + 1).min(gw - 1);
                    let corners = [gv * gw + gu, gv * gw + gu1, gv1 * gw + gu, gv1 * gw + gu1];
                    if corners.iter().all(|&c| label[c] == 0) {
                        continue;
                    }
                    for u in gu * s..((gu + 1) * s).min(w) {
                        let Some(p) = src.point(u, v) else { continue };
                        if !(0..3).all(|a| p[a] >= lo[a] && p[a] <= hi[a]) {
                            continue;
                        }
                        if let Some(m) = m {
                            if m[0] * p[0] + m[1] * p[1] + m[2] * p[2] + m[3] <= cfg.plane_distance
                            {
                                continue;
                            }
                        }
                        let t = jump(o, p[2]);
                        let mut best = (0u32, t);
                        for &c in &corners {
                            let l = label[c];
                            if l == 0 {
                                continue;
                            }
                            let d = (self.z[c] - p[2]).abs();
                            if d < best.1 {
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
