//! The **edges** of the organized method: which neighbouring working pixels are one surface
//! (depth continuity, with the slope-predicted step for surfaces seen at a grazing angle, and
//! optionally colour), and which candidates lie on a concave crease (core, crease or unknown).

use super::normals::{Normals, Rect};
use super::regions::{CORE, CREASE, JOIN_DOWN, JOIN_RIGHT, NONE, UNKNOWN};
use super::working::{jump, WorkImage, ABOVE, VALID};
use crate::config::OrganizedConfig;
use crate::geometry::vec3::{dot, sub};
use crate::pipeline::reset;

/// Edge-flag bits: depth-continuous with the right / lower neighbour.
pub const CONT_RIGHT: u8 = 1;
pub const CONT_DOWN: u8 = 2;

/// Working pixels on each side from which a steep surface's slope is estimated.
const SLOPE_RUN: usize = 3;

/// Per-pixel edge buffers (kept between frames).
#[derive(Debug, Default)]
pub struct Edges {
    /// CONT_* and JOIN_* bits per working pixel (valid inside the work rectangle).
    pub edges: Vec<u8>,
    /// Not depth-continuous with the right or lower neighbour, for the normals' windows.
    pub bad: Vec<u8>,
    /// NONE, CORE, UNKNOWN or CREASE per pixel.
    pub class: Vec<u8>,
    /// Pixels whose normal the crease test reads.
    pub need: Vec<u8>,
    /// For crease pixels: the pixel on the side of the crease whose surface they lie on.
    pub side: Vec<u32>,
    /// The rectangle the edges were marked in (the candidates' box plus the normals' reach).
    pub work: Rect,
    /// One row's steps too large for the plain test (bit 1 right, bit 2 down).
    pending: Vec<u8>,
    /// Candidates judged no crease with a shifted normal, and the breadth-first queue that
    /// makes them core.
    weak: Vec<u32>,
    queue: Vec<u32>,
}

/// A candidate judged no crease with a shifted normal: core if it joins core (during
/// [`Edges::classify`] only).
const WEAK: u8 = 0x80;

impl Edges {
    /// Buffers for an image of `n` working pixels.
    pub fn resize(&mut self, n: usize) {
        reset(&mut self.edges, n, 0);
        reset(&mut self.bad, n, 0);
        reset(&mut self.class, n, NONE);
        reset(&mut self.side, n, 0);
        reset(&mut self.need, n, 0);
    }

