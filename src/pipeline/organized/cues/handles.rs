//! **Handles**: a thin part that meets its object at two or more separate places (a mug's
//! handle, a bag's or a detergent bottle's grip) is cut from it by the concave grooves where
//! it joins, and the object is seen through the gap between them. A region is such a part of
//! the one region it meets when
//! - that is its only depth-continuous neighbour, and it is the smaller of the two;
//! - the pixels where they meet fall in two or more groups more than [`GAP`] pixels apart;
//! - it is thin: no disc wider than [`MAX_WIDTH`] fits inside it (its largest distance to
//!   its outside, over the image, at its depth).

use super::{BoundaryEdge, Frame, Merges, Stats};

/// The widest a grip is, metres: what a hand closes around.
pub const MAX_WIDTH: f32 = 0.03;

/// Working pixels between two places where a part meets its object for them to count as
/// separate (a noisy contact has gaps of a pixel or two).
pub const GAP: usize = 3;

/// Join thin parts to the one region they hang from; returns the joins made.
pub fn join(f: &Frame<'_>, stats: &[Stats], boundary: &[BoundaryEdge], m: &mut Merges) -> u32 {
    let n = stats.len();
    // the regions as the other cues joined them: sizes of the joined regions
    let root: Vec<u32> = (0..n as u32).map(|r| m.find(r)).collect();
    let mut size = vec![0u32; n];
    for r in 1..n {
        size[root[r] as usize] += stats[r].n;
    }
    // per region: its depth-continuous neighbour (u32::MAX: more than one) and its contact
    // pixels with it
    let mut only = vec![0u32; n];
    let mut contact: Vec<Vec<u32>> = vec![Vec::new(); n];
    for e in boundary.iter().filter(|e| e.joinable) {
        let (ra, rb) = (root[e.a as usize], root[e.b as usize]);
        if ra == rb {
            continue;
        }
        for (r, o, px) in [(e.a, rb, e.i), (e.b, ra, e.j)] {
            let slot = &mut only[r as usize];
            if *slot == 0 {
                *slot = o;
            } else if *slot != o {
                *slot = u32::MAX;
            }
            contact[r as usize].push(px);
        }
    }
    let gw = f.img.gw;
    let mut joins = 0;
    for h in 1..n {
        let o = only[h];
        // a region the other cues left alone, smaller than what it hangs from
        let alone = root[h] == h as u32 && size[h] == stats[h].n;
        if o == 0 || o == u32::MAX || !alone || size[h] >= size[o as usize] {
            continue;
        }
        let s = &stats[h];
        let g = groups(&mut contact[h], gw);
        if g < 2 {
            continue;
        }
        let width = 2.0 * inscribed(f, h as u32, s) * f.pixel_size(s.z());
        tracing::trace!(
            part = h,
            of = o,
            pixels = s.n,
            width_m = width,
            contacts = g,
            at = ?((s.su / s.n as u64) as usize * f.stride, (s.sv / s.n as u64) as usize * f.stride),
            "thin part"
        );
        if width <= MAX_WIDTH && m.union(h as u32, o) {
            joins += 1;
        }
    }
    joins
}

/// The radius (working pixels) of the largest disc inside region `r` (its pixel box in `s`):
/// the largest chamfer (3-4) distance of its pixels to a pixel not of it.
fn inscribed(f: &Frame<'_>, r: u32, s: &Stats) -> f32 {
    let b = s.bbox;
    let (w, h) = (b.c1 - b.c0 + 2, b.r1 - b.r0 + 2);
    let gw = f.img.gw;
    let mut d = vec![0u32; w * h];
    for v in b.r0..b.r1 {
        for u in b.c0..b.c1 {
            if f.label[v * gw + u] == r {
                d[(v - b.r0 + 1) * w + (u - b.c0 + 1)] = u32::MAX / 2;
            }
        }
    }
    // forward and backward passes of the 3-4 chamfer transform (the frame of zeros around)
    for y in 1..h - 1 {
        for x in 1..w - 1 {
            let i = y * w + x;
            let m = d[i]
                .min(d[i - 1] + 3)
                .min(d[i - w] + 3)
                .min(d[i - w - 1] + 4)
                .min(d[i - w + 1] + 4);
            d[i] = m;
        }
    }
    let mut best = 0;
    for y in (1..h - 1).rev() {
        for x in (1..w - 1).rev() {
            let i = y * w + x;
            let m = d[i]
                .min(d[i + 1] + 3)
                .min(d[i + w] + 3)
                .min(d[i + w + 1] + 4)
                .min(d[i + w - 1] + 4);
            d[i] = m;
            best = best.max(m);
        }
    }
    best as f32 / 3.0
}

/// The number of groups of pixels (indices into an image `gw` wide) when pixels within
/// [`GAP`] of each other (Chebyshev distance) belong to one group.
fn groups(px: &mut Vec<u32>, gw: usize) -> usize {
    px.sort_unstable();
    px.dedup();
    let pos: Vec<(i64, i64)> = px
        .iter()
        .map(|&i| ((i as usize % gw) as i64, (i as usize / gw) as i64))
        .collect();
    let mut group = vec![usize::MAX; pos.len()];
    let mut count = 0;
    for s in 0..pos.len() {
        if group[s] != usize::MAX {
            continue;
        }
        group[s] = count;
        let mut stack = vec![s];
        while let Some(p) = stack.pop() {
            for q in 0..pos.len() {
                if group[q] == usize::MAX
                    && (pos[q].0 - pos[p].0).abs() <= GAP as i64
                    && (pos[q].1 - pos[p].1).abs() <= GAP as i64
                {
                    group[q] = count;
                    stack.push(q);
                }
            }
        }
        count += 1;
    }
    count
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn contact_pixels_group_by_distance() {
        let gw = 100;
        // two runs 10 pixels apart, one with a gap of two pixels inside it
        let mut px: Vec<u32> = [0u32, 1, 2, 5, 6, 20, 21]
            .iter()
            .map(|&u| 10 * gw as u32 + u)
            .collect();
        assert_eq!(groups(&mut px, gw), 2);
        let mut one: Vec<u32> = vec![5, 5 + gw as u32, 6 + 2 * gw as u32];
        assert_eq!(groups(&mut one, gw), 1);
        assert_eq!(groups(&mut Vec::new(), gw), 0);
    }
}
