//! The **points** stage of the organized method: the working image (every `stride`-th pixel
//! of every `stride`-th row, back-projected) with its validity, the crop box and the
//! candidates (cropped pixels more than `plane_distance` above the support), plus the sparse
//! sample the support plane is fitted to.

use super::normals::Rect;
use super::pixels::Pixels;
use super::support::{Support, SupportFinder};
use crate::config::{OrganizedConfig, SegmentConfig};
use crate::pipeline::crop::inside;
use crate::pipeline::plane::signed_distance;
use crate::pipeline::reset;

/// Flag bits of a working pixel.
pub const VALID: u8 = 1;
pub const CROP: u8 = 2;
pub const ABOVE: u8 = 4;

/// Support-plane samples: about one full-resolution pixel in this many along each axis.
const SAMPLE_STEP_PX: u32 = 8;

/// Largest depth difference of two neighbouring pixels on one surface at depth `z`.
#[inline]
pub fn jump(o: &OrganizedConfig, z: f32) -> f32 {
    o.depth_jump_base + o.depth_jump_quad * z * z
}

/// Counts of one working image.
#[derive(Debug, Default, Clone, Copy)]
pub struct Counts {
    /// Valid, cropped and candidate working pixels.
    pub valid: u32,
    pub cropped: u32,
    pub candidates: u32,
}

/// The working image (kept between frames).
#[derive(Debug, Default)]
pub struct WorkImage {
    /// Size in working pixels.
    pub gw: usize,
    pub gh: usize,
    /// Coordinates (zeros where invalid).
    pub x: Vec<f32>,
    pub y: Vec<f32>,
    pub z: Vec<f32>,
    /// Colours of the candidates.
    pub rgb: Vec<[u8; 3]>,
    /// VALID | CROP | ABOVE per pixel.
    pub flag: Vec<u8>,
    /// The candidates' bounding box (empty without candidates).
    pub bbox: Rect,
}

impl WorkImage {
    /// The point of working pixel `i`.
    #[inline(always)]
    pub fn point(&self, i: usize) -> [f32; 3] {
        [self.x[i], self.y[i], self.z[i]]
    }

    /// True if working pixel `i` is a candidate (valid, cropped, above the support).
    #[inline(always)]
    pub fn candidate(&self, i: usize) -> bool {
        self.flag[i] & ABOVE != 0
    }

    /// Fill `finder` with the cropped valid pixels on a sparse grid.
    pub fn sample_support<S: Pixels>(src: S, cfg: &SegmentConfig, finder: &mut SupportFinder) {
        let (w, h) = src.size();
        let step = SAMPLE_STEP_PX as usize;
        finder.clear();
        for v in (0..h).step_by(step) {
            for u in (0..w).step_by(step) {
                if let Some(p) = src.point(u, v) {
                    if inside(&p, &cfg.organized.crop_min, &cfg.organized.crop_max) {
                        finder.push(p);
                    }
                }
            }
        }
    }

    /// Fill the working image at stride `s`: points, validity, crop box, candidates (above
    /// the support, or every cropped pixel without one) and their colours and bounding box.
    /// Returns true when the image size changed (other per-pixel buffers must follow).
    pub fn build<S: Pixels>(
        &mut self,
        src: S,
        s: usize,
        cfg: &SegmentConfig,
        support: Option<Support>,
        out: &mut Counts,
    ) -> bool {
        let (w, h) = src.size();
        let (gw, gh) = (w.div_ceil(s), h.div_ceil(s));
        let n = gw * gh;
        let resized = (self.gw, self.gh) != (gw, gh) || self.x.len() != n;
        if resized {
            self.gw = gw;
            self.gh = gh;
            for v in [&mut self.x, &mut self.y, &mut self.z] {
                reset(v, n, 0.0);
            }
            reset(&mut self.rgb, n, [0, 0, 0]);
            reset(&mut self.flag, n, 0);
        }
        let (lo, hi) = (cfg.organized.crop_min, cfg.organized.crop_max);
        let dist = cfg.plane_distance;
        let (mut valid, mut cropped, mut cand) = (0u32, 0u32, 0u32);
        let mut bb = Rect {
            c0: usize::MAX,
            c1: 0,
            r0: usize::MAX,
            r1: 0,
        };
        // without a support every cropped pixel is a candidate: a plane nothing is above
        let m = support.map_or([0.0, 0.0, 0.0, f32::INFINITY], |s| s.coeffs);
        for gv in 0..gh {
            let v = gv * s;
            let row = gv * gw..(gv + 1) * gw;
            // (a) gather the row's points (strided reads of the input)
            let xs = &mut self.x[row.clone()];
            let ys = &mut self.y[row.clone()];
            let zs = &mut self.z[row.clone()];
            let flags = &mut self.flag[row.clone()];
            src.gather_row(v, s, xs, ys, zs);
            // (b) validity, crop box and support test on contiguous arrays: no branches, so
            // the compiler runs it several pixels at a time
            let (mut nv, mut nc, mut na) = (0u32, 0u32, 0u32);
            for (((x, y), z), f) in xs
                .iter_mut()
                .zip(ys.iter_mut())
                .zip(zs.iter_mut())
                .zip(flags.iter_mut())
            {
                let (px, py, pz) = (*x, *y, *z);
                let ok = S::valid_point(px, py, pz);
                let crop = ok
                    & (px >= lo[0])
                    & (px <= hi[0])
                    & (py >= lo[1])
                    & (py <= hi[1])
                    & (pz >= lo[2])
                    & (pz <= hi[2]);
                let above = crop & (signed_distance(&m, [px, py, pz]) > dist);
                *f = (ok as u8 * VALID) | (crop as u8 * CROP) | (above as u8 * ABOVE);
                // later stages read an invalid pixel's coordinates as zeros
                *x = if ok { px } else { 0.0 };
                *y = if ok { py } else { 0.0 };
                *z = if ok { pz } else { 0.0 };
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
        *out = Counts {
            valid,
            cropped,
            candidates: cand,
        };
        resized
    }
}