    /// Depth continuity and joinability of every pixel of `work` with its right and lower
    /// neighbours, and the normals' bad mask.
    ///
    /// Row by row: first the plain test (both valid, the step below the one-surface jump) for
    /// every pixel at once, in passes without branches; then, only where both were valid and
    /// the step too large, the slope-predicted continuity of a surface seen at a grazing
    /// angle; then, with `colour_edge` on, the joins across a colour edge taken back.
    pub fn mark(&mut self, img: &WorkImage, work: Rect, o: &OrganizedConfig) {
        self.work = work;
        let (gw, gh) = (img.gw, img.gh);
        let (flag, z) = (&img.flag, &img.z);
        if work.is_empty() {
            return;
        }
        let colour = o.colour_edge > 0.0;
        let c2 = o.colour_edge * o.colour_edge;
        let similar = |a: [u8; 3], b: [u8; 3]| similar_colour(a, b, c2);
        // the slope rule for valid neighbours `i`, `j = i + step` (depths `zi`, `zj`) whose
        // step exceeds `t`: SLOPE_RUN pixels before `i` and after `j` (inside the image)
        // predict it within the noise plus one working pixel of lateral uncertainty
        let sloped = |zi: f32, zj: f32, i: usize, j: usize, step: usize, t: f32| {
            let (a, b) = (i - SLOPE_RUN * step, j + SLOPE_RUN * step);
            flag[a] & flag[b] & VALID != 0 && {
                let dz = zj - zi;
                let ga = (zi - z[a]) / SLOPE_RUN as f32;
                let gb = (z[b] - zj) / SLOPE_RUN as f32;
                (dz - ga).abs() < t + ga.abs() && (dz - gb).abs() < t + gb.abs()
            }
        };
        let (c0, c1) = (work.c0, work.c1);
        let n = c1 - c0;
        // pixels of the row with a right neighbour (the image's last column has none)
        let nr = if c1 == gw { n - 1 } else { n };
        reset(&mut self.pending, n, 0);
        let (edges, bads, pending) = (&mut self.edges, &mut self.bad, &mut self.pending);
        for gv in work.r0..work.r1 {
            let row = gv * gw;
            let down = gv + 1 < gh;
            let e_row = &mut edges[row + c0..row + c1];
            let b_row = &mut bads[row + c0..row + c1];
            let (f0, z0) = (&flag[row + c0..row + c1], &z[row + c0..row + c1]);
            // right: continuity and joins of pixel k with k + 1; too large a step between
            // two valid pixels is pending (bit 1)
            e_row.fill(0);
            pending.fill(0);
            {
                let (f1, z1) = (&flag[row + c0 + 1..][..nr], &z[row + c0 + 1..][..nr]);
                for k in 0..nr {
                    let (cont, join, step) = plain(o, f0[k], f1[k], z0[k], z1[k]);
                    e_row[k] = (cont as u8 * CONT_RIGHT) | (join as u8 * JOIN_RIGHT);
                    pending[k] = step as u8;
                }
            }
            // down: pixel k with the one below (none on the image's last row); pending bit 2
            if down {
                let next = row + gw;
                let (f1, z1) = (&flag[next + c0..next + c1], &z[next + c0..next + c1]);
                for k in 0..n {
                    let (cont, join, step) = plain(o, f0[k], f1[k], z0[k], z1[k]);
                    e_row[k] |= (cont as u8 * CONT_DOWN) | (join as u8 * JOIN_DOWN);
                    pending[k] |= (step as u8) << 1;
                }
            }
            // the pending steps: continuous after all on a steep surface, or a discontinuity
            let slope_v = gv >= SLOPE_RUN && gv + 1 + SLOPE_RUN < gh;
            for k in 0..n {
                let p = pending[k];
                if p == 0 {
                    b_row[k] = 0;
                    continue;
                }
                let (gu, i) = (c0 + k, row + c0 + k);
                let slope_h = gu >= SLOPE_RUN && gu + 1 + SLOPE_RUN < gw;
                let mut bad = 0u8;
                for (bit, step, slope, cont, join) in [
                    (1, 1, slope_h, CONT_RIGHT, JOIN_RIGHT),
                    (2, gw, slope_v, CONT_DOWN, JOIN_DOWN),
                ] {
                    if p & bit == 0 {
                        continue;
                    }
                    let j = i + step;
                    let (zi, zj) = (z[i], z[j]);
                    let t = jump(o, zi.abs().max(zj.abs()));
                    if slope && sloped(zi, zj, i, j, step, t) {
                        e_row[k] |= cont;
                        if flag[i] & flag[j] & ABOVE != 0 {
                            e_row[k] |= join;
                        }
                    } else {
                        bad = 1;
                    }
                }
                b_row[k] = bad;
            }
            // joins across a colour edge taken back
            if colour {
                for (k, e) in e_row.iter_mut().enumerate() {
                    let i = row + c0 + k;
                    if *e & JOIN_RIGHT != 0 && !similar(img.rgb[i], img.rgb[i + 1]) {
                        *e &= !JOIN_RIGHT;
                    }
                    if *e & JOIN_DOWN != 0 && !similar(img.rgb[i], img.rgb[i + gw]) {
                        *e &= !JOIN_DOWN;
                    }
                }
            }
        }
    }

