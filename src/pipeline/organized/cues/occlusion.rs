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

/// Join the pieces of occluded flat surfaces; returns the joins made.
pub fn join(f: &Frame<'_>, stats: &[Stats], boundary: &[BoundaryEdge], m: &mut Merges) -> u32 {
    let n = stats.len();
    // pairs that already share a boundary are the other rules' business
    let mut adjacent = std::collections::HashSet::new();
    for e in pairs(boundary) {
        adjacent.insert(e[0].key());
    }
    let planes: Vec<Option<[f64; 3]>> = stats
        .iter()
        .map(|s| if s.n >= MIN_PIXELS { flat(f, s) } else { None })
        .collect();
    let cos_t = f.o.crease_angle_deg.to_radians().cos() as f64;
    let mut joins = 0;
    for a in 1..n {
        let Some(na) = planes[a] else { continue };
        for b in a + 1..n {
            let Some(nb) = planes[b] else { continue };
            if adjacent.contains(&(a as u32, b as u32)) {
                continue;
            }
            if na[0] * nb[0] + na[1] * nb[1] + na[2] * nb[2] < cos_t {
                continue;
            }
            let (sa, sb) = (&stats[a], &stats[b]);
            // each one's centroid near the other's plane (four one-surface steps: a cheap
            // reject before the union's fit)
            let (ca, cb) = (sa.centroid(), sb.centroid());
            let d = [cb[0] - ca[0], cb[1] - ca[1], cb[2] - ca[2]];
            let off = |n: [f64; 3]| (n[0] * d[0] + n[1] * d[1] + n[2] * d[2]).abs();
            let tol = 4.0 * f.jump(sa.z().max(sb.z())) as f64;
            if off(na) > tol || off(nb) > tol {
                continue;
            }
            let u = sa.merged(sb);
            let Some(nu) = flat(f, &u) else { continue };
            if f.has_colour {
                let ((ma, va), (mb, vb)) = (sa.colour(), sb.colour());
                let d = (0..3).map(|k| (ma[k] - mb[k]).powi(2)).sum::<f64>().sqrt();
                if d > (va.sqrt() + vb.sqrt()).max(COLOUR_NOISE) {
                    continue;
                }
            }
            let (front, seen) = between(f, sa, sb, a as u32, b as u32, nu, u.centroid());
            if front > 0 && seen == 0 && m.union(a as u32, b as u32) {
                joins += 1;
            }
        }
    }
    joins
}
