//! **Segment-level cues** of the organized method: after the pixel rules have formed the
//! regions ([`super::regions`]), what whole regions and their boundaries say about which of
//! them are one object. Each cue is switched by its own key (`segment.organized.cue_*`, all
//! off: the regions are left exactly as the pixel rules made them):
//!
//! - [`folds`] — **convex folds** (`cue_convex_folds`): two regions that meet, depth-
//!   continuously, at a convex fold are one object (two faces of a box, a cup's rim between its
//!   outside and its inside). Separate objects touch at concave grooves, never at convex folds.
//! - [`folds`] — **curved creases** (`cue_curved_creases`): a concave boundary whose two sides
//!   are themselves concave, bending at the rate of one curved surface, is the inside of a bowl
//!   or a cup that the crease test cut up, not two surfaces meeting.
//! - [`occlusion`] — **occluded pieces** (`cue_occluded_pieces`): two flat regions in one plane,
//!   of alike colour, with only nearer surfaces between them in the image, are the pieces of one
//!   surface that an object in front cuts in two; and (`cue_occluded_faces`) two regions
//!   each seen at the same two faces of a box, face by face in one plane, are one box whose
//!   middle an object in front hides.
//! - [`rims`] — **rims** (`cue_rims`): a region behind its neighbour along their boundary
//!   and inside its neighbour's outline in the image is the inside of an open object (a cup,
//!   a bowl) seen over its rim.
//! - [`handles`] — **handles** (`cue_handles`): a thin region whose only neighbour is one
//!   region, which it meets at two or more separate places, is a part of it (a mug's handle).
//! - [`enclosed`] — **enclosed pieces** (`cue_enclosed`): regions seen within one region's
//!   outline, bounded by it and not in front of it, are part of it (a cup's floor cut from
//!   its inside wall by a crease).
//! - [`colour`] — **colour boundaries** (`cue_colour_split`): a region that a strong colour
//!   boundary cuts in two parts, each more convex in the image than their union, is two objects
//!   side by side (no depth step, no crease between them).
//!
//! A cue that cannot be computed on a frame (no colour image; no known normals on either
//! side of a boundary) leaves the regions to the geometric rules and is counted in
//! [`CueCounts`]; it never fails the frame.

use super::edges::Edges;
use super::normals::{Normals, Rect};
use super::regions::{Regions, JOIN_DOWN, JOIN_RIGHT};
use super::working::{jump, WorkImage, VALID};
use crate::config::OrganizedConfig;

mod colour;
mod enclosed;
mod folds;
mod handles;
mod hull;
mod occlusion;
mod rims;

/// What the cues did on one frame.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, serde::Serialize)]
pub struct CueCounts {
    /// Region pairs joined across a convex fold.
    pub convex_folds: u32,
    /// Region pairs joined across a curved (not creased) concave boundary.
    pub curved_creases: u32,
    /// Region pairs joined as pieces of one occluded surface.
    pub occluded_pieces: u32,
    /// Insides joined to the outsides whose rims enclose them.
    pub rims: u32,
    /// Thin regions joined to the region they hang from.
    pub handles: u32,
    /// Regions joined to the region whose outline encloses them.
    pub enclosed: u32,
    /// Regions split at a colour boundary.
    pub colour_splits: u32,
    /// Depth-continuous region boundaries the normal cues could not judge (no known normal
    /// on one side): left to the geometric rules.
    pub unjudged_boundaries: u32,
    /// The colour cue was on but the frame has no colour, or no support plane to stand
    /// objects on: left to the geometric rules.
    pub no_colour: u32,
}

/// True when any cue is switched on.
pub fn any(o: &OrganizedConfig) -> bool {
    o.cue_convex_folds
        || o.cue_curved_creases
        || o.cue_occluded_pieces
        || o.cue_occluded_faces
        || o.cue_rims
        || o.cue_handles
        || o.cue_colour_split
        || o.cue_enclosed
}

/// One boundary edge between two regions: pixels `i` (of region `a`) and `j` (of `b`),
/// `j = i + 1` (`down == false`) or `j = i + gw`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct BoundaryEdge {
    pub a: u32,
    pub b: u32,
    pub i: u32,
    pub j: u32,
    pub down: bool,
    pub joinable: bool,
}

impl BoundaryEdge {
    pub fn key(&self) -> (u32, u32) {
        (self.a.min(self.b), self.a.max(self.b))
    }
}

/// Sums over one region's working pixels.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Stats {
    pub n: u32,
    /// Sums of x, y, z and of their products (xx, xy, xz, yy, yz, zz).
    pub s: [f64; 3],
    pub ss: [f64; 6],
    /// Sums of the colour channels and of their squares.
    pub rgb: [u64; 3],
    pub rgb2: [u64; 3],
    /// Sums of the pixel coordinates.
    pub su: u64,
    pub sv: u64,
    /// The pixel box: columns `c0..c1`, rows `r0..r1` (empty for no pixels).
    pub bbox: Rect,
}

