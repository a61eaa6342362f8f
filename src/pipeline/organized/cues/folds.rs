//! **Convex folds** and **curved creases**: what the normals on the two sides of a
//! depth-continuous boundary between two regions say about it.
//!
//! At each joinable boundary edge (pixel `i` of region A beside pixel `j` of region B) the
//! normals are sampled `k = normal_radius + 1` pixels away from it on either side (the first
//! known one of k, k+1, k+2, within its own region): the windows of those normals do not
//! reach the boundary, so they see the two surfaces rather than their blur. With n_A, n_B
//! and the points x_A, x_B there:
//! - the normals agree within `crease_angle_deg`: a smooth boundary (neither cue);
//! - (n_A − n_B)·(x_B − x_A) ≤ 0: a **convex fold**. Two separate objects never meet at one:
//!   where convex solids touch, their visible surfaces form a concave groove. A box's faces and
//!   a cup's rim (between its outside and its inside) are convex folds. Regions with at least
//!   one normal window's width (2r + 1) of convex edges, twice as many as concave ones, are one
//!   object (neighbouring edges share their normals' windows: fewer are one noisy reading);
//! - otherwise a **concave** boundary, the crease test's cut. A crease between two surfaces
//!   keeps its angle away from the boundary: each side on its own is flat (stacked boxes), or
//!   convex (two cans touching, a can against a box: each surface bends away from the
//!   contact). One concave surface (the inside of a bowl or of a cup) is concave on each side
//!   as well, bending there at the rate it bends across the boundary: between the samples at
//!   k and 2k of one side by about half the angle between the two sides' samples at k. A
//!   concave edge whose two sides are each concave by at least a quarter of the angle across
//!   (halfway between a flat side and a uniform bend) is **curved**; regions with at least
//!   one window's width of such edges, the majority of their concave edges, are one surface.

use super::{pairs, BoundaryEdge, Frame, Merges};
use crate::geometry::vec3::{dot, sub};

/// What one boundary edge says.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Bend {
    /// A normal is unknown on one side.
    Unjudged,
    /// The normals agree.
    Smooth,
    Convex,
    /// Concave; `curved`: both sides are concave on their own at a surface's rate.
    Concave {
        curved: bool,
    },
}

/// Joins made.
#[derive(Debug, Default)]
pub struct Joined {
    pub convex: u32,
    pub curved: u32,
    pub unjudged: u32,
}

/// The signed bend of one side: the angle between the normals at `p1` (nearer the boundary)
/// and `p2` (farther), positive when the side is concave there.
fn own_bend(f: &Frame<'_>, p1: usize, p2: usize) -> f32 {
    let (n1, n2) = (f.nm.get(p1), f.nm.get(p2));
    let angle = dot(n1, n2).clamp(-1.0, 1.0).acos();
    // the crease rule's concavity test, between two samples of one side
    if dot(sub(n1, n2), sub(f.img.point(p2), f.img.point(p1))) > 0.0 {
        angle
    } else {
        -angle
    }
}

fn judge(f: &Frame<'_>, e: &BoundaryEdge, k: usize, cos_t: f32) -> Bend {
    let (i, j) = (e.i as usize, e.j as usize);
    // the first known normal of the region k, k+1 or k+2 pixels from the boundary
    let sample = |from: usize, forward: bool, region: u32| -> Option<(usize, usize)> {
        (k..=k + 2).find_map(|m| {
            let p = f.step(from, e.down, m, forward)?;
            (f.label[p] == region && f.nm.known(p)).then_some((p, m))
        })
    };
    let (Some((pa, ma)), Some((pb, mb))) = (sample(i, false, e.a), sample(j, true, e.b)) else {
        return Bend::Unjudged;
    };
    let (na, nb) = (f.nm.get(pa), f.nm.get(pb));
    let c = dot(na, nb);
    if c >= cos_t {
        return Bend::Smooth;
    }
    let (xa, xb) = (f.img.point(pa), f.img.point(pb));
    if dot(sub(na, nb), sub(xb, xa)) <= 0.0 {
        return Bend::Convex;
    }
    let across = c.clamp(-1.0, 1.0).acos();
    // each side's own bend between its samples at m and 2m
    let far = |from: usize, forward: bool, region: u32, m: usize| {
        f.step(from, e.down, 2 * m, forward)
            .filter(|&p| f.label[p] == region && f.nm.known(p))
    };
    let curved = match (far(i, false, e.a, ma), far(j, true, e.b, mb)) {
        (Some(qa), Some(qb)) => {
            own_bend(f, pa, qa) >= across / 4.0 && own_bend(f, pb, qb) >= across / 4.0
        }
        _ => false,
    };
    Bend::Concave { curved }
}

/// Judge every depth-continuous boundary between regions; join (in `m`) the pairs the cues
/// that are on accept.
pub fn join(f: &Frame<'_>, boundary: &[BoundaryEdge], m: &mut Merges) -> Joined {
    let k = f.o.normal_radius as usize + 1;
    // edges closer than a normal window share their normals: one window's width of them is
    // the least independent evidence
    let min_edges = 2 * f.o.normal_radius + 1;
    let cos_t = f.o.crease_angle_deg.to_radians().cos();
    let mut out = Joined::default();
    for edges in pairs(boundary) {
        let (mut convex, mut concave, mut curved, mut judged, mut joinable) = (0, 0, 0, 0, 0);
        for e in edges.iter().filter(|e| e.joinable) {
            joinable += 1;
            match judge(f, e, k, cos_t) {
                Bend::Unjudged => continue,
                Bend::Smooth => {}
                Bend::Convex => convex += 1,
                Bend::Concave { curved: c } => {
                    concave += 1;
                    curved += c as u32;
                }
            }
            judged += 1;
        }
        if joinable > 0 && judged == 0 {
            out.unjudged += 1;
            continue;
        }
        let (a, b) = (edges[0].a, edges[0].b);
        if tracing::enabled!(tracing::Level::TRACE) {
            let (gw, s) = (f.img.gw, f.stride);
            let mid = edges[edges.len() / 2].i as usize;
            tracing::trace!(
                a,
                b,
                edges = edges.len(),
                joinable,
                judged,
                convex,
                concave,
                curved,
                at = ?((mid % gw) * s, (mid / gw) * s),
                "boundary bends"
            );
        }
        if f.o.cue_convex_folds && convex >= min_edges && convex >= 2 * concave {
            if m.union(a, b) {
                out.convex += 1;
            }
        } else if f.o.cue_curved_creases
            && curved >= min_edges
            && 2 * curved > concave
            && m.union(a, b)
        {
            out.curved += 1;
        }
    }
    out
}