    /// [`Edges::mark`] pixel by pixel, as it was first written: the reference its row-wise
    /// form is tested against.
    #[cfg(test)]
    fn mark_reference(&mut self, img: &WorkImage, work: Rect, o: &OrganizedConfig) {
        self.work = work;
        let (gw, gh) = (img.gw, img.gh);
        let (flag, z) = (&img.flag, &img.z);
        let colour = o.colour_edge > 0.0;
        let c2 = o.colour_edge * o.colour_edge;
        let similar = |a: [u8; 3], b: [u8; 3]| similar_colour(a, b, c2);
        // one surface: a small step, or a steep surface (seen at a grazing angle) whose slope
        // on each side predicts the step, within the noise plus one working pixel of the
        // sensor's lateral uncertainty. `i` and `j = i + step` are valid neighbours; `slope`:
        // SLOPE_RUN pixels before `i` and after `j` lie inside the image; `zi`, `zj` their depths.
        let continuous = |zi: f32, zj: f32, i: usize, j: usize, step: usize, slope: bool| {
            let t = jump(o, zi.abs().max(zj.abs()));
            let dz = zj - zi;
            dz.abs() < t
                || (slope && {
                    let (a, b) = (i - SLOPE_RUN * step, j + SLOPE_RUN * step);
                    flag[a] & flag[b] & VALID != 0 && {
                        let ga = (zi - z[a]) / SLOPE_RUN as f32;
                        let gb = (z[b] - zj) / SLOPE_RUN as f32;
                        (dz - ga).abs() < t + ga.abs() && (dz - gb).abs() < t + gb.abs()
                    }
                })
        };
        let (edges, bads) = (&mut self.edges, &mut self.bad);
        for gv in work.r0..work.r1 {
            let row = gv * gw;
            // this row and the next (itself on the last row, where nothing joins down)
            let down = gv + 1 < gh;
            let next = if down { row + gw } else { row };
            let (f0, z0) = (&flag[row..row + gw], &z[row..row + gw]);
            let (f1, z1) = (&flag[next..next + gw], &z[next..next + gw]);
            let (e_row, b_row) = (&mut edges[row..row + gw], &mut bads[row..row + gw]);
            let slope_v = gv >= SLOPE_RUN && gv + 1 + SLOPE_RUN < gh;
            for gu in work.c0..work.c1 {
                let mut e = 0u8;
                let mut bad = 0u8;
                if f0[gu] & VALID != 0 {
                    let i = row + gu;
                    if gu + 1 < gw && f0[gu + 1] & VALID != 0 {
                        let slope = gu >= SLOPE_RUN && gu + 1 + SLOPE_RUN < gw;
                        if continuous(z0[gu], z0[gu + 1], i, i + 1, 1, slope) {
                            e |= CONT_RIGHT;
                            if f0[gu] & f0[gu + 1] & ABOVE != 0
                                && (!colour || similar(img.rgb[i], img.rgb[i + 1]))
                            {
                                e |= JOIN_RIGHT;
                            }
                        } else {
                            bad = 1;
                        }
                    }
                    if down && f1[gu] & VALID != 0 {
                        if continuous(z0[gu], z1[gu], i, i + gw, gw, slope_v) {
                            e |= CONT_DOWN;
                            if f0[gu] & f1[gu] & ABOVE != 0
                                && (!colour || similar(img.rgb[i], img.rgb[i + gw]))
                            {
                                e |= JOIN_DOWN;
                            }
                        } else {
                            bad = 1;
                        }
                    }
                }
                e_row[gu] = e;
                b_row[gu] = bad;
            }
        }
    }

    /// Mark (in `need`) the normals the crease test reads: `k` pixels left, right, above and
    /// below each candidate (both of a pair, where both lie in the image); `want` is the
    /// rectangle they lie in (every pixel of it set or cleared). Row by row, the candidates
    /// of the rows `k` above and below and of this row shifted by `k` either way, or-ed
    /// together (no per-candidate stores).
    pub fn mark_needed(&mut self, img: &WorkImage, want: Rect, k: usize) {
        let (gw, gh) = (img.gw, img.gh);
        let flag = &img.flag;
        let cand = |row: usize, a: usize, b: usize| &flag[row * gw + a..row * gw + b];
        for v in want.r0..want.r1 {
            let (c0, c1) = (want.c0, want.c1);
            let out = &mut self.need[v * gw + c0..v * gw + c1];
            out.fill(0);
            // a candidate k rows below (its pair k rows further must be in the image) or
            // above (k rows beyond it too)
            if v + 2 * k < gh {
                for (o, &f) in out.iter_mut().zip(cand(v + k, c0, c1)) {
                    *o |= f & ABOVE;
                }
            }
            if v >= 2 * k {
                for (o, &f) in out.iter_mut().zip(cand(v - k, c0, c1)) {
                    *o |= f & ABOVE;
                }
            }
            // a candidate k columns to the right (u + 2k inside the row) or left (u >= 2k)
            // (an image narrower than 2k + 1 has no such pairs)
            let hi = c1.min(gw.saturating_sub(2 * k));
            if hi > c0 {
                for (o, &f) in out[..hi - c0].iter_mut().zip(cand(v, c0 + k, hi + k)) {
                    *o |= f & ABOVE;
                }
            }
            let lo = c0.max(2 * k);
            if lo < c1 {
                for (o, &f) in out[lo - c0..].iter_mut().zip(cand(v, lo - k, c1 - k)) {
                    *o |= f & ABOVE;
                }
            }
        }
    }

