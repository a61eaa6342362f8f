//! **Occluded pieces**: an object in front of a flat surface (a box standing on a book, a
//! bottle before a box) cuts it into pieces that share no boundary. Two regions are pieces of
//! one surface when
//! - each is flat (its points within half the sensor's one-surface step,
//!   `depth_jump_base + depth_jump_quad·z²`, of its least-squares plane, RMS), and so is their
//!   union: they lie in one plane;
//! - between them in the image (the line joining their mean pixels) there is only what is
//!   *nearer* than that plane (the occluder, at least one pixel of a region), or no depth:
//!   nothing on the plane or behind it, where the surface would have been seen had it ended;
//! - with a colour image, their mean colours differ by no more than their spreads (summed
//!   standard deviations, at least [`COLOUR_NOISE`]): one printed cover, not two books.
//!
//! **Occluded faces** (`cue_occluded_faces`): a box lying behind a carton shows its front and
//! its top on either side of it, and neither piece is flat. A region that is not flat but
//! whose pixels split by their normals into two flat faces, apart by more than the crease
//! angle, is judged face by face: two such regions join when each face lies in one plane with
//! one of the other's (both pairs), with the same colour and "only nearer between" tests on
//! the first pair. A flat region is never joined to a two-faced one.

use super::{pairs, valid, BoundaryEdge, Frame, Merges, Stats};

/// The smallest colour difference (RGB distance) taken as a real one: shading across one
/// surface and the camera's noise.
pub const COLOUR_NOISE: f64 = 30.0;

/// Regions smaller than this (working pixels) are not judged: their planes are too
/// uncertain.
const MIN_PIXELS: u32 = 30;

/// True if `s` is flat for the sensor: RMS distance from its plane at most half the
/// one-surface step at its depth.
fn flat(f: &Frame<'_>, s: &Stats) -> Option<[f64; 3]> {
    let (n, rms) = s.plane()?;
    (rms <= 0.5 * f.jump(s.z()) as f64).then_some(n)
}

/// What lies on the image line between the mean pixels of two regions, against the plane
/// through `c` with normal `n` (towards the camera): (pixels nearer than the plane and of a
/// region, pixels on or behind it that are not of `a` or `b`).
fn between(
    f: &Frame<'_>,
    sa: &Stats,
    sb: &Stats,
    a: u32,
    b: u32,
    n: [f64; 3],
    c: [f64; 3],
) -> (u32, u32) {
    let gw = f.img.gw;
    let (ua, va) = (sa.su as f64 / sa.n as f64, sa.sv as f64 / sa.n as f64);
    let (ub, vb) = (sb.su as f64 / sb.n as f64, sb.sv as f64 / sb.n as f64);
    let steps = (ub - ua).abs().max((vb - va).abs()).ceil().max(1.0) as usize;
    let (mut front, mut seen) = (0u32, 0u32);
    for s in 0..=steps {
        let t = s as f64 / steps as f64;
        let (u, v) = (
            (ua + t * (ub - ua)).round() as usize,
            (va + t * (vb - va)).round() as usize,
        );
        let i = v * gw + u;
        let l = f.label[i];
        if l == a || l == b || !valid(f.img, i) {
            continue;
        }
        let p = f.img.point(i);
        let d =
            n[0] * (p[0] as f64 - c[0]) + n[1] * (p[1] as f64 - c[1]) + n[2] * (p[2] as f64 - c[2]);
        if d > f.jump(p[2]) as f64 && l != 0 {
            front += 1;
        } else {
            seen += 1;
        }
    }
    (front, seen)
}

/// A flat face of a region: its sums and its plane's normal.
#[derive(Clone, Copy)]
struct Face {
    s: Stats,
    n: [f64; 3],
}

/// At most about this many of a region's pixels (evenly spread) are split into its two faces
/// by their normals.
const NORMAL_SAMPLE: usize = 256;

fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[0] * b[0] + a[1] * b[1] + a[2] * b[2]
}

/// A region's flat faces: the region itself when it is flat; for a region seen at two faces
/// of a box (no boundary between them: they meet at a convex edge), the two, when its pixels
/// split by their normals into two flat parts whose normals differ by more than the crease
/// angle (`cos_t`: its cosine); none otherwise.
fn faces(f: &Frame<'_>, s: &Stats, pixels: &[u32], cos_t: f64) -> Vec<Face> {
    if s.n < MIN_PIXELS {
        return vec![];
    }
    if let Some(n) = flat(f, s) {
        return if f.o.cue_occluded_pieces {
            vec![Face { s: *s, n }]
        } else {
            vec![]
        };
    }
    if !f.o.cue_occluded_faces || (s.n as usize) < 2 * MIN_PIXELS as usize {
        return vec![];
    }
    let normal = |i: u32| {
        let n = f.nm.get(i as usize);
        [n[0] as f64, n[1] as f64, n[2] as f64]
    };
    // an even sample of the region's pixels with a normal (all of a small region): their
    // faces' sums stand for the faces'
    let step = pixels.len().div_ceil(NORMAL_SAMPLE);
    let sample: Vec<(u32, [f64; 3])> = pixels
        .iter()
        .step_by(step)
        .filter(|&&i| f.nm.known(i as usize))
        .map(|&i| (i, normal(i)))
        .collect();
    if sample.len() < 16 {
        return vec![];
    }
    let unit = |a: [f64; 3]| {
        let l = dot(a, a).sqrt();
        (l > 0.0).then(|| [a[0] / l, a[1] / l, a[2] / l])
    };
    // two means of the sampled normals, seeded at the two most common directions: of 32 of
    // them, the one with the most of the 32 within the crease angle of it, then the one with
    // the most among those not near the first (an edge pixel's odd normal seeds nothing)
    let seeds: Vec<[f64; 3]> = sample
        .iter()
        .step_by(sample.len().div_ceil(32))
        .map(|&(_, n)| n)
        .collect();
    let support = |c: [f64; 3], away: Option<[f64; 3]>| {
        seeds
            .iter()
            .filter(|&&n| dot(n, c) >= cos_t && away.is_none_or(|a| dot(n, a) < cos_t))
            .count()
    };
    let seed = |away: Option<[f64; 3]>| {
        seeds
            .iter()
            .copied()
            .filter(|&n| away.is_none_or(|a| dot(n, a) < cos_t))
            .max_by_key(|&n| support(n, away))
    };
    let Some(mut c1) = seed(None) else {
        return vec![];
    };
    let Some(mut c2) = seed(Some(c1)) else {
        return vec![];
    };
    for _ in 0..4 {
        let (mut m1, mut m2) = ([0.0; 3], [0.0; 3]);
        for &(_, n) in &sample {
            let m = if dot(n, c1) >= dot(n, c2) {
                &mut m1
            } else {
                &mut m2
            };
            for k in 0..3 {
                m[k] += n[k];
            }
        }
        let (Some(a), Some(b)) = (unit(m1), unit(m2)) else {
            return vec![];
        };
        (c1, c2) = (a, b);
    }
    if dot(c1, c2) >= cos_t {
        // one bent surface, not two faces
        return vec![];
    }
    // each face of the pixels within the crease angle of its normal (those between, at the
    // edge where the faces meet or where a window held another surface, of neither)
    let (mut s1, mut s2) = (Stats::default(), Stats::default());
    for &(i, n) in &sample {
        let (d1, d2) = (dot(n, c1), dot(n, c2));
        if d1.max(d2) < cos_t {
            continue;
        }
        let g = if d1 >= d2 { &mut s1 } else { &mut s2 };
        let i = i as usize;
        g.add_pixel(f.img.point(i), f.img.rgb[i], i % f.img.gw, i / f.img.gw);
    }
    let face = |g: Stats| {
        if (g.n as usize) * step < MIN_PIXELS as usize {
            return None;
        }
        flat(f, &g).map(|n| Face { s: g, n })
    };
    match (face(s1), face(s2)) {
        (Some(a), Some(b)) => vec![a, b],
        _ => vec![],
    }
}

