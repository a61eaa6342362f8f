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

    /// Fill `finder` with the cropped valid pixels on a sparse grid (every
    /// `SAMPLE_STEP_PX`-th pixel of every `SAMPLE_STEP_PX`-th row), from the input.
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

    /// The same sample from this working image of stride `s`, when `s` divides the sample
    /// step (the sampled pixels are working pixels, already read and crop-tested, and in the
    /// cache; the input's are one cache line each); false otherwise (nothing sampled).
    pub fn sample_support_here(&self, s: usize, finder: &mut SupportFinder) -> bool {
        let step = SAMPLE_STEP_PX as usize;
        if s == 0 || !step.is_multiple_of(s) {
            return false;
        }
        let g = step / s;
        finder.clear();
        for gv in (0..self.gh).step_by(g) {
            for gu in (0..self.gw).step_by(g) {
                let i = gv * self.gw + gu;
                if self.flag[i] & CROP != 0 {
                    finder.push(self.point(i));
                }
            }
        }
        true
    }

    /// Fill the working image at stride `s`: points, validity and crop box (candidates come
    /// from [`WorkImage::candidates`], once the support is known). Returns true when the
    /// image size changed (other per-pixel buffers must follow).
    pub fn build<S: Pixels>(
        &mut self,
        src: S,
        s: usize,
        cfg: &SegmentConfig,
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
        let (mut valid, mut cropped) = (0u32, 0u32);
        for gv in 0..gh {
            let row = gv * gw..(gv + 1) * gw;
            // (a) gather the row's points (strided reads of the input)
            let xs = &mut self.x[row.clone()];
            let ys = &mut self.y[row.clone()];
            let zs = &mut self.z[row.clone()];
            let flags = &mut self.flag[row.clone()];
            src.gather_row(gv * s, s, xs, ys, zs);
            // (b) validity and crop box on contiguous arrays: no branches, so the compiler
            // runs it several pixels at a time
            let (mut nv, mut nc) = (0u32, 0u32);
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
                *f = (ok as u8 * VALID) | (crop as u8 * CROP);
                // later stages read an invalid pixel's coordinates as zeros
                *x = if ok { px } else { 0.0 };
                *y = if ok { py } else { 0.0 };
                *z = if ok { pz } else { 0.0 };
                nv += ok as u32;
                nc += crop as u32;
            }
            valid += nv;
            cropped += nc;
        }
        *out = Counts {
            valid,
            cropped,
            candidates: 0,
        };
        self.bbox = Rect::default();
        resized
    }

    /// The candidates of the image [`WorkImage::build`] filled (cropped pixels more than
    /// `plane_distance` above the support, or every cropped pixel without one), their colours
    /// and bounding box; their number into `out`.
    pub fn candidates<S: Pixels>(
        &mut self,
        src: S,
        s: usize,
        cfg: &SegmentConfig,
        support: Option<Support>,
        out: &mut Counts,
    ) {
        let (w, gw, gh) = (src.size().0, self.gw, self.gh);
        let dist = cfg.plane_distance;
        // without a support every cropped pixel is a candidate: a plane nothing is above
        let m = support.map_or([0.0, 0.0, 0.0, f32::INFINITY], |s| s.coeffs);
        let mut cand = 0u32;
        let mut bb = Rect {
            c0: usize::MAX,
            c1: 0,
            r0: usize::MAX,
            r1: 0,
        };
        for gv in 0..gh {
            let row = gv * gw..(gv + 1) * gw;
            let (xs, ys, zs) = (
                &self.x[row.clone()],
                &self.y[row.clone()],
                &self.z[row.clone()],
            );
            let flags = &mut self.flag[row.clone()];
            let mut na = 0u32;
            for (((&x, &y), &z), f) in xs.iter().zip(ys).zip(zs).zip(flags.iter_mut()) {
                let above = (*f & CROP != 0) & (signed_distance(&m, [x, y, z]) > dist);
                *f = (*f & !ABOVE) | (above as u8 * ABOVE);
                na += above as u32;
            }
            cand += na;
            if na == 0 {
                continue;
            }
            // the candidates' colours and the row's extent
            let v = gv * s;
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
        out.candidates = cand;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::organized::pixels::CloudPixels;

    #[test]
    fn the_support_sample_from_the_working_image_is_the_inputs() {
        // a 45 × 37 cloud (sizes no stride divides) with holes, some points outside the crop
        // box, z = 0 and non-finite coordinates
        let (w, h) = (45, 37);
        let points: Vec<[f32; 3]> = (0..w * h)
            .map(|i| match i % 7 {
                0 => [0.0, 0.0, 0.0],
                1 => [f32::NAN, 0.0, 1.0],
                2 => [0.1, 0.2, 9.0],
                _ => [
                    (i % w) as f32 * 0.01,
                    (i / w) as f32 * 0.01,
                    0.8 + (i % 5) as f32 * 0.01,
                ],
            })
            .collect();
        let src = CloudPixels {
            points: &points,
            colors: &[],
            width: w,
            height: h,
        };
        let mut cfg = SegmentConfig::default();
        cfg.organized.crop_max[2] = 2.0;
        let mut want = SupportFinder::default();
        WorkImage::sample_support(src, &cfg, &mut want);
        assert!(want.len() > 5, "{}", want.len());
        for s in 1..=8 {
            let mut img = WorkImage::default();
            img.build(src, s, &cfg, &mut Counts::default());
            let mut got = SupportFinder::default();
            let here = img.sample_support_here(s, &mut got);
            assert_eq!(
                here,
                (SAMPLE_STEP_PX as usize).is_multiple_of(s),
                "stride {s}"
            );
            if here {
                assert_eq!(got.sampled(), want.sampled(), "stride {s}");
            } else {
                assert!(got.is_empty(), "stride {s}");
            }
        }
    }
}