    /// Core, crease or unknown for every candidate.
    ///
    /// With shifted normals, a pair of which one is shifted is judged only when the whole
    /// line between them is depth-continuous (the shifted window may not reach the
    /// candidate), and a candidate it finds no crease at is core only when joinable
    /// neighbours of the same kind join it to a core pixel: a shifted window sees its own
    /// side of a depth step, which lets the core of a surface reach the step (and the
    /// concave corner beside it be tested), but it must not seed a region of its own out of
    /// what was band (the floor of a cup behind its rim).
    pub fn classify(&mut self, img: &WorkImage, nm: &Normals, o: &OrganizedConfig) {
        let (gw, gh) = (img.gw, img.gh);
        let k = o.normal_radius as usize + 1;
        let cos_t = o.crease_angle_deg.to_radians().cos();
        let edges = &self.edges;
        let crease = |a: usize, step: usize, bit: u8| judge(img, nm, edges, cos_t, k, a, step, bit);
        let wk = self.work;
        for gv in wk.r0..wk.r1 {
            self.class[gv * gw + wk.c0..gv * gw + wk.c1].fill(NONE);
        }
        let (class, side) = (&mut self.class, &mut self.side);
        self.weak.clear();
        // the walk written out: through a per-candidate closure it cost 10 % more
        let bb = img.bbox;
        for gv in bb.r0..bb.r1 {
            for gu in bb.c0..bb.c1 {
                let i = gv * gw + gu;
                if !img.candidate(i) {
                    continue;
                }
                let e = edges[i];
                let horiz = if gu >= k
                    && gu + k < gw
                    && e & CONT_RIGHT != 0
                    && edges[i - 1] & CONT_RIGHT != 0
                {
                    crease(i - k, 1, CONT_RIGHT)
                } else {
                    None
                };
                let vert = if gv >= k
                    && gv + k < gh
                    && e & CONT_DOWN != 0
                    && edges[i - gw] & CONT_DOWN != 0
                {
                    crease(i - k * gw, gw, CONT_DOWN)
                } else {
                    None
                };
                class[i] = match (horiz, vert) {
                    (Some((true, _)), _) | (_, Some((true, _))) => {
                        // which of the two surfaces the pixel lies on: the one whose tangent
                        // plane (at the sample r + 1 pixels away) it is nearer to
                        let (a, b) = if matches!(horiz, Some((true, _))) {
                            (i - k, i + k)
                        } else {
                            (i - k * gw, i + k * gw)
                        };
                        let p = img.point(i);
                        let dist = |j: usize| dot(nm.get(j), sub(p, img.point(j))).abs();
                        side[i] = if dist(a) <= dist(b) { a } else { b } as u32;
                        CREASE
                    }
                    (Some((false, sh)), Some((false, sv))) => {
                        if sh || sv {
                            self.weak.push(i as u32);
                            WEAK
                        } else {
                            CORE
                        }
                    }
                    _ => UNKNOWN,
                };
            }
        }
        if self.weak.is_empty() {
            return;
        }
        // the weak candidates joined to core through weak ones become core, breadth first
        // from those beside core; the rest unknown. (No bounds tests: the joins never cross
        // the image's last column or row, and a pixel of the first row has none above.)
        let joined = |i: usize, e: &[u8]| -> [Option<usize>; 4] {
            [
                (e[i] & JOIN_RIGHT != 0).then_some(i + 1),
                (e[i] & JOIN_DOWN != 0).then_some(i + gw),
                (i >= 1 && e[i - 1] & JOIN_RIGHT != 0).then(|| i - 1),
                (i >= gw && e[i - gw] & JOIN_DOWN != 0).then(|| i - gw),
            ]
        };
        self.queue.clear();
        for &i in &self.weak {
            let i = i as usize;
            if joined(i, edges)
                .into_iter()
                .flatten()
                .any(|j| class[j] == CORE)
            {
                self.queue.push(i as u32);
            }
        }
        for &i in &self.queue {
            class[i as usize] = CORE;
        }
        let mut head = 0;
        while head < self.queue.len() {
            let i = self.queue[head] as usize;
            head += 1;
            for j in joined(i, edges).into_iter().flatten() {
                if class[j] == WEAK {
                    class[j] = CORE;
                    self.queue.push(j as u32);
                }
            }
        }
        for &i in &self.weak {
            if class[i as usize] == WEAK {
                class[i as usize] = UNKNOWN;
            }
        }
    }
}