impl Stats {
    /// Add a point of the run this holds (its pixel position is added by [`Stats::end_run`]).
    fn add_point(&mut self, p: [f32; 3], c: [u8; 3]) {
        let p = [p[0] as f64, p[1] as f64, p[2] as f64];
        self.n += 1;
        for a in 0..3 {
            self.s[a] += p[a];
            self.rgb[a] += c[a] as u64;
            self.rgb2[a] += c[a] as u64 * c[a] as u64;
        }
        self.ss[0] += p[0] * p[0];
        self.ss[1] += p[0] * p[1];
        self.ss[2] += p[0] * p[2];
        self.ss[3] += p[1] * p[1];
        self.ss[4] += p[1] * p[2];
        self.ss[5] += p[2] * p[2];
    }

    /// Add one pixel (its point, colour and position) to these sums.
    pub(crate) fn add_pixel(&mut self, p: [f32; 3], c: [u8; 3], u: usize, v: usize) {
        let first = self.n == 0;
        self.add_point(p, c);
        self.su += u as u64;
        self.sv += v as u64;
        self.bbox = if first {
            Rect {
                c0: u,
                c1: u + 1,
                r0: v,
                r1: v + 1,
            }
        } else {
            Rect {
                c0: self.bbox.c0.min(u),
                c1: self.bbox.c1.max(u + 1),
                r0: self.bbox.r0.min(v),
                r1: self.bbox.r1.max(v + 1),
            }
        };
    }

    /// The pixel box and coordinate sums of the run of `n` pixels this holds, from column
    /// `u0` in row `v` (consecutive columns: whole numbers, so the same sums as pixel by
    /// pixel).
    fn end_run(&mut self, u0: usize, v: usize) {
        let n = self.n as usize;
        if n == 0 {
            return;
        }
        self.bbox = Rect {
            c0: u0,
            c1: u0 + n,
            r0: v,
            r1: v + 1,
        };
        self.su = (n * u0 + n * (n - 1) / 2) as u64;
        self.sv = (n * v) as u64;
    }

    /// Add `o`'s sums to these (either may be empty).
    fn absorb(&mut self, o: &Stats) {
        if o.n == 0 {
            return;
        }
        *self = if self.n == 0 { *o } else { self.merged(o) };
    }

    pub fn merged(&self, o: &Stats) -> Stats {
        let mut m = *self;
        m.n += o.n;
        for a in 0..3 {
            m.s[a] += o.s[a];
            m.rgb[a] += o.rgb[a];
            m.rgb2[a] += o.rgb2[a];
        }
        for a in 0..6 {
            m.ss[a] += o.ss[a];
        }
        m.su += o.su;
        m.sv += o.sv;
        m.bbox = Rect {
            c0: m.bbox.c0.min(o.bbox.c0),
            c1: m.bbox.c1.max(o.bbox.c1),
            r0: m.bbox.r0.min(o.bbox.r0),
            r1: m.bbox.r1.max(o.bbox.r1),
        };
        m
    }

    pub fn centroid(&self) -> [f64; 3] {
        let n = self.n.max(1) as f64;
        [self.s[0] / n, self.s[1] / n, self.s[2] / n]
    }

    /// Mean colour and the summed variance of the three channels.
    pub fn colour(&self) -> ([f64; 3], f64) {
        let n = self.n.max(1) as f64;
        let m = [
            self.rgb[0] as f64 / n,
            self.rgb[1] as f64 / n,
            self.rgb[2] as f64 / n,
        ];
        let var: f64 = (0..3)
            .map(|a| (self.rgb2[a] as f64 / n - m[a] * m[a]).max(0.0))
            .sum();
        (m, var)
    }

    /// The least-squares plane: unit normal (towards the camera) and the RMS distance of the
    /// points from it; None for fewer than 3 points or a degenerate spread.
    pub fn plane(&self) -> Option<([f64; 3], f64)> {
        if self.n < 3 {
            return None;
        }
        let n = self.n as f64;
        let c = self.centroid();
        let cov = |k: usize, a: usize, b: usize| self.ss[k] / n - c[a] * c[b];
        let m = nalgebra::Matrix3::new(
            cov(0, 0, 0),
            cov(1, 0, 1),
            cov(2, 0, 2),
            cov(1, 0, 1),
            cov(3, 1, 1),
            cov(4, 1, 2),
            cov(2, 0, 2),
            cov(4, 1, 2),
            cov(5, 2, 2),
        );
        let (mut nv, least) = crate::pipeline::plane::least_axis(m)?;
        // towards the camera (at the origin): n . c < 0
        if nv[0] * c[0] + nv[1] * c[1] + nv[2] * c[2] > 0.0 {
            nv = [-nv[0], -nv[1], -nv[2]];
        }
        Some((nv, least.max(0.0).sqrt()))
    }

