//! The organized, edge-aware segmentation (`segment.method = "organized"`, the default).
//!
//! Euclidean clusters merge objects that touch; on the organized image the sensor itself says
//! where one surface ends: a depth discontinuity, or a concave crease where two surfaces meet.
//! Stages (each its own `tracing` span):
//!
//! 1. **points** — ([`working`]) the working image: every `stride`-th pixel of every
//!    `stride`-th row, back-projected ([`pixels`]), with validity and the crop box;
//! 2. **plane** — the support surface only ([`support`]), from a sparse sample of the
//!    working image; candidates (counted in **points**) are the valid pixels in the crop
//!    box more than `plane_distance` above it;
//! 3. **normals** — ([`normals`]) from (2r+1)² windows that hold one surface;
//! 4. **edges** — ([`edges`]) neighbours join when their depths differ by less than
//!    `depth_jump_base + depth_jump_quad·z²` (and, optionally, their colours by less than
//!    `colour_edge`). A candidate lies on a concave crease when the normals n₁, n₂ at r+1
//!    pixels on either side (windows that do not reach it) differ by more than
//!    `crease_angle_deg` and bend towards each other, (n₁ − n₂)·(p₂ − p₁) > 0; crease pixels
//!    and those whose normals are unknown are *band*, the rest *core*;
//! 5. **regions** — ([`regions`]) core pixels joined in one union-find pass, band
//!    pixels shared out to the nearest region, small pieces attached to their neighbour;
//!    Then the segment-level cues that are switched on ([`cues`]: convex folds, curved
//!    creases, occluded pieces, handles, colour boundaries) join or split whole regions;
//! 6. **cluster** — ([`assemble`]) each region's pixels at full resolution (a pixel between working pixels
//!    takes the label of the neighbouring working pixel nearest to it in depth, if it is
//!    itself valid, in the crop box, above the plane and depth-continuous with it), size
//!    bounds, clusters numbered largest first.

use crate::config::SegmentConfig;
use crate::pipeline::Cluster;
pub use cues::CueCounts;
use cues::Cues;
use edges::Edges;
use normals::Normals;
use pixels::Pixels;
pub(crate) use pixels::{CloudPixels, DepthPixels, Source};
use regions::{Regions, CREASE};
use std::time::Instant;
use support::{Support, SupportFinder};
use working::WorkImage;

mod assemble;
pub mod cues;
mod edges;
pub mod normals;
mod pixels;
pub mod regions;
pub mod support;
mod working;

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
pub(crate) struct OrganizedResult {
    pub clusters: Vec<Cluster>,
    pub support: Option<Support>,
    pub times: Times,
    /// Valid pixels (full resolution).
    pub valid: u32,
    /// Working pixels, cropped ones, and candidates above the plane.
    pub working: u32,
    pub cropped: u32,
    pub candidates: u32,
    /// What the segment-level cues did.
    pub cues: CueCounts,
}

/// The organized segmenter's buffers (kept between frames).
#[derive(Debug, Default)]
pub(crate) struct Organized {
    img: WorkImage,
    edges: Edges,
    support: SupportFinder,
    normals: Normals,
    regions: Regions,
    cues: Cues,
    /// Cluster id of every full-resolution pixel of the last frame (0 = none).
    pub full: Vec<u32>,
    written: Vec<u32>,
}

fn ms(t: Instant) -> f64 {
    t.elapsed().as_secs_f64() * 1e3
}

impl Organized {
    /// Segment one organized frame.
    pub fn run(&mut self, src: Source<'_>, cfg: &SegmentConfig, seed: u64) -> OrganizedResult {
        match src {
            Source::Depth(d) => self.run_on(d, cfg, seed),
            Source::Cloud(c) => self.run_on(c, cfg, seed),
        }
    }