/// True when two colours lie within the colour edge's distance (`c2`: its square).
#[inline]
fn similar_colour(a: [u8; 3], b: [u8; 3], c2: f32) -> bool {
    let d: f32 = (0..3)
        .map(|k| {
            let e = a[k] as f32 - b[k] as f32;
            e * e
        })
        .sum();
    d <= c2
}

/// The plain one-surface test of two neighbours (flags `fi`, `fj`, depths `zi`, `zj`):
/// continuous (both valid, the step below the jump), joinable (continuous and both
/// candidates), and a step too large between two valid pixels (for the slope rule to judge).
#[inline(always)]
fn plain(o: &OrganizedConfig, fi: u8, fj: u8, zi: f32, zj: f32) -> (bool, bool, bool) {
    let both = fi & fj & VALID != 0;
    let near = (zj - zi).abs() < jump(o, zi.abs().max(zj.abs()));
    let cont = both & near;
    (cont, cont & (fi & fj & ABOVE != 0), both & !near)
}

/// Some(true): a concave crease between pixels a and b (normals apart by more than the angle
/// whose cosine is `cos_t`, bending towards each other); Some(false): none; None: a normal is
/// unknown. (A function inlined into the walk: as a closure it was a call per test.)
#[inline(always)]
fn crease(img: &WorkImage, nm: &Normals, cos_t: f32, a: usize, b: usize) -> Option<bool> {
    if !(nm.known(a) && nm.known(b)) {
        return None;
    }
    let (na, nb) = (nm.get(a), nm.get(b));
    if dot(na, nb) >= cos_t {
        return Some(false);
    }
    Some(dot(sub(na, nb), sub(img.point(b), img.point(a))) > 0.0)
}