    /// Mean depth.
    pub fn z(&self) -> f32 {
        (self.s[2] / self.n.max(1) as f64) as f32
    }
}

/// What a cue reads of the frame.
pub(crate) struct Frame<'a> {
    pub img: &'a WorkImage,
    pub edges: &'a Edges,
    pub nm: &'a Normals,
    pub o: &'a OrganizedConfig,
    /// Region of every working pixel (0 = none).
    pub label: &'a [u32],
    /// The rectangle the regions were formed in.
    pub rect: Rect,
    pub stride: usize,
    /// Focal length (pixels of the input image), for sizes in metres.
    pub focal: f32,
    pub has_colour: bool,
    /// The support plane (`ax+by+cz+d = 0`, unit normal towards the camera), if any, and
    /// the distance above it from which pixels are candidates.
    pub support: Option<[f32; 4]>,
    pub plane_distance: f32,
}

impl Frame<'_> {
    /// The largest depth difference of neighbouring pixels on one surface at depth `z`.
    pub fn jump(&self, z: f32) -> f32 {
        jump(self.o, z)
    }

    /// The pixel `m` steps from `i` backwards (left or up) or forwards, if in the image.
    #[inline]
    pub fn step(&self, i: usize, down: bool, m: usize, forward: bool) -> Option<usize> {
        let (gw, gh) = (self.img.gw, self.img.gh);
        let (u, v) = (i % gw, i / gw);
        match (down, forward) {
            (false, false) => (u >= m).then(|| i - m),
            (false, true) => (u + m < gw).then(|| i + m),
            (true, false) => (v >= m).then(|| i - m * gw),
            (true, true) => (v + m < gh).then(|| i + m * gw),
        }
    }

    /// Metres per working pixel at depth `z`.
    pub fn pixel_size(&self, z: f32) -> f32 {
        self.stride as f32 * z / self.focal
    }
}

/// Union-find over region ids.
pub(crate) struct Merges {
    parent: Vec<u32>,
}

impl Merges {
    fn new(n: usize) -> Merges {
        Merges {
            parent: (0..=n as u32).collect(),
        }
    }

    pub fn find(&mut self, mut a: u32) -> u32 {
        while self.parent[a as usize] != a {
            let g = self.parent[self.parent[a as usize] as usize];
            self.parent[a as usize] = g;
            a = g;
        }
        a
    }

    /// Join `a` and `b`; true if they were apart.
    pub fn union(&mut self, a: u32, b: u32) -> bool {
        let (ra, rb) = (self.find(a), self.find(b));
        if ra == rb {
            return false;
        }
        let (lo, hi) = (ra.min(rb), ra.max(rb));
        self.parent[hi as usize] = lo;
        true
    }
}

/// The cues' buffers (kept between frames) and the counts of the last frame.
#[derive(Debug, Default)]
pub(crate) struct Cues {
    boundary: Vec<BoundaryEdge>,
    stats: Vec<Stats>,
    /// The pixels of each region, ascending.
    pixels: Vec<Vec<u32>>,
    map: Vec<u32>,
    pub counts: CueCounts,
}

