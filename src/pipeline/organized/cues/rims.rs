//! **Rims**: an open object (a cup, a bowl, a pot) is seen from above as its outside, whose
//! upper outline is cut into by its near rim, and through that opening its inside: farther
//! away, behind the rim, separated from the outside by a depth step along it (and by the
//! thin, unmeasurable rim at the sides). The inside fills the notch of the outside's outline.
//! A region I is the inside of its neighbour O when
//! - along their common boundary I lies behind O: at least half of its edges are depth steps
//!   with O nearer, and I is nearer at no more than a tenth as many (a stacked or leaning
//!   object is in front of, or touches, what carries it);
//! - and I fills O's notch, where O's outline in the image is concave (a crescent, a U):
//!   most of I (at least [`INSIDE_FRACTION`]) lies within O's convex hull (a deep cup, whose
//!   outside reaches up on both sides), or O and I together are convex where O alone is not
//!   (they fill at least [`SOLID`] of their hull, and [`GAIN`] more of it than O does of its
//!   own: a shallow bowl seen from above, its outside a thin crescent). Behind a convex
//!   outline (a box, a can) nothing lies in the hull and no union is more convex than the
//!   outline; what is seen behind an object's edge reaches out of it.

use super::hull::{area, hull, joined, rows, span};
use super::{pairs, BoundaryEdge, Frame, Merges, Stats};

/// The part of a region that must lie within its neighbour's image hull for it to be that
/// neighbour's inside.
pub const INSIDE_FRACTION: f64 = 2.0 / 3.0;

/// The part of their image hull an open object's outside and inside fill together (an
/// ellipse seen through pixel noise and holes fills more; a handle on it leaves it above
/// this).
pub const SOLID: f64 = 0.8;

/// How much more of its hull the union fills than the outside alone.
pub const GAIN: f64 = 0.1;

/// Join insides to the outsides whose rims enclose them; returns the joins made. The
/// regions behind one outside are judged together first (the crease test may have cut an
/// inside in pieces, none of which fills the notch alone), then one by one.
pub fn join(
    f: &Frame<'_>,
    stats: &[Stats],
    px: &[Vec<u32>],
    boundary: &[BoundaryEdge],
    m: &mut Merges,
) -> u32 {
    let gw = f.img.gw;
    let z = &f.img.z;
    // (outside, inside) pairs: the inside behind the outside along their boundary
    let mut behind: Vec<(u32, u32)> = Vec::new();
    for edges in pairs(boundary) {
        let (a, b) = edges[0].key();
        // depth steps with a nearer, with b nearer
        let (mut a_front, mut b_front) = (0u32, 0u32);
        for e in edges.iter().filter(|e| !e.joinable) {
            let (zi, zj) = (z[e.i as usize], z[e.j as usize]);
            let (za, zb) = if e.a == a { (zi, zj) } else { (zj, zi) };
            if za < zb {
                a_front += 1;
            } else {
                b_front += 1;
            }
        }
        let total = edges.len() as u32;
        // a region smaller than a normal window is a speck the sensor cannot tell from
        // noise, not an inside
        let speck = (2 * f.o.normal_radius + 1).pow(2);
        for (o, i, front, back) in [(a, b, a_front, b_front), (b, a, b_front, a_front)] {
            if stats[i as usize].n < speck {
                continue;
            }
            if 2 * front >= total && 10 * back <= front {
                behind.push((o, i));
            }
        }
    }
    behind.sort_unstable();
    // each region's pixel count and image hull, when first needed
    let mut hulls: Vec<Option<Vec<(i64, i64)>>> = vec![None; stats.len()];
    let mut hull_of = |r: u32| -> Vec<(i64, i64)> {
        hulls[r as usize]
            .get_or_insert_with(|| hull(&rows(&px[r as usize], gw)))
            .clone()
    };
    let mut joins = 0;
    for group in behind.chunk_by(|x, y| x.0 == y.0) {
        let o = group[0].0;
        let so = &stats[o as usize];
        let ho = hull_of(o);
        let solid_o = so.n as f64 / area(&ho).max(1.0);
        // the insides, added one at a time while each makes the union more convex (the
        // best first); a region seen behind the object that sticks out of it does not
        let mut left: Vec<(u32, Vec<(i64, i64)>)> =
            group.iter().map(|g| (g.1, hull_of(g.1))).collect();
        let mut chosen: Vec<u32> = Vec::new();
        let mut union = ho.clone();
        let mut n = so.n;
        let mut solid = solid_o;
        while !left.is_empty() {
            let best = left
                .iter()
                .enumerate()
                .map(|(k, (i, hi))| {
                    let h = joined(&union, hi);
                    let nn = n + stats[*i as usize].n;
                    (k, nn as f64 / area(&h).max(1.0), h, nn)
                })
                .max_by(|a, b| a.1.total_cmp(&b.1));
            let Some((k, s, h, nn)) = best else { break };
            if s <= solid {
                break;
            }
            chosen.push(left.swap_remove(k).0);
            (union, n, solid) = (h, nn, s);
        }
        if chosen.is_empty() {
            continue;
        }
        // the chosen insides fill O's notch: together with O convex where O is not, or
        // mostly within O's hull
        let inner = n - so.n;
        let fills = (solid >= SOLID && solid >= solid_o + GAIN) || {
            let mut within = 0u32;
            for &i in &chosen {
                let b = stats[i as usize].bbox;
                for v in b.r0..b.r1 {
                    let Some((lo, hi)) = span(&ho, v as i64) else {
                        continue;
                    };
                    for u in b.c0..b.c1 {
                        let x = u as f64;
                        within += (f.label[v * gw + u] == i && x >= lo && x <= hi) as u32;
                    }
                }
            }
            within as f64 >= INSIDE_FRACTION * inner as f64
        };
        tracing::trace!(outside = o, insides = ?chosen, solid_o, solid, inner, fills, "rim");
        if !fills {
            continue;
        }
        for i in chosen {
            if m.union(o, i) {
                joins += 1;
            }
        }
    }
    joins
}