    fn run_on<S: Pixels>(&mut self, src: S, cfg: &SegmentConfig, seed: u64) -> OrganizedResult {
        let o = &cfg.organized;
        let s = o.stride.max(1) as usize;
        let r = o.normal_radius as usize;
        let (w, h) = src.size();
        let mut out = OrganizedResult::default();
        for &i in &self.written {
            self.full[i as usize] = 0;
        }
        self.written.clear();
        self.full.resize(w * h, 0);

        // 1. the working image (points, validity, crop box), the support plane from a sparse
        // sample of it, then the candidates above the plane
        let t = Instant::now();
        let mut counts = working::Counts::default();
        {
            let _s = tracing::debug_span!("points").entered();
            if self.img.build(src, s, cfg, &mut counts) {
                self.edges.resize(self.img.gw * self.img.gh);
            }
        }
        let mut points_ms = ms(t);
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("plane").entered();
            if !self.img.sample_support_here(s, &mut self.support) {
                WorkImage::sample_support(src, cfg, &mut self.support);
            }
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
            self.img.candidates(src, s, cfg, out.support, &mut counts);
            out.working = (self.img.gw * self.img.gh) as u32;
            out.valid = counts.valid;
            out.cropped = counts.cropped;
            out.candidates = counts.candidates;
        }
        points_ms += ms(t);
        out.times.points = points_ms;
        if out.candidates == 0 {
            self.regions.clear();
            return out;
        }

        // 2. edges and normals, around the candidates only
        let (gw, gh) = (self.img.gw, self.img.gh);
        let bbox = self.img.bbox;
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("normals").entered();
            // normals are read r + 1 pixels beyond the candidates, and their windows reach
            // r further
            self.edges.mark(&self.img, bbox.grow(2 * r + 2, gw, gh), o);
            // the normals the crease test reads: r + 1 pixels left, right, above and below
            // each candidate
            let want = bbox.grow(r + 1, gw, gh);
            self.edges.mark_needed(&self.img, want, r + 1);
            let img = &self.img;
            self.normals.compute(
                gw,
                gh,
                &img.x,
                &img.y,
                &img.z,
                &self.edges.bad,
                r,
                want,
                &self.edges.need,
                o.shifted_normals,
            );
        }
        out.times.normals = ms(t);

        // 3. core and band
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("edges").entered();
            self.edges.classify(&self.img, &self.normals, o);
        }
        out.times.edges = ms(t);

        // 4. regions
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("regions").entered();
            let min_grid = (o.min_pixels as usize).div_ceil(s * s) as u32;
            let e = &self.edges;
            self.regions.run(
                gw,
                gh,
                bbox,
                &e.class,
                &e.edges,
                min_grid.max(1),
                o.crease_boundary_fraction,
            );
            // the growth splits a crease band down its middle; each crease pixel goes to the
            // region of the surface it lies on instead
            for gv in bbox.r0..bbox.r1 {
                for i in gv * gw + bbox.c0..gv * gw + bbox.c1 {
                    if e.class[i] == CREASE && self.regions.label[i] != 0 {
                        let l = self.regions.label[e.side[i] as usize];
                        if l != 0 {
                            self.regions.relabel(i, l);
                        }
                    }
                }
            }
        }
        // the segment-level cues (none on: the regions stay as they are)
        if cues::any(o) {
            let _s = tracing::debug_span!("cues").entered();
            let focal = Pixels::focal(&src);
            self.cues.run(
                &self.img,
                &self.edges,
                &self.normals,
                o,
                &mut self.regions,
                bbox,
                focal,
                Pixels::has_color(&src),
                out.support.map(|s| s.coeffs),
                cfg.plane_distance,
            );
            out.cues = self.cues.counts;
        }
        out.times.regions = ms(t);

        // 5. clusters at full resolution
        let t = Instant::now();
        {
            let _s = tracing::debug_span!("cluster").entered();
            out.clusters = assemble::assemble(
                &self.img,
                &self.regions,
                src,
                s,
                cfg,
                out.support,
                &mut self.full,
                &mut self.written,
            );
        }
        out.times.cluster = ms(t);
        out
    }
}
