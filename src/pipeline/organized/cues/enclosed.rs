//! **Enclosed pieces**: what the sensor sees through an open object's outline and no nearer
//! than it is that object's own surface (a cup's floor, the lower inside wall of a mug, cut
//! from the rest of the inside by the concave crease where they meet). A group of regions C,
//! connected to each other, is enclosed by a region O when
//! - C's outer boundary in the image is O's: at least [`BY_OUTSIDE`] of C's boundary edges
//!   (to other regions, to the table and to pixels without depth) are edges with O, and at
//!   most [`ELSEWHERE`] of them edges with the table or another region;
//! - C is not in front of O: along their boundary C is nearer at no more than a tenth as many
//!   edges as it has with O (an object standing in a tray or on a box is in front of the
//!   surface around it on its far side, and stands on the table or reaches past the outline);
//! - C is smaller than O.
//!
//! An object lying on another shows a step on its far side; one standing on the table touches
//! the table; neither is enclosed.

use super::{pairs, BoundaryEdge, Frame, Merges, Stats};
use crate::pipeline::organized::working::VALID;
use std::collections::HashMap;

/// The part of an enclosed group's boundary edges that must be with the enclosing region.
pub const BY_OUTSIDE: f64 = 2.0 / 3.0;

/// The most of an enclosed group's boundary edges with the table or with other regions.
pub const ELSEWHERE: f64 = 0.1;

/// Edge counts between two groups.
#[derive(Debug, Default, Clone, Copy)]
struct Between {
    edges: u32,
    /// Depth steps with the first (lower id) group nearer, with the second nearer.
    first_nearer: u32,
    second_nearer: u32,
}

/// Join enclosed groups to their enclosing region (after the other cues' joins in `m`);
/// returns the joins made.
pub fn join(
    f: &Frame<'_>,
    stats: &[Stats],
    px: &[Vec<u32>],
    boundary: &[BoundaryEdge],
    m: &mut Merges,
) -> u32 {
    let nreg = stats.len() - 1;
    let (gw, gh) = (f.img.gw, f.img.gh);
    let z = &f.img.z;
    let group: Vec<u32> = (0..=nreg as u32).map(|r| m.find(r)).collect();
    let mut members: Vec<Vec<u32>> = vec![Vec::new(); nreg + 1];
    let mut size = vec![0u64; nreg + 1];
    for r in 1..=nreg {
        let g = group[r] as usize;
        size[g] += stats[r].n as u64;
        members[g].push(r as u32);
    }
    // per group, when first needed: its edges to the table (valid pixels of no region) and
    // to pixels without depth
    let mut open: Vec<Option<(u32, u32)>> = vec![None; nreg + 1];
    let mut open_of = |g: u32| -> (u32, u32) {
        *open[g as usize].get_or_insert_with(|| {
            let (mut table, mut holes) = (0, 0);
            for &r in &members[g as usize] {
                for &i in &px[r as usize] {
                    let i = i as usize;
                    let (u, v) = (i % gw, i / gw);
                    for (j, ok) in [
                        (i.wrapping_sub(1), u > 0),
                        (i + 1, u + 1 < gw),
                        (i.wrapping_sub(gw), v > 0),
                        (i + gw, v + 1 < gh),
                    ] {
                        if ok && f.label[j] == 0 {
                            if f.img.flag[j] & VALID != 0 {
                                table += 1;
                            } else {
                                holes += 1;
                            }
                        }
                    }
                }
            }
            (table, holes)
        })
    };
    // edges between groups
    let mut between: HashMap<(u32, u32), Between> = HashMap::new();
    for edges in pairs(boundary) {
        let (ga, gb) = (group[edges[0].a as usize], group[edges[0].b as usize]);
        if ga == gb {
            continue;
        }
        let key = (ga.min(gb), ga.max(gb));
        let e = between.entry(key).or_default();
        for b in edges {
            e.edges += 1;
            if !b.joinable {
                let (zi, zj) = (z[b.i as usize], z[b.j as usize]);
                // the nearer pixel's group
                let near = if zi < zj {
                    group[b.a as usize]
                } else {
                    group[b.b as usize]
                };
                if near == key.0 {
                    e.first_nearer += 1;
                } else {
                    e.second_nearer += 1;
                }
            }
        }
    }
    let mut nbrs: HashMap<u32, Vec<u32>> = HashMap::new();
    for &(a, b) in between.keys() {
        nbrs.entry(a).or_default().push(b);
        nbrs.entry(b).or_default().push(a);
    }
    for v in nbrs.values_mut() {
        v.sort_unstable();
    }
    let mut roots: Vec<u32> = nbrs.keys().copied().collect();
    // the largest first (ties by id)
    roots.sort_unstable_by_key(|&g| (std::cmp::Reverse(size[g as usize]), g));
    let mut taken = vec![false; nreg + 1];
    let mut joins = 0;
    for &o in &roots {
        if taken[o as usize] {
            continue;
        }
        for &start in &nbrs[&o] {
            if taken[start as usize] || size[start as usize] >= size[o as usize] {
                continue;
            }
            // the group of regions connected to `start` without passing through `o`
            let mut comp = vec![start];
            let mut seen = vec![start];
            let mut k = 0;
            let mut too_big = false;
            let mut total = 0u64;
            while k < comp.len() {
                let g = comp[k];
                k += 1;
                total += size[g as usize];
                if total >= size[o as usize] {
                    too_big = true;
                    break;
                }
                for &n in &nbrs[&g] {
                    if n != o && !seen.contains(&n) {
                        seen.push(n);
                        comp.push(n);
                    }
                }
            }
            if too_big || comp.iter().any(|&g| taken[g as usize]) {
                continue;
            }
            // its outer boundary
            let (mut with_o, mut c_nearer, mut other) = (0u64, 0u64, 0u64);
            let mut all = 0u64;
            for &g in &comp {
                let (table, holes) = open_of(g);
                all += (table + holes) as u64;
                other += table as u64;
                for &n in &nbrs[&g] {
                    if comp.contains(&n) {
                        continue;
                    }
                    let key = (g.min(n), g.max(n));
                    let b = between[&key];
                    all += b.edges as u64;
                    let g_nearer = if key.0 == g {
                        b.first_nearer
                    } else {
                        b.second_nearer
                    };
                    if n == o {
                        with_o += b.edges as u64;
                        c_nearer += g_nearer as u64;
                    } else {
                        other += b.edges as u64;
                    }
                }
            }
            let enclosed = with_o as f64 >= BY_OUTSIDE * all as f64
                && other as f64 <= ELSEWHERE * all as f64
                && 10 * c_nearer <= with_o;
            tracing::trace!(outside = o, group = ?comp, with_o, c_nearer, other, all, enclosed, "enclosed");
            if !enclosed {
                continue;
            }
            for &g in &comp {
                taken[g as usize] = true;
                if m.union(o, g) {
                    joins += 1;
                }
            }
        }
    }
    joins
}