impl Cues {
    /// Apply the cues that are on to `regions` (formed in `rect`).
    #[allow(clippy::too_many_arguments)]
    pub fn run(
        &mut self,
        img: &WorkImage,
        edges: &Edges,
        nm: &Normals,
        o: &OrganizedConfig,
        regions: &mut Regions,
        rect: Rect,
        focal: f32,
        has_colour: bool,
        support: Option<[f32; 4]>,
        plane_distance: f32,
    ) {
        self.counts = CueCounts::default();
        let nreg = regions.sizes.len();
        if !any(o) || nreg == 0 || rect.is_empty() {
            return;
        }
        let stride = o.stride.max(1) as usize;
        // an input without colour, or whose colours are all black, has none to go by
        let has_colour = has_colour
            && (rect.r0..rect.r1).any(|v| {
                let row = v * img.gw;
                (rect.c0..rect.c1).any(|u| img.candidate(row + u) && img.rgb[row + u] != [0; 3])
            });
        macro_rules! frame {
            () => {
                Frame {
                    img,
                    edges,
                    nm,
                    o,
                    label: &regions.label,
                    rect,
                    stride,
                    focal,
                    has_colour,
                    support,
                    plane_distance,
                }
            };
        }
        self.collect(&frame!(), nreg);
        // colour first: it splits regions, the other cues join them
        if o.cue_colour_split {
            if has_colour && support.is_some() {
                if let Some((labels, n)) = colour::split(&frame!(), &self.pixels) {
                    self.counts.colour_splits = (n - nreg) as u32;
                    regions.set_labels(rect, img.gw, &labels, n);
                }
            } else {
                self.counts.no_colour = 1;
            }
        }
        let nreg = regions.sizes.len();
        if !(o.cue_convex_folds
            || o.cue_curved_creases
            || o.cue_occluded_pieces
            || o.cue_occluded_faces
            || o.cue_rims
            || o.cue_handles
            || o.cue_enclosed)
            || nreg < 2
        {
            return;
        }
        let f = frame!();
        if self.counts.colour_splits > 0 {
            self.collect(&f, nreg);
        }
        let mut m = Merges::new(nreg);
        if o.cue_convex_folds || o.cue_curved_creases {
            let c = folds::join(&f, &self.boundary, &mut m);
            self.counts.convex_folds = c.convex;
            self.counts.curved_creases = c.curved;
            self.counts.unjudged_boundaries = c.unjudged;
        }
        if o.cue_occluded_pieces || o.cue_occluded_faces {
            self.counts.occluded_pieces =
                occlusion::join(&f, &self.stats, &self.pixels, &self.boundary, &mut m);
        }
        if o.cue_rims {
            self.counts.rims = rims::join(&f, &self.stats, &self.pixels, &self.boundary, &mut m);
        }
        if o.cue_handles {
            self.counts.handles = handles::join(&f, &self.stats, &self.boundary, &mut m);
        }
        if o.cue_enclosed {
            self.counts.enclosed =
                enclosed::join(&f, &self.stats, &self.pixels, &self.boundary, &mut m);
        }
        self.map.clear();
        self.map.push(0);
        for r in 1..=nreg as u32 {
            let root = m.find(r);
            self.map.push(root);
        }
        if self.map.iter().enumerate().any(|(r, &t)| r as u32 != t) {
            regions.remap(rect, img.gw, &self.map);
        }
    }

    /// Per-region sums and the boundary edges between regions, over `f.rect`; boundary
    /// edges come sorted by region pair.
    fn collect(&mut self, f: &Frame<'_>, nreg: usize) {
        let (gw, gh) = (f.img.gw, f.img.gh);
        self.stats.clear();
        self.stats.resize(nreg + 1, Stats::default());
        self.pixels.iter_mut().for_each(Vec::clear);
        self.pixels.resize(nreg + 1, Vec::new());
        self.boundary.clear();
        let r = f.rect;
        let lab = f.label;
        for v in r.r0..r.r1 {
            // the sums of the current run of one region's pixels, added to its region's at
            // the run's end
            let (mut run, mut run_of, mut run_u0) = (Stats::default(), 0u32, r.c0);
            for u in r.c0..r.c1 {
                let i = v * gw + u;
                let a = lab[i];
                if a != run_of {
                    run.end_run(run_u0, v);
                    self.stats[run_of as usize].absorb(&run);
                    (run, run_of, run_u0) = (Stats::default(), a, u);
                }
                if a == 0 {
                    continue;
                }
                self.pixels[a as usize].push(i as u32);
                run.add_point(f.img.point(i), f.img.rgb[i]);
                // the edges to the right and below (the image's last column and row have
                // none): mostly inside the region, so both labels are read first
                let right = if u + 1 < gw { lab[i + 1] } else { a };
                let below = if v + 1 < gh { lab[i + gw] } else { a };
                if right == a && below == a {
                    continue;
                }
                let e = f.edges.edges[i];
                for (b, j, down, bit) in [
                    (right, i + 1, false, JOIN_RIGHT),
                    (below, i + gw, true, JOIN_DOWN),
                ] {
                    if b != 0 && b != a {
                        self.boundary.push(BoundaryEdge {
                            a,
                            b,
                            i: i as u32,
                            j: j as u32,
                            down,
                            joinable: e & bit != 0,
                        });
                    }
                }
            }
            run.end_run(run_u0, v);
            self.stats[run_of as usize].absorb(&run);
        }
        // by region pair (the order within a pair does not matter to any cue)
        self.boundary
            .sort_unstable_by_key(|e| ((e.a.min(e.b) as u64) << 32) | e.a.max(e.b) as u64);
    }
}

/// The boundary edges of each region pair (`edges` sorted by pair).
pub(crate) fn pairs(edges: &[BoundaryEdge]) -> impl Iterator<Item = &[BoundaryEdge]> {
    edges.chunk_by(|x, y| x.key() == y.key())
}

/// True when working pixel `i` has a measured point.
#[inline]
pub(crate) fn valid(img: &WorkImage, i: usize) -> bool {
    img.flag[i] & VALID != 0
}