/// True when faces `a` and `b` lie in one plane: normals within the crease angle, each
/// centroid near the other's plane (four one-surface steps: a cheap reject before the
/// union's fit), and their union flat; the union and its normal.
fn coplanar(f: &Frame<'_>, a: &Face, b: &Face, cos_t: f64) -> Option<(Stats, [f64; 3])> {
    if dot(a.n, b.n) < cos_t {
        return None;
    }
    let (ca, cb) = (a.s.centroid(), b.s.centroid());
    let d = [cb[0] - ca[0], cb[1] - ca[1], cb[2] - ca[2]];
    let off = |n: [f64; 3]| dot(n, d).abs();
    let tol = 4.0 * f.jump(a.s.z().max(b.s.z())) as f64;
    if off(a.n) > tol || off(b.n) > tol {
        return None;
    }
    let u = a.s.merged(&b.s);
    let nu = flat(f, &u)?;
    Some((u, nu))
}

/// Join the pieces of occluded flat surfaces; returns the joins made.
pub fn join(
    f: &Frame<'_>,
    stats: &[Stats],
    pixels: &[Vec<u32>],
    boundary: &[BoundaryEdge],
    m: &mut Merges,
) -> u32 {
    let n = stats.len();
    // pairs that already share a boundary are the other rules' business
    let mut adjacent = std::collections::HashSet::new();
    for e in pairs(boundary) {
        adjacent.insert(e[0].key());
    }
    let cos_t = f.o.crease_angle_deg.to_radians().cos() as f64;
    let faces: Vec<Vec<Face>> = (0..n)
        .map(|a| {
            if a == 0 {
                vec![]
            } else {
                faces(
                    f,
                    &stats[a],
                    pixels.get(a).map_or(&[][..], |p| &p[..]),
                    cos_t,
                )
            }
        })
        .collect();
    let mut joins = 0;
    for a in 1..n {
        if faces[a].is_empty() {
            continue;
        }
        for b in a + 1..n {
            // pieces of one box on either side of what hides its middle show the same
            // faces: a flat piece is not joined to one of two faces
            if faces[b].len() != faces[a].len() || adjacent.contains(&(a as u32, b as u32)) {
                continue;
            }
            let (sa, sb) = (&stats[a], &stats[b]);
            // a face of each in one plane; two pieces of one box seen at two faces show
            // both faces on either side, each pair in one plane
            let (fa, fb) = (&faces[a], &faces[b]);
            let mut found = None;
            'pairs: for (ka, ga) in fa.iter().enumerate() {
                for (kb, gb) in fb.iter().enumerate() {
                    if let Some(c) = coplanar(f, ga, gb, cos_t) {
                        found = Some((ka, kb, *ga, *gb, c));
                        break 'pairs;
                    }
                }
            }
            let Some((ka, kb, ga, gb, (u, nu))) = found else {
                continue;
            };
            if fa.len() == 2 && coplanar(f, &fa[1 - ka], &fb[1 - kb], cos_t).is_none() {
                continue;
            }
            if f.has_colour {
                let ((ma, va), (mb, vb)) = (sa.colour(), sb.colour());
                let d = (0..3).map(|k| (ma[k] - mb[k]).powi(2)).sum::<f64>().sqrt();
                if d > (va.sqrt() + vb.sqrt()).max(COLOUR_NOISE) {
                    continue;
                }
            }
            let (front, seen) = between(f, &ga.s, &gb.s, a as u32, b as u32, nu, u.centroid());
            if front > 0 && seen == 0 && m.union(a as u32, b as u32) {
                joins += 1;
            }
        }
    }
    joins
}