/// The crease test of the pair `a`, `b = a + 2k·step`, and whether a shifted normal judged
/// it (then only when the line between them is depth-continuous: edge bit `bit` along it).
#[inline(always)]
#[allow(clippy::too_many_arguments)]
fn judge(
    img: &WorkImage,
    nm: &Normals,
    edges: &[u8],
    cos_t: f32,
    k: usize,
    a: usize,
    step: usize,
    bit: u8,
) -> Option<(bool, bool)> {
    let b = a + 2 * k * step;
    let c = crease(img, nm, cos_t, a, b)?;
    let shifted = nm.shifted(a) || nm.shifted(b);
    if shifted && (0..2 * k).any(|d| edges[a + d * step] & bit == 0) {
        return None;
    }
    Some((c, shifted))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::pipeline::organized::working::CROP;
    use rand::{RngCore, SeedableRng};
    use rand_xoshiro::Xoshiro256PlusPlus;

    /// A working image `gw` × `gh` of depth steps, grazing slopes, holes and colours, from a
    /// seeded generator.
    fn image(gw: usize, gh: usize, seed: u64) -> WorkImage {
        let mut rng = Xoshiro256PlusPlus::seed_from_u64(seed);
        let mut next = move || rng.next_u64();
        let mut img = WorkImage {
            gw,
            gh,
            ..Default::default()
        };
        let n = gw * gh;
        img.z = vec![0.0; n];
        img.flag = vec![0; n];
        img.rgb = vec![[0; 3]; n];
        img.x = vec![0.0; n];
        img.y = vec![0.0; n];
        let mut z = 0.8f32;
        // runs of 4 to 11 pixels of one slope (flat, steep, very steep), a step between some
        let (mut left, mut slope) = (0u64, 0.0f32);
        for i in 0..n {
            if left == 0 {
                left = 4 + next() % 8;
                slope = [0.0, 0.001, 0.012, 0.02, -0.015][(next() % 5) as usize];
                if next() % 3 == 0 {
                    z += 0.05 - (next() % 2) as f32 * 0.09;
                }
            }
            left -= 1;
            z += slope + (next() % 3) as f32 * 0.0005;
            z = z.clamp(0.4, 1.4);
            let hole = next() % 25 == 0;
            img.z[i] = if hole { 0.0 } else { z };
            img.flag[i] = if hole {
                0
            } else if next() % 4 == 0 {
                VALID | CROP
            } else {
                VALID | CROP | ABOVE
            };
            let c = (next() % 256) as u8;
            img.rgb[i] = [c, c / 2, 255 - c];
        }
        img
    }

    /// The normals the crease test reads, candidate by candidate (the reference).
    fn needed_reference(img: &WorkImage, want: Rect, k: usize) -> Vec<bool> {
        let (gw, gh) = (img.gw, img.gh);
        let mut need = vec![false; gw * gh];
        for v in want.r0..want.r1 {
            for u in want.c0..want.c1 {
                let i = v * gw + u;
                if !img.candidate(i) {
                    continue;
                }
                if u >= k && u + k < gw {
                    need[i - k] = true;
                    need[i + k] = true;
                }
                if v >= k && v + k < gh {
                    need[i - k * gw] = true;
                    need[i + k * gw] = true;
                }
            }
        }
        need
    }

    #[test]
    fn the_normals_mask_is_the_candidates_pairs_on_every_image_size() {
        for (gw, gh, seed) in [(1, 1, 3u64), (2, 3, 5), (7, 5, 9), (4, 9, 11), (37, 23, 13)] {
            let mut img = image(gw, gh, seed);
            // candidates only inside a box, as the working image makes them
            let bb = Rect {
                c0: gw / 4,
                c1: gw - gw / 5,
                r0: gh / 3,
                r1: gh - gh / 4,
            };
            for v in 0..gh {
                for u in 0..gw {
                    if !(bb.c0..bb.c1).contains(&u) || !(bb.r0..bb.r1).contains(&v) {
                        img.flag[v * gw + u] &= !ABOVE;
                    }
                }
            }
            img.bbox = bb;
            for k in 1..=3 {
                let want = bb.grow(k, gw, gh);
                let mut e = Edges::default();
                e.resize(gw * gh);
                e.need.fill(7);
                e.mark_needed(&img, want, k);
                let reference = needed_reference(&img, bb, k);
                for v in want.r0..want.r1 {
                    for u in want.c0..want.c1 {
                        let i = v * gw + u;
                        assert_eq!(e.need[i] != 0, reference[i], "{gw}x{gh} k {k} ({u}, {v})");
                    }
                }
                // nothing needed outside the rectangle
                assert!((0..gw * gh).all(|i| !reference[i] || {
                    let (u, v) = (i % gw, i / gw);
                    (want.c0..want.c1).contains(&u) && (want.r0..want.r1).contains(&v)
                }));
                if gw * gh > 100 {
                    assert!(
                        reference.iter().any(|&x| x),
                        "the image has candidates with pairs"
                    );
                }
            }
        }
    }

    #[test]
    fn row_wise_marking_is_the_pixel_by_pixel_rule_bit_for_bit() {
        for (seed, colour) in [(1u64, 0.0f32), (7, 0.0), (99, 60.0), (12345, 0.0)] {
            let (gw, gh) = (37, 23);
            let img = image(gw, gh, seed);
            let o = OrganizedConfig {
                colour_edge: colour,
                ..Default::default()
            };
            for work in [
                Rect {
                    c0: 0,
                    c1: gw,
                    r0: 0,
                    r1: gh,
                },
                Rect {
                    c0: 3,
                    c1: 30,
                    r0: 2,
                    r1: 20,
                },
                Rect {
                    c0: 10,
                    c1: gw,
                    r0: 5,
                    r1: gh,
                },
                Rect {
                    c0: 4,
                    c1: 5,
                    r0: 0,
                    r1: 1,
                },
            ] {
                let (mut a, mut b) = (Edges::default(), Edges::default());
                a.resize(gw * gh);
                b.resize(gw * gh);
                a.mark(&img, work, &o);
                b.mark_reference(&img, work, &o);
                assert_eq!(a.edges, b.edges, "seed {seed}, {work:?}");
                assert_eq!(a.bad, b.bad, "seed {seed}, {work:?}");
                let cont = a.edges.iter().filter(|&&e| e & CONT_RIGHT != 0).count();
                let steps = a.bad.iter().filter(|&&x| x != 0).count();
                let sloped = (0..gw * gh)
                    .filter(|&i| {
                        a.edges[i] & CONT_RIGHT != 0
                            && (img.z[i + 1] - img.z[i]).abs()
                                >= jump(&o, img.z[i].abs().max(img.z[i + 1].abs()))
                    })
                    .count();
                if work.c1 - work.c0 > 20 {
                    // the image holds every case the rule tells apart
                    assert!(
                        cont > 0 && steps > 0 && sloped > 0,
                        "{cont} {steps} {sloped}"
                    );
                }
            }
        }
    }
}
